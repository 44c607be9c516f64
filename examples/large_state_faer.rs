//! A large state: 400 states (200 landmarks' 2-D positions observed six at
//! a time), run-time sized on the heap, with nalgebra's dynamic `gemm` and
//! with faer's `matmul` (`--features faer`): the same answers, the time per
//! predict + update of each, on an ordinary thread. A `KalmanFilter<f64,
//! 400>` would need about 18 MiB of stack (`15 N^2 * 8` bytes).
//!
//! ```text
//! cargo run --release --example large_state_faer --features faer
//! ```

use std::time::Instant;

use kestrel::estimate::EstimateError;
use kestrel::estimate::dynamic::{
    DynBackend, DynKalmanFilter, DynLinearMeasurement, DynLinearProcess, DynNalgebra,
};
use kestrel::estimate::nalgebra::{DMatrix, DVector};

const N: usize = 400;
const STEPS: usize = 20;

/// Landmarks drift as random walks; each step observes 3 of them (6 rows).
fn run<B: DynBackend<f64>>(backend: B) -> Result<(DynKalmanFilter<f64, B>, f64), EstimateError> {
    let process = DynLinearProcess::new(DMatrix::identity(N, N), DMatrix::identity(N, N) * 1e-4)?;
    let mut kf =
        DynKalmanFilter::with_backend(DVector::zeros(N), DMatrix::identity(N, N) * 100.0, backend)?;
    let start = Instant::now();
    for k in 0..STEPS {
        let mut h = DMatrix::zeros(6, N);
        for row in 0..6 {
            h[(row, (k * 6 + row * 7) % N)] = 1.0;
        }
        let sensor = DynLinearMeasurement::new(h, DMatrix::identity(6, 6) * 0.25)?;
        kf.predict(&process, 1.0)?;
        let z = DVector::from_fn(6, |i, _| ((k * 6 + i) as f64).sin());
        kf.update(&sensor, &z)?;
    }
    Ok((kf, start.elapsed().as_secs_f64() / STEPS as f64))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let (a, ta) = run(DynNalgebra::new())?;
    println!("N = {N}, M = 6, Joseph form, {STEPS} cycles");
    println!("nalgebra dynamic: {:8.2} ms per predict + update", ta * 1e3);
    #[cfg(feature = "faer")]
    {
        let (b, tb) = run(kestrel::estimate::dynamic::DynFaer)?;
        let d = (a.covariance() - b.covariance()).amax();
        println!("faer:             {:8.2} ms per predict + update", tb * 1e3);
        println!("max |P_nalgebra - P_faer| = {d:.2e}");
    }
    #[cfg(not(feature = "faer"))]
    println!("(build with --features faer for the faer backend)");
    println!(
        "trace P after {STEPS} cycles: {:.1}",
        a.covariance().trace()
    );
    Ok(())
}
