//! The AIS decoder on arbitrary bytes, line by line: it never panics, counts every line,
//! and every position it gives is on the Earth.
#![no_main]

use apdl_ais::decode::{Decoder, Report};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let mut d = Decoder::new();
    let text = String::from_utf8_lossy(data);
    let lines: Vec<&str> = text.split('\n').collect();
    for line in &lines {
        if let Some(Report::Position(p)) = d.line(line) {
            if let (Some(lat), Some(lon)) = (p.latitude_deg, p.longitude_deg) {
                assert!(lat.abs() <= 90.0 && lon.abs() <= 180.0, "{p:?}");
            }
            assert!(p.cog_deg.is_none_or(|c| (0.0..360.0).contains(&c)), "{p:?}");
        }
    }
    let c = &d.counts;
    assert_eq!(c.lines, lines.len() as u64);
    assert!(c.reports + c.fragments + c.other_types + c.skipped_total() >= c.lines, "{c:?}");
});
