//! The Newton-Euler recursion against the paper's closed-form model, and its structure.

use apdl_core::plant::RigidBodyModel;
use apdl_core::plant::kinematics::{Geometry, pointing_direction};
use apdl_core::plant::newton_euler::Chain;
use apdl_core::{Axes, Mat2};

fn grid() -> impl Iterator<Item = (Axes, Axes)> {
    (0..12).flat_map(|i| {
        (0..5).map(move |j| {
            let theta = Axes::new(-2.0 + 0.37 * i as f64, -1.4 + 0.9 * j as f64 + 0.05 * i as f64);
            let theta_dot = Axes::new(0.7 - 0.2 * j as f64, -1.1 + 0.3 * i as f64);
            (theta, theta_dot)
        })
    })
}

/// (2.11 to 2.13) are the paper's result of the recursion (2.3 to 2.9) from Section 2.1's
/// parameters; they agree to the paper's rounding. Prints the largest differences.
#[test]
fn newton_euler_reproduces_the_nominal_model() {
    let chain = Chain::paper();
    let model = RigidBodyModel::paper();
    let (mut dm, mut dg, mut dc) = (0.0f64, 0.0f64, 0.0f64);
    for (theta, theta_dot) in grid() {
        let m_ne = chain.mass(&theta);
        let m_cf = model.mass(&theta);
        dm = dm.max((m_ne - m_cf).amax() / m_cf.amax());
        dg = dg.max((chain.gravity(&theta) - model.gravity(&theta)).amax() / 18.23);
        let c_cf = model.coriolis(&theta, &theta_dot) * theta_dot;
        let scale = theta_dot.norm_squared().max(1e-9) * 1.55;
        dc = dc.max((chain.coriolis_vector(&theta, &theta_dot) - c_cf).amax() / scale);
    }
    println!("Newton-Euler vs (2.11-2.13), relative: M {dm:.2e}, G {dg:.2e}, C*thd {dc:.2e}");
    assert!(dm < 5e-3, "M differs by {dm}");
    assert!(dg < 5e-3, "G differs by {dg}");
    assert!(dc < 1e-2, "C*thd differs by {dc}");
}

/// M symmetric positive definite; C0 θ̇ equals the Christoffel vector of M0
/// (c_i = Σ_jk (∂M_ij/∂θ_k - ½ ∂M_jk/∂θ_i) θ̇_j θ̇_k) to the paper's rounding.
#[test]
fn model_structure() {
    let model = RigidBodyModel::paper();
    let h = 1e-6;
    let mut worst: f64 = 0.0;
    for (theta, theta_dot) in grid() {
        let m = model.mass(&theta);
        assert_eq!(m[(0, 1)], m[(1, 0)]);
        let eig = m.symmetric_eigenvalues();
        assert!(eig.min() > 0.0, "{eig}");
        let dm: [Mat2; 2] = [0, 1].map(|k| {
            let mut tp = theta;
            let mut tm = theta;
            tp[k] += h;
            tm[k] -= h;
            (model.mass(&tp) - model.mass(&tm)) / (2.0 * h)
        });
        let mut c = Axes::zeros();
        for i in 0..2 {
            for j in 0..2 {
                for k in 0..2 {
                    c[i] += (dm[k][(i, j)] - 0.5 * dm[i][(j, k)]) * theta_dot[j] * theta_dot[k];
                }
            }
        }
        let printed = model.coriolis(&theta, &theta_dot) * theta_dot;
        worst = worst.max((c - printed).amax() / theta_dot.norm_squared().max(1e-9));
    }
    println!("Christoffel vector vs C0*thd: worst {worst:.3e} per (rad/s)^2");
    // 2 * 0.385 = 0.77 and 0.77 + 0.544 ≈ 1.31 vs printed 0.54 + ...: the paper rounds.
    assert!(worst < 0.02, "{worst}");
}

#[test]
fn pointing_direction_is_x2_of_forward_kinematics() {
    let geo = Geometry::default();
    for (theta, _) in grid() {
        let r = geo.outlet_rotation(&theta);
        let x2 = r.column(0).into_owned();
        assert!((x2 - pointing_direction(&theta)).amax() < 1e-12);
        // T_0^2 = A_0^1 A_1^2 (2.2).
        let t = geo.a01(theta[0]) * geo.a12(theta[1]);
        assert!((t - geo.forward(&theta)).amax() < 1e-12);
    }
}
