//! Property tests of the core's loaders and of the supervisor at extreme states. A config
//! file is parsed and validated, or refused with an error naming what is wrong, never a
//! panic; whatever the mechanism measures, the torque is finite and within the limits, and
//! a measurement that is not a number is a fault.

use apdl_core::config::{ControllerKind, ControllerOptions, Gains, SCANNER_TORQUE_LIMIT_NM};
use apdl_core::faults;
use apdl_core::plant::{Measurement, PlantConfig, RigidBodyModel, Simulator};
use apdl_core::supervisor::{Idle, Supervisor, SupervisorConfig};
use apdl_core::{Axes, State4};
use proptest::prelude::*;

const T: f64 = 1e-3;

fn supervisor(kind: ControllerKind, gains: &Gains) -> Supervisor {
    let options = ControllerOptions { torque_limit_nm: SCANNER_TORQUE_LIMIT_NM, ..ControllerOptions::default() };
    let config = SupervisorConfig::new(T, options, RigidBodyModel::paper(), Idle::Hold(Axes::new(0.0, 0.5)));
    Supervisor::new(gains, config).unwrap_or_else(|e| panic!("{kind}: {e}"))
}

fn bounded(q: &Axes) -> bool {
    q.iter().all(|v| v.is_finite()) && q[0].abs() <= SCANNER_TORQUE_LIMIT_NM[0] + 1e-9 && q[1].abs() <= SCANNER_TORQUE_LIMIT_NM[1] + 1e-9
}

/// Replaces the `which`-th number of a TOML text by `by` (as TOML writes it).
fn replace_number(text: &str, which: usize, by: &str) -> String {
    let mut out = String::new();
    let mut n = 0;
    let mut chars = text.char_indices().peekable();
    let bytes = text.as_bytes();
    while let Some((i, c)) = chars.next() {
        let starts = (c.is_ascii_digit() || c == '-') && (i == 0 || !bytes[i - 1].is_ascii_alphanumeric() && bytes[i - 1] != b'_');
        if starts {
            let mut end = i + c.len_utf8();
            while let Some(&(j, d)) = chars.peek() {
                if d.is_ascii_alphanumeric() || d == '.' || d == '-' || d == '+' {
                    end = j + d.len_utf8();
                    chars.next();
                } else {
                    break;
                }
            }
            out.push_str(if n == which { by } else { &text[i..end] });
            n += 1;
        } else {
            out.push(c);
        }
    }
    out
}

fn toml_number() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("nan".to_owned()),
        Just("inf".to_owned()),
        Just("-inf".to_owned()),
        Just("0".to_owned()),
        Just("-1".to_owned()),
        Just("1e308".to_owned()),
        Just("\"8\"".to_owned()),
        Just("[]".to_owned()),
        Just("true".to_owned()),
        (-1e6..1e6f64).prop_map(|v| format!("{v:?}")),
        any::<u32>().prop_map(|v| v.to_string()),
    ]
}

fn kind() -> impl Strategy<Value = ControllerKind> {
    prop::sample::select(ControllerKind::ALL.to_vec())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    /// A gain file with one value changed to anything TOML can hold.
    #[test]
    fn a_gain_file_is_loaded_valid_or_refused(kind in kind(), which in 0usize..40, by in toml_number()) {
        let text = replace_number(&toml::to_string(&kind.paper_gains()).unwrap(), which, &by);
        match toml::from_str::<Gains>(&text) {
            Ok(g) => match g.validate() {
                Ok(_) => {
                    // Valid: a controller can be built on it, and it runs bounded.
                    let mut sup = supervisor(g.kind(), &g);
                    let mut plant = Simulator::new(&PlantConfig { torque_limit_nm: Some(SCANNER_TORQUE_LIMIT_NM), ..PlantConfig::paper() }, State4::new(0.1, 0.6, 0.0, 0.0));
                    for k in 0..200u64 {
                        let c = sup.cycle(&plant.measure());
                        prop_assert!(bounded(&c.output.torque_nm), "{:?}", c.output.torque_nm);
                        plant.advance_to(&c.output.torque_nm, (k + 1) as f64 * T);
                    }
                }
                Err(e) => prop_assert!(!e.field.is_empty() && !e.rule.is_empty()),
            },
            Err(e) => prop_assert!(!e.to_string().is_empty()),
        }
    }

    /// Any text at all as a gain file or a plant file.
    #[test]
    fn any_text_is_refused_without_a_panic(text in "\\PC{0,200}") {
        if let Ok(g) = toml::from_str::<Gains>(&text) {
            let _ = g.validate();
        }
        if let Ok(p) = toml::from_str::<PlantConfig>(&text) {
            let _ = p.validate();
        }
    }

    /// A plant file with one value changed: valid and simulated finite, or refused.
    #[test]
    fn a_plant_file_is_loaded_valid_or_refused(which in 0usize..60, by in toml_number()) {
        let text = replace_number(&toml::to_string(&PlantConfig::paper()).unwrap(), which, &by);
        if let Ok(p) = toml::from_str::<PlantConfig>(&text)
            && p.validate().is_ok()
        {
            let mut sim = Simulator::new(&p, State4::new(0.0, 0.5, 0.0, 0.0));
            sim.advance_to(&Axes::new(10.0, 10.0), 0.01);
            let m = sim.measure();
            prop_assert!(m.theta_rad.iter().all(|v| v.is_finite()), "{m:?} from\n{text}");
        }
    }

    /// Extreme measured states: many radians off, hundreds of rad/s, exactly on the
    /// reference (e1 = 0), or not numbers. Finite bounded torque always; NaN is a fault.
    #[test]
    fn extreme_states_give_bounded_torque_or_a_fault(
        kind in kind(),
        theta in prop::array::uniform2(prop_oneof![4 => -1e3..1e3f64, 1 => Just(f64::NAN), 1 => Just(f64::INFINITY), 1 => Just(0.5)]),
        rate in prop::array::uniform2(prop_oneof![4 => -500.0..500.0f64, 1 => Just(f64::NAN), 1 => Just(0.0)]),
        accel in prop::array::uniform2(prop_oneof![4 => -1e4..1e4f64, 1 => Just(f64::NAN)]),
    ) {
        let mut sup = supervisor(kind, &kind.paper_gains());
        let at_rest = Measurement { t_s: 0.0, theta_rad: Axes::new(0.0, 0.5), ..Measurement::default() };
        // e1 = 0 exactly first, then the extreme state, then the reference again.
        for k in 0..5u64 {
            let c = sup.cycle(&Measurement { t_s: k as f64 * T, ..at_rest });
            prop_assert!(bounded(&c.output.torque_nm));
        }
        let extreme = Measurement {
            t_s: 5.0 * T,
            theta_rad: Axes::from(theta),
            theta_dot_rad_s: Axes::from(rate),
            theta_ddot_rad_s2: Axes::from(accel),
            ..at_rest
        };
        for k in 5..20u64 {
            let c = sup.cycle(&Measurement { t_s: k as f64 * T, ..extreme });
            prop_assert!(bounded(&c.output.torque_nm), "{kind}: torque {:?} at {extreme:?}", c.output.torque_nm);
            let finite = theta.iter().chain(&rate).chain(&accel).all(|v| v.is_finite());
            if !finite {
                prop_assert!(c.faults & faults::BAD_STATE != 0, "{kind}: no fault for {extreme:?}: {}", c.faults);
            }
        }
    }
}
