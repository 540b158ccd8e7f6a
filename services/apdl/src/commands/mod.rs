pub mod bench;
pub mod bounds;
pub mod children;
pub mod controller;
pub mod docs;
pub mod hard_loop;
pub mod plant;
pub mod recording;
pub mod remote;
pub mod simulate;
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
    let (number, to_rad) = if let Some(n) = t.strip_suffix("deg").or_else(|| t.strip_suffix('°')) {
        (n, std::f64::consts::PI / 180.0)
    } else if let Some(n) = t.strip_suffix("rad") {
        (n, 1.0)
    } else {
        return Err(format!("`{s}` has no unit: write it with one, e.g. {t}deg or {t}rad"));
    };
    let v: f64 = number.trim().parse().map_err(|e| format!("`{s}`: `{}` is not a number: {e}", number.trim()))?;
    Ok(Angle(v * to_rad))
}
