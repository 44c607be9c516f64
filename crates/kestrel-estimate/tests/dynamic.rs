//! The run-time-sized filter: equal to the const-generic one, nalgebra and
//! faer backends equal to each other, N = 300 on an ordinary 2 MiB thread,
//! and the size checks a run-time size needs.

use kestrel_estimate::dynamic::{
    DynBackend, DynKalmanFilter, DynLinearMeasurement, DynLinearProcess, DynNalgebra,
};
use kestrel_estimate::nalgebra::{DMatrix, DVector, SMatrix, SVector};
use kestrel_estimate::{
    CovarianceForm, EstimateError, Estimator, Gate, KalmanFilter, LinearMeasurement, LinearProcess,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const M: usize = 6;

struct Problem {
    phi: DMatrix<f64>,
    q: DMatrix<f64>,
    h: DMatrix<f64>,
    r: DMatrix<f64>,
    p0: DMatrix<f64>,
    zs: Vec<DVector<f64>>,
}

fn problem(n: usize, steps: usize, seed: u64) -> Problem {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut random =
        |r: usize, c: usize| DMatrix::from_fn(r, c, |_, _| rng.random_range(-1.0..1.0));
    let spd = |a: DMatrix<f64>| {
        let k = a.nrows();
        &a * a.transpose() + DMatrix::identity(k, k) * k as f64
    };
    let phi = DMatrix::identity(n, n) * 0.95 + random(n, n) * (0.05 / n as f64);
    let q = spd(random(n, n)) * 1e-3;
    let h = random(M, n);
    let r = spd(random(M, M));
    let p0 = spd(random(n, n));
    let zs = (0..steps)
        .map(|_| random(M, 1).column(0).into_owned())
        .collect();
    Problem {
        phi,
        q,
        h,
        r,
        p0,
        zs,
    }
}

fn run_dyn<B: DynBackend<f64>>(
    pr: &Problem,
    backend: B,
    form: CovarianceForm,
) -> DynKalmanFilter<f64, B> {
    let n = pr.p0.nrows();
    let process = DynLinearProcess::new(pr.phi.clone(), pr.q.clone()).expect("valid");
    let sensor = DynLinearMeasurement::new(pr.h.clone(), pr.r.clone()).expect("valid");
    let mut kf = DynKalmanFilter::with_backend(DVector::zeros(n), pr.p0.clone(), backend)
        .expect("valid")
        .with_covariance_form(form);
    for z in &pr.zs {
        kf.predict(&process, 1.0).expect("finite");
        let rep = kf.update(&sensor, z).expect("pd");
        assert!(rep.accepted && rep.nis.is_finite());
    }
    kf
}

#[test]
fn dynamic_filter_equals_the_const_generic_filter_in_every_form() {
    const N: usize = 18;
    let pr = problem(N, 40, 1);
    let process = LinearProcess {
        phi: SMatrix::<f64, N, N>::from_column_slice(pr.phi.as_slice()),
        q: SMatrix::<f64, N, N>::from_column_slice(pr.q.as_slice()),
    };
    let sensor = LinearMeasurement {
        h: SMatrix::<f64, M, N>::from_column_slice(pr.h.as_slice()),
        r: SMatrix::<f64, M, M>::from_column_slice(pr.r.as_slice()),
    };
    for form in [
        CovarianceForm::Joseph,
        CovarianceForm::JosephFactored,
        CovarianceForm::Standard,
    ] {
        let mut kf = KalmanFilter::new(
            SVector::<f64, N>::zeros(),
            SMatrix::<f64, N, N>::from_column_slice(pr.p0.as_slice()),
        )
        .expect("valid")
        .with_covariance_form(form);
        let mut last = None;
        for z in &pr.zs {
            kf.predict(&process, 1.0).expect("finite");
            last = Some(
                kf.update(&sensor, &SVector::<f64, M>::from_column_slice(z.as_slice()))
                    .expect("pd"),
            );
        }
        let dk = run_dyn(&pr, DynNalgebra::new(), form);
        let scale = kf.covariance().amax();
        let dp =
            (DMatrix::from_column_slice(N, N, kf.covariance().as_slice()) - dk.covariance()).amax();
        let dx = (DVector::from_column_slice(kf.state().as_slice()) - dk.state()).amax();
        assert!(dp < 1e-12 * scale.max(1.0), "{form:?}: P differs by {dp:e}");
        assert!(dx < 1e-10, "{form:?}: x differs by {dx:e}");
        assert!(last.expect("ran").nis.is_finite());
    }
}

#[test]
fn three_hundred_states_run_on_a_2_mib_thread() {
    let handle = std::thread::Builder::new()
        .stack_size(2 << 20)
        .spawn(|| {
            let pr = problem(300, 3, 2);
            let kf = run_dyn(&pr, DynNalgebra::new(), CovarianceForm::Joseph);
            let p = kf.covariance();
            assert_eq!(p.shape(), (300, 300));
            assert!(p.iter().all(|v| v.is_finite()));
            assert_eq!(*p, p.transpose(), "P is kept exactly symmetric");
            // The updates took information in: the trace fell below the
            // prior's propagated trace.
            assert!(p.trace() < pr.p0.trace());
            #[cfg(feature = "faer")]
            {
                let kf2 = run_dyn(
                    &pr,
                    kestrel_estimate::dynamic::DynFaer,
                    CovarianceForm::Joseph,
                );
                let d = (kf.covariance() - kf2.covariance()).amax() / p.amax();
                assert!(d < 1e-12, "nalgebra vs faer differ by {d:e} (relative)");
                let dx = (kf.state() - kf2.state()).amax();
                assert!(dx < 1e-10, "states differ by {dx:e}");
            }
        })
        .expect("spawn");
    handle.join().expect("N = 300 must run on a 2 MiB thread");
}

#[test]
fn sizes_are_checked_and_a_failed_call_changes_nothing() {
    let n = 4;
    let mut kf = DynKalmanFilter::new(DVector::zeros(n), DMatrix::identity(n, n)).expect("valid");
    let wrong_process = DynLinearProcess::new(DMatrix::identity(3, 3), DMatrix::identity(3, 3))
        .expect("a valid 3-state model");
    assert!(matches!(
        kf.predict(&wrong_process, 1.0),
        Err(EstimateError::DimensionMismatch {
            expected: 4,
            got: 3,
            ..
        })
    ));
    let sensor =
        DynLinearMeasurement::new(DMatrix::identity(2, n), DMatrix::identity(2, 2)).expect("valid");
    let before = (kf.state().clone(), kf.covariance().clone());
    assert!(matches!(
        kf.update(&sensor, &DVector::zeros(3)),
        Err(EstimateError::DimensionMismatch { .. })
    ));
    assert!(matches!(
        kf.update(&sensor, &DVector::from_element(2, f64::NAN)),
        Err(EstimateError::NonFinite { .. })
    ));
    assert_eq!((kf.state().clone(), kf.covariance().clone()), before);
    assert!(matches!(
        DynLinearProcess::<f64>::new(DMatrix::identity(3, 3), DMatrix::identity(2, 2)),
        Err(EstimateError::DimensionMismatch { .. })
    ));
    assert!(matches!(
        DynKalmanFilter::new(DVector::<f64>::zeros(3), DMatrix::identity(4, 4)),
        Err(EstimateError::DimensionMismatch { .. })
    ));
    assert!(DynKalmanFilter::new(DVector::<f64>::zeros(0), DMatrix::zeros(0, 0)).is_err());
    // The gate: an outlier is rejected and P is untouched.
    kf.set_gate(Gate::Probability(0.999));
    let rep = kf
        .update(&sensor, &DVector::from_element(2, 1e3))
        .expect("finite");
    assert!(!rep.accepted && rep.gate_threshold.is_some());
    assert_eq!((kf.state().clone(), kf.covariance().clone()), before);
}

#[test]
fn the_const_filter_is_still_an_estimator_for_generic_code() {
    // Compile-time check that both filters serve generic code through their
    // own APIs (the dynamic one is not an `Estimator<T, N>`: N is a value).
    fn trace<E: Estimator<f64, 2>>(e: &E) -> f64 {
        e.covariance().trace()
    }
    let kf = KalmanFilter::new(SVector::<f64, 2>::zeros(), SMatrix::identity()).expect("valid");
    assert_eq!(trace(&kf), 2.0);
}
