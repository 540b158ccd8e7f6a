//! The `apdl` command line end to end: the real binary, real files.

mod kit;

use std::path::PathBuf;
use std::process::Command;

fn apdl() -> Command {
    Command::new(env!("CARGO_BIN_EXE_apdl"))
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("apdl-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn is_png(path: &PathBuf) -> bool {
    std::fs::read(path).is_ok_and(|b| b.len() > 10_000 && b.starts_with(b"\x89PNG"))
}

#[test]
fn the_study_writes_summary_runs_and_figures() {
    let out = scratch("study");
    let status = apdl().args(["simulate", "--scenario", "paper", "--for", "1s", "--out"]).arg(&out).output().unwrap();
    assert!(status.status.success(), "{}", String::from_utf8_lossy(&status.stderr));
    let table = String::from_utf8_lossy(&status.stdout);
    assert!(table.contains("rnfttsm") && table.contains("sofntsm"), "{table}");

    let summary: serde_json::Value = serde_json::from_slice(&std::fs::read(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["scenario"], "paper");
    assert_eq!(summary["control_rate_hz"], 1000.0);
    assert_eq!(summary["duration_s"], 1.0);
    assert_eq!(summary["bounds"]["total_s"][0], 3.875);
    let runs = summary["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 20);
    for key in ["settling_time_s", "rms_error_rad_after_4s", "max_abs_error_rad_after_4s", "max_abs_torque_nm", "torque_variation_nm_per_s"] {
        assert!(runs[0][key].is_array(), "{key} missing");
    }
    assert_eq!(summary["simulated_steps"], 20 * 1000);
    assert_eq!(summary["sliding_phase"].as_array().unwrap().len(), 2);

    for c in ["rnfttsm", "nfttsm", "sofntsm", "pd"] {
        for k in 1..=5 {
            let csv = std::fs::read_to_string(out.join(format!("runs/{c}-ic{k}.csv"))).unwrap();
            let mut lines = csv.lines();
            assert!(lines.next().unwrap().starts_with("t_s,theta_az_rad"));
            assert_eq!(lines.count(), 1000);
        }
    }
    for f in ["fig4_angles.png", "fig5_angle_errors.png", "fig6_velocities.png", "fig7_velocity_errors.png", "fig8_sliding_phase.png"] {
        assert!(is_png(&out.join(f)), "{f}");
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn one_run_is_recorded() {
    let dir = scratch("record");
    let file = dir.join("a.csv");
    let out = apdl()
        .args(["simulate", "--initial", "3", "--controller", "nfttsm", "--for", "250ms", "--rate", "2000", "--record"])
        .arg(&file)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let csv = std::fs::read_to_string(&file).unwrap();
    assert_eq!(csv.lines().count(), 1 + 500);
    let first: Vec<f64> = csv.lines().nth(1).unwrap().split(',').map(|v| v.parse().unwrap()).collect();
    // x(0) no. 3 is [1.2, 0.2, ...]; θ_d(0) = [0.65, 1.75].
    assert_eq!(&first[..3], &[0.0, 1.2, 0.2]);
    assert!((first[5] - (1.2 - 0.65)).abs() < 1e-12);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bounds_of_the_paper_gains() {
    let out = apdl().args(["bounds", "--json"]).output().unwrap();
    assert!(out.status.success());
    let b: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(b["reaching_s"], serde_json::json!([3.75, 3.75]));
    assert_eq!(b["sliding_s"], serde_json::json!([0.125, 0.125]));
    assert_eq!(b["total_s"], serde_json::json!([3.875, 3.875]));
    let out = apdl().args(["bounds", "--k1", "1,0.5", "--beta", "4"]).output().unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("2.6250") && text.contains("0.2500"), "{text}");
}

#[test]
fn bad_input_gets_a_clear_error() {
    let dir = scratch("bad");
    let cases = [
        ("rate = -1\n", "parsing"),
        ("control_rate_hz = -5.0\n", "control_rate_hz: must be finite and > 0"),
        ("control_rate_hz = nan\n", "control_rate_hz: must be finite and > 0"),
        ("[[controllers]]\ncontroller = \"pd\"\nkp = [1, 1]\nkd = [0, 1]\n", "kd[0]: must be > 0"),
        ("[[controllers]]\ncontroller = \"lqr\"\n", "lqr"),
        ("this is not toml", "parsing"),
    ];
    for (text, expected) in cases {
        let path = dir.join("bad.toml");
        std::fs::write(&path, text).unwrap();
        let out = apdl().args(["simulate", "--no-figures", "--for", "10ms", "--config"]).arg(&path).arg("--out").arg(dir.join("o")).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{text}: accepted");
        assert!(err.contains(expected), "{text}: expected `{expected}` in `{err}`");
    }
    let out = apdl().args(["bounds", "--beta", "x,1"]).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("`x` is not a number"));
    // Negative numbers are values, as typed: the parser takes them, the rules refuse them.
    for args in [&["bounds", "--beta", "-1,8"][..], &["bounds", "--beta", "-1"], &["bounds", "--rate", "-5"]] {
        let out = apdl().args(args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} accepted");
        assert!(!err.contains("unexpected argument") && !err.contains("found"), "{args:?}: {err}");
        assert!(err.contains("must be"), "{args:?}: {err}");
    }
    let out = apdl().args(["simulate", "--initial", "9", "--record"]).arg(dir.join("x.csv")).output().unwrap();
    assert!(String::from_utf8_lossy(&out.stderr).contains("initial: must be 1..=5"));
    // A summary with nowhere to go is refused before a station starts, not after its run.
    let out = apdl().args(["up", "--for", "1h", "--summary"]).arg(dir.join("no-such-folder").join("s.json")).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("the folder") && err.contains("does not exist; nothing was started"), "{err}");
    // A bench refuses what no station would run before it starts one (it would otherwise
    // wait for a station that never came).
    for (args, expected) in [
        (&["bench", "api", "--rate", "0"][..], "--rate must be in (0, 100000] Hz"),
        (&["bench", "api", "--rate", "1e6"], "--rate must be in (0, 100000] Hz"),
        (&["bench", "api", "--queries", "0"], "--queries must be at least 1"),
        (&["bench", "api", "--for", "10ms"], "--for must be at least 1s"),
        (&["bench", "link", "--rate", "NaN"], "--rate must be in (0, 100000] Hz"),
    ] {
        let out = apdl().args(args).output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains(expected), "{args:?}: {err}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn sliding_phase_scenario() {
    let out_dir = scratch("sliding");
    let out = apdl().args(["simulate", "--scenario", "sliding-phase", "--out"]).arg(&out_dir).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&std::fs::read(out_dir.join("summary.json")).unwrap()).unwrap();
    let cases = summary["sliding_phase"].as_array().unwrap();
    assert_eq!(cases[0]["beta"], serde_json::json!([2.0, 4.0]));
    assert_eq!(cases[1]["beta"], serde_json::json!([5.0, 8.0]));
    for c in cases {
        for axis in 0..2 {
            let sim = c["simulated_s"][axis].as_f64().unwrap();
            let exact = c["analytic_s"][axis].as_f64().unwrap();
            assert!(((sim - exact) / exact).abs() < 0.01);
        }
    }
    assert!(is_png(&out_dir.join("fig8_sliding_phase.png")));
    let _ = std::fs::remove_dir_all(&out_dir);
}

/// An angle a person types carries its unit; a bare number is refused with an example.
#[test]
fn typed_angles_need_their_unit() {
    let out = apdl().args(["target", "--azimuth", "10", "--pitch", "35deg"]).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("`10` has no unit") && err.contains("10deg or 10rad"), "{err}");
    // With units (negative ones as typed) the parser is satisfied; with no station the
    // command then says so.
    let out = apdl()
        .args(["target", "--azimuth", "-10deg", "--pitch", "0.6rad", "--unit", "nobody", "--endpoint", &kit::free_endpoint()])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.contains("no reply") && err.contains("nobody"), "{err}");
}

/// The gain flags are the gains schema's: `tune set` and `bounds` offer every declared gain,
/// with its rule, and a gain the controller lacks is refused with the ones it has.
#[test]
fn the_gain_flags_are_made_from_the_gains_schema() {
    let help = String::from_utf8(apdl().args(["tune", "set", "--help"]).output().unwrap().stdout).unwrap();
    for p in apdl_core::config::GAIN_PARAMS {
        let flag = format!("--{}", p.name.replace('_', "-"));
        let line = help.lines().find(|l| l.trim_start().starts_with(&format!("{flag} "))).unwrap_or_else(|| panic!("tune set has no {flag}:\n{help}"));
        assert!(line.contains(p.rule), "{flag} does not say its rule `{}`: {line}", p.rule);
    }
    let out = apdl().args(["bounds", "--switching-gain", "2", "--h", "300,200", "--m", "7", "--json"]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let out = apdl().args(["bounds", "--kp", "100"]).output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("--kp: rnfttsm has no such gain; its flags are --beta, --k1"), "{err}");
}
