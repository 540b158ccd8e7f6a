//! A servo drive's own hold, for when no controller commands it (its quick stop): a PID on
//! the position where the hold began, on top of the drive's gravity compensation from the
//! nominal model. Not in the paper, which has no drive. Without the integral a PD as soft
//! as this leaves the model's error as a sag (1.3e-2 rad of pitch after a 2 s hang, which
//! a restarted controller then took over from); the integral takes it out.

use crate::Axes;
use crate::plant::RigidBodyModel;

/// Per unit inertia: the closed loop's poles at -20, -20 and -10 rad/s,
/// s^3 + KD s^2 + KP s + KI = (s + 20)^2 (s + 10).
const KP_PER_S2: f64 = 800.0;
const KD_PER_S: f64 = 50.0;
const KI_PER_S3: f64 = 4000.0;
/// An axis's integral runs only while it moves this slowly and its torque is inside the
/// limits, so neither a stop from a slew nor a saturated hold winds it up.
const INTEGRATE_BELOW_RAD_S: f64 = 0.1;

#[derive(Debug, Clone, Copy, Default)]
pub struct Hold {
    at: Option<Axes>,
    integral: Axes,
}

impl Hold {
    /// The torque, within `limit_nm`, that holds the mechanism where the hold began (the
    /// first call), given its angles, rates and the drive's gravity compensation; `dt_s`
    /// since the last call.
    pub fn torque(&mut self, model: &RigidBodyModel, theta: &Axes, rate: &Axes, gravity_nm: &Axes, limit_nm: &Axes, dt_s: f64) -> Axes {
        let error = theta - self.anchor(theta);
        let tau = gravity_nm - model.mass(theta) * (KP_PER_S2 * error + KD_PER_S * rate + KI_PER_S3 * self.integral);
        let held = crate::math::clamp_finite(&tau, limit_nm);
        if dt_s.is_finite() && dt_s > 0.0 {
            for i in 0..2 {
                if rate[i].abs() < INTEGRATE_BELOW_RAD_S && held[i] == tau[i] {
                    self.integral[i] += error[i] * dt_s;
                }
            }
        }
        held
    }

    /// Where the hold began, `theta` if it begins now.
    pub fn anchor(&mut self, theta: &Axes) -> Axes {
        *self.at.get_or_insert(*theta)
    }

    /// Where the hold began, if it has.
    pub fn at(&self) -> Option<Axes> {
        self.at
    }

    /// Axis `i` is not under the hold (its controller drives it, or its brake holds it):
    /// its integral is cleared, and with `theta` its hold point moves there (an axis under
    /// its controller holds where it is when its own stop begins).
    pub fn leave(&mut self, i: usize, theta: Option<f64>) {
        self.integral[i] = 0.0;
        if let (Some(at), Some(theta)) = (self.at.as_mut(), theta) {
            at[i] = theta;
        }
    }

    /// A controller took over: the next hold begins afresh.
    pub fn release(&mut self) {
        *self = Self::default();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::PlantConfig;

    fn settle(error_nm: Axes, limit_nm: Axes) -> (Hold, Axes, f64) {
        let model = PlantConfig::default().nominal;
        let mut hold = Hold::default();
        let (mut theta, mut rate) = (Axes::new(0.0, 0.5), Axes::zeros());
        let dt = 1e-3;
        let mut worst = 0.0f64;
        for _ in 0..3000 {
            let tau = hold.torque(&model, &theta, &rate, &Axes::zeros(), &limit_nm, dt);
            let accel = model.mass(&theta).try_inverse().unwrap() * (tau + error_nm);
            rate += accel * dt;
            theta += rate * dt;
            worst = worst.max((theta - Axes::new(0.0, 0.5)).amax());
        }
        (hold, theta - Axes::new(0.0, 0.5), worst)
    }

    /// The model's error as a constant torque: the PID's integral brings the axis back to
    /// where it began, where a PD would have sagged by d / (m KP).
    #[test]
    fn a_constant_model_error_leaves_no_sag() {
        let (_, sag, worst) = settle(Axes::new(3.0, -5.0), Axes::new(1e3, 1e3));
        assert!(sag.amax() < 1e-6, "sag {sag} rad after 3 s");
        assert!(worst < 1e-2, "the hold wandered {worst} rad");
    }

    /// An error beyond the torque limit: the hold gives way, and its integral does not
    /// grow while it is saturated.
    #[test]
    fn a_saturated_hold_does_not_wind_up() {
        let (hold, sag, _) = settle(Axes::new(0.0, -5.0), Axes::new(1e3, 2.0));
        assert!(sag[1] < -0.1, "the pitch should give way: {sag}");
        assert!(hold.integral[1].abs() < 1e-3, "the integral wound up to {}", hold.integral[1]);
    }
}
