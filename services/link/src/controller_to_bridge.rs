//! Controller -> bridge: one telemetry sample per cycle.

use apdl_core::closed_loop::LoopSample;
use apdl_core::control::ControlOutput;
use apdl_core::plant::Measurement;
use apdl_core::reference::Reference;
use apdl_core::refusal::RefusalCode;
use iceoryx2::prelude::*;

/// Percentiles of one loop statistic, microseconds.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
pub struct Percentiles {
    pub p50_us: f64,
    pub p99_us: f64,
    pub p999_us: f64,
    pub max_us: f64,
}

/// Everything the controller step returned for one cycle, plus loop statistics.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("apdl.Telemetry.v4")]
#[repr(C)]
pub struct Telemetry {
    /// The state's `seq`.
    pub seq: u64,
    /// Plant time of the state, s.
    pub t_s: f64,
    pub theta_rad: [f64; 2],
    pub theta_dot_rad_s: [f64; 2],
    pub theta_ref_rad: [f64; 2],
    pub theta_dot_ref_rad_s: [f64; 2],
    pub theta_ddot_ref_rad_s2: [f64; 2],
    pub e1_rad: [f64; 2],
    pub e2_rad_s: [f64; 2],
    pub sigma: [f64; 2],
    pub torque_nm: [f64; 2],
    pub u_eq_nm: [f64; 2],
    pub u_tddo_nm: [f64; 2],
    pub u_re_nm: [f64; 2],
    pub d_hat_rad_s2: [f64; 2],
    /// [`crate::faults`] bits, controller and plant together.
    pub faults: u32,
    /// [`crate::bridge_to_controller::Mode`] as u32.
    pub mode: u32,
    /// 1 rnfttsm, 2 nfttsm, 3 sofntsm, 4 pd (as in `GainsPayload`).
    pub controller: u32,
    /// Replies, gains reports and telemetry the controller could not send (counted, never
    /// the loop's end).
    pub send_failures: u32,
    /// Increments with every accepted gain set.
    pub gains_version: u64,
    /// Id of the last command applied.
    pub last_command_id: u64,
    pub commands_rejected: u64,
    /// Commands dropped unapplied because they waited past their deadline.
    pub commands_expired: u64,
    /// Cycles run, stale periods seen.
    pub cycles: u64,
    pub stale_periods: u64,
    /// This cycle's compute time (step only), ns.
    pub compute_ns: u64,
    /// The plant's state-to-torque latency of the previous period, ns.
    pub latency_ns: u64,
    /// The plant's deadline misses so far.
    pub deadline_misses: u64,
    /// Compute time percentiles over the run so far.
    pub compute: Percentiles,
    /// Monotonic clock when the controller published this sample, ns.
    pub published_ns: u64,
    /// Range of the tracked target, m; 0 when not tracking one.
    pub target_range_m: f64,
    /// The plant run (`PlantState::run`) this sample comes from: a change is a restart.
    pub plant_run: u64,
    /// 1 when no new state came: this sample repeats the last one, only to carry the
    /// faults (`stale-state`) and the mode.
    pub repeats_last: u32,
    /// The plant's `drive_error_codes`: the drives in fault and why.
    pub drive_error_codes: [u16; 2],
    /// The plant's bus, if it drives one (`PlantState::bus`).
    pub bus: crate::plant_to_controller::BusFigures,
}

/// Longest reply text, bytes.
impl Telemetry {
    /// One loop sample into its fields: the one mapping from the core's sample. The rate
    /// shown is the controller's view, e2 + θ̇_d (measured, or estimated from encoders).
    pub fn set_sample(&mut self, s: &LoopSample) {
        let (r, o) = (&s.reference, &s.output);
        self.seq = s.step;
        self.t_s = s.measurement.t_s;
        self.theta_rad = s.measurement.theta_rad.into();
        self.theta_dot_rad_s = (o.e2_rad_s + r.theta_dot_rad_s).into();
        self.theta_ref_rad = r.theta_rad.into();
        self.theta_dot_ref_rad_s = r.theta_dot_rad_s.into();
        self.theta_ddot_ref_rad_s2 = r.theta_ddot_rad_s2.into();
        self.e1_rad = o.e1_rad.into();
        self.e2_rad_s = o.e2_rad_s.into();
        self.sigma = o.sigma.into();
        self.torque_nm = o.torque_nm.into();
        self.u_eq_nm = o.u_eq_nm.into();
        self.u_tddo_nm = o.u_tddo_nm.into();
        self.u_re_nm = o.u_re_nm.into();
        self.d_hat_rad_s2 = o.d_hat_rad_s2.into();
        self.faults = s.faults;
    }

    /// The loop sample back (as `apdl up` records it): what [`Self::set_sample`] carries;
    /// the true angles are the measured ones.
    pub fn sample(&self) -> LoopSample {
        LoopSample {
            step: self.seq,
            measurement: Measurement { t_s: self.t_s, theta_rad: self.theta_rad.into(), theta_dot_rad_s: self.theta_dot_rad_s.into(), ..Measurement::default() },
            theta_true_rad: self.theta_rad.into(),
            reference: Reference { theta_rad: self.theta_ref_rad.into(), theta_dot_rad_s: self.theta_dot_ref_rad_s.into(), theta_ddot_rad_s2: self.theta_ddot_ref_rad_s2.into() },
            output: ControlOutput {
                torque_nm: self.torque_nm.into(),
                u_eq_nm: self.u_eq_nm.into(),
                u_tddo_nm: self.u_tddo_nm.into(),
                u_re_nm: self.u_re_nm.into(),
                sigma: self.sigma.into(),
                d_hat_rad_s2: self.d_hat_rad_s2.into(),
                e1_rad: self.e1_rad.into(),
                e2_rad_s: self.e2_rad_s.into(),
                ..ControlOutput::default()
            },
            faults: self.faults,
        }
    }
}

pub const REPLY_TEXT: usize = 384;

/// The controller's answer to one command: what it did, not what was queued.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("apdl.CommandReply.v2")]
#[repr(C)]
pub struct CommandReply {
    /// The command's id.
    pub id: u64,
    pub accepted: u32,
    /// The mode after the command, as u32.
    pub mode: u32,
    pub gains_version: u64,
    pub len: u32,
    /// [`RefusalCode`] as u32 (0 when accepted).
    pub refusal: u32,
    /// UTF-8: what happened, or why nothing did.
    pub text: [u8; REPLY_TEXT],
}

impl Default for CommandReply {
    fn default() -> Self {
        Self { id: 0, accepted: 0, mode: 0, gains_version: 0, len: 0, refusal: 0, text: [0; REPLY_TEXT] }
    }
}

/// Writes into a fixed buffer, cutting at a character boundary when full: no heap.
struct Fixed<'a> {
    buf: &'a mut [u8],
    len: usize,
}

impl std::fmt::Write for Fixed<'_> {
    fn write_str(&mut self, s: &str) -> std::fmt::Result {
        let room = self.buf.len() - self.len;
        let mut n = s.len().min(room);
        while !s.is_char_boundary(n) {
            n -= 1;
        }
        self.buf[self.len..self.len + n].copy_from_slice(&s.as_bytes()[..n]);
        self.len += n;
        Ok(())
    }
}

impl CommandReply {
    /// Accepted when `refused` is None.
    pub fn new(id: u64, refused: Option<RefusalCode>, mode: u32, gains_version: u64, text: std::fmt::Arguments<'_>) -> Self {
        let refusal = refused.map_or(0, |c| c as u32);
        let mut r = Self { id, accepted: u32::from(refused.is_none()), mode, gains_version, refusal, ..Self::default() };
        let mut w = Fixed { buf: &mut r.text, len: 0 };
        let _ = std::fmt::write(&mut w, text);
        r.len = w.len as u32;
        r
    }

    pub fn refusal(&self) -> Option<RefusalCode> {
        (self.accepted == 0).then(|| RefusalCode::from_u32(self.refusal))
    }

    pub fn text(&self) -> &str {
        let n = (self.len as usize).min(REPLY_TEXT);
        std::str::from_utf8(&self.text[..n]).unwrap_or("(reply text is not UTF-8)")
    }
}

/// The controller's active gain set, published at start and after every change. The
/// controller is its only keeper; the bridge answers `tune get` from this.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("apdl.ActiveGains.v1")]
#[repr(C)]
pub struct ActiveGains {
    pub version: u64,
    /// The mode, as u32.
    pub mode: u32,
    pub _pad: u32,
    pub gains: crate::bridge_to_controller::GainsPayload,
}

/// Picks the samples published at `telemetry_hz` out of the loop's, by plant time: the
/// first of each telemetry period on a grid fixed in plant time, so the controller (which
/// wakes the bridge for these only) and a bridge started at any time pick the same ones.
#[derive(Debug, Clone)]
pub struct Decimator {
    period_s: f64,
    last: Option<(u64, i64)>,
}

impl Decimator {
    pub fn new(telemetry_hz: f64) -> Self {
        Self { period_s: 1.0 / telemetry_hz, last: None }
    }

    /// Whether the sample at plant time `t_s` of plant run `run` is published.
    pub fn admit(&mut self, run: u64, t_s: f64) -> bool {
        // A restarted plant (a new run) counts time from 0 again. Before, a restart was
        // inferred from time stepping back more than 1 s, and a plant killed at 1.05 s
        // published nothing until its successor reached 1.05 s.
        let slot = (t_s / self.period_s + 1e-6).floor() as i64;
        if self.last.is_some_and(|(r, s)| r == run && slot == s) {
            return false;
        }
        self.last = Some((run, slot));
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use apdl_core::Axes;

    /// Every field a sample carries goes into telemetry and comes back unchanged.
    #[test]
    fn a_loop_sample_goes_through_telemetry_and_back() {
        let ax = |k: f64| Axes::new(k, -k - 0.5);
        let output = ControlOutput { torque_nm: ax(1.0), u_eq_nm: ax(2.0), u_tddo_nm: ax(3.0), u_re_nm: ax(4.0), sigma: ax(5.0), d_hat_rad_s2: ax(6.0), e1_rad: ax(7.0), e2_rad_s: ax(8.0), ..ControlOutput::default() };
        let reference = Reference { theta_rad: ax(9.0), theta_dot_rad_s: ax(10.0), theta_ddot_rad_s2: ax(11.0) };
        // The rate telemetry shows is e2 + θ̇_d, the controller's view.
        let measurement = Measurement { t_s: 12.5, theta_rad: ax(13.0), theta_dot_rad_s: output.e2_rad_s + reference.theta_dot_rad_s, ..Measurement::default() };
        let sample = LoopSample { step: 14, measurement, theta_true_rad: measurement.theta_rad, reference, output, faults: 0b1010 };
        let mut t = Telemetry::default();
        t.set_sample(&sample);
        assert_eq!(t.sample(), sample);
        assert_eq!((t.seq, t.t_s, t.e1_rad, t.faults), (14, 12.5, [7.0, -7.5], 0b1010));
    }

    fn admitted(d: &mut Decimator, run: u64, from_s: f64, to_s: f64) -> Vec<f64> {
        let n = ((to_s - from_s) * 1000.0).round() as usize;
        (0..=n).map(|i| from_s + i as f64 * 1e-3).filter(|&t| d.admit(run, t)).collect()
    }

    #[test]
    fn publishes_at_the_telemetry_rate() {
        let mut d = Decimator::new(100.0);
        let out = admitted(&mut d, 7, 0.0, 0.999);
        assert_eq!(out.len(), 100, "{out:?}");
        assert!(out.windows(2).all(|w| (w[1] - w[0] - 0.01).abs() < 1.5e-3));
    }

    /// The CI failure of 2026-12-16: a plant killed at 1.05 s, its successor's first
    /// sample at 0.07 s (a slow enable) was not taken for a restart.
    #[test]
    fn a_restarted_plant_is_published_from_its_first_sample() {
        let mut d = Decimator::new(100.0);
        admitted(&mut d, 7, 0.0, 1.05);
        let out = admitted(&mut d, 8, 0.07, 0.6);
        assert!((out[0] - 0.07).abs() < 1e-9, "{out:?}");
        assert!(out.len() >= 50, "{out:?}");
    }

    /// Two that start at different times pick the same samples from then on.
    #[test]
    fn the_grid_is_fixed_in_plant_time() {
        let (mut early, mut late) = (Decimator::new(100.0), Decimator::new(100.0));
        admitted(&mut early, 3, 0.0, 0.2347);
        let a = admitted(&mut early, 3, 0.2348, 0.6);
        let b = admitted(&mut late, 3, 0.2348, 0.6);
        assert_eq!(a[..], b[1..]);
        assert!((b[1] - 0.2408).abs() < 1e-9, "{b:?}");
    }
}
