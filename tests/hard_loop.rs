//! The hard loop with the real processes and real iceoryx2 shared memory. Every test has
//! its own unit (so its own services), waits on events (no spinning) and asserts in plant
//! periods, never in wall-clock limits (only generous timeouts that mean "it hung").

mod kit;

use std::path::PathBuf;
use std::process::Command;
use std::time::{Duration, Instant};

use apdl_core::config::FixedTimeGains;
use apdl_core::config::Gains;
use apdl_link::bridge_to_controller::{CommandKind, ControllerCommand, GainsPayload, Mode};
use apdl_link::controller_to_bridge::Telemetry;
use apdl_link::plant_to_controller::PlantState;
use apdl_link::{Unit, faults, services};
use kit::{HUNG, Proc, scratch, stall, started_child, unit};

/// Reads samples until `pred` holds; panics if it does not within `HUNG`.
fn until<T: Copy + std::fmt::Debug + iceoryx2::prelude::ZeroCopySend>(
    rx: &services::Receiver<T>,
    what: &str,
    mut pred: impl FnMut(&T) -> bool,
) -> T {
    let deadline = Instant::now() + HUNG;
    loop {
        while let Some(s) = rx.try_next().unwrap() {
            if pred(&s) {
                return s;
            }
        }
        assert!(Instant::now() < deadline, "timed out waiting for {what}");
        rx.wait(Duration::from_millis(20)).unwrap();
    }
}

fn newest_seq(rx: &services::Receiver<PlantState>) -> u64 {
    let mut last = None;
    let deadline = Instant::now() + HUNG;
    while last.is_none() {
        last = rx.newest().unwrap().map(|s| s.seq);
        assert!(Instant::now() < deadline);
        if last.is_none() {
            rx.wait(Duration::from_millis(20)).unwrap();
        }
    }
    last.unwrap()
}

fn e1_columns(path: &PathBuf) -> Vec<(f64, f64, f64)> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().unwrap()).collect();
            (v[0], v[5], v[6])
        })
        .collect()
}

/// `apdl up --lockstep` is the simulation: the same e1 at every step, for each controller,
/// even when the machine deschedules the plant for many periods (here, three stops of
/// 20 ms: a lockstep plant's silence is no stale state).
#[test]
fn lockstep_loop_reproduces_the_offline_simulation() {
    let dir = scratch("lockstep");
    for controller in ["rnfttsm", "nfttsm", "sofntsm", "pd"] {
        let a = dir.join(format!("{controller}-up.csv"));
        let b = dir.join(format!("{controller}-sim.csv"));
        let u = unit(&format!("ls-{controller}"));
        let mut up = Command::new(env!("CARGO_BIN_EXE_apdl"))
            .args(["up", "--lockstep", "--scenario", "paper", "--initial", "1", "--for", "6s", "--torque-limit", "10000,10000", "--peak-torque", "10000,10000", "--paper-surface", "--controller", controller, "--unit", &u, "--record"])
            .arg(&a)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        let plant = started_child(up.id(), "plant");
        std::thread::sleep(Duration::from_millis(30));
        for _ in 0..3 {
            stall(plant, Duration::from_millis(20));
            std::thread::sleep(Duration::from_millis(10));
        }
        let stalled_while_running = matches!(up.try_wait(), Ok(None));
        let up = up.wait_with_output().unwrap();
        assert!(up.status.success(), "{}", String::from_utf8_lossy(&up.stderr));
        assert!(stalled_while_running, "{controller}: the run ended before the stalls did");
        let sim = Command::new(env!("CARGO_BIN_EXE_apdl"))
            .args(["simulate", "--scenario", "paper", "--initial", "1", "--for", "6s", "--controller", controller, "--record"])
            .arg(&b)
            .output()
            .unwrap();
        assert!(sim.status.success());
        let (ra, rb) = (e1_columns(&a), e1_columns(&b));
        assert_eq!(ra.len(), 6000, "{controller}: the recording has every step");
        assert_eq!(rb.len(), 6000);
        let mut worst: f64 = 0.0;
        for (x, y) in ra.iter().zip(&rb) {
            assert_eq!(x.0, y.0, "{controller}: same step times");
            worst = worst.max((x.1 - y.1).abs()).max((x.2 - y.2).abs());
        }
        assert!(worst <= 1e-9, "{controller}: e1 differs by {worst} rad");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// Killing the controller (SIGKILL) makes the plant's drive hold the mechanism within 5
/// periods (its quick stop: gravity compensation and damping), and engage the brake only
/// after `supervision.brake_after_s` (2 s) at rest: the pitch does not drop. A new
/// controller takes over without restarting the plant or cleaning up.
#[test]
fn plant_holds_the_mechanism_when_the_controller_dies_and_recovers() {
    let u = unit("kill-ctrl");
    let rate = ["--rate", "200", "--unit", &u];
    let plant = Proc::start(&[&["plant"][..], &rate].concat());
    let mut controller = Proc::start(&[&["controller"][..], &rate].concat());
    let node = services::node(&format!("obs-{}", u)).unwrap();
    let states = services::state_receiver(&node, &Unit::new(&u).unwrap()).unwrap();
    // Holding pitch 0.5 rad against gravity takes about -10.5 N m.
    let mut steady = 0;
    until(&states, "a controlled plant", |s| {
        steady = if s.faults == 0 && s.applied_torque_nm[1].abs() > 5.0 { steady + 1 } else { 0 };
        steady >= 20
    });
    let seen = newest_seq(&states);
    controller.sigkill();
    let timeout = until(&states, "the torque timeout", |s| s.faults & faults::TORQUE_TIMEOUT != 0);
    // The 5th silent period raises it; it is published with the next state. The newest
    // state we had seen may lag the plant by a period or two.
    assert!(timeout.seq <= seen + 5 + 3, "timeout at period {} after {seen}", timeout.seq);
    let pitch = timeout.theta_rad[1];
    let braked = until(&states, "the brake", |s| {
        assert!((s.theta_rad[1] - pitch).abs() < 0.05, "pitch dropped from {pitch} to {}", s.theta_rad[1]);
        s.faults & faults::BRAKE != 0
    });
    // Held by the quick stop for 2 s (400 periods at 200 Hz) before the brake.
    assert!(braked.seq >= timeout.seq + 380, "the brake engaged {} periods after the timeout", braked.seq - timeout.seq);
    // Braked: still where it was, for another second.
    let later = until(&states, "a second braked", |s| s.seq >= braked.seq + 200);
    assert!((later.theta_rad[1] - pitch).abs() < 0.05 && later.faults & faults::BRAKE != 0, "{later:?}");

    let controller2 = Proc::start(&[&["controller"][..], &rate].concat());
    let back = until(&states, "recovery", |s| s.faults & faults::TORQUE_TIMEOUT == 0 && s.applied_torque_nm[1].abs() > 5.0);
    assert!(back.seq > timeout.seq);
    assert!(controller2.sigterm().success());
    assert!(plant.sigterm().success());
}

/// A controller stopped (SIGSTOP) for 0.3 s and continued: the drive's quick stop holds
/// the mechanism meanwhile and hands it back; the brake never engages, and the start
/// before it raised no fault at all.
#[test]
fn a_brief_controller_stall_is_held_without_the_brake() {
    let u = unit("stall-ctrl");
    let rate = ["--rate", "200", "--unit", &u];
    let plant = Proc::start(&[&["plant"][..], &rate].concat());
    let controller = Proc::start(&[&["controller"][..], &rate].concat());
    let node = services::node(&format!("obs-{}", u)).unwrap();
    let states = services::state_receiver(&node, &Unit::new(&u).unwrap()).unwrap();
    let mut any_bits = 0u32;
    let enabled = until(&states, "an enabled drive", |s| {
        any_bits |= s.faults;
        s.drive_enabled == 1
    });
    // The start itself (disabled, enabling, the first 0.1 s enabled) raises nothing; later
    // a loaded machine's stall may time out like any other period.
    until(&states, "0.1 s of control", |s| {
        any_bits |= s.faults;
        s.seq >= enabled.seq + 20
    });
    assert_eq!(any_bits, 0, "a clean start raises nothing: {:?}", faults::names(any_bits).collect::<Vec<_>>());
    let running = until(&states, "a second of control", |s| s.seq >= enabled.seq + 200);
    controller.signal("-STOP");
    let timeout = until(&states, "the torque timeout", |s| s.faults & faults::TORQUE_TIMEOUT != 0);
    let pitch = timeout.theta_rad[1];
    until(&states, "0.3 s stalled", |s| s.seq >= timeout.seq + 60);
    controller.signal("-CONT");
    let back = until(&states, "the controller back", |s| {
        assert!(s.faults & faults::BRAKE == 0, "the brake engaged after a brief stall: {s:?}");
        assert!((s.theta_rad[1] - pitch).abs() < 0.05, "pitch dropped from {pitch} to {}", s.theta_rad[1]);
        s.faults & faults::TORQUE_TIMEOUT == 0
    });
    assert!(back.seq > running.seq && back.drive_enabled == 1, "{back:?}");
    assert!(controller.sigterm().success());
    assert!(plant.sigterm().success());
}

/// Killing the plant makes the controller report stale state; a new plant is picked up
/// without restarting the controller.
#[test]
fn controller_reports_stale_state_when_the_plant_dies_and_recovers() {
    let u = unit("kill-plant");
    let rate = ["--rate", "200", "--unit", &u];
    let controller = Proc::start(&[&["controller"][..], &rate].concat());
    let mut plant = Proc::start(&[&["plant"][..], &rate].concat());
    let node = services::node(&format!("obs-{}", u)).unwrap();
    let unit = Unit::new(&u).unwrap();
    let telemetry = services::telemetry_receiver(&node, &unit).unwrap();
    until(&telemetry, "running telemetry", |t| t.faults == 0 && t.cycles > 20);
    plant.sigkill();
    let stale = until(&telemetry, "stale state", |t| t.faults & faults::STALE_STATE != 0);
    assert!(stale.stale_periods >= 1);

    let plant2 = Proc::start(&[&["plant"][..], &rate].concat());
    let resumed = until(&telemetry, "recovery", |t| t.faults & faults::STALE_STATE == 0 && t.cycles > stale.cycles + 10);
    assert!(resumed.seq < stale.seq, "the new plant counts from 0 again");
    assert!(plant2.sigterm().success());
    assert!(controller.sigterm().success());
}

/// SIGTERM ends both processes cleanly, writes their summaries and leaves no node behind.
#[test]
fn sigterm_ends_cleanly_and_releases_shared_memory() {
    let u = unit("term");
    let dir = scratch("term");
    let ps = dir.join("plant.json");
    let cs = dir.join("controller.json");
    let plant = Proc::start(&["plant", "--rate", "500", "--unit", &u, "--summary", ps.to_str().unwrap()]);
    let controller = Proc::start(&["controller", "--rate", "500", "--unit", &u, "--summary", cs.to_str().unwrap()]);
    let node = services::node(&format!("obs-{}", u)).unwrap();
    let telemetry = services::telemetry_receiver(&node, &Unit::new(&u).unwrap()).unwrap();
    until(&telemetry, "running telemetry", |t| t.cycles > 100);
    assert!(controller.sigterm().success());
    assert!(plant.sigterm().success());
    let p: serde_json::Value = serde_json::from_slice(&std::fs::read(&ps).unwrap()).unwrap();
    let c: serde_json::Value = serde_json::from_slice(&std::fs::read(&cs).unwrap()).unwrap();
    assert!(p["cycles"].as_u64().unwrap() > 100);
    assert!(p["latency_us"]["p50"].as_f64().unwrap() > 0.0);
    assert!(c["cycles"].as_u64().unwrap() > 100);
    drop(telemetry);
    drop(node);
    let mut ours = Vec::new();
    let _ = iceoryx2::prelude::Node::<iceoryx2::prelude::ipc::Service>::list(iceoryx2::prelude::Config::global_config(), |state| {
        let name = format!("{state:?}");
        if name.contains(&u) {
            ours.push(name);
        }
        iceoryx2::prelude::CallbackProgression::Continue
    });
    assert!(ours.is_empty(), "nodes left behind: {ours:?}");
    let _ = std::fs::remove_dir_all(&dir);
}

fn command(id: u64, kind: CommandKind) -> ControllerCommand {
    ControllerCommand { id, kind: kind as u32, ..ControllerCommand::default() }
}

/// Gains, modes and setpoints arrive between cycles; an invalid gain set is refused and
/// changes nothing.
#[test]
fn commands_are_taken_between_cycles_and_invalid_gains_change_nothing() {
    let u = unit("cmd");
    let rate = ["--rate", "200", "--unit", &u];
    let plant = Proc::start(&[&["plant"][..], &rate].concat());
    let controller = Proc::start(&[&["controller"][..], &rate].concat());
    let node = services::node(&format!("obs-{}", u)).unwrap();
    let unit = Unit::new(&u).unwrap();
    let telemetry = services::telemetry_receiver(&node, &unit).unwrap();
    let commands = services::command_sender(&node, &unit).unwrap();
    let replies = services::reply_receiver(&node, &unit).unwrap();
    until(&telemetry, "running telemetry", |t| t.cycles > 20);

    let mut bad = FixedTimeGains::paper_rnfttsm();
    bad.q = 2;
    let mut c = command(1, CommandKind::Gains);
    c.gains = GainsPayload::encode(&Gains::Rnfttsm(bad));
    commands.send(c, false).unwrap();
    let t = until(&telemetry, "the refusal", |t| t.commands_rejected == 1);
    assert_eq!(t.gains_version, 1);
    // The controller's own answer, with the reason.
    let r = until(&replies, "the reply", |r| r.id == 1);
    assert!(r.accepted == 0 && r.text().contains("q: must be a positive odd integer"), "{}", r.text());

    let mut good = FixedTimeGains::paper_rnfttsm();
    good.beta = [2.0, 2.0]; // within the root band at 200 Hz: (3 beta T / c)^2 <= 0.05 with c = 0.15
    let mut c = command(2, CommandKind::Gains);
    c.gains = GainsPayload::encode(&Gains::Rnfttsm(good));
    commands.send(c, false).unwrap();
    let t = until(&telemetry, "the new gains", |t| t.gains_version == 2);
    assert_eq!(t.last_command_id, 2);

    let mut c = command(3, CommandKind::Mode);
    c.mode = Mode::Estop as u32;
    commands.send(c, false).unwrap();
    let t = until(&telemetry, "estop", |t| t.faults & faults::ESTOP != 0);
    // A controlled stop: the stop law holds the pitch against gravity (about -10.5 N m).
    assert!(t.torque_nm[1] < -5.0, "{:?}", t.torque_nm);
    let mut c = command(4, CommandKind::HoldAngles);
    c.angles_rad = [0.1, f64::NAN];
    commands.send(c, false).unwrap();
    until(&telemetry, "the NaN refusal", |t| t.commands_rejected == 2);
    let mut c = command(5, CommandKind::Mode);
    c.mode = Mode::Run as u32;
    commands.send(c, false).unwrap();
    let mut c = command(6, CommandKind::HoldAngles);
    c.angles_rad = [0.1, 0.6];
    commands.send(c, false).unwrap();
    let mut prev: Telemetry = until(&telemetry, "the new setpoint", |t| t.last_command_id == 6 && t.faults & faults::ESTOP == 0);
    // The reference moves there without a step: at most 1 rad/s over one 5 ms period.
    until(&telemetry, "the reference at the setpoint", |t| {
        for i in 0..2 {
            assert!((t.theta_ref_rad[i] - prev.theta_ref_rad[i]).abs() <= 1.0 * 0.005 + 1e-9, "{prev:?} -> {t:?}");
        }
        prev = *t;
        (t.theta_ref_rad[0] - 0.1).abs() < 1e-9 && (t.theta_ref_rad[1] - 0.6).abs() < 1e-9
    });
    until(&telemetry, "the setpoint reached", |t| (t.theta_rad[0] - 0.1).abs() < 1e-3 && (t.theta_rad[1] - 0.6).abs() < 1e-3);
    assert!(controller.sigterm().success());
    assert!(plant.sigterm().success());
}

/// What systemd sees of a unit with `Type=notify` and `WatchdogSec=`: the plant and the
/// controller, started as the units start them, each say READY=1 and then feed the
/// watchdog from their loops; a controller that hangs stops feeding it (so systemd would
/// kill it), and feeds it again once it runs.
#[test]
fn systemd_sees_ready_and_a_watchdog_fed_by_the_loop() {
    use std::os::unix::net::UnixDatagram;
    let u = unit("systemd");
    let dir = std::env::temp_dir().join(format!("apdl-notify-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let socket = |name: &str| {
        let path = dir.join(name);
        let s = UnixDatagram::bind(&path).unwrap();
        s.set_read_timeout(Some(Duration::from_millis(100))).unwrap();
        (s, path)
    };
    let start = |role: &str, path: &PathBuf| {
        let mut c = Command::new(env!("CARGO_BIN_EXE_apdl"));
        // A 400 ms watchdog: a ping every 200 ms.
        c.args([role, "--rate", "200", "--unit", &u]).env("NOTIFY_SOCKET", path).env("WATCHDOG_USEC", "400000");
        Proc(c.spawn().unwrap())
    };
    // What arrived on `s` within `d`.
    let heard = |s: &UnixDatagram, d: Duration| {
        let until = Instant::now() + d;
        let mut got = Vec::new();
        let mut buf = [0u8; 64];
        while Instant::now() < until {
            if let Ok(n) = s.recv(&mut buf) {
                got.push(String::from_utf8_lossy(&buf[..n]).into_owned());
            }
        }
        got
    };
    let (plant_socket, plant_path) = socket("plant");
    let (controller_socket, controller_path) = socket("controller");
    let plant = start("plant", &plant_path);
    let controller = start("controller", &controller_path);
    let first = heard(&controller_socket, Duration::from_secs(3));
    assert_eq!(first.first().map(String::as_str), Some("READY=1"), "{first:?}");
    let pings = first.iter().filter(|m| *m == "WATCHDOG=1").count();
    assert!(pings >= 5, "{pings} watchdog pings from the controller in 3 s: {first:?}");
    let from_plant = heard(&plant_socket, Duration::from_secs(1));
    assert!(from_plant.iter().any(|m| m == "WATCHDOG=1"), "the plant: {from_plant:?}");
    controller.signal("-STOP");
    let _ = heard(&controller_socket, Duration::from_millis(100));
    let hung = heard(&controller_socket, Duration::from_secs(1));
    assert!(hung.is_empty(), "a stopped controller fed the watchdog: {hung:?}");
    controller.signal("-CONT");
    let back = heard(&controller_socket, Duration::from_secs(2));
    assert!(back.iter().any(|m| m == "WATCHDOG=1"), "no pings after it ran again: {back:?}");
    assert!(controller.sigterm().success());
    assert!(plant.sigterm().success());
    let _ = std::fs::remove_dir_all(&dir);
}

/// A run's summary says where each cycle's time went, stage by stage in the order they
/// happen, and the round trip's stages add up to it; the bridge wakes at the telemetry
/// rate (and on commands), not at every cycle of the loop.
#[test]
fn the_summary_breaks_the_cycle_into_stages_and_the_bridge_keeps_off_the_loop() {
    use apdl_station::summary::STAGE_ORDER;
    let endpoint = kit::free_endpoint();
    let (s, stderr) = up_with_summary("stages", &["--rate", "1000", "--for", "3s", "--telemetry-hz", "50", "--endpoint", &endpoint]);
    let names: Vec<&str> = s.stages.iter().map(|s| s.name.as_str()).collect();
    // Every stage but an EtherCAT driver's.
    let simulator: Vec<&str> = STAGE_ORDER.into_iter().filter(|n| *n != "bus round trip").collect();
    assert_eq!(names, simulator, "{stderr}");
    let cycles = s.figures.cycles.unwrap();
    let count = |name: &str| s.stages.iter().find(|st| st.name == name).unwrap().count;
    let computed = count("step");
    for st in &s.stages {
        assert!(st.count > 0 && st.us.p50 <= st.us.p99 && st.us.p99 <= st.us.max && st.us.mean > 0.0, "{st:?}");
        match st.name.as_str() {
            // One a telemetry period (50 Hz for 3 s), not one a cycle.
            "bridge wake" | "bridge publish" => assert!((50..=200).contains(&st.count), "{st:?}"),
            // One a state published; the controller's, one a computed cycle.
            "plant publish" => assert!(st.count >= computed, "{st:?}, {computed} computed"),
            "torque to plant" => assert!(st.count <= count("plant publish"), "{st:?}"),
            _ => assert_eq!(st.count, computed, "{st:?}"),
        }
    }
    assert!(computed * 10 >= cycles, "{computed} cycles computed of {cycles}");
    // Each computed cycle's round trip is exactly its four stages; the round trip also
    // holds the few cycles before the drive enabled, and not a torque that came too late
    // (which the controller's stages do hold): on a machine that starves the loop, the
    // means part, and the test says so.
    let mean = |name: &str| s.stages.iter().find(|st| st.name == name).unwrap().us.mean;
    let sum = mean("state to controller") + mean("controller read") + mean("step") + mean("torque to plant");
    let round_trip = s.figures.latency_us.unwrap().mean;
    let missed = s.figures.deadline_misses.unwrap() as f64 / cycles as f64;
    if missed <= 0.05 {
        assert!((sum - round_trip).abs() <= 0.15 * round_trip + 5.0, "stages add to {sum} us, the round trip is {round_trip} us\n{}", s.stages_table());
    } else {
        eprintln!("{:.1} % of deadlines missed: the machine starved the loop, so the stages ({sum:.1} us) were not held to the round trip ({round_trip:.1} us)", missed * 100.0);
    }
    // Its wake-ups: the telemetry's 50 a second, its idle timer and the status, far fewer
    // than the loop's 1000 (it woke on every cycle before).
    let woke = s.bridge_wakeups.unwrap();
    assert!(woke * 3 < cycles, "the bridge woke {woke} times in {cycles} cycles");
    // Due samples looked for around their expected arrival (the default 200 µs): most of
    // them on an idle machine (a sleep that overshoots the window's start is woken by the
    // sample instead, as a loaded machine's often are).
    let polls = s.bridge_polls.unwrap();
    assert!(polls > 0 && polls <= woke, "{polls} polls, {woke} wake-ups, {} samples", count("bridge wake"));
    assert!(stderr.contains("state to controller"), "the table is printed with --summary: {stderr}");
}

/// `apdl up ARGS` on its own unit, to its end: the summary it wrote, and its stderr.
fn up_with_summary(name: &str, args: &[&str]) -> (apdl_station::summary::StationSummary, String) {
    let dir = scratch(name);
    let path = dir.join("s.json");
    let u = unit(name);
    let up = Command::new(env!("CARGO_BIN_EXE_apdl"))
        .arg("up")
        .args(args)
        .args(["--unit", &u, "--summary"])
        .arg(&path)
        .stdin(std::process::Stdio::null())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&up.stderr).into_owned();
    assert!(up.status.success(), "{stderr}");
    let s = apdl_station::summary::StationSummary::read(&path).unwrap();
    let _ = std::fs::remove_dir_all(&dir);
    (s, stderr)
}

/// The controller identifies the mechanism's inertia from its moves in the hard loop
/// (`core::identify`): the simulated plant is Section 5's, 1.2x the model's, and the
/// paper's first second of reference moves both axes hard enough.
#[test]
fn the_hard_loop_identifies_the_inertia_it_drives() {
    let (s, stderr) = up_with_summary("identify", &["--scenario", "paper", "--initial", "3", "--for", "4s", "--no-bridge"]);
    let found = s.identified_inertia_ratio.unwrap_or_else(|| panic!("nothing identified: {stderr}"));
    assert!((found / 1.2 - 1.0).abs() < 0.05, "identified {found}, truly 1.2");
}

/// The CPUs a process may run on, as /proc lists them.
fn cpus_of(pid: u32) -> Option<String> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    status.lines().find_map(|l| l.strip_prefix("Cpus_allowed_list:")).map(|v| v.trim().to_string())
}

#[test]
fn loop_cpu_puts_plant_and_controller_on_one_core_and_the_rest_elsewhere() {
    let allowed = apdl_runtime::cpus::allowed().unwrap();
    let cpu = *allowed.last().unwrap();
    let u = unit("loop-cpu");
    let up = Proc::start(&["up", "--for", "20s", "--unit", &u, "--endpoint", &kit::free_endpoint(), "--loop-cpu", &cpu.to_string()]);
    let started = Instant::now();
    let roles = ["controller", "plant", "bridge"];
    let pids = loop {
        let pids: Vec<Option<u32>> = roles.iter().map(|r| apdl_runtime::process::child_of(up.0.id(), r)).collect();
        if pids.iter().all(Option::is_some) || started.elapsed() > HUNG {
            break pids;
        }
        std::thread::sleep(Duration::from_millis(50));
    };
    let placed: Vec<Option<String>> = pids.iter().map(|p| cpus_of((*p)?)).collect();
    let console = cpus_of(up.0.id());
    assert!(up.sigterm().success());
    let others: Vec<usize> = allowed.iter().copied().filter(|&c| c != cpu || allowed.len() == 1).collect();
    let (on_loop, elsewhere) = (Some(apdl_runtime::cpus::list(&[cpu])), Some(apdl_runtime::cpus::list(&others)));
    assert_eq!(placed, [on_loop.clone(), on_loop, elsewhere.clone()], "controller, plant, bridge");
    assert_eq!(console, elsewhere, "the console");

    // A CPU this process may not use, and spinning on the shared core: refused, nothing started.
    let cpu = cpu.to_string();
    for (bad, expected) in [(vec!["--loop-cpu", "4096"], "may run on CPUs"), (vec!["--loop-cpu", &cpu, "--spin", "plant"], "take turns")] {
        let out = Command::new(env!("CARGO_BIN_EXE_apdl")).args(["up", "--for", "1s", "--unit", &unit("loop-cpu-bad")]).args(&bad).stdin(std::process::Stdio::null()).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && stderr.contains(expected) && stderr.contains("nothing was started"), "{bad:?}: {stderr}");
    }
}
