//! The station file (`--config station.toml`) on the command line: read and checked with
//! errors that name the field, made from the options when there is none, and adopted by
//! each process of the station.

use std::path::{Path, PathBuf};

use anyhow::Context;
use apdl_core::station::StationConfig;

use crate::loop_args::{ControllerChoice, LoopArgs};

/// An option that declares the station, and the field of the station file that replaces
/// it: with `--config` (or `--spec`) it is refused, so the file is the one place it is set.
#[derive(Debug, Clone, Copy)]
pub struct StationOption {
    /// clap's id; the option is `--` and the id with dashes.
    pub id: &'static str,
    pub field: &'static str,
}

impl StationOption {
    pub fn flag(&self) -> String {
        format!("--{}", self.id.replace('_', "-"))
    }
}

const fn option(id: &'static str, field: &'static str) -> StationOption {
    StationOption { id, field }
}

pub const STATION_OPTIONS: &[StationOption] = &[
    option("unit", "unit"),
    option("rate", "rate_hz"),
    option("torque_limit", "limits.torque_nm"),
    option("peak_torque", "limits.peak_torque_nm"),
    option("timeout_periods", "supervision.timeout_periods"),
    option("paper_surface", "supervision.saturation_aware"),
    option("encoder", "simulation.encoder_counts"),
    option("encoder_counts", "simulation.encoder_counts"),
    option("controller", "gains.controller"),
    option("gains", "gains"),
    option("max_rate", "limits.max_rate_rad_s"),
    option("endpoint", "network.endpoint"),
    option("zenoh_config", "network.zenoh_config"),
    option("telemetry_hz", "network.telemetry_hz"),
    option("journal", "network.journal"),
    option("station_position", "position"),
    option("plant_config", "simulation.plant_config"),
    option("driver", "drive.kind"),
    option("interface", "drive.interface"),
];

/// Reads and checks a station file. Paths in it are relative to the file's folder; they
/// come out absolute, so the file can be handed on from anywhere.
pub fn load(path: &Path) -> anyhow::Result<StationConfig> {
    let mut s: StationConfig = apdl_options::read_toml(path)?;
    let folder = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    for p in [&mut s.network.zenoh_config, &mut s.network.journal, &mut s.simulation.plant_config].into_iter().flatten() {
        *p = absolute(&folder.join(&*p))?;
    }
    check(&s).with_context(|| format!("invalid station file {}", path.display()))?;
    Ok(s)
}

/// `p` from the root (an absolute `p` as it is).
pub fn absolute(p: &Path) -> anyhow::Result<PathBuf> {
    std::path::absolute(p).with_context(|| format!("{}: no absolute path", p.display()))
}

/// The file's rules, and what the machine must have for them (files that exist, a
/// site's identity that is this station's).
pub fn check(s: &StationConfig) -> anyhow::Result<()> {
    s.validate()?;
    apdl_link::Unit::new(&s.unit)?;
    if s.network.zenoh_config.is_none() {
        apdl_options::check_endpoint(&s.network.endpoint).context("network.endpoint")?;
    }
    for (p, field) in [(&s.network.zenoh_config, "network.zenoh_config"), (&s.simulation.plant_config, "simulation.plant_config")] {
        if let Some(p) = p {
            anyhow::ensure!(p.is_file(), "{field}: {} is not a file", p.display());
        }
    }
    if let Some(p) = &s.network.journal {
        let folder = p.parent().filter(|f| !f.as_os_str().is_empty()).unwrap_or(Path::new("."));
        anyhow::ensure!(folder.is_dir(), "network.journal: {} is not a folder to write the journal in", folder.display());
        anyhow::ensure!(!p.is_dir(), "network.journal: {} is a folder, not a file", p.display());
    }
    if let Some(p) = &s.network.zenoh_config {
        let config = zenoh::Config::from_file(p).map_err(|e| anyhow::anyhow!("network.zenoh_config: {}: {}", p.display(), apdl_bridge::zenoh_message(&e)))?;
        let user = config.get_json("transport/auth/usrpwd/user").ok().and_then(|j| serde_json::from_str::<String>(&j).ok());
        let own = apdl_site::station_identity(&s.unit);
        if let Some(user) = user.filter(|u| *u != own) {
            let whose = if user.starts_with("station-") { format!("of `{user}`") } else { format!("of the user `{user}`") };
            anyhow::bail!(
                "network.zenoh_config: {} is the identity {whose}, not of this station (`{own}`): a site's stations connect with their own station-UNIT.json5",
                p.display()
            );
        }
    }
    Ok(())
}

/// The station the options describe, for a run without a file.
pub fn from_options(common: &LoopArgs, choice: &ControllerChoice) -> anyhow::Result<StationConfig> {
    let mut s = StationConfig::named(common.unit.as_str());
    s.rate_hz = common.rate;
    s.gains = crate::controller::gains_of(choice)?;
    s.limits.torque_nm = common.torque_limit;
    s.limits.peak_torque_nm = common.peak_torque;
    s.supervision.timeout_periods = common.timeout_periods;
    s.supervision.saturation_aware = !common.paper_surface;
    s.simulation.encoder_counts = common.encoder.then_some(common.encoder_counts);
    Ok(s)
}

/// The bridge's options (of `apdl up` and `apdl bridge`) into the station.
pub fn bridge_options(
    s: &mut StationConfig,
    endpoint: &str,
    zenoh_config: Option<&Path>,
    telemetry_hz: f64,
    position: Option<apdl_core::geodesy::Geodetic>,
    journal: Option<&Path>,
) -> anyhow::Result<()> {
    s.network.endpoint = endpoint.to_owned();
    s.network.zenoh_config = zenoh_config.map(absolute).transpose()?;
    s.network.journal = journal.map(absolute).transpose()?;
    s.network.telemetry_hz = telemetry_hz;
    s.position = position;
    Ok(())
}

/// Writes the effective station file for the children of `apdl up`.
pub fn write(s: &StationConfig, path: &Path) -> anyhow::Result<()> {
    std::fs::write(path, to_text(s)?).with_context(|| format!("writing {}", path.display()))
}

pub fn to_text(s: &StationConfig) -> anyhow::Result<String> {
    let mut unset = Vec::new();
    if s.position.is_none() {
        unset.push("position = { latitude_deg = 53.54, longitude_deg = 9.97, height_m = 12.0 }   # surveyed WGS84, for `target --geo`");
    }
    if s.network.zenoh_config.is_none() {
        unset.push("network.zenoh_config = \"/etc/apdl/site/station-UNIT.json5\"   # a site's station file; replaces network.endpoint");
    }
    if s.network.journal.is_none() {
        unset.push("network.journal = \"/var/lib/apdl/UNIT-journal.jsonl\"   # every command answered, appended as JSON lines");
    }
    if s.simulation.plant_config.is_none() {
        unset.push("simulation.plant_config = \"plant.toml\"   # a full simulated plant instead of Section 5's");
    }
    if s.simulation.encoder_counts.is_none() {
        unset.push("simulation.encoder_counts = 1048576   # the simulated plant publishes encoder angles only");
    }
    let mut text = format!("# The station file of `{}` (apdl up --config FILE): every field, with its value.\n", s.unit);
    let a = s.supervisor(apdl_core::supervisor::Idle::Paper).feasible_accel_rad_s2();
    text += &format!(
        "# The torque can always deliver {:.2} rad/s² in azimuth, {:.2} in pitch (at the top of the inertia range, with the worst\n# gravity and the disturbance): limits.max_accel_rad_s2 and limits.stop_decel_rad_s2 may not exceed them.\n",
        a[0], a[1]
    );
    if !unset.is_empty() {
        text += "# Not set here (write them in their [section] to use them):\n";
        for u in unset {
            text += &format!("#   {u}\n");
        }
    }
    Ok(text + &hex_identities(&toml::to_string(s)?))
}

/// The drives' identities and aliases in hexadecimal, as a scan and the drives' data
/// sheets write them (the TOML writer has only decimal).
fn hex_identities(toml: &str) -> String {
    let mut out = String::with_capacity(toml.len());
    for line in toml.lines() {
        let hex = ["vendor_id", "product_code", "revision", "alias"].iter().find_map(|key| {
            let value: u32 = line.strip_prefix(key)?.strip_prefix(" = ")?.parse().ok()?;
            Some(if *key == "alias" { format!("{key} = {value:#06x}") } else { format!("{key} = {value:#010x}") })
        });
        out += hex.as_deref().unwrap_or(line);
        out.push('\n');
    }
    out
}

impl LoopArgs {
    /// Takes the station's own values from its file.
    pub fn adopt(&mut self, s: &StationConfig) -> anyhow::Result<()> {
        self.unit = apdl_link::Unit::new(&s.unit)?;
        self.rate = s.rate_hz;
        self.torque_limit = s.limits.torque_nm;
        self.peak_torque = s.limits.peak_torque_nm;
        self.timeout_periods = s.supervision.timeout_periods;
        self.paper_surface = !s.supervision.saturation_aware;
        self.encoder = s.simulation.encoder_counts.is_some();
        if let Some(c) = s.simulation.encoder_counts {
            self.encoder_counts = c;
        }
        Ok(())
    }
}

/// Refuses, with the file's field to edit instead, an option that declares the station
/// given together with `--config` (`apdl up`, `plant`, `controller`, `bridge`) or `--spec`.
pub fn refuse_options_beside_file(m: &clap::ArgMatches) -> anyhow::Result<()> {
    let given = |id: &str| m.try_get_one::<PathBuf>(id).ok().flatten().is_some();
    let Some(file) = ["config", "spec"].into_iter().find(|id| given(id)) else {
        return Ok(());
    };
    for id in m.ids() {
        let id = id.as_str();
        if let Some(option) = STATION_OPTIONS.iter().find(|o| o.id == id)
            && m.value_source(id) == Some(clap::parser::ValueSource::CommandLine)
        {
            anyhow::bail!("{} does not go with --{file}: the station file sets it (`{}`)", option.flag(), option.field);
        }
    }
    Ok(())
}
