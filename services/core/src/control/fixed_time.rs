//! RNFTTSM (4.41 to 4.44) and NFTTSM (4.19, 4.20, 4.23): one type, with or without TDDO.

use super::{Controller, ControlOutput, GainSwapError, StepInput, Tracking, accept_gains, finish, rejected_output, tracking};
use super::surface::{blend_parts, feasible_part, gamma_saturated, gamma_smoothed, reaching, reaching_capped, regular_term, root_band_rad, sigma, sigma_smoothed};
use super::tddo::Tddo;
use crate::config::{ControllerKind, ControllerOptions, FixedTimeGains, Gains};
use crate::plant::RigidBodyModel;
use crate::Axes;

/// The fixed-time terminal sliding mode controller of Section 4.
///
/// Symbols: β = `gains.beta`, k1, k2, m, n, p, q, h as named, δ̄ (RNFTTSM) or Ξ (NFTTSM)
/// = `gains.switching_gain`, f and g of (2.16) from `model` (the nominal M0, C0, G0, or M0
/// and C0 scaled by an identified inertia: [`Controller::set_model`]).
///
/// With `gains.literal` the law is the paper's. Otherwise (the default) it is the
/// sampled-time-safe law: the surface's root is smoothed below |e1| = ε
/// ([`super::surface::smoothed_root`]) and the reaching law's gain is capped at c/T
/// ([`reaching_capped`]); outside two thin bands around e1 = 0 and σ = 0 it is the
/// paper's law unchanged. Under a torque limit the surface is also kept within the
/// deceleration the torque gives ([`feasible_part`], [`blend_parts`]).
#[derive(Debug, Clone)]
pub struct FixedTimeSlidingMode {
    gains: FixedTimeGains,
    options: ControllerOptions,
    model: RigidBodyModel,
    /// Some for RNFTTSM, None for NFTTSM.
    tddo: Option<Tddo>,
}

impl FixedTimeSlidingMode {
    pub fn rnfttsm(gains: FixedTimeGains, options: ControllerOptions, model: RigidBodyModel) -> Self {
        Self { gains, options, model, tddo: Some(Tddo::default()) }
    }

    pub fn nfttsm(gains: FixedTimeGains, options: ControllerOptions, model: RigidBodyModel) -> Self {
        Self { gains, options, model, tddo: None }
    }
}

impl Controller for FixedTimeSlidingMode {
    fn kind(&self) -> ControllerKind {
        if self.tddo.is_some() { ControllerKind::Rnfttsm } else { ControllerKind::Nfttsm }
    }

    fn gains(&self) -> Gains {
        if self.tddo.is_some() { Gains::Rnfttsm(self.gains) } else { Gains::Nfttsm(self.gains) }
    }

    fn set_gains(&mut self, gains: &Gains) -> Result<(), GainSwapError> {
        accept_gains(self.kind(), gains)?;
        if let Some(g) = gains.fixed_time() {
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
            // The observer's history is no longer the last period's.
            if let Some(t) = self.tddo.as_mut() {
                t.reset();
            }
            return rejected_output();
        };
        let m = &input.measurement;
        let r = &input.reference;
        let g = &self.gains;
        let (f, m0) = (ss.drift, ss.mass); // f and g⁻¹ = M0 of (2.16)
        let p_over_q = g.p as f64 / g.q as f64;
        let m_over_n = g.m as f64 / g.n as f64;

        let mut s = Axes::zeros();
        let mut nominal = Axes::zeros();
        let mut robust = Axes::zeros();
        let cap = g.gain_cap / input.period_s; // c/T, 1/s
        for i in 0..2 {
            let gamma;
            if g.literal {
                s[i] = sigma(e1[i], e2[i], g.beta[i]); // (4.1)
                gamma = gamma_saturated(e1[i], e2[i], g.beta[i], g.h[i]); // (4.21)
            } else {
                let eps = root_band_rad(g.beta[i], input.period_s, g.gain_cap);
                s[i] = sigma_smoothed(e1[i], e2[i], g.beta[i], eps); // (4.1), smoothed root
                gamma = gamma_smoothed(e1[i], e2[i], g.beta[i], g.h[i], eps);
            }
            // Bracket of u_eq (4.20, 4.42). Erratum: -θ̈_d added; ė2 = ẋ2 - θ̈_d, and the
            // paper's u_eq omits it (PAPER-NOTES). A tracking controller needs it.
            nominal[i] = f[i] + regular_term(e1[i], e2[i], g.beta[i]) + gamma - r.theta_ddot_rad_s2[i];
            // Saturation-aware (departure): σ and u_eq follow the smaller of the surface (4.1)
            // and the time-optimal curve the torque can brake on, blended smoothly.
            if !g.literal
                && let Some((part, part_rate)) = self.options.feasible_accel_rad_s2.and_then(|a| feasible_part(e1[i], e2[i], a[i]))
            {
                let paper = s[i] - e2[i];
                let paper_rate = regular_term(e1[i], e2[i], g.beta[i]) + gamma;
                let (blended, rate) = blend_parts(paper, paper_rate, part, part_rate);
                s[i] = e2[i] + blended;
                nominal[i] = f[i] + rate - r.theta_ddot_rad_s2[i];
            }
            let reach = if g.literal {
                reaching(s[i], g.k1[i], g.k2[i], p_over_q, m_over_n, g.switching_gain[i]) // (4.22)
            } else {
                reaching_capped(s[i], g.k1[i], g.k2[i], p_over_q, m_over_n, g.switching_gain[i], cap)
            };
            // Bracket of u_re (4.23 with Ξ, 4.44 with δ̄).
            robust[i] = reach;
        }
        let d_hat = match self.tddo.as_mut() {
            Some(t) => t.estimate_smoothed(&self.model, self.options.acceleration_source, m, input.period_s, g.tddo_smoothing), // (4.37)
            None => Axes::zeros(),
        };
        let out = ControlOutput {
            u_eq_nm: -(m0 * nominal),  // (4.20), (4.42)
            u_tddo_nm: -(m0 * d_hat),  // (4.43)
            u_re_nm: -(m0 * robust),   // (4.23), (4.44)
            sigma: s,
            d_hat_rad_s2: d_hat,
            e1_rad: e1,
            e2_rad_s: e2,
            ..ControlOutput::default()
        };
        finish(out, &self.options.torque_limit_nm) // (4.19), (4.41)
    }

    fn reset(&mut self) {
        if let Some(t) = self.tddo.as_mut() {
            t.reset();
        }
    }

    fn set_model(&mut self, model: &RigidBodyModel) {
        self.model = *model;
    }
}
