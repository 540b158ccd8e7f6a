//! Zenoh key expressions, all under `apdl/<unit>/`.

/// Every key of every station.
pub const EVERYTHING: &str = "apdl/**";

/// Every command key of `unit` (`*`: of every station): setpoint, gains and mode.
pub fn commands(unit: &str) -> String {
    format!("apdl/{unit}/cmd/**")
}

pub fn setpoint(unit: &str) -> String {
    format!("apdl/{unit}/cmd/setpoint")
}
pub fn gains(unit: &str) -> String {
    format!("apdl/{unit}/cmd/gains")
}
pub fn mode(unit: &str) -> String {
    format!("apdl/{unit}/cmd/mode")
}
pub fn telemetry(unit: &str) -> String {
    format!("apdl/{unit}/telemetry")
}
pub fn status(unit: &str) -> String {
    format!("apdl/{unit}/status")
}
pub fn alive(unit: &str) -> String {
    format!("apdl/{unit}/alive")
}
pub fn journal(unit: &str) -> String {
    format!("apdl/{unit}/journal")
}

/// Where the router says who holds `unit`'s identity, when more than one session does.
pub fn identity(unit: &str) -> String {
    format!("apdl/{unit}/identity")
}

pub fn ships(unit: &str) -> String {
    format!("apdl/{unit}/ships")
}

/// The site's AIS node: every key it publishes, and one vessel's (`*`: every vessel's).
pub const AIS: &str = "apdl/ais/**";
pub fn vessel(mmsi: &str) -> String {
    format!("apdl/ais/vessels/{mmsi}")
}
/// The name no station may take: `apdl/ais/` is the AIS node's.
pub const RESERVED_UNIT: &str = "ais";

/// The MMSI of a vessel's key.
pub fn mmsi_of(key: &str) -> Option<u32> {
    key.strip_prefix("apdl/ais/vessels/")?.parse().ok()
}

/// The unit of a key under `apdl/<unit>/`.
pub fn unit_of(key: &str) -> Option<&str> {
    key.strip_prefix("apdl/")?.split('/').next()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_commands_are_under_their_units_command_keys() {
        let under = commands("u").trim_end_matches("**").to_owned();
        for key in [setpoint("u"), gains("u"), mode("u")] {
            assert!(key.starts_with(&under), "{key}");
            assert_eq!(unit_of(&key), Some("u"));
        }
        assert!(EVERYTHING.starts_with("apdl/") && telemetry("*").starts_with("apdl/"));
        assert_eq!(mmsi_of(&vessel("211234560")), Some(211234560));
        assert_eq!(unit_of(&vessel("1")), Some(RESERVED_UNIT));
        assert!(vessel("1").starts_with(AIS.trim_end_matches("**")));
    }
}
