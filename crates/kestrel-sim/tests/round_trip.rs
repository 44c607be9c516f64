//! Error-free simulation mechanizes back to truth: forward mechanization of the
//! inverse mechanization's output, from the true initial state, stays within
//! the bounds stated here (measured: see the printed figures).
//! - `paper-uav`, 80 s: below 1 mm in position, 1e-6 m/s, 1e-9 rad;
//! - `paper-vehicle`, 10 min: below 1 mm in position.
//!
//! Measured: 0.11 mm / 7e-11 m/s / 7e-14 rad (80 s) and 0.07 mm (10 min).

use kestrel_nav::earth::enu_difference;
use kestrel_nav::imu::ImuIncrement;
use kestrel_nav::mechanization::Strapdown;
use kestrel_sim::scenario::Scenario;

fn round_trip(name: &str) -> (f64, f64, f64) {
    let s = Scenario::built_in(name).expect("built-in");
    let clean = s.clean(None).expect("clean data");
    let mut ins = Strapdown::new(clean.truth[0]);
    let (mut dp, mut dv, mut da) = (0.0f64, 0.0f64, 0.0f64);
    for k in 1..clean.imu.len() {
        ins.step(&ImuIncrement::from_rates(&clean.imu[k - 1], &clean.imu[k]));
        let (a, b) = (ins.state(), &clean.truth[k]);
        dp = dp.max(enu_difference((a.lat, a.lon, a.h), (b.lat, b.lon, b.h)).norm());
        dv = dv.max((a.vel - b.vel).norm());
        da = da.max((a.q_nb.inverse() * b.q_nb).angle());
    }
    println!(
        "{name}: {:.1} s, max position error {dp:e} m, velocity {dv:e} m/s, attitude {da:e} rad",
        clean.truth.last().map(|t| t.t).unwrap_or(0.0)
    );
    (dp, dv, da)
}

#[test]
fn paper_uav_round_trip() {
    let (dp, dv, da) = round_trip("paper-uav");
    assert!(dp < 1e-3 && dv < 1e-6 && da < 1e-9, "{dp} {dv} {da}");
}

#[test]
fn paper_vehicle_round_trip() {
    let (dp, _, _) = round_trip("paper-vehicle");
    assert!(dp < 1e-3, "{dp}");
}

#[test]
fn scenario_files_parse_and_reject_mistakes() {
    for name in kestrel_sim::scenario::BUILT_IN {
        let s = Scenario::built_in(name).expect("built-in parses");
        let again = Scenario::from_json(&s.to_json()).expect("round trip");
        assert_eq!(s, again);
    }
    let err = Scenario::built_in("moon-lander").expect_err("unknown");
    assert!(err.to_string().contains("paper-uav"));
    let text = Scenario::built_in("static")
        .expect("static")
        .to_json()
        .replace("\"rate_hz\": 100.0", "\"rate_hz\": -1.0");
    assert!(Scenario::from_json(&text).is_err());
    let text = Scenario::built_in("static")
        .expect("static")
        .to_json()
        .replace("\"hold\"", "\"hover\"");
    assert!(Scenario::from_json(&text).is_err());
}
