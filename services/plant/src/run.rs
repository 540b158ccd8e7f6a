//! The plant loop.

use std::time::Duration;

use apdl_core::Axes;
use apdl_link::controller_to_plant::TorqueCommand;
use apdl_link::plant_to_controller::PlantState;
use apdl_link::services::{self, LinkError, Receiver, Sender, Unit};
use apdl_link::faults;
use apdl_runtime::{EpisodeLog, Histogram, PercentileSummary, Shutdown, Stage, WaitMode, monotonic_ns};
use serde::Serialize;

use crate::PlantDriver;

/// How the plant loop runs.
#[derive(Debug, Clone)]
pub struct PlantLoopConfig {
    pub unit: Unit,
    pub rate_hz: f64,
    /// Advance exactly one period per torque command, as fast as the pair can go.
    pub lockstep: bool,
    /// Stop after this many periods (None: until a signal).
    pub cycles: Option<u64>,
    /// No torque for this many periods -> the drive's own quick stop and TORQUE_TIMEOUT.
    pub torque_timeout_periods: u64,
    /// Held at rest by the quick stop this long, s, the drive engages the brake and
    /// disables itself until a controller answers again.
    pub brake_after_s: f64,
    /// Real time: how long after the start of a period the torque may still arrive, as a
    /// fraction of the period. Later counts as a deadline miss (the last command is held).
    pub torque_budget: f64,
    pub wait: WaitMode,
    /// Whether the peer blocks on events (then every send also notifies).
    pub peer_waits_on_events: bool,
}

impl Default for PlantLoopConfig {
    fn default() -> Self {
        Self {
            unit: Unit::default(),
            rate_hz: 1000.0,
            lockstep: false,
            cycles: None,
            torque_timeout_periods: 5,
            brake_after_s: 2.0,
            torque_budget: 0.5,
            wait: WaitMode::Event,
            peer_waits_on_events: true,
        }
    }
}

/// What the plant measured, written as JSON at exit.
#[derive(Debug, Clone, Serialize)]
pub struct PlantSummary {
    pub rate_hz: f64,
    pub cycles: u64,
    pub deadline_misses: u64,
    /// From publishing a state to receiving the torque that answers it.
    pub latency_us: PercentileSummary,
    /// Wake-up time minus the period's deadline (real time only).
    pub jitter_us: PercentileSummary,
    /// Periods the drive held the mechanism itself because the controller was silent.
    pub torque_timeout_periods: u64,
    /// Times the watchdog engaged the holding brake (a start, with the brake on until the
    /// controller answers, is not one).
    pub brake_engagements: u64,
    /// Periods that passed while this process did not run (stalled, or woke more than a
    /// period late): the drive kept its last command, or its quick stop, meanwhile.
    pub skipped_periods: u64,
    /// Fault episodes, in order: ("torque-timeout", "brake" or "plant-stalled", plant time s), the newest kept.
    pub faults: EpisodeLog,
    /// Fault episodes in all, kept or not.
    pub fault_episodes: u64,
    /// The plant's stages of a cycle: its publication of the state (the send, with the
    /// notification), and from the controller's publication of the torque to the plant
    /// holding it (the controller's send, the wake-up).
    pub stages: Vec<Stage>,
    /// The drives' bus (an EtherCAT driver's): exchanges, errors, losses.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bus: Option<crate::BusCounters>,
}

struct Ports {
    state: Sender<PlantState>,
    torque: Receiver<TorqueCommand>,
}

/// Runs the loop until `cycles`, a signal, or a link error.
pub fn run(config: &PlantLoopConfig, driver: &mut dyn PlantDriver, shutdown: &Shutdown) -> Result<PlantSummary, LinkError> {
    let node = services::node(&format!("apdl-plant-{}", config.unit.as_str()))?;
    let ports = Ports { state: services::state_sender(&node, &config.unit)?, torque: services::torque_receiver(&node, &config.unit)? };
    let period_s = 1.0 / config.rate_hz;
    let period_ns = (1e9 / config.rate_hz).round() as u64;
    let budget_ns = (config.torque_budget * period_ns as f64) as u64;
    let wake = config.peer_waits_on_events;
    if !config.lockstep {
        apdl_runtime::clock::set_timer_slack_ns(1);
    }
    let mut latency = Histogram::new();
    let mut jitter = Histogram::new();
    let mut summary = PlantSummary {
        rate_hz: config.rate_hz,
        cycles: 0,
        deadline_misses: 0,
        latency_us: PercentileSummary::default(),
        jitter_us: PercentileSummary::default(),
        torque_timeout_periods: 0,
        brake_engagements: 0,
        skipped_periods: 0,
        faults: EpisodeLog::new(),
        fault_episodes: 0,
        stages: Vec::new(),
        bus: None,
    };
    driver.start();
    let (mut publish, mut woken) = (Histogram::new(), Histogram::new());
    let mut command = Axes::zeros();
    let mut drive = Drive::new(config);
    let mut last_latency_ns = 0u64;
    // First deadline a little ahead, so the controller's first wake is not a miss.
    let start_ns = monotonic_ns() + 2 * period_ns;
    let run = monotonic_ns();
    let mut k: u64 = 0;
    // Under systemd: ready once the ports are open, and the watchdog fed by this loop.
    let mut systemd = apdl_runtime::notify::Notifier::from_env();
    systemd.as_ref().inspect(|n| n.ready());
    while config.cycles.is_none_or(|n| k < n) && !shutdown.requested() {
        apdl_runtime::notify::alive(&mut systemd, monotonic_ns());
        let deadline_ns = start_ns + k * period_ns;
        if !config.lockstep {
            config.wait.until(deadline_ns);
            let now = monotonic_ns();
            jitter.record_ns(now.saturating_sub(deadline_ns));
            // Woken after the next period began (the process stalled): time cannot be
            // replayed. The drive went on without us, latching the last command until its
            // watchdog took over; resume at the present period.
            let present = (now - start_ns) / period_ns;
            if present > k {
                // A wake-up a few periods late is the machine's noise; a stall long
                // enough for the watchdog is an episode.
                if drive.enabled && present - k >= config.torque_timeout_periods {
                    summary.faults.push("plant-stalled", driver.read().t_s);
                }
                while k < present {
                    drive.watch(driver, &mut summary);
                    let torque = drive.torque(driver, &mut summary, false, k, command);
                    driver.skip(&torque, (k + 1) as f64 * period_s);
                    summary.skipped_periods += 1;
                    k += 1;
                }
                last_latency_ns = 0;
                continue;
            }
        }
        drive.watch(driver, &mut summary);
        let m = driver.read();
        let mut state = PlantState {
            seq: k,
            plant_time_s: m.t_s,
            published_ns: 0,
            theta_rad: m.theta_rad.into(),
            theta_dot_rad_s: m.theta_dot_rad_s.into(),
            theta_ddot_rad_s2: m.theta_ddot_rad_s2.into(),
            applied_torque_nm: m.applied_torque_nm.into(),
            faults: drive.bits(driver),
            has_acceleration: u32::from(driver.has_acceleration()),
            has_velocity: u32::from(driver.has_velocity()),
            drive_enabled: u32::from(drive.enabled),
            lockstep: u32::from(config.lockstep),
            drive_error_codes: driver.error_codes(),
            period_s,
            bus: driver.bus().map_or_else(Default::default, |b| apdl_link::plant_to_controller::BusFigures {
                exchanges: b.cycles,
                failed: b.timeouts + b.wkc_errors + b.left_op,
                losses: b.losses,
                round_trip_ns: (b.last_round_trip_us * 1e3) as u64,
            }),
            last_latency_ns,
            deadline_misses: summary.deadline_misses,
            run,
        };
        state.published_ns = monotonic_ns();
        ports.state.send(state, wake)?;
        // Recorded once answered: the controller, woken on this core, runs only once this
        // process waits. (Lockstep may send the state again, with a new time.)
        let (published_ns, sent_ns) = (state.published_ns, monotonic_ns());
        let answer = if config.lockstep {
            wait_lockstep(&ports, &mut state, config.wait, wake, shutdown)?
        } else {
            wait_until(&ports, k, deadline_ns + budget_ns, config.wait)?
        };
        publish.record_ns(sent_ns - published_ns);
        let answered = answer.is_some();
        match answer {
            Some(cmd) => {
                let now = monotonic_ns();
                last_latency_ns = now.saturating_sub(state.published_ns);
                latency.record_ns(last_latency_ns);
                // Only the controller's computed torques (a disabled drive's answers are
                // not timed).
                if drive.enabled && cmd.published_ns != 0 {
                    woken.record_ns(now.saturating_sub(cmd.published_ns));
                }
                command = Axes::from(cmd.torque_nm);
                // A drive in fault, and a controller that no longer stops the station (the
                // operator's RUN): the drive walks to OPERATION ENABLED again, its fault
                // reset on the way (`PlantDriver::release`).
                if drive.enabled && state.faults & faults::DRIVE_FAULT != 0 && cmd.faults & faults::ESTOP == 0 {
                    drive.disable(true);
                }
            }
            None if !shutdown.requested() => {
                last_latency_ns = 0;
                summary.deadline_misses += 1;
            }
            None => break,
        }
        let torque = drive.torque(driver, &mut summary, answered, k, command);
        if !config.lockstep {
            driver.period_ends_at(deadline_ns + period_ns);
        }
        driver.write(&torque, (k + 1) as f64 * period_s);
        k += 1;
    }
    // Say goodbye, so the controller does not take the silence for a fault.
    let m = driver.read();
    let goodbye = PlantState {
        seq: k,
        plant_time_s: m.t_s,
        published_ns: monotonic_ns(),
        faults: drive.bits(driver) | faults::PLANT_STOPPED,
        lockstep: u32::from(config.lockstep),
        period_s,
        run,
        ..PlantState::default()
    };
    ports.state.send(goodbye, wake)?;
    summary.cycles = k;
    summary.fault_episodes = summary.faults.total();
    summary.latency_us = latency.summary();
    summary.jitter_us = jitter.summary();
    summary.stages = vec![publish.stage("plant publish"), woken.stage("torque to plant")];
    summary.stages.extend(driver.stages());
    summary.bus = driver.bus();
    Ok(summary)
}

/// How long a controller must answer before the drive enables, s (in periods answered,
/// none silent as long as the watchdog): the walk through CiA 402's states, one per cycle
/// on a real drive, and the brake's release.
const ENABLE_S: f64 = 0.02;

/// The drive between the loop and the mechanism, as a CiA 402 drive: disabled, its brake
/// holding, until a controller has answered for [`ENABLE_S`] (so a start
/// raises no fault); then operation enabled, the controller's torque acting and the
/// watchdog armed. A controller silent for
/// `torque_timeout_periods` gets the drive's quick stop, which holds the mechanism; only
/// after `brake_after_s` at rest under it does the brake engage and the drive disable
/// itself, so a brief timeout never cycles the brake.
struct Drive {
    timeout_periods: u64,
    brake_after_periods: u64,
    enable_periods: u64,
    /// Periods answered while disabled, with no silence as long as the watchdog's.
    handshake: u64,
    enabled: bool,
    ever_enabled: bool,
    last_answered: u64,
    timed_out: bool,
    rest_periods: u64,
    /// The driver's faults last seen ([`Drive::watch`]).
    driver_faults: u32,
    /// Reset the drives' faults when enabling next (the start is one such time).
    reset_pending: bool,
}

impl Drive {
    fn new(config: &PlantLoopConfig) -> Self {
        Self {
            timeout_periods: config.torque_timeout_periods,
            brake_after_periods: (config.brake_after_s * config.rate_hz).round() as u64,
            enable_periods: ((ENABLE_S * config.rate_hz).round() as u64).max(3),
            handshake: 0,
            // Lockstep is the offline simulation run across processes: its first period is
            // the controller's, as in `apdl simulate`.
            enabled: config.lockstep,
            ever_enabled: config.lockstep,
            last_answered: 0,
            timed_out: false,
            rest_periods: 0,
            driver_faults: 0,
            reset_pending: true,
        }
    }

    /// The driver's own faults, each period: a drive that faults is logged (the controller
    /// stops the station); a bus silent for a few cycles is `drive-lost` (the drives ride it
    /// out on the last torque, and the loop goes on if it answers again within their
    /// watchdog); drives that stopped by themselves disable the drive here, until the bus is
    /// back and they can be enabled again.
    fn watch(&mut self, driver: &mut dyn PlantDriver, summary: &mut PlantSummary) {
        let bits = driver.faults() & (faults::DRIVE_FAULT | faults::DRIVE_LOST);
        let new = bits & !self.driver_faults;
        // A drive that faulted before the bus was lost keeps its fault for the operator's RUN.
        let faulted_before = self.driver_faults & faults::DRIVE_FAULT != 0;
        self.driver_faults = bits;
        if new & faults::DRIVE_FAULT != 0 {
            summary.faults.push("drive-fault", driver.read().t_s);
            let [a, p] = driver.error_codes();
            eprintln!("plant: drive fault: azimuth {a:#06x} ({}), pitch {p:#06x} ({})", apdl_core::drive::error_text(a), apdl_core::drive::error_text(p));
        }
        if new & faults::DRIVE_LOST != 0 {
            summary.faults.push("drive-lost", driver.read().t_s);
        }
        if self.enabled && driver.lost() {
            eprintln!("plant: the drives stopped by themselves (their bus lost): disabled until they can be enabled again");
            // Their watchdog's fault is reset on the way back; one from before is not.
            self.disable(!faulted_before);
        }
    }

    /// Back to disabled: the drive's own quick stop, then its brake, until a controller has
    /// answered steadily again; `reset`: the drives' faults are reset on the way back.
    fn disable(&mut self, reset: bool) {
        self.reset_pending |= reset;
        self.enabled = false;
        self.handshake = 0;
        self.timed_out = false;
        self.rest_periods = 0;
    }

    /// The torque over period `k`: the controller's `command` (answered in this period, or
    /// the latest within the timeout), or the drive's own.
    fn torque(&mut self, driver: &mut dyn PlantDriver, summary: &mut PlantSummary, answered: bool, k: u64, command: Axes) -> Axes {
        if !self.enabled {
            // A late answer is the machine's noise and does not start the walk over; only a
            // silence as long as the watchdog's does (as a CiA 402 drive's own watchdog).
            if !driver.ready() {
                self.handshake = 0;
            } else if answered {
                self.handshake += 1;
                self.last_answered = k;
            } else if k - self.last_answered >= self.timeout_periods {
                self.handshake = 0;
            }
            if self.handshake >= self.enable_periods {
                // The brake released, the drive holds this last period itself, and is
                // enabled from the next: the state says so before any controller torque acts.
                if std::mem::take(&mut self.reset_pending) {
                    driver.reset_faults();
                }
                driver.release();
                let tau = driver.quick_stop();
                driver.release();
                self.enabled = true;
                self.ever_enabled = true;
                self.timed_out = false;
                self.last_answered = k;
                self.rest_periods = 0;
                self.handshake = 0;
                return tau;
            }
            let tau = driver.quick_stop();
            if driver.at_rest() {
                driver.engage_brake();
                return Axes::zeros();
            }
            return tau;
        }
        if answered {
            if self.timed_out {
                driver.release();
            }
            self.timed_out = false;
            self.last_answered = k;
            self.rest_periods = 0;
            return command;
        }
        if k - self.last_answered < self.timeout_periods {
            return command;
        }
        if !self.timed_out {
            summary.faults.push("torque-timeout", driver.read().t_s);
            self.timed_out = true;
        }
        summary.torque_timeout_periods += 1;
        let tau = driver.quick_stop();
        self.rest_periods = if driver.at_rest() { self.rest_periods + 1 } else { 0 };
        if self.rest_periods >= self.brake_after_periods {
            driver.engage_brake();
            self.enabled = false;
            summary.brake_engagements += 1;
            summary.faults.push("brake", driver.read().t_s);
            return Axes::zeros();
        }
        tau
    }

    /// The drive's [`faults`] bits. Before the first controller the brake is the drive's
    /// normal state, not a fault.
    fn bits(&self, driver: &dyn PlantDriver) -> u32 {
        let mut bits = driver.faults();
        if !self.ever_enabled {
            bits &= !faults::BRAKE;
        }
        if self.timed_out {
            bits |= faults::TORQUE_TIMEOUT;
        }
        bits
    }
}

/// Real time: the torque answering `seq`, if it comes before `until_ns`.
fn wait_until(ports: &Ports, seq: u64, until_ns: u64, mode: WaitMode) -> Result<Option<TorqueCommand>, LinkError> {
    loop {
        while let Some(cmd) = ports.torque.try_next()? {
            if cmd.seq == seq {
                return Ok(Some(cmd));
            }
        }
        let now = monotonic_ns();
        if now >= until_ns {
            return Ok(None);
        }
        match mode {
            WaitMode::Spin => std::hint::spin_loop(),
            WaitMode::Event => ports.torque.wait(Duration::from_nanos(until_ns - now))?,
        }
    }
}

/// Lockstep: waits as long as it takes, re-sending the state every 20 ms so that a
/// controller that starts (or restarts) late still gets it.
fn wait_lockstep(ports: &Ports, state: &mut PlantState, mode: WaitMode, wake: bool, shutdown: &Shutdown) -> Result<Option<TorqueCommand>, LinkError> {
    let resend_ns = 20_000_000;
    loop {
        let until = monotonic_ns() + resend_ns;
        loop {
            while let Some(cmd) = ports.torque.try_next()? {
                if cmd.seq == state.seq {
                    return Ok(Some(cmd));
                }
            }
            if shutdown.requested() {
                return Ok(None);
            }
            let now = monotonic_ns();
            if now >= until {
                break;
            }
            match mode {
                WaitMode::Event => ports.torque.wait(Duration::from_nanos(until - now))?,
                WaitMode::Spin => std::hint::spin_loop(),
            }
        }
        state.published_ns = monotonic_ns();
        ports.state.send(*state, wake)?;
    }
}
