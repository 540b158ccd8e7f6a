//! Recursive Newton-Euler inverse dynamics (2.3 to 2.9), from the physical parameters
//! of Section 2.1, after Siciliano et al., Robotics, Sec. 7.5 (the paper's [45]).
//!
//! The closed-form model of (2.11 to 2.13) is the paper's result of this procedure; this
//! module recomputes it so the two can be compared (see the tests).

use nalgebra::{Matrix3, Vector3};

use crate::{Axes, Mat2};

/// One augmented link (Table 2).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Link {
    /// m_i, kg.
    pub mass_kg: f64,
    /// r^i_{i-1,i}: origin of frame i-1 to origin of frame i, in frame i, m.
    pub r_prev_to_origin_m: Vector3<f64>,
    /// r^i_{i,C_i}: origin of frame i to the centre of mass, in frame i, m.
    pub r_origin_to_com_m: Vector3<f64>,
    /// I^i_i: inertia tensor about the centre of mass, in frame i, kg m².
    pub inertia_kgm2: Matrix3<f64>,
}

/// The two-link chain with gravity along -z0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Chain {
    pub links: [Link; 2],
    /// Gravitational acceleration, m/s². 18.23 / (46.5 * 0.04) = 9.80, so the paper used 9.8.
    pub gravity_mps2: f64,
}

impl Chain {
    /// The parameters printed in Section 2.1, taken as constant vectors in each link frame.
    pub fn paper() -> Self {
        #[rustfmt::skip]
        let i1 = Matrix3::new(
            5.0, 0.0, 0.0,
            0.0, 5.0, -1.2,
            0.0, -1.2, 3.2,
        );
        #[rustfmt::skip]
        let i2 = Matrix3::new(
            2.0, 0.0, 0.0,
            0.0, 1.3, 0.2,
            0.0, 0.2, 2.0,
        );
        Self {
            links: [
                Link {
                    mass_kg: 100.0,
                    r_prev_to_origin_m: Vector3::new(0.0, 0.18, 0.0),
                    r_origin_to_com_m: Vector3::new(0.0, 0.16, 0.0),
                    inertia_kgm2: i1,
                },
                Link {
                    mass_kg: 46.5,
                    r_prev_to_origin_m: Vector3::new(0.0, 0.18, 0.4),
                    r_origin_to_com_m: Vector3::new(0.0, -0.14, 0.0),
                    inertia_kgm2: i2,
                },
            ],
            gravity_mps2: 9.8,
        }
    }

    /// R^{i-1}_i of Section 2.1.2 (the rotation of A^{i-1}_i, frame i in frame i-1).
    fn rotation(joint: usize, theta: f64) -> Matrix3<f64> {
        let (s, c) = theta.sin_cos();
        #[rustfmt::skip]
        let r = match joint {
            0 => Matrix3::new(
                c, 0.0, s,
                s, 0.0, -c,
                0.0, 1.0, 0.0,
            ),
            _ => Matrix3::new(
                c, -s, 0.0,
                s, c, 0.0,
                0.0, 0.0, 1.0,
            ),
        };
        r
    }

    /// Joint torques τ for (θ, θ̇, θ̈), with or without gravity: forward recursion
    /// (2.3 to 2.6), backward recursion (2.7, 2.8), projection on the joint axis (2.9).
    pub fn inverse_dynamics(&self, theta: &Axes, theta_dot: &Axes, theta_ddot: &Axes, with_gravity: bool) -> Axes {
        let z0 = Vector3::z();
        let rot = [Self::rotation(0, theta[0]), Self::rotation(1, theta[1])];
        let mut omega = Vector3::zeros();
        let mut omega_dot = Vector3::zeros();
        // Base acceleration -g0 carries gravity through the recursion.
        let mut accel = if with_gravity { Vector3::new(0.0, 0.0, self.gravity_mps2) } else { Vector3::zeros() };
        let mut w = [Vector3::zeros(); 2];
        let mut wd = [Vector3::zeros(); 2];
        let mut acom = [Vector3::zeros(); 2];
        for i in 0..2 {
            let rt = rot[i].transpose();
            let l = &self.links[i];
            let omega_new = rt * (omega + theta_dot[i] * z0); // (2.3)
            let omega_dot_new = rt * (omega_dot + theta_ddot[i] * z0 + theta_dot[i] * omega.cross(&z0)); // (2.4)
            let r = l.r_prev_to_origin_m;
            accel = rt * accel + omega_dot_new.cross(&r) + omega_new.cross(&omega_new.cross(&r)); // (2.5)
            let rc = l.r_origin_to_com_m;
            acom[i] = accel + omega_dot_new.cross(&rc) + omega_new.cross(&omega_new.cross(&rc)); // (2.6)
            omega = omega_new;
            omega_dot = omega_dot_new;
            w[i] = omega;
            wd[i] = omega_dot;
        }
        let mut f_next = Vector3::zeros();
        let mut mu_next = Vector3::zeros();
        let mut tau = Axes::zeros();
        for i in (0..2).rev() {
            let l = &self.links[i];
            let r_next = if i + 1 < 2 { rot[i + 1] } else { Matrix3::identity() };
            let f = r_next * f_next + l.mass_kg * acom[i]; // (2.7)
            let rc = l.r_origin_to_com_m;
            let mu = -f.cross(&(l.r_prev_to_origin_m + rc))
                + r_next * mu_next
                + (r_next * f_next).cross(&rc)
                + l.inertia_kgm2 * wd[i]
                + w[i].cross(&(l.inertia_kgm2 * w[i])); // (2.8)
            tau[i] = mu.dot(&(rot[i].transpose() * z0)); // (2.9)
            f_next = f;
            mu_next = mu;
        }
        tau
    }

    /// M(θ), column by column from unit accelerations.
    pub fn mass(&self, theta: &Axes) -> Mat2 {
        let z = Axes::zeros();
        let c0 = self.inverse_dynamics(theta, &z, &Axes::new(1.0, 0.0), false);
        let c1 = self.inverse_dynamics(theta, &z, &Axes::new(0.0, 1.0), false);
        Mat2::from_columns(&[c0, c1])
    }

    /// The Coriolis/centripetal vector C(θ, θ̇) θ̇.
    pub fn coriolis_vector(&self, theta: &Axes, theta_dot: &Axes) -> Axes {
        self.inverse_dynamics(theta, theta_dot, &Axes::zeros(), false)
    }

    /// G(θ).
    pub fn gravity(&self, theta: &Axes) -> Axes {
        let z = Axes::zeros();
        self.inverse_dynamics(theta, &z, &z, true)
    }
}
