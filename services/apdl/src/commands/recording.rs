//! `apdl record` (telemetry into MCAP with the protobuf schema, for Foxglove) and
//! `apdl plot` (PNG plots of a recording).

use std::io::BufWriter;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use apdl_api::{FILE_DESCRIPTOR_SET, Message, keys, v1};
use apdl_runtime::Shutdown;
use apdl_study::figures::{Panel, Series, draw};
use apdl_study::figures::palette::{BLUE, RED};
use zenoh::Wait;

use super::remote::Remote;

#[derive(Debug, clap::Args)]
pub struct RecordArgs {
    #[command(flatten)]
    pub remote: Remote,
    #[arg(long)]
    pub out: PathBuf,
    /// Stop after this long (default: Ctrl-C).
    #[arg(long = "for", value_parser = humantime::parse_duration)]
    pub duration: Option<Duration>,
}

pub fn record(a: RecordArgs) -> anyhow::Result<()> {
    let client = a.remote.client()?;
    let sub = client.session().declare_subscriber(keys::telemetry(client.unit())).wait().map_err(|e| anyhow::anyhow!("{e}"))?;
    let file = std::fs::File::create(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let mut w = mcap::Writer::new(BufWriter::new(file))?;
    let schema = w.add_schema("apdl.v1.Telemetry", "protobuf", FILE_DESCRIPTOR_SET)?;
    let channel = w.add_channel(schema, &keys::telemetry(client.unit()), "protobuf", &Default::default())?;
    let shutdown = Shutdown::on_signals()?;
    let started = std::time::Instant::now();
    let mut n = 0u32;
    while !shutdown.requested() && a.duration.is_none_or(|d| started.elapsed() < d) {
        let Ok(Some(sample)) = sub.recv_timeout(Duration::from_millis(200)) else { continue };
        let bytes = sample.payload().to_bytes();
        let t = v1::Telemetry::decode(bytes.as_ref()).context("telemetry that is not apdl.v1.Telemetry")?;
        let time_ns = (t.t_s * 1e9) as u64;
        w.write_to_known_channel(&mcap::records::MessageHeader { channel_id: channel, sequence: n, log_time: time_ns, publish_time: time_ns }, &bytes)?;
        n += 1;
    }
    w.finish()?;
    eprintln!("recorded {n} telemetry samples to {}", a.out.display());
    Ok(())
}

#[derive(Debug, clap::Args)]
pub struct PlotArgs {
    /// An MCAP file written by `apdl record`.
    pub file: PathBuf,
    #[arg(long)]
    pub out: PathBuf,
}

/// Reads every apdl.v1.Telemetry message of an MCAP file.
pub fn read_telemetry(path: &PathBuf) -> anyhow::Result<Vec<v1::Telemetry>> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let mut out = Vec::new();
    for m in mcap::MessageStream::new(&bytes)? {
        let m = m?;
        if m.channel.schema.as_ref().is_some_and(|s| s.name == "apdl.v1.Telemetry") {
            out.push(v1::Telemetry::decode(m.data.as_ref())?);
        }
    }
    Ok(out)
}

pub fn plot(a: PlotArgs) -> anyhow::Result<()> {
    let samples = read_telemetry(&a.file)?;
    anyhow::ensure!(!samples.is_empty(), "{}: no apdl.v1.Telemetry messages", a.file.display());
    std::fs::create_dir_all(&a.out)?;
    let get = |f: fn(&v1::Telemetry) -> &Option<v1::Axes>, axis: usize| -> Vec<(f64, f64)> {
        samples.iter().filter_map(|t| f(t).as_ref().map(|v| (t.t_s, if axis == 0 { v.azimuth } else { v.pitch }))).collect()
    };
    let t0 = samples.first().map_or(0.0, |t| t.t_s);
    let t1 = samples.last().map_or(1.0, |t| t.t_s).max(t0 + 1e-3);
    let names = ["azimuth", "pitch"];
    let mut written = Vec::new();
    for (file, title, unit, value, reference) in [
        ("angles.png", "Angles", "angle (rad)", (|t: &v1::Telemetry| &t.theta) as fn(&v1::Telemetry) -> &Option<v1::Axes>, Some((|t: &v1::Telemetry| &t.theta_ref) as fn(&v1::Telemetry) -> &Option<v1::Axes>)),
        ("errors.png", "Tracking errors e1", "e1 (rad)", |t: &v1::Telemetry| &t.error, None),
        ("torque.png", "Torque", "torque (N m)", |t: &v1::Telemetry| &t.torque_nm, None),
        ("disturbance.png", "Disturbance estimate", "d_hat (rad/s^2)", |t: &v1::Telemetry| &t.disturbance_estimate, None),
    ] {
        let panels: Vec<Panel> = (0..2)
            .map(|axis| {
                let mut series = vec![Series { label: "measured".into(), color: RED, dashed: false, points: get(value, axis) }];
                if let Some(r) = reference {
                    series.push(Series { label: "reference".into(), color: BLUE, dashed: true, points: get(r, axis) });
                }
                Panel { title: format!("{title}: {}", names[axis]), y_label: unit.into(), series, markers: Vec::new() }
            })
            .collect();
        draw(&a.out.join(file), &format!("{title} ({})", a.file.display()), "plant time (s)", (t0, t1), 1, &panels)?;
        written.push(file);
    }
    eprintln!("wrote {} plots of {} samples to {}", written.len(), samples.len(), a.out.display());
    Ok(())
}
