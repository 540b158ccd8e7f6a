//! The controller side of the hard loop. Per cycle: take commands (never blocking), wait
//! for the next state, step the core's controller, publish torque, publish telemetry.
//! Nothing here holds control math; that is `apdl-core`.

pub mod commands;
pub mod run;

pub use run::{ControllerLoopConfig, ControllerSummary, ReferenceSource, run, run_observed};
