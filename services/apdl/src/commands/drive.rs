//! `apdl drive`: the station's EtherCAT drives, from the command line; and `apdl
//! drive-sim`, the emulated drive that tests (and a commissioning engineer without
//! hardware) put on the other end of a cable.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context;
use apdl_core::State4;
use apdl_drive_sim::{AxisSpec, Drives, Segment};
use apdl_ethercat::cia402;
use apdl_runtime::Shutdown;

#[derive(Debug, clap::Subcommand)]
pub enum DriveCommand {
    /// List the SubDevices on an EtherCAT segment: position, name, identity, AL state and
    /// the PDO mapping they offer (brings them to PRE-OP).
    Scan(ScanArgs),
}

#[derive(Debug, clap::Args)]
pub struct ScanArgs {
    /// The network interface the drives are cabled to (`ip link` lists them).
    #[arg(long)]
    pub interface: String,
    /// One JSON object per SubDevice instead of the table.
    #[arg(long)]
    pub json: bool,
    /// How long a frame may take to come back.
    #[arg(long, default_value = "30ms", value_parser = humantime::parse_duration)]
    pub pdu_timeout: Duration,
}

pub fn drive(c: DriveCommand) -> anyhow::Result<()> {
    match c {
        DriveCommand::Scan(a) => scan(a),
    }
}

fn scan(a: ScanArgs) -> anyhow::Result<()> {
    let bus = apdl_ethercat::Bus::open(&a.interface, a.pdu_timeout)?;
    let found = apdl_ethercat::scan(&bus)?;
    if found.is_empty() {
        anyhow::bail!("no SubDevice answered on `{}` (is the cable in, the drive powered, the interface up?)", a.interface);
    }
    for d in &found {
        if a.json {
            println!("{}", serde_json::to_string(d)?);
            continue;
        }
        println!(
            "{}  {:#06x}  {:<24} vendor {:#010x} product {:#010x} revision {:#010x} serial {}{}  {}{}",
            d.position,
            d.configured_address,
            d.name,
            d.vendor_id,
            d.product_code,
            d.revision,
            d.serial,
            if d.alias == 0 { String::new() } else { format!(" alias {:#06x}", d.alias) },
            d.al_state,
            if d.cia402 { "  CiA 402" } else { "" }
        );
        if let Some(t) = d.rated_torque_mnm {
            println!("   rated torque (0x6076) {:.3} N m", f64::from(t) / 1000.0);
        }
        for (dir, pdos) in [("RxPDO", &d.rx_pdos), ("TxPDO", &d.tx_pdos)] {
            for p in pdos {
                let entries: Vec<String> = p.entries.iter().map(|&(i, s, bits)| format!("{i:#06x}:{s:02} {bits} bit ({})", object_name(i))).collect();
                println!("   {dir} {:#06x}: {}", p.index, entries.join(", "));
            }
        }
    }
    Ok(())
}

fn object_name(index: u16) -> &'static str {
    use cia402::obj::*;
    match index {
        CONTROLWORD => "controlword",
        STATUSWORD => "statusword",
        TARGET_TORQUE => "target torque",
        POSITION_ACTUAL => "position actual",
        VELOCITY_ACTUAL => "velocity actual",
        TORQUE_ACTUAL => "torque actual",
        ERROR_CODE => "error code",
        MODES_OF_OPERATION => "modes of operation",
        MODES_DISPLAY => "modes display",
        _ => "other",
    }
}

#[derive(Debug, clap::Args)]
pub struct SimArgs {
    /// The interface to answer on (one end of a veth pair; the driver has the other).
    #[arg(long)]
    pub interface: String,
    /// The station file whose mechanism (`[simulation]`, limits) the drives move.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Seconds of mechanism per process data cycle (default: the station's period).
    #[arg(long)]
    pub rate: Option<f64>,
    /// Inject a drive fault, AXIS:CODE (azimuth or pitch, a CiA 402 error code such as
    /// 0x2310 overcurrent), `--fault-after` seconds after both drives were first enabled.
    #[arg(long, value_name = "AXIS:CODE", value_parser = parse_fault)]
    pub fault: Option<(usize, u16)>,
    #[arg(long, default_value_t = 2.0, requires = "fault")]
    pub fault_after: f64,
    /// Give a drive a station alias in its EEPROM, AXIS:ALIAS (e.g. pitch:0x0a02), which a
    /// station file may name it by (`drive.axes[].alias`). Repeat for both.
    #[arg(long, value_name = "AXIS:ALIAS", value_parser = parse_alias)]
    pub alias: Vec<(usize, u16)>,
}

fn parse_axis(axis: &str) -> Result<usize, String> {
    match axis {
        "azimuth" => Ok(0),
        "pitch" => Ok(1),
        other => Err(format!("`{other}`: the axis is azimuth or pitch")),
    }
}

/// A 16-bit number, decimal or 0x hexadecimal.
fn parse_u16(s: &str) -> Result<u16, std::num::ParseIntError> {
    match s.strip_prefix("0x").or_else(|| s.strip_prefix("0X")) {
        Some(h) => u16::from_str_radix(h, 16),
        None => s.parse(),
    }
}

fn parse_alias(s: &str) -> Result<(usize, u16), String> {
    let (axis, alias) = s.split_once(':').ok_or_else(|| format!("`{s}`: expected AXIS:ALIAS, e.g. pitch:0x0a02"))?;
    let alias = parse_u16(alias).map_err(|e| format!("`{alias}`: not a 16-bit alias ({e})"))?;
    if alias == 0 {
        return Err("alias 0 means none".into());
    }
    Ok((parse_axis(axis)?, alias))
}

fn parse_fault(s: &str) -> Result<(usize, u16), String> {
    let (axis, code) = s.split_once(':').ok_or_else(|| format!("`{s}`: expected AXIS:CODE, e.g. pitch:0x2310"))?;
    let axis = parse_axis(axis)?;
    let code = parse_u16(code).map_err(|e| format!("`{code}`: not a 16-bit error code ({e})"))?;
    if code == 0 {
        return Err("error code 0 means no error".into());
    }
    Ok((axis, code))
}

pub fn sim(a: SimArgs) -> anyhow::Result<()> {
    let station = match &a.config {
        Some(p) => apdl_station::station_file::load(p)?,
        None => apdl_core::station::StationConfig::named("drive-sim"),
    };
    station.validate().context("invalid station file")?;
    let rate = a.rate.unwrap_or(station.rate_hz);
    anyhow::ensure!(rate.is_finite() && (1.0..=100_000.0).contains(&rate), "--rate must be in 1..=100000 Hz, not {rate}");
    let mut plant = station.simulation.plant(&station);
    // The bus itself delays the torque by one cycle (written in cycle k, acting in k+1):
    // the simulator adds no delay of its own; its torque loop (lag) stays.
    plant.actuator.delay_periods = 0;
    plant.validate().context("invalid plant configuration")?;
    let initial = State4::from(apdl_station::loop_args::HOLD_START);
    let mut specs = AxisSpec::scanner(station.limits.torque_nm);
    for &(axis, alias) in &a.alias {
        specs[axis].alias = alias;
    }
    let drives = Drives::new(specs, &plant, initial, 1.0 / rate);
    anyhow::ensure!(a.fault_after.is_finite() && a.fault_after >= 0.0, "--fault-after must be a finite number of seconds >= 0, not {}", a.fault_after);
    let mut drives = drives;
    drives.inject = a.fault.map(|(axis, code)| (axis, code, a.fault_after));
    let mut segment = Segment::new(drives);
    let shutdown = Shutdown::on_signals()?;
    apdl_drive_sim::serve(&a.interface, &mut segment, &shutdown, || eprintln!("drive-sim: ready on {} (2 SubDevices, CiA 402 CST, {rate} Hz)", a.interface))?;
    eprintln!("drive-sim: stopped after {} cycles; {} frames not EtherCAT or malformed", segment.drives.cycles, segment.bad_frames);
    Ok(())
}
