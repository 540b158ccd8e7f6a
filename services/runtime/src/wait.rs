//! How a loop waits for its peer: the choice of which process spins.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum WaitMode {
    /// Block on an iceoryx2 event (the peer notifies after each send). Uses no CPU while
    /// waiting; wakes in ~30 µs here. The default, and what tests use.
    #[default]
    Event,
    /// Busy-poll the subscriber. Wakes in ~1 µs but owns a core.
    Spin,
}

impl WaitMode {
    /// Until the monotonic clock reads `deadline_ns`: spinning owns a core but wakes within
    /// a microsecond; sleeping (`clock_nanosleep`) overshoots by tens of microseconds, and on
    /// a busy VM by milliseconds.
    #[inline]
    pub fn until(self, deadline_ns: u64) {
        match self {
            Self::Spin => {
                while crate::monotonic_ns() < deadline_ns {
                    std::hint::spin_loop();
                }
            }
            Self::Event => crate::sleep_until_ns(deadline_ns),
        }
    }
}

impl std::str::FromStr for WaitMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "event" => Ok(Self::Event),
            "spin" => Ok(Self::Spin),
            _ => Err(format!("unknown wait mode `{s}`; expected event or spin")),
        }
    }
}
