//! `apdl bridge`: the Zenoh bridge process of a station.

use std::path::PathBuf;

use apdl_bridge::BridgeConfig;
use apdl_core::geodesy::Geodetic;
use apdl_link::Unit;
use apdl_options::{Remote, parse_position, zenoh_config};
use apdl_runtime::Shutdown;

use crate::station_file;

#[derive(Debug, clap::Args)]
pub struct BridgeArgs {
    #[command(flatten)]
    pub remote: Remote,
    /// Telemetry publication rate, Hz.
    #[arg(long, default_value_t = 100.0)]
    pub telemetry_hz: f64,
    /// The station's surveyed WGS84 position, `LAT,LON,HEIGHT` (deg, deg, m above the
    /// ellipsoid): needed to track ships by their AIS position (`target --geo`).
    #[arg(long, value_parser = parse_position, allow_hyphen_values = true)]
    pub station_position: Option<Geodetic>,
    /// Append every command answered to this file (JSON lines).
    #[arg(long)]
    pub journal: Option<PathBuf>,
    /// The station file (TOML): unit, limits, geometry, position and network, instead of their options.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Write what the bridge measured (telemetry published, its stages' times) to this
    /// JSON file at exit.
    #[arg(long)]
    pub summary: Option<PathBuf>,
}

pub fn bridge(a: BridgeArgs) -> anyhow::Result<()> {
    let station = match &a.config {
        Some(p) => station_file::load(p)?,
        None => {
            anyhow::ensure!(a.telemetry_hz.is_finite() && a.telemetry_hz > 0.0, "--telemetry-hz must be > 0");
            let mut s = apdl_core::station::StationConfig::named(&a.remote.unit);
            station_file::bridge_options(&mut s, &a.remote.endpoint, a.remote.zenoh_config.as_deref(), a.telemetry_hz, a.station_position, a.journal.as_deref())?;
            station_file::check(&s)?;
            s
        }
    };
    let n = &station.network;
    let zenoh = zenoh_config(&n.zenoh_config, &n.endpoint, true)?;
    let unit = Unit::new(&station.unit)?;
    let _owner = apdl_runtime::ownership::claim(unit.as_str(), "bridge")?;
    let config = BridgeConfig {
        unit,
        zenoh,
        telemetry_hz: n.telemetry_hz,
        telemetry_poll_ns: n.telemetry_poll_us * 1000,
        limits: station.joint_limits(),
        geometry: station.geometry,
        station: station.position,
        ships: station.ships,
        journal: n.journal.clone(),
    };
    let shutdown = Shutdown::on_signals()?;
    let summary = apdl_bridge::run(&config, &shutdown)?;
    crate::loop_args::write_summary(&a.summary, &summary)
}
