//! The controller's steady-state loop allocates nothing: real iceoryx2, a plant loop in
//! another thread (lockstep, event wake-ups, no spinning), a per-thread counting allocator
//! armed after warm-up.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use apdl_controller::{ControllerLoopConfig, run_observed};
use apdl_core::config::Gains;
use apdl_link::bridge_to_controller::{CommandKind, ControllerCommand, GainsPayload, Mode};
use apdl_link::controller_to_bridge::CommandReply;
use apdl_link::services;
use apdl_core::supervisor::{Idle, SupervisorConfig};
use apdl_core::{Axes, State4, faults};
use apdl_core::config::{ControllerKind, ControllerOptions};
use apdl_core::plant::{Measurement, PlantConfig, RigidBodyModel};
use apdl_link::Unit;
use apdl_plant::{PlantDriver, PlantLoopConfig, SimulatedDriver};
use apdl_runtime::{Shutdown, WaitMode};

struct Counting;

thread_local! {
    static ARMED: Cell<bool> = const { Cell::new(false) };
    static COUNT: Cell<usize> = const { Cell::new(0) };
}

fn note() {
    let _ = ARMED.try_with(|a| {
        if a.get() {
            let _ = COUNT.try_with(|c| c.set(c.get() + 1));
            // APDL_ALLOC_TRACE=1 prints where the first allocations come from.
            if COUNT.with(Cell::get) < 6 {
                a.set(false);
                if std::env::var_os("APDL_ALLOC_TRACE").is_some() {
                    eprintln!("{}", std::backtrace::Backtrace::force_capture());
                }
                a.set(true);
            }
        }
    });
}

#[allow(unsafe_code)]
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// The simulator with a drive fault that flaps: every other state read reports a deadline miss,
/// so the controller logs a fault episode every other cycle.
struct Flapping {
    inner: SimulatedDriver,
    reads: Cell<u64>,
}

impl PlantDriver for Flapping {
    fn read(&mut self) -> Measurement {
        self.reads.set(self.reads.get() + 1);
        self.inner.read()
    }
    fn write(&mut self, torque_nm: &Axes, until_s: f64) {
        self.inner.write(torque_nm, until_s);
    }
    fn quick_stop(&mut self) -> Axes {
        self.inner.quick_stop()
    }
    fn at_rest(&self) -> bool {
        self.inner.at_rest()
    }
    fn engage_brake(&mut self) {
        self.inner.engage_brake();
    }
    fn release(&mut self) {
        self.inner.release();
    }
    fn faults(&self) -> u32 {
        self.inner.faults() | if self.reads.get().is_multiple_of(2) { faults::DEADLINE_MISS } else { 0 }
    }
    fn has_acceleration(&self) -> bool {
        self.inner.has_acceleration()
    }
    fn has_velocity(&self) -> bool {
        self.inner.has_velocity()
    }
}

fn plant_thread(unit: Unit, cycles: u64, stop: Shutdown) -> std::thread::JoinHandle<apdl_plant::PlantSummary> {
    std::thread::spawn(move || {
        let cfg = PlantLoopConfig { unit, lockstep: true, cycles: Some(cycles), ..PlantLoopConfig::default() };
        let inner = SimulatedDriver::new(&PlantConfig::paper(), State4::new(0.2, 2.1, 0.0, -0.1));
        let mut driver = Flapping { inner, reads: Cell::new(0) };
        apdl_plant::run(&cfg, &mut driver, &stop).unwrap()
    })
}

/// Enough for a fault to flap 10 000 times in the armed cycles.
const CYCLES: u64 = 20_400;
const WARM_UP: u64 = 200;
/// Commands start after the warm-up, one every this many cycles.
const COMMAND_EVERY: u64 = 150;

/// What an operator sends during the armed cycles, with the answer each must get. Odd ids
/// change the gains version or the mode (so the controller also republishes its gains).
fn commands() -> Vec<(ControllerCommand, bool)> {
    let paper = ControllerKind::Rnfttsm.paper_gains();
    let with_beta = |beta: f64| {
        let mut g = paper;
        if let Gains::Rnfttsm(f) = &mut g {
            f.beta = [beta, 8.0];
        }
        GainsPayload::encode(&g)
    };
    let angles = |id, a: [f64; 2]| ControllerCommand { id, kind: CommandKind::HoldAngles as u32, angles_rad: a, ..Default::default() };
    let target = |id, t: [f64; 6]| ControllerCommand { id, kind: CommandKind::Target as u32, target: t, ..Default::default() };
    let gains = |id, g| ControllerCommand { id, kind: CommandKind::Gains as u32, gains: g, ..Default::default() };
    let mode = |id, m: Mode| ControllerCommand { id, kind: CommandKind::Mode as u32, mode: m as u32, ..Default::default() };
    vec![
        (angles(2, [0.3, 0.6]), true),
        (angles(4, [10.0, 0.5]), false),
        (target(6, [2000.0, 1000.0, 30.0, 0.0, 5.0, 0.0]), true),
        (target(8, [5.0, 5.0, 1.0, 0.0, 0.0, 0.0]), false),
        (gains(9, with_beta(7.5)), true),
        (gains(10, with_beta(1e9)), false),
        (gains(12, with_beta(-1.0)), false),
        (gains(14, GainsPayload::encode(&ControllerKind::Pd.paper_gains())), false),
        (mode(15, Mode::Hold), true),
        (mode(17, Mode::Run), true),
        (mode(19, Mode::Estop), true),
        (angles(20, [0.3, 0.6]), false),
        (mode(21, Mode::Run), true),
        (ControllerCommand { id: 22, kind: 99, ..Default::default() }, false),
    ]
}

/// Sends [`commands`] as the loop reaches each one's cycle; returns the replies' verdicts.
fn feeder(unit: Unit, cycle: Arc<AtomicU64>, stop: Shutdown) -> std::thread::JoinHandle<Vec<(u64, bool)>> {
    std::thread::spawn(move || {
        let node = services::node(&format!("feeder-{}-{}", unit.as_str(), std::process::id())).unwrap();
        let command_tx = services::command_sender(&node, &unit).unwrap();
        let mode_tx = services::mode_sender(&node, &unit).unwrap();
        let replies = services::reply_receiver(&node, &unit).unwrap();
        let mut verdicts = Vec::new();
        for (i, (c, _)) in commands().into_iter().enumerate() {
            while cycle.load(Ordering::SeqCst) < WARM_UP + 50 + i as u64 * COMMAND_EVERY && !stop.requested() {
                std::thread::sleep(std::time::Duration::from_micros(200));
            }
            let port = if c.kind == CommandKind::Mode as u32 { &mode_tx } else { &command_tx };
            port.send(c, false).unwrap();
        }
        while !stop.requested() {
            while let Some(r) = replies.try_next().unwrap() {
                verdicts.push((r.id, r.accepted != 0));
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        while let Some(r) = replies.try_next().unwrap() {
            verdicts.push((r.id, r.accepted != 0));
        }
        verdicts
    })
}

/// Allocations of the controller loop over its steady state (from cycle 200 on).
fn controller_loop_allocations() -> usize {
    let unit = Unit::new(&format!("alloc-c-{}", std::process::id())).unwrap();
    let shutdown = Shutdown::manual();
    let plant = plant_thread(unit.clone(), CYCLES, shutdown.clone());
    let cycle = Arc::new(AtomicU64::new(0));
    let feed = feeder(unit.clone(), Arc::clone(&cycle), shutdown.clone());
    let config = ControllerLoopConfig {
        unit,
        gains: ControllerKind::Rnfttsm.paper_gains(),
        supervision: SupervisorConfig::new(1e-3, ControllerOptions::default(), RigidBodyModel::paper(), Idle::Paper),
        wait: WaitMode::Event,
        peer_waits_on_events: true,
        cycles: Some(CYCLES),
        first_gains_version: 1,
        telemetry_hz: 100.0,
    };
    // Under a systemd watchdog of 2 ms: the loop pings every millisecond, and that must
    // allocate nothing either.
    let notify_path = std::env::temp_dir().join(format!("apdl-alloc-notify-{}", std::process::id()));
    let _ = std::fs::remove_file(&notify_path);
    let systemd = std::os::unix::net::UnixDatagram::bind(&notify_path).unwrap();
    systemd.set_read_timeout(Some(std::time::Duration::from_millis(200))).unwrap();
    // Read as they come (the socket's queue holds about ten).
    let pinged = std::thread::spawn(move || {
        let (mut pings, mut buf) = (0usize, [0u8; 32]);
        while let Ok(n) = systemd.recv(&mut buf) {
            pings += usize::from(&buf[..n] == b"WATCHDOG=1");
        }
        pings
    });
    // SAFETY: set before the loop's threads read the environment; no other thread of this
    // test reads or writes it.
    #[allow(unsafe_code)]
    unsafe {
        std::env::set_var("NOTIFY_SOCKET", &notify_path);
        std::env::set_var("WATCHDOG_USEC", "2000");
    }
    COUNT.with(|c| c.set(0));
    // Armed from cycle 200 to the last cycle: start-up and tear-down are not the loop.
    let summary = run_observed(&config, &shutdown, |n| {
        cycle.store(n, Ordering::SeqCst);
        ARMED.with(|a| a.set((WARM_UP..CYCLES).contains(&n)));
    })
    .unwrap();
    ARMED.with(|a| a.set(false));
    shutdown.request();
    assert_eq!(plant.join().unwrap().cycles, CYCLES);
    assert_eq!(summary.cycles, CYCLES);
    assert!(summary.fault_episodes >= 10_000, "the fault flapped only {} times", summary.fault_episodes);
    let pings = pinged.join().unwrap();
    let _ = std::fs::remove_file(&notify_path);
    // One a millisecond over the run; a full queue drops some (the loop never waits).
    eprintln!("watchdog pings during the run: {pings}");
    assert!(pings >= 500, "{pings} watchdog pings");
    // Every command was applied or refused as it should have been.
    let verdicts = feed.join().unwrap();
    let expected: Vec<(u64, bool)> = commands().into_iter().map(|(c, ok)| (c.id, ok)).collect();
    assert_eq!(verdicts, expected, "the controller's answers (id, accepted)");
    COUNT.with(Cell::get)
}

/// The same iceoryx2 traffic with no controller: per state, one torque and one telemetry
/// sample sent through the same ports.
fn bare_relay_allocations() -> usize {
    use apdl_link::controller_to_bridge::Telemetry;
    use apdl_link::controller_to_plant::TorqueCommand;
    let unit = Unit::new(&format!("alloc-r-{}", std::process::id())).unwrap();
    let shutdown = Shutdown::manual();
    let plant = plant_thread(unit.clone(), CYCLES, shutdown.clone());
    let node = services::node(&format!("relay-{}", std::process::id())).unwrap();
    let state = services::state_receiver(&node, &unit).unwrap();
    let torque = services::torque_sender(&node, &unit).unwrap();
    let command_rx = services::command_receiver(&node, &unit).unwrap();
    let modes = services::mode_receiver(&node, &unit).unwrap();
    let telemetry = services::telemetry_sender(&node, &unit).unwrap();
    let gains = services::gains_sender(&node, &unit).unwrap();
    let replies = services::reply_sender(&node, &unit).unwrap();
    let cycle = Arc::new(AtomicU64::new(0));
    let feed = feeder(unit.clone(), Arc::clone(&cycle), shutdown.clone());
    COUNT.with(|c| c.set(0));
    let mut n = 0;
    let mut next_gains_ns = 0;
    while n < CYCLES {
        // The controller's twice-a-second gains report: the same traffic.
        let now = apdl_runtime::monotonic_ns();
        if now >= next_gains_ns {
            gains.send(Default::default(), false).unwrap();
            next_gains_ns = now + apdl_controller::run::GAINS_REPEAT_NS;
        }
        // Each command: a reply, and the gains report for those that change something.
        for rx in [&modes, &command_rx] {
            while let Some(c) = rx.try_next().unwrap() {
                if c.id % 2 == 1 {
                    gains.send(Default::default(), false).unwrap();
                }
                replies.send(CommandReply::new(c.id, None, 0, 1, format_args!("relayed")), false).unwrap();
            }
        }
        let Some(s) = state.newest().unwrap() else {
            state.wait(std::time::Duration::from_millis(1)).unwrap();
            continue;
        };
        torque.send(TorqueCommand { seq: s.seq, ..TorqueCommand::default() }, true).unwrap();
        telemetry.send(Telemetry { seq: s.seq, ..Telemetry::default() }, true).unwrap();
        n += 1;
        cycle.store(n, Ordering::SeqCst);
        ARMED.with(|a| a.set((WARM_UP..CYCLES).contains(&n)));
    }
    ARMED.with(|a| a.set(false));
    shutdown.request();
    plant.join().unwrap();
    assert_eq!(feed.join().unwrap().len(), commands().len());
    COUNT.with(Cell::get)
}

/// iceoryx2 0.10 allocates an `Rc` in every `Publisher::loan_uninit` for `ipc::Service`
/// (`port/details/chunk_mut_shared_state.rs`), so no loop that publishes with it is free
/// of allocation. What is ours to prove: the controller loop adds none. It must allocate
/// exactly what the bare relay allocates (both measured here, same traffic).
#[test]
fn the_controller_loop_adds_no_allocation_to_iceoryx2s_own() {
    let relay = bare_relay_allocations();
    let ours = controller_loop_allocations();
    let steady = (CYCLES - WARM_UP) as usize;
    eprintln!("allocations over {steady} steady cycles: controller loop {ours}, bare iceoryx2 relay {relay}");
    assert!(relay > 0, "iceoryx2 no longer allocates per send: make this test demand zero");
    // Sends driven by the clock differ between the two runs by one loan each: a lockstep
    // re-send (a state re-published after 20 ms without answer), one more twice-a-second
    // gains report when the run is slower; on a loaded machine a few (5641 against 5638
    // seen while the whole suite ran). One allocation per command would be 13 more, one
    // per cycle 20 200, one per fault episode 10 000.
    assert!(ours <= relay + 6, "the controller loop allocates beyond iceoryx2: {ours} vs {relay}");
}
