//! `apdl bench link`: the pair's state-to-torque round trip against a bare iceoryx2
//! ping-pong of the same payloads, measured in the same run.

use std::process::Command;
use std::time::Duration;

use anyhow::Context;
use apdl_link::controller_to_plant::TorqueCommand;
use apdl_link::plant_to_controller::PlantState;
use apdl_link::{Unit, services};
use apdl_runtime::{Histogram, PercentileSummary, Shutdown, WaitMode, monotonic_ns};
use apdl_station::summary::StationSummary;

#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(subcommand)]
    what: What,
}

#[derive(Debug, clap::Subcommand)]
enum What {
    /// Round trip of the plant/controller pair vs a bare ping-pong.
    Link {
        /// Control rate of the pair, Hz.
        #[arg(long, default_value_t = 1000.0)]
        rate: f64,
        /// How long each bare ping-pong and each pair runs.
        #[arg(long = "for", value_parser = humantime::parse_duration, default_value = "10s")]
        duration: Duration,
        /// Bare ping-pong and pair in turn this many times (the ratios' median is printed).
        #[arg(long, default_value_t = 3)]
        runs: u32,
        /// `event` (both sides sleep on iceoryx2 events, as a station runs by default) or
        /// `spin` (both busy-poll: the fastest, each owning a core).
        #[arg(long, default_value = "event")]
        wait: WaitMode,
        /// Both sides' two processes on this CPU (`apdl up --loop-cpu`, the systemd
        /// units' placement); by default the kernel places them.
        #[arg(long, value_name = "CPU")]
        loop_cpu: Option<usize>,
    },
    /// Zenoh command round trip and telemetry latency beside bare Zenoh (idle, and beside a
    /// loop of the same rate); deadline misses with and without a full-rate telemetry
    /// subscriber.
    Api {
        #[arg(long, default_value_t = 1000.0)]
        rate: f64,
        #[arg(long, default_value_t = 1000)]
        queries: u64,
        /// How long each of the two station runs lasts (and each bare publication).
        #[arg(long = "for", value_parser = humantime::parse_duration, default_value = "20s")]
        duration: Duration,
    },
    /// What a secured site costs: command round trip and telemetry latency straight to a
    /// station's peer on loopback, and through a TLS router with passwords and access
    /// control (`apdl site init`), measured in the same run.
    Site {
        #[arg(long, default_value_t = 1000)]
        queries: u64,
        /// Telemetry samples to time on each path (at 100 Hz).
        #[arg(long, default_value_t = 1000)]
        samples: u64,
    },
    /// A secured site under authenticated load: clients reading gains through the router as
    /// fast as it answers, and an ESTOP every few seconds from another operator session;
    /// the router is restarted if it dies (as systemd would), and counted.
    SiteLoad {
        /// How long the load lasts.
        #[arg(long = "for", value_parser = humantime::parse_duration, default_value = "5m")]
        duration: Duration,
        /// Clients flooding the router with gain reads.
        #[arg(long, default_value_t = 3)]
        clients: u32,
        /// ESTOPs sent during the load, evenly spaced.
        #[arg(long, default_value_t = 100)]
        estops: u32,
    },
    /// A long run under load: deadline misses against the machine's floor, memory of
    /// every process every 10 s, telemetry gaps, every command answered.
    Soak {
        /// How long the load lasts, e.g. `10m`.
        #[arg(long = "for", value_parser = humantime::parse_duration, default_value = "10m")]
        duration: Duration,
        /// How long the quiet phase before it lasts.
        #[arg(long, value_parser = humantime::parse_duration, default_value = "60s")]
        quiet: Duration,
    },
    /// The AIS decoder's throughput, in this process: good sentences, noise, and the mix
    /// of the flood test (lines a second, against the 20 000 a flood sends).
    Ais {
        /// Lines to decode of each kind.
        #[arg(long, default_value_t = 1_000_000)]
        lines: u64,
    },
    /// The echo side of the bare ping-pong (started by `bench link`).
    #[command(hide = true)]
    Pong {
        #[arg(long)]
        unit: String,
        #[arg(long)]
        wait: WaitMode,
    },
}

pub fn run(a: Args) -> anyhow::Result<()> {
    match a.what {
        What::Link { rate, duration, runs, wait, loop_cpu } => link(rate, duration, runs, wait, loop_cpu),
        What::Pong { unit, wait } => pong(&Unit::new(&unit)?, wait),
        What::Api { rate, queries, duration } => api(rate, queries, duration),
        What::Soak { duration, quiet } => crate::soak::soak(duration, quiet),
        What::Site { queries, samples } => site(queries, samples),
        What::SiteLoad { duration, clients, estops } => site_load(duration, clients, estops),
        What::Ais { lines } => ais(lines),
    }
}

/// Decodes `n` lines of each feed (the test feeds, compiled in) and prints the rates.
fn ais(n: u64) -> anyhow::Result<()> {
    let lines = |bytes: &[u8]| -> Vec<String> { String::from_utf8_lossy(bytes).lines().filter(|l| !l.starts_with('#')).map(str::to_owned).collect() };
    let good = lines(include_bytes!("../../../tests/data/ais/harbour.nmea"));
    let noise = lines(include_bytes!("../../../tests/data/ais/noise.nmea"));
    let mixed: Vec<String> = good.iter().chain(&noise).cloned().collect();
    println!("{:<8} {:>12} {:>14} {:>10}", "feed", "lines", "lines/s", "ns/line");
    for (name, feed) in [("good", &good), ("noise", &noise), ("mixed", &mixed)] {
        let mut d = apdl_ais::decode::Decoder::new();
        let start = std::time::Instant::now();
        for i in 0..n {
            std::hint::black_box(d.line(&feed[i as usize % feed.len()]));
        }
        let s = start.elapsed().as_secs_f64();
        println!("{name:<8} {n:>12} {:>14.0} {:>10.0}", n as f64 / s, s * 1e9 / n as f64);
    }
    Ok(())
}

/// A count from a summary, `?` if its child wrote none.
fn count(v: Option<u64>) -> String {
    v.map_or_else(|| "?".to_owned(), |v| v.to_string())
}

fn wait_word(w: WaitMode) -> &'static str {
    match w {
        WaitMode::Spin => "spin",
        WaitMode::Event => "event",
    }
}

/// The pair against the bare transport, `runs` times in turn: each run a bare ping-pong of
/// `duration`, then the pair (with its bridge) for as long; the ratios of each run, and
/// their median. With `loop_cpu`, the ping-pong's two processes and the pair's run there.
fn link(rate: f64, duration: Duration, runs: u32, wait: WaitMode, loop_cpu: Option<usize>) -> anyhow::Result<()> {
    anyhow::ensure!(runs >= 1, "--runs must be at least 1");
    apdl_station::loop_args::check_rate(rate)?;
    if let Some(cpu) = loop_cpu {
        apdl_runtime::cpus::allowed_with(cpu).map_err(|e| anyhow::anyhow!("--loop-cpu {cpu}: {e}; nothing was started"))?;
        anyhow::ensure!(wait == WaitMode::Event, "--loop-cpu shares one core between the two sides, which requires `--wait event`; nothing was started");
    }
    let pings = (duration.as_secs_f64() * rate).round() as u64;
    let mut ratios = Vec::new();
    let placed = loop_cpu.map_or_else(|| "placed by the kernel".to_string(), |c| format!("both sides on CPU {c}"));
    println!("round trip, microseconds ({} wait, {rate} Hz, {runs} runs of {:?} each, {placed})", wait_word(wait), duration);
    println!("  {:<30} {:>9} {:>9} {:>9} {:>9} {:>9}", "", "p50", "p99", "p99.9", "max", "misses");
    let nan = PercentileSummary { p50: f64::NAN, p99: f64::NAN, p999: f64::NAN, max: f64::NAN, mean: f64::NAN };
    let mut last = None;
    for run in 1..=runs {
        let (b, bare_misses) = bare_ping_pong(rate, pings, wait, loop_cpu)?;
        let s = pair(rate, duration, wait, loop_cpu)?;
        let p = s.figures.latency_us.unwrap_or(nan);
        let row = |name: String, x: &PercentileSummary, misses: String| println!("  {name:<30} {:>9.1} {:>9.1} {:>9.1} {:>9.1} {misses:>9}", x.p50, x.p99, x.p999, x.max);
        row(format!("{run}: bare ping-pong ({pings})"), &b, bare_misses.to_string());
        row(format!("{run}: plant-controller ({})", count(s.figures.cycles)), &p, count(s.figures.deadline_misses));
        println!("  {:<30} {:>9.2} {:>9.2} {:>9.2} {:>9.2}", format!("{run}: ratio"), p.p50 / b.p50, p.p99 / b.p99, p.p999 / b.p999, p.max / b.max);
        ratios.push((p.p50 / b.p50, p.p99 / b.p99));
        last = Some(s);
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    println!(
        "  median ratio of {runs}: p50 {:.2}x, p99 {:.2}x (misses: the bare side's are its replies later than half a period)",
        median(ratios.iter().map(|r| r.0).collect()),
        median(ratios.iter().map(|r| r.1).collect())
    );
    if let Some(s) = last {
        println!("where the pair's time goes (run {runs}):");
        print!("{}", s.stages_table());
    }
    Ok(())
}

/// The bare transport with the pair's pacing: this process publishes a [`PlantState`] at
/// each period's deadline (sleeping to it with the plant's timer slack, or spinning) and
/// waits for a [`TorqueCommand`] from an echo process, nothing else. Returns the round
/// trips and how many came later than half a period (the plant's budget). With
/// `loop_cpu`, both processes run there (this one only until it returns).
fn bare_ping_pong(rate: f64, pings: u64, wait: WaitMode, loop_cpu: Option<usize>) -> anyhow::Result<(PercentileSummary, u64)> {
    let exe = std::env::current_exe()?;
    let pid = std::process::id();
    let unit = Unit::new(&format!("bench-pp-{pid}"))?;
    let mut pong = Command::new(&exe);
    pong.args(["bench", "pong", "--unit", unit.as_str(), "--wait", wait_word(wait)]);
    let _placed = match loop_cpu {
        Some(cpu) => {
            apdl_runtime::cpus::confine(&mut pong, &[cpu]);
            Some(apdl_runtime::cpus::Confined::to(&[cpu])?)
        }
        None => None,
    };
    let mut echo = pong.spawn()?;
    let node = services::node(&format!("bench-ping-{pid}"))?;
    let tx = services::state_sender(&node, &unit)?;
    let rx = services::torque_receiver(&node, &unit)?;
    apdl_runtime::clock::set_timer_slack_ns(1);
    let wake = wait == WaitMode::Event;
    let mut bare = Histogram::new();
    let mut seq = 0u64;
    // Warm-up until the echo answers.
    loop {
        tx.send(PlantState { seq, ..PlantState::default() }, wake)?;
        std::thread::sleep(Duration::from_millis(5));
        if rx.newest()?.is_some_and(|c| c.seq == seq) {
            break;
        }
        seq += 1;
    }
    let period_ns = (1e9 / rate).round() as u64;
    let start = monotonic_ns() + period_ns;
    let mut late = 0;
    for k in 0..pings {
        let deadline = start + k * period_ns;
        wait.until(deadline);
        seq += 1;
        let t0 = monotonic_ns();
        tx.send(PlantState { seq, published_ns: t0, ..PlantState::default() }, wake)?;
        loop {
            if let Some(c) = rx.try_next()?
                && c.seq == seq
            {
                break;
            }
            match wait {
                WaitMode::Spin => std::hint::spin_loop(),
                WaitMode::Event => rx.wait(Duration::from_millis(10))?,
            }
        }
        let now = monotonic_ns();
        bare.record_ns(now - t0);
        late += u64::from(now > deadline + period_ns / 2);
    }
    apdl_runtime::process::terminate(echo.id());
    let _ = echo.wait();
    Ok((bare.summary(), late))
}

/// The pair, through `apdl up` (with its bridge), and the summary it wrote.
fn pair(rate: f64, duration: Duration, wait: WaitMode, loop_cpu: Option<usize>) -> anyhow::Result<StationSummary> {
    let exe = std::env::current_exe()?;
    let pid = std::process::id();
    let summary = std::env::temp_dir().join(format!("apdl-bench-{pid}.json"));
    let spin = if wait == WaitMode::Spin { "both" } else { "none" };
    // A port nothing listens on, so a station running beside the bench is not disturbed.
    let port = std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?.port();
    let out = Command::new(&exe)
        .args(["up", "--rate", &rate.to_string(), "--for", &format!("{}ms", duration.as_millis()), "--spin", spin])
        .args(["--unit", &format!("bench-up-{pid}"), "--endpoint", &format!("tcp/127.0.0.1:{port}"), "--summary"])
        .arg(&summary)
        .args(loop_cpu.map(|c| format!("--loop-cpu={c}")))
        .stdin(std::process::Stdio::null())
        .output()?;
    anyhow::ensure!(out.status.success(), "apdl up failed: {}\n{}", out.status, String::from_utf8_lossy(&out.stderr));
    let s = StationSummary::read(&summary).context("the pair's summary")?;
    let _ = std::fs::remove_file(&summary);
    Ok(s)
}

fn pong(unit: &Unit, wait: WaitMode) -> anyhow::Result<()> {
    let shutdown = Shutdown::on_signals()?;
    let node = services::node(&format!("bench-pong-{}", std::process::id()))?;
    let rx = services::state_receiver(&node, unit)?;
    let tx = services::torque_sender(&node, unit)?;
    let wake = wait == WaitMode::Event;
    while !shutdown.requested() {
        match rx.try_next()? {
            Some(s) => tx.send(TorqueCommand { seq: s.seq, ..TorqueCommand::default() }, wake)?,
            None => match wait {
                WaitMode::Spin => std::hint::spin_loop(),
                WaitMode::Event => rx.wait(Duration::from_millis(10))?,
            },
        }
    }
    Ok(())
}

/// `apdl bench api`: command round trip and telemetry latency over Zenoh on loopback, and
/// the loop's deadline misses with and without a full-rate telemetry subscriber.
pub fn api(rate: f64, queries: u64, duration: Duration) -> anyhow::Result<()> {
    use apdl_api::{Message, keys, v1};
    use apdl_bridge::client::Client;
    use zenoh::Wait;
    apdl_station::loop_args::check_rate(rate)?;
    anyhow::ensure!(queries >= 1, "--queries must be at least 1");
    anyhow::ensure!(duration >= Duration::from_secs(1), "--for must be at least 1s (each station run and each bare publication lasts that long)");
    let exe = std::env::current_exe()?;
    let pid = std::process::id();
    let run_station = |name: &str, port: u16, telemetry_hz: f64, subscribe: bool| -> anyhow::Result<(Histogram, Histogram, Histogram, StationSummary)> {
        let unit = format!("bench-{name}-{pid}");
        let endpoint = format!("tcp/127.0.0.1:{port}");
        let summary = std::env::temp_dir().join(format!("apdl-bench-{name}-{pid}.json"));
        let mut up = Command::new(&exe)
            .args(["up", "--unit", &unit, "--endpoint", &endpoint, "--rate", &rate.to_string()])
            .args(["--telemetry-hz", &telemetry_hz.to_string(), "--for", &format!("{}ms", duration.as_millis()), "--summary"])
            .arg(&summary)
            .spawn()?;
        let client = Client::open(apdl_bridge::config::connecting(&endpoint).map_err(|e| anyhow::anyhow!("{e}"))?, &unit)?;
        client.wait_for_station(Duration::from_secs(30))?;
        let mut rtt = Histogram::new();
        let mut commands = Histogram::new();
        let mut latency = Histogram::new();
        if subscribe {
            rtt = round_trips(&client, queries)?;
            commands = setpoint_round_trips(&client, queries)?;
            let sub = client.session().declare_subscriber(keys::telemetry(&unit)).wait().map_err(|e| anyhow::anyhow!("{e}"))?;
            while let Ok(Some(s)) = sub.recv_timeout(Duration::from_secs(2)) {
                let t = v1::Telemetry::decode(s.payload().to_bytes().as_ref())?;
                latency.record_ns(monotonic_ns().saturating_sub(t.loop_time_ns));
            }
        }
        let _ = up.wait();
        let s = StationSummary::read(&summary).context("the loop summary")?;
        let _ = std::fs::remove_file(&summary);
        Ok((rtt, commands, latency, s))
    };
    let (rtt, commands, latency, with_sub) = run_station("sub", 27861, rate, true)?;
    let (_, _, _, without) = run_station("nosub", 27862, 1.0, false)?;
    // The anchor, in the same run: bare Zenoh on the same transport and version, on the
    // idle machine and again beside a loop of the same rate (no bridge): the station's
    // telemetry is only ever measured with its loop on the same two cores.
    let samples = (duration.as_secs_f64() * 1000.0) as u64;
    let (bare_get, bare_pub) = bare_zenoh(27864, queries, samples)?;
    let (_, loaded_pub) = beside_a_loop(&exe, rate, duration, || bare_zenoh(27870, 0, samples))?;
    let (r, c, l, bg, bp, lp) = (rtt.summary(), commands.summary(), latency.summary(), bare_get.summary(), bare_pub.summary(), loaded_pub.summary());
    println!("Zenoh on loopback, microseconds ({rate} Hz loop)");
    println!("  {:<40} {:>9} {:>9} {:>9} {:>9}", "", "p50", "p99", "p99.9", "max");
    let row = |name: String, x: &apdl_runtime::PercentileSummary| println!("  {name:<40} {:>9.1} {:>9.1} {:>9.1} {:>9.1}", x.p50, x.p99, x.p999, x.max);
    row(format!("tune get round trip ({queries} gets)"), &r);
    row(format!("setpoint round trip ({queries})"), &c);
    row("bare Zenoh get, answered at once".into(), &bg);
    row(format!("telemetry latency ({} samples)", latency.count()), &l);
    // The bridge's share: the controller's sample waking it, and its encoding and put
    // (over the whole run, every sample published, not only those subscribed to).
    for s in with_sub.stages.iter().filter(|s| s.name.starts_with("bridge")) {
        row(format!("  in it, whole run: {}", s.name), &s.us);
    }
    row(format!("bare Zenoh publication, 1 kHz ({})", bare_pub.count()), &bp);
    row(format!("the same beside a {rate} Hz loop ({})", loaded_pub.count()), &lp);
    let period_us = 1e6 / rate;
    println!(
        "  ratios to bare: tune get {:.2}x / {:.2}x, telemetry {:.2}x / {:.2}x, beside a loop {:.2}x / {:.2}x (p50 / p99); setpoint minus bare get: {:+.0} / {:+.0} us, against half a period / a period ({:.0} / {:.0} us)",
        r.p50 / bg.p50,
        r.p99 / bg.p99,
        l.p50 / bp.p50,
        l.p99 / bp.p99,
        l.p50 / lp.p50,
        l.p99 / lp.p99,
        c.p50 - bg.p50,
        c.p99 - bg.p99,
        period_us / 2.0,
        period_us
    );
    println!(
        "  deadline misses: {} of {} with a {rate} Hz telemetry subscriber, {} of {} with 1 Hz telemetry and none",
        count(with_sub.figures.deadline_misses),
        count(with_sub.figures.cycles),
        count(without.figures.deadline_misses),
        count(without.figures.cycles)
    );
    Ok(())
}

/// `measure` run while a station's plant and controller run at `rate` (no bridge).
fn beside_a_loop<T>(exe: &std::path::Path, rate: f64, duration: Duration, measure: impl FnOnce() -> anyhow::Result<T>) -> anyhow::Result<T> {
    let unit = format!("bench-load-{}", std::process::id());
    let mut up = Command::new(exe)
        .args(["up", "--unit", &unit, "--no-bridge", "--rate", &rate.to_string(), "--for", &format!("{}ms", (duration + Duration::from_secs(30)).as_millis())])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()?;
    let result = first_torque(&unit, &mut up).and_then(|()| measure());
    apdl_runtime::process::terminate(up.id());
    let _ = up.wait();
    result
}

/// Waits for the first torque of `unit`'s controller: its loop runs, plant and controller
/// (30 s at most, or until `up` ends).
fn first_torque(unit: &str, up: &mut std::process::Child) -> anyhow::Result<()> {
    let node = services::node(&format!("apdl-bench-watch-{}", std::process::id()))?;
    let torques = services::torque_receiver(&node, &Unit::new(unit)?)?;
    let deadline = std::time::Instant::now() + Duration::from_secs(30);
    while torques.try_next()?.is_none() {
        if let Some(status) = up.try_wait()? {
            anyhow::bail!("the loop to measure beside stopped at once ({status})");
        }
        anyhow::ensure!(std::time::Instant::now() < deadline, "the loop to measure beside answered no state in 30 s");
        std::thread::sleep(Duration::from_millis(10));
    }
    Ok(())
}

/// `n` setpoint round trips, each a small move the controller takes (waiting for its cycle).
fn setpoint_round_trips(client: &apdl_bridge::client::Client, n: u64) -> anyhow::Result<Histogram> {
    use apdl_api::v1;
    let mut rtt = Histogram::new();
    for k in 0..n {
        let pitch = if k % 2 == 0 { 0.5005 } else { 0.5 };
        let sp = v1::Setpoint { kind: Some(v1::setpoint::Kind::Angles(v1::Angles { azimuth_rad: 0.0, pitch_rad: pitch })) };
        let t0 = monotonic_ns();
        let r = client.setpoint(&sp)?;
        rtt.record_ns(monotonic_ns() - t0);
        anyhow::ensure!(r.accepted, "a bench setpoint was refused: {}", r.error);
    }
    Ok(rtt)
}

/// Bare Zenoh on loopback TCP `port`: `gets` express round trips to a queryable that answers at once, and
/// the latency of `samples` 200-byte publications at 1 kHz.
fn bare_zenoh(port: u16, gets: u64, samples: u64) -> anyhow::Result<(Histogram, Histogram)> {
    use zenoh::Wait;
    let zerr = |e: zenoh::Error| anyhow::anyhow!("{e}");
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let server = zenoh::open(apdl_bridge::config::listening(&endpoint).map_err(zerr)?).wait().map_err(zerr)?;
    let client = zenoh::open(apdl_bridge::config::connecting(&endpoint).map_err(zerr)?).wait().map_err(zerr)?;
    let _q = server
        .declare_queryable("bench/bare/q")
        .callback(|q| {
            let _ = q.reply(q.key_expr().clone(), vec![0u8; 64]).wait();
        })
        .wait()
        .map_err(zerr)?;
    let sub = client.declare_subscriber("bench/bare/t").wait().map_err(zerr)?;
    let publisher = server.declare_publisher("bench/bare/t").wait().map_err(zerr)?;
    // Until the two see each other.
    while client.get("bench/bare/q").timeout(Duration::from_secs(1)).wait().map_err(zerr)?.recv().is_err() {}
    let mut get = Histogram::new();
    for _ in 0..gets {
        let t0 = monotonic_ns();
        // Express, as the station's client sends its gets.
        let replies = client.get("bench/bare/q").express(true).timeout(Duration::from_secs(1)).wait().map_err(zerr)?;
        if replies.recv().is_ok() {
            get.record_ns(monotonic_ns() - t0);
        }
    }
    // Received on its own thread, as the station's subscriber is, so no sample waits for a put.
    let receiver = std::thread::spawn(move || {
        let mut latency = Histogram::new();
        while let Ok(Some(s)) = sub.recv_timeout(Duration::from_secs(2)) {
            let bytes = s.payload().to_bytes();
            let sent = u64::from_le_bytes(bytes[..8].try_into().unwrap_or_default());
            latency.record_ns(monotonic_ns().saturating_sub(sent));
        }
        latency
    });
    let mut next = monotonic_ns();
    for _ in 0..samples {
        next += 1_000_000;
        apdl_runtime::sleep_until_ns(next);
        let mut payload = vec![0u8; 200];
        payload[..8].copy_from_slice(&monotonic_ns().to_le_bytes());
        publisher.put(payload).wait().map_err(zerr)?;
    }
    let latency = receiver.join().map_err(|_| anyhow::anyhow!("the bare subscriber panicked"))?;
    Ok((get, latency))
}

/// `n` round trips of `tune get`.
fn round_trips(client: &apdl_bridge::client::Client, n: u64) -> anyhow::Result<Histogram> {
    let mut rtt = Histogram::new();
    for _ in 0..n {
        let t0 = monotonic_ns();
        client.query(&apdl_api::keys::gains(client.unit()), None)?;
        rtt.record_ns(monotonic_ns() - t0);
    }
    Ok(rtt)
}

/// A fresh secured site for bench `name` in the temporary folder: clients on `port`,
/// stations on `port + 1`, one station. Returns its folder and the station's unit.
fn bench_site(name: &str, port: u16) -> anyhow::Result<(std::path::PathBuf, String)> {
    let pid = std::process::id();
    let dir = std::env::temp_dir().join(format!("apdl-bench-{name}-{pid}"));
    let _ = std::fs::remove_dir_all(&dir);
    let unit = format!("bench-{name}-{pid}");
    let init = Command::new(std::env::current_exe()?)
        .args(["site", "init"])
        .arg(&dir)
        .args(["--router-host", "127.0.0.1", "--port", &port.to_string(), "--station-port", &(port + 1).to_string(), "--station", &unit])
        .stdout(std::process::Stdio::null())
        .status()?;
    anyhow::ensure!(init.success(), "apdl site init failed");
    Ok((dir, unit))
}

/// `apdl bench site`: the same station reached two ways, in one run.
fn site(queries: u64, samples: u64) -> anyhow::Result<()> {
    use apdl_api::{Message, keys, v1};
    use apdl_bridge::client::Client;
    use zenoh::Wait;
    let exe = std::env::current_exe()?;
    let (port, router_port) = (27864u16, 27865u16);
    let (dir, unit) = bench_site("site", router_port)?;
    let mut procs = Vec::new();
    let result = (|| -> anyhow::Result<[(Histogram, Histogram); 2]> {
        let measure = |client: &Client| -> anyhow::Result<(Histogram, Histogram)> {
            client.wait_for_station(Duration::from_secs(30))?;
            let rtt = round_trips(client, queries)?;
            let mut latency = Histogram::new();
            let sub = client.session().declare_subscriber(keys::telemetry(client.unit())).wait().map_err(|e| anyhow::anyhow!("{e}"))?;
            while latency.count() < samples {
                let s = sub.recv_timeout(Duration::from_secs(5)).map_err(|e| anyhow::anyhow!("{e}"))?.context("telemetry stopped")?;
                let t = v1::Telemetry::decode(s.payload().to_bytes().as_ref())?;
                latency.record_ns(monotonic_ns().saturating_sub(t.loop_time_ns));
            }
            Ok((rtt, latency))
        };
        // Straight: the station's bridge listens on loopback, the client connects to it.
        let endpoint = format!("tcp/127.0.0.1:{port}");
        procs.push(Command::new(&exe).args(["up", "--unit", &unit, "--endpoint", &endpoint]).stderr(std::process::Stdio::null()).spawn()?);
        let direct = measure(&Client::open(apdl_bridge::config::connecting(&endpoint).map_err(|e| anyhow::anyhow!("{e}"))?, &unit)?)?;
        for mut p in procs.drain(..) {
            apdl_runtime::process::terminate(p.id());
            let _ = p.wait();
        }
        // Through the site: station and client each reach the router over TLS.
        procs.push(Command::new(&exe).arg("router").arg("--zenoh-config").arg(dir.join("router.json5")).stderr(std::process::Stdio::null()).spawn()?);
        std::thread::sleep(Duration::from_millis(500));
        let station = dir.join(format!("station-{unit}.json5"));
        procs.push(Command::new(&exe).args(["up", "--unit", &unit, "--zenoh-config"]).arg(&station).stderr(std::process::Stdio::null()).spawn()?);
        let config = zenoh::Config::from_file(dir.join("operator.json5")).map_err(|e| anyhow::anyhow!("{e}"))?;
        let routed = measure(&Client::open(config, &unit)?)?;
        Ok([direct, routed])
    })();
    for mut p in procs {
        apdl_runtime::process::terminate(p.id());
        let _ = p.wait();
    }
    let _ = std::fs::remove_dir_all(&dir);
    let [(d_rtt, d_lat), (r_rtt, r_lat)] = result?;
    let (a, b, c, d) = (d_rtt.summary(), r_rtt.summary(), d_lat.summary(), r_lat.summary());
    println!("A station straight on loopback vs through a TLS router with passwords and access control, microseconds");
    println!("  {:<44} {:>9} {:>9} {:>9} {:>9}", "", "p50", "p99", "p99.9", "max");
    for (what, s) in [
        (format!("command round trip, straight ({queries} gets)"), &a),
        ("command round trip, through the site".to_owned(), &b),
        (format!("telemetry latency, straight ({samples} samples)"), &c),
        ("telemetry latency, through the site".to_owned(), &d),
    ] {
        println!("  {:<44} {:>9.1} {:>9.1} {:>9.1} {:>9.1}", what, s.p50, s.p99, s.p999, s.max);
    }
    println!("  {:<44} {:>9.2} {:>9.2} {:>9.2} {:>9.2}", "ratio, command round trip", b.p50 / a.p50, b.p99 / a.p99, b.p999 / a.p999, b.max / a.max);
    println!("  {:<44} {:>9.2} {:>9.2} {:>9.2} {:>9.2}", "ratio, telemetry latency", d.p50 / c.p50, d.p99 / c.p99, d.p999 / c.p999, d.max / c.max);
    Ok(())
}

/// `apdl bench site-load`: `clients` operator sessions read the station's gains through
/// the router in a loop while another session sends `estops` ESTOPs (each followed by RUN)
/// over `duration`. Prints the query rate, every ESTOP's outcome, the router's memory and
/// how often it had to be restarted.
fn site_load(duration: Duration, clients: u32, estops: u32) -> anyhow::Result<()> {
    use apdl_api::v1;
    use apdl_bridge::client::Client;
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
    anyhow::ensure!(estops >= 1 && clients >= 1, "--clients and --estops must be at least 1");
    let exe = std::env::current_exe()?;
    let pid = std::process::id();
    let (dir, unit) = bench_site("site-load", 27867)?;
    let router_log = dir.join("router.log");
    let start_router = || -> std::io::Result<std::process::Child> {
        let log = std::fs::OpenOptions::new().create(true).append(true).open(&router_log)?;
        Command::new(&exe).arg("router").arg("--zenoh-config").arg(dir.join("router.json5")).stderr(log).spawn()
    };
    let mut router = start_router()?;
    let mut station = Command::new(&exe).args(["up", "--unit", &unit, "--zenoh-config"]).arg(dir.join(format!("station-{unit}.json5"))).stderr(std::process::Stdio::null()).spawn()?;
    let result = (|| -> anyhow::Result<()> {
        let config = || zenoh::Config::from_file(dir.join("operator.json5")).map_err(|e| anyhow::anyhow!("{e}"));
        let deadline = std::time::Instant::now() + Duration::from_secs(30);
        let commander = loop {
            match Client::open(config()?, &unit) {
                Ok(c) => break c,
                Err(e) if std::time::Instant::now() > deadline => anyhow::bail!("no session through the router: {e}"),
                Err(_) => std::thread::sleep(Duration::from_millis(300)),
            }
        };
        commander.wait_for_station(Duration::from_secs(30))?;
        let stop = Arc::new(AtomicBool::new(false));
        let (answered, failed) = (Arc::new(AtomicU64::new(0)), Arc::new(AtomicU64::new(0)));
        let readers: Vec<_> = (0..clients)
            .map(|_| {
                let (stop, answered, failed) = (Arc::clone(&stop), Arc::clone(&answered), Arc::clone(&failed));
                let c = Client::open(config()?, &unit)?;
                Ok(std::thread::spawn(move || {
                    while !stop.load(Ordering::Relaxed) {
                        let n = if c.gains().is_ok() { &answered } else { &failed };
                        n.fetch_add(1, Ordering::Relaxed);
                    }
                }))
            })
            .collect::<anyhow::Result<_>>()?;
        println!("site under load: {clients} operators reading gains through the TLS router, {estops} ESTOPs over {:?}", duration);
        let started = std::time::Instant::now();
        let gap = duration / estops;
        let (mut acked, mut slowest, mut restarts, mut rss_max) = (0u32, Duration::ZERO, 0u32, 0.0f64);
        for k in 0..estops {
            std::thread::sleep((gap * k).saturating_sub(started.elapsed()));
            if let Some(status) = router.try_wait()? {
                restarts += 1;
                let said = std::fs::read_to_string(&router_log).unwrap_or_default();
                let last = said.lines().find(|l| l.contains("panicked") || l.contains("memory allocation")).or_else(|| said.lines().rev().find(|l| !l.trim().is_empty())).unwrap_or("").to_owned();
                let _ = std::fs::copy(&router_log, std::env::temp_dir().join(format!("apdl-bench-router-{pid}-{restarts}.log")));
                println!("  {:>6.1} s: the router exited ({status}: {last}); restarted", started.elapsed().as_secs_f64());
                router = start_router()?;
            }
            rss_max = rss_max.max(crate::soak::rss_mb(router.id()).unwrap_or(0.0));
            let t = std::time::Instant::now();
            let (answer, attempts) = commander.estop(Duration::from_secs(5));
            let took = t.elapsed();
            match answer {
                Ok(r) if r.accepted && r.mode == v1::Mode::Estop as i32 => {
                    acked += 1;
                    slowest = slowest.max(took);
                }
                Ok(r) => println!("  ESTOP {k}: refused after {attempts} attempts: {}", r.error),
                Err(e) => println!("  ESTOP {k}: no answer in {took:?} ({attempts} attempts): {e}"),
            }
            let _ = commander.mode(v1::Mode::Run);
        }
        stop.store(true, Ordering::Relaxed);
        for r in readers {
            let _ = r.join();
        }
        let secs = started.elapsed().as_secs_f64();
        let (a, f) = (answered.load(Ordering::Relaxed), failed.load(Ordering::Relaxed));
        println!("  gain reads: {a} answered ({:.0}/s in all), {f} failed", a as f64 / secs);
        println!("  ESTOPs: {acked} of {estops} acknowledged by the station, the slowest in {:.0} ms", slowest.as_secs_f64() * 1e3);
        println!("  router: {restarts} restarts, resident memory at most {rss_max:.0} MB");
        Ok(())
    })();
    for p in [&mut station, &mut router] {
        apdl_runtime::process::terminate(p.id());
        let _ = p.wait();
    }
    let _ = std::fs::remove_dir_all(&dir);
    result
}

