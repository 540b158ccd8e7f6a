//! `apdl ais`: the site's AIS node, from the command line.

use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use apdl_ais::feed::Source;
use apdl_ais::node::{NodeConfig, run};
use apdl_options::{check_endpoint, zenoh_config};
use apdl_runtime::Shutdown;

#[derive(Debug, clap::Args)]
#[command(group = clap::ArgGroup::new("feed").required(true).args(["udp", "tcp", "file"]))]
pub struct Args {
    /// Listen for NMEA sentences on this UDP address (receivers send to port 10110 by
    /// convention), e.g. `0.0.0.0:10110`.
    #[arg(long, value_name = "ADDRESS:PORT")]
    pub udp: Option<SocketAddr>,
    /// Connect to a receiver's TCP server (AIS-catcher, a shore gateway), reconnecting
    /// with back-off, e.g. `192.168.1.20:5631`.
    #[arg(long, value_name = "HOST:PORT")]
    pub tcp: Option<String>,
    /// Replay a file of sentences (as fast as it reads; `--paced`: by its tag-block times).
    #[arg(long)]
    pub file: Option<PathBuf>,
    /// With --file: replay in the feed's own time, from its `\c:...\` tag blocks.
    #[arg(long, requires = "file")]
    pub paced: bool,
    /// The Zenoh endpoint to connect to: a station's bridge or the site's router
    /// (repeat for several stations on one machine).
    #[arg(long, default_value = apdl_bridge::config::DEFAULT_ENDPOINT)]
    pub endpoint: Vec<String>,
    /// A Zenoh configuration file (JSON5) instead of --endpoint: on a secured site, the
    /// AIS node's (`apdl site add-ais`).
    #[arg(long)]
    pub zenoh_config: Option<PathBuf>,
    /// Drop a ship not heard for this long.
    #[arg(long, default_value = "10min", value_parser = humantime::parse_duration)]
    pub drop_after: Duration,
    /// Print the counts (lines, reports, vessels, what was skipped and why) this often.
    #[arg(long, default_value = "60s", value_parser = humantime::parse_duration)]
    pub report_every: Duration,
}

pub fn ais(a: Args) -> anyhow::Result<()> {
    let source = match (a.udp, a.tcp, a.file) {
        (Some(u), _, _) => Source::Udp(u),
        (_, Some(t), _) => Source::Tcp(t),
        (_, _, Some(f)) => {
            anyhow::ensure!(f.is_file(), "--file {}: no such file", f.display());
            Source::File { path: f, paced: a.paced }
        }
        _ => anyhow::bail!("give --udp, --tcp or --file"),
    };
    let mut zenoh = zenoh_config(&a.zenoh_config, &a.endpoint[0], false)?;
    if a.zenoh_config.is_none() && a.endpoint.len() > 1 {
        a.endpoint.iter().try_for_each(|e| check_endpoint(e))?;
        let list = serde_json::to_string(&a.endpoint)?;
        zenoh.insert_json5("connect/endpoints", &list).map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    if a.zenoh_config.is_none() {
        // Peers pass on no one else's samples: a client of the station (`apdl record`, say)
        // reaches the node itself, at the address gossip tells it of.
        zenoh.insert_json5("listen/endpoints", "[\"tcp/127.0.0.1:0\"]").map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    // Up before the stations, and still up when one goes: keep trying to reach them.
    zenoh.insert_json5("connect/exit_on_failure", "false").map_err(|e| anyhow::anyhow!("{e}"))?;
    let config = NodeConfig { zenoh, source, drop_after_s: a.drop_after.as_secs_f64(), report_every: Some(a.report_every) };
    let shutdown = Shutdown::on_signals()?;
    run(&config, &shutdown)?;
    Ok(())
}
