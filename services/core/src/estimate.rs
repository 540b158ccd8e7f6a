//! Rates from encoder angles: θ̇ and θ̈ for the surface (4.1) and the TDDO (4.37) when the
//! drive measures angle only (Assumption 3 does not hold on a real scanner).

use serde::{Deserialize, Serialize};

use crate::Axes;
use crate::plant::RigidBodyModel;
use crate::math::{sgn, sig};

/// How the controller differentiates encoder angles.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum DifferentiatorConfig {
    /// Levant's second-order robust exact differentiator ([`Levant`]).
    Levant {
        /// L, rad/s³: a bound on |ḋ|, the rate of the acceleration the model does not
        /// explain (with `model_input`), or on the jerk of θ (without).
        lipschitz_rad_s3: f64,
        /// Feed the nominal model's acceleration f + g u into the differentiator
        /// (Davila, Fridman and Levant, IEEE TAC 50, 2005), so that L bounds only the
        /// unmodelled part. Default true; false is the plain differentiator.
        #[serde(default = "yes")]
        model_input: bool,
        /// L once the axis has settled, rad/s³: L falls from `lipschitz_rad_s3` to this as
        /// the tracking error falls below [`SETTLED_ERROR_RAD`] (a variable-gain
        /// differentiator: fast through a transient, quiet on a noisy encoder at rest).
        /// `None`: L stays `lipschitz_rad_s3`.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        steady_lipschitz_rad_s3: Option<f64>,
    },
    /// θ̇ = Δθ/T, θ̈ = Δθ̇/T: the baseline every drive offers.
    BackwardDifference,
    /// A linear observer of angle, rate and unmodelled acceleration driven by the model
    /// ([`Observer`]): the servo drive's position observer.
    Observer {
        /// Bandwidth of the observer, rad/s: three of its error poles at e^(-ω T).
        bandwidth_rad_s: f64,
        /// The pitch's own bandwidth, rad/s; none: `bandwidth_rad_s` for both axes.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        pitch_bandwidth_rad_s: Option<f64>,
        /// Bandwidth of its estimate of ḋ, the rate of the unmodelled acceleration, rad/s:
        /// the fourth pole, at e^(-ω_d T). 0: d held constant (three states).
        #[serde(default = "default_drift_bandwidth", skip_serializing_if = "is_default_drift")]
        drift_bandwidth_rad_s: f64,
        /// Use the observer's angle in the law instead of the raw encoder reading, which
        /// a count of quantisation and noise would otherwise feed into the loop's stiffest gain.
        #[serde(default = "yes")]
        filter_angle: bool,
    },
}

fn yes() -> bool {
    true
}

fn default_drift_bandwidth() -> f64 {
    DEFAULT_DRIFT_BANDWIDTH_RAD_S
}

/// Not written when it is the default, so a file read back gets the value it was written with.
fn is_default_drift(v: &f64) -> bool {
    *v == DEFAULT_DRIFT_BANDWIDTH_RAD_S
}

impl Default for DifferentiatorConfig {
    fn default() -> Self {
        Self::Observer {
            bandwidth_rad_s: DEFAULT_OBSERVER_BANDWIDTH_RAD_S,
            pitch_bandwidth_rad_s: Some(DEFAULT_PITCH_OBSERVER_BANDWIDTH_RAD_S),
            filter_angle: true,
            drift_bandwidth_rad_s: DEFAULT_DRIFT_BANDWIDTH_RAD_S,
        }
    }
}

impl DifferentiatorConfig {
    /// The observer at `bandwidth_rad_s` on both axes, its angle filtered, its ḋ at the
    /// default bandwidth.
    pub fn observer(bandwidth_rad_s: f64) -> Self {
        Self::Observer { bandwidth_rad_s, pitch_bandwidth_rad_s: None, filter_angle: true, drift_bandwidth_rad_s: DEFAULT_DRIFT_BANDWIDTH_RAD_S }
    }

    /// The scheduled, model-assisted Levant differentiator with its default L.
    pub fn levant() -> Self {
        Self::Levant { lipschitz_rad_s3: DEFAULT_LIPSCHITZ_RAD_S3, model_input: true, steady_lipschitz_rad_s3: Some(DEFAULT_STEADY_LIPSCHITZ_RAD_S3) }
    }
}

/// Default bandwidth of the observer, rad/s (README, Control): of 50 to 400, the one with
/// the least steady RMS for RNFTTSM's defaults under `real` (100: 7.7e-6 rad, 120: 6.8e-6,
/// 150: 7.7e-6, before the saturation-aware surface; 6.8e-6 with it); the angle's noise
/// through a wider one, the lag of a narrower one. The azimuth's; see the pitch's below.
pub const DEFAULT_OBSERVER_BANDWIDTH_RAD_S: f64 = 120.0;

/// Default bandwidth of the pitch's observer, rad/s (README, Control). The pitch is 7x
/// lighter than the azimuth, so the same torque disturbance is 7x the acceleration, and
/// the observer's lag on its rate (3/ω late) dominates the pitch's steady error. With the
/// inertia identified, worst of five under `real`: 120: 7.6e-6 rad, 160: 5.5e-6,
/// 200: 4.9e-6, 250: 4.9e-6; the azimuth at 200 gains nothing and steps its torque by
/// 28 N m at 1.5x inertia (120: 10 N m).
pub const DEFAULT_PITCH_OBSERVER_BANDWIDTH_RAD_S: f64 = 200.0;

/// Default bandwidth of the observer's ḋ, rad/s: none, d held constant (README, Control).
/// At 3 rad/s the study's `real` falls from 6.8e-6 rad to 6.0e-6 (5.7e-6 with the observer at 110),
/// but under a tracked ship the pitch, at rest, hunts against stiction: in the hard loop
/// (0.7x inertia) p99 1.35e-5 becomes 6.1-7.5e-5 rad, in `tests/ship_tracking.rs` (1x)
/// 8.7e-6 becomes 8.3e-5. At 1 rad/s (observer at 120) nothing hunts and `real` gives
/// 6.1e-6; 1.5 at 110 starts to. 8 rad/s and more hunt in the study too.
pub const DEFAULT_DRIFT_BANDWIDTH_RAD_S: f64 = 0.0;

/// Default L at rest, rad/s³: with one count of encoder noise L = 20 gives about a third
/// of the steady error of L = 60 (README, Control).
pub const DEFAULT_STEADY_LIPSCHITZ_RAD_S3: f64 = 20.0;

/// Tracking error at which the scheduled L reaches its transient value, rad (the study's
/// settling tolerance).
pub const SETTLED_ERROR_RAD: f64 = 1e-3;

/// Default L of the model-assisted differentiator through a transient, rad/s³ (README,
/// Control): the smallest of 10, 20, 30, 60, 100 with which the default RNFTTSM settles
/// every initial state of the study within 1.5 s on 2^20-count encoders (10: 2.9 s,
/// 30: 1.59 s, 60: 1.46 s). At rest L falls to [`DEFAULT_STEADY_LIPSCHITZ_RAD_S3`].
pub const DEFAULT_LIPSCHITZ_RAD_S3: f64 = 60.0;

impl DifferentiatorConfig {
    pub fn validate(&self) -> Result<(), crate::config::ConfigError> {
        match self {
            Self::Levant { lipschitz_rad_s3: l, steady_lipschitz_rad_s3: s, .. } => {
                crate::config::ensure(l.is_finite() && *l > 0.0, "differentiator.lipschitz_rad_s3", "must be finite and > 0")?;
                crate::config::ensure(
                    s.is_none_or(|s| s.is_finite() && s > 0.0 && s <= *l),
                    "differentiator.steady_lipschitz_rad_s3",
                    "must be finite, > 0 and at most lipschitz_rad_s3",
                )
            }
            Self::Observer { bandwidth_rad_s: w, pitch_bandwidth_rad_s: wp, drift_bandwidth_rad_s: wd, .. } => {
                crate::config::ensure(w.is_finite() && *w > 0.0, "differentiator.bandwidth_rad_s", "must be finite and > 0")?;
                crate::config::ensure(
                    wp.is_none_or(|wp| wp.is_finite() && wp > 0.0),
                    "differentiator.pitch_bandwidth_rad_s",
                    "must be finite and > 0",
                )?;
                crate::config::ensure(
                    wd.is_finite() && *wd >= 0.0 && *wd <= w.min(wp.unwrap_or(*w)),
                    "differentiator.drift_bandwidth_rad_s",
                    "must be finite, >= 0 and at most the bandwidths",
                )
            }
            Self::BackwardDifference => Ok(()),
        }
    }
}

/// Second-order robust exact differentiator (Levant, Int. J. Control 76, 2003, eq. 6 with
/// λ0, λ1, λ2 = 1.1, 1.5, 2), per axis, with an optional known acceleration a:
///
///   v0 = -2 L^⅓ |z0 - θ|^⅔ sgn(z0 - θ) + z1
///   v1 = -1.5 L^½ |z1 - v0|^½ sgn(z1 - v0) + z2 + a
///   v2 = -1.1 L sgn(z1 - v0)
///
/// z0 ≈ θ, z1 ≈ θ̇, z2 + a ≈ θ̈. With a = 0 it is the plain differentiator and L bounds
/// the third derivative of θ. With a = f + g u of the nominal model (2.16) it is the
/// sliding-mode observer of Davila, Fridman and Levant (IEEE TAC 50, 2005): z2 estimates
/// the disturbance d and L bounds only |ḋ|, far below the jerk when the torque steps. That
/// matters under sampling: the discrete differentiator's errors grow as L T^(3-i) (Livne
/// and Levant, Automatica 50, 2014), so a plain one fast enough for this loop chatters
/// (README, Control).
///
/// Discretised with the Taylor term of Livne and Levant (2014): z0 += T v0 + T²/2 (z2 +
/// a), z1 += T v1, z2 += T v2. [`Levant::estimate`] reads the prediction for the sampling
/// instant and computes its correction from the angle; [`Levant::propagate`] advances it
/// one period under the torque the controller has just commanded.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Levant {
    z: [[f64; 3]; 2],
    /// Corrections of the last estimate, per axis: v0, v1 less (z2 + a), v2.
    v: [[f64; 3]; 2],
    started: bool,
}

impl Levant {
    /// The angles sampled now; returns (θ̇, d̂) at this instant, d̂ the unexplained
    /// acceleration (the whole θ̈ without a model input).
    pub fn estimate(&mut self, theta: &Axes, lipschitz: [f64; 2]) -> (Axes, Axes) {
        if !self.started {
            self.z = [[theta[0], 0.0, 0.0], [theta[1], 0.0, 0.0]];
            self.started = true;
        }
        for i in 0..2 {
            let lipschitz = lipschitz[i];
            let (l13, l12) = (lipschitz.cbrt(), lipschitz.sqrt());
            let z = &self.z[i];
            let v0 = -2.0 * l13 * sig(z[0] - theta[i], 2.0 / 3.0) + z[1];
            let w = -1.5 * l12 * sig(z[1] - v0, 0.5);
            let v2 = -1.1 * lipschitz * sgn(z[1] - v0);
            self.v[i] = [v0, w, v2];
        }
        (Axes::new(self.z[0][1], self.z[1][1]), Axes::new(self.z[0][2], self.z[1][2]))
    }

    /// Advance one period under the known acceleration `known` (zero without a model).
    pub fn propagate(&mut self, known: &Axes, period_s: f64) {
        let t = period_s;
        for i in 0..2 {
            let [v0, w, v2] = self.v[i];
            let z = &mut self.z[i];
            let accel = z[2] + known[i];
            z[0] += t * v0 + 0.5 * t * t * accel;
            z[1] += t * (w + accel);
            z[2] += t * v2;
        }
    }
}

/// A linear observer of x = [θ, θ̇, d, ḋ] per axis, d the acceleration the model does not
/// explain (its rate ḋ held constant over a period), driven by the model's acceleration
/// a = f + g u under the torque that acts (Ellis, Observers in Control Systems, 2002, ch. 5):
///
///   predict:  x⁻ = A x + B a,  A = [1 T T²/2 T³/6; 0 1 T T²/2; 0 0 1 T; 0 0 0 1],
///             B = [T²/2, T, 0, 0]
///   correct:  x = x⁻ + ℓ (θ_measured - θ⁻)
///
/// ℓ puts the poles of the estimation error e⁺ = (I - ℓC) A e at z = e^(-ωT), three
/// times, and e^(-ω_d T) (Ackermann's formula on the pair (A, CA)). Departure from the
/// paper, which assumes θ̇ and θ̈ measured (Assumption 3): unlike the sliding-mode
/// differentiator, a count of quantisation or noise moves the estimate by a bounded, linear
/// amount below the observer's bandwidth, so the loop's stiff gains near e = 0 see a smooth
/// angle instead of counts. With d held constant (ω_d = 0, the default: ℓ's last entry 0,
/// the three-state observer) a slowly varying d is estimated 3/ω late; a slow fourth pole
/// follows its rate (README, Control: what it gains and where it hunts).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Observer {
    x: [[f64; 4]; 2],
    /// ℓ per axis and the (period, bandwidth, ḋ's bandwidth) it was computed for.
    gain: [[f64; 4]; 2],
    made_for: [(f64, f64, f64); 2],
    started: bool,
}

impl Observer {
    /// The gain ℓ placing the error's poles at e^(-ωT) (triple) and e^(-ω_d T). Computed
    /// in the states scaled by T^i ([θ, Tθ̇, T²d, T³ḋ], where A has no T), which keeps O
    /// well conditioned at any period.
    pub fn gain(period_s: f64, bandwidth_rad_s: f64, drift_bandwidth_rad_s: f64) -> [f64; 4] {
        use nalgebra::{Matrix4, RowVector4, Vector4};
        let a = Matrix4::new(1.0, 1.0, 0.5, 1.0 / 6.0, 0.0, 1.0, 1.0, 0.5, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        let c = RowVector4::new(1.0, 0.0, 0.0, 0.0);
        let ca = c * a;
        let o = Matrix4::from_rows(&[ca, ca * a, ca * a * a, ca * a * a * a]);
        let shifted = |w: f64| a - Matrix4::identity() * (-w * period_s).exp();
        let fast = shifted(bandwidth_rad_s);
        let phi = fast * fast * fast * shifted(drift_bandwidth_rad_s);
        let l = o.try_inverse().map_or(Vector4::zeros(), |inv| phi * inv * Vector4::new(0.0, 0.0, 0.0, 1.0));
        let t = period_s;
        // ω_d = 0: φ's last factor is A - I, whose last row is zero, so ℓ's last entry is
        // exactly 0 and ḋ is never corrected (the three-state observer).
        [l[0], l[1] / t, l[2] / (t * t), l[3] / (t * t * t)]
    }

    /// The angles sampled now, each axis observed at its own bandwidth; returns (θ, θ̇, d)
    /// estimated at this instant.
    pub fn correct(&mut self, theta: &Axes, period_s: f64, bandwidth_rad_s: [f64; 2], drift_bandwidth_rad_s: f64) -> (Axes, Axes, Axes) {
        for i in 0..2 {
            let made_for = (period_s, bandwidth_rad_s[i], drift_bandwidth_rad_s);
            if self.made_for[i] != made_for {
                self.gain[i] = Self::gain(period_s, bandwidth_rad_s[i], drift_bandwidth_rad_s);
                self.made_for[i] = made_for;
            }
        }
        if !self.started {
            self.x = [[theta[0], 0.0, 0.0, 0.0], [theta[1], 0.0, 0.0, 0.0]];
            self.started = true;
        }
        for i in 0..2 {
            let r = theta[i] - self.x[i][0];
            for (x, l) in self.x[i].iter_mut().zip(self.gain[i]) {
                *x += l * r;
            }
        }
        let col = |j: usize| Axes::new(self.x[0][j], self.x[1][j]);
        (col(0), col(1), col(2))
    }

    /// Advance one period under the known acceleration `known`.
    pub fn predict(&mut self, known: &Axes, period_s: f64) {
        let t = period_s;
        for i in 0..2 {
            let [th, w, d, r] = self.x[i];
            let accel = known[i] + d;
            self.x[i] = [th + t * w + t * t * (0.5 * accel + t * r / 6.0), w + t * accel + 0.5 * t * t * r, d + t * r, r];
        }
    }
}

/// Backward differences of the sampled angles.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BackwardDifference {
    previous: Option<(Axes, Axes)>,
}

impl BackwardDifference {
    pub fn update(&mut self, theta: &Axes, period_s: f64) -> (Axes, Axes) {
        let (rate, accel) = match self.previous {
            Some((th, rate)) => {
                let r = (theta - th) / period_s;
                (r, (r - rate) / period_s)
            }
            None => (Axes::zeros(), Axes::zeros()),
        };
        self.previous = Some((*theta, rate));
        (rate, accel)
    }
}

/// The controller's rate estimator, built from a [`DifferentiatorConfig`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RateEstimator {
    Levant { state: Levant, lipschitz: f64, steady: Option<f64>, model_input: bool, error_rad: Axes },
    Observer { state: Observer, bandwidth_rad_s: [f64; 2], drift_bandwidth_rad_s: f64, filter_angle: bool, angle: Option<Axes> },
    BackwardDifference(BackwardDifference),
}

impl RateEstimator {
    pub fn new(config: &DifferentiatorConfig) -> Self {
        match *config {
            DifferentiatorConfig::Levant { lipschitz_rad_s3, model_input, steady_lipschitz_rad_s3 } => Self::Levant {
                state: Levant::default(),
                lipschitz: lipschitz_rad_s3,
                steady: steady_lipschitz_rad_s3,
                model_input,
                error_rad: Axes::from_element(f64::INFINITY),
            },
            DifferentiatorConfig::Observer { bandwidth_rad_s, pitch_bandwidth_rad_s, filter_angle, drift_bandwidth_rad_s } => Self::Observer {
                state: Observer::default(),
                bandwidth_rad_s: [bandwidth_rad_s, pitch_bandwidth_rad_s.unwrap_or(bandwidth_rad_s)],
                drift_bandwidth_rad_s,
                filter_angle,
                angle: None,
            },
            DifferentiatorConfig::BackwardDifference => Self::BackwardDifference(BackwardDifference::default()),
        }
    }

    /// The angle the law should use in place of the encoder's, if this estimator filters it.
    pub fn filtered_angle(&self) -> Option<Axes> {
        match self {
            Self::Observer { filter_angle: true, angle, .. } => *angle,
            _ => None,
        }
    }

    /// (θ̇, θ̈) at the instant `theta` was sampled, the last period's `applied_nm` known.
    pub fn estimate(&mut self, model: &RigidBodyModel, theta: &Axes, applied_nm: &Axes, period_s: f64) -> (Axes, Axes) {
        match self {
            Self::Levant { state, lipschitz, steady, model_input, error_rad } => {
                let (top, e) = (*lipschitz, *error_rad);
                let l = |i: usize| match *steady {
                    // Linear in |e1| up to the settling tolerance: no step in L.
                    Some(s) => s + (top - s) * (e[i].abs() / SETTLED_ERROR_RAD).min(1.0),
                    None => top,
                };
                let (rate, unexplained) = state.estimate(theta, [l(0), l(1)]);
                let known = if *model_input { model_acceleration(model, theta, &rate, applied_nm) } else { Axes::zeros() };
                (rate, unexplained + known)
            }
            Self::Observer { state, bandwidth_rad_s, drift_bandwidth_rad_s, angle, .. } => {
                let (th, rate, unexplained) = state.correct(theta, period_s, *bandwidth_rad_s, *drift_bandwidth_rad_s);
                *angle = Some(th);
                (rate, unexplained + model_acceleration(model, &th, &rate, applied_nm))
            }
            Self::BackwardDifference(b) => b.update(theta, period_s),
        }
    }

    /// After the law: advance the estimate over the coming period under `command_nm`.
    pub fn propagate(&mut self, model: &RigidBodyModel, theta: &Axes, rate: &Axes, command_nm: &Axes, period_s: f64) {
        match self {
            Self::Levant { state, model_input, .. } => {
                let known = if *model_input { model_acceleration(model, theta, rate, command_nm) } else { Axes::zeros() };
                state.propagate(&known, period_s);
            }
            Self::Observer { state, .. } => state.predict(&model_acceleration(model, theta, rate, command_nm), period_s),
            Self::BackwardDifference(_) => {}
        }
    }

    /// The tracking error of the last step, which schedules L.
    pub fn set_tracking_error(&mut self, e1_rad: &Axes) {
        if let Self::Levant { error_rad, .. } = self {
            *error_rad = if crate::math::all_finite(e1_rad.as_slice()) { *e1_rad } else { Axes::from_element(f64::INFINITY) };
        }
    }

    pub fn reset(&mut self) {
        match self {
            Self::Levant { state, error_rad, .. } => {
                *state = Levant::default();
                *error_rad = Axes::from_element(f64::INFINITY);
            }
            Self::Observer { state, angle, .. } => {
                *state = Observer::default();
                *angle = None;
            }
            Self::BackwardDifference(b) => *b = BackwardDifference::default(),
        }
    }
}

/// f + g u of the nominal model (2.16); zero where the model is singular.
fn model_acceleration(model: &RigidBodyModel, theta: &Axes, rate: &Axes, torque_nm: &Axes) -> Axes {
    model.state_space(theta, rate).map_or(Axes::zeros(), |ss| ss.drift + ss.gain * torque_nm)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The error map (I - ℓC)A has its poles at e^(-ωT) (triple) and e^(-ω_d T): its
    /// characteristic polynomial, evaluated at a few z (in the scaled states, where the
    /// map's entries are of order one), is (z - p)³ (z - p_d).
    #[test]
    fn the_observer_puts_its_poles_where_asked() {
        use nalgebra::{Matrix4, RowVector4, Vector4};
        for (t, w, wd) in [(1e-3, 100.0, 3.0), (1e-4, 500.0, 10.0), (5e-3, 30.0, 30.0), (1e-3, 120.0, 0.0)] {
            let l = Observer::gain(t, w, wd);
            let a = Matrix4::new(1.0, t, 0.5 * t * t, t * t * t / 6.0, 0.0, 1.0, t, 0.5 * t * t, 0.0, 0.0, 1.0, t, 0.0, 0.0, 0.0, 1.0);
            let e = (Matrix4::identity() - Vector4::new(l[0], l[1], l[2], l[3]) * RowVector4::new(1.0, 0.0, 0.0, 0.0)) * a;
            let d = Matrix4::from_diagonal(&Vector4::new(1.0, t, t * t, t * t * t));
            let scaled = d * e * d.try_inverse().unwrap();
            let (p, pd) = ((-w * t).exp(), (-wd * t).exp());
            for z in [0.0, 0.5, -1.0, 2.0, 0.9] {
                let det = (Matrix4::identity() * z - scaled).determinant();
                let want = (z - p).powi(3) * (z - pd);
                assert!((det - want).abs() < 1e-9, "T {t}, ω {w}, ω_d {wd}, z {z}: {det} vs {want}");
            }
        }
        // ω_d = 0: the three-state observer's gain, ḋ never corrected.
        let l = Observer::gain(1e-3, 120.0, 0.0);
        assert_eq!(l[3], 0.0);
        assert!((l[0] - (1.0 - (-0.12f64).exp().powi(3))).abs() < 1e-12, "ℓ0 = 1 - p³: {l:?}");
    }

    /// A ramp in the unexplained acceleration: followed without lag with ḋ estimated; held
    /// constant, d comes about 3/ω late.
    #[test]
    fn the_observer_follows_a_drifting_acceleration_with_its_fourth_state() {
        let (t, rate, w) = (1e-3, 0.5, 100.0);
        let run = |wd: f64| {
            let mut obs = Observer::default();
            let mut last = Axes::zeros();
            // θ = rate t³/6: d = rate t.
            for k in 0..8000 {
                let time = k as f64 * t;
                let th = rate * time.powi(3) / 6.0;
                last = obs.correct(&Axes::new(th, th), t, [w; 2], wd).2;
                obs.predict(&Axes::zeros(), t);
            }
            let d = rate * 7999.0 * t;
            d - last[0]
        };
        assert!(run(3.0).abs() < 1e-6, "with ḋ: d late by {:e}", run(3.0));
        let lag = run(0.0) / rate;
        assert!((lag - 3.0 / w).abs() < 0.2 * 3.0 / w, "without ḋ: {lag} s late, not about 3/ω");
    }

    /// An unmodelled constant acceleration: the observer learns it, and the angle and rate
    /// converge to the truth exactly (no steady lag on a parabola), with ḋ or without (8 s,
    /// for ḋ's slow pole).
    #[test]
    fn the_observer_follows_an_unexplained_acceleration_without_lag() {
        let (t, accel) = (1e-3, 0.7);
        let truth = |k: f64| (0.3 + 0.5 * accel * (k * t).powi(2), accel * k * t);
        for drift in [0.0, 3.0] {
            let mut obs = Observer::default();
            let mut last = (Axes::zeros(), Axes::zeros(), Axes::zeros());
            for k in 0..8000 {
                let (th, _) = truth(k as f64);
                last = obs.correct(&Axes::new(th, -th), t, [120.0; 2], drift);
                obs.predict(&Axes::zeros(), t);
            }
            let (th, rate) = truth(7999.0);
            assert!((last.0[0] - th).abs() < 1e-9 && (last.0[1] + th).abs() < 1e-9, "ω_d {drift}: angle {:?} vs {th}", last.0);
            assert!((last.1[0] - rate).abs() < 1e-6, "ω_d {drift}: rate {:?} vs {rate}", last.1);
            assert!((last.2[0] - accel).abs() < 1e-6 && (last.2[1] + accel).abs() < 1e-6, "ω_d {drift}: unexplained {:?}", last.2);
        }
    }

    /// A still axis read through one count of noise: the observer's angle moves far less
    /// than the reading, which is what the loop's stiff gain on e1 sees.
    #[test]
    fn the_observers_angle_is_quieter_than_the_encoder() {
        let (t, q) = (1e-3, std::f64::consts::TAU / (1u64 << 20) as f64);
        let mut obs = Observer::default();
        let mut state = 12345u64;
        let mut noise = || {
            // A uniform count of noise (xorshift): deterministic, no dependency.
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state as f64 / u64::MAX as f64 - 0.5) * 2.0 * q
        };
        let (mut raw, mut filtered) = (0.0, 0.0);
        for k in 0..5000 {
            let reading = 1.0 + noise();
            let (th, _, _) = obs.correct(&Axes::new(reading, reading), t, [DEFAULT_OBSERVER_BANDWIDTH_RAD_S; 2], DEFAULT_DRIFT_BANDWIDTH_RAD_S);
            obs.predict(&Axes::zeros(), t);
            if k >= 1000 {
                raw += (reading - 1.0).powi(2);
                filtered += (th[0] - 1.0).powi(2);
            }
        }
        assert!(filtered < raw / 4.0, "filtered {filtered:e} vs raw {raw:e} (sums of squares)");
    }
}
