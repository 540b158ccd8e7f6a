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
