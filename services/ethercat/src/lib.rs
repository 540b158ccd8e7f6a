//! The station's EtherCAT driver: the scanner's two servo drives as CiA 402 SubDevices in
//! cyclic synchronous torque mode, through ethercrab (a pure-Rust MainDevice: no C stack,
//! no kernel module, a raw socket; kept and released regularly).

pub mod bus;
pub mod cia402;
pub mod driver;
pub mod link;

pub use bus::{Bus, SubDeviceInfo, drive_section, scan};
pub use driver::EthercatDriver;
