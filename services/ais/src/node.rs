//! `apdl ais`: the site's AIS node. Reads the feed, keeps the vessel table, publishes each
//! ship on `apdl/ais/vessels/<mmsi>` as it reports, answers `get` with the table, and drops
//! ships not heard for a while.

use std::collections::{BTreeSet, HashMap};
use std::sync::{Arc, Mutex};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use apdl_api::{Message, keys};
use apdl_runtime::Shutdown;
use zenoh::Wait;

use crate::decode::{Counts, Decoder};
use crate::feed::{self, Event, Source};
use crate::table::VesselTable;

#[derive(Debug)]
pub struct NodeConfig {
    pub zenoh: zenoh::Config,
    pub source: Source,
    /// Ships not heard for this long leave the table, s.
    pub drop_after_s: f64,
    /// How often the counts go to standard error (None: only at the end).
    pub report_every: Option<Duration>,
}

#[derive(Debug, thiserror::Error)]
pub enum NodeError {
    #[error("{what}: {message}")]
    Zenoh { what: &'static str, message: String },
    #[error("reading the feed ({source_name})")]
    Feed { source_name: String, source: std::io::Error },
}

/// A ship is published at most this often; reports in between go out with the next.
const MIN_PUBLISH_INTERVAL_S: f64 = 0.1;
/// How often the loop drops old ships and flushes held-back publications.
const TICK: Duration = Duration::from_millis(100);

pub fn unix_now_s() -> f64 {
    SystemTime::now().duration_since(UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64())
}

/// The counts as a person reads them.
pub fn describe(c: &Counts, vessels: usize) -> String {
    let mut s = format!("{} lines, {} reports, {} vessels", c.lines, c.reports, vessels);
    if c.other_types > 0 {
        s.push_str(&format!(", {} not about ships", c.other_types));
    }
    if c.skipped_total() > 0 {
        let why: Vec<String> = c.skipped.iter().map(|(k, n)| format!("{k} {n}")).collect();
        s.push_str(&format!("; skipped: {}", why.join(", ")));
    }
    s
}

struct Shared {
    table: VesselTable,
    decoder: Decoder,
    published: HashMap<u32, f64>,
    held: BTreeSet<u32>,
}

fn publish(session: &zenoh::Session, s: &mut Shared, mmsi: u32, now: f64) {
    if let Some(v) = s.table.vessel(mmsi, now) {
        let _ = session.put(keys::vessel(&mmsi.to_string()), v.encode_to_vec()).wait();
        s.published.insert(mmsi, now);
        s.held.remove(&mmsi);
    }
}

/// Runs until `shutdown` (a file's end does not stop it: the table is still served).
pub fn run(config: &NodeConfig, shutdown: &Shutdown) -> Result<Counts, NodeError> {
    let zerr = |what: &'static str| move |e: zenoh::Error| NodeError::Zenoh { what, message: apdl_bridge::zenoh_message(&e) };
    let session = zenoh::open(config.zenoh.clone()).wait().map_err(zerr("opening the Zenoh session"))?;
    let shared = Arc::new(Mutex::new(Shared { table: VesselTable::default(), decoder: Decoder::new(), published: HashMap::new(), held: BTreeSet::new() }));
    let answer = Arc::clone(&shared);
    let _table = session
        .declare_queryable(keys::vessel("*"))
        .callback(move |q| {
            let now = unix_now_s();
            let vessels: Vec<_> = {
                let s = answer.lock().expect("table");
                s.table.vessels(now).collect()
            };
            for v in vessels {
                let key = keys::vessel(&v.mmsi.to_string());
                let wanted = zenoh::key_expr::KeyExpr::try_from(key.as_str()).is_ok_and(|k| q.key_expr().intersects(&k));
                if wanted {
                    let _ = q.reply(key, v.encode_to_vec()).wait();
                }
            }
        })
        .wait()
        .map_err(zerr("declaring the vessel table"))?;
    let source_name = config.source.to_string();
    let result = std::thread::scope(|scope| {
        // Drops old ships, sends held-back reports and the counts, whatever the feed does.
        scope.spawn(|| {
            let mut last_report = std::time::Instant::now();
            while !shutdown.requested() {
                std::thread::sleep(TICK);
                let mut s = shared.lock().expect("table");
                let now = unix_now_s();
                for m in s.table.expire(now, config.drop_after_s) {
                    s.published.remove(&m);
                    s.held.remove(&m);
                    // Subscribers see the ship leave.
                    let _ = session.delete(keys::vessel(&m.to_string())).wait();
                }
                for m in std::mem::take(&mut s.held) {
                    publish(&session, &mut s, m, now);
                }
                if config.report_every.is_some_and(|every| last_report.elapsed() >= every) {
                    eprintln!("apdl ais: {}", describe(&s.decoder.counts, s.table.len()));
                    last_report = std::time::Instant::now();
                }
            }
        });
        let read = feed::read(
            &config.source,
            || shutdown.requested(),
            |event| {
                let mut s = shared.lock().expect("table");
                match event {
                    Event::Line(line) => {
                        let now = unix_now_s();
                        if let Some(report) = s.decoder.line(line)
                            && let Some(mmsi) = s.table.apply(report, now)
                        {
                            if s.published.get(&mmsi).is_some_and(|&at| now - at < MIN_PUBLISH_INTERVAL_S) {
                                s.held.insert(mmsi);
                            } else {
                                publish(&session, &mut s, mmsi, now);
                            }
                        }
                    }
                    Event::Ready => eprintln!("apdl ais: ready: {}", config.source),
                    Event::Connected(a) => eprintln!("apdl ais: connected to {a}"),
                    Event::Lost(why) => eprintln!("apdl ais: {why}"),
                    Event::Ended => eprintln!("apdl ais: the file ended: {}; serving the table until stopped", describe(&s.decoder.counts, s.table.len())),
                }
            },
        );
        if read.is_err() {
            shutdown.request();
        }
        // A file has ended; a UDP or TCP feed returns only when asked to stop.
        while !shutdown.requested() {
            std::thread::sleep(TICK);
        }
        read
    });
    result.map_err(|source| NodeError::Feed { source_name, source })?;
    let s = shared.lock().expect("table");
    eprintln!("apdl ais: stopped: {}", describe(&s.decoder.counts, s.table.len()));
    Ok(s.decoder.counts.clone())
}
