//! The 9 navigation error states of the INS model against the nonlinear
//! mechanization, by finite differences: the test the source paper's defects
//! (wrong signs, mis-indexed entries, C_n^b for C_b^n) would fail.
//!
//! For a random nominal state (|lat| <= 80 deg, speed <= 100 m/s, any attitude,
//! rates up to 0.5 rad/s, accelerations up to 5 m/s^2) each error state `j` is
//! perturbed alone by `+-eps_j`, the perturbed and nominal states are mechanized
//! over one step `dt = 0.01 s`, and the numerical transition column
//! `(dx(dt) - dx(0)) / (eps_j dt)` (central in `eps`, so O(eps) cancels) is
//! compared with column `j` of the continuous `F` (`Phi = I + F dt`).
//! Errors are "computed minus true": `C(computed) = exp(-[phi x]) C(true)`.
//!
//! Tolerance per entry: `|J_ij - F_ij| <= 1e-2 max_{i' in block} |F_i'j|
//! + 2 (|F| |F|)_ij dt + floor_ij`. The middle term bounds the O(dt) part of a
//! one-step map, whose exact form depends on the order of the discrete
//! algorithm (the velocity update uses the attitude at the start of the step,
//! so attitude errors reach velocity only at first order) and on the drift of
//! the linearisation point within the step: it is bounded by, not equal to,
//! `(F dt)^2 / 2`. The floor is ten units of round-off of the
//! differenced state component divided by `2 eps_j dt` (see `ULP`).

use kestrel_estimate::ProcessModel;
use kestrel_nav::attitude::{quat_from_euler, quat_from_rotvec};
use kestrel_nav::imu::ImuIncrement;
use kestrel_nav::mechanization::{NavState, mechanize};
use kestrel_nav::model::{
    Discretization, Ins15, Ins18, Ins21, InsErrorModel, InsNoise, Linearization,
};
use nalgebra::{SMatrix, SVector, Vector3};
use proptest::prelude::*;

const DT: f64 = 0.01;
/// Perturbation per state: phi (rad), dv (m/s), dL, dlambda (rad), dh (m).
const EPS: [f64; 9] = [1e-4, 1e-4, 1e-4, 1e-2, 1e-2, 1e-2, 1e-6, 1e-6, 10.0];
/// Round-off of each differenced state component: attitude (rad), velocity
/// (m/s, up to 100), latitude/longitude (rad; the mechanized position is a
/// sum of several terms, so a few ulp of 1 rad), height (m, up to 5 km).
const ULP: [f64; 9] = [
    1e-15, 1e-15, 1e-15, 2e-14, 2e-14, 2e-14, 1e-15, 1e-15, 1e-12,
];

fn error_between(p: &NavState, n: &NavState) -> SVector<f64, 9> {
    // exp(-phi) = C_p C_n^T
    let phi = -(p.q_nb * n.q_nb.inverse()).scaled_axis();
    let dv = p.vel - n.vel;
    SVector::<f64, 9>::from_column_slice(&[
        phi[0],
        phi[1],
        phi[2],
        dv[0],
        dv[1],
        dv[2],
        p.lat - n.lat,
        p.lon - n.lon,
        p.h - n.h,
    ])
}

fn perturb(n: &NavState, j: usize, e: f64) -> NavState {
    let mut p = *n;
    match j {
        0..=2 => {
            let mut phi = Vector3::zeros();
            phi[j] = e;
            p.q_nb = quat_from_rotvec(&(-phi)) * n.q_nb;
        }
        3..=5 => p.vel[j - 3] += e,
        6 => p.lat += e,
        7 => p.lon += e,
        _ => p.h += e,
    }
    p
}

fn numerical_f(n: &NavState, inc: &ImuIncrement) -> SMatrix<f64, 9, 9> {
    let zero = Vector3::zeros();
    let n1 = mechanize(n, inc, &zero, &zero);
    let mut j_num = SMatrix::<f64, 9, 9>::zeros();
    for j in 0..9 {
        // Central differences in the perturbation cancel the O(eps) terms.
        let pp = mechanize(&perturb(n, j, EPS[j]), inc, &zero, &zero);
        let pm = mechanize(&perturb(n, j, -EPS[j]), inc, &zero, &zero);
        let dxp = error_between(&pp, &n1);
        let dxm = error_between(&pm, &n1);
        let mut d0 = SVector::<f64, 9>::zeros();
        d0[j] = EPS[j];
        let col = ((dxp - d0) - (dxm + d0)) / (2.0 * EPS[j] * DT);
        j_num.set_column(j, &col);
    }
    j_num
}

fn linearization(n: &NavState, inc: &ImuIncrement) -> Linearization {
    let c = n.q_nb.to_rotation_matrix().into_inner();
    // Specific force with the rotational compensation: the mid-interval force.
    let dv = inc.dv + inc.dtheta.cross(&inc.dv) * 0.5;
    Linearization {
        lat: n.lat,
        h: n.h,
        vel: n.vel,
        c_bn: c,
        f_n: c * (dv / inc.dt),
        omega_b: inc.dtheta / inc.dt,
    }
}

/// Row-block scales to compare mixed units: attitude rows in rad/s, velocity
/// rows in m/s^2, position rows in rad/s (lat, lon) and m/s (h), each per unit
/// of the perturbed state.
fn check(n: &NavState, inc: &ImuIncrement, f: &SMatrix<f64, 9, 9>) -> Result<(), String> {
    let j_num = numerical_f(n, inc);
    let fabs = f.abs();
    let odt = fabs * fabs * (2.0 * DT);
    for j in 0..9 {
        for blk in 0..3 {
            let rows = blk * 3..blk * 3 + 3;
            let scale = rows.clone().map(|i| f[(i, j)].abs()).fold(0.0, f64::max);
            for i in rows {
                // Attitude rows also get 0.1 % of the earth rate absolute: the
                // discrete attitude update evaluates the navigation-frame rate at
                // the interval midpoint, a second-order effect that reaches a few
                // 1e-8 rad/s near the poles at high speed.
                let floor = 10.0 * ULP[i] / (2.0 * EPS[j] * DT)
                    + if i < 3 {
                        1e-3 * kestrel_nav::earth::OMEGA_IE
                    } else {
                        0.0
                    };
                let err = (j_num[(i, j)] - f[(i, j)]).abs();
                if err > 1e-2 * scale + odt[(i, j)] + floor {
                    return Err(format!(
                        "F[{i}][{j}]: analytic {:e}, finite difference {:e} (err {err:e}, block scale {scale:e}, O(dt) bound {:e}, floor {floor:e})",
                        f[(i, j)],
                        j_num[(i, j)],
                        odt[(i, j)]
                    ));
                }
            }
        }
    }
    Ok(())
}

fn nominal(lat: f64, speed: f64, dir: (f64, f64), rpy: (f64, f64, f64), h: f64) -> NavState {
    let v = Vector3::new(
        dir.0.cos() * dir.1.cos(),
        dir.0.sin() * dir.1.cos(),
        dir.1.sin(),
    ) * speed;
    NavState {
        t: 0.0,
        lat,
        lon: 1.0,
        h,
        vel: v,
        q_nb: quat_from_euler(rpy.0, rpy.1, rpy.2),
    }
}

proptest! {
    #![proptest_config(ProptestConfig { rng_seed: proptest::test_runner::RngSeed::Fixed(2), ..ProptestConfig::with_cases(2048) })]

    #[test]
    fn nav_error_states_match_the_mechanization(
        lat in -80f64..80.0,
        speed in 0f64..100.0,
        az in 0f64..std::f64::consts::TAU, el in -0.3f64..0.3,
        roll in -3.1f64..3.1, pitch in -1.5f64..1.5, yaw in 0f64..std::f64::consts::TAU,
        h in -100f64..5000.0,
        w in prop::array::uniform3(-0.5f64..0.5),
        a in prop::array::uniform3(-5.0f64..5.0),
    ) {
        let n = nominal(lat.to_radians(), speed, (az, el), (roll, pitch, yaw), h);
        let c = n.q_nb.to_rotation_matrix().into_inner();
        // Specific force: gravity reaction plus a random acceleration.
        let f_b = c.transpose() * Vector3::new(0.0, 0.0, 9.8) + Vector3::from(a);
        let inc = ImuIncrement { t: DT, dt: DT, dtheta: Vector3::from(w) * DT, dv: f_b * DT };
        let f = Ins18::nav_block(&linearization(&n, &inc));
        if let Err(e) = check(&n, &inc, &f) {
            return Err(TestCaseError::fail(e));
        }
    }
}

/// The same harness rejects the paper's sign of the specific-force coupling
/// and an F_N with the transport-rate terms left out: the test can fail.
#[test]
fn the_harness_catches_wrong_entries() {
    let n = nominal(0.7, 30.0, (0.3, 0.0), (0.1, 0.05, 1.2), 200.0);
    let c = n.q_nb.to_rotation_matrix().into_inner();
    let f_b = c.transpose() * Vector3::new(0.0, 0.0, 9.8) + Vector3::new(1.0, 0.5, -0.2);
    let inc = ImuIncrement {
        t: DT,
        dt: DT,
        dtheta: Vector3::new(0.1, -0.2, 0.3) * DT,
        dv: f_b * DT,
    };
    let good = Ins18::nav_block(&linearization(&n, &inc));
    assert!(
        check(&n, &inc, &good).is_ok(),
        "{:?}",
        check(&n, &inc, &good)
    );
    let mut flipped = good;
    for i in 3..6 {
        for j in 0..3 {
            flipped[(i, j)] = -flipped[(i, j)];
        }
    }
    assert!(check(&n, &inc, &flipped).is_err());
    let mut wrong = good;
    wrong[(0, 4)] *= 2.0; // a wrong factor on 1/(R_M + h)
    assert!(check(&n, &inc, &wrong).is_err());
    let mut wrong = good;
    wrong[(2, 6)] = 0.0; // drop w cos L + vE sec^2 L / (R_N + h)
    assert!(check(&n, &inc, &wrong).is_err());
}

/// The sensor-error columns: a gyro bias enters attitude as `-C_b^n`, an
/// accelerometer bias enters velocity as `+C_b^n` (the paper's F_S prints
/// `C_n^b` in the accelerometer block: defect 3).
#[test]
fn sensor_error_columns_match_the_mechanization() {
    let n = nominal(0.5, 20.0, (1.0, 0.0), (0.3, -0.2, 2.0), 50.0);
    let c = n.q_nb.to_rotation_matrix().into_inner();
    let f_b = c.transpose() * Vector3::new(0.0, 0.0, 9.8);
    let w = Vector3::new(0.05, 0.02, -0.1);
    let zero = Vector3::zeros();
    let inc = ImuIncrement {
        t: DT,
        dt: DT,
        dtheta: w * DT,
        dv: f_b * DT,
    };
    let noise = InsNoise {
        gyro_arw: 0.0,
        accel_vrw: 0.0,
        gyro_gm: (0.0, 0.0),
        accel_gm: (0.0, 0.0),
        gyro_bias_rw: 0.0,
        gyro_scale_gm: (0.0, 0.0),
        accel_scale_gm: (0.0, 0.0),
    };
    let model =
        InsErrorModel::<18>::new(linearization(&n, &inc), noise, Discretization::FirstOrder);
    let (f, _) = model.continuous();
    let n1 = mechanize(&n, &inc, &zero, &zero);
    for axis in 0..3 {
        // Gyro bias: the computed solution integrates the measured (true + b) rate.
        let mut b = Vector3::zeros();
        b[axis] = 1e-5;
        let pg = mechanize(
            &n,
            &ImuIncrement {
                dtheta: (w + b) * DT,
                ..inc
            },
            &zero,
            &zero,
        );
        let pa = mechanize(
            &n,
            &ImuIncrement {
                dv: (f_b + b) * DT,
                ..inc
            },
            &zero,
            &zero,
        );
        let jg = error_between(&pg, &n1) / (1e-5 * DT);
        let ja = error_between(&pa, &n1) / (1e-5 * DT);
        for i in 0..3 {
            assert!(
                (jg[i] - f[(i, 9 + axis)]).abs() < 1e-3,
                "gyro const col {axis} row {i}: {} vs {}",
                jg[i],
                f[(i, 9 + axis)]
            );
            assert!((jg[i] - f[(i, 12 + axis)]).abs() < 1e-3);
            assert!(
                (ja[3 + i] - f[(3 + i, 15 + axis)]).abs() < 1e-3,
                "accel col {axis} row {i}: {} vs {}",
                ja[3 + i],
                f[(3 + i, 15 + axis)]
            );
        }
    }
    // The 15-state model shares the navigation block and its sensor columns.
    let m15 = InsErrorModel::<15>::new(model.at, noise, Discretization::FirstOrder);
    let (f15, _) = m15.continuous();
    assert_eq!(f15.fixed_view::<9, 9>(0, 0), f.fixed_view::<9, 9>(0, 0));
    assert_eq!(f15.fixed_view::<3, 3>(0, 9), f.fixed_view::<3, 3>(0, 12));
    assert_eq!(f15.fixed_view::<3, 3>(3, 12), f.fixed_view::<3, 3>(3, 15));
    let _ = Ins15::LAYOUT;
    // The 21-state model: the 15's first 15 columns, then the scale factors.
    let m21 = InsErrorModel::<21>::new(model.at, noise, Discretization::FirstOrder);
    let (f21, _) = m21.continuous();
    assert_eq!(
        f21.fixed_view::<15, 15>(0, 0),
        f15.fixed_view::<15, 15>(0, 0)
    );
}

/// The 21-state model's scale-factor columns against the mechanization: a
/// gyro measuring `(1 + s) omega` and an accelerometer measuring `(1 + s) f`
/// move attitude by `-C_b^n diag(omega) s` and velocity by `C_b^n diag(f) s`
/// per second, to finite-difference accuracy, for a rotating, accelerating
/// nominal; and the harness sees a sign flip or a missing `diag` (the
/// columns would then be the bias columns).
#[test]
fn scale_factor_columns_match_the_mechanization() {
    let n = nominal(0.4, 15.0, (0.7, 0.02), (0.2, -0.1, 1.1), 80.0);
    let c = n.q_nb.to_rotation_matrix().into_inner();
    let f_b = c.transpose() * Vector3::new(0.0, 0.0, 9.8) + Vector3::new(1.5, -0.8, 0.4);
    let w = Vector3::new(0.3, -0.2, 0.5);
    let zero = Vector3::zeros();
    let inc = ImuIncrement {
        t: DT,
        dt: DT,
        dtheta: w * DT,
        dv: f_b * DT,
    };
    let noise = InsNoise::from_spec(&kestrel_nav::imu::ImuSpec::paper_vehicle());
    let model = Ins21::new(linearization(&n, &inc), noise, Discretization::FirstOrder);
    let lay = Ins21::LAYOUT;
    let (gs, as_) = (
        lay.gyro_scale.expect("gyro scale"),
        lay.accel_scale.expect("accel scale"),
    );
    assert_eq!((gs, as_), (15, 18));
    let (f, _) = model.continuous();
    let n1 = mechanize(&n, &inc, &zero, &zero);
    let e = 1e-4;
    for axis in 0..3 {
        let mut s = Vector3::zeros();
        s[axis] = e;
        let pg = mechanize(
            &n,
            &ImuIncrement {
                dtheta: (w + w.component_mul(&s)) * DT,
                ..inc
            },
            &zero,
            &zero,
        );
        let pa = mechanize(
            &n,
            &ImuIncrement {
                dv: (f_b + f_b.component_mul(&s)) * DT,
                ..inc
            },
            &zero,
            &zero,
        );
        let jg = error_between(&pg, &n1) / (e * DT);
        let ja = error_between(&pa, &n1) / (e * DT);
        // Within 3 % of the column: the O(dt) part of a one-step map at
        // 0.6 rad/s (the mechanization compensates the increment's rotation
        // and sculling; the model takes the mid-interval force); a wrong
        // sign, a bias column in its place or a missing diag factor is off
        // by 50 % or more.
        let col_g = f.fixed_view::<3, 1>(0, gs + axis).amax();
        let col_a = f.fixed_view::<3, 1>(3, as_ + axis).amax();
        for i in 0..3 {
            let (want_g, want_a) = (f[(i, gs + axis)], f[(3 + i, as_ + axis)]);
            assert!(
                (jg[i] - want_g).abs() < 3e-2 * col_g,
                "gyro scale col {axis} row {i}: {} vs {want_g}",
                jg[i]
            );
            assert!(
                (ja[3 + i] - want_a).abs() < 3e-2 * col_a,
                "accel scale col {axis} row {i}: {} vs {want_a}",
                ja[3 + i]
            );
            // Not the bias columns: the diag(omega), diag(f) factors matter.
            assert!((f[(i, gs + axis)] - f[(i, 9 + axis)] * w[axis]).abs() < 1e-15);
            // (The model's body force is the mid-interval one it was
            // linearised with.)
            let fb_lin = c.transpose() * model.at.f_n;
            assert!((f[(3 + i, as_ + axis)] - f[(3 + i, 12 + axis)] * fb_lin[axis]).abs() < 1e-12);
        }
        // The error a scale factor makes is far from what a unit bias would
        // (the harness can tell them apart).
        assert!((jg.fixed_rows::<3>(0) - f.fixed_view::<3, 1>(0, 9 + axis)).norm() > 0.1);
    }
    // Gauss-Markov scale factors: -1/T on the diagonal, 2 sigma^2 / T drive.
    let (sg, tg) = noise.gyro_scale_gm;
    assert!((f[(gs, gs)] + 1.0 / tg).abs() < 1e-18);
    let (_, gqg) = model.continuous();
    assert!((gqg[(gs, gs)] - 2.0 * sg * sg / tg).abs() < 1e-24);
}

/// Discrete noise is symmetric PSD and the transition is I + F dt.
#[test]
fn discretisation() {
    let n = nominal(0.5, 20.0, (1.0, 0.0), (0.3, -0.2, 2.0), 50.0);
    let c = n.q_nb.to_rotation_matrix().into_inner();
    let lin = Linearization {
        lat: n.lat,
        h: n.h,
        vel: n.vel,
        c_bn: c,
        f_n: Vector3::new(0.1, 0.2, 9.8),
        omega_b: Vector3::new(0.01, -0.02, 0.1),
    };
    let noise = InsNoise::from_spec(&kestrel_nav::imu::ImuSpec::paper_vehicle());
    let m = Ins18::new(lin, noise, Discretization::FirstOrder);
    let x = SVector::<f64, 18>::zeros();
    let (f, _) = m.continuous();
    assert_eq!(
        m.transition(&x, 0.01),
        SMatrix::<f64, 18, 18>::identity() + f * 0.01
    );
    let m2 = Ins18::new(lin, noise, Discretization::SecondOrder);
    let d = m2.transition(&x, 0.01) - m.transition(&x, 0.01);
    assert!((d - f * f * 0.5e-4).amax() < 1e-15);
    let q = m.noise(&x, 0.01);
    assert_eq!(q, q.transpose());
    let eig = nalgebra::DMatrix::from_column_slice(18, 18, q.as_slice()).symmetric_eigenvalues();
    assert!(eig.min() >= -1e-14 * q.amax(), "Q not PSD: {:e}", eig.min());
}

/// The structured covariance propagation of the INS models equals the dense
/// `Phi P Phi^T + Q` (1e-12 relative), for both sizes and discretisations.
#[test]
fn structured_propagation_equals_dense() {
    use kestrel_estimate::{Backend, Nalgebra};
    let n = nominal(0.6, 25.0, (0.4, 0.05), (0.1, -0.05, 2.5), 300.0);
    let c = n.q_nb.to_rotation_matrix().into_inner();
    let lin = Linearization {
        lat: n.lat,
        h: n.h,
        vel: n.vel,
        c_bn: c,
        f_n: Vector3::new(0.3, -0.2, 9.8),
        omega_b: Vector3::new(0.05, 0.02, -0.3),
    };
    let noise = InsNoise::from_spec(&kestrel_nav::imu::ImuSpec::paper_vehicle());
    fn check<const N: usize>(m: &InsErrorModel<N>) {
        let mut p = SMatrix::<f64, N, N>::from_fn(|i, j| ((i * 7 + j * 3) % 11) as f64 * 1e-3);
        p = p * p.transpose() + SMatrix::identity() * 1e-2;
        let x = SVector::<f64, N>::zeros();
        let (phi, q) = (m.transition(&x, 0.01), m.noise(&x, 0.01));
        let mut dense = p;
        Nalgebra.propagate(&mut dense, &phi, &q);
        // The model writes the lower triangle, which the filter mirrors.
        let mut lower = p;
        m.propagate_covariance(&mut Nalgebra, &mut lower, &x, 0.01);
        let mut structured = p;
        kestrel_estimate::backend::mirror_lower_into(&mut structured, &lower);
        let mut mirrored = dense;
        kestrel_estimate::backend::mirror_lower_into(&mut mirrored, &dense);
        let dense = mirrored;
        let err = (structured - dense).norm() / dense.norm();
        assert!(err < 1e-12, "N = {N}: relative difference {err:e}");
        // The noise part on its own scale (Q is ~1e-7 of P here, so the
        // check above alone would not see an error in it).
        let mut no_q = p;
        Nalgebra.propagate(&mut no_q, &phi, &SMatrix::zeros());
        let mut mirrored = no_q;
        kestrel_estimate::backend::mirror_lower_into(&mut mirrored, &no_q);
        let no_q = mirrored;
        let q_err = ((structured - no_q) - q).norm() / q.norm();
        assert!(q_err < 1e-8, "N = {N}: Q relative difference {q_err:e}");
        // The stand-alone function returns the whole matrix, exactly symmetric.
        let mut whole = p;
        kestrel_nav::model::structured_propagate(&mut whole, &phi, &q);
        assert_eq!(whole, whole.transpose(), "N = {N}");
        let err = (whole - dense).norm() / dense.norm();
        assert!(
            err < 1e-12,
            "N = {N}: structured_propagate relative difference {err:e}"
        );
        // The blocks of Phi are the rows of the full transition.
        let (top, g) = m.transition_blocks(0.01);
        for i in 0..N {
            for j in 0..N {
                let want = phi[(i, j)];
                let got = if i < 9 {
                    top[(i, j)]
                } else if i == j {
                    g[i]
                } else {
                    0.0
                };
                assert!(
                    (got - want).abs() <= 1e-15 * want.abs().max(1.0),
                    "N = {N}: Phi({i}, {j}) {got:e} vs {want:e}"
                );
            }
        }
    }
    for d in [Discretization::FirstOrder, Discretization::SecondOrder] {
        check(&Ins18::new(lin, noise, d));
        check(&Ins15::new(lin, noise, d));
        check(&Ins21::new(lin, noise, d));
    }
}
