//! What the loop drives. The simulator is the only implementation today; a hardware drive
//! takes its place behind the same trait.

use apdl_core::plant::{Measurement, PlantConfig, Simulator};
use apdl_core::{Axes, State4};

/// A two-axis plant, as ros2_control's hardware interface: read, then write.
pub trait PlantDriver {
    /// Sensors at the start of the period.
    fn read(&mut self) -> Measurement;
    /// Applies `torque_nm` until plant time `until_s` (the end of this period). A
    /// simulator integrates; a drive latches the command.
    fn write(&mut self, torque_nm: &Axes, until_s: f64);
    /// Whether `read` carries a measured acceleration.
    fn has_acceleration(&self) -> bool;
    /// Whether `read` carries a measured velocity (false for encoder angles only).
    fn has_velocity(&self) -> bool;
}

/// The core's simulator as a driver.
#[derive(Debug, Clone)]
pub struct SimulatedDriver {
    sim: Simulator,
    encoder_only: Option<apdl_core::plant::EncoderConfig>,
}

impl SimulatedDriver {
    /// With `config.encoder` set, it reads quantised angles only, as a real drive would.
    pub fn new(config: &PlantConfig, initial: State4) -> Self {
        Self { sim: Simulator::new(config, initial), encoder_only: config.encoder }
    }
}

impl PlantDriver for SimulatedDriver {
    fn read(&mut self) -> Measurement {
        self.sim.measure()
    }

    fn write(&mut self, torque_nm: &Axes, until_s: f64) {
        self.sim.advance_to(torque_nm, until_s);
    }

    fn has_acceleration(&self) -> bool {
        self.encoder_only.is_none()
    }

    fn has_velocity(&self) -> bool {
        self.encoder_only.is_none()
    }
}
