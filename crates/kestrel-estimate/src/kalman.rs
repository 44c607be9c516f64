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
use crate::common::estimator_accessors;
use crate::common::{check_dt, checked_covariance, finite, gated_report, linearize};
use crate::diagnostics::{Gate, GateCache, UpdateReport};
use crate::error::{EstimateError, Quantity};
use crate::estimator::{CrossCovariance, Estimator};
use crate::model::{MeasurementModel, ProcessModel};

/// A Kalman filter (linear models) or extended Kalman filter (nonlinear models)
/// over `N` states, generic over the scalar and the linear-algebra backend.
///
/// Any number of measurement models of any sizes can update one filter, each at
/// its own rate. Every fallible call leaves the filter unchanged on error.
///
/// # Stack
/// `x`, `P` and every `N x N` temporary of a predict or update live on the
/// stack. Measured (release build, nalgebra backend, M = 6, the smallest
/// thread stack on which three predict + update cycles run, found by
/// bisection): 47 KiB at N = 18, 151 KiB at 36, 639 KiB at 72, 1.1 MiB at
/// 100, 2.5 MiB at 150, 4.4 MiB at 200: about `15 N^2 * 8` bytes. A default
/// 2 MiB thread therefore holds up to N of about 130 (the main thread, 8 MiB
/// on Linux, about 260). Beyond that, or for a size known only at run time,
/// use [`DynKalmanFilter`](crate::dynamic::DynKalmanFilter) (heap storage)
/// or spawn a thread with a larger `stack_size`.
#[derive(Debug, Clone)]
pub struct KalmanFilter<T: RealField + Copy, const N: usize, B = Nalgebra> {
    x: SVector<T, N>,
    p: SMatrix<T, N, N>,
    form: CovarianceForm,
    gate: Gate,
    gate_cache: GateCache,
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
        finite(&x0, Quantity::State)?;
        Ok(Self {
            x: x0,
            p: checked_covariance(p0, false)?,
            form: CovarianceForm::default(),
            gate: Gate::default(),
            gate_cache: GateCache::default(),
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

    /// The covariance update form in use.
    pub fn covariance_form(&self) -> CovarianceForm {
        self.form
    }

    /// The backend.
    pub fn backend(&self) -> &B {
        &self.backend
    }
}

/// The Kalman / extended Kalman recursion. `Phi` and `Q` are evaluated at
/// the prior state; everything an update computes is checked before
/// anything is committed.
impl<T: RealField + Copy, const N: usize, B: Backend<T>> Estimator<T, N> for KalmanFilter<T, N, B> {
    estimator_accessors!(set_covariance(factorable: false));

    fn predict<P: ProcessModel<T, N> + ?Sized>(
        &mut self,
        model: &P,
        dt: T,
    ) -> Result<(), EstimateError> {
        check_dt(dt)?;
        let x_new = model.propagate(&self.x, dt);
        finite(&x_new, Quantity::PropagatedState)?;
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

    fn update_gated<Mm: MeasurementModel<T, N, M> + ?Sized, const M: usize>(
        &mut self,
        model: &Mm,
        z: &SVector<T, M>,
        gate: Gate,
    ) -> Result<UpdateReport<T, M>, EstimateError> {
        let lin = linearize(model, &self.x, z)?;
        let mut upd = Gain::<T, N, M>::zeros();
        self.backend.gain(&self.p, &lin.h, &lin.r, &mut upd)?;
        let x_new = crate::simd_backend::mat_vec_add(&self.x, &upd.gain, &lin.y);
        finite(&x_new, Quantity::UpdatedState)?;
        let report = gated_report(
            &mut self.gate_cache,
            gate,
            lin.y,
            upd.innovation_cov,
            &upd.innovation_chol,
        )?;
        if report.accepted {
            // The posterior is written into P only if it is finite; it is
            // not computed at all for a rejected measurement.
            self.backend
                .posterior(&mut self.p, &lin.h, &lin.r, &upd, self.form)?;
            self.x = x_new;
        }
        Ok(report)
    }
}

impl<T: RealField + Copy, const N: usize, B: Backend<T>> CrossCovariance<T, N>
    for KalmanFilter<T, N, B>
{
    /// `C = P_k|k Phi^T` with `Phi` at the prior state.
    fn predict_with_cross<P: ProcessModel<T, N> + ?Sized>(
        &mut self,
        model: &P,
        dt: T,
    ) -> Result<SMatrix<T, N, N>, EstimateError> {
        check_dt(dt)?;
        let cross = self.p * model.transition(&self.x, dt).transpose();
        self.predict(model, dt)?;
        Ok(cross)
    }
}

/// What a nominal state must provide to take an error-state correction.
///
/// The convention of the error (e.g. "computed minus true", corrections
/// subtract) is the implementor's and must be documented by it.
///
/// ```
/// use kestrel_estimate::nalgebra::{Matrix2, Vector2};
/// use kestrel_estimate::{ErrorInjection, ErrorStateFilter, Estimator};
///
/// /// A nominal position; the error is "estimated minus true", so the
/// /// correction subtracts it.
/// struct Nominal(Vector2<f64>);
///
/// impl ErrorInjection<f64, 2> for Nominal {
///     fn inject(&mut self, dx: &Vector2<f64>) {
///         self.0 -= dx;
///     }
/// }
///
/// let mut filter = ErrorStateFilter::new(Matrix2::identity())?;
/// filter.set_state(Vector2::new(0.5, -0.25))?; // as if after an update
/// let mut nominal = Nominal(Vector2::new(10.0, 20.0));
/// filter.inject(&mut nominal)?;
/// assert_eq!(nominal.0, Vector2::new(9.5, 20.25));
/// assert_eq!(*filter.state(), Vector2::zeros()); // reset
/// # Ok::<(), kestrel_estimate::EstimateError>(())
/// ```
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

    /// The underlying Kalman filter over the error state.
    pub fn filter(&self) -> &KalmanFilter<T, N, B> {
        &self.inner
    }

    /// Inject `dx` into `nominal`, apply the reset Jacobian to `P`, set `dx = 0`.
    /// Returns the injected `dx`. On error (a non-finite reset Jacobian) neither
    /// the filter nor `nominal` is changed.
    pub fn inject<S: ErrorInjection<T, N> + ?Sized>(
        &mut self,
        nominal: &mut S,
    ) -> Result<SVector<T, N>, EstimateError> {
        let dx = self.inner.x;
        let p_new = match nominal.reset_jacobian(&dx) {
            None => None,
            Some(g) => {
                if !all_finite(&g) {
                    return Err(EstimateError::NonFinite {
                        what: Quantity::ResetJacobian,
                    });
                }
                let mut p = g * self.inner.p * g.transpose();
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

/// The error-state filter is a [`KalmanFilter`] over the error state: its
/// [`state`](Estimator::state) is `dx` (zero right after a reset).
impl<T: RealField + Copy, const N: usize, B: Backend<T>> Estimator<T, N>
    for ErrorStateFilter<T, N, B>
{
    fn state(&self) -> &SVector<T, N> {
        self.inner.state()
    }
    fn covariance(&self) -> &SMatrix<T, N, N> {
        self.inner.covariance()
    }
    fn set_state(&mut self, x: SVector<T, N>) -> Result<(), EstimateError> {
        self.inner.set_state(x)
    }
    fn set_covariance(&mut self, p: SMatrix<T, N, N>) -> Result<(), EstimateError> {
        self.inner.set_covariance(p)
    }
    fn gate(&self) -> Gate {
        self.inner.gate()
    }
    fn set_gate(&mut self, gate: Gate) {
        self.inner.set_gate(gate);
    }
    fn predict<P: ProcessModel<T, N> + ?Sized>(
        &mut self,
        model: &P,
        dt: T,
    ) -> Result<(), EstimateError> {
        self.inner.predict(model, dt)
    }
    fn update_gated<Mm: MeasurementModel<T, N, M> + ?Sized, const M: usize>(
        &mut self,
        model: &Mm,
        z: &SVector<T, M>,
        gate: Gate,
    ) -> Result<UpdateReport<T, M>, EstimateError> {
        self.inner.update_gated(model, z, gate)
    }
}

impl<T: RealField + Copy, const N: usize, B: Backend<T>> CrossCovariance<T, N>
    for ErrorStateFilter<T, N, B>
{
    fn predict_with_cross<P: ProcessModel<T, N> + ?Sized>(
        &mut self,
        model: &P,
        dt: T,
    ) -> Result<SMatrix<T, N, N>, EstimateError> {
        self.inner.predict_with_cross(model, dt)
    }
}
