//! The fixed-time terminal sliding surface (4.1) and its derivative, per axis.

use crate::math::{sat, sgn, sig};

/// σ = e2 + 2β sig^½(e1) (|e1| + 1)^{3/2} (4.1).
#[inline]
pub fn sigma(e1: f64, e2: f64, beta: f64) -> f64 {
    e2 - sliding_velocity(e1, beta)
}

/// e2 on σ = 0: ė1 = -2β sig^½(e1) (|e1| + 1)^{3/2} (4.3).
#[inline]
pub fn sliding_velocity(e1: f64, beta: f64) -> f64 {
    -2.0 * beta * sig(e1, 0.5) * (e1.abs() + 1.0).powf(1.5)
}

/// The regular part of dσ/dt - ė2: 4β |e1|^½ (|e1| + 1)^½ e2 (4.20, 4.26).
///
/// d/dt[sig^½(e1)] = ½ |e1|^-½ e2 carries no sign factor; the paper writes these terms
/// with its signed bracket, which would be wrong (PAPER-NOTES).
#[inline]
pub fn regular_term(e1: f64, e2: f64, beta: f64) -> f64 {
    let a = e1.abs();
    4.0 * beta * a.sqrt() * (a + 1.0).sqrt() * e2
}

/// Γ = β |e1|^-½ (|e1| + 1)^½ e2, singular at e1 = 0 (4.27). Unsaturated, for tests.
#[inline]
pub fn gamma(e1: f64, e2: f64, beta: f64) -> f64 {
    let a = e1.abs();
    beta * (a + 1.0).sqrt() * e2 / a.sqrt()
}

/// sat(Γ, h) (4.20, 4.21), computed without dividing by |e1|^½: where |Γ| >= h, which
/// includes e1 = 0 with e2 != 0, the result is h sgn(e2); at e1 = e2 = 0 it is 0.
#[inline]
pub fn gamma_saturated(e1: f64, e2: f64, beta: f64, h: f64) -> f64 {
    let a = e1.abs();
    let numerator = beta * (a + 1.0).sqrt() * e2;
    if numerator.abs() >= h * a.sqrt() { h * sgn(e2) } else { sat(numerator / a.sqrt(), h) }
}

/// dσ/dt = ė2 + 4β|e1|^½(|e1|+1)^½ e2 + β|e1|^-½(|e1|+1)^½ e2 (4.26), for e1 != 0.
#[inline]
pub fn sigma_dot(e1: f64, e2: f64, e2_dot: f64, beta: f64) -> f64 {
    e2_dot + regular_term(e1, e2, beta) + gamma(e1, e2, beta)
}

/// The fixed-time reaching law's right-hand side without its sign:
/// k1 sig^{p/q}(σ) + k2 sig^{m/n}(σ) + K sgn(σ) (4.22, 4.23, 4.44).
#[inline]
pub fn reaching(sigma: f64, k1: f64, k2: f64, p_over_q: f64, m_over_n: f64, switching: f64) -> f64 {
    k1 * sig(sigma, p_over_q) + k2 * sig(sigma, m_over_n) + switching * sgn(sigma)
}
