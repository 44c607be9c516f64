//! Behaviour of the filters, diagnostics and the Jacobian checker.

use kestrel_estimate::Estimator;
use kestrel_estimate::{
    ConstantVelocity, ErrorInjection, ErrorStateFilter, EstimateError, Gate, KalmanFilter,
    LinearMeasurement, MeasurementModel, ProcessModel, check_measurement_jacobian,
    check_process_jacobian, chi2_cdf, chi2_quantile,
};
use nalgebra::{Matrix1, Matrix2, Matrix3, SMatrix, SVector, Vector1, Vector2, Vector3};

/// Values from `scipy.stats.chi2.ppf(p, k)` (scipy 1.17.1).
#[test]
fn chi2_quantiles_match_scipy() {
    let cases = [
        (0.025, 1.0, 0.0009820691171752555),
        (0.975, 1.0, 5.023886187314888),
        (0.5, 2.0, 1.386294361119891),
        (0.95, 6.0, 12.591587243743977),
        (0.999, 3.0, 16.26623619623813),
        (0.025, 400.0, 346.48176536291464),
        (0.975, 400.0, 457.305481966065),
        (0.01, 0.5, 1.349939585911692e-08),
        (0.99, 1000.0, 1106.9689943522174),
    ];
    for (p, k, want) in cases {
        let got = chi2_quantile(p, k);
        assert!(
            (got - want).abs() <= 1e-9 * want,
            "chi2.ppf({p}, {k}) = {got}, scipy {want}"
        );
        assert!((chi2_cdf(got, k) - p).abs() < 1e-12);
    }
    assert!(chi2_quantile(1.5, 3.0).is_nan());
}

/// Pendulum state [theta, omega], Euler-integrated.
struct Pendulum {
    g_over_l: f64,
}

impl ProcessModel<f64, 2> for Pendulum {
    fn propagate(&self, x: &Vector2<f64>, dt: f64) -> Vector2<f64> {
        Vector2::new(x[0] + x[1] * dt, x[1] - self.g_over_l * x[0].sin() * dt)
    }
    fn transition(&self, x: &Vector2<f64>, dt: f64) -> Matrix2<f64> {
        Matrix2::new(1.0, dt, -self.g_over_l * x[0].cos() * dt, 1.0)
    }
    fn noise(&self, _x: &Vector2<f64>, dt: f64) -> Matrix2<f64> {
        Matrix2::new(0.0, 0.0, 0.0, 1e-4 * dt)
    }
}

/// A deliberately wrong Jacobian in entry (1, 0).
struct WrongPendulum(Pendulum);

impl ProcessModel<f64, 2> for WrongPendulum {
    fn propagate(&self, x: &Vector2<f64>, dt: f64) -> Vector2<f64> {
        self.0.propagate(x, dt)
    }
    fn transition(&self, x: &Vector2<f64>, dt: f64) -> Matrix2<f64> {
        let mut phi = self.0.transition(x, dt);
        phi[(1, 0)] = -self.0.g_over_l * x[0].sin() * dt; // sin instead of cos
        phi
    }
    fn noise(&self, x: &Vector2<f64>, dt: f64) -> Matrix2<f64> {
        self.0.noise(x, dt)
    }
}

#[test]
fn jacobian_checker_accepts_right_and_names_wrong_entry() {
    let x = Vector2::new(0.7, -0.3);
    let good = check_process_jacobian(&Pendulum { g_over_l: 9.81 }, &x, 0.01, 1e-6);
    assert!(good.passes(1e-8), "{good}");
    let bad = check_process_jacobian(&WrongPendulum(Pendulum { g_over_l: 9.81 }), &x, 0.01, 1e-6);
    assert!(!bad.passes(1e-6));
    assert_eq!((bad.row, bad.col), (1, 0));
    assert!(bad.to_string().contains("(1, 0)"));
}

/// Range and bearing from the origin to a 2-D position state [x, y, vx, vy].
struct RangeBearing;

impl MeasurementModel<f64, 4, 2> for RangeBearing {
    fn predict(&self, x: &SVector<f64, 4>) -> Vector2<f64> {
        Vector2::new(x[0].hypot(x[1]), x[1].atan2(x[0]))
    }
    fn jacobian(&self, x: &SVector<f64, 4>) -> SMatrix<f64, 2, 4> {
        let r2 = x[0] * x[0] + x[1] * x[1];
        let r = r2.sqrt();
        SMatrix::<f64, 2, 4>::new(
            x[0] / r,
            x[1] / r,
            0.0,
            0.0,
            -x[1] / r2,
            x[0] / r2,
            0.0,
            0.0,
        )
    }
    fn noise(&self, _x: &SVector<f64, 4>) -> Matrix2<f64> {
        Matrix2::new(1.0, 0.0, 0.0, 1e-4)
    }
    fn residual(&self, z: &Vector2<f64>, zhat: &Vector2<f64>) -> Vector2<f64> {
        let mut d = z - zhat;
        d[1] =
            (d[1] + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
        d
    }
}

#[test]
fn measurement_jacobian_checker_and_angle_residual() {
    let x = SVector::<f64, 4>::new(-10.0, 0.01, 1.0, 0.0);
    let rep = check_measurement_jacobian(&RangeBearing, &x, 1e-6);
    assert!(rep.passes(1e-6), "{rep}");
    // Bearing near +pi, measured near -pi: the residual must wrap, not jump 2 pi.
    let mut kf = KalmanFilter::new(x, SMatrix::<f64, 4, 4>::identity()).expect("valid");
    let z = Vector2::new(10.0, -std::f64::consts::PI + 0.001);
    let report = kf.update(&RangeBearing, &z).expect("update");
    assert!(
        report.innovation[1].abs() < 0.01,
        "innovation {}",
        report.innovation[1]
    );
}

#[test]
fn measurement_models_of_different_sizes_and_rates_share_one_filter() {
    let model = ConstantVelocity::<f64, 4>::new(0.01);
    let position = LinearMeasurement {
        h: SMatrix::<f64, 2, 4>::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0),
        r: Matrix2::identity() * 0.5,
    };
    let speed_east = LinearMeasurement {
        h: SMatrix::<f64, 1, 4>::new(0.0, 0.0, 1.0, 0.0),
        r: Matrix1::new(0.01),
    };
    let mut kf = KalmanFilter::new(SVector::zeros(), SMatrix::identity() * 100.0).expect("valid");
    for k in 1..=100 {
        let t = k as f64 * 0.1;
        kf.predict(&model, 0.1).expect("finite");
        kf.update(&speed_east, &Vector1::new(3.0)).expect("update");
        if k % 10 == 0 {
            kf.update(&position, &Vector2::new(3.0 * t, 1.0))
                .expect("update");
        }
    }
    let x = kf.state();
    assert!((x[0] - 30.0).abs() < 0.5 && (x[1] - 1.0).abs() < 0.5 && (x[2] - 3.0).abs() < 0.05);
}

#[test]
fn log_likelihood_matches_gaussian_density() {
    let mut kf =
        KalmanFilter::new(Vector2::new(1.0, 2.0), Matrix2::new(2.0, 0.3, 0.3, 1.0)).expect("valid");
    let meas = LinearMeasurement {
        h: Matrix2::identity(),
        r: Matrix2::new(0.5, 0.1, 0.1, 0.7),
    };
    let z = Vector2::new(1.5, 1.0);
    let report = kf.update(&meas, &z).expect("update");
    let s: Matrix2<f64> = Matrix2::new(2.5, 0.4, 0.4, 1.7);
    let y = Vector2::new(0.5, -1.0);
    let nis: f64 = (y.transpose() * s.try_inverse().expect("invertible") * y)[0];
    let ll = -0.5 * (nis + s.determinant().ln() + 2.0 * (2.0 * std::f64::consts::PI).ln());
    assert!((report.nis - nis).abs() < 1e-12);
    assert!((report.log_likelihood - ll).abs() < 1e-12);
    assert_eq!(report.innovation, y);
}

/// The log-likelihood stays right when det S underflows (the product of the
/// Cholesky diagonal leaves the normal range) and at ordinary scales.
#[test]
fn log_likelihood_survives_a_tiny_determinant() {
    use nalgebra::{SMatrix, SVector};
    for scale in [1e-120f64, 1e-20, 1.0, 1e40] {
        let mut kf = KalmanFilter::new(
            SVector::<f64, 6>::zeros(),
            SMatrix::<f64, 6, 6>::identity() * scale,
        )
        .expect("valid");
        let meas = LinearMeasurement {
            h: SMatrix::<f64, 6, 6>::identity(),
            r: SMatrix::<f64, 6, 6>::identity() * scale,
        };
        let z = SVector::<f64, 6>::repeat(scale.sqrt());
        let report = kf.update(&meas, &z).expect("update");
        // S = 2 scale I: NIS = 6 scale / (2 scale) = 3, ln det S = 6 ln(2 scale).
        let ll = -0.5 * (3.0 + 6.0 * (2.0 * scale).ln() + 6.0 * (2.0 * std::f64::consts::PI).ln());
        assert!(
            (report.nis - 3.0).abs() < 1e-12,
            "scale {scale:e}: NIS {}",
            report.nis
        );
        assert!(
            (report.log_likelihood - ll).abs() < 1e-9 * ll.abs().max(1.0),
            "scale {scale:e}: {} vs {ll}",
            report.log_likelihood
        );
    }
}

#[test]
fn gate_rejects_outlier_and_leaves_filter_unchanged() {
    let meas = LinearMeasurement {
        h: Matrix2::identity(),
        r: Matrix2::identity(),
    };
    let mut kf = KalmanFilter::new(Vector2::zeros(), Matrix2::identity())
        .expect("valid")
        .with_gate(Gate::Probability(0.999));
    let before = kf.clone();
    let report = kf.update(&meas, &Vector2::new(20.0, 0.0)).expect("update");
    assert!(!report.accepted);
    let threshold = report.gate_threshold.expect("gated");
    assert!((threshold - chi2_quantile(0.999, 2.0)).abs() < 1e-12);
    assert_eq!(kf.state(), before.state());
    assert_eq!(kf.covariance(), before.covariance());
    let report = kf.update(&meas, &Vector2::new(1.0, 0.5)).expect("update");
    assert!(report.accepted);
    assert_ne!(kf.state(), before.state());
    // An explicit gate per call overrides the default.
    let mut kf2 = before.clone();
    let report = kf2
        .update_gated(&meas, &Vector2::new(20.0, 0.0), Gate::Off)
        .expect("update");
    assert!(report.accepted);
}

#[test]
fn constructors_validate_their_inputs() {
    let bad = Matrix2::new(1.0, 0.5, 0.0, 1.0);
    assert!(matches!(
        KalmanFilter::new(Vector2::zeros(), bad),
        Err(EstimateError::NotPositiveDefinite { .. })
    ));
    assert!(matches!(
        KalmanFilter::new(Vector2::new(f64::NAN, 0.0), Matrix2::identity()),
        Err(EstimateError::NonFinite { .. })
    ));
    let mut kf = KalmanFilter::new(Vector2::zeros(), Matrix2::identity()).expect("valid");
    assert!(
        kf.set_covariance(Matrix2::new(-1.0, 0.0, 0.0, 1.0))
            .is_err()
    );
    assert_eq!(kf.covariance(), &Matrix2::identity());
}

#[test]
fn works_in_f32() {
    let model = ConstantVelocity::<f32, 2>::new(0.1);
    let meas = LinearMeasurement {
        h: SMatrix::<f32, 1, 2>::new(1.0, 0.0),
        r: Matrix1::new(0.25f32),
    };
    let mut kf =
        KalmanFilter::new(SVector::<f32, 2>::zeros(), Matrix2::identity() * 10.0).expect("valid");
    for k in 1..=50 {
        kf.predict(&model, 1.0).expect("finite");
        kf.update(&meas, &Vector1::new(2.0 * k as f32))
            .expect("update");
    }
    assert!((kf.state()[1] - 2.0).abs() < 0.05);
}

/// A nominal 3-D position; the error is "computed minus true", so corrections subtract.
#[derive(Debug, Clone, PartialEq)]
struct Nominal {
    p: Vector3<f64>,
    resets: usize,
}

impl ErrorInjection<f64, 3> for Nominal {
    fn inject(&mut self, dx: &Vector3<f64>) {
        self.p -= dx;
        self.resets += 1;
    }
    fn reset_jacobian(&self, _dx: &Vector3<f64>) -> Option<Matrix3<f64>> {
        Some(Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, 0.5)))
    }
}

/// Error-state measurement of position: z = p_true, zhat = nominal - dx.
struct PositionFix {
    nominal: Vector3<f64>,
}

impl MeasurementModel<f64, 3, 3> for PositionFix {
    fn predict(&self, dx: &Vector3<f64>) -> Vector3<f64> {
        self.nominal - dx
    }
    fn jacobian(&self, _dx: &Vector3<f64>) -> Matrix3<f64> {
        -Matrix3::identity()
    }
    fn noise(&self, _dx: &Vector3<f64>) -> Matrix3<f64> {
        Matrix3::identity() * 1e-6
    }
}

#[test]
fn error_state_inject_and_reset() {
    let truth = Vector3::new(1.0, 2.0, 3.0);
    let mut nominal = Nominal {
        p: truth + Vector3::new(0.5, -0.2, 0.1),
        resets: 0,
    };
    let mut esf = ErrorStateFilter::new(Matrix3::identity()).expect("valid");
    let fix = PositionFix { nominal: nominal.p };
    esf.update(&fix, &truth).expect("update");
    let p_before = *esf.covariance();
    let dx = esf.inject(&mut nominal).expect("inject");
    assert!((dx - Vector3::new(0.5, -0.2, 0.1)).amax() < 1e-5);
    assert!((nominal.p - truth).amax() < 1e-5);
    assert_eq!(nominal.resets, 1);
    assert_eq!(esf.error_state(), &Vector3::zeros());
    // P <- G P G^T with G = diag(1, 1, 0.5).
    assert!((esf.covariance()[(2, 2)] - 0.25 * p_before[(2, 2)]).abs() < 1e-18);
    assert_eq!(esf.covariance()[(0, 0)], p_before[(0, 0)]);
}
