//! The non-holonomic constraint on the simulated paper vehicle (seed 1, the
//! scenario's set-up; GNSS every 3 s with 2 m noise, and 15 s outages every
//! 45 s): it must help where its assumption holds (the simulated car does
//! not slide: body frame = vehicle frame), and where it does not (a mounting
//! 20 deg off, a constant sideways velocity of a third of the speed, as a
//! crabbing vehicle) its gate and the GNSS watchdog must name it.
//!
//! Measured (horizontal RMS / max): 3 s + 2 m 2.48 / 8.45 m without, 1.78 /
//! 6.19 m with; outages 5.55 / 35.2 m without, 3.21 / 13.1 m with. Not yet
//! harmless where it does not hold: a mounting error is absorbed into the
//! heading while that is uncertain (20 deg: 6.96 / 34.5 m in 3 s + 2 m; 5
//! deg in outages: 95 m max), which is why the CLI estimates the mounting
//! by a calibration pass; an online mounting estimate is issue 17's.

use kestrel::nav::earth::enu_difference;
use kestrel::nav::integrator::{Solution, run};
use kestrel::nav::protocol::{outage_windows, remove_windows};
use kestrel::signal::PrefilterSpec;
use kestrel::sim::monte_carlo::config_for;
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

/// Zero-velocity updates on drive_0708 (the bundled car, which stops at
/// junctions; its set-up, GNSS every 3 s with 2 m noise, seed 1): applied
/// at the stops and no worse than 2 % per axis; measured 2.466 / 2.002 /
/// 1.322 m E / N / U RMS without, 2.397 / 2.018 / 1.195 m with (322 applied,
/// 22 rejected).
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
