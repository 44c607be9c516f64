//! `kestrel setup --template`, `kestrel setup --check` and
//! `kestrel run --setup`, run as a user would.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use kestrel_nav::io::drive0708;
use kestrel_nav::setup::SensorSetup;

fn kestrel(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_kestrel"))
        .args(args)
        .output()
        .expect("the kestrel binary runs")
}

fn ok(out: &Output) -> String {
    assert!(
        out.status.success(),
        "failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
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
    // A command-line option overrides the file.
    let c = d.join("c");
    run(&["--setup", &setup, "--prefilter", "butter:2:10"], &c);
    assert_eq!(summary(&c)["prefilter"], "butter:2:10");
    assert_ne!(sol(&c), sol(&a));
    std::fs::remove_dir_all(&d).ok();
}
