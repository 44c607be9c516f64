//! Wheel-speed aiding (`kestrel::nav::odometer`) on the simulated paper
//! vehicle with its wheel-speed sensor (`kestrel::sim::sensors`: 10 Hz, 2 %
//! scale-factor error, 0.05 m/s noise, 0.01 m/s resolution), GNSS every 3 s
//! with 2 m noise and the 15 s off / 30 s on outage protocol on it, seeds
//! 1-3: the 16-state model (the 15 plus the odometer scale factor) finds the
//! scale factor and cuts the outage drift, alone and with the NHC (which
//! gives the lateral and vertical velocity the odometer does not); other
//! models skip the readings with a warning; a wheel that spins for 10 s is
//! rejected by the gate and named.

use kestrel::nav::earth::enu_difference;
use kestrel::nav::integrator::{ModelKind, Solution, run, run_aided};
use kestrel::nav::mechanization::NavState;
use kestrel::nav::protocol::{outage_windows, remove_windows};
use kestrel::signal::PrefilterSpec;
use kestrel::sim::monte_carlo::config_for;
use kestrel::sim::scenario::Scenario;
use kestrel::sim::sensors::{WheelSpeedSpec, simulate_wheel_speed, truth_at};
use rand::SeedableRng;

/// Horizontal error at each record.
fn h_errors(sol: &Solution, truth: &[NavState]) -> Vec<(f64, f64)> {
    sol.records
        .iter()
        .filter_map(|r| {
            let t = truth_at(truth, r.t)?;
            let d = enu_difference((r.lat, r.lon, r.h), (t.lat, t.lon, t.h));
            Some((r.t, d[0].hypot(d[1])))
        })
        .collect()
}

/// Horizontal RMS, and the RMS over `windows` of each one's maximum error.
fn scores(sol: &Solution, truth: &[NavState], windows: &[(f64, f64)]) -> (f64, f64) {
    let e = h_errors(sol, truth);
    let rms = (e.iter().map(|x| x.1 * x.1).sum::<f64>() / e.len() as f64).sqrt();
    let maxes: Vec<f64> = windows
        .iter()
        .map(|(a, b)| {
            e.iter()
                .filter(|x| x.0 >= *a && x.0 <= *b)
                .map(|x| x.1)
                .fold(0.0, f64::max)
        })
        .collect();
    let drift = (maxes.iter().map(|x| x * x).sum::<f64>() / maxes.len().max(1) as f64).sqrt();
    (rms, drift)
}

#[test]
fn odometer_finds_its_scale_factor_and_cuts_the_outage_drift() {
    let s = Scenario::built_in("paper-vehicle").expect("built-in");
    let spec = WheelSpeedSpec::default();
    for seed in 1..=3u64 {
        let data = s.simulate(seed, None).expect("simulate");
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1000 + seed);
        let odo = simulate_wheel_speed(&data.truth, &spec, &mut rng).expect("wheel speed");
        let cfg = config_for(&s, &data.truth[0], &PrefilterSpec::None, seed);
        let mut nhc = cfg.clone();
        nhc.nhc.enabled = true;
        let mut c16 = cfg.clone();
        c16.model = ModelKind::Ins16;
        let mut both = c16.clone();
        both.nhc.enabled = true;
        let (f, l) = (data.gnss[0].t, data.gnss[data.gnss.len() - 1].t);
        let windows = outage_windows(f, l, 40.0, 15.0, 30.0);
        let outages = remove_windows(&data.gnss, &windows);
        for (name, gnss) in [("3 s + 2 m", &data.gnss), ("outages", &outages)] {
            let base = run(&data.imu, gnss, &cfg).expect("runs");
            let nhc_only = run(&data.imu, gnss, &nhc).expect("runs");
            let with = run_aided(&data.imu, gnss, &odo, &c16).expect("runs");
            let all = run_aided(&data.imu, gnss, &odo, &both).expect("runs");
            let (b, n, w, a) = (
                scores(&base, &data.truth, &windows),
                scores(&nhc_only, &data.truth, &windows),
                scores(&with, &data.truth, &windows),
                scores(&all, &data.truth, &windows),
            );
            let k = with.odometer_scale.expect("readings");
            println!(
                "seed {seed}, {name}: horizontal RMS / outage drift: none {:.2} / {:.2} m, NHC {:.2} / {:.2} m, odometer {:.2} / {:.2} m (scale {k:.4}; applied / rejected / skipped {:?}), NHC + odometer {:.2} / {:.2} m (scale {:.4})",
                b.0,
                b.1,
                n.0,
                n.1,
                w.0,
                w.1,
                with.odometer_updates,
                a.0,
                a.1,
                all.odometer_scale.unwrap_or(f64::NAN)
            );
            assert!(
                (k - spec.scale).abs() < 2e-3,
                "seed {seed} {name}: scale {k}"
            );
            assert!(
                with.odometer_updates.0 > 3000,
                "{:?}",
                with.odometer_updates
            );
            assert!(with.odometer_updates.1 < 30, "{:?}", with.odometer_updates);
            assert!(w.0 < b.0, "seed {seed} {name}: {w:?} against {b:?}");
            assert!(a.0 < n.0, "seed {seed} {name}: {a:?} against NHC {n:?}");
            if name == "outages" {
                assert!(
                    w.1 < 0.8 * b.1,
                    "seed {seed}: drift {} against {}",
                    w.1,
                    b.1
                );
                assert!(
                    a.1 < 0.5 * n.1,
                    "seed {seed}: drift {} against NHC {}",
                    a.1,
                    n.1
                );
            }
        }
        // Without the scale-factor state the readings are skipped, named.
        let r15 = run_aided(&data.imu, &data.gnss, &odo, &cfg).expect("runs");
        assert_eq!(r15.odometer_updates.0, 0);
        assert!(r15.events.iter().any(|e| matches!(
            e,
            kestrel::nav::navigator::NavEvent::Warning { message, .. } if message.contains("16-state")
        )));
    }
}

#[test]
fn a_spinning_wheel_is_rejected_and_named() {
    let s = Scenario::built_in("paper-vehicle").expect("built-in");
    let data = s.simulate(1, None).expect("simulate");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1001);
    let mut odo = simulate_wheel_speed(&data.truth, &WheelSpeedSpec::default(), &mut rng)
        .expect("wheel speed");
    let clean = odo.clone();
    // 10 s from 200 s, on the straight: the wheel reads 30 % fast.
    let t0 = data.truth[0].t;
    let spin = (t0 + 200.0, t0 + 210.0);
    for w in odo.iter_mut().filter(|w| w.t >= spin.0 && w.t < spin.1) {
        w.speed *= 1.3;
    }
    let mut cfg = config_for(&s, &data.truth[0], &PrefilterSpec::None, 1);
    cfg.model = ModelKind::Ins16;
    let good = run_aided(&data.imu, &data.gnss, &clean, &cfg).expect("runs");
    let bad = run_aided(&data.imu, &data.gnss, &odo, &cfg).expect("runs");
    let err_in = |sol: &Solution| {
        h_errors(sol, &data.truth)
            .iter()
            .filter(|x| x.0 >= spin.0 && x.0 <= spin.1 + 30.0)
            .map(|x| x.1)
            .fold(0.0, f64::max)
    };
    let (g, b) = (err_in(&good), err_in(&bad));
    let named = bad.events.iter().find_map(|e| match e {
        kestrel::nav::navigator::NavEvent::Warning { t, message }
            if message.starts_with("odometer: ") =>
        {
            Some(*t)
        }
        _ => None,
    });
    println!(
        "spinning wheel: max horizontal error 200-240 s {g:.2} m clean, {b:.2} m spinning; updates {:?} against {:?}; named at {named:?}; scale {:?}",
        bad.odometer_updates, good.odometer_updates, bad.odometer_scale
    );
    assert!(bad.odometer_updates.1 > good.odometer_updates.1 + 50);
    let t = named.expect("named");
    assert!((spin.0..=spin.1).contains(&t), "named at {t}");
    assert!(b < 1.5 * g.max(1.0), "{b} m against {g} m");
}
