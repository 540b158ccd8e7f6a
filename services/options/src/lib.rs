//! How a person writes values on the command line and in files: angles with their unit,
//! per-axis pairs, positions, Zenoh endpoints, TOML files, and where a station's bridge is.
//! Shared by every command crate; parsing only, no behaviour.

use std::path::{Path, PathBuf};

use apdl_bridge::{client::Client, config as zconfig};
use apdl_core::config::{GAIN_PARAMS, GainParam, Gains, SlotKind};
use apdl_core::geodesy::Geodetic;
use apdl_core::supervisor::Mode;

use anyhow::Context;
use serde::de::DeserializeOwned;

/// Reads a TOML file into `T`, with the file name in every error.
pub fn read_toml<T: DeserializeOwned>(path: &Path) -> anyhow::Result<T> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    toml::from_str(&text).with_context(|| format!("parsing {}", path.display()))
}

/// Parses "8,8" or "8" (both axes) into a per-axis pair.
pub fn parse_pair(s: &str) -> Result<[f64; 2], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    let num = |p: &str| p.parse::<f64>().map_err(|e| format!("`{p}` is not a number: {e}"));
    match parts.as_slice() {
        [a] => {
            let v = num(a)?;
            Ok([v, v])
        }
        [a, b] => Ok([num(a)?, num(b)?]),
        _ => Err(format!("expected one value or two separated by a comma (azimuth,pitch), got `{s}`")),
    }
}

/// An angle as a person types it, with its unit: `10deg`, `10°`, `0.17rad`. Radians.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Angle(pub f64);

/// Parses an [`Angle`]; a bare number is refused, since a degree and a radian differ 57-fold.
pub fn parse_angle(s: &str) -> Result<Angle, String> {
    let t = s.trim();
    let split = t.find(|c: char| !(c.is_ascii_digit() || matches!(c, '.' | '-' | '+' | 'e' | 'E'))).unwrap_or(t.len());
    // `1e-3rad`: the exponent's `e` belongs to the number, a unit never starts with it.
    let (number, unit) = t.split_at(split);
    let to_rad = match unit.trim().to_ascii_lowercase().as_str() {
        "deg" | "°" => std::f64::consts::PI / 180.0,
        "rad" => 1.0,
        "mrad" => 1e-3,
        "" => return Err(format!("`{s}` has no unit: write it with one, e.g. {t}deg or {t}rad")),
        other => return Err(format!("`{s}`: `{other}` is not a unit of angle; write deg (or °), rad or mrad, e.g. 10deg")),
    };
    let v: f64 = number.parse().map_err(|_| format!("`{s}`: `{number}` is not a number"))?;
    if !v.is_finite() {
        return Err(format!("`{s}` is not a finite angle"));
    }
    Ok(Angle(v * to_rad))
}

/// A distance with its unit, `20km`, `500m` or `5nm` (nautical miles). Metres.
pub fn parse_distance(s: &str) -> Result<f64, String> {
    let t = s.trim();
    let split = t.find(|c: char| !(c.is_ascii_digit() || matches!(c, '.' | '+' | 'e' | 'E'))).unwrap_or(t.len());
    let (number, unit) = t.split_at(split);
    let to_m = match unit.trim().to_ascii_lowercase().as_str() {
        "m" => 1.0,
        "km" => 1000.0,
        "nm" | "nmi" => 1852.0,
        "" => return Err(format!("`{s}` has no unit: write it with one, e.g. {t}km or {t}m")),
        other => return Err(format!("`{s}`: `{other}` is not a unit of distance; write m, km or nm (nautical miles), e.g. 20km")),
    };
    let v: f64 = number.parse().map_err(|_| format!("`{s}`: `{number}` is not a number"))?;
    if !(v.is_finite() && v > 0.0) {
        return Err(format!("`{s}` must be a distance > 0"));
    }
    Ok(v * to_m)
}

/// Checks that `s` is a Zenoh endpoint such as `tcp/127.0.0.1:7447`, before Zenoh does.
pub fn check_endpoint(s: &str) -> anyhow::Result<()> {
    let ok = s.split_once('/').is_some_and(|(proto, addr)| {
        !proto.is_empty() && addr.rsplit_once(':').is_some_and(|(host, port)| !host.is_empty() && port.parse::<u16>().is_ok_and(|p| p > 0))
    });
    let port = s.rsplit_once(':').map(|(_, p)| p);
    if let Some(p) = port.and_then(|p| p.parse::<u64>().ok()).filter(|p| *p == 0 || *p > 65535) {
        anyhow::bail!("`{s}`: port {p} is out of range (1 to 65535)");
    }
    anyhow::ensure!(ok, "`{s}` is not a Zenoh endpoint: write <protocol>/<host>:<port>, e.g. tcp/127.0.0.1:7447");
    Ok(())
}

/// A mode as typed: the core's own names (`run`, `hold`, `estop`), listed in `--help`.
pub fn mode_parser() -> impl clap::builder::TypedValueParser<Value = Mode> {
    use clap::builder::TypedValueParser;
    clap::builder::PossibleValuesParser::new(Mode::ALL.map(Mode::name)).map(|s| Mode::from_name(&s).expect("one of the possible values"))
}

/// A surveyed position `LAT,LON,HEIGHT` (deg, deg, m, WGS84).
pub fn parse_position(s: &str) -> Result<Geodetic, String> {
    let v: Vec<f64> = s.split(',').map(|p| p.trim().parse::<f64>().map_err(|e| format!("`{p}` is not a number: {e}"))).collect::<Result<_, _>>()?;
    let [lat, lon, h] = v[..] else { return Err(format!("expected LAT,LON,HEIGHT (deg, deg, m), got `{s}`")) };
    let g = Geodetic { latitude_deg: lat, longitude_deg: lon, height_m: h };
    g.validate("station-position").map_err(|e| e.to_string())?;
    Ok(g)
}

/// Where the station's bridge is: clients connect there, the bridge listens there.
#[derive(Debug, Clone, clap::Args)]
pub struct Remote {
    /// The station's name (as given to `apdl up --unit`).
    #[arg(long, default_value = "apdl-1")]
    pub unit: String,
    /// The bridge's endpoint (default: the peer listener of `apdl up`).
    #[arg(long, default_value = zconfig::DEFAULT_ENDPOINT)]
    pub endpoint: String,
    /// A Zenoh configuration file (JSON5) instead of `--endpoint`.
    #[arg(long)]
    pub zenoh_config: Option<PathBuf>,
}

/// The Zenoh configuration from a file, or else the default one for `endpoint`.
pub fn zenoh_config(file: &Option<PathBuf>, endpoint: &str, listen: bool) -> anyhow::Result<zenoh::Config> {
    let message = |e: zenoh::Error| anyhow::anyhow!("{}", apdl_bridge::zenoh_message(&e));
    match file {
        Some(p) => zenoh::Config::from_file(p).map_err(|e| anyhow::anyhow!("{}: {}", p.display(), apdl_bridge::zenoh_message(&e))),
        None => {
            check_endpoint(endpoint)?;
            if listen { zconfig::listening(endpoint).map_err(message) } else { zconfig::connecting(endpoint).map_err(message) }
        }
    }
}

impl Remote {
    pub fn client(&self) -> anyhow::Result<Client> {
        let config = zenoh_config(&self.zenoh_config, &self.endpoint, false)?;
        if config.get_json("mode").is_ok_and(|m| m.contains("router")) {
            let file = self.zenoh_config.as_ref().map(|p| p.display().to_string()).unwrap_or_default();
            anyhow::bail!("{file} is a router's configuration; a client takes a user's (a site's operator.json5 or observer.json5)");
        }
        Ok(Client::open(config, &self.unit)?)
    }
}

/// The gain flags, one per declared gain ([`GAIN_PARAMS`]): made from the schema, never
/// written by hand, each with its description, unit and rule in `--help`. A pair takes
/// one value (both axes) or `azimuth,pitch`; an exponent an odd integer; a switch
/// nothing (on) or `true`/`false`.
#[derive(Debug, Clone, Default)]
pub struct GainFlags {
    /// The flags given, in declaration order: (gain, its numbers).
    pub given: Vec<(&'static str, Vec<f64>)>,
}

impl GainFlags {
    pub fn flag(name: &str) -> String {
        format!("--{}", name.replace('_', "-"))
    }

    /// Sets every given gain in `gains`, through the schema: a gain its controller lacks
    /// is refused, naming the flags it has.
    pub fn apply(&self, gains: &mut Gains) -> anyhow::Result<()> {
        let own = gains.field_names();
        for (name, values) in &self.given {
            if !own.contains(name) {
                let flags: Vec<String> = own.iter().map(|n| Self::flag(n)).collect();
                anyhow::bail!("{}: {} has no such gain; its flags are {}", Self::flag(name), gains.kind(), flags.join(", "));
            }
            gains.set_field(name, values).map_err(|e| anyhow::anyhow!("{}: {}", Self::flag(name), e.rule))?;
        }
        Ok(())
    }
}

fn gain_arg(p: &'static GainParam) -> clap::Arg {
    let unit = if p.unit.is_empty() { String::new() } else { format!("; {}", p.unit) };
    let live = if p.live { "" } else { " Not taken by a running station unless it allows it." };
    let arg = clap::Arg::new(p.name).long(p.name.replace('_', "-")).help(format!("{} ({}{unit}).{live}", p.description, p.rule));
    match p.kind {
        SlotKind::Pair => arg.value_name("AZ,PITCH").value_parser(clap::builder::ValueParser::new(parse_pair)),
        SlotKind::Scalar => arg.value_name("X").value_parser(clap::value_parser!(f64)),
        SlotKind::Odd => arg.value_name("ODD").value_parser(clap::value_parser!(u32)),
        SlotKind::Flag => arg.value_name("BOOL").value_parser(clap::value_parser!(bool)).num_args(0..=1).default_missing_value("true"),
    }
}

impl clap::Args for GainFlags {
    fn augment_args(cmd: clap::Command) -> clap::Command {
        GAIN_PARAMS.iter().fold(cmd.next_help_heading("Gains (a pair: one value for both axes, or azimuth,pitch)"), |cmd, p| cmd.arg(gain_arg(p)))
    }
    fn augment_args_for_update(cmd: clap::Command) -> clap::Command {
        Self::augment_args(cmd)
    }
}

impl clap::FromArgMatches for GainFlags {
    fn from_arg_matches(m: &clap::ArgMatches) -> Result<Self, clap::Error> {
        let mut given = Vec::new();
        for p in GAIN_PARAMS {
            let values = match p.kind {
                SlotKind::Pair => m.get_one::<[f64; 2]>(p.name).map(|v| v.to_vec()),
                SlotKind::Scalar => m.get_one::<f64>(p.name).map(|v| vec![*v]),
                SlotKind::Odd => m.get_one::<u32>(p.name).map(|v| vec![f64::from(*v)]),
                SlotKind::Flag => m.get_one::<bool>(p.name).map(|v| vec![f64::from(u8::from(*v))]),
            };
            given.extend(values.map(|v| (p.name, v)));
        }
        Ok(Self { given })
    }
    fn update_from_arg_matches(&mut self, m: &clap::ArgMatches) -> Result<(), clap::Error> {
        *self = Self::from_arg_matches(m)?;
        Ok(())
    }
}
