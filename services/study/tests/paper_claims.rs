//! What the study must show (issue 2), asserted in simulated time.

use apdl_core::config::ControllerKind;
use apdl_study::metrics::RunMetrics;
use apdl_study::{StudyConfig, run_study, sliding_phase};

#[test]
fn rnfttsm_settles_every_initial_state_within_1_5_s_with_small_steady_error() {
    let config = StudyConfig::default();
    let jobs = config.jobs(Some(ControllerKind::Rnfttsm), None).unwrap();
    let runs = run_study(&config, &jobs, &|| {}).unwrap();
    assert_eq!(runs.len(), 5);
    for r in &runs {
        let m = RunMetrics::of(r, 1e-3);
        for axis in 0..2 {
            let ts = m.settling_time_s[axis].expect("settles");
            assert!(ts <= 1.5, "x(0) no. {} axis {axis}: settles at {ts} s", r.initial);
            assert!(m.rms_error_rad_after_4s[axis] <= 1e-4, "x(0) no. {} axis {axis}: {:?}", r.initial, m);
        }
    }
}

#[test]
fn sliding_phase_matches_theorem_one_within_one_percent() {
    for case in sliding_phase::paper_cases() {
        for axis in 0..2 {
            let (sim, exact) = (case.simulated_s[axis], case.analytic_s[axis]);
            assert!(((sim - exact) / exact).abs() < 0.01, "beta {:?} axis {axis}: {sim} vs {exact}", case.beta);
            assert!(sim < 1.0 / case.beta[axis]);
        }
    }
}

#[test]
fn bad_study_configuration_is_refused_with_the_field_named() {
    let mut c = StudyConfig::default();
    c.control_rate_hz = 0.0;
    assert!(c.validate().unwrap_err().to_string().starts_with("control_rate_hz"));
    let mut c = StudyConfig::default();
    c.plant.integration_step_s = 0.01;
    assert!(c.validate().unwrap_err().to_string().starts_with("plant.integration_step_s"));
    let mut c = StudyConfig::default();
    c.initial_states[2][1] = f64::NAN;
    assert!(c.validate().unwrap_err().to_string().starts_with("initial_states[2]"));
    let c = StudyConfig::default();
    assert!(c.jobs(None, Some(6)).unwrap_err().to_string().starts_with("initial"));
}

#[test]
fn the_shipped_study_configuration_is_the_paper_study() {
    let text = include_str!("../../../deploy/study.toml");
    let parsed: StudyConfig = toml::from_str(text).expect("deploy/study.toml parses");
    assert_eq!(parsed, StudyConfig::default());
}
