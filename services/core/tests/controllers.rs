//! Controller behaviour at the edges, the TDDO, live retuning and determinism.

use apdl_core::config::{AccelerationSource, ControllerKind, ControllerOptions, FixedTimeGains, Gains, PdGains};
use apdl_core::control::{self, Controller, GainSwapError, StepInput, flags};
use apdl_core::plant::{Disturbance, Measurement, PlantConfig, RigidBodyModel, Simulator};
use apdl_core::reference::{PaperReference, Reference, Trajectory};
use apdl_core::supervisor::{Idle, Supervisor, SupervisorConfig};
use apdl_core::{Axes, State4, closed_loop};

fn build(kind: ControllerKind) -> Box<dyn Controller> {
    control::build(&kind.paper_gains(), &ControllerOptions::default(), &RigidBodyModel::paper()).unwrap()
}

fn input(theta: Axes, theta_dot: Axes, reference: Reference) -> StepInput {
    StepInput {
        measurement: Measurement { theta_rad: theta, theta_dot_rad_s: theta_dot, ..Measurement::default() },
        reference,
        period_s: 1e-3,
    }
}


fn supervised(kind: ControllerKind, options: ControllerOptions) -> Supervisor {
    let config = SupervisorConfig::new(1e-3, options, RigidBodyModel::paper(), Idle::Paper);
    Supervisor::new(&kind.paper_gains(), config).unwrap()
}

#[test]
fn torque_is_finite_at_zero_error_huge_error_and_bad_input() {
    let limit = ControllerOptions::default().torque_limit_nm;
    let hold = Reference::hold(Axes::new(0.5, 1.0));
    for kind in ControllerKind::ALL {
        let mut c = build(kind);
        // e1 = 0 exactly, with and without velocity error.
        for e2 in [0.0, 0.3, -0.3] {
            let out = c.step(&input(Axes::new(0.5, 1.0), Axes::new(e2, e2), hold));
            assert!(out.torque_nm.iter().all(|v| v.is_finite()), "{kind} e1=0 e2={e2}: {:?}", out.torque_nm);
        }
        // Huge errors: limited, finite, pushing back.
        for big in [1e3, 1e150, f64::MAX] {
            let out = c.step(&input(Axes::new(big, -big), Axes::new(big, -big), hold));
            assert!(out.torque_nm.iter().all(|v| v.is_finite()), "{kind} e1={big}: {:?}", out.torque_nm);
            assert!(out.torque_nm[0].abs() <= limit[0] && out.torque_nm[1].abs() <= limit[1]);
        }
        // Non-finite input: zero torque, flagged.
        for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
            let out = c.step(&input(Axes::new(bad, 0.0), Axes::zeros(), hold));
            assert_eq!(out.torque_nm, Axes::zeros(), "{kind}");
            assert_ne!(out.flags & flags::NONFINITE_INPUT, 0);
            let mut r = hold;
            r.theta_ddot_rad_s2[1] = bad;
            let out = c.step(&input(Axes::new(0.5, 1.0), Axes::zeros(), r));
            assert_eq!(out.torque_nm, Axes::zeros(), "{kind}");
        }
    }
}

#[test]
fn huge_error_pushes_the_right_way() {
    let mut c = build(ControllerKind::Rnfttsm);
    let out = c.step(&input(Axes::new(100.0, -100.0), Axes::zeros(), Reference::hold(Axes::zeros())));
    assert!(out.torque_nm[0] < 0.0 && out.torque_nm[1] > 0.0, "{:?}", out.torque_nm);
}

/// With measured acceleration, the paper's TDDO (λ = 1) returns exactly the lumped
/// disturbance seen over the last period: here pure external torque, so d = M0⁻¹ τ_d(t_k).
#[test]
fn tddo_recovers_the_lumped_disturbance() {
    let mut plant_cfg = PlantConfig::paper();
    plant_cfg.uncertainty = 0.0;
    let model = plant_cfg.nominal;
    let dist = plant_cfg.disturbance.clone();
    for source in [AccelerationSource::Measured, AccelerationSource::VelocityDifference] {
        let options = ControllerOptions {
            acceleration_source: source,
            inertia_identification: apdl_core::identify::IdentificationConfig::OFF,
            ..ControllerOptions::default()
        };
        let paper_observer = apdl_core::config::Gains::Rnfttsm(apdl_core::config::FixedTimeGains { tddo_smoothing: 1.0, ..apdl_core::config::FixedTimeGains::paper_rnfttsm() });
        let mut c = Supervisor::new(&paper_observer, SupervisorConfig::new(1e-3, options, RigidBodyModel::paper(), Idle::Paper)).unwrap();
        let mut plant = Simulator::new(&plant_cfg, State4::new(0.2, 2.1, 0.0, -0.1));
        let mut worst: f64 = 0.0;
        closed_loop::run(&mut c, &mut plant, 3000, |s| {
            if s.step < 10 {
                return;
            }
            let m0 = model.mass(&s.measurement.theta_rad);
            let d_true = m0.try_inverse().unwrap() * dist.at(s.measurement.t_s);
            worst = worst.max((s.output.d_hat_rad_s2 - d_true).amax());
        });
        match source {
            AccelerationSource::Measured => assert!(worst < 1e-9, "{source:?}: {worst}"),
            // One period of delay on a 100 Hz, 0.5 N m term: |Δd| ≈ 0.5·200π·1e-3 / M ≈ 0.15.
            AccelerationSource::VelocityDifference => assert!(worst < 0.5, "{source:?}: {worst}"),
        }
    }
}

#[test]
fn tddo_uses_the_applied_torque_not_the_command() {
    let mut cfg = PlantConfig::paper();
    cfg.uncertainty = 0.0;
    cfg.disturbance = Disturbance::none();
    cfg.torque_limit_nm = Some([5.0, 5.0]);
    let mut c = supervised(ControllerKind::Rnfttsm, ControllerOptions::default());
    let mut plant = Simulator::new(&cfg, State4::new(0.2, 2.1, 0.0, -0.1));
    let mut worst: f64 = 0.0;
    // The commands are far above 5 N m, so the actuator clips every one of them; the
    // estimate stays at the true d = 0 only because it is computed from the applied torque.
    closed_loop::run(&mut c, &mut plant, 200, |s| {
        assert!(s.measurement.applied_torque_nm.amax() <= 5.0);
        worst = worst.max(s.output.d_hat_rad_s2.amax());
    });
    assert!(worst < 1e-9, "{worst}");
}

#[test]
fn set_gains_refuses_wrong_controller_and_invalid_sets_and_changes_nothing() {
    let mut c = build(ControllerKind::Rnfttsm);
    let before = c.gains();
    let err = c.set_gains(&Gains::Pd(PdGains::default())).unwrap_err();
    assert!(matches!(err, GainSwapError::WrongController { .. }), "{err}");
    let mut bad = FixedTimeGains::paper_rnfttsm();
    bad.q = 2;
    let err = c.set_gains(&Gains::Rnfttsm(bad)).unwrap_err();
    assert!(err.to_string().contains("q: must be a positive odd integer"), "{err}");
    assert_eq!(c.gains(), before);
    let mut good = FixedTimeGains::paper_rnfttsm();
    good.beta = [6.0, 7.0];
    c.set_gains(&Gains::Rnfttsm(good)).unwrap();
    assert_eq!(c.gains(), Gains::Rnfttsm(good));
}

#[test]
fn simulation_is_deterministic_bit_for_bit() {
    let run = || {
        let cfg = PlantConfig::paper();
        let mut c = supervised(ControllerKind::Rnfttsm, ControllerOptions::default());
        let mut plant = Simulator::new(&cfg, State4::new(0.8, 3.0, 0.5, 0.5));
        let mut trace = Vec::new();
        closed_loop::run(&mut c, &mut plant, 2000, |s| trace.push(s.output.torque_nm));
        (trace, plant.state())
    };
    let (a, xa) = run();
    let (b, xb) = run();
    assert_eq!(a.len(), b.len());
    assert!(a.iter().zip(&b).all(|(x, y)| x[0].to_bits() == y[0].to_bits() && x[1].to_bits() == y[1].to_bits()));
    assert_eq!(xa, xb);
}

#[test]
fn reference_derivatives_are_consistent() {
    let h = 1e-6;
    for k in 0..30 {
        let t = 0.05 + 0.3 * k as f64;
        let r = PaperReference.sample(t);
        let (a, b) = (PaperReference.sample(t - h), PaperReference.sample(t + h));
        let d1 = (b.theta_rad - a.theta_rad) / (2.0 * h);
        let d2 = (b.theta_dot_rad_s - a.theta_dot_rad_s) / (2.0 * h);
        assert!((d1 - r.theta_dot_rad_s).amax() < 1e-7 && (d2 - r.theta_ddot_rad_s2).amax() < 1e-6, "t={t}");
    }
}
