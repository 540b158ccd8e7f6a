//! The bridge loop: Zenoh on one side, iceoryx2 on the other.

use std::sync::{Arc, Mutex, mpsc};
use std::time::{Duration, Instant};

use apdl_api::v1;
use apdl_api::{Message, convert, keys};
use apdl_core::config::Gains;
use apdl_core::pointing::TargetTrack;
use apdl_link::bridge_to_controller::{CommandKind, ControllerCommand, GainsPayload, Mode};
use apdl_link::controller_to_bridge::Telemetry;
use apdl_link::{faults, services};
use apdl_runtime::Shutdown;
use zenoh::Wait;

use crate::BridgeConfig;

/// The bridge could not start or lost a port.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct BridgeError(pub String);

fn err(what: &str, e: impl std::fmt::Display) -> BridgeError {
    BridgeError(format!("{what}: {e}"))
}

/// What the queryables and the loop share.
struct Shared {
    gains: Gains,
    gains_version: u64,
    next_id: u64,
}

impl Shared {
    fn command(&mut self, kind: CommandKind) -> ControllerCommand {
        self.next_id += 1;
        ControllerCommand { id: self.next_id, kind: kind as u32, ..ControllerCommand::default() }
    }
}

fn mode_to_proto(m: u32) -> i32 {
    match Mode::from_u32(m) {
        Some(Mode::Run) => v1::Mode::Run as i32,
        Some(Mode::Hold) => v1::Mode::Hold as i32,
        Some(Mode::Estop) => v1::Mode::Estop as i32,
        None => v1::Mode::Unspecified as i32,
    }
}

fn ax(v: [f64; 2]) -> Option<v1::Axes> {
    Some(v1::Axes { azimuth: v[0], pitch: v[1] })
}

fn fault_names(bits: u32) -> Vec<String> {
    faults::names(bits).map(str::to_owned).collect()
}

/// The published form of one telemetry sample.
pub fn telemetry_to_proto(t: &Telemetry, seq: u64) -> v1::Telemetry {
    v1::Telemetry {
        seq,
        loop_seq: t.seq,
        t_s: t.t_s,
        theta: ax(t.theta_rad),
        theta_dot: ax(t.theta_dot_rad_s),
        theta_ref: ax(t.theta_ref_rad),
        theta_dot_ref: ax(t.theta_dot_ref_rad_s),
        error: ax(t.e1_rad),
        sigma: ax(t.sigma),
        torque_nm: ax(t.torque_nm),
        u_eq_nm: ax(t.u_eq_nm),
        u_tddo_nm: ax(t.u_tddo_nm),
        u_re_nm: ax(t.u_re_nm),
        disturbance_estimate: ax(t.d_hat_rad_s2),
        mode: mode_to_proto(t.mode),
        gains_version: t.gains_version,
        faults: fault_names(t.faults),
        loop_time_ns: t.published_ns,
    }
}

fn status_of(t: &Telemetry, gains: &Gains) -> v1::Status {
    v1::Status {
        mode: mode_to_proto(t.mode),
        faults: fault_names(t.faults),
        controller: gains.kind().to_string(),
        gains_version: t.gains_version,
        cycles: t.cycles,
        deadline_misses: t.deadline_misses,
        last_latency_us: t.latency_ns as f64 / 1000.0,
        compute: Some(v1::Percentiles {
            p50_us: t.compute.p50_us,
            p99_us: t.compute.p99_us,
            p999_us: t.compute.p999_us,
            max_us: t.compute.max_us,
        }),
        commands_rejected: t.commands_rejected,
        t_s: t.t_s,
    }
}

fn setpoint_reply(payload: Option<&[u8]>, config: &BridgeConfig, shared: &Mutex<Shared>, tx: &mpsc::Sender<ControllerCommand>) -> v1::CommandReply {
    let mut s = shared.lock().expect("bridge state");
    let version = s.gains_version;
    let Some(bytes) = payload else { return convert::reply_err("setpoint: a Setpoint payload is required", version) };
    let sp = match v1::Setpoint::decode(bytes) {
        Ok(sp) => sp,
        Err(e) => return convert::reply_err(format!("malformed Setpoint: {e}"), version),
    };
    let cmd = match sp.kind {
        Some(v1::setpoint::Kind::Angles(a)) => {
            if let Err(e) = config.limits.check(&apdl_core::Axes::new(a.azimuth_rad, a.pitch_rad)) {
                return convert::reply_err(e.to_string(), version);
            }
            let mut c = s.command(CommandKind::HoldAngles);
            c.angles_rad = [a.azimuth_rad, a.pitch_rad];
            c
        }
        Some(v1::setpoint::Kind::Target(t)) => {
            let track = TargetTrack {
                geometry: config.geometry,
                t0_s: 0.0,
                position_m: [t.east_m, t.north_m, t.up_m].into(),
                velocity_mps: [t.east_mps, t.north_mps, t.up_mps].into(),
            };
            if let Err(e) = track.validate(&config.limits) {
                return convert::reply_err(e.to_string(), version);
            }
            let mut c = s.command(CommandKind::Target);
            c.target = [t.east_m, t.north_m, t.up_m, t.east_mps, t.north_mps, t.up_mps];
            c
        }
        None => return convert::reply_err("setpoint: one of angles or target is required", version),
    };
    if tx.send(cmd).is_err() {
        return convert::reply_err("the bridge is shutting down", version);
    }
    convert::reply_ok(version)
}

fn gains_reply(payload: Option<&[u8]>, shared: &Mutex<Shared>, tx: &mpsc::Sender<ControllerCommand>) -> Vec<u8> {
    let mut s = shared.lock().expect("bridge state");
    let version = s.gains_version;
    let Some(bytes) = payload else { return convert::gains_to_proto(&s.gains, version).encode_to_vec() };
    let reply = (|| {
        let g = v1::Gains::decode(bytes).map_err(|e| format!("malformed Gains: {e}"))?;
        let gains = convert::gains_from_proto(&g)?;
        gains.validate().map_err(|e| e.to_string())?;
        if gains.kind() != s.gains.kind() {
            return Err(format!("controller: the station runs {}, not {}", s.gains.kind(), gains.kind()));
        }
        let mut c = s.command(CommandKind::Gains);
        c.gains = GainsPayload::encode(&gains);
        tx.send(c).map_err(|_| "the bridge is shutting down".to_owned())?;
        s.gains = gains;
        s.gains_version += 1;
        Ok(s.gains_version)
    })();
    match reply {
        Ok(v) => convert::reply_ok(v),
        Err(e) => convert::reply_err(e, version),
    }
    .encode_to_vec()
}

fn mode_reply(payload: Option<&[u8]>, shared: &Mutex<Shared>, tx: &mpsc::Sender<ControllerCommand>) -> v1::CommandReply {
    let mut s = shared.lock().expect("bridge state");
    let version = s.gains_version;
    let Some(bytes) = payload else { return convert::reply_err("mode: a ModeRequest payload is required", version) };
    let req = match v1::ModeRequest::decode(bytes) {
        Ok(r) => r,
        Err(e) => return convert::reply_err(format!("malformed ModeRequest: {e}"), version),
    };
    let mode = match v1::Mode::try_from(req.mode) {
        Ok(v1::Mode::Run) => Mode::Run,
        Ok(v1::Mode::Hold) => Mode::Hold,
        Ok(v1::Mode::Estop) => Mode::Estop,
        _ => return convert::reply_err(format!("mode: {} is not RUN, HOLD or ESTOP", req.mode), version),
    };
    let mut c = s.command(CommandKind::Mode);
    c.mode = mode as u32;
    if tx.send(c).is_err() {
        return convert::reply_err("the bridge is shutting down", version);
    }
    convert::reply_ok(version)
}

/// Runs until a signal.
pub fn run(config: &BridgeConfig, shutdown: &Shutdown) -> Result<(), BridgeError> {
    let unit = config.unit.as_str();
    let session = zenoh::open(config.zenoh.clone()).wait().map_err(|e| err("opening the Zenoh session", e))?;
    let (tx, rx) = mpsc::channel::<ControllerCommand>();
    let shared = Arc::new(Mutex::new(Shared { gains: config.gains, gains_version: 1, next_id: 0 }));

    let payload = |q: &zenoh::query::Query| q.payload().map(|p| p.to_bytes().into_owned());
    let _setpoint = {
        let (config, shared, tx) = (config.clone(), Arc::clone(&shared), tx.clone());
        session
            .declare_queryable(keys::setpoint(unit))
            .callback(move |q| {
                let r = setpoint_reply(payload(&q).as_deref(), &config, &shared, &tx);
                let _ = q.reply(q.key_expr().clone(), r.encode_to_vec()).wait();
            })
            .wait()
            .map_err(|e| err("declaring cmd/setpoint", e))?
    };
    let _gains = {
        let (shared, tx) = (Arc::clone(&shared), tx.clone());
        session
            .declare_queryable(keys::gains(unit))
            .callback(move |q| {
                let r = gains_reply(payload(&q).as_deref(), &shared, &tx);
                let _ = q.reply(q.key_expr().clone(), r).wait();
            })
            .wait()
            .map_err(|e| err("declaring cmd/gains", e))?
    };
    let _mode = {
        let (shared, tx) = (Arc::clone(&shared), tx.clone());
        session
            .declare_queryable(keys::mode(unit))
            .callback(move |q| {
                let r = mode_reply(payload(&q).as_deref(), &shared, &tx);
                let _ = q.reply(q.key_expr().clone(), r.encode_to_vec()).wait();
            })
            .wait()
            .map_err(|e| err("declaring cmd/mode", e))?
    };
    let telemetry_pub = session.declare_publisher(keys::telemetry(unit)).wait().map_err(|e| err("declaring telemetry", e))?;
    let status_pub = session.declare_publisher(keys::status(unit)).wait().map_err(|e| err("declaring status", e))?;
    let _alive = session.liveliness().declare_token(keys::alive(unit)).wait().map_err(|e| err("declaring the liveliness token", e))?;

    let node = services::node(&format!("apdl-bridge-{unit}")).map_err(|e| err("iceoryx2", e))?;
    let telemetry_rx = services::telemetry_receiver(&node, &config.unit).map_err(|e| err("iceoryx2", e))?;
    let command_tx = services::command_sender(&node, &config.unit).map_err(|e| err("iceoryx2", e))?;

    let period = 1.0 / config.telemetry_hz;
    let mut next_t: Option<f64> = None;
    let mut published = 0u64;
    let mut last_status = Instant::now() - Duration::from_secs(2);
    let mut last_key = (u32::MAX, u32::MAX, 0u64);
    let mut latest: Option<Telemetry> = None;
    while !shutdown.requested() {
        while let Ok(c) = rx.try_recv() {
            command_tx.send(c, false).map_err(|e| err("forwarding a command", e))?;
        }
        while let Some(t) = telemetry_rx.try_next().map_err(|e| err("reading telemetry", e))? {
            if t.faults & faults::STALE_STATE != 0 && t.seq == latest.map_or(u64::MAX, |l| l.seq) {
                latest = Some(Telemetry { faults: t.faults, ..latest.unwrap_or(t) });
                continue;
            }
            // A restarted plant counts time from 0 again.
            if next_t.is_some_and(|n| t.t_s + 1.0 < n) {
                next_t = None;
            }
            if next_t.is_none_or(|n| t.t_s >= n - 1e-9) {
                published += 1;
                let _ = telemetry_pub.put(telemetry_to_proto(&t, published).encode_to_vec()).wait();
                let n = next_t.map_or(t.t_s, |n| n) + period;
                next_t = Some(if n < t.t_s { t.t_s + period } else { n });
            }
            latest = Some(t);
        }
        if let Some(t) = latest {
            let key = (t.mode, t.faults, t.gains_version);
            if key != last_key || last_status.elapsed() >= Duration::from_secs(1) {
                let gains = shared.lock().expect("bridge state").gains;
                let _ = status_pub.put(status_of(&t, &gains).encode_to_vec()).wait();
                last_key = key;
                last_status = Instant::now();
            }
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    Ok(())
}
