//! One controller step, and one plant period, allocate nothing: a counting global
//! allocator over thousands of steps of the closed loop.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use apdl_core::State4;
use apdl_core::config::{ControllerKind, ControllerOptions};
use apdl_core::control::{self, StepInput};
use apdl_core::plant::{PlantConfig, Simulator};
use apdl_core::reference::{PaperReference, Trajectory};

struct Counting;

thread_local! {
    // Per thread, so tests running in parallel do not count each other.
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

fn count() {
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

#[allow(unsafe_code)]
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn controller_steps_and_plant_periods_do_not_allocate() {
    let encoder = PlantConfig { encoder: Some(Default::default()), torque_limit_nm: Some([250.0, 120.0]), ..PlantConfig::paper() };
    for (kind, config) in ControllerKind::ALL.into_iter().flat_map(|k| [(k, PlantConfig::paper()), (k, encoder.clone())]) {
        let mut controller = control::build(&kind.paper_gains(), &ControllerOptions::default(), &config.nominal).unwrap();
        let mut plant = Simulator::new(&config, State4::new(0.2, 2.1, 0.0, -0.1));
        let period = 1e-3;
        // Warm up outside the count.
        let m = plant.measure();
        controller.step(&StepInput { measurement: m, reference: PaperReference.sample(0.0), period_s: period });
        let before = allocations();
        for k in 1..5000u64 {
            let measurement = plant.measure();
            let reference = PaperReference.sample(k as f64 * period);
            let out = controller.step(&StepInput { measurement, reference, period_s: period });
            plant.advance_to(&out.torque_nm, (k + 1) as f64 * period);
        }
        let after = allocations();
        assert_eq!(after - before, 0, "{kind}: {} allocations in 5000 steps", after - before);
    }
}

/// The supervisor's cycle, with the inertia identified (on by default) while the paper's
/// reference moves the mechanism and the estimate is solved each exciting period.
#[test]
fn supervisor_cycles_identifying_the_inertia_do_not_allocate() {
    use apdl_core::supervisor::{Idle, Supervisor, SupervisorConfig};
    let config = PlantConfig { encoder: Some(Default::default()), torque_limit_nm: Some([250.0, 120.0]), inertia_ratio: Some(0.7), ..PlantConfig::paper() };
    let options = ControllerOptions::default();
    assert!(options.inertia_identification.enabled);
    let mut sup = Supervisor::new(&ControllerKind::Rnfttsm.paper_gains(), SupervisorConfig::new(1e-3, options, config.nominal, Idle::Paper)).unwrap();
    let mut plant = Simulator::new(&config, State4::new(0.2, 2.1, 0.0, -0.1));
    apdl_core::closed_loop::run(&mut sup, &mut plant, 1, |_| {});
    let before = allocations();
    apdl_core::closed_loop::run(&mut sup, &mut plant, 3000, |_| {});
    let after = allocations();
    assert_eq!(after - before, 0, "{} allocations in 3000 cycles", after - before);
    assert!(sup.identified_inertia_ratio().is_some(), "the move excited the identification");
}

#[test]
fn the_counter_counts() {
    let before = allocations();
    let v = std::hint::black_box(vec![1u8; 64]);
    drop(v);
    assert!(allocations() > before);
}
