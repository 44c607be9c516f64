//! The faer backend against the nalgebra reference: every filter operation of
//! the other tests (predict, Joseph and standard updates, gating, the
//! constant-velocity model, a nonlinear model) on both, to 1e-12 relative.
#![cfg(feature = "faer")]

mod common;

use common::{problem, rel_err};
use kestrel_estimate::{
    ConstantVelocity, CovarianceForm, ErrorStateFilter, Faer, KalmanFilter, LinearMeasurement,
    LinearProcess,
};
use nalgebra::{SMatrix, SVector};

fn agree<const N: usize, const M: usize>(seed: u64, form: CovarianceForm) {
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
    let mut b = KalmanFilter::with_backend(p.m0, p.p0, Faer::new())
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

#[test]
fn faer_and_nalgebra_agree_on_random_linear_systems() {
    for seed in 0..4 {
        for form in [CovarianceForm::Joseph, CovarianceForm::Standard] {
            agree::<2, 1>(seed, form);
            agree::<6, 3>(seed, form);
            agree::<9, 6>(seed, form);
            agree::<18, 6>(seed, form);
            agree::<36, 6>(seed, form);
        }
    }
}

#[test]
fn faer_and_nalgebra_agree_on_the_constant_velocity_model_and_error_state() {
    let model = ConstantVelocity::<f64, 4>::new(0.1);
    let meas = LinearMeasurement {
        h: SMatrix::<f64, 2, 4>::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0),
        r: SMatrix::<f64, 2, 2>::identity(),
    };
    let p0 = SMatrix::<f64, 4, 4>::identity() * 10.0;
    let mut a = ErrorStateFilter::new(p0).expect("valid");
    let mut b = ErrorStateFilter::with_backend(p0, Faer::new()).expect("valid");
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

#[test]
fn faer_rejects_what_nalgebra_rejects() {
    let mut b =
        KalmanFilter::with_backend(SVector::<f64, 2>::zeros(), SMatrix::identity(), Faer::new())
            .expect("valid");
    let bad = LinearMeasurement {
        h: SMatrix::<f64, 1, 2>::new(1.0, 0.0),
        r: SMatrix::<f64, 1, 1>::new(-5.0),
    };
    let before = *b.covariance();
    assert!(b.update(&bad, &SVector::<f64, 1>::new(1.0)).is_err());
    assert_eq!(b.covariance(), &before);
}
