//! Measures absolute-deadline sleep overshoot on this machine: `cargo run --release -p apdl-runtime --example sleep_jitter`.
use apdl_runtime::{Histogram, monotonic_ns, sleep_until_ns};
fn main() {
    let slack = std::env::args().nth(1).map_or(true, |a| a != "noslack");
    if slack {
        apdl_runtime::clock::set_timer_slack_ns(1);
    }
    let mut h = Histogram::new();
    let period = 1_000_000;
    let start = monotonic_ns() + period;
    for k in 0..3000u64 {
        let d = start + k * period;
        sleep_until_ns(d);
        h.record_ns(monotonic_ns() - d);
    }
    println!("slack={slack} overshoot {:?}", h.summary());
}
