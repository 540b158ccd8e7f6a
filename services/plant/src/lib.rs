//! The plant side of the hard loop: `read -> publish state -> wait for torque -> write`,
//! once per period, with a watchdog that lets the drive hold the mechanism when the controller is
//! silent.

pub mod driver;
pub mod run;

pub use driver::{BusCounters, PlantDriver, SimulatedDriver};
pub use run::{PlantLoopConfig, PlantSummary, run};
