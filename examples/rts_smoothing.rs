//! Rauch-Tung-Striebel smoothing of a recorded run, over three filters
//! through one `RtsLog`: the Kalman filter, the square-root filter and the
//! unscented filter (whose log holds the sigma-point cross-covariance, which
//! makes the pass the unscented RTS smoother). A 1-D constant-velocity
//! target with a position sensor that drops out for 20 s: prints the RMS
//! position error filtered vs smoothed, overall and inside the gap.
//!
//! ```text
//! cargo run --release --example rts_smoothing
//! ```

use kestrel::estimate::nalgebra::{Matrix1, Matrix1x2, Matrix2, Vector1, Vector2};
use kestrel::estimate::{
    ConstantVelocity, CrossCovariance, EstimateError, KalmanFilter, LinearMeasurement,
    ProcessModel, RtsLog, SqrtKalmanFilter, UkfParams, UnscentedKalmanFilter,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

const STEPS: usize = 100;
const GAP: std::ops::Range<usize> = 40..60;

/// Filter forward (logging), smooth backward; RMS position errors
/// `(filtered, smoothed, filtered in the gap, smoothed in the gap)`.
fn run<E: CrossCovariance<f64, 2>>(
    mut f: E,
    truth: &[Vector2<f64>],
    z: &[f64],
) -> Result<[f64; 4], EstimateError> {
    let model = ConstantVelocity::<f64, 2>::new(0.01);
    let sensor = LinearMeasurement {
        h: Matrix1x2::new(1.0, 0.0),
        r: Matrix1::new(1.0),
    };
    let mut log = RtsLog::new();
    let mut filtered = vec![*f.state()];
    for (k, zk) in z.iter().enumerate() {
        log.predict(&mut f, &model, 1.0)?;
        if !GAP.contains(&k) {
            f.update(&sensor, &Vector1::new(*zk))?;
        }
        filtered.push(*f.state());
    }
    log.finish(*f.state(), *f.covariance());
    let smoothed: Vec<Vector2<f64>> = log.smooth()?.into_iter().map(|(x, _)| x).collect();
    let rms = |xs: &[Vector2<f64>], range: std::ops::Range<usize>| {
        let n = range.len() as f64;
        (range.map(|k| (xs[k][0] - truth[k][0]).powi(2)).sum::<f64>() / n).sqrt()
    };
    let gap = GAP.start + 1..GAP.end + 1;
    Ok([
        rms(&filtered, 0..STEPS + 1),
        rms(&smoothed, 0..STEPS + 1),
        rms(&filtered, gap.clone()),
        rms(&smoothed, gap),
    ])
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let model = ConstantVelocity::<f64, 2>::new(0.01);
    let q = model
        .noise(&Vector2::zeros(), 1.0)
        .cholesky()
        .ok_or("Q > 0")?
        .l();
    let mut x = Vector2::new(0.0, 1.0);
    let mut truth = vec![x];
    let mut z = Vec::new();
    for _ in 0..STEPS {
        let w = Vector2::new(rng.sample(StandardNormal), rng.sample(StandardNormal));
        x = model.propagate(&x, 1.0) + q * w;
        truth.push(x);
        let v: f64 = rng.sample(StandardNormal);
        z.push(x[0] + v);
    }
    let (x0, p0) = (Vector2::new(0.0, 0.0), Matrix2::identity() * 4.0);
    let rows = [
        ("Kalman", run(KalmanFilter::new(x0, p0)?, &truth, &z)?),
        (
            "square-root",
            run(SqrtKalmanFilter::new(x0, p0)?, &truth, &z)?,
        ),
        (
            "unscented",
            run(
                UnscentedKalmanFilter::new(x0, p0, UkfParams::default())?,
                &truth,
                &z,
            )?,
        ),
    ];
    println!("RMS position error (m), {STEPS} steps, no fixes in steps {GAP:?}");
    println!(
        "{:<12} {:>9} {:>9} {:>12} {:>12}",
        "filter", "filtered", "smoothed", "gap filt.", "gap smooth."
    );
    for (name, r) in rows {
        println!(
            "{name:<12} {:>9.3} {:>9.3} {:>12.3} {:>12.3}",
            r[0], r[1], r[2], r[3]
        );
    }
    Ok(())
}
