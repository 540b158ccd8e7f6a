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
use apdl_plant::PlantDriver;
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
/// The cycle the drives' bus falls silent for this many cycles is `drive-lost`.
pub const LOST_AFTER_CYCLES: u32 = 3;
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
    statusword: u16,
    error_code: u16,
    controlword: u16,
}

impl Axis {
    fn theta(&self, counts: i32) -> f64 {
        (i64::from(counts) - self.config.zero_offset_counts) as f64 / self.counts_per_rad * self.config.direction
    }
}

/// Counters of the bus, for telemetry and the summary.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct BusCounters {
    pub cycles: u64,
    /// Cycles whose working counter was not the expected one.
    pub wkc_errors: u64,
    /// Cycles whose frame did not come back within the PDU timeout.
    pub timeouts: u64,
    /// Cycles in which a SubDevice was not in OP.
    pub left_op: u64,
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
    latest: Measurement,
    /// Consecutive cycles without a good exchange.
    silent: u32,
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
        let group = bus.init()?;
        let md = bus.maindevice;
        let found = group.len();
        let mut axes = Vec::new();
        for (i, a) in config.axes.iter().enumerate() {
            let axis = AXIS_NAMES[i];
            let index = usize::from(a.position);
            ensure!(index < found, "drive.axes[{i}] ({axis}): no SubDevice at position {} (the segment has {found})", a.position);
            let sd = group.subdevice(md, index).map_err(|e| anyhow!("{e}"))?;
            let id = sd.identity();
            let name = sd.name().to_owned();
            let wrong = id.vendor_id != a.vendor_id || id.product_id != a.product_code || a.revision.is_some_and(|r| r != id.revision);
            if wrong {
                bail!(
                    "drive.axes[{i}] ({axis}): the SubDevice at position {} is `{name}` (vendor {:#010x}, product {:#010x}, revision {:#010x}), not vendor {:#010x}, product {:#010x}{} as the station file says: refused before anything was enabled",
                    a.position,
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
            bus.block_on(sd.register_write(WATCHDOG_PD, 0u16)).map_err(|e| sdo("setting the process data watchdog 0x0420", e))?;
            axes.push(Axis {
                config: a.clone(),
                index,
                name,
                nm_per_permille,
                max_permille: permille as i16,
                counts_per_rad: f64::from(a.counts_per_rev) * a.gear_ratio / std::f64::consts::TAU,
                state: State::NotReadyToSwitchOn,
                statusword: 0,
                error_code: 0,
                controlword: 0,
            });
        }
        let group = bus.block_on(group.into_op(md)).map_err(|e| anyhow!("bringing the drives to OP: {e}"))?;
        let axes: [Axis; 2] = axes.try_into().map_err(|_| anyhow!("two axes"))?;
        let mut d = Self {
            bus,
            group: Some(group),
            axes,
            // Every SubDevice reads its inputs and writes its outputs: 3 each.
            expected_wkc: 3 * found as u16,
            period_s: 1.0 / rate_hz,
            goal: Goal::Disabled,
            reset: false,
            latest: Measurement {
                t_s: 0.0,
                theta_rad: Axes::zeros(),
                theta_dot_rad_s: Axes::zeros(),
                theta_ddot_rad_s2: Axes::zeros(),
                applied_torque_nm: Axes::zeros(),
                rates: Rates::default(),
            },
            silent: 0,
            counters: BusCounters::default(),
            round_trip: apdl_runtime::Histogram::new(),
        };
        // A first exchange, so that the first state read is the mechanism's.
        d.exchange(&Axes::zeros(), d.period_s);
        ensure!(d.silent == 0, "the drives did not answer their first cycle on `{}`", config.interface);
        Ok(d)
    }

    /// The names and states of the drives, for the log.
    pub fn describe(&self) -> String {
        self.axes.iter().zip(AXIS_NAMES).map(|(a, axis)| format!("{axis} `{}`: {}", a.name, a.state.name())).collect::<Vec<_>>().join("; ")
    }

    /// Why a drive faulted, in words (0x603F and what it means).
    pub fn fault_text(&self) -> Option<String> {
        let texts: Vec<String> = self
            .axes
            .iter()
            .enumerate()
            .filter(|(_, a)| a.state == State::Fault || a.state == State::FaultReactionActive)
            .map(|(i, a)| format!("{} drive fault {:#06x} ({})", AXIS_NAMES[i], a.error_code, cia402::error_text(a.error_code)))
            .collect();
        (!texts.is_empty()).then(|| texts.join("; "))
    }

    /// One bus cycle: the outputs written (controlword and target torque), the frame
    /// exchanged, the inputs taken.
    fn exchange(&mut self, torque_nm: &Axes, until_s: f64) {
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
        let Some(group) = self.group.as_ref() else { return };
        let result = self.bus.block_on(group.tx_rx(md));
        self.round_trip.record_ns(apdl_runtime::monotonic_ns() - t0);
        self.counters.cycles += 1;
        if let Ok(r) = &result
            && !r.all_op()
        {
            // A SubDevice left OP (its watchdog expired, say): asked back with the error
            // acknowledged; meanwhile the bus counts as lost.
            self.counters.left_op += 1;
            for a in &self.axes {
                if r.subdevice_states.get(a.index).is_some_and(|s| *s != ethercrab::SubDeviceState::Op)
                    && let Ok(sd) = group.subdevice(md, a.index)
                {
                    let _ = self.bus.block_on(sd.register_write(AL_CONTROL, 0x0018u16));
                }
            }
            self.silent += 1;
            return;
        }
        match result {
            Ok(r) if r.working_counter == self.expected_wkc => self.silent = 0,
            Ok(_) => {
                self.counters.wkc_errors += 1;
                self.silent += 1;
                return;
            }
            Err(_) => {
                self.counters.timeouts += 1;
                self.silent += 1;
                return;
            }
        }
        let mut m = self.latest;
        for (i, a) in self.axes.iter_mut().enumerate() {
            let Ok(sd) = group.subdevice(md, a.index) else { continue };
            let io = sd.inputs_raw();
            let sw = u16::from_le_bytes([io[0], io[1]]);
            let position = i32::from_le_bytes([io[2], io[3], io[4], io[5]]);
            let velocity = i32::from_le_bytes([io[6], io[7], io[8], io[9]]);
            let torque = i16::from_le_bytes([io[10], io[11]]);
            a.error_code = u16::from_le_bytes([io[12], io[13]]);
            a.statusword = sw;
            a.state = State::from_statusword(sw);
            m.theta_rad[i] = a.theta(position);
            // Velocity actual in counts per second (the drive's default velocity unit).
            m.theta_dot_rad_s[i] = f64::from(velocity) / a.counts_per_rad * a.config.direction;
            m.applied_torque_nm[i] = f64::from(torque) * a.nm_per_permille * a.config.direction;
        }
        if self.reset && self.axes.iter().all(|a| !matches!(a.state, State::Fault | State::FaultReactionActive)) {
            self.reset = false;
        }
        // The state the drives latched at the start of this period (the end of the last
        // cycle): the drives run in real time, whatever the loop missed.
        m.t_s = (until_s - self.period_s).max(0.0);
        self.latest = m;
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

    /// Whether the bus answered in the last cycles.
    pub fn lost(&self) -> bool {
        self.silent >= LOST_AFTER_CYCLES
    }
}

impl PlantDriver for EthercatDriver {
    fn read(&mut self) -> Measurement {
        self.latest
    }

    fn write(&mut self, torque_nm: &Axes, until_s: f64) {
        self.exchange(torque_nm, until_s);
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
                && let Err(e) = self.bus.block_on(sd.register_write(WATCHDOG_PD, (WATCHDOG_S / 100e-6).round() as u16))
            {
                eprintln!("plant: arming the watchdog of `{}`: {e}", a.name);
            }
        }
        self.exchange(&Axes::zeros(), self.period_s);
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

    /// A controller took over (the start, or after the brake): the walk to OPERATION
    /// ENABLED begins with a fault reset, as CiA 402 has it. A fault during operation stays
    /// until the next takeover.
    fn release(&mut self) {
        self.goal = Goal::Enabled;
        self.reset = true;
    }

    fn faults(&self) -> u32 {
        use apdl_core::faults;
        let mut bits = 0;
        if self.axes.iter().any(|a| matches!(a.state, State::Fault | State::FaultReactionActive)) {
            bits |= faults::DRIVE_FAULT;
        }
        if self.lost() {
            bits |= faults::DRIVE_LOST;
        }
        // A drive not in operation has its brake engaged.
        if self.axes.iter().any(|a| !matches!(a.state, State::OperationEnabled | State::QuickStopActive)) {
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
