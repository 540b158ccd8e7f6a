//! The decoder against an independent one (pyais, from PyPI), on bad input, and under
//! random input. The feeds are tests/data/ais/*.nmea, written by make_feeds.py with pyais's
//! encoder.

use std::path::{Path, PathBuf};
use std::process::Command;

use apdl_ais::decode::{Decoder, Report};
use apdl_ais::nmea::{Skip, checksum};
use proptest::prelude::*;

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/data/ais").join(name)
}

/// pyais 3.3.1, installed into the target directory on first use (PyPI is one of the
/// registries a fresh machine reaches).
fn pyais_path() -> PathBuf {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../target/pyais-3.3.1");
    if !dir.join("pyais").exists() {
        let ok = Command::new("python3")
            .args(["-m", "pip", "install", "--quiet", "--disable-pip-version-check", "--target"])
            .arg(&dir)
            .arg("pyais==3.3.1")
            .status()
            .expect("python3 and pip (on every machine of this project's kind)");
        assert!(ok.success(), "pip install pyais==3.3.1 failed");
    }
    dir
}

const PYAIS_DECODE: &str = r##"
import json, sys
from pyais.stream import IterMessages
lines = []
for name in sys.argv[1:]:
    for l in open(name, encoding="latin-1"):
        l = l.strip()
        if l and not l.startswith("#"):
            lines.append(l.split("\\")[-1].encode())
for m in IterMessages(lines):
    d = m.decode().asdict()
    print(json.dumps({k: (int(v) if hasattr(v, "value") else v) for k, v in d.items() if isinstance(v, (int, float, str, bool)) or v is None}))
"##;

fn close(a: Option<f64>, b: &serde_json::Value, tol: f64) -> bool {
    match (a, b.as_f64()) {
        (Some(a), Some(b)) => (a - b).abs() <= tol,
        (None, _) => true,
        _ => false,
    }
}

#[test]
fn decoding_agrees_with_pyais_on_every_message_of_the_feeds() {
    let feeds = [data("harbour.nmea"), data("resume.nmea")];
    let out = Command::new("python3").env("PYTHONPATH", pyais_path()).arg("-c").arg(PYAIS_DECODE).args(&feeds).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let theirs: Vec<serde_json::Value> = String::from_utf8(out.stdout).unwrap().lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let mut decoder = Decoder::new();
    let ours: Vec<Report> = feeds.iter().flat_map(|f| std::fs::read_to_string(f).unwrap().lines().map(str::to_owned).collect::<Vec<_>>()).filter_map(|l| decoder.line(&l)).collect();
    assert_eq!(decoder.counts.skipped_total(), 0, "{:?}", decoder.counts);
    // pyais gives each part of a type 24 alone; ours merges A into B.
    let mut part_a_name = None;
    let mut compared = 0;
    let mut ours = ours.into_iter();
    for t in &theirs {
        let kind = t["msg_type"].as_u64().unwrap();
        if kind == 24 && t["partno"] == 0 {
            part_a_name = t["shipname"].as_str().map(str::to_owned);
            continue;
        }
        let o = ours.next().unwrap_or_else(|| panic!("pyais decoded more: {t}"));
        assert_eq!(t["mmsi"].as_u64(), Some(match &o { Report::Position(p) => p.mmsi, Report::Static(s) => s.mmsi } as u64), "{t} vs {o:?}");
        match o {
            Report::Position(p) => {
                assert!(close(p.latitude_deg, &t["lat"], 1e-6) && close(p.longitude_deg, &t["lon"], 1e-6), "{t} vs {p:?}");
                assert!(p.latitude_deg.is_some(), "{t} vs {p:?}");
                assert!(close(p.sog_kn, &t["speed"], 1e-9) && close(p.cog_deg, &t["course"], 1e-9), "{t} vs {p:?}");
                if t["heading"].as_f64().is_some_and(|h| h < 360.0) {
                    assert!(close(p.heading_deg, &t["heading"], 1e-9), "{t} vs {p:?}");
                } else {
                    assert_eq!(p.heading_deg, None, "{t}");
                }
                assert_eq!(p.class_b, kind == 18 || kind == 19, "{t}");
            }
            Report::Static(s) => {
                let name = if kind == 24 { part_a_name.take() } else { t["shipname"].as_str().map(str::to_owned) };
                assert_eq!(s.name, name, "{t}");
                assert_eq!(s.call_sign.as_deref(), t["callsign"].as_str(), "{t}");
                assert_eq!(u64::from(s.ship_type), t["ship_type"].as_u64().unwrap(), "{t}");
                let dims = ["to_bow", "to_stern", "to_port", "to_starboard"].map(|k| t[k].as_u64().unwrap() as u32);
                assert_eq!(s.dimensions, Some(dims), "{t}");
            }
        }
        compared += 1;
    }
    assert!(ours.next().is_none(), "we decoded more than pyais");
    assert!(compared >= 30, "{compared} messages compared");
}

#[test]
fn every_bad_line_of_the_noise_feed_is_skipped_with_its_reason() {
    let text = std::fs::read(data("noise.nmea")).unwrap();
    let mut d = Decoder::new();
    let mut reports = Vec::new();
    for line in text.split(|&b| b == b'\n') {
        let line = String::from_utf8_lossy(line);
        if line.starts_with('#') || line.is_empty() {
            continue;
        }
        reports.extend(d.line(&line));
    }
    let s = &d.counts.skipped;
    assert_eq!(s.get(&Skip::BadChecksum), Some(&1), "{:?}", d.counts);
    assert_eq!(s.get(&Skip::NoChecksum), Some(&1), "{:?}", d.counts);
    assert_eq!(s.get(&Skip::Truncated), Some(&1), "{:?}", d.counts);
    assert_eq!(s.get(&Skip::FragmentOutOfOrder), Some(&2), "{:?}", d.counts);
    assert!(s.get(&Skip::NotAis).copied().unwrap_or(0) >= 3, "garbage, noise, GNSS: {:?}", d.counts);
    assert_eq!(d.counts.other_types, 1, "the binary broadcast");
    // The position "not available" one, and the good one.
    assert_eq!(reports.len(), 2, "{reports:?}");
    let Report::Position(na) = &reports[0] else { panic!("{reports:?}") };
    assert_eq!((na.latitude_deg, na.longitude_deg, na.sog_kn, na.cog_deg, na.heading_deg), (None, None, None, None, None), "{na:?}");
    let Report::Position(good) = &reports[1] else { panic!("{reports:?}") };
    assert!((good.latitude_deg.unwrap() - 53.53).abs() < 1e-5, "{good:?}");
}

fn good_lines() -> Vec<String> {
    std::fs::read_to_string(data("harbour.nmea")).unwrap().lines().map(str::to_owned).collect()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, ..ProptestConfig::default() })]

    /// Any bytes at all: no panic, and every line is a report, a fragment or a counted skip.
    #[test]
    fn random_lines_never_panic_and_are_all_counted(lines in prop::collection::vec(prop::collection::vec(any::<u8>(), 0..120), 1..20)) {
        let mut d = Decoder::new();
        for l in &lines {
            let _ = d.line(&String::from_utf8_lossy(l));
        }
        let c = &d.counts;
        prop_assert_eq!(c.lines, lines.len() as u64);
        prop_assert!(c.reports + c.fragments + c.other_types + c.skipped_total() >= c.lines, "{:?}", c);
    }

    /// A sentence with one character changed is never taken for a ship (its checksum
    /// catches it), and one cut short never decodes as zeros.
    #[test]
    fn a_damaged_sentence_is_never_a_vessel(which in 0usize..30, at in any::<prop::sample::Index>(), by in 1u8..127, cut in any::<prop::sample::Index>()) {
        let lines = good_lines();
        let line = &lines[which % lines.len()];
        let sentence = line.split('\\').next_back().unwrap();
        // Damage the body between '!' and '*': payload, fields, anything.
        let (body, _) = sentence[1..].rsplit_once('*').unwrap();
        let i = 1 + at.index(body.len());
        let mut bytes = sentence.as_bytes().to_vec();
        bytes[i] = if bytes[i] ^ by == 0 { b'x' } else { (bytes[i] ^ by) & 0x7f };
        let damaged = String::from_utf8_lossy(&bytes).into_owned();
        if damaged != sentence {
            prop_assert_eq!(Decoder::new().line(&damaged), None, "{}", damaged);
        }
        // Cut the payload short and fix the checksum: a complete, valid-looking sentence.
        let f: Vec<&str> = body.split(',').collect();
        if f.len() == 7 && f[1] == "1" && f[5].len() > 2 {
            let keep = 1 + cut.index(f[5].len() - 1);
            let short = format!("{},{},{},{},{},{},0", f[0], f[1], f[2], f[3], f[4], &f[5][..keep]);
            let short = format!("!{short}*{:02X}", checksum(&short));
            let mut d = Decoder::new();
            if let Some(r) = d.line(&short) {
                // Only a message whose cut kept its whole length may decode.
                prop_assert!(keep * 6 >= 160, "{} decoded: {:?}", short, r);
            }
        }
    }
}
