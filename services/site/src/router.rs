//! `apdl router`: a Zenoh router (the zenoh crate in router mode) that stations and
//! clients on other machines meet at, instead of reaching each bridge directly.

use std::path::PathBuf;
use std::sync::Mutex;
use std::time::{Duration, Instant};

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

/// Denials printed a second at most; the rest are counted and the count printed.
const DENIALS_PER_S: u32 = 10;

/// What the router's access control denies, as an operator audits it: one line per
/// denial (`apdl router: denied: <session> on <user> is unauthorized to <what> on <key>`),
/// at most [`DENIALS_PER_S`] a second, then how many more there were. Zenoh reports its
/// decisions only as trace events of its access-control interceptor; this layer takes
/// those and nothing else.
struct Denials {
    window: Mutex<(Instant, u32)>,
}

struct Message(String);

thread_local! {
    /// Inside Zenoh's computing of a key's permissions (on this thread).
    static CACHING: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

impl tracing::field::Visit for Message {
    fn record_debug(&mut self, field: &tracing::field::Field, value: &dyn std::fmt::Debug) {
        if field.name() == "message" {
            self.0 = format!("{value:?}");
        }
    }
}

impl<S: tracing::Subscriber> tracing_subscriber::Layer<S> for Denials {
    fn on_event(&self, event: &tracing::Event<'_>, _: tracing_subscriber::layer::Context<'_, S>) {
        let mut m = Message(String::new());
        event.record(&mut m);
        // Zenoh also decides every action in advance when it first meets a key (its cache),
        // in these same words: those decisions are no operation anyone tried. It makes them
        // in one go on one thread, the liveliness subscriber last.
        if m.0.contains("caching permissions for") {
            CACHING.set(true);
            return;
        }
        if CACHING.get() {
            if m.0.contains("Declare Liveliness Subscriber (") {
                CACHING.set(false);
            }
            return;
        }
        if !m.0.contains(" is unauthorized to ") {
            return;
        }
        let mut w = self.window.lock().expect("denials");
        if w.0.elapsed() >= Duration::from_secs(1) {
            if w.1 > DENIALS_PER_S {
                eprintln!("apdl router: {} more denied in that second", w.1 - DENIALS_PER_S);
            }
            *w = (Instant::now(), 0);
        }
        w.1 += 1;
        if w.1 <= DENIALS_PER_S {
            eprintln!("apdl router: denied: {}", m.0.trim_start_matches("Using cached result: "));
        }
    }
}

/// The router's logging: RUST_LOG as everywhere (Zenoh's own format), and its denials
/// always (instead of `zenoh::try_init_log_from_env`).
pub fn init_logging() {
    use tracing_subscriber::prelude::*;
    let acl = tracing_subscriber::filter::Targets::new().with_target("zenoh::net::routing::interceptor::access_control", tracing::Level::TRACE);
    let env = tracing_subscriber::EnvFilter::try_from_default_env().ok().map(|f| tracing_subscriber::fmt::layer().with_filter(f));
    let _ = tracing_subscriber::registry().with(Denials { window: Mutex::new((Instant::now(), 0)) }.with_filter(acl)).with(env).try_init();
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
