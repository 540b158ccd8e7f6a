//! The whole study: 4 controllers x 5 initial states x 10 s at 1 kHz (no files written).

use apdl_study::{StudyConfig, run_study};
use criterion::{Criterion, criterion_group, criterion_main};

fn study(c: &mut Criterion) {
    let config = StudyConfig::default();
    let jobs = config.jobs(None, None).unwrap();
    let mut group = c.benchmark_group("study");
    group.sample_size(10);
    group.bench_function("paper: 20 runs of 10 s", |b| b.iter(|| run_study(&config, &jobs, &|| {}).unwrap()));
    group.finish();
}

criterion_group!(benches, study);
criterion_main!(benches);
