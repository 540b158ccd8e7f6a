//! The bridge's edge: every command payload is decoded and checked here, without IO, into
//! the fixed-size command the controller takes. Pure, so that property tests and the fuzz
//! target drive exactly what the queryables run.

use apdl_api::{Message, convert, v1};
use apdl_core::config::ControllerKind;
use apdl_core::geodesy::{Geodetic, ShipReport};
use apdl_core::plant::kinematics::Geometry;
use apdl_core::pointing::{JointLimits, TargetTrack};
use apdl_core::refusal::RefusalCode;
use apdl_link::bridge_to_controller::{CommandKind, ControllerCommand, GainsPayload};

/// Largest command payload the bridge decodes, bytes. The largest valid message (a gain
/// set) is a few hundred bytes; Zenoh itself drops messages above
/// [`crate::config::MAX_MESSAGE_BYTES`] before they are reassembled.
pub const MAX_PAYLOAD_BYTES: usize = 4096;

/// What a setpoint is checked against.
#[derive(Debug, Clone, Copy)]
pub struct Edge {
    pub limits: JointLimits,
    pub geometry: Geometry,
    /// The station's surveyed position, for geodetic targets.
    pub station: Option<Geodetic>,
}

/// A command the edge refused: why, as a code for programs and a text for people.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Refused {
    pub code: RefusalCode,
    pub text: String,
}

impl Refused {
    pub fn new(code: RefusalCode, text: impl Into<String>) -> Self {
        Self { code, text: text.into() }
    }
}

impl std::fmt::Display for Refused {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.text)
    }
}

impl std::error::Error for Refused {}

impl From<apdl_core::pointing::PointingError> for Refused {
    fn from(e: apdl_core::pointing::PointingError) -> Self {
        Self::new(e.code(), e.to_string())
    }
}

/// Refuses a payload of `len` bytes over [`MAX_PAYLOAD_BYTES`] (before anyone copies it).
pub fn within_limit(what: &str, len: usize) -> Result<(), Refused> {
    if len > MAX_PAYLOAD_BYTES {
        let text = format!("{what}: payload of {len} bytes is over the limit of {MAX_PAYLOAD_BYTES}; nothing was applied");
        return Err(Refused::new(RefusalCode::PayloadTooLarge, text));
    }
    Ok(())
}

fn malformed(text: impl Into<String>) -> Refused {
    Refused::new(RefusalCode::Malformed, text)
}

fn sized<'a>(what: &str, payload: Option<&'a [u8]>) -> Result<&'a [u8], Refused> {
    let bytes = payload.ok_or_else(|| malformed(format!("{what}: a payload is required")))?;
    within_limit(what, bytes.len())?;
    Ok(bytes)
}

/// A checked setpoint: a command for the controller, or a ship to follow from the AIS feed
/// (which the bridge turns into commands as the ship reports).
#[derive(Debug, Clone, Copy, PartialEq)]
#[allow(clippy::large_enum_variant)] // Command is the common case, and goes on by value.
pub enum Checked {
    Command(ControllerCommand),
    Follow { mmsi: u32, aim_height_m: Option<f64> },
}

impl Checked {
    /// The controller's command, unless it is a ship to follow.
    pub fn command(self) -> Option<ControllerCommand> {
        match self {
            Self::Command(c) => Some(c),
            Self::Follow { .. } => None,
        }
    }
}

impl Edge {
    /// A `Setpoint`: angles within the joint limits, a target the scanner can point at, or
    /// a ship by its MMSI.
    pub fn setpoint(&self, payload: Option<&[u8]>) -> Result<Checked, Refused> {
        let sp = v1::Setpoint::decode(sized("setpoint", payload)?).map_err(|e| malformed(format!("malformed Setpoint: {e}")))?;
        let mut c = ControllerCommand::default();
        match sp.kind {
            Some(v1::setpoint::Kind::Angles(a)) => {
                self.limits.check(&apdl_core::Axes::new(a.azimuth_rad, a.pitch_rad))?;
                c.kind = CommandKind::HoldAngles as u32;
                c.angles_rad = [a.azimuth_rad, a.pitch_rad];
            }
            Some(v1::setpoint::Kind::Target(t)) => self.target(&mut c, [t.east_m, t.north_m, t.up_m], [t.east_mps, t.north_mps, t.up_mps])?,
            Some(v1::setpoint::Kind::Geo(g)) => {
                let station = self.station.ok_or_else(|| {
                    Refused::new(RefusalCode::NoStationPosition, "geo: this station has no surveyed position (start it with --station-position LAT,LON,HEIGHT)")
                })?;
                let ship = ShipReport {
                    position: Geodetic { latitude_deg: g.latitude_deg, longitude_deg: g.longitude_deg, height_m: g.height_m },
                    speed_over_ground_kn: g.speed_over_ground_kn,
                    course_over_ground_deg: g.course_over_ground_deg,
                };
                // Out of its ranges (latitude 95, a speed no ship has): no report at all.
                ship.validate().map_err(|e| malformed(e.to_string()))?;
                let (p, v) = ship.in_station_frame(&station);
                self.target(&mut c, p.into(), v.into())?;
            }
            Some(v1::setpoint::Kind::Mmsi(m)) => {
                if self.station.is_none() {
                    return Err(Refused::new(RefusalCode::NoStationPosition, "mmsi: this station has no surveyed position (start it with --station-position LAT,LON,HEIGHT)"));
                }
                if !apdl_core::vessel::is_ship_mmsi(m.mmsi) {
                    return Err(malformed(format!("mmsi: {} is not a ship's MMSI (nine digits, not 00..., 111... or 99...)", m.mmsi)));
                }
                if let Some(h) = m.aim_height_m
                    && !(h.is_finite() && (0.0..=200.0).contains(&h))
                {
                    return Err(malformed(format!("aim_height_m: {h} must be within [0, 200] m above the waterline")));
                }
                return Ok(Checked::Follow { mmsi: m.mmsi, aim_height_m: m.aim_height_m });
            }
            None => return Err(malformed("setpoint: one of angles, target, geo or mmsi is required")),
        }
        Ok(Checked::Command(c))
    }

    /// A target at `position_m` moving at `velocity_mps` in the station's ENU frame.
    pub fn target(&self, c: &mut ControllerCommand, position_m: [f64; 3], velocity_mps: [f64; 3]) -> Result<(), Refused> {
        let track = TargetTrack { geometry: self.geometry, t0_s: 0.0, position_m: position_m.into(), velocity_mps: velocity_mps.into() };
        track.validate(&self.limits)?;
        c.kind = CommandKind::Target as u32;
        c.target = [position_m[0], position_m[1], position_m[2], velocity_mps[0], velocity_mps[1], velocity_mps[2]];
        Ok(())
    }

    /// A `Gains` set for the controller the station runs (`running`, once it has said).
    pub fn gains(payload: &[u8], running: Option<ControllerKind>) -> Result<ControllerCommand, Refused> {
        let g = v1::Gains::decode(sized("gains", Some(payload))?).map_err(|e| malformed(format!("malformed Gains: {e}")))?;
        let gains = convert::gains_from_proto(&g).map_err(malformed)?;
        gains.validate().map_err(|e| Refused::new(RefusalCode::InvalidGains, e.to_string()))?;
        if let Some(running) = running
            && gains.kind() != running
        {
            return Err(Refused::new(RefusalCode::WrongController, format!("controller: the station runs {running}, not {}", gains.kind())));
        }
        Ok(ControllerCommand { kind: CommandKind::Gains as u32, gains: GainsPayload::encode(&gains), ..Default::default() })
    }

    /// A `ModeRequest`: RUN, HOLD or ESTOP.
    pub fn mode(payload: Option<&[u8]>) -> Result<ControllerCommand, Refused> {
        let req = v1::ModeRequest::decode(sized("mode", payload)?).map_err(|e| malformed(format!("malformed ModeRequest: {e}")))?;
        let Some(mode) = convert::mode_from_proto(req.mode) else {
            return Err(Refused::new(RefusalCode::InvalidMode, format!("mode: {} is not RUN, HOLD or ESTOP", req.mode)));
        };
        Ok(ControllerCommand { kind: CommandKind::Mode as u32, mode: mode as u32, ..Default::default() })
    }
}
