//! What `apdl up` reports when it ends (`--summary FILE`), typed at both ends: each child
//! writes its own summary (`apdl_plant::PlantSummary`, `apdl_controller::ControllerSummary`);
//! `up` reads the part it merges as a [`ChildReport`] and writes a [`StationSummary`],
//! which the benchmarks and the soak read back.

use std::path::Path;

use apdl_runtime::{PercentileSummary, Stage};
use serde::{Deserialize, Serialize};

/// The loop's figures, from the plant (cycles, misses, latency, drive) and the controller
/// (compute, staleness, failed sends); each absent when its child wrote no summary.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct LoopFigures {
    pub cycles: Option<u64>,
    pub deadline_misses: Option<u64>,
    pub latency_us: Option<PercentileSummary>,
    pub jitter_us: Option<PercentileSummary>,
    pub compute_us: Option<PercentileSummary>,
    pub torque_timeout_periods: Option<u64>,
    pub brake_engagements: Option<u64>,
    pub skipped_periods: Option<u64>,
    pub stale_periods: Option<u64>,
    pub send_failures: Option<u64>,
}

/// The part of a child's summary that `up` merges; empty when the child wrote none.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(default)]
pub struct ChildReport {
    #[serde(flatten)]
    pub figures: LoopFigures,
    /// (fault, seconds since the child started), the newest kept.
    pub faults: Vec<(String, f64)>,
    pub fault_episodes: u64,
    pub stages: Vec<Stage>,
    /// The bridge's: how often its loop woke, and how often of those it polled.
    pub wakeups: Option<u64>,
    pub polls: Option<u64>,
    /// The plant's, over EtherCAT: its bus's counters.
    pub bus: Option<apdl_plant::BusCounters>,
    /// The controller's: the identified true-over-model inertia, once a move excited it.
    pub identified_inertia_ratio: Option<f64>,
}

impl ChildReport {
    /// The summary the child wrote at `path`, or an empty one if it wrote none (it died).
    pub fn read(path: &Path) -> Self {
        std::fs::read(path).ok().and_then(|b| serde_json::from_slice(&b).ok()).unwrap_or_default()
    }
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FaultEpisode {
    /// `plant` or `controller`.
    pub source: String,
    pub fault: String,
    pub at_s: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Restarts {
    pub plant: u64,
    pub controller: u64,
    pub bridge: u64,
}

/// The station's run: the plant's loop figures, the controller's compute time, the fault
/// episodes of both, and the restarts `up` made.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StationSummary {
    pub rate_hz: f64,
    #[serde(flatten)]
    pub figures: LoopFigures,
    pub faults: Vec<FaultEpisode>,
    pub fault_episodes: u64,
    pub restarts: Restarts,
    /// Where a cycle's time goes, in [`STAGE_ORDER`]: the plant's, the controller's and the
    /// bridge's stages (each absent when its child wrote no summary).
    #[serde(default)]
    pub stages: Vec<Stage>,
    /// How often the bridge woke (absent without a bridge summary).
    #[serde(default)]
    pub bridge_wakeups: Option<u64>,
    /// Of those, how many polled around a due sample's expected arrival.
    #[serde(default)]
    pub bridge_polls: Option<u64>,
    /// The drives' bus, over EtherCAT: exchanges, timeouts, working counter errors, losses.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bus: Option<apdl_plant::BusCounters>,
    /// True over model inertia as the controller identified it (`core::identify`); absent
    /// until a move excited it, or with identification off.
    #[serde(default)]
    pub identified_inertia_ratio: Option<f64>,
}

/// The stages of one cycle in the order they happen. The round trip (the plant's latency)
/// is exactly `state to controller` + `controller read` + `step` + `torque to plant`; the
/// two publishes are within the stage after them, and the rest come after the torque.
pub const STAGE_ORDER: [&str; 11] = [
    "plant publish",
    "state to controller",
    "controller read",
    "step",
    "torque publish",
    "torque to plant",
    "commands after the torque",
    "telemetry after the torque",
    "bridge wake",
    "bridge publish",
    // An EtherCAT driver's exchange with the drives, after the torque.
    "bus round trip",
];

/// The stages whose means add up to the round trip's.
const ROUND_TRIP: [&str; 4] = ["state to controller", "controller read", "step", "torque to plant"];

impl StationSummary {
    pub fn merged(rate_hz: f64, plant: ChildReport, controller: ChildReport, bridge: ChildReport, restarts: Restarts) -> Self {
        let episodes = |source: &str, r: &ChildReport| -> Vec<FaultEpisode> {
            r.faults.iter().map(|(fault, at_s)| FaultEpisode { source: source.to_owned(), fault: fault.clone(), at_s: *at_s }).collect()
        };
        let faults = [episodes("plant", &plant), episodes("controller", &controller)].concat();
        // The controller's own figures from the controller, all others from the plant.
        let c = controller.figures;
        let figures = LoopFigures { compute_us: c.compute_us, stale_periods: c.stale_periods, send_failures: c.send_failures, ..plant.figures };
        let (bridge_wakeups, bridge_polls) = (bridge.wakeups, bridge.polls);
        let all: Vec<Stage> = [plant.stages, controller.stages, bridge.stages].concat();
        let stages = STAGE_ORDER.iter().filter_map(|name| all.iter().find(|s| s.name == *name).cloned()).collect();
        Self {
            rate_hz,
            figures,
            faults,
            fault_episodes: plant.fault_episodes + controller.fault_episodes,
            restarts,
            stages,
            bridge_wakeups,
            bridge_polls,
            bus: plant.bus,
            identified_inertia_ratio: controller.identified_inertia_ratio,
        }
    }

    /// The stages as a table (µs), with the round trip they add up to.
    pub fn stages_table(&self) -> String {
        use std::fmt::Write;
        let mut out = format!("  {:<28} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9}\n", "stage, us", "p50", "p99", "p99.9", "max", "mean", "count");
        let row = |out: &mut String, name: &str, n: u64, p: &PercentileSummary| {
            let _ = writeln!(out, "  {name:<28} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {:>9.2} {n:>9}", p.p50, p.p99, p.p999, p.max, p.mean);
        };
        for s in &self.stages {
            row(&mut out, &s.name, s.count, &s.us);
            if s.name == "torque to plant"
                && let Some(l) = self.figures.latency_us
            {
                row(&mut out, "= round trip", self.figures.cycles.unwrap_or(0), &l);
                let sum: f64 = self.stages.iter().filter(|s| ROUND_TRIP.contains(&s.name.as_str())).map(|s| s.us.mean).sum();
                let _ = writeln!(out, "  {:<28} {sum:>59.2}", "  (sum of its stages' means)");
            }
        }
        if let (Some(w), Some(n)) = (self.bridge_wakeups, self.figures.cycles) {
            let polled = self.bridge_polls.map_or_else(String::new, |p| format!(", {p} of them to poll for a due sample"));
            let _ = writeln!(out, "  the bridge woke {w} times in {n} cycles ({:.0} a second{polled})", w as f64 * self.rate_hz / n.max(1) as f64);
        }
        out
    }

    /// From the file `apdl up --summary` wrote.
    pub fn read(path: &Path) -> anyhow::Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| anyhow::anyhow!("reading {}: {e}", path.display()))?;
        serde_json::from_slice(&bytes).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))
    }

    /// How many of `source`'s episodes were `fault`.
    pub fn episodes(&self, source: &str, fault: &str) -> usize {
        self.faults.iter().filter(|e| e.source == source && e.fault == fault).count()
    }

    /// The line `up` prints at its end.
    pub fn line(&self) -> String {
        let n = |v: Option<u64>| v.map_or_else(|| "?".to_owned(), |v| v.to_string());
        let us = |v: Option<PercentileSummary>, f: fn(&PercentileSummary) -> f64| v.map_or_else(|| "?".to_owned(), |p| format!("{:.1}", f(&p)));
        let f = &self.figures;
        format!(
            "cycles {} | deadline misses {} | latency p50/p99 {}/{} us | jitter p99 {} us | compute p99 {} us",
            n(f.cycles),
            n(f.deadline_misses),
            us(f.latency_us, |p| p.p50),
            us(f.latency_us, |p| p.p99),
            us(f.jitter_us, |p| p.p99),
            us(f.compute_us, |p| p.p99)
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What the children write is what `up` merges, and its summary reads back the same.
    #[test]
    fn the_childrens_summaries_merge_and_read_back() {
        let plant: ChildReport = serde_json::from_str(
            r#"{ "rate_hz": 1000.0, "cycles": 6000, "deadline_misses": 3, "latency_us": { "p50": 8.5, "p99": 30.0, "p999": 90.0, "max": 500.0 },
                 "faults": [["plant-stalled", 1.5]], "fault_episodes": 1, "skipped_periods": 2 }"#,
        )
        .unwrap();
        let controller: ChildReport = serde_json::from_str(r#"{ "cycles": 5999, "stale_periods": 4, "faults": [["stale-state", 1.6]], "fault_episodes": 1, "send_failures": 0 }"#).unwrap();
        let bridge: ChildReport = serde_json::from_str(r#"{ "stages": [{ "name": "bridge wake", "count": 10, "p50": 20.0, "p99": 30.0, "p999": 31.0, "max": 32.0, "mean": 21.0 }] }"#).unwrap();
        let s = StationSummary::merged(1000.0, plant, controller, bridge, Restarts { plant: 1, ..Restarts::default() });
        let f = s.figures;
        assert_eq!((f.cycles, f.deadline_misses, f.stale_periods, f.skipped_periods, f.send_failures, s.fault_episodes), (Some(6000), Some(3), Some(4), Some(2), Some(0), 2));
        assert_eq!((s.episodes("plant", "plant-stalled"), s.episodes("controller", "stale-state"), s.episodes("plant", "stale-state")), (1, 1, 0));
        let back: StationSummary = serde_json::from_str(&serde_json::to_string(&s).unwrap()).unwrap();
        assert_eq!(back, s);
        assert!(s.line().starts_with("cycles 6000 | deadline misses 3 | latency p50/p99 8.5/30.0 us"), "{}", s.line());
        // A child that wrote nothing (it was killed) leaves its figures unknown, never zero.
        assert_eq!(s.stages.iter().map(|s| s.name.as_str()).collect::<Vec<_>>(), ["bridge wake"]);
        assert!(s.stages_table().contains("bridge wake"), "{}", s.stages_table());
        let none = StationSummary::merged(1000.0, ChildReport::default(), ChildReport::default(), ChildReport::default(), Restarts::default());
        assert_eq!(none.figures, LoopFigures::default());
        assert!(serde_json::to_string(&none).unwrap().contains("\"cycles\":null"));
    }
}
