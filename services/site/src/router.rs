//! `apdl router`: a Zenoh router (the zenoh crate in router mode) that stations and
//! clients on other machines meet at, instead of reaching each bridge directly.

use std::path::PathBuf;
use std::time::Duration;

use apdl_runtime::Shutdown;
use zenoh::Wait;

#[derive(Debug, clap::Args)]
pub struct RouterArgs {
    /// Where the router listens, one or more endpoints (default tcp/127.0.0.1:7448).
    #[arg(long, num_args = 1.., conflicts_with = "zenoh_config")]
    pub listen: Option<Vec<String>>,
    /// A Zenoh configuration (JSON5) instead of `--listen`; its mode must be `router`.
    #[arg(long)]
    pub zenoh_config: Option<PathBuf>,
}

fn config_of(a: &RouterArgs) -> anyhow::Result<zenoh::Config> {
    let e = |e: zenoh::Error| anyhow::anyhow!("{}", apdl_bridge::zenoh_message(&e));
    let mut c = match &a.zenoh_config {
        Some(p) => zenoh::Config::from_file(p).map_err(|e| anyhow::anyhow!("{}: {}", p.display(), apdl_bridge::zenoh_message(&e)))?,
        None => {
            let mut c = zenoh::Config::default();
            for l in listen(a) {
                apdl_options::check_endpoint(&l)?;
            }
            let endpoints = serde_json::to_string(&listen(a))?;
            c.insert_json5("listen/endpoints", &endpoints).map_err(e)?;
            c.insert_json5("scouting/multicast/enabled", "false").map_err(e)?;
            c
        }
    };
    let mode = c.get_json("mode").unwrap_or_default();
    if a.zenoh_config.is_some() && !mode.contains("router") {
        let said = if mode == "null" || mode.is_empty() { "not set (Zenoh then runs a peer)".to_owned() } else { mode };
        anyhow::bail!("the Zenoh configuration's mode is {said}; a router needs mode: \"router\"");
    }
    c.insert_json5("mode", "\"router\"").map_err(e)?;
    Ok(c)
}

fn listen(a: &RouterArgs) -> Vec<String> {
    a.listen.clone().unwrap_or_else(|| vec!["tcp/127.0.0.1:7448".to_owned()])
}

pub fn router(a: RouterArgs) -> anyhow::Result<()> {
    let config = config_of(&a)?;
    let shutdown = Shutdown::on_signals()?;
    apdl_bridge::config::check_listen_ports(&config)?;
    let session = zenoh::open(config.clone()).wait().map_err(|e| anyhow::anyhow!("starting the Zenoh router: {}", apdl_bridge::zenoh_message(&e)))?;
    let listening = match &a.zenoh_config {
        Some(p) => format!("{} (from {})", config.get_json("listen/endpoints").unwrap_or_default(), p.display()),
        None => listen(&a).join(", "),
    };
    eprintln!("Zenoh router {} listening on {listening}; Ctrl-C stops it", session.zid());
    // Under systemd: ready once it listens. Its watchdog vouches only for a process that is
    // not frozen: Zenoh's own threads serve the sessions, and no self-check of admission
    // gates it yet.
    let mut systemd = apdl_runtime::notify::Notifier::from_env();
    systemd.as_ref().inspect(|n| n.ready());
    while !shutdown.requested() {
        apdl_runtime::notify::alive(&mut systemd, apdl_runtime::monotonic_ns());
        std::thread::sleep(Duration::from_millis(100));
    }
    session.close().wait().map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(())
}
