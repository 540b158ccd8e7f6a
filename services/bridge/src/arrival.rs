//! When the controller's next due telemetry sample arrives. The loop publishes it right
//! after a torque, and its cycles keep the plant's fixed grid of deadlines, so at a rate
//! that divides the loop's the samples repeat with the telemetry period, at a phase that the
//! earliest recent arrival gives (the later ones are the machine's wake-up noise). A rate
//! that does not divide the loop's spaces them unevenly (3, 3, 4 ms at 300 Hz): then, and
//! in lockstep, no phase holds and there is nothing to predict.

/// Samples per round: each round's earliest arrival sets the phase for the next.
const ROUND: usize = 16;

#[derive(Debug, Clone)]
pub struct Arrivals {
    period_ns: u64,
    /// A round whose median arrival is later than its earliest by more than this does not
    /// keep to one phase.
    tolerance_ns: i64,
    /// A time (monotonic ns) on the grid: a round's earliest arrival.
    grid_ns: Option<u64>,
    /// Whether the last round kept to the grid's phase (none before a round).
    regular: bool,
    /// The last due sample's publication, monotonic ns.
    last_ns: u64,
    /// This round's offsets from the grid, ns.
    offsets: [i64; ROUND],
    seen: usize,
}

impl Arrivals {
    /// Samples due at `telemetry_hz` (at least one in 1000 s), regular within `tolerance_ns`.
    pub fn new(telemetry_hz: f64, tolerance_ns: u64) -> Self {
        let period_ns = (1e9 / telemetry_hz).round().clamp(1.0, 1e12) as u64;
        Self { period_ns, tolerance_ns: tolerance_ns.min(period_ns) as i64, grid_ns: None, regular: false, last_ns: 0, offsets: [0; ROUND], seen: 0 }
    }

    pub fn period_ns(&self) -> u64 {
        self.period_ns
    }

    /// A due sample that the controller published at `published_ns`.
    pub fn observe(&mut self, published_ns: u64) {
        self.last_ns = published_ns;
        let Some(grid) = self.grid_ns else {
            self.grid_ns = Some(published_ns);
            return;
        };
        // Delays are one-sided: within three quarters of a period late is late, not early.
        let p = self.period_ns as i64;
        let offset = (published_ns as i64 - grid as i64).rem_euclid(p);
        self.offsets[self.seen] = if offset > 3 * p / 4 { offset - p } else { offset };
        self.seen += 1;
        if self.seen == ROUND {
            self.seen = 0;
            let earliest = *self.offsets.iter().min().unwrap_or(&0);
            self.offsets.sort_unstable();
            self.regular = self.offsets[ROUND / 2] - earliest <= self.tolerance_ns;
            // A plant that restarted on another phase is followed within two rounds. The
            // grid is kept at the last period begun, at that phase.
            let (phase, now) = (grid as i64 + earliest, published_ns as i64);
            self.grid_ns = Some((now - (now - phase).rem_euclid(p)).max(0) as u64);
        }
    }

    /// Where to look for the next due sample with a window of `poll_ns`: from a quarter of
    /// it before the sample's expected arrival (None: none expected, or no sample in the
    /// last four periods).
    pub fn window(&self, now_ns: u64, poll_ns: u64) -> Option<(u64, u64)> {
        if poll_ns == 0 || now_ns >= self.last_ns.saturating_add(self.period_ns.saturating_mul(4)) {
            return None;
        }
        // Not the one just seen, if it came early.
        let next = self.next_after(now_ns.max(self.last_ns.saturating_add(self.period_ns / 2)))?;
        let from = next.saturating_sub(poll_ns / 4);
        Some((from, from.saturating_add(poll_ns)))
    }

    /// The first grid time after `now_ns` (None: no regular round yet).
    fn next_after(&self, now_ns: u64) -> Option<u64> {
        let grid = self.grid_ns.filter(|_| self.regular)?;
        if now_ns < grid {
            return Some(grid);
        }
        Some(grid.saturating_add(((now_ns - grid) / self.period_ns).saturating_add(1).saturating_mul(self.period_ns)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn the_grid_is_the_earliest_arrival_of_a_round() {
        let mut a = Arrivals::new(1000.0, 200_000);
        assert_eq!(a.next_after(5 * MS), None);
        // Arrivals 60 µs after each millisecond, one of them 20 µs after, some late, one
        // by 0.7 ms (late, not early).
        for k in 0..=ROUND as u64 {
            let late = [60_000, 20_000, 150_000, 90_000][k as usize % 4];
            a.observe(10 * MS + k * MS + if k == 5 { 700_000 } else { late });
        }
        assert_eq!(a.next_after(40 * MS + 500_000), Some(41 * MS + 20_000));
        assert_eq!(a.next_after(41 * MS + 20_000), Some(42 * MS + 20_000), "strictly after now");
        // The window: from a quarter of it before; the sample just seen is not looked for
        // again; none once samples stop for four periods.
        let last = 26 * MS + 60_000;
        assert_eq!(a.window(last + 1000, 200_000), Some((27 * MS - 30_000, 27 * MS + 170_000)));
        assert_eq!(a.window(last + 1000, 0), None);
        assert_eq!(a.window(last + 4 * MS, 200_000), None);
    }

    #[test]
    fn a_plant_that_restarts_on_another_phase_is_followed_within_a_round() {
        let mut a = Arrivals::new(100.0, 200_000);
        let p = 10 * MS;
        for k in 0..=ROUND as u64 {
            a.observe(k * p + 50_000);
        }
        // Restarted 3.25 ms later in its period, then 4.3 ms earlier: each followed within
        // two rounds.
        for (base, shift) in [(1000 * p, 3_300_000u64), (2000 * p, 9_000_000)] {
            for k in 0..2 * ROUND as u64 {
                a.observe(base + k * p + shift);
            }
            assert_eq!(a.next_after(base + 500 * p), Some(base + 500 * p + shift));
        }
    }

    #[test]
    fn samples_spaced_unevenly_are_not_predicted() {
        // 300 Hz on a 1 kHz loop: 3, 3, 4 ms apart.
        let mut a = Arrivals::new(300.0, 200_000);
        let mut t = 10 * MS;
        for k in 0..4 * ROUND {
            t += [3, 3, 4][k % 3] * MS;
            a.observe(t + 50_000);
        }
        assert_eq!(a.next_after(t), None);
        // Absurd rates neither overflow nor panic.
        let mut slow = Arrivals::new(1e-12, 200_000);
        (0..=ROUND as u64).for_each(|k| slow.observe(k));
        assert!(slow.next_after(u64::MAX - 1).is_some_and(|n| n >= u64::MAX - 1));
    }
}
