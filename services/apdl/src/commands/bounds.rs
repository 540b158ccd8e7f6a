//! `apdl bounds`: T_r (4.30), T_s (4.18) and T_c (4.32) per axis.

use std::path::PathBuf;

use apdl_core::bounds::{SampledBands, SettlingBounds};
use apdl_core::config::{FixedTimeGains, Gains};

use super::{parse_pair, read_toml};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// A TOML file with an RNFTTSM or NFTTSM gain set (`controller = "rnfttsm"`, ...).
    #[arg(long)]
    gains: Option<PathBuf>,
    /// Override β per axis, e.g. `8,8`.
    #[arg(long, value_parser = parse_pair)]
    beta: Option<[f64; 2]>,
    /// Override k1 per axis.
    #[arg(long, value_parser = parse_pair)]
    k1: Option<[f64; 2]>,
    /// Override k2 per axis.
    #[arg(long, value_parser = parse_pair)]
    k2: Option<[f64; 2]>,
    #[arg(long)]
    m: Option<u32>,
    #[arg(long)]
    n: Option<u32>,
    #[arg(long)]
    p: Option<u32>,
    #[arg(long)]
    q: Option<u32>,
    /// Control rate, Hz: sets the bands of the sampled-time-safe law.
    #[arg(long, default_value_t = 1000.0)]
    rate: f64,
    /// The paper's literal law (no bands).
    #[arg(long)]
    literal: bool,
    /// Print JSON instead of a table.
    #[arg(long)]
    json: bool,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let mut g = match &a.gains {
        Some(path) => match read_toml::<Gains>(path)? {
            Gains::Rnfttsm(g) | Gains::Nfttsm(g) => g,
            other => anyhow::bail!("{}: `{}` has no fixed-time bounds; use rnfttsm or nfttsm", path.display(), other.kind()),
        },
        None => FixedTimeGains::paper_rnfttsm(),
    };
    g.beta = a.beta.unwrap_or(g.beta);
    g.k1 = a.k1.unwrap_or(g.k1);
    g.k2 = a.k2.unwrap_or(g.k2);
    g.m = a.m.unwrap_or(g.m);
    g.n = a.n.unwrap_or(g.n);
    g.p = a.p.unwrap_or(g.p);
    g.q = a.q.unwrap_or(g.q);
    anyhow::ensure!(a.rate.is_finite() && a.rate > 0.0, "--rate must be finite and > 0");
    g.literal |= a.literal;
    for w in g.validate("switching_gain")? {
        eprintln!("warning: {w}");
    }
    let b = SettlingBounds::of(&g);
    let bands = (!g.literal).then(|| SampledBands::of(&g, 1.0 / a.rate));
    if a.json {
        let mut v = serde_json::to_value(b)?;
        v["sampled_bands"] = serde_json::to_value(bands)?;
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
    Ok(())
}
