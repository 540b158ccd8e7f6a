//! Ships from the site's AIS feed, as this station sees them: the vessels the bridge has
//! heard (`apdl/ais/vessels/*`), what `apdl ships` lists, and the commands that keep the
//! station on a followed ship (`target --mmsi`) between and across its reports.

use std::collections::BTreeMap;

use apdl_api::v1;
use apdl_core::geodesy::{Geodetic, ShipReport};
use apdl_core::plant::kinematics::Geometry;
use apdl_core::pointing::JointLimits;
use apdl_core::refusal::RefusalCode;
use apdl_core::vessel::{AisClass, Dimensions, Fix, Follow, ShipFilter, ShipsConfig, expected_interval_s, sight};

use crate::checks::Refused;

/// The vessels heard, by MMSI.
#[derive(Debug, Default)]
pub struct Vessels {
    by_mmsi: BTreeMap<u32, v1::Vessel>,
}

impl Vessels {
    pub fn put(&mut self, v: v1::Vessel) {
        self.by_mmsi.insert(v.mmsi, v);
    }

    pub fn remove(&mut self, mmsi: u32) {
        self.by_mmsi.remove(&mmsi);
    }

    pub fn get(&self, mmsi: u32) -> Option<&v1::Vessel> {
        self.by_mmsi.get(&mmsi)
    }
}

/// A vessel's last position report as the filter takes it (its time: when the AIS node
/// received it, the site's clock).
pub fn fix_of(v: &v1::Vessel) -> Option<Fix> {
    Some(Fix {
        t_s: v.position_received_unix_s,
        latitude_deg: v.latitude_deg?,
        longitude_deg: v.longitude_deg?,
        // 60 kn and over is no ship's speed over ground (AIS's 102.2 is "or more").
        sog_kn: v.speed_over_ground_kn.filter(|s| *s <= apdl_core::geodesy::MAX_SPEED_KN),
        cog_deg: v.course_over_ground_deg,
        heading_deg: v.heading_deg,
        high_accuracy: v.high_accuracy,
    })
}

pub fn dimensions_of(v: &v1::Vessel) -> Dimensions {
    v.dimensions.map_or_else(Dimensions::default, |d| Dimensions {
        to_bow_m: d.to_bow_m.into(),
        to_stern_m: d.to_stern_m.into(),
        to_port_m: d.to_port_m.into(),
        to_starboard_m: d.to_starboard_m.into(),
    })
}

fn class_of(v: &v1::Vessel) -> AisClass {
    if v.class_b { AisClass::B } else { AisClass::A }
}

fn label(mmsi: u32, name: &str) -> String {
    if name.is_empty() { format!("MMSI {mmsi}") } else { format!("MMSI {mmsi} ({name})") }
}

/// What a station sees ships with: its position, water, aim, geometry and limits.
#[derive(Debug, Clone, Copy)]
pub struct Sky {
    pub station: Geodetic,
    pub config: ShipsConfig,
    pub geometry: Geometry,
    pub limits: JointLimits,
}

impl Sky {
    fn aim_height(&self, above_water_m: Option<f64>) -> f64 {
        self.config.sea_level_m + above_water_m.unwrap_or(self.config.aim_height_m)
    }

    /// The aim point of `v` at `now`, dead-reckoned from its last report alone.
    fn predicted(&self, v: &v1::Vessel, now: f64) -> Option<ShipReport> {
        let filter = ShipFilter::new(&fix_of(v)?).ok()?;
        Some(filter.predict(now, &dimensions_of(v), self.aim_height(None)))
    }

    /// The ships with a position within `within_m` (0: all), nearest first.
    pub fn ships(&self, vessels: &Vessels, within_m: f64, following: u32, now: f64) -> v1::Ships {
        let mut out = v1::Ships {
            following_mmsi: following,
            station_latitude_deg: self.station.latitude_deg,
            station_longitude_deg: self.station.longitude_deg,
            station_height_m: self.station.height_m,
            ..Default::default()
        };
        for v in vessels.by_mmsi.values() {
            let Some(ship) = self.predicted(v, now) else {
                out.without_position += 1;
                continue;
            };
            let s = sight(&ship, &self.station, &self.config, &self.geometry, &self.limits);
            if within_m > 0.0 && s.range_m > within_m {
                continue;
            }
            let mut vessel = v.clone();
            vessel.age_s = (now - v.position_received_unix_s).max(0.0);
            out.vessels.push(v1::SeenVessel {
                vessel: Some(vessel),
                range_m: s.range_m,
                ground_range_m: s.ground_range_m,
                bearing_deg: s.bearing_deg,
                azimuth_rad: s.azimuth_rad,
                elevation_rad: s.elevation_rad,
                trackable: s.trackable.is_ok(),
                why_not: s.trackable.err().map(|e| e.to_string()).unwrap_or_default(),
            });
        }
        out.vessels.sort_by(|a, b| a.range_m.total_cmp(&b.range_m));
        out
    }

    /// Starts following `mmsi` (`v`: the bridge's last word of it), or says why not.
    pub fn start(&self, v: Option<&v1::Vessel>, mmsi: u32, aim_height_m: Option<f64>, now: f64) -> Result<Following, Refused> {
        let unknown = |why: &str| Refused::new(RefusalCode::UnknownVessel, format!("mmsi: {mmsi} {why} (is `apdl ais` running and reaching this station?)"));
        let v = v.ok_or_else(|| unknown("has not been heard on the AIS feed"))?;
        let fix = fix_of(v).ok_or_else(|| unknown("has sent no position yet"))?;
        let filter = ShipFilter::new(&fix).map_err(|e| unknown(&e.to_string()))?;
        let follow = Follow::new(filter, dimensions_of(v), self.aim_height(aim_height_m), self.station);
        let f = Following { mmsi, name: v.name.clone(), follow, last_received: v.position_received_unix_s, class: class_of(v), sog_kn: fix.sog_kn, status: v.navigation_status, stale: false, reports: 1 };
        let age = now - f.last_received;
        if age > self.config.hold_after_s {
            return Err(Refused::new(RefusalCode::UnknownVessel, format!("mmsi: {} has been silent for {age:.0} s (over ships.hold_after_s); nothing was applied", label(mmsi, &v.name))));
        }
        f.trackable(self).map_err(|why| Refused::new(RefusalCode::VesselNotTrackable, format!("mmsi: {}: {why}", label(mmsi, &v.name))))?;
        Ok(f)
    }
}

/// A ship the station follows.
#[derive(Debug, Clone)]
pub struct Following {
    pub mmsi: u32,
    pub name: String,
    pub follow: Follow,
    /// When the last report taken was received, Unix s.
    pub last_received: f64,
    class: AisClass,
    sog_kn: Option<f64>,
    status: u32,
    pub stale: bool,
    pub reports: u64,
}

/// What following needs done now.
#[derive(Debug, Clone, PartialEq)]
pub enum Step {
    Nothing,
    /// Send this target (east, north, up m; their rates m/s).
    Send([f64; 6]),
    /// Stop following, hold where the station is, and say why.
    Hold(String),
}

impl Following {
    /// The target to command at `now`.
    pub fn track(&self, now: f64) -> [f64; 6] {
        let (p, v) = self.follow.commanded(now);
        [p[0], p[1], p[2], v[0], v[1], v[2]]
    }

    fn trackable(&self, sky: &Sky) -> Result<(), apdl_core::vessel::Untrackable> {
        let now = self.last_received;
        let ship = self.follow.filter.predict(now, &self.follow.dimensions, self.follow.aim_height_m);
        sight(&ship, &sky.station, &sky.config, &sky.geometry, &sky.limits).trackable
    }

    /// A report's interval for this ship, s.
    pub fn expected_interval_s(&self) -> f64 {
        expected_interval_s(self.class, self.sog_kn, self.status)
    }

    /// Takes the ship's newest word if it brings a new report (`latest`; None: nothing
    /// new, or the AIS node dropped it) and says what to send.
    pub fn step(&mut self, sky: &Sky, latest: Option<&v1::Vessel>, now: f64) -> Step {
        if let Some(v) = latest.filter(|v| v.position_received_unix_s > self.last_received)
            && let Some(fix) = fix_of(v)
        {
            self.last_received = v.position_received_unix_s;
            if !v.name.is_empty() {
                self.name.clone_from(&v.name);
            }
            self.follow.dimensions = dimensions_of(v);
            (self.class, self.sog_kn, self.status) = (class_of(v), fix.sog_kn, v.navigation_status);
            // Out of order (an older report, a clock that stepped back): the prediction stands.
            if self.follow.report(&fix, now).is_ok() {
                self.reports += 1;
                self.stale = false;
                if let Err(why) = self.trackable(sky) {
                    return Step::Hold(format!("{}: {why}; no longer followed, holding where it is", label(self.mmsi, &self.name)));
                }
                return Step::Send(self.track(now));
            }
        }
        let age = now - self.last_received;
        if age > sky.config.hold_after_s {
            return Step::Hold(format!(
                "target-stale: {} silent for {age:.0} s (it reports every {:.0} s; ships.hold_after_s is {:.0} s); no longer followed, holding where it is",
                label(self.mmsi, &self.name),
                self.expected_interval_s(),
                sky.config.hold_after_s
            ));
        }
        self.stale = age > self.expected_interval_s() + sky.config.stale_margin_s;
        if self.follow.blend_ended(now) {
            return Step::Send(self.track(now));
        }
        Step::Nothing
    }

    pub fn to_proto(&self, now: f64) -> v1::Following {
        v1::Following {
            mmsi: self.mmsi,
            name: self.name.clone(),
            report_age_s: (now - self.last_received).max(0.0),
            stale: self.stale,
            last_correction_m: self.follow.last_correction_m,
            reports: self.reports,
            ended: String::new(),
        }
    }
}
