//! The real loop (issue: control that survives what a drive adds): the envelope's discrete
//! stability check, the drive's delay and lag in the simulator, and the low-passed TDDO.

use apdl_core::closed_loop;
use apdl_core::config::{ControllerKind, ControllerOptions, FixedTimeGains, Gains, SCANNER_TORQUE_LIMIT_NM};
use apdl_core::control::stability::{LinearLaw, LoopModel, spectral_radius};
use apdl_core::plant::{ActuatorConfig, PlantConfig, Simulator};
use apdl_core::supervisor::{Command, Idle, Refusal, Supervisor, SupervisorConfig};
use apdl_core::State4;

const REAL_DRIVE: ActuatorConfig = ActuatorConfig { delay_periods: 1, torque_lag_s: 1.5e-3 };

/// The law behind `drive`, its model's inertia as given (not identified).
fn supervisor(gains: &Gains, drive: ActuatorConfig) -> Supervisor {
    identifying(gains, drive, false)
}

fn identifying(gains: &Gains, drive: ActuatorConfig, identify: bool) -> Supervisor {
    let mut options = ControllerOptions { actuator: drive, ..ControllerOptions::default() };
    options.inertia_identification.enabled = identify;
    Supervisor::new(gains, SupervisorConfig::new(1e-3, options, apdl_core::plant::RigidBodyModel::paper(), Idle::Paper)).unwrap()
}

/// Largest steady (4 to 6 s) azimuth error and torque step of a run behind `drive`.
fn steady(gains: &Gains, drive: ActuatorConfig) -> (f64, f64) {
    let plant = PlantConfig { actuator: drive, torque_limit_nm: Some(SCANNER_TORQUE_LIMIT_NM), ..PlantConfig::paper() };
    let mut sup = supervisor(gains, drive);
    let mut sim = Simulator::new(&plant, State4::new(0.2, 2.1, 0.0, -0.1));
    let (mut err, mut step, mut last): (f64, f64, Option<apdl_core::Axes>) = (0.0, 0.0, None);
    closed_loop::run(&mut sup, &mut sim, 6000, |s| {
        if s.step >= 4000 {
            err = err.max((s.theta_true_rad - s.reference.theta_rad).amax());
            if let Some(l) = last {
                step = step.max((s.output.torque_nm - l).amax());
            }
            last = Some(s.output.torque_nm);
        }
    });
    (err, step)
}

/// A gain set the discrete analysis calls unstable behind the station's drive is refused,
/// and in simulation behind that drive it indeed does not hold the goal; the default set is
/// accepted and holds it.
#[test]
fn the_envelope_refuses_what_the_drive_would_destabilise_and_the_simulation_agrees() {
    let default = ControllerKind::Rnfttsm.paper_gains();
    let stiff = Gains::Rnfttsm(FixedTimeGains { gain_cap: 0.5, tddo_smoothing: 1.0, ..FixedTimeGains::paper_rnfttsm() });
    let model = LoopModel { period_s: 1e-3, actuator: REAL_DRIVE };
    let rho = |g: &Gains| spectral_radius(&LinearLaw::of(g, 0, 1e-3).unwrap(), &model, 1.2);
    assert!(rho(&stiff) > 1.0 && rho(&default) < 0.99, "stiff {} default {}", rho(&stiff), rho(&default));

    let mut station = supervisor(&default, REAL_DRIVE);
    let refused = station.command(&Command::Gains(stiff));
    let e = refused.outcome.unwrap_err();
    assert!(matches!(e, Refusal::Envelope(_)), "{e}");
    assert!(e.to_string().contains("unstable") && e.to_string().contains("delay of 1 periods"), "{e}");
    assert_eq!(station.gains(), default);
    // Without the drive the same set is stable, and accepted.
    let ideal = supervisor(&default, ActuatorConfig::default());
    let mut ctx = ideal.config().loop_context();
    ctx.inertia_ratio_range = [1.2, 1.2];
    assert!(apdl_core::supervisor::envelope::check(&stiff, &ctx).is_ok());

    let (err_default, step_default) = steady(&default, REAL_DRIVE);
    let (err_stiff, step_stiff) = steady(&stiff, REAL_DRIVE);
    println!("behind a 1-period delay and a 1.5 ms torque loop: default |e1| {err_default:.2e} rad, step {step_default:.1} N m; refused set {err_stiff:.2e} rad, step {step_stiff:.1} N m");
    assert!(err_default < 1e-5 && step_default < 5.0, "default: {err_default} rad, {step_default} N m");
    assert!(err_stiff > 10.0 * err_default && step_stiff > 20.0, "refused set: {err_stiff} rad, {step_stiff} N m");
}

/// The paper's literal law is refused on a station unless it says so.
#[test]
fn the_literal_law_needs_the_stations_permission() {
    let literal = Gains::Rnfttsm(FixedTimeGains::literal_rnfttsm());
    let mut s = supervisor(&ControllerKind::Rnfttsm.paper_gains(), ActuatorConfig::default());
    let e = s.command(&Command::Gains(literal)).outcome.unwrap_err().to_string();
    assert!(e.contains("allow_literal_law"), "{e}");
    let mut station = apdl_core::station::StationConfig::named("x");
    station.gains = literal;
    assert!(station.validate().unwrap_err().to_string().contains("allow_literal_law"));
    station.supervision.allow_literal_law = true;
    station.validate().unwrap();
}

/// The gains a station starts with are checked against its drive.
#[test]
fn a_station_file_with_gains_its_drive_cannot_hold_is_refused() {
    let mut station = apdl_core::station::StationConfig::named("x");
    station.actuator = REAL_DRIVE;
    station.validate().unwrap();
    if let Gains::Rnfttsm(g) = &mut station.gains {
        g.gain_cap = 0.5;
    }
    let e = station.validate().unwrap_err().to_string();
    assert!(e.starts_with("gains: axis 0: the sampled loop would be unstable"), "{e}");
}

/// With a 0.5x inertia the paper's observer (λ = 1) sits on time-delay control's limit and
/// the loop rings; the default λ = 0.5 holds. With the inertia identified, λ = 1 holds too.
#[test]
fn the_low_passed_observer_holds_a_mechanism_half_as_heavy_as_the_model() {
    let run = |lambda: f64, identify: bool| {
        let g = Gains::Rnfttsm(FixedTimeGains { tddo_smoothing: lambda, ..FixedTimeGains::paper_rnfttsm() });
        let plant = PlantConfig { inertia_ratio: Some(0.5), ..PlantConfig::paper() };
        let mut sup = identifying(&g, ActuatorConfig::default(), identify);
        let mut sim = Simulator::new(&plant, State4::new(0.2, 2.1, 0.0, -0.1));
        let mut err: f64 = 0.0;
        closed_loop::run(&mut sup, &mut sim, 6000, |s| {
            if s.step >= 4000 {
                err = err.max((s.theta_true_rad - s.reference.theta_rad).amax());
            }
        });
        err
    };
    let (paper, smoothed, identified) = (run(1.0, false), run(0.5, false), run(1.0, true));
    println!("true inertia 0.5x: steady |e1| with lambda 1: {paper:.2e}, 0.5: {smoothed:.2e}, 1 identified: {identified:.2e}");
    assert!(smoothed < 1e-5 && paper > 1e-4, "lambda 1: {paper}, 0.5: {smoothed}");
    assert!(identified < 1e-5, "lambda 1, the inertia identified: {identified}");
}
