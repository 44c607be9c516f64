//! The one interface of every estimator over `N` states: generic code (Monte
//! Carlo, IMM, smoothing, logging) is written once against [`Estimator`].
//!
//! Implemented by [`KalmanFilter`](crate::KalmanFilter) (linear and
//! extended), [`ErrorStateFilter`](crate::ErrorStateFilter) (its state is the
//! error state), [`UnscentedKalmanFilter`](crate::UnscentedKalmanFilter),
//! [`SqrtKalmanFilter`](crate::SqrtKalmanFilter) and [`Imm`](crate::Imm).
//! All of them:
//! - check inputs the same way and return the same [`EstimateError`] for the
//!   same fault (a NaN `dt` is `NonFinite { TimeStep }`, a negative one
//!   `NegativeTimeStep`, a NaN in `P0` `NonFinite { Covariance }`, an
//!   indefinite `P0` `NotPositiveDefinite { Covariance }`);
//! - leave the estimator unchanged when a call fails;
//! - gate every update on its NIS ([`Gate`], thresholds cached per
//!   measurement size) and return an [`UpdateReport`].
//!
//! [`CrossCovariance`] adds what a Rauch-Tung-Striebel smoother needs
//! ([`RtsLog`](crate::RtsLog)): the covariance between the state before and
//! after a prediction.
//!
//! A user estimator implements the trait like this (a trivial "filter" that
//! moves its state by `H^T y`, a gradient step, and keeps `P` fixed):
//!
//! ```
//! use kestrel_estimate::{
//!     EstimateError, Estimator, Gate, MeasurementModel, ProcessModel, UpdateReport,
//! };
//! use kestrel_estimate::nalgebra::{SMatrix, SVector};
//!
//! struct Echo<const N: usize> {
//!     x: SVector<f64, N>,
//!     p: SMatrix<f64, N, N>,
//! }
//!
//! impl<const N: usize> Estimator<f64, N> for Echo<N> {
//!     fn state(&self) -> &SVector<f64, N> { &self.x }
//!     fn covariance(&self) -> &SMatrix<f64, N, N> { &self.p }
//!     fn set_state(&mut self, x: SVector<f64, N>) -> Result<(), EstimateError> {
//!         self.x = x;
//!         Ok(())
//!     }
//!     fn set_covariance(&mut self, p: SMatrix<f64, N, N>) -> Result<(), EstimateError> {
//!         self.p = p;
//!         Ok(())
//!     }
//!     fn gate(&self) -> Gate { Gate::Off }
//!     fn set_gate(&mut self, _gate: Gate) {}
//!     fn predict<P: ProcessModel<f64, N> + ?Sized>(
//!         &mut self, model: &P, dt: f64,
//!     ) -> Result<(), EstimateError> {
//!         self.x = model.propagate(&self.x, dt);
//!         Ok(())
//!     }
//!     fn update_gated<Z: MeasurementModel<f64, N, M> + ?Sized, const M: usize>(
//!         &mut self, model: &Z, z: &SVector<f64, M>, _gate: Gate,
//!     ) -> Result<UpdateReport<f64, M>, EstimateError> {
//!         let y = model.residual(z, &model.predict(&self.x));
//!         let h = model.jacobian(&self.x);
//!         self.x += h.transpose() * y;
//!         Ok(UpdateReport {
//!             innovation: y,
//!             innovation_cov: model.noise(&self.x),
//!             nis: 0.0,
//!             log_likelihood: 0.0,
//!             accepted: true,
//!             gate_threshold: None,
//!         })
//!     }
//! }
//!
//! // What RTS smoothing needs: `x_k+1 = f(x_k)` with `P` fixed, so the
//! // cross-covariance is `P Phi^T`.
//! impl<const N: usize> kestrel_estimate::CrossCovariance<f64, N> for Echo<N> {
//!     fn predict_with_cross<P: ProcessModel<f64, N> + ?Sized>(
//!         &mut self, model: &P, dt: f64,
//!     ) -> Result<SMatrix<f64, N, N>, EstimateError> {
//!         let cross = self.p * model.transition(&self.x, dt).transpose();
//!         self.predict(model, dt)?;
//!         Ok(cross)
//!     }
//! }
//!
//! // Generic code now takes it like any filter.
//! fn run<E: Estimator<f64, 2>>(e: &mut E) -> Result<f64, EstimateError> {
//!     let cv = kestrel_estimate::ConstantVelocity::<f64, 2>::new(0.1);
//!     e.predict(&cv, 1.0)?;
//!     Ok(e.state()[0])
//! }
//! let mut echo = Echo { x: SVector::<f64, 2>::new(0.0, 1.0), p: SMatrix::identity() };
//! assert_eq!(run(&mut echo)?, 1.0);
//! # Ok::<(), EstimateError>(())
//! ```

use nalgebra::{RealField, SMatrix, SVector};

use crate::diagnostics::{Gate, UpdateReport};
use crate::error::EstimateError;
use crate::model::{MeasurementModel, ProcessModel};

/// A recursive estimator of `N` states: predict with any [`ProcessModel`],
/// update with any [`MeasurementModel`] of any size, gated.
pub trait Estimator<T: RealField + Copy, const N: usize> {
    /// The state estimate.
    fn state(&self) -> &SVector<T, N>;

    /// The state covariance.
    fn covariance(&self) -> &SMatrix<T, N, N>;

    /// Replace the state estimate (rejected if not finite).
    fn set_state(&mut self, x: SVector<T, N>) -> Result<(), EstimateError>;

    /// Replace the covariance (validated; rejected, leaving the estimator
    /// unchanged, if it is not a covariance).
    fn set_covariance(&mut self, p: SMatrix<T, N, N>) -> Result<(), EstimateError>;

    /// The gate [`update`](Self::update) applies.
    fn gate(&self) -> Gate;

    /// Set the gate [`update`](Self::update) applies.
    fn set_gate(&mut self, gate: Gate);

    /// Propagate over `dt` with `model`. Fails, leaving the estimator
    /// unchanged, for a negative or non-finite `dt` or a non-finite result.
    fn predict<P: ProcessModel<T, N> + ?Sized>(
        &mut self,
        model: &P,
        dt: T,
    ) -> Result<(), EstimateError>;

    /// Measurement update with an explicit gate for this call. A gate
    /// rejection leaves the estimator unchanged and says `accepted: false`;
    /// an error leaves it unchanged and says why.
    fn update_gated<Z: MeasurementModel<T, N, M> + ?Sized, const M: usize>(
        &mut self,
        model: &Z,
        z: &SVector<T, M>,
        gate: Gate,
    ) -> Result<UpdateReport<T, M>, EstimateError>;

    /// Measurement update with the estimator's own [`gate`](Self::gate).
    fn update<Z: MeasurementModel<T, N, M> + ?Sized, const M: usize>(
        &mut self,
        model: &Z,
        z: &SVector<T, M>,
    ) -> Result<UpdateReport<T, M>, EstimateError> {
        let gate = self.gate();
        self.update_gated(model, z, gate)
    }
}

/// An estimator whose prediction can also return the cross-covariance
/// `C = Cov(x_k, x_k+1 | k)` between the state before and after it, the one
/// quantity a Rauch-Tung-Striebel smoother needs beyond the filtered and
/// predicted moments: `C = P_k|k Phi^T` for the (extended) Kalman and
/// square-root filters, the sigma-point sum
/// `sum W_i (X_i - x)(f(X_i) - x_pred)^T` for the unscented filter (Sarkka
/// 2008, "Unscented Rauch-Tung-Striebel smoother", eq. 14).
pub trait CrossCovariance<T: RealField + Copy, const N: usize>: Estimator<T, N> {
    /// Predict as [`Estimator::predict`] and return `C`.
    fn predict_with_cross<P: ProcessModel<T, N> + ?Sized>(
        &mut self,
        model: &P,
        dt: T,
    ) -> Result<SMatrix<T, N, N>, EstimateError>;
}
