//! Motion that stays inside the mechanism (issue 16): a station with its default limits
//! (250 / 120 N m, pitch travel [-0.1, 3.2] rad, end stops 0.15 rad beyond), its
//! supervisor and the simulated scanner stepped together, as `apdl up --lockstep` steps them.

use apdl_core::closed_loop::{self, LoopSample};
use apdl_core::config::ControllerKind;
use apdl_core::plant::{Simulator, Sinusoid};
use apdl_core::station::StationConfig;
use apdl_core::supervisor::{Command, Idle, Mode, Supervisor};
use apdl_core::{Axes, State4, faults};
use apdl_study::scenario::{Condition, PAPER_INITIAL_STATES};
use apdl_study::tune::TunedSets;
use proptest::prelude::*;

fn station() -> StationConfig {
    let s = StationConfig::named("t");
    s.validate().unwrap();
    s
}

/// The station's supervisor and its simulated plant, stepped as `apdl up --lockstep`
/// steps them.
struct Rig {
    sup: Supervisor,
    plant: Simulator,
}

impl Rig {
    fn run(&mut self, steps: u64, sink: impl FnMut(&LoopSample)) {
        closed_loop::run(&mut self.sup, &mut self.plant, steps, sink);
    }

    fn command(&mut self, c: Command) {
        let r = self.sup.command(&c);
        assert!(r.outcome.is_ok(), "{c:?}: {r:?}");
    }

    fn theta(&self) -> Axes {
        Axes::new(self.plant.state()[0], self.plant.state()[1])
    }
}

/// The station's supervisor with `gains`, idle as `idle`, and its simulated plant from `x0`.
fn rig(s: &StationConfig, gains: &apdl_core::config::Gains, idle: Idle, x0: [f64; 4]) -> Rig {
    let sup = Supervisor::new(gains, s.supervisor(idle)).unwrap();
    let plant = Simulator::new(&s.simulation.plant(s), State4::from(x0));
    Rig { sup, plant }
}

fn settle_time(samples: &[LoopSample], tol: f64) -> Option<f64> {
    let last_out = samples.iter().rposition(|s| (s.theta_true_rad - s.reference.theta_rad).amax() >= tol)?;
    (last_out + 1 < samples.len()).then(|| samples[last_out + 1].measurement.t_s)
}

/// The scenario: the shipped RNFTTSM gains for `torque-limits`, the paper's
/// initial state 3, station defaults. Before: `diverging`, a stop into the end stop.
#[test]
fn the_paper_start_3_under_the_station_limits_settles_without_a_stop() {
    let s = station();
    let tuned = TunedSets::shipped();
    for (name, gains) in [
        ("tuned", tuned.find(ControllerKind::Rnfttsm, Condition::TorqueLimits).unwrap().gains),
        ("default", ControllerKind::Rnfttsm.paper_gains()),
    ] {
        for (k, x0) in PAPER_INITIAL_STATES.iter().enumerate() {
            let mut r = rig(&s, &gains, Idle::Paper, *x0);
            let mut samples = Vec::new();
            let mut bits = 0;
            r.run(3000, |x| {
                bits |= x.faults;
                samples.push(*x);
            });
            let stops = bits & (faults::DIVERGING | faults::ESTOP | faults::END_STOP | faults::SOFT_LIMIT);
            assert_eq!(stops, 0, "{name} gains, start {}: {:?}", k + 1, faults::names(bits).collect::<Vec<_>>());
            let t = settle_time(&samples, 1e-3).unwrap_or(f64::INFINITY);
            eprintln!("{name} gains, start {}: settled to 1e-3 rad at {t:.3} s", k + 1);
            assert!(t <= 1.5, "{name} gains, start {}: settles at {t} s", k + 1);
        }
    }
}

/// Runs the station from `x0` holding where it starts, stops at once, and returns the
/// samples of the stop and the fault bits.
fn stop_from(x0: [f64; 4], seconds: f64) -> (Vec<LoopSample>, u32) {
    let s = station();
    let mut r = rig(&s, &ControllerKind::Rnfttsm.paper_gains(), Idle::Here, x0);
    let mut samples = Vec::new();
    let mut bits = 0;
    r.run(1, |_| {});
    r.command(Command::Mode(Mode::Estop));
    r.run((seconds * s.rate_hz) as u64, |x| {
        bits |= x.faults;
        samples.push(*x);
    });
    (samples, bits)
}

/// A stop at speed near the end of the pitch travel brakes harder than the configured
/// 4 rad/s², as hard as needed, and ends at rest inside the travel, off the end stop.
#[test]
fn a_fast_stop_near_the_end_brakes_harder_and_stays_in_travel() {
    let (samples, bits) = stop_from([0.0, 2.6, 0.0, 3.6], 2.0);
    let hi = station().limits.pitch_rad[1];
    let peak = samples.iter().map(|x| x.theta_true_rad[1]).fold(f64::MIN, f64::max);
    let ref_peak = samples.iter().map(|x| x.reference.theta_rad[1]).fold(f64::MIN, f64::max);
    eprintln!("stop from 2.6 rad at 3.6 rad/s: reference peaks at {ref_peak:.4}, pitch at {peak:.4} rad");
    assert!(ref_peak <= hi + 1e-9 && peak <= hi + 0.01, "reference {ref_peak}, pitch {peak}");
    assert_eq!(bits & (faults::END_STOP | faults::CANNOT_STOP_IN_TRAVEL), 0, "{:?}", faults::names(bits).collect::<Vec<_>>());
    let last = samples.last().unwrap();
    assert!(last.measurement.theta_dot_rad_s.amax() < 1e-3, "not at rest: {:?}", last.measurement.theta_dot_rad_s);
}

/// Where even the feasible deceleration cannot stop inside the travel, the stop says so.
#[test]
fn a_stop_that_cannot_end_in_travel_says_so() {
    let (_, bits) = stop_from([0.0, 3.1, 0.0, 3.6], 1.0);
    assert_ne!(bits & faults::CANNOT_STOP_IN_TRAVEL, 0, "{:?}", faults::names(bits).collect::<Vec<_>>());
}

/// The hold after a stop rejects the paper's disturbance (and the plant's 1.2x inertia
/// and gravity) like the running law: within 1e-4 rad after 1 s.
#[test]
fn a_hold_after_a_stop_holds_within_1e_4() {
    let (samples, _) = stop_from([0.5, 1.0, 0.8, -0.6], 3.0);
    let t0 = samples[0].measurement.t_s;
    let rest_at = samples.iter().position(|x| x.reference.theta_dot_rad_s.amax() < 1e-6 && x.measurement.t_s > t0 + 0.05).unwrap();
    let rest_t = samples[rest_at].measurement.t_s;
    let held = samples.iter().filter(|x| x.measurement.t_s >= rest_t + 1.0).map(|x| (x.theta_true_rad - x.reference.theta_rad).amax()).fold(0.0, f64::max);
    eprintln!("braking reference at rest after {:.3} s; held error from 1 s on: {held:.2e} rad", rest_t - t0);
    assert!(held <= 1e-4, "held error {held}");
}

/// A disturbance beyond the azimuth drive (300 against 250 N m) is divergence, found
/// within 0.3 s of the torque reaching its limit.
#[test]
fn a_runaway_still_trips_within_0_3_s() {
    let mut s = station();
    s.simulation = Default::default();
    let mut plant_config = s.simulation.plant(&s);
    plant_config.disturbance.azimuth.push(Sinusoid { amplitude_nm: -300.0, frequency_rad_s: 0.0, phase_rad: std::f64::consts::FRAC_PI_2 });
    let sup = Supervisor::new(&ControllerKind::Rnfttsm.paper_gains(), s.supervisor(Idle::Hold(Axes::new(0.0, 0.5)))).unwrap();
    let mut r = Rig { sup, plant: Simulator::new(&plant_config, State4::new(0.0, 0.5, 0.0, 0.0)) };
    let (mut limited_at, mut tripped_at) = (None, None);
    r.run(2000, |x| {
        if limited_at.is_none() && x.output.limited[0] {
            limited_at = Some(x.measurement.t_s);
        }
        if tripped_at.is_none() && x.faults & faults::DIVERGING != 0 {
            tripped_at = Some(x.measurement.t_s);
        }
    });
    let (l, t) = (limited_at.expect("never saturated"), tripped_at.expect("never tripped"));
    eprintln!("saturated at {l:.3} s, diverging at {t:.3} s");
    assert!(t - l <= 0.3, "tripped {} s after saturating", t - l);
}

/// Big legitimate moves under the limits (every quarter turn of the azimuth, the pitch
/// across its travel) do not trip `diverging`.
#[test]
fn big_moves_under_the_torque_limits_are_not_divergence() {
    let s = station();
    let gains = ControllerKind::Rnfttsm.paper_gains();
    for goal in [[3.0, 0.2], [-3.0, 3.0], [1.5, -0.05], [0.0, 1.57]] {
        let mut r = rig(&s, &gains, Idle::Here, [0.0, 0.5, 0.0, 0.0]);
        r.run(1, |_| {});
        r.command(Command::Angles(Axes::from(goal)));
        let mut bits = 0;
        r.run(8000, |x| bits |= x.faults);
        assert_eq!(bits & (faults::DIVERGING | faults::ESTOP), 0, "to {goal:?}: {:?}", faults::names(bits).collect::<Vec<_>>());
        let e = (r.theta() - Axes::from(goal)).amax();
        assert!(e < 1e-3, "to {goal:?}: error {e}");
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, failure_persistence: None, ..ProptestConfig::default() })]

    /// Random starts inside the travel at speeds up to what the feasible deceleration can
    /// stop, random setpoints, a random ESTOP, random RNFTTSM gains the station's envelope
    /// accepts (β, k1 and the switching gain scaled): the reference never leaves the travel,
    /// the mechanism never reaches an end stop, and the stop ends at rest inside the
    /// travel, or says it cannot.
    #[test]
    fn stops_end_at_rest_inside_the_travel(
        az in -2.5f64..2.5, pitch in 0.2f64..2.9, u in -1.0f64..1.0, w in -1.0f64..1.0,
        goal_az in -3.1f64..3.1, goal_pitch in -0.09f64..3.19, estop_s in 0.0f64..1.5,
        beta in 0.5f64..1.5, k1 in 0.5f64..1.5, switching in 0.5f64..1.5,
    ) {
        let s = station();
        let mut g = apdl_core::config::FixedTimeGains::paper_rnfttsm();
        g.beta = g.beta.map(|b| b * beta);
        g.k1 = g.k1.map(|k| k * k1);
        g.switching_gain = g.switching_gain.map(|k| k * switching);
        let gains = apdl_core::config::Gains::Rnfttsm(g);
        prop_assume!(apdl_core::supervisor::envelope::check(&gains, &s.supervisor(Idle::Here).loop_context()).is_ok());
        let feasible = s.supervisor(Idle::Here).feasible_accel_rad_s2();
        let l = s.limits;
        // The fastest rate from which the feasible deceleration stops before the end in
        // the direction of motion, at most the motion limit.
        let room = |p: f64, v: f64, lo: f64, hi: f64| if v >= 0.0 { hi - p } else { p - lo };
        let v_az = u * (2.0 * feasible[0] * room(az, u, l.azimuth_rad[0], l.azimuth_rad[1]) / 1.1).sqrt().min(l.max_rate_rad_s[0]);
        let v_pitch = w * (2.0 * feasible[1] * room(pitch, w, l.pitch_rad[0], l.pitch_rad[1]) / 1.1).sqrt().min(l.max_rate_rad_s[1]);
        let mut r = rig(&s, &gains, Idle::Here, [az, pitch, v_az, v_pitch]);
        r.run(1, |_| {});
        r.command(Command::Angles(Axes::new(goal_az, goal_pitch)));
        let mut bits = 0;
        let inside = |r: &Axes| r[0] >= l.azimuth_rad[0] - 1e-9 && r[0] <= l.azimuth_rad[1] + 1e-9 && r[1] >= l.pitch_rad[0] - 1e-9 && r[1] <= l.pitch_rad[1] + 1e-9;
        let mut check = |x: &LoopSample| -> Result<(), TestCaseError> {
            bits |= x.faults;
            prop_assert!(inside(&x.reference.theta_rad), "reference {:?}", x.reference.theta_rad);
            prop_assert_eq!(x.faults & faults::END_STOP, 0);
            Ok(())
        };
        let mut result = Ok(());
        r.run((estop_s * s.rate_hz) as u64, |x| if result.is_ok() { result = check(x) });
        result?;
        r.command(Command::Mode(Mode::Estop));
        let mut result = Ok(());
        r.run(3000, |x| if result.is_ok() { result = check(x) });
        result?;
        let x = r.plant.state();
        if bits & faults::CANNOT_STOP_IN_TRAVEL == 0 {
            // The mechanism within the stop law's tracking error of the braking reference.
            let near = |v: f64, r: [f64; 2]| v >= r[0] - 5e-3 && v <= r[1] + 5e-3;
            prop_assert!(near(x[0], l.azimuth_rad) && near(x[1], l.pitch_rad), "stopped at {:?}", x);
            prop_assert!(x[2].abs() < 1e-3 && x[3].abs() < 1e-3, "not at rest: {:?}", x);
        }
    }
}

/// The largest torque change from one period to the next over `samples`, N m.
fn largest_step(samples: &[LoopSample]) -> f64 {
    samples.windows(2).map(|w| (w[1].output.torque_nm - w[0].output.torque_nm).amax()).fold(0.0, f64::max)
}

/// Jerk-limited: neither the stop nor the resume after it steps the torque by M0 a (the
/// stop stepped 33 N m before). A resume ramps at 200 rad/s³ (3.5 N m per period on the
/// azimuth's 17.4 kg m²), a stop at 1000 rad/s³ (17.4 N m per period).
#[test]
fn stopping_and_resuming_ramp_the_torque() {
    let s = station();
    let mut r = rig(&s, &ControllerKind::Rnfttsm.paper_gains(), Idle::Here, [0.0, 0.5, 0.0, 0.0]);
    let mut all = Vec::new();
    r.run(500, |x| all.push(*x));
    r.command(Command::Angles(Axes::new(1.5, 1.2)));
    r.run(400, |x| all.push(*x));
    let moving = largest_step(&all[500..]);
    r.command(Command::Mode(Mode::Estop));
    let at_stop = all.len();
    r.run(1500, |x| all.push(*x));
    let stopping = largest_step(&all[at_stop - 1..at_stop + 100]);
    r.command(Command::Mode(Mode::Run));
    let at_resume = all.len();
    r.run(3000, |x| all.push(*x));
    let resuming = largest_step(&all[at_resume - 1..at_resume + 100]);
    eprintln!("largest torque step: moving {moving:.2}, entering the stop {stopping:.2}, resuming {resuming:.2} N m");
    assert!(resuming <= 10.0, "resume steps the torque by {resuming} N m");
    assert!(stopping <= 20.0, "the stop steps the torque by {stopping} N m");
    let e = (r.theta() - Axes::new(1.5, 1.2)).amax();
    assert!(e < 1e-3, "RUN went on to the goal: error {e}");
}

/// A target passing almost overhead: the reference's rates stay within the motion
/// limits, and the station says `reference-limited` while it lags.
#[test]
fn a_target_near_the_zenith_is_chased_within_the_rate_limits() {
    let s = station();
    let mut r = rig(&s, &ControllerKind::Rnfttsm.paper_gains(), Idle::Here, [0.0, 0.5, 0.0, 0.0]);
    r.run(200, |_| {});
    let t = apdl_core::supervisor::TargetSpec { position_m: [-400.0, 30.0, 1500.0].into(), velocity_mps: [60.0, 0.0, 0.0].into() };
    r.command(Command::Target(t));
    let (mut fastest, mut limited, mut bits) = (Axes::zeros(), false, 0);
    r.run(14_000, |x| {
        fastest = fastest.sup(&x.reference.theta_dot_rad_s.abs());
        limited |= x.faults & faults::REFERENCE_LIMITED != 0;
        bits |= x.faults;
    });
    eprintln!("fastest reference rates {fastest:?} rad/s; faults seen {:?}", faults::names(bits).collect::<Vec<_>>());
    let m = s.limits.max_rate_rad_s;
    assert!(fastest[0] <= m[0] + 1e-9 && fastest[1] <= m[1] + 1e-9, "reference rates {fastest:?}");
    assert!(limited, "never said the reference lags");
}

