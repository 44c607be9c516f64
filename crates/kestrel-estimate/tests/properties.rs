//! Property tests of the Kalman filter over random sizes and random SPD inputs.
//!
//! Each property runs 256 proptest cases from a fixed seed; each case draws a size pair (N, M)
//! from a fixed list and a seed for the random matrices, so sizes are random too.

use kestrel_estimate::Estimator;
use kestrel_estimate::{
    CovarianceForm, EstimateError, KalmanFilter, LinearMeasurement, LinearProcess,
};
use nalgebra::{DMatrix, SMatrix, SVector};
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn mat<const R: usize, const C: usize>(rng: &mut ChaCha8Rng) -> SMatrix<f64, R, C> {
    SMatrix::from_fn(|_, _| rng.random_range(-1.0..1.0))
}

/// A random SPD matrix with condition number up to about `10^spread`.
fn spd<const N: usize>(rng: &mut ChaCha8Rng, scale: f64, spread: f64) -> SMatrix<f64, N, N> {
    let a = mat::<N, N>(rng);
    let q = DMatrix::from_column_slice(N, N, a.as_slice()).qr().q();
    let q = SMatrix::<f64, N, N>::from_column_slice(q.as_slice());
    let d = SVector::<f64, N>::from_fn(|_, _| 10f64.powf(rng.random_range(-spread..=0.0)));
    q * SMatrix::from_diagonal(&d) * q.transpose() * scale
}

fn assert_symmetric_psd<const N: usize>(p: &SMatrix<f64, N, N>) -> Result<(), TestCaseError> {
    prop_assert_eq!(p, &p.transpose(), "P not exactly symmetric");
    let min_eig = DMatrix::from_column_slice(N, N, p.as_slice())
        .symmetric_eigenvalues()
        .min();
    let scale = p.amax().max(f64::MIN_POSITIVE);
    prop_assert!(
        min_eig >= -1e-10 * scale,
        "min eigenvalue {min_eig} of P (scale {scale})"
    );
    Ok(())
}

struct Case<const N: usize, const M: usize> {
    kf: KalmanFilter<f64, N>,
    process: LinearProcess<f64, N>,
    meas: LinearMeasurement<f64, N, M>,
    z: SVector<f64, M>,
}

fn case<const N: usize, const M: usize>(seed: u64, log_scale: f64) -> Case<N, M> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let scale = 10f64.powf(log_scale);
    let x0 = SVector::<f64, N>::from_fn(|_, _| rng.random_range(-1.0..1.0));
    let p0 = spd::<N>(&mut rng, scale, 4.0);
    let process = LinearProcess {
        phi: mat::<N, N>(&mut rng) * 1.5,
        q: spd::<N>(&mut rng, scale * 1e-2, 3.0),
    };
    let meas = LinearMeasurement {
        h: mat::<M, N>(&mut rng),
        r: spd::<M>(&mut rng, scale, 3.0),
    };
    let z = SVector::<f64, M>::from_fn(|_, _| rng.random_range(-1.0..1.0) * scale.sqrt());
    Case {
        kf: KalmanFilter::new(x0, p0).expect("valid initial covariance"),
        process,
        meas,
        z,
    }
}

fn psd_after_every_step<const N: usize, const M: usize>(
    seed: u64,
    log_scale: f64,
) -> Result<(), TestCaseError> {
    let Case {
        mut kf,
        process,
        meas,
        z,
    } = case::<N, M>(seed, log_scale);
    for form in [
        CovarianceForm::Joseph,
        CovarianceForm::JosephFactored,
        CovarianceForm::Standard,
    ] {
        let mut kf = kf.clone().with_covariance_form(form);
        for _ in 0..5 {
            kf.predict(&process, 1.0).expect("finite");
            assert_symmetric_psd(kf.covariance())?;
            let report = kf.update(&meas, &z).expect("update");
            prop_assert!(report.nis >= 0.0);
            assert_symmetric_psd(kf.covariance())?;
        }
    }
    kf.predict(&process, 0.0).expect("dt = 0 is valid");
    assert_symmetric_psd(kf.covariance())?;
    Ok(())
}

fn joseph_equals_standard<const N: usize, const M: usize>(
    seed: u64,
    log_scale: f64,
) -> Result<(), TestCaseError> {
    let c = case::<N, M>(seed, log_scale);
    let mut joseph = c.kf.clone().with_covariance_form(CovarianceForm::Joseph);
    let mut standard = c.kf.clone().with_covariance_form(CovarianceForm::Standard);
    joseph.predict(&c.process, 1.0).expect("finite");
    standard.predict(&c.process, 1.0).expect("finite");
    let rj = joseph.update(&c.meas, &c.z).expect("update");
    let rs = standard.update(&c.meas, &c.z).expect("update");
    prop_assert_eq!(joseph.state(), standard.state());
    prop_assert_eq!(rj.nis, rs.nis);
    let scale = joseph.covariance().amax();
    let diff = (joseph.covariance() - standard.covariance()).amax();
    // Both are exact for the optimal gain; they differ by round-off amplified by
    // the conditioning of S (condition numbers up to 1e4 here).
    prop_assert!(
        diff <= 1e-8 * scale,
        "Joseph vs standard differ by {diff} (scale {scale})"
    );
    Ok(())
}

fn bits<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> Vec<u64> {
    m.iter().map(|v| v.to_bits()).collect()
}

fn invalid_input_leaves_filter_unchanged<const N: usize, const M: usize>(
    seed: u64,
    log_scale: f64,
    which: usize,
) -> Result<(), TestCaseError> {
    let Case {
        mut kf,
        process,
        meas,
        z,
    } = case::<N, M>(seed, log_scale);
    kf.predict(&process, 1.0).expect("finite");
    let (x_before, p_before) = (bits(kf.state()), bits(kf.covariance()));
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
    let i = rng.random_range(0..M);
    let err = match which {
        0 => {
            let mut bad = z;
            bad[i] = f64::NAN;
            kf.update(&meas, &bad).expect_err("NaN measurement")
        }
        1 => {
            let mut bad = z;
            bad[i] = f64::INFINITY;
            kf.update(&meas, &bad).expect_err("infinite measurement")
        }
        2 => {
            // R so negative that S = H P H^T + R cannot be positive definite.
            let bad = LinearMeasurement {
                h: meas.h,
                r: -SMatrix::<f64, M, M>::identity() * (1.0 + 1e3 * kf.covariance().amax()),
            };
            let e = kf.update(&bad, &z).expect_err("indefinite S");
            prop_assert_eq!(&e, &EstimateError::InnovationNotPositiveDefinite);
            e
        }
        3 => {
            let mut bad = meas.clone();
            bad.h[(i, 0)] = f64::NAN;
            kf.update(&bad, &z).expect_err("NaN in H")
        }
        4 => kf.predict(&process, -1.0).expect_err("negative dt"),
        5 => kf.predict(&process, f64::NAN).expect_err("NaN dt"),
        _ => {
            let mut bad = process.clone();
            bad.q[(0, 0)] = f64::NAN;
            kf.predict(&bad, 1.0).expect_err("NaN in Q")
        }
    };
    prop_assert!(!err.to_string().is_empty());
    prop_assert_eq!(bits(kf.state()), x_before);
    prop_assert_eq!(bits(kf.covariance()), p_before);
    Ok(())
}

/// Run `$f::<N, M>(args)` for the size pair picked by `$idx`.
macro_rules! dispatch {
    ($idx:expr, $f:ident ( $($arg:expr),* )) => {
        match $idx {
            0 => $f::<1, 1>($($arg),*),
            1 => $f::<2, 1>($($arg),*),
            2 => $f::<3, 2>($($arg),*),
            3 => $f::<4, 4>($($arg),*),
            4 => $f::<6, 3>($($arg),*),
            5 => $f::<9, 6>($($arg),*),
            6 => $f::<15, 6>($($arg),*),
            _ => $f::<18, 6>($($arg),*),
        }
    };
}

proptest! {
    #![proptest_config(ProptestConfig { rng_seed: proptest::test_runner::RngSeed::Fixed(1), ..ProptestConfig::with_cases(256) })]

    #[test]
    fn covariance_stays_symmetric_psd(size in 0usize..8, seed in any::<u64>(), log_scale in -4.0f64..4.0) {
        dispatch!(size, psd_after_every_step(seed, log_scale))?;
    }

    #[test]
    fn joseph_and_standard_agree_for_optimal_gain(size in 0usize..8, seed in any::<u64>(), log_scale in -4.0f64..4.0) {
        dispatch!(size, joseph_equals_standard(seed, log_scale))?;
    }

    #[test]
    fn invalid_input_leaves_filter_bit_for_bit_unchanged(size in 0usize..8, seed in any::<u64>(), log_scale in -4.0f64..4.0, which in 0usize..7) {
        dispatch!(size, invalid_input_leaves_filter_unchanged(seed, log_scale, which))?;
    }
}
