//! Commands from the bridge, applied between cycles.

use apdl_core::Axes;
use apdl_core::control::Controller;
use apdl_link::bridge_to_controller::{CommandKind, ControllerCommand, Mode};

/// What commands can change.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CommandState {
    pub mode: Mode,
    /// A new goal for the reference transition (HoldAngles, or HOLD where it is now),
    /// picked up by the loop before the next step.
    pub new_goal: Option<Axes>,
    /// A new ship target ([e, n, u] m, [ve, vn, vu] m/s), picked up likewise.
    pub new_target: Option<[f64; 6]>,
    pub gains_version: u64,
    pub last_command_id: u64,
    pub rejected: u64,
    /// The controller's memory must be cleared before the next step (leaving ESTOP).
    pub reset_pending: bool,
}

impl Default for CommandState {
    fn default() -> Self {
        Self { mode: Mode::Run, new_goal: None, new_target: None, gains_version: 1, last_command_id: 0, rejected: 0, reset_pending: false }
    }
}

/// Applies one command. Invalid commands change nothing and are counted.
pub fn apply(cmd: &ControllerCommand, controller: &mut dyn Controller, state: &mut CommandState, theta_now: Axes) {
    let ok = match cmd.kind {
        k if k == CommandKind::HoldAngles as u32 => {
            let a = Axes::from(cmd.angles_rad);
            let ok = a.iter().all(|v| v.is_finite());
            if ok {
                state.new_goal = Some(a);
                if state.mode == Mode::Hold {
                    state.mode = Mode::Run;
                }
            }
            ok
        }
        k if k == CommandKind::Target as u32 => {
            let ok = cmd.target.iter().all(|v| v.is_finite());
            if ok {
                state.new_target = Some(cmd.target);
                if state.mode == Mode::Hold {
                    state.mode = Mode::Run;
                }
            }
            ok
        }
        k if k == CommandKind::Gains as u32 => match cmd.gains.decode() {
            Ok(g) => controller.set_gains(&g).is_ok(),
            Err(_) => false,
        },
        k if k == CommandKind::Mode as u32 => match Mode::from_u32(cmd.mode) {
            Some(m) => {
                if state.mode == Mode::Estop && m != Mode::Estop {
                    state.reset_pending = true;
                }
                if m == Mode::Hold {
                    state.new_goal = Some(theta_now);
                }
                state.mode = m;
                true
            }
            None => false,
        },
        _ => false,
    };
    if ok {
        state.last_command_id = cmd.id;
        if cmd.kind == CommandKind::Gains as u32 {
            state.gains_version += 1;
        }
    } else {
        state.rejected += 1;
    }
}
