//! The controller loop.

use std::time::Duration;

use apdl_core::config::{ControllerOptions, Gains};
use apdl_core::control::{self, ControlOutput, StepInput, flags};
use apdl_core::plant::RigidBodyModel;
use apdl_core::plant::kinematics::Geometry;
use apdl_core::pointing::TargetTrack;
use apdl_core::reference::{MotionLimits, PaperReference, Reference, Trajectory, Transition};
use apdl_core::Axes;
use apdl_link::bridge_to_controller::Mode;
use apdl_link::controller_to_bridge::{Percentiles, Telemetry};
use apdl_link::controller_to_plant::TorqueCommand;
use apdl_link::plant_to_controller::PlantState;
use apdl_link::services::{self, LinkError, Unit};
use apdl_link::faults;
use apdl_runtime::{Histogram, PercentileSummary, Shutdown, WaitMode, monotonic_ns};
use serde::Serialize;

use crate::commands::{self, CommandState};

/// What the controller tracks when no command says otherwise.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ReferenceSource {
    /// (5.5), in plant time.
    Paper,
    /// Hold these angles.
    Hold(Axes),
}

#[derive(Debug, Clone)]
pub struct ControllerLoopConfig {
    pub unit: Unit,
    pub rate_hz: f64,
    pub gains: Gains,
    pub options: ControllerOptions,
    pub model: RigidBodyModel,
    pub reference: ReferenceSource,
    /// No new state for this many periods -> safe torque and STALE_STATE.
    pub stale_periods: u64,
    pub safe_torque_nm: [f64; 2],
    pub wait: WaitMode,
    /// Whether the peer blocks on events (then every send also notifies).
    pub peer_waits_on_events: bool,
    /// Stop after this many computed cycles (None: until a signal).
    pub cycles: Option<u64>,
    /// Limits of the transition to a new setpoint.
    pub limits: MotionLimits,
    /// Outlet offsets, for pointing at targets.
    pub geometry: Geometry,
}

#[derive(Debug, Clone, Serialize)]
pub struct ControllerSummary {
    pub cycles: u64,
    pub compute_us: PercentileSummary,
    pub stale_periods: u64,
    pub commands_rejected: u64,
    pub gains_version: u64,
    /// Fault episodes, in order: (name, monotonic seconds since start).
    pub faults: Vec<(String, f64)>,
}

fn code(g: &Gains) -> u32 {
    match g {
        Gains::Rnfttsm(_) => 1,
        Gains::Nfttsm(_) => 2,
        Gains::Sofntsm(_) => 3,
        Gains::Pd(_) => 4,
    }
}

fn percentiles(s: PercentileSummary) -> Percentiles {
    Percentiles { p50_us: s.p50, p99_us: s.p99, p999_us: s.p999, max_us: s.max }
}

/// Runs until a signal, `cycles`, or a link error.
pub fn run(config: &ControllerLoopConfig, shutdown: &Shutdown) -> Result<ControllerSummary, LinkError> {
    run_observed(config, shutdown, |_| {})
}

/// [`run`], calling `after_cycle(cycles)` after each computed cycle (for tests).
pub fn run_observed(
    config: &ControllerLoopConfig,
    shutdown: &Shutdown,
    mut after_cycle: impl FnMut(u64),
) -> Result<ControllerSummary, LinkError> {
    let mut controller = control::build(&config.gains, &config.options, &config.model)
        .map_err(|e| LinkError { what: "gains".into(), detail: e.to_string() })?;
    let node = services::node(&format!("apdl-controller-{}", config.unit.as_str()))?;
    let state_rx = services::state_receiver(&node, &config.unit)?;
    let torque_tx = services::torque_sender(&node, &config.unit)?;
    let command_rx = services::command_receiver(&node, &config.unit)?;
    let telemetry_tx = services::telemetry_sender(&node, &config.unit)?;
    let wake = config.peer_waits_on_events;
    let period_s = 1.0 / config.rate_hz;
    let period_ns = (1e9 / config.rate_hz).round() as u64;
    let stale_after_ns = config.stale_periods * period_ns;
    let safe = Axes::from(config.safe_torque_nm);
    let started_ns = monotonic_ns();

    let mut compute = Histogram::new();
    let mut cmd_state = CommandState::default();
    let mut summary = ControllerSummary {
        cycles: 0,
        compute_us: PercentileSummary::default(),
        stale_periods: 0,
        commands_rejected: 0,
        gains_version: 1,
        faults: Vec::new(),
    };
    let mut last: Option<(PlantState, TorqueCommand)> = None;
    let mut last_state_ns = started_ns;
    let mut next_stale_ns = 0u64;
    let mut stale = false;
    // Staleness counts only while a plant is there: before its first state, or after it
    // said goodbye, the controller just waits.
    let mut plant_present = false;
    let mut telemetry = Telemetry { controller: code(&config.gains), ..Telemetry::default() };
    // Set by the first setpoint; from then on the reference comes from it.
    let mut transition: Option<Transition> = None;
    let mut last_reference = Reference::default();
    // A tracked ship, and whether the transition has caught it (then the reference is
    // the target's own, with its exact feed-forward).
    let mut target: Option<TargetTrack> = None;
    let mut locked = false;

    while !shutdown.requested() && config.cycles.is_none_or(|n| summary.cycles < n) {
        // Commands between cycles: never blocks.
        while let Some(cmd) = command_rx.try_next()? {
            let theta_now = last.map_or(Axes::zeros(), |(s, _)| Axes::from(s.theta_rad));
            commands::apply(&cmd, controller.as_mut(), &mut cmd_state, theta_now);
            telemetry.controller = code(&controller.gains());
        }
        let mut state = state_rx.newest()?;
        if state.is_none() && config.wait == WaitMode::Event {
            state_rx.wait(Duration::from_nanos(period_ns))?;
            state = state_rx.newest()?;
        }
        let now = monotonic_ns();
        let Some(state) = state else {
            // Stale: the plant is silent. Command the safe torque once per period.
            if plant_present && now.saturating_sub(last_state_ns) > stale_after_ns && now >= next_stale_ns {
                if !stale {
                    summary.faults.push(("stale-state".into(), (now - started_ns) as f64 * 1e-9));
                    stale = true;
                }
                summary.stale_periods += 1;
                next_stale_ns = now + period_ns;
                let seq = last.map_or(0, |(s, _)| s.seq);
                torque_tx.send(TorqueCommand { seq, torque_nm: safe.into(), faults: faults::STALE_STATE, _pad: 0 }, wake)?;
                telemetry.faults = faults::STALE_STATE;
                telemetry.stale_periods = summary.stale_periods;
                telemetry_tx.send(telemetry, false)?;
            } else if config.wait == WaitMode::Spin {
                std::hint::spin_loop();
            }
            continue;
        };
        last_state_ns = now;
        stale = false;
        plant_present = state.faults & faults::PLANT_STOPPED == 0;
        if !plant_present {
            continue;
        }
        // The same state again (lockstep re-send): answer again, compute nothing.
        if let Some((prev, answer)) = last
            && prev.seq == state.seq
        {
            torque_tx.send(answer, wake)?;
            continue;
        }
        // A plant that restarted counts from 0 again: forget the old history.
        if last.is_some_and(|(prev, _)| state.seq < prev.seq) {
            controller.reset();
        }
        let theta = Axes::from(state.theta_rad);
        if cmd_state.reset_pending {
            // Leaving ESTOP: the mechanism may have moved under the safe torque. Start
            // again from where it is, at rest, towards the goal it had.
            controller.reset();
            let goal = transition.map_or(theta, |t| t.goal());
            transition = Some(Transition::new(Reference::hold(theta), goal, config.limits));
            cmd_state.reset_pending = false;
        }
        // Where the reference would be now, so a new goal does not make it jump.
        let from = if summary.cycles > 0 { last_reference.advanced(period_s) } else { Reference::hold(theta) };
        if let Some(v) = cmd_state.new_target.take() {
            target = Some(TargetTrack {
                geometry: config.geometry,
                t0_s: state.plant_time_s,
                position_m: [v[0], v[1], v[2]].into(),
                velocity_mps: [v[3], v[4], v[5]].into(),
            });
            locked = false;
            transition = Some(Transition::new(from, from.theta_rad, config.limits));
        }
        if let Some(goal) = cmd_state.new_goal.take() {
            target = None;
            transition = Some(Transition::new(from, goal, config.limits));
        }
        let reference = match (transition.as_mut(), config.reference) {
            (Some(_), _) if locked && target.is_some() => target.as_ref().map_or(last_reference, |tr| tr.sample(state.plant_time_s)),
            (Some(t), _) if cmd_state.mode != Mode::Estop => {
                if let Some(tr) = target.as_ref() {
                    let goal = tr.sample(state.plant_time_s);
                    t.set_moving_goal(goal.theta_rad, goal.theta_dot_rad_s);
                    let r = t.step(period_s);
                    let next = tr.sample(state.plant_time_s + period_s);
                    locked = (t.now().theta_rad - next.theta_rad).amax() < 1e-8
                        && (t.now().theta_dot_rad_s - next.theta_dot_rad_s).amax() < 1e-7;
                    r
                } else {
                    t.step(period_s)
                }
            }
            (Some(_), _) => last_reference,
            (None, ReferenceSource::Hold(a)) => Reference::hold(a),
            (None, ReferenceSource::Paper) => PaperReference.sample(state.plant_time_s),
        };
        last_reference = reference;
        let input = StepInput { measurement: state.measurement(), reference, period_s };
        let t0 = monotonic_ns();
        let output = if cmd_state.mode == Mode::Estop {
            ControlOutput { torque_nm: safe, ..ControlOutput::default() }
        } else {
            controller.step(&input)
        };
        let compute_ns = monotonic_ns() - t0;
        compute.record_ns(compute_ns);
        let mut fault_bits = 0;
        if output.flags & flags::NONFINITE_INPUT != 0 {
            fault_bits |= faults::BAD_STATE;
        }
        if output.flags & flags::TORQUE_LIMITED != 0 {
            fault_bits |= faults::TORQUE_LIMITED;
        }
        if cmd_state.mode == Mode::Estop {
            fault_bits |= faults::ESTOP;
        }
        let answer = TorqueCommand { seq: state.seq, torque_nm: output.torque_nm.into(), faults: fault_bits, _pad: 0 };
        torque_tx.send(answer, wake)?;
        last = Some((state, answer));
        summary.cycles += 1;

        // Telemetry after the torque is out: it never delays the plant.
        fill_telemetry(&mut telemetry, &state, &reference, &output);
        telemetry.faults = fault_bits | state.faults;
        telemetry.mode = cmd_state.mode as u32;
        telemetry.gains_version = cmd_state.gains_version;
        telemetry.last_command_id = cmd_state.last_command_id;
        telemetry.commands_rejected = cmd_state.rejected;
        telemetry.cycles = summary.cycles;
        telemetry.compute_ns = compute_ns;
        telemetry.latency_ns = state.last_latency_ns;
        telemetry.deadline_misses = state.deadline_misses;
        if summary.cycles % 256 == 1 {
            telemetry.compute = percentiles(compute.summary());
        }
        telemetry.published_ns = monotonic_ns();
        telemetry_tx.send(telemetry, false)?;
        after_cycle(summary.cycles);
    }
    summary.compute_us = compute.summary();
    summary.commands_rejected = cmd_state.rejected;
    summary.gains_version = cmd_state.gains_version;
    Ok(summary)
}

fn fill_telemetry(t: &mut Telemetry, s: &PlantState, r: &Reference, o: &ControlOutput) {
    t.seq = s.seq;
    t.t_s = s.plant_time_s;
    t.theta_rad = s.theta_rad;
    // The controller's view: measured, or estimated from encoder angles.
    t.theta_dot_rad_s = (o.e2_rad_s + r.theta_dot_rad_s).into();
    t.theta_ref_rad = r.theta_rad.into();
    t.theta_dot_ref_rad_s = r.theta_dot_rad_s.into();
    t.theta_ddot_ref_rad_s2 = r.theta_ddot_rad_s2.into();
    t.e1_rad = o.e1_rad.into();
    t.e2_rad_s = o.e2_rad_s.into();
    t.sigma = o.sigma.into();
    t.torque_nm = o.torque_nm.into();
    t.u_eq_nm = o.u_eq_nm.into();
    t.u_tddo_nm = o.u_tddo_nm.into();
    t.u_re_nm = o.u_re_nm.into();
    t.d_hat_rad_s2 = o.d_hat_rad_s2.into();
}
