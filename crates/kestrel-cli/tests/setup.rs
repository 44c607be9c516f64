//! `kestrel setup --template`, `kestrel setup --check` and
//! `kestrel run --setup`, run as a user would.

mod common;

use common::kestrel;

use std::path::{Path, PathBuf};
use std::process::Output;

use kestrel_nav::io::drive0708;
use kestrel_nav::setup::SensorSetup;

fn ok(out: &Output) -> String {
    assert!(
        out.status.success(),
        "failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// `kestrel run --setup SETUP --imu IMU --gnss GNSS --out OUT` plus `extra`.
fn run_with(setup: &Path, imu: &Path, gnss: &Path, out: &Path, extra: &[&str]) -> Output {
    let p = |x: &Path| x.to_str().expect("utf-8").to_string();
    let (setup, imu, gnss, out) = (p(setup), p(imu), p(gnss), p(out));
    let mut args = vec![
        "run", "--setup", &setup, "--imu", &imu, "--gnss", &gnss, "--out", &out,
    ];
    args.extend_from_slice(extra);
    kestrel(&args)
}

/// The summary.json a run wrote into `out`.
fn summary(out: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).expect("summary"))
        .expect("json")
}

/// The `warnings` of the summary.json a run wrote into `out`.
fn warnings_of(out: &Path) -> Vec<String> {
    summary(out)["warnings"]
        .as_array()
        .expect("warnings list")
        .iter()
        .map(|w| w.as_str().unwrap_or("").to_string())
        .collect()
}

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("kestrel-cli-setup-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

fn drive(file: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../data/drive_0708")
        .join(file)
        .to_str()
        .expect("utf-8")
        .to_string()
}

#[test]
fn template_is_printed_and_parses_to_the_defaults() {
    let text = ok(&kestrel(&["setup", "--template"]));
    assert_eq!(text, SensorSetup::template());
    let s = SensorSetup::from_toml(&text, "stdout").expect("parses");
    assert_eq!(s, SensorSetup::default());
}

#[test]
fn check_prints_the_resolved_setup_or_one_line() {
    let text = ok(&kestrel(&["setup", "--check", &drive("setup.toml")]));
    assert!(
        text.contains("# sensor x -> back, y -> right, z -> up (body right-forward-up)"),
        "{text}"
    );
    assert!(text.contains("IMU time + -0.26 s = GNSS time"), "{text}");
    // The printed TOML is the whole resolved set-up.
    let back = SensorSetup::from_toml(&text, "stdout").expect("parses");
    assert_eq!(back, drive0708::setup());
    let d = dir("check");
    let bad = d.join("bad.toml");
    std::fs::write(&bad, "[imu]\naxes = \"x=back,y=back,z=up\"\n").expect("write");
    let out = kestrel(&["setup", "--check", bad.to_str().expect("utf-8")]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(
        err.contains("imu.axes: 'x=back,y=back,z=up' is not a rotation (y repeats an axis)"),
        "{err}"
    );
    let out = kestrel(&["setup"]);
    assert_eq!(out.status.code(), Some(2));
    std::fs::remove_dir_all(&d).ok();
}

/// `--setup data/drive_0708/setup.toml` and `--format drive0708` (which
/// uses that set-up as its defaults) give the same solution, byte for
/// byte, and the summary carries the (empty) warnings list.
#[test]
fn run_with_the_drive_setup_matches_format_drive0708() {
    let d = dir("run");
    let (a, b) = (d.join("a"), d.join("b"));
    let common = [
        "--imu",
        &drive("imu_1934.csv"),
        "--gnss",
        &drive("gnss_1934_sf.pos"),
        "--gnss-interval",
        "3",
        "--gnss-noise",
        "2",
        "--quiet",
    ]
    .map(String::from);
    let run = |extra: &[&str], out: &Path| {
        let mut args: Vec<&str> = vec!["run"];
        args.extend(extra);
        args.extend(common.iter().map(String::as_str));
        args.extend(["--out", out.to_str().expect("utf-8")]);
        ok(&kestrel(&args));
    };
    let setup = drive("setup.toml");
    run(&["--setup", &setup], &a);
    run(&["--format", "drive0708"], &b);
    let sol = |p: &Path| std::fs::read_to_string(p.join("solution.csv")).expect("solution");
    assert_eq!(sol(&a), sol(&b));
    let summary = |p: &Path| -> serde_json::Value {
        serde_json::from_str(&std::fs::read_to_string(p.join("summary.json")).expect("summary"))
            .expect("json")
    };
    let (sa, sb) = (summary(&a), summary(&b));
    assert_eq!(sa["rms_m"], sb["rms_m"]);
    assert_eq!(sa["warnings"], serde_json::json!([]));
    // Paper protocol without a prefilter: 2.5 / 2.0 / 1.3 m RMS (see
    // kestrel-nav tests/drive0708.rs); the up axis well below the 2 m noise.
    assert!(sa["rms_m"]["up"].as_f64().is_some_and(|v| v < 1.5), "{sa}");
    // At the fixes' own epochs, right after their updates, the forward
    // solution beats them (measured 2.31 m horizontal against 2.79 m; at
    // every RTK epoch, predictions between fixes included, 3.26 m).
    let at = &sa["at_gnss_epochs"];
    let h = |v: &serde_json::Value| v["horizontal"].as_f64().expect("a number");
    assert!((2.0..3.5).contains(&h(&at["gnss_rms_m"])), "{at}");
    assert!(h(&at["rms_m"]) < 0.9 * h(&at["gnss_rms_m"]), "{at}");
    // A command-line option overrides the file.
    let c = d.join("c");
    run(&["--setup", &setup, "--prefilter", "butter:2:10"], &c);
    assert_eq!(summary(&c)["prefilter"], "butter:2:10");
    assert_ne!(sol(&c), sol(&a));
    std::fs::remove_dir_all(&d).ok();
}

/// A simulated UGV whose imu.csv is written in FRD axes: read with the right
/// axes it runs clean; read as the default RFU (upside down and turned) it
/// still runs on precise fixes, but the run names both symptoms in
/// `warnings`: the start's tilt and the heading that keeps differing from
/// the GNSS course. GNSS wholly outside the IMU span is refused.
#[test]
fn wrong_axes_are_named_and_disjoint_spans_refused() {
    let d = dir("axes");
    let sim = d.join("sim");
    ok(&kestrel(&[
        "simulate",
        "--scenario",
        "ugv",
        "--seed",
        "2",
        "--duration",
        "90",
        "--out",
        sim.to_str().expect("utf-8"),
        "--quiet",
    ]));
    let run = |axes: &str, out: &str| {
        let setup = d.join(format!("{out}.toml"));
        std::fs::write(&setup, format!("[imu]\nformat = \"kestrel\"\n{axes}\n")).expect("write");
        let o = d.join(out);
        let (imu, gnss) = (sim.join("imu.csv"), sim.join("gnss.csv"));
        ok(&run_with(&setup, &imu, &gnss, &o, &["--quiet"]));
        warnings_of(&o)
    };
    let right = run("axes = \"FRD\"", "frd");
    assert!(
        !right
            .iter()
            .any(|w| w.starts_with("start:") || w.starts_with("mounting:")),
        "{right:?}"
    );
    let wrong = run("", "rfu");
    assert!(
        wrong
            .iter()
            .any(|w| w.starts_with("start: the body frame is tilted")),
        "{wrong:?}"
    );
    assert!(
        wrong.iter().any(|w| w.starts_with("mounting:")),
        "{wrong:?}"
    );
    // GNSS a day later than the IMU: one line naming both spans.
    let setup = d.join("late.toml");
    std::fs::write(
        &setup,
        "[imu]\nformat = \"kestrel\"\naxes = \"FRD\"\ntime_offset_s = -86400.0\n",
    )
    .expect("write");
    let o = run_with(
        &setup,
        &sim.join("imu.csv"),
        &sim.join("gnss.csv"),
        &d.join("late"),
        &[],
    );
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert!(err.contains("do not overlap the IMU times"), "{err}");
}

/// A minimum static span longer than the search window cannot qualify: the
/// set-up is refused naming the key.
#[test]
fn min_static_longer_than_search_is_refused() {
    let d = dir("minstatic");
    let setup = d.join("s.toml");
    std::fs::write(&setup, "[startup]\nmin_static_s = 1e308\n").expect("write");
    let o = kestrel(&["setup", "--check", setup.to_str().expect("utf-8")]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("startup.min_static_s"), "{err}");
}

/// Unit mistakes in a set-up are refused with the key to fix: walk_0827
/// with its accelerometer read as m/s^2 instead of g (the median specific
/// force is a tenth of gravity), and with its gyro read as rad/s instead of
/// deg/s (a median rate of 27 rad/s).
#[test]
fn unit_mistakes_are_named() {
    let d = dir("units");
    let walk = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/walk_0827");
    let base = std::fs::read_to_string(walk.join("setup.toml")).expect("walk set-up");
    let (imu, gnss) = (walk.join("imu_1730.csv"), walk.join("gnss_1730_sf.pos"));
    for (key, needle) in [
        (
            "accel_unit = \"m/s^2\"",
            "it looks like g read as m/s^2): check imu.accel_unit",
        ),
        ("gyro_unit = \"rad/s\"", "imu.gyro_unit"),
    ] {
        let text = base.replacen("[imu]\n", &format!("[imu]\n{key}\n"), 1);
        let setup = d.join("s.toml");
        std::fs::write(&setup, text).expect("write");
        let o = d.join("o");
        let out = run_with(&setup, &imu, &gnss, &o, &["--quiet"]);
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{key}: {err}");
        assert!(err.contains(needle), "{key}: {err}");
        assert!(
            !o.join("summary.json").exists(),
            "{key}: a refused run writes nothing"
        );
    }
    // The correct set-up raises neither, nor any other warning: the clean
    // walk passes `--strict` (its hand-held noise keeps the filter
    // consistent; before, the over-confidence and time-lag warnings made
    // `--strict` exit 3 on every run), and the lag found is reported.
    let o = d.join("ok");
    ok(&run_with(
        &walk.join("setup.toml"),
        &imu,
        &gnss,
        &o,
        &["--quiet", "--strict"],
    ));
    let v = summary(&o);
    assert_eq!(v["warnings"], serde_json::json!([]), "{}", v["warnings"]);
    assert_eq!(v["time_offset"]["use"], "report", "{}", v["time_offset"]);
    let lag = v["time_offset"]["estimated_lag_s"].as_f64().expect("lag");
    assert!((0.3..0.7).contains(&lag), "{lag}");
    let nis = v["consistency"]["nis_per_dof"].as_f64().expect("nis");
    assert!(nis < 2.0, "{}", v["consistency"]);
}

/// What no filter statistic shows from inside is named in `warnings`:
/// drive_0708 in the 3 s + 2 m protocol with IMU noise a hundred times too
/// small (the filter trusts the strapdown and drifts: measured 56.8 m
/// horizontal RMS right after the fixes' updates, against their own 2.79
/// m), and with `time_offset_s` a second off (the fine lag search, +-1 s,
/// finds no peak inside its range; the coarse one finds 1.0 s).
#[test]
fn a_solution_worse_than_its_fixes_and_a_second_of_lag_are_named() {
    let d = dir("accuracy");
    let base = std::fs::read_to_string(drive("setup.toml")).expect("drive set-up");
    let warnings = |edits: &[(&str, &str)], name: &str| {
        let mut text = base.clone();
        for (a, b) in edits {
            assert!(text.contains(a), "{a}");
            text = text.replacen(a, b, 1);
        }
        let setup = d.join(format!("{name}.toml"));
        std::fs::write(&setup, text).expect("write");
        let o = d.join(name);
        let (imu, gnss) = (drive("imu_1934.csv"), drive("gnss_1934_sf.pos"));
        let extra = ["--gnss-interval", "3", "--gnss-noise", "2", "--quiet"];
        ok(&run_with(
            &setup,
            Path::new(&imu),
            Path::new(&gnss),
            &o,
            &extra,
        ));
        warnings_of(&o)
    };
    let tight = warnings(
        &[
            (
                "gyro_arw_deg_per_sqrt_h = 6.0",
                "gyro_arw_deg_per_sqrt_h = 0.06",
            ),
            (
                "accel_vrw_m_per_s_per_sqrt_h = 0.6",
                "accel_vrw_m_per_s_per_sqrt_h = 0.006",
            ),
            (
                "gyro_gm_sigma_deg_per_h = 100.0",
                "gyro_gm_sigma_deg_per_h = 1.0",
            ),
            ("accel_gm_sigma_mg = 2.0", "accel_gm_sigma_mg = 0.05"),
        ],
        "tight",
    );
    assert!(
        tight.iter().any(|w| w.starts_with(
            "accuracy: right after the updates of the GNSS fixes it was given, the forward solution's horizontal RMS"
        )),
        "{tight:?}"
    );
    let late = warnings(&[("time_offset_s = -0.26", "time_offset_s = 0.74")], "late");
    assert!(
        late.iter().any(|w| w
            .starts_with("time offset: the IMU time stamps lag GNSS by about 1.0 s")
            && w.contains("set imu.time_offset_s = -0.3")),
        "{late:?}"
    );
    std::fs::remove_dir_all(&d).ok();
}

/// A recording too short for the start-up (the drive's first 2000 IMU
/// samples: the 30 s static window covers them all) leaves no solution:
/// the summary says so in `warnings` and gives no RMS instead of a perfect
/// 0, and the set-up's constraints, never applied, are named.
#[test]
fn a_run_without_a_solution_scores_nothing() {
    let d = dir("short");
    let text = std::fs::read_to_string(drive("imu_1934.csv")).expect("imu");
    let short: String = text.lines().take(2000).flat_map(|l| [l, "\n"]).collect();
    let imu = d.join("imu_1934.csv");
    std::fs::write(&imu, short).expect("write");
    std::fs::copy(drive("imu_1934.csv.tag"), d.join("imu_1934.csv.tag")).expect("tag");
    let o = d.join("out");
    ok(&run_with(
        Path::new(&drive("setup.toml")),
        &imu,
        Path::new(&drive("gnss_1934_sf.pos")),
        &o,
        &["--quiet"],
    ));
    let s = summary(&o);
    assert!(s.get("rms_m").is_none() && s.get("max_m").is_none(), "{s}");
    assert!(s["consistency"]["nis_per_dof"].is_null(), "{s}");
    let w = warnings_of(&o);
    for needle in [
        "accuracy: no solution epoch could be scored",
        "zupt: on, but never applied",
        "zaru: on, but never applied",
        "nhc: on, but never applied",
    ] {
        assert!(w.iter().any(|x| x.contains(needle)), "{needle}: {w:?}");
    }
    std::fs::remove_dir_all(&d).ok();
}

/// A simulated recording run with its scenario (`--config`): the ZUPT and
/// ZARU find the paper vehicle's 30 s standing start (the detector as the
/// scenario's idling engine needs it; with the default one they never
/// fired), whether asked for by `--constraints` or by a set-up given next
/// to the scenario (whose constraints were dropped).
#[test]
fn constraints_apply_to_a_simulated_recording() {
    let d = dir("sim");
    let ds = d.to_str().expect("utf-8");
    let sim = ["simulate", "--scenario", "paper-vehicle", "--seed", "5"];
    ok(&kestrel(
        &[&sim[..], &["--duration", "60", "--out", ds]].concat(),
    ));
    let p = |f: &str| d.join(f).to_str().expect("utf-8").to_string();
    let (imu, gnss, truth, cfg) = (
        p("imu.csv"),
        p("gnss.csv"),
        p("truth.csv"),
        p("scenario.json"),
    );
    let setup = d.join("constraints.toml");
    std::fs::write(&setup, "[filter]\nconstraints = [\"zupt\", \"zaru\"]\n").expect("write");
    let setup = setup.to_str().expect("utf-8").to_string();
    for (name, extra) in [
        ("cli", vec!["--constraints", "zupt,zaru"]),
        ("setup", vec!["--setup", setup.as_str()]),
    ] {
        let o = d.join(name);
        let os = o.to_str().expect("utf-8").to_string();
        let mut args = vec![
            "run", "--imu", &imu, "--gnss", &gnss, "--truth", &truth, "--config", &cfg, "--seed",
            "5", "--out", &os, "--quiet",
        ];
        args.extend(extra);
        ok(&kestrel(&args));
        let c = &summary(&o)["constraints"];
        for k in ["zupt", "zaru"] {
            let n = c[k]["updates"].as_u64().expect("updates");
            // 10 Hz over the standing start, less the detector's first
            // window and the 1 s it must have said still.
            assert!(n > 200, "{name}: {k} {n} updates: {c}");
        }
    }
    std::fs::remove_dir_all(&d).ok();
}
