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

use crate::backend::{all_finite, symmetrize};
use crate::diagnostics::UpdateReport;
use crate::error::{EstimateError, Quantity};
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
#[derive(Debug, Clone)]
pub struct UnscentedKalmanFilter<T: RealField + Copy, const N: usize> {
    x: SVector<T, N>,
    p: SMatrix<T, N, N>,
    params: UkfParams,
}

impl<T: RealField + Copy, const N: usize> UnscentedKalmanFilter<T, N> {
    /// A filter with initial state, covariance and parameters.
    pub fn new(
        x0: SVector<T, N>,
        p0: SMatrix<T, N, N>,
        params: UkfParams,
    ) -> Result<Self, EstimateError> {
        if !all_finite(&x0) || !all_finite(&p0) {
            return Err(EstimateError::NonFinite {
                what: Quantity::State,
            });
        }
        let lambda = params.alpha * params.alpha * (N as f64 + params.kappa) - N as f64;
        if !(N as f64 + lambda > 0.0) || !(params.alpha > 0.0) {
            return Err(EstimateError::InvalidParameter {
                name: "alpha/kappa",
                value: lambda,
                expected: "N + lambda > 0 and alpha > 0",
            });
        }
        let mut p = p0;
        symmetrize(&mut p);
        Ok(Self { x: x0, p, params })
    }

    /// State estimate.
    pub fn state(&self) -> &SVector<T, N> {
        &self.x
    }

    /// Covariance.
    pub fn covariance(&self) -> &SMatrix<T, N, N> {
        &self.p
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
        let l = nalgebra::Cholesky::new(self.p)
            .ok_or(EstimateError::NotPositiveDefinite {
                what: Quantity::Covariance,
            })?
            .l()
            * scale;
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

    /// Unscented prediction with additive process noise `Q`.
    pub fn predict<P: ProcessModel<T, N> + ?Sized>(
        &mut self,
        model: &P,
        dt: T,
    ) -> Result<(), EstimateError> {
        if !dt.is_finite() || dt < T::zero() {
            return Err(EstimateError::NonFinite {
                what: Quantity::TimeStep,
            });
        }
        let (wm0, wc0, wi, _) = self.weights();
        let pts: Vec<SVector<T, N>> = self
            .sigma_points()?
            .iter()
            .map(|s| model.propagate(s, dt))
            .collect();
        let mut x = pts[0] * wm0;
        for s in &pts[1..] {
            x += s * wi;
        }
        let mut p = model.noise(&self.x, dt);
        for (i, s) in pts.iter().enumerate() {
            let d = s - x;
            p += d * d.transpose() * if i == 0 { wc0 } else { wi };
        }
        symmetrize(&mut p);
        if !all_finite(&x) || !all_finite(&p) {
            return Err(EstimateError::NonFinite {
                what: Quantity::PropagatedState,
            });
        }
        self.x = x;
        self.p = p;
        Ok(())
    }

    /// Unscented measurement update.
    pub fn update<Mm: MeasurementModel<T, N, M> + ?Sized, const M: usize>(
        &mut self,
        model: &Mm,
        z: &SVector<T, M>,
    ) -> Result<UpdateReport<T, M>, EstimateError> {
        if !all_finite(z) {
            return Err(EstimateError::NonFinite {
                what: Quantity::Measurement,
            });
        }
        let (wm0, wc0, wi, _) = self.weights();
        let pts = self.sigma_points()?;
        let zs: Vec<SVector<T, M>> = pts.iter().map(|s| model.predict(s)).collect();
        let mut zhat = zs[0];
        let mut acc = SVector::<T, M>::zeros();
        for zi in &zs[1..] {
            acc += model.residual(zi, &zs[0]) * wi;
        }
        zhat += acc * T::one();
        let _ = wm0;
        let mut s = model.noise(&self.x);
        let mut pxz = SMatrix::<T, N, M>::zeros();
        for (i, (zi, xi)) in zs.iter().zip(&pts).enumerate() {
            let w = if i == 0 { wc0 } else { wi };
            let dz = model.residual(zi, &zhat);
            s += dz * dz.transpose() * w;
            pxz += (xi - self.x) * dz.transpose() * w;
        }
        symmetrize(&mut s);
        let chol =
            nalgebra::Cholesky::new(s).ok_or(EstimateError::InnovationNotPositiveDefinite)?;
        let k: SMatrix<T, N, M> = chol.solve(&pxz.transpose()).transpose();
        let y = model.residual(z, &zhat);
        let x = self.x + k * y;
        let mut p = self.p - k * s * k.transpose();
        symmetrize(&mut p);
        if !all_finite(&x) || !all_finite(&p) {
            return Err(EstimateError::NonFinite {
                what: Quantity::UpdatedState,
            });
        }
        let (nis, log_likelihood) = crate::diagnostics::innovation_stats(&y, &chol.l())?;
        self.x = x;
        self.p = p;
        Ok(UpdateReport {
            innovation: y,
            innovation_cov: s,
            nis,
            log_likelihood,
            accepted: true,
            gate_threshold: None,
        })
    }
}
