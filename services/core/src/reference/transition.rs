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
    /// How fast the acceleration may change, rad/s³: the torque ramps, it never steps by M a.
    pub max_jerk_rad_s3: [f64; 2],
}

/// 200 rad/s³ ramps 2 rad/s² in 10 ms; the azimuth's torque then changes by at most
/// 17.4 kg m² x 0.2 rad/s² = 3.5 N m per 1 ms period.
pub const DEFAULT_MAX_JERK_RAD_S3: f64 = 200.0;

impl Default for MotionLimits {
    fn default() -> Self {
        Self { max_rate_rad_s: [1.0; 2], max_accel_rad_s2: [2.0; 2], max_jerk_rad_s3: [DEFAULT_MAX_JERK_RAD_S3; 2] }
    }
}

/// From rate `v`, braking at up to `a` with the deceleration ramped at `j` from zero, the
/// distance to rest: v²/2a + v a/2j (an S-curve; v a/2j is what the ramps add).
pub fn stopping_distance(v: f64, a: f64, j: f64) -> f64 {
    let v = v.abs();
    v * v / (2.0 * a) + v * a / (2.0 * j)
}

/// The fastest rate from which [`stopping_distance`] is at most `d`.
pub fn braking_rate(d: f64, a: f64, j: f64) -> f64 {
    let half = 0.5 * a / j;
    a * ((half * half + 2.0 * d.max(0.0) / a).sqrt() - half)
}

impl MotionLimits {
    pub fn validate(&self) -> Result<(), crate::config::ConfigError> {
        for (name, v) in [("max_rate_rad_s", self.max_rate_rad_s), ("max_accel_rad_s2", self.max_accel_rad_s2), ("max_jerk_rad_s3", self.max_jerk_rad_s3)] {
            for (i, x) in v.iter().enumerate() {
                if !(x.is_finite() && *x > 0.0) {
                    return Err(crate::config::ConfigError::at(name, i, "must be finite and > 0"));
                }
            }
        }
        Ok(())
    }
}

/// Share of the deceleration the travel's braking curve is planned with.
pub const GOVERNOR_SHARE: f64 = 0.8;

/// Time constant of the final, linear approach, s: below the braking curve's knee the
/// commanded rate is (goal - θ)/τ, which removes the bang-bang chatter at the goal.
const APPROACH_TAU_S: f64 = 0.05;

/// A reference that moves from where it is towards `goal` within the limits (rate,
/// acceleration and jerk together), and, given its travel, never faster towards an end
/// than it can stop before it: a governor on the rate, in the manner of ros2_control's
/// joint limiters, with the S-curve of [`stopping_distance`]. Within each period θ̈ is
/// constant and θ̇, θ are its exact integrals, so the three are consistent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    now: Reference,
    goal: Axes,
    /// Rate of a moving goal, fed forward.
    goal_rate: Axes,
    limits: MotionLimits,
    /// The last step wanted more than the rate limit (a goal moving faster than it).
    rate_limited: bool,
    /// [lo, hi] per axis the reference must always be able to stop inside.
    travel: Option<[[f64; 2]; 2]>,
}

impl Transition {
    /// Starts at `from` (position, rate and acceleration are kept: no step).
    pub fn new(from: Reference, goal: Axes, limits: MotionLimits) -> Self {
        Self { now: from, goal, goal_rate: Axes::zeros(), limits, rate_limited: false, travel: None }
    }

    /// Keeps the reference able to stop inside `travel` ([lo, hi] per axis).
    pub fn within(self, travel: [[f64; 2]; 2]) -> Self {
        Self { travel: Some(travel), ..self }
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

    /// The last step held the rate at its limit: the reference lags a goal moving faster.
    pub fn rate_limited(&self) -> bool {
        self.rate_limited
    }

    /// True once the reference rests at the goal (within 1e-9 rad and 1e-9 rad/s).
    pub fn arrived(&self) -> bool {
        (self.goal - self.now.theta_rad).amax() < 1e-9 && (self.now.theta_dot_rad_s - self.goal_rate).amax() < 1e-9
    }

    /// The reference at the start of the coming period of `dt_s` (θ̈ is the acceleration
    /// held over it), then advances by it.
    pub fn step(&mut self, dt_s: f64) -> Reference {
        let mut accel = Axes::zeros();
        self.rate_limited = false;
        for i in 0..2 {
            let (p, v, a0) = (self.now.theta_rad[i], self.now.theta_dot_rad_s[i], self.now.theta_ddot_rad_s2[i]);
            let (v_max, a_max, j_max) = (self.limits.max_rate_rad_s[i], self.limits.max_accel_rad_s2[i], self.limits.max_jerk_rad_s3[i]);
            let e = self.goal[i] - p;
            // The fastest rate from which the goal can still be reached braking along the
            // S-curve, made linear near the goal.
            let rate = v_max.min(braking_rate(e.abs(), a_max, j_max)).min(e.abs() / APPROACH_TAU_S);
            // A moving goal's rate is fed forward, but never beyond the rate limit.
            let mut want = self.goal_rate[i] + rate.copysign(e);
            self.rate_limited |= want.abs() > v_max * (1.0 + 1e-9);
            want = want.clamp(-v_max, v_max);
            if let Some(t) = self.travel {
                // Never faster towards an end than the reference can stop before it, on a
                // curve planned at GOVERNOR_SHARE of a_max (the rest catches up the lag of
                // the jerk-limited rate), linear near the end as near a goal.
                let cap = |room: f64| braking_rate(room, GOVERNOR_SHARE * a_max, j_max).min(room.max(0.0) / APPROACH_TAU_S);
                want = want.clamp(-cap(p - t[i][0]), cap(t[i][1] - p));
            }
            // To that rate with the acceleration back at zero when it is reached: the
            // largest a1 from which ramping down at j_max, in steps of dt, adds no more
            // than the rate still wanted (a1²/2j + 3/2 a1 dt <= |dv|); then the jerk limit.
            let dv = want - v;
            let a_cmd = (j_max * ((2.25 * dt_s * dt_s + 2.0 * dv.abs() / j_max).sqrt() - 1.5 * dt_s)).copysign(dv).clamp(-a_max, a_max);
            accel[i] = (a0 + (a_cmd - a0).clamp(-j_max * dt_s, j_max * dt_s)).clamp(-a_max, a_max);
        }
        let out = Reference { theta_ddot_rad_s2: accel, ..self.now };
        self.now.theta_rad += self.now.theta_dot_rad_s * dt_s + 0.5 * accel * dt_s * dt_s;
        self.now.theta_dot_rad_s += accel * dt_s;
        self.now.theta_ddot_rad_s2 = accel;
        out
    }
}
