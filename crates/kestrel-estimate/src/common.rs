//! The checks every estimator makes, written once: the time step, and the
//! inputs of a measurement update (finite `z`, residual, `H`, `R`), so that
//! the same fault gets the same [`EstimateError`] from every filter.

use nalgebra::{RealField, SMatrix, SVector};

use crate::backend::all_finite;
use crate::diagnostics::{Gate, GateCache, UpdateReport};
use crate::error::{EstimateError, Quantity};
use crate::model::MeasurementModel;

/// `Ok` for a finite `dt >= 0`; `NonFinite { TimeStep }` for NaN or an
/// infinity, `NegativeTimeStep` for a negative step.
pub(crate) fn check_dt<T: RealField + Copy>(dt: T) -> Result<(), EstimateError> {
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
    Ok(())
}

/// `Err(NonFinite { what })` unless every entry of `m` is finite.
pub(crate) fn finite<T: RealField + Copy, const R: usize, const C: usize>(
    m: &SMatrix<T, R, C>,
    what: Quantity,
) -> Result<(), EstimateError> {
    if all_finite(m) {
        Ok(())
    } else {
        Err(EstimateError::NonFinite { what })
    }
}

/// The checked inputs of a linearised measurement update at `x`.
pub(crate) struct Linearized<T: RealField + Copy, const N: usize, const M: usize> {
    /// Innovation `y = residual(z, h(x))`.
    pub y: SVector<T, M>,
    /// Jacobian `H` at `x`.
    pub h: SMatrix<T, M, N>,
    /// Noise `R` at `x`.
    pub r: SMatrix<T, M, M>,
}

/// `z` finite, then `y = residual(z, h(x))`, `H` and `R`, each checked
/// finite, in that order (the error names the first bad one).
pub(crate) fn linearize<T, Mm, const N: usize, const M: usize>(
    model: &Mm,
    x: &SVector<T, N>,
    z: &SVector<T, M>,
) -> Result<Linearized<T, N, M>, EstimateError>
where
    T: RealField + Copy,
    Mm: MeasurementModel<T, N, M> + ?Sized,
{
    finite(z, Quantity::Measurement)?;
    let y = model.residual(z, &model.predict(x));
    finite(&y, Quantity::PredictedMeasurement)?;
    let h = model.jacobian(x);
    finite(&h, Quantity::MeasurementJacobian)?;
    let r = model.noise(x);
    finite(&r, Quantity::MeasurementNoise)?;
    Ok(Linearized { y, h, r })
}

/// Check that `p` is finite, symmetric (to round-off, relative 1e-9) and
/// has a non-negative diagonal: the cheap necessary conditions for a
/// covariance, which every estimator applies to `P0` and to `set_covariance`.
pub(crate) fn validate_covariance<T: RealField + Copy, const N: usize>(
    p: &SMatrix<T, N, N>,
) -> Result<(), EstimateError> {
    finite(p, Quantity::Covariance)?;
    let tol = p.amax() * nalgebra::convert::<f64, T>(1e-9);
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

/// The [`UpdateReport`] of an innovation `y` with covariance `s` (lower
/// Cholesky factor `l`), gated with `gate` through `cache`: NIS and
/// log-likelihood from the factor, `accepted` from the cached threshold.
/// A non-finite NIS is an error (`NonFinite { UpdatedState }`).
pub(crate) fn gated_report<T: RealField + Copy, const M: usize>(
    cache: &mut GateCache,
    gate: Gate,
    y: SVector<T, M>,
    s: SMatrix<T, M, M>,
    l: &SMatrix<T, M, M>,
) -> Result<UpdateReport<T, M>, EstimateError> {
    let (nis, log_likelihood) = crate::diagnostics::innovation_stats(&y, l)?;
    if !nis.is_finite() {
        return Err(EstimateError::NonFinite {
            what: Quantity::UpdatedState,
        });
    }
    let threshold = cache.threshold(gate, M).map(nalgebra::convert::<f64, T>);
    Ok(UpdateReport {
        innovation: y,
        innovation_cov: s,
        nis,
        log_likelihood,
        accepted: threshold.is_none_or(|t| nis <= t),
        gate_threshold: threshold,
    })
}

/// A lower-triangular `L` with `L L^T = A` for a symmetric positive
/// *semi*-definite `A` (Cholesky–Banachiewicz with zero pivots allowed: a
/// pivot within round-off of zero gives a zero column), so that a singular
/// but valid covariance (a deterministic state, a noise-free axis of `Q`)
/// has a factor. A pivot below `-tol` means `A` is indefinite:
/// `NotPositiveDefinite { what }`.
pub(crate) fn psd_factor<T: RealField + Copy, const N: usize>(
    a: &SMatrix<T, N, N>,
    what: Quantity,
) -> Result<SMatrix<T, N, N>, EstimateError> {
    finite(a, what)?;
    let mut max_diag = T::zero();
    for i in 0..N {
        max_diag = max_diag.max(a[(i, i)].abs());
    }
    let tol = max_diag * T::default_epsilon() * nalgebra::convert::<f64, T>(4.0 * N as f64);
    let mut l = SMatrix::<T, N, N>::zeros();
    for j in 0..N {
        let mut d = a[(j, j)];
        for k in 0..j {
            d -= l[(j, k)] * l[(j, k)];
        }
        if d < -tol {
            return Err(EstimateError::NotPositiveDefinite { what });
        }
        if d <= tol {
            // A zero pivot: the rest of the column must vanish too.
            for i in (j + 1)..N {
                let mut v = a[(i, j)];
                for k in 0..j {
                    v -= l[(i, k)] * l[(j, k)];
                }
                let scale = (a[(i, i)].abs() * max_diag).sqrt();
                if v.abs() > tol.max(scale * nalgebra::convert::<f64, T>(1e-7)) {
                    return Err(EstimateError::NotPositiveDefinite { what });
                }
            }
            continue;
        }
        let ljj = d.sqrt();
        l[(j, j)] = ljj;
        for i in (j + 1)..N {
            let mut v = a[(i, j)];
            for k in 0..j {
                v -= l[(i, k)] * l[(j, k)];
            }
            l[(i, j)] = v / ljj;
        }
    }
    Ok(l)
}

/// `p` validated ([`validate_covariance`]; with `factorable`, also
/// positive semi-definite by [`psd_factor`]) and symmetrised: what every
/// estimator's `set_covariance` stores.
pub(crate) fn checked_covariance<T: RealField + Copy, const N: usize>(
    p: SMatrix<T, N, N>,
    factorable: bool,
) -> Result<SMatrix<T, N, N>, EstimateError> {
    validate_covariance(&p)?;
    if factorable {
        psd_factor(&p, Quantity::Covariance)?;
    }
    let mut p = p;
    crate::backend::symmetrize(&mut p);
    Ok(p)
}

/// The [`Estimator`](crate::Estimator) accessors of an estimator whose
/// fields are `x` (state), `p` (covariance) and `gate`: `state`,
/// `covariance`, `set_state` (finite), `gate`, `set_gate` (`read_only`:
/// all but `set_state`), and with
/// `set_covariance(factorable: bool)` also `set_covariance` storing
/// [`checked_covariance`] in `p`. Written once; each estimator adds its own
/// `predict` and `update_gated`.
macro_rules! estimator_accessors {
    (set_covariance(factorable: $factorable:expr)) => {
        $crate::common::estimator_accessors!();
        /// Replace the covariance: validated (and, for a filter that
        /// factors it, positive semi-definite), then symmetrised.
        fn set_covariance(&mut self, p: nalgebra::SMatrix<T, N, N>) -> Result<(), EstimateError> {
            self.p = crate::common::checked_covariance(p, $factorable)?;
            Ok(())
        }
    };
    () => {
        $crate::common::estimator_accessors!(read_only);
        fn set_state(&mut self, x: nalgebra::SVector<T, N>) -> Result<(), EstimateError> {
            crate::common::finite(&x, crate::error::Quantity::State)?;
            self.x = x;
            Ok(())
        }
    };
    (read_only) => {
        fn state(&self) -> &nalgebra::SVector<T, N> {
            &self.x
        }
        fn covariance(&self) -> &nalgebra::SMatrix<T, N, N> {
            &self.p
        }
        fn gate(&self) -> crate::diagnostics::Gate {
            self.gate
        }
        fn set_gate(&mut self, gate: crate::diagnostics::Gate) {
            self.gate = gate;
        }
    };
}
pub(crate) use estimator_accessors;
