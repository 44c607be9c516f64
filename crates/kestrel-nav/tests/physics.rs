//! Physics of the mechanization and the error model.

use kestrel_nav::attitude::{quat_from_euler, quat_from_rotvec};
use kestrel_nav::earth::{OMEGA_IE, earth_rate_n, enu_offset, gravity, radii};
use kestrel_nav::imu::ImuIncrement;
use kestrel_nav::mechanization::{NavState, Strapdown};
use nalgebra::{Matrix3, UnitQuaternion, Vector3};

/// The exact error-free output of an IMU at rest on the rotating earth.
fn static_increment(nav: &NavState, t: f64, dt: f64) -> ImuIncrement {
    let c = nav.q_nb.to_rotation_matrix().into_inner();
    let w_b = c.transpose() * earth_rate_n(nav.lat);
    let f_b = c.transpose() * Vector3::new(0.0, 0.0, gravity(nav.lat, nav.h));
    ImuIncrement {
        t,
        dt,
        dtheta: w_b * dt,
        dv: f_b * dt,
    }
}

fn start(lat_deg: f64, rpy_deg: (f64, f64, f64)) -> NavState {
    NavState {
        t: 0.0,
        lat: lat_deg.to_radians(),
        lon: 0.3,
        h: 100.0,
        vel: Vector3::zeros(),
        q_nb: quat_from_euler(
            rpy_deg.0.to_radians(),
            rpy_deg.1.to_radians(),
            rpy_deg.2.to_radians(),
        ),
    }
}

/// Error-free stationary IMU with exact gravity: INS-only drift below 1e-3 m
/// after one hour at 100 Hz.
#[test]
fn stationary_drift_below_a_millimetre_per_hour() {
    let s0 = start(45.0, (3.0, -2.0, 130.0));
    let mut ins = Strapdown::new(s0);
    let dt = 0.01;
    let inc = static_increment(&s0, 0.0, dt);
    for k in 1..=360_000 {
        ins.step(&ImuIncrement {
            t: k as f64 * dt,
            ..inc
        });
    }
    let s = ins.state();
    let d = enu_offset((s0.lat, s0.lon, s0.h), (s.lat, s.lon, s.h));
    println!("stationary drift after 1 h: {:e} m", d.norm());
    assert!(
        d.norm() < 1e-3,
        "drift after 1 h: {:?} m (|d| = {:e})",
        d,
        d.norm()
    );
    assert!(s.vel.norm() < 1e-6, "velocity {:?}", s.vel);
}

/// An initial north velocity error oscillates with the Schuler period
/// 2 pi sqrt(R / g) (about 84.4 min) within 1 %.
#[test]
fn schuler_oscillation_of_a_velocity_error() {
    let mut s0 = start(30.0, (0.0, 0.0, 0.0));
    let dt = 0.1;
    let inc = static_increment(&s0, 0.0, dt);
    s0.vel = Vector3::new(0.0, 0.1, 0.0);
    let mut ins = Strapdown::new(s0);
    let mut vn = Vec::new();
    let steps = (2.2 * 5063.0 / dt) as usize;
    for k in 1..=steps {
        ins.step(&ImuIncrement {
            t: k as f64 * dt,
            ..inc
        });
        vn.push((k as f64 * dt, ins.state().vel[1]));
    }
    // Times of downward zero crossings of the north velocity, interpolated.
    let crossings: Vec<f64> = vn
        .windows(2)
        .filter(|w| w[0].1 > 0.0 && w[1].1 <= 0.0)
        .map(|w| w[0].0 + (w[1].0 - w[0].0) * w[0].1 / (w[0].1 - w[1].1))
        .collect();
    assert!(crossings.len() >= 2, "found {} crossings", crossings.len());
    let period = crossings[1] - crossings[0];
    let (rm, rn) = radii(s0.lat);
    let r = (rm * rn).sqrt() + s0.h;
    let schuler = std::f64::consts::TAU * (r / gravity(s0.lat, s0.h)).sqrt();
    println!(
        "Schuler period {:.3} min (theory {:.3} min)",
        period / 60.0,
        schuler / 60.0
    );
    assert!(
        (period / 60.0 - 84.4).abs() < 0.844,
        "period {:.2} min",
        period / 60.0
    );
    assert!(
        (period - schuler).abs() < 0.01 * schuler,
        "period {period} s vs Schuler {schuler} s"
    );
}

/// A small tilt (east-axis error phi_E) makes the north velocity error grow
/// as `-g phi_E t` at first (the specific-force term `f x phi`).
#[test]
fn tilt_produces_the_expected_velocity_error_growth() {
    let s_true = start(40.0, (0.0, 0.0, 20.0));
    let dt = 0.01;
    let inc = static_increment(&s_true, 0.0, dt);
    let phi = Vector3::new(1e-3, 0.0, 0.0);
    // computed C = (I - [phi x]) C_true = exp(-phi) C_true
    let mut s = s_true;
    s.q_nb = quat_from_rotvec(&(-phi)) * s_true.q_nb;
    let mut ins = Strapdown::new(s);
    let t_end = 60.0;
    for k in 1..=(t_end / dt) as usize {
        ins.step(&ImuIncrement {
            t: k as f64 * dt,
            ..inc
        });
    }
    let g = gravity(s.lat, s.h);
    // dv' = f x phi with f = [0, 0, g]: dv_N' = g phi_E... sign: f x phi = [-g phi_N, g phi_E, 0].
    let expect_vn = g * phi[0] * t_end;
    let vn = ins.state().vel[1];
    // Schuler feedback bends the line by (t / 806 s)^2 / 6 (about 0.1 % at 60 s).
    assert!(
        (vn - expect_vn).abs() < 0.01 * expect_vn.abs(),
        "vN {vn} vs {expect_vn}"
    );
    // Only Coriolis (2 omega_ie sin L vN) feeds the east axis: < 1 % here.
    assert!(
        ins.state().vel[0].abs() < 1e-2 * expect_vn.abs(),
        "vE {}",
        ins.state().vel[0]
    );
}

#[test]
fn earth_rate_and_frames_are_consistent() {
    let q: UnitQuaternion<f64> = quat_from_euler(0.1, -0.2, 1.0);
    let c: Matrix3<f64> = q.to_rotation_matrix().into_inner();
    assert!((c * c.transpose() - Matrix3::identity()).amax() < 1e-15);
    assert!((earth_rate_n(0.5).norm() - OMEGA_IE).abs() < 1e-18);
    let (r, p, y) = kestrel_nav::attitude::euler_from_quat(&q);
    assert!((r - 0.1).abs() < 1e-12 && (p + 0.2).abs() < 1e-12 && (y - 1.0).abs() < 1e-12);
    // Yaw pi/2 points the body forward axis east.
    let east = quat_from_euler(0.0, 0.0, std::f64::consts::FRAC_PI_2) * Vector3::new(0.0, 1.0, 0.0);
    assert!((east - Vector3::new(1.0, 0.0, 0.0)).norm() < 1e-12);
}

/// The analytic gravity derivatives agree with central differences of the
/// gravity model, over latitudes and heights.
#[test]
fn gravity_derivatives_match_central_differences() {
    use kestrel_nav::earth::{gravity, gravity_with_derivatives};
    for lat_deg in [-80.0f64, -45.0, -10.0, 0.0, 5.0, 30.0, 52.0, 89.0] {
        for h in [-100.0, 0.0, 350.0, 5000.0, 20_000.0] {
            let lat = lat_deg.to_radians();
            let (g, dgdl, dgdh) = gravity_with_derivatives(lat, h);
            assert_eq!(g, gravity(lat, h));
            let fd_l = (gravity(lat + 1e-5, h) - gravity(lat - 1e-5, h)) / 2e-5;
            let fd_h = (gravity(lat, h + 1.0) - gravity(lat, h - 1.0)) / 2.0;
            assert!(
                (dgdl - fd_l).abs() <= 1e-6 * fd_l.abs().max(1e-3),
                "lat {lat_deg} h {h}: dg/dL {dgdl:e} vs {fd_l:e}"
            );
            assert!(
                (dgdh - fd_h).abs() <= 1e-6 * fd_h.abs(),
                "lat {lat_deg} h {h}: dg/dh {dgdh:e} vs {fd_h:e}"
            );
        }
    }
}
