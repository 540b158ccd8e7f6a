//! The operator's commands over Zenoh: target, tune, mode, status, watch, journal.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use apdl_api::{Message, convert, keys, v1};
use apdl_bridge::client::Client;
use apdl_core::config::Gains;
use apdl_core::supervisor::Mode;
use apdl_runtime::Shutdown;
use zenoh::Wait;

use apdl_options::{Angle, GainFlags, Remote, parse_angle, read_toml};

/// Prints what the controller did, or fails with why it did nothing.
fn show(reply: &v1::CommandReply) -> anyhow::Result<()> {
    if reply.accepted {
        println!("{}", reply.message);
        Ok(())
    } else {
        anyhow::bail!("refused: {}", reply.error)
    }
}

#[derive(Debug, clap::Args)]
pub struct TargetArgs {
    #[command(flatten)]
    pub remote: Remote,
    /// Go to and hold this azimuth, with its unit: `10deg` or `0.17rad`. The mechanism's
    /// azimuth: 0 = east, counter-clockwise seen from above (90deg = north); a compass
    /// bearing B (clockwise from true north) is azimuth 90deg - B.
    #[arg(long, requires = "pitch", conflicts_with = "enu", value_parser = parse_angle, allow_hyphen_values = true)]
    pub azimuth: Option<Angle>,
    /// ... and this pitch, with its unit: `35deg` or `0.61rad`.
    #[arg(long, requires = "azimuth", value_parser = parse_angle, allow_hyphen_values = true)]
    pub pitch: Option<Angle>,
    /// A ship at east, north, up metres in the station's frame (its local ENU: x east,
    /// y north, z up, at the azimuth axis).
    #[arg(long, num_args = 3, value_names = ["E", "N", "U"], allow_negative_numbers = true)]
    pub enu: Option<Vec<f64>>,
    /// Its velocity, m/s.
    #[arg(long, num_args = 3, value_names = ["VE", "VN", "VU"], requires = "enu", allow_negative_numbers = true)]
    pub velocity: Option<Vec<f64>>,
    /// A ship by its AIS position: latitude and longitude (deg, WGS84) and optionally the
    /// height to point at (m above the ellipsoid, default 0). The station needs its own
    /// surveyed position (`apdl up --station-position`).
    /// Heights are above the WGS84 ellipsoid, as GNSS gives them (not above sea level: in
    /// Hamburg the geoid is about 40 m above the ellipsoid).
    #[arg(long, num_args = 2..=3, value_names = ["LAT", "LON", "HEIGHT"], conflicts_with_all = ["enu", "azimuth", "velocity"])]
    pub geo: Option<Vec<f64>>,
    /// With --geo: speed over ground, knots (at most 60).
    #[arg(long, requires = "geo", conflicts_with_all = ["enu", "azimuth"])]
    pub sog: Option<f64>,
    /// With --geo: course over ground, degrees clockwise from true north, [0, 360).
    #[arg(long, requires = "geo", conflicts_with_all = ["enu", "azimuth"])]
    pub cog: Option<f64>,
    /// A ship by its MMSI, followed from the site's AIS feed (`apdl ais`; `apdl ships`
    /// lists them): predicted between its reports, aimed at its centre line midships.
    #[arg(long, conflicts_with_all = ["enu", "azimuth", "velocity", "geo"])]
    pub mmsi: Option<u32>,
    /// With --mmsi: the aim point's height above the waterline, m (default: the station
    /// file's ships.aim_height_m, 30 m).
    #[arg(long, requires = "mmsi")]
    pub aim_height: Option<f64>,
}

pub fn target(a: TargetArgs) -> anyhow::Result<()> {
    if let Some(mmsi) = a.mmsi {
        let kind = v1::setpoint::Kind::Mmsi(v1::MmsiTarget { mmsi, aim_height_m: a.aim_height });
        return show(&a.remote.client()?.setpoint(&v1::Setpoint { kind: Some(kind) })?);
    }
    if let Some(g) = &a.geo {
        let geo = v1::GeoTarget {
            latitude_deg: g[0],
            longitude_deg: g[1],
            height_m: g.get(2).copied().unwrap_or(0.0),
            speed_over_ground_kn: a.sog.unwrap_or(0.0),
            course_over_ground_deg: a.cog.unwrap_or(0.0),
        };
        return show(&a.remote.client()?.setpoint(&v1::Setpoint { kind: Some(v1::setpoint::Kind::Geo(geo)) })?);
    }
    let kind = match (&a.azimuth, &a.pitch, &a.enu) {
        (Some(az), Some(p), None) => v1::setpoint::Kind::Angles(v1::Angles { azimuth_rad: az.0, pitch_rad: p.0 }),
        (None, None, Some(e)) => {
            let v = a.velocity.clone().unwrap_or(vec![0.0; 3]);
            v1::setpoint::Kind::Target(v1::Target { east_m: e[0], north_m: e[1], up_m: e[2], east_mps: v[0], north_mps: v[1], up_mps: v[2] })
        }
        _ => anyhow::bail!("give --azimuth and --pitch, or --enu E N U [--velocity VE VN VU], or --geo LAT LON [HEIGHT] [--sog KN --cog DEG], or --mmsi N"),
    };
    show(&a.remote.client()?.setpoint(&v1::Setpoint { kind: Some(kind) })?)
}

#[derive(Debug, clap::Args)]
pub struct TuneArgs {
    #[command(subcommand)]
    pub what: Tune,
}

#[derive(Debug, clap::Subcommand)]
pub enum Tune {
    /// Search gains offline: Nelder-Mead on the study, the same objective for every
    /// controller (minimum steady error, settling within 1.5 s, torque steps within 20 N m).
    Search(crate::tune_search::Args),
    /// Print the active gain set (TOML).
    Get {
        #[command(flatten)]
        remote: Remote,
    },
    /// Change gains: start from the active set, apply a TOML file and/or flags.
    Set {
        #[command(flatten)]
        remote: Remote,
        /// A complete gain set in TOML (`tune get` prints one), applied before the flags.
        #[arg(long)]
        file: Option<PathBuf>,
        #[command(flatten)]
        gains: GainFlags,
    },
}

pub fn tune(a: TuneArgs) -> anyhow::Result<()> {
    match a.what {
        Tune::Search(s) => crate::tune_search::run(s),
        Tune::Get { remote } => {
            let g = remote.client()?.gains()?;
            let gains = convert::gains_from_proto(&g).map_err(|e| anyhow::anyhow!(e))?;
            println!("# version {}\n{}", g.version, toml::to_string(&gains)?);
            Ok(())
        }
        Tune::Set { remote, file, gains: flags } => {
            let client = remote.client()?;
            let mut gains = match &file {
                Some(p) => read_toml::<Gains>(p)?,
                None => convert::gains_from_proto(&client.gains()?).map_err(|e| anyhow::anyhow!(e))?,
            };
            // By name, through the one gains schema: a flag the controller lacks is refused.
            anyhow::ensure!(file.is_some() || !flags.given.is_empty(), "nothing to set: give a gain flag (e.g. --beta 7,7) or --file FILE");
            flags.apply(&mut gains)?;
            show(&client.set_gains(&convert::gains_to_proto(&gains, 0))?)
        }
    }
}

#[derive(Debug, clap::Args)]
pub struct ModeArgs {
    #[arg(value_parser = apdl_options::mode_parser())]
    pub mode: Mode,
    #[command(flatten)]
    pub remote: Remote,
    /// With `estop`: every live station (by its liveliness token), each one's answer on its
    /// own line.
    #[arg(long)]
    pub all: bool,
    /// With `estop`: how long to keep sending it until the station acknowledges it.
    #[arg(long, default_value = "10s", value_parser = humantime::parse_duration)]
    pub within: Duration,
}

pub fn mode(a: ModeArgs) -> anyhow::Result<()> {
    let m = convert::mode_to_proto(a.mode);
    anyhow::ensure!(!a.all || m == v1::Mode::Estop, "--all is for `mode estop` only: RUN and HOLD go to one station at a time");
    let client = a.remote.client()?;
    if m != v1::Mode::Estop {
        return show(&client.mode(m)?);
    }
    if !a.all {
        let started = std::time::Instant::now();
        let (answer, attempts) = client.estop(a.within);
        if attempts > 1 {
            eprintln!("(the ESTOP was sent {attempts} times in {:.1} s)", started.elapsed().as_secs_f64());
        }
        return show(&answer?);
    }
    let units = client.live_units(Duration::from_secs(2))?;
    anyhow::ensure!(!units.is_empty(), "no live station (no liveliness token under apdl/*/alive within 2 s): nothing was stopped");
    // All at once: one station's silence delays no other's stop.
    let answers: Vec<_> = std::thread::scope(|s| {
        let runs: Vec<_> = units.iter().map(|u| (u, s.spawn(|| client.for_unit(u).estop(a.within)))).collect();
        runs.into_iter().map(|(u, h)| (u, h.join().expect("an ESTOP thread panicked"))).collect()
    });
    let mut failed = 0;
    for (u, (answer, _)) in &answers {
        match answer {
            Ok(r) if r.accepted => println!("{u:<20} {}", r.message),
            Ok(r) => {
                failed += 1;
                println!("{u:<20} refused: {}", r.error);
            }
            Err(e) => {
                failed += 1;
                println!("{u:<20} no answer: {e}");
            }
        }
    }
    anyhow::ensure!(failed == 0, "{failed} of {} stations did not acknowledge the ESTOP", answers.len());
    Ok(())
}

#[derive(Debug, clap::Args)]
pub struct StatusArgs {
    #[command(flatten)]
    pub remote: Remote,
    /// Every live station (from the bridges' liveliness tokens), one line each.
    #[arg(long)]
    pub all: bool,
}

/// Every live station: its liveliness token, then its latest status.
fn status_all(client: &Client) -> anyhow::Result<()> {
    let units = client.live_units(Duration::from_secs(2))?;
    anyhow::ensure!(!units.is_empty(), "no live station (no liveliness token under apdl/*/alive within 2 s)");
    let sub = client.session().declare_subscriber(keys::status("*")).wait().map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut latest: std::collections::BTreeMap<String, v1::Status> = std::collections::BTreeMap::new();
    let until = std::time::Instant::now() + Duration::from_millis(2500);
    while latest.len() < units.len() && std::time::Instant::now() < until {
        if let Ok(Some(s)) = sub.recv_timeout(Duration::from_millis(100))
            && let Some(u) = keys::unit_of(s.key_expr().as_str())
            && let Ok(st) = v1::Status::decode(s.payload().to_bytes().as_ref())
        {
            latest.insert(u.to_owned(), st);
        }
    }
    for u in &units {
        match latest.get(u) {
            Some(s) => println!(
                "{u:<20} {}{:?} | {} (gains v{}) | t {:.1} s | deadline misses {} | active faults {}",
                if s.stale { "STALE " } else { "" },
                v1::Mode::try_from(s.mode).unwrap_or(v1::Mode::Unspecified),
                s.controller,
                s.gains_version,
                s.t_s,
                s.deadline_misses,
                if s.faults.is_empty() { "none".into() } else { s.faults.join(",") }
            ),
            None => println!("{u:<20} alive, but no status within 2.5 s"),
        }
    }
    Ok(())
}

/// Waits for the next status message and prints it.
pub fn status(a: StatusArgs) -> anyhow::Result<()> {
    let client = a.remote.client()?;
    if a.all {
        return status_all(&client);
    }
    let sub = client.session().declare_subscriber(keys::status(client.unit())).wait().map_err(|e| anyhow::anyhow!("{e}"))?;
    let sample = sub.recv_timeout(Duration::from_secs(3)).map_err(|e| anyhow::anyhow!("{e}"))?.with_context(|| format!("no status from `{}` within 3 s (is it running? `apdl status --all` lists the live stations)", a.remote.unit))?;
    let s = v1::Status::decode(sample.payload().to_bytes().as_ref())?;
    if s.stale {
        if s.cycles == 0 && s.data_age_s > 1e6 {
            println!("STALE: the bridge is up but has heard nothing from the controller yet");
        } else {
            println!("STALE: no data from the controller for {:.1} s; the last known state follows", s.data_age_s);
        }
    }
    println!(
        "mode {:?} | controller {} (gains v{}) | t {:.3} s | cycles {} | deadline misses {} | latency {:.1} us | compute p99 {:.1} us | active faults {}",
        v1::Mode::try_from(s.mode).unwrap_or(v1::Mode::Unspecified),
        s.controller,
        s.gains_version,
        s.t_s,
        s.cycles,
        s.deadline_misses,
        s.last_latency_us,
        s.compute.map_or(0.0, |c| c.p99_us),
        if s.faults.is_empty() { "none".into() } else { s.faults.join(",") }
    );
    if !s.identity_shared.is_empty() {
        println!(
            "IDENTITY SHARED: the router sees this station's identity held by {}: its station file may be stolen; revoke it with `apdl site revoke DIR station-{}` and restart the router",
            s.identity_shared,
            a.remote.unit
        );
    }
    if let Some(b) = &s.bus {
        println!(
            "drives' bus (since the plant started): {} exchanges, {} without a good answer ({:.2} %: none back in time, a wrong working counter or a drive out of OP), lost {}, latest good round trip {:.0} us",
            b.exchanges,
            b.exchanges_failed,
            100.0 * b.exchanges_failed as f64 / b.exchanges.max(1) as f64,
            match b.losses {
                0 => "never".to_owned(),
                1 => "once".to_owned(),
                n => format!("{n} times"),
            },
            b.round_trip_us
        );
    }
    if !s.drive_faults.is_empty() {
        println!("drives: {} (reset by `apdl mode run` once the cause is fixed)", s.drive_faults);
    }
    if s.commands_rejected > 0 || s.commands_expired > 0 {
        println!(
            "commands refused {} | expired unapplied {} (they waited past their deadline: the client was told they timed out)",
            s.commands_rejected, s.commands_expired
        );
    }
    if s.send_failures > 0 {
        println!("controller send failures {} (replies, gains or telemetry it could not hand to the bridge)", s.send_failures);
    }
    if let Some(th) = s.theta.as_ref().filter(|_| !s.stale && s.cycles > 0) {
        let az = th.azimuth.to_degrees();
        println!(
            "beam: azimuth {az:.3} deg (counter-clockwise from east; compass bearing {:.3} deg, clockwise from true north), pitch {:.3} deg",
            (90.0 - az).rem_euclid(360.0),
            th.pitch.to_degrees()
        );
    }
    if let Some(e) = s.error.as_ref().filter(|_| !s.stale) {
        let (az, p) = (e.azimuth * 1e6, e.pitch * 1e6);
        if s.target_range_m > 0.0 {
            // The beam's miss at the ship; an azimuth error counts only by the cosine of
            // the elevation, so this is an upper bound.
            println!(
                "tracking a ship {:.0} m away: pointing error azimuth {az:+.2} urad, pitch {p:+.2} urad, at most {:.2} mm at the ship",
                s.target_range_m,
                1e3 * s.target_range_m * (e.azimuth.powi(2) + e.pitch.powi(2)).sqrt()
            );
        } else {
            println!("pointing error azimuth {az:+.2} urad, pitch {p:+.2} urad");
        }
    }
    if !s.recent_faults.is_empty() {
        let recent: Vec<String> = s.recent_faults.iter().map(|f| format!("{} {:.1} s ago (t {:.3} s)", f.fault, f.age_s, f.t_s)).collect();
        println!("recent faults (last minute, newest first): {}", recent.join(", "));
    }
    if let Some(f) = &s.following {
        let who = if f.name.is_empty() { format!("MMSI {}", f.mmsi) } else { format!("MMSI {} {}", f.mmsi, f.name) };
        if f.ended.is_empty() {
            println!(
                "following {who} from the AIS feed: last report {:.1} s ago{}, {} reports, last correction {:.1} m",
                f.report_age_s,
                if f.stale { " (STALE: dead-reckoning)" } else { "" },
                f.reports,
                f.last_correction_m
            );
        } else {
            println!("no longer following {who}: {}", f.ended);
        }
    }
    Ok(())
}

#[derive(Debug, clap::Args)]
pub struct WatchArgs {
    #[command(flatten)]
    pub remote: Remote,
    /// Stop after this many samples.
    #[arg(long)]
    pub count: Option<u64>,
}

/// Says once when nothing has arrived from a unit for a few seconds, and again when
/// something does (`watch`, `record`).
#[derive(Debug)]
pub struct Quiet {
    unit: String,
    last: std::time::Instant,
    anything: bool,
    warned: bool,
}

impl Quiet {
    const AFTER: Duration = Duration::from_secs(3);

    pub fn new(unit: &str) -> Self {
        Self { unit: unit.to_owned(), last: std::time::Instant::now(), anything: false, warned: false }
    }

    /// Nothing arrived this time round.
    pub fn nothing(&mut self) {
        if !self.warned && self.last.elapsed() >= Self::AFTER {
            let what = if self.anything { "any more" } else { "yet" };
            eprintln!("no telemetry from unit {} {what} after {} s (is the station running? see `apdl status`); still listening", self.unit, self.last.elapsed().as_secs());
            self.warned = true;
        }
    }

    pub fn arrived(&mut self) {
        if self.warned {
            eprintln!("telemetry from unit {} arrives again", self.unit);
            self.warned = false;
        }
        self.last = std::time::Instant::now();
        self.anything = true;
    }
}

/// Prints telemetry as it arrives, one line per sample.
pub fn watch(a: WatchArgs) -> anyhow::Result<()> {
    let client = a.remote.client()?;
    let sub = client.session().declare_subscriber(keys::telemetry(client.unit())).wait().map_err(|e| anyhow::anyhow!("{e}"))?;
    let shutdown = Shutdown::on_signals()?;
    let mut n = 0;
    let mut quiet = Quiet::new(client.unit());
    let mut seq = apdl_api::sequence::SequenceGaps::default();
    while !shutdown.requested() && a.count.is_none_or(|c| n < c) {
        let Ok(Some(sample)) = sub.recv_timeout(Duration::from_millis(200)) else {
            quiet.nothing();
            continue;
        };
        quiet.arrived();
        let t = v1::Telemetry::decode(sample.payload().to_bytes().as_ref())?;
        let missed = seq.observe(t.seq);
        if missed > 0 {
            eprintln!("missed {missed} samples before seq {}", t.seq);
        }
        // The columns and their units, again every screenful.
        if n % 20 == 0 {
            println!(
                "{:>8} {:>11}  {:<27} {:<21}  {:<23}  {:<20}  faults",
                "seq", "t (s)", "theta az, pitch (rad)", "(deg)", "e1 az, pitch (rad)", "torque az, pitch (N m)"
            );
        }
        let p = |a: &Option<v1::Axes>| a.as_ref().map_or((0.0, 0.0), |a| (a.azimuth, a.pitch));
        let (th, er, tq) = (p(&t.theta), p(&t.error), p(&t.torque_nm));
        println!(
            "{:>8} {:>11.3}  {:+12.7} {:+12.7}   {:+9.3} {:+9.3}    {:+10.2e} {:+10.2e}   {:+9.2} {:+9.2}   {}",
            t.seq,
            t.t_s,
            th.0,
            th.1,
            th.0.to_degrees(),
            th.1.to_degrees(),
            er.0,
            er.1,
            tq.0,
            tq.1,
            t.faults.join(",")
        );
        n += 1;
    }
    Ok(())
}

#[derive(Debug, clap::Args)]
pub struct JournalArgs {
    #[command(flatten)]
    pub remote: Remote,
    /// The newest N commands (0: all the bridge keeps, its newest 1000).
    #[arg(long, default_value_t = 20)]
    pub last: u32,
    /// One JSON object per line, for scripts.
    #[arg(long)]
    pub json: bool,
}

/// `apdl journal`: the commands the station answered, oldest first: when, who (as the
/// client declared itself), what, and the answer.
pub fn journal(a: JournalArgs) -> anyhow::Result<()> {
    let client = a.remote.client()?;
    let j = client.journal(a.last)?;
    for e in &j.entries {
        if a.json {
            println!("{}", apdl_bridge::journal::json_line(e));
            continue;
        }
        let refusal = apdl_bridge::journal::refusal_name(e);
        let who = match (e.user.as_str(), e.session.as_str()) {
            ("", "") => "(undeclared)".to_owned(),
            ("", s) => format!("session {s}"),
            (u, s) => format!("{u} (session {s})"),
        };
        let answer = if e.accepted { format!("accepted: {}", e.reply) } else { format!("REFUSED {}: {}", refusal.trim_start_matches("REFUSAL_"), e.reply) };
        println!("{} #{} {who} | {} | {answer}", e.time, e.seq, e.command);
    }
    if !a.json {
        if j.entries.is_empty() {
            println!("no command answered yet by `{}`", client.unit());
        } else if j.dropped > 0 {
            println!("({} older entries are no longer kept in memory; the station's journal file, if set, has them all)", j.dropped);
        }
    }
    Ok(())
}
