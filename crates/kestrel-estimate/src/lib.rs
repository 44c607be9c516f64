//! Const-generic Kalman-family estimators built from user models.
//!
//! Plug a [`ProcessModel`] and any number of [`MeasurementModel`]s into a
//! [`KalmanFilter`] (linear or extended) or an [`ErrorStateFilter`]; every update
//! returns an [`UpdateReport`] with the innovation, its covariance, NIS and
//! log-likelihood. Dimensions are const generics, values are runtime fields.
//!
//! ```
//! use kestrel_estimate::{ConstantVelocity, Estimator, KalmanFilter, LinearMeasurement};
//! use nalgebra::{Matrix1, Matrix1x2, Matrix2, Vector1, Vector2};
//!
//! // 1-D constant velocity, position measured with 0.5 m noise.
//! let model = ConstantVelocity::<f64, 2>::new(0.1);
//! let gps = LinearMeasurement { h: Matrix1x2::new(1.0, 0.0), r: Matrix1::new(0.25) };
//! let mut kf = KalmanFilter::new(Vector2::zeros(), Matrix2::identity() * 10.0)?;
//! for k in 1..=20 {
//!     kf.predict(&model, 1.0)?;
//!     let report = kf.update(&gps, &Vector1::new(2.0 * k as f64))?;
//!     assert!(report.nis.is_finite());
//! }
//! assert!((kf.state()[1] - 2.0).abs() < 0.1); // velocity recovered
//! # Ok::<(), kestrel_estimate::EstimateError>(())
//! ```
//!
//! # Numerical safeguards
//! - The Joseph form is the default covariance update; `P` is symmetrised after
//!   every public call.
//! - `S = H P H^T + R` is factorised by Cholesky; if that fails, or anything is
//!   not finite, the call returns an [`EstimateError`] and the filter is unchanged.
//! - [`check_jacobian`] compares a model's analytic Jacobian with finite
//!   differences and names the worst entry.
//!
//! # Backends
//! Covariance kernels go through [`Backend`]; [`Nalgebra`] (stack matrices) is
//! the default and the reference. [`Simd`] runs the same algorithms as
//! hand-written fixed-size kernels (AVX2 + FMA chosen at run time); `Faer`
//! (feature `faer`) uses faer's products.
//!
//! # `no_std`
//! Build with `--no-default-features`: math then comes from `libm`.
#![cfg_attr(not(feature = "std"), no_std)]

extern crate alloc;

pub mod backend;
mod common;
pub mod consistency;
pub mod diagnostics;
pub mod dynamic;
pub mod error;
pub mod estimator;
#[cfg(feature = "faer")]
pub mod faer_backend;
pub mod imm;
pub mod jacobian;
pub mod kalman;
pub mod model;
pub mod simd_backend;
pub mod smoother;
pub mod sqrt;
pub mod ukf;

pub use backend::{Backend, CovarianceForm, Gain, GainUpdate, Nalgebra};
pub use diagnostics::{
    Gate, GateCache, UpdateReport, average_chi2_bounds, chi2_cdf, chi2_quantile, nees,
};
pub use error::{EstimateError, Quantity};
pub use estimator::{CrossCovariance, Estimator};
#[cfg(feature = "faer")]
pub use faer_backend::Faer;
pub use imm::{Imm, ModeModels, SameModel};
pub use jacobian::{
    JacobianReport, check_jacobian, check_measurement_jacobian, check_process_jacobian,
    numerical_jacobian,
};
pub use kalman::{ErrorInjection, ErrorStateFilter, KalmanFilter};
pub use model::{
    ConstantVelocity, LinearMeasurement, LinearProcess, MeasurementModel, ProcessModel,
};
pub use nalgebra;
pub use simd_backend::{Simd, SimdTier};
pub use smoother::{RtsLog, RtsStep};
pub use sqrt::SqrtKalmanFilter;
pub use ukf::{UkfParams, UnscentedKalmanFilter};
