//! `apdl view`: the station live in Foxglove. A Foxglove WebSocket server (the foxglove
//! SDK) that re-publishes the station's telemetry and status from Zenoh, as protobuf with
//! the `apdl.v1` descriptor set, so Foxglove decodes every field without a plugin.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::{Duration, Instant};

use apdl_api::{FILE_DESCRIPTOR_SET, keys};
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
    let url = format!("ws://{}:{}", a.host, server.port());
    println!("Foxglove: open a connection to {url} (Foxglove WebSocket), or {}", server.app_url().with_websocket(url.clone()));
    println!("topics: {} (apdl.v1.Telemetry), {} (apdl.v1.Status); Ctrl-C stops", keys::telemetry(&unit), keys::status(&unit));
    let shutdown = Shutdown::on_signals()?;
    let mut last = (0, Instant::now());
    let mut warned = false;
    while !shutdown.requested() {
        std::thread::sleep(Duration::from_millis(200));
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
