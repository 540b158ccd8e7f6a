//! The scanning mechanism as a plant: dynamics, kinematics, disturbance and simulation.

pub mod actuator;
pub mod disturbance;
pub mod hold;
pub mod kinematics;
pub mod model;
pub mod newton_euler;
pub mod simulator;

pub use actuator::{ActuatorConfig, ActuatorState, FrictionConfig, TorqueSpan};
pub use disturbance::{Disturbance, Sinusoid};
pub use hold::Hold;
pub use model::{RigidBodyModel, StateSpace};
pub use simulator::{EncoderConfig, Measurement, PlantConfig, Rates, SCANNER_END_STOPS_RAD, Simulator};
