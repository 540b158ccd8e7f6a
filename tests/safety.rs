//! The station protects its scanner from every command it accepts: the findings of the
//! safety review, each with the real processes (`apdl up`, or plant, controller and bridge
//! started one by one) and a real Zenoh session on loopback, each test on its own port.

mod kit;

use std::process::Command;
use std::time::{Duration, Instant};

use apdl_api::{Message, keys, v1};
use kit::*;
use zenoh::Wait;

fn within_torque_limits(t: &v1::Telemetry) {
    let q = pair(&t.torque_nm);
    assert!(q[0].abs() <= LIMIT[0] + 1e-6 && q[1].abs() <= LIMIT[1] + 1e-6, "torque {q:?} at t={}", t.t_s);
}

/// Finding 3: 200 setpoints, an ESTOP and 300 more, fired without waiting. Every command
/// gets the controller's answer (applied, or refused as busy or stopped: never lost), and
/// the ESTOP always lands. Then 300 gain sets: the version the bridge reports is the
/// controller's.
/// Which process of a station started by hand a test signals.
#[derive(Clone, Copy)]
enum Role {
    Plant,
    Controller,
}

/// Plant, controller and bridge as separate `apdl` processes (no `apdl up`, so nothing
/// restarts them) on a free port; the client, once the station answers, and the pid of `role`.
fn by_hand(name: &str, role: Role) -> (Procs, apdl_bridge::client::Client, u32) {
    let u = unit(name);
    let endpoint = free_endpoint();
    let plant = apdl(&["plant", "--unit", &u]);
    let controller = apdl(&["controller", "--unit", &u]);
    let bridge = apdl(&["bridge", "--unit", &u, "--endpoint", &endpoint]);
    let pid = match role {
        Role::Plant => plant.id(),
        Role::Controller => controller.id(),
    };
    let procs = Procs(vec![plant, controller, bridge]);
    (procs, ready(&u, &endpoint), pid)
}

#[test]
fn a_burst_loses_nothing_and_estop_always_lands() {
    let Station { procs: _p, client: c, .. } = up("burst");
    let sub = telemetry(&c);
    let setpoint_key = keys::setpoint(c.unit());
    for trial in 0..3 {
        let mut pending = Vec::new();
        for i in 0..500 {
            if i == 200 {
                pending.push((true, c.start(keys::mode(c.unit()), v1::ModeRequest { mode: v1::Mode::Estop as i32 }.encode_to_vec()).unwrap()));
            }
            let sp = angles(0.1 * (i % 5) as f64, 0.5 + 0.05 * (i % 3) as f64);
            pending.push((false, c.start(setpoint_key.clone(), sp.encode_to_vec()).unwrap()));
        }
        let (mut applied, mut busy, mut stopped) = (0, 0, 0);
        for (is_estop, p) in pending {
            let r = p.wait().unwrap_or_else(|e| panic!("trial {trial}: a command got no answer: {e}"));
            if is_estop {
                assert!(r.accepted && r.mode == v1::Mode::Estop as i32, "trial {trial}: ESTOP {r:?}");
                continue;
            }
            match () {
                _ if r.accepted => applied += 1,
                _ if r.busy => busy += 1,
                _ if r.error.contains("stopped (estop)") => stopped += 1,
                _ => panic!("trial {trial}: unexpected reply {r:?}"),
            }
        }
        eprintln!("trial {trial}: {applied} applied, {busy} busy, {stopped} refused while stopped");
        assert_eq!(applied + busy + stopped, 500);
        // ESTOP goes ahead of setpoints queued before it, so every setpoint may find the
        // station stopped; what matters is that the station took some of the burst.
        assert!(applied + stopped > 0, "trial {trial}: everything was busy");
        // The station is stopped, as the ESTOP said.
        let t = loop {
            let t = next(&sub);
            if t.mode == v1::Mode::Estop as i32 {
                break t;
            }
        };
        assert!(t.faults.iter().any(|f| f == "estop"));
        assert!(c.mode(v1::Mode::Run).unwrap().accepted);
    }
    // Gain sets in a burst: the reply's version is the controller's, and so is tune get's.
    let base = c.gains().unwrap();
    let mut pending = Vec::new();
    for i in 0..300 {
        let mut g = base;
        if let Some(v1::gains::Controller::Rnfttsm(f)) = g.controller.as_mut() {
            f.beta = Some(v1::Axes { azimuth: 7.0 + 0.001 * i as f64, pitch: 8.0 });
        }
        pending.push(c.start(keys::gains(c.unit()), g.encode_to_vec()).unwrap());
    }
    let mut last_version = 1;
    for p in pending {
        let r = p.wait().unwrap();
        assert!(r.accepted || r.busy, "{r:?}");
        if r.accepted {
            last_version = last_version.max(r.gains_version);
        }
    }
    assert_eq!(c.gains().unwrap().version, last_version);
    // Telemetry queued during the burst is older: read on until the controller's report
    // says the same version, which never goes back nor beyond.
    let mut seen = 0;
    while seen != last_version {
        let t = next(&sub);
        assert!(t.gains_version >= seen && t.gains_version <= last_version, "telemetry gains v{} after v{seen}, last reply v{last_version}", t.gains_version);
        seen = t.gains_version;
    }
}

/// ESTOP is never busy (issue 16): 10 000 mode requests from three clients at once, an
/// ESTOP in every seven, the rest RUN and HOLD. Every ESTOP is applied and answered so
/// by the controller; only the others may find the queue full.
#[test]
fn a_mode_flood_never_makes_estop_busy() {
    let Station { procs: _p, client: c, unit: u, endpoint } = up("modeflood");
    let clients: Vec<_> = (0..3).map(|_| ready(&u, &endpoint)).collect();
    drop(c);
    let counts: Vec<(usize, usize, usize)> = std::thread::scope(|scope| {
        let runs: Vec<_> = clients
            .iter()
            .enumerate()
            .map(|(k, client)| {
                scope.spawn(move || {
                    let key = keys::mode(client.unit());
                    let mut pending = Vec::new();
                    for i in 0..(10_000 + k) / 3 {
                        let mode = match i % 7 {
                            3 => v1::Mode::Estop,
                            0 | 2 | 4 => v1::Mode::Run,
                            _ => v1::Mode::Hold,
                        };
                        pending.push((mode, client.start(key.clone(), v1::ModeRequest { mode: mode as i32 }.encode_to_vec()).unwrap()));
                    }
                    let (mut estops, mut others_applied, mut others_busy) = (0, 0, 0);
                    for (mode, p) in pending {
                        let r = p.wait().unwrap_or_else(|e| panic!("client {k}: a {mode:?} got no answer: {e}"));
                        if mode == v1::Mode::Estop {
                            assert!(!r.busy && r.accepted && r.mode == v1::Mode::Estop as i32, "client {k}: ESTOP answered {r:?}");
                            estops += 1;
                        } else if r.busy {
                            others_busy += 1;
                        } else {
                            others_applied += 1;
                        }
                    }
                    (estops, others_applied, others_busy)
                })
            })
            .collect();
        runs.into_iter().map(|r| r.join().unwrap()).collect()
    });
    let total: usize = counts.iter().map(|(a, b, c)| a + b + c).sum();
    assert_eq!(total, 10_000);
    eprintln!("ESTOP applied / others applied / others busy, per client: {counts:?}");
}

/// An ESTOP sent right after a RUN never goes ahead of it: the station ends stopped, as
/// the client asked last, in each of 20 trials.
#[test]
fn an_estop_right_after_a_run_ends_stopped() {
    let Station { procs: _p, client: c, .. } = up("runestop");
    let sub = telemetry(&c);
    let key = keys::mode(c.unit());
    for trial in 0..20 {
        assert!(c.mode(v1::Mode::Estop).unwrap().accepted);
        let run = c.start(key.clone(), v1::ModeRequest { mode: v1::Mode::Run as i32 }.encode_to_vec()).unwrap();
        let estop = c.start(key.clone(), v1::ModeRequest { mode: v1::Mode::Estop as i32 }.encode_to_vec()).unwrap();
        let (r, e) = (run.wait().unwrap(), estop.wait().unwrap());
        assert!(r.accepted && e.accepted && e.mode == v1::Mode::Estop as i32, "trial {trial}: {r:?} {e:?}");
        // After both replies (the samples queued before them dropped, which a loaded
        // machine leaves many of): stopped, and it stays stopped.
        while sub.try_recv().is_ok_and(|s| s.is_some()) {}
        let stopped = Instant::now() + HUNG;
        while next(&sub).mode != v1::Mode::Estop as i32 {
            assert!(Instant::now() < stopped, "trial {trial}: the station runs after RUN, ESTOP");
        }
        for _ in 0..5 {
            assert_eq!(next(&sub).mode, v1::Mode::Estop as i32, "trial {trial}: the station ran again after RUN, ESTOP");
        }
    }
}

/// Finding 1: a ship crossing due west. The reference never jumps, the scanner turns the
/// long way round within its travel and says so, torque and pitch stay within limits.
#[test]
fn a_ship_crossing_due_west_is_followed_without_a_spin() {
    let Station { procs: _p, client: c, .. } = up("west");
    let sub = telemetry(&c);
    let r = c.setpoint(&target([-2000.0, -300.0, 30.0], [0.0, 30.0, 0.0])).unwrap();
    assert!(r.accepted, "{}", r.error);
    let t0 = next(&sub).t_s;
    let mut prev: Option<v1::Telemetry> = None;
    let mut rerouted = false;
    let last = loop {
        let t = next(&sub);
        within_torque_limits(&t);
        let (r, th) = (pair(&t.theta_ref), pair(&t.theta));
        assert!(r[0].abs() <= std::f64::consts::PI + 1e-9, "reference azimuth {} outside the travel", r[0]);
        assert!(th[1] > -0.15 && th[1] < 0.6, "pitch {}", th[1]);
        if let Some(p) = &prev {
            let q = pair(&p.theta_ref);
            // No step (the finding was a 2π spin): 1 rad/s plus the ship's rate over the
            // plant time between the samples, with room for the catch-up of a reference
            // that lagged while a loaded machine stalled the plant (0.063 rad seen).
            let allowed = 0.1 + 1.5 * (t.t_s - p.t_s);
            assert!((r[0] - q[0]).abs() < allowed && (r[1] - q[1]).abs() < allowed, "reference jumped {q:?} -> {r:?} from t={} to t={}", p.t_s, t.t_s);
        }
        rerouted |= t.faults.iter().any(|f| f == "rerouting");
        prev = Some(t.clone());
        // Tracking again by 26 s of plant time; a starved machine (its plant skipping
        // periods, the reference catching up under the limits) is given until 40 s.
        let e = pair(&t.error);
        let tracking = e[0].abs() < 1e-3 && e[1].abs() < 1e-3 && !t.faults.iter().any(|f| f == "rerouting");
        if t.t_s > t0 + 40.0 || (t.t_s > t0 + 26.0 && tracking) {
            break t;
        }
    };
    assert!(rerouted, "never said it turns the long way");
    let e = pair(&last.error);
    assert!(e[0].abs() < 1e-3 && e[1].abs() < 1e-3, "not tracking again: {e:?} {:?}", last.faults);
}

/// Finding 4: a target sinking at 100 m/s is dropped at the pitch limit, with the reason.
#[test]
fn a_sinking_target_is_dropped_with_the_reason() {
    let Station { procs: _p, client: c, .. } = up("sink");
    let sub = telemetry(&c);
    assert!(c.setpoint(&target([2000.0, 0.0, 200.0], [0.0, 0.0, -100.0])).unwrap().accepted);
    let t0 = next(&sub).t_s;
    let mut dropped = false;
    loop {
        let t = next(&sub);
        within_torque_limits(&t);
        assert!(pair(&t.theta_ref)[1] >= -0.1 - 1e-9 && pair(&t.theta)[1] > -0.12, "{:?}", pair(&t.theta));
        dropped |= t.faults.iter().any(|f| f == "target-left-pitch-limits");
        if t.t_s > t0 + 8.0 {
            break;
        }
    }
    assert!(dropped);
}

/// Findings 5 and 6: ESTOP during a move brakes and holds (the pitch does not drop), and
/// HOLD after it starts where the mechanism is, without a kick.
#[test]
fn estop_holds_and_hold_after_it_does_not_kick() {
    let Station { procs: _p, client: c, .. } = up("stop");
    let sub = telemetry(&c);
    assert!(c.setpoint(&angles(1.2, 1.4)).unwrap().accepted);
    std::thread::sleep(Duration::from_millis(700));
    let r = c.mode(v1::Mode::Estop).unwrap();
    assert!(r.accepted && r.message.contains("braking"), "{r:?}");
    let stopped_at = loop {
        let t = next(&sub);
        if t.mode == v1::Mode::Estop as i32 {
            break pair(&t.theta);
        }
    };
    let t_stop = next(&sub).t_s;
    let mut nonzero_error = false;
    let last = loop {
        let t = next(&sub);
        within_torque_limits(&t);
        let th = pair(&t.theta);
        assert!((th[1] - stopped_at[1]).abs() < 0.3, "pitch went from {} to {}", stopped_at[1], th[1]);
        nonzero_error |= pair(&t.error)[0].abs() > 1e-7;
        if t.t_s > t_stop + 2.0 {
            break t;
        }
    };
    assert!(nonzero_error, "ESTOP telemetry reports no error at all");
    let before = pair(&last.torque_nm);
    let r = c.mode(v1::Mode::Hold).unwrap();
    assert!(r.accepted && r.message.contains("mode hold"), "{r:?}");
    let mut prev = before;
    let mut first = None;
    for _ in 0..100 {
        let t = next(&sub);
        if t.mode != v1::Mode::Hold as i32 {
            prev = pair(&t.torque_nm);
            continue;
        }
        let q = pair(&t.torque_nm);
        let step = (q[0] - prev[0]).abs().max((q[1] - prev[1]).abs());
        assert!(step < 30.0, "torque step {step} N m leaving ESTOP ({prev:?} -> {q:?})");
        first.get_or_insert((pair(&t.theta_ref), pair(&t.theta)));
        prev = q;
    }
    let (r, th) = first.expect("HOLD telemetry");
    assert!((r[0] - th[0]).abs() < 0.01 && (r[1] - th[1]).abs() < 0.01, "HOLD reference {r:?}, mechanism {th:?}");
}

/// Finding 2: the gains that destabilised the loop are refused with the reason, and the
/// loop runs on undisturbed.
#[test]
fn destabilising_gains_are_refused() {
    let Station { procs: _p, client: c, .. } = up("gains");
    let mut g = c.gains().unwrap();
    if let Some(v1::gains::Controller::Rnfttsm(f)) = g.controller.as_mut() {
        f.beta = Some(v1::Axes { azimuth: 1e9, pitch: 8.0 });
    }
    let r = c.set_gains(&g).unwrap();
    assert!(!r.accepted && r.error.contains("Remark 1"), "{r:?}");
    assert_eq!(c.gains().unwrap().version, 1);
    let sub = telemetry(&c);
    // On a starved machine a late period can time the drive out for a moment, whatever
    // the gains: the loop runs on if a clean sample comes within a few seconds.
    let until = Instant::now() + Duration::from_secs(5);
    let mut t = next(&sub);
    while !t.faults.is_empty() && Instant::now() < until {
        t = next(&sub);
    }
    assert!(t.faults.is_empty() && pair(&t.error)[1].abs() < 1e-3, "{t:?}");
}

/// Finding 7: a second station on a unit is refused with a clear error and the first one
/// runs on with one clock.
#[test]
fn a_second_station_on_a_unit_is_refused() {
    let Station { procs: _p, client: c, unit: u, endpoint } = up("owner");
    let sub = telemetry(&c);
    // On its port, and on another.
    for endpoint in [endpoint, free_endpoint()] {
        let out = Command::new(env!("CARGO_BIN_EXE_apdl")).args(["up", "--unit", &u, "--endpoint", &endpoint, "--for", "5s"]).output().unwrap();
        assert!(!out.status.success());
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains("already has a station"), "{err}");
    }
    let mut prev = next(&sub);
    for _ in 0..100 {
        let t = next(&sub);
        assert!(t.t_s > prev.t_s && t.t_s - prev.t_s < 0.1, "two clocks: {} then {}", prev.t_s, t.t_s);
        prev = t;
    }
}

/// Finding 5: a hung controller (SIGSTOP for 2 s). The drive holds the pitch (within 1e-3
/// rad), status says its data is stale, and the loop resumes without a kick.
#[test]
fn a_hung_controller_does_not_drop_the_pitch() {
    let (_procs, c, pid) = by_hand("hang", Role::Controller);
    let sub = telemetry(&c);
    let status = c.session().declare_subscriber(keys::status(c.unit())).wait().unwrap();
    let before = next(&sub);
    let pitch = pair(&before.theta)[1];
    signal(pid, "-STOP");
    let hung = Instant::now();
    let mut saw_stale = false;
    while hung.elapsed() < Duration::from_secs(2) {
        if let Ok(Some(s)) = status.recv_timeout(Duration::from_millis(200)) {
            saw_stale |= v1::Status::decode(s.payload().to_bytes().as_ref()).unwrap().stale;
        }
    }
    signal(pid, "-CONT");
    assert!(saw_stale, "status never said its data is stale");
    // Telemetry resumes; the pitch stayed where it was, and the torque has no kick.
    while sub.try_recv().ok().flatten().is_some() {}
    let mut prev: Option<[f64; 2]> = None;
    let mut sag = 0.0f64;
    for _ in 0..200 {
        let t = next(&sub);
        within_torque_limits(&t);
        let th = pair(&t.theta);
        sag = sag.max((th[1] - pitch).abs());
        // The drive's hold has an integral: 1e-4 rad here, where a PD sagged 1.3e-2.
        assert!((th[1] - pitch).abs() < 1e-3, "pitch went from {pitch} to {}", th[1]);
        let q = pair(&t.torque_nm);
        if let Some(p) = prev {
            assert!((q[1] - p[1]).abs() < 30.0, "torque kick {p:?} -> {q:?}");
        }
        prev = Some(q);
    }
    println!("pitch {:.2e} rad from where it was, at most, after the hang", sag);
}

fn status_until(c: &apdl_bridge::client::Client, what: &str, mut pred: impl FnMut(&v1::Status) -> bool) -> v1::Status {
    let sub = c.session().declare_subscriber(keys::status(c.unit())).wait().unwrap();
    let deadline = Instant::now() + HUNG;
    loop {
        assert!(Instant::now() < deadline, "no status with {what}");
        if let Ok(Some(s)) = sub.recv_timeout(Duration::from_millis(200)) {
            let st = v1::Status::decode(s.payload().to_bytes().as_ref()).unwrap();
            if pred(&st) {
                return st;
            }
        }
    }
}

/// Issue 18, finding 4: commands sent to a stopped (SIGSTOP) controller are answered
/// `timed out ... expired unapplied`, and after SIGCONT none of them runs: not the
/// setpoint, not the ESTOP, not the RUN. The controller counts them.
#[test]
fn commands_to_a_hung_controller_are_never_applied_later() {
    let (_procs, c, pid) = by_hand("expire", Role::Controller);
    let sub = telemetry(&c);
    let before = next(&sub);
    assert_eq!(before.mode, v1::Mode::Run as i32);
    signal(pid, "-STOP");
    let replies = [c.setpoint(&angles(0.4, 1.2)), c.mode(v1::Mode::Estop), c.mode(v1::Mode::Run)];
    signal(pid, "-CONT");
    for r in &replies {
        let r = r.as_ref().unwrap();
        assert!(!r.accepted && r.error.starts_with("timed out") && r.error.contains("expired unapplied"), "{r:?}");
    }
    let s = status_until(&c, "the three commands dropped", |s| s.commands_expired >= 3 && !s.stale);
    assert_eq!(s.commands_expired, 3, "{s:?}");
    // For a second after: still running where it was, never stopped, never moving to 1.2.
    while sub.try_recv().ok().flatten().is_some() {}
    let until = Instant::now() + Duration::from_secs(1);
    while Instant::now() < until {
        let t = next(&sub);
        assert_eq!(t.mode, v1::Mode::Run as i32, "an expired command ran: {t:?}");
        // (The drive braked during the 6 s stall; the controller holds where it rests.)
        assert!((pair(&t.theta_ref)[1] - pair(&before.theta_ref)[1]).abs() < 0.05, "the expired setpoint ran: {:?}", t.theta_ref);
    }
    // And the station still takes a fresh command.
    assert!(c.setpoint(&angles(0.1, 0.6)).unwrap().accepted);
}

/// Issue 18: with the plant stopped, no arrival is promised: a setpoint is refused as the
/// plant being silent, and an ESTOP is taken without a rest time.
#[test]
fn a_silent_plant_gets_no_promise() {
    let (_procs, c, pid) = by_hand("silent-plant", Role::Plant);
    let live = c.setpoint(&angles(0.1, 0.6)).unwrap();
    assert!(live.accepted && live.message.contains("arrives in about"), "{live:?}");
    signal(pid, "-STOP");
    std::thread::sleep(Duration::from_millis(100));
    let r = c.setpoint(&angles(0.4, 1.2)).unwrap();
    let e = c.mode(v1::Mode::Estop).unwrap();
    signal(pid, "-CONT");
    assert!(!r.accepted && r.error.contains("the plant has been silent"), "{r:?}");
    assert!(e.accepted && e.message.contains("the plant is silent") && !e.message.contains("at rest in"), "{e:?}");
}
