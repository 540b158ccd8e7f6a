//! Controller -> bridge: one telemetry sample per cycle.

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
#[type_name("apdl.Telemetry.v3")]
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
    pub _pad: u32,
}

/// Longest reply text, bytes.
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
