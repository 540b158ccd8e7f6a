//! The gain set's forms agree: the core's, the shared-memory payload (made from the core's
//! schema) and the protobuf message (written out by hand: its field numbers are the wire).

use apdl_api::convert::{gains_from_proto, gains_to_proto};
use apdl_core::config::{ControllerKind, Gains};
use apdl_link::bridge_to_controller::GainsPayload;

fn distinct(kind: ControllerKind) -> Gains {
    // Every value different, so a swapped pair of fields cannot pass.
    let mut g = kind.paper_gains();
    let names = g.field_names();
    for (i, name) in names.iter().enumerate() {
        let v = 1.0 + i as f64;
        let r = match *name {
            "m" | "n" | "p" | "q" => g.set_field(name, &[[5.0, 3.0, 1.0, 9.0][["m", "n", "p", "q"].iter().position(|n| n == name).unwrap()]]),
            "literal" => g.set_field(name, &[1.0]),
            "gain_cap" | "tddo_smoothing" | "gamma1" | "gamma2" => g.set_field(name, &[0.1 * v]),
            _ => g.set_field(name, &[v, v + 0.5]),
        };
        r.unwrap();
    }
    g
}

#[test]
fn every_form_round_trips_every_controller() {
    for kind in ControllerKind::ALL {
        let g = distinct(kind);
        assert_eq!(GainsPayload::encode(&g).decode().unwrap(), g, "{kind}: payload");
        assert_eq!(gains_from_proto(&gains_to_proto(&g, 3)).unwrap(), g, "{kind}: protobuf");
    }
}

#[test]
fn a_gain_the_controller_lacks_is_refused_by_name() {
    let mut g = ControllerKind::Rnfttsm.paper_gains();
    let e = g.set_field("kp", &[100.0, 100.0]).unwrap_err().to_string();
    assert!(e.contains("rnfttsm has no such gain; its gains are beta, k1, k2"), "{e}");
    assert_eq!(g, ControllerKind::Rnfttsm.paper_gains());
}
