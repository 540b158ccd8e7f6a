//! Every rule of gain validation rejects with its own message.

use apdl_core::config::{ControllerKind, FixedTimeGains, GAIN_PARAMS, GainParam, Gains, PdGains, SofntsmGains, SlotKind};

fn rnfttsm(edit: impl Fn(&mut FixedTimeGains)) -> Gains {
    let mut g = FixedTimeGains::paper_rnfttsm();
    edit(&mut g);
    Gains::Rnfttsm(g)
}

fn rejected(g: Gains) -> String {
    g.validate().expect_err("must be rejected").to_string()
}

#[test]
fn paper_gains_are_valid() {
    for k in ControllerKind::ALL {
        let w = k.paper_gains().validate().expect("paper gains valid");
        assert!(w.is_empty(), "{k}: {w:?}");
    }
}

#[test]
fn each_bad_fixed_time_gain_has_its_own_message() {
    let cases: Vec<(Gains, &str)> = vec![
        (rnfttsm(|g| g.beta[0] = 0.0), "beta[0]: must be > 0"),
        (rnfttsm(|g| g.beta[1] = -1.0), "beta[1]: must be > 0"),
        (rnfttsm(|g| g.beta[0] = f64::NAN), "beta[0]: must be a finite number"),
        (rnfttsm(|g| g.k1[1] = 0.0), "k1[1]: must be > 0"),
        (rnfttsm(|g| g.k2[0] = f64::INFINITY), "k2[0]: must be a finite number"),
        (rnfttsm(|g| g.m = 4), "m: must be a positive odd integer"),
        (rnfttsm(|g| g.n = 0), "n: must be a positive odd integer"),
        (rnfttsm(|g| g.p = 2), "p: must be a positive odd integer"),
        (rnfttsm(|g| g.q = 8), "q: must be a positive odd integer"),
        (rnfttsm(|g| { g.m = 3; g.n = 5 }), "m: must be greater than n"),
        (rnfttsm(|g| { g.p = 9; g.q = 1 }), "p: must be less than q"),
        (rnfttsm(|g| g.h[0] = 0.0), "h[0]: must be > 0"),
        (rnfttsm(|g| g.switching_gain[1] = -0.1), "switching_gain (delta_bar)[1]: must be >= 0"),
    ];
    for (g, expected) in cases {
        let msg = rejected(g);
        assert!(msg.starts_with(expected), "expected `{expected}`, got `{msg}`");
    }
}

#[test]
fn low_saturation_level_warns_but_is_accepted() {
    let w = rnfttsm(|g| g.h = [100.0, 500.0]).validate().expect("valid");
    assert_eq!(w.len(), 1, "{w:?}");
    assert!(w[0].starts_with("h[0]"), "{w:?}");
}

#[test]
fn baseline_gains_are_checked() {
    let mut s = SofntsmGains::default();
    s.gamma2 = 2.0;
    assert!(rejected(Gains::Sofntsm(s)).starts_with("gamma2"));
    let mut s = SofntsmGains::default();
    s.gamma1 = 1.2;
    assert!(rejected(Gains::Sofntsm(s)).starts_with("gamma1"));
    let mut s = SofntsmGains::default();
    s.k_integral_initial = [1e9; 2];
    assert!(rejected(Gains::Sofntsm(s)).starts_with("k_integral_initial[0]"));
    let p = PdGains { kp: [1.0, -1.0], kd: [1.0; 2] };
    assert!(rejected(Gains::Pd(p)).starts_with("kp[1]"));
}

#[test]
fn gains_parse_from_toml_and_unknown_fields_are_refused() {
    let text = r#"
        controller = "rnfttsm"
        beta = [8, 8]
        k1 = [0.5, 0.5]
        k2 = [1, 1]
        m = 5
        n = 3
        p = 1
        q = 9
        h = [200, 200]
        switching_gain = [3.0, 3.0]
    "#;
    let g: Gains = toml::from_str(text).expect("parses");
    assert_eq!(g, Gains::Rnfttsm(FixedTimeGains::paper_rnfttsm()));
    let typo = text.replace("switching_gain", "switching_gian");
    let err = toml::from_str::<Gains>(&typo).expect_err("unknown field").to_string();
    assert!(err.contains("switching_gian"), "{err}");
}

/// The declared gains are the gain sets' own: every value of every controller has its
/// declaration (of its kind), every declaration a value, and a "> 0" or ">= 0" rule is
/// the one validation keeps.
#[test]
fn every_gain_is_declared_as_it_is_validated() {
    let mut seen = Vec::new();
    for k in ControllerKind::ALL {
        let mut g = k.paper_gains();
        g.visit(&mut |name, slot| {
            let p = GainParam::named(name).unwrap_or_else(|| panic!("{k}: `{name}` is not declared"));
            assert_eq!(p.kind, slot.kind(), "{name}");
            seen.push(name);
        });
    }
    for p in GAIN_PARAMS {
        assert!(seen.contains(&p.name), "`{}` is declared but no controller has it", p.name);
        let (bad, good_rule): (f64, &str) = match p.rule {
            "> 0" => (0.0, "must be > 0"),
            ">= 0" => (-1.0, "must be >= 0"),
            _ => continue,
        };
        let k = ControllerKind::ALL.into_iter().find(|k| k.paper_gains().field_names().contains(&p.name)).unwrap();
        let mut g = k.paper_gains();
        let values = if p.kind == SlotKind::Pair { vec![bad, bad] } else { vec![bad] };
        g.set_field(p.name, &values).unwrap();
        let err = g.validate().expect_err(p.name).to_string();
        assert!(err.starts_with(p.name) && err.contains(good_rule), "{}: {err}", p.name);
    }
}
