//! Adaptive second-order fast nonsingular terminal sliding mode control (SOFNTSM).
//!
//! A RECONSTRUCTION. The paper compares against "adaptive SOFNTSM" of Yi and Zhai
//! (ISA Transactions 90, 2019, 41-51) without stating the law, and that text was not
//! available. This is the usual form of the family:
//!
//! * fast nonsingular terminal surface s = e1 + α sig^γ1(e1) + λ sig^γ2(e2), 1 < γ2 < 2,
//!   γ1 > γ2 (nonsingular: the equivalent control has |e2|^(2-γ2), never a negative power);
//! * equivalent control making ṡ = 0 for the controller's model (the nominal one, or its
//!   inertia identified):
//!   v_eq = -(λγ2)⁻¹ sig^(2-γ2)(e2) (1 + αγ1 |e1|^(γ1-1));
//! * second-order (super-twisting) reaching term, continuous in u:
//!   v_st = -k_P sig^½(s) + z, ż = -k_I sgn(s);
//! * adaptation of k_I: k̇_I = rate |s| while |s| exceeds a dead zone, capped at k_I,max.
//!
//! u = M0 (θ̈_d + v_eq + v_st) + C0 θ̇ + G0. -z is reported as the disturbance estimate:
//! the integral of the super-twisting term converges to -d.

use super::{Controller, ControlOutput, GainSwapError, StepInput, Tracking, accept_gains, finish, rejected_output, saturated_towards, tracking};
use crate::config::{ControllerKind, ControllerOptions, Gains, SofntsmGains};
use crate::math::{sgn, sig};
use crate::plant::RigidBodyModel;
use crate::Axes;

#[derive(Debug, Clone)]
pub struct AdaptiveSofntsm {
    gains: SofntsmGains,
    options: ControllerOptions,
    model: RigidBodyModel,
    /// Super-twisting integral state z, rad/s².
    z: Axes,
    /// Adapted integral gain k_I.
    k_integral: Axes,
}

impl AdaptiveSofntsm {
    pub fn new(gains: SofntsmGains, options: ControllerOptions, model: RigidBodyModel) -> Self {
        Self { gains, options, model, z: Axes::zeros(), k_integral: Axes::from(gains.k_integral_initial) }
    }
}

impl Controller for AdaptiveSofntsm {
    fn kind(&self) -> ControllerKind {
        ControllerKind::Sofntsm
    }

    fn gains(&self) -> Gains {
        Gains::Sofntsm(self.gains)
    }

    fn set_gains(&mut self, gains: &Gains) -> Result<(), GainSwapError> {
        accept_gains(self.kind(), gains)?;
        if let Gains::Sofntsm(g) = gains {
            self.gains = *g;
            // Keep the adapted gain, within the new limit, so the torque does not jump.
            for i in 0..2 {
                self.k_integral[i] = self.k_integral[i].min(g.k_integral_max[i]);
            }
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
        let g = &self.gains;
        let dt = input.period_s;
        let mut s = Axes::zeros();
        let mut v_eq = Axes::zeros();
        let mut v_st = Axes::zeros();
        for i in 0..2 {
            s[i] = e1[i] + g.alpha[i] * sig(e1[i], g.gamma1) + g.lambda[i] * sig(e2[i], g.gamma2);
            v_eq[i] = -sig(e2[i], 2.0 - g.gamma2) * (1.0 + g.alpha[i] * g.gamma1 * e1[i].abs().powf(g.gamma1 - 1.0))
                / (g.lambda[i] * g.gamma2);
            v_st[i] = -g.k_proportional[i] * sig(s[i], 0.5) + self.z[i];
        }
        let out = finish(
            ControlOutput {
                u_eq_nm: ss.mass * (r.theta_ddot_rad_s2 + v_eq - ss.drift),
                u_re_nm: ss.mass * v_st,
                sigma: s,
                d_hat_rad_s2: -self.z,
                e1_rad: e1,
                e2_rad_s: e2,
                ..ControlOutput::default()
            },
            &self.options.torque_limit_nm,
        );
        // Memory for the next step (forward Euler over one period). Anti-windup: while the
        // axis sits on its torque limit in the direction the integrator pushes, neither z
        // nor the adapted gain moves (conditional integration), so nothing runs away.
        for i in 0..2 {
            let push = -sgn(s[i]);
            if saturated_towards(&out, i, push) {
                continue;
            }
            if s[i].abs() > g.dead_zone_rad[i] {
                self.k_integral[i] = (self.k_integral[i] + g.adaptation_rate[i] * s[i].abs() * dt).min(g.k_integral_max[i]);
            }
            self.z[i] += push * self.k_integral[i] * dt;
        }
        out
    }

    fn reset(&mut self) {
        self.z = Axes::zeros();
        self.k_integral = Axes::from(self.gains.k_integral_initial);
    }

    fn set_model(&mut self, model: &RigidBodyModel) {
        self.model = *model;
    }
}
