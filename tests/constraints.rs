//! The non-holonomic constraint on the simulated paper vehicle (seed 1, the
//! scenario's set-up; GNSS every 3 s with 2 m noise, and 15 s outages every
//! 45 s): it must help where its assumption holds (the simulated car does
//! not slide: body frame = vehicle frame), and where it does not (a mounting
//! 20 deg off; a skid and a crab inserted into the drive) its gate, the slip
//! monitor and the watchdogs must name it and keep it from doing harm.
//!
//! Measured (horizontal RMS / max): 3 s + 2 m 2.48 / 8.45 m without, 1.79 /
//! 6.19 m with; outages 5.55 / 35.2 m without, 3.22 / 13.1 m with. A
//! mounting 20 deg off is caught by the slip monitor (the lateral velocity
//! along the wrong axis changes with every change of speed): 2.60 / 8.47 m
//! in 3 s + 2 m, 5.45 / 31.7 m in outages (before the monitor, 6.96 / 34.5
//! m in 3 s + 2 m). A mounting 5 deg off is not caught until a turn
//! and still costs (3 s + 2 m: 2.93 / 11.7 m; outages 5.25 / 27.6 m, 95 m
//! max before the monitor), which is why the CLI estimates the mounting by
//! a calibration pass.
//!
//! Skid and crab (`nhc_does_no_harm_in_a_skid_or_a_crab`, seeds 1-3, 3 s +
//! 2 m): the maximum horizontal error over the slide and the 30 s after it
//! with the constraint against without: skid 0.82 / 0.66 / 1.06, crab 0.58
//! / 0.86 / 0.61 (bound 1.2). Over 20 seeds (`cargo run --release --example
//! constraints_study`): skid mean 0.80, max 1.06; crab 0.96, 1.41 (2.05,
//! 2.95 without the slip monitor). With the slide inside a GNSS outage the
//! ratio compares two unaided INS drifts (the constraint is off for the
//! slide) and scatters: skid mean 0.66, max 1.71; crab 1.01, 2.66 (2.38,
//! 5.18 without the monitor).

use kestrel::nav::earth::enu_difference;
use kestrel::nav::integrator::{Solution, run};
use kestrel::nav::protocol::{outage_windows, remove_windows};
use kestrel::signal::PrefilterSpec;
use kestrel::sim::monte_carlo::config_for;
use kestrel::sim::motion::Segment;
use kestrel::sim::scenario::Scenario;

/// RMS and max horizontal error against the truth.
fn h_error(sol: &Solution, truth: &[kestrel::nav::mechanization::NavState]) -> (f64, f64) {
    let e: Vec<f64> = sol
        .records
        .iter()
        .filter_map(|r| {
            let t = kestrel::sim::sensors::truth_at(truth, r.t)?;
            let d = enu_difference((r.lat, r.lon, r.h), (t.lat, t.lon, t.h));
            Some(d[0].hypot(d[1]))
        })
        .collect();
    let rms = (e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64).sqrt();

    (rms, e.iter().copied().fold(0.0, f64::max))
}

/// The first stop after the first 60 s of a simulated drive: where the
/// truth speed falls to zero, and where it rises again (s).
fn first_stop(truth: &[kestrel::nav::mechanization::NavState]) -> (f64, f64) {
    let speed = |n: &kestrel::nav::mechanization::NavState| n.vel.norm();
    let t0 = truth[0].t;
    let stop = truth
        .iter()
        .find(|n| n.t > t0 + 60.0 && speed(n) < 1e-6)
        .expect("a stop")
        .t;
    let go = truth
        .iter()
        .find(|n| n.t > stop && speed(n) > 1e-6)
        .expect("a start")
        .t;
    (stop, go)
}

#[test]
fn nhc_helps_where_it_holds_and_does_no_harm_where_it_does_not() {
    let s = Scenario::built_in("paper-vehicle").expect("built-in");
    let data = s.simulate(1, None).expect("simulate");
    let cfg = config_for(&s, &data.truth[0], &PrefilterSpec::None, 1);
    let (f, l) = (data.gnss[0].t, data.gnss[data.gnss.len() - 1].t);
    let outages = remove_windows(&data.gnss, &outage_windows(f, l, 40.0, 15.0, 30.0));
    let mut nhc = cfg.clone();
    nhc.nhc.enabled = true;
    let mut wrong = nhc.clone();
    wrong.nhc.mounting = [0.0, 20f64.to_radians()];
    for (name, gnss) in [("3 s + 2 m", &data.gnss), ("15/45 outages", &outages)] {
        let base = run(&data.imu, gnss, &cfg).expect("runs");
        let with = run(&data.imu, gnss, &nhc).expect("runs");
        let bad = run(&data.imu, gnss, &wrong).expect("runs");
        let (b, w, x) = (
            h_error(&base, &data.truth),
            h_error(&with, &data.truth),
            h_error(&bad, &data.truth),
        );
        println!(
            "{name}: horizontal RMS / max without {:.2} / {:.2} m, with NHC {:.2} / {:.2} m ({} updates), 20 deg off {:.2} / {:.2} m ({} rejected)",
            b.0, b.1, w.0, w.1, with.nhc_updates.0, x.0, x.1, bad.nhc_updates.1
        );
        println!(
            "  GNSS NIS per dof: without {:.2}, with {:.2}, 20 deg off {:.2} ({} fixes rejected)",
            base.consistency.nis_per_dof,
            with.consistency.nis_per_dof,
            bad.consistency.nis_per_dof,
            bad.gnss_rejected
        );
        assert!(with.nhc_updates.0 > 1000, "{name}: {:?}", with.nhc_updates);
        assert!(w.0 < b.0, "{name}: NHC did not help: {w:?} against {b:?}");
        let named = bad.events.iter().any(|e| {
            matches!(e, kestrel::nav::navigator::NavEvent::Warning { message, .. } if message.starts_with("nhc: "))
        });
        assert!(named, "{name}: the wrong mounting is not named");
    }
}

/// The paper vehicle with a slide 20 s into its minute of straight road
/// after the first turn (from 129 s): the scenario and the slide's start and
/// end (s from the start of the truth).
fn sliding_vehicle(slide: Segment) -> (Scenario, f64, f64) {
    let mut s = Scenario::built_in("paper-vehicle").expect("built-in");
    assert!(
        matches!(s.motion.segments[4], Segment::Hold { duration } if duration == 60.0),
        "the straight after the first turn"
    );
    let Segment::Skid { duration, .. } = slide else {
        panic!("a skid segment");
    };
    s.motion.segments.splice(
        4..5,
        [
            Segment::Hold { duration: 20.0 },
            slide,
            Segment::Hold {
                duration: 40.0 - duration,
            },
        ],
    );
    s.name = "paper-vehicle-slide".into();
    (s, 129.0, 129.0 + duration)
}

/// Maximum horizontal error over `[a, b]` (s of truth time).
fn max_h_error_in(
    sol: &Solution,
    truth: &[kestrel::nav::mechanization::NavState],
    a: f64,
    b: f64,
) -> f64 {
    sol.records
        .iter()
        .filter(|r| r.t >= a && r.t <= b)
        .filter_map(|r| {
            let t = kestrel::sim::sensors::truth_at(truth, r.t)?;
            let d = enu_difference((r.lat, r.lon, r.h), (t.lat, t.lon, t.h));
            Some(d[0].hypot(d[1]))
        })
        .fold(0.0, f64::max)
}

/// Where the NHC's assumption is wrong for a while: a skid (3 m/s sideways
/// at 15 m/s for 8 s, 2 s ramps: 11 deg of sideslip) and a crab (1.5 m/s
/// for 30 s, 5 s ramps), 3 s + 2 m GNSS, seeds 1-3. The constraint is
/// rejected during the slide (counted; none are rejected on the plain
/// drive) and named with a warning within it, and the maximum horizontal
/// error over the slide and the 30 s after it is within 1.2 times that of
/// the run without the constraint.
#[test]
fn nhc_does_no_harm_in_a_skid_or_a_crab() {
    let slides = [
        (
            "skid",
            Segment::Skid {
                duration: 8.0,
                lateral_speed: 3.0,
                ramp_s: 2.0,
                rate_deg_s: 0.0,
            },
        ),
        (
            "crab",
            Segment::Skid {
                duration: 30.0,
                lateral_speed: 1.5,
                ramp_s: 5.0,
                rate_deg_s: 0.0,
            },
        ),
    ];
    for (name, slide) in slides {
        let (s, from, to) = sliding_vehicle(slide);
        for seed in 1..=3 {
            let data = s.simulate(seed, None).expect("simulate");
            let t0 = data.truth[0].t;
            let cfg = config_for(&s, &data.truth[0], &PrefilterSpec::None, seed);
            let mut nhc = cfg.clone();
            nhc.nhc.enabled = true;
            let base = run(&data.imu, &data.gnss, &cfg).expect("runs");
            let with = run(&data.imu, &data.gnss, &nhc).expect("runs");
            let (a, b) = (t0 + from, t0 + to + 30.0);
            let (mb, mw) = (
                max_h_error_in(&base, &data.truth, a, b),
                max_h_error_in(&with, &data.truth, a, b),
            );
            let warning = with.events.iter().find_map(|e| match e {
                kestrel::nav::navigator::NavEvent::Warning { t, message }
                    if message.starts_with("nhc: ") =>
                {
                    Some((*t - t0, message.clone()))
                }
                _ => None,
            });
            println!(
                "{name}, seed {seed}: max horizontal error {from:.0}-{:.0} s without {mb:.2} m, with NHC {mw:.2} m (ratio {:.2}); updates applied / rejected / skipped {:?}; {warning:?}",
                to + 30.0,
                mw / mb,
                with.nhc_updates
            );
            assert!(
                with.nhc_updates.1 > 10,
                "{name} {seed}: {:?}",
                with.nhc_updates
            );
            let (t, _) = warning.expect("the slide is named");
            assert!((from..=to).contains(&t), "{name} {seed}: named at {t} s");
            assert!(mw <= 1.2 * mb, "{name} {seed}: {mw} m against {mb} m");
        }
    }
}

/// The ZUPT on the simulated paper vehicle (seed 1, 3 s + 2 m GNSS), which
/// brakes at 2 m/s^2 to its first stop (20 s) and pulls away at 1.5 m/s^2,
/// on a perfect road with a steady engine vibration: the standstill
/// detector cannot tell those constant accelerations from rest, the
/// acceleration test at the INS attitude can. ZUPTs (counted from runs cut
/// at each time) none while braking, none after the first 0.5 s of pulling
/// away, and at 8 of every 10 chances (10 Hz) in the stop after its first
/// 2 s. Measured: 0 while braking, 6 in the first 2 s of the stop and 164
/// of 180 after, 1 in the first 0.5 s of pulling away and none in the next
/// 4.5 s. Without the acceleration test: 1 while braking and 41 of 180 in
/// the stop; over 30 runs the ZUPT cost accuracy
/// (3.51 m horizontal RMS against 2.51 m without; now 2.28 m).
#[test]
fn zupt_only_at_rest_when_braking_and_pulling_away_look_still() {
    let s = Scenario::built_in("paper-vehicle").expect("built-in");
    let data = s.simulate(1, None).expect("simulate");
    let mut cfg = config_for(&s, &data.truth[0], &PrefilterSpec::None, 1);
    cfg.zupt.enabled = true;
    // The detector's spread at rest raised to the idling engine's, as the
    // constraint study does (with the default 0.1 m/s^2 it never fires).
    cfg.zupt.standstill = kestrel::sim::constraint_study::standstill_for(&s);
    let t0 = data.truth[0].t;
    let (stop, go) = first_stop(&data.truth);
    let brake = stop - 15.0 / 2.0;
    let applied = |until: f64| {
        let imu: Vec<_> = data.imu.iter().copied().filter(|x| x.t <= until).collect();
        let gnss: Vec<_> = data.gnss.iter().copied().filter(|x| x.t <= until).collect();
        run(&imu, &gnss, &cfg).expect("runs").zupt_updates.0
    };
    let at = [brake, stop, stop + 2.0, go, go + 0.5, go + 5.0].map(applied);
    println!(
        "stop {:.1}-{:.1} s: ZUPTs applied before braking {}, while braking {}, in the stop {} (after 2 s) and {} (first 2 s), pulling away {} (0.5 s) and {} (then 4.5 s)",
        stop - t0,
        go - t0,
        at[0],
        at[1] - at[0],
        at[3] - at[2],
        at[2] - at[1],
        at[4] - at[3],
        at[5] - at[4]
    );
    assert_eq!(at[1], at[0], "ZUPTs while braking at 2 m/s^2");
    assert_eq!(at[5], at[4], "ZUPTs while pulling away at 1.5 m/s^2");
    assert!(
        at[4] - at[3] <= 5,
        "{} ZUPTs in the first 0.5 s",
        at[4] - at[3]
    );
    let standing = ((go - stop - 2.0) * cfg.zupt.rate_hz) as usize;
    assert!(
        10 * (at[3] - at[2]) >= 8 * standing,
        "{} ZUPTs in {standing} chances",
        at[3] - at[2]
    );
}

/// The ZARU on the simulated paper vehicle with a wandering gyro bias
/// (Gauss-Markov 200 deg/h, 300 s; the filter told so) and its first stop
/// made 120 s long (seeds 1-3, 3 s + 2 m GNSS, ZUPT on in both runs): at
/// rest neither the ZUPT nor the fixes see the vertical gyro bias, so the
/// heading drifts with what the filter's bias estimate has wrong; the zero
/// angular-rate update measures that bias. Heading drift from 20 s into the
/// stop (after the ZUPT's first corrections) to its end, ZUPT alone against
/// ZUPT + ZARU: measured 6.82 / 0.26, 2.58 / 0.51 and 3.30 / 1.15 deg (the
/// heading sigma at the end 0.92-0.96 deg with the ZARU, errors 0.28-1.06
/// deg); seed 1: 1099 ZARUs in the stop, of 1180 chances after its first
/// 2 s, and 1491 in the whole run (none while cruising: the detector passes
/// the simulated car's perfect road at 15 m/s).
#[test]
fn zaru_holds_the_heading_at_a_long_stop() {
    let mut s = Scenario::built_in("paper-vehicle").expect("built-in");
    s.imu.gyro.gm_sigma_deg_h = 200.0;
    s.imu.gyro.gm_tau_s = 300.0;
    let i = s
        .motion
        .segments
        .iter()
        .position(|g| matches!(g, Segment::Hold { .. }))
        .and_then(|first| {
            s.motion.segments[first + 1..]
                .iter()
                .position(
                    |g| matches!(g, Segment::Hold { duration } if (*duration - 20.0).abs() < 1e-9),
                )
                .map(|k| first + 1 + k)
        })
        .expect("the 20 s stop");
    s.motion.segments[i] = Segment::Hold { duration: 120.0 };
    for seed in 1..=3u64 {
        let mut data = s.simulate(seed, None).expect("simulate");
        data.gnss = kestrel::nav::protocol::decimate_with_noise(&data.gnss, 3, 2.0, seed);
        let mut cfg = config_for(&s, &data.truth[0], &PrefilterSpec::None, seed);
        cfg.zupt.enabled = true;
        cfg.zupt.standstill = kestrel::sim::constraint_study::standstill_for(&s);
        let mut with = cfg.clone();
        with.zaru.enabled = true;
        let (stop, go) = first_stop(&data.truth);
        assert!(go - stop > 119.0, "the stop lasts {} s", go - stop);
        let heading_error = |sol: &Solution, t: f64| {
            let r = sol.records.iter().find(|r| r.t >= t).expect("a record");
            let tr = kestrel::sim::sensors::truth_at(&data.truth, r.t).expect("truth");
            let (_, _, y) = tr.euler();
            let d = (r.rpy[2] - y + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                - std::f64::consts::PI;
            (d.to_degrees(), r.sd_att[2].to_degrees())
        };
        let a = run(&data.imu, &data.gnss, &cfg).expect("runs");
        let b = run(&data.imu, &data.gnss, &with).expect("runs");
        let drift = |sol: &Solution| {
            (heading_error(sol, go - 0.5).0 - heading_error(sol, stop + 20.0).0).abs()
        };
        let (da, db) = (drift(&a), drift(&b));
        println!(
            "seed {seed}: heading drift over the stop {da:.2} deg with the ZUPT alone, {db:.2} deg with the ZARU ({:?} applied / rejected in the run); at the end error / sigma {:?}",
            b.zaru_updates,
            heading_error(&b, go - 0.5)
        );
        assert_eq!(a.zaru_updates, (0, 0), "no ZARU unless asked");
        // Only at rest: at most one per 0.1 s of the truth's standstills (the
        // detector also fires, rarely, while cruising: before the ZARU had
        // the ZUPT's speed limit it made 5709 updates in this run).
        let still_s = data.truth.iter().filter(|n| n.vel.norm() < 1e-6).count() as f64 / s.rate_hz;
        let most = (still_s * with.zaru.rate_hz) as usize;
        assert!(
            b.zaru_updates.0 + b.zaru_updates.1 <= most,
            "{:?} ZARUs in {still_s:.0} s at rest",
            b.zaru_updates
        );
        if seed == 1 {
            // ZARUs in the stop, from runs cut at its start and end.
            let applied = |until: f64| {
                let imu: Vec<_> = data.imu.iter().copied().filter(|x| x.t <= until).collect();
                let gnss: Vec<_> = data.gnss.iter().copied().filter(|x| x.t <= until).collect();
                run(&imu, &gnss, &with).expect("runs").zaru_updates.0
            };
            let n = applied(go) - applied(stop);
            let chances = ((go - stop - 2.0) * with.zaru.rate_hz) as usize;
            println!("seed 1: {n} ZARUs in the stop, {chances} chances after its first 2 s");
            assert!(10 * n >= 9 * chances, "{n} ZARUs in {chances} chances");
        }
        assert!(
            db < 1.5 && db < 0.4 * da,
            "drift {db:.2} deg with, {da:.2} without"
        );
        let (e, sd) = heading_error(&b, go - 0.5);
        assert!(
            e.abs() < 3.0 * sd,
            "heading error {e:.2} deg, sigma {sd:.2}"
        );
    }
}

/// Zero-velocity updates on drive_0708 (the bundled car, which stops at
/// junctions; its set-up, GNSS every 3 s with 2 m noise, seed 1): applied
/// at the stops and no worse than 2 % per axis; measured 2.530 / 2.061 /
/// 1.133 m E / N / U RMS without, 2.458 / 2.026 / 1.120 m with (320 applied,
/// 0 rejected; before the acceleration test 291 and 17).
#[test]
fn zupt_applies_at_stops_and_does_no_harm() {
    use kestrel::nav::io::drive0708;
    use kestrel::nav::protocol::{decimate_with_noise, errors_at, stats};
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/drive_0708");
    let (imu, reference) = drive0708::read_recording(&dir).expect("the bundled drive");
    let gnss = decimate_with_noise(&reference, 12, 2.0, 1);
    let cfg = drive0708::recommended_config();
    let mut z = cfg.clone();
    z.zupt.enabled = true;
    let base = run(&imu.samples, &gnss, &cfg).expect("runs");
    let with = run(&imu.samples, &gnss, &z).expect("runs");
    let (b, w) = (
        stats(&errors_at(&base.records, &reference)),
        stats(&errors_at(&with.records, &reference)),
    );
    println!(
        "ZUPT: E/N/U RMS without {:.3} / {:.3} / {:.3} m, with {:.3} / {:.3} / {:.3} m ({:?} applied / rejected)",
        b.rms[0], b.rms[1], b.rms[2], w.rms[0], w.rms[1], w.rms[2], with.zupt_updates
    );
    assert!(with.zupt_updates.0 > 100, "{:?}", with.zupt_updates);
    for i in 0..3 {
        assert!(
            w.rms[i] < 1.02 * b.rms[i],
            "axis {i}: {:?} against {:?}",
            w.rms,
            b.rms
        );
    }
}

/// Issue 17's drive targets, against KF-GINS on the same degraded GNSS
/// (3.44 / 2.79 / 1.17 m E / N / U RMS with a fix every 3 s and 2 m noise;
/// 6.54 m RMS of the per-outage maximum drift with 15 s outages every
/// 45 s): on drive_0708 with its set-up, `butter:2:10`, the NHC (mounting
/// from a calibration pass) and ZUPT, forward filter only, every axis 20 %
/// better (E <= 2.75, N <= 2.23, U <= 0.94 m) and the outage drift at most
/// 3 m; and with the set-up's defaults (no prefilter, no constraints)
/// every axis better than KF-GINS. Measured (every 12th RTK epoch, seed
/// 1): 1.414 / 1.346 / 0.707 m and 2.58 m; defaults 2.530 / 2.061 / 1.133 m;
/// `kestrel run --gnss-interval 3 --gnss-noise 2` over seeds 1-6 gives
/// 1.22-1.61 / 1.04-1.30 / 0.65-0.77 m. The first outage (37-52 s, the car
/// still below 5 m/s) drifts 1.3 m now that the course sets the heading at
/// 1 m/s (11 m before, with no heading and so no NHC).
#[test]
fn the_drive_beats_kf_gins_by_a_fifth_with_constraints() {
    use kestrel::nav::constraints::calibrate_mounting;
    use kestrel::nav::integrator::IntegratorConfig;
    use kestrel::nav::io::drive0708;
    use kestrel::nav::protocol::{decimate_with_noise, errors_at, outage_drift, stats};
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("data/drive_0708");
    let (imu, reference) = drive0708::read_recording(&dir).expect("the bundled drive");
    let cfg = IntegratorConfig {
        prefilter: PrefilterSpec::parse("butter:2:10").expect("spec"),
        ..drive0708::recommended_config()
    };
    let constrained = |gnss: &[kestrel::nav::integrator::GnssFix]| {
        let mut c = cfg.clone();
        c.nhc.enabled = true;
        c.zupt.enabled = true;
        let (m, _) = calibrate_mounting(&imu.samples, gnss, &c)
            .expect("runs")
            .expect("a mounting");
        c.nhc.mounting = m;
        run(&imu.samples, gnss, &c).expect("runs")
    };
    let paper = decimate_with_noise(&reference, 12, 2.0, 1);
    let s = stats(&errors_at(&constrained(&paper).records, &reference));
    let t0 = reference[0].t;
    let t1 = reference.last().map_or(t0, |r| r.t);
    let w = outage_windows(t0, t1, 40.0, 15.0, 30.0);
    let d = outage_drift(
        &errors_at(
            &constrained(&remove_windows(&reference, &w)).records,
            &reference,
        ),
        &w,
    );
    let drift = (d.iter().map(|x| x.0 * x.0).sum::<f64>() / d.len() as f64).sqrt();
    println!(
        "drive, butter:2:10 + NHC + ZUPT: 3 s + 2 m E/N/U RMS {:.3} / {:.3} / {:.3} m; outages {:.2} m over {} ({:?})",
        s.rms[0],
        s.rms[1],
        s.rms[2],
        drift,
        d.len(),
        d.iter()
            .map(|x| (x.0 * 10.0).round() / 10.0)
            .collect::<Vec<_>>()
    );
    for (i, bound) in [2.75, 2.23, 0.94].into_iter().enumerate() {
        assert!(s.rms[i] <= bound, "axis {i}: {:?}", s.rms);
    }
    let free = stats(&errors_at(
        &run(&imu.samples, &paper, &drive0708::recommended_config())
            .expect("runs")
            .records,
        &reference,
    ));
    println!(
        "drive, set-up defaults (no prefilter, no constraints): 3 s + 2 m E/N/U RMS {:.3} / {:.3} / {:.3} m",
        free.rms[0], free.rms[1], free.rms[2]
    );
    for (i, kf_gins) in [3.44, 2.79, 1.17].into_iter().enumerate() {
        assert!(free.rms[i] < kf_gins, "axis {i}: {:?}", free.rms);
    }
    assert!(d.len() >= 10, "{d:?}");
    assert!(drift <= 3.0, "{drift} m: {d:?}");
    assert!(d[0].0 < 4.0, "first outage {:?}", d[0]);
}
