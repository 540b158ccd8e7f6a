//! `apdl controller`: the controller process.

use std::path::PathBuf;

use anyhow::Context;
use apdl_controller::ControllerLoopConfig;
use apdl_core::Axes;
use apdl_core::config::Gains;
use apdl_core::reference::MotionLimits;
use apdl_core::supervisor::Idle;
use apdl_runtime::Shutdown;

use crate::handoff::ChildSpec;
use crate::loop_args::{ControllerChoice, LoopArgs, LoopScenario, write_summary};
use crate::station_file;
use apdl_options::read_toml;

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub common: LoopArgs,
    #[command(flatten)]
    pub choice: ControllerChoice,
    /// Largest reference rate when moving to a new setpoint, rad/s per axis.
    #[arg(long, value_parser = apdl_options::parse_pair, default_value = "1,1")]
    pub max_rate: [f64; 2],
    /// Largest reference acceleration when moving to a new setpoint, rad/s² per axis.
    #[arg(long, value_parser = apdl_options::parse_pair, default_value = "2,2")]
    pub max_accel: [f64; 2],
    /// Hold wherever the mechanism is at the first measurement, not at a start pose: for a
    /// controller started (or restarted by systemd) beside a running drive.
    #[arg(long)]
    pub take_over: bool,
    /// The station file (TOML): unit, rate, gains, limits, ... instead of their options
    /// (`--gains` still replaces the file's gains).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The station and this run as one JSON spec (`-`: standard input), as `apdl up`
    /// starts its controller; with a restarted one's take-over (its gains and version).
    #[arg(long, value_name = "FILE|-", conflicts_with = "config")]
    pub spec: Option<PathBuf>,
}

pub fn gains_of(choice: &ControllerChoice) -> anyhow::Result<Gains> {
    let gains = match &choice.gains {
        Some(p) => read_toml::<Gains>(p)?,
        None => choice.controller.paper_gains(),
    };
    for w in gains.validate().context("invalid gains")? {
        eprintln!("warning: {w}");
    }
    Ok(gains)
}

pub fn run(mut a: Args) -> anyhow::Result<()> {
    let mut resume = None;
    let station = match (&a.spec, &a.config) {
        (Some(p), _) => {
            let spec = ChildSpec::read(p)?;
            spec.adopt(&mut a.common)?;
            let mut s = spec.station;
            if let Some(r) = spec.resume {
                s.gains = r.gains;
                resume = Some(r.version);
            }
            s
        }
        (None, Some(p)) => {
            let mut s = station_file::load(p)?;
            a.common.adopt(&s)?;
            if a.choice.gains.is_some() {
                s.gains = gains_of(&a.choice)?;
            }
            s
        }
        (None, None) => {
            let mut s = station_file::from_options(&a.common, &a.choice)?;
            s.limits.max_rate_rad_s = a.max_rate;
            s.limits.max_accel_rad_s2 = a.max_accel;
            MotionLimits { max_rate_rad_s: a.max_rate, max_accel_rad_s2: a.max_accel, ..MotionLimits::default() }.validate().context("invalid motion limits")?;
            s
        }
    };
    a.common.validate()?;
    let gains = station.gains;
    let _owner = apdl_runtime::ownership::claim(a.common.unit.as_str(), "controller")?;
    a.common.lock_memory_if_asked()?;
    let shutdown = Shutdown::on_signals()?;
    let x0 = a.common.initial_state();
    let idle = match (resume, a.common.scenario) {
        (Some(_), _) => Idle::Here,
        (None, _) if a.take_over => Idle::Here,
        (None, LoopScenario::Paper) => Idle::Paper,
        (None, LoopScenario::Hold) => Idle::Hold(Axes::new(x0[0], x0[1])),
    };
    let mut supervision = station.supervisor(idle);
    if a.common.lockstep && matches!(a.common.scenario, LoopScenario::Paper) {
        // Step for step `apdl simulate --scenario paper`, whose model is the paper's, known.
        supervision.options.inertia_identification.enabled = false;
    }
    supervision.validate().context("invalid supervision")?;
    let config = ControllerLoopConfig {
        unit: a.common.unit.clone(),
        gains,
        supervision,
        wait: a.common.wait,
        peer_waits_on_events: a.common.peer_wait == apdl_runtime::WaitMode::Event,
        cycles: None,
        first_gains_version: resume.unwrap_or(1),
        telemetry_hz: station.network.telemetry_hz,
    };
    let summary = apdl_controller::run(&config, &shutdown)?;
    write_summary(&a.common.summary, &summary)
}
