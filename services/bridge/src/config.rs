//! Bridge configuration and the default Zenoh configuration.

use apdl_core::plant::kinematics::Geometry;
use apdl_core::pointing::JointLimits;
use apdl_link::Unit;

/// Where the bridge listens by default: peer mode, one machine, no router.
pub const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";

/// Largest Zenoh message the bridge reassembles, bytes (Zenoh's default is 1 GiB).
pub const MAX_MESSAGE_BYTES: usize = 64 * 1024;

#[derive(Debug, Clone)]
pub struct BridgeConfig {
    pub unit: Unit,
    pub zenoh: zenoh::Config,
    /// Telemetry publication rate, Hz (at most the loop rate).
    pub telemetry_hz: f64,
    pub limits: JointLimits,
    pub geometry: Geometry,
    /// The station's surveyed WGS84 position (needed for geodetic targets).
    pub station: Option<apdl_core::geodesy::Geodetic>,
}

/// Peer mode listening on `endpoint`, multicast scouting off.
pub fn listening(endpoint: &str) -> zenoh::Result<zenoh::Config> {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", "\"peer\"")?;
    c.insert_json5("listen/endpoints", &format!("[\"{endpoint}\"]"))?;
    c.insert_json5("scouting/multicast/enabled", "false")?;
    Ok(c)
}

/// Peer mode connecting to `endpoint` and listening nowhere, multicast scouting off.
pub fn connecting(endpoint: &str) -> zenoh::Result<zenoh::Config> {
    let mut c = zenoh::Config::default();
    c.insert_json5("mode", "\"peer\"")?;
    c.insert_json5("connect/endpoints", &format!("[\"{endpoint}\"]"))?;
    c.insert_json5("listen/endpoints", "[]")?;
    c.insert_json5("scouting/multicast/enabled", "false")?;
    Ok(c)
}
