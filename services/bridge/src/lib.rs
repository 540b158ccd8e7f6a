//! The Zenoh bridge: the station's remote face. Queryables take setpoints, gains and modes,
//! check them and forward them to the controller over shared memory; telemetry and status
//! go out as protobuf. Nothing here can delay the hard loop: the bridge only reads the
//! controller's telemetry and writes commands that the controller takes between cycles.

pub mod checks;
pub mod client;
pub mod config;
pub mod run;

pub use config::BridgeConfig;
pub use run::run;

/// A Zenoh error as a person reads it: without the source location Zenoh appends
/// (`... at /root/.cargo/registry/.../tcp.rs:61.`).
pub fn zenoh_message(e: &dyn std::fmt::Display) -> String {
    let text = e.to_string();
    match text.rfind(" at /") {
        Some(i) if text[i..].contains(".rs:") => text[..i].trim_end_matches('.').to_owned(),
        _ => text,
    }
}
