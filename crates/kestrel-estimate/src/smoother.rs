//! Rauch-Tung-Striebel fixed-interval smoothing of a recorded filter run.
//!
//! Rauch, Tung & Striebel (1965); Gelb (1974), table 5.2-2:
//! `C_k = D_k P_k+1|k^-1` with the cross-covariance `D_k = Cov(x_k, x_k+1 | k)`,
//! `x_k|n = x_k|k + C_k (x_k+1|n - x_k+1|k)`,
//! `P_k|n = P_k|k + C_k (P_k+1|n - P_k+1|k) C_k^T`.
//!
//! `D_k = P_k|k Phi_k^T` for the (extended) Kalman and square-root filters;
//! for the unscented filter `D_k` is the sigma-point cross-covariance, which
//! makes the same recursion the unscented RTS smoother (Sarkka 2008, IEEE
//! TAC 53(3), eqs. 12-14). Any [`CrossCovariance`] estimator can be logged.
//!
//! The log stores, once per prediction, exactly what the backward pass needs:
//! the filtered state and covariance before the prediction, the
//! cross-covariance, and the predicted state and covariance. For error-state filters with
//! closed-loop resets, [`RtsLog::record_injection`] stores the correction each
//! reset moved into the nominal state, so that the backward pass can refer all
//! errors to the same reference (see [`RtsLog::smooth`]).

use alloc::vec::Vec;

use nalgebra::{RealField, SMatrix, SVector};

use crate::backend::symmetrize;
use crate::error::{EstimateError, Quantity};
use crate::estimator::CrossCovariance;
use crate::model::ProcessModel;

/// A smoothed epoch: state and covariance.
pub type Smoothed<T, const N: usize> = (SVector<T, N>, SMatrix<T, N, N>);

/// One prediction step.
#[derive(Debug, Clone, PartialEq)]
pub struct RtsStep<T: RealField + Copy, const N: usize> {
    /// Filtered state before the prediction (`x_k|k`).
    pub x_filt: SVector<T, N>,
    /// Filtered covariance before the prediction (`P_k|k`).
    pub p_filt: SMatrix<T, N, N>,
    /// Cross-covariance `D_k = Cov(x_k, x_k+1 | k)` (`P_k|k Phi_k^T` for a
    /// linearised prediction).
    pub cross: SMatrix<T, N, N>,
    /// Predicted state (`x_k+1|k`).
    pub x_pred: SVector<T, N>,
    /// Predicted covariance (`P_k+1|k`).
    pub p_pred: SMatrix<T, N, N>,
    /// Correction injected into a nominal state at epoch `k + 1` (error-state
    /// filters with resets; zero otherwise).
    pub injected: SVector<T, N>,
}

/// A recorded filter run.
#[derive(Debug, Clone, Default)]
pub struct RtsLog<T: RealField + Copy, const N: usize> {
    steps: Vec<RtsStep<T, N>>,
    last: Option<(SVector<T, N>, SMatrix<T, N, N>)>,
}

impl<T: RealField + Copy, const N: usize> RtsLog<T, N> {
    /// An empty log.
    pub fn new() -> Self {
        Self {
            steps: Vec::new(),
            last: None,
        }
    }

    /// Number of recorded predictions.
    pub fn len(&self) -> usize {
        self.steps.len()
    }

    /// True when nothing was recorded.
    pub fn is_empty(&self) -> bool {
        self.steps.is_empty()
    }

    /// The recorded steps.
    pub fn steps(&self) -> &[RtsStep<T, N>] {
        &self.steps
    }

    /// Predict `filter` with `model` over `dt` and record the step (any
    /// [`CrossCovariance`] estimator: KF/EKF, error-state, square-root, UKF).
    pub fn predict<E: CrossCovariance<T, N> + ?Sized, P: ProcessModel<T, N> + ?Sized>(
        &mut self,
        kf: &mut E,
        model: &P,
        dt: T,
    ) -> Result<(), EstimateError> {
        let (x_filt, p_filt) = (*kf.state(), *kf.covariance());
        let cross = kf.predict_with_cross(model, dt)?;
        self.steps.push(RtsStep {
            x_filt,
            p_filt,
            cross,
            x_pred: *kf.state(),
            p_pred: *kf.covariance(),
            injected: SVector::zeros(),
        });
        Ok(())
    }

    /// Record a step computed elsewhere (e.g. a covariance propagated by a
    /// structured model): filtered `x, P` before, `D`, predicted `x, P` after.
    pub fn push(&mut self, step: RtsStep<T, N>) {
        self.steps.push(step);
    }

    /// Record the correction an error-state reset injected at the epoch that
    /// ends the last recorded step.
    pub fn record_injection(&mut self, dx: &SVector<T, N>) {
        if let Some(s) = self.steps.last_mut() {
            s.injected += dx;
        }
    }

    /// Record the final filtered state and covariance (after the last updates).
    pub fn finish(&mut self, x: SVector<T, N>, p: SMatrix<T, N, N>) {
        self.last = Some((x, p));
    }

    /// The smoothed states and covariances at every epoch `0..=len`.
    ///
    /// With injections (closed-loop error-state filters) the states are
    /// errors relative to the *corrected* nominal at each epoch: the backward
    /// pass refers `x_k+1|n` to the predicted nominal by adding back the
    /// correction injected at `k + 1` before applying the gain.
    pub fn smooth(&self) -> Result<Vec<Smoothed<T, N>>, EstimateError> {
        let Some((xn, pn)) = self.last else {
            return Err(EstimateError::InvalidParameter {
                name: "smoother log",
                value: 0.0,
                expected: "a finished log (call finish with the final filtered state)",
            });
        };
        let n = self.steps.len();
        let mut out = alloc::vec![(SVector::<T, N>::zeros(), SMatrix::<T, N, N>::zeros()); n + 1];
        out[n] = (xn, pn);
        for k in (0..n).rev() {
            let s = &self.steps[k];
            let chol =
                nalgebra::Cholesky::new(s.p_pred).ok_or(EstimateError::NotPositiveDefinite {
                    what: Quantity::Covariance,
                })?;
            // C = D P_pred^-1, via P_pred C^T = D^T.
            let c = chol.solve(&s.cross.transpose()).transpose();
            let (xs_next, ps_next) = &out[k + 1];
            let x_next_rel_pred = xs_next + s.injected;
            let x = s.x_filt + c * (x_next_rel_pred - s.x_pred);
            let mut p = s.p_filt + c * (ps_next - s.p_pred) * c.transpose();
            symmetrize(&mut p);
            out[k] = (x, p);
        }
        Ok(out)
    }
}
