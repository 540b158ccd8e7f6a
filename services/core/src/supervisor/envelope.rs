//! The envelope a gain set must lie in before a running station takes it: the paper's
//! conditions and the sampled-time condition. The torque a set would demand at the
//! current state is checked by the supervisor, which knows that state.

use crate::config::{FixedTimeGains, Gains, PdGains};
use crate::control::stability::{self, LinearLaw, LoopModel, MAX_SPECTRAL_RADIUS};
use crate::numbers::num;
use crate::plant::ActuatorConfig;

/// What a gain set is checked against: the loop it will run in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopContext {
    pub period_s: f64,
    pub actuator: ActuatorConfig,
    /// True over model inertia the gains must be stable for, [lo, hi].
    pub inertia_ratio_range: [f64; 2],
    /// The paper's law as printed (`literal = true`) may run.
    pub allow_literal_law: bool,
}

impl LoopContext {
    /// The paper's loop: period `period_s`, an ideal drive, the study's 1.2x inertia.
    pub fn ideal(period_s: f64) -> Self {
        Self {
            period_s,
            actuator: ActuatorConfig::default(),
            inertia_ratio_range: [1.2, 1.2],
            allow_literal_law: true,
        }
    }
}

/// Default range of true over model inertia a station's gains must hold for: the
/// mechanism's inertia known to within -40 % .. +100 % (a payload change, a wrong CAD
/// figure), covering the study's 1.2 and the real-loop issue's 0.7 .. 1.5.
pub const DEFAULT_INERTIA_RATIO_RANGE: [f64; 2] = [0.6, 2.0];

/// Largest band (3βT/c)² of the smoothed root, rad, that the envelope allows. Above it
/// the sampled law departs from (4.1) over a large part of the operating range; at 1 kHz
/// and c = 0.5 it bounds β by about 37 (the paper's β = 8 gives 2.3e-3 rad).
pub const MAX_ROOT_BAND_RAD: f64 = 0.05;

/// PD: largest kd T and kp T² (the discrete computed-torque loop e'' = -kp e - kd e' is
/// a contraction well inside these; the paper's PD has 0.04 and 4e-4 at 1 kHz).
pub const MAX_PD_KD_T: f64 = 0.5;
pub const MAX_PD_KP_T2: f64 = 0.1;

/// Why a gain set lies outside the envelope. No heap: it is built on the loop thread.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum EnvelopeError {
    #[error(
        "h[{axis}] = {} is at or below 2 beta^2 = {}: Remark 1 (the saturation of (4.21)) fails for every e1 != 0",
        num(*.h),
        num(*.bound)
    )]
    Remark1 { axis: usize, h: f64, bound: f64 },
    #[error(
        "beta[{axis}] = {}: at T = {} s the sampled law departs from (4.1) within |e1| < {} rad, beyond the {} rad allowed; beta must be <= {}",
        num(*.beta),
        num(*.period_s),
        num(*.band_rad),
        num(*.max_rad),
        num(*.beta_max)
    )]
    SampledBeta { axis: usize, beta: f64, period_s: f64, band_rad: f64, max_rad: f64, beta_max: f64 },
    #[error("kd[{axis}] = {}: kd T = {} exceeds {max} at T = {} s (the sampled loop rings or diverges)", num(*.kd), num(*.product), num(*.period_s))]
    PdDamping { axis: usize, kd: f64, product: f64, max: f64, period_s: f64 },
    #[error("kp[{axis}] = {}: kp T^2 = {} exceeds {max} at T = {} s (the sampled loop rings or diverges)", num(*.kp), num(*.product), num(*.period_s))]
    PdStiffness { axis: usize, kp: f64, product: f64, max: f64, period_s: f64 },
    #[error(
        "literal = true: the paper's law as printed chatters on a sampled loop (kN m torque steps at 1 kHz, README: Control); a station runs it only with supervision.allow_literal_law = true"
    )]
    Literal,
    #[error(
        "axis {axis}: the sampled loop would be unstable: spectral radius {} > {} at true/model inertia {} (range [{}, {}]) with a delay of {delay_periods} periods and a torque lag of {} s; lower gain_cap (or kp, kd), or tddo_smoothing",
        num(*.radius),
        MAX_SPECTRAL_RADIUS,
        num(*.ratio),
        num(*.lo),
        num(*.hi),
        num(*.lag_s)
    )]
    Unstable { axis: usize, radius: f64, ratio: f64, lo: f64, hi: f64, delay_periods: u32, lag_s: f64 },
}

/// Largest β of the sampled-time condition for period `period_s` and gain cap `c`.
pub fn beta_max(period_s: f64, gain_cap: f64) -> f64 {
    gain_cap * MAX_ROOT_BAND_RAD.sqrt() / (3.0 * period_s)
}

fn fixed_time(g: &FixedTimeGains, period_s: f64) -> Result<(), EnvelopeError> {
    for i in 0..2 {
        let bound = 2.0 * g.beta[i] * g.beta[i];
        // Remark 1 at e1 = 0: the weakest form of h > 2β²(|e1| + 1)².
        if !(g.h[i] > bound) {
            return Err(EnvelopeError::Remark1 { axis: i, h: g.h[i], bound });
        }
        // The band of the smoothed root (surface.rs): (3βT/c)².
        let band = (3.0 * g.beta[i] * period_s / g.gain_cap).powi(2);
        if !(band <= MAX_ROOT_BAND_RAD) {
            return Err(EnvelopeError::SampledBeta {
                axis: i,
                beta: g.beta[i],
                period_s,
                band_rad: band,
                max_rad: MAX_ROOT_BAND_RAD,
                beta_max: beta_max(period_s, g.gain_cap),
            });
        }
    }
    Ok(())
}

fn pd(g: &PdGains, period_s: f64) -> Result<(), EnvelopeError> {
    for i in 0..2 {
        let d = g.kd[i] * period_s;
        if !(d <= MAX_PD_KD_T) {
            return Err(EnvelopeError::PdDamping { axis: i, kd: g.kd[i], product: d, max: MAX_PD_KD_T, period_s });
        }
        let p = g.kp[i] * period_s * period_s;
        if !(p <= MAX_PD_KP_T2) {
            return Err(EnvelopeError::PdStiffness { axis: i, kp: g.kp[i], product: p, max: MAX_PD_KP_T2, period_s });
        }
    }
    Ok(())
}

/// Checks a gain set that already passed [`Gains::validate`] for the loop `context`: the
/// structural rules, then the discrete loop's stability with the drive's delay and lag
/// over the inertia range ([`stability`]). SOFNTSM has no linear form here; its torque
/// at the current state is checked by the supervisor.
pub fn check(gains: &Gains, context: &LoopContext) -> Result<(), EnvelopeError> {
    check_structure(gains, context)?;
    check_stability(gains, context)
}

/// The linear laws of both axes: what [`check_stability`] depends on (c and λ, or kp and
/// kd), so a caller may skip it for a set whose laws it has already checked.
pub fn linear_laws(gains: &Gains, period_s: f64) -> [Option<LinearLaw>; 2] {
    [LinearLaw::of(gains, 0, period_s), LinearLaw::of(gains, 1, period_s)]
}

/// The rules that need no eigenvalues: Remark 1, the sampled-time bands, the literal law.
pub fn check_structure(gains: &Gains, context: &LoopContext) -> Result<(), EnvelopeError> {
    let period_s = context.period_s;
    match gains {
        Gains::Rnfttsm(g) | Gains::Nfttsm(g) => {
            if g.literal && !context.allow_literal_law {
                return Err(EnvelopeError::Literal);
            }
            fixed_time(g, period_s)?
        }
        Gains::Pd(g) => pd(g, period_s)?,
        Gains::Sofntsm(_) => {}
    }
    Ok(())
}

/// The discrete loop's stability with the drive over the inertia range ([`stability`]).
/// An axis whose law equals the one before is not computed again.
pub fn check_stability(gains: &Gains, context: &LoopContext) -> Result<(), EnvelopeError> {
    let period_s = context.period_s;
    let model = LoopModel { period_s, actuator: context.actuator };
    let laws = linear_laws(gains, period_s);
    for axis in 0..2 {
        let Some(law) = laws[axis] else { continue };
        if axis == 1 && laws[0] == Some(law) {
            continue;
        }
        let (radius, ratio) = stability::worst_over(&law, &model, context.inertia_ratio_range);
        if !(radius <= MAX_SPECTRAL_RADIUS) {
            return Err(EnvelopeError::Unstable {
                axis,
                radius,
                ratio,
                lo: context.inertia_ratio_range[0],
                hi: context.inertia_ratio_range[1],
                delay_periods: context.actuator.delay_periods,
                lag_s: context.actuator.torque_lag_s,
            });
        }
    }
    Ok(())
}
