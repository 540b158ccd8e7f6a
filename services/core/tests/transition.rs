//! A new setpoint never steps the reference (nor its acceleration), the reference's
//! derivatives agree, and a transition given its travel can always stop inside it.

use apdl_core::Axes;
use apdl_core::reference::{MotionLimits, PaperReference, Trajectory, Transition};

#[test]
fn transition_respects_limits_arrives_and_is_consistent() {
    let limits = MotionLimits { max_rate_rad_s: [0.5, 1.0], max_accel_rad_s2: [1.0, 4.0], ..MotionLimits::default() };
    let dt = 1e-3;
    // Start mid-motion on the paper's reference: position, rate and acceleration kept.
    let start = PaperReference.sample(0.2);
    let mut t = Transition::new(start, Axes::new(-0.3, 2.4), limits);
    let first = t.step(dt);
    assert_eq!(first.theta_rad, start.theta_rad, "no step in position");
    assert_eq!(first.theta_dot_rad_s, start.theta_dot_rad_s, "no step in rate");
    let mut prev = first;
    let mut steps = 0;
    while !t.arrived() {
        let r = t.step(dt);
        for i in 0..2 {
            assert!(r.theta_ddot_rad_s2[i].abs() <= limits.max_accel_rad_s2[i] + 1e-12);
            // The acceleration ramps: the torque never steps by M a.
            assert!((r.theta_ddot_rad_s2[i] - prev.theta_ddot_rad_s2[i]).abs() <= limits.max_jerk_rad_s3[i] * dt + 1e-9, "jerk at {steps}");
            // Exact integrals of the held acceleration.
            let p = prev.theta_rad[i] + prev.theta_dot_rad_s[i] * dt + 0.5 * prev.theta_ddot_rad_s2[i] * dt * dt;
            let v = prev.theta_dot_rad_s[i] + prev.theta_ddot_rad_s2[i] * dt;
            assert!((r.theta_rad[i] - p).abs() < 1e-12 && (r.theta_dot_rad_s[i] - v).abs() < 1e-12);
        }
        // Once the initial rate has been shed, the rate limit holds.
        if steps > 3000 {
            assert!(r.theta_dot_rad_s[0].abs() <= 0.5 + 1e-9 && r.theta_dot_rad_s[1].abs() <= 1.0 + 1e-9);
        }
        prev = r;
        steps += 1;
        assert!(steps < 60_000, "never arrived: {r:?}");
    }
    assert!((prev.theta_rad - Axes::new(-0.3, 2.4)).amax() < 1e-6);
}

#[test]
fn moving_the_goal_mid_way_does_not_step_the_reference() {
    let limits = MotionLimits::default();
    let mut t = Transition::at_rest(Axes::new(0.0, 0.5), limits);
    t.set_goal(Axes::new(1.0, 1.0));
    let mut last = t.step(1e-3);
    for k in 0..3000 {
        if k == 700 {
            t.set_goal(Axes::new(-0.5, 0.2));
        }
        let r = t.step(1e-3);
        assert!((r.theta_rad - last.theta_rad).amax() <= 1.0e-3 + 1e-9, "step at {k}");
        assert!((r.theta_dot_rad_s - last.theta_dot_rad_s).amax() <= 2.0e-3 + 1e-9, "rate step at {k}");
        last = r;
    }
}

#[test]
fn moving_goal_is_caught_and_followed_with_its_rate() {
    let limits = MotionLimits::default();
    let mut t = Transition::at_rest(Axes::new(0.0, 0.0), limits);
    let rate = Axes::new(0.01, -0.005);
    let dt = 1e-3;
    for k in 0..6000 {
        let time = k as f64 * dt;
        t.set_moving_goal(Axes::new(0.2, 0.1) + rate * time, rate);
        t.step(dt);
    }
    let time = 6000.0 * dt;
    let goal = Axes::new(0.2, 0.1) + rate * time;
    assert!((t.now().theta_rad - goal).amax() < 1e-6, "{:?} vs {goal}", t.now());
    assert!((t.now().theta_dot_rad_s - rate).amax() < 1e-6);
}

/// The governor: sent far beyond an end of its travel at full rate, the reference brakes
/// in time and rests at the end, never past it.
#[test]
fn a_transition_never_runs_past_its_travel() {
    let limits = MotionLimits::default();
    let travel = [[-1.0, 1.0], [-0.1, 3.2]];
    let start = apdl_core::reference::Reference { theta_rad: Axes::new(0.0, 2.5), theta_dot_rad_s: Axes::new(1.0, 1.0), theta_ddot_rad_s2: Axes::zeros() };
    let mut t = Transition::new(start, Axes::new(5.0, 9.0), limits).within(travel);
    let mut top = Axes::new(f64::MIN, f64::MIN);
    for _ in 0..6000 {
        let r = t.step(1e-3);
        top = top.sup(&r.theta_rad);
    }
    assert!(top[0] <= 1.0 + 1e-9 && top[1] <= 3.2 + 1e-9, "passed the travel: {top:?}");
    assert!((t.now().theta_rad - Axes::new(1.0, 3.2)).amax() < 1e-3, "rests at {:?}", t.now().theta_rad);
}
