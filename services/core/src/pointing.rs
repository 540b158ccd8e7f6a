//! Pointing the beam at a target: the joint angles for which the beam, leaving the outlet
//! (origin of frame 2) along x2, passes through a point given in frame 0.
//!
//! Frame 0 is the station's local east-north-up frame: x east, y north, z up, origin at
//! the azimuth axis on the mount (O0 of Figure 3). θ1 = 0 points east, θ2 = 0 horizontal.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::numbers::{apart, num};

use crate::Axes;
use crate::plant::kinematics::{Geometry, pointing_direction};
use crate::reference::Reference;

/// Joint limits, rad.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointLimits {
    pub azimuth_rad: [f64; 2],
    pub pitch_rad: [f64; 2],
    /// Targets nearer than this are refused, m.
    pub min_range_m: f64,
}

impl Default for JointLimits {
    /// Full turn in azimuth; pitch from just below the horizon over the top.
    fn default() -> Self {
        Self { azimuth_rad: [-std::f64::consts::PI, std::f64::consts::PI], pitch_rad: [-0.1, 3.2], min_range_m: 20.0 }
    }
}

/// Why angles or a target cannot be commanded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PointingError {
    #[error("{0}: must be a finite number")]
    NotFinite(&'static str),
    #[error("{}", Outside("azimuth", *.0, *.1, *.2))]
    AzimuthOutOfRange(f64, f64, f64),
    #[error("{}", Outside("pitch", *.0, *.1, *.2))]
    PitchOutOfRange(f64, f64, f64),
    #[error("{}", TooNear(*.0, *.1))]
    TooNear(f64, f64),
    #[error("{}", Under(*.0, *.1))]
    Under(f64, f64),
    #[error("target is {} m away, beyond the {} m a plume lidar can reach (a typo?)", num(*.0), num(*.1))]
    TooFar(f64, f64),
    #[error("target moves at {} m/s, faster than any ship ({} m/s at most; a typo?)", num(*.0), num(*.1))]
    TooFast(f64, f64),
}

/// Farthest target accepted, m: the lidar sees plumes a few kilometres away.
pub const MAX_RANGE_M: f64 = 50_000.0;
/// Fastest target accepted, m/s (about 290 knots: far beyond any ship, short of a typo).
pub const MAX_SPEED_MPS: f64 = 150.0;

// The texts, written without the heap (the supervisor formats them on the loop thread).
struct Outside(&'static str, f64, f64, f64);
struct TooNear(f64, f64);
struct Under(f64, f64);

impl std::fmt::Display for Outside {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (x, [lo, hi]) = apart(self.1, [self.2, self.3]);
        write!(f, "{} {x} rad ({} deg) is outside the joint limits [{lo}, {hi}] rad", self.0, num(self.1.to_degrees()))
    }
}

impl std::fmt::Display for TooNear {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (range, [min]) = apart(self.0, [self.1]);
        write!(f, "target is {range} m away, nearer than the {min} m minimum")
    }
}

impl std::fmt::Display for Under {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (e, [l]) = apart(self.0, [self.1]);
        write!(f, "target is under the station: elevation {e} rad ({} deg) is below the pitch limit {l} rad", num(self.0.to_degrees()))
    }
}

impl JointLimits {
    pub fn check(&self, theta: &Axes) -> Result<(), PointingError> {
        let (a, p) = (theta[0], theta[1]);
        if !a.is_finite() {
            return Err(PointingError::NotFinite("azimuth_rad"));
        }
        if !p.is_finite() {
            return Err(PointingError::NotFinite("pitch_rad"));
        }
        let [alo, ahi] = self.azimuth_rad;
        let [plo, phi] = self.pitch_rad;
        if a < alo || a > ahi {
            return Err(PointingError::AzimuthOutOfRange(a, alo, ahi));
        }
        if p < plo || p > phi {
            return Err(PointingError::PitchOutOfRange(p, plo, phi));
        }
        Ok(())
    }
}

/// Azimuth and elevation of a direction (θ2 in [-π/2, π/2]).
pub fn angles_of(direction: &Vector3<f64>) -> Axes {
    Axes::new(direction[1].atan2(direction[0]), direction[2].atan2(direction[0].hypot(direction[1])))
}

/// Angles from the direction to the target alone (no outlet offsets).
pub fn aim_direction_only(target_m: &Vector3<f64>) -> Axes {
    angles_of(target_m)
}

/// Exact angles: solves (T - p(θ)) ∥ x2(θ), with p the outlet position of (2.2), by fixed
/// point iteration θ ← angles(T - p(θ)). The offsets are metres and the target is
/// kilometres away, so each iteration gains about three digits; eight are plenty.
pub fn aim(geometry: &Geometry, target_m: &Vector3<f64>) -> Axes {
    let mut theta = angles_of(target_m);
    for _ in 0..8 {
        let next = angles_of(&(target_m - geometry.outlet_position(&theta)));
        let done = (next - theta).amax() < 1e-15;
        theta = next;
        if done {
            break;
        }
    }
    theta
}

/// Angle between the beam at `theta` and the line from the outlet to the target, rad.
pub fn pointing_error_rad(geometry: &Geometry, theta: &Axes, target_m: &Vector3<f64>) -> f64 {
    let to_target = (target_m - geometry.outlet_position(theta)).normalize();
    let d = pointing_direction(theta);
    // atan2 of |sin| and cos keeps full precision near zero, where acos does not.
    d.cross(&to_target).norm().atan2(d.dot(&to_target))
}

/// A target moving at constant velocity in frame 0: T(t) = T0 + V (t - t0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetTrack {
    pub geometry: Geometry,
    pub t0_s: f64,
    pub position_m: Vector3<f64>,
    pub velocity_mps: Vector3<f64>,
}

/// Step of the central differences for the reference's derivatives, s.
const DIFF_STEP_S: f64 = 1e-3;

impl TargetTrack {
    /// Checks the target now and where it will be (range, pitch limits).
    pub fn validate(&self, limits: &JointLimits) -> Result<(), PointingError> {
        let names = ["east_m", "north_m", "up_m", "east_mps", "north_mps", "up_mps"];
        for (i, v) in self.position_m.iter().chain(self.velocity_mps.iter()).enumerate() {
            if !v.is_finite() {
                return Err(PointingError::NotFinite(names[i]));
            }
        }
        let range = self.position_m.norm();
        if range < limits.min_range_m {
            return Err(PointingError::TooNear(range, limits.min_range_m));
        }
        if range > MAX_RANGE_M {
            return Err(PointingError::TooFar(range, MAX_RANGE_M));
        }
        let speed = self.velocity_mps.norm();
        if speed > MAX_SPEED_MPS {
            return Err(PointingError::TooFast(speed, MAX_SPEED_MPS));
        }
        let theta = aim(&self.geometry, &self.position_m);
        if theta[1] < limits.pitch_rad[0] {
            return Err(PointingError::Under(theta[1], limits.pitch_rad[0]));
        }
        limits.check(&theta)
    }

    pub fn position_at(&self, t_s: f64) -> Vector3<f64> {
        self.position_m + self.velocity_mps * (t_s - self.t0_s)
    }

    /// θ_d(t) with θ̇_d, θ̈_d by central differences of the exact pointing (error O(h²),
    /// about 1e-12 rad/s for a ship at 2 km).
    pub fn sample(&self, t_s: f64) -> Reference {
        let at = |t: f64| aim(&self.geometry, &self.position_at(t));
        let h = DIFF_STEP_S;
        let (a, b, c) = (at(t_s - h), at(t_s), at(t_s + h));
        // Azimuth may wrap at ±π between samples: difference on the circle.
        let wrap = |d: f64| (d + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
        let d1 = Axes::new(wrap(c[0] - a[0]), c[1] - a[1]) / (2.0 * h);
        let d2 = Axes::new(wrap(c[0] - b[0]) - wrap(b[0] - a[0]), c[1] - 2.0 * b[1] + a[1]) / (h * h);
        Reference { theta_rad: b, theta_dot_rad_s: d1, theta_ddot_rad_s2: d2 }
    }
}
