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
    /// The poll around each due sample's expected arrival, ns (0: sleep only).
    pub telemetry_poll_ns: u64,
    pub limits: JointLimits,
    pub geometry: Geometry,
    /// The station's surveyed WGS84 position (needed for geodetic targets).
    pub station: Option<apdl_core::geodesy::Geodetic>,
    /// Ships from the AIS feed: aim height, the water, silence.
    pub ships: apdl_core::vessel::ShipsConfig,
    /// The command journal's file (JSON lines, appended); None: in memory only.
    pub journal: Option<std::path::PathBuf>,
}

/// A TCP port that something else already listens on.
#[derive(Debug, thiserror::Error)]
#[error("{endpoint}: the port is taken (another station, router or program listens there); give this one another, e.g. --endpoint tcp/127.0.0.1:7450, or stop the other")]
pub struct PortTaken {
    pub endpoint: String,
}

/// Refuses a configuration that listens on a TCP or TLS port already taken, before Zenoh
/// tries (whose error names only its own source file).
pub fn check_listen_ports(config: &zenoh::Config) -> Result<(), PortTaken> {
    use std::net::ToSocketAddrs;
    let endpoints: Vec<String> = config.get_json("listen/endpoints").ok().and_then(|j| serde_json::from_str(&j).ok()).unwrap_or_default();
    for e in endpoints {
        let Some(("tcp" | "tls", address)) = e.split_once('/') else { continue };
        let address = address.split('#').next().unwrap_or(address);
        let Some(a) = address.to_socket_addrs().ok().and_then(|mut a| a.next()) else { continue };
        if std::net::TcpListener::bind(a).is_err_and(|err| err.kind() == std::io::ErrorKind::AddrInUse) {
            return Err(PortTaken { endpoint: e });
        }
    }
    Ok(())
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
