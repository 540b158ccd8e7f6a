//! `apdl bench soak`: a station at 1 kHz under load for a long time. A quiet phase, then
//! the load: a full-rate telemetry subscriber and three clients at 300 commands/s each,
//! half of them invalid. It reports deadline misses against a bare sleep loop measured in
//! the same run (the machine's floor), the resident memory of every process every 10 s,
//! telemetry gaps, and every command's answer with its round trip.

use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};

use anyhow::Context;
use apdl_api::sequence::SequenceGaps;
use apdl_api::{Message, keys, v1};
use apdl_bridge::client::Client;
use apdl_runtime::{Histogram, monotonic_ns, sleep_until_ns};
use apdl_station::summary::StationSummary;
use zenoh::Wait;

/// Clients and their rate.
const CLIENTS: usize = 3;
const COMMANDS_PER_S: f64 = 300.0;

/// Wake-ups this late, periods, are what the drive's watchdog (5 periods) would see.
const STALL_PERIODS: u64 = 5;

/// A bare loop sleeping to absolute 1 ms deadlines: wake-ups later than half a period, and
/// those [`STALL_PERIODS`] late.
fn floor_loop(stop: Arc<AtomicBool>, late: Arc<AtomicU64>, wakes: Arc<AtomicU64>, stalls: Arc<AtomicU64>) -> std::thread::JoinHandle<()> {
    std::thread::spawn(move || {
        apdl_runtime::clock::set_timer_slack_ns(1);
        let period = 1_000_000;
        let mut deadline = monotonic_ns() + period;
        while !stop.load(Ordering::Relaxed) {
            sleep_until_ns(deadline);
            let overshoot = monotonic_ns().saturating_sub(deadline);
            if overshoot > period / 2 {
                late.fetch_add(1, Ordering::Relaxed);
            }
            if overshoot >= STALL_PERIODS * period {
                stalls.fetch_add(1, Ordering::Relaxed);
            }
            wakes.fetch_add(1, Ordering::Relaxed);
            deadline += period;
            // Like the plant: no replay of missed periods.
            let now = monotonic_ns();
            if now > deadline {
                deadline = now - (now - deadline) % period + period;
            }
        }
    })
}

pub(crate) fn rss_mb(pid: u32) -> Option<f64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let kb: f64 = s.lines().find(|l| l.starts_with("VmRSS:"))?.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb / 1024.0)
}

/// One client's commands: even ones valid, odd ones each a different kind of invalid.
fn command(k: u64, unit: &str) -> (String, Vec<u8>, bool) {
    let angles = |a: f64, p: f64| v1::Setpoint { kind: Some(v1::setpoint::Kind::Angles(v1::Angles { azimuth_rad: a, pitch_rad: p })) }.encode_to_vec();
    let valid = k.is_multiple_of(2);
    if valid {
        return (keys::setpoint(unit), angles(0.002 * (k % 7) as f64, 0.5 + 0.002 * (k % 5) as f64), true);
    }
    match (k / 2) % 5 {
        0 => (keys::setpoint(unit), angles(f64::NAN, 0.5), false),
        1 => (keys::setpoint(unit), angles(0.0, 4.0), false),
        2 => (keys::setpoint(unit), vec![0xff, 0x01, 0x02], false),
        3 => (keys::mode(unit), v1::ModeRequest { mode: 42 }.encode_to_vec(), false),
        _ => (keys::gains(unit), vec![0x0a, 0x03, 0x0a, 0x01, 0x00], false),
    }
}

#[derive(Default)]
struct ClientTally {
    sent: u64,
    answered: u64,
    accepted_valid: u64,
    refused_invalid: u64,
    unexpected: u64,
    /// What the first unexpected answer said.
    first_unexpected: Option<String>,
    rtt: Histogram,
}

fn client_loop(endpoint: String, unit: String, stop: Arc<AtomicBool>, seed: u64) -> std::thread::JoinHandle<ClientTally> {
    std::thread::spawn(move || {
        let client = Client::open(apdl_bridge::config::connecting(&endpoint).expect("config"), &unit).expect("client");
        let mut tally = ClientTally::default();
        let period_ns = (1e9 / COMMANDS_PER_S) as u64;
        let mut next = monotonic_ns();
        let mut k = seed;
        while !stop.load(Ordering::Relaxed) {
            let (key, payload, valid) = command(k, &unit);
            k += 1;
            let t0 = monotonic_ns();
            tally.sent += 1;
            if let Ok(r) = client.raw_command(key, payload) {
                tally.rtt.record_ns(monotonic_ns() - t0);
                tally.answered += 1;
                match (valid, r.accepted) {
                    (true, true) => tally.accepted_valid += 1,
                    (false, false) if !r.error.is_empty() => tally.refused_invalid += 1,
                    _ => {
                        tally.unexpected += 1;
                        let said = if r.accepted { format!("accepted: {}", r.message) } else { format!("refused: {}", r.error) };
                        tally.first_unexpected.get_or_insert(format!("{} {said}", if valid { "valid" } else { "invalid" }));
                    }
                }
            }
            next += period_ns;
            let now = monotonic_ns();
            if now < next {
                sleep_until_ns(next);
            } else {
                next = now;
            }
        }
        tally
    })
}

struct Phase {
    misses: u64,
    cycles: u64,
    floor_late: u64,
    floor_wakes: u64,
}

pub fn soak(duration: Duration, quiet: Duration) -> anyhow::Result<()> {
    let exe = std::env::current_exe()?;
    let pid = std::process::id();
    let unit = format!("soak-{pid}");
    let endpoint = "tcp/127.0.0.1:27863".to_owned();
    let summary = std::env::temp_dir().join(format!("apdl-soak-{pid}.json"));
    let mut up = Command::new(&exe).args(["up", "--unit", &unit, "--endpoint", &endpoint, "--telemetry-hz", "1000", "--summary"]).arg(&summary).spawn()?;
    let up_pid = up.id();
    let floor_stalls = Arc::new(AtomicU64::new(0));
    let result = (|| -> anyhow::Result<()> {
        let client = Client::open(apdl_bridge::config::connecting(&endpoint).map_err(|e| anyhow::anyhow!("{e}"))?, &unit)?;
        client.wait_for_station(Duration::from_secs(30))?;
        // A ring, not a FIFO: a full FIFO would block the session's other subscribers.
        let status = client
            .session()
            .declare_subscriber(keys::status(&unit))
            .with(zenoh::handlers::RingChannel::new(4))
            .wait()
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        let loop_counts = || -> anyhow::Result<(u64, u64)> {
            while status.try_recv().ok().flatten().is_some() {}
            let s = status.recv_timeout(Duration::from_secs(3)).ok().flatten().context("no status")?;
            let s = v1::Status::decode(s.payload().to_bytes().as_ref())?;
            Ok((s.deadline_misses, s.cycles))
        };
        let floor_stop = Arc::new(AtomicBool::new(false));
        let (late, wakes) = (Arc::new(AtomicU64::new(0)), Arc::new(AtomicU64::new(0)));
        let floor = floor_loop(Arc::clone(&floor_stop), Arc::clone(&late), Arc::clone(&wakes), Arc::clone(&floor_stalls));
        let mut procs: Vec<(&str, u32)> = vec![("up", up_pid)];
        for role in ["plant", "controller", "bridge"] {
            procs.push((role, apdl_runtime::process::child_of(up_pid, role).with_context(|| format!("no {role} process"))?));
        }
        procs.push(("soak", pid));
        let snapshot = |from: (u64, u64, u64, u64)| -> anyhow::Result<Phase> {
            let (m, c) = loop_counts()?;
            Ok(Phase { misses: m - from.0, cycles: c - from.1, floor_late: late.load(Ordering::Relaxed) - from.2, floor_wakes: wakes.load(Ordering::Relaxed) - from.3 })
        };
        let mark = || -> anyhow::Result<(u64, u64, u64, u64)> {
            let (m, c) = loop_counts()?;
            Ok((m, c, late.load(Ordering::Relaxed), wakes.load(Ordering::Relaxed)))
        };
        let print_rss = |t: Duration, phase: &str| {
            let rss: Vec<String> = procs.iter().map(|(n, p)| format!("{n} {:.1}", rss_mb(*p).unwrap_or(f64::NAN))).collect();
            println!("  {:>6.0} s {phase:<6} resident MB: {}", t.as_secs_f64(), rss.join(", "));
        };
        println!("soak: 1 kHz loop, 1 kHz telemetry; quiet {} s, then {} s of load", quiet.as_secs(), duration.as_secs());
        let started = Instant::now();
        // Quiet.
        let from = mark()?;
        while started.elapsed() < quiet {
            print_rss(started.elapsed(), "quiet");
            std::thread::sleep(Duration::from_secs(10).min(quiet.saturating_sub(started.elapsed())).max(Duration::from_millis(10)));
        }
        let quiet_phase = snapshot(from)?;
        // Load: the subscriber and the clients.
        let sub = client
            .session()
            .declare_subscriber(keys::telemetry(&unit))
            .with(zenoh::handlers::FifoChannel::new(60_000))
            .wait()
            .map_err(|e| anyhow::anyhow!("{e}"))?;
        let stop = Arc::new(AtomicBool::new(false));
        let gaps = {
            let stop = Arc::clone(&stop);
            std::thread::spawn(move || {
                let mut g = SequenceGaps::default();
                let mut latency = Histogram::new();
                while !stop.load(Ordering::Relaxed) {
                    if let Ok(Some(s)) = sub.recv_timeout(Duration::from_millis(100))
                        && let Ok(t) = v1::Telemetry::decode(s.payload().to_bytes().as_ref())
                    {
                        latency.record_ns(monotonic_ns().saturating_sub(t.loop_time_ns));
                        g.observe(t.seq);
                    }
                }
                (g, latency)
            })
        };
        let clients: Vec<_> = (0..CLIENTS).map(|i| client_loop(endpoint.clone(), unit.clone(), Arc::clone(&stop), i as u64 * 1000)).collect();
        let from = mark()?;
        let load_start = Instant::now();
        while load_start.elapsed() < duration {
            print_rss(started.elapsed(), "load");
            std::thread::sleep(Duration::from_secs(10).min(duration.saturating_sub(load_start.elapsed())).max(Duration::from_millis(10)));
        }
        print_rss(started.elapsed(), "load");
        let load_phase = snapshot(from)?;
        stop.store(true, Ordering::Relaxed);
        let tallies: Vec<ClientTally> = clients.into_iter().map(|c| c.join().expect("client")).collect();
        let (g, latency) = gaps.join().expect("subscriber");
        floor_stop.store(true, Ordering::Relaxed);
        floor.join().expect("floor loop");

        let mut rtt = Histogram::new();
        let (mut sent, mut answered, mut ok_valid, mut refused, mut unexpected) = (0, 0, 0, 0, 0);
        for t in &tallies {
            sent += t.sent;
            answered += t.answered;
            ok_valid += t.accepted_valid;
            refused += t.refused_invalid;
            unexpected += t.unexpected;
            if let Some(u) = &t.first_unexpected {
                println!("unexpected answer: {u}");
            }
            rtt.merge(&t.rtt);
        }
        let r = rtt.summary();
        let l = latency.summary();
        let pct = |a: u64, b: u64| if b == 0 { f64::NAN } else { 100.0 * a as f64 / b as f64 };
        println!("deadline misses (periods whose torque came after half a period; floor: a bare 1 ms sleep loop, same run)");
        for (name, p) in [("quiet", &quiet_phase), ("load", &load_phase)] {
            println!(
                "  {name:<6} station {} of {} ({:.3} %) | floor {} of {} ({:.3} %) | ratio {:.2}",
                p.misses,
                p.cycles,
                pct(p.misses, p.cycles),
                p.floor_late,
                p.floor_wakes,
                pct(p.floor_late, p.floor_wakes),
                pct(p.misses, p.cycles) / pct(p.floor_late, p.floor_wakes)
            );
        }
        println!("telemetry at 1 kHz under load: {} received, {} lost in {} gaps (largest {}), latency p50/p99 {:.0}/{:.0} us", g.received, g.lost, g.gaps, g.largest_gap, l.p50, l.p99);
        println!(
            "commands: {sent} sent by {CLIENTS} clients, {answered} answered ({} without answer), {ok_valid} valid accepted, {refused} invalid refused, {unexpected} unexpected; round trip p50/p99/max {:.0}/{:.0}/{:.0} us",
            sent - answered,
            r.p50,
            r.p99,
            r.max
        );
        Ok(())
    })();
    apdl_runtime::process::terminate(up_pid);
    let _ = up.wait();
    // The drive's own record over the whole run: how often it held the mechanism, and how
    // often the brake engaged (0 unless a controller was really lost).
    if result.is_ok()
        && let Ok(s) = StationSummary::read(&summary)
    {
        let n = |v: Option<u64>| v.map_or_else(|| "?".to_owned(), |v| v.to_string());
        let r = s.restarts;
        println!(
            "drive: {} brake engagements, {} torque-timeout episodes ({} periods held by its quick stop), {} plant stalls; restarts {}\n  floor: {} wake-ups of the bare sleep loop came {STALL_PERIODS} periods or more late (the timeout's own length)",
            n(s.figures.brake_engagements),
            s.episodes("plant", "torque-timeout"),
            n(s.figures.torque_timeout_periods),
            s.episodes("plant", "plant-stalled"),
            format_args!("plant {}, controller {}, bridge {}", r.plant, r.controller, r.bridge),
            floor_stalls.load(Ordering::Relaxed)
        );
    }
    let _ = std::fs::remove_file(&summary);
    result
}
