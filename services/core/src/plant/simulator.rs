//! The simulated "true" plant: M = (1 + u) M0, C = (1 + u) C0, G = (1 + u) G0 (Section 5),
//! driven by the disturbance (5.6), integrated with classical RK4 at a fixed step.

use serde::{Deserialize, Serialize};

use super::actuator::{ActuatorConfig, ActuatorState, FrictionConfig, TorqueSpan};
use super::{Disturbance, RigidBodyModel};
use crate::{Axes, State4};

/// What the simulated plant is made of.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantConfig {
    /// The nominal model that the controllers also know.
    pub nominal: RigidBodyModel,
    /// Relative model error: the true plant is `(1 + uncertainty)` times the nominal one.
    pub uncertainty: f64,
    /// External torque disturbance τ_d.
    pub disturbance: Disturbance,
    /// Largest RK4 step, s. The 100 Hz part of (5.6) needs a step well under 1 ms.
    pub integration_step_s: f64,
    /// Actuator limit per axis, N m; `None` for an ideal actuator (the paper's study).
    pub torque_limit_nm: Option<[f64; 2]>,
    /// Angle encoders: `None` measures θ, θ̇ and θ̈ exactly (Assumption 3, the paper);
    /// `Some` publishes quantised angles only.
    pub encoder: Option<EncoderConfig>,
    /// Hard end stops [[azimuth lo, hi], [pitch lo, hi]], rad: a joint that reaches one
    /// stops there (inelastic). `None`: free joints (the paper's study).
    pub end_stops_rad: Option<[[f64; 2]; 2]>,
    /// The drive between command and mechanism: delay and torque loop (ideal by default).
    pub actuator: ActuatorConfig,
    /// Joint friction (none by default: the paper's plant).
    pub friction: FrictionConfig,
    /// True inertia (M and C) over the nominal model's; `None`: `1 + uncertainty`.
    pub inertia_ratio: Option<f64>,
    /// True gravity (G) over the nominal model's; `None`: `1 + uncertainty`.
    pub gravity_ratio: Option<f64>,
}

/// End stops of the scanner: 0.15 rad beyond the default joint limits.
pub const SCANNER_END_STOPS_RAD: [[f64; 2]; 2] =
    [[-std::f64::consts::PI - 0.15, std::f64::consts::PI + 0.15], [-0.25, 3.35]];

/// An absolute angle encoder on each joint.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EncoderConfig {
    /// Counts per revolution; 2^20 by default (a 20-bit absolute encoder).
    pub counts_per_rev: u64,
    /// Gaussian noise added before quantisation, RMS in counts (0: none).
    pub noise_counts_rms: f64,
    /// Seed of the noise, so a run is reproducible bit for bit.
    pub seed: u64,
}

impl Default for EncoderConfig {
    fn default() -> Self {
        Self { counts_per_rev: 1 << 20, noise_counts_rms: 0.0, seed: 1 }
    }
}

impl EncoderConfig {
    /// One count, rad.
    pub fn resolution_rad(&self) -> f64 {
        std::f64::consts::TAU / self.counts_per_rev as f64
    }
}

impl Default for PlantConfig {
    fn default() -> Self {
        Self::paper()
    }
}

impl PlantConfig {
    /// Section 5: 20 % model error, the disturbance (5.6), an ideal actuator.
    pub fn paper() -> Self {
        Self {
            nominal: RigidBodyModel::paper(),
            uncertainty: 0.2,
            disturbance: Disturbance::paper(),
            integration_step_s: 1e-4,
            torque_limit_nm: None,
            encoder: None,
            end_stops_rad: None,
            actuator: ActuatorConfig::default(),
            friction: FrictionConfig::default(),
            inertia_ratio: None,
            gravity_ratio: None,
        }
    }

    /// The true plant: the nominal model with its inertia and gravity errors.
    pub fn truth(&self) -> RigidBodyModel {
        let u = 1.0 + self.uncertainty;
        self.nominal.scaled_parts(self.inertia_ratio.unwrap_or(u), self.gravity_ratio.unwrap_or(u))
    }

    /// Checks every number; the message names the field.
    pub fn validate(&self) -> Result<(), crate::config::ConfigError> {
        use crate::config::ensure;
        self.nominal.validate().map_err(|e| crate::config::ConfigError { field: format!("plant.{}", e.field).into(), ..e })?;
        ensure(self.uncertainty.is_finite() && self.uncertainty > -1.0 && self.uncertainty <= 10.0, "plant.uncertainty", "must be in (-1, 10]")?;
        ensure(
            (1e-7..=1e-2).contains(&self.integration_step_s),
            "plant.integration_step_s",
            "must be in [1e-7, 1e-2] s",
        )?;
        if let Some(l) = self.torque_limit_nm {
            ensure(l.iter().all(|v| v.is_finite() && *v > 0.0), "plant.torque_limit_nm", "must be finite and > 0")?;
        }
        if let Some(e) = self.encoder {
            ensure((16..=1 << 32).contains(&e.counts_per_rev), "plant.encoder.counts_per_rev", "must be in 16..=2^32")?;
            ensure(
                e.noise_counts_rms.is_finite() && e.noise_counts_rms >= 0.0,
                "plant.encoder.noise_counts_rms",
                "must be finite and >= 0",
            )?;
        }
        if let Some(stops) = self.end_stops_rad {
            ensure(stops.iter().all(|[lo, hi]| lo.is_finite() && hi.is_finite() && lo < hi), "plant.end_stops_rad", "each pair must be finite with lo < hi")?;
        }
        self.actuator.validate("plant.actuator")?;
        self.friction.validate("plant.friction")?;
        for (r, field) in [(self.inertia_ratio, "plant.inertia_ratio"), (self.gravity_ratio, "plant.gravity_ratio")] {
            if let Some(r) = r {
                ensure(r.is_finite() && (0.1..=10.0).contains(&r), field, "must be in [0.1, 10]")?;
            }
        }
        let terms = self.disturbance.azimuth.iter().chain(&self.disturbance.pitch);
        // Beyond these the simulation means nothing: a disturbance no actuator could answer,
        // or one the integrator aliases.
        let nyquist = std::f64::consts::PI / self.integration_step_s;
        for s in terms {
            ensure(
                s.amplitude_nm.is_finite() && s.frequency_rad_s.is_finite() && s.phase_rad.is_finite(),
                "plant.disturbance",
                "every amplitude, frequency and phase must be finite",
            )?;
            ensure(s.amplitude_nm.abs() <= MAX_DISTURBANCE_NM, "plant.disturbance", "every amplitude must be within +-10000 N m")?;
            ensure(s.frequency_rad_s.abs() <= nyquist, "plant.disturbance", "every frequency must be below pi / integration_step_s")?;
        }
        Ok(())
    }
}

/// Largest disturbance amplitude a plant file may give, N m.
const MAX_DISTURBANCE_NM: f64 = 1e4;

/// Which rates a [`Measurement`] carries.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Rates {
    /// θ̇ and θ̈ are measured (Assumption 3).
    #[default]
    Measured,
    /// Angles only (encoders): θ̇ and θ̈ are zero and must be estimated.
    Absent,
}

/// What a sensor reads at one sample instant.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Measurement {
    /// Plant time, s.
    pub t_s: f64,
    pub theta_rad: Axes,
    pub theta_dot_rad_s: Axes,
    /// θ̈ just before the sample, under the torque applied over the last period.
    pub theta_ddot_rad_s2: Axes,
    /// The torque acting on the mechanism at the sample instant (after the actuator limit,
    /// the drive's delay and its torque loop): what a drive reports as its actual torque.
    /// Without delay and lag it is the torque applied over the whole last period.
    pub applied_torque_nm: Axes,
    pub rates: Rates,
}

/// Fixed-step simulation of the true plant. Deterministic: the same inputs give the same
/// numbers, bit for bit. Allocates nothing after construction.
#[derive(Debug, Clone)]
pub struct Simulator {
    truth: RigidBodyModel,
    disturbance: Disturbance,
    max_step_s: f64,
    torque_limit_nm: Option<Axes>,
    x: State4,
    t_s: f64,
    applied_nm: Axes,
    encoder: Option<Encoder>,
    end_stops_rad: Option<[[f64; 2]; 2]>,
    /// The holding brake: while engaged, the joints do not move (its capacity is taken to
    /// exceed every torque the motors and gravity can make).
    brake: bool,
    on_end_stop: bool,
    actuator: ActuatorState,
    friction: FrictionConfig,
}

/// Quantisation and noise of [`EncoderConfig`].
#[derive(Debug, Clone)]
struct Encoder {
    resolution_rad: f64,
    noise_counts_rms: f64,
    rng: rand_pcg::Pcg64Mcg,
}

impl Encoder {
    fn read(&mut self, theta: f64) -> f64 {
        use rand_distr::Distribution;
        let mut counts = theta / self.resolution_rad;
        if self.noise_counts_rms > 0.0 {
            counts += self.noise_counts_rms * Distribution::<f64>::sample(&rand_distr::StandardNormal, &mut self.rng);
        }
        // The encoder reports whole counts; the drive reads a count as the centre of its
        // interval, so quantisation adds no bias.
        (counts.floor() + 0.5) * self.resolution_rad
    }
}

impl Simulator {
    pub fn new(config: &PlantConfig, initial: State4) -> Self {
        Self {
            truth: config.truth(),
            disturbance: config.disturbance.clone(),
            max_step_s: config.integration_step_s,
            torque_limit_nm: config.torque_limit_nm.map(Axes::from),
            x: initial,
            t_s: 0.0,
            applied_nm: Axes::zeros(),
            encoder: config.encoder.map(|e| Encoder {
                resolution_rad: e.resolution_rad(),
                noise_counts_rms: e.noise_counts_rms,
                rng: rand::SeedableRng::seed_from_u64(e.seed),
            }),
            end_stops_rad: config.end_stops_rad,
            brake: false,
            on_end_stop: false,
            actuator: ActuatorState::new(config.actuator),
            friction: config.friction,
        }
    }

    /// Engages or releases the holding brake.
    pub fn set_brake(&mut self, engaged: bool) {
        self.brake = engaged;
        if engaged {
            self.x[2] = 0.0;
            self.x[3] = 0.0;
        }
    }

    pub fn brake_engaged(&self) -> bool {
        self.brake
    }

    /// Whether a joint sat on an end stop during the last advance.
    pub fn on_end_stop(&self) -> bool {
        self.on_end_stop
    }

    /// The torque that cancels Coriolis and gravity of `model` at the current state: what
    /// a drive's own gravity compensation applies.
    pub fn holding_torque(&self, model: &RigidBodyModel) -> Axes {
        let (theta, theta_dot) = split(&self.x);
        model.state_space(&theta, &theta_dot).map_or(Axes::zeros(), |ss| -(ss.mass * ss.drift))
    }

    pub fn state(&self) -> State4 {
        self.x
    }

    pub fn time_s(&self) -> f64 {
        self.t_s
    }

    /// The sensors at the current instant: exact θ, θ̇, θ̈, or encoder angles only. Takes
    /// `&mut self` because encoder noise draws from the simulator's own generator.
    pub fn measure(&mut self) -> Measurement {
        let (theta, theta_dot) = split(&self.x);
        if let Some(enc) = self.encoder.as_mut() {
            return Measurement {
                t_s: self.t_s,
                theta_rad: Axes::new(enc.read(theta[0]), enc.read(theta[1])),
                applied_torque_nm: self.applied_nm,
                rates: Rates::Absent,
                ..Measurement::default()
            };
        }
        let tau = self.applied_nm + self.disturbance.at(self.t_s) + self.friction.torque_nm(&theta_dot);
        if self.brake {
            return Measurement { t_s: self.t_s, theta_rad: theta, applied_torque_nm: self.applied_nm, ..Measurement::default() };
        }
        Measurement {
            t_s: self.t_s,
            theta_rad: theta,
            theta_dot_rad_s: theta_dot,
            theta_ddot_rad_s2: self.truth.acceleration(&theta, &theta_dot, &tau),
            applied_torque_nm: self.applied_nm,
            rates: Rates::Measured,
        }
    }

    /// The torque the actuator really applies for a command: limited, and zero for a
    /// non-finite command (a broken controller must not drive the motors to the stops).
    pub fn actuate(&self, command_nm: &Axes) -> Axes {
        let limit = self.torque_limit_nm.unwrap_or(Axes::from_element(f64::MAX));
        let mut out = crate::math::clamp_finite(command_nm, &limit);
        if !crate::math::all_finite(command_nm.as_slice()) {
            out = Axes::zeros();
        }
        out
    }

    /// Holds `command_nm` (zero-order hold) from now to `t_end_s`. Callers compute
    /// `t_end_s` as `k * period`, not by summing periods, so time does not drift.
    /// With a delay or a torque loop ([`ActuatorConfig`]) the torque acting over the
    /// period is the drive's, not the command's.
    pub fn advance_to(&mut self, command_nm: &Axes, t_end_s: f64) {
        let span = t_end_s - self.t_s;
        let torque = self.actuator.issue(&self.actuate(command_nm), span.max(0.0));
        self.applied_nm = torque.at(span.max(0.0));
        if !(span > 0.0) {
            return;
        }
        let n = (span / self.max_step_s).ceil().max(1.0);
        let h = span / n;
        let t0 = self.t_s;
        self.on_end_stop = false;
        for i in 0..n as u64 {
            let t = t0 + i as f64 * h;
            if self.brake {
                break;
            }
            let forces = Forces { disturbance: &self.disturbance, friction: &self.friction, torque: &torque, t0_s: t0 };
            self.x = rk4(&self.truth, &forces, t, &self.x, h);
            if let Some(stops) = self.end_stops_rad {
                for j in 0..2 {
                    let [lo, hi] = stops[j];
                    if self.x[j] <= lo || self.x[j] >= hi {
                        // Inelastic stop: the joint stays on it until driven away.
                        self.x[j] = self.x[j].clamp(lo, hi);
                        if (self.x[j] <= lo && self.x[j + 2] < 0.0) || (self.x[j] >= hi && self.x[j + 2] > 0.0) {
                            self.x[j + 2] = 0.0;
                        }
                        self.on_end_stop = true;
                    }
                }
            }
        }
        self.t_s = t_end_s;
    }
}

fn split(x: &State4) -> (Axes, Axes) {
    (Axes::new(x[0], x[1]), Axes::new(x[2], x[3]))
}

/// Every torque on the joints over one period but the rigid body's own.
struct Forces<'a> {
    disturbance: &'a Disturbance,
    friction: &'a FrictionConfig,
    torque: &'a TorqueSpan,
    t0_s: f64,
}

fn derivative(truth: &RigidBodyModel, forces: &Forces, t: f64, x: &State4) -> State4 {
    let (theta, theta_dot) = split(x);
    let tau = forces.torque.at(t - forces.t0_s) + forces.disturbance.at(t) + forces.friction.torque_nm(&theta_dot);
    let a = truth.acceleration(&theta, &theta_dot, &tau);
    State4::new(theta_dot[0], theta_dot[1], a[0], a[1])
}

fn rk4(truth: &RigidBodyModel, forces: &Forces, t: f64, x: &State4, h: f64) -> State4 {
    let k1 = derivative(truth, forces, t, x);
    let k2 = derivative(truth, forces, t + 0.5 * h, &(x + 0.5 * h * k1));
    let k3 = derivative(truth, forces, t + 0.5 * h, &(x + 0.5 * h * k2));
    let k4 = derivative(truth, forces, t + h, &(x + h * k3));
    x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
}
