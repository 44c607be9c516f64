//! A custom estimator built from components, end to end through the facade:
//! a user process model (a damped oscillator, propagated exactly), a user
//! nonlinear measurement (the distance to the mass from a point off its
//! line), generic code over `Estimator` running the EKF and the UKF, the
//! Monte Carlo NEES test, and RTS smoothing of a run.

use kestrel::estimate::consistency::{Trajectory, nees_monte_carlo};
use kestrel::estimate::nalgebra::{Matrix1, Matrix1x2, Matrix2, Vector1, Vector2};
use kestrel::estimate::{
    CrossCovariance, EstimateError, KalmanFilter, MeasurementModel, ProcessModel, RtsLog,
    UkfParams, UnscentedKalmanFilter, check_measurement_jacobian,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

const DT: f64 = 0.1;

/// `x'' = -w^2 x - 2 zeta w x' + a`, `a` white with density `q`; the
/// transition is the exact matrix exponential over `dt`, computed by a
/// 12-term series (plenty at `w dt = 0.2`), the noise to first order.
struct Oscillator {
    w: f64,
    zeta: f64,
    q: f64,
}

impl ProcessModel<f64, 2> for Oscillator {
    fn transition(&self, _x: &Vector2<f64>, dt: f64) -> Matrix2<f64> {
        let a = Matrix2::new(0.0, 1.0, -self.w * self.w, -2.0 * self.zeta * self.w) * dt;
        let mut term = Matrix2::identity();
        let mut sum = Matrix2::identity();
        for k in 1..12 {
            term = term * a / k as f64;
            sum += term;
        }
        sum
    }
    fn noise(&self, _x: &Vector2<f64>, dt: f64) -> Matrix2<f64> {
        Matrix2::new(dt.powi(3) / 3.0, dt.powi(2) / 2.0, dt.powi(2) / 2.0, dt) * self.q
    }
}

/// The distance from `(0, d)` to the mass at `(x, 0)`.
struct Range {
    d: f64,
    sigma: f64,
}

impl MeasurementModel<f64, 2, 1> for Range {
    fn predict(&self, x: &Vector2<f64>) -> Vector1<f64> {
        Vector1::new(x[0].hypot(self.d))
    }
    fn jacobian(&self, x: &Vector2<f64>) -> Matrix1x2<f64> {
        Matrix1x2::new(x[0] / x[0].hypot(self.d), 0.0)
    }
    fn noise(&self, _x: &Vector2<f64>) -> Matrix1<f64> {
        Matrix1::new(self.sigma * self.sigma)
    }
}

fn system() -> (Oscillator, Range) {
    (
        Oscillator {
            w: 2.0,
            zeta: 0.05,
            q: 0.05,
        },
        Range {
            d: 0.5,
            sigma: 0.05,
        },
    )
}

fn x0() -> Vector2<f64> {
    Vector2::new(1.0, 0.0)
}

fn p0() -> Matrix2<f64> {
    Matrix2::from_diagonal(&Vector2::new(0.01, 0.01))
}

fn simulate(runs: usize, steps: usize, seed: u64) -> Vec<Trajectory<f64, 2, 1>> {
    let (osc, range) = system();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let q = osc.noise(&x0(), DT).cholesky().expect("Q > 0").l();
    let p = p0().cholesky().expect("P0 > 0").l();
    (0..runs)
        .map(|_| {
            let mut n = || -> f64 { rng.sample(StandardNormal) };
            let mut x = x0() + p * Vector2::new(n(), n());
            let mut truth = vec![x];
            let mut measurements = Vec::new();
            for _ in 0..steps {
                x = osc.propagate(&x, DT) + q * Vector2::new(n(), n());
                truth.push(x);
                measurements.push(range.predict(&x) + Vector1::new(range.sigma * n()));
            }
            Trajectory {
                truth,
                measurements,
            }
        })
        .collect()
}

/// Generic over the estimator: filter one run, smooth it, return the RMS
/// position error filtered and smoothed.
fn filter_and_smooth<E: CrossCovariance<f64, 2>>(
    mut e: E,
    run: &Trajectory<f64, 2, 1>,
) -> Result<(f64, f64), EstimateError> {
    let (osc, range) = system();
    let mut log = RtsLog::new();
    let mut se_f = 0.0;
    for (k, z) in run.measurements.iter().enumerate() {
        log.predict(&mut e, &osc, DT)?;
        e.update(&range, z)?;
        se_f += (e.state()[0] - run.truth[k + 1][0]).powi(2);
    }
    log.finish(*e.state(), *e.covariance());
    let smoothed = log.smooth()?;
    let se_s: f64 = smoothed
        .iter()
        .zip(&run.truth)
        .skip(1)
        .map(|((x, _), t)| (x[0] - t[0]).powi(2))
        .sum();
    let n = run.measurements.len() as f64;
    Ok(((se_f / n).sqrt(), (se_s / n).sqrt()))
}

#[test]
fn user_models_run_in_every_filter_consistently_and_smooth() {
    let (osc, range) = system();
    // The user's Jacobian agrees with finite differences.
    let report = check_measurement_jacobian(&range, &Vector2::new(0.3, 1.0), 1e-6);
    assert!(report.passes(1e-6), "{report:?}");

    let runs = simulate(40, 150, 99);
    let ekf =
        nees_monte_carlo(&runs, || KalmanFilter::new(x0(), p0()), &osc, &range, DT).expect("EKF");
    let ukf = nees_monte_carlo(
        &runs,
        || UnscentedKalmanFilter::new(x0(), p0(), UkfParams::default()),
        &osc,
        &range,
        DT,
    )
    .expect("UKF");
    for (name, s) in [("EKF", &ekf), ("UKF", &ukf)] {
        assert!(
            s.fraction_inside > 0.8 && (s.mean - 2.0).abs() < 0.5,
            "{name}: {:.0} % inside {:?}, mean NEES {:.2}",
            100.0 * s.fraction_inside,
            s.bounds,
            s.mean
        );
        // A tenth of the unit amplitude, although the range says little
        // about the position near x = 0 (dr/dx = x / r).
        assert!(s.rms[0] < 0.1, "{name}: RMS position {:.4}", s.rms[0]);
    }
    let (f, s) = filter_and_smooth(KalmanFilter::new(x0(), p0()).expect("valid"), &runs[0])
        .expect("EKF run");
    assert!(s < 0.85 * f, "EKF: smoothed {s:.4} vs filtered {f:.4}");
    let (fu, su) = filter_and_smooth(
        UnscentedKalmanFilter::new(x0(), p0(), UkfParams::default()).expect("valid"),
        &runs[0],
    )
    .expect("UKF run");
    assert!(su < 0.85 * fu, "UKF: smoothed {su:.4} vs filtered {fu:.4}");
}
