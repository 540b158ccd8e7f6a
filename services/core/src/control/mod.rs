//! Controllers behind one trait. Each step is a pure function of (measurement, reference,
//! gains, the controller's own memory, period): no IO, clock, lock or allocation.

pub mod fixed_time;
pub mod pd;
pub mod sofntsm;
pub mod stability;
pub mod surface;
pub mod tddo;

use crate::config::{ControllerKind, ControllerOptions, Gains};
use crate::estimate::RateEstimator;
use crate::plant::{ActuatorState, Measurement, Rates, RigidBodyModel};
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
    /// What the law asked for before the torque limit, N m (u_eq + u_TDDO + u_re).
    pub demand_nm: Axes,
    /// [`flags`] bits.
    pub flags: u32,
    /// Per axis: the command sits on the torque limit.
    pub limited: [bool; 2],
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
    /// The output the next step would give with `gains` instead, memory untouched (for
    /// checking a gain set against the torque it demands now).
    fn preview(&self, gains: &Gains, input: &StepInput) -> Result<ControlOutput, GainSwapError>;
    /// One control step.
    fn step(&mut self, input: &StepInput) -> ControlOutput;
    /// Forget all memory (observer history, adapted gains).
    fn reset(&mut self);
    /// The model the law computes with from the next step on; memory is kept. Departure
    /// from the paper, whose f, g (2.16), TDDO (4.37) and laws use the nominal M0, C0: the
    /// supervisor puts in M0 and C0 scaled by the inertia it identified ([`crate::identify`]).
    fn set_model(&mut self, model: &RigidBodyModel);
}

/// Build the control law for `gains` after validating them and `options`, without a
/// rate estimator: it expects measured rates (the supervisor estimates them).
pub fn build_law(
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

/// Build the controller for `gains` after validating them and `options`. It estimates
/// θ̇ and θ̈ itself from any measurement that carries angles only.
pub fn build(
    gains: &Gains,
    options: &ControllerOptions,
    model: &RigidBodyModel,
) -> Result<Box<dyn Controller>, crate::config::ConfigError> {
    let law = build_law(gains, options, model)?;
    Ok(Box::new(Estimating { law, rates: RateStage::new(options, model) }))
}

/// Rate estimation in front of a law: measurements without rates (encoders) get θ̇ and θ̈
/// from the differentiator, which then runs on the torque that will act over each period:
/// the command itself for an ideal drive, else the drive's delayed and lagged torque
/// ([`ActuatorState`], from [`ControllerOptions::actuator`]).
#[derive(Debug, Clone, Copy)]
pub struct RateStage {
    rates: RateEstimator,
    model: RigidBodyModel,
    actuator: ActuatorState,
    /// The actuator model starts from the torque the plant reports.
    synced: bool,
}

impl RateStage {
    pub fn new(options: &ControllerOptions, model: &RigidBodyModel) -> Self {
        Self { rates: RateEstimator::new(&options.differentiator), model: *model, actuator: ActuatorState::new(options.actuator), synced: false }
    }

    /// `input` with its rates filled in where the measurement has none.
    pub fn fill(&mut self, input: &StepInput) -> StepInput {
        if !self.synced && math::all_finite(input.measurement.applied_torque_nm.as_slice()) {
            self.actuator.reset(&input.measurement.applied_torque_nm);
            self.synced = true;
        }
        if input.measurement.rates == Rates::Measured {
            return *input;
        }
        let theta = input.measurement.theta_rad;
        if !(math::all_finite(theta.as_slice()) && input.period_s.is_finite() && input.period_s > 0.0) {
            self.rates.reset();
            return *input;
        }
        let m = &input.measurement;
        let (rate, accel) = self.rates.estimate(&self.model, &theta, &m.applied_torque_nm, input.period_s);
        let mut estimated = *input;
        estimated.measurement.theta_dot_rad_s = rate;
        estimated.measurement.theta_ddot_rad_s2 = accel;
        if let Some(theta) = self.rates.filtered_angle() {
            estimated.measurement.theta_rad = theta;
        }
        estimated
    }

    /// After the law: `out.torque_nm` was commanded; advance the estimate over the coming
    /// period under the torque that will act then. `out.e1_rad` schedules the next L.
    pub fn propagate(&mut self, filled: &StepInput, out: &ControlOutput) {
        self.rates.set_tracking_error(&out.e1_rad);
        let torque_nm = &out.torque_nm;
        let acting = self.actuator.issue(torque_nm, filled.period_s).mean(filled.period_s);
        let m = &filled.measurement;
        if m.rates == Rates::Absent && math::all_finite(m.theta_dot_rad_s.as_slice()) {
            self.rates.propagate(&self.model, &m.theta_rad, &m.theta_dot_rad_s, &acting, filled.period_s);
        }
    }

    pub fn reset(&mut self) {
        self.rates.reset();
        self.synced = false;
    }

    /// The model the observer predicts with from now on.
    pub fn set_model(&mut self, model: &RigidBodyModel) {
        self.model = *model;
    }
}

/// A control law behind a [`RateStage`].
#[derive(Debug)]
pub struct Estimating {
    law: Box<dyn Controller>,
    rates: RateStage,
}

impl Controller for Estimating {
    fn kind(&self) -> ControllerKind {
        self.law.kind()
    }

    fn gains(&self) -> Gains {
        self.law.gains()
    }

    fn set_gains(&mut self, gains: &Gains) -> Result<(), GainSwapError> {
        self.law.set_gains(gains)
    }

    fn preview(&self, gains: &Gains, input: &StepInput) -> Result<ControlOutput, GainSwapError> {
        let filled = self.rates.clone().fill(input);
        self.law.preview(gains, &filled)
    }

    fn step(&mut self, input: &StepInput) -> ControlOutput {
        let filled = self.rates.fill(input);
        let out = self.law.step(&filled);
        self.rates.propagate(&filled, &out);
        out
    }

    fn reset(&mut self) {
        self.law.reset();
        self.rates.reset();
    }

    fn set_model(&mut self, model: &RigidBodyModel) {
        self.law.set_model(model);
        self.rates.set_model(model);
    }
}

/// Shared checks for `set_gains`.
pub(crate) fn accept_gains(running: ControllerKind, gains: &Gains) -> Result<(), GainSwapError> {
    if gains.kind() != running {
        return Err(GainSwapError::WrongController { running, given: gains.kind() });
    }
    gains.check()?;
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

/// Sum the parts within the torque limit. The reaching term gives way first: where
/// u_eq + u_TDDO + u_re would pass the limit, u_re is scaled down so the command sits on
/// it, and is reported scaled, so the parts still add up to the torque. Only where u_eq +
/// u_TDDO alone pass the limit is the sum clipped. A part that overflowed (huge errors)
/// still gives a finite torque: the limit in the direction the sum points, or zero.
pub(crate) fn finish(mut out: ControlOutput, limit_nm: &[f64; 2]) -> ControlOutput {
    let raw = out.u_eq_nm + out.u_tddo_nm + out.u_re_nm;
    out.demand_nm = raw;
    for i in 0..2 {
        let l = limit_nm[i];
        let v = raw[i];
        if v.abs() <= l {
            out.torque_nm[i] = v;
            continue;
        }
        out.flags |= flags::TORQUE_LIMITED;
        out.limited[i] = true;
        let base = out.u_eq_nm[i] + out.u_tddo_nm[i];
        out.torque_nm[i] = if v.is_nan() {
            -l * math::sgn(out.sigma[i]) // sgn(NaN) = 0
        } else {
            v.clamp(-l, l)
        };
        if base.is_finite() && base.abs() <= l && out.u_re_nm[i].is_finite() {
            out.u_re_nm[i] = out.torque_nm[i] - base;
        }
    }
    out
}

/// Whether axis `i` of `out` sits on its torque limit in the direction `push` (an
/// integrator's push, in acceleration; M0 is diagonally dominant, so signs carry over).
pub(crate) fn saturated_towards(out: &ControlOutput, i: usize, push: f64) -> bool {
    out.limited[i] && out.torque_nm[i] * push > 0.0
}
