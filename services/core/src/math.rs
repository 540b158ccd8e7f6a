//! Signed powers and saturation used throughout Section 4.

use crate::Axes;

/// sig^a(x) = |x|^a sgn(x) (Section 3.1, the bracket `⌈x⌋^a`). With odd integers p, q the
/// paper's `x^(p/q)` is the real odd root, which is the same function.
#[inline]
pub fn sig(x: f64, a: f64) -> f64 {
    if x == 0.0 { 0.0 } else { x.abs().powf(a).copysign(x) }
}

/// sgn(x) with sgn(0) = 0.
#[inline]
pub fn sgn(x: f64) -> f64 {
    if x > 0.0 {
        1.0
    } else if x < 0.0 {
        -1.0
    } else {
        0.0
    }
}

/// sat(x, y) of (4.21): x inside (-y, y), y sgn(x) outside.
#[inline]
pub fn sat(x: f64, y: f64) -> f64 {
    if x.abs() < y { x } else { y * sgn(x) }
}

/// Element-wise sig^a.
#[inline]
pub fn sig_axes(x: &Axes, a: f64) -> Axes {
    x.map(|v| sig(v, a))
}

/// True when every element is finite.
#[inline]
pub fn all_finite(x: &[f64]) -> bool {
    x.iter().all(|v| v.is_finite())
}

/// Clamp each element to `[-limit, limit]`; a non-finite element becomes 0.
#[inline]
pub fn clamp_finite(x: &Axes, limit: &Axes) -> Axes {
    Axes::new(clamp1(x[0], limit[0]), clamp1(x[1], limit[1]))
}

#[inline]
fn clamp1(x: f64, limit: f64) -> f64 {
    if x.is_nan() { 0.0 } else { x.clamp(-limit, limit) }
}
