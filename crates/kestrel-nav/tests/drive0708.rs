//! drive_0708 (the bundled real drive) end to end through the integrator in
//! the protocols of its README, from static alignment on the first 30 s.
//!
//! Bounds, justified from the sensor and protocol:
//! - all RTK-fixed epochs (1 cm reference, 4 Hz): the antenna error at the
//!   reference epochs stays at the centimetre level: RMS < 3 cm per axis;
//! - paper protocol (every 12th epoch, 2 m seeded noise per axis, position
//!   only): this consumer MEMS unit (gyro biases of hundreds of deg/h that
//!   move, 2 deg/s of vibration) reaches 2.5 / 2.0 / 1.3 m RMS (E/N/U) without
//!   a prefilter; asserted: E < 2.7, N < 2.2, U < 1.5 m. Only the vertical
//!   axis gets well below the 2 m GNSS noise with position-only updates every
//!   3 s; the horizontal axes are bounded by the level-attitude uncertainty
//!   (about 0.45 deg) that 2 m fixes every 3 s can observe;
//! - outage protocol (15 s off, 30 s on): RMS of the per-outage maximum
//!   horizontal drift 6.8 m without, 5.7 m with butter:2:10; asserted < 9 m.

use std::path::PathBuf;

use kestrel_nav::integrator::{GnssFix, IntegratorConfig, run};
use kestrel_nav::io::{drive0708, rtklib};
use kestrel_nav::protocol::{
    decimate_with_noise, errors_at, outage_drift, outage_windows, remove_windows, stats,
};
use kestrel_signal::PrefilterSpec;

fn data() -> (Vec<kestrel_nav::imu::ImuSample>, Vec<GnssFix>) {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../data/drive_0708");
    let (imu, fixed) = drive0708::read_recording(&dir).expect("bundled data reads");
    assert_eq!(imu.skipped_lines, 2);
    assert_eq!(imu.duplicates_dropped, 1138);
    assert!(
        (imu.fit.1 - 1.0 - 13e-6).abs() < 1e-6,
        "tick scale {}",
        imu.fit.1
    );
    let pos = rtklib::read_pos(&dir.join(drive0708::POS_FILE)).expect("bundled GNSS reads");
    assert_eq!(pos.len(), 2197);
    assert_eq!(fixed.len(), 2189);
    (imu.samples, fixed)
}

fn cfg(spec: &str) -> IntegratorConfig {
    IntegratorConfig {
        prefilter: PrefilterSpec::parse(spec).expect("spec"),
        ..drive0708::recommended_config()
    }
}

#[test]
fn all_rtk_epochs_centimetre_level() {
    let (imu, reference) = data();
    let sol = run(&imu, &reference, &cfg("none")).expect("runs");
    assert!(sol.heading_set_at.is_some());
    let s = stats(&errors_at(&sol.records, &reference));
    assert!(s.n > 2000);
    for axis in 0..3 {
        assert!(s.rms[axis] < 0.03, "axis {axis}: RMS {} m", s.rms[axis]);
    }
}

#[test]
fn paper_protocol_bounds() {
    let (imu, reference) = data();
    let degraded = decimate_with_noise(&reference, 12, 2.0, 1);
    for spec in ["none", "butter:2:10"] {
        let sol = run(&imu, &degraded, &cfg(spec)).expect("runs");
        let s = stats(&errors_at(&sol.records, &reference));
        assert!(
            s.rms[0] < 2.7 && s.rms[1] < 2.2 && s.rms[2] < 1.5,
            "{spec}: RMS {:?}",
            s.rms
        );
    }
}

#[test]
fn outage_protocol_recovers_after_each_outage() {
    let (imu, reference) = data();
    let t0 = reference[0].t;
    let t_end = reference.last().map(|r| r.t).unwrap_or(t0);
    let windows = outage_windows(t0, t_end, 40.0, 15.0, 30.0);
    let visible = remove_windows(&reference, &windows);
    let sol = run(&imu, &visible, &cfg("none")).expect("runs");
    let errors = errors_at(&sol.records, &reference);
    let drift = outage_drift(&errors, &windows);
    assert!(drift.len() >= 11, "{} outages scored", drift.len());
    let rms_h = (drift.iter().map(|d| d.0 * d.0).sum::<f64>() / drift.len() as f64).sqrt();
    assert!(rms_h < 9.0, "RMS of per-outage horizontal drift {rms_h} m");
    // Recovery: 10 s after each outage ends, the error is back below 0.5 m.
    for (_, b) in &windows {
        if let Some((_, e)) = errors.iter().find(|(t, _)| *t >= b + 10.0) {
            assert!(
                e.norm() < 0.5,
                "error {} m 10 s after the outage ending at {b}",
                e.norm()
            );
        }
    }
}

/// The RTS-smoothed solution of the outage protocol drifts far less during
/// the outages than the forward filter (measured: 0.20 m against 6.7 m, RMS
/// of the per-outage maxima); asserted: smoothed below 1 m and below a fifth
/// of the forward drift.
#[test]
fn smoothing_shrinks_the_outage_drift() {
    let (imu, reference) = data();
    let t0 = reference[0].t;
    let t_end = reference.last().map(|r| r.t).unwrap_or(t0);
    let windows = outage_windows(t0, t_end, 40.0, 15.0, 30.0);
    let visible = remove_windows(&reference, &windows);
    let sol = run(
        &imu,
        &visible,
        &IntegratorConfig {
            smooth: true,
            ..cfg("none")
        },
    )
    .expect("runs");
    assert!(sol.smoothed.len() > 5000, "{} nodes", sol.smoothed.len());
    let rms = |d: &[(f64, f64)]| {
        (d.iter().map(|x| x.0 * x.0).sum::<f64>() / d.len().max(1) as f64).sqrt()
    };
    let forward = rms(&outage_drift(
        &errors_at(&sol.records, &reference),
        &windows,
    ));
    let smoothed = rms(&outage_drift(
        &errors_at(&sol.smoothed, &reference),
        &windows,
    ));
    assert!(
        smoothed < 1.0 && smoothed < forward / 5.0,
        "smoothed {smoothed} m vs forward {forward} m"
    );
}

/// The streaming navigator fed the drive one input at a time, with every
/// GNSS fix pushed up to 0.5 s before its time (as a receiver whose fixes
/// arrive early would), gives exactly the batch solution: fixes are queued
/// until the IMU interval that holds them arrives.
#[test]
fn streaming_navigator_matches_the_batch_run() {
    use kestrel_nav::navigator::{Event, Navigator};
    let (imu, reference) = data();
    let degraded = decimate_with_noise(&reference, 12, 2.0, 1);
    let c = IntegratorConfig {
        smooth: true,
        ..cfg("butter:2:10")
    };
    let batch = run(&imu, &degraded, &c).expect("runs");
    let mut nav = Navigator::new(&c).expect("config");
    let mut records = Vec::new();
    let mut j = 0;
    for s in &imu {
        while j < degraded.len() && degraded[j].t <= s.t + 0.5 {
            let o = nav.push(Event::Gnss(degraded[j])).expect("fix");
            records.extend_from_slice(o.records);
            j += 1;
        }
        let o = nav.push(Event::Imu(*s)).expect("sample");
        records.extend_from_slice(o.records);
    }
    let fin = nav.finish().expect("finish");
    assert_eq!(records.len(), batch.records.len());
    assert!(records == batch.records, "records differ");
    assert_eq!(fin.gnss_updates, batch.gnss_updates);
    assert!(fin.smoothed == batch.smoothed, "smoothed solutions differ");
    assert!(batch.smoothed.len() > 5000);
}
