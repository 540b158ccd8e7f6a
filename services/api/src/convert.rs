//! Between protobuf messages and the core's types. Every refusal names the field.

use apdl_core::config::{FixedTimeGains, Gains, PdGains, SofntsmGains};
use apdl_core::faults;
use apdl_core::refusal::RefusalCode;
use apdl_core::supervisor::Mode;

use crate::v1;

fn pair(a: &Option<v1::Axes>, field: &str) -> Result<[f64; 2], String> {
    a.as_ref().map(|a| [a.azimuth, a.pitch]).ok_or_else(|| format!("{field}: missing"))
}

fn axes(v: [f64; 2]) -> Option<v1::Axes> {
    Some(v1::Axes { azimuth: v[0], pitch: v[1] })
}

/// A protobuf gain set as the core's, not yet validated.
pub fn gains_from_proto(g: &v1::Gains) -> Result<Gains, String> {
    use v1::gains::Controller as C;
    let fixed = |f: &v1::FixedTimeGains| -> Result<FixedTimeGains, String> {
        Ok(FixedTimeGains {
            beta: pair(&f.beta, "beta")?,
            k1: pair(&f.k1, "k1")?,
            k2: pair(&f.k2, "k2")?,
            m: f.m,
            n: f.n,
            p: f.p,
            q: f.q,
            h: pair(&f.h, "h")?,
            switching_gain: pair(&f.switching_gain, "switching_gain")?,
            literal: f.literal,
            gain_cap: f.gain_cap.unwrap_or(apdl_core::config::DEFAULT_GAIN_CAP),
            tddo_smoothing: f.tddo_smoothing.unwrap_or(apdl_core::config::DEFAULT_TDDO_SMOOTHING),
        })
    };
    match &g.controller {
        Some(C::Rnfttsm(f)) => Ok(Gains::Rnfttsm(fixed(f)?)),
        Some(C::Nfttsm(f)) => Ok(Gains::Nfttsm(fixed(f)?)),
        Some(C::Sofntsm(s)) => Ok(Gains::Sofntsm(SofntsmGains {
            alpha: pair(&s.alpha, "alpha")?,
            gamma1: s.gamma1,
            lambda: pair(&s.lambda, "lambda")?,
            gamma2: s.gamma2,
            k_proportional: pair(&s.k_proportional, "k_proportional")?,
            k_integral_initial: pair(&s.k_integral_initial, "k_integral_initial")?,
            adaptation_rate: pair(&s.adaptation_rate, "adaptation_rate")?,
            dead_zone_rad: pair(&s.dead_zone_rad, "dead_zone_rad")?,
            k_integral_max: pair(&s.k_integral_max, "k_integral_max")?,
        })),
        Some(C::Pd(p)) => Ok(Gains::Pd(PdGains { kp: pair(&p.kp, "kp")?, kd: pair(&p.kd, "kd")? })),
        None => Err("controller: missing (one of rnfttsm, nfttsm, sofntsm, pd)".into()),
    }
}

pub fn gains_to_proto(g: &Gains, version: u64) -> v1::Gains {
    use v1::gains::Controller as C;
    let fixed = |f: &FixedTimeGains| v1::FixedTimeGains {
        beta: axes(f.beta),
        k1: axes(f.k1),
        k2: axes(f.k2),
        m: f.m,
        n: f.n,
        p: f.p,
        q: f.q,
        h: axes(f.h),
        switching_gain: axes(f.switching_gain),
        literal: f.literal,
        gain_cap: Some(f.gain_cap),
        tddo_smoothing: Some(f.tddo_smoothing),
    };
    let controller = match g {
        Gains::Rnfttsm(f) => C::Rnfttsm(fixed(f)),
        Gains::Nfttsm(f) => C::Nfttsm(fixed(f)),
        Gains::Sofntsm(s) => C::Sofntsm(v1::SofntsmGains {
            alpha: axes(s.alpha),
            gamma1: s.gamma1,
            lambda: axes(s.lambda),
            gamma2: s.gamma2,
            k_proportional: axes(s.k_proportional),
            k_integral_initial: axes(s.k_integral_initial),
            adaptation_rate: axes(s.adaptation_rate),
            dead_zone_rad: axes(s.dead_zone_rad),
            k_integral_max: axes(s.k_integral_max),
        }),
        Gains::Pd(p) => C::Pd(v1::PdGains { kp: axes(p.kp), kd: axes(p.kd) }),
    };
    v1::Gains { controller: Some(controller), version }
}

/// A refusal's code as the API carries it: the same value (the test below holds the two
/// lists together, name for name).
pub fn refusal_to_proto(c: RefusalCode) -> v1::Refusal {
    v1::Refusal::try_from(c as i32).unwrap_or(v1::Refusal::Unspecified)
}

/// The mode as the API carries it (its value 0 is "unspecified", so they differ by one).
pub fn mode_to_proto(m: Mode) -> v1::Mode {
    match m {
        Mode::Run => v1::Mode::Run,
        Mode::Hold => v1::Mode::Hold,
        Mode::Estop => v1::Mode::Estop,
    }
}

/// A mode from the API: None for "unspecified" or a value it does not define.
pub fn mode_from_proto(value: i32) -> Option<Mode> {
    match v1::Mode::try_from(value).ok()? {
        v1::Mode::Run => Some(Mode::Run),
        v1::Mode::Hold => Some(Mode::Hold),
        v1::Mode::Estop => Some(Mode::Estop),
        v1::Mode::Unspecified => None,
    }
}

/// The [`faults`] bits set in `bits` as `v1::Fault` values: bit i is value i + 1.
pub fn fault_codes(bits: u32) -> Vec<i32> {
    (0..32).filter(|i| bits & (1 << i) != 0).map(|i| i + 1).collect()
}

/// The faults' names, in the order of [`fault_codes`].
pub fn fault_names(bits: u32) -> Vec<String> {
    faults::names(bits).map(str::to_owned).collect()
}

#[cfg(test)]
mod codes {
    use super::*;

    fn screaming(camel: &str) -> String {
        let mut out = String::new();
        for (i, ch) in camel.chars().enumerate() {
            if ch.is_uppercase() && i > 0 {
                out.push('_');
            }
            out.push(ch.to_ascii_uppercase());
        }
        out
    }

    #[test]
    fn every_mode_goes_to_its_proto_value_of_the_same_name_and_back() {
        for m in Mode::ALL {
            let p = mode_to_proto(m);
            assert_eq!(p.as_str_name(), format!("MODE_{}", m.name().to_uppercase()));
            assert_eq!(mode_from_proto(p as i32), Some(m));
            assert_eq!(Mode::from_name(m.name()), Some(m));
            assert_eq!(Mode::from_u32(m as u32), Some(m));
        }
        assert_eq!(mode_from_proto(v1::Mode::Unspecified as i32), None);
        assert_eq!(mode_from_proto(Mode::ALL.len() as i32 + 1), None, "the proto has a mode the core does not");
    }

    #[test]
    fn every_refusal_has_its_proto_value_of_the_same_name() {
        for c in RefusalCode::ALL {
            let p = refusal_to_proto(c);
            assert_eq!(p as i32, c as i32);
            assert_eq!(p.as_str_name(), format!("REFUSAL_{}", screaming(&format!("{c:?}"))), "{c:?}");
        }
        assert!(v1::Refusal::try_from(RefusalCode::ALL.len() as i32).is_err(), "the proto has a refusal the core does not");
    }

    #[test]
    fn every_fault_bit_has_its_proto_value_of_the_same_name() {
        let mut named = 0;
        for i in 0..32 {
            let Some(name) = faults::names(1 << i).next() else { continue };
            named += 1;
            assert_eq!(fault_codes(1 << i), vec![i + 1]);
            let p = v1::Fault::try_from(i + 1).unwrap_or_else(|_| panic!("no proto value for {name}"));
            assert_eq!(p.as_str_name(), format!("FAULT_{}", name.to_uppercase().replace('-', "_")));
        }
        assert!(v1::Fault::try_from(named + 1).is_err(), "the proto has a fault the core does not");
        let all = u32::MAX >> (32 - named);
        assert_eq!(fault_codes(all).len(), fault_names(all).len());
    }
}
