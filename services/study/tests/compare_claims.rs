//! What the comparison must show (issue 7), with the shipped tuned gains (deploy/tuned.toml),
//! asserted in simulated time.

use apdl_core::config::{ControllerKind, ControllerOptions, Gains, SCANNER_TORQUE_LIMIT_NM, SofntsmGains};
use apdl_study::metrics::RunMetrics;
use apdl_study::tune::TunedSets;
use apdl_study::{Condition, StudyConfig, run_one};

fn rnfttsm_under(condition: Condition) -> Vec<RunMetrics> {
    let tuned = TunedSets::shipped();
    let set = tuned.find(ControllerKind::Rnfttsm, condition).expect("deploy/tuned.toml has rnfttsm under every condition");
    let mut config = condition.scanner(&StudyConfig::default());
    if let Some(d) = set.differentiator {
        config.options.differentiator = d;
    }
    (1..=5).map(|ic| RunMetrics::of(&run_one(&config, &set.gains, ic, config.steps()).unwrap(), 1e-3)).collect()
}

/// RNFTTSM with the shipped defaults (gains, differentiator, observer), untuned.
fn rnfttsm_default_under(condition: Condition) -> Vec<RunMetrics> {
    let config = condition.scanner(&StudyConfig::default());
    let gains = ControllerKind::Rnfttsm.paper_gains();
    (1..=5).map(|ic| RunMetrics::of(&run_one(&config, &gains, ic, config.steps()).unwrap(), 1e-3)).collect()
}

/// The real loop: settling, torque limits and steps as on the scanner; the steady error
/// within 5e-6 rad with the defaults and with the tuned set (README, Control: the inertia
/// identified, the pitch's observer at 200 rad/s).
#[test]
fn rnfttsm_on_the_real_loop_settles_within_limits_with_default_and_tuned_gains() {
    for (what, metrics, rms) in [("default gains", rnfttsm_default_under(Condition::Real), 5e-6), ("tuned gains", rnfttsm_under(Condition::Real), 5e-6)] {
        for (i, m) in metrics.iter().enumerate() {
            for axis in 0..2 {
                let ts = m.settling_time_s[axis].unwrap_or(f64::INFINITY);
                assert!(ts <= 1.5, "real, {what}, x(0) no. {} axis {axis}: settles at {ts} s", i + 1);
                assert!(m.max_abs_torque_nm[axis] <= SCANNER_TORQUE_LIMIT_NM[axis], "real, {what}, x(0) no. {}: {m:?}", i + 1);
                assert!(m.rms_error_rad_after_4s[axis] <= rms, "real, {what}, x(0) no. {}: {m:?}", i + 1);
                assert!(m.max_torque_step_nm_after_4s[axis] <= 20.0, "real, {what}, x(0) no. {}: {m:?}", i + 1);
            }
        }
    }
}

/// Encoders out of the box: the default observer, untuned, settles well within 1.5 s with
/// a steady error within 5e-6 rad (half a count of 2^20: 3.0e-6 rad).
#[test]
fn rnfttsm_with_default_gains_on_encoders_settles_with_micro_radian_error() {
    for condition in [Condition::Encoder, Condition::Both] {
        for (i, m) in rnfttsm_default_under(condition).iter().enumerate() {
            for axis in 0..2 {
                let ts = m.settling_time_s[axis].unwrap_or(f64::INFINITY);
                assert!(ts <= 1.3, "{condition}, x(0) no. {} axis {axis}: settles at {ts} s ({m:?})", i + 1);
                assert!(m.rms_error_rad_after_4s[axis] <= 5e-6, "{condition}, x(0) no. {}: {m:?}", i + 1);
                assert!(m.max_torque_step_nm_after_4s[axis] <= 20.0, "{condition}, x(0) no. {}: {m:?}", i + 1);
            }
        }
    }
}

#[test]
fn rnfttsm_with_default_gains_settles_behind_a_delay_a_torque_loop_and_a_wrong_inertia() {
    for condition in [Condition::Delay, Condition::TorqueLag, Condition::InertiaLow, Condition::InertiaHigh, Condition::Encoder] {
        for (i, m) in rnfttsm_default_under(condition).iter().enumerate() {
            for axis in 0..2 {
                let ts = m.settling_time_s[axis].unwrap_or(f64::INFINITY);
                assert!(ts <= 1.5, "{condition}, x(0) no. {} axis {axis}: settles at {ts} s ({m:?})", i + 1);
            }
        }
    }
}

#[test]
fn rnfttsm_on_a_real_scanner_settles_within_limits_with_micro_radian_error() {
    for (i, m) in rnfttsm_under(Condition::Both).iter().enumerate() {
        for axis in 0..2 {
            let ts = m.settling_time_s[axis].expect("settles");
            assert!(ts <= 1.5, "x(0) no. {} axis {axis}: settles at {ts} s", i + 1);
            assert!(m.max_abs_torque_nm[axis] <= SCANNER_TORQUE_LIMIT_NM[axis], "x(0) no. {}: {m:?}", i + 1);
            assert!(m.rms_error_rad_after_4s[axis] <= 5e-6, "x(0) no. {}: {m:?}", i + 1);
            assert!(m.max_torque_step_nm_after_4s[axis] <= 20.0, "x(0) no. {}: {m:?}", i + 1);
        }
    }
}

#[test]
fn rnfttsm_in_the_papers_condition_has_sub_micro_radian_error_and_no_kicks() {
    for (i, m) in rnfttsm_under(Condition::Paper).iter().enumerate() {
        for axis in 0..2 {
            assert!(m.settling_time_s[axis].expect("settles") <= 1.5, "x(0) no. {}: {m:?}", i + 1);
            assert!(m.rms_error_rad_after_4s[axis] <= 1e-6, "x(0) no. {}: {m:?}", i + 1);
            assert!(m.max_torque_step_nm_after_4s[axis] <= 20.0, "x(0) no. {}: {m:?}", i + 1);
        }
    }
}

/// Windup: a long saturated start (a tight torque limit) must not leave the integrators
/// or the observer charged. RNFTTSM's recovery overshoots no more than the unsaturated run;
/// SOFNTSM's super-twisting integral (reported as d̂ = -z) stays within what the free run
/// needs. (SOFNTSM does overshoot by 2e-2 rad under 60 N m: it arrives fast with too
/// little torque to brake, which its surface does not know; that is not windup.)
#[test]
fn no_windup_after_a_long_saturated_start() {
    let base = StudyConfig::default();
    // RNFTTSM at δ̄ = 1 on the paper's surface (`saturation_aware = false`): its only
    // memory is the TDDO, and that is what this test is about. At the default δ̄ = 3 that
    // surface overshoots by 7.8e-3 rad under these limits (a quarter of the scanner's): not
    // windup but a surface that brakes harder than the torque allows, which the
    // saturation-aware surface removes (the next tests; README, Control).
    let rnfttsm = apdl_core::config::FixedTimeGains { switching_gain: [1.0; 2], ..apdl_core::config::FixedTimeGains::paper_rnfttsm() };
    for gains in [Gains::Rnfttsm(rnfttsm), Gains::Sofntsm(SofntsmGains::default())] {
        let free = RunMetrics::of(&run_one(&base, &gains, 2, base.steps()).unwrap(), 1e-3);
        let mut tight = base.clone();
        let limit = [60.0, 40.0];
        tight.plant.torque_limit_nm = Some(limit);
        tight.options = ControllerOptions { torque_limit_nm: limit, saturation_aware: false, ..base.options };
        let run = run_one(&tight, &gains, 2, tight.steps()).unwrap();
        let saturated = run.samples.iter().take(1000).filter(|s| s.output.limited.iter().any(|l| *l)).count();
        assert!(saturated > 300, "{}: saturated in only {saturated} of the first 1000 periods", gains.kind());
        let m = RunMetrics::of(&run, 1e-3);
        if gains.kind() == ControllerKind::Sofntsm {
            let free_run = run_one(&base, &gains, 2, base.steps()).unwrap();
            let peak = |r: &apdl_study::Run, i: usize| r.samples.iter().map(|s| s.output.d_hat_rad_s2[i].abs()).fold(0.0, f64::max);
            for axis in 0..2 {
                assert!(m.settling_time_s[axis].is_some(), "sofntsm: never settles under the tight limit");
                assert!(peak(&run, axis) <= peak(&free_run, axis) * 1.5 + 1.0, "sofntsm axis {axis}: integral {} vs free {}", peak(&run, axis), peak(&free_run, axis));
            }
            continue;
        }
        for axis in 0..2 {
            assert!(m.settling_time_s[axis].is_some(), "{}: never settles under the tight limit", gains.kind());
            assert!(
                m.overshoot_rad[axis] <= free.overshoot_rad[axis] + 1e-3,
                "{} axis {axis}: overshoot {} saturated vs {} free",
                gains.kind(),
                m.overshoot_rad[axis],
                free.overshoot_rad[axis]
            );
        }
    }
}

/// Issue 16: under the four conditions of the paper's question (paper, torque-limits,
/// encoder, both), every controller but PD settles 5/5 within 1.5 s with its shipped gains
/// and the supervisor in the loop, never stopped by it; RNFTTSM holds within 5e-6 rad with
/// steps of at most 20 N m.
#[test]
fn every_sliding_mode_law_settles_in_the_four_conditions() {
    let tuned = TunedSets::shipped();
    for condition in [Condition::Paper, Condition::TorqueLimits, Condition::Encoder, Condition::Both] {
        for kind in [ControllerKind::Rnfttsm, ControllerKind::Nfttsm, ControllerKind::Sofntsm] {
            let set = tuned.find(kind, condition).unwrap_or_else(|| panic!("deploy/tuned.toml has no {kind:?} under {condition}"));
            let mut config = condition.scanner(&StudyConfig::default());
            if let Some(d) = set.differentiator {
                config.options.differentiator = d;
            }
            for ic in 1..=5 {
                let run = run_one(&config, &set.gains, ic, config.steps()).unwrap();
                let stopped = run.samples.iter().any(|s| s.faults & (apdl_core::faults::ESTOP | apdl_core::faults::DIVERGING) != 0);
                assert!(!stopped, "{kind:?} under {condition}, x(0) no. {ic}: the supervisor stopped it");
                let m = RunMetrics::of(&run, 1e-3);
                for axis in 0..2 {
                    let ts = m.settling_time_s[axis].unwrap_or(f64::INFINITY);
                    assert!(ts <= 1.5, "{kind:?} under {condition}, x(0) no. {ic} axis {axis}: settles at {ts} s");
                    if kind == ControllerKind::Rnfttsm {
                        assert!(m.rms_error_rad_after_4s[axis] <= 5e-6, "{condition}, x(0) no. {ic}: {m:?}");
                        assert!(m.max_torque_step_nm_after_4s[axis] <= 20.0, "{condition}, x(0) no. {ic}: {m:?}");
                    }
                }
            }
        }
    }
}

/// The saturation-aware surface (README, Control): under the scanner's torque limits the
/// defaults reach every goal without overshooting it by more than the settling tolerance
/// and settle within 1 s; the paper's surface there (`saturation_aware = false`) arrives
/// too fast to brake and overshoots by 4.4e-3 rad from x(0) no. 4 under `both`, and takes
/// up to 1.22 s.
#[test]
fn under_torque_limits_the_surface_brakes_within_the_torque() {
    let gains = ControllerKind::Rnfttsm.paper_gains();
    for condition in [Condition::TorqueLimits, Condition::Both, Condition::Real] {
        let config = condition.scanner(&StudyConfig::default());
        assert!(config.options.saturation_aware);
        for ic in 1..=5 {
            let m = RunMetrics::of(&run_one(&config, &gains, ic, config.steps()).unwrap(), 1e-3);
            for axis in 0..2 {
                let ts = m.settling_time_s[axis].unwrap_or(f64::INFINITY);
                assert!(ts <= 1.0, "{condition}, x(0) no. {ic} axis {axis}: settles at {ts} s");
                assert!(m.overshoot_rad[axis] <= 1e-3, "{condition}, x(0) no. {ic} axis {axis}: overshoot {}", m.overshoot_rad[axis]);
            }
        }
    }
    // The contrast shows with the pitch observed at 120 rad/s (the default before the
    // pitch had its own): at 200 its faster estimate brakes the paper's surface in time.
    let mut paper_surface = Condition::Both.scanner(&StudyConfig::default());
    paper_surface.options.saturation_aware = false;
    paper_surface.options.differentiator = apdl_core::estimate::DifferentiatorConfig::observer(120.0);
    let m = RunMetrics::of(&run_one(&paper_surface, &gains, 4, paper_surface.steps()).unwrap(), 1e-3);
    assert!(m.overshoot_rad[1] > 2e-3, "the paper's surface under both, x(0) no. 4: {m:?}");
}

/// The inertia behind the real drive, identified from each run's own first move, within
/// 3 % of the truth (-30 % to +50 % off the model's).
#[test]
fn the_real_loop_identifies_its_inertia() {
    let config = Condition::Real.scanner(&StudyConfig::default());
    let gains = ControllerKind::Rnfttsm.paper_gains();
    for ic in 1..=5 {
        let truth = apdl_study::scenario::REAL_INERTIA_RATIOS[ic - 1];
        let run = run_one(&config, &gains, ic, 2000).unwrap();
        let found = run.identified_inertia_ratio.expect("the first move excites the inertia");
        assert!((found / truth - 1.0).abs() < 0.03, "x(0) no. {ic}: identified {found}, truly {truth}");
    }
    // The paper's study knows its model: nothing is identified.
    let paper = StudyConfig::default();
    assert_eq!(run_one(&paper, &gains, 1, 2000).unwrap().identified_inertia_ratio, None);
}
