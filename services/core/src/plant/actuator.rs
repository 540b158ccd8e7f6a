//! What a servo drive puts between a torque command and the mechanism: a transport delay
//! of whole control periods, a first-order torque (current) loop, and the joints'
//! friction. The paper takes u to act at once and exactly (Section 2); a drive in cyclic
//! synchronous torque mode applies the command of cycle k during cycle k + 1, through a
//! current loop of a millisecond or two. The simulator applies [`ActuatorState`] as the
//! truth; the controller runs the same model of the delay and lag as its knowledge.

use serde::{Deserialize, Serialize};

use crate::Axes;
use crate::config::{ConfigError, ensure};

/// Longest transport delay a station may declare, control periods.
pub const MAX_DELAY_PERIODS: u32 = 8;

/// The drive between command and mechanism.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ActuatorConfig {
    /// Whole control periods from a command to the start of its action (0: at once, the
    /// paper's zero-order hold; 1: a CiA 402 drive in cyclic synchronous torque mode).
    pub delay_periods: u32,
    /// Time constant of the drive's torque loop, s: the torque follows its (delayed) command
    /// as dτ/dt = (u - τ)/τ_lag. 0: at once.
    pub torque_lag_s: f64,
}

impl ActuatorConfig {
    pub fn validate(&self, field: &str) -> Result<(), ConfigError> {
        ensure(
            self.delay_periods <= MAX_DELAY_PERIODS,
            format!("{field}.delay_periods"),
            format!("must be at most {MAX_DELAY_PERIODS}"),
        )?;
        ensure(
            self.torque_lag_s.is_finite() && (0.0..=0.1).contains(&self.torque_lag_s),
            format!("{field}.torque_lag_s"),
            "must be in [0, 0.1] s",
        )
    }
}

/// The torque over one control period: it starts at `start_nm` and approaches `input_nm`
/// (the delayed command) with time constant `lag_s`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TorqueSpan {
    pub start_nm: Axes,
    pub input_nm: Axes,
    pub lag_s: f64,
}

impl TorqueSpan {
    /// The torque `s` seconds into the period.
    #[inline]
    pub fn at(&self, s: f64) -> Axes {
        if self.lag_s <= 0.0 {
            return self.input_nm;
        }
        self.input_nm + (self.start_nm - self.input_nm) * (-s / self.lag_s).exp()
    }

    /// The mean torque over the first `period_s` seconds.
    #[inline]
    pub fn mean(&self, period_s: f64) -> Axes {
        if self.lag_s <= 0.0 {
            return self.input_nm;
        }
        let w = self.lag_s / period_s * (1.0 - (-period_s / self.lag_s).exp());
        self.input_nm + (self.start_nm - self.input_nm) * w
    }
}

/// Delay line and torque loop, period by period. Fixed size: allocates nothing.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActuatorState {
    config: ActuatorConfig,
    /// Commands issued and not yet acting, a ring of `delay_periods` entries.
    queue: [Axes; MAX_DELAY_PERIODS as usize],
    head: usize,
    /// The torque at the start of the coming period, N m.
    torque_nm: Axes,
}

impl ActuatorState {
    pub fn new(config: ActuatorConfig) -> Self {
        let mut config = config;
        config.delay_periods = config.delay_periods.min(MAX_DELAY_PERIODS);
        Self { config, queue: [Axes::zeros(); MAX_DELAY_PERIODS as usize], head: 0, torque_nm: Axes::zeros() }
    }

    /// Takes `command_nm` at the start of a period of `period_s`; returns the torque over
    /// that period, and moves to its end.
    pub fn issue(&mut self, command_nm: &Axes, period_s: f64) -> TorqueSpan {
        let input = self.enqueue(command_nm);
        let span = TorqueSpan { start_nm: self.torque_nm, input_nm: input, lag_s: self.config.torque_lag_s };
        self.torque_nm = span.at(period_s);
        span
    }

    fn enqueue(&mut self, command_nm: &Axes) -> Axes {
        let d = self.config.delay_periods as usize;
        if d == 0 {
            return *command_nm;
        }
        let out = self.queue[self.head];
        self.queue[self.head] = *command_nm;
        self.head = (self.head + 1) % d;
        out
    }

    /// The torque acting now, N m.
    pub fn torque_nm(&self) -> Axes {
        self.torque_nm
    }

    /// Forgets the history: every queued command and the torque itself become `torque_nm`
    /// (a drive that held the mechanism with it).
    pub fn reset(&mut self, torque_nm: &Axes) {
        self.queue = [*torque_nm; MAX_DELAY_PERIODS as usize];
        self.head = 0;
        self.torque_nm = *torque_nm;
    }
}

/// Joint friction per axis: Coulomb, static (stiction) with a Stribeck fall to Coulomb,
/// and viscous.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FrictionConfig {
    pub coulomb_nm: [f64; 2],
    /// Breakaway torque, N m (>= Coulomb; 0 or below Coulomb: Coulomb alone).
    pub stiction_nm: [f64; 2],
    pub viscous_nm_s: [f64; 2],
}

/// Speed over which stiction falls to Coulomb friction (Stribeck velocity), rad/s.
pub const STRIBECK_RAD_S: f64 = 0.01;
/// Speed over which the friction torque reverses, rad/s. A rigid stick-slip model needs a
/// switching integrator; the smooth tanh form (Armstrong-Hélouvry et al., Automatica 30,
/// 1994, with a regularised sign) keeps the fixed-step RK4 and sticks to within this speed.
pub const FRICTION_SMOOTHING_RAD_S: f64 = 1e-3;

impl FrictionConfig {
    /// The friction torque at joint rates `rate`, N m (it opposes the motion).
    #[inline]
    pub fn torque_nm(&self, rate: &Axes) -> Axes {
        let mut out = Axes::zeros();
        for i in 0..2 {
            let v = rate[i];
            let fc = self.coulomb_nm[i];
            let fs = self.stiction_nm[i].max(fc);
            let level = fc + (fs - fc) * (-(v / STRIBECK_RAD_S).powi(2)).exp();
            out[i] = -(level * (v / FRICTION_SMOOTHING_RAD_S).tanh() + self.viscous_nm_s[i] * v);
        }
        out
    }

    pub fn is_none(&self) -> bool {
        *self == Self::default()
    }

    pub fn validate(&self, field: &str) -> Result<(), ConfigError> {
        for (v, name) in [(self.coulomb_nm, "coulomb_nm"), (self.stiction_nm, "stiction_nm"), (self.viscous_nm_s, "viscous_nm_s")] {
            ensure(
                v.iter().all(|x| x.is_finite() && (0.0..=1e3).contains(x)),
                format!("{field}.{name}"),
                "must be in [0, 1000]",
            )?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_one_period_delay_applies_the_previous_command() {
        let mut a = ActuatorState::new(ActuatorConfig { delay_periods: 1, torque_lag_s: 0.0 });
        assert_eq!(a.issue(&Axes::new(1.0, 2.0), 1e-3).input_nm, Axes::zeros());
        assert_eq!(a.issue(&Axes::new(3.0, 4.0), 1e-3).input_nm, Axes::new(1.0, 2.0));
        let mut a = ActuatorState::new(ActuatorConfig { delay_periods: 3, torque_lag_s: 0.0 });
        let got: Vec<f64> = (1..=6).map(|k| a.issue(&Axes::new(k as f64, 0.0), 1e-3).input_nm[0]).collect();
        assert_eq!(got, [0.0, 0.0, 0.0, 1.0, 2.0, 3.0]);
    }

    #[test]
    fn the_lag_is_first_order_and_its_mean_is_exact() {
        let mut a = ActuatorState::new(ActuatorConfig { delay_periods: 0, torque_lag_s: 2e-3 });
        let s = a.issue(&Axes::new(10.0, 0.0), 1e-3);
        assert!((a.torque_nm()[0] - 10.0 * (1.0 - (-0.5f64).exp())).abs() < 1e-12);
        // The mean against a fine Riemann sum.
        let n = 100_000;
        let sum: f64 = (0..n).map(|i| s.at((i as f64 + 0.5) * 1e-3 / n as f64)[0]).sum::<f64>() / n as f64;
        assert!((s.mean(1e-3)[0] - sum).abs() < 1e-9);
    }

    #[test]
    fn friction_opposes_motion_and_sticks_below_breakaway() {
        let f = FrictionConfig { coulomb_nm: [5.0; 2], stiction_nm: [6.0; 2], viscous_nm_s: [2.0; 2] };
        let t = f.torque_nm(&Axes::new(1.0, -1.0));
        assert!((t[0] + 7.0).abs() < 1e-9 && (t[1] - 7.0).abs() < 1e-9);
        assert!(f.torque_nm(&Axes::new(0.005, 0.0))[0] < -5.5); // near breakaway
        assert_eq!(f.torque_nm(&Axes::zeros()), Axes::zeros());
    }
}
