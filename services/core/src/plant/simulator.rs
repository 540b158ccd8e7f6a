//! The simulated "true" plant: M = (1 + u) M0, C = (1 + u) C0, G = (1 + u) G0 (Section 5),
//! driven by the disturbance (5.6), integrated with classical RK4 at a fixed step.

use serde::{Deserialize, Serialize};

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
        }
    }

    /// Checks every number; the message names the field.
    pub fn validate(&self) -> Result<(), crate::config::ConfigError> {
        use crate::config::ensure;
        ensure(self.uncertainty.is_finite() && self.uncertainty > -1.0, "plant.uncertainty", "must be finite and > -1")?;
        ensure(
            self.integration_step_s.is_finite() && self.integration_step_s > 0.0,
            "plant.integration_step_s",
            "must be finite and > 0",
        )?;
        if let Some(l) = self.torque_limit_nm {
            ensure(l.iter().all(|v| v.is_finite() && *v > 0.0), "plant.torque_limit_nm", "must be finite and > 0")?;
        }
        let terms = self.disturbance.azimuth.iter().chain(&self.disturbance.pitch);
        for s in terms {
            ensure(
                s.amplitude_nm.is_finite() && s.frequency_rad_s.is_finite() && s.phase_rad.is_finite(),
                "plant.disturbance",
                "every amplitude, frequency and phase must be finite",
            )?;
        }
        Ok(())
    }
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
    /// The torque that was actually applied over the last period (after the actuator limit).
    pub applied_torque_nm: Axes,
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
}

impl Simulator {
    pub fn new(config: &PlantConfig, initial: State4) -> Self {
        Self {
            truth: config.nominal.scaled(1.0 + config.uncertainty),
            disturbance: config.disturbance.clone(),
            max_step_s: config.integration_step_s,
            torque_limit_nm: config.torque_limit_nm.map(Axes::from),
            x: initial,
            t_s: 0.0,
            applied_nm: Axes::zeros(),
        }
    }

    pub fn state(&self) -> State4 {
        self.x
    }

    pub fn time_s(&self) -> f64 {
        self.t_s
    }

    /// The sensors at the current instant.
    pub fn measure(&self) -> Measurement {
        let (theta, theta_dot) = split(&self.x);
        let tau = self.applied_nm + self.disturbance.at(self.t_s);
        Measurement {
            t_s: self.t_s,
            theta_rad: theta,
            theta_dot_rad_s: theta_dot,
            theta_ddot_rad_s2: self.truth.acceleration(&theta, &theta_dot, &tau),
            applied_torque_nm: self.applied_nm,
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
    pub fn advance_to(&mut self, command_nm: &Axes, t_end_s: f64) {
        let tau = self.actuate(command_nm);
        self.applied_nm = tau;
        let span = t_end_s - self.t_s;
        if !(span > 0.0) {
            return;
        }
        let n = (span / self.max_step_s).ceil().max(1.0);
        let h = span / n;
        let t0 = self.t_s;
        for i in 0..n as u64 {
            let t = t0 + i as f64 * h;
            self.x = rk4(&self.truth, &self.disturbance, &tau, t, &self.x, h);
        }
        self.t_s = t_end_s;
    }
}

fn split(x: &State4) -> (Axes, Axes) {
    (Axes::new(x[0], x[1]), Axes::new(x[2], x[3]))
}

fn derivative(truth: &RigidBodyModel, dist: &Disturbance, tau: &Axes, t: f64, x: &State4) -> State4 {
    let (theta, theta_dot) = split(x);
    let a = truth.acceleration(&theta, &theta_dot, &(tau + dist.at(t)));
    State4::new(theta_dot[0], theta_dot[1], a[0], a[1])
}

fn rk4(truth: &RigidBodyModel, dist: &Disturbance, tau: &Axes, t: f64, x: &State4, h: f64) -> State4 {
    let k1 = derivative(truth, dist, tau, t, x);
    let k2 = derivative(truth, dist, tau, t + 0.5 * h, &(x + 0.5 * h * k1));
    let k3 = derivative(truth, dist, tau, t + 0.5 * h, &(x + 0.5 * h * k2));
    let k4 = derivative(truth, dist, tau, t + h, &(x + h * k3));
    x + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
}
