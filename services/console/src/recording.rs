//! `apdl record` (telemetry into MCAP with the protobuf schema, for Foxglove) and
//! `apdl plot` (PNG plots of a recording).

use std::io::BufWriter;
use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use apdl_api::sequence::SequenceGaps;
use apdl_api::{FILE_DESCRIPTOR_SET, Message, keys, v1};
use apdl_runtime::Shutdown;
use apdl_study::figures::{Panel, Series, draw};
use apdl_study::figures::palette::{BLUE, RED};
use zenoh::Wait;

use apdl_options::Remote;

use crate::remote::Quiet;

#[derive(Debug, clap::Args)]
pub struct RecordArgs {
    #[command(flatten)]
    pub remote: Remote,
    /// The MCAP file to write.
    #[arg(long)]
    pub out: PathBuf,
    /// Stop after this long (default: Ctrl-C).
    #[arg(long = "for", value_parser = humantime::parse_duration)]
    pub duration: Option<Duration>,
    /// Overwrite `--out` if it exists (without it, an existing file is refused).
    #[arg(long)]
    pub force: bool,
}

/// How many samples the recorder holds while it is slow (a minute at 1 kHz): a pause
/// loses nothing up to there. What it loses beyond that it counts and reports.
const RECORD_BUFFER: usize = 60_000;

pub fn record(a: RecordArgs) -> anyhow::Result<()> {
    anyhow::ensure!(a.force || !a.out.exists(), "{} exists: give another --out, or --force to overwrite it", a.out.display());
    let client = a.remote.client()?;
    let unit = client.unit().to_owned();
    let sub = client
        .session()
        .declare_subscriber(keys::telemetry(&unit))
        .with(zenoh::handlers::FifoChannel::new(RECORD_BUFFER))
        .wait()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    // The site's ships too, each on its own key (apdl.v1.Vessel), stamped with the station
    // time they arrived at.
    let vessels = client
        .session()
        .declare_subscriber(keys::vessel("*"))
        .with(zenoh::handlers::FifoChannel::new(10_000))
        .wait()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let file = std::fs::File::create(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let mut w = mcap::Writer::new(BufWriter::new(file))?;
    let schema = w.add_schema("apdl.v1.Telemetry", "protobuf", FILE_DESCRIPTOR_SET)?;
    let channel = w.add_channel(schema, &keys::telemetry(&unit), "protobuf", &Default::default())?;
    let vessel_schema = w.add_schema("apdl.v1.Vessel", "protobuf", FILE_DESCRIPTOR_SET)?;
    let mut vessel_channels = std::collections::HashMap::new();
    let (mut vessel_n, mut time_ns) = (0u32, 0u64);
    let shutdown = Shutdown::on_signals()?;
    let started = std::time::Instant::now();
    let mut quiet = Quiet::new(&unit);
    let mut seq = SequenceGaps::default();
    let mut n = 0u32;
    while !shutdown.requested() && a.duration.is_none_or(|d| started.elapsed() < d) {
        while let Ok(Some(v)) = vessels.try_recv() {
            if v.kind() != zenoh::sample::SampleKind::Put {
                continue;
            }
            let key = v.key_expr().as_str().to_owned();
            let id = match vessel_channels.get(&key) {
                Some(id) => *id,
                None => {
                    let id = w.add_channel(vessel_schema, &key, "protobuf", &Default::default())?;
                    vessel_channels.insert(key, id);
                    id
                }
            };
            w.write_to_known_channel(&mcap::records::MessageHeader { channel_id: id, sequence: vessel_n, log_time: time_ns, publish_time: time_ns }, &v.payload().to_bytes())?;
            vessel_n += 1;
        }
        let Ok(Some(sample)) = sub.recv_timeout(Duration::from_millis(200)) else {
            quiet.nothing();
            continue;
        };
        quiet.arrived();
        let bytes = sample.payload().to_bytes();
        let t = v1::Telemetry::decode(bytes.as_ref()).context("telemetry that is not apdl.v1.Telemetry")?;
        let lost = seq.observe(t.seq);
        if lost > 0 {
            eprintln!("lost {lost} telemetry samples before seq {} (t = {:.3} s)", t.seq, t.t_s);
        }
        time_ns = (t.t_s * 1e9) as u64;
        w.write_to_known_channel(&mcap::records::MessageHeader { channel_id: channel, sequence: n, log_time: time_ns, publish_time: time_ns }, &bytes)?;
        n += 1;
    }
    // The account goes into the file too, for whoever opens it later.
    let account: std::collections::BTreeMap<String, String> = [
        ("unit", unit.clone()),
        ("received", seq.received.to_string()),
        ("lost", seq.lost.to_string()),
        ("gaps", seq.gaps.to_string()),
        ("largest_gap", seq.largest_gap.to_string()),
        ("bridge_restarts", seq.restarts.to_string()),
    ]
    .into_iter()
    .map(|(k, v)| (k.to_owned(), v))
    .collect();
    w.write_metadata(&mcap::records::Metadata { name: "apdl.record".into(), metadata: account })?;
    w.finish()?;
    drop(w);
    if n == 0 {
        let _ = std::fs::remove_file(&a.out);
        anyhow::bail!("nothing was recorded: no telemetry from unit {unit} arrived (is the station running?); {} not written", a.out.display());
    }
    eprintln!(
        "recorded {n} telemetry samples{} to {}; lost {} in {} gaps (largest {}){}",
        if vessel_n > 0 { format!(" and {vessel_n} reports of {} ships", vessel_channels.len()) } else { String::new() },
        a.out.display(),
        seq.lost,
        seq.gaps,
        seq.largest_gap,
        if seq.restarts > 0 { format!("; the bridge restarted {} times", seq.restarts) } else { String::new() }
    );
    Ok(())
}

#[derive(Debug, clap::Args)]
pub struct PlotArgs {
    /// An MCAP file written by `apdl record`.
    pub file: PathBuf,
    /// Directory for the PNG plots.
    #[arg(long)]
    pub out: PathBuf,
}

/// Reads every apdl.v1.Telemetry message of an MCAP file.
pub fn read_telemetry(path: &PathBuf) -> anyhow::Result<Vec<v1::Telemetry>> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let mut out = Vec::new();
    let not_mcap = |e: mcap::McapError| anyhow::anyhow!("{}: not an MCAP recording ({e})", path.display());
    for m in mcap::MessageStream::new(&bytes).map_err(not_mcap)? {
        let m = m.map_err(not_mcap)?;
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
    type Field = fn(&v1::Telemetry) -> &Option<v1::Axes>;
    /// File, title, unit, the series' label, the series, its reference.
    type Figure = (&'static str, &'static str, &'static str, &'static str, Field, Option<Field>);
    let figures: [Figure; 4] = [
        ("angles.png", "Angles", "angle (rad)", "measured", |t| &t.theta, Some(|t| &t.theta_ref)),
        ("errors.png", "Tracking errors e1", "e1 (rad)", "e1 = theta - theta_ref", |t| &t.error, None),
        ("torque.png", "Torque", "torque (N m)", "commanded", |t| &t.torque_nm, None),
        ("disturbance.png", "Disturbance estimate", "d_hat (rad/s^2)", "TDDO estimate", |t| &t.disturbance_estimate, None),
    ];
    for (file, title, unit, label, value, reference) in figures {
        let panels: Vec<Panel> = (0..2)
            .map(|axis| {
                let mut series = vec![Series { label: label.into(), color: RED, dashed: false, points: get(value, axis) }];
                if let Some(r) = reference {
                    series.push(Series { label: "reference".into(), color: BLUE, dashed: true, points: get(r, axis) });
                }
                Panel::new(format!("{title}: {}", names[axis]), unit, series)
            })
            .collect();
        draw(&a.out.join(file), &format!("{title} ({})", a.file.display()), "plant time (s)", (t0, t1), 1, &panels)?;
        written.push(file);
    }
    eprintln!("wrote {} plots of {} samples to {}", written.len(), samples.len(), a.out.display());
    Ok(())
}
