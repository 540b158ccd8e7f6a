//! The supervisor without processes: every finding of the safety review as a unit test on
//! the simulated scanner (torque limits, end stops), stepped as the processes step it.

use apdl_core::config::{ControllerKind, ControllerOptions, FixedTimeGains, Gains, PdGains};
use apdl_core::plant::{PlantConfig, RigidBodyModel, SCANNER_END_STOPS_RAD, Simulator, Sinusoid};
use apdl_core::supervisor::{Applied, Command, Cycle, Idle, Mode, Refusal, Supervisor, SupervisorConfig, TargetSpec};
use apdl_core::{Axes, State4, faults};

const T: f64 = 1e-3;
const LIMIT: [f64; 2] = apdl_core::config::SCANNER_TORQUE_LIMIT_NM;

struct Station {
    sup: Supervisor,
    plant: Simulator,
    k: u64,
}

impl Station {
    fn new(kind: ControllerKind) -> Self {
        Self::with_plant(kind, scanner())
    }

    fn with_plant(kind: ControllerKind, plant: PlantConfig) -> Self {
        let config = SupervisorConfig::new(T, ControllerOptions::default(), RigidBodyModel::paper(), Idle::Hold(Axes::new(0.0, 0.5)));
        Self { sup: Supervisor::new(&kind.paper_gains(), config).unwrap(), plant: Simulator::new(&plant, State4::new(0.0, 0.5, 0.0, 0.0)), k: 0 }
    }

    fn step(&mut self) -> Cycle {
        let c = self.sup.cycle(&self.plant.measure());
        self.k += 1;
        self.plant.advance_to(&c.output.torque_nm, self.k as f64 * T);
        c
    }

    fn run(&mut self, seconds: f64, mut each: impl FnMut(&Cycle, &Simulator)) {
        for _ in 0..(seconds / T).round() as u64 {
            let c = self.step();
            each(&c, &self.plant);
        }
    }

    fn theta(&self) -> Axes {
        Axes::new(self.plant.state()[0], self.plant.state()[1])
    }
}

fn scanner() -> PlantConfig {
    PlantConfig { torque_limit_nm: Some(LIMIT), end_stops_rad: Some(SCANNER_END_STOPS_RAD), ..PlantConfig::paper() }
}

fn within_limits(c: &Cycle) {
    assert!(c.output.torque_nm[0].abs() <= LIMIT[0] + 1e-9 && c.output.torque_nm[1].abs() <= LIMIT[1] + 1e-9, "{:?}", c.output.torque_nm);
}

/// Finding 1: a ship crossing due west. The reference stays continuous, inside the
/// azimuth travel (it turns the long way round, and says so), and the torque within limits.
#[test]
fn a_ship_crossing_due_west_turns_the_long_way_without_a_jump() {
    let mut s = Station::new(ControllerKind::Rnfttsm);
    s.run(0.5, |_, _| {});
    let ship = TargetSpec { position_m: [-2000.0, -300.0, 30.0].into(), velocity_mps: [0.0, 30.0, 0.0].into() };
    assert!(s.sup.command(&Command::Target(ship)).outcome.is_ok());
    let mut prev: Option<Axes> = None;
    let (mut rerouted, mut worst_step, mut worst_pitch_error) = (false, 0.0f64, 0.0f64);
    s.run(40.0, |c, p| {
        within_limits(c);
        let r = c.reference.theta_rad;
        assert!(r[0].abs() <= std::f64::consts::PI + 1e-12, "reference azimuth {} outside the travel", r[0]);
        if let Some(q) = prev {
            worst_step = worst_step.max((r - q).amax());
        }
        prev = Some(r);
        rerouted |= c.faults & faults::REROUTING != 0;
        worst_pitch_error = worst_pitch_error.max((p.state()[1] - r[1]).abs());
    });
    // 1 rad/s at most: 1e-3 rad per period, plus the feed-forward of the ship's own rate.
    assert!(worst_step < 2e-3, "reference stepped by {worst_step} rad");
    assert!(rerouted, "never said it turns the long way");
    assert!(worst_pitch_error < 0.05, "pitch error {worst_pitch_error}");
    // Caught again on the other side, tracking closely.
    let c = s.step();
    assert!(c.faults & faults::REROUTING == 0 && c.output.e1_rad.amax() < 1e-4, "{:?} {:?}", faults::names(c.faults).collect::<Vec<_>>(), c.output.e1_rad);
}

/// Finding 2: gains outside the envelope are refused with the reason; the loop is unchanged.
#[test]
fn gains_outside_the_envelope_are_refused_with_the_reason() {
    let mut s = Station::new(ControllerKind::Rnfttsm);
    s.run(0.2, |_, _| {});
    let mut g = FixedTimeGains::paper_rnfttsm();
    g.beta = [1e9, 8.0];
    let r = s.sup.command(&Command::Gains(Gains::Rnfttsm(g)));
    assert!(matches!(r.outcome, Err(Refusal::Envelope(_))), "{:?}", r.outcome);
    assert!(r.outcome.unwrap_err().to_string().contains("Remark 1"));
    g.h = [1e30, 200.0];
    let r = s.sup.command(&Command::Gains(Gains::Rnfttsm(g)));
    let e = r.outcome.unwrap_err().to_string();
    assert!(e.contains("beta must be <= 11.18"), "{e}");
    assert_eq!(r.gains_version, 1);
    assert_eq!(s.sup.gains(), ControllerKind::Rnfttsm.paper_gains());
    let mut ok = FixedTimeGains::paper_rnfttsm();
    ok.beta = [9.0, 9.0];
    assert!(matches!(s.sup.command(&Command::Gains(Gains::Rnfttsm(ok))).outcome, Ok(Applied::Gains { version: 2 })));
}

/// The torque a set would demand at the current state is checked too.
#[test]
fn gains_that_would_saturate_now_are_refused() {
    let mut s = Station::new(ControllerKind::Pd);
    s.run(0.2, |_, _| {});
    assert!(s.sup.command(&Command::Angles(Axes::new(0.5, 0.5))).outcome.is_ok());
    s.run(0.3, |_, _| {});
    // Inside the sampled-time envelope (kp T² = 0.1), but at the present error of tens of
    // mrad it asks for thousands of N m.
    let r = s.sup.command(&Command::Gains(Gains::Pd(PdGains { kp: [1e5; 2], kd: [400.0; 2] })));
    let e = r.outcome.unwrap_err();
    assert!(matches!(e, Refusal::Demand { .. }), "{e}");
    assert!(e.to_string().contains("beyond its 250 N m limit"), "{e}");
}

/// Finding 2, second half: divergence (error growing, torque pinned) is a fault whose
/// answer is a controlled stop and a reset.
#[test]
fn divergence_trips_a_controlled_stop() {
    // 300 N m turning the azimuth: beyond what its 250 N m motor can hold, slow enough
    // that the soft limit is far.
    let mut plant = scanner();
    plant.disturbance.azimuth.push(Sinusoid { amplitude_nm: -300.0, frequency_rad_s: 0.0, phase_rad: std::f64::consts::FRAC_PI_2 });
    let mut s = Station::with_plant(ControllerKind::Rnfttsm, plant);
    let mut tripped_at = None;
    s.run(2.0, |c, _| {
        within_limits(c);
        if tripped_at.is_none() && c.faults & faults::DIVERGING != 0 {
            tripped_at = Some(c.reference.theta_rad);
            assert_eq!(c.mode, Mode::Estop);
        }
    });
    assert!(tripped_at.is_some(), "no divergence fault");
    assert_eq!(s.sup.mode(), Mode::Estop);
}

/// Finding 4: a target sinking through the pitch limit is dropped with the reason, and
/// neither the reference nor the mechanism passes the limit.
#[test]
fn a_sinking_target_is_dropped_at_the_pitch_limit() {
    let mut s = Station::new(ControllerKind::Rnfttsm);
    s.run(0.2, |_, _| {});
    let ship = TargetSpec { position_m: [2000.0, 0.0, 200.0].into(), velocity_mps: [0.0, 0.0, -100.0].into() };
    assert!(s.sup.command(&Command::Target(ship)).outcome.is_ok());
    let lo = s.sup.config().limits.pitch_rad[0];
    let mut dropped = false;
    s.run(8.0, |c, p| {
        within_limits(c);
        assert!(c.reference.theta_rad[1] >= lo - 1e-12, "reference pitch {}", c.reference.theta_rad[1]);
        assert!(p.state()[1] >= lo - 0.02, "pitch {}", p.state()[1]);
        dropped |= c.faults & faults::TARGET_LEFT_PITCH_LIMITS != 0;
    });
    assert!(dropped);
    assert!(s.sup.command(&Command::Mode(Mode::Run)).outcome.is_ok());
}

/// Finding 5: ESTOP brakes within the torque limits and holds: the pitch does not drop,
/// and the reported error is the braking reference's, not zero.
#[test]
fn estop_is_a_controlled_stop_that_holds_the_pitch() {
    let mut s = Station::new(ControllerKind::Rnfttsm);
    s.run(0.2, |_, _| {});
    assert!(s.sup.command(&Command::Angles(Axes::new(1.5, 1.5))).outcome.is_ok());
    s.run(0.8, |_, _| {});
    let moving = s.plant.state();
    assert!(moving[2].abs() > 0.5, "not moving: {moving:?}");
    let r = s.sup.command(&Command::Mode(Mode::Estop));
    assert!(matches!(r.outcome, Ok(Applied::Mode { to: Mode::Estop, .. })));
    let mut nonzero_error = false;
    s.run(3.0, |c, _| {
        within_limits(c);
        assert!(c.faults & faults::ESTOP != 0);
        nonzero_error |= c.output.e1_rad.amax() > 1e-7;
    });
    let x = s.plant.state();
    // At rest up to the disturbance (5.6) that the stop law does not cancel.
    assert!(x[2].abs() < 1e-2 && x[3].abs() < 1e-2, "not at rest: {x:?}");
    // Braking from ~1 rad/s at 4 rad/s² takes about 0.125 rad.
    assert!((x[0] - moving[0]).abs() < 0.3 && (x[1] - moving[1]).abs() < 0.3, "{moving:?} -> {x:?}");
    assert!(nonzero_error);
    // Setpoints wait for RUN.
    assert!(matches!(s.sup.command(&Command::Angles(Axes::new(0.0, 0.5))).outcome, Err(Refusal::Stopped)));
}

/// Finding 6: leaving ESTOP into HOLD or RUN is bumpless.
#[test]
fn leaving_estop_is_bumpless() {
    for to in [Mode::Hold, Mode::Run] {
        let mut s = Station::new(ControllerKind::Rnfttsm);
        s.run(0.2, |_, _| {});
        assert!(s.sup.command(&Command::Angles(Axes::new(1.0, 1.2))).outcome.is_ok());
        s.run(0.6, |_, _| {});
        s.sup.command(&Command::Mode(Mode::Estop));
        s.run(1.0, |_, _| {});
        let before = s.step().output.torque_nm;
        let here = s.theta();
        assert!(s.sup.command(&Command::Mode(to)).outcome.is_ok());
        let first = s.step();
        assert!((first.reference.theta_rad - here).amax() < 1e-3, "{to:?}: reference {:?} vs mechanism {here:?}", first.reference.theta_rad);
        let mut prev = before;
        let mut worst: f64 = 0.0;
        let mut cycle = first;
        for _ in 0..500 {
            worst = worst.max((cycle.output.torque_nm - prev).amax());
            prev = cycle.output.torque_nm;
            cycle = s.step();
        }
        // Before: 302 N m to 5 kN m. What is left is the transition's own acceleration step
        // (M0 a_max = 35 N m on the azimuth) when RUN resumes the move.
        assert!(worst < 50.0, "{to:?}: torque step {worst} N m");
    }
}

/// Finding 5: measured angles past the soft limits stop the station.
#[test]
fn passing_a_soft_limit_stops_the_station() {
    let config = SupervisorConfig::new(T, ControllerOptions::default(), RigidBodyModel::paper(), Idle::Hold(Axes::new(0.0, 0.5)));
    let mut sup = Supervisor::new(&ControllerKind::Rnfttsm.paper_gains(), config).unwrap();
    // The mechanism pushed 0.2 rad below the pitch limit by something outside.
    let mut plant = Simulator::new(&scanner(), State4::new(0.0, -0.2, 0.0, 0.0));
    let c = sup.cycle(&plant.measure());
    assert!(c.faults & faults::SOFT_LIMIT != 0 && c.mode == Mode::Estop, "{:?}", faults::names(c.faults).collect::<Vec<_>>());
    plant.advance_to(&c.output.torque_nm, T);
}

/// Replies say what happened, in the controller's words.
#[test]
fn replies_say_what_happened() {
    let mut s = Station::new(ControllerKind::Rnfttsm);
    s.run(0.1, |_, _| {});
    let r = s.sup.command(&Command::Angles(Axes::new(0.3, 0.7)));
    let text = r.outcome.unwrap().to_string();
    assert!(text.contains("going to azimuth 0.3 rad (17.1887 deg, compass 72.8113 deg), pitch 0.7 rad (40.107 deg)"), "{text}");
    assert!(text.contains("arrives in about"), "{text}");
    let text = s.sup.command(&Command::Mode(Mode::Hold)).outcome.unwrap().to_string();
    assert_eq!(text, "mode hold (was run)");
    let e = s.sup.command(&Command::Angles(Axes::new(0.0, -1.0))).outcome.unwrap_err().to_string();
    assert!(e.contains("pitch -1 rad (-57.2958 deg) is outside the joint limits [-0.1, 3.2] rad"), "{e}");
}

/// A drive that faults (or a lost bus) stops the station once, on its rising edge: the
/// axis still under control brakes to rest and is held; RUN clears the latch; the same
/// fault seen again after the drive restarted stops it again.
#[test]
fn a_drive_fault_stops_the_other_axis_once_until_run() {
    let mut s = Station::new(ControllerKind::Rnfttsm);
    s.run(0.5, |_, _| {});
    assert!(s.sup.command(&Command::Angles(Axes::new(0.6, 0.5))).outcome.is_ok());
    s.run(0.3, |_, _| {});
    let moving = s.plant.state()[2];
    assert!(moving.abs() > 0.05, "the azimuth should be moving: {moving} rad/s");
    s.sup.plant_faults(faults::DRIVE_FAULT, &s.plant.measure());
    let c = s.step();
    assert!(c.mode == Mode::Estop && c.faults & faults::DRIVE_FAULT != 0, "{:?}", faults::names(c.faults).collect::<Vec<_>>());
    s.run(1.5, |_, _| {});
    let held = s.theta();
    s.sup.plant_faults(faults::DRIVE_FAULT, &s.plant.measure());
    s.run(0.5, |c, _| assert_eq!(c.mode, Mode::Estop));
    assert!(s.plant.state()[2].abs() < 1e-3 && (s.theta() - held).amax() < 1e-3, "held: {:?} then {:?}", held, s.theta());
    // RUN: the latch clears; the fault still present is not a new edge.
    assert!(s.sup.command(&Command::Mode(Mode::Run)).outcome.is_ok());
    s.sup.plant_faults(faults::DRIVE_FAULT, &s.plant.measure());
    assert_eq!(s.step().mode, Mode::Run);
    // The drive restarted (its walk to OPERATION ENABLED) and faults again: a new stop.
    s.sup.restart();
    s.sup.plant_faults(faults::DRIVE_FAULT | faults::DRIVE_LOST, &s.plant.measure());
    let c = s.step();
    assert!(c.mode == Mode::Estop && c.faults & faults::DRIVE_LOST != 0, "{:?}", faults::names(c.faults).collect::<Vec<_>>());
}
