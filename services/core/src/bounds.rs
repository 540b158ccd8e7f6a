//! Fixed-time settling bounds of Theorems 1 and 2.

use serde::Serialize;

use crate::config::FixedTimeGains;

/// Per-axis bounds, seconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SettlingBounds {
    /// T_r of the reaching phase (4.30), with each gain paired with its own exponent:
    /// T_r = n / ((m - n) k2) + q / ((q - p) k1). Lemma 1 as printed pairs them the other
    /// way round and asks p > q; the reaching law (4.22) needs p < q (PAPER-NOTES).
    pub reaching_s: [f64; 2],
    /// T_s = 1 / β of the sliding phase (4.18).
    pub sliding_s: [f64; 2],
    /// T_c = T_r + T_s (4.32).
    pub total_s: [f64; 2],
}

impl SettlingBounds {
    pub fn of(g: &FixedTimeGains) -> Self {
        let (m, n, p, q) = (g.m as f64, g.n as f64, g.p as f64, g.q as f64);
        let reaching = |axis: usize| n / ((m - n) * g.k2[axis]) + q / ((q - p) * g.k1[axis]);
        let r = [reaching(0), reaching(1)];
        let s = [1.0 / g.beta[0], 1.0 / g.beta[1]];
        Self { reaching_s: r, sliding_s: s, total_s: [r[0] + s[0], r[1] + s[1]] }
    }
}

/// Exact sliding-phase time of Theorem 1 (4.16): t_s = β⁻¹ |e1(0)|^½ (|e1(0)| + 1)^-½.
pub fn sliding_time_s(beta: f64, e1_0_rad: f64) -> f64 {
    let a = e1_0_rad.abs();
    (a / (a + 1.0)).sqrt() / beta
}

/// Where the sampled-time-safe law departs from the paper's, per axis (outside these
/// bands Theorems 1 and 2 hold unchanged).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct SampledBands {
    /// |e1| below which the surface's root is smoothed, rad: ε = (3βT/c)².
    pub root_band_rad: [f64; 2],
    /// |σ| below which the reaching law's gain is capped at c/T.
    pub reaching_band: [f64; 2],
    /// T/c: the time constant of the exponential convergence inside the bands, s.
    pub time_constant_s: f64,
}

impl SampledBands {
    pub fn of(g: &FixedTimeGains, period_s: f64) -> Self {
        use crate::control::surface::{reaching_band, root_band_rad};
        let cap = g.gain_cap / period_s;
        let (pq, mn) = (g.p as f64 / g.q as f64, g.m as f64 / g.n as f64);
        let band = |i: usize| reaching_band(g.k1[i], g.k2[i], pq, mn, g.switching_gain[i], cap);
        Self {
            root_band_rad: [root_band_rad(g.beta[0], period_s, g.gain_cap), root_band_rad(g.beta[1], period_s, g.gain_cap)],
            reaching_band: [band(0), band(1)],
            time_constant_s: period_s / g.gain_cap,
        }
    }
}
