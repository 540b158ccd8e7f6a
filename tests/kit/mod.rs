//! The system tests' kit: real `apdl` processes tracked by their handles, free ports, a
//! Zenoh client on loopback, and the protobuf messages they send. Every test binary uses
//! this one copy.
#![allow(dead_code, unused_imports)]

mod ports;

use std::path::PathBuf;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

pub use apdl_runtime::process::child_of;
pub use ports::{free_endpoint, free_port};

use apdl_api::{Message, keys, v1};
use apdl_bridge::client::Client;
use apdl_bridge::config::connecting;
use zenoh::Wait;

/// Longer than anything should take here, even on a loaded machine.
pub const HUNG: Duration = Duration::from_secs(40);

/// Processes that are stopped (and woken first, if a test paused them) when dropped.
pub struct Procs(pub Vec<Child>);

impl Drop for Procs {
    fn drop(&mut self) {
        // Only those still running: a reaped pid may already name another process.
        for c in &mut self.0 {
            if !matches!(c.try_wait(), Ok(None)) {
                continue;
            }
            let _ = Command::new("kill").args(["-CONT", &c.id().to_string()]).status();
            apdl_runtime::process::terminate(c.id());
            let _ = c.wait();
        }
    }
}

/// One process, signalled and awaited by its handle; killed if still running when dropped.
pub struct Proc(pub Child);

impl Proc {
    pub fn start(args: &[&str]) -> Self {
        Self(Command::new(env!("CARGO_BIN_EXE_apdl")).args(args).spawn().expect("spawn apdl"))
    }
    pub fn signal(&self, sig: &str) {
        signal(self.0.id(), sig);
    }
    pub fn sigkill(&mut self) {
        apdl_runtime::process::kill(self.0.id());
        let _ = self.0.wait();
    }
    pub fn sigterm(mut self) -> ExitStatus {
        apdl_runtime::process::terminate(self.0.id());
        let deadline = Instant::now() + HUNG;
        loop {
            if let Some(s) = self.0.try_wait().unwrap() {
                return s;
            }
            assert!(Instant::now() < deadline, "did not stop on SIGTERM");
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if matches!(self.0.try_wait(), Ok(None)) {
            self.sigkill();
        }
    }
}

/// A unit name of this test process.
pub fn unit(name: &str) -> String {
    format!("s{}-{name}", std::process::id())
}

pub fn apdl(args: &[&str]) -> Child {
    Command::new(env!("CARGO_BIN_EXE_apdl")).args(args).stdout(Stdio::null()).spawn().unwrap()
}

/// A client of `unit` once its controller has reported its gains through the bridge.
pub fn ready(unit: &str, endpoint: &str) -> Client {
    let client = Client::open(connecting(endpoint).unwrap(), unit).unwrap();
    client.wait_for_station(HUNG).unwrap();
    client
}

/// A station started by `apdl up` on its own unit and a free port, stopped when dropped.
pub struct Station {
    pub procs: Procs,
    pub client: Client,
    pub unit: String,
    pub endpoint: String,
}

/// `apdl up` on its own unit and a free port, with `extra` options, once it answers.
pub fn up_with(name: &str, extra: &[&str]) -> Station {
    let unit = unit(name);
    let endpoint = free_endpoint();
    let mut args = vec!["up", "--unit", &unit, "--endpoint", &endpoint];
    args.extend_from_slice(extra);
    let procs = Procs(vec![apdl(&args)]);
    let client = ready(&unit, &endpoint);
    Station { procs, client, unit, endpoint }
}

pub fn up(name: &str) -> Station {
    up_with(name, &[])
}

/// `apdl up --config FILE` with the unit, `top` (keys before any table), `sections` (TOML
/// tables) and `network` (keys of its `[network]` besides the endpoint), once it answers;
/// and the file's folder.
pub fn up_from_file(name: &str, top: &str, sections: &str, network: &str) -> (Station, PathBuf) {
    let unit = unit(name);
    let endpoint = free_endpoint();
    let dir = std::env::temp_dir().join(format!("apdl-test-{unit}"));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("station.toml");
    std::fs::write(&file, format!("unit = \"{unit}\"\n{top}\n{sections}\n[network]\nendpoint = \"{endpoint}\"\n{network}\n")).unwrap();
    let procs = Procs(vec![apdl(&["up", "--config", file.to_str().unwrap()])]);
    let client = ready(&unit, &endpoint);
    (Station { procs, client, unit, endpoint }, dir)
}

/// The pid of `parent`'s child running `apdl <role>`, once it has started.
pub fn started_child(parent: u32, role: &str) -> u32 {
    let deadline = Instant::now() + HUNG;
    loop {
        if let Some(pid) = apdl_runtime::process::child_of(parent, role) {
            return pid;
        }
        assert!(Instant::now() < deadline, "no {role} under {parent}");
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Sends `sig` (`-STOP`, `-CONT`, ...) to `pid`, which must be there.
pub fn signal(pid: u32, sig: &str) {
    assert!(Command::new("kill").args([sig, &pid.to_string()]).status().unwrap().success(), "kill {sig} {pid}");
}

/// Stops `pid` for `pause`, as a busy machine deschedules a process.
pub fn stall(pid: u32, pause: Duration) {
    signal(pid, "-STOP");
    std::thread::sleep(pause);
    signal(pid, "-CONT");
}

/// A fresh folder of this test process, named for `name`.
pub fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("apdl-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

pub type Sub = zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>;

pub fn telemetry(c: &Client) -> Sub {
    c.session().declare_subscriber(keys::telemetry(c.unit())).wait().unwrap()
}

pub fn next(sub: &Sub) -> v1::Telemetry {
    let s = sub.recv_timeout(HUNG).unwrap().expect("telemetry");
    v1::Telemetry::decode(s.payload().to_bytes().as_ref()).unwrap()
}

/// The station's (cycles, deadline misses) from its next status.
pub fn loop_counts(sub: &Sub) -> (u64, u64) {
    let st = v1::Status::decode(sub.recv_timeout(HUNG).unwrap().expect("status").payload().to_bytes().as_ref()).unwrap();
    (st.cycles, st.deadline_misses)
}

/// The station's (cycles, deadline misses) now.
pub fn counts_now(s: &Station) -> (u64, u64) {
    let status = s.client.session().declare_subscriber(keys::status(s.client.unit())).wait().unwrap();
    loop_counts(&status)
}

/// The share of the loop's deadlines missed since `before` ([`counts_now`]).
pub fn missed_since(s: &Station, before: (u64, u64)) -> f64 {
    let (cycles, misses) = counts_now(s);
    (misses - before.1) as f64 / (cycles - before.0).max(1) as f64
}

/// More than this share of deadlines missed (the VM's own floor is under 1 %), the machine
/// starved the loop: a tracking test then asserts that the ship is still kept, within
/// [`STARVED_P99`], and says how starved the loop was.
pub const STARVED: f64 = 0.05;
pub const STARVED_P99: f64 = 2e-3;

/// The next sample, or None if none comes within `within`.
pub fn next_within(sub: &Sub, within: Duration) -> Option<v1::Telemetry> {
    let s = sub.recv_timeout(within).ok()??;
    Some(v1::Telemetry::decode(s.payload().to_bytes().as_ref()).unwrap())
}

pub fn pair(a: &Option<v1::Axes>) -> [f64; 2] {
    a.as_ref().map_or([f64::NAN; 2], |a| [a.azimuth, a.pitch])
}

pub fn angles(az: f64, pitch: f64) -> v1::Setpoint {
    v1::Setpoint { kind: Some(v1::setpoint::Kind::Angles(v1::Angles { azimuth_rad: az, pitch_rad: pitch })) }
}

pub fn target(e: [f64; 3], v: [f64; 3]) -> v1::Setpoint {
    let t = v1::Target { east_m: e[0], north_m: e[1], up_m: e[2], east_mps: v[0], north_mps: v[1], up_mps: v[2] };
    v1::Setpoint { kind: Some(v1::setpoint::Kind::Target(t)) }
}

/// The RNFTTSM gains of `g` with `beta` set.
pub fn with_beta(g: &v1::Gains, beta: [f64; 2]) -> v1::Gains {
    let mut g = *g;
    if let Some(v1::gains::Controller::Rnfttsm(f)) = g.controller.as_mut() {
        f.beta = Some(v1::Axes { azimuth: beta[0], pitch: beta[1] });
    }
    g
}

pub const LIMIT: [f64; 2] = apdl_core::config::SCANNER_TORQUE_LIMIT_NM;

/// A Foxglove WebSocket client of `apdl view` on `port`, once it listens (the SDK's
/// subprotocol, as the Foxglove app asks for it).
pub fn foxglove(port: u16) -> tungstenite::WebSocket<tungstenite::stream::MaybeTlsStream<std::net::TcpStream>> {
    use tungstenite::client::IntoClientRequest;
    let mut request = format!("ws://127.0.0.1:{port}").into_client_request().unwrap();
    request.headers_mut().insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let deadline = Instant::now() + HUNG;
    loop {
        match tungstenite::connect(request.clone()) {
            Ok((ws, _)) => return ws,
            Err(tungstenite::Error::Http(r)) => panic!("the Foxglove handshake was refused: {}", r.status()),
            Err(e) => {
                assert!(Instant::now() < deadline, "apdl view did not listen: {e}");
                std::thread::sleep(Duration::from_millis(100));
            }
        }
    }
}
