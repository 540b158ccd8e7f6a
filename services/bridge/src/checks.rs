//! The bridge's edge: every command payload is decoded and checked here, without IO, into
//! the fixed-size command the controller takes. Pure, so that property tests and the fuzz
//! target drive exactly what the queryables run.

use apdl_api::{Message, convert, v1};
use apdl_core::config::ControllerKind;
use apdl_core::plant::kinematics::Geometry;
use apdl_core::pointing::{JointLimits, TargetTrack};
use apdl_link::bridge_to_controller::{CommandKind, ControllerCommand, GainsPayload, Mode};

/// Largest command payload the bridge decodes, bytes. The largest valid message (a gain
/// set) is a few hundred bytes; Zenoh itself drops messages above
/// [`crate::config::MAX_MESSAGE_BYTES`] before they are reassembled.
pub const MAX_PAYLOAD_BYTES: usize = 4096;

/// What a setpoint is checked against.
#[derive(Debug, Clone, Copy)]
pub struct Edge {
    pub limits: JointLimits,
    pub geometry: Geometry,
}

fn sized<'a>(what: &str, payload: Option<&'a [u8]>) -> Result<&'a [u8], String> {
    let bytes = payload.ok_or_else(|| format!("{what}: a payload is required"))?;
    if bytes.len() > MAX_PAYLOAD_BYTES {
        return Err(format!("{what}: payload of {} bytes is over the limit of {MAX_PAYLOAD_BYTES}; nothing was applied", bytes.len()));
    }
    Ok(bytes)
}

impl Edge {
    /// A `Setpoint`: angles within the joint limits, or a target the scanner can point at.
    pub fn setpoint(&self, payload: Option<&[u8]>) -> Result<ControllerCommand, String> {
        let sp = v1::Setpoint::decode(sized("setpoint", payload)?).map_err(|e| format!("malformed Setpoint: {e}"))?;
        let mut c = ControllerCommand::default();
        match sp.kind {
            Some(v1::setpoint::Kind::Angles(a)) => {
                self.limits.check(&apdl_core::Axes::new(a.azimuth_rad, a.pitch_rad)).map_err(|e| e.to_string())?;
                c.kind = CommandKind::HoldAngles as u32;
                c.angles_rad = [a.azimuth_rad, a.pitch_rad];
            }
            Some(v1::setpoint::Kind::Target(t)) => {
                let track = TargetTrack {
                    geometry: self.geometry,
                    t0_s: 0.0,
                    position_m: [t.east_m, t.north_m, t.up_m].into(),
                    velocity_mps: [t.east_mps, t.north_mps, t.up_mps].into(),
                };
                track.validate(&self.limits).map_err(|e| e.to_string())?;
                c.kind = CommandKind::Target as u32;
                c.target = [t.east_m, t.north_m, t.up_m, t.east_mps, t.north_mps, t.up_mps];
            }
            None => return Err("setpoint: one of angles or target is required".to_owned()),
        }
        Ok(c)
    }

    /// A `Gains` set for the controller the station runs (`running`, once it has said).
    pub fn gains(payload: &[u8], running: Option<ControllerKind>) -> Result<ControllerCommand, String> {
        let g = v1::Gains::decode(sized("gains", Some(payload))?).map_err(|e| format!("malformed Gains: {e}"))?;
        let gains = convert::gains_from_proto(&g)?;
        gains.validate().map_err(|e| e.to_string())?;
        if let Some(running) = running
            && gains.kind() != running
        {
            return Err(format!("controller: the station runs {running}, not {}", gains.kind()));
        }
        Ok(ControllerCommand { kind: CommandKind::Gains as u32, gains: GainsPayload::encode(&gains), ..Default::default() })
    }

    /// A `ModeRequest`: RUN, HOLD or ESTOP.
    pub fn mode(payload: Option<&[u8]>) -> Result<ControllerCommand, String> {
        let req = v1::ModeRequest::decode(sized("mode", payload)?).map_err(|e| format!("malformed ModeRequest: {e}"))?;
        let mode = match v1::Mode::try_from(req.mode) {
            Ok(v1::Mode::Run) => Mode::Run,
            Ok(v1::Mode::Hold) => Mode::Hold,
            Ok(v1::Mode::Estop) => Mode::Estop,
            _ => return Err(format!("mode: {} is not RUN, HOLD or ESTOP", req.mode)),
        };
        Ok(ControllerCommand { kind: CommandKind::Mode as u32, mode: mode as u32, ..Default::default() })
    }
}
