use apdl_core::bounds::{SettlingBounds, sliding_time_s};
use apdl_core::config::FixedTimeGains;

#[test]
fn paper_bounds_are_exact() {
    let b = SettlingBounds::of(&FixedTimeGains::paper_rnfttsm());
    assert_eq!(b.reaching_s, [3.75, 3.75]);
    assert_eq!(b.sliding_s, [0.125, 0.125]);
    assert_eq!(b.total_s, [3.875, 3.875]);
}

#[test]
fn gains_pair_with_their_own_exponents() {
    // k1 belongs to p/q, k2 to m/n: doubling k1 halves only the q/((q-p) k1) = 2.25 s part.
    let mut g = FixedTimeGains::paper_rnfttsm();
    g.k1 = [1.0, 0.5];
    let b = SettlingBounds::of(&g);
    assert_eq!(b.reaching_s, [1.5 + 1.125, 3.75]);
}

#[test]
fn theorem_one_is_below_one_over_beta() {
    for e in [1e-6, 0.1, 1.0, 3.0, 1e6] {
        let t = sliding_time_s(4.0, e);
        assert!(t > 0.0 && t < 0.25, "{e}: {t}");
    }
    assert!((sliding_time_s(2.0, 3.0) - 3f64.sqrt() / 4.0).abs() < 1e-15);
}
