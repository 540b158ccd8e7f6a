//! Desired trajectories θ_d(t) with θ̇_d and θ̈_d (Assumption 1: known and bounded).

pub mod transition;

pub use transition::{MotionLimits, Transition, braking_rate, stopping_distance};

use serde::{Deserialize, Serialize};

use crate::Axes;

/// The reference at one instant.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Reference {
    pub theta_rad: Axes,
    pub theta_dot_rad_s: Axes,
    pub theta_ddot_rad_s2: Axes,
}

impl Reference {
    /// Hold still at `theta_rad`.
    pub fn hold(theta_rad: Axes) -> Self {
        Self { theta_rad, ..Self::default() }
    }

    /// Where this reference is `dt_s` later with its acceleration held.
    pub fn advanced(&self, dt_s: f64) -> Self {
        Self {
            theta_rad: self.theta_rad + self.theta_dot_rad_s * dt_s + 0.5 * self.theta_ddot_rad_s2 * dt_s * dt_s,
            theta_dot_rad_s: self.theta_dot_rad_s + self.theta_ddot_rad_s2 * dt_s,
            theta_ddot_rad_s2: self.theta_ddot_rad_s2,
        }
    }
}

/// A trajectory that can be sampled at any time.
pub trait Trajectory {
    fn sample(&self, t_s: f64) -> Reference;
}

/// θ_d = [1.45 - 1.4 e^-t + 0.6 e^-4t, 1.25 + e^-t - 0.5 e^-4t] (5.5).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PaperReference;

impl Trajectory for PaperReference {
    fn sample(&self, t_s: f64) -> Reference {
        let e1 = (-t_s).exp();
        let e4 = (-4.0 * t_s).exp();
        Reference {
            theta_rad: Axes::new(1.45 - 1.4 * e1 + 0.6 * e4, 1.25 + e1 - 0.5 * e4),
            theta_dot_rad_s: Axes::new(1.4 * e1 - 2.4 * e4, -e1 + 2.0 * e4),
            theta_ddot_rad_s2: Axes::new(-1.4 * e1 + 9.6 * e4, e1 - 8.0 * e4),
        }
    }
}

impl Trajectory for Reference {
    fn sample(&self, _t_s: f64) -> Reference {
        *self
    }
}
