//! The station's command journal: every command the bridge answered, with who sent it (as
//! the client declared it), what it asked and what the station said. The newest are kept in
//! memory and served on `apdl/<unit>/journal`; with a journal file, each is also appended
//! there as a JSON line, for an audit that outlives the process.

use std::collections::VecDeque;
use std::io::Write;
use std::path::Path;

use apdl_api::{Message, v1};
use apdl_link::bridge_to_controller::{CommandKind, ControllerCommand, Mode};

/// Entries kept in memory.
pub const KEPT: usize = 1000;
/// Largest `Origin` attachment read, bytes.
const MAX_ORIGIN_BYTES: usize = 256;

#[derive(Debug)]
pub struct Journal {
    kept: VecDeque<v1::JournalEntry>,
    seq: u64,
    file: Option<std::fs::File>,
}

impl Journal {
    /// A journal appending to `file` (created if absent), or in memory only.
    pub fn open(file: Option<&Path>) -> std::io::Result<Self> {
        let file = file.map(|p| std::fs::OpenOptions::new().create(true).append(true).open(p)).transpose()?;
        Ok(Self { kept: VecDeque::with_capacity(KEPT), seq: 0, file })
    }

    /// Journals the answer `reply` to `command` (as [`describe`] or [`describe_payload`]
    /// tell it) on `key`, from `origin`.
    pub fn record(&mut self, key: &str, command: String, origin: &v1::Origin, reply: &v1::CommandReply) {
        self.seq += 1;
        let entry = v1::JournalEntry {
            seq: self.seq,
            time: humantime::format_rfc3339_millis(std::time::SystemTime::now()).to_string(),
            key: key.to_owned(),
            command,
            user: origin.user.clone(),
            session: origin.session.clone(),
            accepted: reply.accepted,
            refusal: reply.refusal,
            reply: if reply.accepted { reply.message.clone() } else { reply.error.clone() },
        };
        if let Some(f) = self.file.as_mut() {
            // An audit line that cannot be written must not stop the station; it says so once.
            // One write: one append to the page cache, never a line in pieces.
            let mut line = json_line(&entry);
            line.push('\n');
            if f.write_all(line.as_bytes()).is_err() {
                eprintln!("apdl bridge: the journal file cannot be written; journaling in memory only");
                self.file = None;
            }
        }
        if self.kept.len() == KEPT {
            self.kept.pop_front();
        }
        self.kept.push_back(entry);
    }

    /// The newest `last` entries (0: all kept), oldest first.
    pub fn last(&self, last: usize) -> v1::Journal {
        let n = if last == 0 { self.kept.len() } else { last.min(self.kept.len()) };
        v1::Journal { entries: self.kept.iter().skip(self.kept.len() - n).cloned().collect(), dropped: self.seq - self.kept.len() as u64 }
    }
}

/// Who a query says it comes from (its `Origin` attachment; empty if none or malformed).
pub fn origin_of(attachment: Option<&[u8]>) -> v1::Origin {
    attachment.filter(|a| a.len() <= MAX_ORIGIN_BYTES).and_then(|a| v1::Origin::decode(a).ok()).unwrap_or_default()
}

/// A command the edge refused, from its payload on `key` (which may not decode).
pub fn describe_payload(key: &str, payload: Option<&[u8]>) -> String {
    let Some(bytes) = payload.filter(|b| b.len() <= crate::checks::MAX_PAYLOAD_BYTES) else {
        return payload.map_or_else(|| "(no payload)".to_owned(), |b| format!("(a payload of {} bytes, not read)", b.len()));
    };
    let malformed = || format!("(malformed, {} bytes)", bytes.len());
    let angles = |a: &v1::Angles| format!("angles azimuth {:.6} rad, pitch {:.6} rad", a.azimuth_rad, a.pitch_rad);
    if key.ends_with("/cmd/setpoint") {
        let Ok(sp) = v1::Setpoint::decode(bytes) else { return malformed() };
        match sp.kind {
            Some(v1::setpoint::Kind::Angles(a)) => angles(&a),
            Some(v1::setpoint::Kind::Target(t)) => {
                format!("target at E {:.1} N {:.1} U {:.1} m, moving E {:.2} N {:.2} U {:.2} m/s", t.east_m, t.north_m, t.up_m, t.east_mps, t.north_mps, t.up_mps)
            }
            Some(v1::setpoint::Kind::Geo(g)) => format!(
                "ship at {:.6} N {:.6} E, {:.1} m, {:.1} kn course {:.1} deg",
                g.latitude_deg, g.longitude_deg, g.height_m, g.speed_over_ground_kn, g.course_over_ground_deg
            ),
            Some(v1::setpoint::Kind::Mmsi(m)) => match m.aim_height_m {
                Some(h) => format!("ship MMSI {} from the AIS feed, aim {h:.1} m above the waterline", m.mmsi),
                None => format!("ship MMSI {} from the AIS feed", m.mmsi),
            },
            None => "setpoint with neither angles nor target".to_owned(),
        }
    } else if key.ends_with("/cmd/mode") {
        v1::ModeRequest::decode(bytes).map_or_else(|_| malformed(), |m| format!("mode {}", v1::Mode::try_from(m.mode).map_or_else(|_| m.mode.to_string(), |v| v.as_str_name().trim_start_matches("MODE_").to_owned())))
    } else if key.ends_with("/cmd/gains") {
        v1::Gains::decode(bytes).map_or_else(|_| malformed(), |g| format!("gains {}", g.controller.as_ref().map_or("of no controller", controller_name)))
    } else {
        malformed()
    }
}

fn controller_name(c: &v1::gains::Controller) -> &'static str {
    match c {
        v1::gains::Controller::Rnfttsm(_) => "rnfttsm",
        v1::gains::Controller::Nfttsm(_) => "nfttsm",
        v1::gains::Controller::Sofntsm(_) => "sofntsm",
        v1::gains::Controller::Pd(_) => "pd",
    }
}

/// A command as a person reads it.
pub fn describe(c: &ControllerCommand) -> String {
    let [az, p] = c.angles_rad;
    let t = c.target;
    match c.kind {
        k if k == CommandKind::HoldAngles as u32 => format!("angles azimuth {az:.6} rad, pitch {p:.6} rad"),
        k if k == CommandKind::Target as u32 => {
            format!("target at E {:.1} N {:.1} U {:.1} m, moving E {:.2} N {:.2} U {:.2} m/s", t[0], t[1], t[2], t[3], t[4], t[5])
        }
        k if k == CommandKind::Gains as u32 => match c.gains.decode() {
            Ok(g) => format!("gains {}", g.kind()),
            Err(_) => "gains".to_owned(),
        },
        k if k == CommandKind::Mode as u32 => match c.mode {
            m if m == Mode::Run as u32 => "mode RUN".to_owned(),
            m if m == Mode::Hold as u32 => "mode HOLD".to_owned(),
            m if m == Mode::Estop as u32 => "mode ESTOP".to_owned(),
            m => format!("mode {m}"),
        },
        k => format!("command of kind {k}"),
    }
}

/// The name of an entry's refusal (`REFUSAL_UNSPECIFIED` when accepted).
pub fn refusal_name(e: &v1::JournalEntry) -> &'static str {
    v1::Refusal::try_from(e.refusal).map_or("REFUSAL_UNSPECIFIED", |r| r.as_str_name())
}

/// An entry as one JSON line, as the journal file and `apdl journal --json` write it.
pub fn json_line(e: &v1::JournalEntry) -> String {
    let refusal = refusal_name(e);
    serde_json::json!({
        "seq": e.seq, "time": e.time, "key": e.key, "command": e.command, "user": e.user, "session": e.session,
        "accepted": e.accepted, "refusal": refusal, "reply": e.reply,
    })
    .to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn reply(accepted: bool) -> v1::CommandReply {
        v1::CommandReply { accepted, error: if accepted { String::new() } else { "no".into() }, message: "ok".into(), ..Default::default() }
    }

    #[test]
    fn keeps_the_newest_and_counts_the_dropped() {
        let mut j = Journal::open(None).unwrap();
        let mode = ControllerCommand { kind: CommandKind::Mode as u32, mode: Mode::Hold as u32, ..Default::default() };
        for i in 0..(KEPT + 5) {
            j.record("apdl/u/cmd/mode", describe(&mode), &v1::Origin::default(), &reply(i % 2 == 0));
        }
        let all = j.last(0);
        assert_eq!((all.entries.len(), all.dropped), (KEPT, 5));
        assert_eq!(all.entries[0].seq, 6);
        let three = j.last(3);
        assert_eq!(three.entries.iter().map(|e| e.seq).collect::<Vec<_>>(), [KEPT as u64 + 3, KEPT as u64 + 4, KEPT as u64 + 5]);
        assert_eq!(three.entries[2].command, "mode HOLD");
    }

    #[test]
    fn a_file_gets_one_json_line_per_entry() {
        let path = std::env::temp_dir().join(format!("apdl-journal-test-{}.jsonl", std::process::id()));
        let _ = std::fs::remove_file(&path);
        let mut j = Journal::open(Some(&path)).unwrap();
        let who = v1::Origin { user: "operator".into(), session: "abc".into() };
        j.record("apdl/u/cmd/setpoint", describe_payload("apdl/u/cmd/setpoint", Some(&[0xff, 0xff])), &who, &v1::CommandReply { refusal: v1::Refusal::Malformed as i32, error: "malformed".into(), ..Default::default() });
        let text = std::fs::read_to_string(&path).unwrap();
        let _ = std::fs::remove_file(&path);
        let line: serde_json::Value = serde_json::from_str(text.trim()).unwrap();
        assert_eq!(line["user"], "operator");
        assert_eq!(line["refusal"], "REFUSAL_MALFORMED");
        assert_eq!(line["command"], "(malformed, 2 bytes)");
    }

    #[test]
    fn an_oversized_or_malformed_origin_is_nobody() {
        assert_eq!(origin_of(Some(&[0xff; 300])), v1::Origin::default());
        assert_eq!(origin_of(Some(&[0xff, 0xff])), v1::Origin::default());
        let o = v1::Origin { user: "u".into(), session: "s".into() };
        assert_eq!(origin_of(Some(&o.encode_to_vec())), o);
    }
}
