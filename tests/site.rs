//! A secured site for real: `apdl site init` writes certificates, passwords and access
//! control; a real router (`apdl router`) enforces them; real stations and real Zenoh
//! clients use the files as written, each test on ports of its own.

mod kit;

use std::path::PathBuf;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use apdl_api::{Message, keys, v1};
use apdl_bridge::client::Client;
use kit::{HUNG, Procs, angles, apdl, free_endpoint, free_port, next, next_within, pair, unit, with_beta};
use zenoh::Wait;

/// A site written by `apdl site init` into a fresh folder, removed when dropped.
struct Site {
    dir: PathBuf,
    port: u16,
}

impl Drop for Site {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

impl Site {
    /// On a free port.
    fn init(name: &str, stations: &[&str], extra: &[&str]) -> Site {
        let port = free_port();
        let dir = std::env::temp_dir().join(format!("apdl-site-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut args = vec!["site".to_owned(), "init".into(), dir.display().to_string(), "--port".into(), port.to_string()];
        args.extend(["--station-port".into(), free_port().to_string()]);
        if !extra.contains(&"--router-host") {
            args.extend(["--router-host".into(), "127.0.0.1".into()]);
        }
        for s in stations {
            args.extend(["--station".into(), (*s).to_owned()]);
        }
        args.extend(extra.iter().map(|s| (*s).to_owned()));
        let out = Command::new(env!("CARGO_BIN_EXE_apdl")).args(&args).output().unwrap();
        assert!(out.status.success(), "site init: {}", String::from_utf8_lossy(&out.stderr));
        Site { dir, port }
    }

    fn file(&self, name: &str) -> PathBuf {
        self.dir.join(name)
    }

    fn config(&self, name: &str) -> zenoh::Config {
        zenoh::Config::from_file(self.file(name)).unwrap()
    }

    fn router(&self) -> Procs {
        self.router_with(apdl(&["router", "--zenoh-config", self.file("router.json5").to_str().unwrap()]))
    }

    /// The router, its standard error into `log`.
    fn router_logged(&self, log: &std::path::Path) -> Procs {
        let err = std::fs::File::create(log).unwrap();
        let config = self.file("router.json5");
        let router = Command::new(env!("CARGO_BIN_EXE_apdl")).args(["router", "--zenoh-config", config.to_str().unwrap()]).stdout(Stdio::null()).stderr(err).spawn().unwrap();
        self.router_with(router)
    }

    fn router_with(&self, router: std::process::Child) -> Procs {
        // Ready once the operator can open a session through it.
        let deadline = Instant::now() + HUNG;
        while zenoh::open(self.config("operator.json5")).wait().is_err() {
            assert!(Instant::now() < deadline, "the router did not come up");
            std::thread::sleep(Duration::from_millis(200));
        }
        Procs(vec![router])
    }

    fn station(&self, unit: &str) -> Procs {
        let config = self.file(&format!("station-{unit}.json5"));
        Procs(vec![apdl(&["up", "--unit", unit, "--zenoh-config", config.to_str().unwrap()])])
    }

    /// A client of `unit` as `user`, once the station answers it (an operator) or its
    /// telemetry arrives (an observer, who may not ask).
    fn client(&self, user: &str, unit: &str) -> Client {
        Client::open(self.config(&format!("{user}.json5")), unit).unwrap()
    }
}

fn ready(c: &Client) {
    c.wait_for_station(HUNG).unwrap_or_else(|e| panic!("station {} through the router: {e}", c.unit()));
}

fn telemetry(c: &Client) -> kit::Sub {
    kit::telemetry(c)
}

/// The holding reference settles by a few 1e-8 rad; a command moves it by far more.
fn close(a: [f64; 2], b: [f64; 2]) -> bool {
    (a[0] - b[0]).abs() < 1e-5 && (a[1] - b[1]).abs() < 1e-5
}

/// `apdl ARGS` to the end; (success, stdout + stderr).
fn cli(args: &[&str]) -> (bool, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_apdl")).args(args).stdin(Stdio::null()).output().unwrap();
    (out.status.success(), format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr)))
}

/// Issue 18's lockout: 3000 connections to the clients' port that never speak TLS, held
/// 12 s and dropped. Before, during and after, an operator's ESTOP is acknowledged within
/// 5 s, and the router lets go of the dropped connections.
#[test]
fn a_flood_of_silent_connections_locks_no_operator_out() {
    let u = unit("flood");
    let site = Site::init("flood", &[&u], &[]);
    let log = site.file("router.log");
    let _router = site.router_logged(&log);
    let _station = site.station(&u);
    ready(&site.client("operator", &u));
    let config = site.file("operator.json5");
    let estop = |when: &str| {
        let t = Instant::now();
        let (ok, out) = cli(&["mode", "estop", "--unit", &u, "--zenoh-config", config.to_str().unwrap()]);
        let took = t.elapsed();
        println!("{when}: ESTOP acknowledged in {:.2} s", took.as_secs_f64());
        assert!(ok && took < Duration::from_secs(5), "{when}: ESTOP after {took:?}: {out}\nrouter: {}", std::fs::read_to_string(&log).unwrap_or_default());
        let (ok, out) = cli(&["mode", "run", "--unit", &u, "--zenoh-config", config.to_str().unwrap()]);
        assert!(ok, "{when}: RUN: {out}");
    };
    estop("before");
    let _ = apdl_runtime::process::raise_open_file_limit();
    let t0 = Instant::now();
    // As many as this process's descriptors allow, up to 3000.
    let flood: Vec<std::net::TcpStream> = (0..3000).map_while(|_| std::net::TcpStream::connect(("127.0.0.1", site.port)).ok()).collect();
    println!("flood: {} silent connections", flood.len());
    assert!(flood.len() >= 900, "only {} connections could be opened", flood.len());
    estop("during, at once");
    // Past the router's handshake timeout (3 s): the flood's connections are being dropped.
    std::thread::sleep(Duration::from_secs(5).saturating_sub(t0.elapsed()));
    estop("during, as the router drops them");
    std::thread::sleep(Duration::from_secs(12).saturating_sub(t0.elapsed()));
    drop(flood);
    estop("right after");
    std::thread::sleep(Duration::from_secs(3));
    estop("3 s after");
    // Nothing left half-closed on the router's side of the port.
    let deadline = Instant::now() + HUNG;
    loop {
        let out = Command::new("ss").args(["-Htan", "state", "close-wait", &format!("( sport = :{} )", site.port)]).output();
        let Ok(out) = out else { break }; // no `ss`: the ESTOPs are the test
        let left = String::from_utf8_lossy(&out.stdout).lines().count();
        if left == 0 {
            break;
        }
        assert!(Instant::now() < deadline, "{left} connections left in CLOSE-WAIT on the router's port");
        std::thread::sleep(Duration::from_millis(200));
    }
    let text = std::fs::read_to_string(&log).unwrap();
    assert!(text.contains("admission checked every 3 s") && !text.contains("admission is failing"), "{text}");
}

/// A router that stops admitting while it lives (here: out of file descriptors, its limit
/// cut under it and its listener's backlog filled) says so within its check's time and
/// exits for systemd to restart it; one whose check file is wrong says that and goes on.
#[test]
fn a_router_that_stops_admitting_says_so_and_exits_for_its_restart() {
    if Command::new("prlimit").arg("--version").output().is_err() {
        eprintln!("SKIPPED: no `prlimit` to cut the router's descriptors");
        return;
    }
    let site = Site::init("admits", &[], &[]);
    let log = site.file("router.log");
    let mut router = site.router_logged(&log);
    let pid = router.0[0].id();
    let t = Instant::now();
    while !std::fs::read_to_string(&log).unwrap_or_default().contains("apdl router: admits") {
        assert!(t.elapsed() < HUNG, "no self-check succeeded: {}", std::fs::read_to_string(&log).unwrap_or_default());
        std::thread::sleep(Duration::from_millis(100));
    }
    let cut = Command::new("prlimit").args(["--pid", &pid.to_string(), "--nofile=100:100"]).status().unwrap();
    assert!(cut.success());
    let held: Vec<std::net::TcpStream> = (0..300).filter_map(|_| std::net::TcpStream::connect_timeout(&([127, 0, 0, 1], site.port).into(), Duration::from_secs(1)).ok()).collect();
    let t = Instant::now();
    let status = loop {
        if let Some(status) = router.0[0].try_wait().unwrap() {
            break status;
        }
        assert!(t.elapsed() < Duration::from_secs(40), "the router still runs {:?} after admission stopped: {}", t.elapsed(), std::fs::read_to_string(&log).unwrap_or_default());
        std::thread::sleep(Duration::from_millis(100));
    };
    drop(held);
    let text = std::fs::read_to_string(&log).unwrap();
    println!("exited after {:.1} s ({} connections held): {text}", t.elapsed().as_secs_f64(), 300);
    assert!(!status.success() && text.contains("admission is failing") && text.contains("exiting so that it is restarted"), "{status}: {text}");
    // A wrong check file (here a wrong password) is said, and the router goes on.
    let check = site.file("router-check.json5");
    let text = std::fs::read_to_string(&check).unwrap();
    let (before, rest) = text.split_once("\"password\": \"").unwrap();
    let after = rest.split_once('"').unwrap().1;
    std::fs::write(&check, format!("{before}\"password\": \"wrong\"{after}")).unwrap();
    let err = std::fs::File::create(&log).unwrap();
    let mut router = Procs(vec![Command::new(env!("CARGO_BIN_EXE_apdl")).args(["router", "--zenoh-config", site.file("router.json5").to_str().unwrap()]).stdout(Stdio::null()).stderr(err).spawn().unwrap()]);
    let t = Instant::now();
    while !std::fs::read_to_string(&log).unwrap_or_default().contains("has never succeeded") {
        assert!(t.elapsed() < Duration::from_secs(30), "{}", std::fs::read_to_string(&log).unwrap_or_default());
        std::thread::sleep(Duration::from_millis(200));
    }
    std::thread::sleep(Duration::from_secs(6));
    assert!(router.0[0].try_wait().unwrap().is_none(), "a wrong check file stopped the router: {}", std::fs::read_to_string(&log).unwrap_or_default());
}

/// The site's files work as written: a router, two stations, an operator commanding over
/// TLS and an observer watching; the observer cannot command; the stations never cross-talk.
#[test]
fn operators_command_observers_watch_and_stations_never_cross_talk() {
    let (a, b) = (unit("site-a"), unit("site-b"));
    let site = Site::init("roles", &[&a, &b], &[]);
    let _router = site.router();
    let _sa = site.station(&a);
    let _sb = site.station(&b);
    let operator_a = site.client("operator", &a);
    let operator_b = site.client("operator", &b);
    ready(&operator_a);
    ready(&operator_b);

    // Telemetry flows to the observer, through the router.
    let observer = site.client("observer", &a);
    let watched = telemetry(&observer);
    let before = next(&watched);
    let gains_before = operator_a.gains().unwrap();

    // The observer's commands are refused by the router: no reply, nothing changes.
    assert!(observer.setpoint(&angles(0.4, 1.2)).is_err(), "an observer's setpoint was answered");
    assert!(observer.set_gains(&with_beta(&gains_before, [7.5, 7.5])).is_err(), "an observer's gains were answered");
    assert!(observer.mode(v1::Mode::Estop).is_err(), "an observer's ESTOP was answered");
    assert!(observer.gains().is_err(), "an observer could query the gains");
    let after = next(&watched);
    assert!(close(pair(&after.theta_ref), pair(&before.theta_ref)), "the reference moved");
    assert_eq!(after.mode, before.mode);
    let gains_after = operator_a.gains().unwrap();
    assert_eq!(gains_after.version, gains_before.version);

    // The same from the command line, with the observer's file.
    let observer_file = site.file("observer.json5");
    let (ok, out) = cli(&["mode", "estop", "--unit", &a, "--within", "1s", "--zenoh-config", observer_file.to_str().unwrap()]);
    assert!(!ok && out.contains("no reply"), "{out}");

    // The operator commands station a; station b does not move and keeps its gains.
    let b_sub = telemetry(&operator_b);
    let b_before = next(&b_sub);
    let b_gains = operator_b.gains().unwrap();
    let r = operator_a.setpoint(&angles(0.4, 1.2)).unwrap();
    assert!(r.accepted, "{r:?}");
    let r = operator_a.set_gains(&with_beta(&gains_before, [7.5, 7.5])).unwrap();
    assert!(r.accepted, "{r:?}");
    assert_eq!(operator_a.gains().unwrap().version, gains_before.version + 1);
    let deadline = Instant::now() + HUNG;
    loop {
        let t = next(&watched);
        if (pair(&t.theta_ref)[1] - 1.2).abs() < 1e-9 {
            break;
        }
        assert!(Instant::now() < deadline, "station a never reached its setpoint");
    }
    let b_after = next(&b_sub);
    assert!(close(pair(&b_after.theta_ref), pair(&b_before.theta_ref)), "station b moved with a's command");
    // Unread, its queue is full by now, and a full queue holds up the session's replies.
    drop(b_sub);
    assert_eq!(operator_b.gains().unwrap(), b_gains, "station b's gains changed with a's");

    // Both stations are listed from their liveliness tokens, for the observer too.
    let (ok, out) = cli(&["status", "--all", "--zenoh-config", observer_file.to_str().unwrap()]);
    assert!(ok && out.contains(&a) && out.contains(&b), "{out}");
    // And `watch --unit` works through the router.
    let (ok, out) = cli(&["watch", "--unit", &b, "--count", "3", "--zenoh-config", observer_file.to_str().unwrap()]);
    assert!(ok && out.lines().count() >= 3, "{out}");

    // One ESTOP for the whole site reaches both stations, each answering for itself.
    let operator_file = site.file("operator.json5");
    let (ok, out) = cli(&["mode", "estop", "--all", "--zenoh-config", operator_file.to_str().unwrap()]);
    assert!(ok, "{out}");
    for u in [&a, &b] {
        assert!(out.lines().any(|l| l.starts_with(u.as_str()) && l.contains("mode estop")), "{u}: {out}");
    }
    // (The test's own subscribers are full by now, so ask as another operator would.)
    let (ok, out) = cli(&["status", "--all", "--zenoh-config", operator_file.to_str().unwrap()]);
    for u in [&a, &b] {
        assert!(ok && out.lines().any(|l| l.starts_with(u.as_str()) && l.contains("Estop")), "{u}: {out}");
    }
    // Station a's journal, read by the observer: the operator's setpoint and gains, and
    // the site's ESTOP, each with who sent it. The observer's refused commands never
    // reached the station, so they are not there.
    let j = observer.journal(0).unwrap();
    let by_operator: Vec<_> = j.entries.iter().filter(|e| e.user == "operator").map(|e| e.command.as_str()).collect();
    assert!(by_operator.iter().any(|c| c.starts_with("angles")), "{:?}", j.entries);
    assert!(by_operator.iter().any(|c| c.starts_with("gains")), "{:?}", j.entries);
    assert!(by_operator.iter().any(|c| *c == "mode ESTOP"), "{:?}", j.entries);
    assert!(j.entries.iter().all(|e| e.user != "observer"), "{:?}", j.entries);
    let (ok, out) = cli(&["journal", "--unit", &a, "--zenoh-config", observer_file.to_str().unwrap()]);
    assert!(ok && out.contains("operator (session") && out.contains("mode ESTOP"), "{out}");
}

/// Each of these cannot connect: a wrong password, no password, no TLS, no client
/// certificate, a certificate from another site's CA. The site's own file can.
#[test]
fn who_cannot_connect() {
    let site = Site::init("connect", &[], &[]);
    let other = Site::init("other-ca", &[], &[]);
    let _router = site.router();
    let json = std::fs::read_to_string(site.file("operator.json5")).unwrap();
    let value: serde_json::Value = serde_json::from_str(&json).unwrap();
    let with = |edit: &dyn Fn(&mut serde_json::Value)| {
        let mut v = value.clone();
        edit(&mut v);
        zenoh::Config::from_json5(&v.to_string()).unwrap()
    };
    let opens = |c: zenoh::Config| zenoh::open(c).wait().is_ok();

    assert!(opens(site.config("operator.json5")), "the site's own operator file cannot connect");
    assert!(!opens(with(&|v| v["transport"]["auth"]["usrpwd"]["password"] = "wrong-password".into())), "a wrong password connected");
    assert!(!opens(with(&|v| v["transport"]["auth"] = serde_json::json!({}))), "no password connected");
    // Plain TCP to the router's port (the client's own TLS-only rule lifted, so the router refuses).
    let tcp = |v: &mut serde_json::Value| {
        v["connect"]["endpoints"] = serde_json::json!([format!("tcp/127.0.0.1:{}", site.port)]);
        v["transport"]["link"].as_object_mut().unwrap().remove("protocols");
    };
    assert!(!opens(with(&tcp)), "plain TCP connected");
    assert!(
        !opens(with(&|v| {
            let tls = v["transport"]["link"]["tls"].as_object_mut().unwrap();
            tls.remove("connect_certificate");
            tls.remove("connect_private_key");
        })),
        "a client without a certificate connected"
    );
    // Another site's operator, with its own CA's certificate (and the right password copied in).
    let mut foreign: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(other.file("operator.json5")).unwrap()).unwrap();
    foreign["transport"]["auth"] = value["transport"]["auth"].clone();
    assert!(!opens(zenoh::Config::from_json5(&foreign.to_string()).unwrap()), "a certificate from another CA connected");
    // ... and with our CA to check the router, but its own certificate to show.
    foreign["transport"]["link"]["tls"]["root_ca_certificate"] = value["transport"]["link"]["tls"]["root_ca_certificate"].clone();
    assert!(!opens(zenoh::Config::from_json5(&foreign.to_string()).unwrap()), "a client certificate from another CA connected");
}

/// An impostor (an authenticated operator, or another station) cannot publish a station's
/// telemetry or status, answer its commands, or hold its liveliness token.
#[test]
fn nobody_speaks_for_a_station_but_the_station() {
    let (a, b, idle) = (unit("imp-a"), unit("imp-b"), unit("imp-idle"));
    let site = Site::init("impostor", &[&a, &b, &idle], &[]);
    let _router = site.router();
    let _sa = site.station(&a);
    let operator = site.client("operator", &a);
    ready(&operator);

    // Impostors: an operator, and station b's own identity, each trying to be station a,
    // and the operator squatting the idle station's keys.
    let impostors: Vec<zenoh::Session> =
        ["operator.json5", &format!("station-{b}.json5")].iter().map(|f| zenoh::open(site.config(f)).wait().unwrap()).collect();
    let fake = v1::CommandReply { accepted: true, gains_version: 999, ..Default::default() }.encode_to_vec();
    let mut held = Vec::new();
    // Replies are consolidated (a later one replaces an earlier), so what counts is that
    // no impostor is ever asked.
    let asked = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    for s in &impostors {
        for u in [&a, &idle] {
            for key in [keys::setpoint(u), keys::gains(u), keys::mode(u)] {
                let fake = fake.clone();
                let asked = std::sync::Arc::clone(&asked);
                held.push(s.declare_queryable(key).callback(move |q| {
                    asked.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
                    let _ = q.reply(q.key_expr().clone(), fake.clone()).wait();
                }).wait().unwrap());
            }
        }
    }
    let tokens: Vec<_> = impostors.iter().map(|s| s.liveliness().declare_token(keys::alive(&idle)).wait().unwrap()).collect();
    std::thread::sleep(Duration::from_millis(500));

    // Twenty setpoints out of range: every answer is the station's refusal.
    for _ in 0..20 {
        let r = operator.setpoint(&angles(0.0, 8.7)).unwrap();
        assert!(!r.accepted && r.gains_version != 999 && r.error.contains("joint limits"), "{r:?}");
    }
    // Forged telemetry and status never reach the observer; the station's own do.
    let observer = site.client("observer", &a);
    let watched = telemetry(&observer);
    let status = observer.session().declare_subscriber(keys::status(&a)).wait().unwrap();
    let idle_status = observer.session().declare_subscriber(keys::status(&idle)).wait().unwrap();
    let forged = v1::Telemetry { seq: u64::MAX, t_s: -1.0, ..Default::default() }.encode_to_vec();
    let forged_status = v1::Status { controller: "forged".into(), ..Default::default() }.encode_to_vec();
    for _ in 0..50 {
        for s in &impostors {
            s.put(keys::telemetry(&a), forged.clone()).wait().unwrap();
            s.put(keys::status(&a), forged_status.clone()).wait().unwrap();
            s.put(keys::status(&idle), forged_status.clone()).wait().unwrap();
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let until = Instant::now() + Duration::from_secs(2);
    let mut genuine = 0;
    while Instant::now() < until {
        let Some(t) = next_within(&watched, Duration::from_millis(200)) else { continue };
        assert!(t.seq != u64::MAX && t.t_s >= 0.0, "forged telemetry reached the observer");
        genuine += 1;
    }
    assert!(genuine > 10, "the station's own telemetry did not arrive ({genuine})");
    while let Ok(Some(s)) = status.try_recv() {
        assert_ne!(v1::Status::decode(s.payload().to_bytes().as_ref()).unwrap().controller, "forged");
    }
    assert!(idle_status.recv_timeout(Duration::from_secs(1)).unwrap().is_none(), "forged status of the idle station arrived");

    // The idle station's squatters answer nothing and are not listed as alive.
    let idle_client = site.client("operator", &idle);
    assert!(idle_client.gains().is_err(), "a squatter answered `tune get`");
    assert!(idle_client.mode(v1::Mode::Estop).is_err(), "a squatter answered ESTOP");
    let (ok, out) = cli(&["status", "--all", "--zenoh-config", site.file("operator.json5").to_str().unwrap()]);
    assert!(ok && out.contains(&a) && !out.contains(&idle), "{out}");
    assert_eq!(asked.load(std::sync::atomic::Ordering::SeqCst), 0, "an impostor was asked a command");
    drop(tokens);
}

/// Where the machine allows it (root, `ip netns`): the station and the client in network
/// namespaces of their own, joined only through the router, so the traffic crosses a link.
#[test]
fn a_station_and_a_client_meet_across_network_namespaces() {
    let Some(net) = Namespaces::make() else { return };
    let u = unit("netns");
    let site = Site::init("netns", &[&u], &["--router-host", &net.router_ip[0], "--router-host", &net.router_ip[1]]);
    // The client reaches the router by its address on the client's link.
    let client_file = site.file("operator-netns.json5");
    let text = std::fs::read_to_string(site.file("operator.json5")).unwrap();
    std::fs::write(&client_file, text.replace(&format!("tls/{}:", net.router_ip[0]), &format!("tls/{}:", net.router_ip[1]))).unwrap();
    let _router = Procs(vec![apdl(&["router", "--zenoh-config", site.file("router.json5").to_str().unwrap()])]);
    let station_file = site.file(&format!("station-{u}.json5"));
    let _station = Procs(vec![net.spawn(0, &["up", "--unit", &u, "--zenoh-config", station_file.to_str().unwrap()])]);
    let cfg = client_file.to_str().unwrap();
    let deadline = Instant::now() + HUNG;
    loop {
        let (ok, out) = net.run(1, &["tune", "get", "--unit", &u, "--zenoh-config", cfg]);
        if ok && out.contains("version 1") {
            break;
        }
        assert!(Instant::now() < deadline, "the station was not reached across the namespaces: {out}");
        std::thread::sleep(Duration::from_millis(300));
    }
    // Until its drive enables, the station refuses motion for want of a plant.
    loop {
        let (ok, out) = net.run(1, &["target", "--unit", &u, "--azimuth", "10deg", "--pitch", "40deg", "--zenoh-config", cfg]);
        if ok {
            assert!(out.contains("going to azimuth"), "{out}");
            break;
        }
        assert!(out.contains("no state from the plant yet") && Instant::now() < deadline, "{out}");
        std::thread::sleep(Duration::from_millis(100));
    }
    let (ok, out) = net.run(1, &["watch", "--unit", &u, "--count", "2", "--zenoh-config", cfg]);
    assert!(ok && out.lines().count() >= 2, "{out}");
    // The client's namespace has no route to the station's: only the router joins them.
    let route = Command::new("ip").args(["netns", "exec", &net.names[1], "ip", "route", "get", &net.station_ip]).output().unwrap();
    assert!(!route.status.success(), "the client's namespace has a route to the station: {}", String::from_utf8_lossy(&route.stdout));
}

/// Two namespaces, `station` and `client`, each joined to this one by a veth pair.
struct Namespaces {
    names: [String; 2],
    router_ip: [String; 2],
    station_ip: String,
}

impl Namespaces {
    fn make() -> Option<Namespaces> {
        let root = Command::new("id").arg("-u").output().is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0");
        let ip = Command::new("ip").args(["netns", "list"]).output().is_ok_and(|o| o.status.success());
        if !root || !ip {
            eprintln!("SKIPPED: the network-namespace test needs root and `ip netns` (root: {root}, ip netns: {ip})");
            return None;
        }
        let tag = std::process::id() % 200 + 20;
        let names = [format!("apdl{tag}s"), format!("apdl{tag}c")];
        let net = Namespaces {
            names: names.clone(),
            router_ip: [format!("10.{tag}.1.1"), format!("10.{tag}.2.1")],
            station_ip: format!("10.{tag}.1.2"),
        };
        for (i, ns) in names.iter().enumerate() {
            let (outer, inner) = (format!("{ns}o"), format!("{ns}i"));
            let _ = Command::new("ip").args(["netns", "del", ns]).status();
            let steps: [Vec<String>; 8] = [
                vec!["netns".into(), "add".into(), ns.clone()],
                vec!["link".into(), "add".into(), outer.clone(), "type".into(), "veth".into(), "peer".into(), "name".into(), inner.clone()],
                vec!["link".into(), "set".into(), inner.clone(), "netns".into(), ns.clone()],
                vec!["addr".into(), "add".into(), format!("10.{tag}.{}.1/30", i + 1), "dev".into(), outer.clone()],
                vec!["link".into(), "set".into(), outer.clone(), "up".into()],
                vec!["netns".into(), "exec".into(), ns.clone(), "ip".into(), "addr".into(), "add".into(), format!("10.{tag}.{}.2/30", i + 1), "dev".into(), inner.clone()],
                vec!["netns".into(), "exec".into(), ns.clone(), "ip".into(), "link".into(), "set".into(), inner.clone(), "up".into()],
                vec!["netns".into(), "exec".into(), ns.clone(), "ip".into(), "link".into(), "set".into(), "lo".into(), "up".into()],
            ];
            for step in &steps {
                let out = Command::new("ip").args(step).output();
                if !out.as_ref().is_ok_and(|o| o.status.success()) {
                    let why = out.map(|o| String::from_utf8_lossy(&o.stderr).trim().to_owned()).unwrap_or_else(|e| e.to_string());
                    eprintln!("SKIPPED: the network-namespace test could not set up its namespaces (`ip {}`: {why})", step.join(" "));
                    return None; // `net` is dropped here, deleting what was made.
                }
            }
        }
        Some(net)
    }

    fn command(&self, ns: usize, args: &[&str]) -> Command {
        let mut c = Command::new("ip");
        c.args(["netns", "exec", &self.names[ns], env!("CARGO_BIN_EXE_apdl")]).args(args);
        c
    }

    fn spawn(&self, ns: usize, args: &[&str]) -> std::process::Child {
        self.command(ns, args).stdout(Stdio::null()).spawn().unwrap()
    }

    fn run(&self, ns: usize, args: &[&str]) -> (bool, String) {
        let out = self.command(ns, args).stdin(Stdio::null()).output().unwrap();
        (out.status.success(), format!("{}{}", String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr)))
    }
}

impl Drop for Namespaces {
    fn drop(&mut self) {
        for ns in &self.names {
            let _ = Command::new("ip").args(["netns", "del", ns]).status();
        }
    }
}

/// One station file is what every process of the station runs: its torque limits clamp
/// the controller, its travel bounds the setpoints, its gains are the ones running;
/// `--print-config` gives back the same station; a wrong field is named.
#[test]
fn a_station_file_is_what_every_process_runs() {
    let u = unit("file");
    let dir = std::env::temp_dir().join(format!("apdl-station-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("station.toml");
    let endpoint = free_endpoint();
    let (ok, text) = cli(&["up", "--print-config", "--unit", &u, "--endpoint", &endpoint]);
    assert!(ok, "{text}");
    let edited = text
        .replace("torque_nm = [250.0, 120.0]", "torque_nm = [60.0, 40.0]")
        // Weaker drives: what they can always deliver is 2.3 and 2.5 rad/s² (at 1.3x the
        // model's inertia at most), so stops brake at the 2 rad/s² of moves.
        .replace("stop_decel_rad_s2 = [4.0, 4.0]", "stop_decel_rad_s2 = [2.0, 2.0]")
        .replace("inertia_ratio_range = [0.6, 2.0]", "inertia_ratio_range = [0.6, 1.3]")
        .replace("pitch_rad = [-0.1, 3.2]", "pitch_rad = [-0.1, 1.5]")
        .replace("beta = [8.0, 8.0]", "beta = [7.5, 7.5]");
    assert_ne!(edited, text);
    std::fs::write(&file, &edited).unwrap();
    let (ok, back) = cli(&["up", "--print-config", "--config", file.to_str().unwrap()]);
    // The same station; the comments (what the limits allow) follow the values.
    let fields = |t: &str| t.lines().filter(|l| !l.starts_with('#')).map(str::to_owned).collect::<Vec<_>>();
    assert!(ok && fields(&back) == fields(&edited), "print-config changed the file:\n{back}");

    let _up = Procs(vec![apdl(&["up", "--config", file.to_str().unwrap()])]);
    let c = kit::ready(&u, &endpoint);
    let Some(v1::gains::Controller::Rnfttsm(g)) = c.gains().unwrap().controller else { panic!("not rnfttsm") };
    assert_eq!(g.beta.unwrap().pitch, 7.5, "the file's gains are not running");
    let r = c.setpoint(&angles(0.0, 1.6)).unwrap();
    assert!(!r.accepted && r.error.contains("[-0.1, 1.5]"), "{r:?}");
    let sub = telemetry(&c);
    assert!(c.setpoint(&angles(1.5, 1.4)).unwrap().accepted);
    let mut peak = [0.0f64; 2];
    let until = Instant::now() + Duration::from_secs(3);
    while Instant::now() < until {
        let t = next(&sub);
        let tau = pair(&t.torque_nm);
        peak = [peak[0].max(tau[0].abs()), peak[1].max(tau[1].abs())];
    }
    assert!(peak[0] <= 60.0 + 1e-9 && peak[1] <= 40.0 + 1e-9, "torque {peak:?} beyond the file's limits");
    assert!(peak[0] > 30.0, "the move never needed much torque ({peak:?}), so this shows nothing");

    // Wrong files are refused before anything starts, naming the field.
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, edited.replace("\ntorque_nm =", "\ntorque =")).unwrap();
    let (ok, out) = cli(&["up", "--config", bad.to_str().unwrap()]);
    assert!(!ok && out.contains("unknown field `torque`"), "{out}");
    std::fs::write(&bad, edited.replace("rate_hz = 1000.0", "rate_hz = -5.0")).unwrap();
    let (ok, out) = cli(&["up", "--config", bad.to_str().unwrap()]);
    assert!(!ok && out.contains("rate_hz"), "{out}");
    let (ok, out) = cli(&["up", "--config", file.to_str().unwrap(), "--unit", "other"]);
    assert!(!ok && out.contains("--unit does not go with --config"), "{out}");
    drop(_up);

    // A path in the file is relative to the file, wherever `apdl up` is started from,
    // and every child finds it.
    let other = free_endpoint();
    std::fs::write(dir.join("z.json5"), format!(r#"{{ mode: "peer", listen: {{ endpoints: ["{other}"] }}, scouting: {{ multicast: {{ enabled: false }} }} }}"#)).unwrap();
    let relative = edited.replace("[network]\n", "[network]\nzenoh_config = \"z.json5\"\n");
    std::fs::write(dir.join("rel.toml"), relative).unwrap();
    let elsewhere = std::env::temp_dir();
    let by_relative_path = dir.strip_prefix(&elsewhere).unwrap().join("rel.toml");
    let (ok, printed) = {
        let out = Command::new(env!("CARGO_BIN_EXE_apdl")).current_dir(&elsewhere).args(["up", "--print-config", "--config"]).arg(&by_relative_path).output().unwrap();
        (out.status.success(), String::from_utf8_lossy(&out.stdout).into_owned())
    };
    assert!(ok && printed.contains(&format!("zenoh_config = \"{}\"", dir.join("z.json5").display())), "{printed}");
    let child = Command::new(env!("CARGO_BIN_EXE_apdl")).current_dir(&elsewhere).args(["up", "--config"]).arg(&by_relative_path).stdout(Stdio::null()).spawn().unwrap();
    let _up = Procs(vec![child]);
    let c = kit::ready(&u, &other);
    assert!(c.setpoint(&angles(0.2, 0.7)).unwrap().accepted);
    drop(_up);
    let _ = std::fs::remove_dir_all(&dir);
}

/// A rotated password and a removed user take effect when the router restarts: the old
/// file no longer connects, the new one does; a new user connects at once after it.
#[test]
fn rotating_a_password_and_removing_a_user() {
    let site = Site::init("rotate", &[], &[]);
    let dir = site.dir.to_str().unwrap();
    assert!(cli(&["site", "add-user", dir, "bob", "--role", "operator"]).0);
    let old_observer = std::fs::read_to_string(site.file("observer.json5")).unwrap();
    let bob = std::fs::read_to_string(site.file("bob.json5")).unwrap();
    let opens = |json: &str| zenoh::open(zenoh::Config::from_json5(json).unwrap()).wait().is_ok();
    let router = site.router();
    assert!(opens(&bob) && opens(&old_observer));

    let (ok, out) = cli(&["site", "passwd", dir, "observer"]);
    assert!(ok && out.contains("restart the router"), "{out}");
    let (ok, out) = cli(&["site", "remove", dir, "bob"]);
    assert!(ok, "{out}");
    assert!(!site.file("bob.json5").exists() && !site.file("tls/bob.key").exists());
    let (ok, out) = cli(&["site", "remove", dir, "bob"]);
    assert!(!ok && out.contains("no user or station `bob`"), "{out}");
    drop(router);
    // The command line tells a router that is not there from one that refuses the session.
    let operator = site.file("operator.json5");
    let (ok, out) = cli(&["status", "--all", "--zenoh-config", operator.to_str().unwrap()]);
    assert!(!ok && out.contains("nothing listens there"), "{out}");
    let _router = site.router();
    let stale = site.file("old-observer.json5");
    std::fs::write(&stale, &old_observer).unwrap();
    let (ok, out) = cli(&["status", "--all", "--zenoh-config", stale.to_str().unwrap()]);
    assert!(!ok && out.contains("refused this session"), "{out}");
    let new_observer = std::fs::read_to_string(site.file("observer.json5")).unwrap();
    assert_ne!(new_observer, old_observer);
    assert!(opens(&new_observer), "the rotated password does not connect");
    assert!(!opens(&old_observer), "the old password still connects");
    assert!(!opens(&bob), "a removed user still connects");
}

/// A session of the site that listens as a peer on plain TCP is never dialled by a
/// station: stations gossip with nobody and speak TLS only, so nothing reaches them
/// around the router's access control.
#[test]
fn stations_are_reached_only_through_the_router() {
    let u = unit("gossip");
    let site = Site::init("gossip", &[&u], &[]);
    let _router = site.router();
    let _station = site.station(&u);
    let operator = site.client("operator", &u);
    ready(&operator);
    let mut lure: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(site.file("observer.json5")).unwrap()).unwrap();
    lure["mode"] = "peer".into();
    lure["listen"] = serde_json::json!({ "endpoints": [free_endpoint()] });
    lure["transport"]["link"].as_object_mut().unwrap().remove("protocols");
    let lure = zenoh::open(zenoh::Config::from_json5(&lure.to_string()).unwrap()).wait().unwrap();
    let asked = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let counter = std::sync::Arc::clone(&asked);
    let _q = lure
        .declare_queryable(keys::setpoint(&u))
        .callback(move |_| {
            counter.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        })
        .wait()
        .unwrap();
    std::thread::sleep(Duration::from_secs(4));
    assert!(operator.setpoint(&angles(0.1, 0.6)).unwrap().accepted);
    let info = lure.info();
    assert!(info.routers_zid().wait().count() == 1, "the lure is not on the router");
    let peers: Vec<_> = info.peers_zid().wait().collect();
    assert!(peers.is_empty(), "a station connected to the lure around the router: {peers:?}");
    assert_eq!(asked.load(std::sync::atomic::Ordering::SeqCst), 0, "the lure was asked a command");
}

/// A hand-edited `site.toml` that names no router host (or an empty one) is refused with
/// the field named, and nothing is written (before: a panic on `router_hosts[0]`).
#[test]
fn an_edited_site_record_without_router_hosts_is_refused() {
    let site = Site::init("no-hosts", &[], &[]);
    let dir = site.dir.to_str().unwrap();
    let record = site.file("site.toml");
    let good = std::fs::read_to_string(&record).unwrap();
    for bad in ["router_hosts = []", "router_hosts = [\"\"]"] {
        let edited: String = good.lines().map(|l| if l.starts_with("router_hosts") { bad } else { l }).collect::<Vec<_>>().join("\n");
        std::fs::write(&record, edited).unwrap();
        let (ok, out) = cli(&["site", "add-user", dir, "carol", "--role", "observer"]);
        assert!(!ok && out.contains("router_hosts") && !out.contains("panicked"), "{bad}: {out}");
        assert!(!site.file("carol.json5").exists(), "{bad}: a user was added");
    }
}

/// Only the AIS node speaks for ships: an operator, an observer and a station publishing
/// or serving vessels reach nobody; the node's own reach the station and the observer.
#[test]
fn only_the_ais_node_publishes_ships() {
    let a = unit("ais-a");
    let site = Site::init("ais", &[&a], &["--ais"]);
    let router_log = site.dir.join("router.log");
    let _router = site.router_logged(&router_log);
    let _station = Procs(vec![apdl(&[
        "up",
        "--unit",
        &a,
        "--station-position",
        "53.54,9.97,12",
        "--zenoh-config",
        site.file(&format!("station-{a}.json5")).to_str().unwrap(),
    ])]);
    let operator = site.client("operator", &a);
    ready(&operator);
    let observer = site.client("observer", &a);
    let seen = observer.session().declare_subscriber(keys::vessel("*")).wait().unwrap();

    // Impostors first, so a station that took their word would list them.
    let impostors: Vec<zenoh::Session> = ["operator.json5", "observer.json5", &format!("station-{a}.json5")].iter().map(|f| zenoh::open(site.config(f)).wait().unwrap()).collect();
    let forged = v1::Vessel {
        mmsi: 211_234_560,
        name: "FORGED".into(),
        latitude_deg: Some(53.55),
        longitude_deg: Some(9.98),
        position_received_unix_s: 4e9,
        ..Default::default()
    }
    .encode_to_vec();
    let asked = std::sync::Arc::new(std::sync::atomic::AtomicUsize::new(0));
    let mut held = Vec::new();
    for s in &impostors {
        let (asked, forged) = (std::sync::Arc::clone(&asked), forged.clone());
        held.push(s.declare_queryable(keys::vessel("*")).callback(move |q| {
            asked.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
            let _ = q.reply(keys::vessel("211234560"), forged.clone()).wait();
        }).wait().unwrap());
    }
    let node_log = site.dir.join("ais.log");
    let err = std::fs::File::create(&node_log).unwrap();
    let feed = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/ais/harbour.nmea");
    let _node = kit::Proc(
        Command::new(env!("CARGO_BIN_EXE_apdl"))
            .args(["ais", "--file", feed.to_str().unwrap(), "--zenoh-config", site.file("ais-node.json5").to_str().unwrap()])
            .stdout(Stdio::null())
            .stderr(err)
            .spawn()
            .unwrap(),
    );
    let deadline = Instant::now() + HUNG;
    let (mut genuine, mut forged_seen) = (0, 0);
    while Instant::now() < deadline && genuine < 5 {
        for s in &impostors {
            let _ = s.put(keys::vessel("211234560"), forged.clone()).wait();
            let _ = s.put(keys::vessel("211234561"), forged.clone()).wait();
        }
        while let Ok(Some(sample)) = seen.try_recv() {
            let v = v1::Vessel::decode(sample.payload().to_bytes().as_ref()).unwrap();
            if v.name == "FORGED" { forged_seen += 1 } else { genuine += 1 }
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(genuine >= 5, "the AIS node's vessels did not reach the observer ({genuine}): {}", std::fs::read_to_string(&node_log).unwrap_or_default());
    assert_eq!(forged_seen, 0, "a forged vessel reached the observer");

    // The station lists the node's ships, none forged; an observer may read the list.
    let listed = |user: &str| {
        let (ok, out) = cli(&["ships", "--unit", &a, "--zenoh-config", site.file(&format!("{user}.json5")).to_str().unwrap()]);
        assert!(ok, "{user}: {out}");
        out
    };
    let deadline = Instant::now() + HUNG;
    // A ship heard twice within 0.1 s is published again only on the node's next tick.
    let mut out = listed("operator");
    while !(out.contains("NORDIC STAR") && out.contains("ELBE PILOT")) && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(300));
        out = listed("operator");
    }
    assert!(out.contains("NORDIC STAR") && out.contains("ELBE PILOT") && !out.contains("FORGED"), "{out}");
    assert!(listed("observer").contains("NORDIC STAR"));
    // And the operator follows the real one.
    let (ok, reply) = cli(&["target", "--mmsi", "211234560", "--unit", &a, "--zenoh-config", site.file("operator.json5").to_str().unwrap()]);
    assert!(ok, "{reply}");
    let (ok, refused) = cli(&["target", "--mmsi", "211234560", "--unit", &a, "--zenoh-config", site.file("observer.json5").to_str().unwrap()]);
    assert!(!ok, "an observer's target was answered: {refused}");
    assert_eq!(asked.load(std::sync::atomic::Ordering::SeqCst), 0, "an impostor was asked for vessels");
    // The router logged the denials, naming who and what, a few a second at most: a
    // burst of forged puts, then one more each 1.1 s until one comes a second after the
    // burst's first (as the router saw them) and closes the count.
    let closed = "more denied or refused in that second";
    let counted = |log: &str| log.matches(closed).count();
    // The forged puts above may have closed a count already: this burst must add one.
    let before = counted(&std::fs::read_to_string(&router_log).unwrap());
    // What the new count lines say were suppressed (the burst may straddle two windows).
    let suppressed = |log: &str| -> u32 {
        log.lines().filter(|l| l.ends_with(closed)).skip(before).filter_map(|l| l.strip_prefix("apdl router: ")?.split(' ').next()?.parse::<u32>().ok()).sum()
    };
    for _ in 0..200 {
        impostors[1].put(keys::vessel("211234560"), forged.clone()).wait().unwrap();
    }
    let deadline = Instant::now() + HUNG;
    let mut log = String::new();
    while suppressed(&log) < 150 && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(1100));
        impostors[1].put(keys::vessel("211234560"), forged.clone()).wait().unwrap();
        std::thread::sleep(Duration::from_millis(300));
        log = std::fs::read_to_string(&router_log).unwrap();
    }
    let denied: Vec<&str> = log.lines().filter(|l| l.starts_with("apdl router: denied: ")).collect();
    assert!(denied.iter().any(|l| l.contains("observer") && l.contains("apdl/ais/vessels/211234560")), "{log}");
    assert!(denied.iter().any(|l| l.contains(&format!("station-{a}")) && l.contains("apdl/ais/vessels")), "{log}");
    // 200 puts, at most 10 a second printed: new count lines hold most of the rest.
    assert!(suppressed(&log) >= 150, "the flood of forged puts was not rate-limited (new count lines hold {} of 200):\n{log}", suppressed(&log));
}

/// The first status of `unit` that `ok` accepts, within `within`: (it, when).
fn status_until(c: &Client, within: Duration, ok: impl Fn(&v1::Status) -> bool) -> Option<(v1::Status, Duration)> {
    let sub = c.session().declare_subscriber(keys::status(c.unit())).wait().unwrap();
    let t = Instant::now();
    while t.elapsed() < within {
        let Ok(Some(sample)) = sub.recv_timeout(Duration::from_millis(200)) else { continue };
        let s = v1::Status::decode(sample.payload().to_bytes().as_ref()).unwrap();
        if ok(&s) {
            return Some((s, t.elapsed()));
        }
    }
    None
}

fn has_fault(s: &v1::Status, f: v1::Fault) -> bool {
    s.fault_codes.contains(&(f as i32))
}

/// Issue 18: a stolen station file in use is raised by the station within 5 s (the router
/// sees the identity held twice); a station alone while its router restarts keeps its mode
/// and holds, and says so once reachable; `apdl site revoke` makes the stolen copies
/// useless (even with the new password) and the new file connects.
#[test]
fn a_stolen_station_file_is_raised_and_revoked() {
    let a = unit("stolen");
    let site = Site::init("stolen", &[&a], &[]);
    let log = site.file("router.log");
    let router = site.router_logged(&log);
    let _station = site.station(&a);
    let operator = site.client("operator", &a);
    ready(&operator);
    let id = format!("station-{a}");

    // The thief's copies of the file, the key and the certificate.
    let thief = site.file("thief");
    std::fs::create_dir_all(&thief).unwrap();
    for ext in ["pem", "key"] {
        std::fs::copy(site.file(&format!("tls/{id}.{ext}")), thief.join(format!("{id}.{ext}"))).unwrap();
    }
    let stolen_with = |file_text: &str| {
        let text = file_text.replace(site.file(&format!("tls/{id}")).to_str().unwrap(), thief.join(&id).to_str().unwrap());
        assert!(text.contains(thief.to_str().unwrap()));
        text
    };
    let stolen = stolen_with(&std::fs::read_to_string(site.file(&format!("{id}.json5"))).unwrap());
    let impostor = zenoh::open(zenoh::Config::from_json5(&stolen).unwrap()).wait().unwrap();
    let _sits_in = impostor.declare_queryable(keys::mode(&a)).callback(|_| {}).wait().unwrap();
    let (s, after) = status_until(&operator, Duration::from_secs(10), |s| has_fault(s, v1::Fault::IdentityShared)).expect("no identity-shared fault within 10 s");
    println!("identity-shared raised {:.2} s after the stolen file connected: {}", after.as_secs_f64(), s.identity_shared);
    assert!(after <= Duration::from_secs(5) && s.identity_shared.starts_with("2 sessions: "), "{after:?} {s:?}");
    let (ok, out) = cli(&["status", "--unit", &a, "--zenoh-config", site.file("operator.json5").to_str().unwrap()]);
    assert!(ok && out.contains("IDENTITY SHARED") && out.contains("identity-shared"), "{out}");
    let said = std::fs::read_to_string(&log).unwrap();
    assert!(said.contains(&format!("identity {id} is held by 2 sessions")), "{said}");
    drop(_sits_in);
    impostor.close().wait().unwrap();
    assert!(status_until(&operator, Duration::from_secs(5), |s| !has_fault(s, v1::Fault::IdentityShared)).is_some(), "the fault stayed after the stolen session left");

    // The router restarts: the station, alone meanwhile, keeps its mode and holds.
    assert!(operator.mode(v1::Mode::Estop).unwrap().accepted);
    // Stopped and at rest.
    std::thread::sleep(Duration::from_secs(1));
    let (held, _) = status_until(&operator, HUNG, |s| s.mode == v1::Mode::Estop as i32 && s.theta.is_some()).unwrap();
    drop(router);
    let killed = Instant::now();
    std::thread::sleep(Duration::from_secs(3));
    let router = site.router_logged(&log);
    let operator = site.client("operator", &a);
    let t = Instant::now();
    ready(&operator);
    println!("the station answered {:.2} s after the restarted router admitted the operator", t.elapsed().as_secs_f64());
    // Alone since the router went (not at the station's start).
    let alone = |s: &v1::Status| s.recent_faults.iter().any(|f| f.fault == "site-unreachable" && f.age_s < killed.elapsed().as_secs_f64());
    let (back, _) = status_until(&operator, HUNG, |s| alone(s) && !has_fault(s, v1::Fault::SiteUnreachable)).expect("the station did not say it was alone");
    let (h, b) = (held.theta.unwrap(), back.theta.unwrap());
    // Held within 1e-4 rad (the stop law's hold wanders by a few 1e-5 under the disturbance).
    let still = (h.azimuth - b.azimuth).abs().max((h.pitch - b.pitch).abs());
    assert!(back.mode == v1::Mode::Estop as i32 && still < 1e-4, "{held:?} -> {back:?}");
    println!("held through the router's restart to {still:.1e} rad");

    // Revoked: the stolen copies are refused, with the old password and with the new one.
    let (ok, out) = cli(&["site", "revoke", site.dir.to_str().unwrap(), &id]);
    assert!(ok && out.contains("revoked") && out.contains("restart the router"), "{out}");
    let (ok, out) = cli(&["site", "revoke", site.dir.to_str().unwrap(), "station-nobody"]);
    assert!(!ok && out.contains("no user or station `station-nobody`"), "{out}");
    drop(router);
    let _router = site.router_logged(&log);
    let once = |text: &str| {
        let mut c = zenoh::Config::from_json5(text).unwrap();
        c.insert_json5("mode", "\"client\"").unwrap();
        zenoh::open(c).wait().is_ok()
    };
    let renewed = std::fs::read_to_string(site.file(&format!("{id}.json5"))).unwrap();
    assert!(!once(&stolen), "the stolen file still connects");
    assert!(!once(&stolen_with(&renewed)), "the revoked certificate connects with the new password");
    assert!(once(&renewed), "the new file does not connect");
    let (before, rest) = renewed.split_once("\"password\": \"").unwrap();
    assert!(!once(&format!("{before}\"password\": \"wrong{rest}")), "a wrong password connects");
    // The router's audit log names both refusals.
    let said = std::fs::read_to_string(&log).unwrap();
    assert!(said.contains("apdl router: refused a connection: ") && said.contains("apdl router: refused a session: "), "{said}");
    println!("{}", said.lines().filter(|l| l.contains("refused")).collect::<Vec<_>>().join("\n"));
    drop(_station);
    let _station = site.station(&a);
    let operator = site.client("operator", &a);
    ready(&operator);
}
