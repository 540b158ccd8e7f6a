//! Controllers behind one trait. Each step is a pure function of (measurement, reference,
//! gains, the controller's own memory, period): no IO, clock, lock or allocation.

pub mod fixed_time;
pub mod pd;
pub mod sofntsm;
pub mod surface;
pub mod tddo;

use crate::config::{ControllerKind, ControllerOptions, Gains};
use crate::plant::{Measurement, RigidBodyModel};
use crate::reference::Reference;
use crate::{Axes, math};

pub use fixed_time::FixedTimeSlidingMode;
pub use pd::ComputedTorquePd;
pub use sofntsm::AdaptiveSofntsm;

/// Everything one step reads.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepInput {
    pub measurement: Measurement,
    pub reference: Reference,
    /// Control period T, s (also T_L of the TDDO, Remark 3).
    pub period_s: f64,
}

/// Bits of [`ControlOutput::flags`].
pub mod flags {
    /// A measured or reference value was not finite: the output is the zero torque.
    pub const NONFINITE_INPUT: u32 = 1 << 0;
    /// The command was clipped to the torque limit.
    pub const TORQUE_LIMITED: u32 = 1 << 1;
}

/// The torque and its parts, for the actuator and for telemetry.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ControlOutput {
    /// Commanded torque u, N m, finite and within the torque limit.
    pub torque_nm: Axes,
    /// Equivalent control u_eq (4.20, 4.42), N m.
    pub u_eq_nm: Axes,
    /// Disturbance compensation u_TDDO (4.43), N m.
    pub u_tddo_nm: Axes,
    /// Reaching/robust term u_re (4.23, 4.44), N m.
    pub u_re_nm: Axes,
    /// Sliding variable σ (4.1), or the controller's own surface.
    pub sigma: Axes,
    /// Estimated lumped disturbance d̂ (4.37), rad/s².
    pub d_hat_rad_s2: Axes,
    /// e1 = θ - θ_d, rad.
    pub e1_rad: Axes,
    /// e2 = θ̇ - θ̇_d, rad/s.
    pub e2_rad_s: Axes,
    /// [`flags`] bits.
    pub flags: u32,
}

/// A gain set was refused by a running controller.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum GainSwapError {
    #[error("gains are for `{given}` but the running controller is `{running}`")]
    WrongController { running: ControllerKind, given: ControllerKind },
    #[error("invalid gains: {0}")]
    Invalid(#[from] crate::config::ConfigError),
}

/// A tracking controller for the two-axis mechanism.
pub trait Controller: Send + std::fmt::Debug {
    fn kind(&self) -> ControllerKind;
    fn gains(&self) -> Gains;
    /// Validates `gains` and takes them from the next step on. Memory is kept, so the
    /// torque changes only as much as the new gains imply. On error nothing changes.
    fn set_gains(&mut self, gains: &Gains) -> Result<(), GainSwapError>;
    /// One control step.
    fn step(&mut self, input: &StepInput) -> ControlOutput;
    /// Forget all memory (observer history, adapted gains).
    fn reset(&mut self);
}

/// Build the controller for `gains` after validating them and `options`.
pub fn build(
    gains: &Gains,
    options: &ControllerOptions,
    model: &RigidBodyModel,
) -> Result<Box<dyn Controller>, crate::config::ConfigError> {
    gains.validate()?;
    options.validate()?;
    Ok(match gains {
        Gains::Rnfttsm(g) => Box::new(FixedTimeSlidingMode::rnfttsm(*g, *options, *model)),
        Gains::Nfttsm(g) => Box::new(FixedTimeSlidingMode::nfttsm(*g, *options, *model)),
        Gains::Sofntsm(g) => Box::new(AdaptiveSofntsm::new(*g, *options, *model)),
        Gains::Pd(g) => Box::new(ComputedTorquePd::new(*g, *options, *model)),
    })
}

/// Shared checks for `set_gains`.
pub(crate) fn accept_gains(running: ControllerKind, gains: &Gains) -> Result<(), GainSwapError> {
    if gains.kind() != running {
        return Err(GainSwapError::WrongController { running, given: gains.kind() });
    }
    gains.validate()?;
    Ok(())
}

/// True when every number the step reads is finite.
pub(crate) fn input_is_finite(input: &StepInput) -> bool {
    let m = &input.measurement;
    let r = &input.reference;
    math::all_finite(m.theta_rad.as_slice())
        && math::all_finite(m.theta_dot_rad_s.as_slice())
        && math::all_finite(m.theta_ddot_rad_s2.as_slice())
        && math::all_finite(m.applied_torque_nm.as_slice())
        && math::all_finite(r.theta_rad.as_slice())
        && math::all_finite(r.theta_dot_rad_s.as_slice())
        && math::all_finite(r.theta_ddot_rad_s2.as_slice())
        && input.period_s.is_finite()
        && input.period_s > 0.0
}

/// The model terms and tracking errors every controller starts from:
/// e1 = θ - θ_d, e2 = θ̇ - θ̇_d (Section 2.2). `None` for an input that cannot be trusted.
pub(crate) struct Tracking {
    pub ss: crate::plant::StateSpace,
    pub e1: Axes,
    pub e2: Axes,
}

pub(crate) fn tracking(model: &RigidBodyModel, input: &StepInput) -> Option<Tracking> {
    if !input_is_finite(input) {
        return None;
    }
    let m = &input.measurement;
    let r = &input.reference;
    let ss = model.state_space(&m.theta_rad, &m.theta_dot_rad_s)?;
    Some(Tracking { ss, e1: m.theta_rad - r.theta_rad, e2: m.theta_dot_rad_s - r.theta_dot_rad_s })
}

/// The output for an input that cannot be trusted: zero torque, flagged.
pub(crate) fn rejected_output() -> ControlOutput {
    ControlOutput { flags: flags::NONFINITE_INPUT, ..ControlOutput::default() }
}

/// Sum the parts and clip to the limit. A part that overflowed (huge errors) still gives a
/// finite torque: the limit in the direction the sum points, or zero if it has none.
pub(crate) fn finish(mut out: ControlOutput, limit_nm: &[f64; 2]) -> ControlOutput {
    let raw = out.u_eq_nm + out.u_tddo_nm + out.u_re_nm;
    for i in 0..2 {
        let l = limit_nm[i];
        let v = raw[i];
        out.torque_nm[i] = if v.is_nan() {
            -l * math::sgn(out.sigma[i]) // sgn(NaN) = 0
        } else {
            v.clamp(-l, l)
        };
        if !(v.abs() <= l) {
            out.flags |= flags::TORQUE_LIMITED;
        }
    }
    out
}
