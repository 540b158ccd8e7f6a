//! One automated gain search for every controller and condition (`apdl tune search`).
//!
//! The same procedure for each: Nelder-Mead (argmin) over the controller's gains, in log
//! coordinates, from the shipped defaults, against one objective on the five initial
//! states of the study. Under encoder sensing the observer's bandwidth is searched too.

use apdl_core::config::{ConfigError, ControllerKind, FixedTimeGains, Gains, PdGains, SofntsmGains};
use apdl_core::estimate::{DEFAULT_OBSERVER_BANDWIDTH_RAD_S, DifferentiatorConfig};
use argmin::core::{CostFunction, Executor, State, TerminationReason, TerminationStatus};
use argmin::solver::neldermead::NelderMead;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::metrics::RunMetrics;
use apdl_core::faults;
use apdl_core::supervisor::envelope;
use crate::{Condition, StudyConfig, run_one};

/// Settling must happen by this time, s (the paper's observed 1.5 s).
pub const SETTLE_BY_S: f64 = 1.5;
/// Largest steady torque step the objective tolerates, N m.
pub const STEP_LIMIT_NM: f64 = 20.0;
/// Added per run that the supervisor stopped (diverging, soft limit).
pub const STOP_PENALTY: f64 = 100.0;

/// What one gain set scores: lower is better.
///
/// J = log10(worst steady RMS error, rad) + 10 Σ max(0, t_settle - 1.5 s) + Σ max(0,
/// step / 20 N m - 1), over both axes of every initial state; a run that never settles
/// counts as settling at its end. Minimum steady error, subject to settling within 1.5 s
/// and torque steps within 20 N m. The actuator limit itself is the plant's to enforce.
pub fn objective(metrics: &[RunMetrics], duration_s: f64) -> f64 {
    let mut worst_rms: f64 = 1e-12;
    let mut penalty = 0.0;
    for m in metrics {
        for axis in 0..2 {
            let rms = m.rms_error_rad_after_4s[axis];
            worst_rms = if rms.is_finite() { worst_rms.max(rms) } else { f64::INFINITY };
            penalty += 10.0 * (m.settling_time_s[axis].unwrap_or(duration_s) - SETTLE_BY_S).max(0.0);
            penalty += (m.max_torque_step_nm_after_4s[axis] / STEP_LIMIT_NM - 1.0).max(0.0);
        }
    }
    if worst_rms.is_finite() { worst_rms.log10() + penalty } else { 1e6 }
}

/// The result of one search: the gains (and differentiator) to run under `condition`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TunedSet {
    pub condition: Condition,
    pub objective: f64,
    pub evaluations: u64,
    /// The simplex shrank below its tolerance before the iteration budget ran out.
    #[serde(default)]
    pub converged: bool,
    pub gains: Gains,
    /// Searched under encoder sensing only.
    pub differentiator: Option<DifferentiatorConfig>,
}

/// Many [`TunedSet`]s: the file `apdl tune search --out` writes and the compare scenario
/// reads (deploy/tuned.toml).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TunedSets {
    pub tuned: Vec<TunedSet>,
}

impl TunedSets {
    /// The shipped result of `apdl tune search --all --out deploy/tuned.toml`.
    pub fn shipped() -> Self {
        toml::from_str(include_str!("../../../deploy/tuned.toml")).expect("deploy/tuned.toml parses")
    }

    pub fn find(&self, kind: ControllerKind, condition: Condition) -> Option<&TunedSet> {
        self.tuned.iter().find(|t| t.gains.kind() == kind && t.condition == condition)
    }
}

/// Gains as search coordinates (log of each positive gain) and back.
fn encode(g: &Gains) -> Vec<f64> {
    match g {
        Gains::Rnfttsm(f) | Gains::Nfttsm(f) => {
            let c = f.gain_cap;
            vec![f.beta[0].ln(), f.beta[1].ln(), f.k1[0].ln(), f.k2[0].ln(), f.switching_gain[0].max(1e-3).ln(), f.switching_gain[1].max(1e-3).ln(), (c / (1.0 - c).max(1e-6)).ln()]
        }
        Gains::Sofntsm(s) => vec![s.lambda[0].ln(), s.k_proportional[0].ln(), s.k_integral_initial[0].max(1e-3).ln(), s.adaptation_rate[0].max(1e-3).ln()],
        Gains::Pd(p) => vec![p.kp[0].ln(), p.kp[1].ln(), p.kd[0].ln(), p.kd[1].ln()],
    }
}

fn decode(start: &Gains, x: &[f64]) -> Gains {
    let e = |v: f64| v.clamp(-30.0, 30.0).exp();
    match start {
        Gains::Rnfttsm(f) | Gains::Nfttsm(f) => {
            let g = FixedTimeGains {
                beta: [e(x[0]), e(x[1])],
                k1: [e(x[2]); 2],
                k2: [e(x[3]); 2],
                switching_gain: [e(x[4]), e(x[5])],
                // Logistic: c stays in (0, 1).
                gain_cap: (1.0 / (1.0 + (-x[6]).exp())).clamp(1e-3, 1.0),
                ..*f
            };
            if matches!(start, Gains::Rnfttsm(_)) { Gains::Rnfttsm(g) } else { Gains::Nfttsm(g) }
        }
        Gains::Sofntsm(s) => {
            let k_integral_initial = [e(x[2]).min(s.k_integral_max[0]); 2];
            Gains::Sofntsm(SofntsmGains { lambda: [e(x[0]); 2], k_proportional: [e(x[1]); 2], k_integral_initial, adaptation_rate: [e(x[3]); 2], ..*s })
        }
        Gains::Pd(_) => Gains::Pd(PdGains { kp: [e(x[0]), e(x[1])], kd: [e(x[2]), e(x[3])] }),
    }
}

/// Scores `gains` (and `differentiator`) under `config` from every initial state.
pub fn evaluate(config: &StudyConfig, gains: &Gains, differentiator: Option<DifferentiatorConfig>) -> Result<(f64, Vec<RunMetrics>), ConfigError> {
    let mut c = config.clone();
    if let Some(d) = differentiator {
        c.options.differentiator = d;
    }
    let steps = c.steps();
    let runs: Result<Vec<(RunMetrics, bool)>, ConfigError> = (1..=c.initial_states.len())
        .into_par_iter()
        .map(|ic| {
            run_one(&c, gains, ic, steps).map(|r| {
                let stopped = r.samples.iter().any(|s| s.faults & (faults::ESTOP | faults::DIVERGING | faults::SOFT_LIMIT) != 0);
                (RunMetrics::of(&r, c.tolerance_rad), stopped)
            })
        })
        .collect();
    let (metrics, stopped): (Vec<RunMetrics>, Vec<bool>) = runs?.into_iter().unzip();
    // A run the supervisor had to stop is a failure, however small its error afterwards.
    let failures = stopped.iter().filter(|s| **s).count() as f64;
    Ok((objective(&metrics, c.duration_s) + STOP_PENALTY * failures, metrics))
}

struct Problem<'a> {
    config: &'a StudyConfig,
    start: Gains,
    search_bandwidth: bool,
    evaluations: std::sync::atomic::AtomicU64,
}

impl Problem<'_> {
    fn candidate(&self, x: &[f64]) -> (Gains, Option<DifferentiatorConfig>) {
        let gains = decode(&self.start, x);
        // The station's estimator (the observer, as the study configures it), its bandwidth
        // searched, never below its ḋ's.
        let diff = self.search_bandwidth.then(|| {
            let bandwidth_rad_s = x[x.len() - 1].clamp(1.0, 8.0).exp();
            match self.config.options.differentiator {
                // The pitch's bandwidth keeps its ratio to the azimuth's.
                DifferentiatorConfig::Observer { bandwidth_rad_s: start, pitch_bandwidth_rad_s, filter_angle, drift_bandwidth_rad_s } => DifferentiatorConfig::Observer {
                    bandwidth_rad_s: bandwidth_rad_s.max(drift_bandwidth_rad_s),
                    pitch_bandwidth_rad_s: pitch_bandwidth_rad_s.map(|p| (p / start * bandwidth_rad_s).max(drift_bandwidth_rad_s)),
                    filter_angle,
                    drift_bandwidth_rad_s,
                },
                _ => DifferentiatorConfig::observer(bandwidth_rad_s),
            }
        });
        (gains, diff)
    }
}

impl CostFunction for Problem<'_> {
    type Param = Vec<f64>;
    type Output = f64;
    fn cost(&self, x: &Vec<f64>) -> Result<f64, argmin::core::Error> {
        self.evaluations.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let (gains, diff) = self.candidate(x);
        // Invalid gains (say p/q) cannot arise from the coordinates; refused sets score badly.
        if gains.validate().is_err() {
            return Ok(1e6);
        }
        // The envelope a station applies: a set it would refuse is no candidate.
        if envelope::check(&gains, &self.config.loop_context()).is_err() {
            return Ok(1e6);
        }
        Ok(evaluate(self.config, &gains, diff).map_or(1e6, |(j, _)| j))
    }
}

/// Searches the gains of `kind` under `condition`, at most `iterations` Nelder-Mead steps.
pub fn search(base: &StudyConfig, kind: ControllerKind, condition: Condition, iterations: u64) -> Result<TunedSet, ConfigError> {
    let config = condition.scanner(base);
    let start = default_start(kind);
    let search_bandwidth = condition.uses_encoder();
    let mut x0 = encode(&start);
    if search_bandwidth {
        x0.push(DEFAULT_OBSERVER_BANDWIDTH_RAD_S.ln());
    }
    // Initial simplex: the start and one point per coordinate, a factor e^0.5 away.
    let mut simplex = vec![x0.clone()];
    for i in 0..x0.len() {
        let mut p = x0.clone();
        p[i] += 0.5;
        simplex.push(p);
    }
    let problem = Problem { config: &config, start, search_bandwidth, evaluations: Default::default() };
    let solver = NelderMead::new(simplex).with_sd_tolerance(1e-4).map_err(|e| err(&e))?;
    let result = Executor::new(problem, solver).configure(|s| s.max_iters(iterations)).run().map_err(|e| err(&e))?;
    let best = result.state().get_best_param().cloned().unwrap_or(x0);
    let problem = result.problem.problem.as_ref().expect("the executor keeps its problem");
    let (gains, differentiator) = problem.candidate(&best);
    let evaluations = problem.evaluations.load(std::sync::atomic::Ordering::Relaxed);
    let converged = matches!(result.state().get_termination_status(), TerminationStatus::Terminated(TerminationReason::SolverConverged));
    Ok(TunedSet { condition, objective: result.state().get_best_cost(), evaluations, converged, gains, differentiator })
}

fn err(e: &dyn std::fmt::Display) -> ConfigError {
    ConfigError::new("search", e.to_string())
}

/// Where every search starts: the shipped defaults (the paper's gains for the sliding
/// modes, with the sampled-time-safe law).
pub fn default_start(kind: ControllerKind) -> Gains {
    kind.paper_gains()
}
