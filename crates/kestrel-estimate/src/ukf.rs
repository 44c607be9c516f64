//! The unscented Kalman filter with scaled sigma points (Julier 2002; Wan &
//! van der Merwe 2000), on the same `ProcessModel` / `MeasurementModel` traits:
//! it uses only `propagate`, `noise`, `predict`, `noise` and `residual`.
//!
//! Parameters: `lambda = alpha^2 (N + kappa) - N`; sigma points `x`,
//! `x +- col_i(sqrt((N + lambda) P))`; weights `Wm_0 = lambda / (N + lambda)`,
//! `Wc_0 = Wm_0 + 1 - alpha^2 + beta`, `W_i = 1 / (2 (N + lambda))`.
//! Defaults `alpha = 1, beta = 2, kappa = 0` (all weights positive for small N;
//! with `alpha = 1, beta = 0, kappa = 0` the UKF equals the KF on linear models).
//!
//! Measurement means are formed as `z_0 + sum W_i residual(z_i, z_0)`, so a
//! model whose `residual` wraps angles gets a correct circular mean.

use alloc::vec::Vec;

use nalgebra::{RealField, SMatrix, SVector};

use crate::backend::symmetrize;
use crate::common::estimator_accessors;
use crate::common::{check_dt, checked_covariance, finite, gated_report, psd_factor};
use crate::diagnostics::{Gate, GateCache, UpdateReport};
use crate::error::{EstimateError, Quantity};
use crate::estimator::{CrossCovariance, Estimator};
use crate::model::{MeasurementModel, ProcessModel};

/// Sigma-point parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UkfParams {
    /// Spread `alpha` (0, 1].
    pub alpha: f64,
    /// Prior-knowledge weight `beta` (2 is optimal for Gaussians).
    pub beta: f64,
    /// Secondary scaling `kappa`.
    pub kappa: f64,
}

impl Default for UkfParams {
    fn default() -> Self {
        Self {
            alpha: 1.0,
            beta: 2.0,
            kappa: 0.0,
        }
    }
}

/// An unscented Kalman filter over `N` states.
///
/// `P` may be singular (a sigma point then coincides with the mean along
/// the degenerate direction) but not indefinite.
#[derive(Debug, Clone)]
pub struct UnscentedKalmanFilter<T: RealField + Copy, const N: usize> {
    x: SVector<T, N>,
    p: SMatrix<T, N, N>,
    params: UkfParams,
    gate: Gate,
    gate_cache: GateCache,
}

impl<T: RealField + Copy, const N: usize> UnscentedKalmanFilter<T, N> {
    /// A filter with initial state, covariance and parameters. `P0` must be
    /// symmetric positive semi-definite; `alpha > 0` and `N + lambda > 0`.
    pub fn new(
        x0: SVector<T, N>,
        p0: SMatrix<T, N, N>,
        params: UkfParams,
    ) -> Result<Self, EstimateError> {
        finite(&x0, Quantity::State)?;
        let p = checked_covariance(p0, true)?;
        let lambda = params.alpha * params.alpha * (N as f64 + params.kappa) - N as f64;
        if !(N as f64 + lambda > 0.0) || !(params.alpha > 0.0) || !params.beta.is_finite() {
            return Err(EstimateError::InvalidParameter {
                name: "alpha/kappa",
                value: lambda,
                expected: "N + lambda > 0, alpha > 0 and a finite beta",
            });
        }
        Ok(Self {
            x: x0,
            p,
            params,
            gate: Gate::default(),
            gate_cache: GateCache::default(),
        })
    }

    /// Choose the default innovation gate (builder style).
    pub fn with_gate(mut self, gate: Gate) -> Self {
        self.gate = gate;
        self
    }

    /// The sigma-point parameters.
    pub fn params(&self) -> UkfParams {
        self.params
    }

    fn weights(&self) -> (T, T, T, T) {
        let n = N as f64;
        let a = self.params.alpha;
        let lambda = a * a * (n + self.params.kappa) - n;
        let wm0 = lambda / (n + lambda);
        let wc0 = wm0 + 1.0 - a * a + self.params.beta;
        let wi = 1.0 / (2.0 * (n + lambda));
        let c = nalgebra::convert::<f64, T>;
        (
            c(wm0),
            c(wc0),
            c(wi),
            c(num_traits::Float::sqrt(n + lambda)),
        )
    }

    fn sigma_points(&self) -> Result<Vec<SVector<T, N>>, EstimateError> {
        let (_, _, _, scale) = self.weights();
        let l = psd_factor(&self.p, Quantity::Covariance)? * scale;
        let mut pts = Vec::with_capacity(2 * N + 1);
        pts.push(self.x);
        for i in 0..N {
            pts.push(self.x + l.column(i));
        }
        for i in 0..N {
            pts.push(self.x - l.column(i));
        }
        Ok(pts)
    }

    /// The unscented prediction with additive `Q`, and the cross-covariance
    /// `sum Wc_i (X_i - x)(f(X_i) - x_pred)^T` (committed only if finite).
    fn predict_inner<P: ProcessModel<T, N> + ?Sized>(
        &mut self,
        model: &P,
        dt: T,
        want_cross: bool,
    ) -> Result<SMatrix<T, N, N>, EstimateError> {
        check_dt(dt)?;
        let (wm0, wc0, wi, _) = self.weights();
        let prior = self.sigma_points()?;
        let pts: Vec<SVector<T, N>> = prior.iter().map(|s| model.propagate(s, dt)).collect();
        let mut x = pts[0] * wm0;
        for s in &pts[1..] {
            x += s * wi;
        }
        let mut p = model.noise(&self.x, dt);
        let mut cross = SMatrix::<T, N, N>::zeros();
        for (i, (s, s0)) in pts.iter().zip(&prior).enumerate() {
            let w = if i == 0 { wc0 } else { wi };
            let d = s - x;
            p += d * d.transpose() * w;
            if want_cross {
                cross += (s0 - self.x) * d.transpose() * w;
            }
        }
        symmetrize(&mut p);
        finite(&x, Quantity::PropagatedState)?;
        finite(&p, Quantity::PropagatedState)?;
        finite(&cross, Quantity::PropagatedState)?;
        self.x = x;
        self.p = p;
        Ok(cross)
    }
}

impl<T: RealField + Copy, const N: usize> Estimator<T, N> for UnscentedKalmanFilter<T, N> {
    estimator_accessors!(set_covariance(factorable: true));

    /// Unscented prediction with additive process noise `Q`.
    fn predict<P: ProcessModel<T, N> + ?Sized>(
        &mut self,
        model: &P,
        dt: T,
    ) -> Result<(), EstimateError> {
        self.predict_inner(model, dt, false).map(|_| ())
    }

    /// Unscented measurement update.
    fn update_gated<Mm: MeasurementModel<T, N, M> + ?Sized, const M: usize>(
        &mut self,
        model: &Mm,
        z: &SVector<T, M>,
        gate: Gate,
    ) -> Result<UpdateReport<T, M>, EstimateError> {
        finite(z, Quantity::Measurement)?;
        let r = model.noise(&self.x);
        finite(&r, Quantity::MeasurementNoise)?;
        let (_, wc0, wi, _) = self.weights();
        let pts = self.sigma_points()?;
        let zs: Vec<SVector<T, M>> = pts.iter().map(|s| model.predict(s)).collect();
        // Mean as z_0 + sum W_i residual(z_i, z_0) (the weights sum to one).
        let mut acc = SVector::<T, M>::zeros();
        for zi in &zs[1..] {
            acc += model.residual(zi, &zs[0]) * wi;
        }
        let zhat = zs[0] + acc;
        finite(&zhat, Quantity::PredictedMeasurement)?;
        let mut s = r;
        let mut pxz = SMatrix::<T, N, M>::zeros();
        for (i, (zi, xi)) in zs.iter().zip(&pts).enumerate() {
            let w = if i == 0 { wc0 } else { wi };
            let dz = model.residual(zi, &zhat);
            s += dz * dz.transpose() * w;
            pxz += (xi - self.x) * dz.transpose() * w;
        }
        symmetrize(&mut s);
        finite(&s, Quantity::UpdatedState)?;
        let chol =
            nalgebra::Cholesky::new(s).ok_or(EstimateError::InnovationNotPositiveDefinite)?;
        let k: SMatrix<T, N, M> = chol.solve(&pxz.transpose()).transpose();
        let y = model.residual(z, &zhat);
        finite(&y, Quantity::PredictedMeasurement)?;
        let x = self.x + k * y;
        let mut p = self.p - k * s * k.transpose();
        symmetrize(&mut p);
        finite(&x, Quantity::UpdatedState)?;
        finite(&p, Quantity::UpdatedState)?;
        let report = gated_report(&mut self.gate_cache, gate, y, s, &chol.l())?;
        if report.accepted {
            self.x = x;
            self.p = p;
        }
        Ok(report)
    }
}

impl<T: RealField + Copy, const N: usize> CrossCovariance<T, N> for UnscentedKalmanFilter<T, N> {
    fn predict_with_cross<P: ProcessModel<T, N> + ?Sized>(
        &mut self,
        model: &P,
        dt: T,
    ) -> Result<SMatrix<T, N, N>, EstimateError> {
        self.predict_inner(model, dt, true)
    }
}
