//! Property tests of the bridge's edge and what it lets through: random bytes, random
//! protobuf setpoints, gain sets and modes. Each is refused with a reason, or accepted as a
//! command the controller decodes, and then the supervisor never sends a non-finite or
//! out-of-limit torque, whatever it was told.

use apdl_api::{Message, convert, v1};
use apdl_bridge::checks::{Edge, MAX_PAYLOAD_BYTES};
use apdl_core::refusal::RefusalCode;
use apdl_core::config::{ControllerKind, ControllerOptions, SCANNER_TORQUE_LIMIT_NM};
use apdl_core::geodesy::Geodetic;
use apdl_core::plant::kinematics::Geometry;
use apdl_core::plant::{PlantConfig, RigidBodyModel, Simulator};
use apdl_core::pointing::JointLimits;
use apdl_core::supervisor::{Idle, Supervisor, SupervisorConfig};
use apdl_core::{Axes, State4};
use apdl_link::bridge_to_controller::ControllerCommand;
use proptest::prelude::*;

const T: f64 = 1e-3;
const STATION: Geodetic = Geodetic { latitude_deg: 53.54, longitude_deg: 9.97, height_m: 12.0 };

fn edge() -> Edge {
    Edge { limits: JointLimits::default(), geometry: Geometry::default(), station: Some(STATION) }
}

/// Every kind of number a client can put in a double: ordinary, huge, tiny, zero, NaN,
/// infinite.
fn nasty() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => -10.0..10.0f64,
        2 => -1e4..1e4f64,
        1 => any::<f64>(),
        1 => Just(0.0),
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(-1e308),
        1 => Just(f64::MIN_POSITIVE),
    ]
}

/// Mostly plausible positive gains, sometimes nasty ones.
fn gain() -> impl Strategy<Value = f64> {
    prop_oneof![6 => 0.01..50.0f64, 1 => nasty()]
}

fn axes() -> impl Strategy<Value = Option<v1::Axes>> {
    prop_oneof![1 => Just(None), 8 => (gain(), gain()).prop_map(|(a, p)| Some(v1::Axes { azimuth: a, pitch: p }))]
}

fn setpoint() -> impl Strategy<Value = v1::Setpoint> {
    let angles = (prop_oneof![4 => -3.5..3.5f64, 1 => nasty()], prop_oneof![4 => -0.5..3.5f64, 1 => nasty()]).prop_map(|(a, p)| v1::setpoint::Kind::Angles(v1::Angles { azimuth_rad: a, pitch_rad: p }));
    let position = (-5000.0..5000.0f64, -5000.0..5000.0f64, -50.0..500.0f64).prop_map(|(e, n, u)| [e, n, u]);
    let velocity = (-30.0..30.0f64, -30.0..30.0f64, -5.0..5.0f64).prop_map(|(e, n, u)| [e, n, u]);
    let position = prop_oneof![4 => position, 1 => prop::array::uniform3(nasty())];
    let velocity = prop_oneof![4 => velocity, 1 => prop::array::uniform3(nasty())];
    let target = (position, velocity).prop_map(|(e, v)| {
        v1::setpoint::Kind::Target(v1::Target { east_m: e[0], north_m: e[1], up_m: e[2], east_mps: v[0], north_mps: v[1], up_mps: v[2] })
    });
    // AIS reports around the station (a few km), sometimes anything at all.
    let near = (-0.05..0.05f64, -0.08..0.08f64, -20.0..100.0f64, 0.0..40.0f64, 0.0..360.0f64)
        .prop_map(|(dlat, dlon, h, sog, cog)| [STATION.latitude_deg + dlat, STATION.longitude_deg + dlon, h, sog, cog]);
    let geo = prop_oneof![4 => near, 1 => prop::array::uniform5(nasty())].prop_map(|g| {
        v1::setpoint::Kind::Geo(v1::GeoTarget { latitude_deg: g[0], longitude_deg: g[1], height_m: g[2], speed_over_ground_kn: g[3], course_over_ground_deg: g[4] })
    });
    prop_oneof![1 => Just(None), 4 => angles.prop_map(Some), 4 => target.prop_map(Some), 3 => geo.prop_map(Some)].prop_map(|kind| v1::Setpoint { kind })
}

/// Around the paper's gains (so that many sets pass the checks), with any field replaced by
/// a nasty value.
fn fixed_time() -> impl Strategy<Value = v1::FixedTimeGains> {
    let paper = match convert::gains_to_proto(&ControllerKind::Rnfttsm.paper_gains(), 0).controller {
        Some(v1::gains::Controller::Rnfttsm(f)) => f,
        _ => unreachable!(),
    };
    let exponent = prop_oneof![3 => prop::sample::select(vec![1u32, 3, 5, 7, 9]), 1 => any::<u32>()];
    (
        prop::option::weighted(0.5, axes()),
        prop::option::weighted(0.3, axes()),
        prop::option::weighted(0.3, axes()),
        prop::option::weighted(0.3, axes()),
        prop::option::weighted(0.3, axes()),
        prop::option::of(exponent.clone()),
        prop::option::of(exponent),
        prop::option::weighted(0.2, prop::option::of(nasty())),
        any::<bool>(),
    )
        .prop_map(move |(beta, k1, k2, h, sw, m, p, cap, literal)| {
            let mut g = paper;
            g.beta = beta.unwrap_or(g.beta);
            g.k1 = k1.unwrap_or(g.k1);
            g.k2 = k2.unwrap_or(g.k2);
            g.h = h.unwrap_or(g.h);
            g.switching_gain = sw.unwrap_or(g.switching_gain);
            g.m = m.unwrap_or(g.m);
            g.p = p.unwrap_or(g.p);
            g.gain_cap = cap.unwrap_or(g.gain_cap);
            g.literal = literal;
            g
        })
}

fn gains() -> impl Strategy<Value = v1::Gains> {
    let pd = (axes(), axes()).prop_map(|(kp, kd)| v1::gains::Controller::Pd(v1::PdGains { kp, kd }));
    prop_oneof![
        1 => Just(None),
        6 => fixed_time().prop_map(|f| Some(v1::gains::Controller::Rnfttsm(f))),
        1 => fixed_time().prop_map(|f| Some(v1::gains::Controller::Nfttsm(f))),
        1 => pd.prop_map(Some),
    ]
    .prop_map(|controller| v1::Gains { controller, version: 0 })
}

/// A station holding at (0, 0.5) on the simulated scanner.
fn station() -> (Supervisor, Simulator) {
    let options = ControllerOptions { torque_limit_nm: SCANNER_TORQUE_LIMIT_NM, ..ControllerOptions::default() };
    let config = SupervisorConfig::new(T, options, RigidBodyModel::paper(), Idle::Hold(Axes::new(0.0, 0.5)));
    let sup = Supervisor::new(&ControllerKind::Rnfttsm.paper_gains(), config).unwrap();
    let plant = PlantConfig { torque_limit_nm: Some(SCANNER_TORQUE_LIMIT_NM), ..PlantConfig::paper() };
    (sup, Simulator::new(&plant, State4::new(0.0, 0.5, 0.0, 0.0)))
}

/// Runs `cycles` periods; every torque is finite and within the limits.
fn run(sup: &mut Supervisor, plant: &mut Simulator, from: u64, cycles: u64) -> Result<(), TestCaseError> {
    for k in from..from + cycles {
        let c = sup.cycle(&plant.measure());
        let q = c.output.torque_nm;
        for i in 0..2 {
            prop_assert!(q[i].is_finite() && q[i].abs() <= SCANNER_TORQUE_LIMIT_NM[i] + 1e-9, "torque {q:?} at cycle {k}");
        }
        plant.advance_to(&q, (k + 1) as f64 * T);
    }
    Ok(())
}

/// Applies a command the edge passed, then runs a while.
fn apply(c: &ControllerCommand) -> Result<(), TestCaseError> {
    let (mut sup, mut plant) = station();
    run(&mut sup, &mut plant, 0, 20)?;
    let cmd = c.decode().map_err(|e| TestCaseError::fail(format!("the edge passed what the controller cannot decode: {e}")))?;
    let reply = sup.command(&cmd);
    if let Err(e) = &reply.outcome {
        prop_assert!(!e.to_string().is_empty());
    }
    run(&mut sup, &mut plant, 20, 300)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 200, ..ProptestConfig::default() })]

    #[test]
    fn random_bytes_are_refused_or_valid(bytes in prop::collection::vec(any::<u8>(), 0..300)) {
        let setpoint = edge().setpoint(Some(&bytes)).map(|c| c.command());
        for result in [setpoint, Edge::gains(&bytes, Some(ControllerKind::Rnfttsm)).map(Some), Edge::mode(Some(&bytes)).map(Some)] {
            match result {
                // A ship to follow: the bridge's, checked against the feed (tests/ais.rs).
                Ok(None) => {}
                Ok(Some(c)) => apply(&c)?,
                Err(e) => prop_assert!(!e.text.is_empty() && e.code != RefusalCode::Unspecified, "{:?}", e),
            }
        }
    }

    #[test]
    fn oversized_payloads_are_refused_before_decoding(extra in 1usize..4096) {
        let bytes = vec![0u8; MAX_PAYLOAD_BYTES + extra];
        let e = edge().setpoint(Some(&bytes)).unwrap_err();
        prop_assert_eq!(e.code, RefusalCode::PayloadTooLarge, "{}", e);
    }

    #[test]
    fn random_setpoints_never_drive_the_scanner_out_of_its_limits(sp in setpoint()) {
        match edge().setpoint(Some(&sp.encode_to_vec())) {
            Ok(checked) => {
                let Some(c) = checked.command() else { return Ok(()) };
                let cmd = c.decode().unwrap();
                let (mut sup, mut plant) = station();
                run(&mut sup, &mut plant, 0, 20)?;
                sup.command(&cmd);
                let limits = JointLimits::default();
                for k in 20..2000u64 {
                    let cycle = sup.cycle(&plant.measure());
                    let r = cycle.reference.theta_rad;
                    prop_assert!(r[1] >= limits.pitch_rad[0] - 1e-9 && r[1] <= limits.pitch_rad[1] + 1e-9, "reference {r:?}");
                    let q = cycle.output.torque_nm;
                    prop_assert!(q.iter().all(|v| v.is_finite()) && q[0].abs() <= 250.0 + 1e-9 && q[1].abs() <= 120.0 + 1e-9);
                    plant.advance_to(&q, (k + 1) as f64 * T);
                }
            }
            Err(e) => prop_assert!(!e.text.is_empty() && e.code != RefusalCode::Unspecified, "{:?}", e),
        }
    }

    #[test]
    fn random_gain_sets_are_refused_or_run_within_the_limits(g in gains()) {
        match Edge::gains(&g.encode_to_vec(), Some(ControllerKind::Rnfttsm)) {
            Ok(c) => apply(&c)?,
            Err(e) => prop_assert!(!e.text.is_empty() && e.code != RefusalCode::Unspecified, "{:?}", e),
        }
    }

    #[test]
    fn only_run_hold_and_estop_are_modes(mode in any::<i32>()) {
        let r = Edge::mode(Some(&v1::ModeRequest { mode }.encode_to_vec()));
        prop_assert_eq!(r.is_ok(), (1..=3).contains(&mode), "{:?}", r.map(|c| c.mode));
        if let Ok(c) = r {
            apply(&c)?;
        }
    }
}
