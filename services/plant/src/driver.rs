//! What the loop drives. The simulator is the only implementation today; a hardware drive
//! takes its place behind the same trait.

use apdl_core::plant::{Hold, Measurement, PlantConfig, RigidBodyModel, Simulator};
use apdl_core::{Axes, State4};

/// Counters of the bus, for telemetry and the summary.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BusCounters {
    pub cycles: u64,
    /// Cycles whose working counter was not the expected one.
    pub wkc_errors: u64,
    /// Cycles whose frame did not come back within the PDU timeout.
    pub timeouts: u64,
    /// Cycles in which a SubDevice was not in OP.
    pub left_op: u64,
    /// Times the bus was lost, and times the drives were brought back.
    pub losses: u64,
    pub reinits: u64,
    /// From the last good exchange to the loss being told, the latest, µs.
    pub lost_after_us: f64,
    /// Frames that came back undecodable or late (after their exchange was given up), and
    /// sends that failed: counted and skipped.
    pub bad_frames: u64,
    pub send_errors: u64,
    /// The latest good exchange's round trip, µs.
    pub last_round_trip_us: f64,
}

/// A two-axis plant, as ros2_control's hardware interface: read, then write.
pub trait PlantDriver {
    /// Sensors at the start of the period.
    fn read(&mut self) -> Measurement;
    /// Applies `torque_nm` until plant time `until_s` (the end of this period). A
    /// simulator integrates; a drive latches the command.
    fn write(&mut self, torque_nm: &Axes, until_s: f64);
    /// Where this period ends on the monotonic clock, ns, told before `write`: a drive on a
    /// bus gives its exchange up by then, so the next period starts on time.
    fn period_ends_at(&mut self, _monotonic_ns: u64) {}
    /// A period that passed while the loop did not run: the drive went on with
    /// `torque_nm` by itself. A simulator integrates it; a drive on a bus exchanges
    /// nothing (catching up over the bus would take longer than the periods it covers).
    fn skip(&mut self, torque_nm: &Axes, until_s: f64) {
        self.write(torque_nm, until_s);
    }
    /// The loop begins its first period now: a drive whose watchdog runs from here (a bus's
    /// OP) starts it here, not while the process was still opening its ports.
    fn start(&mut self) {}
    /// A bus's counters, for the summary (None: no bus).
    fn bus(&self) -> Option<BusCounters> {
        None
    }
    /// The driver's own stages of a cycle (a bus round trip), for the summary.
    fn stages(&self) -> Vec<apdl_runtime::Stage> {
        Vec::new()
    }
    /// The drive's quick stop, for a controller that is silent or not there yet: the torque
    /// it applies on its own this period (gravity compensation and damping about where the
    /// stop began); zero once the brake holds.
    fn quick_stop(&mut self) -> Axes;
    /// Whether the mechanism rests where the quick stop began (the brake may engage).
    fn at_rest(&self) -> bool;
    fn engage_brake(&mut self);
    /// A controller took over: release the brake, end the quick stop.
    fn release(&mut self);
    /// The drives' faults are to be reset on their walk to operation (the start, the
    /// operator's RUN after a drive fault, a bus that came back).
    fn reset_faults(&mut self) {}
    /// [`apdl_core::faults`] bits of the drive itself (brake, end stop).
    fn faults(&self) -> u32;
    /// The drives have left the loop and stopped by themselves (a bus lost for longer than
    /// their watchdog, or back unconfigured): the loop must enable them again.
    fn lost(&self) -> bool {
        false
    }
    /// Whether the drive can be enabled now (a bus that is up, its drives configured).
    fn ready(&self) -> bool {
        true
    }
    /// CiA 402 error codes (0x603F) of the axes in fault; 0: not in fault.
    fn error_codes(&self) -> [u16; 2] {
        [0; 2]
    }
    /// Whether `read` carries a measured acceleration.
    fn has_acceleration(&self) -> bool;
    /// Whether `read` carries a measured velocity (false for encoder angles only).
    fn has_velocity(&self) -> bool;
}

/// The drive's quick stop is [`Hold`] (a PID where it began, on gravity compensation);
/// below [`BRAKE_AT_RAD_S`] the mechanism is at rest.
const BRAKE_AT_RAD_S: f64 = 0.02;

/// The core's simulator as a driver.
#[derive(Debug, Clone)]
pub struct SimulatedDriver {
    sim: Simulator,
    encoder_only: Option<apdl_core::plant::EncoderConfig>,
    /// What the drive's own compensation knows: the nominal model.
    model: RigidBodyModel,
    torque_limit_nm: Axes,
    /// The quick stop's hold, and the simulator's time at its last step.
    hold: Hold,
    held_at_s: f64,
}

impl SimulatedDriver {
    /// With `config.encoder` set, it reads quantised angles only, as a real drive would.
    pub fn new(config: &PlantConfig, initial: State4) -> Self {
        Self {
            sim: Simulator::new(config, initial),
            encoder_only: config.encoder,
            model: config.nominal,
            torque_limit_nm: Axes::from(config.torque_limit_nm.unwrap_or([f64::MAX; 2])),
            hold: Hold::default(),
            held_at_s: f64::NAN,
        }
    }

    pub fn simulator(&self) -> &Simulator {
        &self.sim
    }
}

impl PlantDriver for SimulatedDriver {
    fn read(&mut self) -> Measurement {
        self.sim.measure()
    }

    fn write(&mut self, torque_nm: &Axes, until_s: f64) {
        self.sim.advance_to(torque_nm, until_s);
    }

    fn quick_stop(&mut self) -> Axes {
        if self.sim.brake_engaged() {
            return Axes::zeros();
        }
        // The drive measures its own velocity (the motor's encoder), whatever it publishes.
        let x = self.sim.state();
        let (theta, rate) = (Axes::new(x[0], x[1]), Axes::new(x[2], x[3]));
        let now = self.sim.time_s();
        let tau = self.hold.torque(&self.model, &theta, &rate, &self.sim.holding_torque(&self.model), &self.torque_limit_nm, now - self.held_at_s);
        self.held_at_s = now;
        tau
    }

    fn at_rest(&self) -> bool {
        let x = self.sim.state();
        let (theta, rate) = (Axes::new(x[0], x[1]), Axes::new(x[2], x[3]));
        rate.amax() < BRAKE_AT_RAD_S && self.hold.at().is_none_or(|at| (theta - at).amax() < 0.05)
    }

    fn engage_brake(&mut self) {
        self.sim.set_brake(true);
    }

    fn release(&mut self) {
        self.sim.set_brake(false);
        self.hold.release();
        self.held_at_s = f64::NAN;
    }

    fn faults(&self) -> u32 {
        let mut bits = 0;
        if self.sim.brake_engaged() {
            bits |= apdl_core::faults::BRAKE;
        }
        if self.sim.on_end_stop() {
            bits |= apdl_core::faults::END_STOP;
        }
        bits
    }

    fn has_acceleration(&self) -> bool {
        self.encoder_only.is_none()
    }

    fn has_velocity(&self) -> bool {
        self.encoder_only.is_none()
    }
}
