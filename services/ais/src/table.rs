//! The vessel table: every ship heard, its static data and its last position, by MMSI.

use std::collections::BTreeMap;

use apdl_api::v1;
use apdl_core::vessel::{AisClass, expected_interval_s, is_ship_mmsi};

use crate::decode::{Position, Report, Static};

/// Ships kept at most: a busy port hears a few hundred; a flood of forged MMSIs cannot
/// grow the table without bound (the least recently heard goes first).
pub const MAX_VESSELS: usize = 5_000;

#[derive(Debug, Clone, Default)]
struct Entry {
    statics: Static,
    position: Option<Position>,
    /// When the node received the last position report, Unix s.
    position_received_unix_s: f64,
    /// When it last heard anything of the ship, Unix s.
    heard_unix_s: f64,
    reports: u64,
}

#[derive(Debug, Default)]
pub struct VesselTable {
    entries: BTreeMap<u32, Entry>,
}


impl VesselTable {
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    /// Takes a report received at `now_unix_s`; returns the ship's MMSI, or None for a
    /// report of no ship (an invalid MMSI).
    pub fn apply(&mut self, report: Report, now_unix_s: f64) -> Option<u32> {
        let mmsi = match &report {
            Report::Position(p) => p.mmsi,
            Report::Static(s) => s.mmsi,
        };
        if !is_ship_mmsi(mmsi) {
            return None;
        }
        if !self.entries.contains_key(&mmsi) && self.entries.len() >= MAX_VESSELS {
            let oldest = self.entries.iter().min_by(|a, b| a.1.heard_unix_s.total_cmp(&b.1.heard_unix_s)).map(|(m, _)| *m);
            oldest.map(|m| self.entries.remove(&m));
        }
        let e = self.entries.entry(mmsi).or_default();
        e.heard_unix_s = now_unix_s;
        e.reports += 1;
        match report {
            Report::Position(p) => {
                e.statics.class_b = p.class_b;
                e.position_received_unix_s = now_unix_s;
                e.position = Some(p);
            }
            Report::Static(s) => {
                let keep = std::mem::take(&mut e.statics);
                e.statics = Static {
                    mmsi,
                    class_b: s.class_b || keep.class_b,
                    name: s.name.or(keep.name),
                    call_sign: s.call_sign.or(keep.call_sign),
                    ship_type: if s.ship_type != 0 { s.ship_type } else { keep.ship_type },
                    dimensions: s.dimensions.or(keep.dimensions),
                };
            }
        }
        Some(mmsi)
    }

    /// Drops ships not heard for `after_s`; returns their MMSIs.
    pub fn expire(&mut self, now_unix_s: f64, after_s: f64) -> Vec<u32> {
        let old: Vec<u32> = self.entries.iter().filter(|(_, e)| now_unix_s - e.heard_unix_s > after_s).map(|(m, _)| *m).collect();
        old.iter().for_each(|m| {
            self.entries.remove(m);
        });
        old
    }

    pub fn vessel(&self, mmsi: u32, now_unix_s: f64) -> Option<v1::Vessel> {
        let e = self.entries.get(&mmsi)?;
        let p = e.position.as_ref();
        let class = if e.statics.class_b { AisClass::B } else { AisClass::A };
        let status = p.map_or(15, |p| p.navigation_status);
        Some(v1::Vessel {
            mmsi,
            name: e.statics.name.clone().unwrap_or_default(),
            call_sign: e.statics.call_sign.clone().unwrap_or_default(),
            ship_type: e.statics.ship_type,
            dimensions: e.statics.dimensions.map(|d| v1::Dimensions { to_bow_m: d[0], to_stern_m: d[1], to_port_m: d[2], to_starboard_m: d[3] }),
            latitude_deg: p.and_then(|p| p.latitude_deg),
            longitude_deg: p.and_then(|p| p.longitude_deg),
            speed_over_ground_kn: p.and_then(|p| p.sog_kn),
            course_over_ground_deg: p.and_then(|p| p.cog_deg),
            heading_deg: p.and_then(|p| p.heading_deg),
            navigation_status: status,
            high_accuracy: p.is_some_and(|p| p.high_accuracy),
            class_b: e.statics.class_b,
            position_received_unix_s: if p.is_some() { e.position_received_unix_s } else { 0.0 },
            position_sent_unix_s: p.and_then(|p| p.sent_unix_s).unwrap_or(0.0),
            age_s: if p.is_some() { (now_unix_s - e.position_received_unix_s).max(0.0) } else { 0.0 },
            reports: e.reports,
            expected_interval_s: expected_interval_s(class, p.and_then(|p| p.sog_kn), status),
        })
    }

    pub fn vessels(&self, now_unix_s: f64) -> impl Iterator<Item = v1::Vessel> + '_ {
        self.entries.keys().filter_map(move |m| self.vessel(*m, now_unix_s))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn position(mmsi: u32, lat: f64) -> Report {
        Report::Position(Position {
            mmsi,
            class_b: false,
            latitude_deg: Some(lat),
            longitude_deg: Some(9.9),
            sog_kn: Some(12.0),
            cog_deg: Some(90.0),
            heading_deg: None,
            navigation_status: 0,
            high_accuracy: true,
            sent_unix_s: None,
        })
    }

    #[test]
    fn static_and_dynamic_data_merge_and_old_ships_go() {
        let mut t = VesselTable::default();
        t.apply(position(211_234_560, 53.5), 100.0);
        t.apply(Report::Static(Static { mmsi: 211_234_560, name: Some("NORDIC STAR".into()), dimensions: Some([150, 50, 10, 12]), ..Default::default() }), 101.0);
        t.apply(position(211_234_560, 53.6), 105.0);
        let v = t.vessel(211_234_560, 107.0).unwrap();
        assert_eq!((v.name.as_str(), v.latitude_deg, v.age_s, v.reports), ("NORDIC STAR", Some(53.6), 2.0, 3));
        assert_eq!(v.expected_interval_s, 10.0);
        assert_eq!(t.apply(position(3_669_999, 53.5), 100.0), None, "not a ship's MMSI");
        assert_eq!(t.expire(200.0, 60.0), vec![211_234_560]);
        assert!(t.is_empty());
    }

    #[test]
    fn a_flood_of_mmsis_is_bounded() {
        let mut t = VesselTable::default();
        for i in 0..(MAX_VESSELS as u32 + 100) {
            t.apply(position(200_000_000 + i, 53.5), i as f64);
        }
        assert_eq!(t.len(), MAX_VESSELS);
        assert!(t.vessel(200_000_000, 0.0).is_none() && t.vessel(200_000_000 + MAX_VESSELS as u32 + 99, 0.0).is_some());
    }
}
