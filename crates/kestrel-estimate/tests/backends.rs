//! Every backend against the nalgebra reference: the filter operations of the
//! other tests (predict, Joseph and standard updates, the constant-velocity
//! model in the error-state filter, rejection of a bad update) on `Simd` and,
//! with feature `faer`, on `Faer`, to 1e-12 relative.

mod common;

use common::{problem, rel_err};
use kestrel_estimate::Estimator;
use kestrel_estimate::{
    Backend, ConstantVelocity, CovarianceForm, ErrorStateFilter, KalmanFilter, LinearMeasurement,
    LinearProcess, Simd,
};
use nalgebra::{SMatrix, SVector};

fn agree<const N: usize, const M: usize, B: Backend<f64>>(
    seed: u64,
    form: CovarianceForm,
    backend: B,
) {
    let p = problem::<N, M>(seed, 30);
    // A contractive transition keeps P well conditioned over the run, so that
    // the comparison measures the kernels, not the amplification of round-off
    // by an exploding covariance.
    let phi = SMatrix::<f64, N, N>::identity() * 0.9
        + (p.f - SMatrix::<f64, N, N>::identity()) * (0.3 / (N as f64).sqrt());
    let process = LinearProcess { phi, q: p.q };
    let meas = LinearMeasurement { h: p.h, r: p.r };
    let mut a = KalmanFilter::new(p.m0, p.p0)
        .expect("valid")
        .with_covariance_form(form);
    let mut b = KalmanFilter::with_backend(p.m0, p.p0, backend)
        .expect("valid")
        .with_covariance_form(form);
    for z in &p.zs {
        a.predict(&process, 1.0).expect("finite");
        b.predict(&process, 1.0).expect("finite");
        assert!(rel_err(b.covariance().as_slice(), a.covariance().as_slice()) < 1e-12);
        let ra = a.update(&meas, z).expect("update");
        let rb = b.update(&meas, z).expect("update");
        assert!(
            (ra.nis - rb.nis).abs() <= 1e-12 * ra.nis.max(1.0),
            "N={N} M={M} seed {seed} {form:?}: NIS {} vs {}",
            ra.nis,
            rb.nis
        );
    }
    let ex = rel_err(b.state().as_slice(), a.state().as_slice());
    let ep = rel_err(b.covariance().as_slice(), a.covariance().as_slice());
    assert!(
        ex < 1e-12 && ep < 1e-12,
        "N={N} M={M} seed {seed} {form:?}: {ex:e} {ep:e}"
    );
}

fn agree_on_random_linear_systems<B: Backend<f64>>(make: impl Fn() -> B) {
    for seed in 0..4 {
        for form in [
            CovarianceForm::Joseph,
            CovarianceForm::JosephFactored,
            CovarianceForm::Standard,
        ] {
            agree::<2, 1, B>(seed, form, make());
            agree::<5, 3, B>(seed, form, make());
            agree::<6, 3, B>(seed, form, make());
            agree::<9, 6, B>(seed, form, make());
            agree::<18, 6, B>(seed, form, make());
            agree::<19, 5, B>(seed, form, make());
            agree::<36, 6, B>(seed, form, make());
            // Past the sixteen 4-column blocks whose first row Simd unrolls.
            agree::<70, 6, B>(seed, form, make());
        }
    }
}

fn agree_on_the_constant_velocity_model<B: Backend<f64>>(backend: B) {
    let model = ConstantVelocity::<f64, 4>::new(0.1);
    let meas = LinearMeasurement {
        h: SMatrix::<f64, 2, 4>::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0),
        r: SMatrix::<f64, 2, 2>::identity(),
    };
    let p0 = SMatrix::<f64, 4, 4>::identity() * 10.0;
    let mut a = ErrorStateFilter::new(p0).expect("valid");
    let mut b = ErrorStateFilter::with_backend(p0, backend).expect("valid");
    for k in 0..50 {
        let z = SVector::<f64, 2>::new(k as f64, -0.5 * k as f64);
        a.predict(&model, 0.5).expect("finite");
        b.predict(&model, 0.5).expect("finite");
        a.update(&meas, &z).expect("update");
        b.update(&meas, &z).expect("update");
    }
    assert!(rel_err(b.error_state().as_slice(), a.error_state().as_slice()) < 1e-12);
    assert!(rel_err(b.covariance().as_slice(), a.covariance().as_slice()) < 1e-12);
}

fn rejects_what_nalgebra_rejects<B: Backend<f64>>(backend: B) {
    let mut b =
        KalmanFilter::with_backend(SVector::<f64, 2>::zeros(), SMatrix::identity(), backend)
            .expect("valid");
    let bad = LinearMeasurement {
        h: SMatrix::<f64, 1, 2>::new(1.0, 0.0),
        r: SMatrix::<f64, 1, 1>::new(-5.0),
    };
    let before = *b.covariance();
    assert!(b.update(&bad, &SVector::<f64, 1>::new(1.0)).is_err());
    assert_eq!(b.covariance(), &before);
}

#[test]
fn simd_and_nalgebra_agree() {
    agree_on_random_linear_systems(|| Simd);
    agree_on_the_constant_velocity_model(Simd);
    rejects_what_nalgebra_rejects(Simd);
}

/// The f32 instantiation of the `Simd` kernels tracks the f64 reference.
#[test]
fn simd_f32_tracks_f64() {
    let p = problem::<18, 6>(3, 10);
    let phi = SMatrix::<f64, 18, 18>::identity() * 0.9
        + (p.f - SMatrix::<f64, 18, 18>::identity()) * (0.3 / 18f64.sqrt());
    let mut p64 = p.p0;
    let mut p32: SMatrix<f32, 18, 18> = p.p0.cast();
    Simd.propagate(&mut p64, &phi, &p.q);
    Simd.propagate(&mut p32, &phi.cast(), &p.q.cast());
    let e = rel_err(p32.cast::<f64>().as_slice(), p64.as_slice());
    assert!(e < 1e-5, "f32 vs f64: {e:e}");
}

#[cfg(feature = "faer")]
#[test]
fn faer_and_nalgebra_agree() {
    use kestrel_estimate::Faer;
    agree_on_random_linear_systems(Faer::new);
    agree_on_the_constant_velocity_model(Faer::new());
    rejects_what_nalgebra_rejects(Faer::new());
}

/// Relative error of an f32 update's posterior against the f64 reference.
fn f32_posterior_error<B: Backend<f32>>(
    mut backend: B,
    form: CovarianceForm,
    p: &SMatrix<f64, 18, 18>,
    h: &SMatrix<f64, 6, 18>,
    r: &SMatrix<f64, 6, 6>,
) -> (f64, f64) {
    let exact = kestrel_estimate::Nalgebra
        .update(p, h, r, CovarianceForm::Joseph)
        .expect("pd")
        .covariance;
    let got = backend
        .update(&p.cast::<f32>(), &h.cast(), &r.cast(), form)
        .expect("pd")
        .covariance
        .cast::<f64>();
    let min_eig = got.symmetric_eigenvalues().min();
    let scale = exact.symmetric_eigenvalues().max();
    (rel_err(got.as_slice(), exact.as_slice()), min_eig / scale)
}

/// The Joseph form evaluated with rank-`M` factors keeps most of the explicit
/// product's accuracy where it matters: a near-perfect measurement of a
/// widely spread prior, in f32 against an f64 reference, on every backend.
/// The standard form is the control that must do far worse.
fn joseph_factored_accuracy<B: Backend<f32>>(make: impl Fn() -> B) {
    for seed in 0..8 {
        let pr = problem::<18, 6>(100 + seed, 1);
        // Prior variances spread over six decades; measurement noise 1e-8 of
        // the measured variance: K H is close to a projector.
        let d = SMatrix::<f64, 18, 18>::from_diagonal(&SVector::from_fn(|i, _| {
            10f64.powf(i as f64 / 3.0 - 3.0)
        }));
        let p = d * pr.p0 * d;
        let hph = pr.h * p * pr.h.transpose();
        let r = SMatrix::<f64, 6, 6>::from_diagonal(&hph.diagonal()) * 1e-8;
        let (product, _) = f32_posterior_error(make(), CovarianceForm::Joseph, &p, &pr.h, &r);
        let (factored, min_eig) =
            f32_posterior_error(make(), CovarianceForm::JosephFactored, &p, &pr.h, &r);
        let (standard, _) = f32_posterior_error(make(), CovarianceForm::Standard, &p, &pr.h, &r);
        assert!(
            factored < 30.0 * product && factored * 20.0 < standard,
            "seed {seed}: product {product:e} factored {factored:e} standard {standard:e}"
        );
        assert!(min_eig > -1e-6, "seed {seed}: min eigenvalue {min_eig:e}");
    }
}

#[test]
fn joseph_factored_keeps_the_products_accuracy() {
    joseph_factored_accuracy(|| Simd);
    joseph_factored_accuracy(|| kestrel_estimate::Nalgebra);
}

/// `symmetrize_into` is `src/2 + src^T/2` with the diagonal copied, for
/// sizes with and without a tail past its 4 x 4 blocks.
#[test]
fn symmetrize_into_matches_the_formula() {
    fn check<const N: usize>() {
        let s = SMatrix::<f64, N, N>::from_fn(|i, j| {
            ((i * 31 + j * 17) % 13) as f64 - 6.5 + 0.1 * i as f64
        });
        let mut d = SMatrix::<f64, N, N>::repeat(f64::NAN);
        kestrel_estimate::backend::symmetrize_into(&mut d, &s);
        for i in 0..N {
            for j in 0..N {
                let want = if i == j {
                    s[(i, i)]
                } else {
                    s[(i, j)] * 0.5 + s[(j, i)] * 0.5
                };
                assert_eq!(d[(i, j)], want, "N = {N}, ({i}, {j})");
            }
        }
    }
    check::<1>();
    check::<3>();
    check::<4>();
    check::<6>();
    check::<8>();
    check::<9>();
    check::<18>();
    check::<36>();
}

/// `mirror_lower_into` copies the lower triangle and mirrors it.
#[test]
fn mirror_lower_into_matches_the_formula() {
    fn check<const N: usize>() {
        let s = SMatrix::<f64, N, N>::from_fn(|i, j| (i * N + j) as f64);
        let mut d = SMatrix::<f64, N, N>::repeat(f64::NAN);
        kestrel_estimate::backend::mirror_lower_into(&mut d, &s);
        for i in 0..N {
            for j in 0..N {
                assert_eq!(d[(i, j)], s[(i.max(j), i.min(j))], "N = {N}, ({i}, {j})");
            }
        }
    }
    check::<1>();
    check::<3>();
    check::<6>();
    check::<18>();
}

/// `Simd`'s `commit_lower` (AVX2 intrinsics for `f64` where the CPU has
/// them) is the default's result bit for bit, for sizes with every tail past
/// the 4 x 4 blocks, and leaves `dst` alone when `src` is not finite.
#[test]
fn simd_commit_is_the_default_bit_for_bit() {
    fn check<const N: usize>() {
        let s = SMatrix::<f64, N, N>::from_fn(|i, j| {
            (((i * 31 + j * 17) % 13) as f64 - 6.5) * 1.1e-3 + 0.1 * i as f64 + 1e-310 * j as f64
        });
        let mut want = SMatrix::<f64, N, N>::repeat(f64::NAN);
        assert!(kestrel_estimate::Nalgebra.commit_lower(&mut want, &s));
        let mut got = SMatrix::<f64, N, N>::repeat(f64::NAN);
        assert!(Simd.commit_lower(&mut got, &s));
        for (g, w) in got.iter().zip(want.iter()) {
            assert_eq!(g.to_bits(), w.to_bits(), "N = {N}");
        }
        let s32 = s.map(|v| v as f32);
        let mut want32 = SMatrix::<f32, N, N>::zeros();
        let mut got32 = SMatrix::<f32, N, N>::zeros();
        assert!(kestrel_estimate::Nalgebra.commit_lower(&mut want32, &s32));
        assert!(Simd.commit_lower(&mut got32, &s32));
        assert_eq!(got32, want32, "N = {N}");
        let mut bad = s;
        bad[(N - 1, 0)] = f64::INFINITY;
        let before = got;
        assert!(!Simd.commit_lower(&mut got, &bad), "N = {N}");
        assert_eq!(got, before, "N = {N}");
    }
    check::<1>();
    check::<2>();
    check::<3>();
    check::<4>();
    check::<5>();
    check::<6>();
    check::<7>();
    check::<8>();
    check::<18>();
    check::<19>();
    check::<36>();
}
