//! The `kestrel design` and `kestrel response` commands, run as a user would.

mod common;

use common::kestrel;

use std::process::{Command, Output};

use kestrel_signal::design::{BandType, Window, butter, firwin};
use serde_json::Value;

fn json_of(out: &Output) -> Value {
    assert!(
        out.status.success(),
        "failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("stdout is one JSON object")
}

#[test]
fn design_json_matches_the_library() {
    let v = json_of(&kestrel(&[
        "design", "butter", "--order", "4", "--cutoff", "10", "--fs", "100", "--json",
    ]));
    assert_eq!(v["family"], "butter");
    assert_eq!(v["fs"], 100.0);
    let want = butter(4, &[10.0], BandType::Lowpass, 100.0)
        .expect("design")
        .sos()
        .to_vec();
    let got: Vec<Vec<f64>> = serde_json::from_value(v["sos"].clone()).expect("sos rows");
    assert_eq!(got.len(), want.len());
    for (g, w) in got.iter().zip(&want) {
        assert_eq!(g.as_slice(), w.as_slice());
        assert_eq!(g[3], 1.0, "scipy layout: a0 = 1");
    }
    let v = json_of(&kestrel(&[
        "design", "fir", "--taps", "21", "--cutoff", "8", "--window", "kaiser5", "--json",
    ]));
    let taps: Vec<f64> = serde_json::from_value(v["taps"].clone()).expect("taps");
    let want = firwin(
        21,
        &[8.0],
        BandType::Lowpass,
        Window::Kaiser { beta: 5.0 },
        100.0,
    )
    .expect("fir")
    .taps()
    .to_vec();
    assert_eq!(taps, want);
    let v = json_of(&kestrel(&["design", "ma", "--len", "4", "--json"]));
    assert_eq!(v["taps"].as_array().map(|a| a.len()), Some(4));
    let v = json_of(&kestrel(&[
        "design", "cheby1", "--order", "3", "--ripple", "0.5", "--cutoff", "5,20", "--band",
        "bandpass", "--json",
    ]));
    assert_eq!(v["sos"].as_array().map(|a| a.len()), Some(3));
}

#[test]
fn response_json_has_the_documented_fields() {
    let v = json_of(&kestrel(&[
        "response",
        "butter:4:10",
        "--fs",
        "100",
        "--freqs",
        "0,10,31",
        "--json",
    ]));
    let pts = v["points"].as_array().expect("points");
    assert_eq!(pts.len(), 3);
    for key in ["f", "mag", "mag_db", "phase_rad", "group_delay_samples"] {
        assert!(pts[0].get(key).is_some(), "missing {key}");
    }
    assert!((pts[0]["mag"].as_f64().expect("mag") - 1.0).abs() < 1e-12);
    assert!((pts[1]["mag_db"].as_f64().expect("dB") + 3.0103).abs() < 1e-3);
}

#[test]
fn response_plot_is_written() {
    let dir = std::env::temp_dir().join(format!("kestrel-cli-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let path = dir.join("bode.svg");
    let out = kestrel(&[
        "response",
        "bessel:4:10",
        "--fs",
        "100",
        "--plot",
        path.to_str().expect("utf-8"),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let svg = std::fs::read_to_string(&path).expect("plot written");
    assert!(svg.starts_with("<svg") && svg.contains("group delay"));
    assert!(!dir.join("bode.svg.part").exists());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn bad_input_gives_one_line_and_status_2() {
    let cases: &[(&[&str], &str)] = &[
        (
            &["design", "butter", "--cutoff", "60", "--fs", "100"],
            "cutoff",
        ),
        (&["design", "butter", "--order", "0"], "order"),
        (
            &["design", "fir", "--taps", "16", "--band", "highpass"],
            "taps",
        ),
        (&["design", "fir", "--window", "triangle"], "window"),
        (&["design", "cheby1", "--ripple", "-1"], "ripple"),
        (
            &["design", "butter", "--band", "bandpass", "--cutoff", "10"],
            "cutoff",
        ),
        (&["design", "butter", "--cutoff", "abc"], "--cutoff"),
        (&["design", "elliptic"], "elliptic"),
        (&["response", "butter:4", "--fs", "100"], "butter"),
        (&["response", "wiener:3", "--fs", "100"], "unknown family"),
        (&["response", "butter:4:70", "--fs", "100"], "cutoff"),
        (&["response", "butter:4:10", "--fs", "-5"], "fs"),
        (
            &[
                "response",
                "butter:4:10",
                "--fs",
                "100",
                "--freqs",
                "10,NaN",
            ],
            "--freqs",
        ),
        (
            &["response", "butter:4:10", "--fs", "100", "--freqs", "60"],
            "frequency",
        ),
        (&["response", "butter:4:10"], "--fs"),
    ];
    for (args, needle) in cases {
        let out = kestrel(args);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(
            out.status.code(),
            Some(2),
            "{args:?}: status {:?}, stderr {stderr}",
            out.status
        );
        assert_eq!(
            stderr.trim_end().lines().count(),
            1,
            "{args:?}: not one line: {stderr}"
        );
        assert!(stderr.starts_with("error: "), "{args:?}: {stderr}");
        assert!(
            stderr.contains(needle),
            "{args:?}: '{stderr}' does not mention {needle}"
        );
        assert!(!stderr.contains("panicked") && !stderr.contains("RUST_BACKTRACE"));
    }
}

#[test]
fn help_shows_examples() {
    for cmd in ["design", "response"] {
        let out = kestrel(&[cmd, "--help"]);
        assert!(out.status.success());
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(
            text.contains("Examples:") && text.contains(&format!("kestrel {cmd} ")),
            "{text}"
        );
    }
}

/// Output into a pipe whose reader has gone (`kestrel response ... | head -c 1`)
/// ends the command quietly with status 0: no panic, no backtrace. Also a
/// Chebyshev ripple too small to represent is a one-line error, not a panic.
#[test]
fn closed_pipe_and_tiny_ripple_do_not_panic() {
    use std::io::Read;
    use std::process::Stdio;
    // 20,000 frequencies: far more output than a pipe buffers (64 KiB).
    let freqs: Vec<String> = (1..20_000)
        .map(|i| format!("{:.3}", 0.001 * i as f64))
        .collect();
    let freqs = freqs.join(",");
    let mut child = Command::new(env!("CARGO_BIN_EXE_kestrel"))
        .args(["response", "butter:4:10", "--fs", "100", "--freqs", &freqs])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawns");
    // Read one byte, then close the pipe while the command still writes.
    let mut out = child.stdout.take().expect("stdout");
    let mut one = [0u8; 1];
    let _ = out.read(&mut one);
    drop(out);
    let mut err = String::new();
    if let Some(mut e) = child.stderr.take() {
        let _ = e.read_to_string(&mut err);
    }
    let status = child.wait().expect("waits");
    assert!(!err.contains("panicked"), "{err}");
    assert!(status.success(), "status {status:?}, stderr {err}");
    let o = kestrel(&[
        "design", "cheby1", "--order", "4", "--ripple", "1e-18", "--cutoff", "10", "--fs", "100",
    ]);
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains("invalid ripple") && !e.contains("panicked"),
        "{e}"
    );
}

/// Sizes are checked before anything is allocated: a 300-million-tap FIR, a
/// 300-million-sample moving average, 2^64 - 1 Monte Carlo runs, a 1e9 Hz
/// GNSS receiver and a 1e9 s scenario each end in one line and status 2,
/// at once.
#[test]
fn huge_sizes_are_refused_before_allocating() {
    let dir = std::env::temp_dir().join(format!("kestrel-cli-sizes-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("dir");
    let base: serde_json::Value =
        serde_json::from_str(include_str!("../../kestrel-sim/scenarios/static.json"))
            .expect("static scenario");
    let mut fast_gnss = base.clone();
    fast_gnss["gnss"]["rate_hz"] = serde_json::json!(1e9);
    let mut long = base;
    long["motion"]["segments"] = serde_json::json!([{ "kind": "hold", "duration": 1e9 }]);
    let (g, l) = (dir.join("g.json"), dir.join("l.json"));
    std::fs::write(&g, fast_gnss.to_string()).expect("write");
    std::fs::write(&l, long.to_string()).expect("write");
    let out = dir.join("o");
    let (g, l, out) = (
        g.to_str().expect("utf-8"),
        l.to_str().expect("utf-8"),
        out.to_str().expect("utf-8"),
    );
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (vec!["response", "fir:300000000:10", "--fs", "100"], "taps"),
        (vec!["response", "ma:300000000", "--fs", "100"], "len"),
        (
            vec![
                "compare",
                "--scenario",
                "paper-uav",
                "--prefilter",
                "ma:3",
                "--runs",
                "18446744073709551615",
            ],
            "--runs",
        ),
        (
            vec!["simulate", "--scenario", g, "--out", out],
            "gnss.rate_hz",
        ),
        (
            vec!["simulate", "--scenario", l, "--out", out],
            "IMU samples",
        ),
    ];
    for (args, needle) in cases {
        let t = std::time::Instant::now();
        let o = kestrel(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.trim_end().lines().count(), 1, "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err}");
        assert!(
            t.elapsed().as_secs_f64() < 5.0,
            "{args:?} took {:?}",
            t.elapsed()
        );
    }
}
