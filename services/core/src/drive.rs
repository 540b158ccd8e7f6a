//! What drives the mechanism (`[drive]` in the station file): the simulator, or servo drives
//! on EtherCAT with each axis's identity, units, sign and zero.

use serde::{Deserialize, Serialize};

use crate::config::{ConfigError, ensure};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DriveKind {
    /// The scanner's simulator in the plant process (`[simulation]`).
    #[default]
    Simulator,
    /// CiA 402 servo drives on an EtherCAT segment, cyclic synchronous torque.
    Ethercat,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct DriveConfig {
    pub kind: DriveKind,
    /// The network interface of the EtherCAT segment.
    #[serde(skip_serializing_if = "String::is_empty")]
    pub interface: String,
    /// How long a frame may take to come back, ms.
    pub pdu_timeout_ms: f64,
    /// Azimuth, then pitch.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub axes: Vec<AxisDrive>,
}

/// One axis's drive on the segment.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AxisDrive {
    /// Where the SubDevice is: its position on the segment (0 nearest the MainDevice), or
    /// its station alias (0x0012, from its EEPROM), which survives re-cabling. One of the two.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position: Option<u16>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub alias: Option<u16>,
    /// The identity the SubDevice must report (SII and 0x1018); another device is refused.
    pub vendor_id: u32,
    pub product_code: u32,
    /// Only this revision, where given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub revision: Option<u32>,
    /// Encoder counts per motor revolution.
    pub counts_per_rev: u32,
    /// Motor revolutions per axis revolution.
    #[serde(default = "one")]
    pub gear_ratio: f64,
    /// Rated motor torque (0x6076), N m, where the drive does not report it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rated_torque_nm: Option<f64>,
    /// +1, or -1 where the motor turns against the axis's positive sense.
    #[serde(default = "one")]
    pub direction: f64,
    /// Encoder counts (0x6064) at the mechanism's zero.
    #[serde(default)]
    pub zero_offset_counts: i64,
}

fn one() -> f64 {
    1.0
}

impl Default for AxisDrive {
    fn default() -> Self {
        Self { position: None, alias: None, vendor_id: 0, product_code: 0, revision: None, counts_per_rev: 1 << 20, gear_ratio: 1.0, rated_torque_nm: None, direction: 1.0, zero_offset_counts: 0 }
    }
}

impl DriveConfig {
    pub fn pdu_timeout_s(&self) -> f64 {
        if self.pdu_timeout_ms > 0.0 { self.pdu_timeout_ms * 1e-3 } else { 0.030 }
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.kind == DriveKind::Simulator {
            return Ok(());
        }
        ensure(!self.interface.is_empty(), "drive.interface", "must name the EtherCAT segment's network interface")?;
        ensure(self.pdu_timeout_ms >= 0.0 && self.pdu_timeout_ms <= 1000.0, "drive.pdu_timeout_ms", "must be in [0, 1000] (0: 30 ms)")?;
        ensure(self.axes.len() == 2, "drive.axes", format!("must list 2 axes (azimuth, then pitch), not {}", self.axes.len()))?;
        for (i, a) in self.axes.iter().enumerate() {
            let f = |name: &str| format!("drive.axes[{i}].{name}");
            match (a.position, a.alias) {
                (None, None) => return Err(ConfigError::new(f("position"), "give the drive's position on the segment (0 nearest this machine) or its alias")),
                (Some(_), Some(_)) => return Err(ConfigError::new(f("alias"), "give position or alias, not both")),
                (None, Some(0)) => return Err(ConfigError::new(f("alias"), "must be > 0 (alias 0 is a drive without one)")),
                _ => {}
            }
            ensure(a.counts_per_rev > 0, f("counts_per_rev"), "must be > 0")?;
            ensure(a.gear_ratio.is_finite() && a.gear_ratio > 0.0, f("gear_ratio"), "must be finite and > 0")?;
            ensure(a.direction == 1.0 || a.direction == -1.0, f("direction"), "must be 1 or -1")?;
            if let Some(t) = a.rated_torque_nm {
                ensure(t.is_finite() && t > 0.0, f("rated_torque_nm"), "must be finite and > 0")?;
            }
        }
        let [az, pitch] = [&self.axes[0], &self.axes[1]];
        ensure(az.position.is_none() || az.position != pitch.position, "drive.axes[1].position", "must differ from the azimuth's")?;
        ensure(az.alias.is_none() || az.alias != pitch.alias, "drive.axes[1].alias", "must differ from the azimuth's")?;
        Ok(())
    }
}

/// What a CiA 402 error code (0x603F, CiA 402-2 Table 28 / EN 50325-4) means, in words.
pub fn error_text(code: u16) -> &'static str {
    match code {
        0x0000 => "no error",
        0x2000..=0x23ff => "overcurrent",
        0x3100..=0x31ff => "mains voltage",
        0x3200..=0x32ff => "DC link voltage",
        0x4000..=0x43ff => "overtemperature",
        0x5000..=0x5fff => "device hardware",
        0x6000..=0x6fff => "device software",
        0x7100..=0x71ff => "power stage",
        0x7300..=0x73ff => "sensor (encoder)",
        0x7500..=0x75ff => "communication",
        0x8100..=0x81ff => "fieldbus communication",
        0x8400..=0x84ff => "speed controller",
        0x8500..=0x85ff => "position controller (following error)",
        0x8700..=0x87ff => "sync controller",
        0x8a00..=0x8aff => "position limit",
        0xff00..=0xffff => "manufacturer specific",
        _ => "other",
    }
}

/// The drive faults of a plant state in words (`drive_error_codes`, azimuth then pitch; 0:
/// not in fault), for status and the log: "pitch drive fault 0x2310 (overcurrent)".
pub fn fault_text(codes: [u16; 2]) -> String {
    let texts: Vec<String> = ["azimuth", "pitch"]
        .iter()
        .zip(codes)
        .filter(|(_, c)| *c != 0)
        .map(|(axis, c)| format!("{axis} drive fault {c:#06x} ({})", error_text(c)))
        .collect();
    texts.join("; ")
}
