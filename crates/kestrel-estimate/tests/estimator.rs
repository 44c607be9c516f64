//! The `Estimator` conformance harness: every estimator (KF, error-state,
//! UKF, square-root, IMM) goes through the same checks, the same Monte Carlo
//! NEES test, and the pairs that must agree (UKF and square-root vs KF on a
//! linear model, their RTS smoothers, an IMM of identical modes vs its mode).

use kestrel_estimate::consistency::{Trajectory, nees_monte_carlo};
use kestrel_estimate::nalgebra::{Matrix2, Matrix2x4, Matrix4, Vector2, Vector4};
use kestrel_estimate::{
    ConstantVelocity, CrossCovariance, ErrorStateFilter, EstimateError, Estimator, Gate, GateCache,
    Imm, KalmanFilter, LinearMeasurement, LinearProcess, ProcessModel, Quantity, RtsLog,
    SqrtKalmanFilter, UkfParams, UnscentedKalmanFilter, chi2_quantile,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

const DT: f64 = 1.0;
const Q_PSD: f64 = 0.1;
const R_POS: f64 = 4.0;

fn cv() -> ConstantVelocity<f64, 4> {
    ConstantVelocity::new(Q_PSD)
}

fn gps() -> LinearMeasurement<f64, 4, 2> {
    let mut h = Matrix2x4::zeros();
    h[(0, 0)] = 1.0;
    h[(1, 1)] = 1.0;
    LinearMeasurement {
        h,
        r: Matrix2::identity() * R_POS,
    }
}

fn x0() -> Vector4<f64> {
    Vector4::new(0.0, 0.0, 10.0, 5.0)
}

fn p0() -> Matrix4<f64> {
    Matrix4::from_diagonal(&Vector4::new(25.0, 25.0, 4.0, 4.0))
}

/// A linear-model UKF that equals the KF (alpha = 1, beta = 0, kappa = 0).
fn ukf_linear() -> UnscentedKalmanFilter<f64, 4> {
    let params = UkfParams {
        alpha: 1.0,
        beta: 0.0,
        kappa: 0.0,
    };
    UnscentedKalmanFilter::new(x0(), p0(), params).expect("valid")
}

fn imm_same() -> Imm<f64, 4, KalmanFilter<f64, 4>, 2> {
    let kf = KalmanFilter::new(x0(), p0()).expect("valid");
    Imm::new([kf.clone(), kf], [0.5, 0.5], [[0.9, 0.1], [0.1, 0.9]]).expect("valid")
}

fn standard_normal<const D: usize>(
    rng: &mut ChaCha8Rng,
) -> kestrel_estimate::nalgebra::SVector<f64, D> {
    kestrel_estimate::nalgebra::SVector::from_fn(|_, _| rng.sample(StandardNormal))
}

/// `runs` trajectories of the CV truth with GPS measurements, seeded.
fn simulate(runs: usize, steps: usize, seed: u64) -> Vec<Trajectory<f64, 4, 2>> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let q_chol = cv().noise(&x0(), DT).cholesky().expect("Q > 0").l();
    let p_chol = p0().cholesky().expect("P0 > 0").l();
    let model = cv();
    (0..runs)
        .map(|_| {
            let mut x = x0() + p_chol * standard_normal::<4>(&mut rng);
            let mut truth = vec![x];
            let mut measurements = Vec::new();
            for _ in 0..steps {
                x = model.propagate(&x, DT) + q_chol * standard_normal::<4>(&mut rng);
                truth.push(x);
                measurements.push(
                    x.fixed_rows::<2>(0).into_owned()
                        + standard_normal::<2>(&mut rng) * R_POS.sqrt(),
                );
            }
            Trajectory {
                truth,
                measurements,
            }
        })
        .collect()
}

/// The checks every estimator must pass, with the same errors.
fn conformance<E: Estimator<f64, 4> + Clone + std::fmt::Debug>(mut e: E, name: &str) {
    let model = cv();
    let sensor = gps();
    e.predict(&model, DT).expect("a normal predict");
    let (x, p) = (*e.state(), *e.covariance());
    let unchanged = |e: &E, what: &str| {
        assert_eq!(*e.state(), x, "{name}: x changed by {what}");
        assert_eq!(*e.covariance(), p, "{name}: P changed by {what}");
    };
    assert_eq!(
        e.predict(&model, f64::NAN),
        Err(EstimateError::NonFinite {
            what: Quantity::TimeStep
        }),
        "{name}"
    );
    assert_eq!(
        e.predict(&model, -1.0),
        Err(EstimateError::NegativeTimeStep { dt: -1.0 }),
        "{name}"
    );
    unchanged(&e, "a bad dt");
    assert_eq!(
        e.update(&sensor, &Vector2::new(f64::NAN, 0.0)).map(|_| ()),
        Err(EstimateError::NonFinite {
            what: Quantity::Measurement
        }),
        "{name}"
    );
    unchanged(&e, "a NaN measurement");
    let mut bad = p;
    bad[(0, 0)] = f64::NAN;
    assert_eq!(
        e.set_covariance(bad),
        Err(EstimateError::NonFinite {
            what: Quantity::Covariance
        }),
        "{name}"
    );
    let mut indefinite = p;
    indefinite[(0, 0)] = -1.0;
    assert_eq!(
        e.set_covariance(indefinite),
        Err(EstimateError::NotPositiveDefinite {
            what: Quantity::Covariance
        }),
        "{name}"
    );
    unchanged(&e, "a bad covariance");
    // An outlier far outside the 0.999 gate: rejected, nothing changes.
    let outlier = x.fixed_rows::<2>(0).into_owned() + Vector2::new(1e3, -1e3);
    let report = e
        .update_gated(&sensor, &outlier, Gate::Probability(0.999))
        .expect("a finite outlier is not an error");
    assert!(
        !report.accepted,
        "{name}: outlier accepted, NIS {}",
        report.nis
    );
    let threshold = report.gate_threshold.expect("gated");
    assert!(
        (threshold - chi2_quantile(0.999, 2.0)).abs() < 1e-9,
        "{name}"
    );
    unchanged(&e, "a gated outlier");
    // The estimator's own gate is the one `update` applies.
    e.set_gate(Gate::Nis(1e-12));
    assert_eq!(e.gate(), Gate::Nis(1e-12), "{name}");
    let r = e.update(
        &sensor,
        &(outlier * 0.0 + x.fixed_rows::<2>(0) + Vector2::new(1.0, 1.0)),
    );
    assert!(!r.expect("finite").accepted, "{name}: own gate not applied");
    e.set_gate(Gate::Off);
    let r = e
        .update(&sensor, &(x.fixed_rows::<2>(0) + Vector2::new(1.0, 1.0)))
        .expect("a normal update");
    assert!(
        r.accepted && r.nis.is_finite() && r.log_likelihood.is_finite(),
        "{name}"
    );
    assert!(
        e.covariance()[(0, 0)] < p[(0, 0)],
        "{name}: the update did not reduce P"
    );
}

#[test]
fn every_estimator_passes_the_same_conformance_checks() {
    conformance(KalmanFilter::new(x0(), p0()).expect("valid"), "KF");
    let mut es = ErrorStateFilter::new(p0()).expect("valid");
    es.set_state(x0()).expect("finite");
    conformance(es, "error-state");
    conformance(
        UnscentedKalmanFilter::new(x0(), p0(), UkfParams::default()).expect("valid"),
        "UKF",
    );
    conformance(
        SqrtKalmanFilter::new(x0(), p0()).expect("valid"),
        "square-root",
    );
    conformance(imm_same(), "IMM");
}

#[test]
fn constructors_reject_the_same_bad_initial_covariances_with_the_same_errors() {
    let mut nan = p0();
    nan[(1, 2)] = f64::NAN;
    let mut indefinite = p0();
    indefinite[(0, 1)] = 100.0; // symmetric, but |P01| > sqrt(P00 P11)
    indefinite[(1, 0)] = 100.0;
    let nan_err = Err(EstimateError::NonFinite {
        what: Quantity::Covariance,
    });
    let npd = Err(EstimateError::NotPositiveDefinite {
        what: Quantity::Covariance,
    });
    let p = UkfParams::default();
    assert_eq!(KalmanFilter::new(x0(), nan).map(|_| ()), nan_err);
    assert_eq!(
        UnscentedKalmanFilter::new(x0(), nan, p).map(|_| ()),
        nan_err
    );
    assert_eq!(SqrtKalmanFilter::new(x0(), nan).map(|_| ()), nan_err);
    // The KF takes P0 as given (the cheap necessary checks); the filters
    // that factor P0 refuse an indefinite one.
    assert_eq!(
        UnscentedKalmanFilter::new(x0(), indefinite, p).map(|_| ()),
        npd
    );
    assert_eq!(SqrtKalmanFilter::new(x0(), indefinite).map(|_| ()), npd);
}

#[test]
fn square_root_filter_accepts_a_singular_process_noise_like_the_kf() {
    // Noise on the velocities only: Q singular (positive semi-definite).
    let mut q = Matrix4::zeros();
    q[(2, 2)] = 0.1;
    q[(3, 3)] = 0.1;
    let model = LinearProcess {
        phi: cv().transition(&x0(), DT),
        q,
    };
    let mut kf = KalmanFilter::new(x0(), p0()).expect("valid");
    let mut sq = SqrtKalmanFilter::new(x0(), p0()).expect("valid");
    for k in 0..10 {
        kf.predict(&model, DT).expect("KF");
        sq.predict(&model, DT).expect("a singular Q is a valid Q");
        let z = Vector2::new(10.0 * k as f64, 5.0 * k as f64);
        kf.update(&gps(), &z).expect("KF");
        sq.update(&gps(), &z).expect("sqrt");
    }
    assert!((kf.state() - sq.state()).amax() < 1e-9);
    assert!((kf.covariance() - sq.covariance()).amax() < 1e-9);
}

#[test]
fn ukf_and_square_root_equal_the_kf_on_a_linear_model_report_for_report() {
    let mut kf = KalmanFilter::new(x0(), p0()).expect("valid");
    let mut ukf = ukf_linear();
    let mut sq = SqrtKalmanFilter::new(x0(), p0()).expect("valid");
    let run = &simulate(1, 30, 7)[0];
    for z in &run.measurements {
        kf.predict(&cv(), DT).expect("KF");
        ukf.predict(&cv(), DT).expect("UKF");
        sq.predict(&cv(), DT).expect("sqrt");
        let (a, b, c) = (
            kf.update(&gps(), z).expect("KF"),
            ukf.update(&gps(), z).expect("UKF"),
            sq.update(&gps(), z).expect("sqrt"),
        );
        assert!((a.nis - b.nis).abs() < 1e-9 && (a.nis - c.nis).abs() < 1e-9);
        assert!((a.log_likelihood - b.log_likelihood).abs() < 1e-9);
        assert!((a.log_likelihood - c.log_likelihood).abs() < 1e-9);
    }
    assert!((kf.state() - ukf.state()).amax() < 1e-8);
    assert!((kf.covariance() - ukf.covariance()).amax() < 1e-8);
    assert!((kf.state() - sq.state()).amax() < 1e-8);
    assert!((kf.covariance() - sq.covariance()).amax() < 1e-8);
}

/// Forward pass with a log, then the smoothed states.
fn smoothed<E: CrossCovariance<f64, 4>>(
    mut e: E,
    run: &Trajectory<f64, 4, 2>,
) -> Vec<Vector4<f64>> {
    let mut log = RtsLog::new();
    for z in &run.measurements {
        log.predict(&mut e, &cv(), DT).expect("predict");
        e.update(&gps(), z).expect("update");
    }
    log.finish(*e.state(), *e.covariance());
    log.smooth()
        .expect("smooth")
        .into_iter()
        .map(|(x, _)| x)
        .collect()
}

#[test]
fn rts_smoothing_runs_over_every_filter_and_agrees_on_a_linear_model() {
    let run = &simulate(1, 40, 11)[0];
    let kf = smoothed(KalmanFilter::new(x0(), p0()).expect("valid"), run);
    let ukf = smoothed(ukf_linear(), run);
    let sq = smoothed(SqrtKalmanFilter::new(x0(), p0()).expect("valid"), run);
    let mut es = ErrorStateFilter::new(p0()).expect("valid");
    es.set_state(x0()).expect("finite");
    let es = smoothed(es, run);
    for k in 0..kf.len() {
        assert!((kf[k] - ukf[k]).amax() < 1e-7, "UKF RTS differs at {k}");
        assert!((kf[k] - sq[k]).amax() < 1e-7, "sqrt RTS differs at {k}");
        assert_eq!(kf[k], es[k], "error-state RTS differs at {k}");
    }
    // The smoother beats the filter on the position (a check that it smooths).
    let err = |xs: &[Vector4<f64>]| -> f64 {
        xs.iter()
            .zip(&run.truth)
            .map(|(x, t)| (x - t).fixed_rows::<2>(0).norm_squared())
            .sum::<f64>()
    };
    let mut kf_f = KalmanFilter::new(x0(), p0()).expect("valid");
    let mut filtered = vec![x0()];
    for z in &run.measurements {
        kf_f.predict(&cv(), DT).expect("predict");
        kf_f.update(&gps(), z).expect("update");
        filtered.push(*kf_f.state());
    }
    assert!(
        err(&kf) < 0.8 * err(&filtered),
        "{} vs {}",
        err(&kf),
        err(&filtered)
    );
}

#[test]
fn an_imm_of_identical_modes_is_its_mode() {
    let mut kf = KalmanFilter::new(x0(), p0()).expect("valid");
    let mut imm = imm_same();
    for z in &simulate(1, 25, 3)[0].measurements {
        kf.predict(&cv(), DT).expect("KF");
        imm.predict(&cv(), DT).expect("IMM");
        let a = kf.update(&gps(), z).expect("KF");
        let b = imm.update(&gps(), z).expect("IMM");
        assert!((a.log_likelihood - b.log_likelihood).abs() < 1e-9);
    }
    assert!((kf.state() - imm.state()).amax() < 1e-9);
    assert!((kf.covariance() - imm.covariance()).amax() < 1e-9);
    let mu = imm.mode_probabilities();
    assert!((mu[0] - 0.5).abs() < 1e-12 && (mu[1] - 0.5).abs() < 1e-12);
    // Setting the state sets every mode's, so the next mixing keeps it.
    imm.set_state(x0()).expect("finite");
    assert!(imm.modes().iter().all(|m| *m.state() == x0()));
    imm.predict(&cv(), DT).expect("IMM");
    kf.set_state(x0()).expect("finite");
    kf.predict(&cv(), DT).expect("KF");
    assert!((kf.state() - imm.state()).amax() < 1e-9);
}

#[test]
fn imm_rejects_invalid_probabilities() {
    let kf = KalmanFilter::new(x0(), p0()).expect("valid");
    let bad_row = Imm::new(
        [kf.clone(), kf.clone()],
        [0.5, 0.5],
        [[0.9, 0.2], [0.1, 0.9]],
    );
    assert!(matches!(
        bad_row,
        Err(EstimateError::InvalidParameter { .. })
    ));
    let bad_mu = Imm::new([kf.clone(), kf], [0.5, f64::NAN], [[0.9, 0.1], [0.1, 0.9]]);
    assert!(matches!(
        bad_mu,
        Err(EstimateError::InvalidParameter { .. })
    ));
}

#[test]
fn one_monte_carlo_function_finds_every_estimator_consistent() {
    // 50 runs x 60 steps; per-step average NEES against the 95 % bounds.
    let runs = simulate(50, 60, 2026);
    let check = |name: &str, s: kestrel_estimate::consistency::NeesSummary<4>| {
        println!(
            "{name}: mean NEES {:.3}, {:.0} % of steps inside {:.2?}, RMS x {:.3} m",
            s.mean,
            100.0 * s.fraction_inside,
            s.bounds,
            s.rms[0]
        );
        assert!(
            s.fraction_inside >= 0.85,
            "{name}: only {:.0} % of the steps inside {:?}, mean NEES {:.2}",
            100.0 * s.fraction_inside,
            s.bounds,
            s.mean
        );
        assert!(
            (s.mean - 4.0).abs() < 0.6,
            "{name}: mean NEES {:.2}",
            s.mean
        );
        s
    };
    let kf = check(
        "KF",
        nees_monte_carlo(&runs, || KalmanFilter::new(x0(), p0()), &cv(), &gps(), DT).expect("KF"),
    );
    let ukf = check(
        "UKF",
        nees_monte_carlo(
            &runs,
            || UnscentedKalmanFilter::new(x0(), p0(), UkfParams::default()),
            &cv(),
            &gps(),
            DT,
        )
        .expect("UKF"),
    );
    let sq = check(
        "square-root",
        nees_monte_carlo(
            &runs,
            || SqrtKalmanFilter::new(x0(), p0()),
            &cv(),
            &gps(),
            DT,
        )
        .expect("sqrt"),
    );
    let imm = check(
        "IMM",
        nees_monte_carlo(&runs, || Ok(imm_same()), &cv(), &gps(), DT).expect("IMM"),
    );
    // The same model, the same data: the same errors (the test can fail
    // if one filter is off).
    for s in [&ukf, &sq, &imm] {
        assert!((s.mean - kf.mean).abs() < 1e-6 && (s.rms[0] - kf.rms[0]).abs() < 1e-6);
    }
    // A filter that believes its sensor 10x better is caught.
    let overconfident = LinearMeasurement {
        r: Matrix2::identity() * R_POS / 100.0,
        ..gps()
    };
    let bad = nees_monte_carlo(
        &runs,
        || KalmanFilter::new(x0(), p0()),
        &cv(),
        &overconfident,
        DT,
    )
    .expect("runs");
    assert!(bad.fraction_inside < 0.2 && bad.mean > 8.0, "{bad:?}");
}

#[test]
fn gate_cache_gives_the_uncached_thresholds() {
    let mut cache = GateCache::default();
    for p in [0.9, 0.99, 0.999] {
        for m in [1, 2, 3, 6, 15, 20] {
            let g = Gate::Probability(p);
            assert_eq!(cache.threshold(g, m), g.threshold(m));
            assert_eq!(cache.threshold(g, m), g.threshold(m), "second call");
        }
    }
    assert_eq!(cache.threshold(Gate::Nis(3.0), 2), Some(3.0));
}
