//! Zenoh key expressions, all under `apdl/<unit>/`.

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

/// The unit of a key under `apdl/<unit>/`.
pub fn unit_of(key: &str) -> Option<&str> {
    key.strip_prefix("apdl/")?.split('/').next()
}
