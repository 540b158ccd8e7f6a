//! Options shared by `apdl plant`, `apdl controller` and `apdl up`.

use std::path::PathBuf;
use std::time::Duration;

use apdl_core::config::ControllerKind;
use apdl_link::Unit;
use apdl_runtime::WaitMode;
use apdl_study::scenario::PAPER_INITIAL_STATES;

use apdl_options::parse_pair;

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LoopScenario {
    /// Start at rest at azimuth 0, pitch 0.5 rad (28.6 deg) and hold there.
    Hold,
    /// The paper's reference (5.5) from initial state `--initial K`.
    Paper,
}

/// Where the station starts at rest in the `hold` scenario.
pub const HOLD_START: [f64; 4] = [0.0, 0.5, 0.0, 0.0];

#[derive(Debug, Clone, clap::Args)]
pub struct LoopArgs {
    /// Station name; every shared-memory service lives under apdl/<unit>/.
    #[arg(long, default_value = "apdl-1", value_parser = parse_unit)]
    pub unit: Unit,
    /// Control rate, Hz.
    #[arg(long, default_value_t = 1000.0)]
    pub rate: f64,
    /// Stop after this much plant time, e.g. `60s`.
    #[arg(long = "for", value_parser = humantime::parse_duration)]
    pub duration: Option<Duration>,
    /// Advance one period per torque command, as fast as the pair can go (deterministic).
    #[arg(long)]
    pub lockstep: bool,
    #[arg(long, value_enum, default_value = "hold")]
    pub scenario: LoopScenario,
    /// With `--scenario paper`: initial state number K (1-based).
    #[arg(long, default_value_t = 1)]
    pub initial: usize,
    /// How this process waits for its peer and its deadlines: `event` (sleeps) or `spin`
    /// (owns a core). `apdl up` sets it per process from `--spin`.
    #[arg(long, default_value = "event")]
    pub wait: WaitMode,
    /// How the peer process waits: with `event` this process wakes it after each send
    /// (one more system call); with `spin` it does not need to.
    #[arg(long, default_value = "event")]
    pub peer_wait: WaitMode,
    /// Periods of silence before the plant's drive holds the mechanism itself (controller
    /// silent) or the controller reports stale state (plant silent).
    #[arg(long, default_value_t = 5)]
    pub timeout_periods: u64,
    /// Write the loop statistics here as JSON at exit.
    #[arg(long)]
    pub summary: Option<PathBuf>,
    /// Actuator torque limit per axis, N m: the plant applies no more, the controller
    /// commands no more. Default: the scanner's (README, Control).
    #[arg(long, value_parser = parse_pair, default_value = "250,120", allow_hyphen_values = true)]
    pub torque_limit: [f64; 2],
    /// The drives' peak torque per axis, N m: `--torque-limit` may not exceed it. Raise it
    /// only for a simulated mechanism (e.g. the paper's study, which has no limit).
    #[arg(long, value_parser = parse_pair, default_value = "250,120", allow_hyphen_values = true)]
    pub peak_torque: [f64; 2],
    /// The law's sliding surface as the paper has it, not kept within the torque limit
    /// (to reproduce `apdl simulate`'s paper study; README, Control).
    #[arg(long)]
    pub paper_surface: bool,
    /// The plant publishes encoder angles only (no velocity, no acceleration); the
    /// controller differentiates them.
    #[arg(long)]
    pub encoder: bool,
    /// Encoder counts per revolution, with `--encoder`.
    #[arg(long, default_value_t = 1 << 20)]
    pub encoder_counts: u64,
    /// Lock the process's memory (mlockall), so no page fault stalls the loop; needs
    /// CAP_IPC_LOCK or `LimitMEMLOCK=infinity` (the systemd units set it).
    #[arg(long)]
    pub lock_memory: bool,
}

fn parse_unit(s: &str) -> Result<Unit, String> {
    Unit::new(s).map_err(|e| e.to_string())
}

/// The loop rates a station runs (`--rate`), for its processes and the benches alike.
pub fn check_rate(rate: f64) -> anyhow::Result<()> {
    anyhow::ensure!(rate.is_finite() && rate > 0.0 && rate <= 100_000.0, "--rate must be in (0, 100000] Hz");
    Ok(())
}

impl LoopArgs {
    pub fn validate(&self) -> anyhow::Result<()> {
        check_rate(self.rate)?;
        anyhow::ensure!(
            (1..=PAPER_INITIAL_STATES.len()).contains(&self.initial),
            "--initial must be 1..={}",
            PAPER_INITIAL_STATES.len()
        );
        anyhow::ensure!(self.timeout_periods >= 1, "--timeout-periods must be at least 1");
        anyhow::ensure!(self.torque_limit.iter().all(|v| v.is_finite() && *v > 0.0), "--torque-limit must be finite and > 0");
        anyhow::ensure!((16..=1 << 32).contains(&self.encoder_counts), "--encoder-counts must be in 16..=2^32");
        Ok(())
    }

    /// Locks memory if asked to; an error says what the machine needs.
    pub fn lock_memory_if_asked(&self) -> anyhow::Result<()> {
        if self.lock_memory {
            apdl_runtime::clock::lock_memory()
                .map_err(|e| anyhow::anyhow!("--lock-memory: mlockall failed ({e}); give the process CAP_IPC_LOCK or LimitMEMLOCK=infinity"))?;
        }
        Ok(())
    }

    pub fn cycles(&self) -> Option<u64> {
        self.duration.map(|d| (d.as_secs_f64() * self.rate).round() as u64)
    }

    pub fn initial_state(&self) -> [f64; 4] {
        match self.scenario {
            LoopScenario::Hold => HOLD_START,
            LoopScenario::Paper => PAPER_INITIAL_STATES[self.initial - 1],
        }
    }
}

#[derive(Debug, Clone, clap::Args)]
pub struct ControllerChoice {
    /// rnfttsm, nfttsm, sofntsm or pd (the paper's gains).
    #[arg(long, default_value = "rnfttsm")]
    pub controller: ControllerKind,
    /// A gain set in TOML (`controller = "rnfttsm"`, ...), instead of the paper's.
    #[arg(long)]
    pub gains: Option<PathBuf>,
}

impl Default for ControllerChoice {
    fn default() -> Self {
        Self { controller: ControllerKind::Rnfttsm, gains: None }
    }
}

pub fn write_summary(path: &Option<PathBuf>, value: &impl serde::Serialize) -> anyhow::Result<()> {
    if let Some(p) = path {
        std::fs::write(p, serde_json::to_string_pretty(value)? + "\n")
            .map_err(|e| anyhow::anyhow!("writing {}: {e}", p.display()))?;
    }
    Ok(())
}
