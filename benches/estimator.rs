//! Two claims of the estimator interface, in one run:
//!
//! - `gate/...`: predict + update of a 4-state constant-velocity Kalman
//!   filter with a 2-D position fix, ungated (`Gate::Off`) and gated on a
//!   chi-square probability (`Gate::Probability(0.999)`, whose threshold the
//!   filter's `GateCache` keeps); the gated cycle must cost within 10 % of
//!   the ungated one.
//! - `dyn_crossover/{nalgebra,faer}/N`: predict + update (M = 6, Joseph
//!   form) of the run-time-sized `DynKalmanFilter` for N = 18 .. 500, with
//!   nalgebra's dynamic `gemm` and with faer's `matmul` (feature `faer`).
//!
//! Run: `cargo bench --bench estimator --features faer`.
use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use kestrel::estimate::dynamic::{
    DynBackend, DynKalmanFilter, DynLinearMeasurement, DynLinearProcess,
};
use kestrel::estimate::nalgebra::{
    DMatrix, DVector, Matrix2, Matrix2x4, Matrix4, Vector2, Vector4,
};
use kestrel::estimate::{ConstantVelocity, Estimator, Gate, KalmanFilter, LinearMeasurement};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;
use std::time::Duration;

fn bench_gate(c: &mut Criterion) {
    let model = ConstantVelocity::<f64, 4>::new(0.1);
    let mut h = Matrix2x4::zeros();
    h[(0, 0)] = 1.0;
    h[(1, 1)] = 1.0;
    let sensor = LinearMeasurement {
        h,
        r: Matrix2::identity() * 4.0,
    };
    let kf0 = KalmanFilter::new(Vector4::zeros(), Matrix4::identity() * 10.0).expect("valid");
    let mut g = c.benchmark_group("gate");
    for (name, gate) in [
        ("off", Gate::Off),
        ("nis", Gate::Nis(13.8)),
        ("probability", Gate::Probability(0.999)),
    ] {
        g.bench_function(BenchmarkId::new("predict_update", name), |b| {
            let mut kf = kf0.clone().with_gate(gate);
            b.iter(|| {
                kf.predict(black_box(&model), black_box(1.0))
                    .expect("finite");
                // A fix at the prediction: always inside the gate.
                let z = Vector2::new(kf.state()[0], kf.state()[1]);
                kf.update(black_box(&sensor), black_box(&z)).expect("pd")
            })
        });
    }
    g.finish();
}

const M: usize = 6;

struct DynInputs {
    process: DynLinearProcess<f64>,
    sensor: DynLinearMeasurement<f64>,
    z: DVector<f64>,
    p0: DMatrix<f64>,
}

fn dyn_inputs(n: usize) -> DynInputs {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let mut random =
        |r: usize, c: usize| DMatrix::from_fn(r, c, |_, _| rng.random_range(-1.0..1.0));
    let spd = |a: DMatrix<f64>| {
        let k = a.nrows();
        &a * a.transpose() + DMatrix::identity(k, k) * k as f64
    };
    // A contraction, so that P converges instead of overflowing.
    let phi = DMatrix::identity(n, n) * 0.9 + random(n, n) * (0.05 / n as f64);
    let q = spd(random(n, n)) * 1e-3;
    let h = random(M, n);
    let r = spd(random(M, M));
    let z = DVector::from_fn(M, |i, _| (i as f64 * 0.37).sin());
    let p0 = spd(random(n, n));
    DynInputs {
        process: DynLinearProcess::new(phi, q).expect("valid"),
        sensor: DynLinearMeasurement::new(h, r).expect("valid"),
        z,
        p0,
    }
}

fn dyn_cycle<B: DynBackend<f64>>(b: &mut criterion::Bencher<'_>, inp: &DynInputs, backend: B) {
    let n = inp.p0.nrows();
    let mut kf =
        DynKalmanFilter::with_backend(DVector::zeros(n), inp.p0.clone(), backend).expect("valid");
    b.iter(|| {
        kf.predict(black_box(&inp.process), black_box(0.01))
            .expect("finite");
        kf.update(black_box(&inp.sensor), black_box(&inp.z))
            .expect("pd")
    })
}

fn bench_dyn(c: &mut Criterion) {
    let mut g = c.benchmark_group("dyn_crossover");
    g.warm_up_time(Duration::from_millis(500));
    for n in [18usize, 36, 72, 150, 300, 500] {
        let inp = dyn_inputs(n);
        if n >= 150 {
            g.sample_size(10);
            g.measurement_time(Duration::from_secs(3));
        }
        g.bench_function(BenchmarkId::new("nalgebra", n), |b| {
            dyn_cycle(b, &inp, kestrel::estimate::dynamic::DynNalgebra::new())
        });
        #[cfg(feature = "faer")]
        g.bench_function(BenchmarkId::new("faer", n), |b| {
            dyn_cycle(b, &inp, kestrel::estimate::dynamic::DynFaer)
        });
    }
    g.finish();
}

criterion_group!(estimator, bench_gate, bench_dyn);
criterion_main!(estimator);
