//! From lines of the feed to ship reports. [`crate::nmea`] frames and checks; the bits are
//! decoded by `nmea-parser` (maintained, every message type of ITU-R M.1371, plain Rust),
//! then every value is checked against its range before it reaches the table.

use std::collections::BTreeMap;

use nmea_parser::ais::{AisClass, VesselDynamicData, VesselStaticData};
use nmea_parser::{NmeaParser, ParsedMessage};

use crate::nmea::{Framer, Message, Skip};

/// A position report (message 1, 2, 3, 18, 19 or 27).
#[derive(Debug, Clone, PartialEq)]
pub struct Position {
    pub mmsi: u32,
    pub class_b: bool,
    /// Both in range, or neither (AIS's "not available" is 91/181).
    pub latitude_deg: Option<f64>,
    pub longitude_deg: Option<f64>,
    pub sog_kn: Option<f64>,
    pub cog_deg: Option<f64>,
    pub heading_deg: Option<f64>,
    pub navigation_status: u32,
    pub high_accuracy: bool,
    pub sent_unix_s: Option<f64>,
}

/// Static data (message 5, or both parts of 24).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Static {
    pub mmsi: u32,
    pub class_b: bool,
    pub name: Option<String>,
    pub call_sign: Option<String>,
    pub ship_type: u32,
    /// To bow, stern, port, starboard, m.
    pub dimensions: Option<[u32; 4]>,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Report {
    Position(Position),
    Static(Static),
}

/// What the decoder did with its lines.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Counts {
    pub lines: u64,
    pub reports: u64,
    /// Fragments kept for the rest of their message, and messages of types not about ships
    /// (base stations, binary messages), taken and set aside.
    pub fragments: u64,
    pub other_types: u64,
    pub skipped: BTreeMap<Skip, u64>,
}

impl Counts {
    pub fn skipped_total(&self) -> u64 {
        self.skipped.values().sum()
    }
}

/// Shortest payload of each type the table reads, bits (ITU-R M.1371-5 Annex 8 §3).
/// Type 5 is 424, but many transponders send 420 (the spare dropped); 24 A is 160.
fn shortest_bits(message_type: u32) -> Option<usize> {
    match message_type {
        1..=3 | 18 => Some(168),
        5 => Some(420),
        19 => Some(312),
        24 => Some(160),
        27 => Some(96),
        _ => None,
    }
}

/// Type 24 part A's waiting for their part B, at most, before the store is cleared.
const MAX_PENDING_24: usize = 4096;

/// Lines in, reports out. Never panics on any input; every line it does not turn into a
/// report is counted with its reason.
#[derive(Default)]
pub struct Decoder {
    framer: Framer,
    /// Keeps type 24 part A until its part B; everything else is decoded whole.
    parser: NmeaParser,
    pending_24: usize,
    pub counts: Counts,
}

impl std::fmt::Debug for Decoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Decoder").field("framer", &self.framer).field("counts", &self.counts).finish()
    }
}

fn in_range(lat: Option<f64>, lon: Option<f64>) -> Option<(f64, f64)> {
    let (lat, lon) = (lat?, lon?);
    (lat.is_finite() && lon.is_finite() && lat.abs() <= 90.0 && lon.abs() <= 180.0).then_some((lat, lon))
}

/// Heading and course in [0, 360); speed below 102.2 kn ("102.2 or more" is no figure).
fn angle(v: Option<f64>) -> Option<f64> {
    v.filter(|a| a.is_finite() && (0.0..360.0).contains(a))
}

fn text(s: Option<String>) -> Option<String> {
    // AIS pads with '@' (decoded as the end) and spaces.
    s.map(|s| s.trim().to_owned()).filter(|s| !s.is_empty())
}

impl Decoder {
    pub fn new() -> Self {
        Self::default()
    }

    fn skip(&mut self, why: Skip) -> Option<Report> {
        *self.counts.skipped.entry(why).or_default() += 1;
        None
    }

    /// One line of the feed (a sentence, with or without its tag block).
    pub fn line(&mut self, line: &str) -> Option<Report> {
        self.counts.lines += 1;
        match self.framer.line(line) {
            Ok(Some(m)) => self.message(&m),
            Ok(None) => {
                self.counts.fragments += 1;
                None
            }
            Err(why) => self.skip(why),
        }
    }

    fn message(&mut self, m: &Message) -> Option<Report> {
        let t = m.message_type();
        let Some(shortest) = shortest_bits(t) else {
            if (1..=27).contains(&t) {
                self.counts.other_types += 1;
                return None;
            }
            return self.skip(Skip::UnknownType);
        };
        if m.bits() < shortest {
            return self.skip(Skip::Truncated);
        }
        let decoded = if t == 24 {
            if self.pending_24 >= MAX_PENDING_24 {
                self.parser = NmeaParser::new();
                self.pending_24 = 0;
            }
            self.parser.parse_sentence(&m.sentence())
        } else {
            NmeaParser::new().parse_sentence(&m.sentence())
        };
        let report = match decoded {
            Ok(ParsedMessage::VesselDynamicData(d)) => self.position(d, m.sent_unix_s)?,
            Ok(ParsedMessage::VesselStaticData(s)) => {
                if t == 24 {
                    self.pending_24 = self.pending_24.saturating_sub(1);
                }
                Report::Static(Self::static_data(s))
            }
            Ok(ParsedMessage::Incomplete) if t == 24 => {
                self.pending_24 += 1;
                self.counts.fragments += 1;
                return None;
            }
            _ => return self.skip(Skip::Undecodable),
        };
        self.counts.reports += 1;
        Some(report)
    }

    fn position(&mut self, d: VesselDynamicData, sent_unix_s: Option<f64>) -> Option<Report> {
        let position = in_range(d.latitude, d.longitude);
        if position.is_none() && (d.latitude.is_some() || d.longitude.is_some()) {
            // Out of range but not "not available": a corrupt report, not a ship at 95 N.
            let both_na = d.latitude.is_none_or(|l| l == 91.0) && d.longitude.is_none_or(|l| l == 181.0);
            if !both_na {
                self.skip(Skip::BadPosition);
                return None;
            }
        }
        Some(Report::Position(Position {
            mmsi: d.mmsi,
            class_b: d.ais_type == AisClass::ClassB,
            latitude_deg: position.map(|p| p.0),
            longitude_deg: position.map(|p| p.1),
            sog_kn: d.sog_knots.filter(|s| s.is_finite() && (0.0..102.2).contains(s)),
            cog_deg: angle(d.cog),
            heading_deg: angle(d.heading_true),
            navigation_status: d.nav_status.to_value() as u32,
            high_accuracy: d.high_position_accuracy,
            sent_unix_s,
        }))
    }

    fn static_data(s: VesselStaticData) -> Static {
        let dims = [s.dimension_to_bow, s.dimension_to_stern, s.dimension_to_port, s.dimension_to_starboard];
        // The ship and cargo type is one number; the crate splits it in two (tens, units + 10).
        let ship = s.ship_type.to_value() as u32;
        let cargo = (s.cargo_type.to_value() as u32).saturating_sub(10);
        let ship_type = if ship.is_multiple_of(10) && ship >= 10 && ship != 30 && ship != 50 { ship + cargo } else { ship };
        Static {
            mmsi: s.mmsi,
            class_b: s.ais_type == AisClass::ClassB,
            name: text(s.name),
            call_sign: text(s.call_sign),
            ship_type,
            dimensions: dims.iter().all(Option::is_some).then(|| dims.map(|d| u32::from(d.unwrap_or(0)))).filter(|d| d.iter().any(|&v| v > 0)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_class_a_position_report() {
        // gpsd's AIVDM sample (type 1, MMSI 366053209).
        let Some(Report::Position(p)) = Decoder::new().line("!AIVDM,1,1,,B,15M67FC000G?ufbE`FepT@3n00Sa,0*5C") else { panic!() };
        assert_eq!(p.mmsi, 366053209);
        assert!(!p.class_b);
        assert!((p.latitude_deg.unwrap() - 37.80211833).abs() < 1e-6, "{p:?}");
        assert!((p.longitude_deg.unwrap() + 122.34161833).abs() < 1e-6, "{p:?}");
    }

    #[test]
    fn noise_is_counted_never_decoded() {
        let mut d = Decoder::new();
        for line in ["", "garbage", "!AIVDM,1,1,,B,1,0*00", "\u{0}\u{1}\u{ff}", "!AIVDM,1,1,,B,15M67FC000G?ufbE`FepT@3n00Sa,0*5D", "!AIVDM,1,1,,B,15M67FC000G?uf,0*34"] {
            assert_eq!(d.line(line), None, "{line:?}");
        }
        assert_eq!(d.counts.lines, 6);
        assert_eq!(d.counts.reports, 0);
        assert_eq!(d.counts.skipped_total(), 6, "{:?}", d.counts);
    }
}
