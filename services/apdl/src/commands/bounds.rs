//! `apdl bounds`: T_r (4.30), T_s (4.18) and T_c (4.32) per axis.

use std::path::PathBuf;

use apdl_core::bounds::{SampledBands, SettlingBounds};
use apdl_core::config::{FixedTimeGains, Gains};
use apdl_core::control::stability::{self, LinearLaw, LoopModel, MAX_SPECTRAL_RADIUS};
use apdl_core::plant::ActuatorConfig;

use apdl_options::{GainFlags, parse_pair, read_toml};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// A TOML file with an RNFTTSM or NFTTSM gain set (`controller = "rnfttsm"`, ...).
    #[arg(long)]
    gains: Option<PathBuf>,
    /// Control rate, Hz: sets the bands of the sampled-time-safe law.
    #[arg(long, default_value_t = 1000.0)]
    rate: f64,
    /// The drive's delay, whole control periods (1: CiA 402 cyclic synchronous torque).
    #[arg(long, default_value_t = 0)]
    delay_periods: u32,
    /// The drive's torque-loop time constant, e.g. `1.5ms`.
    #[arg(long, value_parser = humantime::parse_duration)]
    torque_lag: Option<std::time::Duration>,
    /// True over model inertia to check the loop over, `lo,hi`.
    #[arg(long, value_parser = parse_pair, default_value = "0.6,2.0")]
    inertia_ratio: [f64; 2],
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
    /// Changes to the file's (or the paper's) gains.
    #[command(flatten)]
    gain_flags: GainFlags,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let mut observer = true;
    let g = match &a.gains {
        Some(path) => match read_toml::<Gains>(path)? {
            Gains::Rnfttsm(g) => g,
            Gains::Nfttsm(g) => {
                observer = false;
                g
            }
            other => anyhow::bail!("{}: `{}` has no fixed-time bounds; use rnfttsm or nfttsm", path.display(), other.kind()),
        },
        None => FixedTimeGains::paper_rnfttsm(),
    };
    let mut set = if observer { Gains::Rnfttsm(g) } else { Gains::Nfttsm(g) };
    a.gain_flags.apply(&mut set)?;
    let (Gains::Rnfttsm(g) | Gains::Nfttsm(g)) = set else { unreachable!("a fixed-time set stays one") };
    anyhow::ensure!(a.rate.is_finite() && a.rate > 0.0, "--rate must be finite and > 0");
    for w in g.validate("switching_gain")? {
        eprintln!("warning: {w}");
    }
    let b = SettlingBounds::of(&g);
    let bands = (!g.literal).then(|| SampledBands::of(&g, 1.0 / a.rate));
    let actuator = ActuatorConfig { delay_periods: a.delay_periods, torque_lag_s: a.torque_lag.map_or(0.0, |d| d.as_secs_f64()) };
    actuator.validate("drive").map_err(|e| anyhow::anyhow!("--delay-periods / --torque-lag: {e}"))?;
    let [lo, hi] = a.inertia_ratio;
    anyhow::ensure!(lo.is_finite() && hi.is_finite() && 0.1 <= lo && lo <= hi && hi <= 10.0, "--inertia-ratio must be lo,hi with 0.1 <= lo <= hi <= 10");
    let model = LoopModel { period_s: 1.0 / a.rate, actuator };
    // The sampled loop's stability near e = 0 (control::stability), worst over the range.
    let stability = LinearLaw::of(&set, 0, 1.0 / a.rate).map(|law| stability::worst_over(&law, &model, a.inertia_ratio));
    if a.json {
        let mut v = serde_json::to_value(b)?;
        v["sampled_bands"] = serde_json::to_value(bands)?;
        v["spectral_radius"] = serde_json::to_value(stability.map(|(r, _)| r))?;
        v["spectral_radius_at_inertia_ratio"] = serde_json::to_value(stability.map(|(_, x)| x))?;
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    println!("Fixed-time bounds (Theorems 1 and 2), seconds");
    println!("  gains: beta={:?} k1={:?} k2={:?} m/n={}/{} p/q={}/{}", g.beta, g.k1, g.k2, g.m, g.n, g.p, g.q);
    println!("  {:<8} {:>10} {:>10} {:>10}", "axis", "T_r", "T_s", "T_c");
    for (i, name) in ["azimuth", "pitch"].iter().enumerate() {
        println!("  {:<8} {:>10.4} {:>10.4} {:>10.4}", name, b.reaching_s[i], b.sliding_s[i], b.total_s[i]);
    }
    match bands {
        None => println!("  law: the paper's, as printed (--literal)"),
        Some(s) => {
            println!("  law: sampled-time-safe, c = {} at {} Hz (README, Control). The bounds above hold", g.gain_cap, a.rate);
            println!("  outside two thin bands; inside them convergence is exponential, time constant T/c = {:.2} ms:", 1e3 * s.time_constant_s);
            for (i, name) in ["azimuth", "pitch"].iter().enumerate() {
                println!("    {name:<8} |e1| < {:.3e} rad (smoothed root), |sigma| < {:.3e} rad/s (capped reaching)", s.root_band_rad[i], s.reaching_band[i]);
            }
        }
    }
    if let Some((radius, at)) = stability {
        let verdict = if radius <= MAX_SPECTRAL_RADIUS { "stable" } else { "UNSTABLE: a station refuses this set" };
        println!(
            "  sampled loop near e = 0, {}, drive delay {} periods, torque lag {} s, true/model inertia {lo} to {hi}:",
            if observer { format!("TDDO lambda = {}", g.tddo_smoothing) } else { "no TDDO".to_owned() },
            actuator.delay_periods,
            actuator.torque_lag_s
        );
        println!("    worst spectral radius {radius:.3} at inertia ratio {at:.3} (limit {MAX_SPECTRAL_RADIUS}): {verdict}");
    }
    Ok(())
}
