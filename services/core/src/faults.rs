//! Fault bits shared by the plant's state, the torque command, telemetry and status.
//! Plant bits come from the drive, the others from the supervisor.

/// Plant: no torque command for the configured number of periods; the drive holds the
/// mechanism itself (gravity compensation, damping, then the brake).
pub const TORQUE_TIMEOUT: u32 = 1 << 0;
/// Controller: no new state for the configured number of periods.
pub const STALE_STATE: u32 = 1 << 1;
/// Controller: the state carried a non-finite number.
pub const BAD_STATE: u32 = 1 << 2;
/// Plant: the matching torque did not arrive before the cycle's deadline.
pub const DEADLINE_MISS: u32 = 1 << 3;
/// Controller: stopped (ESTOP or a fault); the stop law brakes and holds.
pub const ESTOP: u32 = 1 << 4;
/// Controller: the command was clipped to the torque limit.
pub const TORQUE_LIMITED: u32 = 1 << 5;
/// Plant: the plant stopped on purpose (its last message); silence after it is not stale.
pub const PLANT_STOPPED: u32 = 1 << 6;
/// Controller: the measured angles passed the soft limits; the station stopped.
pub const SOFT_LIMIT: u32 = 1 << 7;
/// Controller: the error grew while the torque sat on its limit; the station stopped.
pub const DIVERGING: u32 = 1 << 8;
/// Controller: the reference was held at a joint limit.
pub const REFERENCE_LIMITED: u32 = 1 << 9;
/// Controller: the target went below or above the pitch limits and was dropped.
pub const TARGET_LEFT_PITCH_LIMITS: u32 = 1 << 10;
/// Controller: the target came nearer than the minimum range and was dropped.
pub const TARGET_TOO_NEAR: u32 = 1 << 11;
/// Controller: the target left the azimuth travel; turning the long way round to it.
pub const REROUTING: u32 = 1 << 12;
/// Plant: the holding brake is engaged.
pub const BRAKE: u32 = 1 << 13;
/// Plant: a joint is on its end stop.
pub const END_STOP: u32 = 1 << 14;
/// Controller: a stop began too fast to end inside the travel even at the feasible
/// deceleration; it brakes at that.
pub const CANNOT_STOP_IN_TRAVEL: u32 = 1 << 15;
/// Bridge: the ship followed from the AIS feed has not reported within its class's
/// interval plus the margin; the station dead-reckons it, then holds.
pub const TARGET_STALE: u32 = 1 << 16;

/// Plant: a servo drive reports a fault (its statusword's fault bit; 0x603F says why).
pub const DRIVE_FAULT: u32 = 1 << 17;
/// Plant: the drives stopped answering on the bus (working counter wrong, frames lost).
pub const DRIVE_LOST: u32 = 1 << 18;
/// Bridge: the router sees another session holding this station's identity (its station
/// file may be stolen: `apdl site revoke`).
pub const IDENTITY_SHARED: u32 = 1 << 19;
/// Bridge: the station reaches none of the routers it connects to; it keeps its mode and
/// holds, and no command reaches it.
pub const SITE_UNREACHABLE: u32 = 1 << 20;

const NAMES: [(u32, &str); 21] = [
    (TORQUE_TIMEOUT, "torque-timeout"),
    (STALE_STATE, "stale-state"),
    (BAD_STATE, "bad-state"),
    (DEADLINE_MISS, "deadline-miss"),
    (ESTOP, "estop"),
    (TORQUE_LIMITED, "torque-limited"),
    (PLANT_STOPPED, "plant-stopped"),
    (SOFT_LIMIT, "soft-limit"),
    (DIVERGING, "diverging"),
    (REFERENCE_LIMITED, "reference-limited"),
    (TARGET_LEFT_PITCH_LIMITS, "target-left-pitch-limits"),
    (TARGET_TOO_NEAR, "target-too-near"),
    (REROUTING, "rerouting"),
    (BRAKE, "brake"),
    (END_STOP, "end-stop"),
    (CANNOT_STOP_IN_TRAVEL, "cannot-stop-in-travel"),
    (TARGET_STALE, "target-stale"),
    (DRIVE_FAULT, "drive-fault"),
    (DRIVE_LOST, "drive-lost"),
    (IDENTITY_SHARED, "identity-shared"),
    (SITE_UNREACHABLE, "site-unreachable"),
];

/// Names of the bits set in `bits`.
pub fn names(bits: u32) -> impl Iterator<Item = &'static str> {
    NAMES.into_iter().filter(move |(b, _)| bits & b != 0).map(|(_, n)| n)
}
