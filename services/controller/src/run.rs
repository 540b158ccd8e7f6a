//! The controller loop: read -> update -> write.

use std::time::Duration;

use apdl_core::config::Gains;
use apdl_core::closed_loop::LoopSample;
use apdl_core::refusal::RefusalCode;
use apdl_core::supervisor::{Mode, Supervisor, SupervisorConfig};
use apdl_link::bridge_to_controller::{ControllerCommand, GainsPayload, controller_code};
use apdl_link::controller_to_bridge::{ActiveGains, CommandReply, Decimator, Percentiles, Telemetry};
use apdl_link::controller_to_plant::TorqueCommand;
use apdl_link::faults;
use apdl_link::plant_to_controller::PlantState;
use apdl_core::config::ConfigError;
use apdl_link::services::{self, LinkError, LinkSendError, Sender, Unit};
use apdl_runtime::{EpisodeLog, Histogram, PercentileSummary, Shutdown, Stage, WaitMode, monotonic_ns};
use serde::Serialize;

#[derive(Debug, Clone)]
pub struct ControllerLoopConfig {
    pub unit: Unit,
    pub gains: Gains,
    /// Period, limits, stops and the idle reference.
    pub supervision: SupervisorConfig,
    pub wait: WaitMode,
    /// Whether the peer blocks on events (then every send also notifies).
    pub peer_waits_on_events: bool,
    /// Stop after this many computed cycles (None: until a signal).
    pub cycles: Option<u64>,
    /// The version of the first gain set (1, or a predecessor's count when restarted).
    pub first_gains_version: u64,
    /// The bridge's telemetry rate, Hz: a sample wakes it only when it is one the bridge
    /// publishes (or brings a change of mode or faults), never every cycle.
    pub telemetry_hz: f64,
}

#[derive(Debug, Clone, Serialize)]
pub struct ControllerSummary {
    pub cycles: u64,
    pub compute_us: PercentileSummary,
    pub stale_periods: u64,
    pub commands_rejected: u64,
    /// Dropped unapplied: past their deadline.
    pub commands_expired: u64,
    pub gains_version: u64,
    /// True over model inertia the laws used at the end: identified, or 1 (the model's).
    pub inertia_ratio: f64,
    /// The identified ratio, once a move excited it (None: off, or no move yet).
    pub identified_inertia_ratio: Option<f64>,
    /// Replies, gains reports and telemetry samples that failed to send.
    pub send_failures: u64,
    /// Fault episodes, in order: (name, monotonic seconds since start), the newest kept.
    pub faults: EpisodeLog,
    /// Fault episodes in all, kept or not.
    pub fault_episodes: u64,
    /// The controller's stages of a computed cycle: from the state's publication to the
    /// controller holding it (the plant's send, the wake-up), to the step, the step, the
    /// torque's send; then, after the torque, commands taken and telemetry published.
    pub stages: Vec<Stage>,
}

impl ControllerSummary {
    /// A send that is not the torque: a failure is counted, never the loop's end.
    fn counted(&mut self, sent: Result<(), LinkSendError>) {
        if sent.is_err() {
            self.send_failures += 1;
        }
    }
}

/// How often the active gains are published again, ns.
pub const GAINS_REPEAT_NS: u64 = 500_000_000;

fn percentiles(s: PercentileSummary) -> Percentiles {
    Percentiles { p50_us: s.p50, p99_us: s.p99, p999_us: s.p999, max_us: s.max }
}

fn active(sup: &Supervisor) -> ActiveGains {
    ActiveGains { version: sup.gains_version(), mode: sup.mode() as u32, _pad: 0, gains: GainsPayload::encode(&sup.gains()) }
}

/// Applies one command and answers it with what the supervisor did.
fn apply(sup: &mut Supervisor, cmd: &ControllerCommand) -> CommandReply {
    match cmd.decode() {
        Ok(c) => {
            let r = sup.command(&c);
            match &r.outcome {
                Ok(a) => CommandReply::new(cmd.id, None, r.mode as u32, r.gains_version, format_args!("{a}")),
                Err(e) => CommandReply::new(cmd.id, Some(e.code()), r.mode as u32, r.gains_version, format_args!("{e}")),
            }
        }
        Err(e) => CommandReply::new(cmd.id, Some(RefusalCode::Malformed), sup.mode() as u32, sup.gains_version(), format_args!("malformed command: {e}")),
    }
}

/// Why the controller loop did not start, or ended before it was asked to.
#[derive(Debug, thiserror::Error)]
pub enum ControllerError {
    /// Its gains or supervision do not hold (checked before any port opens).
    #[error("supervisor")]
    Config(#[from] ConfigError),
    /// A port did not open, or the state, torque or command link broke.
    #[error(transparent)]
    Link(#[from] LinkError),
}

macro_rules! link_errors {
    ($($e:ty),*) => {$(
        impl From<$e> for ControllerError {
            fn from(e: $e) -> Self {
                Self::Link(e.into())
            }
        }
    )*};
}
link_errors!(apdl_link::LinkOpenError, apdl_link::LinkReceiveError, apdl_link::LinkWaitError, LinkSendError);

/// Runs until a signal, `cycles`, or a link error.
pub fn run(config: &ControllerLoopConfig, shutdown: &Shutdown) -> Result<ControllerSummary, ControllerError> {
    run_observed(config, shutdown, |_| {})
}

/// Records fault episodes (a bit rising) for the summary, in fixed memory.
fn note_faults(summary: &mut ControllerSummary, before: u32, now: u32, since_start_s: f64) {
    for n in faults::names(now & !before & !faults::TORQUE_LIMITED) {
        summary.faults.push(n, since_start_s);
    }
}

/// [`run`], calling `after_cycle(cycles)` after each computed cycle (for tests).
pub fn run_observed(
    config: &ControllerLoopConfig,
    shutdown: &Shutdown,
    mut after_cycle: impl FnMut(u64),
) -> Result<ControllerSummary, ControllerError> {
    let mut sup = Supervisor::new(&config.gains, config.supervision)?;
    sup.continue_versions_from(config.first_gains_version);
    let node = services::node(&format!("apdl-controller-{}", config.unit.as_str()))?;
    let state_rx = services::state_receiver(&node, &config.unit)?;
    let torque_tx = services::torque_sender(&node, &config.unit)?;
    let mode_rx = services::mode_receiver(&node, &config.unit)?;
    let command_rx = services::command_receiver(&node, &config.unit)?;
    let reply_tx = services::reply_sender(&node, &config.unit)?;
    let gains_tx = services::gains_sender(&node, &config.unit)?;
    let telemetry_tx = services::telemetry_sender(&node, &config.unit)?;
    let wake = config.peer_waits_on_events;
    let period_ns = (1e9 * config.supervision.period_s).round() as u64;
    let started_ns = monotonic_ns();
    let mut next_gains_ns = 0u64;

    let mut compute = Histogram::new();
    let mut summary = ControllerSummary {
        cycles: 0,
        compute_us: PercentileSummary::default(),
        stale_periods: 0,
        commands_rejected: 0,
        commands_expired: 0,
        gains_version: 1,
        inertia_ratio: 1.0,
        identified_inertia_ratio: None,
        send_failures: 0,
        faults: EpisodeLog::new(),
        fault_episodes: 0,
        stages: Vec::new(),
    };
    // Where a cycle's time goes (fixed-size histograms, recorded every cycle).
    let mut stages = Stages::new();
    let mut readers = Readers { due: Decimator::new(config.telemetry_hz), told: None };
    let mut last: Option<(PlantState, TorqueCommand)> = None;
    let mut next_silent_ns = u64::MAX;
    // Silence counts only while a plant is there: before its first state, or after it
    // said goodbye, the controller just waits.
    let mut plant_present = false;
    // A plant paced by the clock: its silence is a stale state. One paced by our answers
    // (lockstep) is only waiting on its machine, and a silence must change nothing, or
    // lockstep would stop reproducing `apdl simulate` whenever the machine is busy.
    let mut plant_on_clock = true;
    let mut last_bits = 0u32;
    let mut drive_disabled = false;
    let mut telemetry = Telemetry { controller: controller_code(sup.kind()), ..Telemetry::default() };

    // Read commands: mode requests on their own path first, then the others. Never blocks.
    // Replies wake the bridge (on the telemetry's event, which it waits on), so they leave
    // at once rather than with the next sample.
    let take_commands = |sup: &mut Supervisor, summary: &mut ControllerSummary, telemetry: &mut Telemetry| -> Result<(), LinkError> {
        let mut replied = false;
        for rx in [&mode_rx, &command_rx] {
            while let Some(cmd) = rx.try_next()? {
                replied = true;
                // Its sender told the client it timed out (a controller stopped meanwhile
                // finds it on waking): never applied later.
                if cmd.expired(monotonic_ns()) {
                    summary.commands_expired += 1;
                    telemetry.commands_expired = summary.commands_expired;
                    let why = format_args!("expired: the command waited past its deadline and was not applied");
                    summary.counted(reply_tx.send(CommandReply::new(cmd.id, Some(RefusalCode::TimedOut), sup.mode() as u32, sup.gains_version(), why), false));
                    continue;
                }
                let before = (sup.gains_version(), sup.mode());
                let reply = apply(sup, &cmd);
                if reply.accepted == 0 {
                    summary.commands_rejected += 1;
                }
                telemetry.last_command_id = cmd.id;
                // The new active set before its reply: whoever reads the reply finds it.
                if before != (sup.gains_version(), sup.mode()) {
                    summary.counted(gains_tx.send(active(sup), false));
                }
                summary.counted(reply_tx.send(reply, false));
            }
        }
        if replied {
            let _ = telemetry_tx.notifier.notify();
        }
        Ok(())
    };

    let listeners = [state_rx.raw_fd(), command_rx.raw_fd(), mode_rx.raw_fd()];
    // Under systemd: ready once the ports are open, and the watchdog fed by this loop.
    let mut systemd = apdl_runtime::notify::Notifier::from_env();
    systemd.as_ref().inspect(|n| n.ready());
    while !shutdown.requested() && config.cycles.is_none_or(|n| summary.cycles < n) {
        apdl_runtime::notify::alive(&mut systemd, monotonic_ns());
        // Between cycles: commands that woke the loop, or came with no plant there.
        take_commands(&mut sup, &mut summary, &mut telemetry)?;
        let mut state = state_rx.newest()?;
        if state.is_none() && config.wait == WaitMode::Event {
            // The state's wake-ups are cleared before the sleep, not after it: a state that
            // wakes the loop is read at once, and one sent after the clearing wakes it again.
            state_rx.wait(Duration::ZERO)?;
            state = state_rx.newest()?;
            if state.is_none() {
                // Woken by the state, or by a command (taken at once, between cycles, so it
                // waits for no cycle): then round again.
                let ready = apdl_runtime::wakeup::wait_any(&listeners, Duration::from_nanos(period_ns));
                if ready & 0b110 != 0 {
                    command_rx.wait(Duration::ZERO)?;
                    mode_rx.wait(Duration::ZERO)?;
                }
                state = state_rx.newest()?;
            }
        }
        let now = monotonic_ns();
        // Again twice a second: iceoryx2 hands its history only to subscribers it has
        // seen, so a bridge that starts (or restarts) later learns the gains from this.
        if now >= next_gains_ns {
            summary.counted(gains_tx.send(active(&sup), false));
            next_gains_ns = now + GAINS_REPEAT_NS;
        }
        let Some(state) = state else {
            if plant_present && !plant_on_clock && now >= next_silent_ns {
                // Still alive (a repeat, so `apdl up` sees which process is hung), and
                // nothing else changes.
                next_silent_ns = now + period_ns;
                telemetry.repeats_last = 1;
                publish(&telemetry_tx, &mut telemetry, &mut summary, &mut readers);
            } else if plant_present && now >= next_silent_ns {
                next_silent_ns = now + period_ns;
                let bits = sup.silent();
                if bits & faults::STALE_STATE != 0 {
                    summary.stale_periods += 1;
                    note_faults(&mut summary, last_bits, bits, (now - started_ns) as f64 * 1e-9);
                    last_bits = bits;
                    telemetry.faults = bits;
                    telemetry.mode = sup.mode() as u32;
                    telemetry.stale_periods = summary.stale_periods;
                    telemetry.repeats_last = 1;
                    publish(&telemetry_tx, &mut telemetry, &mut summary, &mut readers);
                }
            } else if config.wait == WaitMode::Spin {
                std::hint::spin_loop();
            }
            continue;
        };
        plant_present = state.faults & faults::PLANT_STOPPED == 0;
        plant_on_clock = state.lockstep == 0;
        next_silent_ns = now + period_ns;
        if !plant_present {
            continue;
        }
        // The same state again (lockstep re-send): answer again, compute nothing.
        if let Some((prev, answer)) = last
            && (prev.run, prev.seq) == (state.run, state.seq)
        {
            torque_tx.send(answer, wake)?;
            continue;
        }
        // A plant that restarted (a new run): forget the old history.
        if last.is_some_and(|(prev, _)| state.run != prev.run) {
            sup.restart();
        }
        telemetry.plant_run = state.run;
        telemetry.repeats_last = 0;
        // A disabled drive (its brake holds) waits for answers every period before it
        // enables: answer, compute nothing. Once enabled, start afresh from where the
        // mechanism is.
        telemetry.drive_error_codes = state.drive_error_codes;
        telemetry.bus = state.bus;
        if state.drive_enabled == 0 {
            // Drives that a lost bus took out of the loop stop the station (it holds where
            // the mechanism is once they are back); a silence of the bus while the drive is
            // disabled anyway, or a fault of a drive not yet enabled (reset on its way),
            // stops nothing.
            if last.is_some_and(|(prev, _)| prev.drive_enabled != 0 && prev.run == state.run) {
                sup.plant_faults(state.faults & faults::DRIVE_LOST, &state.measurement());
            }
            sup.heard_disabled();
            let answer = TorqueCommand { seq: state.seq, ..TorqueCommand::default() };
            torque_tx.send(answer, wake)?;
            last = Some((state, answer));
            drive_disabled = true;
            // What the drive reports (a timeout, its brake) still reaches status.
            let bits = state.faults | sup.standing_faults();
            if bits != 0 {
                note_faults(&mut summary, last_bits, bits, (monotonic_ns() - started_ns) as f64 * 1e-9);
                last_bits = bits;
                telemetry.seq = state.seq;
                telemetry.t_s = state.plant_time_s;
                telemetry.theta_rad = state.theta_rad;
                // The answer is no torque: the drive is disabled (its brake holds).
                (telemetry.torque_nm, telemetry.u_eq_nm, telemetry.u_tddo_nm, telemetry.u_re_nm) = ([0.0; 2], [0.0; 2], [0.0; 2], [0.0; 2]);
                telemetry.faults = bits;
                telemetry.mode = sup.mode() as u32;
                publish(&telemetry_tx, &mut telemetry, &mut summary, &mut readers);
            }
            continue;
        }
        if drive_disabled {
            sup.restart();
            drive_disabled = false;
        }
        // Update.
        let t0 = monotonic_ns();
        let measurement = state.measurement();
        // A drive enabled and a bus briefly silent: the drives ride it out on the last torque.
        sup.plant_faults(state.faults & !faults::DRIVE_LOST, &measurement);
        let cycle = sup.cycle(&measurement);
        let t1 = monotonic_ns();
        let compute_ns = t1 - t0;
        // Write: the torque first; the timings and telemetry after it (they never delay
        // the plant).
        let answer = TorqueCommand { seq: state.seq, torque_nm: cycle.output.torque_nm.into(), faults: cycle.faults, _pad: 0, published_ns: t1 };
        torque_tx.send(answer, wake)?;
        let t2 = monotonic_ns();
        stages.woken.record_ns(now.saturating_sub(state.published_ns));
        stages.read.record_ns(t0 - now);
        compute.record_ns(compute_ns);
        stages.torque.record_ns(t2 - t1);
        last = Some((state, answer));
        summary.cycles += 1;
        // Commands that came while this cycle waited for its state: taken now, after the
        // torque (never delaying it), so they wait at most one period.
        let commands_from = monotonic_ns();
        take_commands(&mut sup, &mut summary, &mut telemetry)?;
        let t3 = monotonic_ns();
        stages.commands.record_ns(t3 - commands_from);

        let bits = cycle.faults | state.faults;
        note_faults(&mut summary, last_bits, bits, (monotonic_ns() - started_ns) as f64 * 1e-9);
        last_bits = bits;
        telemetry.set_sample(&LoopSample { step: state.seq, measurement, theta_true_rad: measurement.theta_rad, reference: cycle.reference, output: cycle.output, faults: bits });
        // The mode now: a command taken after this cycle's torque already shows, and so
        // does its `estop` bit (set exactly while the mode is ESTOP), or a sample would say
        // ESTOP without it.
        let stopped = if sup.mode() == Mode::Estop { faults::ESTOP } else { 0 };
        telemetry.faults = bits | stopped;
        telemetry.mode = sup.mode() as u32;
        telemetry.gains_version = sup.gains_version();
        telemetry.target_range_m = sup.target_range_m(state.plant_time_s).unwrap_or(0.0);
        telemetry.commands_rejected = summary.commands_rejected;
        telemetry.cycles = summary.cycles;
        telemetry.compute_ns = compute_ns;
        telemetry.latency_ns = state.last_latency_ns;
        telemetry.deadline_misses = state.deadline_misses;
        if summary.cycles % 256 == 1 {
            telemetry.compute = percentiles(compute.summary());
        }
        publish(&telemetry_tx, &mut telemetry, &mut summary, &mut readers);
        stages.telemetry.record_ns(monotonic_ns() - t3);
        after_cycle(summary.cycles);
    }
    summary.compute_us = compute.summary();
    summary.stages = vec![
        stages.woken.stage("state to controller"),
        stages.read.stage("controller read"),
        compute.stage("step"),
        stages.torque.stage("torque publish"),
        stages.commands.stage("commands after the torque"),
        stages.telemetry.stage("telemetry after the torque"),
    ];
    summary.gains_version = sup.gains_version();
    summary.inertia_ratio = sup.inertia_ratio();
    summary.identified_inertia_ratio = sup.identified_inertia_ratio();
    summary.fault_episodes = summary.faults.total();
    Ok(summary)
}

/// The stages of a computed cycle the controller times (the step is `compute`).
struct Stages {
    woken: Histogram,
    read: Histogram,
    torque: Histogram,
    commands: Histogram,
    telemetry: Histogram,
}

impl Stages {
    fn new() -> Self {
        Self { woken: Histogram::new(), read: Histogram::new(), torque: Histogram::new(), commands: Histogram::new(), telemetry: Histogram::new() }
    }
}

/// Which samples wake the telemetry's readers: those the bridge publishes, and any that
/// changes the mode or faults (the status goes out at once). The others wait in the
/// readers' buffer for their next wake-up.
struct Readers {
    due: Decimator,
    /// (mode, faults) of the last sample that woke them.
    told: Option<(u32, u32)>,
}

impl Readers {
    fn wake_for(&mut self, t: &Telemetry) -> bool {
        let due = t.repeats_last == 0 && self.due.admit(t.plant_run, t.t_s);
        let key = (t.mode, t.faults & !faults::TORQUE_LIMITED);
        let changed = self.told != Some(key);
        if due || changed {
            self.told = Some(key);
        }
        due || changed
    }
}

/// Telemetry is best effort: a failed send is counted, never the loop's end. A sample the
/// bridge publishes wakes it (a non-blocking notification), so it leaves at once.
fn publish(tx: &Sender<Telemetry>, t: &mut Telemetry, summary: &mut ControllerSummary, readers: &mut Readers) {
    t.published_ns = monotonic_ns();
    t.send_failures = summary.send_failures.min(u64::from(u32::MAX)) as u32;
    let wake = readers.wake_for(t);
    summary.counted(tx.send(*t, wake));
}

