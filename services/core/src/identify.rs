//! Online identification of the mechanism's inertia: how far the true M and C of (2.10)
//! are off the model's, from the torque that acted and the encoder angles.
//!
//! Not in the paper, which takes M(θ) as known to 20 % (Section 5). A real scanner's
//! inertia is off by more (payload, cabling, covers: -30 % to +50 % in `real`), and the
//! loop gain of every law scales with the model's inertia over the true one, so a light
//! mechanism runs at up to 1.4x the gain its observer was chosen for (README, Control).
//!
//! The plant of (2.10) with friction and the disturbance lumped per axis,
//!
//!   ρ (M θ̈ + C θ̇)_i + γ G_i + v_i θ̇_i + c_i sgn θ̇_i + b_i = τ_i,
//!
//! is linear in p = [ρ, γ, v, c, b]. Both sides are passed through the same third-order
//! low-pass F = a³/(s + a)³, discretised exactly under zero-order hold on the samples, so θ̈
//! comes from F's states (s²F θ), never from differencing counts, and the torque and the
//! angles carry the same filter's lag (to within half a period: the reported torque acted
//! over the period before its sample). Least squares over the samples where an axis accelerates
//! (|s²F θ| above a threshold) gives ρ̂; M and C of the model times ρ̂ are the controller's
//! model from then on (G stays the model's: its error is the TDDO's to reject).
//! Approximations: F[M θ̈ + C θ̇] is taken as M(F θ) s²F θ + C(F θ, sF θ) sF θ, M and C
//! changing little over 3/a.
//!
//! The gains envelope checks the loop for a true-over-model inertia anywhere in the
//! station's range (default 0.6 to 2.0); with the model at ρ̂ M that holds while ρ̂ is within
//! those factors of the truth, far wider than the 3 % the tests hold it to.

use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

use crate::Axes;
use crate::plant::RigidBodyModel;

/// Settings of [`InertiaIdentifier`] (a station file's `[inertia_identification]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IdentificationConfig {
    /// Identify the inertia and use it. Off: the model's inertia, always (the paper's);
    /// the pitch's observer then does better at 120 rad/s than at its default 200 (README).
    pub enabled: bool,
    /// Corner a of the regression's filter, rad/s: low enough that the encoder's counts
    /// vanish from s²F θ, high enough that M(θ) is constant over 3/a.
    pub filter_rad_s: f64,
    /// |s²F θ| above which a sample excites the inertia, rad/s².
    pub excitation_rad_s2: f64,
    /// Exciting samples before the estimate is used.
    pub min_samples: u32,
    /// How fast the model follows a new estimate, s (first order: no torque step).
    pub follow_s: f64,
}

impl Default for IdentificationConfig {
    fn default() -> Self {
        Self::ON
    }
}

impl IdentificationConfig {
    /// Off (for serde's default).
    pub fn off() -> Self {
        Self::OFF
    }

    /// On, with the settings README, Control measured.
    pub const ON: Self = Self { enabled: true, filter_rad_s: 60.0, excitation_rad_s2: 2.0, min_samples: 200, follow_s: 0.05 };

    /// Off: the paper's known model.
    pub const OFF: Self = Self { enabled: false, ..Self::ON };

    pub fn validate(&self) -> Result<(), crate::config::ConfigError> {
        use crate::config::ensure;
        let f = "inertia_identification";
        ensure(self.filter_rad_s.is_finite() && (1.0..=1000.0).contains(&self.filter_rad_s), format!("{f}.filter_rad_s"), "must be in [1, 1000] rad/s")?;
        ensure(self.excitation_rad_s2.is_finite() && self.excitation_rad_s2 > 0.0, format!("{f}.excitation_rad_s2"), "must be finite and > 0")?;
        ensure(self.min_samples >= 10, format!("{f}.min_samples"), "must be >= 10")?;
        ensure(self.follow_s.is_finite() && self.follow_s >= 0.0, format!("{f}.follow_s"), "must be finite and >= 0")
    }
}

/// Parameters: ρ, γ, then v, c, b for azimuth and for pitch.
const P: usize = 8;

/// F = a³/(s + a)³ as three first-order stages, exact under zero-order hold.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Filter3 {
    /// State update x⁺ = A x + B u (lower triangular).
    a: [[f64; 3]; 3],
    b: [f64; 3],
    corner: f64,
}

impl Filter3 {
    fn new(corner: f64, period_s: f64) -> Self {
        let x = corner * period_s;
        let q = (-x).exp();
        Self {
            a: [[q, 0.0, 0.0], [x * q, q, 0.0], [0.5 * x * x * q, x * q, q]],
            b: [1.0 - q, 1.0 - q - x * q, 1.0 - q - x * q - 0.5 * x * x * q],
            corner,
        }
    }

    fn step(&self, s: &mut [f64; 3], u: f64) {
        let [x1, x2, x3] = *s;
        let a = &self.a;
        *s = [a[0][0] * x1 + self.b[0] * u, a[1][0] * x1 + a[1][1] * x2 + self.b[1] * u, a[2][0] * x1 + a[2][1] * x2 + a[2][2] * x3 + self.b[2] * u];
    }

    /// (F u, s F u, s² F u) from the states.
    fn outputs(&self, s: &[f64; 3]) -> (f64, f64, f64) {
        let a = self.corner;
        (s[2], a * (s[1] - s[2]), a * a * (s[0] - 2.0 * s[1] + s[2]))
    }
}

/// Time the controller's rates get to converge before the filters start, s.
const WARMUP_S: f64 = 0.03;

/// F's start is a guess (the angle on a parabola, the torque constant); the guess's error
/// decays as (a t)²/2 e^(-a t), 4.5 % of its size at t = 6/a. Samples before that are not
/// used: taken from t = 0, they put the study's ρ̂ 15 % to 30 % off (README, Control).
const START_TRANSIENT_CORNERS: f64 = 6.0;

/// Signals through F: θ, τ, G of the model, sgn θ̇, 1, per axis.
const SIGNALS: usize = 5;

/// See the module documentation. Fixed size; allocates nothing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InertiaIdentifier {
    config: IdentificationConfig,
    range: [f64; 2],
    filter: Filter3,
    period_s: f64,
    states: [[[f64; 3]; SIGNALS]; 2],
    started: bool,
    warm: u32,
    since_start: u32,
    last_t_s: Option<f64>,
    normal: SMatrix<f64, P, P>,
    rhs: SVector<f64, P>,
    samples: u32,
    estimate: Option<f64>,
    /// The ratio the controller's model carries now.
    applied: f64,
}

impl InertiaIdentifier {
    /// `range`: the true-over-model inertia the station is built for; the estimate stays in it.
    pub fn new(config: IdentificationConfig, range: [f64; 2], period_s: f64) -> Self {
        Self {
            config,
            range,
            filter: Filter3::new(config.filter_rad_s, period_s),
            period_s,
            states: [[[0.0; 3]; SIGNALS]; 2],
            started: false,
            warm: 0,
            since_start: 0,
            last_t_s: None,
            normal: SMatrix::zeros(),
            rhs: SVector::zeros(),
            samples: 0,
            estimate: None,
            applied: 1.0,
        }
    }

    /// The least-squares ρ̂ once enough samples excited it, within the range.
    pub fn estimate(&self) -> Option<f64> {
        self.estimate
    }

    /// True over model inertia the controller's model uses now (1 until identified).
    pub fn applied_ratio(&self) -> f64 {
        self.applied
    }

    pub fn exciting_samples(&self) -> u32 {
        self.samples
    }

    /// Forget the filters' history (a broken stream of samples); the estimate stays.
    pub fn restart(&mut self) {
        self.started = false;
        self.warm = 0;
        self.last_t_s = None;
    }

    /// One sample at plant time `t_s`: the angles `theta`, the rates and accelerations the
    /// controller estimates (`theta_dot`'s signs, and both for F's start), the torque acting
    /// at the sample instant `torque_nm`, under the controller's nominal `model`. Returns
    /// the ratio the model should carry from now on.
    pub fn update(&mut self, model: &RigidBodyModel, t_s: f64, theta: &Axes, theta_dot: &Axes, theta_ddot: &Axes, torque_nm: &Axes) -> f64 {
        let finite = |v: &Axes| v.iter().all(|x| x.is_finite());
        if !(t_s.is_finite() && finite(theta) && finite(theta_dot) && finite(theta_ddot) && finite(torque_nm)) {
            self.started = false;
            self.warm = 0;
            self.last_t_s = None;
            return self.applied;
        }
        // F is discretised for one period between samples: a sample the controller missed
        // (a late cycle of the hard loop) would read as a jump in θ, a spike in s²F θ that
        // outweighs a whole move in the sums. F starts again instead.
        if self.last_t_s.is_some_and(|last| ((t_s - last) - self.period_s).abs() > 0.1 * self.period_s) {
            self.started = false;
        }
        self.last_t_s = Some(t_s);
        if (self.warm as f64) * self.period_s < WARMUP_S {
            // The controller's rates converge first.
            self.warm += 1;
            return self.applied;
        }
        let gravity = model.gravity(theta);
        let inputs = |i: usize| [theta[i], torque_nm[i], gravity[i], crate::math::sgn(theta_dot[i]), 1.0];
        if !self.started {
            // As if the angle had followed a parabola and every other input had been
            // constant: F's states then agree with the equation of motion from the start.
            // Stage k of F lags a parabola by k v/a - k(k+1)/2 α/a².
            let a = self.filter.corner;
            for i in 0..2 {
                for (s, u) in self.states[i].iter_mut().zip(inputs(i)) {
                    *s = [u; 3];
                }
                let (v, acc) = (theta_dot[i], theta_ddot[i]);
                for (k, x) in self.states[i][0].iter_mut().enumerate() {
                    let k = (k + 1) as f64;
                    *x += -k * v / a + 0.5 * k * (k + 1.0) * acc / (a * a);
                }
            }
            self.started = true;
            self.since_start = 0;
        }
        self.accumulate(model);
        for i in 0..2 {
            let u = inputs(i);
            for (s, u) in self.states[i].iter_mut().zip(u) {
                self.filter.step(s, u);
            }
        }
        self.follow();
        self.applied
    }

    /// Adds the current filtered sample to the normal equations if it excites the inertia.
    fn accumulate(&mut self, model: &RigidBodyModel) {
        let out = |i: usize, k: usize| self.filter.outputs(&self.states[i][k]);
        let (th0, w0, a0) = out(0, 0);
        let (th1, w1, a1) = out(1, 0);
        self.since_start = self.since_start.saturating_add(1);
        let excited = a0.abs().max(a1.abs()) > self.config.excitation_rad_s2;
        if !excited || (self.since_start as f64) * self.period_s < START_TRANSIENT_CORNERS / self.filter.corner {
            return;
        }
        let theta = Axes::new(th0, th1);
        let rate = Axes::new(w0, w1);
        let inertial = model.mass(&theta) * Axes::new(a0, a1) + model.coriolis(&theta, &rate) * rate;
        let row = |i: usize| {
            let mut phi = SVector::<f64, P>::zeros();
            phi[0] = inertial[i];
            phi[1] = out(i, 2).0;
            phi[2 + 3 * i] = out(i, 0).1;
            phi[3 + 3 * i] = out(i, 3).0;
            phi[4 + 3 * i] = out(i, 4).0;
            (phi, out(i, 1).0)
        };
        let rows = [row(0), row(1)];
        if !rows.iter().all(|(phi, y)| y.is_finite() && phi.iter().all(|v| v.is_finite())) {
            return;
        }
        for (phi, y) in rows {
            self.normal += phi * phi.transpose();
            self.rhs += phi * y;
        }
        self.samples = self.samples.saturating_add(1);
        if self.samples >= self.config.min_samples {
            self.solve();
        }
    }

    fn solve(&mut self) {
        // A light ridge keeps the regressors that one move does not separate (a bias and
        // a friction that does not change sign) from making the system singular.
        let scale = self.normal.diagonal().max().max(1e-12);
        let regularised = self.normal + SMatrix::<f64, P, P>::identity() * (1e-9 * scale);
        if let Some(ch) = regularised.cholesky() {
            let p = ch.solve(&self.rhs);
            if p[0].is_finite() {
                // max then min: no panic on a range that validation would refuse.
                self.estimate = Some(p[0].max(self.range[0]).min(self.range[1]));
            }
        }
    }

    fn follow(&mut self) {
        let Some(target) = self.estimate else { return };
        let k = if self.config.follow_s > 0.0 { (self.period_s / self.config.follow_s).min(1.0) } else { 1.0 };
        self.applied += (target - self.applied) * k;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::plant::{ActuatorConfig, EncoderConfig, FrictionConfig, PlantConfig, Simulator};

    const T: f64 = 1e-3;

    /// The real loop's plant (encoders with a count of noise, the drive's delay and torque
    /// loop, friction, the paper's disturbance) at `ratio` of the model's inertia, driven
    /// open loop by a torque that swings both axes around holding gravity (1.2x the
    /// model's: τ = G of (2.10) holds it), from `x0`.
    /// Every `missed`-th sample never reaches the identifier (a late cycle of the hard loop).
    fn identify_open_loop(ratio: f64, x0: [f64; 4], swing: f64, missed: Option<u64>) -> InertiaIdentifier {
        let config = PlantConfig {
            inertia_ratio: Some(ratio),
            encoder: Some(EncoderConfig { noise_counts_rms: 1.0, ..EncoderConfig::default() }),
            actuator: ActuatorConfig { delay_periods: 1, torque_lag_s: 1.5e-3 },
            friction: FrictionConfig { coulomb_nm: [5.0; 2], stiction_nm: [6.0; 2], viscous_nm_s: [2.0; 2] },
            ..PlantConfig::paper()
        };
        let model = config.nominal;
        let mut plant = Simulator::new(&config, crate::State4::from(x0));
        let mut id = InertiaIdentifier::new(IdentificationConfig::default(), [0.3, 3.0], T);
        let mut last = None;
        for k in 0..3000 {
            let t = k as f64 * T;
            let m = plant.measure();
            let rate = last.map_or(Axes::zeros(), |l: Axes| (m.theta_rad - l) / T);
            last = Some(m.theta_rad);
            if missed.is_none_or(|n| k % n != 0) {
                id.update(&model, m.t_s, &m.theta_rad, &rate, &Axes::zeros(), &m.applied_torque_nm);
            }
            let hold = model.gravity(&m.theta_rad) * 1.2;
            let tau = hold + Axes::new(60.0 * swing * (3.0 * swing * t).sin(), 15.0 * swing * (4.0 * swing * t).sin());
            plant.advance_to(&tau, (k + 1) as f64 * T);
        }
        id
    }

    #[test]
    fn finds_the_inertia_behind_the_real_drive() {
        for ratio in [0.7, 1.0, 1.5] {
            for (x0, swing) in [([0.3, 1.5, 0.0, 0.0], 1.0), ([1.5, 1.3, 0.1, 6.0], 3.0)] {
                let id = identify_open_loop(ratio, x0, swing, None);
                let est = id.estimate().expect("the swing excites the inertia");
                assert!((est / ratio - 1.0).abs() < 0.02, "ratio {ratio} from {x0:?}: identified {est}");
                // The model follows it without a step.
                assert!((id.applied_ratio() / est - 1.0).abs() < 1e-3, "{} vs {est}", id.applied_ratio());
            }
        }
    }

    /// Samples the controller missed (every 251st, a late cycle each) leave it within 2 %:
    /// F starts again after each instead of reading the gap as a jump in θ.
    #[test]
    fn missed_samples_do_not_bias_it() {
        for ratio in [0.7, 1.5] {
            let id = identify_open_loop(ratio, [0.3, 1.5, 0.0, 0.0], 3.0, Some(251));
            let est = id.estimate().expect("excited between the misses");
            assert!((est / ratio - 1.0).abs() < 0.02, "ratio {ratio}: identified {est}");
        }
    }

    #[test]
    fn at_rest_it_keeps_the_model() {
        let model = RigidBodyModel::paper();
        let mut id = InertiaIdentifier::new(IdentificationConfig::default(), [0.5, 2.0], T);
        let theta = Axes::new(0.2, 1.0);
        let hold = model.gravity(&theta);
        for k in 0..5000 {
            assert_eq!(id.update(&model, k as f64 * T, &theta, &Axes::zeros(), &Axes::zeros(), &hold), 1.0);
        }
        assert_eq!(id.estimate(), None);
        assert_eq!(id.exciting_samples(), 0);
    }

    #[test]
    fn a_bad_sample_changes_nothing_and_the_range_holds() {
        let mut id = identify_open_loop(1.5, [0.3, 1.5, 0.0, 0.0], 1.0, None);
        let before = (id.estimate(), id.applied_ratio(), id.exciting_samples());
        let model = RigidBodyModel::paper();
        let nan = Axes::new(f64::NAN, 0.0);
        assert_eq!(id.update(&model, 3.0, &nan, &Axes::zeros(), &Axes::zeros(), &Axes::zeros()), before.1);
        assert_eq!(id.update(&model, 3.001, &Axes::zeros(), &Axes::zeros(), &Axes::zeros(), &nan), before.1);
        assert_eq!((id.estimate(), id.exciting_samples()), (before.0, before.2));
        // A station built for at most 1.2x never takes more.
        let mut narrow = InertiaIdentifier::new(IdentificationConfig::default(), [0.8, 1.2], T);
        narrow.normal = id.normal;
        narrow.rhs = id.rhs;
        narrow.solve();
        assert_eq!(narrow.estimate(), Some(1.2));
    }

    #[test]
    fn settings_are_checked() {
        assert!(IdentificationConfig::default().validate().is_ok());
        for bad in [
            IdentificationConfig { filter_rad_s: 0.0, ..IdentificationConfig::default() },
            IdentificationConfig { excitation_rad_s2: f64::NAN, ..IdentificationConfig::default() },
            IdentificationConfig { min_samples: 3, ..IdentificationConfig::default() },
            IdentificationConfig { follow_s: -1.0, ..IdentificationConfig::default() },
        ] {
            assert!(bad.validate().is_err(), "{bad:?}");
        }
    }
}
