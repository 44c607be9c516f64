//! Predict and update of the Kalman filter for N = 6 and 18 (M = 6), nalgebra backend.
//!
//! Run: `cargo bench --bench estimate`.
use criterion::{Criterion, criterion_group, criterion_main};
use kestrel::estimate::{KalmanFilter, LinearMeasurement, LinearProcess};
use nalgebra::{SMatrix, SVector};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

fn random_matrix<const R: usize, const C: usize>(rng: &mut ChaCha8Rng) -> SMatrix<f64, R, C> {
    SMatrix::from_fn(|_, _| rng.random_range(-1.0..1.0))
}

fn spd<const N: usize>(rng: &mut ChaCha8Rng) -> SMatrix<f64, N, N> {
    let a = random_matrix::<N, N>(rng);
    a * a.transpose() + SMatrix::identity() * (N as f64)
}

fn bench_size<const N: usize>(c: &mut Criterion) {
    const M: usize = 6;
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let process = LinearProcess {
        // A contraction, so that P converges instead of overflowing over
        // millions of iterations.
        phi: SMatrix::<f64, N, N>::identity() * 0.9
            + random_matrix::<N, N>(&mut rng) * (0.05 / N as f64),
        q: spd::<N>(&mut rng) * 1e-3,
    };
    let meas = LinearMeasurement {
        h: random_matrix::<M, N>(&mut rng),
        r: spd::<M>(&mut rng),
    };
    let z = SVector::<f64, M>::from_fn(|_, _| rng.random_range(-1.0..1.0));
    let kf0 = KalmanFilter::new(SVector::<f64, N>::zeros(), spd::<N>(&mut rng)).expect("valid");
    let mut group = c.benchmark_group(format!("kalman_nalgebra_N{N}_M{M}"));
    group.bench_function("predict", |b| {
        let mut kf = kf0.clone();
        b.iter(|| {
            kf.predict(black_box(&process), black_box(0.01))
                .expect("finite")
        })
    });
    group.bench_function("update_joseph", |b| {
        b.iter_batched_ref(
            || kf0.clone(),
            |kf| kf.update(black_box(&meas), black_box(&z)).expect("pd"),
            criterion::BatchSize::SmallInput,
        )
    });
    group.bench_function("predict_update", |b| {
        let mut kf = kf0.clone();
        b.iter(|| {
            kf.predict(black_box(&process), black_box(0.01))
                .expect("finite");
            kf.update(black_box(&meas), black_box(&z)).expect("pd")
        })
    });
    group.finish();
}

fn benches(c: &mut Criterion) {
    bench_size::<6>(c);
    bench_size::<18>(c);
}

criterion_group!(estimate, benches);
criterion_main!(estimate);
