//! A nonlinear model in an extended Kalman filter: a pendulum observed through
//! the horizontal position of its bob, with both Jacobians checked first.
//!
//! Run: `cargo run --release --example pendulum_ekf`
use kestrel::estimate::Estimator;
use kestrel::estimate::nalgebra::{Matrix1, Matrix1x2, Matrix2, Vector1, Vector2};
use kestrel::estimate::{
    EstimateError, KalmanFilter, MeasurementModel, ProcessModel, check_measurement_jacobian,
    check_process_jacobian,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// State [theta (rad), omega (rad/s)]; theta_dot = omega, omega_dot = -(g/l) sin theta.
/// Propagated with one explicit midpoint (RK2) step.
struct Pendulum {
    g_over_l: f64,
    /// Angular acceleration noise spectral density (rad^2/s^3).
    q: f64,
}

impl Pendulum {
    fn f(&self, x: &Vector2<f64>) -> Vector2<f64> {
        Vector2::new(x[1], -self.g_over_l * x[0].sin())
    }
    fn df(&self, x: &Vector2<f64>) -> Matrix2<f64> {
        Matrix2::new(0.0, 1.0, -self.g_over_l * x[0].cos(), 0.0)
    }
}

impl ProcessModel<f64, 2> for Pendulum {
    fn propagate(&self, x: &Vector2<f64>, dt: f64) -> Vector2<f64> {
        let mid = x + self.f(x) * (dt / 2.0);
        x + self.f(&mid) * dt
    }
    fn transition(&self, x: &Vector2<f64>, dt: f64) -> Matrix2<f64> {
        // Chain rule through the midpoint step.
        let mid = x + self.f(x) * (dt / 2.0);
        let dmid = Matrix2::identity() + self.df(x) * (dt / 2.0);
        Matrix2::identity() + self.df(&mid) * dmid * dt
    }
    fn noise(&self, _x: &Vector2<f64>, dt: f64) -> Matrix2<f64> {
        Matrix2::new(dt.powi(3) / 3.0, dt.powi(2) / 2.0, dt.powi(2) / 2.0, dt) * self.q
    }
}

/// Horizontal bob position `l sin theta` (m) with noise `sigma` (m).
struct BobPosition {
    length: f64,
    sigma: f64,
}

impl MeasurementModel<f64, 2, 1> for BobPosition {
    fn predict(&self, x: &Vector2<f64>) -> Vector1<f64> {
        Vector1::new(self.length * x[0].sin())
    }
    fn jacobian(&self, x: &Vector2<f64>) -> Matrix1x2<f64> {
        Matrix1x2::new(self.length * x[0].cos(), 0.0)
    }
    fn noise(&self, _x: &Vector2<f64>) -> Matrix1<f64> {
        Matrix1::new(self.sigma * self.sigma)
    }
}

fn main() -> Result<(), EstimateError> {
    let (length, dt) = (2.0, 0.01);
    let model = Pendulum {
        g_over_l: 9.81 / length,
        q: 1e-4,
    };
    let sensor = BobPosition {
        length,
        sigma: 0.05,
    };

    for x in [Vector2::new(0.3, -1.0), Vector2::new(2.5, 0.4)] {
        let rp = check_process_jacobian(&model, &x, dt, 1e-6);
        let rm = check_measurement_jacobian(&sensor, &x, 1e-6);
        println!(
            "Jacobian check at {:?}:\n  process:     {rp}\n  measurement: {rm}",
            x.as_slice()
        );
        assert!(
            rp.passes(1e-7) && rm.passes(1e-7),
            "analytic Jacobians disagree with finite differences"
        );
    }

    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let noise = Normal::new(0.0, sensor.sigma).expect("valid sigma");
    let mut truth = Vector2::new(1.0, 0.0);
    let mut kf = KalmanFilter::new(Vector2::new(0.5, 0.5), Matrix2::new(0.5, 0.0, 0.0, 1.0))?;
    let (mut sq, mut n) = (Vector2::zeros(), 0.0);
    for k in 0..2000 {
        truth = model.propagate(&truth, dt);
        kf.predict(&model, dt)?;
        if k % 5 == 0 {
            let z = sensor.predict(&truth) + Vector1::new(noise.sample(&mut rng));
            kf.update(&sensor, &z)?;
        }
        if k >= 500 {
            let e = kf.state() - truth;
            sq += e.component_mul(&e);
            n += 1.0;
        }
    }
    let rms = (sq / n).map(f64::sqrt);
    let sd = kf.covariance().diagonal().map(f64::sqrt);
    println!(
        "EKF over 20 s, bob position every 0.05 s with {} m noise:",
        sensor.sigma
    );
    println!(
        "  RMS error after 5 s: theta {:.4} rad, omega {:.4} rad/s",
        rms[0], rms[1]
    );
    println!(
        "  final 1-sigma:       theta {:.4} rad, omega {:.4} rad/s",
        sd[0], sd[1]
    );
    Ok(())
}
