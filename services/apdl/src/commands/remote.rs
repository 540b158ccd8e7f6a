//! The operator's commands over Zenoh: bridge, target, tune, mode, status, watch.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use apdl_api::{Message, convert, keys, v1};
use apdl_bridge::{BridgeConfig, client::Client, config as zconfig};
use apdl_core::config::Gains;
use apdl_core::plant::kinematics::Geometry;
use apdl_core::pointing::JointLimits;
use apdl_link::Unit;
use apdl_runtime::Shutdown;
use zenoh::Wait;

use super::{Angle, parse_angle, parse_pair, read_toml};

/// Where the station's bridge is: clients connect there, the bridge listens there.
#[derive(Debug, Clone, clap::Args)]
pub struct Remote {
    #[arg(long, default_value = "apdl-1")]
    pub unit: String,
    /// The bridge's endpoint (default: the peer listener of `apdl up`).
    #[arg(long, default_value = zconfig::DEFAULT_ENDPOINT)]
    pub endpoint: String,
    /// A Zenoh configuration file (JSON5) instead of `--endpoint`.
    #[arg(long)]
    pub zenoh_config: Option<PathBuf>,
}

/// The Zenoh configuration from a file, or else the default one for `endpoint`.
fn zenoh_config(file: &Option<PathBuf>, endpoint: &str, listen: bool) -> anyhow::Result<zenoh::Config> {
    match file {
        Some(p) => zenoh::Config::from_file(p).map_err(|e| anyhow::anyhow!("{}: {e}", p.display())),
        None if listen => zconfig::listening(endpoint).map_err(|e| anyhow::anyhow!("{e}")),
        None => zconfig::connecting(endpoint).map_err(|e| anyhow::anyhow!("{e}")),
    }
}

impl Remote {
    pub fn client(&self) -> anyhow::Result<Client> {
        Ok(Client::open(zenoh_config(&self.zenoh_config, &self.endpoint, false)?, &self.unit)?)
    }
}

#[derive(Debug, clap::Args)]
pub struct BridgeArgs {
    #[command(flatten)]
    pub remote: Remote,
    /// Telemetry publication rate, Hz.
    #[arg(long, default_value_t = 100.0)]
    pub telemetry_hz: f64,
}

pub fn bridge(a: BridgeArgs) -> anyhow::Result<()> {
    anyhow::ensure!(a.telemetry_hz.is_finite() && a.telemetry_hz > 0.0, "--telemetry-hz must be > 0");
    let zenoh = zenoh_config(&a.remote.zenoh_config, &a.remote.endpoint, true)?;
    let unit = Unit::new(&a.remote.unit)?;
    let _owner = apdl_runtime::ownership::claim(unit.as_str(), "bridge").map_err(|e| anyhow::anyhow!(e))?;
    let config = BridgeConfig { unit, zenoh, telemetry_hz: a.telemetry_hz, limits: JointLimits::default(), geometry: Geometry::default() };
    let shutdown = Shutdown::on_signals()?;
    apdl_bridge::run(&config, &shutdown)?;
    Ok(())
}

/// Prints what the controller did, or fails with why it did nothing.
fn show(reply: &v1::CommandReply) -> anyhow::Result<()> {
    if reply.accepted {
        println!("{}", reply.message);
        Ok(())
    } else {
        anyhow::bail!("refused: {}", reply.error)
    }
}

#[derive(Debug, clap::Args)]
pub struct TargetArgs {
    #[command(flatten)]
    pub remote: Remote,
    /// Go to and hold this azimuth, with its unit: `10deg` or `0.17rad`.
    #[arg(long, requires = "pitch", conflicts_with = "enu", value_parser = parse_angle, allow_hyphen_values = true)]
    pub azimuth: Option<Angle>,
    /// ... and this pitch, with its unit: `35deg` or `0.61rad`.
    #[arg(long, requires = "azimuth", value_parser = parse_angle, allow_hyphen_values = true)]
    pub pitch: Option<Angle>,
    /// A ship at east, north, up metres in the station's frame.
    #[arg(long, num_args = 3, value_names = ["E", "N", "U"], allow_negative_numbers = true)]
    pub enu: Option<Vec<f64>>,
    /// Its velocity, m/s.
    #[arg(long, num_args = 3, value_names = ["VE", "VN", "VU"], requires = "enu", allow_negative_numbers = true)]
    pub velocity: Option<Vec<f64>>,
}

pub fn target(a: TargetArgs) -> anyhow::Result<()> {
    let kind = match (&a.azimuth, &a.pitch, &a.enu) {
        (Some(az), Some(p), None) => v1::setpoint::Kind::Angles(v1::Angles { azimuth_rad: az.0, pitch_rad: p.0 }),
        (None, None, Some(e)) => {
            let v = a.velocity.clone().unwrap_or(vec![0.0; 3]);
            v1::setpoint::Kind::Target(v1::Target { east_m: e[0], north_m: e[1], up_m: e[2], east_mps: v[0], north_mps: v[1], up_mps: v[2] })
        }
        _ => anyhow::bail!("give --azimuth and --pitch, or --enu E N U [--velocity VE VN VU]"),
    };
    show(&a.remote.client()?.setpoint(&v1::Setpoint { kind: Some(kind) })?)
}

#[derive(Debug, clap::Args)]
pub struct TuneArgs {
    #[command(subcommand)]
    pub what: Tune,
}

#[derive(Debug, clap::Subcommand)]
pub enum Tune {
    /// Search gains offline: Nelder-Mead on the study, the same objective for every
    /// controller (minimum steady error, settling within 1.5 s, torque steps within 20 N m).
    Search(super::tune_search::Args),
    /// Print the active gain set (TOML).
    Get {
        #[command(flatten)]
        remote: Remote,
    },
    /// Change gains: start from the active set, apply a TOML file and/or flags.
    Set {
        #[command(flatten)]
        remote: Remote,
        /// A complete gain set in TOML.
        #[arg(long)]
        file: Option<PathBuf>,
        #[arg(long, value_parser = parse_pair)]
        beta: Option<[f64; 2]>,
        #[arg(long, value_parser = parse_pair)]
        k1: Option<[f64; 2]>,
        #[arg(long, value_parser = parse_pair)]
        k2: Option<[f64; 2]>,
        #[arg(long, value_parser = parse_pair)]
        h: Option<[f64; 2]>,
        /// δ̄ (RNFTTSM) or Ξ (NFTTSM).
        #[arg(long, value_parser = parse_pair)]
        switching_gain: Option<[f64; 2]>,
        #[arg(long, value_parser = parse_pair)]
        kp: Option<[f64; 2]>,
        #[arg(long, value_parser = parse_pair)]
        kd: Option<[f64; 2]>,
    },
}

pub fn tune(a: TuneArgs) -> anyhow::Result<()> {
    match a.what {
        Tune::Search(s) => super::tune_search::run(s),
        Tune::Get { remote } => {
            let g = remote.client()?.gains()?;
            let gains = convert::gains_from_proto(&g).map_err(|e| anyhow::anyhow!(e))?;
            println!("# version {}\n{}", g.version, toml::to_string(&gains)?);
            Ok(())
        }
        Tune::Set { remote, file, beta, k1, k2, h, switching_gain, kp, kd } => {
            let client = remote.client()?;
            let mut gains = match &file {
                Some(p) => read_toml::<Gains>(p)?,
                None => convert::gains_from_proto(&client.gains()?).map_err(|e| anyhow::anyhow!(e))?,
            };
            // By name, through the one gains schema: a flag the controller lacks is refused.
            let flags = [("beta", beta), ("k1", k1), ("k2", k2), ("h", h), ("switching_gain", switching_gain), ("kp", kp), ("kd", kd)];
            for (name, value) in flags {
                if let Some(v) = value {
                    gains.set_field(name, &v).map_err(|e| anyhow::anyhow!("--{}: {}", name.replace('_', "-"), e.rule))?;
                }
            }
            show(&client.set_gains(&convert::gains_to_proto(&gains, 0))?)
        }
    }
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum ModeWord {
    Run,
    Hold,
    Estop,
}

#[derive(Debug, clap::Args)]
pub struct ModeArgs {
    pub mode: ModeWord,
    #[command(flatten)]
    pub remote: Remote,
}

pub fn mode(a: ModeArgs) -> anyhow::Result<()> {
    let m = match a.mode {
        ModeWord::Run => v1::Mode::Run,
        ModeWord::Hold => v1::Mode::Hold,
        ModeWord::Estop => v1::Mode::Estop,
    };
    show(&a.remote.client()?.mode(m)?)
}

#[derive(Debug, clap::Args)]
pub struct StatusArgs {
    #[command(flatten)]
    pub remote: Remote,
}

/// Waits for the next status message and prints it.
pub fn status(a: StatusArgs) -> anyhow::Result<()> {
    let client = a.remote.client()?;
    let sub = client.session().declare_subscriber(keys::status(client.unit())).wait().map_err(|e| anyhow::anyhow!("{e}"))?;
    let sample = sub.recv_timeout(Duration::from_secs(3)).map_err(|e| anyhow::anyhow!("{e}"))?.context("no status within 3 s (is the station running?)")?;
    let s = v1::Status::decode(sample.payload().to_bytes().as_ref())?;
    if s.stale {
        if s.cycles == 0 && s.data_age_s > 1e6 {
            println!("STALE: the bridge is up but has heard nothing from the controller yet");
        } else {
            println!("STALE: no data from the controller for {:.1} s; the last known state follows", s.data_age_s);
        }
    }
    println!(
        "mode {:?} | controller {} (gains v{}) | t {:.3} s | cycles {} | deadline misses {} | latency {:.1} us | compute p99 {:.1} us | active faults {}",
        v1::Mode::try_from(s.mode).unwrap_or(v1::Mode::Unspecified),
        s.controller,
        s.gains_version,
        s.t_s,
        s.cycles,
        s.deadline_misses,
        s.last_latency_us,
        s.compute.map_or(0.0, |c| c.p99_us),
        if s.faults.is_empty() { "none".into() } else { s.faults.join(",") }
    );
    if let Some(e) = s.error.as_ref().filter(|_| !s.stale) {
        let (az, p) = (e.azimuth * 1e6, e.pitch * 1e6);
        if s.target_range_m > 0.0 {
            // The beam's miss at the ship; an azimuth error counts only by the cosine of
            // the elevation, so this is an upper bound.
            println!(
                "tracking a ship {:.0} m away: pointing error azimuth {az:+.2} urad, pitch {p:+.2} urad, at most {:.2} mm at the ship",
                s.target_range_m,
                1e3 * s.target_range_m * (e.azimuth.powi(2) + e.pitch.powi(2)).sqrt()
            );
        } else {
            println!("pointing error azimuth {az:+.2} urad, pitch {p:+.2} urad");
        }
    }
    if !s.recent_faults.is_empty() {
        let recent: Vec<String> = s.recent_faults.iter().map(|f| format!("{} {:.1} s ago (t {:.3} s)", f.fault, f.age_s, f.t_s)).collect();
        println!("recent faults (last minute, newest first): {}", recent.join(", "));
    }
    Ok(())
}

#[derive(Debug, clap::Args)]
pub struct WatchArgs {
    #[command(flatten)]
    pub remote: Remote,
    /// Stop after this many samples.
    #[arg(long)]
    pub count: Option<u64>,
}

/// Prints telemetry as it arrives, one line per sample.
pub fn watch(a: WatchArgs) -> anyhow::Result<()> {
    let client = a.remote.client()?;
    let sub = client.session().declare_subscriber(keys::telemetry(client.unit())).wait().map_err(|e| anyhow::anyhow!("{e}"))?;
    let shutdown = Shutdown::on_signals()?;
    let mut n = 0;
    let mut last_arrival = std::time::Instant::now();
    let mut warned = false;
    while !shutdown.requested() && a.count.is_none_or(|c| n < c) {
        let Ok(Some(sample)) = sub.recv_timeout(Duration::from_millis(200)) else {
            if !warned && last_arrival.elapsed() >= Duration::from_secs(3) {
                let what = if n == 0 { "yet" } else { "any more" };
                eprintln!("no telemetry from unit {} {what} after {} s (is the station running? see `apdl status`); still listening", client.unit(), last_arrival.elapsed().as_secs());
                warned = true;
            }
            continue;
        };
        if warned {
            eprintln!("telemetry arrives again");
            warned = false;
        }
        last_arrival = std::time::Instant::now();
        let t = v1::Telemetry::decode(sample.payload().to_bytes().as_ref())?;
        // The columns and their units, again every screenful.
        if n % 20 == 0 {
            println!(
                "{:>8} {:>11}  {:<27} {:<21}  {:<23}  {:<20}  faults",
                "seq", "t (s)", "theta az, pitch (rad)", "(deg)", "e1 az, pitch (rad)", "torque az, pitch (N m)"
            );
        }
        let p = |a: &Option<v1::Axes>| a.as_ref().map_or((0.0, 0.0), |a| (a.azimuth, a.pitch));
        let (th, er, tq) = (p(&t.theta), p(&t.error), p(&t.torque_nm));
        println!(
            "{:>8} {:>11.3}  {:+12.7} {:+12.7}   {:+9.3} {:+9.3}    {:+10.2e} {:+10.2e}   {:+9.2} {:+9.2}   {}",
            t.seq,
            t.t_s,
            th.0,
            th.1,
            th.0.to_degrees(),
            th.1.to_degrees(),
            er.0,
            er.1,
            tq.0,
            tq.1,
            t.faults.join(",")
        );
        n += 1;
    }
    Ok(())
}
