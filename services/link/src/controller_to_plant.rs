//! Controller -> plant: the torque command for one period.

use iceoryx2::prelude::*;

#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
#[type_name("apdl.TorqueCommand.v2")]
#[repr(C)]
pub struct TorqueCommand {
    /// The `seq` of the state this torque answers.
    pub seq: u64,
    pub torque_nm: [f64; 2],
    /// [`crate::faults`] bits of the controller.
    pub faults: u32,
    pub _pad: u32,
    /// When the controller published it (monotonic ns): the plant times its wake-up.
    pub published_ns: u64,
}
