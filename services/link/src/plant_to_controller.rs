//! Plant -> controller: the measured state, once per period.

use apdl_core::plant::Rates;
use iceoryx2::prelude::*;

/// One sample of the sensors.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("apdl.PlantState.v6")]
#[repr(C)]
pub struct PlantState {
    /// Period number k, from 0.
    pub seq: u64,
    /// Plant time t_k = k T, s.
    pub plant_time_s: f64,
    /// Monotonic clock when the plant published this sample, ns (for latency).
    pub published_ns: u64,
    pub theta_rad: [f64; 2],
    pub theta_dot_rad_s: [f64; 2],
    /// Measured acceleration, when `has_acceleration` is 1.
    pub theta_ddot_rad_s2: [f64; 2],
    /// The torque really applied over the last period, N m.
    pub applied_torque_nm: [f64; 2],
    /// [`crate::faults`] bits.
    pub faults: u32,
    pub has_acceleration: u32,
    /// 1 when `theta_dot_rad_s` is measured; 0 for encoder angles only (then it is 0).
    pub has_velocity: u32,
    /// 1 once the drive is enabled (CiA 402 OPERATION ENABLED): the controller's torque
    /// acts. 0 while its brake holds and it waits for a controller to answer steadily.
    pub drive_enabled: u32,
    /// 1 when the plant is paced by the controller's answers (lockstep), not by the clock:
    /// then a silence is the plant waiting on its machine, never a stale state.
    pub lockstep: u32,
    /// CiA 402 error codes (0x603F) of the drives in fault, azimuth then pitch; 0: none.
    pub drive_error_codes: [u16; 2],
    /// Control period the plant runs at, s.
    pub period_s: f64,
    /// State-to-torque latency of the previous period, ns (0 if it was missed).
    pub last_latency_ns: u64,
    /// Deadline misses so far.
    pub deadline_misses: u64,
    /// This plant process's run: a new value each time one starts (its start on the
    /// monotonic clock, ns). A change is a restart, told, not inferred from `seq`.
    pub run: u64,
    /// A driver on a bus (EtherCAT): its exchanges, those without a good answer, its
    /// losses (`drive-lost`), and the latest good exchange's round trip, ns. All 0 for the simulator.
    pub bus: BusFigures,
}

/// A bus's figures as the plant's state and the controller's telemetry carry them.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[repr(C)]
pub struct BusFigures {
    pub exchanges: u64,
    pub failed: u64,
    pub losses: u64,
    pub round_trip_ns: u64,
}

impl PlantState {
    /// The core's view of this sample.
    pub fn measurement(&self) -> apdl_core::plant::Measurement {
        apdl_core::plant::Measurement {
            t_s: self.plant_time_s,
            theta_rad: self.theta_rad.into(),
            theta_dot_rad_s: self.theta_dot_rad_s.into(),
            theta_ddot_rad_s2: if self.has_acceleration != 0 { self.theta_ddot_rad_s2.into() } else { Default::default() },
            applied_torque_nm: self.applied_torque_nm.into(),
            // Angles only: the controller must estimate the rates itself.
            rates: if self.has_velocity != 0 { Rates::Measured } else { Rates::Absent },
        }
    }
}
