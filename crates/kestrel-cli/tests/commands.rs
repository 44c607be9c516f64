//! demo, simulate, run and compare, run as a user would.

mod common;

use std::path::{Path, PathBuf};

use common::{kestrel, ok};

use kestrel_signal::PrefilterSpec;
use kestrel_sim::monte_carlo::run_one;
use kestrel_sim::scenario::Scenario;
use serde_json::Value;

fn dir(name: &str) -> PathBuf {
    common::temp_dir("cmd", name)
}

fn json_file(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).expect("file exists")).expect("valid JSON")
}

#[test]
fn reduced_demo_writes_tables_plots_and_summary() {
    let d = dir("demo");
    let out = kestrel(&["demo", "--runs", "2", "--out", d.to_str().expect("utf-8")]);
    ok(&out);
    let text = String::from_utf8_lossy(&out.stdout);
    for needle in [
        "Table 1 analogue",
        "Table 2 analogue",
        "drive_0708",
        "paper INS",
        "paper GPS/INS",
    ] {
        assert!(text.contains(needle), "missing '{needle}' in:\n{text}");
    }
    for f in [
        "summary.json",
        "table1.svg",
        "table2.svg",
        "drive0708.svg",
        "vehicle_error.svg",
    ] {
        assert!(d.join(f).exists(), "missing {f}");
    }
    let s = json_file(&d.join("summary.json"));
    for t in ["table1", "table2"] {
        assert_eq!(s[t]["runs"], 2);
        assert_eq!(s[t]["rms_none_m"].as_array().map(|a| a.len()), Some(3));
        assert_eq!(s[t]["improvement_pct"].as_array().map(|a| a.len()), Some(3));
    }
    // none, the prefilter, the prefilter with the car's constraints.
    assert_eq!(s["drive0708"].as_array().map(|a| a.len()), Some(3));
    let outage = |i: usize| {
        s["drive0708"][i]["outage_rms_h_m"]
            .as_f64()
            .expect("outage drift")
    };
    assert!(outage(0) > 0.0);
    assert_eq!(s["drive0708"][2]["spec"], "butter:2:10+nhc,zupt,zaru");
    assert!(outage(2) < 0.5 * outage(1), "{}", s["drive0708"]);
    assert!(text.contains("KF-GINS"), "{text}");
    assert!(s["elapsed_s"].as_f64().is_some());
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn simulate_then_run_reproduces_the_library() {
    let d = dir("sim");
    let ds = d.to_str().expect("utf-8");
    ok(&kestrel(&[
        "simulate",
        "--scenario",
        "paper-vehicle",
        "--seed",
        "5",
        "--duration",
        "120",
        "--out",
        ds,
    ]));
    for f in ["imu.csv", "gnss.csv", "truth.csv", "scenario.json"] {
        assert!(d.join(f).exists(), "missing {f}");
    }
    let header = std::fs::read_to_string(d.join("imu.csv")).expect("imu");
    assert!(header.starts_with("t,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z\n"));
    let r = d.join("run");
    let rs = r.to_str().expect("utf-8");
    let p = |f: &str| d.join(f).to_str().expect("utf-8").to_string();
    ok(&kestrel(&[
        "run",
        "--imu",
        &p("imu.csv"),
        "--gnss",
        &p("gnss.csv"),
        "--truth",
        &p("truth.csv"),
        "--config",
        &p("scenario.json"),
        "--seed",
        "5",
        "--prefilter",
        "butter:2:10",
        "--out",
        rs,
        "--quiet",
    ]));
    let s = json_file(&r.join("summary.json"));
    for k in ["imu_samples", "gnss_updates", "elapsed_s"] {
        assert!(s.get(k).is_some(), "summary lacks {k}");
    }
    let sol = std::fs::read_to_string(r.join("solution.csv")).expect("solution");
    assert!(sol.starts_with("t_s,lat_deg,lon_deg,h_m,"));
    for f in ["trajectory.svg", "errors.svg"] {
        assert!(r.join(f).exists(), "missing {f}");
    }
    // The library on the same seed and duration.
    let sc = Scenario::built_in("paper-vehicle").expect("built-in");
    let clean = sc.clean(Some(120.0)).expect("clean");
    let lib = run_one(
        &sc,
        &clean,
        &PrefilterSpec::parse("butter:2:10").expect("spec"),
        5,
    )
    .expect("runs");
    for (i, axis) in ["east", "north", "up"].iter().enumerate() {
        let cli = s["rms_m"][axis].as_f64().expect("rms");
        assert!(
            (cli - lib.rms[i]).abs() <= 1e-4 * lib.rms[i],
            "{axis}: cli {cli} vs library {}",
            lib.rms[i]
        );
    }
    assert!(s["max_m"]["horizontal"].as_f64().is_some());
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn compare_prints_a_table_and_writes_a_plot() {
    let d = dir("cmp");
    let out = kestrel(&[
        "compare",
        "--scenario",
        "paper-uav",
        "--prefilter",
        "butter:2:10",
        "--runs",
        "2",
        "--out",
        d.to_str().expect("utf-8"),
    ]);
    ok(&out);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("none") && text.contains("butter:2:10") && text.contains("delay"),
        "{text}"
    );
    assert!(d.join("compare.svg").exists() && d.join("compare.json").exists());
    let out = kestrel(&[
        "compare",
        "--data",
        "drive0708",
        "--prefilter",
        "ma:3",
        "--json",
    ]);
    ok(&out);
    let v: Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(v["rows"].as_array().map(|a| a.len()), Some(2));
    std::fs::remove_dir_all(&d).ok();
}

/// Broken inputs: one clear line, status 2, no panic.
#[test]
fn broken_inputs_give_one_line_and_status_2() {
    let d = dir("broken");
    std::fs::create_dir_all(&d).expect("dir");
    let w = |name: &str, text: &str| {
        let p = d.join(name);
        std::fs::write(&p, text).expect("write");
        p.to_str().expect("utf-8").to_string()
    };
    let imu_ok = w(
        "imu.csv",
        "t,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z\n0,0,0,0,0,0,9.8\n0.01,0,0,0,0,0,9.8\n",
    );
    let gnss_ok = w(
        "gnss.csv",
        "t,lat_deg,lon_deg,h,sd_e,sd_n,sd_u\n0.005,40,-105,1600,1,1,1\n",
    );
    let empty = w("empty.csv", "");
    let truncated = w(
        "trunc.csv",
        "t,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z\n0,0,0,0,0,0,9.8\n0.01,0,0\n",
    );
    let nan = w(
        "nan.csv",
        "t,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z\n0,0,0,0,0,0,9.8\n0.01,NaN,0,0,0,0,9.8\n",
    );
    let back = w(
        "back.csv",
        "t,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z\n0,0,0,0,0,0,9.8\n-0.01,0,0,0,0,0,9.8\n",
    );
    let out = d.join("o");
    let o = out.to_str().expect("utf-8");
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec![
                "run",
                "--imu",
                "/nonexistent/imu.csv",
                "--gnss",
                &gnss_ok,
                "--out",
                o,
            ],
            "cannot read",
        ),
        (
            vec!["run", "--imu", &empty, "--gnss", &gnss_ok, "--out", o],
            "empty",
        ),
        (
            vec!["run", "--imu", &truncated, "--gnss", &gnss_ok, "--out", o],
            ":3:",
        ),
        (
            vec!["run", "--imu", &nan, "--gnss", &gnss_ok, "--out", o],
            ":3:",
        ),
        (
            vec!["run", "--imu", &back, "--gnss", &gnss_ok, "--out", o],
            "backwards",
        ),
        (
            vec![
                "run",
                "--imu",
                &imu_ok,
                "--gnss",
                &gnss_ok,
                "--prefilter",
                "butter:four:10",
                "--out",
                o,
            ],
            "prefilter spec",
        ),
        (
            vec![
                "run",
                "--imu",
                &imu_ok,
                "--gnss",
                &gnss_ok,
                "--prefilter",
                "butter:4:80",
                "--out",
                o,
            ],
            "cutoff",
        ),
        (
            vec![
                "run", "--imu", &imu_ok, "--gnss", &gnss_ok, "--outage", "45/15", "--out", o,
            ],
            "--outage",
        ),
        (
            vec![
                "run",
                "--imu",
                &imu_ok,
                "--gnss",
                &gnss_ok,
                "--ins-only",
                "--outage",
                "15/45",
                "--out",
                o,
            ],
            "cannot be combined",
        ),
        (
            vec![
                "run", "--imu", &imu_ok, "--gnss", &gnss_ok, "--model", "12", "--out", o,
            ],
            "--model",
        ),
        (
            vec!["simulate", "--scenario", "moon-lander", "--out", o],
            "unknown scenario",
        ),
        (
            vec!["simulate", "--scenario", &empty, "--out", o],
            "scenario",
        ),
        (
            vec![
                "compare",
                "--scenario",
                "paper-uav",
                "--prefilter",
                "bessel:30:10",
                "--runs",
                "1",
            ],
            "order",
        ),
        (
            vec!["compare", "--data", "drive0709", "--prefilter", "ma:3"],
            "drive0708",
        ),
        (vec!["demo", "--runs", "1", "--out", o], "--runs"),
        (vec!["demo", "--prefilter", "ma:0", "--out", o], "len"),
        (vec!["response", "butter:4:60", "--fs", "100"], "cutoff"),
    ];
    for (args, needle) in &cases {
        let r = kestrel(args);
        let err = String::from_utf8_lossy(&r.stderr);
        assert_eq!(
            r.status.code(),
            Some(2),
            "{args:?}: status {:?}, stderr {err}",
            r.status
        );
        assert_eq!(
            err.trim_end().lines().count(),
            1,
            "{args:?}: not one line: {err}"
        );
        assert!(
            err.starts_with("error: ") && err.contains(needle),
            "{args:?}: '{err}' lacks '{needle}'"
        );
        assert!(!err.contains("panicked"));
    }
    assert!(
        !out.join("summary.json").exists(),
        "a failed run left output behind"
    );
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn every_command_help_shows_an_example() {
    for cmd in [
        "demo", "simulate", "run", "compare", "report", "design", "response", "recover",
    ] {
        let out = kestrel(&[cmd, "--help"]);
        ok(&out);
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(
            text.contains("Examples:") && text.contains(&format!("kestrel {cmd}")),
            "{cmd}: {text}"
        );
    }
}

#[test]
fn reduced_report_writes_results_and_figures() {
    let d = dir("report");
    ok(&kestrel(&[
        "report",
        "--runs",
        "2",
        "--study-runs",
        "2",
        "--constraint-runs",
        "2",
        "--quiet",
        "--out",
        d.to_str().expect("utf-8"),
    ]));
    let md = std::fs::read_to_string(d.join("results.md")).expect("results.md");
    for needle in [
        "Table 1 analogue",
        "Table 2 analogue",
        "Prefilter study",
        "drive_0708",
        "NEES",
        "## Constraints",
        "The NHC where it does not hold",
        "### With the car's constraints",
        "| nhc, zupt | `butter:2:10` |",
        "| KF-GINS | - | 3.44 | 2.79 | 1.17 | 6.54 | - |",
    ] {
        assert!(md.contains(needle), "results.md lacks {needle}");
    }
    for f in [
        "table1.svg",
        "table2.svg",
        "rms_vs_cutoff.svg",
        "vehicle_nees.svg",
        "drive0708_outage.svg",
        "constraints_outage_drift.svg",
    ] {
        assert!(d.join("figures").join(f).exists(), "missing figure {f}");
    }
    std::fs::remove_dir_all(&d).ok();
}

/// The vibration list of a noise.json.
fn vibration(n: &serde_json::Value) -> Vec<serde_json::Value> {
    n["vibration"].as_array().cloned().unwrap_or_default()
}

#[test]
fn analyze_whole_drive_finds_the_engine_band_in_motion() {
    let d = dir("analyze_drive");
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/drive_0708");
    let imu = data.join("imu_1934.csv");
    let out = kestrel(&[
        "analyze",
        "--format",
        "drive0708",
        "--imu",
        imu.to_str().expect("utf-8"),
        "--out",
        d.to_str().expect("utf-8"),
    ]);
    ok(&out);
    let text = String::from_utf8_lossy(&out.stdout);
    let n = json_file(&d.join("noise.json"));
    let v = vibration(&n);
    let f = |b: &serde_json::Value, k: &str| b[k].as_f64().unwrap_or(f64::NAN);
    // In motion the engine line is smeared by the engine speed: a band
    // covering 28-31 Hz on a gyro, present most of the time.
    let engine = v
        .iter()
        .find(|b| {
            b["segment"] == "motion"
                && b["channel"].as_str().is_some_and(|c| c.starts_with("gyro"))
                && f(b, "f_low_hz") <= 28.0
                && f(b, "f_high_hz") >= 31.0
                && f(b, "f_low_hz") > 15.0
        })
        .unwrap_or_else(|| panic!("no engine band in motion: {v:#?}"));
    assert_eq!(engine["kind"], "band");
    assert!(f(engine, "present_fraction") >= 0.8, "{engine}");
    // At standstill the idle line at 30.9 Hz is a line.
    assert!(
        v.iter().any(|b| b["segment"] == "standstill"
            && b["kind"] == "line"
            && (f(b, "f_peak_hz") - 30.9).abs() < 0.3),
        "no idle line: {v:#?}"
    );
    // The suggestion is placed from the lowest band above the motion band.
    let lowest = v
        .iter()
        .filter(|b| b["above_motion_band"] == true && b["harmonic"].is_null())
        .map(|b| f(b, "f_low_hz"))
        .fold(f64::INFINITY, f64::min);
    let from = f(&n["suggested_from"], "lowest_hz");
    assert!((from - lowest.max(5.0)).abs() < 1e-9, "{from} vs {lowest}");
    assert!(n["suggested_max_group_delay_ms"].as_f64().is_some());
    assert!(text.contains("vibration ("), "{text}");
    // The spectrogram shows it: an embedded image and the band's label.
    let svg = std::fs::read_to_string(d.join(format!(
        "spectrogram_{}.svg",
        engine["channel"].as_str().unwrap_or("")
    )))
    .expect("spectrogram svg");
    assert!(svg.contains("data:image/png;base64,"));
    let label = format!(
        "band {:.1}-{:.1} Hz (motion)",
        f(engine, "f_low_hz"),
        f(engine, "f_high_hz")
    );
    assert!(svg.contains(&label), "{label} not drawn");
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn analyze_walk_finds_the_step_cadence_and_no_engine_band() {
    let d = dir("analyze_walk");
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/walk_0827");
    let imu = data.join("imu_1730.csv");
    ok(&kestrel(&[
        "analyze",
        "--format",
        "drive0708",
        "--imu",
        imu.to_str().expect("utf-8"),
        "--out",
        d.to_str().expect("utf-8"),
        "--quiet",
    ]));
    let n = json_file(&d.join("noise.json"));
    // Irregular tags (6 / 12-15 ms): the mean rate, not the median's 83 Hz.
    assert_eq!(n["time_base"], "mean_rate");
    assert!((n["fs_hz"].as_f64().unwrap_or(0.0) - 100.5).abs() < 0.5);
    let v = vibration(&n);
    let f = |b: &serde_json::Value, k: &str| b[k].as_f64().unwrap_or(f64::NAN);
    // The step cadence (about 1.9 Hz) on the accelerometers, in motion.
    let cadence = v
        .iter()
        .find(|b| {
            b["segment"] == "motion"
                && b["channel"]
                    .as_str()
                    .is_some_and(|c| c.starts_with("accel"))
                && (1.5..=2.5).contains(&f(b, "f_peak_hz"))
                && f(b, "f_low_hz") >= 1.0
                && f(b, "f_high_hz") <= 3.0
        })
        .unwrap_or_else(|| panic!("no cadence band: {v:#?}"));
    assert!(f(cadence, "present_fraction") >= 0.9, "{cadence}");
    // Its harmonics are motion, and nothing else above 5 Hz is significant:
    // no prefilter is suggested for a hand-held walk.
    assert!(
        n["suggested_prefilter"].is_null(),
        "{}",
        n["suggested_prefilter"]
    );
    assert!(
        v.iter()
            .any(|b| b["harmonic"].as_u64() == Some(5) && (9.0..11.0).contains(&f(b, "f_peak_hz"))),
        "the fifth harmonic of the step is marked: {v:#?}"
    );
    // No engine band: nothing above 15 Hz present in more than half of
    // the motion (drive_0708's engine band is present in all of it).
    for b in &v {
        assert!(
            !(f(b, "f_peak_hz") > 15.0 && f(b, "present_fraction") > 0.5),
            "engine-like band on a walk: {b}"
        );
    }
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn analyze_refuses_bad_settings_in_one_line() {
    let d = dir("analyze_bad");
    let imu = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/drive_0708/imu_1934.csv");
    for (args, want) in [
        (&["--step", "1e-9"][..], "step_s"),
        (&["--window", "0"][..], "window_s"),
        (&["--motion-band", "0"][..], "--motion-band"),
        (&["--motion-band", "60"][..], "0.4 x"),
        (&["--min-prominence=-5"][..], "min_prominence_db"),
    ] {
        let mut a = vec![
            "analyze",
            "--format",
            "drive0708",
            "--imu",
            imu.to_str().expect("utf-8"),
            "--out",
            d.to_str().expect("utf-8"),
            "--quiet",
        ];
        a.extend_from_slice(args);
        let out = kestrel(&a);
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} accepted");
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
        assert!(err.contains(want), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
    std::fs::remove_dir_all(&d).ok();
}

#[test]
fn analyze_finds_the_idle_vibration_and_feeds_run() {
    let d = dir("analyze");
    let ds = d.to_str().expect("utf-8");
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/drive_0708");
    let imu = data.join("imu_1934.csv");
    let imu = imu.to_str().expect("utf-8");
    let out = kestrel(&[
        "analyze",
        "--format",
        "drive0708",
        "--imu",
        imu,
        "--to",
        "30",
        "--prefilter",
        "butter:2:10",
        "--out",
        ds,
    ]);
    ok(&out);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("suggested prefilter butter:2:"), "{text}");
    for f in [
        "spectrum.svg",
        "allan.svg",
        "noise.json",
        "spectrogram_gyro_x.svg",
        "spectrogram_accel_z.svg",
    ] {
        assert!(d.join(f).exists(), "missing {f}");
    }
    let n = json_file(&d.join("noise.json"));
    let line = n["channels"][0]["lines"][0]["freq_hz"]
        .as_f64()
        .expect("a gyro_x line");
    assert!((line - 31.0).abs() < 1.0, "idle vibration at {line} Hz");
    let spec = n["suggested_prefilter"].as_str().expect("a suggestion");
    assert!(spec.starts_with("butter:2:"), "{spec}");
    for k in [
        "gyro_arw_deg_per_sqrt_h",
        "gyro_bias_instability_deg_per_h",
        "accel_vrw_m_per_s_per_sqrt_h",
        "accel_bias_instability_mg",
    ] {
        assert_eq!(
            n["datasheet"][k].as_array().map(|a| a.len()),
            Some(3),
            "{k}"
        );
    }
    let noise = d.join("noise.json");
    let pos = data.join("gnss_1934_sf.pos");
    let r = d.join("run");
    ok(&kestrel(&[
        "run",
        "--format",
        "drive0708",
        "--imu",
        imu,
        "--gnss",
        pos.to_str().expect("utf-8"),
        "--gnss-interval",
        "3",
        "--gnss-noise",
        "2",
        "--noise",
        noise.to_str().expect("utf-8"),
        "--out",
        r.to_str().expect("utf-8"),
        "--quiet",
    ]));
    let s = json_file(&r.join("summary.json"));
    assert!(s["rms_m"]["up"].as_f64().is_some_and(|v| v < 2.0), "{s}");
    std::fs::write(d.join("bad.json"), "{\"ins_noise\": {\"gyro_arw\": -1}}").expect("write");
    let bad = kestrel(&[
        "run",
        "--format",
        "drive0708",
        "--imu",
        imu,
        "--gnss",
        pos.to_str().expect("utf-8"),
        "--noise",
        d.join("bad.json").to_str().expect("utf-8"),
        "--out",
        r.to_str().expect("utf-8"),
    ]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("ins_noise.gyro_arw"));
    std::fs::remove_dir_all(&d).ok();
}

/// `simulate --odometer` then `run --odometer` on the paper vehicle (300 s,
/// seed 2, its scenario's configuration, GNSS every 3 s with 2 m noise,
/// 15/45 outages, NHC; measured 3.29 m horizontal RMS without, 1.52 m
/// with, scale 0.0202): the readings
/// are used with the 16-state model, the summary carries their counts and
/// the estimated scale factor (the sensor's 2 %), the horizontal error is
/// below the run without them; a model without the scale factor is refused
/// with one line, and readings on another time base are named.
#[test]
fn run_with_an_odometer_file() {
    let d = dir("odo");
    let ds = d.to_str().expect("utf-8");
    ok(&kestrel(&[
        "simulate",
        "--scenario",
        "paper-vehicle",
        "--seed",
        "2",
        "--duration",
        "300",
        "--odometer",
        "--out",
        ds,
    ]));
    let p = |f: &str| d.join(f).to_str().expect("utf-8").to_string();
    let text = std::fs::read_to_string(d.join("odometer.csv")).expect("odometer.csv");
    assert!(text.starts_with("t,speed\n"), "{}", &text[..20]);
    let run = |name: &str, extra: &[&str]| {
        let r = d.join(name);
        let rs = r.to_str().expect("utf-8").to_string();
        let mut args = vec![
            "run".to_string(),
            "--imu".into(),
            p("imu.csv"),
            "--gnss".into(),
            p("gnss.csv"),
            "--truth".into(),
            p("truth.csv"),
            "--config".into(),
            p("scenario.json"),
            "--seed".into(),
            "2".into(),
            "--constraints".into(),
            "nhc".into(),
            "--outage".into(),
            "15/45".into(),
            "--out".into(),
            rs,
            "--quiet".into(),
        ];
        args.extend(extra.iter().map(|s| s.to_string()));
        let refs: Vec<&str> = args.iter().map(String::as_str).collect();
        (kestrel(&refs), r)
    };
    let (o, plain) = run("plain", &[]);
    ok(&o);
    let (o, with) = run("with", &["--odometer", &p("odometer.csv")]);
    ok(&o);
    let (a, b) = (
        json_file(&plain.join("summary.json")),
        json_file(&with.join("summary.json")),
    );
    let odo = &b["constraints"]["odometer"];
    let scale = odo["scale"].as_f64().expect("scale");
    println!(
        "odometer: {odo}; horizontal RMS without {} m, with {} m",
        a["rms_m"]["horizontal"], b["rms_m"]["horizontal"]
    );
    assert!(odo["updates"].as_u64().expect("updates") > 2000, "{odo}");
    assert!((scale - 0.02).abs() < 3e-3, "{scale}");
    assert!(a["constraints"]["odometer"].is_null());
    let h = |s: &Value| s["rms_m"]["horizontal"].as_f64().expect("horizontal RMS");
    assert!(h(&b) < 0.8 * h(&a), "{} against {}", h(&b), h(&a));
    // The outage protocol's own figure: per window the maximum error.
    let drift = |s: &Value| {
        let d = &s["outage_drift_m"];
        assert!(d["windows"].as_u64().expect("windows") >= 5, "{d}");
        assert_eq!(
            d["horizontal"].as_array().map(Vec::len),
            d["windows"].as_u64().map(|n| n as usize)
        );
        d["rms_horizontal"].as_f64().expect("rms")
    };
    println!("outage drift without {} m, with {} m", drift(&a), drift(&b));
    assert!(drift(&b) < drift(&a));
    assert_eq!(
        b["warnings"].as_array().map(Vec::len),
        Some(0),
        "{}",
        b["warnings"]
    );
    // 21 states carry no odometer scale factor: refused, one line.
    let (o, r21) = run("m21", &["--odometer", &p("odometer.csv"), "--model", "21"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("16-state") && err.trim().lines().count() == 1,
        "{err}"
    );
    assert!(!r21.join("summary.json").exists());
    // Nor an explicit 18 (it used to be replaced by 16 without a word).
    let (o, r18) = run("m18", &["--odometer", &p("odometer.csv"), "--model", "18"]);
    assert_eq!(o.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("not 18 states"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(!r18.join("summary.json").exists());
    // Readings 1000 s late: none used, named.
    let late: String = text
        .lines()
        .enumerate()
        .map(|(i, l)| match (i, l.split_once(',')) {
            (0, _) | (_, None) => format!("{l}\n"),
            (_, Some((t, v))) => format!("{},{v}\n", t.parse::<f64>().expect("t") + 1000.0),
        })
        .collect();
    std::fs::write(d.join("late.csv"), late).expect("write");
    let (o, r) = run("late", &["--odometer", &p("late.csv")]);
    ok(&o);
    let w = json_file(&r.join("summary.json"))["warnings"].to_string();
    assert!(w.contains("odometer: none of the"), "{w}");
    let _ = std::fs::remove_dir_all(&d);
}
