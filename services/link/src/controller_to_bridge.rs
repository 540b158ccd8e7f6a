//! Controller -> bridge: one telemetry sample per cycle.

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
#[type_name("apdl.Telemetry.v1")]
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
    pub _pad: u32,
    /// Increments with every accepted gain set.
    pub gains_version: u64,
    /// Id of the last command applied.
    pub last_command_id: u64,
    pub commands_rejected: u64,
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
}
