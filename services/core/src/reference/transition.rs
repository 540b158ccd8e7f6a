//! Rate- and acceleration-limited motion to a new setpoint, so that a new command never
//! steps the reference. Not in the paper, which tracks a given smooth θ_d (Assumption 1);
//! this is how a setpoint becomes such a θ_d.

use serde::{Deserialize, Serialize};

use super::Reference;
use crate::Axes;

/// Per-axis limits of a transition.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotionLimits {
    pub max_rate_rad_s: [f64; 2],
    pub max_accel_rad_s2: [f64; 2],
}

impl Default for MotionLimits {
    fn default() -> Self {
        Self { max_rate_rad_s: [1.0; 2], max_accel_rad_s2: [2.0; 2] }
    }
}

impl MotionLimits {
    pub fn validate(&self) -> Result<(), crate::config::ConfigError> {
        for (name, v) in [("max_rate_rad_s", self.max_rate_rad_s), ("max_accel_rad_s2", self.max_accel_rad_s2)] {
            for (i, x) in v.iter().enumerate() {
                if !(x.is_finite() && *x > 0.0) {
                    return Err(crate::config::ConfigError::at(name, i, "must be finite and > 0"));
                }
            }
        }
        Ok(())
    }
}

/// Time constant of the final, linear approach, s: below the braking curve's knee the
/// commanded rate is (goal - θ)/τ, which removes the bang-bang chatter at the goal.
const APPROACH_TAU_S: f64 = 0.05;

/// A reference that moves from where it is towards `goal` within the limits. Within each
/// period θ̈ is constant and θ̇, θ are its exact integrals, so the three are consistent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    now: Reference,
    goal: Axes,
    /// Rate of a moving goal, fed forward.
    goal_rate: Axes,
    limits: MotionLimits,
}

impl Transition {
    /// Starts at `from` (position, rate and acceleration are kept: no step).
    pub fn new(from: Reference, goal: Axes, limits: MotionLimits) -> Self {
        Self { now: from, goal, goal_rate: Axes::zeros(), limits }
    }

    /// Holds still at `at`.
    pub fn at_rest(at: Axes, limits: MotionLimits) -> Self {
        Self::new(Reference::hold(at), at, limits)
    }

    /// Moves the goal; the reference itself does not jump.
    pub fn set_goal(&mut self, goal: Axes) {
        self.goal = goal;
        self.goal_rate = Axes::zeros();
    }

    /// A goal moving at `rate` (a tracked target): its rate is fed forward.
    pub fn set_moving_goal(&mut self, goal: Axes, rate: Axes) {
        self.goal = goal;
        self.goal_rate = rate;
    }

    /// Where the reference is now.
    pub fn now(&self) -> Reference {
        self.now
    }

    pub fn goal(&self) -> Axes {
        self.goal
    }

    /// True once the reference rests at the goal (within 1e-9 rad and 1e-9 rad/s).
    pub fn arrived(&self) -> bool {
        (self.goal - self.now.theta_rad).amax() < 1e-9 && (self.now.theta_dot_rad_s - self.goal_rate).amax() < 1e-9
    }

    /// The reference at the start of the coming period of `dt_s` (θ̈ is the acceleration
    /// held over it), then advances by it.
    pub fn step(&mut self, dt_s: f64) -> Reference {
        let mut accel = Axes::zeros();
        for i in 0..2 {
            let (p, v) = (self.now.theta_rad[i], self.now.theta_dot_rad_s[i]);
            let (v_max, a_max) = (self.limits.max_rate_rad_s[i], self.limits.max_accel_rad_s2[i]);
            let e = self.goal[i] - p;
            // The fastest rate from which the goal can still be reached braking at a_max,
            // made linear near the goal.
            let rate = v_max.min((2.0 * a_max * e.abs()).sqrt()).min(e.abs() / APPROACH_TAU_S);
            accel[i] = ((self.goal_rate[i] + rate.copysign(e) - v) / dt_s).clamp(-a_max, a_max);
        }
        let out = Reference { theta_ddot_rad_s2: accel, ..self.now };
        self.now.theta_rad += self.now.theta_dot_rad_s * dt_s + 0.5 * accel * dt_s * dt_s;
        self.now.theta_dot_rad_s += accel * dt_s;
        self.now.theta_ddot_rad_s2 = accel;
        out
    }
}
