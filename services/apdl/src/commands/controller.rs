//! `apdl controller`: the controller process.

use anyhow::Context;
use apdl_core::Axes;
use apdl_core::config::{ControllerOptions, Gains};
use apdl_core::plant::RigidBodyModel;
use apdl_core::reference::MotionLimits;
use apdl_controller::{ControllerLoopConfig, ReferenceSource};
use apdl_runtime::Shutdown;

use super::hard_loop::{ControllerChoice, LoopArgs, LoopScenario, write_summary};
use super::read_toml;

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub common: LoopArgs,
    #[command(flatten)]
    pub choice: ControllerChoice,
    /// Largest reference rate when moving to a new setpoint, rad/s per axis.
    #[arg(long, value_parser = super::parse_pair, default_value = "1,1")]
    pub max_rate: [f64; 2],
    /// Largest reference acceleration when moving to a new setpoint, rad/s² per axis.
    #[arg(long, value_parser = super::parse_pair, default_value = "2,2")]
    pub max_accel: [f64; 2],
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

pub fn run(a: Args) -> anyhow::Result<()> {
    a.common.validate()?;
    let gains = gains_of(&a.choice)?;
    MotionLimits { max_rate_rad_s: a.max_rate, max_accel_rad_s2: a.max_accel }.validate().context("invalid motion limits")?;
    let shutdown = Shutdown::on_signals()?;
    let x0 = a.common.initial_state();
    let config = ControllerLoopConfig {
        unit: a.common.unit.clone(),
        rate_hz: a.common.rate,
        gains,
        options: ControllerOptions { torque_limit_nm: a.common.torque_limit, ..ControllerOptions::default() },
        model: RigidBodyModel::paper(),
        reference: match a.common.scenario {
            LoopScenario::Paper => ReferenceSource::Paper,
            LoopScenario::Hold => ReferenceSource::Hold(Axes::new(x0[0], x0[1])),
        },
        stale_periods: a.common.timeout_periods,
        safe_torque_nm: a.common.safe_torque,
        wait: a.common.wait,
        peer_waits_on_events: a.common.peer_wait == apdl_runtime::WaitMode::Event,
        cycles: None,
        limits: MotionLimits { max_rate_rad_s: a.max_rate, max_accel_rad_s2: a.max_accel },
        geometry: Default::default(),
    };
    let summary = apdl_controller::run(&config, &shutdown)?;
    write_summary(&a.common.summary, &summary)
}
