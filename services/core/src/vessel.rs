//! Ships from the port's AIS feed: where a ship will be between its reports, where on it
//! to aim, whether a station can see it, and when it has gone silent. Pure: the AIS node
//! and the bridge feed it times and reports.
//!
//! Not from the paper (which points at a given trajectory); the choices are documented
//! here and in the README's "Ships from AIS".

use map_3d::{Ellipsoid, enu2geodetic, geodetic2enu};
use nalgebra::{Matrix2, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use crate::config::{ConfigError, ensure};
use crate::geodesy::{Geodetic, KNOT_MPS, ShipReport};

/// A ship's size from its AIS reference point (the GNSS antenna), m (messages 5 and 24);
/// zero where the ship sends "not available".
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Dimensions {
    pub to_bow_m: f64,
    pub to_stern_m: f64,
    pub to_port_m: f64,
    pub to_starboard_m: f64,
}

impl Dimensions {
    /// From the antenna to the aim point, (forward, starboard), m: the centre line,
    /// midships. AIS says nothing of where the funnel stands; midships is never more
    /// than half a length from it, and the beam is swept along the plume anyway. A side
    /// not reported counts as zero, so an unknown size aims at the antenna.
    pub fn aim_offset_m(&self) -> (f64, f64) {
        ((self.to_bow_m - self.to_stern_m) / 2.0, (self.to_starboard_m - self.to_port_m) / 2.0)
    }

    pub fn length_m(&self) -> f64 {
        self.to_bow_m + self.to_stern_m
    }
}

/// The AIS transponder class: A (SOLAS ships) reports faster than B (small craft).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AisClass {
    A,
    B,
}

/// AIS navigational status codes that mean "not moving on purpose".
const AT_ANCHOR: u32 = 1;
const MOORED: u32 = 5;

/// How often a ship of this class, speed and status reports its position (ITU-R M.1371-5,
/// Table 1 and 2; Class B "CS" units), s. Turning Class A ships report faster; the
/// straight-ahead figure is the one a silence is measured against.
pub fn expected_interval_s(class: AisClass, sog_kn: Option<f64>, navigation_status: u32) -> f64 {
    let sog = sog_kn.unwrap_or(0.0);
    match class {
        AisClass::A if matches!(navigation_status, AT_ANCHOR | MOORED) && sog <= 3.0 => 180.0,
        AisClass::A if sog <= 14.0 => 10.0,
        AisClass::A if sog <= 23.0 => 6.0,
        AisClass::A => 2.0,
        AisClass::B if sog <= 2.0 => 180.0,
        AisClass::B => 30.0,
    }
}

/// A ship's MMSI: nine digits, not a base station (00...), an aid to navigation (99...) or
/// a search-and-rescue aircraft (111...).
pub fn is_ship_mmsi(mmsi: u32) -> bool {
    (100_000_000..=999_999_999).contains(&mmsi) && mmsi < 990_000_000 && !(111_000_000..112_000_000).contains(&mmsi)
}

/// One position report, as the filter takes it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fix {
    /// When it was received, s (any clock the caller keeps; the filter only differences it).
    pub t_s: f64,
    pub latitude_deg: f64,
    pub longitude_deg: f64,
    pub sog_kn: Option<f64>,
    /// Clockwise from true north, deg.
    pub cog_deg: Option<f64>,
    pub heading_deg: Option<f64>,
    /// True: 10 m or better (DGNSS).
    pub high_accuracy: bool,
}

/// Position noise, m (one sigma): AIS's accuracy flag says 10 m or better (high), or worse.
const SIGMA_POSITION_HIGH_M: f64 = 5.0;
const SIGMA_POSITION_LOW_M: f64 = 15.0;
/// Velocity noise of SOG/COG, m/s: 0.1 kn and 0.1 deg of resolution, and the GNSS's own.
const SIGMA_VELOCITY_MPS: f64 = 0.15;
/// Acceleration a ship may have that the model does not, m/s² (white noise): ships turn
/// and slow over minutes.
const SIGMA_ACCEL_MPS2: f64 = 0.02;

/// A constant-velocity Kalman filter over a ship's reports, east and north in the ship's
/// own horizon (the tangent plane at its first report), each axis [position, velocity].
/// It takes SOG/COG as a velocity measurement, and the accuracy flag as the position's noise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShipFilter {
    anchor: (f64, f64),
    t_s: f64,
    x: [Vector2<f64>; 2],
    p: [Matrix2<f64>; 2],
    heading_deg: Option<f64>,
}

/// Why a report did not go into the filter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum FixRejected {
    #[error("a report older than the last one (out of order)")]
    OutOfOrder,
    #[error("a report without a usable position")]
    NoPosition,
}

fn usable(f: &Fix) -> bool {
    f.t_s.is_finite() && f.latitude_deg.is_finite() && f.latitude_deg.abs() <= 90.0 && f.longitude_deg.is_finite() && f.longitude_deg.abs() <= 180.0
}

/// East/north velocity of SOG/COG, m/s.
fn velocity_of(f: &Fix) -> Option<Vector2<f64>> {
    let (sog, cog) = (f.sog_kn?, f.cog_deg?.to_radians());
    Some(Vector2::new(sog * KNOT_MPS * cog.sin(), sog * KNOT_MPS * cog.cos()))
}

impl ShipFilter {
    pub fn new(first: &Fix) -> Result<Self, FixRejected> {
        if !usable(first) {
            return Err(FixRejected::NoPosition);
        }
        let sp = if first.high_accuracy { SIGMA_POSITION_HIGH_M } else { SIGMA_POSITION_LOW_M };
        let v = velocity_of(first);
        let (sv, v) = v.map_or((5.0, Vector2::zeros()), |v| (SIGMA_VELOCITY_MPS, v));
        let p0 = Matrix2::new(sp * sp, 0.0, 0.0, sv * sv);
        Ok(Self {
            anchor: (first.latitude_deg, first.longitude_deg),
            t_s: first.t_s,
            x: [Vector2::new(0.0, v[0]), Vector2::new(0.0, v[1])],
            p: [p0, p0],
            heading_deg: first.heading_deg.or(first.cog_deg),
        })
    }

    fn plane(&self, latitude_deg: f64, longitude_deg: f64) -> Vector2<f64> {
        let r = f64::to_radians;
        let (e, n, _) = geodetic2enu(r(latitude_deg), r(longitude_deg), 0.0, r(self.anchor.0), r(self.anchor.1), 0.0, Ellipsoid::WGS84);
        Vector2::new(e, n)
    }

    fn predicted(&self, t_s: f64) -> ([Vector2<f64>; 2], [Matrix2<f64>; 2]) {
        let dt = t_s - self.t_s;
        let f = Matrix2::new(1.0, dt, 0.0, 1.0);
        let q = SIGMA_ACCEL_MPS2 * SIGMA_ACCEL_MPS2;
        let dt = dt.abs();
        let qm = Matrix2::new(dt.powi(4) / 4.0, dt.powi(3) / 2.0, dt.powi(3) / 2.0, dt * dt) * q;
        let x = [f * self.x[0], f * self.x[1]];
        let p = [f * self.p[0] * f.transpose() + qm, f * self.p[1] * f.transpose() + qm];
        (x, p)
    }

    /// Takes a report; returns how far it moved the estimate at its time, m.
    pub fn update(&mut self, fix: &Fix) -> Result<f64, FixRejected> {
        if !usable(fix) {
            return Err(FixRejected::NoPosition);
        }
        if fix.t_s < self.t_s {
            return Err(FixRejected::OutOfOrder);
        }
        let (x, p) = self.predicted(fix.t_s);
        let z_p = self.plane(fix.latitude_deg, fix.longitude_deg);
        let z_v = velocity_of(fix);
        let sp = if fix.high_accuracy { SIGMA_POSITION_HIGH_M } else { SIGMA_POSITION_LOW_M };
        let before = Vector2::new(x[0][0], x[1][0]);
        for i in 0..2 {
            let (mut xi, mut pi) = (x[i], p[i]);
            // Position, then velocity: two scalar updates (H = [1 0], then [0 1]).
            for (k, z, s) in [(0, Some(z_p[i]), sp), (1, z_v.map(|v| v[i]), SIGMA_VELOCITY_MPS)] {
                let Some(z) = z else { continue };
                let innovation = z - xi[k];
                let gain = pi.column(k) / (pi[(k, k)] + s * s);
                xi += gain * innovation;
                pi -= gain * pi.row(k);
            }
            self.x[i] = xi;
            self.p[i] = pi;
        }
        self.t_s = fix.t_s;
        self.heading_deg = fix.heading_deg.or(fix.cog_deg).or(self.heading_deg);
        Ok((Vector2::new(self.x[0][0], self.x[1][0]) - before).norm())
    }

    /// Time of the last report taken.
    pub fn last_t_s(&self) -> f64 {
        self.t_s
    }

    /// Where the ship's antenna is predicted at `t_s`: east/north in its horizon plane (m)
    /// and its east/north velocity (m/s).
    fn plane_state(&self, t_s: f64) -> (Vector2<f64>, Vector2<f64>) {
        let (x, _) = self.predicted(t_s);
        (Vector2::new(x[0][0], x[1][0]), Vector2::new(x[0][1], x[1][1]))
    }

    /// The predicted aim point of the ship at `t_s`, as a report of it (position of the
    /// centre line midships at `height_m` above the ellipsoid, velocity over ground).
    pub fn predict(&self, t_s: f64, dimensions: &Dimensions, height_m: f64) -> ShipReport {
        let (p, v) = self.plane_state(t_s);
        let (fwd, stbd) = dimensions.aim_offset_m();
        let psi = self.heading_deg.unwrap_or(0.0).to_radians();
        let offset = Vector2::new(fwd * psi.sin() + stbd * psi.cos(), fwd * psi.cos() - stbd * psi.sin());
        let aim = p + offset;
        let r = f64::to_radians;
        let (lat, lon, _) = enu2geodetic(aim[0], aim[1], 0.0, r(self.anchor.0), r(self.anchor.1), 0.0, Ellipsoid::WGS84);
        let speed = v.norm() / KNOT_MPS;
        let course = v[0].atan2(v[1]).to_degrees().rem_euclid(360.0);
        ShipReport {
            position: Geodetic { latitude_deg: lat.to_degrees(), longitude_deg: lon.to_degrees(), height_m },
            speed_over_ground_kn: speed,
            course_over_ground_deg: if course >= 360.0 { 0.0 } else { course },
        }
    }
}

/// How long a correction of the prediction is spread over, s: the shortest report
/// interval of a Class A ship. The commanded aim point moves on without a step; the
/// station's motion limits shape what remains.
pub const BLEND_S: f64 = 2.0;

/// A station following one ship: the filter, the aim, and the correction being spread.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Follow {
    pub filter: ShipFilter,
    pub dimensions: Dimensions,
    /// Ellipsoid height of the aim point, m (sea level plus the aim height).
    pub aim_height_m: f64,
    pub station: Geodetic,
    /// (start, offset ENU m): commanded = estimate + offset × (1 - (t - start)/BLEND_S).
    blend: Option<(f64, Vector3<f64>)>,
    pub last_correction_m: f64,
}

impl Follow {
    pub fn new(filter: ShipFilter, dimensions: Dimensions, aim_height_m: f64, station: Geodetic) -> Self {
        Self { filter, dimensions, aim_height_m, station, blend: None, last_correction_m: 0.0 }
    }

    /// The filter's aim point at `t_s` in the station's ENU frame: position (m), velocity (m/s).
    pub fn estimate(&self, t_s: f64) -> (Vector3<f64>, Vector3<f64>) {
        self.filter.predict(t_s, &self.dimensions, self.aim_height_m).in_station_frame(&self.station)
    }

    /// What the station is told to point at, at `t_s`: the estimate with what is left of
    /// the last correction, as a constant-velocity track from `t_s`.
    pub fn commanded(&self, t_s: f64) -> (Vector3<f64>, Vector3<f64>) {
        let (p, v) = self.estimate(t_s);
        match self.blend {
            Some((start, offset)) if t_s < start + BLEND_S => {
                let left = 1.0 - (t_s - start) / BLEND_S;
                (p + offset * left, v - offset / BLEND_S)
            }
            _ => (p, v),
        }
    }

    /// Takes a report at `t_s`; the correction it makes is spread over [`BLEND_S`].
    pub fn report(&mut self, fix: &Fix, t_s: f64) -> Result<(), FixRejected> {
        let (before, _) = self.commanded(t_s);
        self.filter.update(fix)?;
        let (after, _) = self.estimate(t_s);
        self.last_correction_m = (before - after).norm();
        self.blend = Some((t_s, before - after));
        Ok(())
    }

    /// Whether the spreading of a correction ended by `t_s` (the estimate is then sent alone).
    pub fn blend_ended(&mut self, t_s: f64) -> bool {
        match self.blend {
            Some((start, _)) if t_s >= start + BLEND_S => {
                self.blend = None;
                true
            }
            _ => false,
        }
    }
}

/// Refraction coefficient of standard air for light (the ray's curvature over the
/// Earth's): the lidar sees a little beyond the geometric horizon.
pub const REFRACTION_K: f64 = 0.13;
/// Mean Earth radius, m.
const EARTH_RADIUS_M: f64 = 6_371_000.0;

/// Farthest a line of sight from `eye_m` to `target_m` above the sea reaches before the
/// sea hides the target, m (both heights above the water; effective radius R/(1-k)).
pub fn horizon_distance_m(eye_m: f64, target_m: f64) -> f64 {
    let r = EARTH_RADIUS_M / (1.0 - REFRACTION_K);
    (2.0 * r * eye_m.max(0.0)).sqrt() + (2.0 * r * target_m.max(0.0)).sqrt()
}

/// Bearing of an ENU direction, clockwise from true north, deg in [0, 360).
pub fn compass_bearing_deg(east: f64, north: f64) -> f64 {
    let b = east.atan2(north).to_degrees().rem_euclid(360.0);
    if b >= 360.0 { 0.0 } else { b }
}

/// Where the station, its water and its aim are: what visibility needs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ShipsConfig {
    /// Height of the aim point above the waterline, m: a funnel's top is 20-50 m on the
    /// ships a port lidar watches; the plume leaves there.
    pub aim_height_m: f64,
    /// Height of the water surface above the WGS84 ellipsoid, m (the geoid's undulation
    /// at the port, plus the tide if it matters): AIS positions and the station's survey
    /// are ellipsoidal, a ship's height is not.
    pub sea_level_m: f64,
    /// A followed ship is stale when silent for its class's interval plus this, s.
    pub stale_margin_s: f64,
    /// Silent this long, the station stops following it and holds where it is, s.
    pub hold_after_s: f64,
}

impl Default for ShipsConfig {
    fn default() -> Self {
        Self { aim_height_m: 30.0, sea_level_m: 0.0, stale_margin_s: 10.0, hold_after_s: 60.0 }
    }
}

impl ShipsConfig {
    pub fn validate(&self) -> Result<(), ConfigError> {
        ensure(self.aim_height_m.is_finite() && (0.0..=200.0).contains(&self.aim_height_m), "ships.aim_height_m", "must be within [0, 200] m")?;
        ensure(self.sea_level_m.is_finite() && self.sea_level_m.abs() <= 200.0, "ships.sea_level_m", "must be within [-200, 200] m")?;
        ensure(self.stale_margin_s.is_finite() && (0.0..=600.0).contains(&self.stale_margin_s), "ships.stale_margin_s", "must be within [0, 600] s")?;
        ensure(
            self.hold_after_s.is_finite() && self.hold_after_s > 0.0 && self.hold_after_s <= 3600.0,
            "ships.hold_after_s",
            "must be within (0, 3600] s",
        )
    }
}

/// Why a station cannot track a ship now.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Untrackable {
    #[error("below the horizon: {:.1} km away, the horizon is {:.1} km for an aim point {:.0} m above the water", *.0 / 1e3, *.1 / 1e3, *.2)]
    BelowHorizon(f64, f64, f64),
    #[error(transparent)]
    Pointing(#[from] crate::pointing::PointingError),
}

/// A ship as a station sees it.
#[derive(Debug, Clone, PartialEq)]
pub struct Sighting {
    pub position_m: Vector3<f64>,
    pub velocity_mps: Vector3<f64>,
    pub range_m: f64,
    pub ground_range_m: f64,
    pub bearing_deg: f64,
    pub azimuth_rad: f64,
    pub elevation_rad: f64,
    pub trackable: Result<(), Untrackable>,
}

/// How `station` sees the aim point `ship` (a prediction of [`ShipFilter::predict`] or a
/// single report), with `config`'s water and aim height.
pub fn sight(
    ship: &ShipReport,
    station: &Geodetic,
    config: &ShipsConfig,
    geometry: &crate::plant::kinematics::Geometry,
    limits: &crate::pointing::JointLimits,
) -> Sighting {
    let (p, v) = ship.in_station_frame(station);
    let theta = crate::pointing::aim(geometry, &p);
    let ground = p[0].hypot(p[1]);
    let horizon = horizon_distance_m(station.height_m - config.sea_level_m, ship.position.height_m - config.sea_level_m);
    let track = crate::pointing::TargetTrack { geometry: *geometry, t0_s: 0.0, position_m: p, velocity_mps: v };
    let trackable = if ground > horizon {
        Err(Untrackable::BelowHorizon(ground, horizon, ship.position.height_m - config.sea_level_m))
    } else {
        track.validate(limits).map_err(Untrackable::from)
    };
    Sighting {
        position_m: p,
        velocity_mps: v,
        range_m: p.norm(),
        ground_range_m: ground,
        bearing_deg: compass_bearing_deg(p[0], p[1]),
        azimuth_rad: theta[0],
        elevation_rad: theta[1],
        trackable,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const STATION: Geodetic = Geodetic { latitude_deg: 53.54, longitude_deg: 9.97, height_m: 12.0 };

    fn fix(t: f64, lat: f64, lon: f64, sog: f64, cog: f64) -> Fix {
        Fix { t_s: t, latitude_deg: lat, longitude_deg: lon, sog_kn: Some(sog), cog_deg: Some(cog), heading_deg: Some(cog), high_accuracy: true }
    }

    /// A ship sailing due east at 10 kn, reported exactly every 10 s: the filter predicts
    /// where it is between reports to centimetres.
    #[test]
    fn the_filter_follows_a_straight_course() {
        let v = 10.0 * KNOT_MPS;
        let m_per_deg_lon = 111_320.0 * 53.55f64.to_radians().cos();
        let at = |t: f64| fix(t, 53.55, 9.99 + v * t / m_per_deg_lon, 10.0, 90.0);
        let mut f = ShipFilter::new(&at(0.0)).unwrap();
        for k in 1..30 {
            f.update(&at(k as f64 * 10.0)).unwrap();
        }
        let p = f.predict(295.0, &Dimensions::default(), 0.0);
        let truth = at(295.0);
        let (e, n, _) = geodetic2enu(
            p.position.latitude_deg.to_radians(),
            p.position.longitude_deg.to_radians(),
            0.0,
            truth.latitude_deg.to_radians(),
            truth.longitude_deg.to_radians(),
            0.0,
            Ellipsoid::WGS84,
        );
        // The degree-per-metre above is itself approximate (cm over km): a loose bound.
        assert!(e.hypot(n) < 0.5, "{e} {n}");
        assert!((p.speed_over_ground_kn - 10.0).abs() < 0.05 && (p.course_over_ground_deg - 90.0).abs() < 0.5, "{p:?}");
        assert_eq!(f.update(&at(100.0)), Err(FixRejected::OutOfOrder));
    }

    #[test]
    fn the_aim_point_is_midships_on_the_centre_line() {
        // Antenna 150 m from the bow, 50 from the stern, 5 from port, 25 from starboard:
        // midships is 50 m forward, the centre line 10 m to starboard.
        let d = Dimensions { to_bow_m: 150.0, to_stern_m: 50.0, to_port_m: 5.0, to_starboard_m: 25.0 };
        assert_eq!(d.aim_offset_m(), (50.0, 10.0));
        // Heading north: forward is north, starboard east.
        let f = ShipFilter::new(&Fix { cog_deg: Some(0.0), heading_deg: Some(0.0), ..fix(0.0, 53.55, 9.99, 0.0, 0.0) }).unwrap();
        let p = f.predict(0.0, &d, 0.0);
        let r = f64::to_radians;
        let (e, n, _) = geodetic2enu(r(p.position.latitude_deg), r(p.position.longitude_deg), 0.0, r(53.55), r(9.99), 0.0, Ellipsoid::WGS84);
        assert!((e - 10.0).abs() < 1e-6 && (n - 50.0).abs() < 1e-6, "{e} {n}");
    }

    /// A report that disagrees moves the commanded aim point continuously: at the report
    /// it is where it was, and the rest follows over BLEND_S.
    #[test]
    fn a_correction_is_spread_not_stepped() {
        let mut follow = Follow::new(ShipFilter::new(&fix(0.0, 53.55, 9.99, 10.0, 90.0)).unwrap(), Dimensions::default(), 30.0, STATION);
        let (before, _) = follow.commanded(10.0);
        // 30 m north of where it was predicted.
        follow.report(&fix(10.0, 53.55 + 30.0 / 111_200.0, 9.99 + 51.44 / 66_170.0, 10.0, 90.0), 10.0).unwrap();
        let (after, _) = follow.commanded(10.0);
        assert!((after - before).norm() < 1e-6, "{before} {after}");
        assert!(follow.last_correction_m > 5.0, "{}", follow.last_correction_m);
        let (p, v) = follow.commanded(10.0);
        let (end, _) = follow.commanded(10.0 + BLEND_S - 1e-9);
        // Constant velocity within the blend: the command is a straight track.
        assert!((p + v * BLEND_S - end).norm() < 1e-3, "{}", (p + v * BLEND_S - end).norm());
        assert!(!follow.blend_ended(11.0) && follow.blend_ended(10.0 + BLEND_S));
        let (est, _) = follow.estimate(13.0);
        assert_eq!(follow.commanded(13.0).0, est);
    }

    #[test]
    fn intervals_follow_the_class_and_speed() {
        assert_eq!(expected_interval_s(AisClass::A, Some(12.0), 0), 10.0);
        assert_eq!(expected_interval_s(AisClass::A, Some(20.0), 0), 6.0);
        assert_eq!(expected_interval_s(AisClass::A, Some(30.0), 0), 2.0);
        assert_eq!(expected_interval_s(AisClass::A, Some(0.1), MOORED), 180.0);
        assert_eq!(expected_interval_s(AisClass::B, Some(8.0), 15), 30.0);
    }

    #[test]
    fn a_far_ship_is_below_the_horizon() {
        let config = ShipsConfig::default();
        // 12 m eye, 30 m aim: about 14 + 22 = 36 km with standard refraction.
        let h = horizon_distance_m(12.0, 30.0);
        assert!((h - 36_000.0).abs() < 2_000.0, "{h}");
        let ship = |dlat: f64| ShipReport {
            position: Geodetic { latitude_deg: STATION.latitude_deg + dlat, longitude_deg: STATION.longitude_deg, height_m: 30.0 },
            speed_over_ground_kn: 0.0,
            course_over_ground_deg: 0.0,
        };
        let geometry = crate::plant::kinematics::Geometry::default();
        let limits = crate::pointing::JointLimits::default();
        let near = sight(&ship(0.02), &STATION, &config, &geometry, &limits);
        assert!(near.trackable.is_ok(), "{near:?}");
        assert!(near.bearing_deg < 1e-6 || near.bearing_deg > 359.999, "{}", near.bearing_deg);
        assert!((near.azimuth_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-3, "north is +90 deg of azimuth: {}", near.azimuth_rad);
        let far = sight(&ship(0.4), &STATION, &config, &geometry, &limits);
        assert!(matches!(far.trackable, Err(Untrackable::BelowHorizon(..))), "{far:?}");
    }
}
