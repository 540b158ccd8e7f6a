//! A servo drive's own hold, for when no controller commands it (its quick stop): a PID on
//! the position where the hold began, on top of the drive's gravity compensation from the
//! nominal model. Not in the paper, which has no drive. Without the integral a PD as soft
//! as this leaves the model's error as a sag (1.3e-2 rad of pitch after a 2 s hang, which
//! a restarted controller then took over from); the integral takes it out.

use crate::plant::RigidBodyModel;
use crate::Axes;

/// Per unit inertia: the closed loop's poles at -20, -20 and -10 rad/s,
/// s^3 + KD s^2 + KP s + KI = (s + 20)^2 (s + 10).
const KP_PER_S2: f64 = 800.0;
const KD_PER_S: f64 = 50.0;
const KI_PER_S3: f64 = 4000.0;
/// The integral runs only this slow, so a stop from a slew does not wind it up.
const INTEGRATE_BELOW_RAD_S: f64 = 0.1;

#[derive(Debug, Clone, Copy, Default)]
pub struct Hold {
    at: Option<Axes>,
    integral: Axes,
}

impl Hold {
    /// The torque that holds the mechanism where the hold began (the first call), given its
    /// angles, rates and the drive's gravity compensation; `dt_s` since the last call.
    pub fn torque(&mut self, model: &RigidBodyModel, theta: &Axes, rate: &Axes, gravity_nm: &Axes, dt_s: f64) -> Axes {
        let at = *self.at.get_or_insert(*theta);
        let error = theta - at;
        if rate.amax() < INTEGRATE_BELOW_RAD_S && dt_s.is_finite() && dt_s > 0.0 {
            self.integral += error * dt_s;
        }
        gravity_nm - model.mass(theta) * (KP_PER_S2 * error + KD_PER_S * rate + KI_PER_S3 * self.integral)
    }

    /// Where the hold began, if it has.
    pub fn at(&self) -> Option<Axes> {
        self.at
    }

    /// Moves the hold's point of axis `i` (an axis under its controller holds where it is
    /// when its own stop begins).
    pub fn follow(&mut self, i: usize, theta: f64) {
        if let Some(at) = self.at.as_mut() {
            at[i] = theta;
            self.integral[i] = 0.0;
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

    /// The model's error as a constant torque: the PID's integral brings the axis back to
    /// where it began, where a PD would have sagged by d / (m KP).
    #[test]
    fn a_constant_model_error_leaves_no_sag() {
        let model = PlantConfig::default().nominal;
        let mut hold = Hold::default();
        let (mut theta, mut rate) = (Axes::new(0.0, 0.5), Axes::zeros());
        let dt = 1e-3;
        let error_nm = Axes::new(3.0, -5.0);
        let mut worst = 0.0f64;
        for _ in 0..3000 {
            let tau = hold.torque(&model, &theta, &rate, &Axes::zeros(), dt);
            let accel = model.mass(&theta).try_inverse().unwrap() * (tau + error_nm);
            rate += accel * dt;
            theta += rate * dt;
            worst = worst.max((theta - Axes::new(0.0, 0.5)).amax());
        }
        let sag = (theta - Axes::new(0.0, 0.5)).amax();
        assert!(sag < 1e-6, "sag {sag} rad after 3 s");
        assert!(worst < 1e-2, "the hold wandered {worst} rad");
    }
}
