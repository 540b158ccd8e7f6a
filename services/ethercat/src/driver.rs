//! The EtherCAT driver behind the plant process's [`PlantDriver`]: per axis a CiA 402
//! drive in cyclic synchronous torque mode, found by its position and checked by its
//! identity, configured in PRE-OP (mode, PDO mapping, torque limit, watchdog), walked to
//! OPERATION ENABLED on the station's commands. One bus cycle per period: `write` latches
//! the torque and exchanges the process data, so the torque written in cycle k acts in
//! cycle k+1 (the station declares `actuator.delay_periods = 1`), and `read` gives the
//! state the drives latched in the last cycle.

use anyhow::{Context, anyhow, bail, ensure};
use apdl_core::Axes;
use apdl_core::drive::{AxisDrive, DriveConfig};
use apdl_core::plant::{Measurement, Rates};
use apdl_plant::{BusCounters, PlantDriver};
use ethercrab::subdevice_group::Op;

use crate::bus::{Bus, Group};
use crate::cia402::{self, Goal, State, obj};

const AXIS_NAMES: [&str; 2] = ["azimuth", "pitch"];
/// Below this rate the quick stop has brought the axis to rest, rad/s.
const AT_REST_RAD_S: f64 = 0.02;
/// The drives stop by themselves when the MainDevice is silent this long (the sync
/// manager watchdog, ESC register 0x0420 in units of 100 µs; the ESC's own default).
pub const WATCHDOG_S: f64 = 0.1;
const WATCHDOG_DIVIDER: u16 = 0x0400;
const WATCHDOG_PD: u16 = 0x0420;
const AL_CONTROL: u16 = 0x0120;
/// The bus silent (no frame back within its budget, or a wrong working counter) for this
/// many cycles in a row is `drive-lost`: four, so that the loss is told within five cycles
/// of its cause whatever the phase of the cycle it came in.
pub const LOST_AFTER_CYCLES: u32 = 4;
/// A cyclic exchange is given up when its period ends (or after the PDU timeout, if
/// sooner), less this margin: the loop's next period must not wait on a bus that does not
/// answer. A loop that is late already still gives it this share of a period.
const EXCHANGE_MARGIN_S: f64 = 50e-6;
const EXCHANGE_MIN: f64 = 0.2;
/// Cycles a fault reset may take (its walk, a silent cycle or two) before a drive still in
/// fault is reported again: the reset itself is not a new fault.
const RESET_CYCLES: u32 = 20;
/// Asked to enable, a drive that is not in OPERATION ENABLED after this long, s, has
/// refused (safe torque off, a fault of its own it does not report): `drive-fault`.
const ENABLE_WITHIN_S: f64 = 0.25;
/// A re-initialisation that failed is tried again after this long, s (each blocks the
/// plant loop while the drives are disabled anyway).
const REINIT_EVERY_S: f64 = 1.0;
/// The PDO mapping written at start: RxPDO 0x1600 and TxPDO 0x1A00 (index, sub, bits).
const RX_MAPPING: [(u16, u8, u8); 2] = [(obj::CONTROLWORD, 0, 16), (obj::TARGET_TORQUE, 0, 16)];
const TX_MAPPING: [(u16, u8, u8); 5] = [(obj::STATUSWORD, 0, 16), (obj::POSITION_ACTUAL, 0, 32), (obj::VELOCITY_ACTUAL, 0, 32), (obj::TORQUE_ACTUAL, 0, 16), (obj::ERROR_CODE, 0, 16)];

/// One axis as the driver knows it.
#[derive(Debug, Clone)]
struct Axis {
    config: AxisDrive,
    /// Index in the group.
    index: usize,
    name: String,
    /// Mechanism N m per thousandth of rated torque.
    nm_per_permille: f64,
    /// Thousandths the station's torque limit allows.
    max_permille: i16,
    counts_per_rad: f64,
    state: State,
    error_code: u16,
    controlword: u16,
}

impl Axis {
    fn theta(&self, counts: i32) -> f64 {
        (i64::from(counts) - self.config.zero_offset_counts) as f64 / self.counts_per_rad * self.config.direction
    }
}

pub struct EthercatDriver {
    bus: Bus,
    /// In OP while the driver runs; taken by [`EthercatDriver::stop`].
    group: Option<Group<Op>>,
    axes: [Axis; 2],
    expected_wkc: u16,
    period_s: f64,
    goal: Goal,
    reset: bool,
    /// Cycles since the reset was asked for.
    reset_cycles: u32,
    /// Cycles asked to enable with a drive not (yet) enabled; beyond [`ENABLE_WITHIN_S`]
    /// the drive refused.
    enabling_cycles: u32,
    refused_enable: bool,
    latest: Measurement,
    /// Consecutive cycles without a good exchange.
    silent: u32,
    /// Where the loop's period ends (`PlantDriver::period_ends_at`), taken by the exchange.
    period_ends_ns: Option<u64>,
    /// The last good exchange began, monotonic ns.
    last_good_ns: u64,
    /// The bus answered again after a loss: re-initialise the drives.
    answered_while_lost: bool,
    /// Not before this (monotonic ns): the last re-initialisation failed.
    next_reinit_ns: u64,
    config: DriveConfig,
    torque_limit_nm: [f64; 2],
    /// The watchdog is armed (the loop runs): a re-initialisation arms it again.
    armed: bool,
    pub counters: BusCounters,
    /// The bus round trip of every exchange.
    round_trip: apdl_runtime::Histogram,
}

impl std::fmt::Debug for EthercatDriver {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EthercatDriver").field("bus", &self.bus).field("axes", &self.axes).field("goal", &self.goal).field("counters", &self.counters).finish_non_exhaustive()
    }
}

impl EthercatDriver {
    /// Opens the segment, checks and configures both drives and brings them to OP
    /// (the drives disabled: their brakes hold until the station enables them).
    pub fn open(config: &DriveConfig, torque_limit_nm: [f64; 2], rate_hz: f64) -> anyhow::Result<Self> {
        config.validate().context("invalid [drive]")?;
        let bus = Bus::open(&config.interface, std::time::Duration::from_secs_f64(config.pdu_timeout_s()))?;
        let (group, axes, found) = configure(&bus, config, torque_limit_nm, 0)?;
        let mut d = Self {
            bus,
            group: Some(group),
            axes,
            // Every SubDevice reads its inputs and writes its outputs: 3 each.
            expected_wkc: 3 * found as u16,
            period_s: 1.0 / rate_hz,
            goal: Goal::Disabled,
            reset: false,
            reset_cycles: 0,
            enabling_cycles: 0,
            refused_enable: false,
            latest: Measurement {
                t_s: 0.0,
                theta_rad: Axes::zeros(),
                theta_dot_rad_s: Axes::zeros(),
                theta_ddot_rad_s2: Axes::zeros(),
                applied_torque_nm: Axes::zeros(),
                rates: Rates::default(),
            },
            silent: 0,
            period_ends_ns: None,
            last_good_ns: 0,
            answered_while_lost: false,
            next_reinit_ns: 0,
            config: config.clone(),
            torque_limit_nm,
            armed: false,
            counters: BusCounters::default(),
            round_trip: apdl_runtime::Histogram::new(),
        };
        // A first exchange, so that the first state read is the mechanism's: with the whole
        // PDU timeout to answer in (no loop runs yet), and a few tries (a stalled machine).
        for _ in 0..3 {
            d.period_ends_ns = Some(apdl_runtime::monotonic_ns() + (d.config.pdu_timeout_s() * 1e9) as u64);
            d.exchange(&Axes::zeros(), d.period_s);
            if d.silent == 0 {
                break;
            }
        }
        ensure!(d.silent == 0, "the drives did not answer their first cycles on `{}` ({} tries)", config.interface, d.silent);
        d.period_ends_ns = None;
        Ok(d)
    }

    /// The bus answered again after a loss: the drives found, checked and configured again
    /// and brought to OP, disabled (the station enables them as at its start). Blocks for
    /// the scan, while the drives are disabled.
    fn reinit(&mut self) {
        let now = apdl_runtime::monotonic_ns();
        if now < self.next_reinit_ns {
            return;
        }
        self.group = None;
        match configure(&self.bus, &self.config, self.torque_limit_nm, if self.armed { watchdog_units() } else { 0 }) {
            Ok((group, axes, found)) => {
                self.group = Some(group);
                self.axes = axes;
                self.expected_wkc = 3 * found as u16;
                self.goal = Goal::Disabled;
                self.silent = 0;
                self.answered_while_lost = false;
                self.counters.reinits += 1;
                eprintln!("plant: EtherCAT: the drives answer again and were re-initialised: {}", self.describe());
            }
            Err(e) => {
                self.next_reinit_ns = apdl_runtime::monotonic_ns() + (REINIT_EVERY_S * 1e9) as u64;
                eprintln!("plant: EtherCAT: re-initialising the drives failed (again in {REINIT_EVERY_S} s): {e:#}");
            }
        }
    }

    /// The names and states of the drives, for the log.
    pub fn describe(&self) -> String {
        self.axes.iter().zip(AXIS_NAMES).map(|(a, axis)| format!("{axis} `{}`: {}", a.name, a.state.name())).collect::<Vec<_>>().join("; ")
    }

    /// One bus cycle: the outputs written (controlword and target torque), the frame
    /// exchanged, the inputs taken.
    fn exchange(&mut self, torque_nm: &Axes, until_s: f64) {
        if self.bus_lost() && self.answered_while_lost {
            self.reinit();
        }
        self.reset_cycles = self.reset_cycles.saturating_add(1);
        let md = self.bus.maindevice;
        for (i, a) in self.axes.iter_mut().enumerate() {
            a.controlword = cia402::controlword(a.state, self.goal, self.reset, a.controlword);
            // Sent whenever the station wants torque: a drive reaching OPERATION ENABLED
            // in this cycle applies it at once (a zero would drop the pitch for a period).
            let target = if self.goal == Goal::Enabled {
                (torque_nm[i] * a.config.direction / a.nm_per_permille).round().clamp(-f64::from(a.max_permille), f64::from(a.max_permille)) as i16
            } else {
                0
            };
            if let Some(Ok(sd)) = self.group.as_ref().map(|g| g.subdevice(md, a.index)) {
                let mut out = sd.outputs_raw_mut();
                out[0..2].copy_from_slice(&a.controlword.to_le_bytes());
                out[2..4].copy_from_slice(&target.to_le_bytes());
            }
        }
        let t0 = apdl_runtime::monotonic_ns();
        let Some(group) = self.group.as_ref() else {
            // The drives unconfigured (a re-initialisation failed): a cycle without an
            // answer, counted as one.
            self.counters.cycles += 1;
            self.counters.timeouts += 1;
            self.bad_cycle(false, until_s);
            return;
        };
        let left_s = self.period_ends_ns.map_or(0.8 * self.period_s, |end| end.saturating_sub(t0) as f64 * 1e-9 - EXCHANGE_MARGIN_S);
        let budget = left_s.max(EXCHANGE_MIN * self.period_s).min(self.config.pdu_timeout_s());
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs_f64(budget);
        let result = self.bus.block_on_until(group.tx_rx(md), deadline);
        let round_trip_ns = apdl_runtime::monotonic_ns() - t0;
        self.round_trip.record_ns(round_trip_ns);
        self.counters.cycles += 1;
        let r = match result {
            Some(Ok(r)) => r,
            // No frame back within the budget (or none sent): the bus is silent.
            _ => {
                self.counters.timeouts += 1;
                self.bad_cycle(false, until_s);
                return;
            }
        };
        if !r.all_op() {
            self.counters.left_op += 1;
            // A SubDevice left OP (its watchdog expired, say): asked back with the error
            // acknowledged, unless the bus was lost (then all are initialised again).
            if !self.bus_lost() {
                for a in &self.axes {
                    if r.subdevice_states.get(a.index).is_some_and(|s| *s != ethercrab::SubDeviceState::Op)
                        && let Ok(sd) = group.subdevice(md, a.index)
                    {
                        // Its own short budget: the exchange's is spent.
                        let ack_by = std::time::Instant::now() + std::time::Duration::from_secs_f64(EXCHANGE_MIN * self.period_s);
                        let _ = self.bus.block_on_until(sd.register_write(AL_CONTROL, 0x0018u16), ack_by);
                    }
                }
            }
            self.bad_cycle(true, until_s);
            return;
        }
        if r.working_counter != self.expected_wkc {
            // A frame came back, but not every SubDevice took part (one restarted, unconfigured).
            self.counters.wkc_errors += 1;
            self.bad_cycle(true, until_s);
            return;
        }
        if self.bus_lost() {
            // Back by itself within the drives' watchdog: they kept their configuration.
            log(format_args!("plant: EtherCAT: the bus answers again after {} silent cycles", self.silent));
        }
        self.silent = 0;
        self.answered_while_lost = false;
        self.last_good_ns = t0;
        self.counters.last_round_trip_us = round_trip_ns as f64 * 1e-3;
        let mut m = self.latest;
        for (i, a) in self.axes.iter_mut().enumerate() {
            let Ok(sd) = group.subdevice(md, a.index) else { continue };
            let io = sd.inputs_raw();
            let sw = u16::from_le_bytes([io[0], io[1]]);
            let position = i32::from_le_bytes([io[2], io[3], io[4], io[5]]);
            let velocity = i32::from_le_bytes([io[6], io[7], io[8], io[9]]);
            let torque = i16::from_le_bytes([io[10], io[11]]);
            a.error_code = u16::from_le_bytes([io[12], io[13]]);
            a.state = State::from_statusword(sw);
            m.theta_rad[i] = a.theta(position);
            // Velocity actual in counts per second (the drive's default velocity unit).
            m.theta_dot_rad_s[i] = f64::from(velocity) / a.counts_per_rad * a.config.direction;
            m.applied_torque_nm[i] = f64::from(torque) * a.nm_per_permille * a.config.direction;
        }
        if self.reset && self.axes.iter().all(|a| !matches!(a.state, State::Fault | State::FaultReactionActive)) {
            self.reset = false;
        }
        let walking = self.axes.iter().find(|a| !matches!(a.state, State::OperationEnabled | State::Fault | State::FaultReactionActive));
        match walking {
            Some(a) if self.goal == Goal::Enabled => {
                self.enabling_cycles += 1;
                if !self.refused_enable && f64::from(self.enabling_cycles) * self.period_s > ENABLE_WITHIN_S {
                    self.refused_enable = true;
                    log(format_args!("plant: EtherCAT: `{}` did not reach operation enabled within {ENABLE_WITHIN_S} s of being asked (it is {}): drive-fault", a.name, a.state.name()));
                }
            }
            _ => self.enabling_cycles = 0,
        }
        // The state the drives latched at the start of this period (the end of the last
        // cycle): the drives run in real time, whatever the loop missed.
        m.t_s = (until_s - self.period_s).max(0.0);
        self.latest = m;
    }

    /// A cycle without a good exchange (`until_s` as in `exchange`); `answered`: a frame came back nonetheless (the bus is
    /// there, its SubDevices are not as configured).
    /// The state keeps its last values, its time goes on (the drives run in real time).
    fn bad_cycle(&mut self, answered: bool, until_s: f64) {
        self.latest.t_s = (until_s - self.period_s).max(0.0);
        self.silent = self.silent.saturating_add(1);
        if self.silent == LOST_AFTER_CYCLES {
            self.counters.losses += 1;
            self.counters.lost_after_us = apdl_runtime::monotonic_ns().saturating_sub(self.last_good_ns) as f64 * 1e-3;
            log(format_args!("plant: EtherCAT: drive-lost: {LOST_AFTER_CYCLES} cycles ({:.1} ms) since the last good exchange on `{}`", self.counters.lost_after_us * 1e-3, self.config.interface));
        }
        if self.bus_lost() && answered {
            self.answered_while_lost = true;
        }
    }

    /// The end of a run: the drives disabled (their brakes engage), then SAFE-OP and
    /// PRE-OP, where their watchdog no longer waits for this MainDevice.
    pub fn stop(mut self) -> anyhow::Result<()> {
        self.goal = Goal::Disabled;
        let t = self.latest.t_s;
        for k in 0..20 {
            if self.axes.iter().all(|a| matches!(a.state, State::SwitchOnDisabled | State::NotReadyToSwitchOn | State::Fault)) {
                break;
            }
            self.exchange(&Axes::zeros(), t + (k + 2) as f64 * self.period_s);
        }
        let md = self.bus.maindevice;
        if let Some(group) = self.group.take() {
            let group = self.bus.block_on(group.into_safe_op(md)).map_err(|e| anyhow!("taking the drives out of OP: {e}"))?;
            self.bus.block_on(group.into_pre_op(md)).map_err(|e| anyhow!("taking the drives to PRE-OP: {e}"))?;
        }
        Ok(())
    }

    /// Whether the bus has been silent for [`LOST_AFTER_CYCLES`]: `drive-lost`.
    pub fn bus_lost(&self) -> bool {
        self.silent >= LOST_AFTER_CYCLES
    }
}

/// A line on stderr from the bus cycle, written straight to it (unbuffered: nothing is
/// allocated). Not `eprintln!`: a test harness that captures it allocates.
fn log(line: std::fmt::Arguments<'_>) {
    use std::io::Write as _;
    let _ = writeln!(std::io::stderr().lock(), "{line}");
}

/// The watchdog's time in its units (100 µs).
fn watchdog_units() -> u16 {
    (WATCHDOG_S / 100e-6).round() as u16
}

/// Finds the SubDevices, checks each axis's identity (a wrong device is refused by name
/// before anything is enabled), configures it in PRE-OP (CST, PDO mapping, torque limit,
/// watchdog `watchdog` in 100 µs, 0: off) and brings the group to OP, the drives disabled.
/// Where the station file puts an axis's drive, in words.
fn place(a: &AxisDrive) -> String {
    match a.alias {
        Some(alias) => format!("alias {alias:#06x}"),
        None => format!("position {}", a.position.unwrap_or_default()),
    }
}

/// The group's index of axis `i`'s drive: at its position, or the one with its alias.
fn find(group: &Group, md: &ethercrab::MainDevice<'_>, i: usize, a: &AxisDrive) -> anyhow::Result<usize> {
    let axis = AXIS_NAMES[i];
    let found = group.len();
    let Some(alias) = a.alias else {
        let index = usize::from(a.position.unwrap_or_default());
        ensure!(index < found, "drive.axes[{i}] ({axis}): no SubDevice at position {index} (the segment has {found})");
        return Ok(index);
    };
    let aliases: Vec<(usize, u16, String)> = group.iter(md).enumerate().map(|(k, sd)| (k, sd.alias_address(), sd.name().to_owned())).collect();
    match aliases.iter().filter(|(_, al, _)| *al == alias).collect::<Vec<_>>()[..] {
        [(k, _, _)] => Ok(*k),
        [] => {
            let seen: Vec<String> = aliases.iter().map(|(k, al, name)| format!("`{name}` at {k} has alias {al:#06x}")).collect();
            bail!("drive.axes[{i}] ({axis}): no SubDevice has alias {alias:#06x} ({}): refused before anything was enabled", seen.join(", "))
        }
        _ => bail!("drive.axes[{i}] ({axis}): more than one SubDevice has alias {alias:#06x}: give each drive its own, or use position"),
    }
}

fn configure(bus: &Bus, config: &DriveConfig, torque_limit_nm: [f64; 2], watchdog: u16) -> anyhow::Result<(Group<Op>, [Axis; 2], usize)> {
    let group = bus.init()?;
    let md = bus.maindevice;
    let found = group.len();
    let mut axes: Vec<Axis> = Vec::new();
    for (i, a) in config.axes.iter().enumerate() {
        let axis = AXIS_NAMES[i];
        let index = find(&group, md, i, a)?;
        // A position for one axis and an alias for the other may name the same drive.
        if let Some(other) = axes.iter().find(|o| o.index == index) {
            bail!("drive.axes[{i}] ({axis}): {} is the drive the azimuth has ({}, `{}`): each axis needs its own", place(a), place(&other.config), other.name);
        }
        let sd = group.subdevice(md, index).map_err(|e| anyhow!("{e}"))?;
        let id = sd.identity();
        let name = sd.name().to_owned();
        let wrong = id.vendor_id != a.vendor_id || id.product_id != a.product_code || a.revision.is_some_and(|r| r != id.revision);
        if wrong {
            bail!(
                "drive.axes[{i}] ({axis}): the SubDevice at {} is `{name}` (vendor {:#010x}, product {:#010x}, revision {:#010x}), not vendor {:#010x}, product {:#010x}{} as the station file says: refused before anything was enabled",
                place(a),
                id.vendor_id,
                id.product_id,
                id.revision,
                a.vendor_id,
                a.product_code,
                a.revision.map(|r| format!(", revision {r:#010x}")).unwrap_or_default()
            );
        }
        let sdo = |what: &str, e: ethercrab::error::Error| anyhow!("drive.axes[{i}] ({axis}, `{name}`): {what}: {e}");
        // Cyclic synchronous torque, and the mapping this driver reads and writes.
        bus.block_on(sd.sdo_write(obj::MODES_OF_OPERATION, 0, cia402::CST)).map_err(|e| sdo("setting modes of operation 0x6060 = 10 (CST)", e))?;
        let mode: i8 = bus.block_on(sd.sdo_read(obj::MODES_DISPLAY, 0)).map_err(|e| sdo("reading modes display 0x6061", e))?;
        ensure!(mode == cia402::CST, "drive.axes[{i}] ({axis}, `{name}`): modes display 0x6061 reads {mode}, not 10 (CST): the drive does not offer cyclic synchronous torque");
        for (assign, pdo, mapping) in [(obj::RX_ASSIGN, obj::RX_MAP, &RX_MAPPING[..]), (obj::TX_ASSIGN, obj::TX_MAP, &TX_MAPPING[..])] {
            let entries: Vec<u32> = mapping.iter().map(|&(i, s, bits)| u32::from(i) << 16 | u32::from(s) << 8 | u32::from(bits)).collect();
            let write = || -> Result<(), ethercrab::error::Error> {
                bus.block_on(sd.sdo_write(assign, 0, 0u8))?;
                bus.block_on(sd.sdo_write(pdo, 0, 0u8))?;
                for (k, e) in entries.iter().enumerate() {
                    bus.block_on(sd.sdo_write(pdo, k as u8 + 1, *e))?;
                }
                bus.block_on(sd.sdo_write(pdo, 0, entries.len() as u8))?;
                bus.block_on(sd.sdo_write(assign, 1, pdo))?;
                bus.block_on(sd.sdo_write(assign, 0, 1u8))
            };
            write().map_err(|e| sdo(&format!("mapping PDO {pdo:#06x} (assigned in {assign:#06x})"), e))?;
        }
        let rated_mnm: Option<u32> = bus.block_on(sd.sdo_read(obj::RATED_TORQUE, 0)).ok();
        let rated_nm = match (rated_mnm, a.rated_torque_nm) {
            (Some(mnm), _) if mnm > 0 => f64::from(mnm) * 1e-3,
            (_, Some(nm)) => nm,
            _ => bail!("drive.axes[{i}] ({axis}, `{name}`): the drive reports no rated torque (0x6076); give drive.axes[{i}].rated_torque_nm"),
        };
        let nm_per_permille = rated_nm * 1e-3 * a.gear_ratio;
        // Rounded up, but not for the rounding of the rated torque to whole mN m (1e-4).
        let permille = (torque_limit_nm[i] / nm_per_permille * (1.0 - 1e-4)).ceil();
        ensure!(
            permille <= f64::from(i16::MAX),
            "limits.torque_nm[{i}]: {} N m is beyond what the {axis} drive can give ({:.1} N m at 32767 thousandths of its rated {rated_nm} N m)",
            torque_limit_nm[i],
            f64::from(i16::MAX) * nm_per_permille
        );
        bus.block_on(sd.sdo_write(obj::MAX_TORQUE, 0, permille as u16)).map_err(|e| {
            anyhow!("limits.torque_nm[{i}]: {} N m is beyond what the {axis} drive (`{name}`) can give: it refused max torque 0x6072 = {permille} thousandths of {rated_nm} N m ({e})", torque_limit_nm[i])
        })?;
        // The sync manager watchdog in 100 µs units (divider 2498 of 25 MHz); off until
        // the loop starts (`start`), so that opening the station's ports cannot trip it.
        bus.block_on(sd.register_write(WATCHDOG_DIVIDER, 2498u16)).map_err(|e| sdo("setting the watchdog divider 0x0400", e))?;
        bus.block_on(sd.register_write(WATCHDOG_PD, watchdog)).map_err(|e| sdo("setting the process data watchdog 0x0420", e))?;
        axes.push(Axis {
            config: a.clone(),
            index,
            name,
            nm_per_permille,
            max_permille: permille as i16,
            counts_per_rad: f64::from(a.counts_per_rev) * a.gear_ratio / std::f64::consts::TAU,
            state: State::NotReadyToSwitchOn,
            error_code: 0,
            controlword: 0,
        });
    }
    let group = bus.block_on(group.into_op(md)).map_err(|e| anyhow!("bringing the drives to OP: {e}"))?;
    let axes: [Axis; 2] = axes.try_into().map_err(|_| anyhow!("two axes"))?;
    Ok((group, axes, found))
}

impl PlantDriver for EthercatDriver {
    fn read(&mut self) -> Measurement {
        self.latest
    }

    fn write(&mut self, torque_nm: &Axes, until_s: f64) {
        self.exchange(torque_nm, until_s);
        self.period_ends_ns = None;
    }

    fn period_ends_at(&mut self, monotonic_ns: u64) {
        self.period_ends_ns = Some(monotonic_ns);
    }

    /// The drives hold the last command by themselves (their watchdog stops them if the
    /// silence lasts); the bus is not caught up.
    fn skip(&mut self, _torque_nm: &Axes, _until_s: f64) {}

    /// Arms the drives' watchdog: from now on a silence of [`WATCHDOG_S`] stops them.
    fn start(&mut self) {
        let md = self.bus.maindevice;
        let Some(group) = self.group.as_ref() else { return };
        for a in &self.axes {
            if let Ok(sd) = group.subdevice(md, a.index)
                && let Err(e) = self.bus.block_on(sd.register_write(WATCHDOG_PD, watchdog_units()))
            {
                eprintln!("plant: arming the watchdog of `{}`: {e}", a.name);
            }
        }
        self.armed = true;
        self.exchange(&Axes::zeros(), self.period_s);
    }

    /// Lost longer than the drives' watchdog, or back but not as configured: the drives
    /// have stopped by themselves. A shorter silence (a stalled machine) they ride out on
    /// the last torque, and the loop goes on when the bus answers.
    fn lost(&self) -> bool {
        self.bus_lost() && (self.answered_while_lost || self.group.is_none() || apdl_runtime::monotonic_ns().saturating_sub(self.last_good_ns) as f64 * 1e-9 >= WATCHDOG_S)
    }

    fn ready(&self) -> bool {
        !self.bus_lost() && self.group.is_some()
    }

    fn error_codes(&self) -> [u16; 2] {
        self.axes.each_ref().map(|a| if matches!(a.state, State::Fault | State::FaultReactionActive) { a.error_code } else { 0 })
    }

    fn bus(&self) -> Option<BusCounters> {
        let mut c = self.counters;
        c.bad_frames = self.bus.counters.bad_frames.load(std::sync::atomic::Ordering::Relaxed);
        c.send_errors = self.bus.counters.send_errors.load(std::sync::atomic::Ordering::Relaxed);
        Some(c)
    }

    fn stages(&self) -> Vec<apdl_runtime::Stage> {
        vec![self.round_trip.stage("bus round trip")]
    }

    fn quick_stop(&mut self) -> Axes {
        // The drives' own quick stop holds the mechanism; a drive not enabled stays so.
        if self.axes.iter().any(|a| a.state == State::OperationEnabled || a.state == State::QuickStopActive) {
            self.goal = Goal::QuickStop;
        }
        Axes::zeros()
    }

    fn at_rest(&self) -> bool {
        self.latest.theta_dot_rad_s.amax() < AT_REST_RAD_S
    }

    fn engage_brake(&mut self) {
        self.goal = Goal::Disabled;
    }

    /// A controller took over (the start, after the brake or a timeout): the walk to
    /// OPERATION ENABLED. A drive in fault stays there unless its reset was asked for.
    fn release(&mut self) {
        self.goal = Goal::Enabled;
    }

    /// The walk begins with a fault reset, as CiA 402 has it (a rising edge of bit 7).
    fn reset_faults(&mut self) {
        self.reset = true;
        self.reset_cycles = 0;
        self.enabling_cycles = 0;
        self.refused_enable = false;
    }

    fn faults(&self) -> u32 {
        use apdl_core::faults;
        let mut bits = 0;
        let resetting = self.reset && self.reset_cycles < RESET_CYCLES;
        if self.refused_enable || (!resetting && self.axes.iter().any(|a| matches!(a.state, State::Fault | State::FaultReactionActive))) {
            bits |= faults::DRIVE_FAULT;
        }
        if self.bus_lost() {
            bits |= faults::DRIVE_LOST;
        }
        // A drive not in operation has its brake engaged (not one on its walk to it).
        if self.axes.iter().any(|a| !matches!(a.state, State::OperationEnabled | State::QuickStopActive) && (self.goal != Goal::Enabled || a.state == State::Fault)) {
            bits |= faults::BRAKE;
        }
        bits
    }

    fn has_acceleration(&self) -> bool {
        false
    }

    /// The core takes θ̇ and θ̈ measured together, or neither (`Rates`), and a drive
    /// measures no θ̈: the controller differentiates the encoder angle, as it does for
    /// the simulator's encoder. The drive's own velocity (0x606C) rides along in the state.
    fn has_velocity(&self) -> bool {
        false
    }
}
