//! What an operator can ask of the supervisor, and what it answers.

use nalgebra::Vector3;

use super::envelope::EnvelopeError;
use crate::Axes;
use crate::config::{ConfigError, ControllerKind, Gains};
use crate::numbers::num;
use crate::pointing::PointingError;

/// Operating mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[repr(u32)]
pub enum Mode {
    /// Track the reference.
    #[default]
    Run = 0,
    /// Come to rest where the reference is, and hold.
    Hold = 1,
    /// Controlled stop: brake within the torque limits, then hold, until RUN or HOLD.
    Estop = 2,
}

impl Mode {
    pub const ALL: [Mode; 3] = [Self::Run, Self::Hold, Self::Estop];

    /// From its [`Self::name`].
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.name() == name)
    }

    /// The value it crosses shared memory as (`repr(u32)`).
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

/// A ship in the station's ENU frame moving at constant velocity from when it is applied.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetSpec {
    pub position_m: Vector3<f64>,
    pub velocity_mps: Vector3<f64>,
}

/// One command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Command {
    /// Go to and hold [azimuth, pitch], rad.
    Angles(Axes),
    Target(TargetSpec),
    Gains(Gains),
    Mode(Mode),
}

/// What an applied command did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Applied {
    /// The reference is on its way to `goal`, arriving in about `arrival_s`.
    Goal { goal: Axes, arrival_s: f64 },
    /// Tracking a target, now at `aim`; caught in about `arrival_s`.
    Target { aim: Axes, arrival_s: f64 },
    Gains { version: u64 },
    /// The set sent is the one running: nothing changed.
    GainsUnchanged { version: u64 },
    /// `from` -> `to`. For ESTOP, `stop_s` is how long braking takes: None while the plant
    /// is silent (nothing can be promised; its drive holds the mechanism).
    Mode { from: Mode, to: Mode, stop_s: Option<f64> },
}

impl std::fmt::Display for Applied {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match *self {
            Self::Goal { goal, arrival_s } => write!(f, "going to {}; arrives in about {arrival_s:.1} s", InBothUnits(goal)),
            Self::Target { aim, arrival_s } => write!(f, "tracking the target, now at {}; caught in about {arrival_s:.1} s", InBothUnits(aim)),
            Self::Gains { version } => write!(f, "gains version {version} active"),
            Self::Mode { from, to: Mode::Estop, stop_s } if from != Mode::Estop => match stop_s {
                Some(s) => write!(f, "mode estop: braking, at rest in about {s:.1} s, then holding"),
                None => write!(f, "mode estop: the plant is silent (its drive holds the mechanism); the station brakes and holds from where it answers"),
            },
            Self::Mode { from: Mode::Estop, to: Mode::Run, .. } => {
                write!(f, "mode run (was estop): from where the scanner came to rest, on to the goal or target it had (`mode hold` instead holds it there)")
            }
            Self::Mode { from: Mode::Estop, to, .. } => {
                write!(f, "mode {} (was estop): holding where the scanner came to rest; send a new setpoint or target", to.name())
            }
            Self::Mode { from, to, .. } => write!(f, "mode {} (was {})", to.name(), from.name()),
            Self::GainsUnchanged { version } => write!(f, "gains unchanged: the set sent is the active one, version {version}"),
        }
    }
}

/// `azimuth 0.3 rad (17.1887 deg, compass 72.8113 deg), pitch 0.7 rad (40.107 deg)`: the
/// mechanism's azimuth is counter-clockwise from east; a person reads a compass bearing,
/// clockwise from true north (90 deg - azimuth).
struct InBothUnits(Axes);

impl std::fmt::Display for InBothUnits {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let [az, pitch] = [self.0[0], self.0[1]];
        let compass = (90.0 - az.to_degrees()).rem_euclid(360.0);
        write!(f, "azimuth {} rad ({} deg, compass {} deg), pitch {} rad ({} deg)", num(az), num(az.to_degrees()), num(compass), num(pitch), num(pitch.to_degrees()))
    }
}

/// Why a command was refused. Nothing changed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Refusal {
    #[error("the station is stopped (estop): send `mode run` or `mode hold` first")]
    Stopped,
    #[error("no state from the plant yet: nothing to plan a motion from")]
    NoPlant,
    #[error("the plant has been silent for {} s (its drive holds the mechanism): no motion can be promised", num(*.for_s))]
    PlantSilent { for_s: f64 },
    #[error("{0}")]
    Pointing(#[from] PointingError),
    #[error("gains are for `{given}` but the station runs `{running}`")]
    WrongController { running: ControllerKind, given: ControllerKind },
    #[error("invalid gains: {0}")]
    Invalid(#[from] ConfigError),
    #[error("gains outside the safe envelope: {0}")]
    Envelope(#[from] EnvelopeError),
    #[error(
        "gains would demand {} N m on the {axis} at the current state, beyond its {} N m limit (the running set needs {} N m)",
        num(*.demand_nm),
        num(*.limit_nm),
        num(*.running_nm)
    )]
    Demand { axis: &'static str, demand_nm: f64, limit_nm: f64, running_nm: f64 },
}

impl From<crate::control::GainSwapError> for Refusal {
    fn from(e: crate::control::GainSwapError) -> Self {
        match e {
            crate::control::GainSwapError::Invalid(c) => Self::Invalid(c),
            crate::control::GainSwapError::WrongController { running, given } => Self::WrongController { running, given },
        }
    }
}

/// The answer to one command, with the state it left.
#[derive(Debug, Clone, PartialEq)]
pub struct Reply {
    pub outcome: Result<Applied, Refusal>,
    pub mode: Mode,
    pub gains_version: u64,
}
