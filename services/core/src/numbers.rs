//! Numbers as people read them in errors and replies: six significant digits, exponent
//! form for the very large and the very small, and more digits only where a value and its
//! bound would otherwise print alike ("3.14159 outside [-3.14159, 3.14159]").

use std::fmt;

/// `x` with `digits` significant digits (see the module).
#[derive(Debug, Clone, Copy)]
pub struct Num {
    pub x: f64,
    pub digits: usize,
}

/// `x` with six significant digits.
pub fn num(x: f64) -> Num {
    Num { x, digits: 6 }
}

/// `x` and each of `bounds`, with the fewest digits (six or more) that print `x`
/// differently from every bound it is not equal to.
pub fn apart<const N: usize>(x: f64, bounds: [f64; N]) -> (Num, [Num; N]) {
    let mut digits = 6;
    while digits < 17 && bounds.iter().any(|&b| b != x && Num { x, digits }.text() == Num { x: b, digits }.text()) {
        digits += 1;
    }
    (Num { x, digits }, bounds.map(|b| Num { x: b, digits }))
}

/// A short text on the stack: formatting a number never touches the heap (replies are
/// written on the loop thread).
#[derive(Clone, Copy, PartialEq, Eq)]
struct Text {
    bytes: [u8; 48],
    len: usize,
}

impl fmt::Write for Text {
    fn write_str(&mut self, s: &str) -> fmt::Result {
        let end = self.len + s.len();
        if end > self.bytes.len() {
            return Err(fmt::Error);
        }
        self.bytes[self.len..end].copy_from_slice(s.as_bytes());
        self.len = end;
        Ok(())
    }
}

impl Text {
    fn as_str(&self) -> &str {
        std::str::from_utf8(&self.bytes[..self.len]).unwrap_or("?")
    }

    /// Drops trailing zeros of the fraction (and a bare point) from `bytes[from..to]`.
    fn trim_fraction(&mut self, from: usize, to: usize) -> usize {
        let part = &self.bytes[from..to];
        if !part.contains(&b'.') {
            return to;
        }
        let mut end = to;
        while end > from && self.bytes[end - 1] == b'0' {
            end -= 1;
        }
        if end > from && self.bytes[end - 1] == b'.' {
            end -= 1;
        }
        end
    }
}

impl Num {
    fn text(self) -> Text {
        use fmt::Write;
        let mut t = Text { bytes: [0; 48], len: 0 };
        let (x, d) = (self.x, self.digits.clamp(1, 17));
        if !x.is_finite() || x == 0.0 {
            let _ = write!(t, "{}", if x == 0.0 { 0.0 } else { x });
            return t;
        }
        let a = x.abs();
        if !(1e-3..1e6).contains(&a) {
            let _ = write!(t, "{:.*e}", d - 1, x);
            let e = t.bytes[..t.len].iter().position(|&b| b == b'e').unwrap_or(t.len);
            let end = t.trim_fraction(0, e);
            t.bytes.copy_within(e..t.len, end);
            t.len -= e - end;
        } else {
            let decimals = (d as i32 - 1 - a.log10().floor() as i32).max(0) as usize;
            let _ = write!(t, "{x:.decimals$}");
            t.len = t.trim_fraction(0, t.len);
        }
        t
    }
}

impl fmt::Display for Num {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.pad(self.text().as_str())
    }
}

impl fmt::Debug for Text {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    #[allow(clippy::approx_constant)] // 3.1416 next to pi is the point
    fn reads_as_a_person_would() {
        assert_eq!(num(1e308).to_string(), "1e308");
        assert_eq!(num(-2.5e-7).to_string(), "-2.5e-7");
        assert_eq!(num(20.0).to_string(), "20");
        assert_eq!(num(0.5).to_string(), "0.5");
        assert_eq!(num(std::f64::consts::PI).to_string(), "3.14159");
        assert_eq!(num(123456.7).to_string(), "123457");
        assert_eq!(num(f64::NAN).to_string(), "NaN");
        assert_eq!(num(-0.0).to_string(), "0");
        let (x, [lo, hi]) = apart(3.1416, [-std::f64::consts::PI, std::f64::consts::PI]);
        assert_eq!((x.to_string(), lo.to_string(), hi.to_string()), ("3.1416".into(), "-3.14159".into(), "3.14159".into()));
        let (x, [b]) = apart(19.9999999, [20.0]);
        assert_ne!(x.to_string(), b.to_string());
    }
}
