//! Kestrel: build state estimators from components.
//!
//! This facade re-exports the workspace crates:
//! - [`estimate`]: Kalman-family filters over user [`estimate::ProcessModel`]s and
//!   [`estimate::MeasurementModel`]s.
//! - [`signal`]: streaming prefilters (FIR, IIR sections, Butterworth, Bessel,
//!   moving average), their design and analysis.
//! - [`nav`]: strapdown INS, the 18- and 15-state GPS/INS error models, the
//!   loosely coupled integrator and data readers.
//!
//! ```
//! use kestrel::estimate::{ConstantVelocity, KalmanFilter};
//! use kestrel::estimate::nalgebra::{Matrix4, Vector4};
//! let mut kf = KalmanFilter::new(Vector4::zeros(), Matrix4::identity())?;
//! kf.predict(&ConstantVelocity::<f64, 4>::new(0.01), 0.1)?;
//! # Ok::<(), kestrel::estimate::EstimateError>(())
//! ```
#![cfg_attr(not(feature = "std"), no_std)]

pub use kestrel_estimate as estimate;
pub use kestrel_nav as nav;
pub use kestrel_signal as signal;
pub use kestrel_sim as sim;
