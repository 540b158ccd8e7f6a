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

/// Half-width ε of the band around e1 = 0 where the sampled-time-safe surface departs
/// from the paper's: ε = (3βT/c)², so that the surface's gain on e1 stays within c/T.
#[inline]
pub fn root_band_rad(beta: f64, period_s: f64, gain_cap: f64) -> f64 {
    (3.0 * beta * period_s / gain_cap).powi(2)
}

/// sig^½(e1) of the surface, smoothed below |e1| = ε, and its slope.
///
/// Departure from the paper (the sampled-time-safe law). sig^½ has infinite slope at 0, so
/// near e1 = 0 the surface (4.1) asks for an infinitely stiff loop: Γ's gain on e2 is
/// β|e1|^-½(|e1|+1)^½. Under zero-order hold a loop ė = -κ e held for T maps e to
/// (1 - κT) e, a contraction only while κT < 2; the paper's law breaks it once |e1| <
/// (βT/2)² and chatters (README, Control). Inside |e1| < ε we take the quadratic that
/// meets √|e1| with the same value and slope at ε (so the surface and its derivative
/// stay continuous), (√ε/2)(3a/ε - a²/ε²). Its largest slope, 3/(2√ε) at 0, gives the
/// surface a gain 3β/√ε = c/T: the stiff loop's κT never exceeds c. On σ = 0 the sliding
/// phase is then the paper's (4.3) down to |e1| = ε, reached before Theorem 1's time, and
/// exponential inside at a rate between 2c/(3T) and c/T. As T → 0, ε → 0 and the paper's
/// law returns. This is the boundary-layer idea of Slotine and Sastry (Int. J. Control
/// 38, 1983) applied to the surface's root rather than to the switching term.
#[inline]
pub fn smoothed_root(e1: f64, eps: f64) -> (f64, f64) {
    let a = e1.abs();
    if a >= eps {
        if a == 0.0 {
            return (0.0, f64::INFINITY);
        }
        let r = a.sqrt();
        (r.copysign(e1), 0.5 / r)
    } else {
        let se = eps.sqrt();
        let u = a / eps;
        (0.5 * se * (3.0 * u - u * u) * crate::math::sgn(e1), 0.5 * (3.0 - 2.0 * u) / se)
    }
}

/// σ on the sampled-time-safe surface: e2 + 2β φ(e1)(|e1| + 1)^{3/2}, φ = [`smoothed_root`].
#[inline]
pub fn sigma_smoothed(e1: f64, e2: f64, beta: f64, eps: f64) -> f64 {
    let (phi, _) = smoothed_root(e1, eps);
    e2 + 2.0 * beta * phi * (e1.abs() + 1.0).powf(1.5)
}

/// The Γ term of the sampled-time-safe surface: 2β ψ'(e1) e2 less the paper's regular term
/// [`regular_term`], ψ = φ(e1)(|e1| + 1)^{3/2}, saturated at h as in (4.21). Equal to
/// [`gamma_saturated`] for |e1| >= ε.
#[inline]
pub fn gamma_smoothed(e1: f64, e2: f64, beta: f64, h: f64, eps: f64) -> f64 {
    let a = e1.abs();
    if a >= eps {
        return gamma_saturated(e1, e2, beta, h);
    }
    let (phi, slope) = smoothed_root(e1, eps);
    let total = 2.0 * beta * (slope * (a + 1.0).powf(1.5) + 1.5 * phi.abs() * (a + 1.0).sqrt()) * e2;
    sat(total - regular_term(e1, e2, beta), h)
}

/// The surface's e1 part where the torque bounds the deceleration, sgn(e1) √(2a|e1|), and
/// its time derivative √(a / (2|e1|)) e2; None without a positive `accel_rad_s2` or at e1 = 0.
///
/// Departure from the paper (saturation-aware surface). On σ = 0 the paper's surface (4.1)
/// brakes the error at 2β²(|e1| + 1)³ + 6β²|e1|(|e1| + 1)² (128 rad/s² at e1 = 0 for β = 8),
/// far beyond what a torque-limited scanner has (6 to 14 rad/s²): a large move reaches it
/// too fast to stop and overshoots. On σ = e2 + this part = 0 the error brakes at exactly
/// a = `accel_rad_s2`, the time-optimal curve. An error closing faster than that curve
/// allows takes the curve through itself, a = e2²/(2|e1|): the least deceleration that still
/// stops at the goal (the reaching law, far weaker, would cross the goal first). The law
/// blends it with the paper's part ([`blend_parts`]).
#[inline]
pub fn feasible_part(e1: f64, e2: f64, accel_rad_s2: f64) -> Option<(f64, f64)> {
    let a = e1.abs();
    if !(accel_rad_s2.is_finite() && accel_rad_s2 > 0.0) || a == 0.0 {
        return None;
    }
    let closing = e1 * e2 < 0.0;
    let accel = if closing { accel_rad_s2.max(e2 * e2 / (2.0 * a)) } else { accel_rad_s2 };
    Some(((2.0 * accel * a).sqrt().copysign(e1), (accel / (2.0 * a)).sqrt() * e2))
}

/// Order of the smooth minimum in [`blend_parts`].
pub const BLEND_ORDER: i32 = 4;

/// The smaller of the paper's part `p` and the feasible part `f` of the surface (same sign),
/// smoothly: s = sgn(p) (|p|⁻ⁿ + |f|⁻ⁿ)^(-1/n), n = [`BLEND_ORDER`], and its time derivative
/// from theirs, ṡ = (s/p)ⁿ⁺¹ ṗ + (s/f)ⁿ⁺¹ ḟ. A hard minimum would switch slopes where the
/// two meet and kick u_eq by M0 a (110 N m in azimuth). Near e1 = 0, |p| ≈ (c/T)|e1| is far
/// below |f| ≈ √(2a|e1|): s = p (1 + (p/f)ⁿ)^(-1/n) = p (1 - O(|e1|²)), so the law's gain at
/// the goal, and the sampled-loop analysis there (`control::stability`), are the paper's
/// smoothed law's. Far out, s → f: the error brakes at the feasible deceleration.
#[inline]
pub fn blend_parts(p: f64, p_rate: f64, f: f64, f_rate: f64) -> (f64, f64) {
    let (ap, af) = (p.abs(), f.abs());
    if ap == 0.0 || !(af > 0.0) {
        return (p, p_rate);
    }
    let n = f64::from(BLEND_ORDER);
    // Scaled by the smaller part, so nothing overflows for parts far apart.
    let small = ap.min(af);
    let (rp, rf) = (small / ap, small / af);
    let s = small * (rp.powi(BLEND_ORDER) + rf.powi(BLEND_ORDER)).powf(-1.0 / n);
    let (wp, wf) = ((s / ap).powi(BLEND_ORDER + 1), (s / af).powi(BLEND_ORDER + 1));
    (s.copysign(p), wp * p_rate + wf * f_rate)
}

/// The reaching law's right-hand side with its gain on σ capped at c/T:
/// sgn(σ) min(|k1 sig^{p/q}(σ) + k2 sig^{m/n}(σ) + K sgn(σ)|, (c/T)|σ|).
///
/// Departure from the paper (the sampled-time-safe law): the same argument as for
/// [`smoothed_root`]. The cap is a boundary layer of width K T / c on the sgn term and
/// linearises sig^{p/q} where its slope exceeds c/T; it is exactly the implicit
/// discretisation of σ̇ = -K sgn(σ) (Acary and Brogliato 2010) for K alone.
#[inline]
pub fn reaching_capped(sigma: f64, k1: f64, k2: f64, p_over_q: f64, m_over_n: f64, switching: f64, gain_cap_per_s: f64) -> f64 {
    let r = reaching(sigma, k1, k2, p_over_q, m_over_n, switching);
    let cap = gain_cap_per_s * sigma.abs();
    if r.abs() > cap { cap * sgn(sigma) } else { r }
}

/// Half-width of the band |σ| < σ_b where [`reaching_capped`] differs from the paper's
/// reaching law, found by bisection (the law's gain on σ falls monotonically in |σ| until
/// the sig^{m/n} term takes over; we search below that turn).
pub fn reaching_band(k1: f64, k2: f64, p_over_q: f64, m_over_n: f64, switching: f64, gain_cap_per_s: f64) -> f64 {
    let excess = |s: f64| reaching(s, k1, k2, p_over_q, m_over_n, switching) - gain_cap_per_s * s;
    let (mut lo, mut hi) = (0.0_f64, 1e-12_f64);
    // Grow hi until the cap no longer binds (or give up at 1e6: the cap binds everywhere).
    while excess(hi) > 0.0 {
        lo = hi;
        hi *= 2.0;
        if hi > 1e6 {
            return f64::INFINITY;
        }
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if excess(mid) > 0.0 { lo = mid } else { hi = mid }
    }
    hi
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
