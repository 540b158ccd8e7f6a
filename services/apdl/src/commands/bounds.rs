//! `apdl bounds`: T_r (4.30), T_s (4.18) and T_c (4.32) per axis.

use std::path::PathBuf;

use apdl_core::bounds::SettlingBounds;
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
    for w in g.validate("switching_gain")? {
        eprintln!("warning: {w}");
    }
    let b = SettlingBounds::of(&g);
    if a.json {
        println!("{}", serde_json::to_string_pretty(&b)?);
        return Ok(());
    }
    println!("Fixed-time bounds (Theorems 1 and 2), seconds");
    println!("  gains: beta={:?} k1={:?} k2={:?} m/n={}/{} p/q={}/{}", g.beta, g.k1, g.k2, g.m, g.n, g.p, g.q);
    println!("  {:<8} {:>10} {:>10} {:>10}", "axis", "T_r", "T_s", "T_c");
    for (i, name) in ["azimuth", "pitch"].iter().enumerate() {
        println!("  {:<8} {:>10.4} {:>10.4} {:>10.4}", name, b.reaching_s[i], b.sliding_s[i], b.total_s[i]);
    }
    Ok(())
}
