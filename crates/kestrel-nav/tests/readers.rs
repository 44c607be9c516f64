//! Every reader with a good file and deliberately broken ones: truncated
//! line, NaN, text in a number field, time going backwards. The error names
//! the file and the line.

use std::path::{Path, PathBuf};

use kestrel_nav::NavError;
use kestrel_nav::io::{drive0708, kestrel_csv, kfgins, logger, named_csv, rtklib};

fn tmp(name: &str, content: &[u8]) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("kestrel-readers-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let p = dir.join(name);
    std::fs::write(&p, content).expect("write");
    p
}

/// Assert a parse error at `line` whose message contains `needle`.
fn assert_parse_err<T: std::fmt::Debug>(
    r: Result<T, NavError>,
    path: &Path,
    line: usize,
    needle: &str,
) {
    match r {
        Err(NavError::Parse {
            path: p,
            line: l,
            message,
        }) => {
            assert_eq!(p, path);
            assert_eq!(l, line, "wrong line for '{message}'");
            assert!(
                message.contains(needle),
                "'{message}' does not contain '{needle}'"
            );
            let shown = NavError::Parse {
                path: p,
                line: l,
                message,
            }
            .to_string();
            assert!(shown.contains(&format!(":{line}:")), "{shown}");
        }
        other => {
            panic!("expected a parse error at line {line} containing '{needle}', got {other:?}")
        }
    }
}

/// Good text, and the four breakages applied to its data line `k` (1-based
/// file line), given how to build each broken line.
struct Case {
    name: &'static str,
    good: String,
    line: usize,
    truncated: String,
    nan: String,
    text: String,
    backwards: String,
}

fn replace_line(text: &str, line: usize, new: &str) -> String {
    text.lines()
        .enumerate()
        .map(|(i, l)| {
            if i + 1 == line {
                new.to_string()
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n")
        + "\n"
}

fn run_case<T: std::fmt::Debug>(
    c: &Case,
    read: impl Fn(&Path) -> Result<T, NavError>,
    n_good: usize,
    len: impl Fn(&T) -> usize,
) {
    let p = tmp(&format!("{}-good", c.name), c.good.as_bytes());
    let ok = read(&p).unwrap_or_else(|e| panic!("{}: good file fails: {e}", c.name));
    assert_eq!(len(&ok), n_good, "{}", c.name);
    for (kind, line_text, needle) in [
        ("truncated", &c.truncated, "columns"),
        ("nan", &c.nan, "not"),
        ("text", &c.text, "is not a number"),
        ("backwards", &c.backwards, "backwards"),
    ] {
        let p = tmp(
            &format!("{}-{kind}", c.name),
            replace_line(&c.good, c.line, line_text).as_bytes(),
        );
        assert_parse_err(read(&p), &p, c.line, needle);
    }
    assert!(matches!(
        read(Path::new("/nonexistent/file")),
        Err(NavError::Io { .. })
    ));
}

#[test]
fn kestrel_imu_csv() {
    let good = format!(
        "{}\n0.00,0.1,0.2,0.3,0.0,0.0,9.8\n0.01,0.1,0.2,0.3,0.0,0.0,9.8\n0.02,0.1,0.2,0.3,0.0,0.0,9.8\n",
        kestrel_csv::IMU_HEADER
    );
    let c = Case {
        name: "imu",
        good,
        line: 3,
        truncated: "0.01,0.1,0.2".into(),
        nan: "0.01,NaN,0.2,0.3,0.0,0.0,9.8".into(),
        text: "0.01,0.1,abc,0.3,0.0,0.0,9.8".into(),
        backwards: "-0.01,0.1,0.2,0.3,0.0,0.0,9.8".into(),
    };
    run_case(&c, kestrel_csv::read_imu, 3, |v| v.len());
    let p = tmp("imu-empty", b"");
    assert_parse_err(kestrel_csv::read_imu(&p), &p, 1, "empty");
    let p = tmp(
        "imu-dup",
        replace_line(&c.good, 3, "0.00,0.1,0.2,0.3,0.0,0.0,9.8").as_bytes(),
    );
    assert_parse_err(kestrel_csv::read_imu(&p), &p, 3, "duplicated timestamp");
}

#[test]
fn kestrel_gnss_and_truth_csv_round_trip() {
    let good = format!(
        "{}\n1.0,40.0,-105.0,1600.0,0.5,0.5,1.0\n2.0,40.00001,-105.0,1600.1,0.5,0.5,1.0\n",
        "t,lat_deg,lon_deg,h,sd_e,sd_n,sd_u"
    );
    let c = Case {
        name: "gnss",
        good,
        line: 3,
        truncated: "2.0,40.0".into(),
        nan: "2.0,40.0,-105.0,inf,0.5,0.5,1.0".into(),
        text: "2.0,40.0,-105.0,x,0.5,0.5,1.0".into(),
        backwards: "0.5,40.0,-105.0,1600.0,0.5,0.5,1.0".into(),
    };
    run_case(&c, kestrel_csv::read_gnss, 2, |v| v.len());
    let p = tmp("gnss-rt", c.good.as_bytes());
    let fixes = kestrel_csv::read_gnss(&p).expect("reads");
    let p2 = tmp("gnss-rt2", kestrel_csv::format_gnss(&fixes).as_bytes());
    let again = kestrel_csv::read_gnss(&p2).expect("reads back");
    assert!((again[1].lat - fixes[1].lat).abs() < 1e-13 && again.len() == 2);
    let truth = format!(
        "{}\n0.0,40,-105,1600,1,2,3,0.5,1.5,90\n",
        kestrel_csv::TRUTH_HEADER
    );
    let p = tmp("truth", truth.as_bytes());
    let t = kestrel_csv::read_truth(&p).expect("truth reads");
    assert!((t[0].rpy[2] - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
}

const POS_LINE: &str = "2025/07/08 19:34:18.499 40.0966268 -105.1474483 1601.4740000 1 21 0.0099 0.0099 0.0100 0.0 0.0 0.0 0.0 0.0 0.0100 -0.0020 0.0090 0.05 0.05 0.05 0.0 0.0 0.0";

#[test]
fn rtklib_pos() {
    let second = POS_LINE.replace("18.499", "18.749");
    let good = format!("% header\n%  GPST latitude(deg) ...\n{POS_LINE}\n{second}\n");
    let c = Case {
        name: "pos",
        good,
        line: 4,
        truncated: "2025/07/08 19:34:18.749 40.0966268 -105.1474483".into(),
        nan: second.replace("1601.4740000", "nan"),
        text: second.replace("1601.4740000", "16O1.47"),
        backwards: POS_LINE.replace("18.499", "17.000"),
    };
    run_case(&c, rtklib::read_pos, 2, |v| v.len());
    let p = tmp("pos-good2", c.good.as_bytes());
    let e = rtklib::read_pos(&p).expect("reads");
    assert_eq!(e[0].q, 1);
    assert!((e[1].fix.t - e[0].fix.t - 0.25).abs() < 1e-9);
    let v = e[0].fix.vel.expect("velocity columns");
    assert!(
        (v[0] + 0.002).abs() < 1e-12 && (v[1] - 0.01).abs() < 1e-12,
        "ENU from vn, ve, vu: {v:?}"
    );
    let p = tmp(
        "pos-date",
        replace_line(&c.good, 3, &POS_LINE.replace("2025/07/08", "2025/13/08")).as_bytes(),
    );
    assert_parse_err(rtklib::read_pos(&p), &p, 3, "bad date/time");
}

#[test]
fn kfgins_files() {
    let good = "0.000 0 0 0 0 0 0\n0.005 1e-5 2e-5 3e-5 0.001 0.002 -0.049\n0.010 1e-5 2e-5 3e-5 0.001 0.002 -0.049\n".to_string();
    let c = Case {
        name: "kfimu",
        good,
        line: 3,
        truncated: "0.010 1e-5 2e-5".into(),
        nan: "0.010 NaN 2e-5 3e-5 0.001 0.002 -0.049".into(),
        text: "0.010 1e-5 2e-5 3e-5 0.001 0.002 g".into(),
        backwards: "0.001 1e-5 2e-5 3e-5 0.001 0.002 -0.049".into(),
    };
    run_case(&c, kfgins::read_imu, 2, |v| v.len());
    let p = tmp("kfimu-ok", c.good.as_bytes());
    let s = kfgins::read_imu(&p).expect("reads");
    // FRD (x fwd, y right, z down) -> RFU: up = -z.
    assert!((s[0].accel[2] - 9.8).abs() < 1e-9 && (s[0].accel[0] - 0.4).abs() < 1e-9);
    let good =
        "100.0 30.5 114.3 20.0 0.01 0.02 0.03\n101.0 30.5 114.3 20.0 0.01 0.02 0.03\n".to_string();
    let c = Case {
        name: "kfgnss",
        good,
        line: 2,
        truncated: "101.0 30.5".into(),
        nan: "101.0 30.5 114.3 NaN 0.01 0.02 0.03".into(),
        text: "101.0 30.5 114.3 twenty 0.01 0.02 0.03".into(),
        backwards: "99.0 30.5 114.3 20.0 0.01 0.02 0.03".into(),
    };
    run_case(&c, kfgins::read_gnss, 2, |v| v.len());
    let p = tmp("kfgnss-ok", c.good.as_bytes());
    let g = kfgins::read_gnss(&p).expect("reads");
    assert_eq!(
        g[0].sigma,
        nalgebra::Vector3::new(0.02, 0.01, 0.03),
        "NED sigmas to ENU"
    );
}

fn tag_file(start: u32, frac: f64, tags: &[(u32, u32)]) -> Vec<u8> {
    let mut b = b"TIMETAG RTKLIB demo5".to_vec();
    b.resize(60, 0);
    b.extend_from_slice(&0u32.to_le_bytes());
    b.extend_from_slice(&start.to_le_bytes());
    b.extend_from_slice(&frac.to_le_bytes());
    for (t, p) in tags {
        b.extend_from_slice(&t.to_le_bytes());
        b.extend_from_slice(&p.to_le_bytes());
    }
    b
}

#[test]
fn drive0708_csv_and_tags() {
    // Partial first line, five full rows (one a logger duplicate), partial last line.
    let rows = [
        "19,0.027,1.013,-0.671,3.082,0.198,1000",
        "0.116,0.031,0.985,-0.359,0.946,0.168,1010",
        "0.114,0.032,1.009,0.999,-3.815,0.191,1020",
        "0.114,0.032,1.009,0.999,-3.815,0.191,1029",
        "0.128,0.023,1.017,-0.526,1.640,0.031,1040",
        "0.120,0.026,0.991,-0.458,2.144,0.198,1050",
        "0.12",
    ];
    let text = rows.join("\n");
    // Byte positions (CRLF counted) at the end of rows 2 and 6, ticks in ms since start.
    let end = |k: usize| rows[..k].iter().map(|r| r.len() + 2).sum::<usize>() as u32;
    let tags = tag_file(1_752_003_261, 0.5, &[(10, end(2)), (50, end(6))]);
    let csv = tmp("drive.csv", text.as_bytes());
    let tag = tmp("drive.csv.tag", &tags);
    let d = drive0708::read(&csv, &tag, 0.0).expect("reads");
    assert_eq!(d.skipped_lines, 2);
    assert_eq!(d.duplicates_dropped, 1);
    assert_eq!(d.samples.len(), 4);
    assert!(
        (d.samples[0].t - (1_752_003_261.5 + 0.010)).abs() < 1e-9,
        "t0 = {}",
        d.samples[0].t
    );
    // Sensor x backward, y right, z up -> body right-forward-up.
    let a = d.samples[0].accel / kestrel_nav::imu::units::G0;
    assert!(
        (a[0] - 0.031).abs() < 1e-12
            && (a[1] + 0.116).abs() < 1e-12
            && (a[2] - 0.985).abs() < 1e-12
    );
    let lines = |k: usize, s: &str| {
        let mut r: Vec<String> = rows.iter().map(|x| x.to_string()).collect();
        r[k - 1] = s.to_string();
        r.join("\n")
    };
    for (k, bad, needle) in [
        (3, "0.114,0.032", "columns"),
        (3, "0.114,NaN,1.009,0.999,-3.815,0.191,1020", "not finite"),
        (3, "0.114,0.032,1.009,0.999,x,0.191,1020", "is not a number"),
        (3, "0.114,0.032,1.009,0.999,-3.815,0.191,1005", "backwards"),
    ] {
        let csv = tmp("drive-bad.csv", lines(k, bad).as_bytes());
        assert_parse_err(drive0708::read(&csv, &tag, 0.0), &csv, k, needle);
    }
    // The logger reader itself: the file's values, sensor axes, g and deg/s,
    // instantaneous (no averaging), no time offset.
    let raw = logger::read(&csv, &tag).expect("reads");
    assert_eq!(raw.samples.len(), 4);
    assert_eq!(
        raw.samples[1].accel,
        nalgebra::Vector3::new(0.114, 0.032, 1.009)
    );
    assert_eq!(
        raw.samples[1].gyro,
        nalgebra::Vector3::new(0.999, -3.815, 0.191)
    );
    assert_eq!(raw.samples[0].t, d.samples[0].t);
    assert_eq!(logger::tag_path(&csv), tag);
    let bad_tag = tmp("bad.tag", b"NOT A TAG FILE");
    assert_parse_err(
        drive0708::read(&csv, &bad_tag, 0.0),
        &bad_tag,
        1,
        "time-tag",
    );
}

#[test]
fn named_csv_errors_name_line_and_column() {
    let cols = named_csv::NamedColumns {
        t: "t".into(),
        gyro: ["gx".into(), "gy".into(), "gz".into()],
        accel: ["ax".into(), "ay".into(), "az".into()],
    };
    let good = "t;gx;gy;gz;ax;ay;az\n0;0;0;0;0;0;1\n1;0;0;0;0;0;1\n";
    let p = tmp("n.csv", good.as_bytes());
    assert_eq!(
        named_csv::read(&p, &cols, 1.0)
            .expect("reads")
            .samples
            .len(),
        2
    );
    for (bad, line, needle) in [
        ("t;gx;gy;gz;ax;ay;az\n0;0;0;0;0;0;1\n1;0;0\n", 3, "columns"),
        (
            "t;gx;gy;gz;ax;ay;az\n0;0;0;0;0;0;1\n1;0;x;0;0;0;1\n",
            3,
            "(gy)",
        ),
        (
            "t;gx;gy;gz;ax;ay;az\n0;0;0;0;0;0;1\n1;0;NaN;0;0;0;1\n",
            3,
            "not finite",
        ),
        (
            "t;gx;gy;gz;ax;ay;az\n1;0;0;0;0;0;1\n0;0;0;0;0;0;1\n",
            3,
            "backwards",
        ),
        ("t;gx;gz;ax;ay;az\n1;0;0;0;0;1\n", 1, "'gy'"),
    ] {
        let p = tmp("n-bad.csv", bad.as_bytes());
        assert_parse_err(named_csv::read(&p, &cols, 1.0), &p, line, needle);
    }
}

/// The solution writer's fast fixed-point formatter writes exactly what the
/// standard formatter writes: ties, negative values rounding to zero, signed
/// zero, huge and non-finite values, and 200,000 random values over 30 decades
/// at every precision the writer uses.
#[test]
fn fixed_point_formatter_matches_std() {
    use rand::{RngExt, SeedableRng};
    let check = |x: f64, d: u32| {
        let mut s = String::new();
        kestrel_csv::push_fixed(&mut s, x, d);
        let want = format!("{x:.prec$}", prec = d as usize);
        assert_eq!(s, want, "x = {x:e}, decimals {d}");
    };
    for x in [
        0.0,
        -0.0,
        0.5,
        1.5,
        2.5,
        0.125,
        -0.125,
        0.375,
        1e-9,
        -1e-9,
        -0.00001,
        123.456,
        9.99995,
        -9.99995,
        1e14,
        1e15,
        1e16,
        1e300,
        -1e300,
        f64::NAN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::MIN_POSITIVE,
        5e-324,
    ] {
        for d in [0, 1, 2, 3, 4, 5, 6, 10, 15, 16] {
            check(x, d);
        }
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    for _ in 0..200_000 {
        let mag = 10f64.powf(rng.random_range(-12.0..18.0));
        let x = if rng.random_bool(0.5) { mag } else { -mag };
        let d = [3, 4, 5, 6, 10][rng.random_range(0..5)];
        check(x, d);
        // Values on a decimal grid: exact ties at d + 1 digits are common.
        let grid = (x * 1e4).round() / 1e4 + 5e-5;
        check(grid, 4);
    }
}

/// The bundled drive_0708 IMU file and its tags.
fn bundled_drive() -> (String, Vec<u8>) {
    let d = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/drive_0708");
    (
        std::fs::read_to_string(d.join("imu_1934.csv")).expect("bundled csv"),
        std::fs::read(d.join("imu_1934.csv.tag")).expect("bundled tags"),
    )
}

/// `text` with field `col` of lines `from..to` (0-based) set to its value at
/// line `from`: a channel frozen, every tick kept.
fn freeze(text: &str, col: usize, from: usize, to: usize) -> String {
    let mut v = String::new();
    text.split_inclusive('\n')
        .enumerate()
        .map(|(i, l)| {
            if !(from..to).contains(&i) {
                return l.to_string();
            }
            let body = l.trim_end_matches('\n');
            let mut f: Vec<&str> = body.split(',').collect();
            if i == from {
                v = f[col].to_string();
            }
            f[col] = &v;
            format!("{}\n", f.join(","))
        })
        .collect()
}

/// The tag file the logger would have written for `edited` (the same lines
/// as `orig`, other lengths): every tag stays on its line, at its offset into
/// it (the positions count CRLF line ends).
fn retag(orig: &str, edited: &str, tags: &[u8]) -> Vec<u8> {
    let starts = |t: &str| -> Vec<(u64, u64)> {
        let mut at = 0;
        t.split_inclusive('\n')
            .map(|l| {
                let len = l.len() as u64 + u64::from(!l.ends_with("\r\n") && l.ends_with('\n'));
                at += len;
                (at - len, len)
            })
            .collect()
    };
    let (a, b) = (starts(orig), starts(edited));
    assert_eq!(a.len(), b.len(), "an edit that keeps the lines");
    let mut out = tags[..76].to_vec();
    for c in tags[76..].chunks_exact(8) {
        let pos = u64::from(u32::from_le_bytes([c[4], c[5], c[6], c[7]]));
        let k = a.partition_point(|&(s, _)| s <= pos).saturating_sub(1);
        let new = b[k].0 + (pos - a[k].0).min(b[k].1);
        out.extend_from_slice(&c[..4]);
        out.extend_from_slice(&u32::try_from(new).expect("fits").to_le_bytes());
    }
    out
}

/// A gyro_z frozen for 60 s (6000 rows from about 200 s in; ticks kept) is
/// read, every row of it: a frozen channel is not a logger duplicate, and
/// the navigator's fault detector names it (tests/corpus.rs). Written as a
/// logger would write it (tags at the edited file's byte positions) it reads
/// to the bundled file's times exactly; written into the bundled file under
/// the bundled tags, whose byte positions it moves, it is refused with an
/// error that says so, not that the ticks and the tags disagree.
#[test]
fn drive0708_frozen_channel_is_read_not_dropped() {
    let (text, tags) = bundled_drive();
    let clean = logger::parse(
        Path::new("imu_1934.csv"),
        &text,
        &logger::parse_tags(Path::new("imu_1934.csv.tag"), &tags).expect("tags"),
    )
    .expect("bundled file reads");
    assert_eq!(clean.duplicates_dropped, 1138);
    let frozen = freeze(&text, 5, 20_000, 26_000);
    let tag = tmp("frozen.csv.tag", &retag(&text, &frozen, &tags));
    let csv = tmp("frozen.csv", frozen.as_bytes());
    let r = logger::read(&csv, &tag).expect("a frozen channel reads");
    assert_eq!(r.samples.len(), clean.samples.len());
    assert_eq!(r.duplicates_dropped, clean.duplicates_dropped);
    assert_eq!((r.fit, r.tags_used), (clean.fit, clean.tags_used));
    let stuck = r
        .samples
        .iter()
        .zip(&clean.samples)
        .filter(|(a, b)| a.gyro[2] != b.gyro[2])
        .count();
    assert!(stuck > 5000, "{stuck} samples changed");
    assert!(
        r.samples
            .iter()
            .zip(&clean.samples)
            .all(|(a, b)| a.t == b.t && a.accel == b.accel && a.gyro.xy() == b.gyro.xy())
    );
    let bundled_tag = tmp("frozen-bundled.csv.tag", &tags);
    match logger::read(&csv, &bundled_tag) {
        Err(NavError::Data(m)) => {
            assert!(m.contains("edited after logging"), "{m}");
            assert!(!m.contains("the ticks and the tags disagree"), "{m}");
        }
        other => panic!(
            "expected the fit to be refused, got {:?}",
            other.map(|r| r.fit)
        ),
    }
}

/// Logger duplicates are dropped whether the repeated record comes under a
/// new tick (as all 1,138 in the bundled recording do) or under its own.
#[test]
fn drive0708_logger_duplicates_are_dropped() {
    let rows = [
        "19,0.027,1.013,-0.671,3.082,0.198,1000",
        "0.116,0.031,0.985,-0.359,0.946,0.168,1010",
        "0.114,0.032,1.009,0.999,-3.815,0.191,1020",
        "0.114,0.032,1.009,0.999,-3.815,0.191,1020",
        "0.114,0.032,1.009,0.999,-3.815,0.191,1029",
        "0.128,0.023,1.017,-0.526,1.640,0.031,1040",
        "0.120,0.026,0.991,-0.458,2.144,0.198,1050",
        "0.12",
    ];
    let text = rows.join("\n");
    let end = |k: usize| rows[..k].iter().map(|r| r.len() + 2).sum::<usize>() as u32;
    let tags = tag_file(1_752_003_261, 0.5, &[(10, end(2)), (50, end(7))]);
    let csv = tmp("dups.csv", text.as_bytes());
    let tag = tmp("dups.csv.tag", &tags);
    let r = logger::read(&csv, &tag).expect("reads");
    assert_eq!((r.duplicates_dropped, r.samples.len()), (2, 4));
    // A row that repeats only five of the six measurements (one channel
    // frozen) is a sample, and so is the next, which repeats an earlier row
    // but not its predecessor.
    let mut five = rows;
    five[3] = "0.114,0.032,1.009,0.999,-3.815,0.192,1025";
    let csv = tmp("dups-five.csv", five.join("\n").as_bytes());
    let r = logger::read(&csv, &tag).expect("reads");
    assert_eq!((r.duplicates_dropped, r.samples.len()), (0, 6));
}
