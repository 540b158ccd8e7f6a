//! Encoder-only sensing: the plant gives quantised angles, the controller estimates rates.

use apdl_core::State4;
use apdl_core::config::{ControllerOptions, Gains};
use apdl_core::control::{self, StepInput};
use apdl_core::estimate::DifferentiatorConfig;
use apdl_core::plant::{EncoderConfig, PlantConfig, Rates, Simulator};
use apdl_core::reference::{PaperReference, Trajectory};

#[test]
fn the_encoder_gives_quantised_angles_only() {
    let cfg = PlantConfig { encoder: Some(EncoderConfig::default()), ..PlantConfig::paper() };
    let mut sim = Simulator::new(&cfg, State4::new(0.2, 2.1, 0.3, -0.1));
    let m = sim.measure();
    let q = std::f64::consts::TAU / (1u64 << 20) as f64;
    assert_eq!(m.rates, Rates::Absent);
    assert_eq!(m.theta_dot_rad_s, apdl_core::Axes::zeros());
    for (i, truth) in [0.2, 2.1].iter().enumerate() {
        assert!((m.theta_rad[i] - truth).abs() <= q / 2.0 + 1e-15);
        let counts = m.theta_rad[i] / q - 0.5;
        assert!((counts - counts.round()).abs() < 1e-6, "not on a count centre");
    }
}

/// Closed loop on encoder angles: the estimated velocity follows the true one, and the
/// observer (the default) and the model-assisted differentiator beat backward differences.
#[test]
fn estimated_velocity_tracks_the_truth_better_than_backward_differences() {
    let rms_velocity_error = |d: DifferentiatorConfig| {
        let cfg = PlantConfig { encoder: Some(EncoderConfig::default()), ..PlantConfig::paper() };
        let options = ControllerOptions { torque_limit_nm: [1e4; 2], differentiator: d, ..Default::default() };
        let mut c = control::build(&Gains::Rnfttsm(apdl_core::config::FixedTimeGains::paper_rnfttsm()), &options, &cfg.nominal).unwrap();
        let mut sim = Simulator::new(&cfg, State4::new(0.2, 2.1, 0.0, -0.1));
        let (mut sum, mut n) = (0.0, 0.0);
        for k in 0..6000u64 {
            let truth = sim.state();
            let r = PaperReference.sample(k as f64 * 1e-3);
            let out = c.step(&StepInput { measurement: sim.measure(), reference: r, period_s: 1e-3 });
            if k >= 4000 {
                for i in 0..2 {
                    sum += (out.e2_rad_s[i] + r.theta_dot_rad_s[i] - truth[2 + i]).powi(2);
                    n += 1.0;
                }
            }
            sim.advance_to(&out.torque_nm, (k + 1) as f64 * 1e-3);
        }
        (sum / n).sqrt()
    };
    let observer = rms_velocity_error(DifferentiatorConfig::default());
    let levant = rms_velocity_error(DifferentiatorConfig::levant());
    let backward = rms_velocity_error(DifferentiatorConfig::BackwardDifference);
    eprintln!("steady velocity error rms: observer {observer:.2e}, levant {levant:.2e}, backward difference {backward:.2e} rad/s");
    for (name, rms) in [("observer", observer), ("levant", levant)] {
        assert!(rms < 1e-3, "{name} {rms}");
        assert!(rms < backward / 2.0, "{name} {rms} vs backward {backward}");
    }
}
