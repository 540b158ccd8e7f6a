//! The bridge's command decoding on arbitrary bytes: the first byte picks the queryable
//! (setpoint, gains, mode), the rest is the payload. Refused with a reason, or a command
//! the controller decodes and that keeps the joint limits.
#![no_main]

use apdl_bridge::checks::Edge;
use apdl_core::config::ControllerKind;
use apdl_core::plant::kinematics::Geometry;
use apdl_core::pointing::JointLimits;
use apdl_core::supervisor::Command;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Some((&which, payload)) = data.split_first() else { return };
    let station = apdl_core::geodesy::Geodetic { latitude_deg: 53.54, longitude_deg: 9.97, height_m: 12.0 };
    let edge = Edge { limits: JointLimits::default(), geometry: Geometry::default(), station: Some(station) };
    let checked = match which % 4 {
        0 => match edge.setpoint(Some(payload)) {
            // A ship to follow by MMSI: no controller command yet.
            Ok(apdl_bridge::checks::Checked::Follow { .. }) => return,
            other => other.map(|c| c.command().expect("a command")),
        },
        1 => Edge::gains(payload, Some(ControllerKind::Rnfttsm)),
        2 => Edge::gains(payload, None),
        _ => Edge::mode(Some(payload)),
    };
    match checked {
        Ok(c) => match c.decode() {
            Ok(Command::Angles(a)) => assert!(edge.limits.check(&a).is_ok(), "angles {a:?} passed the edge"),
            Ok(Command::Gains(g)) => assert!(g.validate().is_ok(), "gains {g:?} passed the edge"),
            Ok(_) => {}
            Err(e) => panic!("the edge passed a command the controller cannot decode: {e}"),
        },
        Err(e) => assert!(!e.text.is_empty()),
    }
});
