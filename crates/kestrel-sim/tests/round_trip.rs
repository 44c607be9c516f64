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

/// The truth walk gives `truth_at`'s position bit for bit: at every sample,
/// between samples, going back, before the start, after the end and at NaN.
#[test]
fn truth_walk_is_truth_at_position() {
    use kestrel_sim::sensors::{TruthWalk, truth_at};
    let s = kestrel_sim::scenario::Scenario::built_in("paper-vehicle").expect("scenario");
    let truth = s.clean(Some(20.0)).expect("clean").truth;
    let (t0, t1) = (truth[0].t, truth[truth.len() - 1].t);
    let mut times: Vec<f64> = truth.iter().map(|x| x.t).collect();
    times.extend(truth.windows(2).map(|w| 0.3 * w[0].t + 0.7 * w[1].t));
    times.sort_by(f64::total_cmp);
    // Backwards jumps, repeats and times outside the trajectory.
    times.extend([
        t0 + 5.0,
        t0 + 5.0,
        t0 + 2.5,
        t0 - 1.0,
        t0,
        t1,
        t1 + 1.0,
        f64::NAN,
        t0 + 3.0,
    ]);
    let mut walk = TruthWalk::new(&truth);
    let mut inside = 0;
    for t in times {
        let want = truth_at(&truth, t).map(|x| (x.lat.to_bits(), x.lon.to_bits(), x.h.to_bits()));
        let got = walk
            .position_at(t)
            .map(|(a, b, c)| (a.to_bits(), b.to_bits(), c.to_bits()));
        assert_eq!(got, want, "t = {t}");
        inside += usize::from(want.is_some());
    }
    assert!(inside > 2 * truth.len() - 2, "{inside}");
}
