//! `apdl view`: the station live in Foxglove. A Foxglove WebSocket server (the foxglove
//! SDK) that re-publishes the station's telemetry and status from Zenoh, as protobuf with
//! the `apdl.v1` descriptor set, so Foxglove decodes every field without a plugin.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use apdl_api::{FILE_DESCRIPTOR_SET, keys, v1};
use foxglove::schemas::{Color, GeoJson, LocationFix};
use apdl_runtime::Shutdown;
use foxglove::{ChannelBuilder, RawChannel, Schema, WebSocketServer};
use zenoh::Wait;

use apdl_options::Remote;

#[derive(Debug, clap::Args)]
pub struct ViewArgs {
    #[command(flatten)]
    pub remote: Remote,
    /// Where the Foxglove WebSocket server listens.
    #[arg(long, default_value = "127.0.0.1")]
    pub host: String,
    #[arg(long, default_value_t = 8765)]
    pub port: u16,
    /// Every station on the network (`apdl/*/...`), each on its own topics, instead of
    /// `--unit`.
    #[arg(long)]
    pub all: bool,
}

/// The map's topics (Foxglove's Map panel shows GeoJSON and LocationFix).
pub const MAP_SHIPS: &str = "/ais/vessels";
pub const MAP_FOLLOWED: &str = "/ais/followed";
pub const MAP_STATION: &str = "/station";

struct ShipsMap {
    ships: foxglove::Channel<GeoJson>,
    followed: foxglove::Channel<LocationFix>,
    station: foxglove::Channel<LocationFix>,
}

fn fix(latitude: f64, longitude: f64, altitude: f64, color: Color) -> LocationFix {
    LocationFix { latitude, longitude, altitude, color: Some(color), ..Default::default() }
}

impl ShipsMap {
    fn new() -> Self {
        Self { ships: foxglove::Channel::new(MAP_SHIPS), followed: foxglove::Channel::new(MAP_FOLLOWED), station: foxglove::Channel::new(MAP_STATION) }
    }

    fn log(&self, s: &v1::Ships) {
        self.station.log(&fix(s.station_latitude_deg, s.station_longitude_deg, s.station_height_m, Color { r: 0.1, g: 0.4, b: 1.0, a: 1.0 }));
        self.ships.log(&GeoJson { geojson: geojson(s).to_string() });
        let followed = s.vessels.iter().filter_map(|v| v.vessel.as_ref()).find(|v| v.mmsi == s.following_mmsi && s.following_mmsi != 0);
        if let Some(v) = followed
            && let (Some(lat), Some(lon)) = (v.latitude_deg, v.longitude_deg)
        {
            self.followed.log(&fix(lat, lon, 0.0, Color { r: 1.0, g: 0.1, b: 0.1, a: 1.0 }));
        }
    }
}

/// The ships as a GeoJSON FeatureCollection of points, each with what `apdl ships` prints.
pub fn geojson(s: &v1::Ships) -> serde_json::Value {
    let features: Vec<serde_json::Value> = s
        .vessels
        .iter()
        .filter_map(|seen| {
            let v = seen.vessel.as_ref()?;
            let (lat, lon) = (v.latitude_deg?, v.longitude_deg?);
            let name = if v.name.is_empty() { v.mmsi.to_string() } else { v.name.clone() };
            Some(serde_json::json!({
                "type": "Feature",
                "geometry": { "type": "Point", "coordinates": [lon, lat] },
                "properties": {
                    "name": name, "mmsi": v.mmsi, "range_km": seen.range_m / 1000.0, "bearing_deg": seen.bearing_deg,
                    "sog_kn": v.speed_over_ground_kn, "cog_deg": v.course_over_ground_deg, "age_s": v.age_s,
                    "trackable": seen.trackable, "followed": v.mmsi == s.following_mmsi,
                },
            }))
        })
        .collect();
    serde_json::json!({ "type": "FeatureCollection", "features": features })
}

fn channel(topic: &str, message: &str) -> anyhow::Result<Arc<RawChannel>> {
    ChannelBuilder::new(topic)
        .message_encoding("protobuf")
        .schema(Schema::new(message, "protobuf", FILE_DESCRIPTOR_SET))
        .build_raw()
        .map_err(|e| anyhow::anyhow!("Foxglove channel {topic}: {e}"))
}

pub fn view(a: ViewArgs) -> anyhow::Result<()> {
    let client = a.remote.client()?;
    let unit = if a.all { "*".to_owned() } else { client.unit().to_owned() };
    let server = WebSocketServer::new()
        .name(format!("apdl {unit}"))
        .bind(a.host.clone(), a.port)
        .start_blocking()
        .map_err(|e| anyhow::anyhow!("starting the Foxglove server on {}:{}: {e}", a.host, a.port))?;
    let arrived = Arc::new(AtomicU64::new(0));
    let mut subscribers = Vec::new();
    for (key, message) in [(keys::telemetry(&unit), "apdl.v1.Telemetry"), (keys::status(&unit), "apdl.v1.Status")] {
        // One Foxglove channel per key, made when its first sample arrives (with --all,
        // a station that comes up later gets its channels then).
        let channels: Mutex<HashMap<String, Arc<RawChannel>>> = Mutex::new(HashMap::new());
        let arrived = Arc::clone(&arrived);
        let sub = client
            .session()
            .declare_subscriber(key.clone())
            .callback(move |sample| {
                arrived.fetch_add(1, Ordering::Relaxed);
                let topic = sample.key_expr().as_str();
                let mut map = channels.lock().expect("channels");
                if !map.contains_key(topic) {
                    match channel(topic, message) {
                        Ok(ch) => {
                            map.insert(topic.to_owned(), ch);
                        }
                        Err(e) => {
                            eprintln!("{e}");
                            return;
                        }
                    }
                }
                map[topic].log(&sample.payload().to_bytes());
            })
            .wait()
            .map_err(|e| anyhow::anyhow!("subscribing to {key}: {e}"))?;
        subscribers.push(sub);
    }
    // The map: the station and the ships it sees, the followed one marked (one station only).
    let map = (!a.all).then(ShipsMap::new);
    let url = format!("ws://{}:{}", a.host, server.port());
    println!("Foxglove: open a connection to {url} (Foxglove WebSocket), or {}", server.app_url().with_websocket(url.clone()));
    println!("topics: {} (apdl.v1.Telemetry), {} (apdl.v1.Status); Ctrl-C stops", keys::telemetry(&unit), keys::status(&unit));
    if map.is_some() {
        println!("map: {MAP_SHIPS} (foxglove.GeoJSON), {MAP_FOLLOWED} and {MAP_STATION} (foxglove.LocationFix), once a second");
    }
    let shutdown = Shutdown::on_signals()?;
    let mut last = (0, Instant::now());
    let mut warned = false;
    let mut last_map = Instant::now() - Duration::from_secs(1);
    while !shutdown.requested() {
        std::thread::sleep(Duration::from_millis(200));
        if let Some(m) = &map
            && last_map.elapsed() >= Duration::from_secs(1)
        {
            last_map = Instant::now();
            // A station without a surveyed position places no ships: no map, no noise.
            if let Ok(ships) = client.ships(0.0) {
                m.log(&ships);
            }
        }
        let n = arrived.load(Ordering::Relaxed);
        if n != last.0 {
            if warned {
                eprintln!("data arrives again");
                warned = false;
            }
            last = (n, Instant::now());
        } else if !warned && last.1.elapsed() >= Duration::from_secs(3) {
            let whom = if a.all { "any station".to_owned() } else { format!("unit {unit}") };
            eprintln!("nothing from {whom} for {} s (is the station running? see `apdl status`); still serving", last.1.elapsed().as_secs());
            warned = true;
        }
    }
    drop(subscribers);
    server.stop().wait_blocking();
    Ok(())
}
