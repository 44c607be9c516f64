//! A radar tracker: an unscented Kalman filter with a range-bearing sensor
//! (angles wrapped in the residual) on a constant-velocity target, against
//! the extended Kalman filter on the same data. Prints RMS position error,
//! average NIS and how many returns the 0.999 chi-square gate rejected
//! (one return in 25 is a clutter outlier).
//!
//! ```text
//! cargo run --release --example ukf_tracker
//! ```

use kestrel::estimate::nalgebra::{Matrix2, Matrix2x4, Matrix4, SVector, Vector2, Vector4};
use kestrel::estimate::{
    ConstantVelocity, Estimator, Gate, KalmanFilter, MeasurementModel, ProcessModel, UkfParams,
    UnscentedKalmanFilter,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

/// Range (m) and bearing (rad, from +x towards +y) from a radar at the origin.
struct RangeBearing {
    r: Matrix2<f64>,
}

impl MeasurementModel<f64, 4, 2> for RangeBearing {
    fn predict(&self, x: &Vector4<f64>) -> Vector2<f64> {
        Vector2::new(x[0].hypot(x[1]), x[1].atan2(x[0]))
    }
    fn jacobian(&self, x: &Vector4<f64>) -> Matrix2x4<f64> {
        let r2 = x[0] * x[0] + x[1] * x[1];
        let r = r2.sqrt();
        Matrix2x4::new(
            x[0] / r,
            x[1] / r,
            0.0,
            0.0, //
            -x[1] / r2,
            x[0] / r2,
            0.0,
            0.0,
        )
    }
    fn noise(&self, _x: &Vector4<f64>) -> Matrix2<f64> {
        self.r
    }
    fn residual(&self, z: &Vector2<f64>, zhat: &Vector2<f64>) -> Vector2<f64> {
        let mut d = z - zhat;
        d[1] =
            (d[1] + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
        d
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    let mut normal = || -> f64 { rng.sample(StandardNormal) };
    let model = ConstantVelocity::<f64, 4>::new(0.05);
    let radar = RangeBearing {
        r: Matrix2::from_diagonal(&Vector2::new(25.0, 0.01f64.powi(2))),
    };
    let x_true0 = Vector4::new(2000.0, -1000.0, -20.0, 30.0);
    let x0 = x_true0 + Vector4::new(100.0, -100.0, 5.0, -5.0);
    let p0 = Matrix4::from_diagonal(&Vector4::new(1e4, 1e4, 100.0, 100.0));
    let gate = Gate::Probability(0.999);
    let mut ukf = UnscentedKalmanFilter::new(x0, p0, UkfParams::default())?.with_gate(gate);
    let mut ekf = KalmanFilter::new(x0, p0)?.with_gate(gate);
    let q = model
        .noise(&x_true0, 1.0)
        .cholesky()
        .ok_or("Q is positive definite")?
        .l();
    let mut x = x_true0;
    let (mut se_u, mut se_e, mut nis_u, mut nis_e) = (0.0, 0.0, 0.0, 0.0);
    let (mut rej_u, mut rej_e, mut n) = (0, 0, 0);
    for k in 0..200 {
        x = model.propagate(&x, 1.0) + q * SVector::<f64, 4>::from_fn(|_, _| normal());
        let mut z = radar.predict(&x) + Vector2::new(5.0 * normal(), 0.01 * normal());
        if k % 25 == 12 {
            z[0] += 400.0; // clutter
        }
        ukf.predict(&model, 1.0)?;
        ekf.predict(&model, 1.0)?;
        let (ru, re) = (ukf.update(&radar, &z)?, ekf.update(&radar, &z)?);
        if !ru.accepted {
            rej_u += 1;
        } else {
            nis_u += ru.nis;
        }
        if !re.accepted {
            rej_e += 1;
        } else {
            nis_e += re.nis;
        }
        if k >= 20 {
            se_u += (ukf.state() - x).fixed_rows::<2>(0).norm_squared();
            se_e += (ekf.state() - x).fixed_rows::<2>(0).norm_squared();
            n += 1;
        }
    }
    println!("200 radar returns (8 clutter), range 5 m / bearing 10 mrad noise");
    println!(
        "{:<6} {:>14} {:>12} {:>9}",
        "filter", "RMS pos (m)", "mean NIS", "rejected"
    );
    for (name, se, nis, rej) in [("UKF", se_u, nis_u, rej_u), ("EKF", se_e, nis_e, rej_e)] {
        println!(
            "{name:<6} {:>14.2} {:>12.2} {:>9}",
            (se / n as f64).sqrt(),
            nis / (200 - rej) as f64,
            rej
        );
    }
    Ok(())
}
