//! Run-time-sized Kalman filtering: the state dimension is a value, the
//! storage is on the heap, so `N` in the hundreds works on any thread.
//!
//! [`KalmanFilter`](crate::KalmanFilter) keeps `x` and `P` in const-size
//! stack arrays: the compiler unrolls and vectorises for the size, but every
//! `N x N` temporary also lives on the stack. A predict + update of a
//! `KalmanFilter<f64, N>` needs about `15 N^2 * 8` bytes of stack in a
//! release build (150 states already exceed a 2 MiB thread; see the
//! "Stack" section of [`KalmanFilter`](crate::KalmanFilter)). [`DynKalmanFilter`] holds
//! `DVector`/`DMatrix` values and a reused workspace instead, and runs the
//! same recursion with the same forms and gates, through a [`DynBackend`]:
//! [`DynNalgebra`] (nalgebra's `gemm`, which calls `matrixmultiply`) or,
//! with feature `faer`, [`DynFaer`] (faer's `matmul` on views of the same
//! column-major storage, no copies).
//!
//! # Symbols
//! As in [`kalman`](crate::kalman): `x` state (`n`), `P` covariance
//! (`n x n`), `Phi` transition, `Q` process noise, `z` measurement (`m`),
//! `H` Jacobian (`m x n`), `R` measurement noise, `y = z - h(x)`,
//! `S = H P H^T + R`, `K = P H^T S^-1`. Here `n` and `m` are run-time values.
//!
//! Recursion (Gelb 1974, table 4.2-1): predict `x <- f(x)`,
//! `P <- Phi P Phi^T + Q`; update `x <- x + K y` and the posterior in the
//! chosen [`CovarianceForm`] (Joseph by default).
//!
//! Models return their matrices as [`Cow`]: a linear model lends its own
//! (no copy per step), a nonlinear one returns a fresh matrix.
//!
//! ```
//! use kestrel_estimate::dynamic::{DynKalmanFilter, DynLinearMeasurement, DynLinearProcess};
//! use nalgebra::{DMatrix, DVector};
//!
//! // 300 independent random walks, each observed directly.
//! let n = 300;
//! let process = DynLinearProcess::new(DMatrix::identity(n, n), DMatrix::identity(n, n) * 0.01)?;
//! let sensor = DynLinearMeasurement::new(DMatrix::identity(n, n), DMatrix::identity(n, n))?;
//! let mut kf = DynKalmanFilter::new(DVector::zeros(n), DMatrix::identity(n, n) * 10.0)?;
//! kf.predict(&process, 1.0)?;
//! let report = kf.update(&sensor, &DVector::from_element(n, 1.0))?;
//! assert!(report.accepted && kf.covariance()[(0, 0)] < 1.0);
//! # Ok::<(), kestrel_estimate::EstimateError>(())
//! ```

use alloc::borrow::Cow;
use alloc::vec::Vec;

use nalgebra::{DMatrix, DVector, RealField};

use crate::backend::CovarianceForm;
use crate::diagnostics::{Gate, GateCache};
use crate::error::{EstimateError, Quantity};

/// A process model for [`DynKalmanFilter`]: the run-time-sized counterpart of
/// [`ProcessModel`](crate::ProcessModel). With [`DynMeasurementModel`], a
/// nonlinear system whose size is a value:
///
/// ```
/// use std::borrow::Cow;
/// use kestrel_estimate::dynamic::{DynKalmanFilter, DynMeasurementModel, DynProcessModel};
/// use kestrel_estimate::nalgebra::{DMatrix, DVector};
///
/// /// `n` decaying states, x <- a x.
/// struct Decay { n: usize, a: f64 }
///
/// impl DynProcessModel<f64> for Decay {
///     fn transition(&self, _x: &DVector<f64>, _dt: f64) -> Cow<'_, DMatrix<f64>> {
///         Cow::Owned(DMatrix::identity(self.n, self.n) * self.a)
///     }
///     fn noise(&self, _x: &DVector<f64>, _dt: f64) -> Cow<'_, DMatrix<f64>> {
///         Cow::Owned(DMatrix::identity(self.n, self.n) * 1e-3)
///     }
/// }
///
/// /// The sum of squares of the states.
/// struct Energy;
///
/// impl DynMeasurementModel<f64> for Energy {
///     fn predict(&self, x: &DVector<f64>) -> DVector<f64> {
///         DVector::from_element(1, x.norm_squared())
///     }
///     fn jacobian(&self, x: &DVector<f64>) -> Cow<'_, DMatrix<f64>> {
///         Cow::Owned(DMatrix::from_row_slice(1, x.len(), (x * 2.0).as_slice()))
///     }
///     fn noise(&self, _x: &DVector<f64>) -> Cow<'_, DMatrix<f64>> {
///         Cow::Owned(DMatrix::from_element(1, 1, 0.01))
///     }
/// }
///
/// let n = 5;
/// let mut ekf = DynKalmanFilter::new(DVector::from_element(n, 1.0), DMatrix::identity(n, n))?;
/// ekf.predict(&Decay { n, a: 0.9 }, 1.0)?;
/// let report = ekf.update(&Energy, &DVector::from_element(1, 4.0))?;
/// assert!(report.accepted && report.innovation.len() == 1);
/// # Ok::<(), kestrel_estimate::EstimateError>(())
/// ```
pub trait DynProcessModel<T: RealField + Copy> {
    /// Transition matrix `Phi` (`n x n`) at `x` over `dt`.
    fn transition(&self, x: &DVector<T>, dt: T) -> Cow<'_, DMatrix<T>>;

    /// Discrete process noise `Q` (`n x n`) over `dt`.
    fn noise(&self, x: &DVector<T>, dt: T) -> Cow<'_, DMatrix<T>>;

    /// Propagate the mean over `dt` (default: `Phi x`).
    fn propagate(&self, x: &DVector<T>, dt: T) -> DVector<T> {
        self.transition(x, dt).as_ref() * x
    }
}

/// A measurement model for [`DynKalmanFilter`]: the run-time-sized
/// counterpart of [`MeasurementModel`](crate::MeasurementModel).
pub trait DynMeasurementModel<T: RealField + Copy> {
    /// Predicted measurement `h(x)` (`m`).
    fn predict(&self, x: &DVector<T>) -> DVector<T>;

    /// Jacobian `H = dh/dx` (`m x n`) at `x`.
    fn jacobian(&self, x: &DVector<T>) -> Cow<'_, DMatrix<T>>;

    /// Measurement noise `R` (`m x m`).
    fn noise(&self, x: &DVector<T>) -> Cow<'_, DMatrix<T>>;

    /// Residual `z - zhat`; override for angles.
    fn residual(&self, z: &DVector<T>, zhat: &DVector<T>) -> DVector<T> {
        z - zhat
    }
}

/// `x_k = Phi x_k-1 + w`, `w ~ N(0, Q)`, for one fixed step (`dt` ignored).
#[derive(Debug, Clone, PartialEq)]
pub struct DynLinearProcess<T: RealField + Copy> {
    phi: DMatrix<T>,
    q: DMatrix<T>,
}

impl<T: RealField + Copy> DynLinearProcess<T> {
    /// A linear process; `Phi` and `Q` must be square, of one size, and finite.
    pub fn new(phi: DMatrix<T>, q: DMatrix<T>) -> Result<Self, EstimateError> {
        let n = phi.nrows();
        check_shape("transition matrix Phi", &phi, n, n)?;
        check_shape("process noise Q", &q, n, n)?;
        finite_or(&phi, Quantity::Transition)?;
        finite_or(&q, Quantity::ProcessNoise)?;
        Ok(Self { phi, q })
    }

    /// The transition matrix.
    pub fn phi(&self) -> &DMatrix<T> {
        &self.phi
    }

    /// The process noise covariance.
    pub fn q(&self) -> &DMatrix<T> {
        &self.q
    }
}

impl<T: RealField + Copy> DynProcessModel<T> for DynLinearProcess<T> {
    fn transition(&self, _x: &DVector<T>, _dt: T) -> Cow<'_, DMatrix<T>> {
        Cow::Borrowed(&self.phi)
    }
    fn noise(&self, _x: &DVector<T>, _dt: T) -> Cow<'_, DMatrix<T>> {
        Cow::Borrowed(&self.q)
    }
}

/// `z = H x + v`, `v ~ N(0, R)`.
#[derive(Debug, Clone, PartialEq)]
pub struct DynLinearMeasurement<T: RealField + Copy> {
    h: DMatrix<T>,
    r: DMatrix<T>,
}

impl<T: RealField + Copy> DynLinearMeasurement<T> {
    /// A linear measurement; `H` is `m x n`, `R` is `m x m`, both finite.
    pub fn new(h: DMatrix<T>, r: DMatrix<T>) -> Result<Self, EstimateError> {
        let m = h.nrows();
        check_shape("measurement noise R", &r, m, m)?;
        finite_or(&h, Quantity::MeasurementJacobian)?;
        finite_or(&r, Quantity::MeasurementNoise)?;
        Ok(Self { h, r })
    }

    /// The measurement matrix.
    pub fn h(&self) -> &DMatrix<T> {
        &self.h
    }

    /// The measurement noise covariance.
    pub fn r(&self) -> &DMatrix<T> {
        &self.r
    }
}

impl<T: RealField + Copy> DynMeasurementModel<T> for DynLinearMeasurement<T> {
    fn predict(&self, x: &DVector<T>) -> DVector<T> {
        &self.h * x
    }
    fn jacobian(&self, _x: &DVector<T>) -> Cow<'_, DMatrix<T>> {
        Cow::Borrowed(&self.h)
    }
    fn noise(&self, _x: &DVector<T>) -> Cow<'_, DMatrix<T>> {
        Cow::Borrowed(&self.r)
    }
}

/// The one product a [`DynKalmanFilter`] needs from its linear algebra:
/// `C <- [C +] alpha A op(B)`, `op(B) = B` or `B^T`. Everything else (the
/// small `m x m` Cholesky factor of `S`, the checks) is the filter's own, so
/// that backends differ only in their matrix product and are tested against
/// each other on it.
///
/// A textbook triple loop is a backend too (and a reference to test others
/// against):
///
/// ```
/// use kestrel_estimate::dynamic::{DynBackend, DynKalmanFilter, DynLinearProcess};
/// use kestrel_estimate::nalgebra::{DMatrix, DVector};
///
/// struct Naive;
///
/// impl DynBackend<f64> for Naive {
///     fn mul(&mut self, c: &mut DMatrix<f64>, accumulate: bool, alpha: f64,
///            a: &DMatrix<f64>, b: &DMatrix<f64>, b_transposed: bool) {
///         for i in 0..c.nrows() {
///             for j in 0..c.ncols() {
///                 let mut s = 0.0;
///                 for k in 0..a.ncols() {
///                     s += a[(i, k)] * if b_transposed { b[(j, k)] } else { b[(k, j)] };
///                 }
///                 c[(i, j)] = alpha * s + if accumulate { c[(i, j)] } else { 0.0 };
///             }
///         }
///     }
/// }
///
/// let phi = DMatrix::from_row_slice(2, 2, &[1.0, 1.0, 0.0, 1.0]);
/// let model = DynLinearProcess::new(phi, DMatrix::identity(2, 2) * 0.1)?;
/// let mut a = DynKalmanFilter::with_backend(DVector::zeros(2), DMatrix::identity(2, 2), Naive)?;
/// let mut b = DynKalmanFilter::new(DVector::zeros(2), DMatrix::identity(2, 2))?;
/// a.predict(&model, 1.0)?;
/// b.predict(&model, 1.0)?;
/// assert!((a.covariance() - b.covariance()).amax() < 1e-15);
/// # Ok::<(), kestrel_estimate::EstimateError>(())
/// ```
pub trait DynBackend<T: RealField + Copy> {
    /// `c <- alpha a op(b)` (or `c += ...` when `accumulate`), with
    /// `op(b) = b^T` when `b_transposed`. Shapes are the caller's to get right
    /// (the filter checks every model matrix before any product).
    fn mul(
        &mut self,
        c: &mut DMatrix<T>,
        accumulate: bool,
        alpha: T,
        a: &DMatrix<T>,
        b: &DMatrix<T>,
        b_transposed: bool,
    );
}

/// nalgebra's dynamic `gemm` (blocked and vectorised by `matrixmultiply`
/// above 5 x 5). Transposed operands are copied into a reused scratch
/// matrix (`O(n^2)` beside the product's `O(n^3)`).
#[derive(Debug, Clone, Default)]
pub struct DynNalgebra<T: RealField + Copy = f64> {
    scratch: Vec<DMatrix<T>>,
}

impl<T: RealField + Copy> DynNalgebra<T> {
    /// A backend with an empty scratch (grown on first use).
    pub fn new() -> Self {
        Self {
            scratch: Vec::new(),
        }
    }
}

impl<T: RealField + Copy> DynBackend<T> for DynNalgebra<T> {
    fn mul(
        &mut self,
        c: &mut DMatrix<T>,
        accumulate: bool,
        alpha: T,
        a: &DMatrix<T>,
        b: &DMatrix<T>,
        b_transposed: bool,
    ) {
        let beta = if accumulate { T::one() } else { T::zero() };
        if !b_transposed {
            c.gemm(alpha, a, b, beta);
            return;
        }
        // One scratch per transposed shape (the filter uses at most three:
        // Phi^T, H^T, K^T), kept between calls.
        let shape = (b.ncols(), b.nrows());
        let slot = match self.scratch.iter().position(|s| s.shape() == shape) {
            Some(i) => i,
            None => {
                if self.scratch.len() >= 4 {
                    self.scratch.remove(0);
                }
                self.scratch.push(DMatrix::zeros(shape.0, shape.1));
                self.scratch.len() - 1
            }
        };
        let bt = &mut self.scratch[slot];
        b.transpose_to(bt);
        c.gemm(alpha, a, bt, beta);
    }
}

/// faer's `matmul` (sequential) on views of the filter's column-major
/// `DMatrix` storage: transposes are free views, nothing is copied.
#[cfg(feature = "faer")]
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct DynFaer;

#[cfg(feature = "faer")]
impl DynBackend<f64> for DynFaer {
    fn mul(
        &mut self,
        c: &mut DMatrix<f64>,
        accumulate: bool,
        alpha: f64,
        a: &DMatrix<f64>,
        b: &DMatrix<f64>,
        b_transposed: bool,
    ) {
        use faer::{Accum, MatMut, MatRef, Par};
        let (cr, cc) = c.shape();
        let dst = MatMut::from_column_major_slice_mut(c.as_mut_slice(), cr, cc);
        let lhs = MatRef::from_column_major_slice(a.as_slice(), a.nrows(), a.ncols());
        let rhs = MatRef::from_column_major_slice(b.as_slice(), b.nrows(), b.ncols());
        let rhs = if b_transposed { rhs.transpose() } else { rhs };
        let accum = if accumulate {
            Accum::Add
        } else {
            Accum::Replace
        };
        faer::linalg::matmul::matmul(dst, accum, lhs, rhs, alpha, Par::Seq);
    }
}

/// What one update of a [`DynKalmanFilter`] did: the run-time-sized
/// [`UpdateReport`](crate::UpdateReport).
#[derive(Debug, Clone, PartialEq)]
pub struct DynUpdateReport<T: RealField + Copy> {
    /// Innovation `y = residual(z, h(x))`.
    pub innovation: DVector<T>,
    /// Innovation covariance `S`.
    pub innovation_cov: DMatrix<T>,
    /// Normalised innovation squared `y^T S^-1 y`.
    pub nis: T,
    /// Gaussian log-likelihood `-(NIS + ln det S + m ln 2 pi) / 2`.
    pub log_likelihood: T,
    /// False when the gate rejected the measurement (the filter is unchanged).
    pub accepted: bool,
    /// The NIS threshold applied, if any.
    pub gate_threshold: Option<T>,
}

/// Reused `n x n` and `n x m` temporaries (resized only when a size changes).
#[derive(Debug, Clone)]
struct Work<T: RealField + Copy> {
    nn_a: DMatrix<T>,
    nn_b: DMatrix<T>,
    nn_c: DMatrix<T>,
    nm_a: DMatrix<T>,
    nm_b: DMatrix<T>,
}

fn fit<T: RealField + Copy>(m: &mut DMatrix<T>, r: usize, c: usize) {
    if m.shape() != (r, c) {
        *m = DMatrix::zeros(r, c);
    }
}

fn check_shape<T: RealField + Copy>(
    what: &'static str,
    m: &DMatrix<T>,
    rows: usize,
    cols: usize,
) -> Result<(), EstimateError> {
    if m.nrows() != rows {
        return Err(EstimateError::DimensionMismatch {
            what,
            expected: rows,
            got: m.nrows(),
        });
    }
    if m.ncols() != cols {
        return Err(EstimateError::DimensionMismatch {
            what,
            expected: cols,
            got: m.ncols(),
        });
    }
    Ok(())
}

fn finite_or<T: RealField + Copy>(m: &DMatrix<T>, what: Quantity) -> Result<(), EstimateError> {
    if m.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(EstimateError::NonFinite { what })
    }
}

fn finite_vec_or<T: RealField + Copy>(v: &DVector<T>, what: Quantity) -> Result<(), EstimateError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(())
    } else {
        Err(EstimateError::NonFinite { what })
    }
}

/// `(A + A^T) / 2` in place.
fn symmetrize_dyn<T: RealField + Copy>(a: &mut DMatrix<T>) {
    let n = a.nrows();
    let half: T = nalgebra::convert(0.5);
    for j in 0..n {
        for i in (j + 1)..n {
            let v = (a[(i, j)] + a[(j, i)]) * half;
            a[(i, j)] = v;
            a[(j, i)] = v;
        }
    }
}

/// A Kalman / extended Kalman filter whose state size is chosen at run time,
/// with the API of [`KalmanFilter`](crate::KalmanFilter): same forms, gates,
/// reports and errors; every fallible call leaves the filter unchanged.
#[derive(Debug, Clone)]
pub struct DynKalmanFilter<T: RealField + Copy = f64, B = DynNalgebra<T>> {
    x: DVector<T>,
    p: DMatrix<T>,
    form: CovarianceForm,
    gate: Gate,
    gate_cache: GateCache,
    backend: B,
    work: Work<T>,
}

impl<T: RealField + Copy> DynKalmanFilter<T, DynNalgebra<T>> {
    /// A filter with state `x0`, covariance `p0` (`n x n`, symmetric, finite,
    /// non-negative diagonal) and the nalgebra backend.
    pub fn new(x0: DVector<T>, p0: DMatrix<T>) -> Result<Self, EstimateError> {
        Self::with_backend(x0, p0, DynNalgebra::new())
    }
}

impl<T: RealField + Copy, B: DynBackend<T>> DynKalmanFilter<T, B> {
    /// A filter with state `x0`, covariance `p0` and the given backend.
    pub fn with_backend(x0: DVector<T>, p0: DMatrix<T>, backend: B) -> Result<Self, EstimateError> {
        let n = x0.len();
        if n == 0 {
            return Err(EstimateError::DimensionMismatch {
                what: "state x (at least one state)",
                expected: 1,
                got: 0,
            });
        }
        finite_vec_or(&x0, Quantity::State)?;
        let p = Self::checked_covariance(n, p0)?;
        Ok(Self {
            x: x0,
            p,
            form: CovarianceForm::default(),
            gate: Gate::default(),
            gate_cache: GateCache::default(),
            backend,
            work: Work {
                nn_a: DMatrix::zeros(n, n),
                nn_b: DMatrix::zeros(n, n),
                nn_c: DMatrix::zeros(n, n),
                nm_a: DMatrix::zeros(n, 0),
                nm_b: DMatrix::zeros(n, 0),
            },
        })
    }

    fn checked_covariance(n: usize, mut p: DMatrix<T>) -> Result<DMatrix<T>, EstimateError> {
        check_shape("state covariance P", &p, n, n)?;
        finite_or(&p, Quantity::Covariance)?;
        let tol = p.amax() * nalgebra::convert::<f64, T>(1e-9);
        for j in 0..n {
            if p[(j, j)] < T::zero() {
                return Err(EstimateError::NotPositiveDefinite {
                    what: Quantity::Covariance,
                });
            }
            for i in (j + 1)..n {
                if (p[(i, j)] - p[(j, i)]).abs() > tol {
                    return Err(EstimateError::NotPositiveDefinite {
                        what: Quantity::Covariance,
                    });
                }
            }
        }
        symmetrize_dyn(&mut p);
        Ok(p)
    }

    /// Choose the covariance update form (builder style).
    pub fn with_covariance_form(mut self, form: CovarianceForm) -> Self {
        self.form = form;
        self
    }

    /// Choose the default gate applied by [`update`](Self::update).
    pub fn with_gate(mut self, gate: Gate) -> Self {
        self.gate = gate;
        self
    }

    /// The number of states.
    pub fn dim(&self) -> usize {
        self.x.len()
    }

    /// The state estimate.
    pub fn state(&self) -> &DVector<T> {
        &self.x
    }

    /// The state covariance.
    pub fn covariance(&self) -> &DMatrix<T> {
        &self.p
    }

    /// The covariance update form in use.
    pub fn covariance_form(&self) -> CovarianceForm {
        self.form
    }

    /// Set the covariance update form.
    pub fn set_covariance_form(&mut self, form: CovarianceForm) {
        self.form = form;
    }

    /// The default gate.
    pub fn gate(&self) -> Gate {
        self.gate
    }

    /// Set the default gate.
    pub fn set_gate(&mut self, gate: Gate) {
        self.gate = gate;
    }

    /// The backend.
    pub fn backend(&self) -> &B {
        &self.backend
    }

    /// Replace the state (same size, finite).
    pub fn set_state(&mut self, x: DVector<T>) -> Result<(), EstimateError> {
        if x.len() != self.dim() {
            return Err(EstimateError::DimensionMismatch {
                what: "state x",
                expected: self.dim(),
                got: x.len(),
            });
        }
        finite_vec_or(&x, Quantity::State)?;
        self.x = x;
        Ok(())
    }

    /// Replace the covariance (same size; validated, then symmetrised).
    pub fn set_covariance(&mut self, p: DMatrix<T>) -> Result<(), EstimateError> {
        self.p = Self::checked_covariance(self.dim(), p)?;
        Ok(())
    }

    /// Propagate over `dt` with `model` (`Phi`, `Q` evaluated at the prior
    /// state). Fails, leaving the filter unchanged, on a negative or
    /// non-finite `dt`, a model matrix of the wrong size, or a non-finite
    /// result.
    pub fn predict<P: DynProcessModel<T> + ?Sized>(
        &mut self,
        model: &P,
        dt: T,
    ) -> Result<(), EstimateError> {
        crate::common::check_dt(dt)?;
        let n = self.dim();
        let phi = model.transition(&self.x, dt);
        check_shape("transition matrix Phi", &phi, n, n)?;
        let q = model.noise(&self.x, dt);
        check_shape("process noise Q", &q, n, n)?;
        let x_new = model.propagate(&self.x, dt);
        if x_new.len() != n {
            return Err(EstimateError::DimensionMismatch {
                what: "propagated state",
                expected: n,
                got: x_new.len(),
            });
        }
        finite_vec_or(&x_new, Quantity::PropagatedState)?;
        let w = &mut self.work;
        fit(&mut w.nn_a, n, n);
        fit(&mut w.nn_b, n, n);
        // T = Phi P; P' = Q + T Phi^T.
        self.backend
            .mul(&mut w.nn_a, false, T::one(), &phi, &self.p, false);
        w.nn_b.copy_from(&q);
        self.backend
            .mul(&mut w.nn_b, true, T::one(), &w.nn_a, &phi, true);
        finite_or(&w.nn_b, Quantity::PropagatedState)?;
        symmetrize_dyn(&mut w.nn_b);
        core::mem::swap(&mut self.p, &mut w.nn_b);
        self.x = x_new;
        Ok(())
    }

    /// Measurement update with the filter's default gate.
    pub fn update<Z: DynMeasurementModel<T> + ?Sized>(
        &mut self,
        model: &Z,
        z: &DVector<T>,
    ) -> Result<DynUpdateReport<T>, EstimateError> {
        let gate = self.gate;
        self.update_gated(model, z, gate)
    }

    /// Measurement update with an explicit gate. On a gate rejection the
    /// filter is unchanged and the report says `accepted: false`; on an
    /// error the filter is unchanged and the error says why.
    pub fn update_gated<Z: DynMeasurementModel<T> + ?Sized>(
        &mut self,
        model: &Z,
        z: &DVector<T>,
        gate: Gate,
    ) -> Result<DynUpdateReport<T>, EstimateError> {
        let n = self.dim();
        let m = z.len();
        finite_vec_or(z, Quantity::Measurement)?;
        let zhat = model.predict(&self.x);
        if zhat.len() != m {
            return Err(EstimateError::DimensionMismatch {
                what: "predicted measurement h(x)",
                expected: m,
                got: zhat.len(),
            });
        }
        let y = model.residual(z, &zhat);
        if y.len() != m {
            return Err(EstimateError::DimensionMismatch {
                what: "residual",
                expected: m,
                got: y.len(),
            });
        }
        finite_vec_or(&y, Quantity::PredictedMeasurement)?;
        let h = model.jacobian(&self.x);
        check_shape("measurement Jacobian H", &h, m, n)?;
        finite_or(&h, Quantity::MeasurementJacobian)?;
        let r = model.noise(&self.x);
        check_shape("measurement noise R", &r, m, m)?;
        finite_or(&r, Quantity::MeasurementNoise)?;

        let w = &mut self.work;
        fit(&mut w.nm_a, n, m);
        // P H^T, then S = R + H (P H^T), symmetrised.
        self.backend
            .mul(&mut w.nm_a, false, T::one(), &self.p, &h, true);
        let mut s = r.clone().into_owned();
        self.backend.mul(&mut s, true, T::one(), &h, &w.nm_a, false);
        finite_or(&s, Quantity::UpdatedState)?;
        symmetrize_dyn(&mut s);
        let chol = nalgebra::Cholesky::new(s.clone())
            .ok_or(EstimateError::InnovationNotPositiveDefinite)?;
        // K^T = S^-1 (P H^T)^T.
        let gain = chol.solve(&w.nm_a.transpose()).transpose();
        finite_or(&gain, Quantity::UpdatedState)?;
        let l = chol.l();
        let (nis, log_likelihood) = innovation_stats_dyn(&y, &l)?;
        let threshold = self
            .gate_cache
            .threshold(gate, m)
            .map(nalgebra::convert::<f64, T>);
        let accepted = threshold.is_none_or(|t| nis <= t);
        let x_new = &self.x + &gain * &y;
        finite_vec_or(&x_new, Quantity::UpdatedState)?;
        if accepted {
            self.posterior(&h, &r, &gain)?;
            self.x = x_new;
        }
        Ok(DynUpdateReport {
            innovation: y,
            innovation_cov: s,
            nis,
            log_likelihood,
            accepted,
            gate_threshold: threshold,
        })
    }

    /// The posterior in the filter's form, written into `P` only if finite.
    /// Uses `work.nm_a = P H^T`.
    fn posterior(
        &mut self,
        h: &DMatrix<T>,
        r: &DMatrix<T>,
        gain: &DMatrix<T>,
    ) -> Result<(), EstimateError> {
        let n = self.dim();
        let m = h.nrows();
        let w = &mut self.work;
        let b = &mut self.backend;
        fit(&mut w.nn_a, n, n);
        fit(&mut w.nn_b, n, n);
        fit(&mut w.nn_c, n, n);
        fit(&mut w.nm_b, n, m);
        match self.form {
            CovarianceForm::Joseph => {
                // A = I - K H; P+ = (A P) A^T + (K R) K^T.
                w.nn_a.fill_with_identity();
                b.mul(&mut w.nn_a, true, -T::one(), gain, h, false);
                b.mul(&mut w.nn_b, false, T::one(), &w.nn_a, &self.p, false);
                b.mul(&mut w.nn_c, false, T::one(), &w.nn_b, &w.nn_a, true);
                b.mul(&mut w.nm_b, false, T::one(), gain, r, false);
                b.mul(&mut w.nn_c, true, T::one(), &w.nm_b, gain, true);
            }
            CovarianceForm::JosephFactored | CovarianceForm::Standard => {
                // B = P - K (P H^T)^T; factored Joseph adds (K R - B H^T) K^T.
                w.nn_c.copy_from(&self.p);
                b.mul(&mut w.nn_c, true, -T::one(), gain, &w.nm_a, true);
                if self.form == CovarianceForm::JosephFactored {
                    b.mul(&mut w.nm_b, false, T::one(), gain, r, false);
                    b.mul(&mut w.nm_b, true, -T::one(), &w.nn_c, h, true);
                    b.mul(&mut w.nn_c, true, T::one(), &w.nm_b, gain, true);
                }
            }
        }
        finite_or(&w.nn_c, Quantity::UpdatedState)?;
        symmetrize_dyn(&mut w.nn_c);
        core::mem::swap(&mut self.p, &mut w.nn_c);
        Ok(())
    }
}

/// NIS and log-likelihood from the lower Cholesky factor `l` of `S`.
fn innovation_stats_dyn<T: RealField + Copy>(
    y: &DVector<T>,
    l: &DMatrix<T>,
) -> Result<(T, T), EstimateError> {
    let w = l
        .solve_lower_triangular(y)
        .ok_or(EstimateError::InnovationNotPositiveDefinite)?;
    let nis = w.norm_squared();
    let two = T::one() + T::one();
    let mut log_det = T::zero();
    for i in 0..l.nrows() {
        log_det += l[(i, i)].ln();
    }
    log_det *= two;
    let m_t: T = nalgebra::convert(l.nrows() as f64);
    Ok((nis, -(nis + log_det + m_t * T::two_pi().ln()) / two))
}
