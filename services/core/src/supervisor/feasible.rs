//! What each axis can always do within its torque limit: the acceleration left after the
//! worst gravity, Coriolis torque at the rate limits, the disturbance bound and the
//! coupling to the other axis, on the heaviest plant the station's inertia range allows,
//! keeping a share of the torque for the law's correction. Motion and stop limits are
//! checked against it, stops brake with up to it, and divergence is judged by it. Not in
//! the paper, which has no torque limit (Section 5 commands whatever the law asks).

use crate::plant::RigidBodyModel;
use crate::pointing::JointLimits;

/// Share of the torque limit a planned acceleration may use; the rest is the law's, for
/// the error and what the model misses.
pub const PLANNED_TORQUE_SHARE: f64 = 0.8;

/// Pitch angles sampled over the travel.
const SAMPLES: usize = 65;

/// Per-axis acceleration that is always available, rad/s² (infinite without a torque limit).
///
/// Axis i needs |M_ii| a_i + |M_ij| a_j + |G_i| + |(C θ̇)_i| + d_i of its torque (2.10) on the
/// plant α M0 with α the top of `inertia_ratio_range` (the model may be that much light);
/// the coupled pair is solved exactly ([`both_axes`]).
pub fn feasible_accel_rad_s2(
    model: &RigidBodyModel,
    torque_limit_nm: [f64; 2],
    limits: &JointLimits,
    max_rate_rad_s: [f64; 2],
    inertia_ratio_hi: f64,
    disturbance_bound_nm: [f64; 2],
) -> [f64; 2] {
    if torque_limit_nm.iter().any(|t| !t.is_finite()) {
        return [f64::INFINITY; 2];
    }
    let plant = model.scaled(inertia_ratio_hi.max(1.0));
    let mut worst = [f64::INFINITY; 2];
    let [lo, hi] = limits.pitch_rad;
    for k in 0..SAMPLES {
        let pitch = lo + (hi - lo) * k as f64 / (SAMPLES - 1) as f64;
        let theta = crate::Axes::new(0.0, pitch);
        let m = plant.mass(&theta);
        let g = plant.gravity(&theta);
        let mut coriolis = [0.0f64; 2];
        for (s0, s1) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
            let v = crate::Axes::new(s0 * max_rate_rad_s[0], s1 * max_rate_rad_s[1]);
            let cv = plant.coriolis(&theta, &v) * v;
            coriolis = [coriolis[0].max(cv[0].abs()), coriolis[1].max(cv[1].abs())];
        }
        let spare = [0, 1].map(|i| PLANNED_TORQUE_SHARE * torque_limit_nm[i] - g[i].abs() - coriolis[i] - disturbance_bound_nm[i]);
        let a = both_axes(m[(0, 0)], m[(0, 1)].abs(), m[(1, 1)], spare);
        worst = [worst[0].min(a[0]), worst[1].min(a[1])];
    }
    worst
}

/// The pair a >= 0 with m00 a0 + m01 a1 = s0 and m01 a0 + m11 a1 = s1 (M positive
/// definite); where that leaves one axis nothing, 0 for it and its own row for the other
/// (the coupling then is the first axis' trouble, already told by its 0).
fn both_axes(m00: f64, m01: f64, m11: f64, s: [f64; 2]) -> [f64; 2] {
    let det = m00 * m11 - m01 * m01;
    let a = [(s[0] * m11 - m01 * s[1]) / det, (m00 * s[1] - m01 * s[0]) / det];
    match (a[0] >= 0.0, a[1] >= 0.0) {
        (true, true) => a,
        (false, _) => [0.0, (s[1] / m11).max(0.0)],
        (_, false) => [(s[0] / m00).max(0.0), 0.0],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scanner_defaults_leave_room_for_the_default_motion() {
        let a = feasible_accel_rad_s2(&RigidBodyModel::paper(), crate::config::SCANNER_TORQUE_LIMIT_NM, &JointLimits::default(), [1.0; 2], 2.0, [2.5, 1.5]);
        // Azimuth: about 200 N m on 29 kg m²; pitch: about 96 - 36 N m of gravity on 4.1 kg m².
        assert!(a[0] > 5.0 && a[0] < 7.0, "{a:?}");
        assert!(a[1] > 10.0 && a[1] < 15.0, "{a:?}");
        // Holding at the feasible pair needs no more than the planned share of the limit.
        let plant = RigidBodyModel::paper().scaled(2.0);
        for pitch in [-0.1, 0.5, 1.5707963, 3.2] {
            let theta = crate::Axes::new(0.0, pitch);
            let tau = plant.mass(&theta).abs() * crate::Axes::new(a[0], a[1]) + plant.gravity(&theta).abs();
            assert!(tau[0] <= 0.8 * 250.0 && tau[1] <= 0.8 * 120.0, "{tau:?} at {pitch}");
        }
    }

    #[test]
    fn no_torque_limit_means_no_bound_and_a_weak_drive_means_none_left() {
        let j = JointLimits::default();
        assert_eq!(feasible_accel_rad_s2(&RigidBodyModel::paper(), [f64::INFINITY; 2], &j, [1.0; 2], 2.0, [0.0; 2]), [f64::INFINITY; 2]);
        // 30 N m cannot even hold the pitch's 36 N m of gravity at 2x.
        assert_eq!(feasible_accel_rad_s2(&RigidBodyModel::paper(), [250.0, 30.0], &j, [1.0; 2], 2.0, [0.0; 2])[1], 0.0);
    }
}
