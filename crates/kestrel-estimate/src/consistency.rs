//! Monte Carlo consistency of any [`Estimator`]: the NEES test of
//! Bar-Shalom, Li & Kirubarajan (2001), sec. 5.4.2, written once.
//!
//! The caller simulates (this crate has no random numbers): each
//! [`Trajectory`] is a true state sequence and the measurements taken along
//! it. [`nees_monte_carlo`] runs a fresh estimator over every trajectory,
//! forms `NEES = e^T P^-1 e` (`e` = estimate - truth) at every step after
//! each update, averages it over the runs, and compares each step's average
//! with the two-sided 95 % interval of an average of `runs` chi-square
//! variables with `N` degrees of freedom ([`average_chi2_bounds`]). A
//! consistent estimator keeps about 95 % of the steps inside.
//!
//! Also returned: the RMS of every state component over all runs and steps.

use alloc::vec::Vec;

use nalgebra::{RealField, SVector};

use crate::diagnostics::{average_chi2_bounds, nees};
use crate::error::EstimateError;
use crate::estimator::Estimator;
use crate::model::{MeasurementModel, ProcessModel};

/// One simulated run: `truth[0]` is the initial state, `truth[k]` the state
/// after `k` predictions of `dt`, and `measurements[k - 1]` the measurement
/// taken at `truth[k]` (so `measurements.len() == truth.len() - 1`).
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory<T: RealField + Copy, const N: usize, const M: usize> {
    /// True states.
    pub truth: Vec<SVector<T, N>>,
    /// Measurements, one per step after the first state.
    pub measurements: Vec<SVector<T, M>>,
}

/// What [`nees_monte_carlo`] measured.
#[derive(Debug, Clone, PartialEq)]
pub struct NeesSummary<const N: usize> {
    /// Number of runs.
    pub runs: usize,
    /// Average NEES over the runs, per step (after each update).
    pub per_step: Vec<f64>,
    /// The 95 % interval a step's average must lie in.
    pub bounds: (f64, f64),
    /// Share of the steps whose average lies inside `bounds`.
    pub fraction_inside: f64,
    /// NEES averaged over all runs and steps (`N` for a consistent filter).
    pub mean: f64,
    /// RMS estimation error of each state component over all runs and steps.
    pub rms: [f64; N],
}

/// Run `make()`'s estimator over every trajectory with `process` (over
/// `dt`) and `sensor`, and measure NEES consistency and RMS error.
///
/// Every update uses the estimator's own gate. Fails on the first error of
/// any estimator, on trajectories of inconsistent lengths, or when a
/// covariance has no Cholesky factor (NEES undefined).
pub fn nees_monte_carlo<T, E, F, P, Z, const N: usize, const M: usize>(
    trajectories: &[Trajectory<T, N, M>],
    mut make: F,
    process: &P,
    sensor: &Z,
    dt: T,
) -> Result<NeesSummary<N>, EstimateError>
where
    T: RealField + Copy,
    E: Estimator<T, N>,
    F: FnMut() -> Result<E, EstimateError>,
    P: ProcessModel<T, N> + ?Sized,
    Z: MeasurementModel<T, N, M> + ?Sized,
{
    let runs = trajectories.len();
    let steps = trajectories.first().map_or(0, |t| t.measurements.len());
    if runs == 0 || steps == 0 {
        return Err(EstimateError::DimensionMismatch {
            what: "Monte Carlo runs x steps (at least one each)",
            expected: 1,
            got: 0,
        });
    }
    let mut sum = alloc::vec![0.0f64; steps];
    let mut sq = [0.0f64; N];
    for t in trajectories {
        if t.measurements.len() != steps || t.truth.len() != steps + 1 {
            return Err(EstimateError::DimensionMismatch {
                what: "trajectory length (truth = measurements + 1, equal over runs)",
                expected: steps + 1,
                got: t.truth.len(),
            });
        }
        let mut est = make()?;
        for (k, z) in t.measurements.iter().enumerate() {
            est.predict(process, dt)?;
            est.update(sensor, z)?;
            let e = est.state() - t.truth[k + 1];
            let v = nees(&e, est.covariance()).ok_or(EstimateError::NotPositiveDefinite {
                what: crate::error::Quantity::Covariance,
            })?;
            sum[k] += nalgebra::try_convert::<T, f64>(v).unwrap_or(f64::NAN);
            for (s, ei) in sq.iter_mut().zip(e.iter()) {
                let ei = nalgebra::try_convert::<T, f64>(*ei).unwrap_or(f64::NAN);
                *s += ei * ei;
            }
        }
    }
    let per_step: Vec<f64> = sum.iter().map(|s| s / runs as f64).collect();
    let bounds = average_chi2_bounds(0.95, N, runs);
    let inside = per_step
        .iter()
        .filter(|v| **v >= bounds.0 && **v <= bounds.1)
        .count();
    let count = (runs * steps) as f64;
    Ok(NeesSummary {
        runs,
        mean: per_step.iter().sum::<f64>() / steps as f64,
        fraction_inside: inside as f64 / steps as f64,
        per_step,
        bounds,
        rms: sq.map(|s| num_traits::Float::sqrt(s / count)),
    })
}
