//! One EtherCAT segment on one interface: ethercrab's MainDevice, its frames moved by
//! [`crate::link::TxRx`] in the calling thread (no thread between the loop and the wire:
//! each hop is a wake-up, and on a loaded machine a wake-up costs up to milliseconds), and
//! the scan of what is on it.

use std::pin::{Pin, pin};
use std::sync::{Arc, Mutex};
use std::task::Poll;
use std::time::Duration;

use anyhow::{Context, anyhow};
use ethercrab::{MainDevice, MainDeviceConfig, PduStorage, SubDeviceGroup, Timeouts, subdevice_group::PreOp};
use serde::Serialize;

use crate::cia402::obj;
use crate::link::{LinkCounters, TxRx};

/// SubDevices a segment may hold (a power of two), and the bytes of process data.
pub const MAX_SUBDEVICES: usize = 16;
pub const MAX_PDI: usize = 256;
const MAX_FRAMES: usize = 16;
const MAX_PDU_DATA: usize = PduStorage::element_size(1100);
/// A failed send is tried again after this long, within the exchange's deadline.
const SEND_RETRY: Duration = Duration::from_micros(50);

pub type Group<S = PreOp> = SubDeviceGroup<MAX_SUBDEVICES, MAX_PDI, ethercrab::DefaultLock, S>;

/// The MainDevice of a segment, for the life of the process.
pub struct Bus {
    pub maindevice: &'static MainDevice<'static>,
    pub counters: Arc<LinkCounters>,
    pub interface: String,
    txrx: Mutex<TxRx<'static>>,
}

impl std::fmt::Debug for Bus {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Bus").field("interface", &self.interface).field("counters", &self.counters).finish_non_exhaustive()
    }
}

impl Bus {
    /// Opens `interface` (CAP_NET_RAW) and starts moving frames; `pdu_timeout` is how long a
    /// frame may take to come back.
    pub fn open(interface: &str, pdu_timeout: Duration) -> anyhow::Result<Self> {
        // One storage per bus, kept for the process's life as ethercrab's static storage is.
        let storage: &'static PduStorage<MAX_FRAMES, MAX_PDU_DATA> = Box::leak(Box::new(PduStorage::new()));
        let (tx, rx, pdu_loop) = storage.try_split().map_err(|()| anyhow!("the frame storage was split before"))?;
        let counters = Arc::new(LinkCounters::default());
        let txrx = TxRx::new(interface, tx, rx, counters.clone()).with_context(|| format!("opening `{interface}` for EtherCAT (a raw socket needs CAP_NET_RAW)"))?;
        // An EEPROM read polls the ESC until it is done: ethercrab's 10 ms for all of it is
        // one stalled round trip on a loaded machine; a slow EEPROM is no fault of the bus.
        let timeouts = Timeouts { pdu: pdu_timeout, eeprom: Duration::from_millis(100), ..Timeouts::default() };
        // Distributed clocks are not used (the emulated drive and the scanner's drives are
        // synchronised by the frame, free-run): no static drift compensation at start.
        let config = MainDeviceConfig { dc_static_sync_iterations: 0, ..MainDeviceConfig::default() };
        let maindevice = Box::leak(Box::new(MainDevice::new(pdu_loop, timeouts, config)));
        Ok(Self { maindevice, counters, interface: interface.to_owned(), txrx: Mutex::new(txrx) })
    }

    /// Discovers the SubDevices and brings them to PRE-OP.
    pub fn init(&self) -> anyhow::Result<Group> {
        let group = self.block_on(self.maindevice.init_single_group::<MAX_SUBDEVICES, MAX_PDI>(ethercat_now)).map_err(|e| match e {
            ethercrab::error::Error::Timeout(_) => anyhow!(
                "nothing answered on `{}` ({e}): is the drives' cable in this port, are they powered, is the port up (`ip link set {} up`)?",
                self.interface,
                self.interface
            ),
            e => anyhow!("discovering the SubDevices on `{}`: {e}", self.interface),
        })?;
        Ok(group)
    }

    /// Runs `f` (an exchange, an SDO, a transition) to its end in this thread, moving its
    /// frames meanwhile: the socket's readiness and ethercrab's queue wake the same task.
    pub fn block_on<F: Future>(&self, f: F) -> F::Output {
        let mut txrx = self.txrx.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        let mut f = pin!(f);
        async_io::block_on(std::future::poll_fn(|cx| {
            if let Poll::Ready(v) = f.as_mut().poll(cx) {
                return Poll::Ready(v);
            }
            // Send what `f` queued; take what came back (and wake `f` for it).
            let _ = Pin::new(&mut *txrx).poll(cx);
            f.as_mut().poll(cx)
        }))
    }
}

impl Bus {
    /// [`Bus::block_on`], given up at `deadline` (`None`): a cyclic exchange must not hold
    /// the loop past its period. ethercrab releases a frame whose future is dropped; its late
    /// reply, if one comes, is counted as a bad frame and skipped.
    ///
    /// It runs without async-io's executor and reactor (which allocate as they go): `f` is
    /// polled, the frames moved, and the socket waited on until `deadline`, in this thread.
    /// ethercrab's own PDU timer still registers with the reactor, whose thread takes it.
    pub fn block_on_until<F: Future>(&self, f: F, deadline: std::time::Instant) -> Option<F::Output> {
        let mut txrx = self.txrx.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        let mut f = pin!(f);
        let mut cx = std::task::Context::from_waker(std::task::Waker::noop());
        loop {
            if let Poll::Ready(v) = f.as_mut().poll(&mut cx) {
                return Some(v);
            }
            txrx.receive();
            if let Poll::Ready(v) = f.as_mut().poll(&mut cx) {
                return Some(v);
            }
            let now = std::time::Instant::now();
            if now >= deadline {
                // Nothing is sent past the deadline: a frame that went out late would
                // only come back to be skipped.
                return None;
            }
            let sent = txrx.send();
            // A send that failed (the queue of a link going down) is tried again shortly.
            let wait = if sent { deadline - now } else { (deadline - now).min(SEND_RETRY) };
            txrx.wait_readable(wait);
        }
    }
}

/// ethercrab's clock: nanoseconds since an epoch of the process's.
pub fn ethercat_now() -> u64 {
    ethercrab::std::ethercat_now()
}

/// What `apdl drive scan` lists of one SubDevice.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SubDeviceInfo {
    /// Position on the segment from the MainDevice, 0 first.
    pub position: usize,
    pub configured_address: u16,
    /// Its station alias (0x0012, from its EEPROM), 0 where it has none.
    pub alias: u16,
    pub name: String,
    pub vendor_id: u32,
    pub product_code: u32,
    pub revision: u32,
    pub serial: u32,
    pub al_state: String,
    /// CiA 402 (device type 0x1000 profile 402).
    pub cia402: bool,
    /// The PDOs it offers as assigned now: (PDO, [(index, subindex, bits)]).
    pub rx_pdos: Vec<Pdo>,
    pub tx_pdos: Vec<Pdo>,
    /// Rated torque 0x6076, mN m, where it has one.
    pub rated_torque_mnm: Option<u32>,
    /// Encoder increments per motor revolution (0x608F:01), where it says.
    pub counts_per_rev: Option<u32>,
}

#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Pdo {
    pub index: u16,
    pub entries: Vec<(u16, u8, u8)>,
}

/// Every SubDevice of the segment, in PRE-OP, with its identity and its PDO mapping.
pub fn scan(bus: &Bus) -> anyhow::Result<Vec<SubDeviceInfo>> {
    let group = bus.init()?;
    let md = bus.maindevice;
    let mut out = Vec::new();
    for (position, sd) in group.iter(md).enumerate() {
        let id = sd.identity();
        let state = bus.block_on(sd.status()).map(|(s, _)| s.to_string()).unwrap_or_else(|e| format!("unknown ({e})"));
        let device_type: Option<u32> = bus.block_on(sd.sdo_read(obj::DEVICE_TYPE, 0)).ok();
        let pdos = |assign: u16| -> Vec<Pdo> {
            let n: u8 = bus.block_on(sd.sdo_read(assign, 0)).unwrap_or(0);
            (1..=n)
                .filter_map(|i| bus.block_on(sd.sdo_read::<u16>(assign, i)).ok())
                .map(|index| {
                    let m: u8 = bus.block_on(sd.sdo_read(index, 0)).unwrap_or(0);
                    let entries = (1..=m)
                        .filter_map(|j| bus.block_on(sd.sdo_read::<u32>(index, j)).ok())
                        .map(|e| ((e >> 16) as u16, (e >> 8) as u8, e as u8))
                        .collect();
                    Pdo { index, entries }
                })
                .collect()
        };
        out.push(SubDeviceInfo {
            position,
            configured_address: sd.configured_address(),
            alias: sd.alias_address(),
            name: sd.name().to_owned(),
            vendor_id: id.vendor_id,
            product_code: id.product_id,
            revision: id.revision,
            serial: id.serial,
            al_state: state,
            cia402: device_type.is_some_and(|t| t & 0xffff == 402),
            rx_pdos: pdos(obj::RX_ASSIGN),
            tx_pdos: pdos(obj::TX_ASSIGN),
            rated_torque_mnm: bus.block_on(sd.sdo_read(obj::RATED_TORQUE, 0)).ok(),
            counts_per_rev: bus.block_on(sd.sdo_read(obj::ENCODER_RESOLUTION, 1)).ok(),
        });
    }
    Ok(out)
}

/// The station file's `[drive]` for the drives of a scan: the first two CiA 402 SubDevices
/// as azimuth and pitch, their identity and encoder as found. Direction and zero are the
/// commissioning engineer's (1 and 0 here): they cannot be scanned.
pub fn drive_section(interface: &str, found: &[SubDeviceInfo]) -> anyhow::Result<apdl_core::drive::DriveConfig> {
    use apdl_core::drive::{AxisDrive, DriveConfig, DriveKind};
    let drives: Vec<&SubDeviceInfo> = found.iter().filter(|d| d.cia402).collect();
    anyhow::ensure!(
        drives.len() >= 2,
        "`{interface}` has {} CiA 402 drive(s) among {} SubDevice(s): the scanner needs two (azimuth, then pitch)",
        drives.len(),
        found.len()
    );
    // By alias where both drives have their own (that survives re-cabling), else both by
    // position: never one of each, which could name one drive twice.
    let by_alias = drives[0].alias != 0 && drives[1].alias != 0 && drives[0].alias != drives[1].alias;
    let axes = drives[..2]
        .iter()
        .map(|d| AxisDrive {
            position: (!by_alias).then_some(d.position as u16),
            alias: by_alias.then_some(d.alias),
            vendor_id: d.vendor_id,
            product_code: d.product_code,
            revision: Some(d.revision),
            counts_per_rev: d.counts_per_rev.unwrap_or(AxisDrive::default().counts_per_rev),
            ..AxisDrive::default()
        })
        .collect();
    Ok(DriveConfig { kind: DriveKind::Ethercat, interface: interface.to_owned(), pdu_timeout_ms: 0.0, axes })
}
