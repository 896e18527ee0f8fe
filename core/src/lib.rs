//! # shoulder-core
//!
//! The `no_std`, allocation-free core of the Hydraulic Shoulder, a 3-DOF
//! spherical parallel manipulator driven by four hydraulic actuators.
//!
//! Conventions (`docs/design.md` §1 of the repository, which also names the
//! two papers cited as "seed 000", learned FK, and "seed 001", dynamics and
//! control):
//!
//! * orientation `R = Rz(tz) * Ry(ty) * Rx(tx)` (fixed-axis x, then y, then z);
//! * base points `a1..a4` in the plane `z = 0`, platform end points
//!   `P1 = R (0, -ld, lp - lk)`, `P2 = R (0, ld, lp - lk)`;
//! * legs 1 and 2 run to `P1`, legs 3 and 4 to `P2`;
//! * the Jacobian [`kinematics::jacobian`] maps the angular velocity `omega`
//!   (base frame) to leg rates; [`kinematics::jacobian_theta`] maps the angle
//!   rates `theta_dot`.
//!
//! Every routine is generic over the scalar ([`Real`]: `f32` or `f64`), so the
//! same code path runs on the host and on an MCU with a single-precision FPU.
//!
//! ```
//! use shoulder_core::{fk, kinematics, Geometry, Pose};
//!
//! let geometry = Geometry::<f64>::default();
//! let pose = Pose::new(0.1, -0.2, 0.3);
//! let lengths = kinematics::inverse_kinematics(&geometry, &pose);
//! let solution = fk::closed_form(&geometry, &lengths, &fk::FkOptions::default());
//! assert!(solution.status.is_ok());
//! assert!((solution.pose.theta_x - 0.1).abs() < 1e-12);
//! assert!((solution.pose.theta_y + 0.2).abs() < 1e-12);
//! assert!((solution.pose.theta_z - 0.3).abs() < 1e-12);
//! ```
#![cfg_attr(not(any(test, feature = "std")), no_std)]
#![deny(missing_docs)]
// `deny`, not `forbid`: `fmath::sqrt` allows its one FPU instruction.
#![cfg_attr(not(feature = "mcu-cycle"), deny(unsafe_code))]
// Index loops over the four legs read like the equations they implement.
#![allow(clippy::needless_range_loop)]
// `!(x > y)` is deliberate throughout: it is true for NaN, which is the point.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod control;
pub mod distribution;
pub mod dynamics;
pub mod fast_exp;
pub mod fk;
pub mod fmath;
pub mod geometry;
pub mod kinematics;
pub mod learned;
#[cfg(feature = "mcu-cycle")]
pub mod mcu_cycle;
pub mod noise;
pub mod real;
pub mod sampling;
pub mod signals;
pub mod supervision;
pub mod trajectory;
mod trig;

pub use control::{ControlLaw, Controller, ControllerParams};
pub use dynamics::{Dynamics, DynamicsParams, JointState};
pub use geometry::{Geometry, GeometryError};
pub use kinematics::{LegLengths, Pose};
pub use real::Real;
pub use signals::{ForceSetpoints, SensorReadings};
pub use trajectory::{DesiredState, Trajectory};
