//! The paper's simulation study (Section 5), reproduced offline: the five initial states
//! under each controller, the sliding-phase experiment of Figure 8, their metrics, and
//! the files `apdl simulate` writes (CSV, summary JSON, PNG figures).

pub mod compare;
pub mod figures;
pub mod metrics;
pub mod scenario;
pub mod sliding_phase;
pub mod summary;
pub mod tune;

pub use scenario::{Condition, Run, StudyConfig, run_one, run_study};
pub use summary::Summary;
