//! A station's processes and their orchestration: the station file and the options of a
//! loop, the process commands (`apdl plant`, `controller`, `bridge`), and `apdl up`, which
//! starts them, hands each its typed spec and supervises them.

pub mod bridge;
pub mod children;
pub mod controller;
pub mod driver_args;
pub mod handoff;
pub mod loop_args;
pub mod plant;
pub mod station_file;
pub mod summary;
pub mod up;
