//! `apdl bench`: benchmarks that print their figures, and the soak run.

pub mod bench;
pub mod soak;
