//! A station survives its own processes dying or hanging, with the real processes and a
//! real Zenoh session on loopback (each test on its own port). For each fault: what the
//! scanner does meanwhile, and that it recovers without a manual step.

mod kit;

use std::time::{Duration, Instant};

use apdl_api::{Message, keys, v1};
use kit::*;
use zenoh::Wait;

/// Samples until `until` holds, failing after [`HUNG`].
fn wait_for(sub: &Sub, what: &str, until: impl Fn(&v1::Telemetry) -> bool) -> v1::Telemetry {
    let deadline = Instant::now() + HUNG;
    loop {
        assert!(Instant::now() < deadline, "never saw: {what}");
        if let Some(t) = next_within(sub, Duration::from_secs(1))
            && until(&t)
        {
            return t;
        }
    }
}

fn kill(pid: u32) {
    assert!(apdl_runtime::process::kill(pid), "pid {pid} is gone");
}

/// The station's state must come from the controller after a bridge restart: the issue's
/// findings (a restarted bridge reported v1 / beta 8, and its next tune reverted beta).
#[test]
fn a_killed_bridge_is_restarted_and_learns_the_station_from_the_controller() {
    let Station { procs, client: c, unit: u, endpoint } = up("bridge-kill");
    let up_pid = procs.0[0].id();
    let base = c.gains().unwrap();
    let r = c.set_gains(&with_beta(&base, [7.5, 7.5])).unwrap();
    assert!(r.accepted, "{r:?}");
    assert_eq!(r.gains_version, 2);
    // Commands flow while the bridge dies: each one gets an answer or an error (the client's
    // own timeout), so all 60 return.
    let flow = {
        let client = ready(&u, &endpoint);
        std::thread::spawn(move || {
            let mut answered = 0;
            for i in 0..60 {
                let _ = client.setpoint(&angles(0.01 * (i % 3) as f64, 0.5));
                answered += 1;
                std::thread::sleep(Duration::from_millis(50));
            }
            answered
        })
    };
    std::thread::sleep(Duration::from_millis(500));
    let bridge = child_of(up_pid, "bridge").expect("the bridge runs");
    kill(bridge);
    // Back within seconds, a new process, with the controller's state.
    let deadline = Instant::now() + HUNG;
    let g = loop {
        assert!(Instant::now() < deadline, "the bridge was not restarted");
        if let Ok(g) = c.gains() {
            break g;
        }
        std::thread::sleep(Duration::from_millis(100));
    };
    assert_ne!(child_of(up_pid, "bridge"), Some(bridge));
    assert_eq!(g.version, 2, "tune get after the restart: {g:?}");
    let Some(v1::gains::Controller::Rnfttsm(f)) = g.controller.as_ref() else { panic!("{g:?}") };
    assert_eq!(f.beta.as_ref().map(|b| b.azimuth), Some(7.5));
    // The next retune starts from the running set, not from the bridge's memory.
    let mut next = g;
    if let Some(v1::gains::Controller::Rnfttsm(f)) = next.controller.as_mut() {
        f.k1 = Some(v1::Axes { azimuth: 0.6, pitch: 0.6 });
    }
    let r = c.set_gains(&next).unwrap();
    assert!(r.accepted && r.gains_version == 3, "{r:?}");
    let g = c.gains().unwrap();
    let Some(v1::gains::Controller::Rnfttsm(f)) = g.controller.as_ref() else { panic!("{g:?}") };
    assert_eq!(f.beta.as_ref().map(|b| b.azimuth), Some(7.5), "beta reverted: {g:?}");
    assert_eq!(flow.join().unwrap(), 60);
}

/// A restarted bridge names the controller the station runs, and refuses another's gains.
#[test]
fn a_restarted_bridge_knows_a_sofntsm_station() {
    let Station { procs, client: c, .. } = up_with("bridge-sofntsm", &["--controller", "sofntsm"]);
    kill(child_of(procs.0[0].id(), "bridge").unwrap());
    c.wait_for_station(HUNG).expect("the bridge was not restarted");
    let sub = c.session().declare_subscriber(keys::status(c.unit())).wait().unwrap();
    let s = sub.recv_timeout(HUNG).unwrap().expect("status");
    let s = v1::Status::decode(s.payload().to_bytes().as_ref()).unwrap();
    assert_eq!(s.controller, "sofntsm");
    let rnfttsm = apdl_api::convert::gains_to_proto(&apdl_core::config::ControllerKind::Rnfttsm.paper_gains(), 0);
    let r = c.set_gains(&rnfttsm).unwrap();
    assert!(!r.accepted && r.error.contains("sofntsm"), "{r:?}");
}

/// The drive holds the scanner while the controller is gone; the new controller takes
/// over where it stands, with the gains (and the version count) it had.
#[test]
fn a_killed_controller_is_restarted_and_takes_over_without_moving_the_scanner() {
    let Station { procs, client: c, .. } = up("controller-kill");
    let sub = telemetry(&c);
    assert!(c.setpoint(&angles(0.3, 0.8)).unwrap().accepted);
    let base = c.gains().unwrap();
    assert!(c.set_gains(&with_beta(&base, [7.5, 7.5])).unwrap().accepted);
    let at = wait_for(&sub, "arrival at (0.3, 0.8)", |t| {
        let th = pair(&t.theta);
        (th[0] - 0.3).abs() < 1e-3 && (th[1] - 0.8).abs() < 1e-3
    });
    let held = pair(&at.theta);
    kill(child_of(procs.0[0].id(), "controller").unwrap());
    // Until the new controller runs: the drive's quick stop and brake.
    let t = wait_for(&sub, "the new controller's first sample", |t| t.faults.is_empty() && t.gains_version >= 2 && t.t_s > at.t_s + 0.3);
    let th = pair(&t.theta);
    assert!((th[0] - held[0]).abs() < 0.05 && (th[1] - held[1]).abs() < 0.05, "moved from {held:?} to {th:?}");
    // It holds where the scanner is, not at the station's start pose (0, 0.5).
    let r = pair(&t.theta_ref);
    assert!((r[0] - th[0]).abs() < 0.01 && (r[1] - th[1]).abs() < 0.01, "reference {r:?} at {th:?}");
    let mut last = pair(&t.torque_nm);
    for _ in 0..100 {
        let t = next(&sub);
        let q = pair(&t.torque_nm);
        assert!((q[0] - last[0]).abs() < 30.0 && (q[1] - last[1]).abs() < 30.0, "torque step {last:?} -> {q:?}");
        last = q;
        let th = pair(&t.theta);
        assert!((th[1] - held[1]).abs() < 0.05, "pitch {th:?}");
    }
    let g = c.gains().unwrap();
    assert_eq!(g.version, 2, "{g:?}");
    let Some(v1::gains::Controller::Rnfttsm(f)) = g.controller.as_ref() else { panic!("{g:?}") };
    assert_eq!(f.beta.as_ref().map(|b| b.azimuth), Some(7.5));
    // And it is steerable again.
    let r = c.setpoint(&angles(0.2, 0.7)).unwrap();
    assert!(r.accepted && r.gains_version == 2, "{r:?}");
    // Status tells the fault that is over from one that is active.
    // (On a loaded machine a late period can time the drive out again for a moment, so
    // it looks through the statuses of a few seconds for one without it.)
    let sub = c.session().declare_subscriber(keys::status(c.unit())).wait().unwrap();
    let until = Instant::now() + Duration::from_secs(10);
    let s = loop {
        let s = sub.recv_timeout(HUNG).unwrap().expect("status");
        let s = v1::Status::decode(s.payload().to_bytes().as_ref()).unwrap();
        if !s.faults.iter().any(|f| f == "torque-timeout") || Instant::now() > until {
            break s;
        }
    };
    assert!(!s.faults.iter().any(|f| f == "torque-timeout"), "{s:?}");
    assert!(s.recent_faults.iter().any(|f| f.fault == "torque-timeout" && f.age_s < 60.0), "{s:?}");
}

/// A killed plant driver is started again; the controller takes the new plant's first
/// state as a restart, and telemetry resumes without faults.
#[test]
fn a_killed_plant_is_restarted_and_control_resumes() {
    let Station { procs, client: c, .. } = up("plant-kill");
    let sub = telemetry(&c);
    let before = wait_for(&sub, "a second of control", |t| t.t_s > 1.0);
    let plant = child_of(procs.0[0].id(), "plant").unwrap();
    kill(plant);
    let t = wait_for(&sub, "the new plant's samples", |t| t.t_s < before.t_s && t.t_s > 0.5);
    assert!(t.faults.iter().all(|f| f == "torque-limited"), "{:?}", t.faults);
    assert_ne!(child_of(procs.0[0].id(), "plant"), Some(plant));
    let e = pair(&wait_for(&sub, "holding again", |t| t.t_s > 3.0).error);
    assert!(e[0].abs() < 1e-3 && e[1].abs() < 1e-3, "error {e:?}");
}

/// A plant paused for 1.2 s (less than `apdl up`'s 2 s hang limit) resumes at the present
/// period: no replay of the missed ones (before: 1364 extra deadline misses and a 0.235
/// rad sag after 2 s).
#[test]
fn a_hung_plant_resumes_at_the_present_period() {
    let summary = std::env::temp_dir().join(format!("apdl-faults-{}-hung-plant.json", std::process::id()));
    let summary_s = summary.to_str().unwrap().to_owned();
    let Station { mut procs, client: c, .. } = up_with("plant-hung", &["--summary", &summary_s]);
    let sub = telemetry(&c);
    let before = wait_for(&sub, "a second of control", |t| t.t_s > 1.0);
    let plant = child_of(procs.0[0].id(), "plant").unwrap();
    let paused = Instant::now();
    signal(plant, "-STOP");
    std::thread::sleep(Duration::from_millis(1200));
    signal(plant, "-CONT");
    let pause_periods = (paused.elapsed().as_secs_f64() * 1000.0) as u64;
    let after = wait_for(&sub, "samples after the pause", |t| t.t_s > before.t_s + 1.7);
    // Plant time jumped with real time.
    assert!(after.t_s - before.t_s < 4.0);
    let mut worst = 0.0f64;
    for _ in 0..200 {
        let t = next(&sub);
        worst = worst.max((pair(&t.theta)[1] - 0.5).abs());
    }
    assert!(worst < 0.05, "pitch sagged {worst} rad after the pause");
    std::thread::sleep(Duration::from_secs(1));
    apdl_runtime::process::terminate(procs.0[0].id());
    let status = procs.0[0].wait().unwrap();
    assert!(status.success(), "{status}");
    procs.0.clear();
    let s: serde_json::Value = serde_json::from_slice(&std::fs::read(&summary).unwrap()).unwrap();
    let _ = std::fs::remove_file(&summary);
    let skipped = s["skipped_periods"].as_u64().unwrap();
    let misses = s["deadline_misses"].as_u64().unwrap();
    let cycles = s["cycles"].as_u64().unwrap();
    eprintln!("cycles {cycles}, skipped {skipped}, deadline misses {misses}");
    // The pause is skipped, not replayed; a loaded machine skips more periods of its own
    // (3352 for a 2.0 s pause once while the whole suite ran, 3018 for 1.2 s at a minute
    // with 9 % of deadlines missed).
    assert!(skipped + 200 >= pause_periods && skipped <= pause_periods + 3000, "skipped {skipped} for a pause of {pause_periods} periods");
    // A replay misses about 2000 (1364 extra before the fix); the VM's own noise up to a few hundred.
    assert!(misses < 800, "{misses} deadline misses: the pause was replayed");
}

/// SIGKILL of the whole station, then `apdl up` again on the same unit and port: the
/// locks and the shared memory the dead left behind are cleaned up without a manual step.
#[test]
fn sigkill_of_everything_then_a_restart_comes_up_clean() {
    let Station { mut procs, client: c, unit: u, endpoint } = up("kill-all");
    let up_pid = procs.0[0].id();
    let children: Vec<u32> = ["plant", "controller", "bridge"].iter().filter_map(|r| child_of(up_pid, r)).collect();
    assert_eq!(children.len(), 3);
    kill(up_pid);
    for pid in children {
        kill(pid);
    }
    let _ = procs.0[0].wait();
    procs.0.clear();
    drop(c);
    std::thread::sleep(Duration::from_millis(300));
    let again = apdl(&["up", "--unit", &u, "--endpoint", &endpoint]);
    let _procs = Procs(vec![again]);
    let c = ready(&u, &endpoint);
    let sub = telemetry(&c);
    let t = wait_for(&sub, "control", |t| t.t_s > 0.5);
    // On a starved machine a late period can time the drive out for a moment (the
    // watchdog doing its job): a clean sample within a few seconds is what is asked.
    let until = Instant::now() + Duration::from_secs(10);
    let mut t = t;
    while !t.faults.iter().all(|f| f == "torque-limited") && Instant::now() < until {
        t = next(&sub);
    }
    assert!(t.faults.iter().all(|f| f == "torque-limited"), "{:?}", t.faults);
    assert!(c.setpoint(&angles(0.1, 0.6)).unwrap().accepted);
}

/// SIGKILL of `apdl up` alone: its children die with it (within 2 s), so no station runs
/// on unsupervised, and a new `apdl up` on the same unit and port comes up.
#[test]
fn a_killed_apdl_up_takes_its_children_with_it() {
    let Station { mut procs, client: c, unit: u, endpoint } = up("kill-up");
    let up_pid = procs.0[0].id();
    let children: Vec<u32> = ["plant", "controller", "bridge"].iter().filter_map(|r| child_of(up_pid, r)).collect();
    assert_eq!(children.len(), 3);
    let killed = Instant::now();
    kill(up_pid);
    let _ = procs.0[0].wait();
    procs.0.clear();
    drop(c);
    // Gone, or a zombie waiting for init to reap it.
    let running = |pid: &u32| {
        std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|s| s.rsplit(')').next().is_some_and(|rest| !rest.trim_start().starts_with('Z')))
    };
    while children.iter().any(running) && killed.elapsed() < Duration::from_secs(2) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let left: Vec<u32> = children.iter().copied().filter(running).collect();
    eprintln!("children gone {:?} after SIGKILL of apdl up", killed.elapsed());
    for pid in &left {
        apdl_runtime::process::kill(*pid);
    }
    assert!(left.is_empty(), "still running 2 s after apdl up was killed: {left:?}");
    let _procs = Procs(vec![apdl(&["up", "--unit", &u, "--endpoint", &endpoint])]);
    let c = ready(&u, &endpoint);
    assert!(c.setpoint(&angles(0.1, 0.6)).unwrap().accepted);
}

/// A payload over the bridge's limit is refused with the reason; one over Zenoh's message
/// limit never reaches the bridge. Either way the station answers the next command.
#[test]
fn oversized_payloads_are_refused_and_change_nothing() {
    let Station { procs: _procs, client: c, .. } = up("oversized");
    let key = keys::setpoint(c.unit());
    let r = c.raw_command(key.clone(), vec![0x0a; 8 * 1024]).unwrap();
    assert!(!r.accepted && r.error.contains("over the limit"), "{r:?}");
    let started = Instant::now();
    assert!(c.raw_command(key.clone(), vec![0x0a; 1 << 20]).is_err(), "a 1 MiB payload got an answer");
    eprintln!("1 MiB payload: no answer, {:?}", started.elapsed());
    let r = c.setpoint(&angles(0.1, 0.6)).unwrap();
    assert!(r.accepted, "{r:?}");
}

/// With no station, `apdl record` says that nothing arrives, writes nothing and fails.
#[test]
fn record_with_no_station_warns_and_fails() {
    let file = std::env::temp_dir().join(format!("apdl-faults-{}-nothing.mcap", std::process::id()));
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_apdl"))
        .args(["record", "--unit", "nobody", "--endpoint", &free_endpoint(), "--for", "4s", "--out"])
        .arg(&file)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(err.contains("no telemetry from unit nobody yet") && err.contains("nothing was recorded"), "{err}");
    assert!(!file.exists());
}

/// A recorder paused for a second at 1 kHz telemetry: it loses nothing, or reports exactly
/// what it lost (counted from the sequence numbers in the file itself).
#[test]
fn a_paused_recorder_loses_nothing_or_says_exactly_what() {
    let station = up_with("record-pause", &["--telemetry-hz", "1000"]);
    let counted = kit::counts_now(&station);
    let (u, endpoint) = (station.unit.clone(), station.endpoint.clone());
    let file = std::env::temp_dir().join(format!("apdl-faults-{}-pause.mcap", std::process::id()));
    let rec = std::process::Command::new(env!("CARGO_BIN_EXE_apdl"))
        .args(["record", "--unit", &u, "--endpoint", &endpoint, "--for", "6s", "--out"])
        .arg(&file)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_secs(2));
    signal(rec.id(), "-STOP");
    std::thread::sleep(Duration::from_secs(1));
    signal(rec.id(), "-CONT");
    let out = rec.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    let missed = kit::missed_since(&station, counted);
    drop(station);
    let bytes = std::fs::read(&file).unwrap();
    let mut seqs = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        seqs.push(v1::Telemetry::decode(m.unwrap().data.as_ref()).unwrap().seq);
    }
    let _ = std::fs::remove_file(&file);
    let missing = seqs.windows(2).map(|w| w[1].saturating_sub(w[0] + 1)).sum::<u64>();
    let reported: u64 = err
        .lines()
        .find_map(|l| l.split("; lost ").nth(1)?.split(' ').next()?.parse().ok())
        .unwrap_or_else(|| panic!("no account of losses in: {err}"));
    eprintln!("{} samples, {missing} missing from the file, {reported} reported lost; the loop missed {:.1} % of its deadlines", seqs.len(), missed * 100.0);
    assert_eq!(reported, missing, "{err}");
    // A starved loop runs (and publishes) fewer cycles than 6000: then only that the
    // recording went on through the pause.
    let least = if missed > kit::STARVED { 1500 } else { 4000 };
    assert!(seqs.len() > least, "{} samples in 6 s at 1 kHz ({:.1} % of the deadlines missed)", seqs.len(), missed * 100.0);
}

/// With no station, `apdl watch` says after a few seconds that nothing arrives.
#[test]
fn watch_with_no_station_says_nothing_arrives() {
    let log = std::env::temp_dir().join(format!("apdl-test-{}-watch-nobody.log", std::process::id()));
    let mut watch = std::process::Command::new(env!("CARGO_BIN_EXE_apdl"))
        .args(["watch", "--unit", "nobody", "--endpoint", &free_endpoint()])
        .stdout(std::process::Stdio::null())
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .unwrap();
    // Its 3 s start once its session is open: read until it says so (or HUNG).
    let said = "no telemetry from unit nobody yet after 3 s";
    let deadline = Instant::now() + kit::HUNG;
    let mut err = String::new();
    while !err.contains(said) && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(200));
        err = std::fs::read_to_string(&log).unwrap_or_default();
    }
    apdl_runtime::process::terminate(watch.id());
    let _ = watch.wait();
    let _ = std::fs::remove_file(&log);
    assert!(err.contains(said), "{err}");
}

/// Not in a terminal's foreground, `apdl up` draws no live line: it logs changes as lines.
#[test]
fn in_the_background_up_logs_changes_as_lines() {
    let u = unit("background");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_apdl"))
        .args(["up", "--unit", &u, "--no-bridge", "--for", "3s"])
        .stderr(std::process::Stdio::piped())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{err}");
    assert!(!err.contains('\r'), "a live line was drawn: {err:?}");
    assert!(err.lines().any(|l| l.ends_with("mode run | gains v1 | faults none") && l.starts_with("20")), "{err}");
}

/// A station (a peer) and a client that meet at a Zenoh router (`apdl router`). The
/// station comes up before the router exists; the router is then killed and started
/// again: the bridge and the client rejoin by themselves, telemetry resumes and commands
/// are answered.
#[test]
fn a_restarted_router_is_rejoined_and_telemetry_resumes() {
    let dir = std::env::temp_dir().join(format!("apdl-faults-{}-router", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let router_at = &free_endpoint();
    let client_config = dir.join("client.json5");
    let config = format!(r#"{{ mode: "client", connect: {{ endpoints: ["{router_at}"] }}, scouting: {{ multicast: {{ enabled: false }} }} }}"#);
    std::fs::write(&client_config, &config).unwrap();
    let station_config = dir.join("station.json5");
    let config = format!(r#"{{ mode: "peer", connect: {{ endpoints: ["{router_at}"] }}, listen: {{ endpoints: [] }}, scouting: {{ multicast: {{ enabled: false }} }} }}"#);
    std::fs::write(&station_config, &config).unwrap();
    let router = || apdl(&["router", "--listen", router_at]);
    let u = unit("router");
    let mut procs = Procs(vec![apdl(&["up", "--unit", &u, "--zenoh-config", station_config.to_str().unwrap()])]);
    std::thread::sleep(Duration::from_secs(2));
    procs.0.insert(0, router());
    std::thread::sleep(Duration::from_millis(500));
    let c = apdl_bridge::client::Client::open(zenoh::Config::from_file(&client_config).unwrap(), &u).unwrap();
    c.wait_for_station(HUNG).expect("the station was not reachable through the router");
    let sub = telemetry(&c);
    let before = wait_for(&sub, "telemetry through the router", |t| t.t_s > 0.5);
    // The router dies and comes back on the same port.
    kill(procs.0[0].id());
    let _ = procs.0[0].wait();
    std::thread::sleep(Duration::from_secs(1));
    procs.0[0] = router();
    let started = Instant::now();
    let after = wait_for(&sub, "telemetry after the router restart", |t| t.t_s > before.t_s + 1.5);
    eprintln!("telemetry resumed {:.1} s after the router restarted (plant time {:.2} s)", started.elapsed().as_secs_f64(), after.t_s);
    let r = c.setpoint(&angles(0.1, 0.6)).unwrap();
    assert!(r.accepted, "{r:?}");
    // A second station at the same router: `status --all` lists both from their tokens.
    let u2 = unit("router-2");
    procs.0.push(apdl(&["up", "--unit", &u2, "--zenoh-config", station_config.to_str().unwrap(), "--no-bridge"]));
    let b2 = apdl(&["bridge", "--unit", &u2, "--zenoh-config", station_config.to_str().unwrap()]);
    procs.0.push(b2);
    let deadline = Instant::now() + HUNG;
    loop {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_apdl"))
            .args(["status", "--all", "--zenoh-config", client_config.to_str().unwrap()])
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout);
        if text.lines().any(|l| l.starts_with(&u) && l.contains("Run")) && text.lines().any(|l| l.starts_with(&u2) && l.contains("Run")) {
            eprintln!("{text}");
            break;
        }
        assert!(Instant::now() < deadline, "status --all: {text} {}", String::from_utf8_lossy(&out.stderr));
        std::thread::sleep(Duration::from_millis(300));
    }
    drop(c);
    let _ = std::fs::remove_dir_all(&dir);
}

/// Issue 18, finding 5: a hung child (SIGSTOP), first the controller, then the plant, is
/// killed and restarted by `apdl up` once it made no progress for
/// `supervision.hang_after_s` (2 s); the station then takes commands again.
#[test]
fn apdl_up_restarts_a_hung_child() {
    let Station { procs, client: c, unit: _u, .. } = up("hang-up");
    let up_pid = procs.0[0].id();
    for role in ["controller", "plant"] {
        let old = child_of(up_pid, role).unwrap_or_else(|| panic!("no {role} child"));
        let stopped = Instant::now();
        signal(old, "-STOP");
        let new = loop {
            match child_of(up_pid, role) {
                Some(p) if p != old => break p,
                _ => {}
            }
            assert!(stopped.elapsed() < HUNG, "the hung {role} (pid {old}) was never restarted");
            std::thread::sleep(Duration::from_millis(20));
        };
        let restarted = stopped.elapsed();
        eprintln!("hung {role} {old} replaced by {new} after {restarted:?}");
        assert!(restarted >= Duration::from_millis(1900), "restarted after {restarted:?}, before the 2 s of no progress");
        c.wait_for_station(HUNG).unwrap();
        let deadline = Instant::now() + HUNG;
        loop {
            match c.setpoint(&angles(0.1, 0.6)) {
                Ok(r) if r.accepted => break,
                r => assert!(Instant::now() < deadline, "the station never took a setpoint after the {role} restarted: {r:?}"),
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}
