//! Kestrel: build state estimators from components.
//!
//! This facade re-exports the workspace crates:
//! - [`estimate`]: Kalman-family filters over user [`estimate::ProcessModel`]s and
//!   [`estimate::MeasurementModel`]s.
//! - [`signal`]: streaming prefilters (FIR, IIR sections, Butterworth, Bessel,
//!   moving average), their design and analysis.
//! - `nav` (feature `nav`): strapdown INS, the 18- and 15-state GPS/INS error
//!   models, the loosely coupled integrator and data readers.
//! - `sim` (feature `sim`): simulated trajectories, IMUs and GNSS, Monte
//!   Carlo studies.
//!
//! ```
//! use kestrel::estimate::{ConstantVelocity, Estimator, KalmanFilter};
//! use kestrel::estimate::nalgebra::{Matrix4, Vector4};
//! let mut kf = KalmanFilter::new(Vector4::zeros(), Matrix4::identity())?;
//! kf.predict(&ConstantVelocity::<f64, 4>::new(0.01), 0.1)?;
//! # Ok::<(), kestrel::estimate::EstimateError>(())
//! ```
//!
//! # Features
//!
//! | feature | default | what it adds |
//! |---|---|---|
//! | `std` | yes | `std` in estimate and signal (without it both are `no_std` + `alloc`) |
//! | `nav` | yes | [`nav`](https://docs.rs/kestrel-nav) (implies `std` and `analysis`) |
//! | `sim` | yes | [`sim`](https://docs.rs/kestrel-sim) (implies `nav`) |
//! | `analysis` | with `nav` | Welch spectra, Allan deviation, vibration tracking in `signal` |
//! | `faer` | no | the `Faer` backend of the estimators |
//!
//! The estimation and signal crates alone, without the navigation and
//! simulation stacks: `kestrel = { default-features = false, features = ["std"] }`.
#![cfg_attr(not(feature = "std"), no_std)]

pub use kestrel_estimate as estimate;
#[cfg(feature = "nav")]
pub use kestrel_nav as nav;
pub use kestrel_signal as signal;
#[cfg(feature = "sim")]
pub use kestrel_sim as sim;
