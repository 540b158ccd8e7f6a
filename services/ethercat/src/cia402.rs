//! CiA 402 (IEC 61800-7-201) as the MainDevice drives it: the state read from the
//! statusword, the controlword that walks a drive towards where the station wants it, and
//! the objects of cyclic synchronous torque mode.

/// Objects (CiA 402-2 §6, CiA 301 §7.5).
pub mod obj {
    pub const DEVICE_TYPE: u16 = 0x1000;
    pub const RX_ASSIGN: u16 = 0x1C12;
    pub const TX_ASSIGN: u16 = 0x1C13;
    pub const RX_MAP: u16 = 0x1600;
    pub const TX_MAP: u16 = 0x1A00;
    pub const ERROR_CODE: u16 = 0x603F;
    pub const CONTROLWORD: u16 = 0x6040;
    pub const STATUSWORD: u16 = 0x6041;
    pub const MODES_OF_OPERATION: u16 = 0x6060;
    pub const MODES_DISPLAY: u16 = 0x6061;
    pub const POSITION_ACTUAL: u16 = 0x6064;
    pub const VELOCITY_ACTUAL: u16 = 0x606C;
    pub const TARGET_TORQUE: u16 = 0x6071;
    pub const MAX_TORQUE: u16 = 0x6072;
    pub const RATED_TORQUE: u16 = 0x6076;
    pub const TORQUE_ACTUAL: u16 = 0x6077;
    pub const ENCODER_RESOLUTION: u16 = 0x608F;
}

/// Modes of operation 0x6060: cyclic synchronous torque.
pub const CST: i8 = 10;

/// The drive's state, decoded from the statusword (CiA 402-2 Table 30).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum State {
    NotReadyToSwitchOn,
    SwitchOnDisabled,
    ReadyToSwitchOn,
    SwitchedOn,
    OperationEnabled,
    QuickStopActive,
    FaultReactionActive,
    Fault,
}

impl State {
    pub fn from_statusword(sw: u16) -> Self {
        use State::*;
        match (sw & 0x4f, sw & 0x6f) {
            (0x00, _) => NotReadyToSwitchOn,
            (0x40, _) => SwitchOnDisabled,
            (_, 0x21) => ReadyToSwitchOn,
            (_, 0x23) => SwitchedOn,
            (_, 0x27) => OperationEnabled,
            (_, 0x07) => QuickStopActive,
            (0x0f, _) => FaultReactionActive,
            (0x08, _) => Fault,
            // Anything else is read as not ready: the walk starts over.
            _ => NotReadyToSwitchOn,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            State::NotReadyToSwitchOn => "not ready to switch on",
            State::SwitchOnDisabled => "switch on disabled",
            State::ReadyToSwitchOn => "ready to switch on",
            State::SwitchedOn => "switched on",
            State::OperationEnabled => "operation enabled",
            State::QuickStopActive => "quick stop active",
            State::FaultReactionActive => "fault reaction active",
            State::Fault => "fault",
        }
    }
}

/// Controlword commands (CiA 402-2 Table 34).
pub mod command {
    pub const SHUTDOWN: u16 = 0x0006;
    pub const SWITCH_ON: u16 = 0x0007;
    pub const ENABLE_OPERATION: u16 = 0x000f;
    pub const DISABLE_VOLTAGE: u16 = 0x0000;
    pub const QUICK_STOP: u16 = 0x0002;
    pub const FAULT_RESET: u16 = 0x0080;
}

/// Where the station wants a drive.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Goal {
    /// Torque acting: the walk ends in OPERATION ENABLED.
    Enabled,
    /// The drive's own quick stop (it holds the mechanism, then may brake).
    QuickStop,
    /// Disabled, the brake holding.
    Disabled,
}

/// The controlword for this cycle, one step of the walk from `state` towards `goal`. A
/// fault is reset only when `reset` (the station asked for it), by a rising edge of bit 7:
/// the cycle before sends the controlword without it.
pub fn controlword(state: State, goal: Goal, reset: bool, last: u16) -> u16 {
    use State::*;
    use command::*;
    match (state, goal) {
        (Fault, _) if reset && last & FAULT_RESET == 0 => FAULT_RESET,
        (Fault | FaultReactionActive, _) => DISABLE_VOLTAGE,
        (_, Goal::Disabled) => DISABLE_VOLTAGE,
        (OperationEnabled | QuickStopActive, Goal::QuickStop) => QUICK_STOP,
        (_, Goal::QuickStop) => DISABLE_VOLTAGE,
        (NotReadyToSwitchOn | SwitchOnDisabled, Goal::Enabled) => SHUTDOWN,
        (ReadyToSwitchOn, Goal::Enabled) => SWITCH_ON,
        (SwitchedOn | OperationEnabled | QuickStopActive, Goal::Enabled) => ENABLE_OPERATION,
    }
}

/// Statusword bit 3.
pub fn faulted(sw: u16) -> bool {
    sw & 0x0008 != 0
}

pub use apdl_core::drive::error_text;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn statuswords_decode_to_their_states() {
        use State::*;
        for (sw, s) in [(0x0000, NotReadyToSwitchOn), (0x0250, SwitchOnDisabled), (0x0231, ReadyToSwitchOn), (0x0233, SwitchedOn), (0x0237, OperationEnabled), (0x0217, QuickStopActive), (0x021f, FaultReactionActive), (0x0218, Fault)] {
            assert_eq!(State::from_statusword(sw), s, "{sw:#06x}");
        }
    }

    #[test]
    fn the_walk_to_operation_enabled_takes_a_command_per_state() {
        use State::*;
        assert_eq!(controlword(SwitchOnDisabled, Goal::Enabled, false, 0), command::SHUTDOWN);
        assert_eq!(controlword(ReadyToSwitchOn, Goal::Enabled, false, 0), command::SWITCH_ON);
        assert_eq!(controlword(SwitchedOn, Goal::Enabled, false, 0), command::ENABLE_OPERATION);
        assert_eq!(controlword(OperationEnabled, Goal::QuickStop, false, 0), command::QUICK_STOP);
        // A fault resets on a rising edge only, and only when asked.
        assert_eq!(controlword(Fault, Goal::Enabled, false, 0), command::DISABLE_VOLTAGE);
        assert_eq!(controlword(Fault, Goal::Enabled, true, 0), command::FAULT_RESET);
        assert_eq!(controlword(Fault, Goal::Enabled, true, command::FAULT_RESET), command::DISABLE_VOLTAGE);
    }
}
