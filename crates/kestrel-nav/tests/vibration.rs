//! Vibration analysis of IMU records: standstill and motion segments, a
//! fixed idle line and a band that moves with engine speed, the prefilter
//! suggestion placed from the band's lowest frequency, and irregular time
//! tags.

use kestrel_nav::imu::ImuSample;
use kestrel_nav::sensor_noise::{Segment, TimeBase, analyse};
use kestrel_signal::vibration::BandKind;
use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

const TAU: f64 = std::f64::consts::TAU;

/// 60 s at rest with a 31 Hz idle line on gyro x, then 240 s of motion
/// (a turn, a rough ride) with a line on gyro y chirped 20 -> 35 Hz, at
/// 100 Hz; time tags from `tag(i)`.
fn record(tag: impl Fn(usize) -> f64) -> Vec<ImuSample> {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let gyro_n = Normal::new(0.0, 0.002).expect("normal");
    let acc_n = Normal::new(0.0, 0.02).expect("normal");
    let ride = Normal::new(0.0, 0.5).expect("normal");
    let (n_still, n) = (6_000, 30_000);
    let mut phase = 0.0;
    (0..n)
        .map(|i| {
            let t = i as f64 / 100.0;
            let moving = i >= n_still;
            let tm = (t - 60.0).max(0.0);
            let f = 20.0 + 15.0 * tm / 240.0;
            if moving {
                phase += TAU * f / 100.0;
            }
            let idle = if moving {
                0.0
            } else {
                0.01 * (TAU * 31.0 * t).sin()
            };
            let engine = if moving { 0.01 * phase.sin() } else { 0.0 };
            let turn = if moving { 0.1 } else { 0.0 };
            let bump = if moving { ride.sample(&mut rng) } else { 0.0 };
            ImuSample {
                t: tag(i),
                gyro: Vector3::new(
                    idle + gyro_n.sample(&mut rng),
                    engine + gyro_n.sample(&mut rng),
                    turn + gyro_n.sample(&mut rng),
                ),
                accel: Vector3::new(
                    acc_n.sample(&mut rng) + bump,
                    acc_n.sample(&mut rng),
                    9.81 + acc_n.sample(&mut rng) + bump,
                ),
            }
        })
        .collect()
}

#[test]
fn idle_line_at_rest_and_a_moving_band_in_motion() {
    let r = analyse(&record(|i| i as f64 / 100.0)).expect("analyse");
    assert_eq!(r.time_base, TimeBase::Median);
    let still = r
        .window_segments
        .iter()
        .filter(|s| **s == Some(Segment::Standstill))
        .count();
    let moving = r
        .window_segments
        .iter()
        .filter(|s| **s == Some(Segment::Motion))
        .count();
    // 20 s windows every 5 s: 9 inside the first 60 s, 45 inside the motion.
    assert_eq!((still, moving), (9, 45), "{:?}", r.window_segments);
    let idle: Vec<_> = r
        .vibration
        .iter()
        .filter(|v| v.segment == Segment::Standstill)
        .collect();
    assert_eq!(idle.len(), 1, "{idle:#?}");
    assert_eq!(idle[0].channel, "gyro_x");
    assert_eq!(idle[0].band.kind, BandKind::Line);
    assert!((idle[0].band.f_peak_hz - 31.0).abs() < 0.1);
    let engine: Vec<_> = r
        .vibration
        .iter()
        .filter(|v| v.segment == Segment::Motion && v.band.f_peak_hz > 5.0)
        .collect();
    assert_eq!(engine.len(), 1, "{engine:#?}");
    let b = &engine[0].band;
    assert_eq!(engine[0].channel, "gyro_y");
    assert_eq!(b.kind, BandKind::Band);
    assert!(b.f_low_hz < 21.0 && b.f_high_hz > 34.0, "{b:?}");
    // The suggestion is placed from the band's lowest frequency (about
    // 20 Hz), not from the idle line (31 Hz): a third of it, 6.5 Hz.
    let s = r.suggest_prefilter(5.0).expect("a suggestion");
    assert_eq!(s.limiting.channel, "gyro_y");
    assert!((s.lowest_hz - b.f_low_hz).abs() < 1e-12);
    assert_eq!(s.spec.to_string(), "butter:2:6.5");
    assert!(s.attenuation_db > 15.0, "{}", s.attenuation_db);
    assert_eq!(s.band_attenuation_db.len(), 2);
    assert!(s.max_group_delay_ms >= s.group_delay_ms);
    // Below the motion band there is nothing to remove.
    assert!(r.suggest_prefilter(40.0).is_none());
}

#[test]
fn jittered_time_tags_are_taken_at_the_mean_rate() {
    // The samples are uniform at 100 Hz; the logger's tags alternate 6 and
    // 14 ms (mean 10 ms; the median, 6 or 14 ms, is never the rate).
    let tag = |i: usize| (i / 2) as f64 * 0.02 + if i % 2 == 1 { 0.006 } else { 0.0 };
    let r = analyse(&record(tag)).expect("analyse");
    assert_eq!(r.time_base, TimeBase::MeanRate);
    assert!((r.fs - 100.0).abs() < 0.01, "{}", r.fs);
    let idle = r
        .vibration
        .iter()
        .find(|v| v.segment == Segment::Standstill)
        .expect("the idle line");
    assert!((idle.band.f_peak_hz - 31.0).abs() < 0.1, "{idle:?}");
}

#[test]
fn a_gap_is_interpolated() {
    // 0.5 s missing at 150 s: interpolated onto the mean-rate grid.
    let tag = |i: usize| i as f64 / 100.0 + if i >= 15_000 { 0.5 } else { 0.0 };
    let mut imu = record(tag);
    imu.retain(|s| !(150.0..150.5).contains(&s.t));
    let r = analyse(&imu).expect("analyse");
    assert_eq!(r.time_base, TimeBase::Median);
    let tag = |i: usize| {
        (i / 2) as f64 * 0.02
            + if i % 2 == 1 { 0.006 } else { 0.0 }
            + if i >= 15_000 { 0.5 } else { 0.0 }
    };
    let r = analyse(&record(tag)).expect("analyse");
    assert_eq!(r.time_base, TimeBase::Interpolated);
}

#[test]
fn times_that_do_not_increase_are_refused() {
    let mut imu = record(|i| i as f64 / 100.0);
    imu[100].t = imu[99].t;
    let e = analyse(&imu).expect_err("refused");
    assert!(e.to_string().contains("increase"), "{e}");
}
