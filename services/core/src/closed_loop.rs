//! Controller and simulated plant sampled together: the controller reads the plant at
//! t_k = k T, its torque is held over [t_k, t_{k+1}) (zero-order hold).
//!
//! The real-time processes run the same two halves in two processes; in lockstep they
//! reproduce this loop step for step.

use crate::control::{ControlOutput, Controller, StepInput};
use crate::plant::{Measurement, Simulator};
use crate::reference::{Reference, Trajectory};

/// One control period as seen by the loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopSample {
    pub step: u64,
    pub measurement: Measurement,
    /// The plant's true angles (equal to the measured ones without encoders), rad.
    pub theta_true_rad: crate::Axes,
    pub reference: Reference,
    pub output: ControlOutput,
}

/// Runs `steps` control periods of `period_s`, handing each sample to `sink`.
pub fn run(
    controller: &mut dyn Controller,
    plant: &mut Simulator,
    trajectory: &dyn Trajectory,
    period_s: f64,
    steps: u64,
    mut sink: impl FnMut(&LoopSample),
) {
    for k in 0..steps {
        let theta_true_rad = plant.state().fixed_rows::<2>(0).into_owned();
        let measurement = plant.measure();
        let reference = trajectory.sample(k as f64 * period_s);
        let output = controller.step(&StepInput { measurement, reference, period_s });
        sink(&LoopSample { step: k, measurement, theta_true_rad, reference, output });
        plant.advance_to(&output.torque_nm, (k + 1) as f64 * period_s);
    }
}
