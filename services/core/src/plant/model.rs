//! The closed-form rigid-body model M(θ) θ̈ + C(θ, θ̇) θ̇ + G(θ) = τ + τ_d (2.10).

use serde::{Deserialize, Serialize};

use crate::{Axes, Mat2};

/// Coefficients of the nominal matrices M0 (2.11), C0 (2.12), G0 (2.13).
///
/// The controller's model is [`RigidBodyModel::paper`]; the simulated "true" plant is the
/// same model scaled by `1 + uncertainty` (Section 5: "0.2 times the normal dynamics").
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RigidBodyModel {
    /// M11 = a_sin2 sin²θ2 + a_cos2 cos²θ2 + a_const, kg m².
    pub m11_sin2_kgm2: f64,
    pub m11_cos2_kgm2: f64,
    pub m11_const_kgm2: f64,
    /// M12 = M21 = -m12_cos cos θ2, kg m².
    pub m12_cos_kgm2: f64,
    /// M22, kg m².
    pub m22_kgm2: f64,
    /// C11 = c11 sinθ2 cosθ2 θ̇2.
    pub c11: f64,
    /// C12 = c12 sinθ2 θ̇2.
    pub c12: f64,
    /// C21 = -c21 sinθ2 cosθ2 θ̇1.
    pub c21: f64,
    /// G2 = -g2 sin θ2, N m (18.23 = m2 g 0.04).
    pub g2_nm: f64,
}

impl RigidBodyModel {
    /// The paper's nominal values, (2.11) to (2.13).
    pub const fn paper() -> Self {
        Self {
            m11_sin2_kgm2: 9.51,
            m11_cos2_kgm2: 8.74,
            m11_const_kgm2: 5.0,
            m12_cos_kgm2: 0.544,
            m22_kgm2: 2.07,
            c11: 1.55,
            c12: 0.54,
            c21: 0.77,
            g2_nm: 18.23,
        }
    }

    /// Every coefficient finite, and M(θ) of (2.11) positive definite at every θ: the least
    /// m11 over θ2 is m11_const + min(m11_sin2, m11_cos2), and |m12| <= |m12_cos|, so
    /// (that m11) m22 > m12_cos² is enough.
    pub fn validate(&self) -> Result<(), crate::config::ConfigError> {
        use crate::config::ensure;
        let all = [
            self.m11_sin2_kgm2,
            self.m11_cos2_kgm2,
            self.m11_const_kgm2,
            self.m12_cos_kgm2,
            self.m22_kgm2,
            self.c11,
            self.c12,
            self.c21,
            self.g2_nm,
        ];
        ensure(all.iter().all(|v| v.is_finite() && v.abs() <= 1e4), "nominal", "every coefficient must be finite and within +-10000")?;
        let m11_min = self.m11_const_kgm2 + self.m11_sin2_kgm2.min(self.m11_cos2_kgm2);
        ensure(self.m22_kgm2 > 0.0 && m11_min > 0.0, "nominal", "m22 and the least m11 must be > 0")?;
        ensure(m11_min * self.m22_kgm2 > self.m12_cos_kgm2 * self.m12_cos_kgm2, "nominal", "M(theta) must be positive definite")
    }

    /// Every coefficient multiplied by `factor` (M = factor M0, C = factor C0, G = factor G0).
    pub fn scaled(&self, factor: f64) -> Self {
        Self {
            m11_sin2_kgm2: self.m11_sin2_kgm2 * factor,
            m11_cos2_kgm2: self.m11_cos2_kgm2 * factor,
            m11_const_kgm2: self.m11_const_kgm2 * factor,
            m12_cos_kgm2: self.m12_cos_kgm2 * factor,
            m22_kgm2: self.m22_kgm2 * factor,
            c11: self.c11 * factor,
            c12: self.c12 * factor,
            c21: self.c21 * factor,
            g2_nm: self.g2_nm * factor,
        }
    }

    /// M and C multiplied by `inertia`, G by `gravity`: a plant whose inertia and mass
    /// offset are off the model's by different amounts.
    pub fn scaled_parts(&self, inertia: f64, gravity: f64) -> Self {
        Self { g2_nm: self.g2_nm * gravity, ..self.scaled(inertia) }
    }

    /// Inertia matrix M(θ) (2.11).
    #[inline]
    pub fn mass(&self, theta: &Axes) -> Mat2 {
        let (s2, c2) = theta[1].sin_cos();
        let m11 = self.m11_sin2_kgm2 * s2 * s2 + self.m11_cos2_kgm2 * c2 * c2 + self.m11_const_kgm2;
        let m12 = -self.m12_cos_kgm2 * c2;
        Mat2::new(m11, m12, m12, self.m22_kgm2)
    }

    /// Coriolis/centripetal matrix C(θ, θ̇) (2.12), as printed. Its product with θ̇ is the
    /// Christoffel vector of M; the matrix itself is not the Christoffel factorisation, so
    /// Proposition 2 (Ṁ - 2C skew) does not hold for it (PAPER-NOTES).
    #[inline]
    pub fn coriolis(&self, theta: &Axes, theta_dot: &Axes) -> Mat2 {
        let (s2, c2) = theta[1].sin_cos();
        Mat2::new(
            self.c11 * s2 * c2 * theta_dot[1],
            self.c12 * s2 * theta_dot[1],
            -self.c21 * s2 * c2 * theta_dot[0],
            0.0,
        )
    }

    /// Gravity vector G(θ) (2.13).
    #[inline]
    pub fn gravity(&self, theta: &Axes) -> Axes {
        Axes::new(0.0, -self.g2_nm * theta[1].sin())
    }

    /// f = M⁻¹(-C θ̇ - G) and g = M⁻¹ of (2.16), with M itself (= g⁻¹).
    /// `None` when M is singular (only for non-finite input or absurd coefficients).
    #[inline]
    pub fn state_space(&self, theta: &Axes, theta_dot: &Axes) -> Option<StateSpace> {
        let mass = self.mass(theta);
        let gain = mass.try_inverse()?;
        let drift = gain * (-self.coriolis(theta, theta_dot) * theta_dot - self.gravity(theta));
        Some(StateSpace { mass, gain, drift })
    }

    /// Joint acceleration under torque `tau_nm`: θ̈ = M⁻¹(τ - C θ̇ - G), from (2.10).
    #[inline]
    pub fn acceleration(&self, theta: &Axes, theta_dot: &Axes, tau_nm: &Axes) -> Axes {
        let rhs = tau_nm - self.coriolis(theta, theta_dot) * theta_dot - self.gravity(theta);
        self.mass(theta).try_inverse().map_or(Axes::from_element(f64::NAN), |mi| mi * rhs)
    }

    /// Inverse dynamics: τ = M θ̈ + C θ̇ + G (2.10).
    #[inline]
    pub fn torque(&self, theta: &Axes, theta_dot: &Axes, theta_ddot: &Axes) -> Axes {
        self.mass(theta) * theta_ddot + self.coriolis(theta, theta_dot) * theta_dot + self.gravity(theta)
    }
}

/// The terms of ẋ2 = f(x) + g(x) u + d (2.16) at one state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateSpace {
    /// M(x1) = g⁻¹, kg m².
    pub mass: Mat2,
    /// g = M⁻¹.
    pub gain: Mat2,
    /// f = M⁻¹(-C x2 - G), rad/s².
    pub drift: Axes,
}

impl Default for RigidBodyModel {
    fn default() -> Self {
        Self::paper()
    }
}
