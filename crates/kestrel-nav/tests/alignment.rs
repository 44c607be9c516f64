//! Alignment from any start (`kestrel_nav::alignment`): the standstill
//! detector, static levelling and levelling in motion, on synthetic data
//! with known answers and on the two real recordings.
//!
//! Bounds:
//! - synthetic switch between rest and motion (walking-like 1 m/s^2 at 2 Hz
//!   and 20 deg/s of rotation; rest with 2 deg/s of 31 Hz vibration and a
//!   0.3 deg/s gyro bias): the span edge within 0.5 s of the switch (the
//!   window is 0.5 s, and a window is static only if the motion in it is
//!   small);
//! - levelling on exact synthetic data: roll, pitch to 1e-6 rad (the
//!   formulas are exact; only rounding remains), the gyro bias to 1e-12 rad/s
//!   with a heading and within `Omega cos L` without one;
//! - drive_0708: the static span covers at least 80 % of the first 25 s
//!   (the car idles for about 34 s, with someone moving in it around
//!   19-23 s); trimmed by GNSS speed, its levelling agrees with the 30 s
//!   mean levelling of the integrator to 0.2 deg (same data, same formula,
//!   nearly the same span; measured: 0.02 deg);
//! - walk_0827: static over at least 80 % of the first 9 s of IMU data
//!   (the walker starts at about 9.5 s of IMU time, 10.7 s of GNSS time
//!   after the first fix at -1.2 s), and nothing static while the GNSS speed
//!   exceeds 0.5 m/s.

use std::f64::consts::PI;
use std::path::PathBuf;

use kestrel_nav::alignment::{
    StandstillConfig, StandstillDetector, confirm_span_with_gnss, level_in_motion, static_level,
    static_spans,
};
use kestrel_nav::attitude::dcm_from_euler;
use kestrel_nav::earth::{OMEGA_IE, earth_rate_n, gravity, radii};
use kestrel_nav::imu::ImuSample;
use kestrel_nav::integrator::GnssFix;
use kestrel_nav::io::{drive0708, rtklib};
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

const LAT: f64 = 0.7;

/// Rest from `t = 0` to `switch`, then motion to `end` (or the reverse with
/// `moving_first`), 100 Hz.
fn rest_and_motion(switch: f64, end: f64, moving_first: bool, seed: u64) -> Vec<ImuSample> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let an = Normal::new(0.0, 0.03).expect("sigma");
    let gn = Normal::new(0.0, 0.01).expect("sigma");
    let c = dcm_from_euler(0.1, -0.05, 0.0);
    let up = c.transpose() * Vector3::z();
    let g = gravity(LAT, 0.0);
    let bias = Vector3::new(0.3, -0.2, 0.1).map(f64::to_radians);
    let n = (end * 100.0) as usize;
    (1..=n)
        .map(|k| {
            let t = k as f64 * 0.01;
            let moving = (t > switch) != moving_first;
            let vib =
                Vector3::new(1.0, 0.6, 0.3) * (2f64.to_radians() * (2.0 * PI * 31.0 * t).sin());
            let (acc, rot) = if moving {
                (
                    Vector3::new(0.3, 1.0, 0.8) * (2.0 * PI * 2.0 * t).sin(),
                    Vector3::new(0.0, 0.0, 20f64.to_radians() * (2.0 * PI * 0.3 * t).cos())
                        + Vector3::new(5.0, 3.0, 0.0).map(f64::to_radians)
                            * (2.0 * PI * 1.0 * t).sin(),
                )
            } else {
                (Vector3::zeros(), Vector3::zeros())
            };
            ImuSample {
                t,
                gyro: rot + vib + bias + Vector3::from_fn(|_, _| gn.sample(&mut rng)),
                accel: up * g + acc + Vector3::from_fn(|_, _| an.sample(&mut rng)),
            }
        })
        .collect()
}

#[test]
fn detects_rest_to_motion_switch_within_half_a_second() {
    let imu = rest_and_motion(10.0, 20.0, false, 1);
    let spans = static_spans(&imu, &StandstillConfig::default());
    println!("rest-then-motion spans: {spans:?}");
    assert_eq!(spans.len(), 1, "{spans:?}");
    assert_eq!(spans[0].start, 0);
    assert!(
        (spans[0].t_end - 10.0).abs() < 0.5,
        "end {}",
        spans[0].t_end
    );
    let imu = rest_and_motion(12.0, 25.0, true, 2);
    let spans = static_spans(&imu, &StandstillConfig::default());
    println!("motion-then-rest spans: {spans:?}");
    assert_eq!(spans.len(), 1, "{spans:?}");
    assert_eq!(spans[0].end, imu.len());
    assert!(
        (spans[0].t_start - 12.0).abs() < 0.5,
        "start {}",
        spans[0].t_start
    );
}

#[test]
fn streaming_detector_matches_batch_and_rejects_bad_input() {
    let imu = rest_and_motion(10.0, 20.0, false, 3);
    let mut det = StandstillDetector::new(StandstillConfig::default(), 100.0).expect("valid");
    assert_eq!(det.window_len(), 50);
    let flags: Vec<Option<bool>> = imu.iter().map(|s| det.push(s)).collect();
    assert!(flags[..49].iter().all(Option::is_none));
    assert_eq!(flags[100], Some(true));
    assert_eq!(flags[1500], Some(false));
    let mut nan = imu[0];
    nan.accel[0] = f64::NAN;
    assert_eq!(det.push(&nan), Some(false));
    assert!(StandstillDetector::new(StandstillConfig::default(), 0.0).is_err());
    let bad = StandstillConfig {
        threshold: -1.0,
        ..StandstillConfig::default()
    };
    assert!(StandstillDetector::new(bad, 100.0).is_err());
    assert!(static_spans(&imu, &bad).is_empty());
    assert!(static_spans(&imu[..1], &StandstillConfig::default()).is_empty());
}

#[test]
fn gnss_cuts_a_span_at_moving_epochs() {
    let imu = rest_and_motion(30.0, 30.0, false, 4);
    let spans = static_spans(&imu, &StandstillConfig::default());
    assert_eq!(spans.len(), 1);
    // 1 Hz fixes with receiver velocity; moving at 8 s and 9 s (a push the
    // IMU did not see): the longest still piece is 10-30 s.
    let gnss: Vec<GnssFix> = (0..=30)
        .map(|k| GnssFix {
            t: k as f64,
            lat: LAT,
            lon: 0.0,
            h: 0.0,
            sigma: Vector3::repeat(0.01),
            vel: Some(if k == 8 || k == 9 {
                Vector3::new(0.5, 0.0, 0.0)
            } else {
                Vector3::zeros()
            }),
            sigma_vel: Vector3::repeat(0.01),
        })
        .collect();
    let c = confirm_span_with_gnss(&imu, &spans[0], &gnss, 0.2).expect("piece");
    assert!(
        (c.t_start - 10.0).abs() < 1e-9 && c.t_end == spans[0].t_end,
        "{c:?}"
    );
    assert_eq!(c.end, spans[0].end);
    // All moving: nothing left.
    let moving: Vec<GnssFix> = gnss
        .iter()
        .map(|f| GnssFix {
            vel: Some(Vector3::new(1.0, 0.0, 0.0)),
            ..*f
        })
        .collect();
    assert!(confirm_span_with_gnss(&imu, &spans[0], &moving, 0.2).is_none());
}

fn exact_static(roll: f64, pitch: f64, yaw: f64, bias: Vector3<f64>) -> Vec<ImuSample> {
    let c = dcm_from_euler(roll, pitch, yaw);
    let f = c.transpose() * Vector3::new(0.0, 0.0, gravity(LAT, 0.0));
    let w = c.transpose() * earth_rate_n(LAT) + bias;
    (0..500)
        .map(|k| ImuSample {
            t: k as f64 * 0.01,
            gyro: w,
            accel: f,
        })
        .collect()
}

#[test]
fn static_level_is_exact_on_tilted_data() {
    let bias = Vector3::new(1e-3, -2e-3, 5e-4);
    for &(r, p, y) in &[(7.0, -4.0, 30.0), (-20.0, 15.0, 200.0), (170.0, 5.0, 90.0)] {
        let (r, p, y) = (f64::to_radians(r), f64::to_radians(p), f64::to_radians(y));
        let imu = exact_static(r, p, y, bias);
        let lv = static_level(&imu, LAT, Some(y)).expect("levels");
        assert!(
            (lv.roll - r).abs() < 1e-6 && (lv.pitch - p).abs() < 1e-6,
            "{lv:?}"
        );
        assert!((lv.gyro_bias - bias).norm() < 1e-12, "{:?}", lv.gyro_bias);
        assert_eq!(lv.gyro_bias_bound, 0.0);
        assert!((lv.accel_norm - gravity(LAT, 0.0)).abs() < 1e-9);
        assert!(lv.gyro_std.norm() < 1e-12 && lv.accel_std.norm() < 1e-9);
        assert!((lv.duration - 4.99).abs() < 1e-9 && lv.samples == 500);
        // Without the heading: the horizontal earth rate stays in the bias.
        let lv = static_level(&imu, LAT, None).expect("levels");
        assert!((lv.roll - r).abs() < 1e-6 && (lv.pitch - p).abs() < 1e-6);
        let err = (lv.gyro_bias - bias).norm();
        assert!((lv.gyro_bias_bound - OMEGA_IE * LAT.cos()).abs() < 1e-15);
        assert!((err - lv.gyro_bias_bound).abs() < 1e-12, "error {err}");
    }
}

#[test]
fn static_level_measures_the_accelerometer_bias_along_up() {
    // Tilted at rest with a bias of 0.13 m/s^2 along the body's up (as
    // drive_0708's z bias) plus 0.05 m/s^2 across, which reads as tilt.
    for &(r, p) in &[(7.0, -4.0), (-20.0, 15.0), (170.0, 5.0)] {
        let (r, p) = (f64::to_radians(r), f64::to_radians(p));
        let mut imu = exact_static(r, p, 0.3, Vector3::zeros());
        let up = dcm_from_euler(r, p, 0.3).transpose() * Vector3::z();
        let across = up.cross(&Vector3::x()).normalize();
        for s in &mut imu {
            s.accel += up * 0.13 + across * 0.05;
        }
        let lv = static_level(&imu, LAT, None).expect("levels");
        let b = lv.vertical_accel_bias(LAT, 0.0);
        // |g u + 0.13 u + 0.05 v| - g = 0.13 + 0.05^2 / (2 (g + 0.13)) to
        // first order: the cross part is second order.
        let expect = ((gravity(LAT, 0.0) + 0.13f64).powi(2) + 0.0025).sqrt() - gravity(LAT, 0.0);
        assert!((b - expect).abs() < 1e-9, "{b} against {expect}");
        assert!((b - 0.13).abs() < 2e-4, "{b}");
        // up_body is the unit mean specific force.
        let f = imu[0].accel.normalize();
        assert!((lv.up_body() - f).norm() < 1e-9, "{:?} {f:?}", lv.up_body());
        // Exact data: only the gravity model's 1e-3 m/s^2 is left.
        assert!((lv.vertical_accel_bias_sigma() - 1e-3).abs() < 1e-9);
        // The sigma grows with the samples' spread.
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let n = Normal::new(0.0, 0.3).expect("sigma");
        for s in &mut imu {
            s.accel += Vector3::from_fn(|_, _| n.sample(&mut rng));
        }
        let lv = static_level(&imu, LAT, None).expect("levels");
        let sd = lv.vertical_accel_bias_sigma();
        // 0.3 / sqrt(500) = 0.0134 along up, with 1e-3 on top.
        assert!((0.011..0.016).contains(&sd), "{sd}");
        assert!((lv.vertical_accel_bias(LAT, 0.0) - 0.13).abs() < 3.0 * 0.3 / 500f64.sqrt());
    }
}

#[test]
fn static_level_rejects_bad_input() {
    let imu = exact_static(0.1, 0.2, 0.3, Vector3::zeros());
    assert!(static_level(&imu[..1], LAT, None).is_err());
    let mut bad = imu.clone();
    bad[7].gyro[1] = f64::INFINITY;
    let e = static_level(&bad, LAT, None).expect_err("non-finite");
    assert!(e.to_string().contains("sample 7"), "{e}");
    assert!(static_level(&imu, f64::NAN, None).is_err());
    let zero: Vec<ImuSample> = imu
        .iter()
        .map(|s| ImuSample {
            accel: Vector3::zeros(),
            ..*s
        })
        .collect();
    assert!(static_level(&zero, LAT, None).is_err());
}

#[test]
fn level_in_motion_picks_the_steady_window() {
    // A car tilted by roll 3 deg, pitch -2 deg (mounting), heading north:
    // 0-10 s accelerating at 1.5 m/s^2, 10-20 s at constant 15 m/s, 20-30 s
    // braking; 4 Hz GNSS positions without velocity; the IMU sees road
    // vibration (0.3 m/s^2 seeded noise).
    let (roll, pitch) = (3f64.to_radians(), -2f64.to_radians());
    let c = dcm_from_euler(roll, pitch, 0.0);
    let g = gravity(LAT, 0.0);
    let acc = |t: f64| {
        if t < 10.0 {
            1.5
        } else if t < 20.0 {
            0.0
        } else {
            -1.5
        }
    };
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let noise = Normal::new(0.0, 0.3).expect("sigma");
    let imu: Vec<ImuSample> = (1..3000)
        .map(|k| {
            let t = k as f64 * 0.01;
            let f_n = Vector3::new(0.0, acc(t), g);
            ImuSample {
                t,
                gyro: Vector3::zeros(),
                accel: c.transpose() * f_n + Vector3::from_fn(|_, _| noise.sample(&mut rng)),
            }
        })
        .collect();
    let (rm, _) = radii(LAT);
    let north = |t: f64| {
        if t < 10.0 {
            0.75 * t * t
        } else if t < 20.0 {
            75.0 + 15.0 * (t - 10.0)
        } else {
            225.0 + 15.0 * (t - 20.0) - 0.75 * (t - 20.0).powi(2)
        }
    };
    let gnss: Vec<GnssFix> = (0..120)
        .map(|k| {
            let t = k as f64 * 0.25;
            GnssFix {
                t,
                lat: LAT + north(t) / rm,
                lon: 0.0,
                h: 0.0,
                sigma: Vector3::repeat(0.01),
                vel: None,
                sigma_vel: Vector3::repeat(0.1),
            }
        })
        .collect();
    let lv = level_in_motion(&imu, &gnss, 4.0).expect("levels");
    println!("level in motion: {lv:?}");
    assert!(
        lv.t_start >= 10.0 - 0.25 && lv.t_end <= 20.0 + 0.25,
        "{lv:?}"
    );
    assert!(lv.residual_accel < 0.05 && (lv.mean_speed - 15.0).abs() < 0.5);
    // Noise 0.3 m/s^2 over ~400 samples: 0.015 m/s^2, 1.5e-3 rad per axis;
    // the residual acceleration bound adds at most tilt_bound.
    let tol = lv.tilt_bound + 5e-3;
    assert!((lv.roll - roll).abs() < tol, "roll {}", lv.roll);
    assert!((lv.pitch - pitch).abs() < tol, "pitch {}", lv.pitch);
    // Accelerating only: the bound says so.
    let short: Vec<GnssFix> = gnss.iter().filter(|f| f.t <= 9.0).copied().collect();
    let lv = level_in_motion(&imu, &short, 4.0).expect("levels");
    assert!((lv.residual_accel - 1.5).abs() < 0.05, "{lv:?}");
    assert!((lv.pitch - pitch).abs() > 0.1, "tilted by the acceleration");
    assert!(
        (lv.pitch - pitch).abs() < lv.tilt_bound + 5e-3,
        "{lv:?} pitch err {}",
        lv.pitch - pitch
    );
    assert!(level_in_motion(&imu, &gnss, 0.0).is_none());
    assert!(level_in_motion(&imu, &gnss[..3], 4.0).is_none());
}

fn drive() -> (Vec<ImuSample>, Vec<GnssFix>) {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/drive_0708");
    let (imu, fixed) = drive0708::read_recording(&dir).expect("bundled data reads");
    (imu.samples, fixed)
}

fn covered(spans: &[kestrel_nav::alignment::StaticSpan], a: f64, b: f64) -> f64 {
    spans
        .iter()
        .map(|s| (s.t_end.min(b) - s.t_start.max(a)).max(0.0))
        .sum()
}

#[test]
fn drive_0708_idle_is_static_and_levels_like_the_30_s_alignment() {
    let (imu, gnss) = drive();
    let t0 = imu[0].t;
    let spans = static_spans(&imu, &StandstillConfig::default());
    let first = spans[0];
    println!(
        "drive_0708: {} spans; first {:.2}-{:.2} s; static in the first 25 s: {:.2} s",
        spans.len(),
        first.t_start - t0,
        first.t_end - t0,
        covered(&spans, t0, t0 + 25.0)
    );
    assert!(covered(&spans, t0, t0 + 25.0) > 20.0);
    assert!(first.t_start - t0 < 0.5);
    // The integrator's StaticAlignment: the mean over the first 30 s.
    let n30 = imu.partition_point(|s| s.t <= t0 + 30.0);
    let f: Vector3<f64> = imu[..n30].iter().map(|s| s.accel).sum::<Vector3<f64>>() / n30 as f64;
    let (roll30, pitch30) = (
        (-f[0]).atan2(f[2]),
        f[1].atan2((f[0] * f[0] + f[2] * f[2]).sqrt()),
    );
    // The detected span runs about 2 s into the gentle start (GNSS speed
    // up to 0.9 m/s inside it): GNSS trims it.
    let conf = confirm_span_with_gnss(&imu, &first, &gnss, 0.2).expect("confirmed");
    println!(
        "drive_0708 GNSS-confirmed span {:.2}-{:.2} s",
        conf.t_start - t0,
        conf.t_end - t0
    );
    assert!(conf.start == first.start && conf.t_end < first.t_end && conf.t_end - t0 > 30.0);
    let raw = static_level(&imu[first.start..first.end], gnss[0].lat, None).expect("levels");
    println!(
        "drive_0708 level over the detected span: roll {:.3} deg, pitch {:.3} deg",
        raw.roll.to_degrees(),
        raw.pitch.to_degrees()
    );
    let lv = static_level(&imu[conf.start..conf.end], gnss[0].lat, None).expect("levels");
    println!(
        "drive_0708 static level: roll {:.3} deg, pitch {:.3} deg (30 s mean: {:.3}, {:.3}); gyro bias {:.1?} deg/h; |f| {:.3}; accel std {:.3?}; gyro std {:.2?} deg/s; {:.1} s",
        lv.roll.to_degrees(),
        lv.pitch.to_degrees(),
        roll30.to_degrees(),
        pitch30.to_degrees(),
        (lv.gyro_bias * 180.0 / PI * 3600.0).as_slice(),
        lv.accel_norm,
        lv.accel_std.as_slice(),
        (lv.gyro_std * 180.0 / PI).as_slice(),
        lv.duration
    );
    assert!((lv.roll - roll30).abs() < 0.2f64.to_radians());
    assert!((lv.pitch - pitch30).abs() < 0.2f64.to_radians());
    // Not static while clearly moving, except brief smooth cruising (an
    // IMU-only test cannot tell it from rest): measured 4.3 % of the epochs
    // above 3 m/s, asserted < 6 %.
    let moving: Vec<&GnssFix> = gnss
        .iter()
        .filter(|f| f.vel.is_some_and(|v| v.norm() > 3.0))
        .collect();
    let static_moving = moving
        .iter()
        .filter(|f| spans.iter().any(|s| s.t_start <= f.t && f.t <= s.t_end))
        .count();
    println!(
        "drive_0708: {static_moving} of {} epochs above 3 m/s inside static spans",
        moving.len()
    );
    assert!((static_moving as f64) < 0.06 * moving.len() as f64);
    // Levelling in motion after the idle (40-120 s, moving) agrees with the
    // static levelling within its bound plus 1 deg (road grade and camber
    // change the car's attitude between the two).
    let i40 = imu.partition_point(|s| s.t < t0 + 40.0);
    let g40: Vec<GnssFix> = gnss.iter().filter(|f| f.t >= t0 + 40.0).copied().collect();
    let i120 = imu.partition_point(|s| s.t < t0 + 120.0);
    let g40: Vec<GnssFix> = g40.into_iter().filter(|f| f.t <= t0 + 120.0).collect();
    let ml = level_in_motion(&imu[i40..i120], &g40, 4.0).expect("levels in motion");
    assert!(ml.mean_speed > 3.0);
    println!(
        "drive_0708 level in motion: roll {:.3} deg, pitch {:.3} deg, window {:.1}-{:.1} s, residual {:.3} m/s^2, bound {:.3} deg, speed {:.1} m/s",
        ml.roll.to_degrees(),
        ml.pitch.to_degrees(),
        ml.t_start - t0,
        ml.t_end - t0,
        ml.residual_accel,
        ml.tilt_bound.to_degrees(),
        ml.mean_speed
    );
    let tol = ml.tilt_bound + 1f64.to_radians();
    assert!((ml.roll - lv.roll).abs() < tol && (ml.pitch - lv.pitch).abs() < tol);
}

/// The walk committed with the repository (data/walk_0827).
fn walk_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/walk_0827")
}

#[test]
fn walk_0827_standing_is_static_and_walking_is_not() {
    let dir = walk_dir();
    let imu = drive0708::read(
        &dir.join("imu_1730.csv"),
        &dir.join("imu_1730.csv.tag"),
        0.0,
    )
    .expect("imu reads")
    .samples;
    let gnss: Vec<GnssFix> = rtklib::read_pos(&dir.join("gnss_1730_sf.pos"))
        .expect("pos reads")
        .into_iter()
        .map(|e| e.fix)
        .collect();
    let t0 = imu[0].t;
    let spans = static_spans(&imu, &StandstillConfig::default());
    for s in &spans {
        println!(
            "walk_0827 span {:.2}-{:.2} s (IMU time)",
            s.t_start - t0,
            s.t_end - t0
        );
    }
    assert!(covered(&spans, t0, t0 + 9.0) > 0.8 * 9.0);
    let walking: Vec<&GnssFix> = gnss
        .iter()
        .filter(|f| f.vel.is_some_and(|v| v.norm() > 0.5))
        .collect();
    assert!(walking.len() > 300);
    for f in walking {
        assert!(
            !spans.iter().any(|s| s.t_start <= f.t && f.t <= s.t_end),
            "static at {:.2} s while walking",
            f.t - t0
        );
    }
    // Gravity is along +z for the handheld unit at the start too.
    let first = spans[0];
    let lv = static_level(&imu[first.start..first.end], gnss[0].lat, None).expect("levels");
    println!(
        "walk_0827 static level: roll {:.3} deg, pitch {:.3} deg, |f| {:.3}",
        lv.roll.to_degrees(),
        lv.pitch.to_degrees(),
        lv.accel_norm
    );
    assert!(lv.roll.abs() < 5f64.to_radians() && lv.pitch.abs() < 5f64.to_radians());
}

/// drive_0708's static start measures the accelerometer bias along up from
/// gravity: the filter starts from it and, over the drive on all RTK
/// epochs, keeps it (the start and the mean of the filter's z-bias
/// estimates over the last 300 s measured 0.136 and 0.137 m/s^2); before,
/// the filter started from 0 and took about 10 s of fixes to find it.
#[test]
fn drive_0708_static_start_takes_the_vertical_accel_bias_from_gravity() {
    use kestrel_nav::integrator::run;
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/drive_0708");
    let (imu, fixed) = drive0708::read_recording(&dir).expect("bundled data reads");
    let sol = run(&imu.samples, &fixed, &drive0708::recommended_config()).expect("runs");
    let first = sol.records[0].accel_bias[2];
    let t_end = sol.records.last().expect("records").t;
    let late: Vec<f64> = sol
        .records
        .iter()
        .filter(|r| r.t > t_end - 300.0)
        .map(|r| r.accel_bias[2])
        .collect();
    let mean = late.iter().sum::<f64>() / late.len() as f64;
    assert!(first > 0.1, "start bias {first} m/s^2");
    assert!(
        (first - mean).abs() < 0.01,
        "start {first}, later mean {mean}"
    );
}
