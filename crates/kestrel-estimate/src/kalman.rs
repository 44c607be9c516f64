//! The Kalman / extended Kalman filter and its error-state form.
//!
//! # Symbols
//! `x` state estimate (`N`), `P` its covariance, `Phi` transition, `Q` process
//! noise, `z` measurement (`M`), `H` measurement Jacobian, `R` measurement noise,
//! `y = z - h(x)` innovation, `S = H P H^T + R`, `K = P H^T S^-1`.
//!
//! Recursion (Kalman 1960; Gelb 1974, table 4.2-1; EKF: Gelb table 6.1-1):
//! predict `x <- f(x)`, `P <- Phi P Phi^T + Q`; update `x <- x + K y`,
//! `P <- (I - K H) P (I - K H)^T + K R K^T` (Joseph form, default).

use nalgebra::{RealField, SMatrix, SVector};

use crate::backend::{Backend, CovarianceForm, Gain, Nalgebra, all_finite, symmetrize};
use crate::diagnostics::{Gate, UpdateReport};
use crate::error::{EstimateError, Quantity};
use crate::model::{MeasurementModel, ProcessModel};

/// Check that `p` is finite, symmetric (to round-off) and has a non-negative
/// diagonal; the cheap necessary conditions for a covariance.
fn validate_covariance<T: RealField + Copy, const N: usize>(
    p: &SMatrix<T, N, N>,
) -> Result<(), EstimateError> {
    if !all_finite(p) {
        return Err(EstimateError::NonFinite {
            what: Quantity::Covariance,
        });
    }
    let scale = p.amax();
    let tol = scale * nalgebra::convert::<f64, T>(1e-9);
    for j in 0..N {
        if p[(j, j)] < T::zero() {
            return Err(EstimateError::NotPositiveDefinite {
                what: Quantity::Covariance,
            });
        }
        for i in (j + 1)..N {
            if (p[(i, j)] - p[(j, i)]).abs() > tol {
                return Err(EstimateError::NotPositiveDefinite {
                    what: Quantity::Covariance,
                });
            }
        }
    }
    Ok(())
}

/// A Kalman filter (linear models) or extended Kalman filter (nonlinear models)
/// over `N` states, generic over the scalar and the linear-algebra backend.
///
/// Any number of measurement models of any sizes can update one filter, each at
/// its own rate. Every fallible call leaves the filter unchanged on error.
#[derive(Debug, Clone)]
pub struct KalmanFilter<T: RealField + Copy, const N: usize, B = Nalgebra> {
    x: SVector<T, N>,
    p: SMatrix<T, N, N>,
    form: CovarianceForm,
    gate: Gate,
    backend: B,
}

impl<T: RealField + Copy, const N: usize> KalmanFilter<T, N, Nalgebra> {
    /// A filter with initial state `x0`, covariance `p0` and the nalgebra backend.
    pub fn new(x0: SVector<T, N>, p0: SMatrix<T, N, N>) -> Result<Self, EstimateError> {
        Self::with_backend(x0, p0, Nalgebra)
    }
}

impl<T: RealField + Copy, const N: usize, B: Backend<T>> KalmanFilter<T, N, B> {
    /// A filter with initial state `x0`, covariance `p0` and the given backend.
    pub fn with_backend(
        x0: SVector<T, N>,
        p0: SMatrix<T, N, N>,
        backend: B,
    ) -> Result<Self, EstimateError> {
        if !all_finite(&x0) {
            return Err(EstimateError::NonFinite {
                what: Quantity::State,
            });
        }
        validate_covariance(&p0)?;
        let mut p = p0;
        symmetrize(&mut p);
        Ok(Self {
            x: x0,
            p,
            form: CovarianceForm::default(),
            gate: Gate::default(),
            backend,
        })
    }

    /// Choose the covariance update form (builder style).
    pub fn with_covariance_form(mut self, form: CovarianceForm) -> Self {
        self.form = form;
        self
    }

    /// Choose the default innovation gate applied by [`update`](Self::update).
    pub fn with_gate(mut self, gate: Gate) -> Self {
        self.gate = gate;
        self
    }

    /// The state estimate.
    pub fn state(&self) -> &SVector<T, N> {
        &self.x
    }

    /// The state covariance.
    pub fn covariance(&self) -> &SMatrix<T, N, N> {
        &self.p
    }

    /// The covariance update form in use.
    pub fn covariance_form(&self) -> CovarianceForm {
        self.form
    }

    /// The default gate.
    pub fn gate(&self) -> Gate {
        self.gate
    }

    /// The backend.
    pub fn backend(&self) -> &B {
        &self.backend
    }

    /// Replace the state estimate (rejected if not finite).
    pub fn set_state(&mut self, x: SVector<T, N>) -> Result<(), EstimateError> {
        if !all_finite(&x) {
            return Err(EstimateError::NonFinite {
                what: Quantity::State,
            });
        }
        self.x = x;
        Ok(())
    }

    /// Replace the covariance (validated, then symmetrised).
    pub fn set_covariance(&mut self, p: SMatrix<T, N, N>) -> Result<(), EstimateError> {
        validate_covariance(&p)?;
        self.p = p;
        symmetrize(&mut self.p);
        Ok(())
    }

    /// Propagate the state and covariance over `dt` with `model`.
    ///
    /// `Phi` and `Q` are evaluated at the prior state. Fails, leaving the filter
    /// unchanged, when `dt` is negative or not finite or anything computed is not
    /// finite.
    pub fn predict<P: ProcessModel<T, N> + ?Sized>(
        &mut self,
        model: &P,
        dt: T,
    ) -> Result<(), EstimateError> {
        if !dt.is_finite() {
            return Err(EstimateError::NonFinite {
                what: Quantity::TimeStep,
            });
        }
        if dt < T::zero() {
            return Err(EstimateError::NegativeTimeStep {
                dt: nalgebra::try_convert::<T, f64>(dt).unwrap_or(f64::NAN),
            });
        }
        let x_new = model.propagate(&self.x, dt);
        if !all_finite(&x_new) {
            return Err(EstimateError::NonFinite {
                what: Quantity::PropagatedState,
            });
        }
        let mut p_new = self.p;
        model.propagate_covariance(&mut self.backend, &mut p_new, &self.x, dt);
        // The one symmetrisation after any model's propagation (the backends
        // leave it to the filter): the lower triangle mirrored, written
        // straight into the filter's P if the result is finite.
        if !self.backend.commit_lower(&mut self.p, &p_new) {
            return Err(EstimateError::NonFinite {
                what: Quantity::PropagatedState,
            });
        }
        self.x = x_new;
        Ok(())
    }

    /// Measurement update with `model` and measurement `z`, using the filter's
    /// default gate.
    pub fn update<Mm: MeasurementModel<T, N, M> + ?Sized, const M: usize>(
        &mut self,
        model: &Mm,
        z: &SVector<T, M>,
    ) -> Result<UpdateReport<T, M>, EstimateError> {
        let gate = self.gate;
        self.update_gated(model, z, gate)
    }

    /// Measurement update with an explicit gate for this call.
    ///
    /// On a gate rejection the filter is unchanged and the report says
    /// `accepted: false`. On an error (non-finite input, `S` not positive
    /// definite) the filter is unchanged and the error says why.
    pub fn update_gated<Mm: MeasurementModel<T, N, M> + ?Sized, const M: usize>(
        &mut self,
        model: &Mm,
        z: &SVector<T, M>,
        gate: Gate,
    ) -> Result<UpdateReport<T, M>, EstimateError> {
        // Everything is computed and checked before anything is committed.
        if !all_finite(z) {
            return Err(EstimateError::NonFinite {
                what: Quantity::Measurement,
            });
        }
        let zhat = model.predict(&self.x);
        let y = model.residual(z, &zhat);
        if !all_finite(&y) {
            return Err(EstimateError::NonFinite {
                what: Quantity::PredictedMeasurement,
            });
        }
        let h = model.jacobian(&self.x);
        if !all_finite(&h) {
            return Err(EstimateError::NonFinite {
                what: Quantity::MeasurementJacobian,
            });
        }
        let r = model.noise(&self.x);
        if !all_finite(&r) {
            return Err(EstimateError::NonFinite {
                what: Quantity::MeasurementNoise,
            });
        }
        let mut upd = Gain::<T, N, M>::zeros();
        self.backend.gain(&self.p, &h, &r, &mut upd)?;
        // NIS = |L^-1 y|^2 and ln det S = 2 sum ln L_ii from the Cholesky factor.
        let (nis, log_likelihood) = crate::diagnostics::innovation_stats(&y, &upd.innovation_chol)?;
        let threshold = gate.threshold(M).map(nalgebra::convert::<f64, T>);
        let accepted = threshold.is_none_or(|t| nis <= t);
        let x_new = crate::simd_backend::mat_vec_add(&self.x, &upd.gain, &y);
        if !all_finite(&x_new) || !nis.is_finite() {
            return Err(EstimateError::NonFinite {
                what: Quantity::UpdatedState,
            });
        }
        if accepted {
            // The posterior is written into P only if it is finite; it is
            // not computed at all for a rejected measurement.
            self.backend
                .posterior(&mut self.p, &h, &r, &upd, self.form)?;
            self.x = x_new;
        }
        Ok(UpdateReport {
            innovation: y,
            innovation_cov: upd.innovation_cov,
            nis,
            log_likelihood,
            accepted,
            gate_threshold: threshold,
        })
    }
}

/// What a nominal state must provide to take an error-state correction.
///
/// The convention of the error (e.g. "computed minus true", corrections
/// subtract) is the implementor's and must be documented by it.
pub trait ErrorInjection<T: RealField + Copy, const N: usize> {
    /// Apply the error-state estimate `dx` to the nominal state.
    fn inject(&mut self, dx: &SVector<T, N>);

    /// Jacobian `G` of the reset, applied as `P <- G P G^T` after injection
    /// (Sola 2017, "Quaternion kinematics for the error-state Kalman filter",
    /// sec. 6.3). `None` (the default) means `G = I`, the usual first-order choice.
    fn reset_jacobian(&self, dx: &SVector<T, N>) -> Option<SMatrix<T, N, N>> {
        let _ = dx;
        None
    }
}

/// An error-state (indirect) Kalman filter: the estimated state is an error
/// `dx` of a nominal state the user owns; after updates, [`inject`](Self::inject)
/// moves `dx` into the nominal state and resets it to zero.
///
/// Measurement models are ordinary [`MeasurementModel`]s of the error state: they
/// hold the nominal state as data and predict `h(nominal) + H dx`.
#[derive(Debug, Clone)]
pub struct ErrorStateFilter<T: RealField + Copy, const N: usize, B = Nalgebra> {
    inner: KalmanFilter<T, N, B>,
}

impl<T: RealField + Copy, const N: usize> ErrorStateFilter<T, N, Nalgebra> {
    /// An error-state filter with `dx = 0`, covariance `p0` and the nalgebra backend.
    pub fn new(p0: SMatrix<T, N, N>) -> Result<Self, EstimateError> {
        Self::with_backend(p0, Nalgebra)
    }
}

impl<T: RealField + Copy, const N: usize, B: Backend<T>> ErrorStateFilter<T, N, B> {
    /// An error-state filter with `dx = 0`, covariance `p0` and the given backend.
    pub fn with_backend(p0: SMatrix<T, N, N>, backend: B) -> Result<Self, EstimateError> {
        Ok(Self {
            inner: KalmanFilter::with_backend(SVector::zeros(), p0, backend)?,
        })
    }

    /// Choose the covariance update form (builder style).
    pub fn with_covariance_form(self, form: CovarianceForm) -> Self {
        Self {
            inner: self.inner.with_covariance_form(form),
        }
    }

    /// Choose the default innovation gate (builder style).
    pub fn with_gate(self, gate: Gate) -> Self {
        Self {
            inner: self.inner.with_gate(gate),
        }
    }

    /// The current error-state estimate (zero right after a reset).
    pub fn error_state(&self) -> &SVector<T, N> {
        self.inner.state()
    }

    /// The error-state covariance.
    pub fn covariance(&self) -> &SMatrix<T, N, N> {
        self.inner.covariance()
    }

    /// Replace the covariance (validated).
    pub fn set_covariance(&mut self, p: SMatrix<T, N, N>) -> Result<(), EstimateError> {
        self.inner.set_covariance(p)
    }

    /// The underlying Kalman filter over the error state.
    pub fn filter(&self) -> &KalmanFilter<T, N, B> {
        &self.inner
    }

    /// Propagate the error state and its covariance (see [`KalmanFilter::predict`]).
    pub fn predict<P: ProcessModel<T, N> + ?Sized>(
        &mut self,
        model: &P,
        dt: T,
    ) -> Result<(), EstimateError> {
        self.inner.predict(model, dt)
    }

    /// Update the error state (see [`KalmanFilter::update`]).
    pub fn update<Mm: MeasurementModel<T, N, M> + ?Sized, const M: usize>(
        &mut self,
        model: &Mm,
        z: &SVector<T, M>,
    ) -> Result<UpdateReport<T, M>, EstimateError> {
        self.inner.update(model, z)
    }

    /// Update with an explicit gate (see [`KalmanFilter::update_gated`]).
    pub fn update_gated<Mm: MeasurementModel<T, N, M> + ?Sized, const M: usize>(
        &mut self,
        model: &Mm,
        z: &SVector<T, M>,
        gate: Gate,
    ) -> Result<UpdateReport<T, M>, EstimateError> {
        self.inner.update_gated(model, z, gate)
    }

    /// Inject `dx` into `nominal`, apply the reset Jacobian to `P`, set `dx = 0`.
    /// Returns the injected `dx`. On error (a non-finite reset Jacobian) neither
    /// the filter nor `nominal` is changed.
    pub fn inject<S: ErrorInjection<T, N> + ?Sized>(
        &mut self,
        nominal: &mut S,
    ) -> Result<SVector<T, N>, EstimateError> {
        let dx = *self.inner.state();
        let p_new = match nominal.reset_jacobian(&dx) {
            None => None,
            Some(g) => {
                if !all_finite(&g) {
                    return Err(EstimateError::NonFinite {
                        what: Quantity::ResetJacobian,
                    });
                }
                let mut p = g * self.inner.covariance() * g.transpose();
                symmetrize(&mut p);
                Some(p)
            }
        };
        nominal.inject(&dx);
        if let Some(p) = p_new {
            self.inner.p = p;
        }
        self.inner.x = SVector::zeros();
        Ok(dx)
    }
}
