//! The emulated drives: one CiA 402 servo drive per axis (CiA 402-2 §8; in cyclic
//! synchronous torque mode, modes of operation 10), each with its object dictionary, its
//! PDO mapping and its state machine, over one simulator of the scanner (the same as
//! `apdl plant` runs) as the mechanism. One process data cycle (the MainDevice's outputs
//! written) is one period: the torque written in cycle k acts over the period after it, and
//! cycle k reads the state latched at the end of cycle k-1.

use apdl_core::plant::{Hold, PlantConfig, RigidBodyModel, Simulator};
use apdl_core::{Axes, State4};

use crate::coe::{self, Dictionary, abort};

/// What the emulated drive says it is (its SII and 0x1018).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Identity {
    pub vendor: u32,
    pub product: u32,
    pub revision: u32,
    pub serial: u32,
}

pub const VENDOR: u32 = 0x0000_0ad1;
pub const PRODUCT: u32 = 0x0000_0402;
pub const REVISION: u32 = 0x0001_0000;

/// One axis's drive as the emulator builds it: identity, name, units.
#[derive(Debug, Clone)]
pub struct AxisSpec {
    pub name: String,
    pub identity: Identity,
    /// Encoder counts per motor revolution, and motor revolutions per axis revolution.
    pub counts_per_rev: u32,
    pub gear_ratio: f64,
    /// Rated motor torque (0x6076), mN m; the target torque is in thousandths of it.
    pub rated_torque_mnm: u32,
    /// +1, or -1 where the motor is mounted the other way round.
    pub direction: f64,
    /// Counts the encoder reads at the mechanism's zero.
    pub zero_counts: i32,
    /// The station alias in its EEPROM (0: none).
    pub alias: u16,
}

impl AxisSpec {
    /// The scanner's two axes: direct drives, 2^20 counts, rated at a third of the
    /// station's torque limit; the pitch motor mounted the other way round; absolute
    /// encoders whose zero is not the mechanism's.
    pub fn scanner(limit_nm: [f64; 2]) -> [Self; 2] {
        let axis = |i: usize, name: &str, direction: f64, zero_counts: i32| Self {
            name: name.to_owned(),
            identity: Identity { vendor: VENDOR, product: PRODUCT, revision: REVISION, serial: 1000 + i as u32 },
            counts_per_rev: 1 << 20,
            gear_ratio: 1.0,
            rated_torque_mnm: (limit_nm[i] / 3.0 * 1000.0).round() as u32,
            direction,
            zero_counts,
            alias: 0,
        };
        [axis(0, "APDL-SIM azimuth", 1.0, 123_456), axis(1, "APDL-SIM pitch", -1.0, -654_321)]
    }

    fn counts_per_rad(&self) -> f64 {
        f64::from(self.counts_per_rev) * self.gear_ratio / std::f64::consts::TAU
    }

    /// Mechanism torque of one thousandth of the rated motor torque, N m.
    fn nm_per_permille(&self) -> f64 {
        f64::from(self.rated_torque_mnm) * 1e-6 * self.gear_ratio
    }
}

/// CiA 402 objects used here.
pub mod obj {
    pub const DEVICE_TYPE: u16 = 0x1000;
    pub const DEVICE_NAME: u16 = 0x1008;
    pub const IDENTITY: u16 = 0x1018;
    pub const RX_ASSIGN: u16 = 0x1C12;
    pub const TX_ASSIGN: u16 = 0x1C13;
    pub const RX_MAP: u16 = 0x1600;
    pub const TX_MAP: u16 = 0x1A00;
    pub const ERROR_CODE: u16 = 0x603F;
    pub const CONTROLWORD: u16 = 0x6040;
    pub const STATUSWORD: u16 = 0x6041;
    pub const QUICK_STOP_OPTION: u16 = 0x605A;
    pub const MODES_OF_OPERATION: u16 = 0x6060;
    pub const MODES_DISPLAY: u16 = 0x6061;
    pub const POSITION_ACTUAL: u16 = 0x6064;
    pub const VELOCITY_ACTUAL: u16 = 0x606C;
    pub const TARGET_TORQUE: u16 = 0x6071;
    pub const MAX_TORQUE: u16 = 0x6072;
    pub const RATED_TORQUE: u16 = 0x6076;
    pub const TORQUE_ACTUAL: u16 = 0x6077;
    pub const ENCODER_RESOLUTION: u16 = 0x608F;
    pub const GEAR_RATIO: u16 = 0x6091;
}

/// Modes of operation: cyclic synchronous torque.
pub const CST: i8 = 10;

/// The drive's states (CiA 402-2 Figure 4).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum State {
    SwitchOnDisabled,
    ReadyToSwitchOn,
    SwitchedOn,
    OperationEnabled,
    QuickStopActive,
    Fault,
}

impl State {
    /// The statusword's state bits, with voltage enabled where it is, and the quick stop
    /// bit (active low).
    fn statusword(self) -> u16 {
        match self {
            State::SwitchOnDisabled => 0x0040,
            State::ReadyToSwitchOn => 0x0031,
            State::SwitchedOn => 0x0033,
            State::OperationEnabled => 0x0037,
            State::QuickStopActive => 0x0017,
            State::Fault => 0x0008,
        }
    }

    /// The controlword's command in this state (CiA 402-2 Table 34). Fault reset is the
    /// caller's (a rising edge).
    fn next(self, cw: u16) -> Self {
        let enable_voltage = cw & 0x02 != 0;
        let quick_stop = cw & 0x04 == 0;
        let shutdown = cw & 0x07 == 0x06;
        let switch_on = cw & 0x0f == 0x07;
        let enable = cw & 0x0f == 0x0f;
        use State::*;
        match self {
            Fault => Fault,
            _ if !enable_voltage => SwitchOnDisabled,
            OperationEnabled if quick_stop => QuickStopActive,
            QuickStopActive if enable => OperationEnabled,
            QuickStopActive if !quick_stop => SwitchOnDisabled,
            QuickStopActive => QuickStopActive,
            _ if quick_stop => SwitchOnDisabled,
            SwitchOnDisabled if shutdown => ReadyToSwitchOn,
            ReadyToSwitchOn if enable => OperationEnabled,
            ReadyToSwitchOn if switch_on => SwitchedOn,
            SwitchedOn | OperationEnabled if shutdown => ReadyToSwitchOn,
            SwitchedOn if enable => OperationEnabled,
            OperationEnabled if switch_on => SwitchedOn,
            s => s,
        }
    }
}

/// One mapped object of a PDO: index, subindex, bits.
type Mapped = (u16, u8, u8);

#[derive(Debug, Clone)]
pub struct Axis {
    pub spec: AxisSpec,
    pub dict: Dictionary,
    pub state: State,
    last_controlword: u16,
    /// Why the drive faulted (0x603F), while it is in Fault.
    pub error_code: u16,
    /// The AL state is SAFE-OP or above (the process data valid); mapping changes only in PRE-OP.
    pub process_data: bool,
}

impl Axis {
    pub fn new(spec: AxisSpec) -> Self {
        let mut d = Dictionary::default();
        d.ro(obj::DEVICE_TYPE, 0, 0x0002_0192u32.to_le_bytes());
        d.ro(obj::DEVICE_NAME, 0, spec.name.as_bytes().to_vec());
        d.ro(obj::IDENTITY, 0, [4u8]);
        let id = spec.identity;
        for (sub, v) in [(1, id.vendor), (2, id.product), (3, id.revision), (4, id.serial)] {
            d.ro(obj::IDENTITY, sub, v.to_le_bytes());
        }
        // The default mapping: what a CST drive offers.
        let rx: [u32; 2] = [0x6040_0010, 0x6071_0010];
        let tx: [u32; 5] = [0x6041_0010, 0x6064_0020, 0x606C_0020, 0x6077_0010, 0x603F_0010];
        d.rw(obj::RX_ASSIGN, 0, [1u8]);
        d.rw(obj::RX_ASSIGN, 1, (obj::RX_MAP).to_le_bytes());
        d.rw(obj::TX_ASSIGN, 0, [1u8]);
        d.rw(obj::TX_ASSIGN, 1, (obj::TX_MAP).to_le_bytes());
        d.rw(obj::RX_MAP, 0, [rx.len() as u8]);
        for i in 1..=8u8 {
            d.rw(obj::RX_MAP, i, rx.get(usize::from(i) - 1).copied().unwrap_or(0).to_le_bytes());
        }
        d.rw(obj::TX_MAP, 0, [tx.len() as u8]);
        for i in 1..=8u8 {
            d.rw(obj::TX_MAP, i, tx.get(usize::from(i) - 1).copied().unwrap_or(0).to_le_bytes());
        }
        d.ro(obj::ERROR_CODE, 0, [0u8; 2]);
        d.rw(obj::CONTROLWORD, 0, [0u8; 2]);
        d.ro(obj::STATUSWORD, 0, State::SwitchOnDisabled.statusword().to_le_bytes());
        d.rw(obj::QUICK_STOP_OPTION, 0, 6i16.to_le_bytes());
        // Profile position until told: a drive's usual power-on mode.
        d.rw(obj::MODES_OF_OPERATION, 0, [1u8]);
        d.ro(obj::MODES_DISPLAY, 0, [1u8]);
        d.ro(obj::POSITION_ACTUAL, 0, [0u8; 4]);
        d.ro(obj::VELOCITY_ACTUAL, 0, [0u8; 4]);
        d.rw(obj::TARGET_TORQUE, 0, [0u8; 2]);
        d.rw(obj::MAX_TORQUE, 0, 3000u16.to_le_bytes());
        d.ro(obj::RATED_TORQUE, 0, spec.rated_torque_mnm.to_le_bytes());
        d.ro(obj::TORQUE_ACTUAL, 0, [0u8; 2]);
        d.ro(obj::ENCODER_RESOLUTION, 0, [2u8]);
        d.ro(obj::ENCODER_RESOLUTION, 1, spec.counts_per_rev.to_le_bytes());
        d.ro(obj::ENCODER_RESOLUTION, 2, 1u32.to_le_bytes());
        Self { spec, dict: d, state: State::SwitchOnDisabled, last_controlword: 0, error_code: 0, process_data: false }
    }

    /// The objects mapped by the PDOs assigned in `assign` (0x1C12 or 0x1C13).
    fn mapping(&self, assign: u16) -> Vec<Mapped> {
        let mut out = Vec::new();
        for i in 1..=self.dict.u32(assign, 0) as u8 {
            let pdo = self.dict.u32(assign, i) as u16;
            for j in 1..=self.dict.u32(pdo, 0) as u8 {
                let e = self.dict.u32(pdo, j);
                out.push(((e >> 16) as u16, (e >> 8) as u8, e as u8));
            }
        }
        out
    }

    /// Bytes of the outputs and the inputs as mapped.
    pub fn process_data_len(&self) -> (u16, u16) {
        let bytes = |m: Vec<Mapped>| m.iter().map(|&(_, _, bits)| u16::from(bits).div_ceil(8)).sum();
        (bytes(self.mapping(obj::RX_ASSIGN)), bytes(self.mapping(obj::TX_ASSIGN)))
    }

    /// The device's rules for an SDO download.
    pub fn check(&self, index: u16, sub: u8, data: &[u8]) -> Result<(), u32> {
        let mapping = matches!(index, obj::RX_ASSIGN | obj::TX_ASSIGN | obj::RX_MAP | obj::TX_MAP);
        if mapping && self.process_data {
            return Err(abort::STATE);
        }
        match (index, sub) {
            (obj::RX_ASSIGN | obj::TX_ASSIGN, 0) if data[0] > 1 => Err(abort::VALUE_RANGE),
            (obj::RX_ASSIGN, 1) if u16::from_le_bytes([data[0], data[1]]) != obj::RX_MAP => Err(abort::VALUE_RANGE),
            (obj::TX_ASSIGN, 1) if u16::from_le_bytes([data[0], data[1]]) != obj::TX_MAP => Err(abort::VALUE_RANGE),
            (obj::RX_MAP | obj::TX_MAP, 0) if data[0] > 8 => Err(abort::VALUE_RANGE),
            (obj::RX_MAP | obj::TX_MAP, 1..) => {
                let e = u32::from_le_bytes(data[..4].try_into().expect("4"));
                let (i, s, bits) = ((e >> 16) as u16, (e >> 8) as u8, e as u8);
                match self.dict.get(i, s) {
                    _ if e == 0 => Ok(()),
                    Some(v) if v.len() * 8 == usize::from(bits) => Ok(()),
                    _ => Err(abort::VALUE_RANGE),
                }
            }
            (obj::MODES_OF_OPERATION, 0) if !matches!(data[0] as i8, 0 | 1 | 8 | 9 | 10) => Err(abort::VALUE_RANGE),
            (obj::MAX_TORQUE, 0) if u16::from_le_bytes([data[0], data[1]]) > 3000 => Err(abort::VALUE_RANGE),
            _ => Ok(()),
        }
    }

    /// Answers one mailbox request.
    pub fn mailbox(&mut self, request: &[u8]) -> Option<Vec<u8>> {
        let me = self.clone();
        let (reply, done) = coe::serve(&mut self.dict, request, &|i, s, d| me.check(i, s, d));
        if let coe::Done::Wrote(obj::MODES_OF_OPERATION, 0) = done {
            let mode = self.dict.get(obj::MODES_OF_OPERATION, 0).map_or(0, |v| v[0]);
            self.dict.set(obj::MODES_DISPLAY, 0, &[mode]);
        }
        reply
    }

    /// Takes the outputs (as mapped) into the dictionary.
    pub fn take_outputs(&mut self, outputs: &[u8]) {
        let mut at = 0;
        for (i, s, bits) in self.mapping(obj::RX_ASSIGN) {
            let n = usize::from(bits).div_ceil(8);
            if let Some(v) = outputs.get(at..at + n) {
                let v = v.to_vec();
                self.dict.set(i, s, &v);
            }
            at += n;
        }
    }

    /// The inputs as mapped.
    pub fn inputs(&self) -> Vec<u8> {
        let mut out = Vec::new();
        for (i, s, bits) in self.mapping(obj::TX_ASSIGN) {
            let n = usize::from(bits).div_ceil(8);
            let v = self.dict.get(i, s).unwrap_or_default();
            out.extend((0..n).map(|k| v.get(k).copied().unwrap_or(0)));
        }
        out
    }

    /// Walks the state machine on the controlword.
    fn follow_controlword(&mut self) {
        let cw = u16::from_le_bytes(self.dict.get(obj::CONTROLWORD, 0).map_or([0, 0], |v| [v[0], v[1]]));
        let reset = cw & 0x80 != 0 && self.last_controlword & 0x80 == 0;
        self.last_controlword = cw;
        if self.state == State::Fault {
            if reset {
                self.state = State::SwitchOnDisabled;
                self.error_code = 0;
            }
            return;
        }
        let mode = self.dict.get(obj::MODES_DISPLAY, 0).map_or(0, |v| v[0] as i8);
        let next = self.state.next(cw);
        // Only CST is emulated: enabling in another mode is refused as a real drive without
        // the mode's configuration would (it stays switched on).
        self.state = if next == State::OperationEnabled && mode != CST && self.state != State::QuickStopActive { self.state } else { next };
    }

    /// A fault (CiA 402 error code): the drive leaves operation at once.
    pub fn fault(&mut self, code: u16) {
        if self.state != State::Fault {
            eprintln!("drive-sim: {}: {:?} -> Fault ({code:#06x})", self.spec.name, self.state);
        }
        self.state = State::Fault;
        self.error_code = code;
    }

    fn publish(&mut self, theta: f64, rate: f64, torque_nm: f64) {
        let s = &self.spec;
        let counts = (theta * s.counts_per_rad() * s.direction).round() as i64 + i64::from(s.zero_counts);
        let velocity = (rate * s.counts_per_rad() * s.direction).round() as i32;
        let torque = (torque_nm * s.direction / s.nm_per_permille()).round().clamp(-32768.0, 32767.0) as i16;
        let sw = self.state.statusword() | 0x0200; // remote
        self.dict.set(obj::STATUSWORD, 0, &sw.to_le_bytes());
        self.dict.set(obj::POSITION_ACTUAL, 0, &(counts as i32).to_le_bytes());
        self.dict.set(obj::VELOCITY_ACTUAL, 0, &velocity.to_le_bytes());
        self.dict.set(obj::TORQUE_ACTUAL, 0, &torque.to_le_bytes());
        self.dict.set(obj::ERROR_CODE, 0, &self.error_code.to_le_bytes());
    }

    /// The commanded mechanism torque, N m (target torque, within 0x6072).
    fn target_nm(&self) -> f64 {
        let t = self.dict.get(obj::TARGET_TORQUE, 0).map_or(0, |v| i16::from_le_bytes([v[0], v[1]]));
        let max = self.dict.get(obj::MAX_TORQUE, 0).map_or(0, |v| u16::from_le_bytes([v[0], v[1]]));
        let permille = f64::from(t).clamp(-f64::from(max), f64::from(max));
        permille * self.spec.nm_per_permille() * self.spec.direction
    }
}

/// A faulted axis's brake, emulated by the drive's loop (the drive's quick stop and its
/// hold are [`Hold`], as the simulated plant's drive's: `apdl_plant::SimulatedDriver`).
const BRAKE_KP_PER_S2: f64 = 3600.0;
const BRAKE_KD_PER_S: f64 = 120.0;

/// The two drives and the mechanism behind them.
#[derive(Debug, Clone)]
pub struct Drives {
    pub axes: [Axis; 2],
    sim: Simulator,
    model: RigidBodyModel,
    limit_nm: Axes,
    period_s: f64,
    hold: Hold,
    pub cycles: u64,
    /// A fault to inject: (axis, CiA 402 error code, seconds after both drives were first
    /// enabled).
    pub inject: Option<(usize, u16, f64)>,
    /// Mechanism time both drives were first in OPERATION ENABLED.
    enabled_at_s: Option<f64>,
}

impl Drives {
    pub fn new(specs: [AxisSpec; 2], plant: &PlantConfig, initial: State4, period_s: f64) -> Self {
        let [a, b] = specs;
        let mut sim = Simulator::new(plant, initial);
        sim.set_brake(true);
        let mut d = Self {
            axes: [Axis::new(a), Axis::new(b)],
            sim,
            model: plant.nominal,
            limit_nm: Axes::from(plant.torque_limit_nm.unwrap_or([f64::MAX; 2])),
            period_s,
            hold: Hold::default(),
            cycles: 0,
            inject: None,
            enabled_at_s: None,
        };
        d.publish();
        d
    }

    pub fn period_s(&self) -> f64 {
        self.period_s
    }

    pub fn time_s(&self) -> f64 {
        self.sim.time_s()
    }

    pub fn state(&self) -> State4 {
        self.sim.state()
    }

    /// One cycle: the outputs just written taken, the state machines walked, the torque
    /// applied over one period, the inputs latched.
    pub fn cycle(&mut self, outputs: [&[u8]; 2]) {
        for (axis, out) in self.axes.iter_mut().zip(outputs) {
            axis.take_outputs(out);
            let before = axis.state;
            axis.follow_controlword();
            if axis.state != before {
                eprintln!("drive-sim: {}: {:?} -> {:?}", axis.spec.name, before, axis.state);
            }
        }
        self.step();
    }

    /// A period with no new outputs (or none valid): the drives' own reaction.
    pub fn step(&mut self) {
        let enabled = self.axes.each_ref().map(|a| a.state == State::OperationEnabled);
        if enabled.iter().all(|&e| e) {
            self.enabled_at_s.get_or_insert(self.sim.time_s());
        }
        if let (Some((axis, code, after_s)), Some(at)) = (self.inject, self.enabled_at_s)
            && self.sim.time_s() - at >= after_s
        {
            eprintln!("drive-sim: injecting fault {code:#06x} into {}", self.axes[axis].spec.name);
            self.axes[axis].fault(code);
            self.inject = None;
        }
        let enabled = self.axes.each_ref().map(|a| a.state == State::OperationEnabled);
        let stopping = self.axes.iter().any(|a| a.state == State::QuickStopActive);
        let torque = if enabled.iter().all(|&e| e) {
            self.sim.set_brake(false);
            self.hold.release();
            Axes::new(self.axes[0].target_nm(), self.axes[1].target_nm())
        } else if stopping || (enabled.iter().any(|&e| e) && !self.sim.brake_engaged()) {
            // One axis stopping, or faulted while the other runs: an axis not enabled is
            // held where its stop began (its brake, emulated by the drive's own loop: the
            // simulator's brake is one for both axes); an enabled one takes its torque.
            let (hold, brake) = (self.hold(), self.brake_hold());
            let faulted = self.axes.each_ref().map(|a| a.state == State::Fault);
            // An axis that is enabled holds where it is when its own stop begins, not where
            // the other's began.
            let x = self.sim.state();
            (0..2).filter(|&i| enabled[i]).for_each(|i| self.hold.leave(i, Some(x[i])));
            (0..2).filter(|&i| faulted[i]).for_each(|i| self.hold.leave(i, None));
            Axes::from_fn(|i, _| if enabled[i] { self.axes[i].target_nm() } else if faulted[i] { brake[i] } else { hold[i] })
        } else {
            self.sim.set_brake(true);
            self.hold.release();
            Axes::zeros()
        };
        self.sim.advance_to(&torque, self.sim.time_s() + self.period_s);
        self.cycles += 1;
        self.publish();
    }

    fn hold(&mut self) -> Axes {
        if self.sim.brake_engaged() {
            return Axes::zeros();
        }
        let x = self.sim.state();
        let (theta, rate) = (Axes::new(x[0], x[1]), Axes::new(x[2], x[3]));
        self.hold.torque(&self.model, &theta, &rate, &self.sim.holding_torque(&self.model), &self.limit_nm, self.period_s)
    }

    /// A faulted axis's brake, emulated as a stiff hold where the stop began (ω_n 60 rad/s,
    /// beyond the motor's torque: a brake's own capacity).
    fn brake_hold(&mut self) -> Axes {
        let x = self.sim.state();
        let (theta, rate) = (Axes::new(x[0], x[1]), Axes::new(x[2], x[3]));
        let at = self.hold.anchor(&theta);
        self.sim.holding_torque(&self.model) - self.model.mass(&theta) * (BRAKE_KP_PER_S2 * (theta - at) + BRAKE_KD_PER_S * rate)
    }

    fn publish(&mut self) {
        let m = self.sim.measure();
        for i in 0..2 {
            self.axes[i].publish(m.theta_rad[i], m.theta_dot_rad_s[i], m.applied_torque_nm[i]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_state_machine_walks_to_operation_enabled_and_back() {
        use State::*;
        let mut s = SwitchOnDisabled;
        for (cw, expect) in [(0x06, ReadyToSwitchOn), (0x07, SwitchedOn), (0x0f, OperationEnabled), (0x0b, QuickStopActive), (0x0f, OperationEnabled), (0x07, SwitchedOn), (0x00, SwitchOnDisabled)] {
            s = s.next(cw);
            assert_eq!(s, expect, "controlword {cw:#06x}");
        }
        assert_eq!(Fault.next(0x0f), Fault);
        assert_eq!(State::ReadyToSwitchOn.statusword() & 0x6f, 0x21);
        assert_eq!(State::OperationEnabled.statusword() & 0x6f, 0x27);
    }

    #[test]
    fn the_default_mapping_is_4_bytes_out_and_14_in() {
        let [a, _] = AxisSpec::scanner([250.0, 120.0]);
        let axis = Axis::new(a);
        assert_eq!(axis.process_data_len(), (4, 14));
    }
}
