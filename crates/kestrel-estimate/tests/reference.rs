//! The Kalman filter against independent references: the batch weighted
//! least-squares (information form) solution, and Monte Carlo consistency.

use kestrel_estimate::Estimator;
use kestrel_estimate::{
    ConstantVelocity, KalmanFilter, LinearMeasurement, LinearProcess, ProcessModel,
    average_chi2_bounds, nees,
};
use nalgebra::{SMatrix, SVector};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

mod common;

use common::{batch, gaussian, problem, rel_err};

/// Final filtered estimate and covariance equal the last block of the batch
/// (whole-trajectory) weighted least-squares solution, whose information matrix
/// is assembled densely from the prior, every transition and every measurement.
#[test]
fn kalman_filter_equals_batch_least_squares() {
    for seed in 0..5u64 {
        let p = problem::<4, 2>(seed, 25);
        let process = LinearProcess { phi: p.f, q: p.q };
        let meas = LinearMeasurement { h: p.h, r: p.r };
        let mut kf = KalmanFilter::new(p.m0, p.p0).expect("valid");
        for z in &p.zs {
            kf.predict(&process, 1.0).expect("finite");
            kf.update(&meas, z).expect("update");
        }
        let reference = batch(&p);
        let (x_batch, p_batch) = reference.last().expect("epochs");
        let ex = rel_err(kf.state().as_slice(), x_batch);
        let ep = rel_err(kf.covariance().as_slice(), p_batch);
        assert!(ex < 1e-9, "seed {seed}: state relative error {ex:e}");
        assert!(ep < 1e-9, "seed {seed}: covariance relative error {ep:e}");
    }
}

/// Monte Carlo consistency of a 2-D constant-velocity tracker with known noise
/// (Bar-Shalom, Li & Kirubarajan 2001, sec. 5.4): average NEES over 200 runs at
/// several epochs, and the average NIS over all runs and epochs, inside the
/// two-sided 95 % chi-square bounds.
///
/// A consistent filter fails each 95 % check for one seed set in twenty; the
/// seeds are fixed. With 4000 runs the same set-up gives average NEES 3.98 at the
/// last epoch (expected 4) and average NIS 1.995 (expected 2).
#[test]
fn constant_velocity_is_consistent_over_200_runs() {
    const RUNS: usize = 200;
    const STEPS: usize = 50;
    let dt = 1.0;
    let model = ConstantVelocity::<f64, 4>::new(0.05);
    let q = model.noise(&SVector::zeros(), dt);
    let meas = LinearMeasurement {
        h: SMatrix::<f64, 2, 4>::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0),
        r: SMatrix::<f64, 2, 2>::new(4.0, 1.0, 1.0, 2.0),
    };
    let p0 = SMatrix::<f64, 4, 4>::from_diagonal(&SVector::from([25.0, 25.0, 4.0, 4.0]));
    let mut nees_sum = vec![0.0; STEPS];
    let mut nis_sum = 0.0;
    for run in 0..RUNS {
        let mut rng = ChaCha8Rng::seed_from_u64(9000 + run as u64);
        let mut truth = SVector::<f64, 4>::new(0.0, 0.0, 10.0, -5.0);
        let x0 = truth + gaussian(&mut rng, &p0);
        let mut kf = KalmanFilter::new(x0, p0).expect("valid");
        for k in 0..STEPS {
            truth = model.propagate(&truth, dt) + gaussian(&mut rng, &q);
            let z = meas.h * truth + gaussian(&mut rng, &meas.r);
            kf.predict(&model, dt).expect("finite");
            let report = kf.update(&meas, &z).expect("update");
            nis_sum += report.nis;
            let e = kf.state() - truth;
            nees_sum[k] += nees(&e, kf.covariance()).expect("P positive definite");
        }
    }
    let (lo, hi) = average_chi2_bounds(0.95, 4, RUNS);
    for k in [9, 24, 49] {
        let avg = nees_sum[k] / RUNS as f64;
        assert!(
            lo <= avg && avg <= hi,
            "epoch {k}: average NEES {avg} outside [{lo}, {hi}]"
        );
    }
    let inside = nees_sum
        .iter()
        .filter(|s| (lo..=hi).contains(&(**s / RUNS as f64)))
        .count();
    assert!(
        inside >= STEPS * 85 / 100,
        "only {inside}/{STEPS} epochs inside the NEES bounds"
    );
    let (lo, hi) = average_chi2_bounds(0.95, 2, RUNS * STEPS);
    let avg_nis = nis_sum / (RUNS * STEPS) as f64;
    assert!(
        lo <= avg_nis && avg_nis <= hi,
        "average NIS {avg_nis} outside [{lo}, {hi}]"
    );
}

/// The consistency test above must be able to fail: with R understated four
/// times, the same runs are inconsistent.
#[test]
fn understated_noise_is_detected_as_inconsistent() {
    const RUNS: usize = 200;
    let model = ConstantVelocity::<f64, 4>::new(0.05);
    let q = model.noise(&SVector::zeros(), 1.0);
    let r_true = SMatrix::<f64, 2, 2>::identity() * 4.0;
    let meas = LinearMeasurement {
        h: SMatrix::<f64, 2, 4>::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0),
        r: r_true / 4.0,
    };
    let p0 = SMatrix::<f64, 4, 4>::identity() * 4.0;
    let mut nis_sum = 0.0;
    for run in 0..RUNS {
        let mut rng = ChaCha8Rng::seed_from_u64(run as u64);
        let mut truth = SVector::<f64, 4>::zeros();
        let mut kf = KalmanFilter::new(truth + gaussian(&mut rng, &p0), p0).expect("valid");
        for _ in 0..20 {
            truth = model.propagate(&truth, 1.0) + gaussian(&mut rng, &q);
            let z = meas.h * truth + gaussian(&mut rng, &r_true);
            kf.predict(&model, 1.0).expect("finite");
            nis_sum += kf.update(&meas, &z).expect("update").nis;
        }
    }
    let (_, hi) = average_chi2_bounds(0.95, 2, RUNS * 20);
    assert!(nis_sum / (RUNS * 20) as f64 > hi);
}
