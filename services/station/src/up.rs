//! `apdl up`: starts the plant, the controller and the bridge as separate processes of
//! this binary, keeps them running (see `children`), shows a live status line, records
//! telemetry, and stops them all on Ctrl-C.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use anyhow::Context;
use apdl_core::record;
use apdl_link::controller_to_bridge::{ActiveGains, Telemetry};
use apdl_link::{faults, services};
use apdl_runtime::{Shutdown, WaitMode};

use crate::children::{Event, Policy, Progress, Supervised};
use crate::handoff::{ChildSpec, Resume, RunSpec};
use crate::driver_args::DriverArgs;
use crate::summary::{ChildReport, Restarts, StationSummary};
use crate::loop_args::{ControllerChoice, LoopArgs};
use crate::station_file;
use apdl_core::station::StationConfig;

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub common: LoopArgs,
    #[command(flatten)]
    pub choice: ControllerChoice,
    /// Record every telemetry sample to this CSV (the columns of `apdl simulate --record`).
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// The simulated plant in TOML; passed to `apdl plant`.
    #[arg(long)]
    pub plant_config: Option<PathBuf>,
    /// Which process busy-waits (and so owns one of the cores): none, plant, controller or
    /// both. Spinning the plant gives it microsecond deadlines; spinning the controller
    /// cuts its wake-up from ~30 us to ~1 us.
    #[arg(long, value_enum, default_value = "none")]
    pub spin: Spin,
    /// Run the plant and the controller on this CPU, the bridge and this console on the
    /// others, as the systemd units do (deploy/systemd): the two take turns, so one core
    /// carries both (README, The hard loop).
    #[arg(long, value_name = "CPU")]
    pub loop_cpu: Option<usize>,
    /// Do not start the Zenoh bridge.
    #[arg(long)]
    pub no_bridge: bool,
    /// Where the bridge listens (peer mode, multicast scouting off).
    #[arg(long, default_value = apdl_bridge::config::DEFAULT_ENDPOINT)]
    pub endpoint: String,
    /// A Zenoh configuration (JSON5) for the bridge instead of `--endpoint`.
    #[arg(long)]
    pub zenoh_config: Option<PathBuf>,
    /// Telemetry publication rate of the bridge, Hz.
    #[arg(long, default_value_t = 100.0)]
    pub telemetry_hz: f64,
    /// The station's surveyed WGS84 position, `LAT,LON,HEIGHT`; passed to the bridge (for
    /// `target --geo`).
    #[arg(long, value_parser = apdl_options::parse_position, allow_hyphen_values = true)]
    pub station_position: Option<apdl_core::geodesy::Geodetic>,
    /// Append every command the station answers to this file (JSON lines), beside the
    /// newest 1000 the bridge keeps for `apdl journal`.
    #[arg(long)]
    pub journal: Option<PathBuf>,
    /// Draw the live status line even when not in a terminal's foreground (by default it
    /// is drawn only there; elsewhere changes of mode, faults and gains are logged as lines).
    #[arg(long)]
    pub live: bool,
    /// The station file (TOML): unit, rate, gains, limits, geometry, position, network.
    /// Every process of the station reads it; the options it replaces are refused beside it.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Print the effective station file (from --config or the options) and exit.
    #[arg(long)]
    pub print_config: bool,
    #[command(flatten)]
    pub drive: DriverArgs,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Spin {
    None,
    Plant,
    Controller,
    Both,
}

fn wait_mode(spins: bool) -> WaitMode {
    if spins { WaitMode::Spin } else { WaitMode::Event }
}

/// Where the processes of a station run: the loop's CPU, and the rest for the others.
struct Placement {
    loop_cpu: usize,
    others: Vec<usize>,
}

impl Placement {
    /// `--loop-cpu`, checked against the CPUs this process may use and against `--spin`.
    fn of(loop_cpu: Option<usize>, spin: Spin) -> anyhow::Result<Option<Self>> {
        let Some(cpu) = loop_cpu else { return Ok(None) };
        let allowed = apdl_runtime::cpus::allowed_with(cpu).map_err(|e| anyhow::anyhow!("--loop-cpu {cpu}: {e}; nothing was started"))?;
        // A spinning process on the shared core would never let the other one run.
        anyhow::ensure!(
            spin == Spin::None,
            "--loop-cpu puts the plant and the controller on one core, where they take turns; --spin would keep one of them from ever running there (give each its own core instead: deploy/systemd/10khz); nothing was started"
        );
        let others: Vec<usize> = allowed.iter().copied().filter(|&c| c != cpu).collect();
        if others.is_empty() {
            eprintln!("apdl up: CPU {cpu} is the only one this process may use: the bridge and the console share it with the loop");
        }
        Ok(Some(Self { loop_cpu: cpu, others: if others.is_empty() { vec![cpu] } else { others } }))
    }
}

/// The station from its file, or else from the options.
fn station_of(a: &mut Args) -> anyhow::Result<StationConfig> {
    let s = match &a.config {
        Some(p) => station_file::load(p)?,
        None => {
            a.common.validate()?;
            let mut s = station_file::from_options(&a.common, &a.choice)?;
            station_file::bridge_options(&mut s, &a.endpoint, a.zenoh_config.as_deref(), a.telemetry_hz, a.station_position, a.journal.as_deref())?;
            s.simulation.plant_config = a.plant_config.as_deref().map(station_file::absolute).transpose()?;
            a.drive.apply(&mut s)?;
            station_file::check(&s)?;
            s
        }
    };
    a.common.adopt(&s)?;
    a.common.validate()?;
    Ok(s)
}

pub fn run(mut a: Args) -> anyhow::Result<()> {
    let mut station = station_of(&mut a)?;
    if a.print_config {
        print!("{}", station_file::to_text(&station)?);
        return Ok(());
    }
    // A spinning process holds its core for whole slices, and a bridge polling beside it
    // (yielding) would wait behind them: this run's bridge only sleeps.
    if a.spin != Spin::None {
        station.network.telemetry_poll_us = 0;
    }
    let placement = Placement::of(a.loop_cpu, a.spin)?;
    // A summary that could not be written is refused now, not after the run.
    if let Some(dir) = a.common.summary.as_deref().and_then(Path::parent).filter(|d| !d.as_os_str().is_empty() && !d.is_dir()) {
        anyhow::bail!("--summary: the folder {} does not exist; nothing was started", dir.display());
    }
    // One station per unit, before anything of it starts.
    let _owner = apdl_runtime::ownership::claim(a.common.unit.as_str(), "station")?;
    let shutdown = Shutdown::on_signals()?;
    // Removed however the station ends (a failed child, a signal, an error).
    let _scratch = Scratch::new()?;
    let scratch = _scratch.0.clone();
    // Every child reads the same station file.
    let station_path = scratch.join("station.toml");
    station_file::write(&station, &station_path)?;
    let plant_summary = scratch.join("plant.json");
    let controller_summary = scratch.join("controller.json");
    let bridge_summary = scratch.join("bridge.json");

    // Subscribe before anything runs, so the recording misses nothing.
    let node = services::node(&format!("apdl-up-{}-{}", a.common.unit.as_str(), std::process::id()))?;
    let telemetry = services::telemetry_receiver(&node, &a.common.unit)?;
    let mut recorder = a.record.as_deref().map(open_recorder).transpose()?;

    let exe = std::env::current_exe()?;
    let spin_controller = matches!(a.spin, Spin::Controller | Spin::Both);
    let spin_plant = matches!(a.spin, Spin::Plant | Spin::Both);
    // Plant and controller each get one typed spec on their standard input: the station,
    // this run, and for a restarted controller where to take over (the gains the last
    // one ran, from its latest report, holding wherever the mechanism is).
    let (controller_wait, plant_wait) = (wait_mode(spin_controller), wait_mode(spin_plant));
    let controller_run = RunSpec::of(&a.common, controller_wait, plant_wait, &controller_summary);
    let plant_spec = ChildSpec { station: station.clone(), run: RunSpec::of(&a.common, plant_wait, controller_wait, &plant_summary), resume: None }.to_json()?;
    let controller_spec = |resume: Option<Resume>| ChildSpec { station: station.clone(), run: controller_run.clone(), resume }.to_json();
    let child_cmd = |role: &str| {
        let mut c = Command::new(&exe);
        c.args([role, "--spec", "-"]);
        if let Some(p) = &placement {
            apdl_runtime::cpus::confine(&mut c, &[p.loop_cpu]);
        }
        c
    };
    let bridge_cmd = || {
        let mut b = Command::new(&exe);
        b.arg("bridge").arg("--config").arg(&station_path).arg("--summary").arg(&bridge_summary);
        if let Some(p) = &placement {
            apdl_runtime::cpus::confine(&mut b, &p.others);
        }
        b
    };
    if let Some(p) = &placement {
        apdl_runtime::cpus::confine_self(&p.others).context("--loop-cpu: moving the console off the loop's core")?;
    }
    let active_gains = services::gains_receiver(&node, &a.common.unit)?;
    let mut bridge = if a.no_bridge { None } else { Some(Supervised::start("bridge", Policy::Always, bridge_cmd(), None)?) };
    let mut controller = Supervised::start("controller", Policy::Always, child_cmd("controller"), Some(&controller_spec(None)?))?;
    let mut plant = Supervised::start("plant", Policy::OnFailure, child_cmd("plant"), Some(&plant_spec))?;

    // The live line only where it overwrites nothing else: a terminal, in the foreground.
    let live = || a.live || apdl_runtime::process::in_foreground(2);
    let mut drawing = live();
    let mut logged: Option<(u32, u32, u64)> = None;
    let mut line = String::with_capacity(256);
    let mut last_status = Instant::now();
    let mut seen_since = 0u64;
    let mut last = Telemetry::default();
    let mut last_active: Option<ActiveGains> = None;
    let mut plant_exit = None;
    let mut failed: Option<String> = None;
    let mut watchdog = Watchdog::new(station.supervision.hang_after_s);
    while !shutdown.requested() {
        // The console, the recording and the watchdogs need no more: it keeps off the
        // loop's cores (the telemetry's buffer holds a second of samples at 1 kHz).
        std::thread::sleep(Duration::from_millis(10));
        let seq_before = last.seq;
        let n = drain(&telemetry, &mut recorder, &mut line, &mut last, (!drawing).then_some(&mut logged))?;
        seen_since += n;
        let now = Instant::now();
        if n > 0 {
            watchdog.telemetry(now, last.seq != seq_before && last.repeats_last == 0);
        }
        watchdog.check(now, &mut controller, &mut plant);
        while let Some(g) = active_gains.try_next()? {
            last_active = Some(g);
        }
        if last_status.elapsed() >= Duration::from_millis(250) {
            let rate = seen_since as f64 / last_status.elapsed().as_secs_f64();
            drawing = live();
            if drawing {
                eprint!("\r{}", status_line(&last, rate));
            }
            last_status = Instant::now();
            seen_since = 0;
        }
        match plant.poll(false)? {
            Event::Finished(s) => {
                plant_exit = Some(s);
                break;
            }
            Event::Restart => {
                watchdog.plant.disarm();
                plant.restart(child_cmd("plant"), Some(&plant_spec))?
            }
            Event::GaveUp(why) => {
                failed = Some(why);
                break;
            }
            Event::Running => {}
        }
        match controller.poll(false)? {
            Event::Restart => {
                watchdog.controller.disarm();
                let resume = last_active.and_then(|g| Some(Resume { gains: g.gains.decode().ok()?, version: g.version }));
                controller.restart(child_cmd("controller"), Some(&controller_spec(resume)?))?;
            }
            Event::GaveUp(why) => {
                failed = Some(why);
                break;
            }
            Event::Finished(_) | Event::Running => {}
        }
        if let Some(b) = bridge.as_mut() {
            match b.poll(false)? {
                Event::Restart => b.restart(bridge_cmd(), None)?,
                Event::GaveUp(why) => {
                    failed = Some(why);
                    break;
                }
                Event::Finished(_) | Event::Running => {}
            }
        }
    }
    // The plant first (it says goodbye, so the controller takes no fault), its last
    // samples, then the controller and the bridge.
    if plant_exit.is_none() {
        plant_exit = plant.stop();
    }
    std::thread::sleep(Duration::from_millis(20));
    drain(&telemetry, &mut recorder, &mut line, &mut last, (!drawing).then_some(&mut logged))?;
    let controller_exit = controller.stop();
    if let Some(b) = bridge.as_mut() {
        b.stop();
    }
    if live() {
        eprintln!("\r{}", status_line(&last, 0.0));
    }
    if let Some(w) = recorder.as_mut() {
        w.flush()?;
    }
    if let Some(f) = failed {
        anyhow::bail!("{f}; the station stopped");
    }
    let stopped = shutdown.requested();
    if let Some(p) = plant_exit {
        anyhow::ensure!(p.success() || stopped, "the plant failed: {p}");
    }
    if let Some(c) = controller_exit {
        anyhow::ensure!(c.success() || stopped, "the controller failed: {c}");
    }

    let restarts = Restarts { plant: plant.restart_count(), controller: controller.restart_count(), bridge: bridge.as_ref().map_or(0, |b| b.restart_count()) };
    let merged = StationSummary::merged(a.common.rate, ChildReport::read(&plant_summary), ChildReport::read(&controller_summary), ChildReport::read(&bridge_summary), restarts);
    eprintln!("{}", merged.line());
    if let Some(path) = &a.common.summary {
        eprint!("{}", merged.stages_table());
        std::fs::write(path, serde_json::to_string_pretty(&merged)? + "\n").with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

/// A CSV recording with its header.
fn open_recorder(path: &std::path::Path) -> anyhow::Result<std::io::BufWriter<std::fs::File>> {
    let mut w = std::io::BufWriter::new(std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?);
    writeln!(w, "{}", record::CSV_HEADER)?;
    Ok(w)
}

/// Kills a hung child. The controller publishes telemetry every period while a plant is
/// there (stale while the plant is silent): its silence is its hang. The plant's progress
/// is a new state reaching telemetry; it is hung only while the controller is not.
struct Watchdog {
    after_s: f64,
    controller: Progress,
    plant: Progress,
}

impl Watchdog {
    fn new(after_s: f64) -> Self {
        let after = Duration::from_secs_f64(after_s);
        Self { after_s, controller: Progress::new(after), plant: Progress::new(after) }
    }

    /// Telemetry came at `now`; `new_state`: from a state the plant had not sent before.
    fn telemetry(&mut self, now: Instant, new_state: bool) {
        self.controller.seen(now);
        if new_state {
            self.plant.seen(now);
        }
    }

    fn check(&mut self, now: Instant, controller: &mut Supervised, plant: &mut Supervised) {
        if controller.is_running() && plant.is_running() && self.controller.hung(now) {
            controller.kill_hung(self.after_s);
            self.controller.disarm();
            self.plant.disarm();
        } else if plant.is_running() && self.controller.is_armed() && !self.controller.hung(now) && self.plant.hung(now) {
            plant.kill_hung(self.after_s);
            self.plant.disarm();
        }
    }
}

/// The station's working folder, removed on drop.
struct Scratch(PathBuf);

impl Scratch {
    /// A new folder only this user can enter (the children read the station file from it).
    fn new() -> anyhow::Result<Self> {
        use rand::TryRngCore;
        use std::os::unix::fs::DirBuilderExt;
        let tag = rand::rngs::OsRng.try_next_u64().unwrap_or_default();
        let p = std::env::temp_dir().join(format!("apdl-up-{}-{tag:016x}", std::process::id()));
        std::fs::DirBuilder::new().mode(0o700).create(&p).with_context(|| format!("creating {}", p.display()))?;
        Ok(Self(p))
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Reads all waiting telemetry; returns how many samples.
fn drain(
    rx: &services::Receiver<Telemetry>,
    recorder: &mut Option<std::io::BufWriter<std::fs::File>>,
    line: &mut String,
    last: &mut Telemetry,
    mut log: Option<&mut Option<(u32, u32, u64)>>,
) -> anyhow::Result<u64> {
    let mut n = 0;
    while let Some(t) = rx.try_next()? {
        n += 1;
        if let Some(w) = recorder.as_mut()
            && t.repeats_last == 0
        {
            line.clear();
            record::csv_line(line, t.t_s, &t.sample());
            w.write_all(line.as_bytes())?;
        }
        // Every sample is looked at, so a fault of a few periods is logged too.
        if let Some(logged) = log.as_deref_mut() {
            log_changes(&t, logged);
        }
        *last = t;
    }
    Ok(n)
}

/// In the background: one timestamped line per change of mode, faults or gains version
/// (`torque-limited` comes and goes with every large move, so it is left out).
fn log_changes(t: &Telemetry, logged: &mut Option<(u32, u32, u64)>) {
    let faults = t.faults & !faults::TORQUE_LIMITED;
    let key = (t.mode, faults, t.gains_version);
    if *logged == Some(key) {
        return;
    }
    *logged = Some(key);
    let names: Vec<&str> = faults::names(faults).collect();
    let mode = apdl_link::bridge_to_controller::Mode::from_u32(t.mode).map_or("unknown", |m| m.name());
    eprintln!(
        "{} t={:.3}s mode {mode} | gains v{} | faults {}",
        crate::children::timestamp(),
        t.t_s,
        t.gains_version,
        if names.is_empty() { "none".to_owned() } else { names.join(",") }
    );
}

fn status_line(t: &Telemetry, rate_hz: f64) -> String {
    let fault_names: Vec<&str> = faults::names(t.faults).collect();
    format!(
        "t={:8.3}s az={:+.4} pitch={:+.4} rad ({:+.2} {:+.2} deg) | e1 {:+.1e} {:+.1e} rad | {:6.0} Hz | latency {:6.1} us | misses {} | {}   ",
        t.t_s,
        t.theta_rad[0],
        t.theta_rad[1],
        t.theta_rad[0].to_degrees(),
        t.theta_rad[1].to_degrees(),
        t.e1_rad[0],
        t.e1_rad[1],
        rate_hz,
        t.latency_ns as f64 / 1000.0,
        t.deadline_misses,
        if fault_names.is_empty() { "ok".to_owned() } else { fault_names.join(",") }
    )
}
