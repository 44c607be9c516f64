//! Predict and update of the Kalman filter for N = 6, 9, 15, 18, 36, 72, 150
//! (M = 6): nalgebra const-generic (the default backend), nalgebra dynamic
//! (`DMatrix`, the same kernels), the hand-written fixed-size kernels (`Simd`)
//! and faer (feature `faer`).
//!
//! At N = 18 the update and predict + update also run with
//! `CovarianceForm::JosephFactored` (`update_factored/...`), and the `Simd`
//! kernels run once per tier the CPU has (`simd_tiers/...`: portable,
//! AVX2 + FMA, AVX-512), side by side.
//!
//! Run: `cargo bench --bench estimate --features faer`.
use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use kestrel::estimate::Estimator;
use kestrel::estimate::nalgebra::{DMatrix, SMatrix, SVector};
use kestrel::estimate::{
    Backend, CovarianceForm, KalmanFilter, LinearMeasurement, LinearProcess, Nalgebra, Simd,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

const M: usize = 6;

fn random_matrix<const R: usize, const C: usize>(rng: &mut ChaCha8Rng) -> SMatrix<f64, R, C> {
    SMatrix::from_fn(|_, _| rng.random_range(-1.0..1.0))
}

fn spd<const N: usize>(rng: &mut ChaCha8Rng) -> SMatrix<f64, N, N> {
    let a = random_matrix::<N, N>(rng);
    a * a.transpose() + SMatrix::identity() * (N as f64)
}

struct Inputs<const N: usize> {
    process: LinearProcess<f64, N>,
    meas: LinearMeasurement<f64, N, M>,
    z: SVector<f64, M>,
    p0: SMatrix<f64, N, N>,
}

fn inputs<const N: usize>() -> Box<Inputs<N>> {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    Box::new(Inputs {
        // A contraction, so that P converges instead of overflowing.
        process: LinearProcess {
            phi: SMatrix::<f64, N, N>::identity() * 0.9
                + random_matrix::<N, N>(&mut rng) * (0.05 / N as f64),
            q: spd::<N>(&mut rng) * 1e-3,
        },
        meas: LinearMeasurement {
            h: random_matrix::<M, N>(&mut rng),
            r: spd::<M>(&mut rng),
        },
        z: SVector::<f64, M>::from_fn(|_, _| rng.random_range(-1.0..1.0)),
        p0: spd::<N>(&mut rng),
    })
}

/// Time `predict` on a copy of `kf0`.
fn predict_loop<const N: usize, B: Backend<f64> + Clone>(
    b: &mut criterion::Bencher<'_>,
    kf0: &KalmanFilter<f64, N, B>,
    inp: &Inputs<N>,
) {
    let mut kf = Box::new(kf0.clone());
    b.iter(|| {
        kf.predict(black_box(&inp.process), black_box(0.01))
            .expect("finite")
    })
}

/// Time `predict` then `update` on a copy of `kf0`.
fn predict_update_loop<const N: usize, B: Backend<f64> + Clone>(
    b: &mut criterion::Bencher<'_>,
    kf0: &KalmanFilter<f64, N, B>,
    inp: &Inputs<N>,
) {
    let mut kf = Box::new(kf0.clone());
    b.iter(|| {
        kf.predict(black_box(&inp.process), black_box(0.01))
            .expect("finite");
        kf.update(black_box(&inp.meas), black_box(&inp.z))
            .expect("pd")
    })
}

/// predict, update and predict + update of a filter on `backend`; at N = 18
/// also update and predict + update with the factored Joseph form.
fn filter_benches<const N: usize, B: Backend<f64> + Clone>(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    name: &str,
    inp: &Inputs<N>,
    backend: B,
) {
    let kf0 = Box::new(
        KalmanFilter::with_backend(SVector::<f64, N>::zeros(), inp.p0, backend).expect("valid"),
    );
    if N == 18 {
        let kff = Box::new(
            kf0.as_ref()
                .clone()
                .with_covariance_form(CovarianceForm::JosephFactored),
        );
        update_benches(
            g,
            &format!("update_factored/{name}"),
            &format!("predict_update_factored/{name}"),
            inp,
            &kff,
        );
    }
    g.bench_function(BenchmarkId::new(format!("predict/{name}"), N), |b| {
        predict_loop(b, &kf0, inp)
    });
    g.bench_function(BenchmarkId::new(format!("update/{name}"), N), |b| {
        b.iter_batched_ref(
            || kf0.clone(),
            |kf| {
                kf.update(black_box(&inp.meas), black_box(&inp.z))
                    .expect("pd")
            },
            criterion::BatchSize::SmallInput,
        )
    });
    g.bench_function(BenchmarkId::new(format!("predict_update/{name}"), N), |b| {
        predict_update_loop(b, &kf0, inp)
    });
}

/// update and predict + update of a prepared filter.
fn update_benches<const N: usize, B: Backend<f64> + Clone>(
    g: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    update: &str,
    predict_update: &str,
    inp: &Inputs<N>,
    kf0: &KalmanFilter<f64, N, B>,
) {
    g.bench_function(BenchmarkId::new(update, N), |b| {
        b.iter_batched_ref(
            || Box::new(kf0.clone()),
            |kf| {
                kf.update(black_box(&inp.meas), black_box(&inp.z))
                    .expect("pd")
            },
            criterion::BatchSize::SmallInput,
        )
    });
    g.bench_function(BenchmarkId::new(predict_update, N), |b| {
        predict_update_loop(b, kf0, inp)
    });
}

fn bench_size<const N: usize>(c: &mut Criterion) {
    let inp = inputs::<N>();
    let mut g = c.benchmark_group("kalman");
    filter_benches(&mut g, "nalgebra", &inp, Nalgebra);
    filter_benches(&mut g, "simd", &inp, Simd);
    // nalgebra dynamic: the dense predict kernel Phi P Phi^T + Q on DMatrix.
    let (phi, q, p) = (
        DMatrix::from_column_slice(N, N, inp.process.phi.as_slice()),
        DMatrix::from_column_slice(N, N, inp.process.q.as_slice()),
        DMatrix::from_column_slice(N, N, inp.p0.as_slice()),
    );
    g.bench_function(BenchmarkId::new("predict/nalgebra-dynamic", N), |b| {
        let mut pm = p.clone();
        let mut tmp = DMatrix::<f64>::zeros(N, N);
        let mut out = DMatrix::<f64>::zeros(N, N);
        b.iter(|| {
            tmp.gemm(1.0, &phi, &pm, 0.0);
            out.copy_from(&q);
            out.gemm(1.0, &tmp, &phi.transpose(), 1.0);
            std::mem::swap(&mut pm, &mut out);
            black_box(&pm);
        })
    });
    #[cfg(feature = "faer")]
    filter_benches(&mut g, "faer", &inp, kestrel::estimate::Faer::new());
    g.finish();
}

/// The 18-state INS model: dense `Phi P Phi^T + Q` against its structured override.
fn bench_ins(c: &mut Criterion) {
    use kestrel::estimate::ProcessModel;
    use kestrel::nav::model::{Discretization, Ins18, InsNoise, Linearization};
    let lin = Linearization {
        lat: 0.7,
        h: 100.0,
        vel: SVector::<f64, 3>::new(10.0, 5.0, 0.1),
        c_bn: SMatrix::<f64, 3, 3>::identity(),
        f_n: SVector::<f64, 3>::new(0.2, 0.1, 9.8),
        omega_b: SVector::<f64, 3>::new(0.01, 0.0, 0.05),
    };
    let m = Ins18::new(
        lin,
        InsNoise::from_spec(&kestrel::nav::imu::ImuSpec::paper_vehicle()),
        Discretization::FirstOrder,
    );
    let x = SVector::<f64, 18>::zeros();
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let p0 = spd::<18>(&mut rng) * 1e-3;
    let (phi, q) = (m.transition(&x, 0.01), m.noise(&x, 0.01));
    let mut g = c.benchmark_group("ins18_covariance");
    g.bench_function("dense_kernel", |b| {
        b.iter_batched_ref(
            || p0,
            |p| Nalgebra.propagate(p, black_box(&phi), black_box(&q)),
            criterion::BatchSize::SmallInput,
        )
    });
    g.bench_function("simd_dense_kernel", |b| {
        b.iter_batched_ref(
            || p0,
            |p| Simd.propagate(p, black_box(&phi), black_box(&q)),
            criterion::BatchSize::SmallInput,
        )
    });
    g.bench_function("structured_kernel", |b| {
        b.iter_batched_ref(
            || p0,
            |p| kestrel::nav::model::structured_propagate(p, black_box(&phi), black_box(&q)),
            criterion::BatchSize::SmallInput,
        )
    });
    g.bench_function("model_propagate_covariance", |b| {
        b.iter_batched_ref(
            || p0,
            |p| m.propagate_covariance(&mut Nalgebra, p, &x, black_box(0.01)),
            criterion::BatchSize::SmallInput,
        )
    });
    // The filter call the integrator makes per covariance epoch.
    let kf0 = Box::new(KalmanFilter::with_backend(x, p0, Simd).expect("valid"));
    g.bench_function("filter_predict", |b| {
        let mut kf = kf0.clone();
        b.iter(|| kf.predict(black_box(&m), black_box(0.01)).expect("finite"))
    });
    g.finish();
}

/// The two steps of the `Simd` update at N = 18 (M = 6): the gain step
/// (`P H^T`, `S`, its Cholesky factor, `K`) and the posterior in each form,
/// symmetrised into `P`; the filter's update adds the measurement model,
/// the checks and the NIS.
fn bench_update_parts(c: &mut Criterion) {
    use kestrel::estimate::Gain;
    let inp = inputs::<18>();
    let (p0, h, r) = (inp.p0, inp.meas.h, inp.meas.r);
    let mut g0 = Gain::zeros();
    Simd.gain(&p0, &h, &r, &mut g0).expect("pd");
    let mut grp = c.benchmark_group("kalman_parts");
    grp.bench_function(BenchmarkId::new("gain/simd", 18), |b| {
        let mut g = Gain::zeros();
        b.iter(|| {
            Simd.gain(black_box(&p0), black_box(&h), black_box(&r), &mut g)
                .expect("pd")
        })
    });
    for (name, form) in [
        ("posterior_product", CovarianceForm::Joseph),
        ("posterior_factored", CovarianceForm::JosephFactored),
        ("posterior_standard", CovarianceForm::Standard),
    ] {
        grp.bench_function(BenchmarkId::new(format!("{name}/simd"), 18), |b| {
            b.iter_batched_ref(
                || p0,
                |p| {
                    Simd.posterior(p, black_box(&h), black_box(&r), black_box(&g0), form)
                        .expect("finite")
                },
                criterion::BatchSize::SmallInput,
            )
        });
    }
    grp.finish();
}

/// The `Simd` tiers side by side in one run (N = 18, M = 6): the filter's
/// predict and predict + update (Joseph product, the default form) with the
/// kernels capped at each tier the CPU has (`Simd::limit_tier`); the results
/// of the FMA tiers are identical, only the time differs. Names:
/// `simd_tiers/{predict,predict_update}/<tier>`.
fn bench_tiers(c: &mut Criterion) {
    use kestrel::estimate::SimdTier;
    let inp = inputs::<18>();
    let kf0 = Box::new(
        KalmanFilter::with_backend(SVector::<f64, 18>::zeros(), inp.p0, Simd).expect("valid"),
    );
    let mut g = c.benchmark_group("simd_tiers");
    for tier in [SimdTier::Portable, SimdTier::Avx2Fma, SimdTier::Avx512] {
        if Simd::limit_tier(Some(tier)) != tier {
            continue;
        }
        g.bench_function(format!("predict/{}", tier.as_str()), |b| {
            predict_loop(b, &kf0, &inp)
        });
        g.bench_function(format!("predict_update/{}", tier.as_str()), |b| {
            predict_update_loop(b, &kf0, &inp)
        });
    }
    Simd::limit_tier(None);
    g.finish();
}

fn benches(c: &mut Criterion) {
    bench_tiers(c);
    bench_update_parts(c);
    bench_ins(c);
    bench_size::<6>(c);
    bench_size::<9>(c);
    bench_size::<15>(c);
    bench_size::<18>(c);
    bench_size::<36>(c);
    bench_size::<72>(c);
    bench_size::<150>(c);
}

criterion_group!(estimate, benches);
criterion_main!(estimate);
