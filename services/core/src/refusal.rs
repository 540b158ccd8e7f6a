//! Why a command was refused, as a code a client can switch on (beside the text a person
//! reads). The supervisor's refusals and the bridge's own map here; the API carries the
//! code as `apdl.v1.Refusal`, value for value.

use crate::pointing::PointingError;
use crate::supervisor::Refusal;

/// One reason a command changed nothing. Values are stable: new ones are appended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u32)]
pub enum RefusalCode {
    /// Accepted, or a reason this version does not name.
    Unspecified = 0,
    /// Not the message it should be, or a required field missing.
    Malformed = 1,
    PayloadTooLarge = 2,
    /// A number that is NaN or infinite.
    NotFinite = 3,
    /// Angles outside the joint limits.
    OutOfLimits = 4,
    TargetTooNear = 5,
    TargetTooFar = 6,
    TargetTooFast = 7,
    /// A target below (or above) the pitch the mechanism reaches.
    TargetOutsidePitch = 8,
    /// A geodetic target to a station with no surveyed position.
    NoStationPosition = 9,
    InvalidGains = 10,
    OutsideEnvelope = 11,
    WrongController = 12,
    /// Gains that would demand more torque than the drive has, now.
    TorqueDemand = 13,
    /// The station is stopped (ESTOP): RUN or HOLD first.
    Stopped = 14,
    /// No state from the plant yet.
    NoPlant = 15,
    /// The plant is silent: no motion can be promised.
    PlantSilent = 16,
    /// Too many commands waiting: try again.
    Busy = 17,
    /// No answer in time; the command expired unapplied.
    TimedOut = 18,
    /// The bridge is shutting down, or could not reach the controller.
    Unavailable = 19,
    /// A mode other than RUN, HOLD or ESTOP.
    InvalidMode = 20,
    /// An MMSI the AIS feed has not reported (or not its position).
    UnknownVessel = 21,
    /// An MMSI whose ship the station cannot track now.
    VesselNotTrackable = 22,
}

impl RefusalCode {
    pub const ALL: [Self; 23] = [
        Self::Unspecified,
        Self::Malformed,
        Self::PayloadTooLarge,
        Self::NotFinite,
        Self::OutOfLimits,
        Self::TargetTooNear,
        Self::TargetTooFar,
        Self::TargetTooFast,
        Self::TargetOutsidePitch,
        Self::NoStationPosition,
        Self::InvalidGains,
        Self::OutsideEnvelope,
        Self::WrongController,
        Self::TorqueDemand,
        Self::Stopped,
        Self::NoPlant,
        Self::PlantSilent,
        Self::Busy,
        Self::TimedOut,
        Self::Unavailable,
        Self::InvalidMode,
        Self::UnknownVessel,
        Self::VesselNotTrackable,
    ];

    /// The code of value `v`; an unknown value is [`RefusalCode::Unspecified`].
    pub fn from_u32(v: u32) -> Self {
        Self::ALL.get(v as usize).copied().unwrap_or(Self::Unspecified)
    }
}

impl PointingError {
    pub fn code(&self) -> RefusalCode {
        match self {
            Self::NotFinite(_) => RefusalCode::NotFinite,
            Self::AzimuthOutOfRange(..) | Self::PitchOutOfRange(..) => RefusalCode::OutOfLimits,
            Self::TooNear(..) => RefusalCode::TargetTooNear,
            Self::Under(..) => RefusalCode::TargetOutsidePitch,
            Self::TooFar(..) => RefusalCode::TargetTooFar,
            Self::TooFast(..) => RefusalCode::TargetTooFast,
        }
    }
}

impl Refusal {
    pub fn code(&self) -> RefusalCode {
        match self {
            Self::Stopped => RefusalCode::Stopped,
            Self::NoPlant => RefusalCode::NoPlant,
            Self::PlantSilent { .. } => RefusalCode::PlantSilent,
            Self::Pointing(p) => p.code(),
            Self::WrongController { .. } => RefusalCode::WrongController,
            Self::Invalid(_) => RefusalCode::InvalidGains,
            Self::Envelope(_) => RefusalCode::OutsideEnvelope,
            Self::Demand { .. } => RefusalCode::TorqueDemand,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_are_their_index() {
        for (i, c) in RefusalCode::ALL.iter().enumerate() {
            assert_eq!(*c as u32, i as u32);
            assert_eq!(RefusalCode::from_u32(i as u32), *c);
        }
        assert_eq!(RefusalCode::from_u32(999), RefusalCode::Unspecified);
    }
}
