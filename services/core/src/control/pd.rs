//! Computed-torque PD: the baseline most users would run.

use super::tddo::Tddo;
use super::{Controller, ControlOutput, GainSwapError, StepInput, Tracking, accept_gains, finish, rejected_output, tracking};
use crate::config::{ControllerKind, ControllerOptions, Gains, PdGains};
use crate::plant::RigidBodyModel;
use crate::Axes;

/// τ = M0 (θ̈_d - kd e2 - kp e1) + C0 θ̇ + G0. The baseline has no disturbance estimate;
/// the supervisor's holding law adds the TDDO's (4.37, 4.43).
#[derive(Debug, Clone)]
pub struct ComputedTorquePd {
    gains: PdGains,
    options: ControllerOptions,
    model: RigidBodyModel,
    /// The observer and its low-pass λ.
    tddo: Option<(Tddo, f64)>,
}

impl ComputedTorquePd {
    pub fn new(gains: PdGains, options: ControllerOptions, model: RigidBodyModel) -> Self {
        Self { gains, options, model, tddo: None }
    }

    /// With the TDDO's compensation u_TDDO = -M0 d̂ (4.43), d̂ low-passed by `smoothing`.
    pub fn with_tddo(self, smoothing: f64) -> Self {
        Self { tddo: Some((Tddo::default(), smoothing)), ..self }
    }
}

impl Controller for ComputedTorquePd {
    fn kind(&self) -> ControllerKind {
        ControllerKind::Pd
    }

    fn gains(&self) -> Gains {
        Gains::Pd(self.gains)
    }

    fn set_gains(&mut self, gains: &Gains) -> Result<(), GainSwapError> {
        accept_gains(self.kind(), gains)?;
        if let Gains::Pd(g) = gains {
            self.gains = *g;
        }
        Ok(())
    }

    fn preview(&self, gains: &Gains, input: &StepInput) -> Result<ControlOutput, GainSwapError> {
        let mut trial = self.clone();
        trial.set_gains(gains)?;
        Ok(trial.step(input))
    }

    fn step(&mut self, input: &StepInput) -> ControlOutput {
        let Some(Tracking { ss, e1, e2 }) = tracking(&self.model, input) else {
            return rejected_output();
        };
        let r = &input.reference;
        let kp = Axes::from(self.gains.kp);
        let kd = Axes::from(self.gains.kd);
        let feedback = -kd.component_mul(&e2) - kp.component_mul(&e1);
        let d_hat = match self.tddo.as_mut() {
            Some((t, smoothing)) => t.estimate_smoothed(&self.model, self.options.acceleration_source, &input.measurement, input.period_s, *smoothing), // (4.37)
            None => Axes::zeros(),
        };
        let out = ControlOutput {
            u_eq_nm: ss.mass * (r.theta_ddot_rad_s2 - ss.drift),
            u_tddo_nm: -(ss.mass * d_hat), // (4.43)
            u_re_nm: ss.mass * feedback,
            d_hat_rad_s2: d_hat,
            // The PD's error surface e2 + (kp/kd) e1, reported in the σ slot.
            sigma: e2 + kp.component_div(&kd).component_mul(&e1),
            e1_rad: e1,
            e2_rad_s: e2,
            ..ControlOutput::default()
        };
        finish(out, &self.options.torque_limit_nm)
    }

    fn reset(&mut self) {
        if let Some((t, _)) = self.tddo.as_mut() {
            t.reset();
        }
    }

    fn set_model(&mut self, model: &RigidBodyModel) {
        self.model = *model;
    }
}
