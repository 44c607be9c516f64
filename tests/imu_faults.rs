//! IMU sampling faults on the simulated paper vehicle (seed 1, the
//! scenario's own start-up): a 60 s hole in the IMU record is not integrated,
//! is named in a warning, and the solution re-acquires from the next fixes;
//! short gaps (0.2 s) are integrated and counted in one warning.
//!
//! Measured: clean run max horizontal error 8.45 m; with the 60 s hole the
//! error is 19.3 m at most from 10 s after the hole on (the next fixes
//! re-initialise position and velocity, the GNSS course the heading; the
//! vehicle turned by 150 deg during the hole), against 140 m before the
//! heading was re-acquired and hundreds of metres when such a hole was
//! integrated as one step. Asserted: within 3x the clean maximum.

use kestrel::nav::earth::enu_difference;
use kestrel::nav::integrator::run;
use kestrel::nav::navigator::NavEvent;
use kestrel::signal::PrefilterSpec;
use kestrel::sim::monte_carlo::config_for;
use kestrel::sim::scenario::Scenario;

fn max_h_error(
    sol: &kestrel::nav::integrator::Solution,
    truth: &[kestrel::nav::mechanization::NavState],
    skip: (f64, f64),
) -> f64 {
    sol.records
        .iter()
        .filter(|r| !(r.t >= skip.0 && r.t <= skip.1))
        .filter_map(|r| {
            let t = kestrel::sim::sensors::truth_at(truth, r.t)?;
            let e = enu_difference((r.lat, r.lon, r.h), (t.lat, t.lon, t.h));
            Some(e[0].hypot(e[1]))
        })
        .fold(0.0, f64::max)
}

#[test]
fn imu_gaps_are_bridged_and_named() {
    let s = Scenario::built_in("paper-vehicle").expect("built-in");
    let data = s.simulate(1, None).expect("simulate");
    let cfg = config_for(&s, &data.truth[0], &PrefilterSpec::None, 1);
    let t0 = data.imu[0].t;
    let clean = run(&data.imu, &data.gnss, &cfg).expect("clean run");
    let clean_max = max_h_error(&clean, &data.truth, (f64::NAN, f64::NAN));
    assert!(
        !clean
            .events
            .iter()
            .any(|e| matches!(e, NavEvent::Warning { .. })),
        "{:?}",
        clean.events
    );
    // A 60 s hole.
    let hole = (t0 + 200.0, t0 + 260.0);
    let holed: Vec<_> = data
        .imu
        .iter()
        .filter(|x| !(x.t > hole.0 && x.t < hole.1))
        .copied()
        .collect();
    let sol = run(&holed, &data.gnss, &cfg).expect("runs across the hole");
    let warned = sol.events.iter().any(
        |e| matches!(e, NavEvent::Warning { message, .. } if message.starts_with("IMU gap of 60.")),
    );
    assert!(warned, "{:?}", sol.events);
    // Re-acquired within 10 s of the hole's end (measured 10.4 m against
    // a clean 8.5 m; 19.3 m before the constant-velocity channel covered
    // the heading lost in the gap).
    let after = max_h_error(&sol, &data.truth, (hole.0, hole.1 + 10.0));
    println!("clean max {clean_max:.2} m, with the hole {after:.2} m");
    assert!(
        after < 3.0 * clean_max,
        "{after} m against clean {clean_max} m"
    );
    // Short gaps: integrated, counted once.
    let gappy: Vec<_> = data
        .imu
        .iter()
        .enumerate()
        .filter(|(i, _)| !(i % 5000 < 20 && *i > 100))
        .map(|(_, x)| *x)
        .collect();
    let sol = run(&gappy, &data.gnss, &cfg).expect("runs with short gaps");
    let counted: Vec<_> = sol
        .events
        .iter()
        .filter_map(|e| match e {
            NavEvent::Warning { message, .. } if message.starts_with("IMU: ") => Some(message),
            _ => None,
        })
        .collect();
    assert_eq!(counted.len(), 1, "{:?}", sol.events);
    assert!(
        counted[0].contains("gaps longer than 5 sample periods"),
        "{}",
        counted[0]
    );
    let m = max_h_error(&sol, &data.truth, (f64::NAN, f64::NAN));
    assert!(m < 1.5 * clean_max, "{m} m against clean {clean_max} m");
}

/// The names of the warnings of a run.
fn warnings(sol: &kestrel::nav::integrator::Solution) -> Vec<String> {
    sol.events
        .iter()
        .filter_map(|e| match e {
            NavEvent::Warning { message, .. } => Some(message.clone()),
            _ => None,
        })
        .collect()
}

/// Sample faults on the same run (seed 1): a single 1e6 rad/s gyro sample,
/// 2 s of the accelerometer at its 16 g rail (the range in the
/// configuration), and a gyro frozen for 60 s. Each is named in a warning
/// and the whole solution stays within 3x the clean run's maximum
/// horizontal error (8.45 m); the figures are printed.
#[test]
fn spikes_saturation_and_a_frozen_gyro_are_named_and_bounded() {
    let s = Scenario::built_in("paper-vehicle").expect("built-in");
    let data = s.simulate(1, None).expect("simulate");
    let mut cfg = config_for(&s, &data.truth[0], &PrefilterSpec::None, 1);
    cfg.imu_faults.accel_range = Some(16.0 * 9.80665);
    let t0 = data.imu[0].t;
    let clean = run(&data.imu, &data.gnss, &cfg).expect("clean run");
    assert!(warnings(&clean).is_empty(), "{:?}", warnings(&clean));
    let clean_max = max_h_error(&clean, &data.truth, (f64::NAN, f64::NAN));
    let idx = |t: f64| {
        data.imu
            .iter()
            .position(|x| x.t >= t0 + t)
            .expect("in range")
    };
    // One gyro spike.
    let mut spiked = data.imu.clone();
    spiked[idx(150.0)].gyro[2] = 1e6;
    // 2 s at the accelerometer rail.
    let mut railed = data.imu.clone();
    for x in &mut railed[idx(150.0)..idx(152.0)] {
        x.accel[0] = 16.0 * 9.80665;
    }
    // The vertical gyro frozen for 60 s at the value it had.
    let mut frozen = data.imu.clone();
    let (a, b) = (idx(150.0), idx(210.0));
    let v = frozen[a].gyro[2];
    for x in &mut frozen[a..b] {
        x.gyro[2] = v;
    }
    for (name, imu, key) in [
        ("spike", spiked, "spike"),
        ("saturation", railed, "saturated"),
        ("frozen gyro", frozen, "stuck"),
    ] {
        let sol = run(&imu, &data.gnss, &cfg).expect("runs");
        let w = warnings(&sol);
        assert!(
            w.iter().any(|m| m.starts_with("IMU: ") && m.contains(key)),
            "{name}: {w:?}"
        );
        let m = max_h_error(&sol, &data.truth, (f64::NAN, f64::NAN));
        println!("{name}: max horizontal error {m:.2} m (clean {clean_max:.2} m)");
        assert!(
            m < 3.0 * clean_max,
            "{name}: {m} m against clean {clean_max} m"
        );
    }
}

/// Frozen channels and a rail with no range configured, on seeds 1-3
/// (an independent review found the single-seed test above too kind: on
/// seed 2 a frozen accelerometer gave 32 m, a frozen pitch gyro 1.1 km on
/// seeds 1-3, a 16 g rail with no range 42 m). A stuck channel now gets its
/// running mean from before it froze, what the samples integrated before it
/// was recognised is taken out of the state, a stuck roll or pitch gyro no
/// longer grows the attitude covariance without bound, and a stuck heading
/// gyro turns with the direction of travel: between GNSS courses its
/// stand-in is the turn rate of the INS's own velocity from its horizontal
/// acceleration, `a_perp / v` (above 3 m/s; the rate between two courses 3
/// s apart lagged the turn's start and end). The paper vehicle's IMU is
/// written right-forward-up: gyro x is the pitch gyro, accelerometer x the
/// lateral one, y the forward one. Each case is named and within 3x the
/// clean maximum; measured (seed 1 / 2 / 3, clean 8.45 / 7.37 / 7.58 m):
/// pitch gyro 200-260 s 15.9 / 13.4 / 7.6 m, yaw gyro 150-210 s (a stop
/// and two speed changes) 13.7 / 9.3 / 18.3 m, yaw gyro 200-260 s (through
/// the 180 deg turn) 12.3 / 12.0 / 16.0 m (26.7-38.1 m, 3.2-6.0x, with the
/// rate of the courses), lateral accelerometer 150-210 s 9.0 / 8.3 / 16.7
/// m, vertical 8.6 / 7.4 / 7.6 m, rail 8.4 / 7.4 / 7.3 m. Seeds 1-5 of the
/// yaw gyro (`imu_fault_study`): at most 2.72x the clean maximum.
///
/// Not bounded (`cargo run --release --example imu_fault_study 5`, seeds
/// 1-5): the forward accelerometer frozen through the turn and its speed
/// changes (200-260 s: 17.8-31.7 m, 2.0-4.2x; the speed between fixes is
/// left to the GNSS, which overshoots on 2 m fixes 3 s apart).
#[test]
fn frozen_channels_and_an_unranged_rail_are_bounded_on_three_seeds() {
    let s = Scenario::built_in("paper-vehicle").expect("built-in");
    for seed in 1..=3 {
        let data = s.simulate(seed, None).expect("simulate");
        let cfg = config_for(&s, &data.truth[0], &PrefilterSpec::None, seed);
        let t0 = data.imu[0].t;
        let clean = run(&data.imu, &data.gnss, &cfg).expect("clean run");
        let clean_max = max_h_error(&clean, &data.truth, (f64::NAN, f64::NAN));
        let freeze = |ch: usize, from: f64, to: f64| {
            let mut imu = data.imu.clone();
            kestrel::sim::faults::freeze(&mut imu, ch, t0 + from, t0 + to);
            imu
        };
        let mut railed = data.imu.clone();
        kestrel::sim::faults::hold(&mut railed, 3, t0 + 150.0, t0 + 152.0, 16.0 * 9.80665);
        for (name, imu, key) in [
            ("pitch gyro frozen", freeze(0, 200.0, 260.0), "gyro x stuck"),
            ("yaw gyro frozen", freeze(2, 150.0, 210.0), "gyro z stuck"),
            (
                "yaw gyro frozen through the turn",
                freeze(2, 200.0, 260.0),
                "gyro z stuck",
            ),
            (
                "lateral accelerometer frozen",
                freeze(3, 150.0, 210.0),
                "accelerometer x stuck",
            ),
            (
                "vertical accelerometer frozen",
                freeze(5, 200.0, 260.0),
                "accelerometer z stuck",
            ),
            ("16 g rail, no range", railed, "accelerometer x stuck"),
        ] {
            let sol = run(&imu, &data.gnss, &cfg).expect("runs");
            let w = warnings(&sol);
            assert!(w.iter().any(|m| m.contains(key)), "{name}: {w:?}");
            let m = max_h_error(&sol, &data.truth, (f64::NAN, f64::NAN));
            println!("seed {seed}, {name}: max {m:.2} m (clean {clean_max:.2} m)");
            assert!(
                m < 3.0 * clean_max,
                "seed {seed}, {name}: {m} m against clean {clean_max} m"
            );
        }
    }
}
