//! Bridge -> controller: setpoints, gain sets and mode requests, taken between cycles.

use apdl_core::config::{ConfigError, FixedTimeGains, Gains, PdGains, SofntsmGains};
use iceoryx2::prelude::*;

/// What a [`ControllerCommand`] asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum CommandKind {
    /// Go to and hold `values[0..2]` = [azimuth, pitch], rad.
    HoldAngles = 1,
    /// Swap in `gains`.
    Gains = 2,
    /// Change `mode`.
    Mode = 3,
    /// Point the beam at `target` = [east, north, up (m), their rates (m/s)] in the
    /// station's ENU frame, moving at constant velocity from when the command is applied.
    Target = 4,
}

/// Operating mode of the controller.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u32)]
pub enum Mode {
    /// Track the reference.
    #[default]
    Run = 0,
    /// Hold the angles where the mechanism is now.
    Hold = 1,
    /// Safe torque until the next RUN.
    Estop = 2,
}

impl Mode {
    pub fn from_u32(v: u32) -> Option<Self> {
        match v {
            0 => Some(Self::Run),
            1 => Some(Self::Hold),
            2 => Some(Self::Estop),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Run => "run",
            Self::Hold => "hold",
            Self::Estop => "estop",
        }
    }
}

/// A gain set as fixed-size numbers. `controller`: 1 rnfttsm, 2 nfttsm, 3 sofntsm, 4 pd.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct GainsPayload {
    pub controller: u32,
    pub _pad: u32,
    pub values: [f64; 24],
}

impl Default for GainsPayload {
    fn default() -> Self {
        Self { controller: 0, _pad: 0, values: [0.0; 24] }
    }
}

fn odd_integer(v: f64, field: &str) -> Result<u32, ConfigError> {
    if v.is_finite() && v >= 1.0 && v <= u32::MAX as f64 && v.fract() == 0.0 {
        Ok(v as u32)
    } else {
        Err(ConfigError { field: field.into(), rule: "must be a positive odd integer".into() })
    }
}

impl GainsPayload {
    pub fn encode(g: &Gains) -> Self {
        let mut p = Self::default();
        let mut v: Vec<f64> = Vec::with_capacity(24);
        match g {
            Gains::Rnfttsm(f) | Gains::Nfttsm(f) => {
                p.controller = if matches!(g, Gains::Rnfttsm(_)) { 1 } else { 2 };
                v.extend(f.beta);
                v.extend(f.k1);
                v.extend(f.k2);
                v.extend([f.m, f.n, f.p, f.q].map(f64::from));
                v.extend(f.h);
                v.extend(f.switching_gain);
                v.push(f64::from(u8::from(f.literal)));
                v.push(f.gain_cap);
            }
            Gains::Sofntsm(s) => {
                p.controller = 3;
                v.extend(s.alpha);
                v.push(s.gamma1);
                v.extend(s.lambda);
                v.push(s.gamma2);
                v.extend(s.k_proportional);
                v.extend(s.k_integral_initial);
                v.extend(s.adaptation_rate);
                v.extend(s.dead_zone_rad);
                v.extend(s.k_integral_max);
            }
            Gains::Pd(d) => {
                p.controller = 4;
                v.extend(d.kp);
                v.extend(d.kd);
            }
        }
        p.values[..v.len()].copy_from_slice(&v);
        p
    }

    /// The gain set, not yet validated (call [`Gains::validate`]).
    pub fn decode(&self) -> Result<Gains, ConfigError> {
        let v = &self.values;
        let pair = |i: usize| [v[i], v[i + 1]];
        Ok(match self.controller {
            1 | 2 => {
                let f = FixedTimeGains {
                    beta: pair(0),
                    k1: pair(2),
                    k2: pair(4),
                    m: odd_integer(v[6], "m")?,
                    n: odd_integer(v[7], "n")?,
                    p: odd_integer(v[8], "p")?,
                    q: odd_integer(v[9], "q")?,
                    h: pair(10),
                    switching_gain: pair(12),
                    literal: v[14] != 0.0,
                    gain_cap: v[15],
                };
                if self.controller == 1 { Gains::Rnfttsm(f) } else { Gains::Nfttsm(f) }
            }
            3 => Gains::Sofntsm(SofntsmGains {
                alpha: pair(0),
                gamma1: v[2],
                lambda: pair(3),
                gamma2: v[5],
                k_proportional: pair(6),
                k_integral_initial: pair(8),
                adaptation_rate: pair(10),
                dead_zone_rad: pair(12),
                k_integral_max: pair(14),
            }),
            4 => Gains::Pd(PdGains { kp: pair(0), kd: pair(2) }),
            other => {
                return Err(ConfigError { field: "controller".into(), rule: format!("unknown controller code {other}") });
            }
        })
    }
}

/// One command. Unused fields are zero.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("apdl.ControllerCommand.v1")]
#[repr(C)]
pub struct ControllerCommand {
    /// Increasing per sender, so the controller can report which command it applied last.
    pub id: u64,
    /// A [`CommandKind`] as u32.
    pub kind: u32,
    /// A [`Mode`] as u32, for [`CommandKind::Mode`].
    pub mode: u32,
    /// [`CommandKind::HoldAngles`]: [azimuth, pitch], rad.
    pub angles_rad: [f64; 2],
    /// [`CommandKind::Target`]: [e, n, u] m and [ve, vn, vu] m/s.
    pub target: [f64; 6],
    pub gains: GainsPayload,
}
