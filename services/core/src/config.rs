//! Gains and their validation. Every rule names the field it checks.

use std::borrow::Cow;

use serde::{Deserialize, Serialize};

/// A configuration value breaks a rule. Gain sets are checked on the loop thread, so the
/// rules of gains are static text: such an error costs no heap.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{field}{}: {rule}", Index(*.index))]
pub struct ConfigError {
    pub field: Cow<'static, str>,
    /// The axis (or element) of an array field.
    pub index: Option<usize>,
    pub rule: Cow<'static, str>,
}

struct Index(Option<usize>);

impl std::fmt::Display for Index {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.0 {
            Some(i) => write!(f, "[{i}]"),
            None => Ok(()),
        }
    }
}

impl ConfigError {
    pub fn new(field: impl Into<Cow<'static, str>>, rule: impl Into<Cow<'static, str>>) -> Self {
        Self { field: field.into(), index: None, rule: rule.into() }
    }

    pub fn at(field: &'static str, index: usize, rule: &'static str) -> Self {
        Self { field: Cow::Borrowed(field), index: Some(index), rule: Cow::Borrowed(rule) }
    }
}

/// `Err` naming `field` and `rule` unless `ok`.
pub fn ensure(ok: bool, field: impl Into<Cow<'static, str>>, rule: impl Into<Cow<'static, str>>) -> Result<(), ConfigError> {
    if ok { Ok(()) } else { Err(ConfigError::new(field, rule)) }
}

fn per_axis(v: &[f64; 2], field: &'static str, ok: impl Fn(f64) -> bool, rule: &'static str) -> Result<(), ConfigError> {
    for (i, x) in v.iter().enumerate() {
        if !x.is_finite() {
            return Err(ConfigError::at(field, i, "must be a finite number"));
        }
        if !ok(*x) {
            return Err(ConfigError::at(field, i, rule));
        }
    }
    Ok(())
}

fn positive(v: &[f64; 2], field: &'static str) -> Result<(), ConfigError> {
    per_axis(v, field, |x| x > 0.0, "must be > 0")
}

fn non_negative(v: &[f64; 2], field: &'static str) -> Result<(), ConfigError> {
    per_axis(v, field, |x| x >= 0.0, "must be >= 0")
}

fn odd(v: u32, field: &'static str) -> Result<(), ConfigError> {
    ensure(v > 0 && v % 2 == 1, field, "must be a positive odd integer")
}

/// The controllers this core implements.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ControllerKind {
    Rnfttsm,
    Nfttsm,
    Sofntsm,
    Pd,
}

impl ControllerKind {
    pub const ALL: [ControllerKind; 4] = [Self::Rnfttsm, Self::Nfttsm, Self::Sofntsm, Self::Pd];

    pub fn name(self) -> &'static str {
        match self {
            Self::Rnfttsm => "rnfttsm",
            Self::Nfttsm => "nfttsm",
            Self::Sofntsm => "sofntsm",
            Self::Pd => "pd",
        }
    }

    /// The paper's gains for this controller (Section 5), with the choices it leaves open.
    pub fn paper_gains(self) -> Gains {
        match self {
            Self::Rnfttsm => Gains::Rnfttsm(FixedTimeGains::paper_rnfttsm()),
            Self::Nfttsm => Gains::Nfttsm(FixedTimeGains::paper_nfttsm()),
            Self::Sofntsm => Gains::Sofntsm(SofntsmGains::default()),
            Self::Pd => Gains::Pd(PdGains::default()),
        }
    }
}

impl std::fmt::Display for ControllerKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for ControllerKind {
    type Err = ConfigError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL.into_iter().find(|k| k.name() == s).ok_or_else(|| ConfigError::new("controller", format!("unknown controller `{s}`; expected one of rnfttsm, nfttsm, sofntsm, pd")))
    }
}

/// Surface (4.1), reaching law (4.22) and saturation (4.21) gains shared by RNFTTSM and
/// NFTTSM. Per-axis arrays are `[azimuth, pitch]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FixedTimeGains {
    /// β = diag(β1, β2) of the surface (4.1); the sliding phase ends within 1/β (4.18).
    pub beta: [f64; 2],
    /// k1 of the reaching law (4.22), paired with σ^(p/q).
    pub k1: [f64; 2],
    /// k2 of the reaching law (4.22), paired with σ^(m/n).
    pub k2: [f64; 2],
    /// Exponent m/n > 1 of the reaching law; positive odd integers.
    pub m: u32,
    pub n: u32,
    /// Exponent p/q < 1 of the reaching law; positive odd integers.
    pub p: u32,
    pub q: u32,
    /// Saturation level h of Γ (4.20, 4.21), rad/s². Remark 1: h > 2β²(|e1max| + 1)².
    pub h: [f64; 2],
    /// Gain of the sgn(σ) term, rad/s²: δ̄ (TDDO error bound, 4.44) for RNFTTSM, the
    /// constant bound Ξ on |d| (4.23) for NFTTSM. The paper gives neither value, and its Ξ
    /// is a function Ξ(x) (2.17); ours is a constant per axis, an upper bound of it.
    pub switching_gain: [f64; 2],
    /// `true`: the paper's law exactly as printed, for reproducing it. `false` (default):
    /// the sampled-time-safe law, which caps every stiff gain at `gain_cap / T`
    /// ([`crate::control::fixed_time`]).
    #[serde(default)]
    pub literal: bool,
    /// c of the sampled-time-safe law: the stiff gains (Γ's gain on e2, the reaching law's
    /// gain on σ) times the period T never exceed c. In (0, 1]; 0.5 by default.
    #[serde(default = "default_gain_cap")]
    pub gain_cap: f64,
    /// λ of the TDDO's low-pass, d̂_k = (1 - λ) d̂_{k-1} + λ (4.37), in (0, 1]; 1 is the
    /// paper's observer, 0.5 the default. Below 1 the loop stays stable for a lighter mechanism
    /// than the model (`control::stability`). RNFTTSM only.
    #[serde(default = "default_tddo_smoothing")]
    pub tddo_smoothing: f64,
}

fn default_tddo_smoothing() -> f64 {
    DEFAULT_TDDO_SMOOTHING
}

/// Default c of the sampled-time-safe law, chosen from the discrete loop
/// (`control::stability`): with [`DEFAULT_TDDO_SMOOTHING`] the linearised loop stays
/// stable (spectral radius <= 0.98) with a one-period delay and a 1.5 ms torque loop for
/// true/model inertia 0.5 to 2, and without a drive for 0.5 to 2 as well. 0.5, the value
/// before the real-loop work, is unstable behind a one-period delay (1.06 at 1.2x).
pub const DEFAULT_GAIN_CAP: f64 = 0.15;

/// Default λ of the TDDO's low-pass: the paper's observer (λ = 1) feeds the inertia
/// error back with gain 1/α - 1 and fails for α <= 0.5; λ = 0.5 keeps it (README, Control).
pub const DEFAULT_TDDO_SMOOTHING: f64 = 0.5;

fn default_gain_cap() -> f64 {
    DEFAULT_GAIN_CAP
}

impl FixedTimeGains {
    /// The paper's k1 = 0.5, k2 = 1, m = 5, n = 3, p = 1, q = 9, β = 8 (Section 5).
    ///
    /// h = 200 rad/s² is our choice (the paper gives none). Remark 1 then holds on σ = 0
    /// for |e1| <= 0.25 rad, which is where the state meets the surface in the study. With
    /// the literal law h sets only the size of the torque kicks near e1 = 0 (README,
    /// Control); the sampled-time-safe law keeps Γ below h there anyway.
    fn paper_surface(switching_gain: [f64; 2]) -> Self {
        Self {
            beta: [8.0; 2],
            k1: [0.5; 2],
            k2: [1.0; 2],
            m: 5,
            n: 3,
            p: 1,
            q: 9,
            h: [200.0; 2],
            switching_gain,
            literal: false,
            gain_cap: DEFAULT_GAIN_CAP,
            tddo_smoothing: DEFAULT_TDDO_SMOOTHING,
        }
    }

    /// δ̄ = 3.0 rad/s² is our choice (the paper gives none). With c = 0.15 (chosen from
    /// the discrete loop, [`DEFAULT_GAIN_CAP`]) the cap turns the sgn term into a boundary
    /// layer of width δ̄T/c, so δ̄ sets how fast σ closes near 0: 1.0 settles the study's
    /// worst state at 1.52 s, 2.0 at 1.24 s, 3.0 at 1.09 s, with the same steady error
    /// (README, Control).
    pub fn paper_rnfttsm() -> Self {
        Self::paper_surface([3.0; 2])
    }

    /// The paper's law exactly as printed (no gain cap), with its h and δ̄ = 0.4.
    pub fn literal_rnfttsm() -> Self {
        Self { literal: true, ..Self::paper_surface([0.4; 2]) }
    }

    /// Ξ = [1.5, 3.0] rad/s² is our choice: it bounds |d| = |M0⁻¹ F_d| of the study after
    /// the transient (the 20 % model error and (5.6)), so (2.17) holds there.
    pub fn paper_nfttsm() -> Self {
        Self::paper_surface([1.5, 3.0])
    }

    /// Largest |e1| for which Remark 1's condition h > 2β²(|e1| + 1)² holds, per axis.
    pub fn saturation_covers_rad(&self) -> [f64; 2] {
        let c = |i: usize| ((self.h[i] / (2.0 * self.beta[i] * self.beta[i])).sqrt() - 1.0).max(0.0);
        [c(0), c(1)]
    }

    /// The rules, and warnings of what the rules allow but the paper advises against.
    pub fn validate(&self, switching_name: &'static str) -> Result<Vec<String>, ConfigError> {
        self.check(switching_name)?;
        let mut warnings = Vec::new();
        for i in 0..2 {
            let bound = 2.0 * self.beta[i] * self.beta[i];
            if self.h[i] <= bound {
                warnings.push(format!(
                    "h[{i}] = {} is at or below 2*beta^2 = {}: Remark 1 fails for every e1 != 0",
                    crate::numbers::num(self.h[i]),
                    crate::numbers::num(bound)
                ));
            }
        }
        Ok(warnings)
    }

    /// The rules only; no heap.
    pub fn check(&self, switching_name: &'static str) -> Result<(), ConfigError> {
        positive(&self.beta, "beta")?;
        positive(&self.k1, "k1")?;
        positive(&self.k2, "k2")?;
        odd(self.m, "m")?;
        odd(self.n, "n")?;
        odd(self.p, "p")?;
        odd(self.q, "q")?;
        ensure(self.m > self.n, "m", "must be greater than n (exponent m/n > 1)")?;
        ensure(self.p < self.q, "p", "must be less than q (exponent p/q < 1)")?;
        positive(&self.h, "h")?;
        non_negative(&self.switching_gain, switching_name)?;
        ensure(
            self.gain_cap.is_finite() && self.gain_cap > 0.0 && self.gain_cap <= 1.0,
            "gain_cap",
            "must be in (0, 1] (stiff gain x period)",
        )?;
        ensure(
            self.tddo_smoothing.is_finite() && self.tddo_smoothing > 0.0 && self.tddo_smoothing <= 1.0,
            "tddo_smoothing",
            "must be in (0, 1] (1: the paper's observer)",
        )
    }
}

/// Adaptive SOFNTSM baseline. A reconstruction: the paper cites Yi and Zhai (ISA Trans.
/// 90, 2019) but does not give the law, and that text was not available. See
/// [`crate::control::sofntsm`] for the law these gains feed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SofntsmGains {
    /// Weight α of sig^γ1(e1) in the surface s = e1 + α sig^γ1(e1) + λ sig^γ2(e2).
    pub alpha: [f64; 2],
    /// Exponent γ1 > γ2.
    pub gamma1: f64,
    /// Weight λ of sig^γ2(e2).
    pub lambda: [f64; 2],
    /// Exponent 1 < γ2 < 2.
    pub gamma2: f64,
    /// Super-twisting proportional gain on sig^½(s), rad/s² per √(rad).
    pub k_proportional: [f64; 2],
    /// Initial super-twisting integral gain, rad/s³ per rad.
    pub k_integral_initial: [f64; 2],
    /// Adaptation rate of the integral gain, k̇ = rate |s| outside the dead zone.
    pub adaptation_rate: [f64; 2],
    /// No adaptation while |s| is below this, rad.
    pub dead_zone_rad: [f64; 2],
    /// Upper limit of the adapted integral gain.
    pub k_integral_max: [f64; 2],
}

impl Default for SofntsmGains {
    /// Our tuning (README, Results): λ = 0.2 with k_P = 100 settles the study within 1 s;
    /// λ = 0.02 stalls the reaching phase (ṡ carries λγ2|e2|^(γ2-1)), k_P = 20 is too soft.
    fn default() -> Self {
        Self {
            alpha: [1.0; 2],
            gamma1: 2.0,
            lambda: [0.2; 2],
            gamma2: 1.5,
            k_proportional: [100.0; 2],
            k_integral_initial: [50.0; 2],
            adaptation_rate: [500.0; 2],
            dead_zone_rad: [1e-4; 2],
            k_integral_max: [2000.0; 2],
        }
    }
}

impl SofntsmGains {
    pub fn validate(&self) -> Result<Vec<String>, ConfigError> {
        positive(&self.alpha, "alpha")?;
        positive(&self.lambda, "lambda")?;
        ensure(self.gamma2.is_finite() && self.gamma2 > 1.0 && self.gamma2 < 2.0, "gamma2", "must be in (1, 2)")?;
        ensure(self.gamma1.is_finite() && self.gamma1 > self.gamma2, "gamma1", "must be finite and greater than gamma2")?;
        positive(&self.k_proportional, "k_proportional")?;
        non_negative(&self.k_integral_initial, "k_integral_initial")?;
        non_negative(&self.adaptation_rate, "adaptation_rate")?;
        non_negative(&self.dead_zone_rad, "dead_zone_rad")?;
        positive(&self.k_integral_max, "k_integral_max")?;
        for i in 0..2 {
            if self.k_integral_initial[i] > self.k_integral_max[i] {
                return Err(ConfigError::at("k_integral_initial", i, "must not exceed k_integral_max"));
            }
        }
        Ok(Vec::new())
    }
}

/// Computed-torque PD: θ̈_cmd = θ̈_d - kd e2 - kp e1, τ = M0 θ̈_cmd + C0 θ̇ + G0.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PdGains {
    /// 1/s².
    pub kp: [f64; 2],
    /// 1/s.
    pub kd: [f64; 2],
}

impl Default for PdGains {
    /// ω_n = 20 rad/s, critically damped: as stiff as a 1 kHz loop carries comfortably.
    fn default() -> Self {
        Self { kp: [400.0; 2], kd: [40.0; 2] }
    }
}

impl PdGains {
    pub fn validate(&self) -> Result<Vec<String>, ConfigError> {
        positive(&self.kp, "kp")?;
        positive(&self.kd, "kd")?;
        Ok(Vec::new())
    }
}

/// A complete gain set for one controller, tagged by its name.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "controller", rename_all = "lowercase")]
pub enum Gains {
    Rnfttsm(FixedTimeGains),
    Nfttsm(FixedTimeGains),
    Sofntsm(SofntsmGains),
    Pd(PdGains),
}

impl Gains {
    pub fn kind(&self) -> ControllerKind {
        match self {
            Self::Rnfttsm(_) => ControllerKind::Rnfttsm,
            Self::Nfttsm(_) => ControllerKind::Nfttsm,
            Self::Sofntsm(_) => ControllerKind::Sofntsm,
            Self::Pd(_) => ControllerKind::Pd,
        }
    }

    /// Checks every rule; `Ok` carries warnings that do not make the set unusable.
    /// The rules, and warnings (see [`FixedTimeGains::validate`]).
    pub fn validate(&self) -> Result<Vec<String>, ConfigError> {
        match self {
            Self::Rnfttsm(g) => g.validate(Self::RNFTTSM_SWITCHING),
            Self::Nfttsm(g) => g.validate(Self::NFTTSM_SWITCHING),
            Self::Sofntsm(g) => g.validate(),
            Self::Pd(g) => g.validate(),
        }
    }

    /// The rules only, without the heap: what the loop thread runs on a gain swap.
    pub fn check(&self) -> Result<(), ConfigError> {
        match self {
            Self::Rnfttsm(g) => g.check(Self::RNFTTSM_SWITCHING),
            Self::Nfttsm(g) => g.check(Self::NFTTSM_SWITCHING),
            Self::Sofntsm(g) => g.validate().map(drop),
            Self::Pd(g) => g.validate().map(drop),
        }
    }

    const RNFTTSM_SWITCHING: &'static str = "switching_gain (delta_bar)";
    const NFTTSM_SWITCHING: &'static str = "switching_gain (xi)";

    /// The fixed-time gains, for the sliding-mode controllers that have them.
    pub fn fixed_time(&self) -> Option<&FixedTimeGains> {
        match self {
            Self::Rnfttsm(g) | Self::Nfttsm(g) => Some(g),
            _ => None,
        }
    }
}

/// Where the TDDO (4.37) takes ẋ2(t - T_L) from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum AccelerationSource {
    /// The plant's measured θ̈ (Assumption 3).
    #[default]
    Measured,
    /// (θ̇_k - θ̇_{k-1}) / T: what a drive with angle and velocity only can offer.
    VelocityDifference,
}

/// Torque limits of a scanner of this size, N m [azimuth, pitch] (README, Control).
///
/// Azimuth: the paper's reference alone needs about 143 N m at t = 0 (θ̈_d1 = 8.2 rad/s²
/// on 17.4 kg m²); 250 N m leaves 75 % on top for the disturbance and the error, the
/// class of a direct-drive frameless torque motor for a 30 cm azimuth ring. Pitch: gravity
/// takes up to 22 N m of the true plant (1.2 x 18.23); 120 N m gives about 40 rad/s² on
/// 2.5 kg m² beyond it.
pub const SCANNER_TORQUE_LIMIT_NM: [f64; 2] = [250.0, 120.0];

/// Everything a controller instance needs besides its gains.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerOptions {
    /// The actuator's limit as the controller knows it, N m: the command never exceeds it,
    /// and the reaching term gives way first (`control::finish`).
    pub torque_limit_nm: [f64; 2],
    pub acceleration_source: AccelerationSource,
    /// How θ̇ and θ̈ are estimated when the plant measures angles only.
    pub differentiator: crate::estimate::DifferentiatorConfig,
    /// The drive's delay and torque loop as the controller knows them: the rate estimator
    /// and the supervisor propagate over each period with the torque that will act then.
    pub actuator: crate::plant::ActuatorConfig,
    /// The sliding surface never asks for more deceleration than the torque limit gives
    /// (`control::surface::feasible_part`). Default true; the study applies it only where its
    /// plant has a torque limit (the paper's actuator is ideal).
    pub saturation_aware: bool,
    /// What each axis can always accelerate within the torque limit, rad/s²: set by the
    /// supervisor from its feasible acceleration when `saturation_aware`; None: unbounded.
    #[serde(skip)]
    pub feasible_accel_rad_s2: Option<[f64; 2]>,
    /// The inertia identified online and used by the laws, the observer and the stop law
    /// ([`crate::identify`]). On by default (a station's); off where a file's options leave
    /// it out, as a study file's do (the paper's study knows its model).
    #[serde(default = "crate::identify::IdentificationConfig::off")]
    pub inertia_identification: crate::identify::IdentificationConfig,
}

impl Default for ControllerOptions {
    fn default() -> Self {
        Self {
            torque_limit_nm: SCANNER_TORQUE_LIMIT_NM,
            acceleration_source: AccelerationSource::Measured,
            differentiator: crate::estimate::DifferentiatorConfig::default(),
            actuator: crate::plant::ActuatorConfig::default(),
            saturation_aware: true,
            feasible_accel_rad_s2: None,
            inertia_identification: crate::identify::IdentificationConfig::default(),
        }
    }
}

impl ControllerOptions {
    pub fn validate(&self) -> Result<(), ConfigError> {
        positive(&self.torque_limit_nm, "torque_limit_nm")?;
        self.actuator.validate("actuator")?;
        self.inertia_identification.validate()?;
        self.differentiator.validate()
    }
}

/// How a gain is written: per axis, one number, a positive odd integer, or a switch.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SlotKind {
    Pair,
    Scalar,
    Odd,
    Flag,
}

/// One gain as an operator sets it (the way ros2_control declares a parameter): its
/// name, what it is, its unit, the rule its value must keep, and whether a running
/// station takes it (always within the gains envelope).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GainParam {
    pub name: &'static str,
    pub kind: SlotKind,
    pub description: &'static str,
    pub unit: &'static str,
    pub rule: &'static str,
    pub live: bool,
}

const fn param(name: &'static str, kind: SlotKind, description: &'static str, unit: &'static str, rule: &'static str) -> GainParam {
    GainParam { name, kind, description, unit, rule, live: true }
}

/// Every gain of every controller, in [`Gains::visit`] order per controller (a name
/// shared by RNFTTSM and NFTTSM once). The command line's gain flags are made from it.
pub const GAIN_PARAMS: &[GainParam] = &[
    param("beta", SlotKind::Pair, "β of the surface (4.1); the sliding phase ends within 1/β (4.18)", "1/s", "> 0"),
    param("k1", SlotKind::Pair, "k1 of the reaching law (4.22), with σ^(p/q)", "", "> 0"),
    param("k2", SlotKind::Pair, "k2 of the reaching law (4.22), with σ^(m/n)", "", "> 0"),
    param("m", SlotKind::Odd, "exponent m of m/n > 1 in the reaching law", "", "odd, > n"),
    param("n", SlotKind::Odd, "exponent n of m/n > 1 in the reaching law", "", "odd"),
    param("p", SlotKind::Odd, "exponent p of p/q < 1 in the reaching law", "", "odd, < q"),
    param("q", SlotKind::Odd, "exponent q of p/q < 1 in the reaching law", "", "odd"),
    param("h", SlotKind::Pair, "saturation level h of Γ (4.20, 4.21); Remark 1: h > 2β²(|e1max| + 1)²", "rad/s²", "> 0"),
    param("switching_gain", SlotKind::Pair, "gain of the sgn(σ) term: δ̄ (4.44, RNFTTSM) or Ξ (4.23, NFTTSM)", "rad/s²", ">= 0"),
    // A station runs the printed law only with `supervision.allow_literal_law` (envelope).
    GainParam { live: false, ..param("literal", SlotKind::Flag, "the paper's law exactly as printed (chatters when sampled)", "", "true or false") },
    param("gain_cap", SlotKind::Scalar, "c of the sampled-time-safe law: stiff gains x period never exceed it", "", "(0, 1]"),
    param("tddo_smoothing", SlotKind::Scalar, "λ of the TDDO's low-pass (4.37); 1 is the paper's observer", "", "(0, 1]"),
    param("alpha", SlotKind::Pair, "SOFNTSM: weight α of sig^γ1(e1) in the surface", "", "> 0"),
    param("gamma1", SlotKind::Scalar, "SOFNTSM: exponent γ1", "", "> gamma2"),
    param("lambda", SlotKind::Pair, "SOFNTSM: weight λ of sig^γ2(e2)", "", "> 0"),
    param("gamma2", SlotKind::Scalar, "SOFNTSM: exponent γ2", "", "(1, 2)"),
    param("k_proportional", SlotKind::Pair, "SOFNTSM: super-twisting gain on sig^½(s)", "rad/s² per √rad", "> 0"),
    param("k_integral_initial", SlotKind::Pair, "SOFNTSM: initial super-twisting integral gain", "rad/s³ per rad", ">= 0, <= k_integral_max"),
    param("adaptation_rate", SlotKind::Pair, "SOFNTSM: adaptation rate of the integral gain", "", ">= 0"),
    param("dead_zone_rad", SlotKind::Pair, "SOFNTSM: no adaptation while |s| is below it", "rad", ">= 0"),
    param("k_integral_max", SlotKind::Pair, "SOFNTSM: upper limit of the adapted integral gain", "rad/s³ per rad", "> 0"),
    param("kp", SlotKind::Pair, "PD stiffness", "1/s²", "> 0"),
    param("kd", SlotKind::Pair, "PD damping", "1/s", "> 0"),
];

impl GainParam {
    pub fn named(name: &str) -> Option<&'static GainParam> {
        GAIN_PARAMS.iter().find(|p| p.name == name)
    }
}

/// One named value of a gain set, borrowed for reading or writing.
#[derive(Debug)]
pub enum Slot<'a> {
    /// Per axis, [azimuth, pitch].
    Pair(&'a mut [f64; 2]),
    Scalar(&'a mut f64),
    /// A positive odd integer exponent.
    Odd(&'a mut u32),
    Flag(&'a mut bool),
}

impl Slot<'_> {
    pub fn kind(&self) -> SlotKind {
        match self {
            Slot::Pair(_) => SlotKind::Pair,
            Slot::Scalar(_) => SlotKind::Scalar,
            Slot::Odd(_) => SlotKind::Odd,
            Slot::Flag(_) => SlotKind::Flag,
        }
    }

    /// How many numbers it takes.
    pub fn len(&self) -> usize {
        if matches!(self, Slot::Pair(_)) { 2 } else { 1 }
    }
    pub fn is_empty(&self) -> bool {
        false
    }
}

/// Most numbers any gain set has ([`Gains::to_values`]).
pub const MAX_GAIN_VALUES: usize = 24;

impl Gains {
    /// Every value of the set in its fixed order, by name: the one schema that the link
    /// payload and the command line's flags are made from.
    pub fn visit(&mut self, f: &mut dyn FnMut(&'static str, Slot<'_>)) {
        match self {
            Self::Rnfttsm(g) | Self::Nfttsm(g) => {
                f("beta", Slot::Pair(&mut g.beta));
                f("k1", Slot::Pair(&mut g.k1));
                f("k2", Slot::Pair(&mut g.k2));
                f("m", Slot::Odd(&mut g.m));
                f("n", Slot::Odd(&mut g.n));
                f("p", Slot::Odd(&mut g.p));
                f("q", Slot::Odd(&mut g.q));
                f("h", Slot::Pair(&mut g.h));
                f("switching_gain", Slot::Pair(&mut g.switching_gain));
                f("literal", Slot::Flag(&mut g.literal));
                f("gain_cap", Slot::Scalar(&mut g.gain_cap));
                f("tddo_smoothing", Slot::Scalar(&mut g.tddo_smoothing));
            }
            Self::Sofntsm(g) => {
                f("alpha", Slot::Pair(&mut g.alpha));
                f("gamma1", Slot::Scalar(&mut g.gamma1));
                f("lambda", Slot::Pair(&mut g.lambda));
                f("gamma2", Slot::Scalar(&mut g.gamma2));
                f("k_proportional", Slot::Pair(&mut g.k_proportional));
                f("k_integral_initial", Slot::Pair(&mut g.k_integral_initial));
                f("adaptation_rate", Slot::Pair(&mut g.adaptation_rate));
                f("dead_zone_rad", Slot::Pair(&mut g.dead_zone_rad));
                f("k_integral_max", Slot::Pair(&mut g.k_integral_max));
            }
            Self::Pd(g) => {
                f("kp", Slot::Pair(&mut g.kp));
                f("kd", Slot::Pair(&mut g.kd));
            }
        }
    }

    /// The names of this controller's values, in order.
    pub fn field_names(&self) -> Vec<&'static str> {
        let mut names = Vec::new();
        self.clone().visit(&mut |n, _| names.push(n));
        names
    }

    /// The values flattened in [`Gains::visit`] order; returns how many.
    pub fn to_values(&self, out: &mut [f64; MAX_GAIN_VALUES]) -> usize {
        let mut i = 0;
        self.clone().visit(&mut |_, slot| {
            let n = slot.len();
            match slot {
                Slot::Pair(v) => out[i..i + 2].copy_from_slice(v),
                Slot::Scalar(v) => out[i] = *v,
                Slot::Odd(v) => out[i] = f64::from(*v),
                Slot::Flag(v) => out[i] = f64::from(u8::from(*v)),
            }
            i += n;
        });
        i
    }

    /// A set of `kind` from values in [`Gains::visit`] order, not yet validated.
    pub fn from_values(kind: ControllerKind, values: &[f64]) -> Result<Self, ConfigError> {
        let mut g = kind.paper_gains();
        let mut i = 0;
        let mut err = None;
        g.visit(&mut |name, slot| {
            let n = slot.len();
            let Some(v) = values.get(i..i + n) else {
                err.get_or_insert(ConfigError::new(name.to_owned(), "missing"));
                return;
            };
            if let Err(e) = write_slot(name, slot, v) {
                err.get_or_insert(e);
            }
            i += n;
        });
        err.map_or(Ok(g), Err)
    }

    /// Sets the value called `name` (per-axis values take two numbers).
    pub fn set_field(&mut self, name: &str, values: &[f64]) -> Result<(), ConfigError> {
        let mut found = None;
        self.visit(&mut |n, slot| {
            if n == name {
                found = Some(if slot.len() != values.len() {
                    Err(ConfigError::new(n.to_owned(), format!("takes {} number(s), got {}", slot.len(), values.len())))
                } else {
                    write_slot(n, slot, values)
                });
            }
        });
        found.unwrap_or_else(|| {
            Err(ConfigError::new(name.to_owned(), format!("{} has no such gain; its gains are {}", self.kind(), self.field_names().join(", "))))
        })
    }
}

fn write_slot(name: &'static str, slot: Slot<'_>, v: &[f64]) -> Result<(), ConfigError> {
    match slot {
        Slot::Pair(p) => *p = [v[0], v[1]],
        Slot::Scalar(s) => *s = v[0],
        Slot::Odd(o) => {
            let x = v[0];
            ensure(x.is_finite() && x >= 1.0 && x <= f64::from(u32::MAX) && x.fract() == 0.0, name, "must be a positive odd integer")?;
            *o = x as u32;
        }
        Slot::Flag(b) => {
            ensure(v[0] == 0.0 || v[0] == 1.0, name, "must be 0 or 1")?;
            *b = v[0] != 0.0;
        }
    }
    Ok(())
}

