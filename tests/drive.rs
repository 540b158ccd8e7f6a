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
    fn new(dir: &Path) -> Result<Self, String> {
        let n = SEGMENTS.fetch_add(1, Ordering::Relaxed);
        let tag = format!("{}{n}", std::process::id() % 100_000);
        let (namespace, interface, far) = (format!("apdl-ec-{tag}"), format!("ecm{tag}"), format!("ecs{tag}"));
        ip(&["netns", "add", &namespace])?;
        let segment = Self { namespace, interface, sim: None, log: dir.join("drive-sim.log") };
        ip(&["link", "add", &segment.interface, "type", "veth", "peer", "name", &far])?;
        ip(&["link", "set", &far, "netns", &segment.namespace])?;
        ip(&["link", "set", &segment.interface, "up"])?;
        ip(&["netns", "exec", &segment.namespace, "ip", "link", "set", &far, "up"])?;
        let mut segment = segment;
        segment.start(&far);
        Ok(segment)
    }

    fn start(&mut self, far: &str) {
        let log = std::fs::File::create(&self.log).unwrap();
        let child = Command::new("ip")
            .args(["netns", "exec", &self.namespace, env!("CARGO_BIN_EXE_apdl"), "drive-sim", "--interface", far])
            .stdout(Stdio::null())
            .stderr(log)
            .spawn()
            .unwrap();
        let deadline = Instant::now() + HUNG;
        while !self.log_text().contains("ready on") {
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
    match Segment::new(dir) {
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
    let (ok, out) = apdl(&["up", "--driver", "ethercat"]);
    assert!(!ok && out.contains("--interface"), "{out}");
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

/// Plant time from `from` until the angles stay within `band` of `goal` (over `window` s).
fn settle(sub: &kit::Sub, from: f64, goal: [f64; 2], band: f64, window: f64) -> f64 {
    let mut last_outside = from;
    loop {
        let t = next(sub);
        if t.t_s < from {
            continue;
        }
        let th = pair(&t.theta);
        if (th[0] - goal[0]).abs() > band || (th[1] - goal[1]).abs() > band {
            last_outside = t.t_s;
        }
        if t.t_s > from + window {
            return last_outside - from;
        }
    }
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
        let r = s.client.setpoint(&angles(goal[0], goal[1])).unwrap();
        assert!(r.accepted, "{}", r.error);
        let from = next(&sub).t_s;
        let settled = settle(&sub, from, goal, 1e-4, 4.0);
        drop(sub);
        let missed = kit::missed_since(&s, before);
        let (p99, track_missed) = track(&s);
        println!("{name}: settled to 1e-4 rad in {settled:.3} s ({:.1} % missed); ship p99 {p99:.2e} rad ({:.1} % missed)", missed * 100.0, track_missed * 100.0);
        results.push((settled, p99, missed.max(track_missed)));
        drop(s);
        let _ = std::fs::remove_dir_all(sdir);
    }
    let log = seg.log_text();
    println!("drive-sim: {} state changes; {} faults", log.lines().filter(|l| l.contains("->")).count(), log.lines().filter(|l| l.contains("Fault")).count());
    // Stopped by the station, the drives were disabled and left OP: no watchdog fault.
    assert!(!log.contains("Fault"), "{log}");
    let [(ec_settle, ec_p99, ec_missed), (sim_settle, sim_p99, sim_missed)] = results[..] else { unreachable!() };
    if ec_missed.max(sim_missed) > kit::STARVED {
        eprintln!("the machine starved the loop: only the starved bounds are held");
        assert!(ec_p99 < kit::STARVED_P99, "EtherCAT p99 {ec_p99}");
    } else {
        assert!(ec_settle < 3.9 && sim_settle < 3.9, "did not settle: EtherCAT {ec_settle} s, simulator {sim_settle} s");
        // The same settling within 0.2 s, and the same precision within a count or two of
        // the torque's and the encoder's quantisation.
        assert!((ec_settle - sim_settle).abs() < 0.2, "settling: EtherCAT {ec_settle} s, simulator {sim_settle} s");
        assert!(ec_p99 < 3.0 * sim_p99.max(2e-5), "p99: EtherCAT {ec_p99}, simulator {sim_p99} rad");
    }
    let _ = std::fs::remove_dir_all(dir);
}
