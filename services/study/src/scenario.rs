//! Study configuration and the runs themselves.

use apdl_core::closed_loop::{self, LoopSample};
use apdl_core::supervisor::{Idle, Supervisor, SupervisorConfig};
use apdl_core::config::{ConfigError, ControllerKind, ControllerOptions, Gains, ensure};
use apdl_core::plant::{ActuatorConfig, EncoderConfig, FrictionConfig, PlantConfig, Simulator};
use apdl_core::State4;
use serde::{Deserialize, Serialize};

/// The five initial states x(0) = [θ1, θ2, θ̇1, θ̇2] of Section 5.
pub const PAPER_INITIAL_STATES: [[f64; 4]; 5] = [
    [0.2, 2.1, 0.0, -0.1],
    [0.8, 3.0, 0.5, 0.5],
    [1.2, 0.2, -0.4, 1.4],
    [1.5, 1.3, 0.1, 6.0],
    [-0.4, 2.3, -0.2, -3.0],
];

/// The controller's clamp for an ideal actuator: only there to keep the torque finite.
pub const IDEAL_TORQUE_LIMIT_NM: [f64; 2] = [1.0e4; 2];

/// What the plant is like in a run of the study.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Condition {
    /// The paper's: θ, θ̇, θ̈ measured exactly, unlimited torque.
    Paper,
    /// The scanner's torque limits, known to the controller.
    TorqueLimits,
    /// Encoder angles only (2^20 counts per revolution); the controller differentiates.
    Encoder,
    /// Both.
    Both,
    /// The paper's plant behind a one-period actuation delay (a CiA 402 drive in cyclic
    /// synchronous torque mode), known to the controller.
    Delay,
    /// The paper's plant behind a first-order torque loop of 2 ms, known to the controller.
    TorqueLag,
    /// The paper's plant with its inertia at 0.5x the model's.
    InertiaLow,
    /// The paper's plant with its inertia at 2x the model's.
    InertiaHigh,
    /// What a real scanner is: torque limits, 2^20-count encoders with one count of noise,
    /// a one-period delay, a 1.5 ms torque loop, friction, and the inertia off the model's
    /// by -30 % to +50 % ([`REAL_INERTIA_RATIOS`], one per initial state).
    Real,
}

/// True over model inertia in the `real` condition, per initial state (1 to 5, then again).
pub const REAL_INERTIA_RATIOS: [f64; 5] = [0.7, 1.5, 1.0, 1.25, 0.85];

/// Friction of the `real` condition, both axes: Coulomb 5 N m, breakaway 6 N m, viscous
/// 2 N m s/rad (a sealed bearing and a motor's cogging, the class the real-loop issue names).
pub const REAL_FRICTION: FrictionConfig = FrictionConfig { coulomb_nm: [5.0; 2], stiction_nm: [6.0; 2], viscous_nm_s: [2.0; 2] };

impl Condition {
    pub const ALL: [Condition; 9] = [
        Self::Paper,
        Self::TorqueLimits,
        Self::Encoder,
        Self::Both,
        Self::Delay,
        Self::TorqueLag,
        Self::InertiaLow,
        Self::InertiaHigh,
        Self::Real,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::TorqueLimits => "torque-limits",
            Self::Encoder => "encoder",
            Self::Both => "both",
            Self::Delay => "delay",
            Self::TorqueLag => "torque-lag",
            Self::InertiaLow => "inertia-low",
            Self::InertiaHigh => "inertia-high",
            Self::Real => "real",
        }
    }

    pub fn limits_torque(self) -> bool {
        matches!(self, Self::TorqueLimits | Self::Both | Self::Real)
    }

    pub fn uses_encoder(self) -> bool {
        matches!(self, Self::Encoder | Self::Both | Self::Real)
    }

    /// The drive between command and mechanism, as it is and as the controller knows it.
    pub fn actuator(self) -> ActuatorConfig {
        match self {
            Self::Delay => ActuatorConfig { delay_periods: 1, torque_lag_s: 0.0 },
            Self::TorqueLag => ActuatorConfig { delay_periods: 0, torque_lag_s: 2e-3 },
            Self::Real => ActuatorConfig { delay_periods: 1, torque_lag_s: 1.5e-3 },
            _ => ActuatorConfig::default(),
        }
    }

    /// `base` under this condition with the scanner's defaults: its torque limits and a
    /// 2^20-count encoder (with one count of noise under `real`).
    pub fn scanner(self, base: &StudyConfig) -> StudyConfig {
        let encoder = match self {
            Self::Real => EncoderConfig { noise_counts_rms: 1.0, ..EncoderConfig::default() },
            _ => EncoderConfig::default(),
        };
        self.apply(base, apdl_core::config::SCANNER_TORQUE_LIMIT_NM, encoder)
    }

    /// `base` under this condition: `torque_limit_nm` for the plant and the controller
    /// when limited, `encoder` when encoder-only, the actuator, friction and inertia of
    /// the condition; everything else as in `base`.
    pub fn apply(self, base: &StudyConfig, torque_limit_nm: [f64; 2], encoder: EncoderConfig) -> StudyConfig {
        let mut c = base.clone();
        if self.limits_torque() {
            c.plant.torque_limit_nm = Some(torque_limit_nm);
            c.options.torque_limit_nm = torque_limit_nm;
        } else {
            c.plant.torque_limit_nm = None;
            c.options.torque_limit_nm = IDEAL_TORQUE_LIMIT_NM;
        }
        c.plant.encoder = self.uses_encoder().then_some(encoder);
        c.plant.actuator = self.actuator();
        c.options.actuator = self.actuator();
        c.plant.friction = if self == Self::Real { REAL_FRICTION } else { FrictionConfig::default() };
        c.plant.inertia_ratio = match self {
            Self::InertiaLow => Some(0.5),
            Self::InertiaHigh => Some(2.0),
            _ => None,
        };
        c.inertia_ratios = if self == Self::Real { REAL_INERTIA_RATIOS.to_vec() } else { Vec::new() };
        // A real scanner's controller identifies its inertia, as a station's does by default.
        c.options.inertia_identification.enabled = self == Self::Real;
        c.condition = Some(self);
        c
    }
}

impl std::fmt::Display for Condition {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Condition {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Self::ALL
            .into_iter()
            .find(|c| c.name() == s)
            .ok_or_else(|| {
                let names: Vec<&str> = Self::ALL.iter().map(|c| c.name()).collect();
                format!("unknown condition `{s}`; expected one of {}", names.join(", "))
            })
    }
}

/// Everything the study needs; `apdl simulate --config FILE.toml` reads one of these.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StudyConfig {
    /// Control rate, Hz.
    pub control_rate_hz: f64,
    /// Simulated time per run, s.
    pub duration_s: f64,
    /// |e1| below which an axis counts as settled, rad.
    pub tolerance_rad: f64,
    /// The simulated plant (model error, disturbance, integration step).
    pub plant: PlantConfig,
    /// Torque limit and TDDO acceleration source, shared by all controllers.
    pub options: ControllerOptions,
    /// One gain set per controller to run, in this order.
    pub controllers: Vec<Gains>,
    /// Initial states x(0) = [θ1, θ2, θ̇1, θ̇2].
    pub initial_states: Vec<[f64; 4]>,
    /// True over model inertia per run, by initial state (cycled); empty: the plant's own.
    pub inertia_ratios: Vec<f64>,
    /// The condition these settings were made for ([`Condition::apply`]); read from the
    /// plant when absent.
    #[serde(skip)]
    pub condition: Option<Condition>,
}

impl Default for StudyConfig {
    /// The paper's study: ideal sensing and an ideal actuator (condition `paper`).
    fn default() -> Self {
        Self {
            control_rate_hz: 1000.0,
            duration_s: 10.0,
            tolerance_rad: 1e-3,
            plant: PlantConfig::paper(),
            // The paper's model is known to 20 % (Section 5): no identification.
            options: ControllerOptions {
                torque_limit_nm: IDEAL_TORQUE_LIMIT_NM,
                inertia_identification: apdl_core::identify::IdentificationConfig::OFF,
                ..ControllerOptions::default()
            },
            controllers: ControllerKind::ALL.iter().map(|k| k.paper_gains()).collect(),
            initial_states: PAPER_INITIAL_STATES.to_vec(),
            inertia_ratios: Vec::new(),
            condition: None,
        }
    }
}

impl StudyConfig {
    /// Checks the whole configuration; `Ok` carries warnings.
    pub fn validate(&self) -> Result<Vec<String>, ConfigError> {
        ensure(self.control_rate_hz.is_finite() && self.control_rate_hz > 0.0, "control_rate_hz", "must be finite and > 0")?;
        ensure(self.duration_s.is_finite() && self.duration_s > 0.0, "duration_s", "must be finite and > 0")?;
        ensure(self.tolerance_rad.is_finite() && self.tolerance_rad > 0.0, "tolerance_rad", "must be finite and > 0")?;
        ensure(
            self.plant.integration_step_s <= self.period_s(),
            "plant.integration_step_s",
            "must not exceed the control period",
        )?;
        self.plant.validate()?;
        self.options.validate()?;
        ensure(!self.controllers.is_empty(), "controllers", "must name at least one controller")?;
        ensure(!self.initial_states.is_empty(), "initial_states", "must hold at least one state")?;
        for (i, x) in self.initial_states.iter().enumerate() {
            ensure(x.iter().all(|v| v.is_finite()), format!("initial_states[{i}]"), "every value must be finite")?;
        }
        for (i, r) in self.inertia_ratios.iter().enumerate() {
            ensure(r.is_finite() && (0.1..=10.0).contains(r), format!("inertia_ratios[{i}]"), "must be in [0.1, 10]")?;
        }
        let mut warnings = Vec::new();
        for g in &self.controllers {
            for w in g.validate()? {
                warnings.push(format!("{}: {w}", g.kind()));
            }
        }
        Ok(warnings)
    }

    /// The [`Condition`] this configuration amounts to.
    pub fn condition(&self) -> Condition {
        if let Some(c) = self.condition {
            return c;
        }
        match (self.plant.torque_limit_nm.is_some(), self.plant.encoder.is_some()) {
            (false, false) => Condition::Paper,
            (true, false) => Condition::TorqueLimits,
            (false, true) => Condition::Encoder,
            (true, true) => Condition::Both,
        }
    }

    /// The loop a station would check these gains against: this period and drive, the
    /// runs' own inertia ratios as the range, no literal law.
    pub fn loop_context(&self) -> apdl_core::supervisor::envelope::LoopContext {
        let own = self.plant.inertia_ratio.unwrap_or(1.0 + self.plant.uncertainty);
        let range = if self.inertia_ratios.is_empty() {
            [own, own]
        } else {
            let lo = self.inertia_ratios.iter().copied().fold(f64::INFINITY, f64::min);
            [lo, self.inertia_ratios.iter().copied().fold(lo, f64::max)]
        };
        apdl_core::supervisor::envelope::LoopContext {
            period_s: self.period_s(),
            actuator: self.options.actuator,
            inertia_ratio_range: range,
            allow_literal_law: false,
        }
    }

    pub fn period_s(&self) -> f64 {
        1.0 / self.control_rate_hz
    }

    pub fn steps(&self) -> u64 {
        (self.duration_s * self.control_rate_hz).round() as u64
    }

    /// The runs to make: every configured controller (or only `controller`) from every
    /// initial state (or only number `initial`, 1-based).
    pub fn jobs(&self, controller: Option<ControllerKind>, initial: Option<usize>) -> Result<Vec<(Gains, usize)>, ConfigError> {
        if let Some(k) = initial {
            ensure(
                (1..=self.initial_states.len()).contains(&k),
                "initial",
                format!("must be 1..={}", self.initial_states.len()),
            )?;
        }
        let gains: Vec<Gains> = match controller {
            Some(kind) => vec![self.gains_for(kind)],
            None => self.controllers.clone(),
        };
        let states: Vec<usize> = match initial {
            Some(k) => vec![k],
            None => (1..=self.initial_states.len()).collect(),
        };
        Ok(gains.iter().flat_map(|g| states.iter().map(move |i| (*g, *i))).collect())
    }

    /// Gains for `kind`: the configured set if there is one, else the paper's.
    pub fn gains_for(&self, kind: ControllerKind) -> Gains {
        self.controllers.iter().find(|g| g.kind() == kind).copied().unwrap_or_else(|| kind.paper_gains())
    }
}

/// One run: a controller from one initial state, every control period recorded.
#[derive(Debug, Clone)]
pub struct Run {
    pub controller: ControllerKind,
    pub condition: Condition,
    /// 1-based index into the configured initial states, as the paper numbers them.
    pub initial: usize,
    pub initial_state: [f64; 4],
    pub period_s: f64,
    pub samples: Vec<LoopSample>,
    /// True over model inertia as the controller identified it by the run's end (None:
    /// identification off, or never excited).
    pub identified_inertia_ratio: Option<f64>,
}

impl Run {
    pub fn time_s(&self, s: &LoopSample) -> f64 {
        s.step as f64 * self.period_s
    }
}

/// Runs `gains` from initial state number `initial` (1-based) for `steps` periods.
pub fn run_one(config: &StudyConfig, gains: &Gains, initial: usize, steps: u64) -> Result<Run, ConfigError> {
    let x0 = *config
        .initial_states
        .get(initial.wrapping_sub(1))
        .ok_or_else(|| ConfigError::new("initial", format!("must be 1..={}", config.initial_states.len())))?;
    // The surface brakes within a torque limit only where the plant has one: the ideal
    // actuator's clamp is there to keep the torque finite, not a limit to brake within.
    let options = ControllerOptions { saturation_aware: config.options.saturation_aware && config.plant.torque_limit_nm.is_some(), ..config.options };
    let supervision = SupervisorConfig::new(config.period_s(), options, config.plant.nominal, Idle::Paper);
    let mut supervisor = Supervisor::new(gains, supervision)?;
    let mut plant_config = config.plant.clone();
    if !config.inertia_ratios.is_empty() {
        plant_config.inertia_ratio = Some(config.inertia_ratios[(initial - 1) % config.inertia_ratios.len()]);
    }
    let mut plant = Simulator::new(&plant_config, State4::from(x0));
    let mut samples = Vec::with_capacity(steps as usize);
    closed_loop::run(&mut supervisor, &mut plant, steps, |s| samples.push(*s));
    Ok(Run {
        controller: gains.kind(),
        condition: config.condition(),
        initial,
        initial_state: x0,
        period_s: config.period_s(),
        samples,
        identified_inertia_ratio: supervisor.identified_inertia_ratio(),
    })
}

/// Runs `jobs` (gain set, 1-based initial state) spread over the machine's cores.
/// `progress` is called once per finished run. Results come back in the order of `jobs`.
pub fn run_study(config: &StudyConfig, jobs: &[(Gains, usize)], progress: &(dyn Fn() + Sync)) -> Result<Vec<Run>, ConfigError> {
    let workers = std::thread::available_parallelism().map_or(1, |n| n.get()).min(jobs.len());
    let next = std::sync::atomic::AtomicUsize::new(0);
    let steps = config.steps();
    let mut results: Vec<Option<Result<Run, ConfigError>>> = (0..jobs.len()).map(|_| None).collect();
    std::thread::scope(|scope| {
        let handles: Vec<_> = (0..workers)
            .map(|_| {
                scope.spawn(|| {
                    let mut done = Vec::new();
                    loop {
                        let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                        let Some((g, ic)) = jobs.get(i) else { break };
                        done.push((i, run_one(config, g, *ic, steps)));
                        progress();
                    }
                    done
                })
            })
            .collect();
        for h in handles {
            for (i, r) in h.join().expect("study worker panicked") {
                results[i] = Some(r);
            }
        }
    });
    results.into_iter().map(|r| r.expect("every job ran")).collect()
}
