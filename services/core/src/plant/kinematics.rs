//! Forward kinematics T_0^2 (2.1, 2.2) and the beam's pointing direction.

use nalgebra::{Matrix3, Matrix4, Vector3};
use serde::{Deserialize, Serialize};

use crate::Axes;

/// Denavit-Hartenberg lengths of Table 1, metres.
///
/// The paper names l1, l2, l3 but gives no numbers. Defaults are read off the printed
/// vectors of Section 2.1: r^1_{0,1} = [0, l1, 0] gives l1 = 0.18; the DH form of
/// r^2_{1,2} is [l3, 0, l2], and the printed [0, 0.18, 0.4] gives l2 = 0.4, l3 = 0 (its
/// y-component 0.18 has no place in the DH table; PAPER-NOTES).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Geometry {
    /// O0 to O1 along z0.
    pub l1_m: f64,
    /// O1 to O2' along z1 (the outlet's lateral offset from the azimuth axis).
    pub l2_m: f64,
    /// O2' to O2 along x2 (the outlet's offset along the beam).
    pub l3_m: f64,
}

impl Default for Geometry {
    fn default() -> Self {
        Self { l1_m: 0.18, l2_m: 0.4, l3_m: 0.0 }
    }
}

impl Geometry {
    /// A_0^1(θ1) (2.1).
    pub fn a01(&self, theta1: f64) -> Matrix4<f64> {
        let (s1, c1) = theta1.sin_cos();
        #[rustfmt::skip]
        let a = Matrix4::new(
            c1, 0.0, s1, 0.0,
            s1, 0.0, -c1, 0.0,
            0.0, 1.0, 0.0, self.l1_m,
            0.0, 0.0, 0.0, 1.0,
        );
        a
    }

    /// A_1^2(θ2) (2.1).
    pub fn a12(&self, theta2: f64) -> Matrix4<f64> {
        let (s2, c2) = theta2.sin_cos();
        #[rustfmt::skip]
        let a = Matrix4::new(
            c2, -s2, 0.0, self.l3_m * c2,
            s2, c2, 0.0, self.l3_m * s2,
            0.0, 0.0, 1.0, self.l2_m,
            0.0, 0.0, 0.0, 1.0,
        );
        a
    }

    /// T_0^2 = A_0^1 A_1^2 in closed form (2.2).
    pub fn forward(&self, theta: &Axes) -> Matrix4<f64> {
        let (s1, c1) = theta[0].sin_cos();
        let (s2, c2) = theta[1].sin_cos();
        let (l1, l2, l3) = (self.l1_m, self.l2_m, self.l3_m);
        #[rustfmt::skip]
        let t = Matrix4::new(
            c1 * c2, -c1 * s2, s1, l3 * c1 * c2 + l2 * s1,
            s1 * c2, -s1 * s2, -c1, l3 * s1 * c2 - l2 * c1,
            s2, c2, 0.0, l3 * s2 + l1,
            0.0, 0.0, 0.0, 1.0,
        );
        t
    }

    /// Position of the outlet (origin of frame 2) in frame 0, metres.
    pub fn outlet_position(&self, theta: &Axes) -> Vector3<f64> {
        self.forward(theta).fixed_view::<3, 1>(0, 3).into()
    }

    /// Orientation of frame 2 in frame 0.
    pub fn outlet_rotation(&self, theta: &Axes) -> Matrix3<f64> {
        self.forward(theta).fixed_view::<3, 3>(0, 0).into()
    }
}

/// The beam leaves along x2: [cos θ1 cos θ2, sin θ1 cos θ2, sin θ2] in frame 0 (from 2.2).
pub fn pointing_direction(theta: &Axes) -> Vector3<f64> {
    let (s1, c1) = theta[0].sin_cos();
    let (s2, c2) = theta[1].sin_cos();
    Vector3::new(c1 * c2, s1 * c2, s2)
}
