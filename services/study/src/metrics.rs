//! Figures of merit of one run, per axis.

use serde::Serialize;

use crate::Run;

/// The per-run numbers of `summary.json`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RunMetrics {
    /// First time after which |e1| stays below the tolerance; `None` if it never does.
    pub settling_time_s: [Option<f64>; 2],
    pub rms_error_rad_after_4s: [f64; 2],
    pub max_abs_error_rad_after_4s: [f64; 2],
    /// Peak of e1 on the far side of zero from e1(0), between its first zero crossing and
    /// the settling time (steady-state chattering is not overshoot), rad.
    pub overshoot_rad: [f64; 2],
    pub max_abs_torque_nm: [f64; 2],
    /// Total variation of the torque divided by the duration, N m/s (a chattering measure).
    pub torque_variation_nm_per_s: [f64; 2],
    /// Largest |τ_k - τ_{k-1}| over 4 s to the end: the steady torque kick, N m.
    pub max_torque_step_nm_after_4s: [f64; 2],
}

/// Start of the steady-state window used by the `_after_4s` figures, s.
pub const STEADY_FROM_S: f64 = 4.0;

impl RunMetrics {
    pub fn of(run: &Run, tolerance_rad: f64) -> Self {
        let mut m = RunMetrics {
            settling_time_s: [None; 2],
            rms_error_rad_after_4s: [0.0; 2],
            max_abs_error_rad_after_4s: [0.0; 2],
            overshoot_rad: [0.0; 2],
            max_abs_torque_nm: [0.0; 2],
            torque_variation_nm_per_s: [0.0; 2],
            max_torque_step_nm_after_4s: [0.0; 2],
        };
        let n = run.samples.len();
        if n == 0 {
            return m;
        }
        let duration = n as f64 * run.period_s;
        for axis in 0..2 {
            // The true error: with encoders, what the controller sees is quantised.
            let e = |i: usize| run.samples[i].theta_true_rad[axis] - run.samples[i].reference.theta_rad[axis];
            let u = |i: usize| run.samples[i].output.torque_nm[axis];
            m.settling_time_s[axis] = match (0..n).rev().find(|&i| e(i).abs() >= tolerance_rad) {
                None => Some(0.0),
                Some(last) if last + 1 < n => Some((last + 1) as f64 * run.period_s),
                Some(_) => None,
            };
            let steady: Vec<f64> = (0..n).filter(|&i| run.time_s(&run.samples[i]) >= STEADY_FROM_S).map(e).collect();
            if !steady.is_empty() {
                m.rms_error_rad_after_4s[axis] = (steady.iter().map(|v| v * v).sum::<f64>() / steady.len() as f64).sqrt();
                m.max_abs_error_rad_after_4s[axis] = steady.iter().fold(0.0, |a, v| a.max(v.abs()));
            }
            let sign0 = e(0).signum();
            let settled_at = m.settling_time_s[axis].map_or(n, |t| ((t / run.period_s).round() as usize).min(n));
            if let Some(cross) = (0..settled_at).find(|&i| e(i) * sign0 <= 0.0) {
                m.overshoot_rad[axis] = (cross..settled_at).map(|i| -sign0 * e(i)).fold(0.0, f64::max);
            }
            m.max_abs_torque_nm[axis] = (0..n).map(|i| u(i).abs()).fold(0.0, f64::max);
            m.torque_variation_nm_per_s[axis] = (1..n).map(|i| (u(i) - u(i - 1)).abs()).sum::<f64>() / duration;
            m.max_torque_step_nm_after_4s[axis] = (1..n)
                .filter(|&i| run.time_s(&run.samples[i - 1]) >= STEADY_FROM_S)
                .map(|i| (u(i) - u(i - 1)).abs())
                .fold(0.0, f64::max);
        }
        m
    }
}
