//! `apdl router`: a Zenoh router (the zenoh crate in router mode) that stations and
//! clients on other machines meet at, instead of reaching each bridge directly.

use std::path::PathBuf;
use std::time::Duration;

use apdl_runtime::Shutdown;
use zenoh::Wait;

#[derive(Debug, clap::Args)]
pub struct RouterArgs {
    /// Where the router listens (one or more endpoints).
    #[arg(long, default_value = "tcp/127.0.0.1:7448", num_args = 1..)]
    pub listen: Vec<String>,
    /// A Zenoh configuration (JSON5) instead of `--listen`; its mode must be `router`.
    #[arg(long)]
    pub zenoh_config: Option<PathBuf>,
}

fn config_of(a: &RouterArgs) -> anyhow::Result<zenoh::Config> {
    let e = |e: zenoh::Error| anyhow::anyhow!("{e}");
    let mut c = match &a.zenoh_config {
        Some(p) => zenoh::Config::from_file(p).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?,
        None => {
            let mut c = zenoh::Config::default();
            let endpoints = serde_json::to_string(&a.listen)?;
            c.insert_json5("listen/endpoints", &endpoints).map_err(e)?;
            c.insert_json5("scouting/multicast/enabled", "false").map_err(e)?;
            c
        }
    };
    let mode = c.get_json("mode").unwrap_or_default();
    anyhow::ensure!(a.zenoh_config.is_none() || mode.contains("router"), "the Zenoh configuration's mode is {mode}, not \"router\"");
    c.insert_json5("mode", "\"router\"").map_err(e)?;
    Ok(c)
}

pub fn router(a: RouterArgs) -> anyhow::Result<()> {
    let config = config_of(&a)?;
    let shutdown = Shutdown::on_signals()?;
    let session = zenoh::open(config).wait().map_err(|e| anyhow::anyhow!("starting the Zenoh router: {e}"))?;
    let listening = match &a.zenoh_config {
        Some(p) => format!("as {} says", p.display()),
        None => a.listen.join(", "),
    };
    eprintln!("Zenoh router {} listening on {listening}; Ctrl-C stops it", session.zid());
    while !shutdown.requested() {
        std::thread::sleep(Duration::from_millis(100));
    }
    session.close().wait().map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(())
}
