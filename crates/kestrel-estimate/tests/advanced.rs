//! RTS smoothing, the unscented filter and the square-root filter against
//! their references.

mod common;

use common::{batch, gaussian, problem, rel_err};
use kestrel_estimate::Estimator;
use kestrel_estimate::{
    CovarianceForm, KalmanFilter, LinearMeasurement, LinearProcess, MeasurementModel, ProcessModel,
    RtsLog, SqrtKalmanFilter, UkfParams, UnscentedKalmanFilter, average_chi2_bounds, nees,
};
use nalgebra::{Matrix1, Matrix1x2, Matrix2, SMatrix, SVector, Vector1, Vector2};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// The RTS smoother equals the batch least-squares solution over the whole
/// interval, for every state and covariance, to 1e-9 relative.
#[test]
fn rts_equals_batch_least_squares() {
    for seed in 0..5u64 {
        let p = problem::<4, 2>(seed, 25);
        let process = LinearProcess { phi: p.f, q: p.q };
        let meas = LinearMeasurement { h: p.h, r: p.r };
        let mut kf = KalmanFilter::new(p.m0, p.p0).expect("valid");
        let mut log = RtsLog::new();
        for z in &p.zs {
            log.predict(&mut kf, &process, 1.0).expect("finite");
            kf.update(&meas, z).expect("update");
        }
        log.finish(*kf.state(), *kf.covariance());
        let smoothed = log.smooth().expect("smooth");
        let reference = batch(&p);
        assert_eq!(smoothed.len(), reference.len());
        for (k, ((x, pk), (xb, pb))) in smoothed.iter().zip(&reference).enumerate() {
            let ex = rel_err(x.as_slice(), xb);
            let ep = rel_err(pk.as_slice(), pb);
            assert!(
                ex < 1e-9 && ep < 1e-9,
                "seed {seed} epoch {k}: state {ex:e}, covariance {ep:e}"
            );
        }
    }
}

/// The UKF equals the KF on a linear model (1e-9).
#[test]
fn ukf_equals_kf_on_linear_models() {
    for (seed, params) in [
        (1u64, UkfParams::default()),
        (
            2,
            UkfParams {
                alpha: 0.5,
                beta: 2.0,
                kappa: 1.0,
            },
        ),
    ] {
        let p = problem::<4, 2>(seed, 20);
        let process = LinearProcess { phi: p.f, q: p.q };
        let meas = LinearMeasurement { h: p.h, r: p.r };
        let mut kf = KalmanFilter::new(p.m0, p.p0)
            .expect("valid")
            .with_covariance_form(CovarianceForm::Standard);
        let mut ukf = UnscentedKalmanFilter::new(p.m0, p.p0, params).expect("valid");
        for z in &p.zs {
            kf.predict(&process, 1.0).expect("finite");
            ukf.predict(&process, 1.0).expect("finite");
            let a = kf.update(&meas, z).expect("update");
            let b = ukf.update(&meas, z).expect("update");
            assert!((a.nis - b.nis).abs() < 1e-9 * a.nis.max(1.0));
        }
        assert!(rel_err(ukf.state().as_slice(), kf.state().as_slice()) < 1e-9);
        assert!(rel_err(ukf.covariance().as_slice(), kf.covariance().as_slice()) < 1e-9);
    }
}

/// The square-root filter equals the standard form (1e-10).
#[test]
fn sqrt_equals_standard_form() {
    for seed in 0..5u64 {
        let p = problem::<6, 3>(seed + 10, 30);
        let process = LinearProcess { phi: p.f, q: p.q };
        let meas = LinearMeasurement { h: p.h, r: p.r };
        let mut kf = KalmanFilter::new(p.m0, p.p0).expect("valid");
        let mut sf = SqrtKalmanFilter::new(p.m0, p.p0).expect("valid");
        for z in &p.zs {
            kf.predict(&process, 1.0).expect("finite");
            sf.predict(&process, 1.0).expect("finite");
            let a = kf.update(&meas, z).expect("update");
            let b = sf.update(&meas, z).expect("update");
            assert!((a.nis - b.nis).abs() < 1e-10 * a.nis.max(1.0));
        }
        let ex = rel_err(sf.state().as_slice(), kf.state().as_slice());
        let ep = rel_err(sf.covariance().as_slice(), kf.covariance().as_slice());
        assert!(ex < 1e-10 && ep < 1e-10, "seed {seed}: {ex:e} {ep:e}");
    }
}

fn min_eig2(p: &Matrix2<f32>) -> f32 {
    let (a, b, d) = (p[(0, 0)], p[(0, 1)], p[(1, 1)]);
    let tr = a + d;
    let det = a * d - b * b;
    tr / 2.0 - ((tr * tr / 4.0 - det).max(0.0)).sqrt()
}

/// A long f32 run with a nearly perfect position sensor on a random-walk
/// velocity: the standard form `(I - KH) P` loses positive definiteness, the
/// square-root form keeps its covariance positive definite by construction.
#[test]
fn sqrt_form_keeps_f32_covariance_positive_definite() {
    let process = LinearProcess {
        phi: Matrix2::new(1.0f32, 1.0, 0.0, 1.0),
        q: Matrix2::new(1e-6f32, 0.0, 0.0, 1e-6),
    };
    let meas = LinearMeasurement {
        h: Matrix1x2::new(1.0f32, 0.0),
        r: Matrix1::new(1e-10f32),
    };
    let p0 = Matrix2::new(1e6f32, 0.0, 0.0, 1e6);
    let mut std = KalmanFilter::new(Vector2::zeros(), p0)
        .expect("valid")
        .with_covariance_form(CovarianceForm::Standard);
    let mut sf = SqrtKalmanFilter::new(Vector2::zeros(), p0).expect("valid");
    let mut std_lost = None;
    for k in 0..2000 {
        let z = Vector1::new(k as f32 * 0.5);
        let _ = std.predict(&process, 1.0);
        sf.predict(&process, 1.0).expect("sqrt predict");
        match std.update(&meas, &z) {
            Ok(_) if min_eig2(std.covariance()) > 0.0 => {}
            _ => {
                std_lost.get_or_insert(k);
            }
        }
        sf.update(&meas, &z).expect("sqrt update");
        let s = sf.factor();
        // P = S S^T: positive definite while S is non-singular.
        assert!(
            (s[(0, 0)] * s[(1, 1)] - s[(0, 1)] * s[(1, 0)]).abs() > 0.0,
            "sqrt factor singular at {k}"
        );
    }
    assert!(
        std_lost.is_some(),
        "the standard form kept P positive definite: the test shows nothing"
    );
}

/// Pendulum [theta, omega] (midpoint step) observed through `l sin theta`.
struct Pendulum {
    w2: f64,
    q: f64,
}

impl Pendulum {
    fn f(&self, x: &Vector2<f64>) -> Vector2<f64> {
        Vector2::new(x[1], -self.w2 * x[0].sin())
    }
}

impl ProcessModel<f64, 2> for Pendulum {
    fn propagate(&self, x: &Vector2<f64>, dt: f64) -> Vector2<f64> {
        let mid = x + self.f(x) * (dt / 2.0);
        x + self.f(&mid) * dt
    }
    fn transition(&self, x: &Vector2<f64>, dt: f64) -> Matrix2<f64> {
        let df = |x: &Vector2<f64>| Matrix2::new(0.0, 1.0, -self.w2 * x[0].cos(), 0.0);
        let mid = x + self.f(x) * (dt / 2.0);
        Matrix2::identity() + df(&mid) * (Matrix2::identity() + df(x) * (dt / 2.0)) * dt
    }
    fn noise(&self, _x: &Vector2<f64>, dt: f64) -> Matrix2<f64> {
        Matrix2::new(dt.powi(3) / 3.0, dt.powi(2) / 2.0, dt.powi(2) / 2.0, dt) * self.q
    }
}

struct Bob;

impl MeasurementModel<f64, 2, 1> for Bob {
    fn predict(&self, x: &Vector2<f64>) -> Vector1<f64> {
        Vector1::new(x[0].sin())
    }
    fn jacobian(&self, x: &Vector2<f64>) -> Matrix1x2<f64> {
        Matrix1x2::new(x[0].cos(), 0.0)
    }
    fn noise(&self, _x: &Vector2<f64>) -> Matrix1<f64> {
        Matrix1::new(0.01)
    }
}

/// EKF and UKF are both consistent on the pendulum over 100 seeded runs:
/// the average NEES at three epochs inside the two-sided 95 % bounds. Their
/// RMS errors are printed for the comparison.
#[test]
fn ekf_and_ukf_are_consistent_on_the_pendulum() {
    const RUNS: usize = 100;
    let model = Pendulum { w2: 4.0, q: 0.01 };
    let dt = 0.05;
    let q = model.noise(&Vector2::zeros(), dt);
    let p0 = Matrix2::new(0.05, 0.0, 0.0, 0.05);
    let epochs = [49usize, 99, 199];
    let (mut ne, mut nu) = ([0.0; 3], [0.0; 3]);
    let (mut se, mut su) = (0.0, 0.0);
    for run in 0..RUNS {
        let mut rng = ChaCha8Rng::seed_from_u64(500 + run as u64);
        let mut truth = Vector2::new(0.8, 0.0);
        let x0 = truth + gaussian(&mut rng, &p0);
        let mut ekf = KalmanFilter::new(x0, p0).expect("valid");
        let mut ukf = UnscentedKalmanFilter::new(x0, p0, UkfParams::default()).expect("valid");
        for k in 0..200 {
            truth = model.propagate(&truth, dt) + gaussian(&mut rng, &q);
            let z = Bob.predict(&truth) + gaussian(&mut rng, &Matrix1::new(0.01));
            ekf.predict(&model, dt).expect("finite");
            ukf.predict(&model, dt).expect("finite");
            ekf.update(&Bob, &z).expect("update");
            ukf.update(&Bob, &z).expect("update");
            let (ee, eu) = (ekf.state() - truth, ukf.state() - truth);
            se += ee.norm_squared();
            su += eu.norm_squared();
            if let Some(i) = epochs.iter().position(|e| *e == k) {
                ne[i] += nees(&ee, ekf.covariance()).expect("PD");
                nu[i] += nees(&eu, ukf.covariance()).expect("PD");
            }
        }
    }
    let (lo, hi) = average_chi2_bounds(0.95, 2, RUNS);
    println!(
        "pendulum RMS state error: EKF {:.5}, UKF {:.5}; NEES EKF {:?}, UKF {:?}, bounds [{lo:.2}, {hi:.2}]",
        (se / (RUNS * 200) as f64).sqrt(),
        (su / (RUNS * 200) as f64).sqrt(),
        ne.map(|v| v / RUNS as f64),
        nu.map(|v| v / RUNS as f64)
    );
    for i in 0..3 {
        let (a, b) = (ne[i] / RUNS as f64, nu[i] / RUNS as f64);
        assert!(lo <= a && a <= hi, "EKF NEES {a} at epoch {}", epochs[i]);
        assert!(lo <= b && b <= hi, "UKF NEES {b} at epoch {}", epochs[i]);
    }
}

/// An unfinished log is an error, not a panic.
#[test]
fn smoothing_an_unfinished_log_is_an_error() {
    let log = RtsLog::<f64, 2>::new();
    assert!(log.smooth().is_err());
    let _ = SMatrix::<f64, 2, 2>::identity();
    let _ = SVector::<f64, 2>::zeros();
}

/// The error-state form with closed-loop resets, smoothed with the recorded
/// injections, equals the plain RTS smoother (and so the batch solution) on a
/// linear system: nominal `m` propagated by `F`, error `e = m - x`
/// ("computed minus true"), measurement `z - H m = -H e + v`.
#[test]
fn error_state_rts_with_resets_equals_plain_rts() {
    let p = problem::<4, 2>(3, 25);
    let process = LinearProcess { phi: p.f, q: p.q };
    let reference = batch(&p);
    let mut m = p.m0;
    let mut kf = KalmanFilter::new(SVector::<f64, 4>::zeros(), p.p0).expect("valid");
    let mut log = RtsLog::new();
    let mut nominals = vec![m];
    for z in &p.zs {
        log.predict(&mut kf, &process, 1.0).expect("finite");
        m = p.f * m;
        let meas = LinearMeasurement { h: -p.h, r: p.r };
        kf.update(&meas, &(z - p.h * m)).expect("update");
        let dx = *kf.state();
        m -= dx; // inject: corrections subtract
        kf.set_state(SVector::zeros()).expect("reset");
        log.record_injection(&dx);
        nominals.push(m);
    }
    log.finish(*kf.state(), *kf.covariance());
    let smoothed = log.smooth().expect("smooth");
    for (k, ((s, ps), (xb, pb))) in smoothed.iter().zip(&reference).enumerate() {
        let x = nominals[k] - s;
        assert!(
            rel_err(x.as_slice(), xb) < 1e-9,
            "epoch {k}: {:e}",
            rel_err(x.as_slice(), xb)
        );
        assert!(rel_err(ps.as_slice(), pb) < 1e-9, "epoch {k} covariance");
    }
}
