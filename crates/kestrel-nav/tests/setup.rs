//! Sensor set-up files: round trip, template, one-line errors naming the
//! key, axes, the named-column reader, time bases, and the bundled
//! recordings' set-ups (the drive's reproduces its former hard-coded
//! configuration exactly; the walk's up axis points against gravity).

use std::path::PathBuf;

use kestrel_nav::imu::units;
use kestrel_nav::integrator::{InitialSigma, Initialization, IntegratorConfig};
use kestrel_nav::io::drive0708;
use kestrel_nav::model::InsNoise;
use kestrel_nav::setup::{
    AccelUnit, CsvColumns, GateSetting, GyroUnit, ImuFormat, SensorSetup, TimeBase, TimeUnit,
    parse_axes, rotation_from_rpy_deg,
};
use nalgebra::{Matrix3, Vector3};

fn data(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../data")
        .join(rel)
}

fn tmp(name: &str, content: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("kestrel-setup-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let p = dir.join(name);
    std::fs::write(&p, content).expect("write");
    p
}

fn error_of(text: &str) -> String {
    SensorSetup::from_toml(text, "setup.toml")
        .expect_err("must be rejected")
        .to_string()
}

#[test]
fn template_parses_to_default_and_round_trips() {
    let t = SensorSetup::from_toml(SensorSetup::template(), "template").expect("template parses");
    assert_eq!(t, SensorSetup::default());
    let d = SensorSetup::default();
    assert_eq!(
        SensorSetup::from_toml(&d.to_toml(), "x").expect("parses"),
        d
    );
    // A set-up with every optional key and non-default values.
    let mut s = drive0708::setup();
    s.imu.format = ImuFormat::Csv;
    s.imu.time_unit = TimeUnit::Ms;
    s.imu.columns = Some(CsvColumns {
        t: "time".into(),
        gyro: ["gx".into(), "gy".into(), "gz".into()],
        accel: ["ax".into(), "ay".into(), "az".into()],
    });
    s.imu.axes = None;
    s.imu.rpy_deg = Some([180.0, -6.79, 185.35]);
    s.imu.gyro_unit = Some(GyroUnit::DegPerS);
    s.imu.accel_unit = Some(AccelUnit::G);
    s.imu.rate_hz = Some(100.0);
    s.imu.range_gyro = Some(2000.0);
    s.imu.range_accel = Some(16.0);
    s.gnss.time_base = TimeBase::Utc;
    s.gnss.leap_seconds = 17;
    s.startup.heading_deg = Some(12.5);
    s.startup.standstill.window_s = Some(0.25);
    s.filter.gate = GateSetting::Probability(0.999);
    s.filter.prefilter = "butter:2:10".into();
    s.filter.constraints = vec!["nhc".into()];
    s.filter.nhc_min_speed_mps = 0.35;
    let text = s.to_toml();
    assert_eq!(
        SensorSetup::from_toml(&text, "x").expect("parses"),
        s,
        "{text}"
    );
    s.filter.gate = GateSetting::Text("nis:16".into());
    assert_eq!(
        SensorSetup::from_toml(&s.to_toml(), "x").expect("parses"),
        s
    );
}

#[test]
fn errors_are_one_line_and_name_the_key() {
    let e = error_of("[imu]\nformat = \"logger\"\ngyro_units = \"deg/s\"\n");
    assert!(
        e.starts_with("setup.toml: imu.gyro_units: unknown field"),
        "{e}"
    );
    let e = error_of("[imu]\ngyro_unit = \"rad/sec\"\n");
    assert!(e.starts_with("setup.toml: imu.gyro_unit: "), "{e}");
    assert!(e.contains("rad/sec") && e.contains("deg/s"), "{e}");
    let e = error_of("[imu]\naxes = \"x=back,y=back,z=up\"\n");
    assert_eq!(
        e,
        "setup.toml: imu.axes: 'x=back,y=back,z=up' is not a rotation (y repeats an axis)"
    );
    let e = error_of("[imu]\naxes = \"x=forward,y=right,z=up\"\n");
    assert!(e.contains("imu.axes") && e.contains("left-handed"), "{e}");
    let e = error_of("[imu]\naxes = \"FRD\"\nrpy_deg = [0.0, 0.0, 0.0]\n");
    assert!(
        e.starts_with("setup.toml: imu.axes: give axes or rpy_deg"),
        "{e}"
    );
    let e = error_of("[noise]\naccel_gm_tau_s = 0.0\n");
    assert!(e.starts_with("setup.toml: noise.accel_gm_tau_s: "), "{e}");
    let e = error_of("[filter]\ngate = 1.5\n");
    assert!(e.starts_with("setup.toml: filter.gate: "), "{e}");
    let e = error_of("[filter]\nnhc_min_speed_mps = 0.0\n");
    assert!(
        e.starts_with("setup.toml: filter.nhc_min_speed_mps: 0: expected a number > 0"),
        "{e}"
    );
    let e = error_of("[filter]\nprefilter = \"bogus:3\"\n");
    assert!(e.starts_with("setup.toml: filter.prefilter: "), "{e}");
    let e = error_of("[startup.sigma]\nlevel = 1.0\n");
    assert!(
        e.starts_with("setup.toml: startup.sigma.level: unknown field"),
        "{e}"
    );
    let e = error_of("[sensor]\nx = 1\n");
    assert!(e.contains("sensor") && e.contains("unknown field"), "{e}");
    let e = error_of("# a comment\n[imu\n");
    assert!(e.starts_with("setup.toml: line 2: "), "{e}");
    let e = error_of("[imu]\nformat = \"csv\"\n");
    assert!(e.starts_with("setup.toml: imu.columns: "), "{e}");
    for text in [
        "[imu]\ngyro_units = 1\n",
        "[imu]\naxes = \"XYZ\"\n",
        "[gnss]\nqualities = [9]\n",
    ] {
        let e = error_of(text);
        assert!(!e.contains('\n'), "not one line: {e}");
    }
}

#[test]
fn axis_strings_and_rpy_agree_for_the_drive() {
    let drive = parse_axes("x=back,y=right,z=up").expect("a rotation");
    let want = Matrix3::new(0.0, 1.0, 0.0, -1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
    assert_eq!(drive, want);
    // Upstream's misalignment angles, exact at multiples of 90 degrees.
    assert_eq!(rotation_from_rpy_deg([180.0, 0.0, 180.0]), want);
    // Upstream's full angles (+ [0, -6.79, 5.35] of mounting tilt) stay
    // within that tilt (8.6 deg combined) of the nominal axes.
    let tilted = rotation_from_rpy_deg([180.0, -6.79, 185.35]);
    let angle = ((tilted.transpose() * want).trace() - 1.0) / 2.0;
    let angle = angle.clamp(-1.0, 1.0).acos().to_degrees();
    assert!(angle > 8.0 && angle < 9.0, "{angle} deg");
    // Shortcuts: RFU = identity, FRD = NED, ENU = RFU.
    assert_eq!(parse_axes("RFU").expect("rfu"), Matrix3::identity());
    assert_eq!(parse_axes("FRD"), parse_axes("x=forward,y=right,z=down"));
    let mut s = SensorSetup::default();
    s.imu.axes = Some("NED".into());
    assert_eq!(s.imu.rotation(), parse_axes("FRD"));
    // The walk: [180, 0, -90] is sensor x left, y back, z up.
    assert_eq!(
        rotation_from_rpy_deg([180.0, 0.0, -90.0]),
        parse_axes("x=left,y=back,z=up").expect("a rotation")
    );
}

/// The drive's set-up gives exactly the configuration that was hard-coded
/// in `drive0708::recommended_config` before set-up files, but for the
/// heading from the course: at the default speed with a 3 deg sigma for the
/// body's offset from its course (the set-up says why), where that code
/// took it above 5 m/s with 10 deg; and for the accelerometer drift, 2 mg
/// where that code had 0.05 m/s^2 (the set-up says why).
#[test]
fn drive_setup_reproduces_the_former_config() {
    let former = IntegratorConfig {
        lever_arm: Vector3::new(-0.05, 0.0, 0.0),
        init: Initialization::StaticAlignment {
            duration: 30.0,
            heading: None,
        },
        noise: InsNoise {
            gyro_arw: units::deg_per_s_per_sqrt_hz(0.1),
            accel_vrw: 0.01,
            gyro_gm: (units::deg_per_h(100.0), 300.0),
            accel_gm: (units::mg(2.0), 300.0),
            gyro_bias_rw: 0.0,
            gyro_scale_gm: (1e-3, 3600.0),
            accel_scale_gm: (1e-3, 3600.0),
        },
        sigma: InitialSigma {
            gyro_bias: units::deg_per_h(100.0),
            accel_bias: 0.1,
            heading: units::deg(3.0),
            ..InitialSigma::default()
        },
        // The car's heading comes from the GNSS course only (see its set-up).
        heading: kestrel_nav::integrator::HeadingConfig {
            yaw_estimator: false,
            ..IntegratorConfig::default().heading
        },
        ..IntegratorConfig::default()
    };
    assert_eq!(drive0708::recommended_config(), former);
    let committed = std::fs::read_to_string(data("drive_0708/setup.toml")).expect("committed");
    assert_eq!(committed, drive0708::SETUP_TOML);
    assert_eq!(drive0708::setup().imu.time_offset_s, -0.26);
}

#[test]
fn drive_through_its_setup_matches_the_reader() {
    let s = SensorSetup::from_file(&data("drive_0708/setup.toml")).expect("parses");
    let imu = s.read_imu(&data("drive_0708/imu_1934.csv")).expect("reads");
    let (d, fixed) = drive0708::read_recording(&data("drive_0708")).expect("reads");
    assert_eq!(imu.samples, d.samples);
    assert_eq!((imu.skipped_lines, imu.duplicates_dropped), (2, 1138));
    assert_eq!(imu.tick_fit, Some(d.fit));
    // Median step 10 ms, observed 8 to 11 ms (README).
    assert!(
        (imu.median_step_s - 0.010).abs() < 2e-4,
        "{}",
        imu.median_step_s
    );
    assert!(imu.mean_rate_hz > 95.0 && imu.mean_rate_hz < 105.0);
    assert!(imu.step_jitter_s > 0.0 && imu.step_jitter_s < 0.002);
    assert!(imu.warnings.is_empty(), "{:?}", imu.warnings);
    let g = s
        .read_gnss_report(&data("drive_0708/gnss_1934_sf.pos"))
        .expect("reads");
    assert_eq!(
        (g.epochs, g.fixes.len(), g.dropped_quality),
        (2197, 2197, 0)
    );
    assert_eq!(g.floored, 0);
    assert_eq!(g.reference(), fixed.as_slice());
    assert_eq!(fixed.len(), 2189);
}

/// At rest (the first 10 s; the walker starts after about 13 s) the mean
/// specific force through upstream's [180, 0, -90] is +1 g on body up and
/// under 0.1 g horizontally.
#[test]
fn walk_axes_point_up_at_rest() {
    let s = SensorSetup::from_file(&data("walk_0827/setup.toml")).expect("parses");
    assert_eq!(
        s.describe_axes().expect("axes"),
        "sensor x -> left, y -> back, z -> up (body right-forward-up)"
    );
    let imu = s.read_imu(&data("walk_0827/imu_1730.csv")).expect("reads");
    let t0 = imu.samples[0].t;
    let rest: Vec<_> = imu.samples.iter().filter(|x| x.t < t0 + 10.0).collect();
    assert!(rest.len() > 900);
    let f = rest.iter().map(|x| x.accel).sum::<Vector3<f64>>() / rest.len() as f64;
    assert!((f[2] - 9.81).abs() < 0.3, "up {f:?}");
    assert!(f[0].hypot(f[1]) < 1.0, "horizontal {f:?}");
    // Irregular steps (6 and 12-15 ms alternating), mean rate about 100 Hz.
    assert!(
        imu.mean_rate_hz > 90.0 && imu.mean_rate_hz < 110.0,
        "{}",
        imu.mean_rate_hz
    );
    assert!(imu.step_jitter_s > 0.002, "{}", imu.step_jitter_s);
    let g = s
        .read_gnss_report(&data("walk_0827/gnss_1730_sf.pos"))
        .expect("reads");
    assert_eq!(g.fixes.len(), 536);
    assert_eq!(g.fixed.as_ref().map(Vec::len), Some(349));
}

#[test]
fn named_columns_read_by_header_in_any_order() {
    // Columns reordered, an extra column, time in ms, deg/s and g, sensor
    // axes FRD.
    let csv = "# exported\nax,temp,gz,time,gy,gx,ay,az\n\
               0.0,25,1.0,1000,0.0,0.0,0.5,-1.0\n\
               0.1,25,2.0,1010,0.0,0.0,0.5,-1.0\n";
    let path = tmp("named.csv", csv);
    let text = r#"
[imu]
format = "csv"
time_unit = "ms"
gyro_unit = "deg/s"
accel_unit = "g"
axes = "FRD"
columns = { t = "time", gyro = ["gx", "gy", "gz"], accel = ["ax", "ay", "az"] }
"#;
    let s = SensorSetup::from_toml(text, "setup.toml").expect("parses");
    let imu = s.read_imu(&path).expect("reads");
    assert_eq!(imu.skipped_lines, 1);
    assert_eq!(imu.samples.len(), 2);
    let a = imu.samples[1];
    assert!((a.t - 1.010).abs() < 1e-12);
    // FRD (forward 0.1 g, right 0.5 g, down -1 g) -> RFU (0.5, 0.1, 1) g.
    let want = Vector3::new(0.5, 0.1, 1.0) * units::G0;
    assert!((a.accel - want).norm() < 1e-12, "{:?}", a.accel);
    // Gyro z down 2 deg/s -> up -2 deg/s.
    assert!((a.gyro - Vector3::new(0.0, 0.0, -units::deg_per_s(2.0))).norm() < 1e-15);
    // A missing column names itself.
    let mut s2 = s.clone();
    if let Some(c) = s2.imu.columns.as_mut() {
        c.gyro[1] = "wy".into();
    }
    let e = s2.read_imu(&path).expect_err("no wy").to_string();
    assert!(e.contains(":2:") && e.contains("'wy'"), "{e}");
}

#[test]
fn utc_times_become_gpst_and_sigmas_are_floored() {
    let gnss = "t,lat_deg,lon_deg,h,sd_e,sd_n,sd_u\n\
                100.0,45.0,7.0,200.0,0.002,0.02,0.03\n\
                101.0,45.0,7.0,200.0,0.02,0.02,0.03\n";
    let path = tmp("gnss.csv", gnss);
    let s = SensorSetup::from_toml(
        "[gnss]\ntime_base = \"utc\"\nleap_seconds = 18\nsigma_scale = 2.0\nsigma_floor_m = 0.01\n",
        "setup.toml",
    )
    .expect("parses");
    let r = s.read_gnss_report(&path).expect("reads");
    assert_eq!(r.fixes[0].t, 118.0);
    assert_eq!(r.fixes[1].t, 119.0);
    // 0.002 * 2 = 0.004 -> floored to 0.01; 0.02 * 2 = 0.04 stays.
    assert_eq!(r.fixes[0].sigma[0], 0.01);
    assert_eq!(r.fixes[1].sigma[0], 0.04);
    assert_eq!(r.floored, 1);
    assert_eq!(r.warnings.len(), 1);
    assert!(r.warnings[0].contains("sigma_floor_m"), "{:?}", r.warnings);
    assert!(r.fixed.is_none());
    // GPST input is left alone.
    let g = SensorSetup::default().read_gnss(&path).expect("reads");
    assert_eq!(g[0].t, 100.0);
}

/// Integers are accepted where a number is expected (`static_s = 30`).
#[test]
fn integers_read_as_numbers() {
    let s = SensorSetup::from_toml(
        "[imu]\ntime_offset_s = 0\n[startup]\nstatic_s = 30\n[gnss]\nlever_arm = [0, 1, 0]\nlever_arm_frame = \"FRD\"\n",
        "setup.toml",
    )
    .expect("parses");
    assert_eq!(s.startup.static_s, 30.0);
    // FRD [0, 1, 0] (1 m right) is RFU [1, 0, 0].
    assert_eq!(s.lever_arm_rfu(), Vector3::new(1.0, 0.0, 0.0));
}

/// The kfgins format through a set-up (default axes FRD) gives exactly what
/// the KF-GINS reader gives.
#[test]
fn kfgins_through_a_setup_matches_the_reader() {
    let text = "0.00 0 0 0 0 0 0\n0.01 0.001 -0.002 0.003 0.01 0.02 -0.098\n0.02 0.002 0.001 -0.001 0.011 0.019 -0.097\n";
    let path = tmp("kf.txt", text);
    let s = SensorSetup::from_toml("[imu]\nformat = \"kfgins\"\n", "setup.toml").expect("parses");
    let got = s.read_imu(&path).expect("reads").samples;
    let want = kestrel_nav::io::kfgins::read_imu(&path).expect("reads");
    assert_eq!(got, want);
}
