//! Bridge -> controller: setpoints and gain sets on one service, mode requests on their
//! own, taken between cycles.

use apdl_core::config::{ConfigError, ControllerKind, Gains, MAX_GAIN_VALUES};
use apdl_core::supervisor::{Command, TargetSpec};
use iceoryx2::prelude::*;

pub use apdl_core::supervisor::Mode;

/// What a [`ControllerCommand`] asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(u32)]
pub enum CommandKind {
    /// Go to and hold `angles_rad` = [azimuth, pitch], rad.
    HoldAngles = 1,
    /// Swap in `gains`.
    Gains = 2,
    /// Change `mode`.
    Mode = 3,
    /// Point the beam at `target` = [east, north, up (m), their rates (m/s)] in the
    /// station's ENU frame, moving at constant velocity from when the command is applied.
    Target = 4,
}

/// Controller codes of the payloads: 1 rnfttsm, 2 nfttsm, 3 sofntsm, 4 pd.
pub fn controller_code(kind: ControllerKind) -> u32 {
    match kind {
        ControllerKind::Rnfttsm => 1,
        ControllerKind::Nfttsm => 2,
        ControllerKind::Sofntsm => 3,
        ControllerKind::Pd => 4,
    }
}

pub fn controller_of_code(code: u32) -> Option<ControllerKind> {
    ControllerKind::ALL.into_iter().find(|k| controller_code(*k) == code)
}

/// A gain set as fixed-size numbers, in the order of [`Gains::visit`].
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[repr(C)]
pub struct GainsPayload {
    pub controller: u32,
    pub _pad: u32,
    pub values: [f64; MAX_GAIN_VALUES],
}

impl Default for GainsPayload {
    fn default() -> Self {
        Self { controller: 0, _pad: 0, values: [0.0; MAX_GAIN_VALUES] }
    }
}

impl GainsPayload {
    pub fn encode(g: &Gains) -> Self {
        let mut p = Self { controller: controller_code(g.kind()), ..Self::default() };
        g.to_values(&mut p.values);
        p
    }

    /// The gain set, not yet validated (call [`Gains::validate`]).
    pub fn decode(&self) -> Result<Gains, ConfigError> {
        let kind = controller_of_code(self.controller)
            .ok_or_else(|| ConfigError::new("controller", "is not a known controller code"))?;
        Gains::from_values(kind, &self.values)
    }
}

/// One command. Unused fields are zero.
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("apdl.ControllerCommand.v3")]
#[repr(C)]
pub struct ControllerCommand {
    /// Increasing per sender; the controller's reply carries it.
    pub id: u64,
    /// The host's monotonic clock (ns) after which the controller drops the command
    /// unapplied: by then its sender has told the client it timed out. 0: no deadline.
    pub deadline_ns: u64,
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

impl ControllerCommand {
    /// Whether it waited past its deadline at monotonic time `now_ns`.
    pub fn expired(&self, now_ns: u64) -> bool {
        self.deadline_ns != 0 && now_ns >= self.deadline_ns
    }

    /// The supervisor's command, or why it is not one.
    pub fn decode(&self) -> Result<Command, ConfigError> {
        let bad = |rule: &'static str| ConfigError::new("kind", rule);
        Ok(match self.kind {
            k if k == CommandKind::HoldAngles as u32 => Command::Angles(self.angles_rad.into()),
            k if k == CommandKind::Target as u32 => {
                let t = self.target;
                Command::Target(TargetSpec { position_m: [t[0], t[1], t[2]].into(), velocity_mps: [t[3], t[4], t[5]].into() })
            }
            k if k == CommandKind::Gains as u32 => Command::Gains(self.gains.decode()?),
            k if k == CommandKind::Mode as u32 => {
                Command::Mode(Mode::from_u32(self.mode).ok_or_else(|| ConfigError::new("mode", "is not a known mode"))?)
            }
            _ => return Err(bad("unknown command kind")),
        })
    }
}
