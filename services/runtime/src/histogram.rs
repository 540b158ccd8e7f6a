//! A fixed-size latency histogram: 0.1 µs buckets to 100 µs, 1 µs to 10 ms, then one
//! overflow bucket. Recording is a few arithmetic operations and never allocates.

use serde::{Deserialize, Serialize};

const FINE_BUCKETS: usize = 1000; // 0.1 µs each, 0 to 100 µs
const COARSE_BUCKETS: usize = 9900; // 1 µs each, 100 µs to 10 ms

#[derive(Clone)]
pub struct Histogram {
    counts: Box<[u64]>,
    total: u64,
    sum_ns: u64,
    max_ns: u64,
}

impl std::fmt::Debug for Histogram {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Histogram").field("total", &self.total).field("max_ns", &self.max_ns).finish()
    }
}

/// Percentiles in microseconds, as in `--summary` files.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PercentileSummary {
    pub p50: f64,
    pub p99: f64,
    pub p999: f64,
    pub max: f64,
    /// Means add up where percentiles do not: the stages of a cycle sum to its round trip.
    #[serde(default)]
    pub mean: f64,
}

/// One stage of a cycle and how long it took, as in `--summary` files.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Stage {
    pub name: String,
    pub count: u64,
    #[serde(flatten)]
    pub us: PercentileSummary,
}

impl Default for Histogram {
    fn default() -> Self {
        Self::new()
    }
}

impl Histogram {
    pub fn new() -> Self {
        Self { counts: vec![0; FINE_BUCKETS + COARSE_BUCKETS + 1].into_boxed_slice(), total: 0, sum_ns: 0, max_ns: 0 }
    }

    #[inline]
    pub fn record_ns(&mut self, ns: u64) {
        let i = if ns < 100_000 {
            (ns / 100) as usize
        } else if ns < 10_000_000 {
            FINE_BUCKETS + ((ns - 100_000) / 1000) as usize
        } else {
            FINE_BUCKETS + COARSE_BUCKETS
        };
        self.counts[i] += 1;
        self.total += 1;
        self.sum_ns = self.sum_ns.saturating_add(ns);
        self.max_ns = self.max_ns.max(ns);
    }

    /// Adds every sample of `other`.
    pub fn merge(&mut self, other: &Histogram) {
        for (a, b) in self.counts.iter_mut().zip(other.counts.iter()) {
            *a += b;
        }
        self.total += other.total;
        self.sum_ns = self.sum_ns.saturating_add(other.sum_ns);
        self.max_ns = self.max_ns.max(other.max_ns);
    }

    pub fn count(&self) -> u64 {
        self.total
    }

    /// Upper edge of the bucket holding quantile `q` (0..=1), µs.
    pub fn quantile_us(&self, q: f64) -> f64 {
        if self.total == 0 {
            return 0.0;
        }
        let rank = ((q * self.total as f64).ceil() as u64).clamp(1, self.total);
        let mut seen = 0;
        for (i, c) in self.counts.iter().enumerate() {
            seen += c;
            if seen >= rank {
                let upper_ns = if i < FINE_BUCKETS {
                    (i as u64 + 1) * 100
                } else if i < FINE_BUCKETS + COARSE_BUCKETS {
                    100_000 + (i - FINE_BUCKETS) as u64 * 1000 + 1000
                } else {
                    self.max_ns
                };
                return upper_ns.min(self.max_ns) as f64 / 1000.0;
            }
        }
        self.max_ns as f64 / 1000.0
    }

    pub fn summary(&self) -> PercentileSummary {
        PercentileSummary {
            p50: self.quantile_us(0.5),
            p99: self.quantile_us(0.99),
            p999: self.quantile_us(0.999),
            max: self.max_ns as f64 / 1000.0,
            mean: if self.total == 0 { 0.0 } else { self.sum_ns as f64 / self.total as f64 / 1000.0 },
        }
    }

    /// This histogram as the stage `name`.
    pub fn stage(&self, name: &str) -> Stage {
        Stage { name: name.to_owned(), count: self.total, us: self.summary() }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantiles() {
        let mut h = Histogram::new();
        for i in 1..=1000u64 {
            h.record_ns(i * 1000); // 1 µs .. 1 ms
        }
        let s = h.summary();
        assert!((s.p50 - 500.0).abs() <= 1.0, "{s:?}");
        assert!((s.p99 - 990.0).abs() <= 1.0, "{s:?}");
        assert_eq!(s.max, 1000.0);
        assert!((s.mean - 500.5).abs() < 1e-9, "{s:?}");
        h.record_ns(50_000_000);
        assert_eq!(h.summary().max, 50_000.0);
    }
}
