//! The IMU-to-GNSS time offset from data (`kestrel_nav::time_offset`).
//!
//! - synthetic: a platform driving at 5 m/s along a course made of three
//!   sinusoids (periods 20 s, 7.7 s, 3.2 s; turn rates up to 1.2 rad/s),
//!   IMU at an irregular 100 Hz (steps alternating 7 and 13 ms, as the walk
//!   recording's) tilted 10 deg in roll and -5 deg in pitch, gyro noise
//!   0.005 rad/s and bias 0.01 rad/s, 4 Hz GNSS with 5 mm position noise
//!   (seeded); known lags from -0.8 s to 0.7 s are found to +-10 ms (the
//!   grid step is 5 ms and the parabola refines below it; the noise gives
//!   about 1 ms);
//! - drive_0708 read with zero time offset: 0.26 +- 0.03 s (its README
//!   measured 0.255 s and 0.265 s on the two halves by the same method);
//! - walk_0827: finite, correlation above 0.5; the figure is printed
//!   (0.51 s, correlation 0.95 with the defaults). It is not a pure logging
//!   latency: it moves from 0.33 s to 0.65 s as `chord_s` goes from 0.25 s
//!   to 1.5 s, because a handheld unit's heading is not a delayed copy of the
//!   walker's course (gait sway, the hand turning ahead of the path).

use std::f64::consts::PI;
use std::path::{Path, PathBuf};

use kestrel_nav::attitude::dcm_from_euler;
use kestrel_nav::earth::{gravity, radii};
use kestrel_nav::imu::ImuSample;
use kestrel_nav::integrator::GnssFix;
use kestrel_nav::io::{drive0708, rtklib};
use kestrel_nav::time_offset::{TimeOffsetConfig, estimate_imu_lag};
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

const LAT0: f64 = 0.7;
const LON0: f64 = 0.2;

fn heading(t: f64) -> f64 {
    0.8 * (2.0 * PI * 0.05 * t).sin()
        + 0.5 * (2.0 * PI * 0.13 * t + 1.0).sin()
        + 0.3 * (2.0 * PI * 0.31 * t + 2.0).sin()
        + 0.02 * t
}

/// IMU stamped `lag` late, and GNSS, over `[0, duration]` of GNSS time.
fn synthetic(lag: f64, duration: f64, seed: u64) -> (Vec<ImuSample>, Vec<GnssFix>) {
    synthetic_at(lag, duration, 5.0, 0.005, seed)
}

/// As [`synthetic`] at `speed` (m/s) with position noise `pos_sigma` (m).
fn synthetic_at(
    lag: f64,
    duration: f64,
    speed: f64,
    pos_sigma: f64,
    seed: u64,
) -> (Vec<ImuSample>, Vec<GnssFix>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let gyro_noise = Normal::new(0.0, 0.005).expect("sigma");
    let pos_noise = Normal::new(0.0, pos_sigma).expect("sigma");
    let c = dcm_from_euler(10f64.to_radians(), -5f64.to_radians(), 0.0);
    let up_b = c.transpose() * Vector3::z();
    let g = gravity(LAT0, 0.0);
    let mut imu = Vec::new();
    let mut s = -2.0;
    let mut k = 0;
    while s < duration + 2.0 {
        let dt = if k % 2 == 0 { 0.007 } else { 0.013 };
        s += dt;
        k += 1;
        // Stamp s is true time s - lag; the sample is the interval mean.
        let rate = -(heading(s - lag) - heading(s - dt - lag)) / dt;
        let noise = Vector3::from_fn(|_, _| gyro_noise.sample(&mut rng));
        imu.push(ImuSample {
            t: s,
            gyro: up_b * rate + Vector3::repeat(0.01) + noise,
            accel: up_b * g,
        });
    }
    let (rm, rn) = radii(LAT0);
    let (mut e, mut n) = (0.0, 0.0);
    let h = 1e-3;
    let mut gnss = Vec::new();
    let mut t = 0.0;
    let mut next = 0usize;
    while t <= duration + 1e-9 {
        if (t - next as f64 * 0.25).abs() < 0.5 * h {
            gnss.push(GnssFix {
                t: next as f64 * 0.25,
                lat: LAT0 + (n + pos_noise.sample(&mut rng)) / rm,
                lon: LON0 + (e + pos_noise.sample(&mut rng)) / (rn * LAT0.cos()),
                h: 0.0,
                sigma: Vector3::repeat(0.01),
                vel: None,
                sigma_vel: Vector3::repeat(0.1),
            });
            next += 1;
        }
        // Midpoint rule for the position integral.
        let psi = heading(t + 0.5 * h);
        e += speed * psi.sin() * h;
        n += speed * psi.cos() * h;
        t += h;
    }
    (imu, gnss)
}

#[test]
fn synthetic_known_lags_within_10_ms() {
    for (i, &lag) in [-0.8, -0.3, 0.0, 0.26, 0.7].iter().enumerate() {
        let (imu, gnss) = synthetic(lag, 60.0, 10 + i as u64);
        let est = estimate_imu_lag(&imu, &gnss, &TimeOffsetConfig::default()).expect("estimates");
        println!(
            "synthetic lag {lag:+.3}: found {:+.4} s, correlation {:.4}, {} epochs",
            est.lag_s, est.correlation, est.epochs_used
        );
        assert!(
            (est.lag_s - lag).abs() < 0.01,
            "lag {lag}: found {}",
            est.lag_s
        );
        assert!(est.correlation > 0.9);
        // The curve is the grid the peak was found on: its highest point is
        // the grid point next to the peak, no higher than the interpolated
        // peak; near zero lag it reaches the peak only when the lag is near 0.
        let grid_max = est
            .curve
            .iter()
            .map(|c| c.1)
            .fold(f64::NEG_INFINITY, f64::max);
        assert!(grid_max <= est.correlation + 1e-12 && grid_max > est.correlation - 0.05);
        let near = est.correlation_within(0.1);
        if lag.abs() > 0.5 {
            assert!(near < est.correlation - 0.05, "lag {lag}: {near}");
        } else if lag == 0.0 {
            assert!((near - grid_max).abs() < 1e-12);
        }
    }
}

#[test]
fn synthetic_walking_speed() {
    // 1.3 m/s with 1 cm position noise (RTK fixed): the course over a 0.5 s
    // chord (0.65 m) is good to about 1.5 deg, and the default min_speed of
    // 1 m/s keeps every epoch; +-10 ms as for the car.
    for (i, &lag) in [-0.4, 0.5].iter().enumerate() {
        let (imu, gnss) = synthetic_at(lag, 60.0, 1.3, 0.01, 20 + i as u64);
        let est = estimate_imu_lag(&imu, &gnss, &TimeOffsetConfig::default()).expect("estimates");
        println!(
            "walking-speed lag {lag:+.3}: found {:+.4} s, correlation {:.4}, {} epochs",
            est.lag_s, est.correlation, est.epochs_used
        );
        assert!(
            (est.lag_s - lag).abs() < 0.01,
            "lag {lag}: found {}",
            est.lag_s
        );
        assert!(est.epochs_used > 200);
    }
}

#[test]
fn straight_or_static_is_an_error() {
    // A static platform: no chord above min_speed.
    let (mut imu, mut gnss) = synthetic(0.1, 30.0, 3);
    for f in &mut gnss {
        f.lat = LAT0;
        f.lon = LON0;
    }
    let err = estimate_imu_lag(&imu, &gnss, &TimeOffsetConfig::default()).expect_err("static");
    assert!(
        err.to_string().contains("usable GNSS course rates"),
        "{err}"
    );
    // Straight at 5 m/s with gyro noise only: nothing to correlate.
    let (rm, _) = radii(LAT0);
    for (k, f) in gnss.iter_mut().enumerate() {
        f.lat = LAT0 + 5.0 * 0.25 * k as f64 / rm;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let noise = Normal::new(0.0, 0.005).expect("sigma");
    for s in &mut imu {
        s.gyro = Vector3::from_fn(|_, _| noise.sample(&mut rng));
    }
    let err = estimate_imu_lag(&imu, &gnss, &TimeOffsetConfig::default()).expect_err("straight");
    println!("straight: {err}");
    assert!(matches!(err, kestrel_nav::NavError::Data(_)));
}

#[test]
fn bad_config_is_an_error() {
    let (imu, gnss) = synthetic(0.0, 20.0, 5);
    for cfg in [
        TimeOffsetConfig {
            max_lag_s: -1.0,
            ..Default::default()
        },
        TimeOffsetConfig {
            step_s: 0.0,
            ..Default::default()
        },
        TimeOffsetConfig {
            step_s: 2.0,
            ..Default::default()
        },
        TimeOffsetConfig {
            max_lag_s: 1e9,
            ..Default::default()
        },
        TimeOffsetConfig {
            min_speed: f64::NAN,
            ..Default::default()
        },
    ] {
        assert!(matches!(
            estimate_imu_lag(&imu, &gnss, &cfg),
            Err(kestrel_nav::NavError::Config { .. })
        ));
    }
    let mut swapped = gnss.clone();
    swapped.swap(10, 11);
    let err = estimate_imu_lag(&imu, &swapped, &TimeOffsetConfig::default()).expect_err("order");
    assert!(err.to_string().contains("epoch 11"), "{err}");
}

fn fixed_epochs(pos: &Path) -> Vec<GnssFix> {
    rtklib::read_pos(pos)
        .expect("pos reads")
        .into_iter()
        .filter(|e| e.q == 1)
        .map(|e| e.fix)
        .collect()
}

#[test]
fn drive_0708_lag_is_0_26_s() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/drive_0708");
    let imu = drive0708::read(
        &dir.join(drive0708::IMU_FILE),
        &dir.join(drive0708::TAG_FILE),
        0.0,
    )
    .expect("imu reads")
    .samples;
    let gnss = fixed_epochs(&dir.join(drive0708::POS_FILE));
    let est = estimate_imu_lag(&imu, &gnss, &TimeOffsetConfig::default()).expect("estimates");
    println!(
        "drive_0708: lag {:.4} s, correlation {:.4}, {} epochs",
        est.lag_s, est.correlation, est.epochs_used
    );
    assert!((est.lag_s - 0.26).abs() < 0.03, "lag {}", est.lag_s);
    assert!(est.correlation > 0.9, "correlation {}", est.correlation);
    // Each half on its own (the README: 0.255 s and 0.265 s).
    let mid = gnss[gnss.len() / 2].t;
    for (name, part) in [
        (
            "first half",
            gnss.iter()
                .filter(|f| f.t < mid)
                .copied()
                .collect::<Vec<_>>(),
        ),
        (
            "second half",
            gnss.iter().filter(|f| f.t >= mid).copied().collect(),
        ),
    ] {
        let est = estimate_imu_lag(&imu, &part, &TimeOffsetConfig::default()).expect("estimates");
        println!(
            "drive_0708 {name}: lag {:.6} s, correlation {:.4}",
            est.lag_s, est.correlation
        );
        assert!((est.lag_s - 0.26).abs() < 0.03, "{name}: lag {}", est.lag_s);
    }
}

/// The walk committed with the repository (data/walk_0827).
fn walk_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/walk_0827")
}

#[test]
fn walk_0827_lag_is_found() {
    let dir = walk_dir();
    let imu = drive0708::read(
        &dir.join("imu_1730.csv"),
        &dir.join("imu_1730.csv.tag"),
        0.0,
    )
    .expect("imu reads")
    .samples;
    let gnss = fixed_epochs(&dir.join("gnss_1730_sf.pos"));
    let est = estimate_imu_lag(&imu, &gnss, &TimeOffsetConfig::default()).expect("estimates");
    println!(
        "walk_0827: lag {:.4} s, correlation {:.4}, {} epochs",
        est.lag_s, est.correlation, est.epochs_used
    );
    assert!(est.lag_s.is_finite() && est.lag_s.abs() < 1.0);
    assert!(est.correlation > 0.5, "correlation {}", est.correlation);
}
