//! What flows between the processes through iceoryx2 shared memory.
//!
//! Payloads are `#[repr(C)]`, fixed size and self-contained (no heap, no pointers). Modules
//! are named by direction. Every service lives under `apdl/<unit>/`, so two stations on one
//! host never see each other.

pub mod bridge_to_controller;
pub mod controller_to_bridge;
pub mod controller_to_plant;
pub mod plant_to_controller;
pub mod services;

pub use services::{LinkError, Unit};

/// Fault bits shared by the state, the torque command and telemetry.
pub mod faults {
    /// Plant: no torque command for the configured number of periods; safe torque applied.
    pub const TORQUE_TIMEOUT: u32 = 1 << 0;
    /// Controller: no new state for the configured number of periods; safe torque commanded.
    pub const STALE_STATE: u32 = 1 << 1;
    /// Controller: the state carried a non-finite number.
    pub const BAD_STATE: u32 = 1 << 2;
    /// Plant: the matching torque did not arrive before the cycle's deadline.
    pub const DEADLINE_MISS: u32 = 1 << 3;
    /// Controller: emergency stop is active.
    pub const ESTOP: u32 = 1 << 4;
    /// Controller: the command was clipped to the torque limit.
    pub const TORQUE_LIMITED: u32 = 1 << 5;
    /// Plant: the plant stopped on purpose (its last message); silence after it is not stale.
    pub const PLANT_STOPPED: u32 = 1 << 6;

    /// Names of the bits set in `bits`.
    pub fn names(bits: u32) -> impl Iterator<Item = &'static str> {
        [
            (TORQUE_TIMEOUT, "torque-timeout"),
            (STALE_STATE, "stale-state"),
            (BAD_STATE, "bad-state"),
            (DEADLINE_MISS, "deadline-miss"),
            (ESTOP, "estop"),
            (TORQUE_LIMITED, "torque-limited"),
            (PLANT_STOPPED, "plant-stopped"),
        ]
        .into_iter()
        .filter(move |(b, _)| bits & b != 0)
        .map(|(_, n)| n)
    }
}
