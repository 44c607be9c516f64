//! The navigator's start-up paths and heading sources on the bundled
//! recordings, through their set-up files.
//!
//! - walk_0827 (`alignment = "auto"`): the standstill detector finds the
//!   walker standing at the start (measured: span 0-3.4 s of IMU time, the
//!   hand moves at 3.4-3.8 s), the heading comes from the GNSS course once
//!   walking (8 s after the start), and the solution follows the 4 Hz RTK
//!   fixes at the centimetre-to-decimetre level (measured 0.18 / 0.19 m RMS
//!   E / N against the fixed epochs; asserted < 0.3 m).
//! - drive_0708 with GNSS every 10 s: no fix lies within 1 s of the end of
//!   the 30 s static window, so the start takes the latest fix inside the
//!   window (the car is static there) instead of refusing to start.

use std::path::PathBuf;

use kestrel_nav::integrator::run;
use kestrel_nav::navigator::{AlignmentMethod, HeadingSource, NavEvent, UNKNOWN_HEADING_SIGMA};
use kestrel_nav::protocol::{errors_at, stats};
use kestrel_nav::setup::SensorSetup;

fn data(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../data")
        .join(rel)
}

#[test]
fn walk_starts_from_its_standstill_and_takes_the_course() {
    let setup = SensorSetup::from_file(&data("walk_0827/setup.toml")).expect("set-up");
    let imu = setup
        .read_imu(&data("walk_0827/imu_1730.csv"))
        .expect("imu")
        .samples;
    let gnss = setup
        .read_gnss_report(&data("walk_0827/gnss_1730_sf.pos"))
        .expect("gnss");
    let cfg = setup.integrator_config().expect("config");
    let sol = run(&imu, &gnss.fixes, &cfg).expect("runs");
    let t0 = imu[0].t;
    let aligned = sol.events.iter().find_map(|e| match e {
        NavEvent::Aligned {
            t,
            method,
            static_span,
            ..
        } => Some((*t, *method, *static_span)),
        _ => None,
    });
    let (t, method, span) = aligned.expect("aligned");
    assert_eq!(method, AlignmentMethod::Standstill);
    let (a, b) = span.expect("a static span");
    assert!(
        a - t0 < 0.5 && b - a >= 1.0 && b - t0 < 13.0,
        "span {:?}",
        (a - t0, b - t0)
    );
    assert_eq!(t, b);
    let heading = sol.events.iter().find_map(|e| match e {
        NavEvent::HeadingSet { t, source, .. } => Some((*t, *source)),
        _ => None,
    });
    let (th, source) = heading.expect("heading set");
    assert_eq!(source, HeadingSource::Course);
    assert!(th > b, "heading at {} s", th - t0);
    // Before the heading is known the reported heading sigma is honest: that
    // of a uniform circle until the yaw estimator has one (measured: down to
    // 9 deg just before the course), never the filter's internal 10 deg.
    let before: Vec<_> = sol.records.iter().filter(|r| r.t < th).collect();
    assert!(before.len() > 100);
    assert_eq!(before[0].sd_att[2], UNKNOWN_HEADING_SIGMA);
    assert!(
        before.iter().all(|r| r.sd_att[2] > 5f64.to_radians()
            && r.sd_att[2] <= UNKNOWN_HEADING_SIGMA
            && (r.sd_att[2] - cfg.sigma.heading).abs() > 1e-9),
        "min heading sigma {} deg",
        before
            .iter()
            .map(|r| r.sd_att[2])
            .fold(f64::INFINITY, f64::min)
            .to_degrees()
    );
    // After, the filter's own.
    assert!(
        sol.records
            .last()
            .is_some_and(|r| r.sd_att[2] < 10f64.to_radians())
    );
    let s = stats(&errors_at(&sol.records, gnss.reference()));
    assert!(s.n > 300, "{} scored epochs", s.n);
    assert!(s.rms[0] < 0.3 && s.rms[1] < 0.3, "RMS {:?}", s.rms);
}

#[test]
fn static_window_starts_with_sparse_fixes() {
    let setup = SensorSetup::from_file(&data("drive_0708/setup.toml")).expect("set-up");
    let imu = setup
        .read_imu(&data("drive_0708/imu_1934.csv"))
        .expect("imu")
        .samples;
    let gnss = setup
        .read_gnss_report(&data("drive_0708/gnss_1934_sf.pos"))
        .expect("gnss");
    let sparse: Vec<_> = gnss.fixes.iter().step_by(40).copied().collect();
    let cfg = setup.integrator_config().expect("config");
    let sol = run(&imu, &sparse, &cfg).expect("starts without a fix near the window's end");
    let start = sol.events.iter().find_map(|e| match e {
        NavEvent::Aligned { t, method, .. } => Some((*t, *method)),
        _ => None,
    });
    let (t, method) = start.expect("aligned");
    assert_eq!(method, AlignmentMethod::StaticWindow);
    assert!(
        sparse.iter().all(|f| (f.t - t).abs() > 1.0),
        "the test needs no fix within 1 s of the start"
    );
    assert!(sol.gnss_updates > 40);
}

/// Bad input is refused without touching the state; an error inside the
/// navigator (here a prefilter that cannot be designed at the data's rate,
/// found when the start-up ends) stops it, and every later call says so.
#[test]
fn refusals_and_errors_are_explicit() {
    use kestrel_nav::imu::ImuSample;
    use kestrel_nav::integrator::{GnssFix, Initialization, IntegratorConfig};
    use kestrel_nav::mechanization::NavState;
    use kestrel_nav::navigator::{Event, Navigator};
    use kestrel_signal::PrefilterSpec;
    use nalgebra::{UnitQuaternion, Vector3};
    let start = NavState {
        t: 0.0,
        lat: 0.7,
        lon: 0.1,
        h: 0.0,
        vel: Vector3::zeros(),
        q_nb: UnitQuaternion::identity(),
    };
    let sample = |k: usize| ImuSample {
        t: k as f64 * 0.01,
        gyro: kestrel_nav::earth::earth_rate_n(0.7),
        accel: Vector3::new(0.0, 0.0, kestrel_nav::earth::gravity(0.7, 0.0)),
    };
    let fix = GnssFix {
        t: 0.5,
        lat: f64::NAN,
        lon: 0.1,
        h: 0.0,
        sigma: Vector3::repeat(1.0),
        vel: None,
        sigma_vel: Vector3::zeros(),
    };
    let good = IntegratorConfig {
        init: Initialization::Given(start),
        ..IntegratorConfig::default()
    };
    let mut nav = Navigator::new(&good).expect("config");
    nav.push(Event::Imu(sample(0))).expect("sample");
    let e = nav
        .push(Event::Gnss(fix))
        .expect_err("a NaN fix is refused");
    assert!(e.to_string().contains("not finite"), "{e}");
    let zero_sigma = GnssFix {
        lat: 0.7,
        sigma: Vector3::new(1.0, 0.0, 1.0),
        ..fix
    };
    assert!(nav.push(Event::Gnss(zero_sigma)).is_err());
    // The refusals changed nothing: the run goes on.
    for k in 1..200 {
        nav.push(Event::Imu(sample(k))).expect("sample");
    }
    assert!(nav.solution().is_some());

    let bad = IntegratorConfig {
        prefilter: PrefilterSpec::parse("butter:2:80").expect("spec"),
        ..good
    };
    let mut nav = Navigator::new(&bad).expect("config");
    let mut err = None;
    for k in 0..200 {
        if let Err(e) = nav.push(Event::Imu(sample(k))) {
            err = Some(e);
            break;
        }
    }
    let e = err.expect("the prefilter cannot be designed at 100 Hz");
    assert!(e.to_string().contains("prefilter"), "{e}");
    let again = nav.push(Event::Imu(sample(500))).expect_err("stopped");
    assert!(
        again.to_string().contains("stopped after an earlier error"),
        "{again}"
    );
    assert!(nav.finish().is_err());
}
