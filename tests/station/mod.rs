//! What the system tests share: real `apdl` processes, a Zenoh client on loopback, and
//! the protobuf messages they send.
#![allow(dead_code)]

use std::process::{Child, Command, Stdio};
use std::time::Duration;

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
        for c in &mut self.0 {
            let _ = Command::new("kill").args(["-CONT", &c.id().to_string()]).status();
            apdl_runtime::process::terminate(c.id());
            let _ = c.wait();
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

/// `apdl up` on its own unit and port, with `extra` options.
pub fn up_with(name: &str, port: u16, extra: &[&str]) -> (Procs, Client, String) {
    let u = unit(name);
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let mut args = vec!["up", "--unit", &u, "--endpoint", &endpoint];
    args.extend_from_slice(extra);
    let procs = Procs(vec![apdl(&args)]);
    let client = ready(&u, &endpoint);
    (procs, client, u)
}

pub fn up(name: &str, port: u16) -> (Procs, Client, String) {
    up_with(name, port, &[])
}

/// The pid of `parent`'s child running `apdl <role>`.
pub fn child_of(parent: u32, role: &str) -> Option<u32> {
    let out = Command::new("pgrep").args(["-P", &parent.to_string(), "-f", &format!("apdl {role} ")]).output().ok()?;
    String::from_utf8_lossy(&out.stdout).lines().next()?.trim().parse().ok()
}

pub type Sub = zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>;

pub fn telemetry(c: &Client) -> Sub {
    c.session().declare_subscriber(keys::telemetry(c.unit())).wait().unwrap()
}

pub fn next(sub: &Sub) -> v1::Telemetry {
    let s = sub.recv_timeout(HUNG).unwrap().expect("telemetry");
    v1::Telemetry::decode(s.payload().to_bytes().as_ref()).unwrap()
}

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
