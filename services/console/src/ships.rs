//! `apdl ships`: the vessels of the site's AIS feed as a station sees them, nearest first.

use apdl_api::v1;
use apdl_options::{Remote, parse_distance};

#[derive(Debug, clap::Args)]
pub struct ShipsArgs {
    #[command(flatten)]
    pub remote: Remote,
    /// Only ships within this range, with its unit: `20km`, `5000m`, `10nm`.
    #[arg(long, value_parser = parse_distance)]
    pub within: Option<f64>,
    /// One JSON object per line (the `Ships` message's fields), for scripts.
    #[arg(long)]
    pub json: bool,
}

/// A direction as a person reads it beside the mechanism's: compass bearing, clockwise
/// from true north; the mechanism's azimuth is counter-clockwise from east.
fn row(s: &v1::SeenVessel, following: u32) -> String {
    let v = s.vessel.clone().unwrap_or_default();
    let knots = |x: Option<f64>| x.map_or_else(|| "-".to_owned(), |x| format!("{x:.1}"));
    let deg = |x: Option<f64>| x.map_or_else(|| "-".to_owned(), |x| format!("{x:05.1}"));
    let track = if s.trackable { "yes".to_owned() } else { format!("no: {}", s.why_not) };
    format!(
        "{}{:<9} {:<20} {:>8.2} {:>7.1} {:>7.1} {:>6.2} {:>5} {:>5} {:>6.0} {}",
        if v.mmsi == following { "*" } else { " " },
        v.mmsi,
        if v.name.is_empty() { "-" } else { &v.name },
        s.range_m / 1000.0,
        s.bearing_deg,
        s.azimuth_rad.to_degrees(),
        s.elevation_rad.to_degrees(),
        knots(v.speed_over_ground_kn),
        deg(v.course_over_ground_deg),
        v.age_s,
        track
    )
}

pub fn ships(a: ShipsArgs) -> anyhow::Result<()> {
    let ships = a.remote.client()?.ships(a.within.unwrap_or(0.0))?;
    if a.json {
        for s in &ships.vessels {
            let v = s.vessel.clone().unwrap_or_default();
            let line = serde_json::json!({
                "mmsi": v.mmsi, "name": v.name, "call_sign": v.call_sign, "ship_type": v.ship_type,
                "range_m": s.range_m, "ground_range_m": s.ground_range_m, "bearing_deg": s.bearing_deg,
                "azimuth_rad": s.azimuth_rad, "elevation_rad": s.elevation_rad,
                "speed_over_ground_kn": v.speed_over_ground_kn, "course_over_ground_deg": v.course_over_ground_deg,
                "heading_deg": v.heading_deg, "latitude_deg": v.latitude_deg, "longitude_deg": v.longitude_deg,
                "age_s": v.age_s, "class_b": v.class_b, "trackable": s.trackable, "why_not": s.why_not,
                "following": v.mmsi == ships.following_mmsi,
            });
            println!("{line}");
        }
        return Ok(());
    }
    if ships.vessels.is_empty() {
        let why = if ships.without_position > 0 { format!(" ({} heard without a position yet)", ships.without_position) } else { String::new() };
        println!("no ships{}{why}: is `apdl ais` running and reaching this station?", a.within.map_or_else(String::new, |w| format!(" within {:.1} km", w / 1000.0)));
        return Ok(());
    }
    println!(" {:<9} {:<20} {:>8} {:>7} {:>7} {:>6} {:>5} {:>5} {:>6} TRACKABLE", "MMSI", "NAME", "RANGE km", "BRG deg", "AZ deg", "EL deg", "SOG", "COG", "AGE s");
    for s in &ships.vessels {
        println!("{}", row(s, ships.following_mmsi));
    }
    println!("BRG: compass bearing, clockwise from true north. AZ: the mechanism's azimuth, counter-clockwise from east. * followed.");
    if ships.without_position > 0 {
        println!("{} more heard without a position yet", ships.without_position);
    }
    Ok(())
}
