//! Study configuration and the runs themselves.

use apdl_core::closed_loop::{self, LoopSample};
use apdl_core::supervisor::{Idle, Supervisor, SupervisorConfig};
use apdl_core::config::{ConfigError, ControllerKind, ControllerOptions, Gains, ensure};
use apdl_core::plant::{EncoderConfig, PlantConfig, Simulator};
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
    /// Both: what a real scanner is.
    Both,
}

impl Condition {
    pub const ALL: [Condition; 4] = [Self::Paper, Self::TorqueLimits, Self::Encoder, Self::Both];

    pub fn name(self) -> &'static str {
        match self {
            Self::Paper => "paper",
            Self::TorqueLimits => "torque-limits",
            Self::Encoder => "encoder",
            Self::Both => "both",
        }
    }

    pub fn limits_torque(self) -> bool {
        matches!(self, Self::TorqueLimits | Self::Both)
    }

    pub fn uses_encoder(self) -> bool {
        matches!(self, Self::Encoder | Self::Both)
    }

    /// `base` under this condition with the scanner's defaults: its torque limits and a
    /// 2^20-count encoder without noise.
    pub fn scanner(self, base: &StudyConfig) -> StudyConfig {
        self.apply(base, apdl_core::config::SCANNER_TORQUE_LIMIT_NM, EncoderConfig::default())
    }

    /// `base` under this condition: `torque_limit_nm` for the plant and the controller
    /// when limited, `encoder` when encoder-only; everything else as in `base`.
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
            .ok_or_else(|| format!("unknown condition `{s}`; expected one of paper, torque-limits, encoder, both"))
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
}

impl Default for StudyConfig {
    /// The paper's study: ideal sensing and an ideal actuator (condition `paper`).
    fn default() -> Self {
        Self {
            control_rate_hz: 1000.0,
            duration_s: 10.0,
            tolerance_rad: 1e-3,
            plant: PlantConfig::paper(),
            options: ControllerOptions { torque_limit_nm: IDEAL_TORQUE_LIMIT_NM, ..ControllerOptions::default() },
            controllers: ControllerKind::ALL.iter().map(|k| k.paper_gains()).collect(),
            initial_states: PAPER_INITIAL_STATES.to_vec(),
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
        match (self.plant.torque_limit_nm.is_some(), self.plant.encoder.is_some()) {
            (false, false) => Condition::Paper,
            (true, false) => Condition::TorqueLimits,
            (false, true) => Condition::Encoder,
            (true, true) => Condition::Both,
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
    let supervision = SupervisorConfig::new(config.period_s(), config.options, config.plant.nominal, Idle::Paper);
    let mut supervisor = Supervisor::new(gains, supervision)?;
    let mut plant = Simulator::new(&config.plant, State4::from(x0));
    let mut samples = Vec::with_capacity(steps as usize);
    closed_loop::run(&mut supervisor, &mut plant, steps, |s| samples.push(*s));
    Ok(Run { controller: gains.kind(), condition: config.condition(), initial, initial_state: x0, period_s: config.period_s(), samples })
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
