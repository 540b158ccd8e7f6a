//! `apdl simulate --scenario compare`: every controller under every condition, each with
//! the gains the same search found for it (deploy/tuned.toml).

use apdl_core::config::{ConfigError, ControllerKind};
use rayon::prelude::*;

use crate::tune::TunedSets;
use crate::{Condition, Run, StudyConfig, run_one};

/// The runs of the comparison, controller by condition by initial state, in that order.
/// A pair without a tuned set runs with the shipped defaults.
pub fn run_compare(base: &StudyConfig, tuned: &TunedSets, progress: &(dyn Fn() + Sync)) -> Result<Vec<Run>, ConfigError> {
    let mut jobs = Vec::new();
    for kind in ControllerKind::ALL {
        for condition in Condition::ALL {
            let mut config = condition.scanner(base);
            let gains = match tuned.find(kind, condition) {
                Some(t) => {
                    if let Some(d) = t.differentiator {
                        config.options.differentiator = d;
                    }
                    t.gains
                }
                None => kind.paper_gains(),
            };
            for ic in 1..=config.initial_states.len() {
                jobs.push((config.clone(), gains, ic));
            }
        }
    }
    jobs.par_iter()
        .map(|(config, gains, ic)| {
            let r = run_one(config, gains, *ic, config.steps());
            progress();
            r
        })
        .collect()
}
