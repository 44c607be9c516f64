//! A square-root (covariance factor) Kalman filter: `P = S S^T` is never
//! formed as the filter state, so it stays positive semi-definite by
//! construction, also in `f32`.
//!
//! - Predict: `S <- tria([Phi S, sqrt(Q)])`, the lower-triangular factor of the
//!   `N x 2N` array by Householder reflections from the right (Grewal &
//!   Andrews 2008, sec. 6.5, "triangularization").
//! - Update: the measurement is whitened with the Cholesky factor of `R`
//!   (`z' = L^-1 z`, `H' = L^-1 H`) and processed one scalar at a time with
//!   Potter's algorithm (Bierman 1977, ch. V):
//!   `phi = S^T h`, `a = 1 / (phi^T phi + 1)`, `K = a S phi`,
//!   `S <- S - (a / (1 + sqrt(a))) S phi phi^T`.
//!
//! Same models, same API as [`KalmanFilter`](crate::KalmanFilter).

use nalgebra::{RealField, SMatrix, SVector};

use crate::common::estimator_accessors;
use crate::common::{
    Linearized, check_dt, finite, gated_report, linearize, psd_factor, validate_covariance,
};
use crate::diagnostics::{Gate, GateCache, UpdateReport};
use crate::error::{EstimateError, Quantity};
use crate::estimator::{CrossCovariance, Estimator};
use crate::model::{MeasurementModel, ProcessModel};

/// Lower-triangular `L` with `L L^T = A A^T + B B^T` (Householder from the right
/// on the rows of `[A B]`).
pub fn triangularize<T: RealField + Copy, const N: usize>(
    a: &SMatrix<T, N, N>,
    b: &SMatrix<T, N, N>,
) -> SMatrix<T, N, N> {
    let mut a = *a;
    let mut b = *b;
    let get = |a: &SMatrix<T, N, N>, b: &SMatrix<T, N, N>, r: usize, c: usize| {
        if c < N { a[(r, c)] } else { b[(r, c - N)] }
    };
    for i in 0..N {
        // Householder vector v on columns i..2N of row i.
        let mut norm2 = T::zero();
        for c in i..2 * N {
            let v = get(&a, &b, i, c);
            norm2 += v * v;
        }
        let norm = norm2.sqrt();
        if norm == T::zero() {
            continue;
        }
        let x0 = get(&a, &b, i, i);
        let alpha = if x0 >= T::zero() { -norm } else { norm };
        // v = x - alpha e_i, stored in a scratch over columns i..2N.
        let mut v = [T::zero(); 64];
        let mut vv: alloc::vec::Vec<T>;
        let vbuf: &mut [T] = if 2 * N - i <= 64 {
            &mut v[..2 * N - i]
        } else {
            vv = alloc::vec![T::zero(); 2 * N - i];
            &mut vv[..]
        };
        for c in i..2 * N {
            vbuf[c - i] = get(&a, &b, i, c);
        }
        vbuf[0] -= alpha;
        let vnorm2: T = vbuf.iter().fold(T::zero(), |s, x| s + *x * *x);
        if vnorm2 == T::zero() {
            continue;
        }
        let two = T::one() + T::one();
        for r in i..N {
            let mut dot = T::zero();
            for c in i..2 * N {
                dot += get(&a, &b, r, c) * vbuf[c - i];
            }
            let f = two * dot / vnorm2;
            for c in i..2 * N {
                let nv = get(&a, &b, r, c) - f * vbuf[c - i];
                if c < N {
                    a[(r, c)] = nv;
                } else {
                    b[(r, c - N)] = nv;
                }
            }
        }
    }
    // Row i now reads (L_i0 .. L_ii, 0 ..); make the diagonal positive.
    let mut l = a;
    for i in 0..N {
        for c in (i + 1)..N {
            l[(i, c)] = T::zero();
        }
        if l[(i, i)] < T::zero() {
            for r in i..N {
                l[(r, i)] = -l[(r, i)];
            }
        }
    }
    l
}

/// A Kalman filter carrying a square root `S` of the covariance.
///
/// `P0` and `Q` may be singular (positive semi-definite: their factors have
/// zero columns); `R` must be positive definite (it whitens the measurement).
/// [`covariance`](Estimator::covariance) is `S S^T`, formed after each call.
#[derive(Debug, Clone)]
pub struct SqrtKalmanFilter<T: RealField + Copy, const N: usize> {
    x: SVector<T, N>,
    s: SMatrix<T, N, N>,
    p: SMatrix<T, N, N>,
    gate: Gate,
    gate_cache: GateCache,
}

impl<T: RealField + Copy, const N: usize> SqrtKalmanFilter<T, N> {
    /// A filter with state `x0` and covariance `p0` (positive semi-definite).
    pub fn new(x0: SVector<T, N>, p0: SMatrix<T, N, N>) -> Result<Self, EstimateError> {
        finite(&x0, Quantity::State)?;
        validate_covariance(&p0)?;
        let s = psd_factor(&p0, Quantity::Covariance)?;
        Ok(Self {
            x: x0,
            p: s * s.transpose(),
            s,
            gate: Gate::default(),
            gate_cache: GateCache::default(),
        })
    }

    /// Choose the default innovation gate (builder style).
    pub fn with_gate(mut self, gate: Gate) -> Self {
        self.gate = gate;
        self
    }

    /// The factor `S` (`P = S S^T`).
    pub fn factor(&self) -> &SMatrix<T, N, N> {
        &self.s
    }

    fn commit(&mut self, x: SVector<T, N>, s: SMatrix<T, N, N>) {
        self.x = x;
        self.s = s;
        self.p = s * s.transpose();
    }
}

impl<T: RealField + Copy, const N: usize> Estimator<T, N> for SqrtKalmanFilter<T, N> {
    estimator_accessors!();

    /// Replace the covariance (positive semi-definite, else rejected): the
    /// factor is recomputed.
    fn set_covariance(&mut self, p: SMatrix<T, N, N>) -> Result<(), EstimateError> {
        validate_covariance(&p)?;
        let s = psd_factor(&p, Quantity::Covariance)?;
        self.commit(self.x, s);
        Ok(())
    }

    /// Predict with `model` over `dt`: `S <- tria([Phi S, sqrt(Q)])`.
    fn predict<P: ProcessModel<T, N> + ?Sized>(
        &mut self,
        model: &P,
        dt: T,
    ) -> Result<(), EstimateError> {
        // The cross-covariance costs one product; the factor update dominates.
        let _cross = self.predict_with_cross(model, dt)?;
        Ok(())
    }

    /// Update with `model` and `z` (Potter's scalar updates on the whitened measurement).
    fn update_gated<Mm: MeasurementModel<T, N, M> + ?Sized, const M: usize>(
        &mut self,
        model: &Mm,
        z: &SVector<T, M>,
        gate: Gate,
    ) -> Result<UpdateReport<T, M>, EstimateError> {
        let Linearized { y, h, r } = linearize(model, &self.x, z)?;
        let lr = nalgebra::Cholesky::new(r)
            .ok_or(EstimateError::NotPositiveDefinite {
                what: Quantity::MeasurementNoise,
            })?
            .l();
        let yw = lr
            .solve_lower_triangular(&y)
            .ok_or(EstimateError::InnovationNotPositiveDefinite)?;
        let hw = lr
            .solve_lower_triangular(&h)
            .ok_or(EstimateError::InnovationNotPositiveDefinite)?;
        // Diagnostics from the factor: S = H S S^T H^T + R.
        let hs = h * self.s;
        let s_innov = hs * hs.transpose() + r;
        let chol =
            nalgebra::Cholesky::new(s_innov).ok_or(EstimateError::InnovationNotPositiveDefinite)?;
        let report = gated_report(&mut self.gate_cache, gate, y, s_innov, &chol.l())?;
        if !report.accepted {
            return Ok(report);
        }
        let (mut x, mut s) = (self.x, self.s);
        let x0 = self.x;
        for i in 0..M {
            let hi = hw.row(i).transpose();
            let phi = s.transpose() * hi;
            let a = T::one() / (phi.norm_squared() + T::one());
            let k = s * phi * a;
            let innov = yw[i] - (hi.transpose() * (x - x0))[0];
            x += k * innov;
            let gamma = a / (T::one() + a.sqrt());
            s -= s * phi * phi.transpose() * gamma;
        }
        finite(&x, Quantity::UpdatedState)?;
        finite(&s, Quantity::UpdatedState)?;
        self.commit(x, s);
        Ok(report)
    }
}

impl<T: RealField + Copy, const N: usize> CrossCovariance<T, N> for SqrtKalmanFilter<T, N> {
    /// `C = P_k|k Phi^T`.
    fn predict_with_cross<P: ProcessModel<T, N> + ?Sized>(
        &mut self,
        model: &P,
        dt: T,
    ) -> Result<SMatrix<T, N, N>, EstimateError> {
        check_dt(dt)?;
        let phi = model.transition(&self.x, dt);
        finite(&phi, Quantity::Transition)?;
        let q = psd_factor(&model.noise(&self.x, dt), Quantity::ProcessNoise)?;
        let x = model.propagate(&self.x, dt);
        let s = triangularize(&(phi * self.s), &q);
        finite(&x, Quantity::PropagatedState)?;
        finite(&s, Quantity::PropagatedState)?;
        let cross = self.p * phi.transpose();
        self.commit(x, s);
        Ok(cross)
    }
}
