//! `summary.json`.

use apdl_core::bounds::SettlingBounds;
use serde::Serialize;

use crate::metrics::RunMetrics;
use crate::sliding_phase::SlidingCase;
use crate::{Run, StudyConfig};

#[derive(Debug, Clone, Serialize)]
pub struct RunSummary {
    pub controller: String,
    /// `paper`, `torque-limits`, `encoder` or `both`.
    pub condition: String,
    pub initial_state: [f64; 4],
    #[serde(flatten)]
    pub metrics: RunMetrics,
}

#[derive(Debug, Clone, Serialize)]
pub struct Summary {
    pub scenario: String,
    pub control_rate_hz: f64,
    pub duration_s: f64,
    pub tolerance_rad: f64,
    /// The actuator limit of the limited runs, [azimuth, pitch] N m; null when no run has one.
    pub torque_limit_nm: Option<[f64; 2]>,
    /// Bounds of the RNFTTSM gain set (Theorems 1 and 2).
    pub bounds: Option<SettlingBounds>,
    pub runs: Vec<RunSummary>,
    pub sliding_phase: Vec<SlidingCase>,
    pub wall_time_s: f64,
    pub simulated_steps: u64,
}

impl Summary {
    pub fn new(scenario: &str, config: &StudyConfig, runs: &[Run], sliding_phase: Vec<SlidingCase>) -> Self {
        let bounds = config.gains_for(apdl_core::config::ControllerKind::Rnfttsm).fixed_time().map(SettlingBounds::of);
        Self {
            scenario: scenario.to_owned(),
            control_rate_hz: config.control_rate_hz,
            duration_s: config.duration_s,
            tolerance_rad: config.tolerance_rad,
            torque_limit_nm: config.plant.torque_limit_nm,
            bounds,
            runs: runs
                .iter()
                .map(|r| RunSummary {
                    controller: r.controller.to_string(),
                    condition: r.condition.to_string(),
                    initial_state: r.initial_state,
                    metrics: RunMetrics::of(r, config.tolerance_rad),
                })
                .collect(),
            sliding_phase,
            wall_time_s: 0.0,
            simulated_steps: runs.iter().map(|r| r.samples.len() as u64).sum(),
        }
    }
}
