//! The supervisor and the simulated plant sampled together: the supervisor reads the plant
//! at t_k = k T, its torque is held over [t_k, t_{k+1}) (zero-order hold).
//!
//! The real-time processes run the same two halves in two processes, the controller
//! process around the same [`Supervisor`]; in lockstep they reproduce this loop step for
//! step.

use crate::control::ControlOutput;
use crate::plant::{Measurement, Simulator};
use crate::reference::Reference;
use crate::supervisor::Supervisor;

/// One control period as seen by the loop.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopSample {
    pub step: u64,
    pub measurement: Measurement,
    /// The plant's true angles (equal to the measured ones without encoders), rad.
    pub theta_true_rad: crate::Axes,
    pub reference: Reference,
    pub output: ControlOutput,
    /// The supervisor's [`crate::faults`] bits.
    pub faults: u32,
}

/// Runs `steps` control periods from the plant's present time (0 for a new plant), handing
/// each sample to `sink`; a second call goes on where the first ended.
pub fn run(supervisor: &mut Supervisor, plant: &mut Simulator, steps: u64, mut sink: impl FnMut(&LoopSample)) {
    let period_s = supervisor.config().period_s;
    let first = (plant.time_s() / period_s).round() as u64;
    for k in first..first + steps {
        let theta_true_rad = plant.state().fixed_rows::<2>(0).into_owned();
        let measurement = plant.measure();
        let cycle = supervisor.cycle(&measurement);
        sink(&LoopSample { step: k, measurement, theta_true_rad, reference: cycle.reference, output: cycle.output, faults: cycle.faults });
        plant.advance_to(&cycle.output.torque_nm, (k + 1) as f64 * period_s);
    }
}
