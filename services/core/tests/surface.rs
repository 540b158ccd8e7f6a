//! The sliding surface (4.1) and its derivative.

use apdl_core::control::surface::{gamma_saturated, sigma, sigma_dot};

/// dσ/dt from (4.26) against a central difference of σ(e1(t), e2(t)) along smooth paths,
/// including negative e1 (where a wrong sgn factor would show).
#[test]
fn sigma_derivative_matches_finite_difference() {
    let beta = 8.0;
    let paths: [(fn(f64) -> f64, fn(f64) -> f64, fn(f64) -> f64); 3] = [
        (|t| 0.5 * t.cos() + 0.7, |t| -0.5 * t.sin(), |t| -0.5 * t.cos()),
        (|t| -0.3 - 0.2 * t * t, |t| -0.4 * t, |_| -0.4),
        (|t| -1.5 * (-t).exp(), |t| 1.5 * (-t).exp(), |t| -1.5 * (-t).exp()),
    ];
    let h = 1e-6;
    for (e1, e2, e2_dot) in paths {
        for k in 0..20 {
            let t = 0.1 + 0.17 * k as f64;
            let numeric = (sigma(e1(t + h), e2(t + h), beta) - sigma(e1(t - h), e2(t - h), beta)) / (2.0 * h);
            let analytic = sigma_dot(e1(t), e2(t), e2_dot(t), beta);
            let scale = analytic.abs().max(1.0);
            assert!((numeric - analytic).abs() < 1e-5 * scale, "t={t}: numeric {numeric} vs (4.26) {analytic}");
        }
    }
}

#[test]
fn saturated_gamma_is_finite_at_the_singularity() {
    assert_eq!(gamma_saturated(0.0, 0.5, 8.0, 200.0), 200.0);
    assert_eq!(gamma_saturated(0.0, -0.5, 8.0, 200.0), -200.0);
    assert_eq!(gamma_saturated(0.0, 0.0, 8.0, 200.0), 0.0);
    assert_eq!(gamma_saturated(-0.0, 0.0, 8.0, 200.0), 0.0);
    // Away from the singularity it is Γ itself.
    let g = gamma_saturated(0.25, 0.1, 8.0, 200.0);
    assert!((g - 8.0 * 1.25f64.sqrt() * 0.1 / 0.5).abs() < 1e-12);
}
