//! The consumer-MEMS platform scenarios `pedestrian`, `ugv` and `slow-rover`:
//! their truth has the stated properties (speeds, static part, start in
//! motion, turn rates), the IMU file axes round-trip to the body frame, the
//! filter set-up is `Auto` with the heading unknown, and, with the start-up
//! forced to `given`, the filter follows the simulation (figures printed).

use kestrel_nav::integrator::{Initialization, run};
use kestrel_nav::io::kestrel_csv::{format_imu, read_imu};
use kestrel_nav::mechanization::NavState;
use kestrel_signal::PrefilterSpec;
use kestrel_sim::monte_carlo::{config_for, score, score_from};
use kestrel_sim::scenario::{FilterInit, Scenario};
use nalgebra::Vector3;

const G: f64 = 9.80;

fn speeds(truth: &[NavState]) -> Vec<f64> {
    truth.iter().map(|s| s.vel.norm()).collect()
}

/// Heading rate (deg/s) between consecutive truth samples.
fn yaw_rates(truth: &[NavState]) -> Vec<f64> {
    truth
        .windows(2)
        .map(|w| {
            let d = w[1].euler().2 - w[0].euler().2;
            let d =
                (d + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
            d.to_degrees() / (w[1].t - w[0].t)
        })
        .collect()
}

/// Total heading change (deg) of each turn: a run of samples turning faster
/// than 2 deg/s.
fn turns(rates: &[f64], dt: f64) -> Vec<f64> {
    let mut out = Vec::new();
    let mut acc = 0.0;
    for r in rates {
        if r.abs() > 2.0 {
            acc += r * dt;
        } else if acc != 0.0 {
            out.push(acc);
            acc = 0.0;
        }
    }
    if acc != 0.0 {
        out.push(acc);
    }
    out
}

fn std_dev(x: impl Iterator<Item = f64> + Clone) -> f64 {
    let n = x.clone().count() as f64;
    let m = x.clone().sum::<f64>() / n;
    (x.map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
}

fn duration_ok(s: &Scenario) {
    let d = s.motion.duration().expect("duration");
    assert!((180.0..=300.0).contains(&d), "{}: {d} s", s.name);
}

fn auto_config(s: &Scenario, course: f64) {
    assert_eq!(s.filter.init, FilterInit::Auto);
    let truth0 = s.clean(Some(1.0)).expect("clean").truth[0];
    let cfg = config_for(s, &truth0, &PrefilterSpec::None, 1);
    assert_eq!(cfg.init, Initialization::Auto, "{}", s.name);
    assert_eq!(cfg.heading.initial, None);
    assert!(cfg.heading.yaw_estimator);
    assert_eq!(cfg.heading.course_speed, course);
}

/// Run the scenario once with the start-up forced to `given`; return the
/// per-axis position RMS (m) and the mean NEES over the GNSS updates, printed
/// for the record.
fn given_rms(name: &str, seed: u64) -> (Vector3<f64>, f64) {
    let mut s = Scenario::built_in(name).expect("built-in");
    s.filter.init = FilterInit::Given;
    let mut data = s.simulate(seed, None).expect("simulate");
    // The "3 s + 2 m" protocol on top of the scenario's 4 Hz RTK fixes.
    data.gnss = kestrel_nav::protocol::decimate_with_noise(&data.gnss, 12, 2.0, seed);
    let cfg = config_for(&s, &data.truth[0], &PrefilterSpec::None, seed);
    assert!(matches!(cfg.init, Initialization::Given(_)));
    let sol = run(&data.imu, &data.gnss, &cfg).expect("filter runs");
    let r = score(&data, &sol);
    let late = score_from(&data, &sol, 60.0);
    let h = (r.rms[0].powi(2) + r.rms[1].powi(2)).sqrt();
    let nees = r.nees.iter().map(|x| x.1).sum::<f64>() / r.nees.len().max(1) as f64;
    println!(
        "{name} (given, seed {seed}): RMS E {:.3} N {:.3} U {:.3} m (horizontal {h:.3}); after 60 s E {:.3} N {:.3} U {:.3}; max {:.2} {:.2} {:.2} m; {} GNSS updates, mean NEES {nees:.2} (6 dof)",
        r.rms[0],
        r.rms[1],
        r.rms[2],
        late.rms[0],
        late.rms[1],
        late.rms[2],
        r.max[0],
        r.max[1],
        r.max[2],
        sol.gnss_updates
    );
    (r.rms, nees)
}

#[test]
fn pedestrian_stands_then_walks_with_tight_turns() {
    let s = Scenario::built_in("pedestrian").expect("built-in");
    duration_ok(&s);
    assert_eq!(s.rate_hz, 100.0);
    assert!(s.imu_axes.is_body());
    auto_config(&s, 0.8);
    let clean = s.clean(None).expect("clean");
    let v = speeds(&clean.truth);
    let dt = 1.0 / s.rate_hz;
    // Standing for the first 10 s exactly, walking at 1.0-1.5 m/s once the
    // first 1.6 s acceleration is over.
    for (k, st) in clean.truth.iter().enumerate() {
        if st.t <= 10.0 {
            assert_eq!(v[k], 0.0, "moving at {} s", st.t);
        } else if st.t > 11.7 {
            assert!(
                (1.0 - 1e-9..=1.5 + 1e-9).contains(&v[k]),
                "{} m/s at {} s",
                v[k],
                st.t
            );
        }
    }
    // Tight turns: 90-180 deg at 30-60 deg/s.
    let rates = yaw_rates(&clean.truth);
    let peak = rates.iter().fold(0.0f64, |a, r| a.max(r.abs()));
    assert!((59.0..=60.5).contains(&peak), "peak turn rate {peak} deg/s");
    let t = turns(&rates, dt);
    assert_eq!(t.len(), 6, "{t:?}");
    assert!(t.iter().all(|a| (89.0..=181.0).contains(&a.abs())), "{t:?}");
    assert_eq!(t.iter().filter(|a| a.abs() > 179.0).count(), 2, "{t:?}");

    // The standing part is truly static: the realised IMU differs from the
    // error-free one by sensor errors only (white noise: 180 ug/sqrt(Hz) at
    // 100 Hz is 0.018 m/s^2 per sample, 0.015 (deg/s)/sqrt(Hz) is 0.15 deg/s;
    // bound 2x), while walking the vibration (1.2 m/s^2 vertical step line,
    // std about 0.85 m/s^2) dominates.
    let data = s.realise(&clean, 3).expect("realise");
    let diff = |k: usize, axis: usize, gyro: bool| {
        let (a, b) = (&data.imu[k], &clean.imu[k]);
        if gyro {
            (a.gyro - b.gyro)[axis].to_degrees()
        } else {
            (a.accel - b.accel)[axis]
        }
    };
    let still = 1..999;
    let walking = 2000..12000;
    for axis in 0..3 {
        let sa = std_dev(still.clone().map(|k| diff(k, axis, false)));
        let sg = std_dev(still.clone().map(|k| diff(k, axis, true)));
        assert!(
            sa < 0.036 && sg < 0.3,
            "standing axis {axis}: accel {sa} gyro {sg}"
        );
    }
    let up = std_dev(walking.clone().map(|k| diff(k, 2, false)));
    let gyro_up = std_dev(walking.clone().map(|k| diff(k, 2, true)));
    assert!(up > 0.7, "walking vertical accel std {up}");
    assert!(gyro_up > 2.0, "walking yaw-rate vibration std {gyro_up}");
    // The device is held with 3 deg of roll: visible in the error-free
    // specific force while standing, f_x = -g sin(roll).
    let fx = still.clone().map(|k| clean.imu[k].accel[0]).sum::<f64>() / 998.0;
    assert!((fx + G * 3f64.to_radians().sin()).abs() < 0.01, "f_x {fx}");
}

#[test]
fn ugv_moves_from_the_first_sample_and_writes_frd() {
    let s = Scenario::built_in("ugv").expect("built-in");
    duration_ok(&s);
    assert_eq!(s.rate_hz, 200.0);
    assert_eq!(s.imu_axes.as_str(), "FRD");
    auto_config(&s, 0.8);
    let clean = s.clean(None).expect("clean");
    let v = speeds(&clean.truth);
    assert_eq!(v[0], 1.5, "moving at sample 0");
    assert!(v.iter().all(|x| (1.0 - 1e-9..=2.0 + 1e-9).contains(x)));
    assert!(v.iter().any(|x| *x > 1.99) && v.iter().any(|x| *x < 1.01));
    let rates = yaw_rates(&clean.truth);
    let peak = rates.iter().fold(0.0f64, |a, r| a.max(r.abs()));
    assert!((44.0..=45.5).contains(&peak), "peak turn rate {peak} deg/s");
    let t = turns(&rates, 1.0 / s.rate_hz);
    assert_eq!(t.len(), 5, "{t:?}");

    // File axes: the first 30 s (a straight line, then a +30 deg/s turn, i.e.
    // clockwise seen from above) written as FRD, through the CSV and back.
    let data = s.realise(&clean, 2).expect("realise");
    let part = &data.imu[..6000];
    let file = s.imu_in_file_axes(part);
    let path = std::env::temp_dir().join(format!("kestrel-ugv-frd-{}.csv", std::process::id()));
    std::fs::write(&path, format_imu(&file)).expect("write");
    let back = read_imu(&path).expect("read");
    let _ = std::fs::remove_file(&path);
    assert_eq!(back.len(), part.len());
    let mut worst = 0.0f64;
    for (a, b) in back.iter().zip(part) {
        let a = s.imu_axes.to_body(a);
        worst = worst
            .max((a.gyro - b.gyro).abs().max())
            .max((a.accel - b.accel).abs().max());
    }
    // 13 significant digits in the file.
    assert!(worst < 1e-10, "round trip {worst}");
    // In FRD (error-free samples) gravity reads on -z, forward is x, and a
    // clockwise turn is +z.
    let ideal = s.imu_in_file_axes(&clean.imu[..6000]);
    let mean = |r: std::ops::Range<usize>, f: &dyn Fn(&kestrel_nav::imu::ImuSample) -> f64| {
        let n = r.len() as f64;
        r.map(|k| f(&ideal[k])).sum::<f64>() / n
    };
    assert!((mean(0..4000, &|x| x.accel[2]) + G).abs() < 0.02);
    assert!(mean(0..4000, &|x| x.accel[0]).abs() < 1e-3);
    // The turn's centripetal acceleration v w = 1.5 * 0.52 m/s^2 points to
    // the right (+y in FRD).
    let turn_rate = mean(5100..5500, &|x| x.gyro[2]).to_degrees();
    assert!((turn_rate - 30.0).abs() < 0.05, "turn {turn_rate} deg/s");
    let lateral = mean(5100..5500, &|x| x.accel[1]);
    assert!(
        (lateral - 1.5 * 30f64.to_radians()).abs() < 0.02,
        "lateral {lateral}"
    );
    let body_rate = mean(5100..5500, &|x| s.imu_axes.to_body(x).gyro[2]).to_degrees();
    assert!(
        (body_rate + 30.0).abs() < 0.05,
        "body up-axis rate {body_rate}"
    );
}

#[test]
fn slow_rover_moves_slowly_from_the_start_with_gentle_turns() {
    let s = Scenario::built_in("slow-rover").expect("built-in");
    duration_ok(&s);
    assert_eq!(s.rate_hz, 100.0);
    assert!(s.imu_axes.is_body());
    auto_config(&s, 0.25);
    let clean = s.clean(None).expect("clean");
    let v = speeds(&clean.truth);
    assert_eq!(v[0], 0.4, "moving at sample 0");
    assert!(v.iter().all(|x| (0.3 - 1e-9..=0.5 + 1e-9).contains(x)));
    let rates = yaw_rates(&clean.truth);
    let peak = rates.iter().fold(0.0f64, |a, r| a.max(r.abs()));
    assert!((7.9..=8.1).contains(&peak), "peak turn rate {peak} deg/s");
    let t = turns(&rates, 1.0 / s.rate_hz);
    assert_eq!(t.len(), 4, "{t:?}");
    assert!(t.iter().all(|a| (29.0..=91.0).contains(&a.abs())), "{t:?}");
}

/// With the start-up forced to `given` and the "3 s + 2 m" GNSS protocol,
/// the filter follows the simulation on each platform: the per-axis position RMS over the whole run stays below
/// 1.5 times the 2 m GNSS noise (with consumer MEMS and one position fix
/// every 3 s the filter cannot average the fixes much; measured 1.3-2.6 m),
/// and the mean NEES of position and velocity (6 dof, expected 6) is within
/// a factor 2 of its expectation (measured 3.9-4.7 on seed 1; 4-8 on
/// seeds 1-5). A diverging filter, or a simulation inconsistent with the
/// filter's model, fails both.
#[test]
fn given_start_follows_each_platform() {
    for name in ["pedestrian", "ugv", "slow-rover"] {
        let (rms, nees) = given_rms(name, 1);
        assert!(rms.iter().all(|v| *v < 3.0), "{name}: RMS {rms:?} m");
        assert!((3.0..=12.0).contains(&nees), "{name}: mean NEES {nees}");
    }
}

/// Scoring by time: a solution whose records start late is scored over the
/// epochs it has, and `score_from` leaves out the first seconds.
#[test]
fn score_matches_records_by_time() {
    let mut s = Scenario::built_in("slow-rover").expect("built-in");
    s.filter.init = FilterInit::Given;
    let data = s.simulate(4, Some(40.0)).expect("simulate");
    let cfg = config_for(&s, &data.truth[0], &PrefilterSpec::None, 4);
    let mut sol = run(&data.imu, &data.gnss, &cfg).expect("runs");
    let full = score(&data, &sol);
    let from = score_from(&data, &sol, 20.0);
    // By hand over the records at t >= 20 s (truth index = record index + 1).
    let mut sq = Vector3::zeros();
    let mut n = 0.0;
    for (i, r) in sol.records.iter().enumerate() {
        if r.t >= 20.0 {
            let t = &data.truth[i + 1];
            let e = kestrel_nav::earth::enu_difference((r.lat, r.lon, r.h), (t.lat, t.lon, t.h));
            sq += e.component_mul(&e);
            n += 1.0;
        }
    }
    assert_eq!(from.rms, (sq / n).map(f64::sqrt));
    assert_ne!(from.rms, full.rms);
    assert!(from.nees.iter().all(|(t, _)| *t >= 20.0));
    // Dropping the records before 20 s (a late start) scores the same.
    sol.records.retain(|r| r.t >= 20.0);
    assert_eq!(score(&data, &sol).rms, from.rms);
    // No record scored: NaN, never a flattering zero.
    assert!(
        score_from(&data, &sol, 1000.0)
            .rms
            .iter()
            .all(|x| x.is_nan())
    );
}

/// The new scenario fields have defaults that keep older files valid, and
/// mistakes in them are errors that name the field.
#[test]
fn new_fields_default_and_reject_mistakes() {
    let s = Scenario::built_in("static").expect("static");
    assert!(s.imu_axes.is_body());
    assert_eq!(s.filter.init, FilterInit::Given);
    assert_eq!(s.score_from_s, 0.0);
    let ugv = Scenario::built_in("ugv").expect("ugv").to_json();
    for (from, to, field) in [
        ("\"imu_axes\": \"FRD\"", "\"imu_axes\": \"RFD\"", "imu_axes"),
        ("\"imu_axes\": \"FRD\"", "\"imu_axes\": \"FRX\"", "imu_axes"),
        ("\"init\": \"auto\"", "\"init\": \"guess\"", "guess"),
        (
            "\"freq_hz\": 24.0",
            "\"freq_hz\": 120.0",
            "gyro_lines[0].freq_hz",
        ),
        (
            "\"moving_speed\": 0.5",
            "\"moving_speed\": 0.0",
            "moving_speed",
        ),
        (
            "\"score_from_s\": 0.0",
            "\"score_from_s\": -5.0",
            "score_from_s",
        ),
    ] {
        assert!(ugv.contains(from), "{from}");
        let e = Scenario::from_json(&ugv.replace(from, to))
            .expect_err(to)
            .to_string();
        assert!(e.contains(field), "{to}: {e}");
    }
}
