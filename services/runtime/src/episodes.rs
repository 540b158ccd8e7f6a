//! A bounded log of fault episodes, kept by a hard loop: fixed memory, no allocation once
//! made, however long a fault flaps. The oldest are dropped first and counted.

use std::collections::VecDeque;

use serde::ser::{Serialize, SerializeSeq, Serializer};

/// Episodes kept: a summary's worth of recent history.
pub const EPISODES_KEPT: usize = 256;

/// (fault name, time s) of each episode, the newest [`EPISODES_KEPT`] of them.
#[derive(Debug, Clone)]
pub struct EpisodeLog {
    kept: VecDeque<(&'static str, f64)>,
    total: u64,
}

impl Default for EpisodeLog {
    fn default() -> Self {
        Self::new()
    }
}

impl EpisodeLog {
    /// Allocates its whole capacity now, so [`EpisodeLog::push`] never does.
    pub fn new() -> Self {
        Self { kept: VecDeque::with_capacity(EPISODES_KEPT), total: 0 }
    }

    pub fn push(&mut self, fault: &'static str, at_s: f64) {
        if self.kept.len() == EPISODES_KEPT {
            self.kept.pop_front();
        }
        self.kept.push_back((fault, at_s));
        self.total += 1;
    }

    /// Every episode pushed, kept or not.
    pub fn total(&self) -> u64 {
        self.total
    }

    pub fn iter(&self) -> impl Iterator<Item = &(&'static str, f64)> {
        self.kept.iter()
    }
}

/// As a list of `[name, time]`, oldest first (the form the summaries always had).
impl Serialize for EpisodeLog {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut seq = s.serialize_seq(Some(self.kept.len()))?;
        for e in &self.kept {
            seq.serialize_element(e)?;
        }
        seq.end()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_the_newest_and_counts_all() {
        let mut log = EpisodeLog::new();
        let capacity = log.kept.capacity();
        for i in 0..10_000 {
            log.push(if i % 2 == 0 { "a" } else { "b" }, i as f64);
        }
        assert_eq!(log.total(), 10_000);
        assert_eq!(log.iter().count(), EPISODES_KEPT);
        assert_eq!(log.iter().next().unwrap().1, (10_000 - EPISODES_KEPT) as f64);
        assert_eq!(log.kept.capacity(), capacity, "it grew");
    }
}
