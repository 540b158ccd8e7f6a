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

pub use services::{LinkError, LinkOpenError, LinkReceiveError, LinkSendError, LinkWaitError, Unit, UnitNameError};

/// Fault bits shared by the state, the torque command and telemetry.
pub use apdl_core::faults;
