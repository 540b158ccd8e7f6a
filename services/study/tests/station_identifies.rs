//! A station identifies its mechanism's inertia from the moves an operator commands
//! (`core::identify`), on the simulated plant `apdl up` runs.

use apdl_core::closed_loop;
use apdl_core::config::ControllerKind;
use apdl_core::plant::{ActuatorConfig, FrictionConfig, Simulator};
use apdl_core::station::StationConfig;
use apdl_core::supervisor::{Command, Idle, Supervisor};
use apdl_core::{Axes, State4};

/// The station's supervisor on its simulated plant, resting at `from`, sent to `to`.
fn identified_after_a_move(s: &StationConfig, from: [f64; 2], to: [f64; 2]) -> Option<f64> {
    let mut sup = Supervisor::new(&ControllerKind::Rnfttsm.paper_gains(), s.supervisor(Idle::Here)).unwrap();
    let mut plant = Simulator::new(&s.simulation.plant(s), State4::new(from[0], from[1], 0.0, 0.0));
    closed_loop::run(&mut sup, &mut plant, 500, |_| {});
    assert!(sup.command(&Command::Angles(Axes::new(to[0], to[1]))).outcome.is_ok());
    closed_loop::run(&mut sup, &mut plant, 4000, |_| {});
    sup.identified_inertia_ratio()
}

/// An operator's move (60 and 87 degrees of azimuth at the station's 2 rad/s²), on the
/// plain simulated plant and behind the real drive (delay, torque loop, a count of encoder
/// noise, friction), at 0.7x to 1.6x the model's inertia: within 3 %.
#[test]
fn a_commanded_move_identifies_the_inertia() {
    let mut ideal = StationConfig::named("t");
    ideal.validate().unwrap();
    let mut real = ideal.clone();
    real.actuator = ActuatorConfig { delay_periods: 1, torque_lag_s: 1.5e-3 };
    real.simulation.encoder_counts = Some(1 << 20);
    real.simulation.encoder_noise_counts = Some(1.0);
    real.simulation.friction = FrictionConfig { coulomb_nm: [5.0; 2], stiction_nm: [6.0; 2], viscous_nm_s: [2.0; 2] };
    for (name, s) in [("ideal", &mut ideal), ("real", &mut real)] {
        for truth in [0.7, 1.2, 1.6] {
            s.simulation.inertia_ratio = Some(truth);
            for (from, to) in [([0.0, 0.5], [1.047, 0.698]), ([0.5, 1.0], [-1.0, 0.3])] {
                let found = identified_after_a_move(s, from, to).unwrap_or_else(|| panic!("{name}, {truth}x: nothing identified"));
                eprintln!("{name}, truly {truth}x, {from:?} -> {to:?}: identified {found:.4}");
                assert!((found / truth - 1.0).abs() < 0.03, "{name}, {from:?} -> {to:?}: identified {found}, truly {truth}");
            }
        }
    }
}
