//! The station over EtherCAT, end to end: `apdl drive-sim` (two emulated CiA 402 drives,
//! the scanner's simulator behind them) on one end of a veth pair in a network namespace of
//! its own, the station's plant on the other end through ethercrab. Needs root (or
//! CAP_NET_ADMIN) to make the namespace: without it each test says so and passes nothing
//! off as tested.

mod kit;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::{Duration, Instant};

use kit::{HUNG, Proc, Station, angles, next, pair, telemetry, up_from_file};

/// What the station file says of the emulated drives (`AxisSpec::scanner`): their
/// identity, the pitch motor mounted the other way round, the encoders' zeros.
fn drive_section(interface: &str, pitch_product: u32) -> String {
    format!(
        "[actuator]\ndelay_periods = 1\n\n[drive]\nkind = \"ethercat\"\ninterface = \"{interface}\"\n\n\
         [[drive.axes]]\nposition = 0\nvendor_id = 0x0ad1\nproduct_code = 0x0402\ncounts_per_rev = 1048576\nzero_offset_counts = 123456\n\n\
         [[drive.axes]]\nposition = 1\nvendor_id = 0x0ad1\nproduct_code = {pitch_product:#x}\ncounts_per_rev = 1048576\ndirection = -1\nzero_offset_counts = -654321\n"
    )
}

/// A veth pair whose far end is in a namespace of its own, with `apdl drive-sim` on it.
struct Segment {
    namespace: String,
    /// The MainDevice's end.
    interface: String,
    /// The emulator's end, and what it is started with.
    far: String,
    options: Vec<String>,
    sim: Option<Proc>,
    log: PathBuf,
}

static SEGMENTS: AtomicU32 = AtomicU32::new(0);

/// One station and its emulator at a time on two cores: the tests of this file run in turn.
static ALONE: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn alone() -> std::sync::MutexGuard<'static, ()> {
    ALONE.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

fn ip(args: &[&str]) -> Result<(), String> {
    let out = Command::new("ip").args(args).output().map_err(|e| format!("ip: {e}"))?;
    if out.status.success() { Ok(()) } else { Err(format!("ip {}: {}", args.join(" "), String::from_utf8_lossy(&out.stderr).trim())) }
}

impl Segment {
    /// The segment, or why this machine cannot make one.
    fn new(dir: &Path, options: &[&str]) -> Result<Self, String> {
        let n = SEGMENTS.fetch_add(1, Ordering::Relaxed);
        let tag = format!("{}{n}", std::process::id() % 100_000);
        let (namespace, interface, far) = (format!("apdl-ec-{tag}"), format!("ecm{tag}"), format!("ecs{tag}"));
        ip(&["netns", "add", &namespace])?;
        let options = options.iter().map(|o| (*o).to_owned()).collect();
        let segment = Self { namespace, interface, far: far.clone(), options, sim: None, log: dir.join("drive-sim.log") };
        ip(&["link", "add", &segment.interface, "type", "veth", "peer", "name", &far])?;
        ip(&["link", "set", &far, "netns", &segment.namespace])?;
        ip(&["link", "set", &segment.interface, "up"])?;
        ip(&["netns", "exec", &segment.namespace, "ip", "link", "set", &far, "up"])?;
        let mut segment = segment;
        segment.start();
        Ok(segment)
    }

    /// The emulator started (again: a fresh mechanism, its drives in INIT).
    fn start(&mut self) {
        let log = std::fs::OpenOptions::new().create(true).append(true).open(&self.log).unwrap();
        let ready_before = self.log_text().matches("ready on").count();
        let child = Command::new("ip")
            .args(["netns", "exec", &self.namespace, env!("CARGO_BIN_EXE_apdl"), "drive-sim", "--interface", &self.far])
            .args(&self.options)
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .unwrap();
        let deadline = Instant::now() + HUNG;
        while self.log_text().matches("ready on").count() == ready_before {
            assert!(Instant::now() < deadline, "drive-sim did not start: {}", self.log_text());
            std::thread::sleep(Duration::from_millis(20));
        }
        self.sim = Some(Proc(child));
    }

    fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

impl Drop for Segment {
    fn drop(&mut self) {
        drop(self.sim.take());
        // The pair goes with the namespace.
        let _ = ip(&["netns", "del", &self.namespace]);
    }
}

/// The segment, or None (and why, on stderr) where namespaces cannot be made here.
fn segment(dir: &Path) -> Option<Segment> {
    segment_with(dir, &[])
}

fn segment_with(dir: &Path, options: &[&str]) -> Option<Segment> {
    match Segment::new(dir, options) {
        Ok(s) => Some(s),
        Err(why) => {
            eprintln!("SKIPPED: no network namespace and veth pair on this machine ({why}); nothing was tested over EtherCAT");
            None
        }
    }
}

fn apdl(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_apdl")).args(args).output().unwrap();
    (out.status.success(), format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr)))
}

#[test]
fn a_scan_lists_both_drives_with_their_identity_and_mapping() {
    let _alone = alone();
    let dir = kit::scratch("drive-scan");
    let Some(seg) = segment(&dir) else { return };
    let (ok, table) = apdl(&["drive", "scan", "--interface", &seg.interface]);
    println!("{table}");
    assert!(ok, "{table}");
    for expected in ["APDL-SIM azimuth", "APDL-SIM pitch", "vendor 0x00000ad1 product 0x00000402", "Pre-Operational", "CiA 402", "0x6040:00 16 bit (controlword)", "0x6071:00 16 bit (target torque)", "0x6064:00 32 bit (position actual)"] {
        assert!(table.contains(expected), "`{expected}` missing:\n{table}");
    }
    let (ok, json) = apdl(&["drive", "scan", "--interface", &seg.interface, "--json"]);
    assert!(ok, "{json}");
    let found: Vec<serde_json::Value> = json.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(found.len(), 2, "{json}");
    assert_eq!(found[1]["position"], 1);
    assert_eq!(found[1]["serial"], 1001);
    assert_eq!(found[0]["rated_torque_mnm"], 83333);
    // A scan enables nothing.
    assert!(!seg.log_text().contains("OperationEnabled"), "{}", seg.log_text());
    // A typo, and a segment with nothing on it.
    let (ok, out) = apdl(&["drive", "scan", "--interface", "nosuch0"]);
    assert!(!ok && out.contains("no network interface `nosuch0`"), "{out}");
    // A port that is down: every send fails, and the scan says so in time (it once spun).
    ip(&["link", "set", &seg.interface, "down"]).unwrap();
    let started = Instant::now();
    let (ok, out) = apdl(&["drive", "scan", "--interface", &seg.interface]);
    assert!(!ok && out.contains("nothing answered") && started.elapsed() < HUNG, "{out}");
    ip(&["link", "set", &seg.interface, "up"]).unwrap();
    // A station file's [drive] from the scan: what a commissioning engineer starts from.
    let (ok, text) = apdl(&["up", "--print-config", "--driver", "ethercat", "--interface", &seg.interface]);
    assert!(ok, "{text}");
    let file: toml::Value = toml::from_str(&text).unwrap_or_else(|e| panic!("{e}: {text}"));
    assert_eq!(file["drive"]["kind"].as_str(), Some("ethercat"), "{text}");
    assert_eq!(file["actuator"]["delay_periods"].as_integer(), Some(1), "{text}");
    let axes = file["drive"]["axes"].as_array().unwrap();
    assert_eq!((axes[0]["position"].as_integer(), axes[1]["position"].as_integer()), (Some(0), Some(1)), "{text}");
    assert_eq!(axes[1]["product_code"].as_integer(), Some(0x0402), "{text}");
    assert!(text.contains("product_code = 0x00000402"), "the identity in hex, as the scan writes it: {text}");
    let (ok, out) = apdl(&["up", "--driver", "ethercat"]);
    assert!(!ok && out.contains("--interface"), "{out}");
    // The plant process alone, its [drive] from a scan: it runs the bus (no controller, so
    // the drives stay disabled) and says how the bus did.
    let summary = dir.join("plant.json");
    let unit = kit::unit("drive-plant");
    let (ok, out) = apdl(&["plant", "--unit", &unit, "--driver", "ethercat", "--interface", &seg.interface, "--for", "1s", "--summary", summary.to_str().unwrap()]);
    assert!(ok, "{out}");
    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(&summary).unwrap()).unwrap();
    assert!(s["bus"]["cycles"].as_u64().is_some_and(|n| n > 100), "{s}");
    assert!(!seg.log_text().contains("OperationEnabled"), "no controller, yet a drive was enabled: {}", seg.log_text());
    let (ok, out) = apdl(&["plant", "--unit", &unit, "--driver", "ethercat", "--interface", "nosuch0", "--for", "1s"]);
    assert!(!ok && out.contains("no network interface `nosuch0`"), "{out}");
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn a_wrong_drive_is_refused_by_name_before_anything_is_enabled() {
    let _alone = alone();
    let dir = kit::scratch("drive-wrong");
    let Some(seg) = segment(&dir) else { return };
    let file = dir.join("station.toml");
    std::fs::write(&file, format!("unit = \"{}\"\n{}", kit::unit("drive-wrong"), drive_section(&seg.interface, 0x0999))).unwrap();
    let started = Instant::now();
    let (ok, out) = apdl(&["up", "--config", file.to_str().unwrap(), "--for", "5s", "--no-bridge"]);
    println!("{out}");
    assert!(!ok, "{out}");
    assert!(out.contains("the SubDevice at position 1 is `APDL-SIM pitch`") && out.contains("product 0x00000999") && out.contains("refused before anything was enabled"), "{out}");
    assert!(started.elapsed() < HUNG, "refused only after {:?}", started.elapsed());
    assert!(!seg.log_text().contains("OperationEnabled"), "a drive was enabled: {}", seg.log_text());
    let _ = std::fs::remove_dir_all(dir);
}

#[test]
fn drives_named_by_their_alias_are_found_by_it_and_a_wrong_alias_is_refused() {
    let _alone = alone();
    let dir = kit::scratch("drive-alias");
    // Aliases against the order of the positions: found by alias, not by place.
    let Some(seg) = segment_with(&dir, &["--alias", "azimuth:0x0a02", "--alias", "pitch:0x0a01"]) else { return };
    let (ok, table) = apdl(&["drive", "scan", "--interface", &seg.interface]);
    assert!(ok && table.contains("serial 1001 alias 0x0a01"), "{table}");
    // The scan's station file names them by alias (it survives re-cabling).
    let (ok, text) = apdl(&["up", "--print-config", "--driver", "ethercat", "--interface", &seg.interface]);
    let file: toml::Value = toml::from_str(&text).unwrap_or_else(|e| panic!("{e}: {text}"));
    let axes = file["drive"]["axes"].as_array().unwrap();
    assert!(ok && axes[0]["alias"].as_integer() == Some(0x0a02) && axes[1]["alias"].as_integer() == Some(0x0a01), "{text}");
    assert!(axes.iter().all(|a| a.get("position").is_none()) && text.contains("alias = 0x0a02"), "{text}");
    let by_alias = |azimuth: &str, pitch: &str| {
        drive_section(&seg.interface, 0x0402).replacen("position = 0", &format!("alias = {azimuth}"), 1).replacen("position = 1", &format!("alias = {pitch}"), 1)
    };
    let plant = |name: &str, section: &str| {
        let file = dir.join(format!("{name}.toml"));
        std::fs::write(&file, format!("unit = \"{}\"\n{section}", kit::unit(name))).unwrap();
        let summary = dir.join(format!("{name}.json"));
        let (ok, out) = apdl(&["plant", "--config", file.to_str().unwrap(), "--for", "1s", "--summary", summary.to_str().unwrap()]);
        (ok, out, std::fs::read(&summary).ok())
    };
    let (ok, out, summary) = plant("drive-alias", &by_alias("0x0a02", "0x0a01"));
    assert!(ok, "{out}");
    let s: serde_json::Value = serde_json::from_slice(&summary.unwrap()).unwrap();
    assert!(s["bus"]["cycles"].as_u64().is_some_and(|n| n > 100), "{s}");
    assert!(out.contains("azimuth `APDL-SIM azimuth`") && out.contains("pitch `APDL-SIM pitch`"), "{out}");
    // An alias nothing on the segment has is refused by name, before anything is enabled.
    let (ok, out, _) = plant("drive-alias-wrong", &by_alias("0x0a02", "0x0a07"));
    assert!(!ok && out.contains("drive.axes[1] (pitch): no SubDevice has alias 0x0a07 (`APDL-SIM azimuth` at 0 has alias 0x0a02, `APDL-SIM pitch` at 1 has alias 0x0a01): refused before anything was enabled"), "{out}");
    // The drive is the station file's: a --driver beside --config is refused, not ignored.
    let file = dir.join("drive-alias.toml");
    let (ok, out) = apdl(&["plant", "--config", file.to_str().unwrap(), "--driver", "ethercat", "--interface", &seg.interface]);
    assert!(!ok && out.contains("cannot be used with"), "{out}");
    // A position for one axis and an alias for the other that name the same drive.
    let twice = drive_section(&seg.interface, 0x0402).replacen("position = 1", "alias = 0x0a02", 1);
    let (ok, out, _) = plant("drive-alias-twice", &twice);
    assert!(!ok && out.contains("drive.axes[1] (pitch): alias 0x0a02 is the drive the azimuth has (position 0, `APDL-SIM azimuth`): each axis needs its own"), "{out}");
    // Both a position and an alias is a bad file.
    let both = drive_section(&seg.interface, 0x0402).replacen("position = 1", "position = 1\nalias = 0x0a02", 1);
    let (ok, out, _) = plant("drive-alias-both", &both);
    assert!(!ok && out.contains("drive.axes[1].alias: give position or alias, not both"), "{out}");
    assert!(!seg.log_text().contains("OperationEnabled"), "no controller, yet a drive was enabled: {}", seg.log_text());
    let _ = std::fs::remove_dir_all(dir);
}

/// Plant time from `from` until the angles stay within `band` of `goal` (over `window` s),
/// and whether the drive's torque timeout acted meanwhile (the machine stalled the controller).
fn settle(sub: &kit::Sub, from: f64, goal: [f64; 2], band: f64, window: f64) -> (f64, bool) {
    let mut last_outside = from;
    let mut stalled = false;
    loop {
        let t = next(sub);
        if t.t_s < from {
            continue;
        }
        stalled |= has(&t, "torque-timeout");
        let th = pair(&t.theta);
        if (th[0] - goal[0]).abs() > band || (th[1] - goal[1]).abs() > band {
            last_outside = t.t_s;
        }
        if t.t_s > from + window {
            return (last_outside - from, stalled);
        }
    }
}

/// Settling of the step from where the station rests to `goal`. A step during which the
/// machine stalled the controller into the drive's quick stop is the VM's, not the loop's:
/// the station steps back and it is measured again, up to three times. Also: whether the
/// last was stalled too.
fn settle_step(s: &Station, sub: &kit::Sub, goal: [f64; 2]) -> (f64, bool) {
    let start = pair(&next(sub).theta);
    for attempt in 1.. {
        let r = s.client.setpoint(&angles(goal[0], goal[1])).unwrap();
        assert!(r.accepted, "{}", r.error);
        let (settled, stalled) = settle(sub, next(sub).t_s, goal, 1e-4, 4.0);
        if !stalled || attempt == 3 {
            return (settled, stalled);
        }
        eprintln!("the torque timeout acted during step {attempt} (the machine stalled the controller): measured again");
        let r = s.client.setpoint(&angles(start[0], start[1])).unwrap();
        assert!(r.accepted, "{}", r.error);
        settle(sub, next(sub).t_s, start, 1e-4, 4.0);
    }
    unreachable!()
}

/// p99 of the pointing error while tracking a ship 2 km out at 6 m/s, after it converged.
fn track(s: &Station) -> (f64, f64) {
    // Counted with no telemetry subscriber unread: a full queue holds up the session.
    let before = kit::counts_now(s);
    let sub = telemetry(&s.client);
    let r = s.client.setpoint(&kit::target([1400.0, 1400.0, 20.0], [-6.0, 0.0, 0.0])).unwrap();
    assert!(r.accepted, "{}", r.error);
    let t0 = next(&sub).t_s;
    let mut errors = Vec::new();
    loop {
        let t = next(&sub);
        if t.t_s < t0 + 4.0 {
            continue;
        }
        let e = pair(&t.error);
        errors.push(e[0].abs().max(e[1].abs()));
        if t.t_s > t0 + 8.0 {
            break;
        }
    }
    drop(sub);
    errors.sort_by(f64::total_cmp);
    (errors[errors.len() * 99 / 100], kit::missed_since(s, before))
}

/// From the hold to (0.3, 0.6) rad and back on a ship: settling to 1e-4 rad and the p99
/// tracking error, over EtherCAT and with the simulator under the same one-period delay,
/// one after the other.
#[test]
fn a_station_over_ethercat_moves_settles_and_tracks_as_the_simulator_does() {
    let _alone = alone();
    let dir = kit::scratch("drive-station");
    let Some(seg) = segment(&dir) else { return };
    let goal = [0.3, 0.6];
    let mut results = Vec::new();
    for (name, sections) in [("ec", drive_section(&seg.interface, 0x0402)), ("ec-sim", "[actuator]\ndelay_periods = 1\n\n[simulation]\nencoder_counts = 1048576\n".to_owned())] {
        let (s, sdir) = up_from_file(&format!("drive-{name}"), "", &sections, "telemetry_hz = 1000.0");
        let before = kit::counts_now(&s);
        let sub = telemetry(&s.client);
        let (settled, stalled) = settle_step(&s, &sub, goal);
        drop(sub);
        let missed = kit::missed_since(&s, before);
        let (p99, track_missed) = track(&s);
        println!("{name}: settled to 1e-4 rad in {settled:.3} s ({:.1} % missed); ship p99 {p99:.2e} rad ({:.1} % missed)", missed * 100.0, track_missed * 100.0);
        // Stalled three times over, the machine starved the loop whatever the share missed.
        results.push((settled, p99, if stalled { 1.0 } else { missed.max(track_missed) }));
        // The drives' bus in status (the simulator has none).
        let bus = status(&s).bus;
        println!("{name}: bus {bus:?}");
        assert_eq!(bus.is_some_and(|b| b.exchanges > 1000 && b.round_trip_us > 0.0), name == "ec", "{bus:?}");
        if let (Some(before), true) = (bus, name == "ec") {
            let (ok, text) = apdl(&["status", "--unit", s.client.unit(), "--endpoint", &s.endpoint]);
            // The exchanges counted on: at least as many as status said a moment before.
            let exchanges: u64 = text
                .split("drives' bus (since the plant started): ")
                .nth(1)
                .and_then(|rest| rest.split(' ').next()?.parse().ok())
                .unwrap_or_else(|| panic!("no bus line in: {text}"));
            assert!(ok && exchanges >= before.exchanges && text.contains("latest good round trip"), "{text}");
        }
        drop(s);
        let _ = std::fs::remove_dir_all(sdir);
    }
    let log = seg.log_text();
    println!("drive-sim: {} state changes; {} faults", log.lines().filter(|l| l.contains("->")).count(), log.lines().filter(|l| l.contains("Fault")).count());
    // Stopped by the station, the drives were disabled and left OP: no watchdog fault.
    assert!(!log.contains("Fault"), "{log}");
    let [(ec_settle, ec_p99, ec_missed), (sim_settle, sim_p99, sim_missed)] = results[..] else { unreachable!() };
    if ec_missed.max(sim_missed) > kit::STARVED {
        // The emulator starves too (its answers come late, exchanges are given up and the
        // controller acts on older states): a real drive does not. Held: the ship followed.
        eprintln!("the machine starved the loop: only the starved bounds are held");
        assert!(ec_p99 < 0.05 && sim_p99 < 0.05, "p99: EtherCAT {ec_p99}, simulator {sim_p99} rad");
    } else {
        assert!(ec_settle < 3.9 && sim_settle < 3.9, "did not settle: EtherCAT {ec_settle} s, simulator {sim_settle} s");
        // The same settling within 0.2 s, and the same precision within a count or two of
        // the torque's and the encoder's quantisation.
        assert!((ec_settle - sim_settle).abs() < 0.2, "settling: EtherCAT {ec_settle} s, simulator {sim_settle} s");
        assert!(ec_p99 < 3.0 * sim_p99.max(2e-5), "p99: EtherCAT {ec_p99}, simulator {sim_p99} rad");
    }
    let _ = std::fs::remove_dir_all(dir);
}

/// The station's next status.
fn status(s: &Station) -> apdl_api::v1::Status {
    use apdl_api::Message;
    use zenoh::Wait;
    let sub = s.client.session().declare_subscriber(apdl_api::keys::status(s.client.unit())).wait().unwrap();
    let sample = sub.recv_timeout(HUNG).unwrap().expect("status");
    apdl_api::v1::Status::decode(sample.payload().to_bytes().as_ref()).unwrap()
}

fn has(t: &apdl_api::v1::Telemetry, fault: &str) -> bool {
    t.faults.iter().any(|f| f == fault)
}

const ESTOP: i32 = apdl_api::v1::Mode::Estop as i32;

/// The pitch drive faults (0x2310 injected in the emulator) while the azimuth moves:
/// `drive-fault`, and the code in words in status; the station stops, the azimuth brakes
/// to rest and is held there; `mode run` resets the drive and the station goes on.
#[test]
fn a_drive_fault_stops_the_other_axis_and_says_why() {
    let _alone = alone();
    let dir = kit::scratch("drive-fault");
    let Some(seg) = segment_with(&dir, &["--fault", "pitch:0x2310", "--fault-after", "3"]) else { return };
    let (s, sdir) = up_from_file("drive-fault", "", &drive_section(&seg.interface, 0x0402), "telemetry_hz = 1000.0");
    let counted = kit::counts_now(&s);
    let sub = telemetry(&s.client);
    // A move of about 1.9 s, begun 1.9 s after the drives enabled: under way at the fault.
    // Judged on a fresh sample (a starved reader's queue holds old ones).
    while {
        let t = next(&sub);
        t.t_s < 1.9 || t.loop_time_ns + 5_000_000 < apdl_runtime::monotonic_ns()
    } {}
    let r = s.client.setpoint(&angles(1.2, 0.6)).unwrap();
    assert!(r.accepted, "{}", r.error);
    let at_fault = loop {
        let t = next(&sub);
        if has(&t, "drive-fault") {
            break t;
        }
        assert!(t.t_s < 10.0, "no drive fault by t = {} s: {}", t.t_s, seg.log_text());
    };
    let rate = pair(&at_fault.theta_dot)[0];
    println!("the fault at t = {:.3} s, the azimuth at {:.4} rad moving at {rate:.3} rad/s", at_fault.t_s, pair(&at_fault.theta)[0]);
    assert!(rate.abs() > 0.05, "the azimuth was not moving at the fault ({rate} rad/s): nothing was stopped");
    assert_eq!(at_fault.mode, ESTOP, "the station did not stop in the cycle the fault came: {at_fault:?}");
    // Braked to rest within the stop's time, then held.
    let (mut rest_at, mut held) = (None, Vec::new());
    loop {
        let t = next(&sub);
        assert_eq!(t.mode, ESTOP, "{t:?}");
        let (az, w) = (pair(&t.theta)[0], pair(&t.theta_dot)[0]);
        if rest_at.is_none() && w.abs() < 0.01 {
            rest_at = Some(t.t_s);
        }
        if t.t_s > at_fault.t_s + 1.5 {
            held.push(az);
        }
        if t.t_s > at_fault.t_s + 2.5 {
            break;
        }
    }
    drop(sub);
    let rest_at = rest_at.expect("the azimuth never came to rest");
    let (lo, hi) = held.iter().fold((f64::MAX, f64::MIN), |(lo, hi), &a| (lo.min(a), hi.max(a)));
    let missed = kit::missed_since(&s, counted);
    println!("at rest {:.3} s after the fault; held within {:.2e} rad over the last second ({:.1} % of the deadlines missed)", rest_at - at_fault.t_s, hi - lo, missed * 100.0);
    assert!(rest_at - at_fault.t_s < 1.0, "the azimuth took {} s to stop", rest_at - at_fault.t_s);
    // A starved machine starves the emulator's mechanism too (it catches up in bursts).
    let hold_bound = if missed > kit::STARVED { 5e-2 } else { 5e-3 };
    assert!(hi - lo < hold_bound, "the azimuth was not held: it moved {} rad", hi - lo);
    let st = status(&s);
    assert!(st.drive_faults.contains("pitch drive fault 0x2310 (overcurrent)") && st.faults.iter().any(|f| f == "drive-fault"), "{st:?}");
    let (ok, text) = apdl(&["status", "--unit", s.client.unit(), "--endpoint", &s.endpoint]);
    assert!(ok && text.contains("drives: pitch drive fault 0x2310 (overcurrent)"), "{text}");
    // RUN: the drive's fault reset, on to the goal.
    let r = s.client.mode(apdl_api::v1::Mode::Run).unwrap();
    assert!(r.accepted, "{}", r.error);
    let sub = telemetry(&s.client);
    let deadline = Instant::now() + HUNG;
    let (mut run_at, mut runs) = (Instant::now(), 1);
    loop {
        let t = next(&sub);
        // A starved machine may lose the bus again (the station stops, and says why): RUN again.
        if t.mode == ESTOP && run_at.elapsed() > Duration::from_secs(2) && runs < 4 {
            eprintln!("stopped again after RUN ({:?}): RUN again", t.faults);
            assert!(s.client.mode(apdl_api::v1::Mode::Run).unwrap().accepted);
            (run_at, runs) = (Instant::now(), runs + 1);
        }
        if t.mode == apdl_api::v1::Mode::Run as i32 && !has(&t, "drive-fault") && !has(&t, "brake") && (pair(&t.theta)[0] - 1.2).abs() < 1e-3 {
            break;
        }
        if Instant::now() > deadline {
            let log = seg.log_text();
            let tail: Vec<&str> = log.lines().rev().take(20).collect();
            panic!("the station did not go on after RUN: {t:?}\n{:?}\ndrive-sim, newest first: {tail:#?}", status(&s));
        }
    }
    assert!(seg.log_text().contains("pitch: Fault -> SwitchOnDisabled"), "{}", seg.log_text());
    drop(s);
    let _ = std::fs::remove_dir_all(sdir);
    let _ = std::fs::remove_dir_all(dir);
}

/// The emulator killed while the station holds: `drive-lost` within five cycles of the
/// last good exchange, the station stopped once the drives' watchdog has stopped them;
/// the emulator started again (a fresh mechanism, its drives in INIT): the drives are
/// found and configured again, and the station holds where the mechanism is, the torque
/// without a step over 10 N m.
#[test]
fn a_lost_bus_is_told_within_five_cycles_and_the_station_holds_again_when_it_is_back() {
    let _alone = alone();
    let dir = kit::scratch("drive-lost");
    let Some(mut seg) = segment(&dir) else { return };
    let (s, sdir) = up_from_file("drive-lost", "", &drive_section(&seg.interface, 0x0402), "telemetry_hz = 1000.0");
    let counted = kit::counts_now(&s);
    std::thread::sleep(Duration::from_millis(1500));
    // A starved machine runs fewer exchanges than periods (a wake-up late by a period skips
    // one): the loss is then told in four exchanges, more periods.
    let missed = kit::missed_since(&s, counted);
    let sub = telemetry(&s.client);
    let mut samples = vec![next(&sub)];
    while samples.last().unwrap().loop_time_ns + 5_000_000 < apdl_runtime::monotonic_ns() {
        samples = vec![next(&sub)];
    }
    // The loop's cycle when the emulator was dead (its samples carry the same monotonic
    // clock), and the cycle that says drive-lost.
    let signalled_ns = apdl_runtime::monotonic_ns();
    drop(seg.sim.take());
    let killed_ns = apdl_runtime::monotonic_ns();
    let until = Instant::now() + Duration::from_secs(1);
    while Instant::now() < until {
        samples.push(next(&sub));
    }
    let before = samples.iter().rev().find(|t| t.loop_time_ns <= killed_ns).map_or(samples[0].loop_seq, |t| t.loop_seq);
    let lost = samples.iter().find(|t| t.loop_seq > before && t.loop_time_ns > killed_ns && has(t, "drive-lost")).expect("no drive-lost");
    let cycles = lost.loop_seq - before;
    let signalled = samples.iter().rev().find(|t| t.loop_time_ns <= signalled_ns).map_or(before, |t| t.loop_seq);
    println!(
        "drive-lost {cycles} cycles after the emulator was dead ({} after SIGKILL was sent; {:.1} % of the deadlines missed before)",
        lost.loop_seq - signalled,
        missed * 100.0
    );
    // Starved before the kill, or through it (a stall while the emulator died).
    let missed = missed.max(kit::missed_since(&s, counted));
    if missed > kit::STARVED {
        eprintln!("the machine starved the loop: only the starved bound (the drives' watchdog) is held");
        assert!(cycles < 100, "drive-lost only {cycles} cycles after the emulator was killed");
    } else {
        assert!(cycles <= 5, "drive-lost only {cycles} cycles after the emulator was killed");
    }
    assert!(samples.iter().any(|t| t.mode == ESTOP && has(t, "drive-lost")), "the station did not stop");
    // Back: found, configured, enabled, holding.
    let restarted = Instant::now();
    seg.start();
    let mut prev: Option<apdl_api::v1::Telemetry> = None;
    let (mut holding_after, mut worst_step, mut worst_at, mut enabled) = (None, 0.0f64, 0, Vec::new());
    loop {
        let t = next(&sub);
        // Enabled: a torque computed (a disabled drive's answer is none, exactly zero).
        let live = prev.as_ref().is_some_and(|p| t.t_s > p.t_s) && pair(&t.torque_nm) != [0.0, 0.0] && !has(&t, "brake") && !has(&t, "stale-state");
        if live {
            let p = prev.as_ref().unwrap();
            // From the disabled drive's zero to the first torque too: the brake's hand-over.
            {
                let step = (pair(&t.torque_nm)[0] - pair(&p.torque_nm)[0]).abs().max((pair(&t.torque_nm)[1] - pair(&p.torque_nm)[1]).abs());
                if step > worst_step {
                    (worst_step, worst_at) = (step, enabled.len());
                }
            }
            enabled.push(t.clone());
            if holding_after.is_none() && pair(&t.theta_dot)[0].abs().max(pair(&t.theta_dot)[1].abs()) < 0.01 {
                holding_after = Some(restarted.elapsed());
            }
        }
        if enabled.len() > 1500 {
            break;
        }
        assert!(restarted.elapsed() < HUNG, "the station did not hold again: {t:?}\n{}", seg.log_text());
        prev = Some(t);
    }
    drop(sub);
    let holding_after = holding_after.unwrap();
    let first = &enabled[0];
    let last = enabled.last().unwrap();
    let drift = (pair(&last.theta)[0] - pair(&first.theta)[0]).abs().max((pair(&last.theta)[1] - pair(&first.theta)[1]).abs());
    let missed = kit::missed_since(&s, counted);
    if std::env::var_os("APDL_TEST_DUMP").is_some() {
        for t in &enabled[..40] {
            println!("{} {:.4} {:?} {:?} {:?} {:?}", t.loop_seq, t.t_s, pair(&t.theta), pair(&t.theta_dot), pair(&t.torque_nm), t.faults);
        }
    }
    println!(
        "holding again {holding_after:.2?} after the emulator restarted; largest torque step {worst_step:.2} N m ({worst_at} samples after the drives were enabled, to {:?}); moved {drift:.2e} rad over 1.5 s; {:.1} % of the deadlines missed since the start",
        pair(&enabled[worst_at].torque_nm),
        missed * 100.0
    );
    assert_eq!(last.mode, ESTOP, "{last:?}");
    if missed > kit::STARVED {
        // Torque timeouts (the drives' quick stop, then the loop again) step the torque.
        eprintln!("the machine starved the loop: only the starved bound is held");
        assert!(drift < 0.05, "the station did not hold where the mechanism was: it moved {drift} rad");
    } else {
        assert!(worst_step < 10.0, "a torque step of {worst_step} N m");
        assert!(drift < 5e-3, "the station did not hold where the mechanism was: it moved {drift} rad");
    }
    // The operator lets it run again: the latch clears (a starved machine's own silences of
    // the bus may still show, briefly).
    assert!(s.client.mode(apdl_api::v1::Mode::Run).unwrap().accepted);
    let st = status(&s);
    assert!(st.mode == apdl_api::v1::Mode::Run as i32 && !st.faults.iter().any(|f| f == "estop"), "{st:?}");
    drop(s);
    let _ = std::fs::remove_dir_all(sdir);
    let _ = std::fs::remove_dir_all(dir);
}

/// Counts this thread's allocations while armed (the bus cycle's test below).
struct Counting;

thread_local! {
    static ARMED: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
    static ALLOCATIONS: std::cell::Cell<usize> = const { std::cell::Cell::new(0) };
}

fn note_allocation() {
    let _ = ARMED.try_with(|a| {
        if a.get() {
            let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
            // APDL_ALLOC_TRACE=1 prints where the first ones come from (disarmed meanwhile:
            // reading the variable allocates too).
            if ALLOCATIONS.with(std::cell::Cell::get) < 4 {
                a.set(false);
                if std::env::var_os("APDL_ALLOC_TRACE").is_some() {
                    eprintln!("{}", std::backtrace::Backtrace::force_capture());
                }
                a.set(true);
            }
        }
    });
}

#[allow(unsafe_code)]
unsafe impl std::alloc::GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: std::alloc::Layout) -> *mut u8 {
        note_allocation();
        unsafe { std::alloc::System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: std::alloc::Layout) {
        unsafe { std::alloc::System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: std::alloc::Layout, new_size: usize) -> *mut u8 {
        note_allocation();
        unsafe { std::alloc::System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// The plant's side of the hard loop over EtherCAT allocates nothing: the driver itself in
/// this thread (ethercrab's frames, the raw socket, the exchange's deadline timer), the
/// drives enabled and held, with silent cycles (the emulator stopped for a few ms: frames
/// given up at their deadline, late replies skipped) among the armed ones.
#[test]
fn the_bus_cycle_allocates_nothing_even_when_frames_are_lost() {
    use apdl_core::drive::{AxisDrive, DriveConfig, DriveKind};
    use apdl_plant::PlantDriver;
    let _alone = alone();
    let dir = kit::scratch("drive-alloc");
    let Some(seg) = segment(&dir) else { return };
    let axis = |position, product_code, direction, zero_offset_counts| AxisDrive { position: Some(position), vendor_id: 0x0ad1, product_code, direction, zero_offset_counts, ..AxisDrive::default() };
    let config = DriveConfig { kind: DriveKind::Ethercat, interface: seg.interface.clone(), pdu_timeout_ms: 0.0, axes: vec![axis(0, 0x0402, 1.0, 123_456), axis(1, 0x0402, -1.0, -654_321)] };
    let limits = apdl_core::station::Limits::default().torque_nm;
    let mut d = apdl_ethercat::EthercatDriver::open(&config, limits, 1000.0).unwrap();
    d.start();
    d.reset_faults();
    d.release();
    let hold = d.read().theta_rad;
    let period = Duration::from_millis(1);
    let (warm_up, armed_cycles) = (1000u32, 5000u32);
    // The emulator stopped three times among the armed cycles, from another thread.
    let sim = seg.sim.as_ref().unwrap().0.id().to_string();
    let stopper = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(u64::from(warm_up) + 1000));
        for _ in 0..3 {
            let _ = Command::new("kill").args(["-STOP", &sim]).status();
            std::thread::sleep(Duration::from_millis(3));
            let _ = Command::new("kill").args(["-CONT", &sim]).status();
            std::thread::sleep(Duration::from_millis(800));
        }
    });
    let start = Instant::now();
    let (mut timeouts_before, mut enabled) = (0, false);
    // Allocations in cycles without a re-initialisation (a loss the drives did not ride
    // out: a new discovery, with the drives disabled, which allocates), and those cycles.
    let (mut allocations, mut reinit_cycles) = (0, 0);
    let mut k = 0u64;
    for cycle in 0..warm_up + armed_cycles {
        if cycle == warm_up {
            enabled = d.faults() & apdl_core::faults::BRAKE == 0;
            timeouts_before = d.bus().unwrap().timeouts;
            ARMED.with(|a| a.set(true));
        }
        // A late wake-up skips the periods it missed, as the plant's loop does.
        k = k.max((start.elapsed().as_nanos() / period.as_nanos()) as u64);
        let end = start + Duration::from_nanos(1_000_000 * (k + 1));
        let (before, reinits) = (ALLOCATIONS.with(std::cell::Cell::get), d.bus().unwrap().reinits);
        // A stiff hold where the axes were (the pitch's weight sags it a few mrad).
        let m = d.read();
        let torque = (hold - m.theta_rad) * 2000.0 - m.theta_dot_rad_s * 100.0;
        d.period_ends_at(apdl_runtime::monotonic_ns() + end.saturating_duration_since(Instant::now()).as_nanos() as u64);
        d.write(&torque, (k + 1) as f64 * 1e-3);
        let _ = (d.faults(), d.lost(), d.ready(), d.error_codes(), d.bus());
        if d.bus().unwrap().reinits == reinits {
            allocations += ALLOCATIONS.with(std::cell::Cell::get) - before;
        } else if cycle >= warm_up {
            reinit_cycles += 1;
        }
        k += 1;
        std::thread::sleep(end.saturating_duration_since(Instant::now()));
    }
    ARMED.with(|a| a.set(false));
    stopper.join().unwrap();
    let bus = d.bus().unwrap();
    println!(
        "{armed_cycles} armed bus cycles: {allocations} allocations ({reinit_cycles} cycles re-initialised the drives after a loss, not counted); {} exchanges given up at their deadline, {} late or bad frames skipped, {} losses",
        bus.timeouts - timeouts_before,
        bus.bad_frames,
        bus.losses
    );
    assert!(enabled, "the drives were not enabled after the warm-up: {}", d.describe());
    assert_eq!(allocations, 0, "the bus cycle allocated (APDL_ALLOC_TRACE=1 shows where)");
    assert!(bus.timeouts > timeouts_before, "no exchange was given up: the test did not reach the timeout path");
    d.stop().unwrap();
}
