//! One station, declared in one file (`apdl up --config station.toml`): its name and
//! rate, its controller and gains, what its mechanism can do (torque, travel, motion),
//! its geometry and surveyed position, and how it reaches the site. Every process of the
//! station reads the same file; what it holds replaces what was hard-coded.

use serde::{Deserialize, Serialize};

use crate::config::{ConfigError, ControllerOptions, Gains, SCANNER_TORQUE_LIMIT_NM, ensure};
use crate::geodesy::Geodetic;
use crate::plant::kinematics::Geometry;
use crate::plant::{ActuatorConfig, EncoderConfig, FrictionConfig, PlantConfig, RigidBodyModel};
use crate::pointing::JointLimits;
use crate::reference::MotionLimits;
use crate::supervisor::{Idle, SupervisorConfig};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StationConfig {
    /// The station's name; its shared memory and its Zenoh keys live under it.
    pub unit: String,
    /// Control rate, Hz.
    #[serde(default = "default_rate")]
    pub rate_hz: f64,
    /// The gain set the controller starts with (`controller = "rnfttsm"`, ...).
    #[serde(default = "default_gains")]
    pub gains: Gains,
    #[serde(default)]
    pub limits: Limits,
    #[serde(default)]
    pub geometry: Geometry,
    /// The surveyed WGS84 position, for ships given by their AIS position.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position: Option<Geodetic>,
    /// Ships followed from the AIS feed: where to aim on them, the water, their silence.
    #[serde(default)]
    pub ships: crate::vessel::ShipsConfig,
    /// The drive between the controller's torque and the mechanism, as the controller knows
    /// it (and as the simulated plant applies it).
    #[serde(default)]
    pub actuator: ActuatorConfig,
    /// How the controller estimates rates from encoder angles (default: the observer at
    /// its default bandwidth; a noisier encoder wants a narrower one).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub differentiator: Option<crate::estimate::DifferentiatorConfig>,
    /// The mechanism's inertia identified from its moves and used by the laws (default on;
    /// `[inertia_identification] enabled = false` keeps the model's).
    #[serde(default)]
    pub inertia_identification: crate::identify::IdentificationConfig,
    #[serde(default)]
    pub supervision: Supervision,
    #[serde(default)]
    pub network: Network,
    /// The simulated plant (`apdl plant`); a real station's drive ignores it.
    #[serde(default)]
    pub simulation: Simulation,
    /// What moves the mechanism: the simulator, or servo drives on EtherCAT.
    #[serde(default, skip_serializing_if = "is_simulator")]
    pub drive: crate::drive::DriveConfig,
}

fn is_simulator(d: &crate::drive::DriveConfig) -> bool {
    *d == crate::drive::DriveConfig::default()
}

/// What the mechanism can and may do.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Limits {
    /// The actuators' torque, N m per axis: the controller commands no more, the drive applies no more.
    pub torque_nm: [f64; 2],
    /// The drives' peak torque, N m per axis: what the mechanism is built for; `torque_nm`
    /// may not exceed it.
    pub peak_torque_nm: [f64; 2],
    /// Where the reference may go, rad, and the nearest target, m.
    pub azimuth_rad: [f64; 2],
    pub pitch_rad: [f64; 2],
    pub min_range_m: f64,
    /// Measured angles beyond the travel by more than this stop the station, rad.
    pub soft_margin_rad: f64,
    /// Transitions to a new setpoint, per axis.
    pub max_rate_rad_s: [f64; 2],
    pub max_accel_rad_s2: [f64; 2],
    /// How fast the acceleration of a move may change, rad/s³ per axis (a stop's, 5x).
    pub max_jerk_rad_s3: [f64; 2],
    /// Deceleration of a controlled stop, rad/s² per axis.
    pub stop_decel_rad_s2: [f64; 2],
}

impl Default for Limits {
    fn default() -> Self {
        let (j, m) = (JointLimits::default(), MotionLimits::default());
        let s = SupervisorConfig::new(1e-3, ControllerOptions::default(), RigidBodyModel::paper(), Idle::Paper);
        Self {
            torque_nm: SCANNER_TORQUE_LIMIT_NM,
            peak_torque_nm: SCANNER_TORQUE_LIMIT_NM,
            azimuth_rad: j.azimuth_rad,
            pitch_rad: j.pitch_rad,
            min_range_m: j.min_range_m,
            soft_margin_rad: s.soft_margin_rad,
            max_rate_rad_s: m.max_rate_rad_s,
            max_accel_rad_s2: m.max_accel_rad_s2,
            max_jerk_rad_s3: m.max_jerk_rad_s3,
            stop_decel_rad_s2: s.stop_decel_rad_s2,
        }
    }
}

/// How the station watches itself.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Supervision {
    /// Periods of silence before the drive holds the mechanism itself (controller silent)
    /// or the controller reports stale state (plant silent).
    pub timeout_periods: u64,
    /// Seconds the torque may sit on its limit while the error grows before `diverging`.
    pub divergence_s: f64,
    /// An error beyond this is divergence at once, rad.
    pub max_error_rad: f64,
    /// True over model inertia, [lo, hi], for which every gain set must keep the sampled
    /// loop stable with the actuator's delay and lag (checked at start and on every change).
    pub inertia_ratio_range: [f64; 2],
    /// Let the paper's law as printed (`literal = true`) run on this station.
    pub allow_literal_law: bool,
    /// The law's surface brakes within the torque limit (README, Control); false: the
    /// paper's surface (4.1), to reproduce its study.
    pub saturation_aware: bool,
    /// Seconds the drive holds the mechanism at rest by its quick stop, with no controller,
    /// before it engages the holding brake and disables itself (a brief timeout never
    /// cycles the brake).
    pub brake_after_s: f64,
    /// `apdl up` restarts a child that made no progress for this long, s.
    pub hang_after_s: f64,
}

impl Default for Supervision {
    fn default() -> Self {
        Self {
            timeout_periods: 5,
            divergence_s: 0.2,
            max_error_rad: std::f64::consts::PI,
            inertia_ratio_range: crate::supervisor::envelope::DEFAULT_INERTIA_RATIO_RANGE,
            allow_literal_law: false,
            saturation_aware: true,
            brake_after_s: 2.0,
            hang_after_s: 2.0,
        }
    }
}

/// The bridge's poll around each due telemetry sample, µs ([`Network::telemetry_poll_us`]).
pub const DEFAULT_TELEMETRY_POLL_US: u64 = 200;

/// How the bridge reaches clients.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Network {
    /// A Zenoh configuration (JSON5), e.g. a site's `station-UNIT.json5`; without it the
    /// bridge listens on `endpoint` as a peer.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub zenoh_config: Option<std::path::PathBuf>,
    pub endpoint: String,
    /// Telemetry publication rate, Hz (at most the control rate).
    pub telemetry_hz: f64,
    /// How long the bridge polls, µs, around each due sample's expected arrival instead of
    /// sleeping until the controller wakes it (0: it only sleeps). At most a quarter of
    /// the telemetry period is polled.
    pub telemetry_poll_us: u64,
    /// The command journal's file (JSON lines, appended); without it the bridge keeps the
    /// newest commands in memory only.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub journal: Option<std::path::PathBuf>,
}

impl Default for Network {
    fn default() -> Self {
        Self { zenoh_config: None, endpoint: "tcp/127.0.0.1:7447".into(), telemetry_hz: 100.0, telemetry_poll_us: DEFAULT_TELEMETRY_POLL_US, journal: None }
    }
}

/// The simulated plant.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Simulation {
    /// A full plant description (TOML: model error, disturbance, encoder), instead of
    /// Section 5's plant with this file's torque limits.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plant_config: Option<std::path::PathBuf>,
    /// Publish encoder angles only, at this many counts per revolution.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub encoder_counts: Option<u64>,
    /// Gaussian noise of the encoder, RMS counts.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub encoder_noise_counts: Option<f64>,
    /// True over model inertia of the simulated mechanism (default 1.2, Section 5).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub inertia_ratio: Option<f64>,
    /// Joint friction of the simulated mechanism.
    #[serde(skip_serializing_if = "FrictionConfig::is_none")]
    pub friction: FrictionConfig,
}

impl Simulation {
    /// The simulated plant of a station: Section 5's with the station's torque limits,
    /// end stops, drive, encoder, inertia and friction.
    pub fn plant(&self, station: &StationConfig) -> PlantConfig {
        PlantConfig {
            torque_limit_nm: Some(station.limits.torque_nm),
            encoder: self.encoder_counts.map(|counts_per_rev| EncoderConfig {
                counts_per_rev,
                noise_counts_rms: self.encoder_noise_counts.unwrap_or(0.0),
                ..EncoderConfig::default()
            }),
            end_stops_rad: Some(station.end_stops_rad()),
            actuator: station.actuator,
            friction: self.friction,
            inertia_ratio: self.inertia_ratio,
            ..PlantConfig::paper()
        }
    }
}

const AXIS_NAMES: [&str; 2] = ["azimuth", "pitch"];
/// Longest watchdog a station may set, s.
const MAX_TIMEOUT_S: f64 = 0.1;
/// Longest divergence window, s.
const MAX_DIVERGENCE_S: f64 = 1.0;

fn default_rate() -> f64 {
    1000.0
}

fn default_gains() -> Gains {
    crate::config::ControllerKind::Rnfttsm.paper_gains()
}

fn axes(v: [f64; 2], field: &'static str, ok: impl Fn(f64) -> bool, rule: &'static str) -> Result<(), ConfigError> {
    for (i, x) in v.into_iter().enumerate() {
        if !(x.is_finite() && ok(x)) {
            return Err(ConfigError::at(field, i, rule));
        }
    }
    Ok(())
}

impl StationConfig {
    /// A station of this name with every default.
    pub fn named(unit: &str) -> Self {
        Self {
            unit: unit.to_owned(),
            rate_hz: default_rate(),
            gains: default_gains(),
            limits: Limits::default(),
            geometry: Geometry::default(),
            position: None,
            ships: crate::vessel::ShipsConfig::default(),
            actuator: ActuatorConfig::default(),
            differentiator: None,
            inertia_identification: crate::identify::IdentificationConfig::default(),
            supervision: Supervision::default(),
            network: Network::default(),
            simulation: Simulation::default(),
            drive: crate::drive::DriveConfig::default(),
        }
    }

    /// Every rule, naming the field as the file spells it.
    pub fn validate(&self) -> Result<(), ConfigError> {
        ensure(!self.unit.is_empty(), "unit", "must not be empty")?;
        self.ships.validate()?;
        self.drive.validate()?;
        ensure(
            self.drive.kind != crate::drive::DriveKind::Ethercat || self.actuator.delay_periods >= 1,
            "actuator.delay_periods",
            "must be at least 1 with EtherCAT drives: the torque written in cycle k acts in cycle k+1, and the controller must know it",
        )?;
        ensure(self.rate_hz.is_finite() && self.rate_hz > 0.0 && self.rate_hz <= 100_000.0, "rate_hz", "must be in (0, 100000]")?;
        self.gains.check().map_err(|e| ConfigError { field: format!("gains.{}", e.field).into(), ..e })?;
        let l = &self.limits;
        axes(l.torque_nm, "limits.torque_nm", |v| v > 0.0, "must be finite and > 0")?;
        axes(l.peak_torque_nm, "limits.peak_torque_nm", |v| v > 0.0, "must be finite and > 0")?;
        for i in 0..2 {
            ensure(
                l.torque_nm[i] <= l.peak_torque_nm[i],
                format!("limits.torque_nm[{i}]"),
                format!(
                    "{} N m is beyond the {} drive's peak torque of {} N m (limits.peak_torque_nm)",
                    l.torque_nm[i], AXIS_NAMES[i], l.peak_torque_nm[i]
                ),
            )?;
        }
        ensure(l.azimuth_rad[0] < l.azimuth_rad[1], "limits.azimuth_rad", "the lower limit must be below the upper")?;
        ensure(l.pitch_rad[0] < l.pitch_rad[1], "limits.pitch_rad", "the lower limit must be below the upper")?;
        axes(l.azimuth_rad, "limits.azimuth_rad", |v| v.abs() <= 2.0 * std::f64::consts::PI, "must be within one turn either way")?;
        axes(l.pitch_rad, "limits.pitch_rad", |v| v.abs() <= 2.0 * std::f64::consts::PI, "must be within one turn either way")?;
        ensure(l.min_range_m.is_finite() && l.min_range_m >= 0.0, "limits.min_range_m", "must be finite and >= 0")?;
        ensure(l.soft_margin_rad.is_finite() && l.soft_margin_rad >= 0.0, "limits.soft_margin_rad", "must be finite and >= 0")?;
        axes(l.max_rate_rad_s, "limits.max_rate_rad_s", |v| v > 0.0, "must be finite and > 0")?;
        axes(l.max_accel_rad_s2, "limits.max_accel_rad_s2", |v| v > 0.0, "must be finite and > 0")?;
        axes(l.max_jerk_rad_s3, "limits.max_jerk_rad_s3", |v| v > 0.0, "must be finite and > 0")?;
        axes(l.stop_decel_rad_s2, "limits.stop_decel_rad_s2", |v| v > 0.0, "must be finite and > 0")?;
        let g = &self.geometry;
        for (v, f) in [(g.l1_m, "geometry.l1_m"), (g.l2_m, "geometry.l2_m"), (g.l3_m, "geometry.l3_m")] {
            ensure(v.is_finite() && v.abs() <= 10.0, f, "must be finite and within 10 m")?;
        }
        if let Some(p) = &self.position {
            p.validate("position")?;
        }
        let s = &self.supervision;
        // Longer than these switch the protections off in all but name.
        let most_periods = ((MAX_TIMEOUT_S * self.rate_hz).round() as u64).max(1);
        ensure(
            (1..=most_periods).contains(&s.timeout_periods),
            "supervision.timeout_periods",
            format!("must be in 1..={most_periods} ({MAX_TIMEOUT_S} s at rate_hz): a silent controller must have the drive hold the mechanism within {MAX_TIMEOUT_S} s"),
        )?;
        ensure(
            s.divergence_s.is_finite() && s.divergence_s >= 1.0 / self.rate_hz && s.divergence_s <= MAX_DIVERGENCE_S,
            "supervision.divergence_s",
            format!("must be from one period to {MAX_DIVERGENCE_S} s"),
        )?;
        ensure(
            s.max_error_rad.is_finite() && s.max_error_rad > 0.0 && s.max_error_rad <= std::f64::consts::PI,
            "supervision.max_error_rad",
            "must be in (0, pi] rad",
        )?;
        ensure(
            s.brake_after_s.is_finite() && (0.0..=3600.0).contains(&s.brake_after_s),
            "supervision.brake_after_s",
            "must be in [0, 3600] s",
        )?;
        ensure(
            s.hang_after_s.is_finite() && (0.1..=60.0).contains(&s.hang_after_s),
            "supervision.hang_after_s",
            "must be in [0.1, 60] s",
        )?;
        let [lo, hi] = s.inertia_ratio_range;
        ensure(
            lo.is_finite() && hi.is_finite() && 0.1 <= lo && lo <= hi && hi <= 10.0,
            "supervision.inertia_ratio_range",
            "must be [lo, hi] with 0.1 <= lo <= hi <= 10",
        )?;
        self.actuator.validate("actuator")?;
        if let Some(d) = &self.differentiator {
            d.validate()?;
        }
        self.inertia_identification.validate()?;
        let n = &self.network;
        ensure(
            n.telemetry_hz.is_finite() && n.telemetry_hz > 0.0 && n.telemetry_hz <= self.rate_hz,
            "network.telemetry_hz",
            "must be > 0 and at most rate_hz",
        )?;
        ensure(n.telemetry_poll_us <= 10_000, "network.telemetry_poll_us", "must be at most 10000 µs")?;
        if let Some(c) = self.simulation.encoder_counts {
            ensure((16..=1 << 32).contains(&c), "simulation.encoder_counts", "must be in 16..=2^32")?;
        }
        if let Some(n) = self.simulation.encoder_noise_counts {
            ensure(n.is_finite() && (0.0..=1e3).contains(&n), "simulation.encoder_noise_counts", "must be in [0, 1000]")?;
        }
        if let Some(r) = self.simulation.inertia_ratio {
            ensure(r.is_finite() && (0.1..=10.0).contains(&r), "simulation.inertia_ratio", "must be in [0.1, 10]")?;
        }
        self.simulation.friction.validate("simulation.friction")?;
        self.check_feasible()?;
        // The gains it starts with meet the envelope live changes must meet.
        crate::supervisor::envelope::check(&self.gains, &self.supervisor(Idle::Paper).loop_context())
            .map_err(|e| ConfigError::new("gains", e.to_string()))?;
        Ok(())
    }

    /// Motion and stops within what the torque can always deliver, and stops no gentler
    /// than moves.
    fn check_feasible(&self) -> Result<(), ConfigError> {
        let l = &self.limits;
        let sup = self.supervisor(Idle::Paper);
        let feasible = sup.feasible_accel_rad_s2();
        for i in 0..2 {
            for (field, v) in [("max_accel_rad_s2", l.max_accel_rad_s2[i]), ("stop_decel_rad_s2", l.stop_decel_rad_s2[i])] {
                if v > feasible[i] * (1.0 + 1e-9) {
                    let what = if feasible[i] == 0.0 {
                        format!("nothing is left for the {} axis", AXIS_NAMES[i])
                    } else {
                        format!("the {} axis can always command {:.2} rad/s²", AXIS_NAMES[i], feasible[i])
                    };
                    let why = format!(
                        "{v} rad/s² is more than the torque allows: {what} ({:.0} % of limits.torque_nm, {} N m, less the worst gravity, the Coriolis torque at limits.max_rate_rad_s, the disturbance bound of {:.1} N m and the other axis' coupling, on {}x the model's inertia, the top of supervision.inertia_ratio_range)",
                        100.0 * crate::supervisor::feasible::PLANNED_TORQUE_SHARE,
                        l.torque_nm[i],
                        sup.disturbance_bound_nm[i],
                        sup.inertia_ratio_range[1],
                    );
                    return Err(ConfigError::new(format!("limits.{field}[{i}]"), why));
                }
            }
            ensure(
                l.stop_decel_rad_s2[i] >= l.max_accel_rad_s2[i],
                format!("limits.stop_decel_rad_s2[{i}]"),
                format!("must be at least limits.max_accel_rad_s2[{i}] ({} rad/s²): a stop brakes no gentler than a move", l.max_accel_rad_s2[i]),
            )?;
        }
        Ok(())
    }

    /// The simulated mechanism's end stops: 0.15 rad beyond the travel on each side
    /// (as [`crate::plant::SCANNER_END_STOPS_RAD`] is beyond the default travel).
    pub fn end_stops_rad(&self) -> [[f64; 2]; 2] {
        const BEYOND: f64 = 0.15;
        let (a, p) = (self.limits.azimuth_rad, self.limits.pitch_rad);
        [[a[0] - BEYOND, a[1] + BEYOND], [p[0] - BEYOND, p[1] + BEYOND]]
    }

    pub fn joint_limits(&self) -> JointLimits {
        JointLimits { azimuth_rad: self.limits.azimuth_rad, pitch_rad: self.limits.pitch_rad, min_range_m: self.limits.min_range_m }
    }

    /// The supervisor of this station, starting as `idle`.
    pub fn supervisor(&self, idle: Idle) -> SupervisorConfig {
        let period = 1.0 / self.rate_hz;
        let mut options = ControllerOptions {
            torque_limit_nm: self.limits.torque_nm,
            actuator: self.actuator,
            saturation_aware: self.supervision.saturation_aware,
            inertia_identification: self.inertia_identification,
            ..ControllerOptions::default()
        };
        if let Some(d) = self.differentiator {
            options.differentiator = d;
        }
        let mut s = SupervisorConfig::new(period, options, RigidBodyModel::paper(), idle);
        s.limits = self.joint_limits();
        s.soft_margin_rad = self.limits.soft_margin_rad;
        s.motion = MotionLimits {
            max_rate_rad_s: self.limits.max_rate_rad_s,
            max_accel_rad_s2: self.limits.max_accel_rad_s2,
            max_jerk_rad_s3: self.limits.max_jerk_rad_s3,
        };
        s.stop_decel_rad_s2 = self.limits.stop_decel_rad_s2;
        s.geometry = self.geometry;
        s.stale_periods = self.supervision.timeout_periods;
        s.divergence_periods = (self.supervision.divergence_s / period).round().max(1.0) as u64;
        s.max_error_rad = self.supervision.max_error_rad;
        s.inertia_ratio_range = self.supervision.inertia_ratio_range;
        s.allow_literal_law = self.supervision.allow_literal_law;
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_round_trip_through_toml() {
        let s = StationConfig::named("apdl-1");
        s.validate().unwrap();
        let text = toml::to_string(&s).unwrap();
        assert_eq!(toml::from_str::<StationConfig>(&text).unwrap(), s);
        // The defaults are the supervisor's own.
        let sup = s.supervisor(Idle::Paper);
        let reference = SupervisorConfig::new(1e-3, ControllerOptions::default(), RigidBodyModel::paper(), Idle::Paper);
        assert_eq!(sup.limits, reference.limits);
        assert_eq!(sup.divergence_periods, reference.divergence_periods);
        assert_eq!(sup.stop_decel_rad_s2, reference.stop_decel_rad_s2);
        assert_eq!(s.end_stops_rad(), crate::plant::SCANNER_END_STOPS_RAD);
    }

    #[test]
    fn errors_name_the_field() {
        let mut s = StationConfig::named("x");
        s.limits.torque_nm[1] = -1.0;
        assert_eq!(s.validate().unwrap_err().to_string(), "limits.torque_nm[1]: must be finite and > 0");
        let mut s = StationConfig::named("x");
        s.network.telemetry_hz = 5000.0;
        assert!(s.validate().unwrap_err().to_string().starts_with("network.telemetry_hz"));
        let mut s = StationConfig::named("x");
        s.network.telemetry_poll_us = 20_000;
        assert_eq!(s.validate().unwrap_err().to_string(), "network.telemetry_poll_us: must be at most 10000 µs");
        let e = toml::from_str::<StationConfig>("unit = \"x\"\n[limits]\ntorque = [1, 2]\n").unwrap_err();
        assert!(e.to_string().contains("unknown field `torque`"), "{e}");
    }
}
