//! External torque disturbance τ_d (5.6).

use serde::{Deserialize, Serialize};

use crate::Axes;

/// One term `amplitude_nm * sin(frequency_rad_s * t + phase_rad)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sinusoid {
    pub amplitude_nm: f64,
    pub frequency_rad_s: f64,
    #[serde(default)]
    pub phase_rad: f64,
}

/// A sum of sinusoids on each axis. Fixed capacity, so evaluating it never allocates.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields)]
pub struct Disturbance {
    #[serde(default)]
    pub azimuth: Vec<Sinusoid>,
    #[serde(default)]
    pub pitch: Vec<Sinusoid>,
}

impl Disturbance {
    /// τ_d = [2 sin t + 0.5 sin(200πt), cos 2t + 0.5 sin(200πt)] (5.6).
    pub fn paper() -> Self {
        let hundred_hz = Sinusoid { amplitude_nm: 0.5, frequency_rad_s: 200.0 * std::f64::consts::PI, phase_rad: 0.0 };
        Self {
            azimuth: vec![Sinusoid { amplitude_nm: 2.0, frequency_rad_s: 1.0, phase_rad: 0.0 }, hundred_hz],
            pitch: vec![
                Sinusoid { amplitude_nm: 1.0, frequency_rad_s: 2.0, phase_rad: std::f64::consts::FRAC_PI_2 },
                hundred_hz,
            ],
        }
    }

    /// No disturbance.
    pub fn none() -> Self {
        Self::default()
    }

    /// τ_d(t), N m.
    #[inline]
    pub fn at(&self, t_s: f64) -> Axes {
        let sum = |terms: &[Sinusoid]| terms.iter().map(|s| s.amplitude_nm * (s.frequency_rad_s * t_s + s.phase_rad).sin()).sum();
        Axes::new(sum(&self.azimuth), sum(&self.pitch))
    }

    /// Sum of amplitudes per axis: a bound on |τ_d|.
    pub fn bound_nm(&self) -> Axes {
        let sum = |terms: &[Sinusoid]| terms.iter().map(|s| s.amplitude_nm.abs()).sum();
        Axes::new(sum(&self.azimuth), sum(&self.pitch))
    }
}
