pub mod bench;
pub mod bounds;
pub mod children;
pub mod controller;
pub mod docs;
pub mod handoff;
pub mod hard_loop;
pub mod plant;
pub mod recording;
pub mod remote;
pub mod router;
pub mod simulate;
pub mod site;
pub mod station_file;
pub mod soak;
pub mod tune_search;
pub mod up;
pub mod view;

use std::path::Path;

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
