//! The controller side of the hard loop. Per cycle: read (commands, never blocking; the
//! state), update (the core's supervisor), write (replies, torque, telemetry). Nothing
//! here holds control or safety logic; that is `apdl-core`.

pub mod run;

pub use run::{ControllerError, ControllerLoopConfig, ControllerSummary, run, run_observed};
