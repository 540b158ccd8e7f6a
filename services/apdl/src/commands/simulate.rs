//! `apdl simulate`: the paper's study, Figure 8, or one recorded run.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context;
use apdl_core::config::ControllerKind;
use apdl_core::record;
use apdl_study::metrics::RunMetrics;
use apdl_study::tune::TunedSets;
use apdl_study::{Condition, Run, StudyConfig, Summary, figures, run_study, sliding_phase};

use apdl_options::read_toml;

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Scenario {
    /// Section 5: five initial states under every controller, and Figure 8.
    Paper,
    /// Figure 8 only: the sliding phase from e1(0) = [3, -1].
    SlidingPhase,
    /// Every controller under every condition (paper, torque-limits, encoder, both, delay,
    /// torque-lag, inertia-low, inertia-high, real), each with the gains of the same search
    /// (deploy/tuned.toml, or `--tuned FILE`).
    Compare,
}

#[derive(Debug, clap::Args)]
pub struct Args {
    #[arg(long, value_enum, default_value = "paper")]
    scenario: Scenario,
    /// Folder for summary.json, runs/*.csv and the figures.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Control rate, Hz (default 1000).
    #[arg(long)]
    rate: Option<f64>,
    /// Simulated time per run, e.g. `10s`, `500ms` (default 10 s).
    #[arg(long = "for", value_parser = humantime::parse_duration)]
    duration: Option<Duration>,
    /// Only initial state number K (1-based).
    #[arg(long)]
    initial: Option<usize>,
    /// Only this controller: rnfttsm, nfttsm, sofntsm, pd.
    #[arg(long)]
    controller: Option<ControllerKind>,
    /// Write one run (default rnfttsm from x(0) no. 1) to this CSV file.
    #[arg(long)]
    record: Option<PathBuf>,
    /// A study configuration in TOML (see deploy/study.toml).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Skip the PNG figures.
    #[arg(long)]
    no_figures: bool,
    /// Print the configuration in effect (TOML) and exit.
    #[arg(long)]
    print_config: bool,
    /// With `--scenario paper`: run under this condition (torque-limits, encoder, both;
    /// delay: a one-period actuation delay; torque-lag: a 2 ms torque loop; inertia-low,
    /// inertia-high: true inertia 0.5x, 2x the model's; real: all of a real drive) instead
    /// of the paper's ideal plant.
    #[arg(long)]
    condition: Option<Condition>,
    /// The paper's RNFTTSM/NFTTSM law exactly as printed, without the sampled-time-safe
    /// changes (README, Control).
    #[arg(long)]
    literal: bool,
    /// With `--scenario compare`: tuned gains from this file (`apdl tune search --out`).
    #[arg(long)]
    tuned: Option<PathBuf>,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let mut config: StudyConfig = match &a.config {
        Some(p) => read_toml(p)?,
        None => StudyConfig::default(),
    };
    if let Some(r) = a.rate {
        config.control_rate_hz = r;
    }
    if let Some(d) = a.duration {
        config.duration_s = d.as_secs_f64();
    }
    if let Some(c) = a.condition {
        config = c.scanner(&config);
    }
    if a.literal {
        use apdl_core::config::{FixedTimeGains, Gains};
        for g in &mut config.controllers {
            match g {
                // The paper's reproduction: its law with our h and the δ̄ that suits it.
                Gains::Rnfttsm(f) => *f = FixedTimeGains::literal_rnfttsm(),
                Gains::Nfttsm(f) => f.literal = true,
                _ => {}
            }
        }
    }
    if a.print_config {
        print!("{}", toml::to_string_pretty(&config)?);
        return Ok(());
    }
    for w in config.validate().context("invalid study configuration")? {
        eprintln!("warning: {w}");
    }
    let started = Instant::now();
    match a.scenario {
        Scenario::SlidingPhase => {
            let cases = sliding_phase::paper_cases();
            print_sliding(&cases);
            let out = a.out.unwrap_or_else(|| PathBuf::from("out"));
            std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
            if !a.no_figures {
                figures::sliding_phase_figure(&out, &cases)?;
            }
            let mut summary = Summary::new("sliding-phase", &config, &[], cases);
            summary.wall_time_s = started.elapsed().as_secs_f64();
            write_json(&out.join("summary.json"), &summary)?;
        }
        Scenario::Compare => {
            let tuned = match &a.tuned {
                Some(p) => read_toml::<TunedSets>(p)?,
                None => TunedSets::shipped(),
            };
            let total = ControllerKind::ALL.len() * Condition::ALL.len() * config.initial_states.len();
            let bar = indicatif::ProgressBar::new(total as u64).with_style(
                indicatif::ProgressStyle::with_template("{spinner} comparing [{bar:30}] {pos}/{len} runs {elapsed}")
                    .expect("static template"),
            );
            let runs = apdl_study::compare::run_compare(&config, &tuned, &|| bar.inc(1))?;
            bar.finish_and_clear();
            let out = a.out.unwrap_or_else(|| PathBuf::from("out/compare"));
            let run_dir = out.join("runs");
            std::fs::create_dir_all(&run_dir).with_context(|| format!("creating {}", run_dir.display()))?;
            for r in &runs {
                write_csv(&run_dir.join(format!("{}-{}-ic{}.csv", r.controller, r.condition, r.initial)), r)?;
            }
            if !a.no_figures {
                figures::compare_figure(&out, &runs)?;
            }
            let mut summary = Summary::new("compare", &config, &runs, Vec::new());
            summary.torque_limit_nm = Some(apdl_core::config::SCANNER_TORQUE_LIMIT_NM);
            summary.wall_time_s = started.elapsed().as_secs_f64();
            write_json(&out.join("summary.json"), &summary)?;
            print_compare(&config, &runs);
            eprintln!("wrote {}; {} runs in {:.1} s", out.display(), runs.len(), started.elapsed().as_secs_f64());
        }
        Scenario::Paper => {
            let recording = a.record.is_some();
            let controller = a.controller.or(recording.then_some(ControllerKind::Rnfttsm));
            let initial = a.initial.or(recording.then_some(1));
            let jobs = config.jobs(controller, initial)?;
            let bar = indicatif::ProgressBar::new(jobs.len() as u64).with_style(
                indicatif::ProgressStyle::with_template("{spinner} simulating [{bar:30}] {pos}/{len} runs {elapsed}")
                    .expect("static template"),
            );
            let runs = run_study(&config, &jobs, &|| bar.inc(1))?;
            bar.finish_and_clear();
            let simulated = started.elapsed().as_secs_f64();
            if let Some(path) = &a.record {
                write_csv(path, &runs[0])?;
                eprintln!("recorded {} from x(0) no. {} to {}", runs[0].controller, runs[0].initial, path.display());
            }
            if a.out.is_some() || !recording {
                let out = a.out.unwrap_or_else(|| PathBuf::from("out"));
                let cases = sliding_phase::paper_cases();
                write_study(&out, &config, &runs, cases, !a.no_figures, simulated)?;
                eprintln!("wrote {}", out.display());
            }
            print_table(&config, &runs);
            eprintln!("simulated {} runs in {:.2} s wall time", runs.len(), simulated);
        }
    }
    Ok(())
}

fn write_study(
    out: &Path,
    config: &StudyConfig,
    runs: &[Run],
    cases: Vec<sliding_phase::SlidingCase>,
    figures: bool,
    simulated_s: f64,
) -> anyhow::Result<()> {
    let run_dir = out.join("runs");
    std::fs::create_dir_all(&run_dir).with_context(|| format!("creating {}", run_dir.display()))?;
    for r in runs {
        write_csv(&run_dir.join(format!("{}-ic{}.csv", r.controller, r.initial)), r)?;
    }
    if figures {
        figures::study_figures(out, runs, config.duration_s.min(5.0))?;
        figures::sliding_phase_figure(out, &cases)?;
    }
    let mut summary = Summary::new("paper", config, runs, cases);
    summary.wall_time_s = simulated_s;
    write_json(&out.join("summary.json"), &summary)
}

fn write_csv(path: &Path, run: &Run) -> anyhow::Result<()> {
    let mut text = String::with_capacity(run.samples.len() * 200);
    text.push_str(record::CSV_HEADER);
    text.push('\n');
    for s in &run.samples {
        record::csv_line(&mut text, run.time_s(s), s);
    }
    let mut f = std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    f.write_all(text.as_bytes()).with_context(|| format!("writing {}", path.display()))
}

fn write_json(path: &Path, value: &impl serde::Serialize) -> anyhow::Result<()> {
    let text = serde_json::to_string_pretty(value)?;
    std::fs::write(path, text + "\n").with_context(|| format!("writing {}", path.display()))
}

fn fmt_opt(v: Option<f64>) -> String {
    v.map_or_else(|| "never".into(), |t| format!("{t:.3}"))
}

fn print_table(config: &StudyConfig, runs: &[Run]) {
    println!(
        "{:<8} {:>3} | {:>8} {:>8} | {:>9} {:>9} | {:>9} {:>9} | {:>8} {:>8}",
        "ctrl", "x0", "ts_az", "ts_pi", "rms_az", "rms_pi", "over_az", "over_pi", "|u|_az", "|u|_pi"
    );
    println!("{:<12} | {:^17} | {:^19} | {:^19} | {:^17}", "", "settle (s)", "rms e1 >4s (rad)", "overshoot (rad)", "max torque (Nm)");
    for r in runs {
        let m = RunMetrics::of(r, config.tolerance_rad);
        println!(
            "{:<8} {:>3} | {:>8} {:>8} | {:>9.2e} {:>9.2e} | {:>9.2e} {:>9.2e} | {:>8.1} {:>8.1}",
            r.controller.name(),
            r.initial,
            fmt_opt(m.settling_time_s[0]),
            fmt_opt(m.settling_time_s[1]),
            m.rms_error_rad_after_4s[0],
            m.rms_error_rad_after_4s[1],
            m.overshoot_rad[0],
            m.overshoot_rad[1],
            m.max_abs_torque_nm[0],
            m.max_abs_torque_nm[1],
        );
    }
}

/// Worst case over the initial states of each controller x condition.
fn print_compare(config: &StudyConfig, runs: &[Run]) {
    println!(
        "{:<8} {:<14} | {:>6} {:>9} {:>9} {:>9} {:>9}",
        "ctrl", "condition", "settled", "worst_ts", "rms_max", "step_max", "|u|_max"
    );
    println!("{:<23} | {:>6} {:>9} {:>9} {:>9} {:>9}", "", "<=1.5s", "(s)", "(rad)", "(N m)", "(N m)");
    for kind in ControllerKind::ALL {
        for condition in Condition::ALL {
            let ms: Vec<RunMetrics> =
                runs.iter().filter(|r| r.controller == kind && r.condition == condition).map(|r| RunMetrics::of(r, config.tolerance_rad)).collect();
            let mut settled = 0;
            let (mut ts, mut rms, mut step, mut u) = (0.0_f64, 0.0_f64, 0.0_f64, 0.0_f64);
            for m in &ms {
                let times: Vec<f64> = m.settling_time_s.iter().map(|t| t.unwrap_or(f64::INFINITY)).collect();
                let worst = times.iter().copied().fold(0.0, f64::max);
                settled += usize::from(worst <= 1.5);
                ts = ts.max(worst);
                rms = rms.max(m.rms_error_rad_after_4s[0].max(m.rms_error_rad_after_4s[1]));
                step = step.max(m.max_torque_step_nm_after_4s[0].max(m.max_torque_step_nm_after_4s[1]));
                u = u.max(m.max_abs_torque_nm[0].max(m.max_abs_torque_nm[1]));
            }
            println!(
                "{:<8} {:<14} | {:>4}/{} {:>9} {:>9.2e} {:>9.1} {:>9.1}",
                kind.name(),
                condition.name(),
                settled,
                ms.len(),
                if ts.is_finite() { format!("{ts:.3}") } else { "never".into() },
                rms,
                step,
                u
            );
        }
    }
}

fn print_sliding(cases: &[sliding_phase::SlidingCase]) {
    println!("{:<10} {:<10} {:>12} {:>12} {:>9}", "beta", "e1(0)", "simulated_s", "analytic_s", "error_%");
    for c in cases {
        for i in 0..2 {
            let err = 100.0 * (c.simulated_s[i] - c.analytic_s[i]) / c.analytic_s[i];
            println!("{:<10} {:<10} {:>12.6} {:>12.6} {:>9.3}", c.beta[i], c.e1_0[i], c.simulated_s[i], c.analytic_s[i], err);
        }
    }
}
