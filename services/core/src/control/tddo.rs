//! Time-delay disturbance observer (4.37).

use crate::config::AccelerationSource;
use crate::plant::{Measurement, RigidBodyModel};
use crate::Axes;

/// The one-period memory of the TDDO.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Tddo {
    previous: Option<Measurement>,
    /// The last estimate, for the low-pass.
    last: Option<Axes>,
}

impl Tddo {
    /// d̂(t) = ẋ2(t - T_L) - f(t - T_L) - g(t - T_L) u(t - T_L) (4.37), T_L = one period.
    ///
    /// `u(t - T_L)` is the torque that was really applied over the last period (the
    /// measurement carries it), not the one commanded: they differ when the actuator clips.
    /// With [`AccelerationSource::Measured`], ẋ2 is the acceleration measured at the end of
    /// that period under that torque, with f and g at the same instant. With
    /// [`AccelerationSource::VelocityDifference`], ẋ2 is (θ̇_k - θ̇_{k-1}) / T, the mean
    /// acceleration over the period, with f and g at its start. Returns 0 until it has
    /// the history it needs.
    pub fn estimate(
        &mut self,
        model: &RigidBodyModel,
        source: AccelerationSource,
        now: &Measurement,
        period_s: f64,
    ) -> Axes {
        let estimate = match source {
            AccelerationSource::Measured => residual(model, now, &now.theta_ddot_rad_s2),
            AccelerationSource::VelocityDifference => self.previous.and_then(|prev| {
                let accel = (now.theta_dot_rad_s - prev.theta_dot_rad_s) / period_s;
                let at_start = Measurement { applied_torque_nm: now.applied_torque_nm, ..prev };
                residual(model, &at_start, &accel)
            }),
        };
        self.previous = Some(*now);
        estimate.unwrap_or_default()
    }

    /// (4.37) low-passed: d̂_k = (1 - λ) d̂_{k-1} + λ d̂(4.37). Departure from the paper
    /// for λ < 1: the raw estimate feeds the model's inertia error back with gain
    /// 1/α - 1 and is unstable for a plant lighter than half the model (time-delay
    /// control's condition); the low-pass widens that range (`control::stability`).
    pub fn estimate_smoothed(
        &mut self,
        model: &RigidBodyModel,
        source: AccelerationSource,
        now: &Measurement,
        period_s: f64,
        smoothing: f64,
    ) -> Axes {
        let raw = self.estimate(model, source, now, period_s);
        let out = match self.last {
            Some(last) if smoothing < 1.0 && self.previous.is_some() => last * (1.0 - smoothing) + raw * smoothing,
            _ => raw,
        };
        self.last = Some(out);
        out
    }

    pub fn reset(&mut self) {
        self.previous = None;
        self.last = None;
    }
}

/// ẋ2 - f(x) - g(x) u for the state and applied torque in `m`.
fn residual(model: &RigidBodyModel, m: &Measurement, accel: &Axes) -> Option<Axes> {
    let ss = model.state_space(&m.theta_rad, &m.theta_dot_rad_s)?;
    Some(accel - ss.drift - ss.gain * m.applied_torque_nm)
}
