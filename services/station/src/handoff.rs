//! What `apdl up` hands the plant and the controller it starts: one typed spec, written to
//! the child's standard input (`--spec -`). The station, this run, and for a restarted
//! controller the state it takes over: no flag or temporary file carries a part of it.

use std::io::Read;
use std::path::{Path, PathBuf};

use apdl_core::config::Gains;
use apdl_core::station::StationConfig;
use apdl_runtime::WaitMode;
use serde::{Deserialize, Serialize};

use crate::loop_args::{LoopArgs, LoopScenario};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChildSpec {
    /// The station, as its file says.
    pub station: StationConfig,
    pub run: RunSpec,
    /// A restarted controller's take-over: hold wherever the mechanism is, with the gains
    /// the last one ran, numbering gain sets on from its version.
    pub resume: Option<Resume>,
}

/// The options of one run (not of the station): its scenario and length, and how each
/// process waits.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunSpec {
    pub scenario: LoopScenario,
    pub initial: usize,
    /// Plant time to run for, ns (none: until a signal).
    pub duration_ns: Option<u64>,
    pub lockstep: bool,
    pub lock_memory: bool,
    pub wait: WaitMode,
    pub peer_wait: WaitMode,
    /// Where the child writes its summary (JSON) at exit.
    pub summary: Option<PathBuf>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Resume {
    pub gains: Gains,
    pub version: u64,
}

impl RunSpec {
    /// The run of `a`, with this child's waits and summary.
    pub fn of(a: &LoopArgs, wait: WaitMode, peer_wait: WaitMode, summary: &Path) -> Self {
        Self {
            scenario: a.scenario,
            initial: a.initial,
            duration_ns: a.duration.map(|d| d.as_nanos() as u64),
            lockstep: a.lockstep,
            lock_memory: a.lock_memory,
            wait,
            peer_wait,
            summary: Some(summary.to_owned()),
        }
    }
}

impl ChildSpec {
    pub fn to_json(&self) -> anyhow::Result<String> {
        Ok(serde_json::to_string(self)?)
    }

    /// From `path`, or standard input for `-`.
    pub fn read(path: &Path) -> anyhow::Result<Self> {
        let text = if path == Path::new("-") {
            let mut s = String::new();
            std::io::stdin().read_to_string(&mut s)?;
            s
        } else {
            std::fs::read_to_string(path).map_err(|e| anyhow::anyhow!("reading {}: {e}", path.display()))?
        };
        let spec: Self = serde_json::from_str(&text).map_err(|e| anyhow::anyhow!("--spec {}: {e}", path.display()))?;
        crate::station_file::check(&spec.station)?;
        Ok(spec)
    }

    /// The loop options this spec gives.
    pub fn adopt(&self, a: &mut LoopArgs) -> anyhow::Result<()> {
        a.adopt(&self.station)?;
        let r = &self.run;
        a.scenario = r.scenario;
        a.initial = r.initial;
        a.duration = r.duration_ns.map(std::time::Duration::from_nanos);
        a.lockstep = r.lockstep;
        a.lock_memory = r.lock_memory;
        a.wait = r.wait;
        a.peer_wait = r.peer_wait;
        a.summary.clone_from(&r.summary);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use apdl_core::config::ControllerKind;

    #[test]
    fn a_spec_goes_through_json_unchanged() {
        let station = StationConfig::named("apdl-1");
        let run = RunSpec {
            scenario: LoopScenario::Paper,
            initial: 3,
            duration_ns: Some(6_000_000_000),
            lockstep: true,
            lock_memory: false,
            wait: WaitMode::Spin,
            peer_wait: WaitMode::Event,
            summary: Some("/tmp/c.json".into()),
        };
        let resume = Resume { gains: ControllerKind::Sofntsm.paper_gains(), version: 7 };
        let spec = ChildSpec { station, run, resume: Some(resume) };
        let back: ChildSpec = serde_json::from_str(&spec.to_json().unwrap()).unwrap();
        assert_eq!(back, spec);
        assert!(serde_json::from_str::<ChildSpec>(&spec.to_json().unwrap().replace("\"lockstep\"", "\"lockstepp\"")).is_err(), "a typo is refused");
    }
}
