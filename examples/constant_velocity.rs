//! A custom linear estimator built from components: 2-D constant-velocity
//! tracking with position fixes, the filter checked for consistency (NEES, NIS).
//!
//! Run: `cargo run --release --example constant_velocity`
use kestrel::estimate::Estimator;
use kestrel::estimate::nalgebra::{Matrix2, SMatrix, SVector, Vector2};
use kestrel::estimate::{
    EstimateError, Gate, KalmanFilter, LinearMeasurement, ProcessModel, average_chi2_bounds, nees,
};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

/// A user's own process model: state [x, y, vx, vy] with white acceleration of
/// spectral density `q` (m^2/s^3), written out instead of using the built-in.
struct Tracker {
    q: f64,
}

impl ProcessModel<f64, 4> for Tracker {
    fn transition(&self, _x: &SVector<f64, 4>, dt: f64) -> SMatrix<f64, 4, 4> {
        let mut phi = SMatrix::identity();
        phi[(0, 2)] = dt;
        phi[(1, 3)] = dt;
        phi
    }
    fn noise(&self, _x: &SVector<f64, 4>, dt: f64) -> SMatrix<f64, 4, 4> {
        let (a, b, c) = (dt.powi(3) / 3.0, dt.powi(2) / 2.0, dt);
        SMatrix::<f64, 4, 4>::new(
            a, 0.0, b, 0.0, //
            0.0, a, 0.0, b, //
            b, 0.0, c, 0.0, //
            0.0, b, 0.0, c,
        ) * self.q
    }
}

fn main() -> Result<(), EstimateError> {
    let dt = 0.5;
    let model = Tracker { q: 0.2 };
    let fix = LinearMeasurement {
        h: SMatrix::<f64, 2, 4>::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0),
        r: Matrix2::identity() * 9.0, // 3 m per axis
    };
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let mut normal = || -> f64 { StandardNormal.sample(&mut rng) };
    let l_q = model
        .noise(&SVector::zeros(), dt)
        .cholesky()
        .expect("Q is SPD")
        .l();

    let mut truth = SVector::<f64, 4>::new(0.0, 0.0, 12.0, 3.0);
    let p0 = SMatrix::<f64, 4, 4>::from_diagonal(&SVector::from([100.0, 100.0, 25.0, 25.0]));
    let mut kf = KalmanFilter::new(SVector::zeros(), p0)?.with_gate(Gate::Probability(0.9999));
    let (mut sum_nees, mut sum_nis, mut sq_pos, steps) = (0.0, 0.0, 0.0, 400);
    for _ in 0..steps {
        truth = model.propagate(&truth, dt) + l_q * SVector::<f64, 4>::from_fn(|_, _| normal());
        let z = Vector2::new(truth[0] + 3.0 * normal(), truth[1] + 3.0 * normal());
        kf.predict(&model, dt)?;
        let report = kf.update(&fix, &z)?;
        sum_nis += report.nis;
        let e = kf.state() - truth;
        sum_nees += nees(&e, kf.covariance()).unwrap_or(f64::NAN);
        sq_pos += e[0] * e[0] + e[1] * e[1];
    }
    let n = steps as f64;
    println!("2-D constant-velocity tracker, {steps} fixes at {dt} s, 3 m noise per axis");
    println!(
        "  position RMS error  {:.3} m (raw fixes: {:.3} m)",
        (sq_pos / n).sqrt(),
        3.0 * 2f64.sqrt()
    );
    println!(
        "  final velocity      ({:.2}, {:.2}) m/s, truth ({:.2}, {:.2})",
        kf.state()[2],
        kf.state()[3],
        truth[2],
        truth[3]
    );
    let (lo, hi) = average_chi2_bounds(0.95, 4, 1);
    println!(
        "  mean NEES {:.2} (expected 4; one-run 95 % bounds per epoch {lo:.2}..{hi:.2})",
        sum_nees / n
    );
    println!("  mean NIS  {:.2} (expected 2)", sum_nis / n);
    Ok(())
}
