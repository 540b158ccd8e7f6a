//! Real-time plumbing shared by the loop processes. Nothing here allocates after setup.

pub mod clock;
pub mod cpus;
pub mod episodes;
pub mod histogram;
pub mod notify;
pub mod ownership;
pub mod process;
pub mod shutdown;
pub mod wait;
pub mod wakeup;

pub use clock::{monotonic_ns, sleep_until_ns};
pub use episodes::EpisodeLog;
pub use histogram::{Histogram, PercentileSummary, Stage};
pub use shutdown::Shutdown;
pub use wait::WaitMode;
pub use wakeup::Wakeup;
