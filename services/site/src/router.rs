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

/// Where Zenoh reports what the audit log prints: its access control's decisions, TLS
/// handshakes that failed, and sessions refused in its own handshake.
const ACCESS_CONTROL: &str = "zenoh::net::routing::interceptor::access_control";
const TLS_LINK: &str = "zenoh_link_tls";
const ESTABLISHMENT: &str = "zenoh_transport::unicast::establishment::accept";

/// Denials printed a second at most; the rest are counted and the count printed.
const DENIALS_PER_S: u32 = 10;

/// What the router's access control denies and which connections and sessions it refuses,
/// as an operator audits it: one line each (`apdl router: denied: <session> on <user> is
/// unauthorized to <what> on <key>`, `refused a connection: ...`, `refused a session:
/// ...`), at most [`DENIALS_PER_S`] a second, then how many more there were. Zenoh reports
/// them only as trace, warning and debug events; this layer takes those and nothing else.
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
        let line = match event.metadata().target() {
            t if t.starts_with(ACCESS_CONTROL) => {
                // Zenoh also decides every action in advance when it first meets a key (its
                // cache), in these same words: those decisions are no operation anyone tried.
                // It makes them in one go on one thread, the liveliness subscriber last.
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
                format!("denied: {}", m.0.trim_start_matches("Using cached result: "))
            }
            // A connection whose TLS handshake failed (a certificate not from the site's CA or
            // revoked, silence until the timeout): the accept loop's warning, whose hint is
            // about descriptors. (The link's other warnings, e.g. the self-check's, are not.)
            t if t.starts_with(TLS_LINK) => match m.0.split_once(". Hint: increase") {
                Some((why, _)) => format!("refused a connection: {why}"),
                None => return,
            },
            // A session that opened TLS but failed Zenoh's handshake (a wrong password; Zenoh
            // does not say from where), not one it accepted.
            // Debug only: Zenoh says some failures twice, as an error first; a link closed
            // for MAX_LINKS is a reconnection racing its own old link, not a refusal.
            t if t.starts_with(ESTABLISHMENT) && *event.metadata().level() == tracing::Level::DEBUG && !m.0.starts_with("New transport link accepted") && !m.0.contains("MAX_LINKS") => {
                format!("refused a session: {}", m.0.split(" at /").next().unwrap_or_default())
            }
            _ => return,
        };
        let mut w = self.window.lock().expect("denials");
        if w.0.elapsed() >= Duration::from_secs(1) {
            if w.1 > DENIALS_PER_S {
                eprintln!("apdl router: {} more denied or refused in that second", w.1 - DENIALS_PER_S);
            }
            *w = (Instant::now(), 0);
        }
        w.1 += 1;
        if w.1 <= DENIALS_PER_S {
            eprintln!("apdl router: {line}");
        }
    }
}

/// The router's logging: RUST_LOG as everywhere (Zenoh's own format), and its denials
/// always (instead of `zenoh::try_init_log_from_env`).
pub fn init_logging() {
    use tracing_subscriber::prelude::*;
    let acl = tracing_subscriber::filter::Targets::new()
        .with_target(ACCESS_CONTROL, tracing::Level::TRACE)
        .with_target(TLS_LINK, tracing::Level::WARN)
        .with_target(ESTABLISHMENT, tracing::Level::DEBUG);
    let env = tracing_subscriber::EnvFilter::try_from_default_env().ok().map(|f| tracing_subscriber::fmt::layer().with_filter(f));
    let _ = tracing_subscriber::registry().with(Denials { window: Mutex::new((Instant::now(), 0)) }.with_filter(acl)).with(env).try_init();
}

pub fn router(a: RouterArgs) -> anyhow::Result<()> {
    let config = config_of(&a)?;
    let shutdown = Shutdown::on_signals()?;
    apdl_bridge::config::check_listen_ports(&config)?;
    // A descriptor per connection, a flood's too: all the host allows, not the shell's 1024.
    let files = apdl_runtime::process::raise_open_file_limit().map_err(|e| anyhow::anyhow!("raising the open-file limit: {e}"))?;
    let check = self_check_of(&a)?;
    let session = zenoh::open(config.clone()).wait().map_err(|e| anyhow::anyhow!("starting the Zenoh router: {}", apdl_bridge::zenoh_message(&e)))?;
    let listening = match &a.zenoh_config {
        Some(p) => format!("{} (from {})", config.get_json("listen/endpoints").unwrap_or_default(), p.display()),
        None => listen(&a).join(", "),
    };
    eprintln!("Zenoh router {} listening on {listening}; up to {files} open files; Ctrl-C stops it", session.zid());
    let admits = match check {
        Some(c) => {
            eprintln!("apdl router: admission checked every {} s through {}", CHECK_EVERY.as_secs(), c.iter().map(|(e, _)| e.as_str()).collect::<Vec<_>>().join(" and "));
            Some(SelfCheck::start(c).map_err(|e| anyhow::anyhow!("starting the admission check: {e}"))?)
        }
        None => {
            eprintln!("apdl router: no admission self-check (no {} beside its configuration)", crate::SELF_CHECK_FILE);
            None
        }
    };
    watch_identities(session.clone()).map_err(|e| anyhow::anyhow!("starting the identity watch: {e}"))?;
    // Under systemd: ready once it listens, then the watchdog fed only while the router
    // still admits a session of its own (or, without a self-check, while it is not frozen).
    let mut systemd = apdl_runtime::notify::Notifier::from_env();
    let mut ready = false;
    let mut told = false;
    while !shutdown.requested() {
        let now = Instant::now();
        // A check that never once succeeded is a wrong check file, not a failing admission:
        // said once, and the router goes on as without a check (no restart loop).
        let since_good = admits.as_ref().filter(|c| c.ever_admitted()).map(|c| c.since_good(now));
        if let Some(c) = admits.as_ref().filter(|c| !c.ever_admitted() && !told && c.since_good(now) >= ADMISSION_FAILING_AFTER) {
            eprintln!("apdl router: its admission self-check has never succeeded ({}): check {}; the router goes on without it", c.last_error(), crate::SELF_CHECK_FILE);
            told = true;
        }
        if since_good.is_none_or(|d| d < ADMISSION_FAILING_AFTER) {
            if !ready {
                systemd.as_ref().inspect(|n| n.ready());
                ready = true;
            }
            apdl_runtime::notify::alive(&mut systemd, apdl_runtime::monotonic_ns());
            if told && since_good.is_some() {
                eprintln!("apdl router: admission works again");
                told = false;
            }
        } else if let Some(d) = since_good {
            if !told {
                let why = admits.as_ref().map(SelfCheck::last_error).filter(|w| !w.is_empty()).unwrap_or_else(|| "its sessions are not answered".into());
                eprintln!("apdl router: admission is failing: no session of its own admitted for {:.0} s ({why})", d.as_secs_f64());
                told = true;
            }
            if d >= ADMISSION_LOST_AFTER {
                session.close().wait().ok();
                anyhow::bail!("no session of its own admitted for {:.0} s: exiting so that it is restarted (systemd Restart=always)", d.as_secs_f64());
            }
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    session.close().wait().map_err(|e| anyhow::anyhow!("{e}"))?;
    Ok(())
}

/// How often the router opens a session to each of its listeners.
const CHECK_EVERY: Duration = Duration::from_secs(3);
/// No session of its own admitted for this long (two checks' time and their connect
/// timeouts, `router-check.json5`), admission is failing: the router says so and stops
/// feeding systemd's watchdog.
const ADMISSION_FAILING_AFTER: Duration = Duration::from_secs(10);
/// Admission failing this long, the router exits (a listener wedged inside Zenoh comes
/// back only with a new process).
const ADMISSION_LOST_AFTER: Duration = Duration::from_secs(15);

/// `router-check.json5` beside the router's configuration, as one client configuration
/// per listener; None without one.
fn self_check_of(a: &RouterArgs) -> anyhow::Result<Option<Vec<(String, zenoh::Config)>>> {
    let Some(path) = a.zenoh_config.as_ref().and_then(|p| Some(p.parent()?.join(crate::SELF_CHECK_FILE))).filter(|p| p.exists()) else {
        return Ok(None);
    };
    let e = |e: zenoh::Error| anyhow::anyhow!("{}: {}", path.display(), apdl_bridge::zenoh_message(&e));
    let base = zenoh::Config::from_file(&path).map_err(e)?;
    let endpoints: Vec<String> = base.get_json("connect/endpoints").ok().and_then(|j| serde_json::from_str(&j).ok()).unwrap_or_default();
    anyhow::ensure!(!endpoints.is_empty(), "{}: connect/endpoints names no listener to check", path.display());
    endpoints
        .into_iter()
        .map(|endpoint| {
            let mut c = base.clone();
            c.insert_json5("connect/endpoints", &serde_json::to_string(&[&endpoint])?).map_err(e)?;
            Ok((endpoint, c))
        })
        .collect::<anyhow::Result<_>>()
        .map(Some)
}

/// Sessions the router opens to itself, one listener after the other, every
/// [`CHECK_EVERY`].
struct SelfCheck {
    state: std::sync::Arc<Mutex<Checked>>,
}

struct Checked {
    /// When all listeners last admitted one (the start, before the first check).
    admitted: Instant,
    /// Why the last that failed did.
    error: String,
    ever_admitted: bool,
}

impl SelfCheck {
    fn start(checks: Vec<(String, zenoh::Config)>) -> std::io::Result<Self> {
        let state = std::sync::Arc::new(Mutex::new(Checked { admitted: Instant::now(), error: String::new(), ever_admitted: false }));
        let shared = std::sync::Arc::clone(&state);
        std::thread::Builder::new()
            .name("admission-check".into())
            .spawn(move || {
                loop {
                    let failed = checks.iter().find_map(|(endpoint, c)| {
                        let t = Instant::now();
                        match zenoh::open(c.clone()).wait() {
                            Ok(s) => {
                                let _ = s.close().wait();
                                None
                            }
                            Err(e) => Some(format!("{endpoint}, after {:.1} s: {}", t.elapsed().as_secs_f64(), apdl_bridge::zenoh_message(&e))),
                        }
                    });
                    if let Ok(mut s) = shared.lock() {
                        match failed {
                            None => {
                                if !s.ever_admitted {
                                    eprintln!("apdl router: admits: a session of its own on each listener");
                                }
                                (s.admitted, s.ever_admitted) = (Instant::now(), true);
                            }
                            Some(why) => s.error = why,
                        }
                    }
                    std::thread::sleep(CHECK_EVERY);
                }
            })?;
        Ok(Self { state })
    }

    fn since_good(&self, now: Instant) -> Duration {
        self.state.lock().map_or(Duration::MAX, |s| now.saturating_duration_since(s.admitted))
    }

    fn ever_admitted(&self) -> bool {
        self.state.lock().is_ok_and(|s| s.ever_admitted)
    }

    fn last_error(&self) -> String {
        self.state.lock().map(|s| s.error.clone()).unwrap_or_default()
    }
}

/// How often the router looks at who holds which identity.
const HOLDERS_EVERY: Duration = Duration::from_secs(1);

/// One session per station (and for the AIS node): the router lists its sessions' links
/// and their certificates' names (Zenoh's session admin space, `@/<zid>/session/**`),
/// and an identity held by two sessions is said in its log and, each second, to the
/// station on `apdl/<unit>/identity` (which shows it as the fault `identity-shared`).
fn watch_identities(session: zenoh::Session) -> std::io::Result<()> {
    std::thread::Builder::new().name("identity-watch".into()).spawn(move || {
        let mut shared: std::collections::BTreeMap<String, Vec<String>> = Default::default();
        while !session.is_closed() {
            let now = holders(&session);
            for (identity, sessions) in now.iter().filter(|(_, s)| s.len() > 1) {
                if shared.get(identity) != Some(sessions) {
                    eprintln!(
                        "apdl router: identity {identity} is held by {} sessions: {}; its file may be in other hands: revoke it with `apdl site revoke DIR {identity}` (unless it restarted and its old session lingers: that ends within the lease, 10 s)",
                        sessions.len(),
                        sessions.join(", ")
                    );
                }
                tell(&session, identity, sessions);
            }
            for (identity, _) in shared.iter().filter(|(i, _)| now.get(*i).is_none_or(|s| s.len() < 2)) {
                eprintln!("apdl router: identity {identity} is held by one session or none again");
                tell(&session, identity, now.get(identity).map_or(&[][..], Vec::as_slice));
            }
            shared = now.into_iter().filter(|(_, s)| s.len() > 1).collect();
            std::thread::sleep(HOLDERS_EVERY);
        }
    })?;
    Ok(())
}

/// The single-session identities (stations', the AIS node's) of the router's sessions:
/// for each, "<remote address> (zid <id>)" per session.
fn holders(session: &zenoh::Session) -> std::collections::BTreeMap<String, Vec<String>> {
    let mut by: std::collections::BTreeMap<String, std::collections::BTreeMap<String, String>> = Default::default();
    let Ok(replies) = session.get(format!("@/{}/session/transport/unicast/*/link/*", session.zid())).timeout(HOLDERS_EVERY).wait() else {
        return Default::default();
    };
    while let Ok(reply) = replies.recv() {
        let Ok(sample) = reply.result() else { continue };
        let key = sample.key_expr().as_str();
        let Some(zid) = key.split("/transport/unicast/").nth(1).and_then(|r| r.split('/').next()) else { continue };
        let Ok(link) = serde_json::from_slice::<serde_json::Value>(&sample.payload().to_bytes()) else { continue };
        let Some(identity) = link["auth_identifier"].as_str().filter(|i| i.starts_with("station-") || *i == crate::AIS_IDENTITY) else { continue };
        let from = link["dst"].as_str().unwrap_or("?");
        by.entry(identity.to_owned()).or_default().entry(zid.to_owned()).or_insert_with(|| format!("{from} (zid {zid})"));
    }
    by.into_iter().map(|(i, s)| (i, s.into_values().collect())).collect()
}

/// Tells a station who holds its identity (nothing for the AIS node, which has no status).
fn tell(session: &zenoh::Session, identity: &str, sessions: &[String]) {
    use apdl_api::Message;
    if let Some(unit) = identity.strip_prefix("station-") {
        let h = apdl_api::v1::IdentityHolders { identity: identity.to_owned(), sessions: sessions.to_vec() };
        let _ = session.put(apdl_api::keys::identity(unit), h.encode_to_vec()).wait();
    }
}
