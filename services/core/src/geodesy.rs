//! Ships report where they are as AIS does: WGS84 latitude, longitude, speed and course
//! over ground. The station points in its own local ENU frame (east, north, up at its
//! surveyed position): WGS84 -> ECEF -> ENU, exactly, with the `map_3d` crate.

use map_3d::{Ellipsoid, enu2uvw, geodetic2enu, uvw2enu};
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::config::{ConfigError, ensure};

/// One knot, m/s.
pub const KNOT_MPS: f64 = 1852.0 / 3600.0;
/// The fastest ship a report may claim, knots (a typo beyond it is refused).
pub const MAX_SPEED_KN: f64 = 60.0;

/// A WGS84 position.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Geodetic {
    pub latitude_deg: f64,
    pub longitude_deg: f64,
    /// Above the WGS84 ellipsoid, m.
    pub height_m: f64,
}

impl Geodetic {
    pub fn validate(&self, what: &'static str) -> Result<(), ConfigError> {
        ensure(self.latitude_deg.is_finite() && self.latitude_deg.abs() <= 90.0, what, "latitude must be within [-90, 90] deg")?;
        ensure(self.longitude_deg.is_finite() && self.longitude_deg.abs() <= 180.0, what, "longitude must be within [-180, 180] deg")?;
        ensure(self.height_m.is_finite() && (-500.0..=10_000.0).contains(&self.height_m), what, "height must be within [-500, 10000] m")
    }
}

/// What a ship reports (AIS): position, speed over ground, course over ground.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShipReport {
    pub position: Geodetic,
    pub speed_over_ground_kn: f64,
    /// Clockwise from true north, deg.
    pub course_over_ground_deg: f64,
}

impl ShipReport {
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.position.validate("geo")?;
        ensure(
            self.speed_over_ground_kn.is_finite() && (0.0..=MAX_SPEED_KN).contains(&self.speed_over_ground_kn),
            "speed_over_ground_kn",
            "must be within [0, 60] knots",
        )?;
        // AIS sends 360 for "not available".
        ensure(
            self.course_over_ground_deg.is_finite() && (0.0..360.0).contains(&self.course_over_ground_deg),
            "course_over_ground_deg",
            "must be within [0, 360) deg (360 is AIS's \"not available\")",
        )
    }

    /// Position (m) and velocity (m/s) in the ENU frame of a station at `station`. The
    /// velocity is the ship's own east/north velocity (along its local horizon), turned
    /// into the station's frame through ECEF: a ship 2 km away sails level in its own
    /// frame, not quite in the station's.
    pub fn in_station_frame(&self, station: &Geodetic) -> (Vector3<f64>, Vector3<f64>) {
        let r = f64::to_radians;
        let (s, p) = (station, self.position);
        let (e, n, u) = geodetic2enu(
            r(p.latitude_deg),
            r(p.longitude_deg),
            p.height_m,
            r(s.latitude_deg),
            r(s.longitude_deg),
            s.height_m,
            Ellipsoid::WGS84,
        );
        let speed = self.speed_over_ground_kn * KNOT_MPS;
        let course = r(self.course_over_ground_deg);
        let (x, y, z) = enu2uvw(speed * course.sin(), speed * course.cos(), 0.0, r(p.latitude_deg), r(p.longitude_deg));
        let (ve, vn, vu) = uvw2enu(x, y, z, r(s.latitude_deg), r(s.longitude_deg));
        (Vector3::new(e, n, u), Vector3::new(ve, vn, vu))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const STATION: Geodetic = Geodetic { latitude_deg: 53.54, longitude_deg: 9.97, height_m: 12.0 };

    /// The published reference point of pymap3d's test suite (which checks itself against
    /// MATLAB's Mapping Toolbox): WGS84 lat 42 deg, lon -82 deg, h 200 m is ECEF
    /// (660675.2518247, -4700948.68316, 4245737.66222) m; and the point at lat 42.002582,
    /// lon -81.997752, h 1139.7018 m lies at azimuth 33 deg, elevation 70 deg, range 1000 m
    /// from it (its given digits are good to about 0.1 m).
    #[test]
    fn the_conversion_matches_a_published_reference_point() {
        let r = f64::to_radians;
        let (x, y, z) = map_3d::geodetic2ecef(r(42.0), r(-82.0), 200.0, Ellipsoid::WGS84);
        for (got, want) in [(x, 660_675.251_824_7), (y, -4_700_948.683_16), (z, 4_245_737.662_22)] {
            assert!((got - want).abs() < 1e-5, "ECEF {got} vs {want}");
        }
        let here = Geodetic { latitude_deg: 42.0, longitude_deg: -82.0, height_m: 200.0 };
        let ship = ShipReport {
            position: Geodetic { latitude_deg: 42.002582, longitude_deg: -81.997752, height_m: 1139.7018 },
            speed_over_ground_kn: 0.0,
            course_over_ground_deg: 0.0,
        };
        let (p, _) = ship.in_station_frame(&here);
        let (az, el, range) = (r(33.0), r(70.0), 1000.0);
        let want = Vector3::new(range * el.cos() * az.sin(), range * el.cos() * az.cos(), range * el.sin());
        assert!((p - want).norm() < 0.3, "ENU {p:?} vs {want:?}");
    }

    #[test]
    fn a_ship_due_north_is_north_by_the_meridian_arc() {
        let dlat = 0.02f64;
        let ship = ShipReport {
            position: Geodetic { latitude_deg: STATION.latitude_deg + dlat, ..STATION },
            speed_over_ground_kn: 0.0,
            course_over_ground_deg: 0.0,
        };
        let (p, v) = ship.in_station_frame(&STATION);
        // Meridian radius of curvature M = a (1 - e²) / (1 - e² sin² φ)^(3/2) at the mid latitude.
        let (a, f) = (6_378_137.0, 1.0 / 298.257_223_563);
        let e2 = f * (2.0 - f);
        let phi = (STATION.latitude_deg + dlat / 2.0).to_radians();
        let m = a * (1.0 - e2) / (1.0 - e2 * phi.sin().powi(2)).powf(1.5);
        let arc = m * dlat.to_radians();
        assert!(p[0].abs() < 1e-6, "{p:?}");
        assert!((p.norm() - arc).abs() < 1e-3 * arc, "{} vs arc {arc}", p.norm());
        // Below the station's horizon by the earth's curvature: about d²/2R.
        assert!(p[2] < 0.0 && (p[2] + arc * arc / (2.0 * m)).abs() < 0.5, "{p:?}");
        assert_eq!(v, Vector3::zeros());
    }

    #[test]
    fn speed_and_course_become_a_velocity_in_the_station_frame() {
        let ship = ShipReport {
            position: Geodetic { latitude_deg: 53.55, longitude_deg: 9.99, height_m: 0.0 },
            speed_over_ground_kn: 12.0,
            course_over_ground_deg: 90.0,
        };
        let (_, v) = ship.in_station_frame(&STATION);
        assert!((v.norm() - 12.0 * KNOT_MPS).abs() < 1e-9, "{v:?}");
        assert!(v[0] > 6.17 && v[1].abs() < 0.01 && v[2].abs() < 0.01, "{v:?}");
        assert!(ShipReport { speed_over_ground_kn: 600.0, ..ship }.validate().is_err());
        assert!(ShipReport { course_over_ground_deg: f64::NAN, ..ship }.validate().is_err());
        assert!(ShipReport { position: Geodetic { latitude_deg: 91.0, ..STATION }, ..ship }.validate().is_err());
    }
}
