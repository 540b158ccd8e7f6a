//! Telemetry carries the bridge's sequence number: a subscriber counts from it what it
//! lost, exactly.

/// What a subscriber saw of one publisher's sequence numbers.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SequenceGaps {
    pub received: u64,
    /// Samples missing between those received.
    pub lost: u64,
    /// Runs of missing samples.
    pub gaps: u64,
    pub largest_gap: u64,
    /// The sequence went back (a restarted bridge counts from 1 again).
    pub restarts: u64,
    last: Option<u64>,
}

impl SequenceGaps {
    /// Notes sample `seq`; returns how many were lost just before it.
    pub fn observe(&mut self, seq: u64) -> u64 {
        self.received += 1;
        let lost = match self.last {
            Some(last) if seq > last => seq - last - 1,
            Some(_) => {
                self.restarts += 1;
                0
            }
            None => 0,
        };
        if lost > 0 {
            self.lost += lost;
            self.gaps += 1;
            self.largest_gap = self.largest_gap.max(lost);
        }
        self.last = Some(seq);
        lost
    }
}

#[cfg(test)]
mod tests {
    use super::SequenceGaps;

    #[test]
    fn counts_what_is_missing_and_restarts() {
        let mut g = SequenceGaps::default();
        for s in [5, 6, 7, 10, 11, 20, 1, 2, 4] {
            g.observe(s);
        }
        assert_eq!((g.received, g.lost, g.gaps, g.largest_gap, g.restarts), (9, 2 + 8 + 1, 3, 8, 1));
    }
}
