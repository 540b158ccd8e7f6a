//! An emulated two-axis servo drive on EtherCAT, for testing the station's EtherCAT driver
//! without hardware: two SubDevices (one CiA 402 drive per axis, cyclic synchronous
//! torque) answering on one network interface (one end of a veth pair), with the scanner's
//! own simulator as the mechanism. A test fixture (`apdl drive-sim`), not the driver: it
//! shares no code with `apdl-ethercat` beyond the wire's standards.

pub mod coe;
pub mod drive;
pub mod esc;
pub mod frame;
pub mod segment;
pub mod sii;

use std::time::{Duration, Instant};

use anyhow::{Context, bail};
use apdl_runtime::Shutdown;

pub use drive::{AxisSpec, Drives};
pub use segment::Segment;

/// The longest turn of the serving loop counted by the watchdog, s (a turn waits at most
/// 1 ms for a frame).
const MAX_TURN_S: f64 = 0.005;

/// Answers every EtherCAT frame arriving on `interface` until `shutdown`; `ready` is called
/// once it listens.
pub fn serve(interface: &str, segment: &mut Segment, shutdown: &Shutdown, ready: impl FnOnce()) -> anyhow::Result<()> {
    use pnet_datalink::Channel;
    let iface = pnet_datalink::interfaces().into_iter().find(|i| i.name == interface).with_context(|| format!("no network interface `{interface}`"))?;
    let config = pnet_datalink::Config { read_timeout: Some(Duration::from_millis(1)), ..Default::default() };
    let (mut tx, mut rx) = match pnet_datalink::channel(&iface, config).with_context(|| format!("raw socket on `{interface}` (needs CAP_NET_RAW)"))? {
        Channel::Ethernet(tx, rx) => (tx, rx),
        _ => bail!("`{interface}` gave no Ethernet channel"),
    };
    ready();
    let mut buf = Vec::with_capacity(1536);
    let mut last = Instant::now();
    while !shutdown.requested() {
        match rx.next() {
            Ok(bytes) => {
                // Our own replies are seen too: their source MAC has the locally
                // administered bit, which the first SubDevice sets.
                if bytes.len() < 14 || u16::from_be_bytes([bytes[12], bytes[13]]) != frame::ETHERTYPE || bytes[6] & 0x02 != 0 {
                    continue;
                }
                buf.clear();
                buf.extend_from_slice(bytes);
                if segment.frame(&mut buf).is_ok()
                    && let Some(Err(e)) = tx.send_to(&buf, None)
                {
                    eprintln!("drive-sim: send failed: {e}");
                }
            }
            Err(e) if e.kind() == std::io::ErrorKind::TimedOut || e.kind() == std::io::ErrorKind::WouldBlock => {}
            Err(e) => return Err(e).context("receiving"),
        }
        // The watchdog counts the MainDevice's silence, not this process's own stalls (a
        // real ESC never stalls): a gap between two turns of this loop counts at most
        // MAX_TURN_S, and frames queued meanwhile are answered next.
        let now = Instant::now();
        segment.idle((now - last).as_secs_f64().min(MAX_TURN_S));
        last = now;
    }
    Ok(())
}
