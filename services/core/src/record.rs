//! The per-step recording format shared by `apdl simulate --record` and the real-time loop.
//! Formatting only: writing it somewhere is the caller's business.

use std::fmt::Write;

use crate::closed_loop::LoopSample;

/// CSV header line (no newline).
pub const CSV_HEADER: &str = "t_s,theta_az_rad,theta_pitch_rad,theta_ref_az_rad,theta_ref_pitch_rad,\
e1_az_rad,e1_pitch_rad,e2_az_rad_s,e2_pitch_rad_s,sigma_az,sigma_pitch,\
torque_az_nm,torque_pitch_nm,d_hat_az_rad_s2,d_hat_pitch_rad_s2";

/// Appends one CSV line (with newline) for `s`, at `t_s`. Numbers are printed in Rust's
/// shortest round-trip form, so a reader gets back the exact f64.
pub fn csv_line(out: &mut String, t_s: f64, s: &LoopSample) {
    let m = &s.measurement;
    let o = &s.output;
    let values = [
        t_s,
        m.theta_rad[0],
        m.theta_rad[1],
        s.reference.theta_rad[0],
        s.reference.theta_rad[1],
        o.e1_rad[0],
        o.e1_rad[1],
        o.e2_rad_s[0],
        o.e2_rad_s[1],
        o.sigma[0],
        o.sigma[1],
        o.torque_nm[0],
        o.torque_nm[1],
        o.d_hat_rad_s2[0],
        o.d_hat_rad_s2[1],
    ];
    for (i, v) in values.iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        let _ = write!(out, "{v}");
    }
    out.push('\n');
}
