//! Control core for the two-axis scanning mechanism of an atmospheric pollution
//! detection lidar (Kang, Yang, Chen, Lü, Zhao, J. Syst. Sci. Complex. 2023).
//!
//! Pure computation: no IO, clock, lock or IPC. Processes wire it to the world.
//!
//! * [`plant`]: the rigid-body model (2.10 to 2.14), kinematics (2.2), the Newton-Euler
//!   recursion (2.3 to 2.9), the disturbance (5.6) and a fixed-step simulator.
//! * [`control`]: RNFTTSM with its TDDO, NFTTSM, adaptive SOFNTSM and computed-torque PD
//!   behind one [`control::Controller`] trait.
//! * [`reference`]: desired trajectories with their first and second derivatives.
//! * [`identify`]: the mechanism's inertia, identified online from torque and angles.
//! * [`bounds`]: the fixed-time settling bounds of Theorems 1 and 2.
//! * [`supervisor`]: modes, commands, references, limits and stops around a controller.
//! * [`closed_loop`]: the supervisor and plant sampled together under zero-order hold.
//! * [`vessel`]: ships from AIS: prediction between reports, the aim point, visibility.

pub mod bounds;
pub mod closed_loop;
pub mod config;
pub mod drive;
pub mod control;
pub mod estimate;
pub mod faults;
pub mod geodesy;
pub mod identify;
pub mod math;
pub mod numbers;
pub mod plant;
pub mod pointing;
pub mod record;
pub mod reference;
pub mod refusal;
pub mod station;
pub mod supervisor;
pub mod vessel;

/// Two-axis vector: index 0 is azimuth (theta1, ARP), index 1 is pitch (theta2, PRP).
pub type Axes = nalgebra::Vector2<f64>;
/// 2x2 matrix over the two joints.
pub type Mat2 = nalgebra::Matrix2<f64>;
/// Joint state `[theta1, theta2, theta1_dot, theta2_dot]`, as the paper's x(0).
pub type State4 = nalgebra::Vector4<f64>;
