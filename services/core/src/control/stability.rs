//! Stability of the sampled loop near the goal, with the drive's delay and torque lag and
//! a range of inertia errors: the condition the gain envelope enforces.
//!
//! The paper's analysis is in continuous time with u acting at once (Theorems 1 and 2).
//! Near e = 0 the sampled-time-safe law is linear: inside the root band (surface.rs) the
//! surface is σ = e2 + (c/T) e1 and inside the reaching band the reaching law is (c/T) σ,
//! so with u_eq cancelling σ̇'s model part (4.42) the law asks for the acceleration
//!
//!   U_k = -(c/T)² e1_k - (2c/T) e2_k - d̂_k,
//!
//! torque M0 U_k. The TDDO (4.37) with the drive's actual torque τ_k sees, on a plant of
//! inertia α M0 (true acceleration M⁻¹τ = U/α per axis), d̂_k = (1/α - 1) τ_k/M0 + d, and,
//! low-passed with weight λ ([`crate::config::FixedTimeGains::tddo_smoothing`]),
//! d̂_k = (1 - λ) d̂_{k-1} + λ (that). The drive delays U by D periods and passes it
//! through a first-order loop of time constant τ_l; the mechanism integrates U/α exactly
//! over each period. That gives one linear map x_{k+1} = A x_k of the state
//! [e1, e2, τ/M0, d̂, U_{k-1} .. U_{k-D}] per axis (decoupled exactly: M = α M0 scales
//! both axes alike). The loop is stable where the spectral radius of A is below 1. The
//! same map without the TDDO covers NFTTSM, and with (kp, kd) in place of the two gains
//! the computed-torque PD. It is the classical condition of time-delay control (0 < 1/α
//! < 2 for λ = 1 without delay: Youcef-Toumi and Ito, ASME JDSMC 112, 1990) extended by
//! the drive and the surface.

use nalgebra::SMatrix;

use crate::config::{FixedTimeGains, Gains, PdGains};
use crate::plant::ActuatorConfig;
use crate::plant::actuator::MAX_DELAY_PERIODS;

/// States of the largest loop: e1, e2, τ, d̂ and the delay line. Fixed size, so the check
/// runs on the loop thread without heap; unused states are zero rows (eigenvalue 0).
const N: usize = 4 + MAX_DELAY_PERIODS as usize;

/// The closed-loop map of one axis.
pub type LoopMatrix = SMatrix<f64, N, N>;

/// What the loop runs on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoopModel {
    pub period_s: f64,
    pub actuator: ActuatorConfig,
}

/// Linear gains of a law near e = 0: U = -k_e1 e1 - k_e2 e2 - (with the TDDO) d̂.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearLaw {
    pub k_e1: f64,
    pub k_e2: f64,
    /// With the TDDO: its λ; without: `None`.
    pub observer: Option<f64>,
}

impl LinearLaw {
    /// The linearised law of `gains` on axis `axis`; `None` for a law with no such form
    /// here (SOFNTSM's super-twisting integral, the literal law's unbounded gain at e1 = 0).
    pub fn of(gains: &Gains, axis: usize, period_s: f64) -> Option<Self> {
        match gains {
            Gains::Rnfttsm(g) => Self::fixed_time(g, period_s, true),
            Gains::Nfttsm(g) => Self::fixed_time(g, period_s, false),
            Gains::Pd(PdGains { kp, kd }) => Some(Self { k_e1: kp[axis], k_e2: kd[axis], observer: None }),
            Gains::Sofntsm(_) => None,
        }
    }

    fn fixed_time(g: &FixedTimeGains, period_s: f64, observer: bool) -> Option<Self> {
        if g.literal {
            return None;
        }
        let r = g.gain_cap / period_s;
        Some(Self { k_e1: r * r, k_e2: 2.0 * r, observer: observer.then_some(g.tddo_smoothing) })
    }
}

/// The closed-loop map A of one axis for true/model inertia `alpha`.
pub fn closed_loop_matrix(law: &LinearLaw, model: &LoopModel, alpha: f64) -> LoopMatrix {
    let t = model.period_s;
    let d = model.actuator.delay_periods as usize;
    let lag = model.actuator.torque_lag_s;
    // Over one period the torque goes from τ0 to the input u_in: τ(s) = u + (τ0 - u) e^(-s/τ_l).
    let (a_l, w1, w2) = if lag > 0.0 {
        let a = (-t / lag).exp();
        // ∫τ ds = u T + (τ0 - u) τ_l (1 - a);  ∫∫τ = u T²/2 + (τ0 - u) τ_l (T - τ_l (1 - a)).
        (a, lag * (1.0 - a), lag * (t - lag * (1.0 - a)))
    } else {
        (0.0, 0.0, 0.0)
    };
    // State: [e1, e2, τ, d̂, U_{k-1}, .., U_{k-D}].
    let d = d.min(MAX_DELAY_PERIODS as usize);
    let n = 4 + d;
    let mut a = LoopMatrix::zeros();
    let lambda = law.observer.unwrap_or(0.0);
    // d̂_k (this cycle's), as a row over the state at k.
    let mut dhat = [0.0; N];
    if law.observer.is_some() {
        dhat[3] = 1.0 - lambda;
        dhat[2] = lambda * (1.0 / alpha - 1.0);
    }
    // U_k as a row over the state at k.
    let mut u = [0.0; N];
    u[0] = -law.k_e1;
    u[1] = -law.k_e2;
    for j in 0..n {
        u[j] -= dhat[j];
    }
    // The input acting over period k: U_{k-D}.
    let mut input = u;
    if d > 0 {
        input = [0.0; N];
        input[4 + d - 1] = 1.0;
    }
    let inv = 1.0 / alpha;
    for j in 0..n {
        let e1_input = if lag > 0.0 { input[j] * (t * t / 2.0 - w2) } else { input[j] * t * t / 2.0 };
        let e2_input = if lag > 0.0 { input[j] * (t - w1) } else { input[j] * t };
        a[(0, j)] = inv * e1_input;
        a[(1, j)] = inv * e2_input;
        a[(2, j)] = (1.0 - a_l) * input[j];
        a[(3, j)] = dhat[j];
        if d > 0 {
            a[(4, j)] = u[j];
        }
    }
    a[(0, 0)] += 1.0;
    a[(0, 1)] += t;
    a[(1, 1)] += 1.0;
    if lag > 0.0 {
        a[(0, 2)] += inv * w2;
        a[(1, 2)] += inv * w1;
        a[(2, 2)] += a_l;
    }
    for i in 1..d {
        a[(4 + i, 4 + i - 1)] = 1.0;
    }
    a
}

/// Spectral radius of [`closed_loop_matrix`].
/// The eigenvalues come from the leading 4 + D block (the padding adds only zeros), in a
/// matrix of that fixed size for the common delays: a Schur decomposition of 5 x 5 costs
/// a tenth of one of 12 x 12.
pub fn spectral_radius(law: &LinearLaw, model: &LoopModel, alpha: f64) -> f64 {
    let a = closed_loop_matrix(law, model, alpha);
    macro_rules! radius {
        ($n:literal) => {
            a.fixed_view::<$n, $n>(0, 0).into_owned().complex_eigenvalues().iter().map(|z| z.norm()).fold(0.0, f64::max)
        };
    }
    match model.actuator.delay_periods {
        0 => radius!(4),
        1 => radius!(5),
        2 => radius!(6),
        _ => radius!(12),
    }
}

/// Largest spectral radius the envelope accepts: errors must shrink by 0.1 % a period at
/// least (at 1 kHz a time constant of 1 s). The paper's PD (ω_n = 20, ζ = 1) on a
/// mechanism twice the model's inertia has 0.990; the loops that fail behind a drive have
/// more than 1.
pub const MAX_SPECTRAL_RADIUS: f64 = 0.999;

/// The worst spectral radius over the inertia range `alpha` = [lo, hi] (true over model),
/// and where it is: 17 ratios spaced evenly in log between lo and hi.
pub fn worst_over(law: &LinearLaw, model: &LoopModel, alpha: [f64; 2]) -> (f64, f64) {
    const POINTS: usize = 17;
    let (lo, hi) = (alpha[0].ln(), alpha[1].ln());
    (0..POINTS)
        .map(|i| {
            let r = (lo + (hi - lo) * i as f64 / (POINTS - 1) as f64).exp();
            (spectral_radius(law, model, r), r)
        })
        .fold((0.0, alpha[0]), |w, x| if x.0 > w.0 { x } else { w })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model(delay: u32, lag: f64) -> LoopModel {
        LoopModel { period_s: 1e-3, actuator: ActuatorConfig { delay_periods: delay, torque_lag_s: lag } }
    }

    #[test]
    fn time_delay_control_is_stable_for_inertia_ratios_above_one_half() {
        // Without feedback of e the loop is the TDDO's alone: pole at 1 - 1/α.
        let law = LinearLaw { k_e1: 0.0, k_e2: 0.0, observer: Some(1.0) };
        let rho = |alpha| {
            let a = closed_loop_matrix(&law, &model(0, 0.0), alpha);
            a.complex_eigenvalues().iter().filter(|z| (z.re - 1.0).abs() > 1e-9 || z.im.abs() > 1e-9).map(|z| z.norm()).fold(0.0, f64::max)
        };
        assert!((rho(0.8) - 0.25).abs() < 1e-9, "{}", rho(0.8));
        assert!(rho(0.45) > 1.0);
    }

    #[test]
    fn the_default_law_is_stable_without_a_drive_and_the_paper_plant() {
        let g = Gains::Rnfttsm(FixedTimeGains::paper_rnfttsm());
        let law = LinearLaw::of(&g, 0, 1e-3).unwrap();
        assert!(spectral_radius(&law, &model(0, 0.0), 1.2) < 0.9);
    }
}
