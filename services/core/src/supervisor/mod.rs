//! The station's supervisor: modes, commands, the choice of reference, the joint limits,
//! divergence and stops, around one controller. Pure and clock-free: commands, mode and
//! measurements go in; the step's reference and torque, fault bits and the reply to each
//! command come out. The controller process and [`crate::closed_loop`] both run it, so
//! lockstep equals simulate by construction. Not in the paper, which studies the law only.

pub mod command;
pub mod envelope;
pub mod feasible;

pub use command::{Applied, Command, Mode, Refusal, Reply, TargetSpec};

use crate::config::{ConfigError, ControllerKind, ControllerOptions, Gains, PdGains};
use crate::control::{self, ComputedTorquePd, ControlOutput, Controller, RateStage, StepInput};
use crate::faults;
use crate::identify::InertiaIdentifier;
use crate::plant::kinematics::Geometry;
use crate::plant::{Measurement, RigidBodyModel};
use crate::pointing::{JointLimits, TargetTrack};
use crate::reference::transition::GOVERNOR_SHARE;
use crate::reference::{MotionLimits, PaperReference, Reference, Trajectory, Transition, stopping_distance};
use crate::Axes;

/// What the reference is before any setpoint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Idle {
    /// (5.5), in plant time: the paper's study.
    Paper,
    /// Come to rest at these angles.
    Hold(Axes),
    /// Hold wherever the mechanism is at the first measurement: a controller that
    /// restarts under a running station takes over without moving it.
    Here,
}

/// How the supervisor protects the mechanism.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SupervisorConfig {
    /// Control period T, s.
    pub period_s: f64,
    pub options: ControllerOptions,
    pub model: RigidBodyModel,
    /// Where the reference may go; targets outside are dropped.
    pub limits: JointLimits,
    /// Measured angles beyond the limits by more than this stop the station, rad.
    pub soft_margin_rad: f64,
    /// Transitions to a new setpoint.
    pub motion: MotionLimits,
    /// Deceleration of a controlled stop, rad/s² per axis.
    pub stop_decel_rad_s2: [f64; 2],
    pub geometry: Geometry,
    pub idle: Idle,
    /// Periods without a state before STALE_STATE.
    pub stale_periods: u64,
    /// Periods the torque may sit on its limit while the error grows before DIVERGING.
    pub divergence_periods: u64,
    /// Errors below this never count as divergence, rad.
    pub divergence_min_error_rad: f64,
    /// An error beyond this is divergence at once, rad.
    pub max_error_rad: f64,
    /// True over model inertia the gains must be stable for ([`envelope::check`]).
    pub inertia_ratio_range: [f64; 2],
    /// The paper's literal law may be set (the study's supervisor; a station's only when
    /// its file says so).
    pub allow_literal_law: bool,
    /// A bound on the disturbance torque, N m per axis (the feasible acceleration keeps it).
    pub disturbance_bound_nm: [f64; 2],
}

impl SupervisorConfig {
    /// Defaults for a station at `period_s`.
    pub fn new(period_s: f64, options: ControllerOptions, model: RigidBodyModel, idle: Idle) -> Self {
        Self {
            period_s,
            options,
            model,
            limits: JointLimits::default(),
            soft_margin_rad: 0.05,
            motion: MotionLimits::default(),
            // Azimuth 250 N m on 17.4 kg m² gives 14 rad/s², pitch (120 - 22) N m on
            // 2.5 kg m² 39: 4 rad/s² leaves most of it for the error and the disturbance.
            stop_decel_rad_s2: [4.0; 2],
            geometry: Geometry::default(),
            idle,
            stale_periods: 5,
            divergence_periods: (0.2 / period_s).round().max(1.0) as u64,
            divergence_min_error_rad: 0.02,
            // The study starts up to 1.25 rad off its reference; half a turn is never normal.
            max_error_rad: std::f64::consts::PI,
            inertia_ratio_range: envelope::DEFAULT_INERTIA_RATIO_RANGE,
            allow_literal_law: false,
            disturbance_bound_nm: {
                let b = crate::plant::Disturbance::paper().bound_nm();
                [b[0], b[1]]
            },
        }
    }

    /// The acceleration each axis can always command ([`feasible::feasible_accel_rad_s2`]).
    pub fn feasible_accel_rad_s2(&self) -> [f64; 2] {
        feasible::feasible_accel_rad_s2(
            &self.model,
            self.options.torque_limit_nm,
            &self.limits,
            self.motion.max_rate_rad_s,
            self.inertia_ratio_range[1],
            self.disturbance_bound_nm,
        )
    }

    /// The loop a gain set is checked against.
    pub fn loop_context(&self) -> envelope::LoopContext {
        envelope::LoopContext {
            period_s: self.period_s,
            actuator: self.options.actuator,
            inertia_ratio_range: self.inertia_ratio_range,
            allow_literal_law: self.allow_literal_law,
        }
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        use crate::config::ensure;
        ensure(self.period_s.is_finite() && self.period_s > 0.0, "period_s", "must be finite and > 0")?;
        self.options.validate()?;
        self.model.validate()?;
        self.motion.validate()?;
        ensure(self.stop_decel_rad_s2.iter().all(|a| a.is_finite() && *a > 0.0), "stop_decel_rad_s2", "must be finite and > 0")?;
        ensure(self.soft_margin_rad.is_finite() && self.soft_margin_rad >= 0.0, "soft_margin_rad", "must be finite and >= 0")?;
        let [lo, hi] = self.inertia_ratio_range;
        ensure(lo.is_finite() && hi.is_finite() && 0.1 <= lo && lo <= hi && hi <= 10.0, "inertia_ratio_range", "must be [lo, hi] with 0.1 <= lo <= hi <= 10")?;
        let l = &self.limits;
        ensure(l.azimuth_rad[0] < l.azimuth_rad[1] && l.pitch_rad[0] < l.pitch_rad[1], "limits", "lower must be below upper")?;
        ensure(self.stale_periods >= 1 && self.divergence_periods >= 1, "stale_periods", "must be >= 1")?;
        Ok(())
    }
}

/// Growth of the divergence measure over the window that counts: a margin for the
/// discrete steps and the estimated rate's noise.
const DIVERGENCE_GROWTH: f64 = 1.05;

/// A stop ramps its deceleration this many times faster than a move ramps its
/// acceleration: 1000 rad/s³ by default, 4 ms to the default 4 rad/s².
const STOP_JERK_FACTOR: f64 = 5.0;

/// The least deceleration that stops rate `v` within `d` with deceleration ramped at `j`
/// ([`stopping_distance`] = d, the smaller root); infinite where no deceleration can.
fn decel_to_stop_within(v: f64, d: f64, j: f64) -> f64 {
    if v == 0.0 {
        return 0.0;
    }
    // v a² - 2 d j a + v² j = 0.
    let disc = d * d * j * j - v * v * v * j;
    if d <= 0.0 || disc < 0.0 { f64::INFINITY } else { (d * j - disc.sqrt()) / v }
}

/// A stop that must brake harder than configured to stay in the travel plans for this
/// much more deceleration than [`decel_to_stop_within`] (as far as the feasible one allows).
const STOP_DECEL_MARGIN: f64 = 1.1;

/// The stop law: computed-torque PD on the nominal model (gravity compensated) with the
/// TDDO's compensation, whatever the running gains, so a hold rejects the disturbance as
/// the running law does. ω_n = 20 rad/s, critically damped.
const STOP_GAINS: PdGains = PdGains { kp: [400.0; 2], kd: [40.0; 2] };

/// One cycle's result.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Cycle {
    pub reference: Reference,
    pub output: ControlOutput,
    /// [`faults`] bits of the supervisor.
    pub faults: u32,
    pub mode: Mode,
}

/// See the module documentation.
#[derive(Debug)]
pub struct Supervisor {
    config: SupervisorConfig,
    law: Box<dyn Controller>,
    stop_law: ComputedTorquePd,
    rates: RateStage,
    mode: Mode,
    gains_version: u64,
    /// Moves the reference to a goal or onto a target.
    transition: Option<Transition>,
    target: Option<TargetTrack>,
    /// The transition has caught the target: the reference is the target's own.
    locked: bool,
    rerouting: bool,
    /// The braking reference of a stop.
    braking: Transition,
    last_reference: Reference,
    last_input: Option<StepInput>,
    last_output: ControlOutput,
    silent_periods: u64,
    /// Faults kept until the next RUN, HOLD or setpoint.
    latched: u32,
    pinned_periods: u64,
    pinned_from_rad: f64,
    /// Signs of e1 (>= 0) when the count began.
    pinned_sides: [bool; 2],
    /// The linear laws of the last gain set that passed the stability check.
    stable_laws: Option<[Option<crate::control::stability::LinearLaw>; 2]>,
    /// [`SupervisorConfig::feasible_accel_rad_s2`], rad/s².
    feasible_rad_s2: [f64; 2],
    /// The drive's faults last seen ([`Supervisor::plant_faults`]).
    drive_faults: u32,
    /// The inertia identified online, when the options ask for it.
    identifier: Option<InertiaIdentifier>,
    /// The ratio the laws' model carries.
    model_ratio: f64,
}

fn wrap_pi(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

/// Rough time for a transition over `d` rad: accelerate, cruise, brake (each ramp of the
/// acceleration adds a / j), settle.
fn travel_time_s(d: f64, v: f64, a: f64, j: f64) -> f64 {
    let d = d.abs();
    let t = if d > v * v / a { d / v + v / a } else { 2.0 * (d / a).sqrt() };
    if d > 0.0 { t + a / j + 0.15 } else { 0.0 }
}

impl Supervisor {
    pub fn new(gains: &Gains, config: SupervisorConfig) -> Result<Self, ConfigError> {
        config.validate()?;
        // The law knows what the torque can do (its surface stays within it).
        let options = ControllerOptions { feasible_accel_rad_s2: config.options.saturation_aware.then(|| config.feasible_accel_rad_s2()), ..config.options };
        let law = control::build_law(gains, &options, &config.model)?;
        let here = match config.idle {
            Idle::Hold(a) => a,
            Idle::Paper => PaperReference.sample(0.0).theta_rad,
            Idle::Here => Axes::zeros(),
        };
        Ok(Self {
            law,
            stop_law: ComputedTorquePd::new(STOP_GAINS, config.options, config.model).with_tddo(crate::config::DEFAULT_TDDO_SMOOTHING),
            rates: RateStage::new(&config.options, &config.model),
            mode: Mode::Run,
            gains_version: 1,
            transition: None,
            target: None,
            locked: false,
            rerouting: false,
            braking: Transition::at_rest(here, config.motion),
            last_reference: Reference::hold(here),
            last_input: None,
            last_output: ControlOutput::default(),
            silent_periods: 0,
            latched: 0,
            pinned_periods: 0,
            pinned_from_rad: 0.0,
            pinned_sides: [true; 2],
            stable_laws: None,
            feasible_rad_s2: config.feasible_accel_rad_s2(),
            drive_faults: 0,
            identifier: config
                .options
                .inertia_identification
                .enabled
                .then(|| InertiaIdentifier::new(config.options.inertia_identification, config.inertia_ratio_range, config.period_s)),
            model_ratio: 1.0,
            config,
        })
    }

    pub fn config(&self) -> &SupervisorConfig {
        &self.config
    }
    pub fn mode(&self) -> Mode {
        self.mode
    }
    pub fn kind(&self) -> ControllerKind {
        self.law.kind()
    }
    pub fn gains(&self) -> Gains {
        self.law.gains()
    }
    pub fn gains_version(&self) -> u64 {
        self.gains_version
    }

    /// True over model inertia the laws use now: identified, or 1 (the model's).
    pub fn inertia_ratio(&self) -> f64 {
        self.model_ratio
    }

    /// The identified ratio, once enough motion has excited it.
    pub fn identified_inertia_ratio(&self) -> Option<f64> {
        self.identifier.as_ref().and_then(|id| id.estimate())
    }

    /// Feeds the identifier one sample; the laws, the observer and the stop law take the
    /// model it gives ([`crate::identify`]).
    fn identify(&mut self, measured: &Measurement, estimated: &Measurement) {
        let Some(id) = self.identifier.as_mut() else { return };
        let ratio = id.update(&self.config.model, measured.t_s, &measured.theta_rad, &estimated.theta_dot_rad_s, &estimated.theta_ddot_rad_s2, &measured.applied_torque_nm);
        if (ratio - self.model_ratio).abs() > 1e-6 * self.model_ratio {
            self.model_ratio = ratio;
            let model = self.config.model.scaled_parts(ratio, 1.0);
            self.law.set_model(&model);
            self.stop_law.set_model(&model);
            self.rates.set_model(&model);
        }
    }

    /// How far the tracked target is at plant time `t_s`, m (None: not tracking one).
    pub fn target_range_m(&self, t_s: f64) -> Option<f64> {
        self.target.map(|tr| tr.position_at(t_s).norm())
    }

    /// Continues the version count of a predecessor (a restarted controller): the first
    /// set is `version`, the next accepted one `version + 1`.
    pub fn continue_versions_from(&mut self, version: u64) {
        self.gains_version = version.max(1);
    }

    fn reply(&self, outcome: Result<Applied, Refusal>) -> Reply {
        Reply { outcome, mode: self.mode, gains_version: self.gains_version }
    }

    /// Where the reference is at the start of the coming period.
    fn now(&self) -> Reference {
        if self.last_input.is_none() {
            return self.last_reference;
        }
        if self.mode == Mode::Estop { self.braking.now() } else { self.last_reference.advanced(self.config.period_s) }
    }

    fn clamp_to_limits(&self, theta: Axes) -> Axes {
        let l = &self.config.limits;
        Axes::new(theta[0].clamp(l.azimuth_rad[0], l.azimuth_rad[1]), theta[1].clamp(l.pitch_rad[0], l.pitch_rad[1]))
    }

    /// Where `r` comes to rest braking at `decel` with `jerk`, inside the joint limits.
    fn stopping_point(&self, r: &Reference, decel: [f64; 2], jerk: [f64; 2]) -> Axes {
        let v = r.theta_dot_rad_s;
        let d = |i: usize| stopping_distance(v[i], decel[i], jerk[i]).copysign(v[i]);
        self.clamp_to_limits(r.theta_rad + Axes::new(d(0), d(1)))
    }

    /// [lo, hi] of the reference per axis.
    fn travel(&self) -> [[f64; 2]; 2] {
        [self.config.limits.azimuth_rad, self.config.limits.pitch_rad]
    }

    /// A transition of RUN and HOLD from `from` to `goal`, within the motion limits and the travel.
    fn move_to(&self, from: Reference, goal: Axes) -> Transition {
        Transition::new(from, goal, self.config.motion).within(self.travel())
    }

    fn arrival_s(&self, from: &Axes, goal: &Axes) -> f64 {
        let m = &self.config.motion;
        (0..2).map(|i| travel_time_s(goal[i] - from[i], m.max_rate_rad_s[i], m.max_accel_rad_s2[i], m.max_jerk_rad_s3[i])).fold(0.0, f64::max)
    }

    /// Applies one command between cycles. A refused command changes nothing.
    pub fn command(&mut self, cmd: &Command) -> Reply {
        let outcome = match *cmd {
            Command::Angles(goal) => self.go_to(goal),
            Command::Target(t) => self.track(t),
            Command::Gains(g) => self.set_gains(&g),
            Command::Mode(m) => Ok(self.set_mode(m)),
        };
        self.reply(outcome)
    }

    /// A motion is planned, and its arrival promised, only on a plant that is there.
    fn plant_live(&self) -> Result<(), Refusal> {
        if self.last_input.is_none() {
            return Err(Refusal::NoPlant);
        }
        if self.silent_periods >= self.config.stale_periods {
            return Err(Refusal::PlantSilent { for_s: self.silent_periods as f64 * self.config.period_s });
        }
        Ok(())
    }

    fn go_to(&mut self, goal: Axes) -> Result<Applied, Refusal> {
        if self.mode == Mode::Estop {
            return Err(Refusal::Stopped);
        }
        self.plant_live()?;
        self.config.limits.check(&goal)?;
        let from = self.now();
        self.target = None;
        self.locked = false;
        self.rerouting = false;
        self.transition = Some(self.move_to(from, goal));
        self.mode = Mode::Run;
        self.latched = 0;
        Ok(Applied::Goal { goal, arrival_s: self.arrival_s(&from.theta_rad, &goal) })
    }

    fn track(&mut self, t: TargetSpec) -> Result<Applied, Refusal> {
        if self.mode == Mode::Estop {
            return Err(Refusal::Stopped);
        }
        self.plant_live()?;
        let t0 = self.last_input.map_or(0.0, |i| i.measurement.t_s);
        let track = TargetTrack { geometry: self.config.geometry, t0_s: t0, position_m: t.position_m, velocity_mps: t.velocity_mps };
        track.validate(&self.config.limits)?;
        let from = self.now();
        // `validate` checked the pitch limits, the only thing `place` can refuse.
        let aim = self.place(track.sample(t0), from.theta_rad[0]).map_or(from.theta_rad, |(g, _)| g.theta_rad);
        self.target = Some(track);
        self.locked = false;
        self.rerouting = false;
        self.transition = Some(self.move_to(from, from.theta_rad));
        self.mode = Mode::Run;
        self.latched = 0;
        Ok(Applied::Target { aim, arrival_s: self.arrival_s(&from.theta_rad, &aim) })
    }

    fn set_gains(&mut self, gains: &Gains) -> Result<Applied, Refusal> {
        if gains.kind() != self.law.kind() {
            return Err(Refusal::WrongController { running: self.law.kind(), given: gains.kind() });
        }
        gains.check()?;
        if *gains == self.law.gains() {
            return Ok(Applied::GainsUnchanged { version: self.gains_version });
        }
        // The eigenvalues only for a linear law not checked before: a burst of gain sets
        // that differ in β or k1 must not cost the loop a Schur decomposition each.
        let context = self.config.loop_context();
        envelope::check_structure(gains, &context)?;
        let laws = envelope::linear_laws(gains, self.config.period_s);
        if self.stable_laws != Some(laws) {
            envelope::check_stability(gains, &context)?;
            self.stable_laws = Some(laws);
        }
        // The torque the set would demand now, on the last cycle's input.
        if self.mode != Mode::Estop
            && let Some(input) = self.last_input
        {
            let trial = self.law.preview(gains, &input)?;
            let limit = self.config.options.torque_limit_nm;
            for i in 0..2 {
                if trial.limited[i] && !self.last_output.limited[i] {
                    return Err(Refusal::Demand {
                        axis: ["azimuth", "pitch"][i],
                        demand_nm: trial.demand_nm[i],
                        limit_nm: limit[i],
                        running_nm: self.last_output.torque_nm[i],
                    });
                }
            }
        }
        self.law.set_gains(gains)?;
        self.gains_version += 1;
        Ok(Applied::Gains { version: self.gains_version })
    }

    fn set_mode(&mut self, to: Mode) -> Applied {
        let from = self.mode;
        let mut stop_s = None;
        match (from, to) {
            (a, b) if a == b => {}
            (_, Mode::Estop) => {
                let m = self.last_input.map(|i| i.measurement);
                let s = self.enter_stop(m.as_ref());
                stop_s = self.plant_live().is_ok().then_some(s);
            }
            (Mode::Estop, _) => {
                // Bumpless: from the braking reference (at rest, where the mechanism is),
                // with the law's memory cleared; RUN goes on to the goal it had.
                self.law.reset();
                // From where the mechanism is, at rest: the stop law holds it within a few
                // mrad of the braking reference, and the running law must start at e1 = 0.
                let here = self.last_input.map_or(self.braking.now(), |i| Reference::hold(i.measurement.theta_rad));
                let goal = match (to, self.transition) {
                    (Mode::Run, Some(t)) if self.target.is_none() => t.goal(),
                    _ => here.theta_rad,
                };
                if to == Mode::Hold {
                    self.target = None;
                }
                self.locked = false;
                self.rerouting = false;
                self.transition = Some(self.move_to(here, goal));
                self.last_reference = here;
                self.latched = 0;
            }
            (Mode::Run, Mode::Hold) => {
                let from_ref = self.now();
                let goal = self.stopping_point(&from_ref, self.config.motion.max_accel_rad_s2, self.config.motion.max_jerk_rad_s3);
                self.target = None;
                self.locked = false;
                self.rerouting = false;
                self.transition = Some(self.move_to(from_ref, goal));
            }
            _ => {}
        }
        if to != Mode::Estop {
            self.latched = 0;
        }
        self.mode = to;
        Applied::Mode { from, to, stop_s }
    }

    /// Starts a controlled stop from the measured state; returns the braking time, s.
    fn enter_stop(&mut self, m: Option<&Measurement>) -> f64 {
        let start = match m {
            // From where the mechanism is and how fast, with the acceleration it was given:
            // the braking reference ramps from it, so the torque does not step.
            Some(m) => Reference {
                theta_rad: m.theta_rad,
                theta_dot_rad_s: m.theta_dot_rad_s,
                theta_ddot_rad_s2: if crate::math::all_finite(self.last_reference.theta_ddot_rad_s2.as_slice()) {
                    self.last_reference.theta_ddot_rad_s2
                } else {
                    Axes::zeros()
                },
            },
            None => Reference::hold(self.last_reference.theta_rad),
        };
        let (decel, in_travel) = self.stop_decel(&start);
        if !in_travel {
            self.latched |= faults::CANNOT_STOP_IN_TRAVEL;
        }
        let jerk = self.stop_jerk();
        let goal = self.stopping_point(&start, decel, jerk);
        let limits = MotionLimits { max_rate_rad_s: self.config.motion.max_rate_rad_s, max_accel_rad_s2: decel, max_jerk_rad_s3: jerk };
        self.braking = Transition::new(start, goal, limits).within(self.travel());
        self.stop_law.reset();
        self.mode = Mode::Estop;
        self.pinned_periods = 0;
        // The S-curve takes a / j longer than braking at a from the start.
        (0..2).map(|i| start.theta_dot_rad_s[i].abs() / decel[i] + decel[i] / jerk[i]).fold(0.0, f64::max)
    }

    /// The deceleration of a stop from `start`: the configured one, or harder where that
    /// would pass the end of the travel, up to the feasible one (`false`: even that cannot
    /// stop inside the travel, so it brakes at the feasible maximum).
    fn stop_decel(&self, start: &Reference) -> ([f64; 2], bool) {
        let l = &self.config.limits;
        let travel = [l.azimuth_rad, l.pitch_rad];
        let mut decel = self.config.stop_decel_rad_s2;
        let mut in_travel = true;
        for i in 0..2 {
            let (p, v) = (start.theta_rad[i], start.theta_dot_rad_s[i]);
            let room = if v > 0.0 { travel[i][1] - p } else { p - travel[i][0] };
            // The braking transition follows the S-curve of `stopping_distance`; planning a
            // little harder absorbs its discrete steps.
            let needed = decel_to_stop_within(v.abs(), room, self.stop_jerk()[i]);
            let cap = self.feasible_rad_s2[i].max(decel[i]);
            if needed > cap {
                in_travel = false;
            }
            decel[i] = decel[i].max(STOP_DECEL_MARGIN * needed).min(cap);
        }
        (decel, in_travel)
    }

    /// A stop ramps its deceleration faster than a move: [`STOP_JERK_FACTOR`] times.
    fn stop_jerk(&self) -> [f64; 2] {
        self.config.motion.max_jerk_rad_s3.map(|j| STOP_JERK_FACTOR * j)
    }

    fn trip(&mut self, bit: u32, m: &Measurement) {
        self.latched |= bit;
        if self.mode != Mode::Estop {
            self.enter_stop(Some(m));
        }
        self.law.reset();
    }

    /// The target's reference with its azimuth unwrapped next to `near` and kept within
    /// the travel (the other turn when it leaves it: `true`). `Err`: a fault bit, the
    /// target cannot be reached.
    fn place(&self, mut g: Reference, near: f64) -> Result<(Reference, bool), u32> {
        let l = &self.config.limits;
        if !(g.theta_rad[1] >= l.pitch_rad[0] && g.theta_rad[1] <= l.pitch_rad[1]) {
            return Err(faults::TARGET_LEFT_PITCH_LIMITS);
        }
        let az = near + wrap_pi(g.theta_rad[0] - near);
        let inside = |a: f64| a >= l.azimuth_rad[0] && a <= l.azimuth_rad[1];
        if inside(az) {
            g.theta_rad[0] = az;
            return Ok((g, false));
        }
        let tau = std::f64::consts::TAU;
        let alt = [az - tau, az + tau].into_iter().find(|a| inside(*a));
        g.theta_rad[0] = alt.unwrap_or(az.clamp(l.azimuth_rad[0], l.azimuth_rad[1]));
        Ok((g, true))
    }

    /// The reference of RUN and HOLD: transition, target or idle, within the limits.
    fn tracking_reference(&mut self, t_s: f64, flags: &mut u32) -> Reference {
        let dt = self.config.period_s;
        let motion = self.config.motion;
        let travel = self.travel();
        let near = self.last_reference.theta_rad[0];
        let mut r = if let Some(track) = self.target {
            let range = track.position_at(t_s).norm();
            let placed = if range < self.config.limits.min_range_m { Err(faults::TARGET_TOO_NEAR) } else { self.place(track.sample(t_s), near) };
            match placed {
                Err(bit) => {
                    // Drop it: come to rest within the limits from where the reference is.
                    self.latched |= bit;
                    self.target = None;
                    self.locked = false;
                    self.rerouting = false;
                    let from = self.last_reference.advanced(dt);
                    let goal = self.stopping_point(&from, motion.max_accel_rad_s2, motion.max_jerk_rad_s3);
                    let mut tr = Transition::new(from, goal, motion).within(travel);
                    let r = tr.step(dt);
                    self.transition = Some(tr);
                    r
                }
                Ok((goal, rerouted)) => {
                    if rerouted {
                        // Locked, it starts a transition the long way; chasing (the
                        // governor may have unlocked it near the end), the running one turns.
                        if self.locked {
                            self.locked = false;
                            self.transition = Some(Transition::new(self.last_reference.advanced(dt), goal.theta_rad, motion).within(travel));
                        }
                        self.rerouting = true;
                    }
                    // A target faster than the motion limits (near the zenith), or heading
                    // for an end faster than the reference could stop, is chased within
                    // them by the transition, not followed.
                    let fits = (0..2).all(|i| {
                        let (p, v) = (goal.theta_rad[i], goal.theta_dot_rad_s[i]);
                        let room = if v > 0.0 { travel[i][1] - p } else { p - travel[i][0] };
                        v.abs() <= motion.max_rate_rad_s[i]
                            && goal.theta_ddot_rad_s2[i].abs() <= motion.max_accel_rad_s2[i]
                            && stopping_distance(v, GOVERNOR_SHARE * motion.max_accel_rad_s2[i], motion.max_jerk_rad_s3[i]) <= room
                    });
                    if self.locked && !fits {
                        self.locked = false;
                        *flags |= faults::REFERENCE_LIMITED;
                        self.transition = Some(Transition::new(self.last_reference.advanced(dt), goal.theta_rad, motion).within(travel));
                    }
                    if self.locked {
                        goal
                    } else {
                        let from = self.last_reference.advanced(dt);
                        let tr = self.transition.get_or_insert_with(|| Transition::new(from, from.theta_rad, motion).within(travel));
                        tr.set_moving_goal(goal.theta_rad, goal.theta_dot_rad_s);
                        let r = tr.step(dt);
                        if tr.rate_limited() {
                            *flags |= faults::REFERENCE_LIMITED;
                        }
                        let now = tr.now();
                        if let Ok((next, _)) = self.place(track.sample(t_s + dt), now.theta_rad[0]) {
                            self.locked = (now.theta_rad - next.theta_rad).amax() < 1e-8
                                && (now.theta_dot_rad_s - next.theta_dot_rad_s).amax() < 1e-7;
                            if self.locked {
                                self.rerouting = false;
                            }
                        }
                        r
                    }
                }
            }
        } else if let Some(tr) = self.transition.as_mut() {
            tr.step(dt)
        } else {
            match self.config.idle {
                Idle::Paper => PaperReference.sample(t_s),
                Idle::Hold(a) => Reference::hold(a),
                // Replaced by Hold at the first measurement.
                Idle::Here => self.last_reference,
            }
        };
        // The joint limits hold every cycle, whatever the source.
        let clamped = self.clamp_to_limits(r.theta_rad);
        if clamped != r.theta_rad {
            *flags |= faults::REFERENCE_LIMITED;
            for i in 0..2 {
                if clamped[i] != r.theta_rad[i] {
                    r.theta_rad[i] = clamped[i];
                    r.theta_dot_rad_s[i] = 0.0;
                    r.theta_ddot_rad_s2[i] = 0.0;
                }
            }
            if self.target.is_none()
                && let Some(goal) = self.transition.map(|tr| self.clamp_to_limits(tr.goal()))
            {
                self.transition = Some(Transition::new(r.advanced(dt), goal, motion).within(travel));
            }
        }
        if self.rerouting {
            *flags |= faults::REROUTING;
        }
        r
    }

    fn outside_soft_limits(&self, theta: &Axes) -> bool {
        let l = &self.config.limits;
        let m = self.config.soft_margin_rad;
        !(theta[0] >= l.azimuth_rad[0] - m && theta[0] <= l.azimuth_rad[1] + m && theta[1] >= l.pitch_rad[0] - m && theta[1] <= l.pitch_rad[1] + m)
    }

    /// Divergence, told from a large move under the torque limit. While the torque sits on
    /// its limit, a move the mechanism can make brakes the error at no less than the
    /// feasible deceleration a (less the reference's own), so on each axis
    /// V = |e1| + e2²/2a while the error grows (e1 e2 > 0), |e1| while it returns,
    /// does not grow between two zero crossings of e1 (a crossing starts the count
    /// again). V grown over `divergence_periods` of saturation is divergence: the torque
    /// cannot hold the error (a disturbance beyond the drive, a runaway), where the former
    /// rule (the error grew while saturated) also tripped on every overshoot of a big
    /// move. An error beyond `max_error_rad` is divergence at once.
    fn diverging(&mut self, out: &ControlOutput, reference: &Reference) -> bool {
        if out.e1_rad.amax() > self.config.max_error_rad {
            return true;
        }
        let sides = [out.e1_rad[0] >= 0.0, out.e1_rad[1] >= 0.0];
        // A crossing counts on an axis whose error is beyond the least that counts: a
        // quiet axis's error chatters about zero and must not restart the count.
        let min = self.config.divergence_min_error_rad;
        let crossed = (0..2).any(|i| out.e1_rad[i].abs() > min && sides[i] != self.pinned_sides[i]);
        if !(out.limited[0] || out.limited[1]) || (self.pinned_periods > 0 && crossed) {
            self.pinned_periods = 0;
            if !(out.limited[0] || out.limited[1]) {
                return false;
            }
        }
        let v = (0..2)
            .map(|i| {
                let a = (self.feasible_rad_s2[i] - reference.theta_ddot_rad_s2[i].abs()).max(0.1 * self.feasible_rad_s2[i]).max(1e-3);
                let (e1, e2) = (out.e1_rad[i], out.e2_rad_s[i]);
                e1.abs() + if e1 * e2 > 0.0 { e2 * e2 / (2.0 * a) } else { 0.0 }
            })
            .fold(0.0, f64::max);
        if self.pinned_periods == 0 {
            self.pinned_from_rad = v;
            self.pinned_sides = sides;
        }
        self.pinned_periods += 1;
        if self.pinned_periods < self.config.divergence_periods {
            return false;
        }
        self.pinned_periods = 0;
        v > DIVERGENCE_GROWTH * self.pinned_from_rad && out.e1_rad.amax() > self.config.divergence_min_error_rad
    }

    /// The drive's own faults in the state about to be cycled: a drive that faults, or a bus
    /// that is lost, stops the station (the drive still able to move is braked by the stop
    /// law and held), latched until the next RUN or HOLD. A fault of a drive that is not yet
    /// enabled is the drive's to reset (its walk to OPERATION ENABLED), not a stop.
    pub fn plant_faults(&mut self, bits: u32, m: &Measurement) {
        let drive = bits & (faults::DRIVE_FAULT | faults::DRIVE_LOST);
        let new = drive & !self.drive_faults;
        self.drive_faults = drive;
        if new != 0 {
            // Angles only: the stop brakes from the rates last estimated.
            let mut m = *m;
            if m.rates == crate::plant::Rates::Absent
                && let Some(last) = self.last_input
            {
                m.theta_dot_rad_s = last.measurement.theta_dot_rad_s;
            }
            self.trip(new, &m);
        }
    }

    /// A state came from a drive that is not enabled (nothing is computed): the plant is
    /// there, not silent.
    pub fn heard_disabled(&mut self) {
        self.silent_periods = 0;
    }

    /// The supervisor's own faults between cycles: those latched, and ESTOP.
    pub fn standing_faults(&self) -> u32 {
        self.latched | if self.mode == Mode::Estop { faults::ESTOP } else { 0 }
    }

    /// One period without a new state. Returns the fault bits to report.
    pub fn silent(&mut self) -> u32 {
        self.silent_periods += 1;
        let stale = if self.silent_periods >= self.config.stale_periods { faults::STALE_STATE } else { 0 };
        stale | self.latched | if self.mode == Mode::Estop { faults::ESTOP } else { 0 }
    }

    /// The plant restarted (its time went back): forget all history.
    pub fn restart(&mut self) {
        self.drive_faults = 0;
        self.law.reset();
        self.stop_law.reset();
        self.rates.reset();
        if let Some(id) = self.identifier.as_mut() {
            id.restart();
        }
        self.last_input = None;
    }

    /// One control period on measurement `m`.
    pub fn cycle(&mut self, m: &Measurement) -> Cycle {
        let dt = self.config.period_s;
        let resumed = self.silent_periods >= self.config.stale_periods && self.last_input.is_some();
        self.silent_periods = 0;
        if resumed {
            // The history is broken; the drive held the mechanism meanwhile.
            self.law.reset();
            self.stop_law.reset();
            self.rates.reset();
            if let Some(id) = self.identifier.as_mut() {
                id.restart();
            }
        }
        let mut input = self.rates.fill(&StepInput { measurement: *m, reference: Reference::default(), period_s: dt });
        let meas = input.measurement;
        self.identify(m, &meas);
        let first = self.last_input.is_none();
        if first || resumed {
            // Bumpless: every plan restarts from where the mechanism is, at rest.
            let here = Reference::hold(meas.theta_rad);
            if self.config.idle == Idle::Here && crate::math::all_finite(meas.theta_rad.as_slice()) {
                self.config.idle = Idle::Hold(self.clamp_to_limits(meas.theta_rad));
            }
            if self.mode == Mode::Estop {
                self.enter_stop(Some(&meas));
            } else if let Some(tr) = self.transition {
                let goal = if self.target.is_some() { here.theta_rad } else { tr.goal() };
                self.transition = Some(self.move_to(here, goal));
                self.locked = false;
            } else if let Idle::Hold(a) = self.config.idle {
                self.transition = Some(self.move_to(here, a));
            }
            if self.config.idle != Idle::Paper || self.transition.is_some() {
                self.last_reference = here;
            }
        }
        if self.mode != Mode::Estop && crate::math::all_finite(meas.theta_rad.as_slice()) && self.outside_soft_limits(&meas.theta_rad) {
            self.trip(faults::SOFT_LIMIT, &meas);
        }
        let mut flags = 0;
        let mut output = ControlOutput::default();
        if self.mode != Mode::Estop {
            input.reference = self.tracking_reference(meas.t_s, &mut flags);
            output = self.law.step(&input);
            if self.diverging(&output, &input.reference) {
                self.trip(faults::DIVERGING, &meas);
                flags &= !faults::REROUTING;
            }
        }
        if self.mode == Mode::Estop {
            input.reference = self.braking.step(dt);
            output = self.stop_law.step(&input);
        }
        self.rates.propagate(&input, &output);
        let mut bits = flags | self.latched;
        if output.flags & control::flags::NONFINITE_INPUT != 0 {
            bits |= faults::BAD_STATE;
        }
        if output.flags & control::flags::TORQUE_LIMITED != 0 {
            bits |= faults::TORQUE_LIMITED;
        }
        if self.mode == Mode::Estop {
            bits |= faults::ESTOP;
        }
        self.last_reference = input.reference;
        self.last_input = Some(input);
        self.last_output = output;
        Cycle { reference: input.reference, output, faults: bits, mode: self.mode }
    }
}
