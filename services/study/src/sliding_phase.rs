//! Figure 8: the sliding phase alone, ė1 = -2β sig^½(e1)(|e1| + 1)^{3/2} on σ = 0 (4.3).

use apdl_core::bounds::sliding_time_s;
use apdl_core::control::surface::sliding_velocity;
use serde::Serialize;

/// |e1| below which the sliding phase counts as over, rad (issue 2).
pub const ARRIVAL_RAD: f64 = 1e-6;
/// RK4 step, s.
const STEP_S: f64 = 1e-6;

/// One case of Figure 8.
#[derive(Debug, Clone, Serialize)]
pub struct SlidingCase {
    pub beta: [f64; 2],
    pub e1_0: [f64; 2],
    /// When |e1| first falls below 1e-6 rad, per axis.
    pub simulated_s: [f64; 2],
    /// Theorem 1 (4.16).
    pub analytic_s: [f64; 2],
    /// (t, e1) every 1 ms, for the figure.
    #[serde(skip)]
    pub trajectory: [Vec<(f64, f64)>; 2],
}

/// The paper's two cases: e1(0) = [3, -1] with β = diag(2, 4) and diag(5, 8).
pub fn paper_cases() -> Vec<SlidingCase> {
    [[2.0, 4.0], [5.0, 8.0]].into_iter().map(|beta| simulate(beta, [3.0, -1.0], 0.6)).collect()
}

/// Integrates each axis until `until_s`.
pub fn simulate(beta: [f64; 2], e1_0: [f64; 2], until_s: f64) -> SlidingCase {
    let mut simulated = [f64::NAN; 2];
    let mut trajectory: [Vec<(f64, f64)>; 2] = [Vec::new(), Vec::new()];
    let steps = (until_s / STEP_S).round() as u64;
    let every = (1e-3 / STEP_S).round() as u64;
    for axis in 0..2 {
        let b = beta[axis];
        let f = |e: f64| sliding_velocity(e, b);
        let mut e = e1_0[axis];
        for k in 0..steps {
            let t = k as f64 * STEP_S;
            if k % every == 0 {
                trajectory[axis].push((t, e));
            }
            let k1 = f(e);
            let k2 = f(e + 0.5 * STEP_S * k1);
            let k3 = f(e + 0.5 * STEP_S * k2);
            let k4 = f(e + STEP_S * k3);
            let next = e + STEP_S / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
            if simulated[axis].is_nan() && next.abs() < ARRIVAL_RAD {
                // Linear interpolation of the crossing within the step.
                let frac = (e.abs() - ARRIVAL_RAD) / (e.abs() - next.abs());
                simulated[axis] = t + frac * STEP_S;
            }
            e = next;
        }
    }
    SlidingCase {
        beta,
        e1_0,
        simulated_s: simulated,
        analytic_s: [sliding_time_s(beta[0], e1_0[0]), sliding_time_s(beta[1], e1_0[1])],
        trajectory,
    }
}
