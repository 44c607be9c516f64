//! Strapdown inertial navigation and loosely coupled GNSS/INS, built on the
//! generic estimators of `kestrel-estimate` and the prefilters of
//! `kestrel-signal`.
//!
//! # Conventions
//! - Navigation frame `n`: East-North-Up. Body frame `b`: right-forward-up.
//!   Readers of other conventions (NED, forward-right-down) convert at the
//!   boundary and say so.
//! - Position: geodetic latitude, longitude (rad), ellipsoidal height (m, WGS-84).
//! - Attitude: `C_b^n = R_z(-yaw) R_x(pitch) R_y(roll)`; yaw is the heading
//!   clockwise from north ([`attitude`]).
//! - Errors are "computed minus true"; corrections subtract.
//! - Time: f64 seconds in the source's time scale (GPST for real data); an
//!   epoch's time is never snapped to a neighbouring sample.
//! - SI units inside; datasheet units only through [`imu::units`].
//!
//! ```
//! use kestrel_nav::earth::{gravity, radii};
//! let (rm, rn) = radii(0.7);
//! assert!(rm < rn && (gravity(0.7, 0.0) - 9.80).abs() < 0.01);
//! ```
//!
//! The 18-state error model of the source paper is [`model::Ins18`], one
//! `ProcessModel<f64, 18>`; [`model::Ins15`] is a 15-state alternative and
//! [`model::Ins21`] the 15 with gyro and accelerometer scale factors. The
//! GNSS measurement models are in [`gnss`], the integrator in [`integrator`],
//! file readers in [`io`].

pub mod alignment;
pub mod attitude;
pub mod constraints;
pub mod earth;
pub mod error;
pub mod gnss;
pub mod imu;
pub mod integrator;
pub mod io;
pub mod mechanization;
pub mod model;
pub mod navigator;
pub mod odometer;
pub mod protocol;
pub mod sensor_noise;
pub mod setup;
pub mod time_offset;
pub mod yaw;

pub use error::NavError;
