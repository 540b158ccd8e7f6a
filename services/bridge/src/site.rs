//! The station's view of its site, as faults in its status: whether it reaches the router
//! it connects to (alone, it keeps its mode and holds), and whether the router sees its
//! identity held by another session too (a stolen station file).

use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use apdl_api::{Message, keys, v1};
use apdl_core::faults;
use zenoh::Wait;

/// How often the bridge asks Zenoh whether it reaches a router, and how long it must reach
/// none before it says so (a session opens before its TLS handshake is done).
const CHECK_EVERY: Duration = Duration::from_secs(1);
const ALONE_AFTER: Duration = Duration::from_secs(2);
/// The router repeats its word each second while the identity is shared: older than this,
/// it no longer holds.
const HOLDERS_FRESH_FOR: Duration = Duration::from_secs(3);

/// What the router last said of this identity's holders, and when.
type Holders = Arc<Mutex<Option<(Instant, v1::IdentityHolders)>>>;

pub struct SiteWatch {
    /// Whether the session connects anywhere (a site's station); one that only listens
    /// (`apdl up` on its own) has no router to miss.
    connects: bool,
    /// Since when no router (or peer it connects to) is reached; None while one is.
    unreached_since: Option<Instant>,
    /// Whether that has been said (it lasted [`ALONE_AFTER`]).
    alone: bool,
    checked: Instant,
    holders: Holders,
    _subscriber: Option<zenoh::pubsub::Subscriber<()>>,
    /// Who holds the identity besides this session, as last looked ("" for nobody): said
    /// in the log when it changes.
    shared: String,
}

impl SiteWatch {
    pub fn start(session: &zenoh::Session, config: &zenoh::Config, unit: &str) -> Self {
        let connects = config.get_json("connect/endpoints").ok().and_then(|j| serde_json::from_str::<Vec<String>>(&j).ok()).is_some_and(|e| !e.is_empty());
        let holders: Holders = Arc::default();
        let shared = Arc::clone(&holders);
        // Only the router may publish there (the site's access control); without a site
        // nobody does.
        let subscriber = session
            .declare_subscriber(keys::identity(unit))
            .callback(move |s| {
                if let Ok(h) = v1::IdentityHolders::decode(s.payload().to_bytes().as_ref()) {
                    *shared.lock().expect("holders") = Some((Instant::now(), h));
                }
            })
            .wait()
            .ok();
        Self { connects, unreached_since: None, alone: false, checked: Instant::now(), holders, _subscriber: subscriber, shared: String::new() }
    }

    /// Looks again (at most each [`CHECK_EVERY`]) and says in the log what changed.
    pub fn check(&mut self, session: &zenoh::Session) {
        if !self.connects || self.checked.elapsed() < CHECK_EVERY {
            return;
        }
        self.checked = Instant::now();
        let info = session.info();
        let reached = info.routers_zid().wait().next().is_some() || info.peers_zid().wait().next().is_some();
        if reached {
            if let Some(since) = self.unreached_since.take().filter(|_| self.alone) {
                eprintln!("apdl bridge: reaches its router again, after {:.1} s alone", since.elapsed().as_secs_f64());
            }
            self.alone = false;
        } else {
            let since = *self.unreached_since.get_or_insert_with(Instant::now);
            if !self.alone && since.elapsed() >= ALONE_AFTER {
                eprintln!("apdl bridge: reaches no router: the station keeps its mode and holds; no command reaches it until it is back");
                self.alone = true;
            }
        }
        let shared = self.holders_now();
        if shared != self.shared {
            if shared.is_empty() {
                eprintln!("apdl bridge: its identity is held by this session alone again");
            } else {
                eprintln!(
                    "apdl bridge: the router sees this station's identity held by {shared}: its station file may be stolen (`apdl site revoke`), unless this station restarted and its old session lingers (that ends within Zenoh's lease, 10 s)"
                );
            }
            self.shared = shared;
        }
    }

    /// Who holds this station's identity, when more than this session does ("" otherwise),
    /// as last looked.
    pub fn identity_shared(&self) -> &str {
        &self.shared
    }

    fn holders_now(&self) -> String {
        match &*self.holders.lock().expect("holders") {
            Some((at, h)) if at.elapsed() < HOLDERS_FRESH_FOR && h.sessions.len() > 1 => format!("{} sessions: {}", h.sessions.len(), h.sessions.join(", ")),
            _ => String::new(),
        }
    }

    pub fn fault_bits(&self) -> u32 {
        let alone = if self.alone { faults::SITE_UNREACHABLE } else { 0 };
        let shared = if self.shared.is_empty() { 0 } else { faults::IDENTITY_SHARED };
        alone | shared
    }
}
