//! Ships from the port's AIS feed, end to end: a feed replayed over UDP into `apdl ais`, a
//! station with a surveyed position, `apdl ships`, `apdl target --mmsi`, the ship's
//! silence and its return. The feeds are tests/data/ais/*.nmea (make_feeds.py, pyais's
//! encoder).

mod kit;

use std::net::UdpSocket;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use apdl_api::{Message, keys, v1};
use kit::{HUNG, Proc, STARVED, Station, counts_now, free_port, missed_since, up_from_file};
use zenoh::Wait;

const POSITION: &str = "position = { latitude_deg = 53.54, longitude_deg = 9.97, height_m = 12.0 }";
/// Silence is quick here: stale 3 s past the interval, held after 20 s.
const SHIPS: &str = "[ships]\naim_height_m = 30.0\nstale_margin_s = 3.0\nhold_after_s = 20.0\n";
const NORDIC: u32 = 211_234_560;

/// The flood's 20 000 datagrams a second and the pointing error measured while following
/// do not share two cores: the tests of this file run one at a time.
static ALONE: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn alone() -> std::sync::MutexGuard<'static, ()> {
    ALONE.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn feed(name: &str) -> Vec<String> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/ais").join(name);
    // The noise feed holds binary noise: read as bytes.
    String::from_utf8_lossy(&std::fs::read(path).unwrap()).lines().map(str::to_owned).collect()
}

fn tag_time(line: &str) -> f64 {
    let tag = line.strip_prefix('\\').and_then(|r| r.split('\\').next()).expect("a tag block");
    tag.split(['*', ',']).find_map(|f| f.strip_prefix("c:")).unwrap().parse().unwrap()
}

/// Sends `lines` to `port` in their own time (tag blocks), one datagram per line, as a
/// receiver does.
fn send_paced(port: u16, lines: &[String]) {
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let start = Instant::now();
    let t0 = tag_time(&lines[0]);
    for line in lines {
        let due = start + Duration::from_secs_f64(tag_time(line) - t0);
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        socket.send_to(format!("{line}\r\n").as_bytes(), ("127.0.0.1", port)).unwrap();
    }
}

fn ais_node(port: u16, s: &Station, log: &Path) -> Proc {
    let udp = format!("127.0.0.1:{port}");
    let err = std::fs::File::create(log).unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_apdl"))
        .args(["ais", "--udp", &udp, "--endpoint", &s.endpoint, "--report-every", "1s"])
        .stdout(Stdio::null())
        .stderr(err)
        .spawn()
        .unwrap();
    // Datagrams sent before it listens are lost, as they would be on a real port.
    let deadline = Instant::now() + HUNG;
    while !std::fs::read_to_string(log).unwrap_or_default().contains("ready: udp") {
        assert!(Instant::now() < deadline, "apdl ais did not start listening");
        std::thread::sleep(Duration::from_millis(20));
    }
    Proc(child)
}

fn cli(s: &Station, args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_apdl")).args(args).args(["--unit", &s.unit, "--endpoint", &s.endpoint]).output().unwrap();
    (out.status.success(), format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr)))
}

fn station(name: &str) -> (Station, PathBuf) {
    up_from_file(name, POSITION, SHIPS, "telemetry_hz = 1000.0")
}

/// The next status the bridge publishes.
fn status(sub: &kit::Sub) -> v1::Status {
    loop {
        let s = sub.recv_timeout(HUNG).unwrap().expect("status");
        // The queue may hold older ones: the newest is what counts.
        if sub.is_empty() {
            return v1::Status::decode(s.payload().to_bytes().as_ref()).unwrap();
        }
    }
}

/// Waits until `what` holds of a status, up to `within`; the status and when it held.
fn until(sub: &kit::Sub, within: Duration, what: impl Fn(&v1::Status) -> bool) -> (v1::Status, Instant) {
    let deadline = Instant::now() + within;
    loop {
        let s = status(sub);
        if what(&s) {
            return (s, Instant::now());
        }
        assert!(Instant::now() < deadline, "not within {within:?}: {s:?}");
    }
}

fn percentile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

#[test]
fn a_ship_from_the_feed_is_listed_followed_let_go_when_silent_and_followed_again() {
    let _alone = alone();
    let (s, dir) = station("ais-follow");
    let port = free_port();
    let log = dir.join("ais.log");
    let _node = ais_node(port, &s, &log);
    let harbour = feed("harbour.nmea");
    let sender = std::thread::spawn(move || send_paced(port, &harbour));
    let c = &s.client;
    let status_sub = c.session().declare_subscriber(keys::status(c.unit())).wait().unwrap();

    // `apdl ships`: every ship with a position, nearest first, the far one below the horizon.
    let deadline = Instant::now() + HUNG;
    let ships = loop {
        let ships = c.ships(0.0).unwrap();
        if ships.vessels.len() >= 5 {
            break ships;
        }
        assert!(Instant::now() < deadline, "{ships:?}\n{}", std::fs::read_to_string(&log).unwrap_or_default());
        std::thread::sleep(Duration::from_millis(200));
    };
    let ranges: Vec<f64> = ships.vessels.iter().map(|v| v.range_m).collect();
    assert!(ranges.windows(2).all(|w| w[0] <= w[1]), "{ranges:?}");
    let (ok, table) = cli(&s, &["ships"]);
    assert!(ok, "{table}");
    for name in ["NORDIC STAR", "ELBE PILOT", "CONTAINER QUEEN", "FAR AWAY", "211234560", "244000001"] {
        assert!(table.contains(name), "{name} missing:\n{table}");
    }
    let far = table.lines().find(|l| l.contains("FAR AWAY")).unwrap();
    assert!(far.contains("no: below the horizon"), "{far}");
    let (ok, json) = cli(&s, &["ships", "--json", "--within", "3km"]);
    assert!(ok, "{json}");
    let near: Vec<serde_json::Value> = json.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert!(near.iter().all(|v| v["range_m"].as_f64().unwrap() <= 3000.0) && near.len() == 3, "{json}");
    let nordic = near.iter().find(|v| v["mmsi"] == NORDIC).unwrap();
    // 2.0 km west and 1.5 km south of the station: compass 233 deg, the mechanism's -143.
    assert!((nordic["bearing_deg"].as_f64().unwrap() - 233.0).abs() < 1.5, "{nordic}");
    assert!((nordic["azimuth_rad"].as_f64().unwrap().to_degrees() + 143.0).abs() < 1.5, "{nordic}");
    assert_eq!(nordic["name"], "NORDIC STAR");

    // Follow it; measure the pointing error and every reference step while it reports.
    let (ok, reply) = cli(&s, &["target", "--mmsi", "211234560"]);
    assert!(ok, "{reply}");
    // Counted before the telemetry subscriber exists: an unread one holds up the session.
    let before = counts_now(&s);
    let telemetry = kit::telemetry(c);
    let limits = apdl_core::station::StationConfig::named("x").limits;
    let dt = 1e-3;
    let settle = Instant::now() + Duration::from_secs(4);
    let (mut errors, mut worst_step, mut worst_rate_step) = (Vec::new(), [0.0f64; 2], [0.0f64; 2]);
    let mut last: Option<v1::Telemetry> = None;
    let mut corrections = Vec::new();
    let mut reports_seen = 0;
    while !sender.is_finished() {
        let Some(t) = kit::next_within(&telemetry, Duration::from_millis(200)) else { continue };
        if Instant::now() > settle {
            let (e, theta) = (kit::pair(&t.error), kit::pair(&t.theta));
            errors.push((e[0] * theta[1].cos()).hypot(e[1]));
            if let Some(l) = last.as_ref().filter(|l| l.loop_seq + 1 == t.loop_seq) {
                let (r0, r1) = (kit::pair(&l.theta_ref), kit::pair(&t.theta_ref));
                let (v0, v1) = (kit::pair(&l.theta_dot_ref), kit::pair(&t.theta_dot_ref));
                for i in 0..2 {
                    worst_step[i] = worst_step[i].max((r1[i] - r0[i]).abs() / (limits.max_rate_rad_s[i] * dt));
                    worst_rate_step[i] = worst_rate_step[i].max((v1[i] - v0[i]).abs() / (limits.max_accel_rad_s2[i] * dt));
                }
            }
        }
        last = Some(t);
        while let Ok(Some(st)) = status_sub.try_recv() {
            let st = v1::Status::decode(st.payload().to_bytes().as_ref()).unwrap();
            if let Some(f) = st.following.filter(|f| f.ended.is_empty() && f.reports > reports_seen) {
                reports_seen = f.reports;
                corrections.push(f.last_correction_m);
            }
        }
    }
    sender.join().unwrap();
    let last_report = Instant::now();
    // Unread, its queue would fill and hold up the session's other subscribers.
    drop(telemetry);
    let missed = missed_since(&s, before);
    let (p50, p99, max) = (percentile(&mut errors, 0.5), percentile(&mut errors, 0.99), percentile(&mut errors, 1.0));
    println!(
        "following NORDIC STAR: {} samples, pointing error to the predicted aim point p50 {p50:.2e} p99 {p99:.2e} max {max:.2e} rad; {reports_seen} reports, corrections {corrections:.2?} m; largest reference step {:.3} x (rate limit x period), rate step {:.3} x (accel limit x period); {:.1} % of deadlines missed",
        errors.len(),
        worst_step[0].max(worst_step[1]),
        worst_rate_step[0].max(worst_rate_step[1]),
        missed * 100.0
    );
    assert!(errors.len() > 20_000, "{} samples", errors.len());
    if missed > STARVED {
        // A starved loop (CI: 11.7 % missed, the plant's torque watchdog firing every few
        // hundred ms) still follows the ship; its precision is the machine's, not the code's.
        eprintln!("the machine starved the loop ({:.1} % of deadlines missed): only the starved bound is held", missed * 100.0);
        assert!(p50 < 1e-4 && max < 0.1, "{:.1} % missed: p50 {p50}, max {max} rad", missed * 100.0);
    } else {
        assert!(p99 < 1e-4, "p99 {p99} rad");
    }
    assert!(reports_seen >= 6 && corrections.iter().any(|&c| c > 0.1), "{reports_seen} reports, {corrections:?}");
    assert!(worst_step.iter().chain(&worst_rate_step).all(|&w| w <= 1.0 + 1e-6), "{worst_step:?} {worst_rate_step:?}");

    // Silent: stale past its interval (10 s at 12 kn) plus the margin (3 s), held at 20 s.
    let (_, stale_at) = until(&status_sub, HUNG, |st| st.faults.iter().any(|f| f == "target-stale"));
    let (held, held_at) = until(&status_sub, HUNG, |st| st.following.as_ref().is_some_and(|f| f.ended.contains("target-stale")));
    let (stale_s, held_s) = ((stale_at - last_report).as_secs_f64(), (held_at - last_report).as_secs_f64());
    println!("silent: target-stale {stale_s:.1} s after the feed's last report, held {held_s:.1} s after it: {}", held.following.as_ref().unwrap().ended);
    // The feed's last NORDIC STAR report went out before the sender finished: up to its
    // last line of other ships (2 s) earlier.
    assert!((8.0..=15.5).contains(&stale_s), "stale after {stale_s} s");
    assert!((17.0..=22.5).contains(&held_s), "held after {held_s} s");
    let (held_mode, _) = until(&status_sub, Duration::from_secs(5), |st| st.mode == v1::Mode::Hold as i32);
    assert!(!held_mode.faults.iter().any(|f| f == "target-stale"), "{held_mode:?}");

    // The ship reports again: following it is accepted again.
    let resume = feed("resume.nmea");
    let sender = std::thread::spawn(move || send_paced(port, &resume));
    let deadline = Instant::now() + HUNG;
    loop {
        let (ok, reply) = cli(&s, &["target", "--mmsi", "211234560"]);
        if ok {
            break;
        }
        assert!(reply.contains("silent") && Instant::now() < deadline, "{reply}");
        std::thread::sleep(Duration::from_millis(300));
    }
    let (back, _) = until(&status_sub, HUNG, |st| st.following.as_ref().is_some_and(|f| f.ended.is_empty() && f.reports >= 2));
    assert_eq!(back.mode, v1::Mode::Run as i32, "{back:?}");
    let _ = sender.join();
    let (ok, listed) = cli(&s, &["ships", "--within", "3km"]);
    assert!(ok && listed.lines().any(|l| l.starts_with('*') && l.contains("NORDIC STAR")), "{listed}");
    drop(s);
    let _ = std::fs::remove_dir_all(dir);
}

/// A flood of 20 000 sentences a second, most of them noise, for three seconds: the node
/// counts what it skips and why, lists no ship that was not in the feed, and the station
/// goes on cycling.
#[test]
fn a_flood_of_noise_is_counted_and_lists_no_wrong_ship() {
    let _alone = alone();
    let (s, dir) = station("ais-flood");
    let port = free_port();
    let log = dir.join("ais.log");
    let mut node = ais_node(port, &s, &log);
    let good: Vec<String> = feed("harbour.nmea");
    let noise: Vec<String> = feed("noise.nmea").into_iter().filter(|l| !l.starts_with('#')).collect();
    let socket = UdpSocket::bind("127.0.0.1:0").unwrap();
    let (per_ms, seconds) = (20, 3);
    let mut rng = 0x2545_f491_4f6c_dd1du64;
    let mut next = || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        rng
    };
    let start = Instant::now();
    let mut sent = 0u64;
    for ms in 0..(seconds * 1000) {
        for _ in 0..per_ms {
            let r = next();
            let line = match r % 10 {
                0..=2 => good[(r >> 8) as usize % good.len()].clone(),
                3..=5 => noise[(r >> 8) as usize % noise.len()].clone(),
                // A good sentence with one byte changed: its checksum no longer holds.
                6..=7 => {
                    let mut b = good[(r >> 8) as usize % good.len()].clone().into_bytes();
                    let i = (r >> 24) as usize % b.len();
                    b[i] = b[i].wrapping_add(1 + (r >> 40) as u8 % 50);
                    String::from_utf8_lossy(&b).into_owned()
                }
                _ => (0..(r >> 8) % 90).map(|k| ((r >> (k % 50)) as u8 % 94 + 33) as char).collect(),
            };
            let _ = socket.send_to(line.as_bytes(), ("127.0.0.1", port));
            sent += 1;
        }
        let due = start + Duration::from_millis(ms as u64 + 1);
        if let Some(w) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(w);
        }
    }
    let rate = sent as f64 / start.elapsed().as_secs_f64();
    // The node works through what the flood left in its socket's buffer.
    let deadline = Instant::now() + HUNG;
    let mut ships = s.client.ships(0.0).unwrap();
    while ships.vessels.iter().filter(|v| v.vessel.is_some()).count() < 4 && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(50));
        ships = s.client.ships(0.0).unwrap();
    }
    let mut decoder = apdl_ais::decode::Decoder::new();
    let mut genuine = std::collections::BTreeSet::new();
    for l in &good {
        if let Some(r) = decoder.line(l) {
            genuine.insert(match r { apdl_ais::decode::Report::Position(p) => p.mmsi, apdl_ais::decode::Report::Static(s) => s.mmsi });
        }
    }
    let listed: std::collections::BTreeSet<u32> = ships.vessels.iter().filter_map(|v| v.vessel.as_ref()).map(|v| v.mmsi).collect();
    assert!(listed.is_subset(&genuine), "ships not in the feed were listed: {listed:?} vs {genuine:?}");
    assert!(listed.len() >= 4, "{listed:?}");
    // The station cycled through it.
    let before = status_now(&s).cycles;
    std::thread::sleep(Duration::from_millis(300));
    assert!(status_now(&s).cycles > before);
    assert!(node.0.try_wait().unwrap().is_none(), "apdl ais died: {}", std::fs::read_to_string(&log).unwrap_or_default());
    let status = std::mem::replace(&mut node, Proc(Command::new("true").spawn().unwrap())).sigterm();
    let text = std::fs::read_to_string(&log).unwrap();
    let last = text.lines().rev().find(|l| l.contains("stopped:")).unwrap_or_else(|| panic!("{text}"));
    println!("flood: {sent} datagrams at {rate:.0}/s; apdl ais {last}");
    assert!(status.success(), "{status:?}: {text}");
    for why in ["bad checksum", "not an AIS sentence", "shorter than its message type"] {
        assert!(last.contains(why), "no `{why}` in: {last}");
    }
    drop(s);
    let _ = std::fs::remove_dir_all(dir);
}

fn status_now(s: &Station) -> v1::Status {
    let sub = s.client.session().declare_subscriber(keys::status(s.client.unit())).wait().unwrap();
    status(&sub)
}

/// `apdl view` puts the station and its ships on Foxglove's map: GeoJSON of the ships,
/// LocationFix of the station, the topics the layout in deploy/foxglove colours.
#[test]
fn the_view_shows_the_ships_on_the_map() {
    let _alone = alone();
    let (s, dir) = station("ais-view");
    let port = free_port();
    let _node = ais_node(port, &s, &dir.join("ais.log"));
    send_paced(port, &feed("harbour.nmea")[..12]);
    let ws_port = free_port();
    let _view = Proc(
        Command::new(env!("CARGO_BIN_EXE_apdl"))
            .args(["view", "--unit", s.client.unit(), "--endpoint", &s.endpoint, "--port", &ws_port.to_string()])
            .stdout(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let mut ws = kit::foxglove(ws_port);
    let deadline = Instant::now() + HUNG;
    let map_topics = [apdl_console::view::MAP_SHIPS, apdl_console::view::MAP_STATION];
    let mut ids = std::collections::HashMap::new();
    let mut got = std::collections::HashMap::new();
    while got.len() < 2 {
        assert!(Instant::now() < deadline, "map topics: advertised {ids:?}, received {:?}", got.keys());
        match ws.read().unwrap() {
            tungstenite::Message::Text(text) => {
                let m: serde_json::Value = serde_json::from_str(&text).unwrap();
                if m["op"] == "advertise" {
                    for c in m["channels"].as_array().unwrap() {
                        let topic = c["topic"].as_str().unwrap();
                        if map_topics.contains(&topic) {
                            let id = c["id"].as_u64().unwrap();
                            ids.insert(id, (topic.to_owned(), c["schemaName"].as_str().unwrap().to_owned()));
                            let sub = serde_json::json!({ "op": "subscribe", "subscriptions": [{ "id": id, "channelId": id }] });
                            ws.send(tungstenite::Message::Text(sub.to_string().into())).unwrap();
                        }
                    }
                }
            }
            tungstenite::Message::Binary(b) => {
                let sub = u32::from_le_bytes(b[1..5].try_into().unwrap()) as u64;
                if let Some((topic, schema)) = ids.get(&sub) {
                    got.insert(topic.clone(), (schema.clone(), b[13..].to_vec()));
                }
            }
            _ => {}
        }
    }
    let (schema, bytes) = &got[apdl_console::view::MAP_SHIPS];
    assert_eq!(schema, "foxglove.GeoJSON");
    let geo = foxglove::schemas::GeoJson::decode(bytes.as_slice()).unwrap();
    let json: serde_json::Value = serde_json::from_str(&geo.geojson).unwrap();
    let names: Vec<&str> = json["features"].as_array().unwrap().iter().map(|f| f["properties"]["name"].as_str().unwrap()).collect();
    assert!(names.contains(&"NORDIC STAR"), "{names:?}");
    let (schema, bytes) = &got[apdl_console::view::MAP_STATION];
    assert_eq!(schema, "foxglove.LocationFix");
    let station = foxglove::schemas::LocationFix::decode(bytes.as_slice()).unwrap();
    assert!((station.latitude - 53.54).abs() < 1e-9 && (station.longitude - 9.97).abs() < 1e-9, "{station:?}");
    // A recording holds the ships beside the telemetry, and is not overwritten unasked.
    let mcap = dir.join("ships.mcap");
    let record = |extra: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_apdl"))
            .args(["record", "--unit", s.client.unit(), "--endpoint", &s.endpoint, "--for", "4s", "--out", mcap.to_str().unwrap()])
            .args(extra)
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .unwrap()
    };
    let mut recorder = record(&[]);
    // Once it listens (it makes the file right after its subscribers, which reach the
    // node's session a little later), the ships report again, until it ends.
    let deadline = Instant::now() + HUNG;
    while !mcap.exists() && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(50));
    }
    while recorder.try_wait().unwrap().is_none() && Instant::now() < deadline {
        send_paced(port, &feed("harbour.nmea")[8..12]);
        std::thread::sleep(Duration::from_millis(200));
    }
    let out = recorder.wait_with_output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let bytes = std::fs::read(&mcap).unwrap();
    let vessels: Vec<v1::Vessel> = mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(Result::unwrap)
        .filter(|m| m.channel.schema.as_ref().is_some_and(|s| s.name == "apdl.v1.Vessel"))
        .map(|m| {
            assert_eq!(keys::mmsi_of(&m.channel.topic), v1::Vessel::decode(&m.data[..]).ok().map(|v| v.mmsi));
            v1::Vessel::decode(&m.data[..]).unwrap()
        })
        .collect();
    assert!(vessels.iter().any(|v| v.name == "NORDIC STAR" || v.mmsi == NORDIC), "{vessels:?}");
    let again = record(&[]).wait_with_output().unwrap();
    assert!(!again.status.success() && String::from_utf8_lossy(&again.stderr).contains("--force"), "{}", String::from_utf8_lossy(&again.stderr));
    assert_eq!(std::fs::read(&mcap).unwrap(), bytes, "refused, yet the file changed");
    // The layout's map colours exactly the view's map topics.
    let layout: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../deploy/foxglove/apdl-station.json")).unwrap()).unwrap();
    let colored: Vec<&String> = layout["configById"]["map!ships"]["topicColors"].as_object().unwrap().keys().collect();
    for t in [apdl_console::view::MAP_SHIPS, apdl_console::view::MAP_STATION, apdl_console::view::MAP_FOLLOWED] {
        assert!(colored.iter().any(|c| *c == t), "{t} not in the layout's map: {colored:?}");
    }
    drop(s);
    let _ = std::fs::remove_dir_all(dir);
}
