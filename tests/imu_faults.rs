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
    // Re-acquired within 10 s of the hole's end.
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
