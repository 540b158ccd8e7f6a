//! Pointing at a ship: the exact geometry against the direction-only approximation.

use apdl_core::plant::kinematics::Geometry;
use apdl_core::pointing::{JointLimits, PointingError, TargetTrack, aim, aim_direction_only, pointing_error_rad};
use nalgebra::Vector3;

#[test]
fn exact_aim_puts_the_beam_through_the_target() {
    let geo = Geometry::default();
    let mut worst_gap: f64 = 0.0;
    for (e, n, u) in [(2000.0, 0.0, 30.0), (-800.0, 1800.0, 15.0), (100.0, -1990.0, 60.0), (1414.0, 1414.0, -5.0)] {
        let t = Vector3::new(e, n, u);
        let exact = aim(&geo, &t);
        assert!(pointing_error_rad(&geo, &exact, &t) < 1e-12, "{t:?}");
        let approx = aim_direction_only(&t);
        let miss = pointing_error_rad(&geo, &approx, &t);
        worst_gap = worst_gap.max(miss);
    }
    // The outlet sits l2 = 0.4 m beside the azimuth axis: about 0.4 / 2000 rad at 2 km.
    println!("direction-only misses a ship at 2 km by up to {worst_gap:.3e} rad");
    assert!(worst_gap > 1.5e-4 && worst_gap < 2.5e-4, "{worst_gap}");
}

#[test]
fn moving_target_reference_has_consistent_derivatives() {
    let track = TargetTrack {
        geometry: Geometry::default(),
        t0_s: 1.0,
        position_m: Vector3::new(1500.0, 1300.0, 20.0),
        velocity_mps: Vector3::new(-4.0, 4.5, 0.0),
    };
    let h = 1e-4;
    for k in 0..20 {
        let t = 1.0 + 3.0 * k as f64;
        let r = track.sample(t);
        let (a, b) = (track.sample(t - h), track.sample(t + h));
        let d1 = (b.theta_rad - a.theta_rad) / (2.0 * h);
        assert!((d1 - r.theta_dot_rad_s).amax() < 1e-9, "{t}: {d1} vs {}", r.theta_dot_rad_s);
        let d2 = (b.theta_dot_rad_s - a.theta_dot_rad_s) / (2.0 * h);
        assert!((d2 - r.theta_ddot_rad_s2).amax() < 1e-8, "{t}");
        assert!(pointing_error_rad(&track.geometry, &r.theta_rad, &track.position_at(t)) < 1e-12);
    }
}

#[test]
fn bad_targets_are_refused_with_a_reason() {
    let limits = JointLimits::default();
    let make = |p: [f64; 3]| TargetTrack { geometry: Geometry::default(), t0_s: 0.0, position_m: Vector3::from(p), velocity_mps: Vector3::zeros() };
    assert!(matches!(make([5.0, 3.0, 1.0]).validate(&limits), Err(PointingError::TooNear(..))));
    assert!(matches!(make([100.0, 0.0, -500.0]).validate(&limits), Err(PointingError::Under(..))));
    assert!(matches!(make([f64::NAN, 0.0, 0.0]).validate(&limits), Err(PointingError::NotFinite("east_m"))));
    assert!(make([2000.0, 100.0, 10.0]).validate(&limits).is_ok());
    assert!(matches!(make([1e9, 0.0, 0.0]).validate(&limits), Err(PointingError::TooFar(..))));
    let fast = TargetTrack { velocity_mps: Vector3::new(0.0, 1e6, 0.0), ..make([2000.0, 100.0, 10.0]) };
    assert!(matches!(fast.validate(&limits), Err(PointingError::TooFast(..))), "{:?}", fast.validate(&limits));
    let err = limits.check(&apdl_core::Axes::new(0.0, 3.5)).unwrap_err().to_string();
    assert_eq!(err, "pitch 3.5 rad (200.535 deg) is outside the joint limits [-0.1, 3.2] rad");
    // A value next to its bound gets the digits that tell them apart.
    let err = limits.check(&apdl_core::Axes::new(3.1416, 0.5)).unwrap_err().to_string();
    assert_eq!(err, "azimuth 3.1416 rad (180 deg) is outside the joint limits [-3.14159, 3.14159] rad");
    let err = make([19.99, 0.0, 0.0]).validate(&limits).unwrap_err().to_string();
    assert!(err.starts_with("target is 19.9") && err.ends_with("nearer than the 20 m minimum"), "{err}");
    assert!(!err.contains("20 m away"), "{err}");
}
