//! `apdl tune search`: the automated gain search of the comparison (apdl_study::tune).

use std::path::PathBuf;

use anyhow::Context;
use apdl_core::config::ControllerKind;
use apdl_study::tune::{self, TunedSets};
use apdl_study::{Condition, StudyConfig};

#[derive(Debug, clap::Args)]
pub struct Args {
    /// Only this controller (default: all four).
    #[arg(long)]
    controller: Option<ControllerKind>,
    /// Only this condition (default: all).
    #[arg(long)]
    condition: Option<Condition>,
    /// Nelder-Mead iterations per search.
    #[arg(long, default_value_t = 40)]
    iterations: u64,
    /// Write the tuned sets here (TOML, the format of deploy/tuned.toml); else print them.
    #[arg(long)]
    out: Option<PathBuf>,
}

pub fn run(a: Args) -> anyhow::Result<()> {
    anyhow::ensure!(a.iterations >= 1, "--iterations must be at least 1");
    let base = StudyConfig::default();
    let mut sets = TunedSets::default();
    for kind in ControllerKind::ALL.into_iter().filter(|k| a.controller.is_none_or(|c| c == *k)) {
        for condition in Condition::ALL.into_iter().filter(|c| a.condition.is_none_or(|x| x == *c)) {
            let started = std::time::Instant::now();
            let start = tune::evaluate(&condition.scanner(&base), &tune::default_start(kind), None)?.0;
            let t = tune::search(&base, kind, condition, a.iterations).with_context(|| format!("searching {kind} under {condition}"))?;
            eprintln!(
                "{kind:<8} {condition:<14} objective {start:+.3} -> {:+.3} in {} evaluations ({}), {:.1} s",
                t.objective,
                t.evaluations,
                if t.converged { "converged" } else { "budget spent" },
                started.elapsed().as_secs_f64()
            );
            sets.tuned.push(t);
        }
    }
    let text = format!(
        "# Written by `apdl tune search{}`: one Nelder-Mead search per controller and condition,\n# the station's gain envelope applied (refused sets score 1e6), runs the supervisor stopped penalised.\n{}",
        if a.controller.is_none() && a.condition.is_none() { " --out deploy/tuned.toml" } else { "" },
        toml::to_string(&sets)?
    );
    match &a.out {
        Some(p) => std::fs::write(p, text).with_context(|| format!("writing {}", p.display()))?,
        None => print!("{text}"),
    }
    Ok(())
}
