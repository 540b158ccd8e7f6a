//! The bridge loop: Zenoh on one side, iceoryx2 on the other. A command is checked at the
//! edge, forwarded, and its query answered with the controller's own reply.

use std::collections::HashMap;
use std::sync::Arc;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use apdl_api::v1;
use apdl_api::{Message, convert, keys};
use apdl_core::config::ControllerKind;
use apdl_core::refusal::RefusalCode;
use apdl_link::bridge_to_controller::{CommandKind, ControllerCommand, Mode, controller_of_code};
use apdl_link::controller_to_bridge::{ActiveGains, CommandReply, Decimator, Telemetry};
use apdl_link::services::MAX_PENDING;
use apdl_link::{LinkOpenError, LinkReceiveError, LinkWaitError};
use apdl_link::{faults, services};
use apdl_runtime::{Histogram, Shutdown, Stage, monotonic_ns};
use zenoh::Wait;
use zenoh::query::Query;

use crate::BridgeConfig;
use crate::checks::{self, Checked};
use crate::follow::{Following, Sky, Step, Vessels};
use crate::journal::{self, Journal};

/// The bridge could not start or lost a port.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    #[error("iceoryx2")]
    Open(#[from] LinkOpenError),
    #[error("iceoryx2")]
    Receive(#[from] LinkReceiveError),
    #[error("iceoryx2")]
    Wait(#[from] LinkWaitError),
    #[error("{what}")]
    Zenoh { what: String, source: crate::ZenohError },
    #[error("creating the loop's wake-up")]
    Wakeup(#[source] std::io::Error),
    #[error("opening the journal file")]
    Journal(#[source] std::io::Error),
    #[error(transparent)]
    PortTaken(#[from] crate::config::PortTaken),
}

fn zenoh_error(what: &str) -> impl FnOnce(zenoh::Error) -> BridgeError + '_ {
    move |source| BridgeError::Zenoh { what: what.to_owned(), source: crate::ZenohError(source) }
}

/// How long a command may wait for the controller: its deadline, after which the
/// controller drops it unapplied.
const REPLY_TIMEOUT: Duration = Duration::from_secs(2);
/// After the deadline, how long a reply may still be on its way (the controller checks the
/// deadline, then applies and replies in one go) before the client is told it timed out.
const REPLY_GRACE: Duration = Duration::from_millis(200);
/// ESTOP groups waiting for the controller at once (with the mode requests' own limit,
/// within the mode queue), and the wait before another is sent while one is unanswered.
const MAX_ESTOP_GROUPS: usize = 4;
const ESTOP_RESEND: Duration = Duration::from_millis(50);
/// Status older than this is reported stale.
const STALE_AFTER: Duration = Duration::from_millis(500);

/// The loop's mode (a `u32` in shared memory) as the API carries it.
fn mode_to_proto(m: u32) -> i32 {
    Mode::from_u32(m).map_or(v1::Mode::Unspecified, convert::mode_to_proto) as i32
}

fn ax(v: [f64; 2]) -> Option<v1::Axes> {
    Some(v1::Axes { azimuth: v[0], pitch: v[1] })
}

/// The published form of one telemetry sample.
pub fn telemetry_to_proto(t: &Telemetry, seq: u64) -> v1::Telemetry {
    v1::Telemetry {
        seq,
        loop_seq: t.seq,
        t_s: t.t_s,
        theta: ax(t.theta_rad),
        theta_dot: ax(t.theta_dot_rad_s),
        theta_ref: ax(t.theta_ref_rad),
        theta_dot_ref: ax(t.theta_dot_ref_rad_s),
        error: ax(t.e1_rad),
        sigma: ax(t.sigma),
        torque_nm: ax(t.torque_nm),
        u_eq_nm: ax(t.u_eq_nm),
        u_tddo_nm: ax(t.u_tddo_nm),
        u_re_nm: ax(t.u_re_nm),
        disturbance_estimate: ax(t.d_hat_rad_s2),
        mode: mode_to_proto(t.mode),
        gains_version: t.gains_version,
        faults: convert::fault_names(t.faults),
        fault_codes: convert::fault_codes(t.faults),
        loop_time_ns: t.published_ns,
        target_range_m: t.target_range_m,
        bus: bus_to_proto(&t.bus),
    }
}

/// The plant's bus, if it has one.
fn bus_to_proto(b: &apdl_link::plant_to_controller::BusFigures) -> Option<v1::Bus> {
    (b.exchanges > 0).then(|| v1::Bus { exchanges: b.exchanges, exchanges_failed: b.failed, losses: b.losses, round_trip_us: b.round_trip_ns as f64 * 1e-3 })
}

/// Faults that began recently, for status: (name, plant time, when seen).
#[derive(Default)]
struct RecentFaults {
    events: std::collections::VecDeque<(&'static str, f64, Instant)>,
    bits: u32,
}

/// How long a fault stays among the recent ones, and how many are kept.
const RECENT_FOR: Duration = Duration::from_secs(60);
const RECENT_MAX: usize = 16;

impl RecentFaults {
    /// Notes the faults of one sample (`torque-limited` comes with every large move: left out).
    fn observe(&mut self, bits: u32, t_s: f64, now: Instant) {
        let bits = bits & !faults::TORQUE_LIMITED;
        for name in faults::names(bits & !self.bits) {
            self.events.push_front((name, t_s, now));
        }
        self.bits = bits;
        self.events.truncate(RECENT_MAX);
        while self.events.back().is_some_and(|(_, _, at)| now.duration_since(*at) > RECENT_FOR) {
            self.events.pop_back();
        }
    }

    fn to_proto(&self) -> Vec<v1::FaultEvent> {
        self.events.iter().map(|(n, t, at)| v1::FaultEvent { fault: (*n).to_owned(), t_s: *t, age_s: at.elapsed().as_secs_f64() }).collect()
    }
}

/// The station's status: the controller's latest sample, and the bridge's own faults
/// (`bridge_faults`: the followed ship's, the site's) with who holds the identity if shared.
fn status_of(t: &Telemetry, controller: &str, age: Duration, recent: &RecentFaults, follower: &Follower, bridge_faults: u32, identity_shared: String) -> v1::Status {
    let faults = t.faults | bridge_faults;
    v1::Status {
        mode: mode_to_proto(t.mode),
        faults: convert::fault_names(faults),
        fault_codes: convert::fault_codes(faults),
        controller: controller.to_owned(),
        gains_version: t.gains_version,
        cycles: t.cycles,
        deadline_misses: t.deadline_misses,
        last_latency_us: t.latency_ns as f64 / 1000.0,
        compute: Some(v1::Percentiles { p50_us: t.compute.p50_us, p99_us: t.compute.p99_us, p999_us: t.compute.p999_us, max_us: t.compute.max_us }),
        commands_rejected: t.commands_rejected,
        commands_expired: t.commands_expired,
        send_failures: u64::from(t.send_failures),
        t_s: t.t_s,
        data_age_s: age.as_secs_f64(),
        stale: age > STALE_AFTER,
        recent_faults: recent.to_proto(),
        error: ax(t.e1_rad),
        target_range_m: t.target_range_m,
        following: follower.to_proto(),
        theta: ax(t.theta_rad),
        drive_faults: apdl_core::drive::fault_text(t.drive_error_codes),
        bus: bus_to_proto(&t.bus),
        identity_shared,
    }
}

fn refused(code: RefusalCode, error: impl Into<String>) -> v1::CommandReply {
    v1::CommandReply { accepted: false, error: error.into(), refusal: convert::refusal_to_proto(code) as i32, ..Default::default() }
}

fn refused_at_edge(r: checks::Refused) -> v1::CommandReply {
    refused(r.code, r.text)
}

fn busy(what: &str) -> v1::CommandReply {
    v1::CommandReply {
        accepted: false,
        busy: true,
        refusal: v1::Refusal::Busy as i32,
        error: format!("busy: {MAX_PENDING} {what} are waiting for the controller; nothing was applied, try again"),
        ..Default::default()
    }
}

/// Which queue a command waits in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Path {
    Command,
    Mode,
}

/// A checked command and the query that waits for its answer.
struct Forward {
    query: Query,
    command: ControllerCommand,
    path: Path,
    /// The ship to follow once the controller takes the command (`target --mmsi`).
    follow: Option<Box<Following>>,
}

/// A command with the controller: who waits for its answer (None: the bridge's own, to
/// keep a followed ship), its deadline (ns), its path, and the ship it starts following.
struct Pending {
    query: Option<Query>,
    deadline_ns: u64,
    path: Path,
    command: ControllerCommand,
    follow: Option<Box<Following>>,
}

/// The ship the station follows, if any, and why the last one ended.
#[derive(Default)]
struct Follower {
    current: Option<Box<Following>>,
    /// A client's setpoint or mode command with the controller: the following sends
    /// nothing until it is answered (it then ends, or resumes if it was refused).
    paused_by: Option<u64>,
    ended: Option<(u32, String, String)>,
    now_s: f64,
}

impl Follower {
    fn end(&mut self, why: impl Into<String>) {
        if let Some(f) = self.current.take() {
            self.ended = Some((f.mmsi, f.name.clone(), why.into()));
        }
        self.paused_by = None;
    }

    fn fault_bits(&self) -> u32 {
        if self.current.as_ref().is_some_and(|f| f.stale) { apdl_core::faults::TARGET_STALE } else { 0 }
    }

    fn to_proto(&self) -> Option<v1::Following> {
        match (&self.current, &self.ended) {
            (Some(f), _) => Some(f.to_proto(self.now_s)),
            (None, Some((mmsi, name, why))) => Some(v1::Following { mmsi: *mmsi, name: name.clone(), ended: why.clone(), ..Default::default() }),
            (None, None) => None,
        }
    }
}

/// Unix time, s: the clock of the AIS node's report times.
fn unix_now_s() -> f64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64())
}

/// What the queryables share with the loop.
struct Edge {
    checks: checks::Edge,
    /// None without a surveyed position (no ship can be followed or listed).
    sky: Option<Sky>,
    /// The ships of the site's AIS feed, as its node last published them.
    vessels: std::sync::Mutex<Vessels>,
    /// The followed ship's MMSI, 0 for none (for `apdl ships`).
    following: std::sync::atomic::AtomicU32,
    /// The controller's active gains, as it last reported them.
    active: std::sync::Mutex<Option<ActiveGains>>,
    pending: [AtomicUsize; 2],
    tx: std::sync::Mutex<mpsc::Sender<Forward>>,
    /// ESTOP queries, beside the queue and never busy: the loop sends one ESTOP for all
    /// that came since the last one went out, and answers them all with its reply.
    estops: std::sync::Mutex<Vec<Query>>,
    /// Wakes the loop when a command is queued, so it leaves at once.
    wakeup: apdl_runtime::Wakeup,
    journal: std::sync::Mutex<Journal>,
}

impl Edge {
    /// Journals the answer to a command (None: refused before it was decoded), then sends
    /// it: a client that has its reply finds it in the journal.
    fn answer(&self, q: &Query, command: Option<&ControllerCommand>, r: &v1::CommandReply) {
        let origin = journal::origin_of(q.attachment().map(|a| a.to_bytes()).as_deref());
        let key = q.key_expr().as_str();
        let what = match command {
            Some(c) => journal::describe(c),
            None => journal::describe_payload(key, q.payload().map(|p| p.to_bytes()).as_deref()),
        };
        self.journal.lock().expect("journal").record(key, what, &origin, r);
        let _ = q.reply(q.key_expr().clone(), r.encode_to_vec()).wait();
    }

    /// A read-only question's request (none: its default), or None once `q` has been
    /// answered with why it is malformed.
    fn request<T: Message + Default>(q: &Query, what: &str) -> Option<T> {
        match Self::payload(q, what).map(|p| p.map(|b| T::decode(b.as_slice()))) {
            Ok(None) => Some(T::default()),
            Ok(Some(Ok(r))) => Some(r),
            Ok(Some(Err(e))) => {
                let name = std::any::type_name::<T>().rsplit("::").next().unwrap_or(what);
                let _ = q.reply_err(format!("malformed {name}: {e}")).wait();
                None
            }
            Err(e) => {
                let _ = q.reply_err(e.text).wait();
                None
            }
        }
    }

    /// `get(JournalRequest)`: the newest entries.
    fn journal(&self, q: Query) {
        let Some(request) = Self::request::<v1::JournalRequest>(&q, "journal") else { return };
        let entries = self.journal.lock().expect("journal").last(request.last as usize);
        let _ = q.reply(q.key_expr().clone(), entries.encode_to_vec()).wait();
    }

    /// Queues `command` unless its path is full; answers `q` at once otherwise.
    fn forward(&self, q: Query, command: ControllerCommand, path: Path) {
        let counter = &self.pending[path as usize];
        if counter.fetch_add(1, Ordering::SeqCst) >= MAX_PENDING {
            counter.fetch_sub(1, Ordering::SeqCst);
            return self.answer(&q, Some(&command), &busy(if path == Path::Mode { "mode requests" } else { "commands" }));
        }
        self.forward_following(q, command, path, None);
    }

    fn forward_following(&self, q: Query, command: ControllerCommand, path: Path, follow: Option<Box<Following>>) {
        let counter = &self.pending[path as usize];
        let sent = self.tx.lock().expect("bridge queue").send(Forward { query: q, command, path, follow });
        match sent {
            Ok(()) => self.wakeup.notify(),
            Err(mpsc::SendError(f)) => {
                counter.fetch_sub(1, Ordering::SeqCst);
                self.answer(&f.query, Some(&f.command), &refused(RefusalCode::Unavailable, "the bridge is shutting down"));
            }
        }
    }

    /// The payload of `q`, copied only when it is within the size limit.
    fn payload(q: &Query, what: &str) -> Result<Option<Vec<u8>>, checks::Refused> {
        q.payload()
            .map(|p| {
                checks::within_limit(what, p.len())?;
                Ok(p.to_bytes().into_owned())
            })
            .transpose()
    }

    fn setpoint(&self, q: Query) {
        match Self::payload(&q, "setpoint").and_then(|bytes| self.checks.setpoint(bytes.as_deref())) {
            Ok(Checked::Command(c)) => self.forward(q, c, Path::Command),
            Ok(Checked::Follow { mmsi, aim_height_m }) => match self.start_following(mmsi, aim_height_m) {
                Ok((c, f)) => {
                    let counter = &self.pending[Path::Command as usize];
                    if counter.fetch_add(1, Ordering::SeqCst) >= MAX_PENDING {
                        counter.fetch_sub(1, Ordering::SeqCst);
                        return self.answer(&q, None, &busy("commands"));
                    }
                    self.forward_following(q, c, Path::Command, Some(f));
                }
                Err(e) => self.answer(&q, None, &refused_at_edge(e)),
            },
            Err(e) => self.answer(&q, None, &refused_at_edge(e)),
        }
    }

    /// The first target of a ship to follow, from the feed's last word of it.
    fn start_following(&self, mmsi: u32, aim_height_m: Option<f64>) -> Result<(ControllerCommand, Box<Following>), checks::Refused> {
        let sky = self.sky.as_ref().ok_or_else(|| checks::Refused::new(RefusalCode::NoStationPosition, "mmsi: this station has no surveyed position"))?;
        let now = unix_now_s();
        let f = sky.start(self.vessels.lock().expect("vessels").get(mmsi), mmsi, aim_height_m, now)?;
        let t = f.track(now);
        let mut c = ControllerCommand::default();
        self.checks.target(&mut c, [t[0], t[1], t[2]], [t[3], t[4], t[5]])?;
        Ok((c, Box::new(f)))
    }

    /// `get(ShipsRequest)`: the vessels as this station sees them.
    fn ships(&self, q: Query) {
        let Some(request) = Self::request::<v1::ShipsRequest>(&q, "ships") else { return };
        if !(request.within_m.is_finite() && request.within_m >= 0.0) {
            let _ = q.reply_err(format!("within_m: {} must be a finite range >= 0 m", request.within_m)).wait();
            return;
        }
        let Some(sky) = &self.sky else {
            let _ = q.reply_err("this station has no surveyed position (start it with --station-position LAT,LON,HEIGHT): it cannot place ships").wait();
            return;
        };
        let following = self.following.load(Ordering::SeqCst);
        let ships = sky.ships(&self.vessels.lock().expect("vessels"), request.within_m, following, unix_now_s());
        let _ = q.reply(q.key_expr().clone(), ships.encode_to_vec()).wait();
    }

    /// A vessel the AIS node published (or deleted: it dropped the ship).
    fn vessel(&self, sample: &zenoh::sample::Sample) {
        let mut vessels = self.vessels.lock().expect("vessels");
        match sample.kind() {
            zenoh::sample::SampleKind::Delete => {
                if let Some(m) = keys::mmsi_of(sample.key_expr().as_str()) {
                    vessels.remove(m);
                }
            }
            zenoh::sample::SampleKind::Put => {
                // A key and its vessel must agree: nothing else is taken for a ship.
                if let Ok(v) = v1::Vessel::decode(&*sample.payload().to_bytes())
                    && keys::mmsi_of(sample.key_expr().as_str()) == Some(v.mmsi)
                    && apdl_core::vessel::is_ship_mmsi(v.mmsi)
                {
                    vessels.put(v);
                }
            }
        }
    }

    fn active_kind(&self) -> Option<(ActiveGains, ControllerKind)> {
        let a = (*self.active.lock().expect("active gains"))?;
        Some((a, controller_of_code(a.gains.controller)?))
    }

    fn gains(&self, q: Query) {
        let payload = match Self::payload(&q, "gains") {
            Ok(p) => p,
            Err(e) => return self.answer(&q, None, &refused_at_edge(e)),
        };
        let Some(payload) = payload else {
            // `tune get`: the controller's own report.
            match self.active_kind().and_then(|(a, _)| a.gains.decode().ok().map(|g| (a, g))) {
                Some((a, g)) => {
                    let _ = q.reply(q.key_expr().clone(), convert::gains_to_proto(&g, a.version).encode_to_vec()).wait();
                }
                None => {
                    let _ = q.reply_err("no controller has reported its gains yet (is the station running?)").wait();
                }
            }
            return;
        };
        let running = self.active_kind().map(|(_, k)| k);
        let checked = checks::Edge::gains(&payload, running);
        match checked {
            Ok(c) => self.forward(q, c, Path::Command),
            Err(e) => self.answer(&q, None, &refused_at_edge(e)),
        }
    }

    fn mode(&self, q: Query) {
        match Self::payload(&q, "mode").and_then(|bytes| checks::Edge::mode(bytes.as_deref())) {
            Ok(c) if c.mode == Mode::Estop as u32 => {
                self.estops.lock().expect("estops").push(q);
                self.wakeup.notify();
            }
            Ok(c) => self.forward(q, c, Path::Mode),
            Err(e) => self.answer(&q, None, &refused_at_edge(e)),
        }
    }
}

/// The client's form of the controller's reply.
fn reply_of(r: &CommandReply) -> v1::CommandReply {
    let text = r.text().to_owned();
    let accepted = r.accepted != 0;
    v1::CommandReply {
        accepted,
        error: if accepted { String::new() } else { text.clone() },
        message: if accepted { text } else { String::new() },
        gains_version: r.gains_version,
        mode: mode_to_proto(r.mode),
        busy: false,
        refusal: r.refusal().map_or(v1::Refusal::Unspecified, convert::refusal_to_proto) as i32,
    }
}

/// When a command past `deadline_ns` is answered `timed out`: by then no reply of the
/// controller can still be on its way (it checks the deadline, then applies and replies).
fn answer_by(deadline_ns: u64) -> u64 {
    deadline_ns + REPLY_GRACE.as_nanos() as u64
}

/// An ESTOP, as the loop sends it for a group of queries (its id and deadline set then).
fn estop_command() -> ControllerCommand {
    ControllerCommand { kind: CommandKind::Mode as u32, mode: Mode::Estop as u32, ..ControllerCommand::default() }
}

/// Commands with the controller, by id.
type Waiting = HashMap<u64, Pending>;
/// The ESTOP sent for a group of queries: its id, the queries, when it went out, its deadline.
type EstopGroups = Vec<(u64, Vec<Query>, Instant, u64)>;

/// Whether an accepted command of a client ends the following (a new setpoint, HOLD or
/// ESTOP does; RUN and gains do not).
fn replaces_following(c: &ControllerCommand) -> bool {
    c.kind == CommandKind::HoldAngles as u32 || c.kind == CommandKind::Target as u32 || (c.kind == CommandKind::Mode as u32 && c.mode != Mode::Run as u32)
}

/// What the following makes of the controller's answer to `p`.
fn followed_reply(follower: &mut Follower, edge: &Edge, id: u64, p: Pending, accepted: bool, text: &str) {
    if p.query.is_none() {
        // The bridge's own: a refused one ends the following (the controller says why).
        if !accepted && follower.current.is_some() {
            let name = follower.current.as_ref().map(|f| f.mmsi).unwrap_or_default();
            follower.end(format!("MMSI {name}: the controller refused the next target: {text}"));
        }
    } else if follower.paused_by == Some(id) || p.follow.is_some() || replaces_following(&p.command) {
        follower.paused_by = None;
        if accepted && (p.follow.is_some() || replaces_following(&p.command)) {
            let by = if p.follow.is_some() { "another ship".to_owned() } else { journal::describe(&p.command) };
            follower.end(format!("replaced by a command: {by}"));
            follower.ended = if p.follow.is_some() { None } else { follower.ended.take() };
            follower.current = p.follow;
        }
    }
    edge.following.store(follower.current.as_ref().map_or(0, |f| f.mmsi), Ordering::SeqCst);
}

/// Answers what the controller replied, and what can no longer be applied: past its
/// deadline the controller drops a command unapplied, so "timed out" is the whole truth.
fn settle(
    edge: &Edge,
    reply_rx: &services::Receiver<CommandReply>,
    gains_rx: &services::Receiver<ActiveGains>,
    waiting: &mut Waiting,
    estop_groups: &mut EstopGroups,
    follower: &mut Follower,
) -> Result<(), BridgeError> {
    let estop = estop_command();
    while let Some(r) = reply_rx.try_next()? {
        // The controller published the active set before this reply.
        while let Some(a) = gains_rx.try_next()? {
            *edge.active.lock().expect("active gains") = Some(a);
        }
        if let Some(p) = waiting.remove(&r.id) {
            let reply = reply_of(&r);
            if let Some(q) = &p.query {
                edge.pending[p.path as usize].fetch_sub(1, Ordering::SeqCst);
                edge.answer(q, if p.follow.is_some() { None } else { Some(&p.command) }, &reply);
            }
            let text = if reply.accepted { reply.message.clone() } else { reply.error.clone() };
            followed_reply(follower, edge, r.id, p, reply.accepted, &text);
        } else if let Some(k) = estop_groups.iter().position(|(id, _, _, _)| *id == r.id) {
            let (_, queries, _, _) = estop_groups.remove(k);
            let reply = reply_of(&r);
            queries.iter().for_each(|q| edge.answer(q, Some(&estop), &reply));
            if reply.accepted {
                follower.end("replaced by ESTOP");
                edge.following.store(0, Ordering::SeqCst);
            }
        }
    }
    let now = monotonic_ns();
    while estop_groups.first().is_some_and(|(_, _, _, d)| now >= answer_by(*d)) {
        let (_, queries, _, _) = estop_groups.remove(0);
        let why = refused(RefusalCode::TimedOut, format!("timed out: no answer from the controller within {} s (is it running?); the ESTOP expired unapplied", REPLY_TIMEOUT.as_secs()));
        queries.iter().for_each(|q| edge.answer(q, Some(&estop), &why));
    }
    let expired: Vec<u64> = waiting.iter().filter(|(_, p)| now >= answer_by(p.deadline_ns)).map(|(id, _)| *id).collect();
    for id in expired {
        if let Some(p) = waiting.remove(&id) {
            let why = format!("timed out: no answer from the controller within {} s (is it running?); the command expired unapplied", REPLY_TIMEOUT.as_secs());
            if let Some(q) = &p.query {
                edge.pending[p.path as usize].fetch_sub(1, Ordering::SeqCst);
                edge.answer(q, if p.follow.is_some() { None } else { Some(&p.command) }, &refused(RefusalCode::TimedOut, why.clone()));
            }
            followed_reply(follower, edge, id, p, false, &why);
        }
    }
    Ok(())
}

/// One step of the following: a new report, a correction's end, a silence. Sends the
/// bridge's own commands (never waiting: the controller takes them between cycles).
fn keep_following(
    edge: &Edge,
    follower: &mut Follower,
    waiting: &mut Waiting,
    next_id: &mut u64,
    command_tx: &services::Sender<ControllerCommand>,
    mode_tx: &services::Sender<ControllerCommand>,
) {
    follower.now_s = unix_now_s();
    let (Some(sky), Some(f)) = (edge.sky.as_ref(), follower.current.as_mut()) else { return };
    if follower.paused_by.is_some() {
        return;
    }
    // Copied only when it brings a new report (this runs every wake-up of the loop).
    let fresh = edge.vessels.lock().expect("vessels").get(f.mmsi).filter(|v| v.position_received_unix_s > f.last_received).cloned();
    let step = f.step(sky, fresh.as_ref(), follower.now_s);
    let mut send = |command: ControllerCommand, path: Path, port: &services::Sender<ControllerCommand>| {
        *next_id += 1;
        let command = ControllerCommand { id: *next_id, deadline_ns: monotonic_ns() + REPLY_TIMEOUT.as_nanos() as u64, ..command };
        if port.send(command, true).is_ok() {
            waiting.insert(*next_id, Pending { query: None, deadline_ns: command.deadline_ns, path, command, follow: None });
        }
    };
    match step {
        Step::Nothing => {}
        Step::Send(t) => {
            let mut c = ControllerCommand::default();
            match edge.checks.target(&mut c, [t[0], t[1], t[2]], [t[3], t[4], t[5]]) {
                Ok(()) => send(c, Path::Command, command_tx),
                Err(e) => {
                    let why = format!("MMSI {}: {}; no longer followed, holding where it is", f.mmsi, e.text);
                    send(ControllerCommand { kind: CommandKind::Mode as u32, mode: Mode::Hold as u32, ..Default::default() }, Path::Mode, mode_tx);
                    follower.end(why);
                }
            }
        }
        Step::Hold(why) => {
            send(ControllerCommand { kind: CommandKind::Mode as u32, mode: Mode::Hold as u32, ..Default::default() }, Path::Mode, mode_tx);
            follower.end(why);
        }
    }
    edge.following.store(follower.current.as_ref().map_or(0, |f| f.mmsi), Ordering::SeqCst);
}

/// What the bridge measured, written as JSON at exit (`apdl bridge --summary`).
#[derive(Debug, Clone, serde::Serialize)]
pub struct BridgeSummary {
    pub telemetry_published: u64,
    /// Times its loop woke (at the telemetry rate, on commands and replies; not per cycle).
    pub wakeups: u64,
    /// Of those, how many polled around a due sample's expected arrival.
    pub polls: u64,
    pub stages: Vec<Stage>,
}

/// Runs until a signal.
pub fn run(config: &BridgeConfig, shutdown: &Shutdown) -> Result<BridgeSummary, BridgeError> {
    let unit = config.unit.as_str();
    let node = services::node(&format!("apdl-bridge-{unit}"))?;
    let telemetry_rx = services::telemetry_receiver(&node, &config.unit)?;
    let command_tx = services::command_sender(&node, &config.unit)?;
    let mode_tx = services::mode_sender(&node, &config.unit)?;
    let reply_rx = services::reply_receiver(&node, &config.unit)?;
    let gains_rx = services::gains_receiver(&node, &config.unit)?;

    let mut zenoh_config = config.zenoh.clone();
    // Zenoh drops larger messages while reassembling them, before any copy reaches us.
    zenoh_config
        .insert_json5("transport/link/rx/max_message_size", &crate::config::MAX_MESSAGE_BYTES.to_string())
        .map_err(zenoh_error("configuring Zenoh"))?;
    // A station comes up even when its router is not there yet (after a power cut, say),
    // and keeps trying to reach it, as it does when the router goes away later. (This
    // takes peer mode: a Zenoh client cannot open a session without its router.)
    zenoh_config.insert_json5("connect/exit_on_failure", "false").map_err(zenoh_error("configuring Zenoh"))?;
    crate::config::check_listen_ports(&zenoh_config)?;
    let session = zenoh::open(zenoh_config.clone()).wait().map_err(zenoh_error("opening the Zenoh session"))?;
    let mut site = crate::site::SiteWatch::start(&session, &zenoh_config, unit);
    let (tx, rx) = mpsc::channel::<Forward>();
    let edge = Arc::new(Edge {
        checks: checks::Edge { limits: config.limits, geometry: config.geometry, station: config.station },
        sky: config.station.map(|station| Sky { station, config: config.ships, geometry: config.geometry, limits: config.limits }),
        vessels: std::sync::Mutex::new(Vessels::default()),
        following: std::sync::atomic::AtomicU32::new(0),
        active: std::sync::Mutex::new(None),
        pending: [AtomicUsize::new(0), AtomicUsize::new(0)],
        tx: std::sync::Mutex::new(tx),
        estops: std::sync::Mutex::new(Vec::new()),
        wakeup: apdl_runtime::Wakeup::new().map_err(BridgeError::Wakeup)?,
        journal: std::sync::Mutex::new(Journal::open(config.journal.as_deref()).map_err(BridgeError::Journal)?),
    });
    let declare = |key: String, handle: fn(&Edge, Query)| {
        let edge = Arc::clone(&edge);
        session.declare_queryable(key.clone()).callback(move |q| handle(&edge, q)).wait().map_err(|source| BridgeError::Zenoh { what: format!("declaring {key}"), source: crate::ZenohError(source) })
    };
    let _setpoint = declare(keys::setpoint(unit), Edge::setpoint)?;
    let _gains = declare(keys::gains(unit), Edge::gains)?;
    let _mode = declare(keys::mode(unit), Edge::mode)?;
    let _journal = declare(keys::journal(unit), Edge::journal)?;
    let _ships = declare(keys::ships(unit), Edge::ships)?;
    let fleet = Arc::clone(&edge);
    let _vessels = session
        .declare_subscriber(keys::vessel("*"))
        .callback(move |sample| fleet.vessel(&sample))
        .wait()
        .map_err(zenoh_error("subscribing to the AIS vessels"))?;
    // The table as the AIS node has it now, rather than after each ship's next report.
    let fleet = Arc::clone(&edge);
    let _ = session.get(keys::vessel("*")).callback(move |reply| {
        if let Ok(sample) = reply.result() {
            fleet.vessel(sample);
        }
    }).wait();
    let telemetry_pub = session.declare_publisher(keys::telemetry(unit)).wait().map_err(zenoh_error("declaring telemetry"))?;
    let status_pub = session.declare_publisher(keys::status(unit)).wait().map_err(zenoh_error("declaring status"))?;
    let _alive = session.liveliness().declare_token(keys::alive(unit)).wait().map_err(zenoh_error("declaring the liveliness token"))?;

    let mut decimator = Decimator::new(config.telemetry_hz);
    let mut published = 0u64;
    let mut next_id = 0u64;
    // Forwarded commands waiting for their reply: the query, the command's deadline (ns), its path.
    let mut waiting: Waiting = HashMap::new();
    let deadline = || monotonic_ns() + REPLY_TIMEOUT.as_nanos() as u64;
    let mut last_status = Instant::now() - Duration::from_secs(2);
    let mut last_key = (u32::MAX, u32::MAX, 0u64, false);
    let mut latest: Option<(Telemetry, Instant)> = None;
    let mut recent = RecentFaults::default();
    let mut estop_groups: EstopGroups = Vec::with_capacity(MAX_ESTOP_GROUPS);
    let mut follower = Follower::default();
    let estop = estop_command();
    let idle = Duration::from_secs_f64(1.0 / config.telemetry_hz).clamp(Duration::from_millis(1), Duration::from_millis(10));
    // Where its time goes, for the station's summary: from a sample's publication to the
    // bridge reading it, and its encoding and put.
    let (mut wake, mut publish) = (Histogram::new(), Histogram::new());
    let mut wakeups = 0u64;
    // Where the next due sample should arrive; polled for at most a quarter of its period.
    let mut arrivals = crate::arrival::Arrivals::new(config.telemetry_hz, config.telemetry_poll_ns);
    let poll_ns = config.telemetry_poll_ns.min(arrivals.period_ns() / 4);
    if poll_ns > 0 {
        apdl_runtime::clock::set_timer_slack_ns(1);
    }
    let mut polls = 0u64;
    let mut bridge_faults = 0u32;
    // Under systemd: ready once it serves, and the watchdog fed by this loop.
    let mut systemd = apdl_runtime::notify::Notifier::from_env();
    systemd.as_ref().inspect(|n| n.ready());
    while !shutdown.requested() {
        apdl_runtime::notify::alive(&mut systemd, monotonic_ns());
        while let Some(a) = gains_rx.try_next()? {
            *edge.active.lock().expect("active gains") = Some(a);
        }
        while let Ok(mut f) = rx.try_recv() {
            next_id += 1;
            f.command.id = next_id;
            f.command.deadline_ns = deadline();
            let port = if f.path == Path::Mode { &mode_tx } else { &command_tx };
            // The pending limit is below the buffer, so a send only fails if the service is
            // broken. It wakes the controller: the command waits for no cycle.
            match port.send(f.command, true) {
                Ok(()) => {
                    // A client's setpoint or mode: the following waits for its answer.
                    if f.follow.is_some() || replaces_following(&f.command) {
                        follower.paused_by = Some(next_id);
                    }
                    waiting.insert(next_id, Pending { query: Some(f.query), deadline_ns: f.command.deadline_ns, path: f.path, command: f.command, follow: f.follow });
                }
                Err(e) => {
                    edge.pending[f.path as usize].fetch_sub(1, Ordering::SeqCst);
                    edge.answer(&f.query, Some(&f.command), &refused(RefusalCode::Unavailable, format!("could not forward the command to the controller: {}", crate::error_chain(&e))));
                }
            }
        }
        // After the queued commands, so an ESTOP never goes ahead of a RUN sent with it
        // (the station ends stopped). A few groups in flight at most, so a flood never
        // fills the mode queue; a new one once the last has waited ESTOP_RESEND.
        if estop_groups.len() < MAX_ESTOP_GROUPS && estop_groups.last().is_none_or(|(_, _, at, _)| at.elapsed() >= ESTOP_RESEND) {
            let queries = std::mem::take(&mut *edge.estops.lock().expect("estops"));
            if !queries.is_empty() {
                next_id += 1;
                let command = ControllerCommand { id: next_id, deadline_ns: deadline(), ..estop };
                match mode_tx.send(command, true) {
                    Ok(()) => {
                        follower.paused_by = Some(next_id);
                        estop_groups.push((next_id, queries, Instant::now(), command.deadline_ns));
                    }
                    Err(e) => queries.iter().for_each(|q| edge.answer(q, Some(&estop), &refused(RefusalCode::Unavailable, format!("could not forward the ESTOP to the controller: {}", crate::error_chain(&e))))),
                }
            }
        }
        // Telemetry next, before the replies' and the following's bookkeeping (its faults
        // beside the bridge's own as of the last round, brought up to date below).
        while let Some(t) = telemetry_rx.try_next()? {
            let now = Instant::now();
            recent.observe(t.faults | bridge_faults, t.t_s, now);
            if t.repeats_last != 0 && latest.is_some() {
                latest = latest.map(|(l, _)| (Telemetry { faults: t.faults, mode: t.mode, ..l }, now));
                continue;
            }
            if decimator.admit(t.plant_run, t.t_s) {
                published += 1;
                let woken = monotonic_ns();
                wake.record_ns(woken.saturating_sub(t.published_ns));
                arrivals.observe(t.published_ns);
                let _ = telemetry_pub.put(telemetry_to_proto(&t, published).encode_to_vec()).wait();
                publish.record_ns(monotonic_ns() - woken);
            }
            latest = Some((t, now));
        }
        settle(&edge, &reply_rx, &gains_rx, &mut waiting, &mut estop_groups, &mut follower)?;
        keep_following(&edge, &mut follower, &mut waiting, &mut next_id, &command_tx, &mode_tx);
        site.check(&session);
        bridge_faults = follower.fault_bits() | site.fault_bits();
        if let Some((t, _)) = &latest {
            recent.observe(t.faults | bridge_faults, t.t_s, Instant::now());
        }
        let (t, age) = match latest {
            Some((t, at)) => (t, at.elapsed()),
            None => (Telemetry { mode: u32::MAX, ..Telemetry::default() }, Duration::MAX),
        };
        let stale = age > STALE_AFTER;
        let key = (t.mode, t.faults | bridge_faults, t.gains_version, stale);
        if key != last_key || last_status.elapsed() >= Duration::from_secs(1) {
            let controller = edge.active_kind().map_or("unknown", |(_, k)| k.name());
            let age = if latest.is_some() { age } else { Duration::from_secs(u32::MAX as u64) };
            let _ = status_pub.put(status_of(&t, controller, age, &recent, &follower, bridge_faults, site.identity_shared().to_owned()).encode_to_vec()).wait();
            last_key = key;
            last_status = Instant::now();
        }
        // Woken by the controller (a sample due at the telemetry rate, a change of mode or
        // faults, or a reply: each goes out at once), by a command Zenoh's callbacks queued
        // (it goes to the controller at once), or at the telemetry rate (at least every
        // 10 ms) for the ESTOP resends, the timeouts and the following: never every cycle.
        // Around a due sample's expected arrival it polls instead, yielding the core at each
        // look: a sleeper woken costs tens of µs here (a vCPU woken from idle), a look one
        // system call. At most a quarter of the telemetry period, only while samples come.
        let now = monotonic_ns();
        match arrivals.window(now, poll_ns) {
            Some((from, until)) if from < now + idle.as_nanos() as u64 => {
                let woken = from > now && edge.wakeup.wait_with(telemetry_rx.raw_fd(), Duration::from_nanos(from - now));
                if !woken {
                    polls += 1;
                    edge.wakeup.poll_with(telemetry_rx.raw_fd(), until);
                }
            }
            _ => {
                edge.wakeup.wait_with(telemetry_rx.raw_fd(), idle);
            }
        }
        wakeups += 1;
        telemetry_rx.wait(Duration::ZERO)?;
    }
    // Shutting down: a command already with the controller gets its real answer, or
    // `timed out ... expired unapplied` once it can no longer be applied (within
    // REPLY_TIMEOUT + REPLY_GRACE). None is told it was refused while it may still apply.
    while !(waiting.is_empty() && estop_groups.is_empty()) {
        settle(&edge, &reply_rx, &gains_rx, &mut waiting, &mut estop_groups, &mut follower)?;
        std::thread::sleep(Duration::from_millis(1));
    }
    // Never forwarded, so never applied.
    let closing = refused(RefusalCode::Unavailable, "the bridge is shutting down; the command was not forwarded and will not be applied");
    while let Ok(f) = rx.try_recv() {
        edge.answer(&f.query, Some(&f.command), &closing);
    }
    let estop = estop_command();
    let estops = std::mem::take(&mut *edge.estops.lock().expect("estops"));
    estops.iter().for_each(|q| edge.answer(q, Some(&estop), &closing));
    Ok(BridgeSummary { telemetry_published: published, wakeups, polls, stages: vec![wake.stage("bridge wake"), publish.stage("bridge publish")] })
}
