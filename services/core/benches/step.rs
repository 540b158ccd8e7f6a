//! One controller step of each kind, and one plant period, at the paper's operating point.

use std::hint::black_box;

use apdl_core::config::{ControllerKind, ControllerOptions};
use apdl_core::control::{self, StepInput};
use apdl_core::plant::{ActuatorConfig, PlantConfig, Simulator};
use apdl_core::reference::{PaperReference, Trajectory};
use apdl_core::{Axes, State4};
use criterion::{Criterion, criterion_group, criterion_main};

fn steps(c: &mut Criterion) {
    let cfg = PlantConfig::paper();
    let mut plant = Simulator::new(&cfg, State4::new(0.2, 2.1, 0.0, -0.1));
    let input = StepInput { measurement: plant.measure(), reference: PaperReference.sample(0.3), period_s: 1e-3 };
    for kind in ControllerKind::ALL {
        let mut ctrl = control::build(&kind.paper_gains(), &ControllerOptions::default(), &cfg.nominal).unwrap();
        let name = if kind == ControllerKind::Rnfttsm { "controller step/rnfttsm+tddo".to_owned() } else { format!("controller step/{kind}") };
        c.bench_function(&name, |b| b.iter(|| ctrl.step(black_box(&input))));
    }
    // The envelope's discrete stability check (on the loop thread, once per gain change),
    // with a real drive over the default inertia range, and a real drive's plant period.
    let gains = ControllerKind::Rnfttsm.paper_gains();
    let context = apdl_core::supervisor::envelope::LoopContext {
        actuator: ActuatorConfig { delay_periods: 1, torque_lag_s: 1.5e-3 },
        inertia_ratio_range: apdl_core::supervisor::envelope::DEFAULT_INERTIA_RATIO_RANGE,
        ..apdl_core::supervisor::envelope::LoopContext::ideal(1e-3)
    };
    c.bench_function("envelope check/delay + torque lag, 17 inertia ratios", |b| {
        b.iter(|| apdl_core::supervisor::envelope::check(black_box(&gains), black_box(&context)))
    });
    let real = PlantConfig { actuator: context.actuator, friction: apdl_core::plant::FrictionConfig { coulomb_nm: [5.0; 2], stiction_nm: [6.0; 2], viscous_nm_s: [2.0; 2] }, ..cfg.clone() };
    let mut real_sim = Simulator::new(&real, State4::new(0.2, 2.1, 0.0, -0.1));
    let mut kr = 0u64;
    c.bench_function("plant period/1 ms, real drive and friction", |b| {
        b.iter(|| {
            kr += 1;
            real_sim.advance_to(black_box(&Axes::new(1.0, -20.0)), kr as f64 * 1e-3);
        })
    });
    let mut sim = plant.clone();
    let mut k = 0u64;
    c.bench_function("plant period/1 ms, 10 RK4 steps", |b| {
        b.iter(|| {
            k += 1;
            sim.advance_to(black_box(&Axes::new(1.0, -20.0)), k as f64 * 1e-3);
        })
    });
}

criterion_group!(benches, steps);
criterion_main!(benches);
