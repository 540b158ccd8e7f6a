//! A ship tracked in simulated time behind the real drive: the hard-loop test's ship (2 km,
//! 6 m/s) through the station's supervisor on the `real` plant, without the machine's
//! timing in the loop.

use apdl_core::config::ControllerKind;
use apdl_core::estimate::{DEFAULT_OBSERVER_BANDWIDTH_RAD_S, DifferentiatorConfig};
use apdl_core::plant::Simulator;
use apdl_core::supervisor::{Command, Idle, Supervisor, SupervisorConfig, TargetSpec};
use apdl_core::{Axes, State4};
use apdl_study::{Condition, StudyConfig};

/// The hard-loop test's ship: 2 km out, 6 m/s, almost across the line of sight (the pitch
/// stands nearly still under it, 3e-7 rad/s).
const ACROSS_MPS: [f64; 3] = [-4.0, 4.5, 0.0];
/// The same ship closing at 6 m/s along the line of sight (the pitch moves at 4e-5 rad/s).
const CLOSING_MPS: [f64; 3] = [-4.53, -3.93, 0.0];

/// Tracking error from 5 to 8 s after the setpoint (as the hard-loop test checks it):
/// (p99 of the worse axis, the pitch's standard deviation), rad.
fn track(differentiator: DifferentiatorConfig, inertia_ratio: f64, velocity_mps: [f64; 3]) -> (f64, f64) {
    let study = Condition::Real.scanner(&StudyConfig::default());
    let t = study.period_s();
    let options = apdl_core::config::ControllerOptions { differentiator, ..study.options };
    let config = SupervisorConfig::new(t, options, study.plant.nominal, Idle::Hold(Axes::new(0.0, 0.5)));
    let mut sup = Supervisor::new(&ControllerKind::Rnfttsm.paper_gains(), config).unwrap();
    let plant_config = apdl_core::plant::PlantConfig { inertia_ratio: Some(inertia_ratio), ..study.plant.clone() };
    let mut plant = Simulator::new(&plant_config, State4::new(0.0, 0.5, 0.0, 0.0));
    let ship = TargetSpec { position_m: [1500.0, 1300.0, 25.0].into(), velocity_mps: velocity_mps.into() };
    let (mut worst, mut pitch) = (Vec::new(), Vec::new());
    let setpoint_at = (0.5 / t).round() as u64;
    for k in 0..(8.5 / t) as u64 {
        if k == setpoint_at {
            assert!(sup.command(&Command::Target(ship)).outcome.is_ok());
        }
        let truth = Axes::new(plant.state()[0], plant.state()[1]);
        let cycle = sup.cycle(&plant.measure());
        if k as f64 * t >= 5.5 {
            let e = truth - cycle.reference.theta_rad;
            worst.push(e.amax());
            pitch.push(e[1]);
        }
        plant.advance_to(&cycle.output.torque_nm, (k + 1) as f64 * t);
    }
    worst.sort_by(f64::total_cmp);
    let mean = pitch.iter().sum::<f64>() / pitch.len() as f64;
    let std = (pitch.iter().map(|e| (e - mean).powi(2)).sum::<f64>() / pitch.len() as f64).sqrt();
    (worst[worst.len() * 99 / 100], std)
}

/// The default observer (d held constant): p99 1.7e-5, 9.1e-6 and 7.9e-6 rad measured at
/// 0.7x, 1x and 1.5x inertia across the line of sight, 5.5e-6 to 5.6e-6 closing; the issue
/// asks for 1e-4 in the hard loop.
#[test]
fn a_ship_behind_the_real_drive_is_tracked_within_3e_5_rad_in_simulated_time() {
    for (ship, velocity) in [("across", ACROSS_MPS), ("closing", CLOSING_MPS)] {
        for ratio in [0.7, 1.0, 1.5] {
            let (p99, _) = track(DifferentiatorConfig::default(), ratio, velocity);
            eprintln!("{ship}, inertia {ratio}x: p99 {p99:.2e} rad");
            assert!(p99 < 3e-5, "{ship}, inertia {ratio}x: p99 {p99} rad");
        }
    }
}

/// Why the observer holds d constant by default: estimating ḋ at 3 rad/s (observer at 110
/// rad/s, which lowers the study's `real` from 6.8e-6 to 5.7e-6 rad) makes the pitch, at
/// rest under the ship, hunt against the 6 N m stiction (1.3 Hz; p99 8.3e-5 rad, pitch std
/// 5.6e-5, against 8.7e-6 and 4.0e-6 without ḋ at 110); at 1 rad/s (observer at 120) it
/// does not (9.1e-6 either way).
#[test]
fn estimating_the_disturbances_rate_fast_hunts_against_stiction_at_rest() {
    let with = |drift: f64, bandwidth: f64| {
        track(DifferentiatorConfig::Observer { bandwidth_rad_s: bandwidth, pitch_bandwidth_rad_s: None, filter_angle: true, drift_bandwidth_rad_s: drift }, 1.0, ACROSS_MPS)
    };
    let (held, _) = with(0.0, DEFAULT_OBSERVER_BANDWIDTH_RAD_S);
    let (slow, _) = with(1.0, DEFAULT_OBSERVER_BANDWIDTH_RAD_S);
    let (held_110, held_110_std) = with(0.0, 110.0);
    let (fast, fast_std) = with(3.0, 110.0);
    eprintln!("p99 at 120 rad/s: d held {held:.2e}, ḋ at 1 rad/s {slow:.2e}; at 110 rad/s: d held {held_110:.2e}, ḋ at 3 rad/s {fast:.2e} rad (pitch std {held_110_std:.2e} and {fast_std:.2e})");
    assert!(slow < 1.5 * held, "ḋ at 1 rad/s: p99 {slow} against {held}");
    assert!(fast > 4.0 * held_110 && fast_std > 10.0 * held_110_std, "ḋ at 3 rad/s did not hunt: p99 {fast}, pitch std {fast_std}");
}
