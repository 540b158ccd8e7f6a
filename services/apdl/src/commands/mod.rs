pub mod bench;
pub mod bounds;
pub mod children;
pub mod controller;
pub mod hard_loop;
pub mod plant;
pub mod recording;
pub mod remote;
pub mod simulate;
pub mod tune_search;
pub mod up;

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
