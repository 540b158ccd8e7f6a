//! The sampled-time-safe law (README, Control): equal to the paper's outside its bands,
//! continuous everywhere, bounded gain inside.

use apdl_core::Axes;
use apdl_core::config::{ControllerOptions, FixedTimeGains, Gains};
use apdl_core::control::surface::{gamma_saturated, gamma_smoothed, reaching, reaching_capped, root_band_rad, sigma, sigma_smoothed, smoothed_root};
use apdl_core::control::{self, StepInput};
use apdl_core::plant::{Measurement, RigidBodyModel};
use apdl_core::reference::Reference;

const T: f64 = 1e-3;

#[test]
fn smoothed_root_meets_the_square_root_with_value_and_slope() {
    let eps = root_band_rad(8.0, T, 0.5);
    assert!((eps - 2.304e-3).abs() < 1e-9, "eps = {eps}");
    for sign in [1.0, -1.0] {
        let (inside, slope_in) = smoothed_root(sign * eps * (1.0 - 1e-12), eps);
        let (outside, slope_out) = smoothed_root(sign * eps, eps);
        assert!((inside - outside).abs() < 1e-9 && (inside - sign * eps.sqrt()).abs() < 1e-9);
        assert!((slope_in - slope_out).abs() < 1e-6 * slope_out);
    }
    // Largest slope at 0: the surface's gain 2β φ'(0) is exactly c/T.
    let (_, slope0) = smoothed_root(0.0, eps);
    assert!((2.0 * 8.0 * slope0 - 0.5 / T).abs() < 1e-9);
    // Odd.
    assert_eq!(smoothed_root(-1e-4, eps).0, -smoothed_root(1e-4, eps).0);
}

#[test]
fn outside_the_bands_the_law_is_the_papers() {
    let eps = root_band_rad(8.0, T, 0.5);
    for &(e1, e2) in &[(0.01, 0.3), (-0.2, 1.0), (1.0, -4.0), (-eps * 1.01, 0.02)] {
        assert_eq!(sigma_smoothed(e1, e2, 8.0, eps), sigma(e1, e2, 8.0));
        assert_eq!(gamma_smoothed(e1, e2, 8.0, 200.0, eps), gamma_saturated(e1, e2, 8.0, 200.0));
    }
    for s in [0.01, -0.5, 3.0] {
        assert_eq!(reaching_capped(s, 0.5, 1.0, 1.0 / 9.0, 5.0 / 3.0, 1.0, 0.5 / T), reaching(s, 0.5, 1.0, 1.0 / 9.0, 5.0 / 3.0, 1.0));
    }
    // Inside, the reaching law's gain never passes c/T.
    for s in [1e-6, -1e-5, 1e-4] {
        let r = reaching_capped(s, 0.5, 1.0, 1.0 / 9.0, 5.0 / 3.0, 1.0, 0.5 / T);
        assert!(r.abs() <= 0.5 / T * s.abs() * (1.0 + 1e-12) && r * s > 0.0);
    }
}

/// The smoothed surface's σ̇ = ė2 + 2βψ'(e1) e2 equals what the law cancels:
/// ė2 + regular term + its Γ, checked against a finite difference inside the band.
#[test]
fn smoothed_surface_derivative_matches_finite_difference() {
    use apdl_core::control::surface::regular_term;
    let beta = 8.0;
    let eps = root_band_rad(beta, T, 0.5);
    let h = 1e-9;
    for &e1 in &[-2e-3, -5e-4, -1e-6, 3e-7, 1e-4, 2.2e-3] {
        let e2 = 0.01;
        let numeric = (sigma_smoothed(e1 + h * e2, e2, beta, eps) - sigma_smoothed(e1 - h * e2, e2, beta, eps)) / (2.0 * h);
        let analytic = regular_term(e1, e2, beta) + gamma_smoothed(e1, e2, beta, 1e9, eps);
        assert!((numeric - analytic).abs() < 1e-5 * analytic.abs().max(1e-3), "e1 {e1}: {numeric} vs {analytic}");
    }
}

/// At e1 = 0 with e2 != 0 the paper's law jumps to ±h; ours stays proportional to e2.
#[test]
fn no_torque_kick_at_zero_error() {
    let model = RigidBodyModel::paper();
    let options = ControllerOptions { torque_limit_nm: [1e4; 2], ..Default::default() };
    let torque = |g: FixedTimeGains, e2: f64| {
        let mut c = control::build(&Gains::Rnfttsm(g), &options, &model).unwrap();
        let m = Measurement { theta_rad: Axes::new(0.3, 1.0), theta_dot_rad_s: Axes::new(e2, e2), ..Measurement::default() };
        let r = Reference::hold(Axes::new(0.3, 1.0));
        c.step(&StepInput { measurement: m, reference: r, period_s: T }).torque_nm
    };
    let literal = torque(FixedTimeGains::literal_rnfttsm(), 1e-4) - torque(FixedTimeGains::literal_rnfttsm(), -1e-4);
    let sampled = torque(FixedTimeGains::paper_rnfttsm(), 1e-4) - torque(FixedTimeGains::paper_rnfttsm(), -1e-4);
    assert!(literal[0].abs() > 1000.0, "literal jump {literal:?}");
    assert!(sampled[0].abs() < 5.0, "sampled jump {sampled:?}");
}

/// The saturation-aware part of the surface: on σ = e2 + part = 0 the error brakes at
/// exactly the feasible deceleration (constant, as on the time-optimal curve), and an error
/// closing faster than that takes the curve through itself, which still stops at the goal.
#[test]
fn the_feasible_part_brakes_at_the_feasible_deceleration_and_stops_at_the_goal() {
    use apdl_core::control::surface::feasible_part;
    let a: f64 = 6.35;
    // On the curve e2 = -√(2a e1) (the error closing), σ = 0 and ė2 = -rate = a: the same
    // deceleration at every distance, from half a radian to a micro-radian.
    for e1 in [0.5_f64, 0.1, 1e-2, 1e-3, 1e-4, 1e-6] {
        for sign in [1.0_f64, -1.0] {
            let e2 = -sign * (2.0 * a * e1).sqrt();
            let (part, rate) = feasible_part(sign * e1, e2, a).unwrap();
            assert!((e2 + part).abs() < 1e-12, "off the curve at e1 = {}", sign * e1);
            assert!((rate + sign * a).abs() < 1e-9, "deceleration {} at e1 = {}", -sign * rate, sign * e1);
        }
    }
    // Too fast for a: 5 rad/s with 0.45 rad to go needs 27.8 rad/s²; σ is 0 on that curve.
    let (part, rate) = feasible_part(-0.45, 5.0, a).unwrap();
    assert!((5.0 + part).abs() < 1e-12 && (rate - 5.0 * 5.0 / 0.9).abs() < 1e-9, "part {part}, rate {rate}");
    // Moving away from the goal: the curve at a (σ then asks to turn back).
    assert!((feasible_part(0.2, 0.3, a).unwrap().0 - (2.0 * a * 0.2_f64).sqrt()).abs() < 1e-12);
    // Nothing feasible, or at the goal: no part (the paper's surface stays).
    assert!(feasible_part(0.2, 0.0, 0.0).is_none() && feasible_part(0.0, 1.0, a).is_none() && feasible_part(0.1, 0.0, f64::INFINITY).is_none());
}

/// The blend of the paper's and the feasible part is smooth (its rate is the derivative of
/// its value along the motion, so u_eq has no step where the two parts meet), equals the
/// paper's part near the goal and the feasible part far from it.
#[test]
fn the_blended_surface_is_smooth_and_keeps_the_papers_gain_at_the_goal() {
    use apdl_core::control::surface::blend_parts;
    let (k, a, dt) = (150.0_f64, 6.35_f64, 1e-7);
    let parts = |e: f64| (k * e, (2.0 * a * e).sqrt());
    let mut e = 1e-6;
    while e < 0.5 {
        let e2 = -0.7 * (2.0 * a * e).sqrt();
        let (p, f) = parts(e);
        let (s, rate) = blend_parts(p, k * e2, f, (a / (2.0 * e)).sqrt() * e2);
        let (p1, f1) = parts(e + e2 * dt);
        let (s1, _) = blend_parts(p1, 0.0, f1, 0.0);
        let numeric = (s1 - s) / dt;
        assert!((numeric - rate).abs() <= 1e-4 * rate.abs() + 1e-9, "rate {rate} vs {numeric} at e1 = {e}");
        assert!(s <= p.min(f) && s > 0.8 * p.min(f), "blend {s} of {p} and {f} at e1 = {e}");
        e *= 1.3;
    }
    let near = blend_parts(k * 1e-6, 0.0, (2.0 * a * 1e-6).sqrt(), 0.0).0;
    assert!((near / (k * 1e-6) - 1.0).abs() < 1e-6, "at 1e-6 rad the blend is the paper's part: {near}");
    let far = blend_parts(k * 0.5, 0.0, (2.0 * a * 0.5).sqrt(), 0.0).0;
    assert!((far / (2.0 * a * 0.5).sqrt() - 1.0).abs() < 1e-4, "at 0.5 rad the blend is the feasible part: {far}");
    assert_eq!(blend_parts(-0.3, 2.0, -0.1, 1.0).0.signum(), -1.0);
}
