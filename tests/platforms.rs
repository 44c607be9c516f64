//! The own-recording platforms in simulation (`pedestrian`, `ugv`,
//! `slow-rover`), each started as a user without truth would: standstill
//! search, heading unknown, default settings. 20 seeds per scenario.
//!
//! Measured (2-core AMD EPYC, `cargo run --release --example platforms`):
//! on the scenarios' 4 Hz RTK-grade fixes the heading error 60 s after the
//! start of motion is at most 2.2 deg (pedestrian, yaw estimator) and 4.0
//! deg (ugv, mounted FRD in its file, moving from the first sample); the
//! slow rover's median is 1.3 deg, max 7.5, 17 of 20 under 5 (its 450
//! deg/h vertical gyro bias is not observable without a static part or a
//! motion constraint: 7.5 deg per minute for a 1-sigma bias; later courses
//! refine the heading again once it has drifted, see
//! `a_drifting_course_heading_is_refined_again`; 11 of 20 without), so it
//! is not asserted here. In the "3 s + 2 m" protocol the smoothed solution beats
//! the raw fixes on both horizontal axes in 20/20 runs on each, and the
//! forward solution beats them on average on each (pedestrian 1.76 / 1.74
//! m, ugv 1.76 / 1.67 m, slow rover 1.19 / 1.21 m in 20 of 20 runs, against
//! 1.95 / 1.97 m), though the pedestrian's and the slow rover's heading is
//! not known within 60 s from 2 m fixes every 3 s (the ugv's is, median 3.6
//! deg, from chords up to 30 s long), which is the open part of the issue.
//!
//! The wheeled platforms with the non-holonomic constraint, as their set-up
//! would say (`constraints = ["nhc"]`, the mounting from the calibration
//! pass as in `kestrel run`; the slow rover's is refused, its pass's heading
//! too uncertain, and 0 assumed): on RTK fixes the slow rover's heading
//! error at 60 s is at most 0.6 deg (median 0.3), the ugv's 0.8; in the
//! "3 s + 2 m" protocol the ugv's forward solution beats the fixes on
//! average (1.06 / 1.38 m against 1.95 / 1.97 m, 18 of 20 runs on both
//! axes), the slow rover's heading is still not found there.

use kestrel::nav::navigator::AlignmentMethod;
use kestrel::sim::experiments::{GnssProtocol, PlatformRun, platform_study, platform_study_with};
use kestrel::sim::scenario::Scenario;

const RUNS: usize = 20;

fn study(name: &str, protocol: Option<GnssProtocol>) -> Vec<PlatformRun> {
    let s = Scenario::built_in(name).expect("built-in");
    platform_study(&s, RUNS, 1, protocol, 60.0).expect("runs")
}

#[test]
fn heading_within_5_deg_60_s_into_motion_on_rtk_fixes() {
    for (name, method) in [
        ("pedestrian", AlignmentMethod::Standstill),
        ("ugv", AlignmentMethod::InMotion),
    ] {
        for r in study(name, None) {
            assert_eq!(r.start, Some(method), "{name} seed {}", r.seed);
            let e = r
                .heading_error_60_deg
                .expect("solution reaches 60 s of motion");
            assert!(e < 5.0, "{name} seed {}: heading error {e:.1} deg", r.seed);
            assert!(
                r.heading_set_after_s.is_some_and(|t| t < 60.0),
                "{name} seed {}: heading set at {:?}",
                r.seed,
                r.heading_set_after_s
            );
            // With RTK-grade fixes the forward solution stays at their level.
            assert!(r.rms.iter().all(|v| *v < 0.05), "{name}: {:?}", r.rms);
        }
    }
}

/// A wheeled platform's heading is observable at any speed once the NHC
/// ties the body to its direction of travel: the slow rover (0.3-0.5 m/s,
/// no static part, 450 deg/h of vertical gyro bias) keeps it within 2 deg
/// (0.6 measured) where without the constraint it drifts to 13 deg, which
/// needs the NHC's default minimum speed below its 0.3 m/s (it was 1 m/s).
#[test]
fn the_nhc_holds_a_slow_rovers_heading_on_rtk_fixes() {
    for name in ["slow-rover", "ugv"] {
        let s = Scenario::built_in(name).expect("built-in");
        let rows =
            platform_study_with(&s, 10, 1, None, 60.0, &|c| c.nhc.enabled = true).expect("runs");
        for r in &rows {
            let e = r
                .heading_error_60_deg
                .expect("solution reaches 60 s of motion");
            assert!(e < 2.0, "{name} seed {}: heading error {e:.1} deg", r.seed);
            assert!(r.rms.iter().all(|v| *v < 0.05), "{name}: {:?}", r.rms);
        }
    }
    // Without it the slow rover's heading drifts (the test above leaves it
    // out for that reason): the constraint, not the seeds, makes the
    // difference.
    let s = Scenario::built_in("slow-rover").expect("built-in");
    let worst = platform_study(&s, 10, 1, None, 60.0)
        .expect("runs")
        .iter()
        .filter_map(|r| r.heading_error_60_deg)
        .fold(0.0, f64::max);
    assert!(
        worst > 5.0,
        "slow rover without the NHC: worst {worst:.1} deg"
    );
}

#[test]
fn smoothed_solution_beats_the_raw_fixes_in_the_3s_2m_protocol() {
    let p = Some(GnssProtocol {
        interval_s: 3.0,
        sigma_m: 2.0,
    });
    for (name, need) in [("pedestrian", 20), ("ugv", 20), ("slow-rover", 20)] {
        let rows = study(name, p);
        if name == "slow-rover" {
            // Moving from the first sample: on 2 m fixes the GNSS cannot
            // contradict the detector's standstill at 0.4 m/s, so either
            // start is possible; both must run.
            assert!(rows.iter().all(|r| r.start.is_some()));
        }
        let beats = rows
            .iter()
            .filter(|r| r.smoothed_rms[0] < r.gnss_rms[0] && r.smoothed_rms[1] < r.gnss_rms[1])
            .count();
        assert!(
            beats >= need,
            "{name}: smoothed beats the fixes in {beats}/{RUNS}"
        );
        // While the heading is unknown the horizontal velocity is a
        // constant turning with the gyros (not the strapdown's, pointing
        // wherever the unknown heading says): the forward solution beats
        // the fixes on average on each platform, the slow rover in every
        // run (measured: pedestrian 1.76 / 1.74 m, ugv 1.76 / 1.67 m,
        // slow rover 1.19 / 1.21 m, 20 / 20, against 1.95 / 1.97 m; with the
        // strapdown's velocity 2.33 / 2.45, 1.97 / 1.90 and 2.11 / 2.04 m).
        let mean =
            |f: &dyn Fn(&PlatformRun) -> f64| rows.iter().map(f).sum::<f64>() / rows.len() as f64;
        for axis in 0..2 {
            let (fwd, raw) = (mean(&|r| r.rms[axis]), mean(&|r| r.gnss_rms[axis]));
            assert!(
                fwd < 0.95 * raw,
                "{name} axis {axis}: forward {fwd:.2} m, fixes {raw:.2} m"
            );
        }
        // Like for like, at the fixes' own epochs right after each update:
        // on both axes in 19 (pedestrian) and 20 of 20 runs (measured:
        // 1.42 / 1.42, 1.42 / 1.39 and 1.06 / 1.11 m).
        let at = rows
            .iter()
            .filter(|r| r.rms_at_fixes[0] < r.gnss_rms[0] && r.rms_at_fixes[1] < r.gnss_rms[1])
            .count();
        assert!(
            at >= RUNS - 1,
            "{name}: at the fixes' epochs the forward solution beats them in {at}/{RUNS}"
        );
        if name == "slow-rover" {
            let fwd = rows
                .iter()
                .filter(|r| r.rms[0] < r.gnss_rms[0] && r.rms[1] < r.gnss_rms[1])
                .count();
            assert_eq!(
                fwd, RUNS,
                "slow rover: forward beats the fixes in {fwd}/{RUNS}"
            );
        }
        // Raw fixes are what the protocol says they are.
        for r in &rows {
            assert!(
                (1.3..2.8).contains(&r.gnss_rms[0]),
                "{name}: {:?}",
                r.gnss_rms
            );
        }
    }
}

/// The GNSS course in a steady turn: the chord of a circular arc points
/// midway between the headings at its ends, so the course heading is the
/// chord's direction plus half the turn the gyros measured over it. The ugv
/// circling at 5 m/s and 30 deg/s from its first sample (4 Hz fixes of 5 mm,
/// seeds 1-5): measured heading errors when the course sets it (2.25 s)
/// 0.01-0.23 deg; without the correction -3.6 deg (seed 1: half the 7.5 deg
/// turn over the 0.25 s chord).
#[test]
fn course_heading_in_a_steady_turn_is_corrected_by_half_the_turn() {
    use kestrel::nav::navigator::{HeadingSource, NavEvent};
    use kestrel::sim::motion::Segment;
    let mut s = Scenario::built_in("ugv").expect("built-in");
    s.motion.start.speed = 5.0;
    s.motion.segments = vec![Segment::Turn {
        duration: 40.0,
        rate_deg_s: 30.0,
    }];
    // Fixes precise enough that the turn, not their noise, decides.
    s.gnss.sigma_m = [0.005, 0.005, 0.01];
    for seed in 1..=5 {
        let data = s.simulate(seed, None).expect("simulates");
        let cfg = kestrel::sim::monte_carlo::config_for(
            &s,
            &data.truth[0],
            &kestrel::signal::PrefilterSpec::None,
            seed,
        );
        let sol = kestrel::nav::integrator::run(&data.imu, &data.gnss, &cfg).expect("runs");
        let (t, heading, sigma) = sol
            .events
            .iter()
            .find_map(|e| match e {
                NavEvent::HeadingSet {
                    t,
                    source: HeadingSource::Course,
                    heading,
                    sigma,
                } => Some((*t, *heading, *sigma)),
                _ => None,
            })
            .expect("the course sets the heading");
        let truth = kestrel::sim::sensors::truth_at(&data.truth, t).expect("inside the truth");
        let d = (heading - truth.euler().2 + std::f64::consts::PI)
            .rem_euclid(std::f64::consts::TAU)
            - std::f64::consts::PI;
        println!(
            "seed {seed}: course heading at {:.2} s, error {:.2} deg, sigma {:.2} deg",
            t - data.truth[0].t,
            d.to_degrees(),
            sigma.to_degrees()
        );
        assert!(
            d.abs() < 1f64.to_radians(),
            "seed {seed}: {} deg",
            d.to_degrees()
        );
        assert!(d.abs() < 2.0 * sigma, "seed {seed}: {d} against {sigma}");
    }
}

/// The second pass once the heading is found (`reprocess_s`) carries the
/// heading back to the start by the strapdown's own turn; an IMU gap
/// bridged before that (re-initialised from GNSS, its turn unknown) must
/// leave the run on its first pass rather than start it from a heading the
/// gap made up. The pedestrian, 3 s + 2 m, 2 s of IMU cut out 20 s into the
/// walk: the run ends with a heading, the gap named, and the very solution
/// of a run without the second pass (without the gap the second pass moves
/// the last position by more than 1 mm, so this tells the two apart).
#[test]
fn a_gap_before_the_heading_is_found_skips_the_second_pass() {
    use kestrel::nav::integrator::run;
    use kestrel::signal::PrefilterSpec;
    let s = Scenario::built_in("pedestrian").expect("built-in");
    let clean = s.clean(None).expect("clean");
    let mut data = s.realise(&clean, 1).expect("realise");
    let every = (3.0 * s.gnss.rate_hz).round() as usize;
    data.gnss = kestrel::nav::protocol::decimate_with_noise(&data.gnss, every, 2.0, 1);
    let t0 = data.imu[0].t;
    data.imu.retain(|x| !(x.t > t0 + 30.0 && x.t < t0 + 32.0));
    let mut cfg =
        kestrel::sim::monte_carlo::config_for(&s, &data.truth[0], &PrefilterSpec::None, 1);
    let with = run(&data.imu, &data.gnss, &cfg).expect("run");
    cfg.heading.reprocess_s = 0.0;
    let without = run(&data.imu, &data.gnss, &cfg).expect("run");
    assert!(with.heading_set_at.is_some(), "heading never found");
    let last = |sol: &kestrel::nav::integrator::Solution| *sol.records.last().expect("records");
    let (a, b) = (last(&with), last(&without));
    let d = kestrel::nav::earth::enu_difference((a.lat, a.lon, a.h), (b.lat, b.lon, b.h));
    assert!(d.norm() < 1e-6, "the second pass ran across the gap: {d:?}");
    assert!(
        with.events.iter().any(|e| matches!(e, kestrel::nav::navigator::NavEvent::Warning { message, .. } if message.contains("gap"))),
        "the gap is named"
    );
}

/// A heading taken from the first short GNSS course is refined by the best
/// course of the next seconds: the slow rover's first chord (0.75 s at 0.4
/// m/s on 2 cm fixes) has 5 deg of noise and left the heading 7.2 deg off
/// (seed 1, at 5 s); the refinement at 6.5 s (the fix after the one whose
/// chord came within 1 deg, once the gate has accepted that one) leaves
/// 0.85 deg at 10 s, and the heading sigma goes from 6.9 to 5.1 deg
/// (the set-up's 5 deg offset of the body from its course stays). Without
/// it (`course_settle_s = 0`) the error is 6.3 deg at 10 s.
#[test]
fn a_heading_from_a_short_course_is_refined_by_a_longer_one() {
    use kestrel::nav::integrator::run;
    use kestrel::nav::navigator::{HeadingSource, NavEvent};
    use kestrel::signal::PrefilterSpec;
    let s = Scenario::built_in("slow-rover").expect("built-in");
    let clean = s.clean(Some(20.0)).expect("clean");
    let data = s.realise(&clean, 1).expect("realise");
    let mut cfg =
        kestrel::sim::monte_carlo::config_for(&s, &data.truth[0], &PrefilterSpec::None, 1);
    let heading_error_at = |sol: &kestrel::nav::integrator::Solution, t: f64| {
        let r = sol
            .records
            .iter()
            .find(|r| r.t >= data.truth[0].t + t)
            .expect("record");
        let tr = kestrel::sim::sensors::truth_at(&data.truth, r.t).expect("truth");
        let d = (r.rpy[2] - tr.euler().2).rem_euclid(std::f64::consts::TAU);
        d.min(std::f64::consts::TAU - d).to_degrees()
    };
    let sets = |sol: &kestrel::nav::integrator::Solution| {
        sol.events
            .iter()
            .filter_map(|e| match e {
                NavEvent::HeadingSet { source, sigma, .. } => Some((*source, sigma.to_degrees())),
                _ => None,
            })
            .collect::<Vec<_>>()
    };
    let refined = run(&data.imu, &data.gnss, &cfg).expect("run");
    cfg.heading.course_settle_s = 0.0;
    let once = run(&data.imu, &data.gnss, &cfg).expect("run");
    let (a, b) = (sets(&refined), sets(&once));
    assert_eq!(b.len(), 1, "without refinement: one course heading, {b:?}");
    assert_eq!(b[0].0, HeadingSource::Course);
    assert!(a.len() >= 2, "refined: {a:?}");
    assert_eq!(
        (a[0].0, a[1].0),
        (HeadingSource::Course, HeadingSource::CourseRefined)
    );
    // Later refinements (after the heading drifted) are refinements too.
    assert!(
        a[2..].iter().all(|x| x.0 == HeadingSource::CourseRefined),
        "{a:?}"
    );
    assert!(a[1].1 < a[0].1, "the refined sigma is smaller: {a:?}");
    let (e_refined, e_once) = (
        heading_error_at(&refined, 10.0),
        heading_error_at(&once, 10.0),
    );
    assert!(
        e_refined < 2.0 && e_once > 4.0,
        "heading error at 10 s: refined {e_refined:.2} deg, first course only {e_once:.2} deg"
    );
}

/// A heading from the course drifts with the slow rover's unobserved
/// 450 deg/h vertical gyro bias; later courses refine it again once the
/// filter's heading variance beyond the set-up's 5 deg offset has grown
/// past four times theirs. Seeds 6 and 10, the heading 60 s into motion:
/// 3.07 and 2.17 deg off, after 4 and 3 refinements; with the first
/// refinement only 12.00 and 11.59 deg.
#[test]
fn a_drifting_course_heading_is_refined_again() {
    use kestrel::nav::integrator::run;
    use kestrel::nav::navigator::{HeadingSource, NavEvent};
    use kestrel::signal::PrefilterSpec;
    let s = Scenario::built_in("slow-rover").expect("built-in");
    let clean = s.clean(Some(65.0)).expect("clean");
    for seed in [6, 10] {
        let data = s.realise(&clean, seed).expect("realise");
        let cfg =
            kestrel::sim::monte_carlo::config_for(&s, &data.truth[0], &PrefilterSpec::None, seed);
        let sol = run(&data.imu, &data.gnss, &cfg).expect("run");
        let refinements = sol
            .events
            .iter()
            .filter(|e| {
                matches!(
                    e,
                    NavEvent::HeadingSet {
                        source: HeadingSource::CourseRefined,
                        ..
                    }
                )
            })
            .count();
        let r = sol
            .records
            .iter()
            .find(|r| r.t >= data.truth[0].t + 60.0)
            .expect("record");
        let tr = kestrel::sim::sensors::truth_at(&data.truth, r.t).expect("truth");
        let d = (r.rpy[2] - tr.euler().2).rem_euclid(std::f64::consts::TAU);
        let err = d.min(std::f64::consts::TAU - d).to_degrees();
        println!("seed {seed}: heading error at 60 s {err:.2} deg, {refinements} refinements");
        assert!(refinements >= 2, "seed {seed}: {refinements} refinements");
        assert!(err < 5.0, "seed {seed}: heading {err:.2} deg off at 60 s");
    }
}

/// A static start whose specific force is further from normal gravity than
/// 3 of the set-up's accelerometer-bias sigmas does not take it as the bias
/// along up, and says so (the pedestrian's 10 s standing, the sigma set
/// to 1 ug against the scenario's bias of milli-g); with the scenario's
/// sigma it takes it, silently.
#[test]
fn a_rest_bias_beyond_the_set_ups_sigma_is_named_not_used() {
    use kestrel::nav::integrator::run;
    use kestrel::nav::navigator::NavEvent;
    use kestrel::signal::PrefilterSpec;
    let s = Scenario::built_in("pedestrian").expect("built-in");
    let clean = s.clean(Some(30.0)).expect("clean");
    let data = s.realise(&clean, 1).expect("realise");
    let mut cfg =
        kestrel::sim::monte_carlo::config_for(&s, &data.truth[0], &PrefilterSpec::None, 1);
    let named = |cfg: &kestrel::nav::integrator::IntegratorConfig| {
        run(&data.imu, &data.gnss, cfg)
            .expect("run")
            .events
            .iter()
            .any(|e| matches!(e, NavEvent::Warning { message, .. } if message.starts_with("start: the specific force at rest")))
    };
    assert!(!named(&cfg), "the scenario's own sigma");
    cfg.sigma.accel_bias = 1e-5;
    assert!(named(&cfg), "a 1 ug sigma");
}
