//! `apdl plant`: the simulated plant process.

use std::path::PathBuf;

use anyhow::Context;
use apdl_core::State4;
use apdl_core::drive::DriveKind;
use apdl_core::plant::PlantConfig;
use apdl_plant::{PlantLoopConfig, SimulatedDriver};
use apdl_runtime::Shutdown;

use crate::driver_args::DriverArgs;
use crate::handoff::ChildSpec;
use crate::loop_args::{ControllerChoice, LoopArgs, write_summary};
use crate::station_file;
use apdl_options::read_toml;

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub common: LoopArgs,
    /// The simulated plant (model error, disturbance, actuator limit, encoder) in TOML, instead
    /// of Section 5's with `--torque-limit` and `--encoder`.
    #[arg(long)]
    pub plant_config: Option<PathBuf>,
    /// The station file (TOML): unit, rate, limits, ... instead of their options.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// The station and this run as one JSON spec (`-`: standard input), as `apdl up`
    /// starts its plant.
    #[arg(long, value_name = "FILE|-", conflicts_with = "config")]
    pub spec: Option<PathBuf>,
    #[command(flatten)]
    pub drive: DriverArgs,
}

pub fn run(mut a: Args) -> anyhow::Result<()> {
    let station = match (&a.spec, &a.config) {
        (Some(p), _) => {
            let spec = ChildSpec::read(p)?;
            spec.adopt(&mut a.common)?;
            a.plant_config = spec.station.simulation.plant_config.clone();
            spec.station
        }
        (None, Some(p)) => {
            let s = station_file::load(p)?;
            a.common.adopt(&s)?;
            a.plant_config = s.simulation.plant_config.clone();
            s
        }
        (None, None) => {
            let mut s = station_file::from_options(&a.common, &ControllerChoice::default())?;
            // Only what the plant runs is checked here (the drive, by its driver): the
            // controller's gains are the controller's to check, at its rate.
            a.drive.apply(&mut s)?;
            s
        }
    };
    a.common.validate()?;
    let plant: PlantConfig = match &a.plant_config {
        Some(p) => read_toml(p)?,
        None => station.simulation.plant(&station),
    };
    plant.validate().context("invalid plant configuration")?;
    let _owner = apdl_runtime::ownership::claim(a.common.unit.as_str(), "plant")?;
    a.common.lock_memory_if_asked()?;
    let shutdown = Shutdown::on_signals()?;
    let config = PlantLoopConfig {
        unit: a.common.unit.clone(),
        rate_hz: a.common.rate,
        lockstep: a.common.lockstep,
        cycles: a.common.cycles(),
        torque_timeout_periods: a.common.timeout_periods,
        brake_after_s: station.supervision.brake_after_s,
        wait: a.common.wait,
        peer_waits_on_events: a.common.peer_wait == apdl_runtime::WaitMode::Event,
        ..PlantLoopConfig::default()
    };
    let summary = match station.drive.kind {
        DriveKind::Simulator => {
            let mut driver = SimulatedDriver::new(&plant, State4::from(a.common.initial_state()));
            apdl_plant::run(&config, &mut driver, &shutdown)?
        }
        DriveKind::Ethercat => {
            let mut driver = apdl_ethercat::EthercatDriver::open(&station.drive, station.limits.torque_nm, a.common.rate)?;
            eprintln!("plant: EtherCAT on {}: {}", station.drive.interface, driver.describe());
            let summary = apdl_plant::run(&config, &mut driver, &shutdown)?;
            if let Some(bus) = apdl_plant::PlantDriver::bus(&driver) {
                eprintln!("plant: EtherCAT {bus:?}");
            }
            driver.stop()?;
            summary
        }
    };
    write_summary(&a.common.summary, &summary)
}
