//! Fuzz-style robustness test of every text parser (issue 16 item 6): the
//! readers of `kestrel::nav::io` (logger / drive_0708 IMU with its time
//! tags, RTKLIB `.pos`, kestrel CSV IMU / GNSS / truth, KF-GINS IMU / GNSS,
//! named-column CSV), the set-up TOML, the prefilter spec, the axes
//! spellings and the scenario JSON, each fed thousands of inputs mutated
//! from good ones (the bundled recordings and small inline examples): byte
//! flips, truncations, deleted / duplicated / swapped lines and columns,
//! huge and non-finite numbers, empty input, very long lines, CRLF.
//!
//! Every case must return `Ok` or an error whose `Display` is one non-empty
//! line; a panic is caught per case and reported with its target, seed,
//! case number and a shortened input. Deterministic (ChaCha8, fixed seeds).

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::{Path, PathBuf};
use std::time::Instant;

use kestrel::nav::io::{drive0708, kestrel_csv, kfgins, logger, named_csv, rtklib};
use kestrel::nav::setup::{self, SensorSetup};
use kestrel::signal::{PrefilterSpec, SignalFilter};
use kestrel::sim::scenario::Scenario;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A target's verdict on one input: `Ok` or the error's `Display`.
type Verdict = Result<(), String>;

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).to_path_buf()
}

fn read(rel: &str) -> String {
    std::fs::read_to_string(root().join(rel)).unwrap_or_else(|e| panic!("{rel}: {e}"))
}

fn first_lines(text: &str, n: usize) -> String {
    text.lines().take(n).map(|l| format!("{l}\n")).collect()
}

/// Awkward replacements for a number.
const NASTY: [&str; 22] = [
    "1e308",
    "-1e308",
    "1e400",
    "-1e400",
    "NaN",
    "nan",
    "inf",
    "-inf",
    "infinity",
    "-0",
    "0",
    "5e-324",
    "1e-320",
    "18446744073709551616",
    "4294967296",
    "-1",
    "",
    "+",
    ".",
    "1e",
    "0x10",
    "99999999999999999999999999999",
];

/// Shorten an input for a report.
fn shown(s: &[u8]) -> String {
    let t = String::from_utf8_lossy(s);
    let t: String = t.chars().take(160).collect();
    format!("{t:?} ({} bytes)", s.len())
}

fn split_lines(s: &[u8]) -> Vec<Vec<u8>> {
    s.split(|&b| b == b'\n').map(<[u8]>::to_vec).collect()
}

fn join_lines(lines: &[Vec<u8>]) -> Vec<u8> {
    lines.join(&b'\n')
}

/// The separator of a line: `,`, `;`, tab, or a space.
fn separator(line: &[u8]) -> u8 {
    [b',', b';', b'\t', b':']
        .into_iter()
        .find(|c| line.contains(c))
        .unwrap_or(b' ')
}

/// Apply one random mutation to `s`.
fn mutate_once(rng: &mut ChaCha8Rng, s: &mut Vec<u8>) {
    let kind = rng.random_range(0..14u32);
    let n = s.len();
    match kind {
        // Byte flips.
        0 | 1 => {
            if n > 0 {
                for _ in 0..rng.random_range(1..4usize) {
                    let i = rng.random_range(0..n);
                    if kind == 0 {
                        s[i] ^= 1 << rng.random_range(0..8u32);
                    } else {
                        const BYTES: &[u8] = b"0123456789,.-+eE \t\r\n:;#%/\"x";
                        s[i] = BYTES[rng.random_range(0..BYTES.len())];
                    }
                }
            }
        }
        // Truncation.
        2 => {
            let k = rng.random_range(0..=n);
            s.truncate(k);
        }
        // Line edits: delete, duplicate, swap.
        3..=5 => {
            let mut lines = split_lines(s);
            let m = lines.len();
            let a = rng.random_range(0..m);
            let b = rng.random_range(0..m);
            match kind {
                3 => {
                    lines.remove(a);
                }
                4 => {
                    let l = lines[a].clone();
                    lines.insert(a, l);
                }
                _ => lines.swap(a, b),
            }
            *s = join_lines(&lines);
        }
        // Column edits in one line: delete, duplicate, swap; or in every line.
        6..=8 => {
            let mut lines = split_lines(s);
            let m = lines.len();
            let all = rng.random_bool(0.3);
            let target = rng.random_range(0..m);
            let sep = separator(&lines[target]);
            let (ca, cb) = (rng.random_range(0..8usize), rng.random_range(0..8usize));
            for (i, l) in lines.iter_mut().enumerate() {
                if !(all || i == target) {
                    continue;
                }
                let mut f: Vec<Vec<u8>> = l.split(|&b| b == sep).map(<[u8]>::to_vec).collect();
                let k = f.len();
                let (a, b) = (ca % k, cb % k);
                match kind {
                    6 => {
                        f.remove(a);
                    }
                    7 => {
                        let c = f[a].clone();
                        f.insert(a, c);
                    }
                    _ => f.swap(a, b),
                }
                *l = f.join(&sep);
            }
            *s = join_lines(&lines);
        }
        // A number replaced by a nasty value.
        9 | 10 => {
            let starts: Vec<usize> = (0..n)
                .filter(|&i| s[i].is_ascii_digit() && (i == 0 || !s[i - 1].is_ascii_digit()))
                .collect();
            if !starts.is_empty() {
                let i = starts[rng.random_range(0..starts.len())];
                let mut j = i;
                while j < n && (s[j].is_ascii_digit() || b".eE+-".contains(&s[j])) {
                    j += 1;
                }
                let v = NASTY[rng.random_range(0..NASTY.len())];
                s.splice(i..j, v.bytes());
            }
        }
        // A very long line.
        11 => {
            let at = rng.random_range(0..=n);
            let unit: &[u8] = [&b"1"[..], b"1,", b"9e9 ", b"x"][rng.random_range(0..4usize)];
            let long: Vec<u8> = std::iter::repeat_n(unit, 20_000)
                .flatten()
                .copied()
                .collect();
            s.splice(at..at, long.into_iter().chain([b'\n']));
        }
        // CRLF or a lone CR, a BOM.
        12 => {
            if rng.random_bool(0.5) {
                let mut out = Vec::with_capacity(n + n / 20);
                for &b in s.iter() {
                    if b == b'\n' {
                        out.push(b'\r');
                    }
                    out.push(b);
                }
                *s = out;
            } else {
                let at = rng.random_range(0..=n);
                s.insert(at, b'\r');
            }
        }
        _ => {
            let bom = "\u{feff}".as_bytes();
            s.splice(0..0, bom.iter().copied());
        }
    }
}

/// A mutated copy of `good`: empty now and then, else one to three mutations.
fn mutate(rng: &mut ChaCha8Rng, good: &[u8]) -> Vec<u8> {
    if rng.random_range(0..100u32) == 0 {
        return Vec::new();
    }
    let mut s = good.to_vec();
    for _ in 0..rng.random_range(1..=3u32) {
        mutate_once(rng, &mut s);
    }
    s
}

/// What one run found.
#[derive(Default)]
struct Tally {
    cases: usize,
    ok: usize,
    failures: Vec<String>,
}

/// Check a verdict: an error must display as one non-empty line.
fn judge(v: Verdict) -> Result<bool, String> {
    match v {
        Ok(()) => Ok(true),
        Err(m) if m.trim().is_empty() => Err("empty error message".into()),
        Err(m) if m.contains(['\n', '\r']) => Err(format!("multi-line error message: {m:?}")),
        Err(_) => Ok(false),
    }
}

/// Multiplier of every target's case count: 6 by default (about 250,000
/// cases, a few seconds), `KESTREL_FUZZ_SCALE` to run longer.
fn scale() -> usize {
    std::env::var("KESTREL_FUZZ_SCALE")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(6)
}

/// Run `cases` (times [`scale`]) mutations of each good input through
/// `target`, catching panics per case.
fn fuzz(
    tally: &mut Tally,
    name: &str,
    seed: u64,
    goods: &[Vec<u8>],
    cases: usize,
    target: &dyn Fn(&[u8]) -> Verdict,
) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    for (g, good) in goods.iter().enumerate() {
        // The good input itself first: it must read.
        let first = catch_unwind(AssertUnwindSafe(|| target(good)));
        match first {
            Ok(Ok(())) => {}
            Ok(Err(e)) => tally
                .failures
                .push(format!("{name}: good input {g} fails: {e}")),
            Err(_) => tally
                .failures
                .push(format!("{name}: good input {g} panics")),
        }
        for case in 0..cases * scale() {
            let input = mutate(&mut rng, good);
            tally.cases += 1;
            let r = catch_unwind(AssertUnwindSafe(|| target(&input)));
            let problem = match r {
                Ok(v) => match judge(v) {
                    Ok(ok) => {
                        tally.ok += usize::from(ok);
                        None
                    }
                    Err(p) => Some(p),
                },
                Err(payload) => Some(format!(
                    "panic: {}",
                    payload
                        .downcast_ref::<String>()
                        .cloned()
                        .or_else(|| payload.downcast_ref::<&str>().map(|s| s.to_string()))
                        .unwrap_or_default()
                )),
            };
            if let Some(p) = problem {
                tally.failures.push(format!(
                    "{name} (seed {seed}, good input {g}, case {case}): {p}; input {}",
                    shown(&input)
                ));
            }
        }
    }
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn msg(e: impl std::fmt::Display) -> String {
    e.to_string()
}

fn report(what: &str, t: Tally, start: Instant) {
    eprintln!(
        "fuzz_inputs {what}: {} cases ({} accepted) in {:.1} s",
        t.cases,
        t.ok,
        start.elapsed().as_secs_f64()
    );
    let mut per_target: Vec<(String, usize)> = Vec::new();
    for f in &t.failures {
        let name = f.split(" (").next().unwrap_or_default().to_string();
        match per_target.iter_mut().find(|(n, _)| *n == name) {
            Some((_, k)) => *k += 1,
            None => per_target.push((name, 1)),
        }
    }
    assert!(
        t.failures.is_empty(),
        "{} failing cases ({per_target:?}):\n{}",
        t.failures.len(),
        t.failures
            .iter()
            .take(20)
            .cloned()
            .collect::<Vec<_>>()
            .join("\n")
    );
}

/// Logger csv + time tags (the drive_0708 reader and the raw logger reader).
#[test]
fn fuzz_logger_imu_and_tags() {
    let start = Instant::now();
    let mut t = Tally::default();
    let csv = read("data/drive_0708/imu_1934.csv");
    let tag_path = root().join("data/drive_0708/imu_1934.csv.tag");
    let tag_bytes = std::fs::read(&tag_path).expect("tag file");
    let tags = logger::parse_tags(&tag_path, &tag_bytes).expect("tags parse");
    let walk = read("data/walk_0827/imu_1730.csv");
    let walk_tag_path = root().join("data/walk_0827/imu_1730.csv.tag");
    let walk_tags = logger::parse_tags(
        &walk_tag_path,
        &std::fs::read(&walk_tag_path).expect("walk tags"),
    )
    .expect("walk tags parse");
    let p = Path::new("imu.csv");
    let goods = [
        first_lines(&csv, 400).into_bytes(),
        csv.lines()
            .take(300)
            .map(|l| format!("{l}\r\n"))
            .collect::<String>()
            .into_bytes(),
    ];
    fuzz(&mut t, "drive0708::parse", 1, &goods[..1], 2500, &|b| {
        drive0708::parse(p, &text(b), &tags, -0.26)
            .map(|_| ())
            .map_err(msg)
    });
    fuzz(&mut t, "logger::parse", 2, &goods, 1000, &|b| {
        logger::parse(p, &text(b), &tags).map(|_| ()).map_err(msg)
    });
    let walk_good = [first_lines(&walk, 300).into_bytes()];
    fuzz(&mut t, "logger::parse walk", 3, &walk_good, 1000, &|b| {
        logger::parse(p, &text(b), &walk_tags)
            .map(|_| ())
            .map_err(msg)
    });
    // The tag file's bytes: the header and the first tags.
    let short_tags = tag_bytes[..76 + 8 * 400].to_vec();
    let csv400 = first_lines(&csv, 400);
    fuzz(&mut t, "logger::parse_tags", 4, &[short_tags], 2000, &|b| {
        let tags = logger::parse_tags(&tag_path, b).map_err(msg)?;
        logger::parse(p, &csv400, &tags).map(|_| ()).map_err(msg)
    });
    report("logger", t, start);
}

/// The GNSS readers: RTKLIB `.pos`, kestrel CSV, KF-GINS.
#[test]
fn fuzz_gnss_readers() {
    let start = Instant::now();
    let mut t = Tally::default();
    let p = Path::new("gnss");
    let drive = read("data/drive_0708/gnss_1934_sf.pos");
    let walk = read("data/walk_0827/gnss_1730_sf.pos");
    let pos_goods = [
        first_lines(&drive, 80).into_bytes(),
        first_lines(&walk, 80).into_bytes(),
    ];
    fuzz(&mut t, "rtklib::parse_pos", 10, &pos_goods, 2000, &|b| {
        rtklib::parse_pos(p, &text(b)).map(|_| ()).map_err(msg)
    });
    // Kestrel and KF-GINS GNSS files written from the drive's epochs.
    let fixes: Vec<_> = rtklib::parse_pos(p, &first_lines(&drive, 60))
        .expect("drive .pos reads")
        .into_iter()
        .map(|e| e.fix)
        .collect();
    let k13 = kestrel_csv::format_gnss(&fixes);
    let k7: String = k13
        .lines()
        .map(|l| l.split(',').take(7).collect::<Vec<_>>().join(",") + "\n")
        .collect();
    fuzz(
        &mut t,
        "kestrel_csv::parse_gnss",
        11,
        &[k13.into_bytes(), k7.into_bytes()],
        1500,
        &|b| {
            kestrel_csv::parse_gnss(p, &text(b))
                .map(|_| ())
                .map_err(msg)
        },
    );
    let kf: String = fixes
        .iter()
        .map(|f| {
            let v = f.vel.unwrap_or_default();
            format!(
                "{:.3} {:.9} {:.9} {:.4} {:.4} {:.4} {:.4} {:.4} {:.4} {:.4} 0.05 0.05 0.05\n",
                f.t,
                f.lat.to_degrees(),
                f.lon.to_degrees(),
                f.h,
                f.sigma[1],
                f.sigma[0],
                f.sigma[2],
                v[1],
                v[0],
                -v[2]
            )
        })
        .collect();
    let kf7 = "# t lat lon h sd_n sd_e sd_d\n100.0 30.5 114.3 20.0 0.01 0.02 0.03\n101.0,30.5,114.3,20.0,0.01,0.02,0.03\n";
    fuzz(
        &mut t,
        "kfgins::parse_gnss",
        12,
        &[kf.into_bytes(), kf7.as_bytes().to_vec()],
        1500,
        &|b| kfgins::parse_gnss(p, &text(b)).map(|_| ()).map_err(msg),
    );
    let truth = format!(
        "{}\n0.0,40,-105,1600,1,2,3,0.5,1.5,90\n0.1,40.000001,-105,1600.1,1,2,3,0.5,1.5,90.1\n",
        kestrel_csv::TRUTH_HEADER
    );
    fuzz(
        &mut t,
        "kestrel_csv::parse_truth",
        13,
        &[truth.into_bytes()],
        1000,
        &|b| {
            kestrel_csv::parse_truth(p, &text(b))
                .map(|_| ())
                .map_err(msg)
        },
    );
    report("gnss", t, start);
}

/// The IMU readers of text: kestrel CSV, KF-GINS, named columns.
#[test]
fn fuzz_imu_text_readers() {
    let start = Instant::now();
    let mut t = Tally::default();
    let p = Path::new("imu");
    // Kestrel IMU CSV written from the drive's first samples.
    let tags_path = root().join("data/drive_0708/imu_1934.csv.tag");
    let tags = logger::parse_tags(&tags_path, &std::fs::read(&tags_path).expect("tags"))
        .expect("tags parse");
    let drive = drive0708::parse(
        p,
        &first_lines(&read("data/drive_0708/imu_1934.csv"), 120),
        &tags,
        -0.26,
    )
    .expect("drive head reads");
    let k = kestrel_csv::format_imu(&drive.samples);
    let small = format!(
        "{}\n0.00,0.1,0.2,0.3,0.0,0.0,9.8\n0.01,0.1,0.2,0.3,0.0,0.0,9.8\n",
        kestrel_csv::IMU_HEADER
    );
    fuzz(
        &mut t,
        "kestrel_csv::parse_imu",
        20,
        &[k.clone().into_bytes(), small.into_bytes()],
        1500,
        &|b| kestrel_csv::parse_imu(p, &text(b)).map(|_| ()).map_err(msg),
    );
    let kf: String = drive
        .samples
        .iter()
        .map(|s| {
            let dt = 0.01;
            format!(
                "{:.6} {:.9e} {:.9e} {:.9e} {:.9e} {:.9e} {:.9e}\n",
                s.t,
                s.gyro[1] * dt,
                s.gyro[0] * dt,
                -s.gyro[2] * dt,
                s.accel[1] * dt,
                s.accel[0] * dt,
                -s.accel[2] * dt
            )
        })
        .collect();
    fuzz(
        &mut t,
        "kfgins::parse_imu",
        21,
        &[kf.into_bytes()],
        1500,
        &|b| kfgins::parse_imu(p, &text(b)).map(|_| ()).map_err(msg),
    );
    let cols = named_csv::NamedColumns {
        t: "time".into(),
        gyro: ["gx".into(), "gy".into(), "gz".into()],
        accel: ["ax".into(), "ay".into(), "az".into()],
    };
    let named_goods = [
        "# a comment\ntime;ax;ay;az;gx;gy;gz;temp\n0;0;0;1;0.1;0.2;0.3;20\n10;0;0;1;0.1;0.2;0.3;20\n20;0;0;1;0.1;0.2;0.3;20\n"
            .as_bytes()
            .to_vec(),
        "\"time\"\t\"gx\"\t\"gy\"\t\"gz\"\t\"ax\"\t\"ay\"\t\"az\"\n0\t1\t2\t3\t4\t5\t6\n1\t1\t2\t3\t4\t5\t6\n"
            .as_bytes()
            .to_vec(),
        "time gx gy gz ax ay az\n0 1 2 3 4 5 6\n1 1 2 3 4 5 6\n"
            .as_bytes()
            .to_vec(),
    ];
    fuzz(&mut t, "named_csv::parse", 22, &named_goods, 1000, &|b| {
        named_csv::parse(p, &text(b), &cols, 1e-3)
            .map(|_| ())
            .map_err(msg)
    });
    report("imu text", t, start);
}

/// The set-up TOML (parse, then its derived configuration and axes), the
/// prefilter spec (parse, then build and filter), the axes spellings and
/// the scenario JSON.
#[test]
fn fuzz_setup_spec_axes_scenario() {
    let start = Instant::now();
    let mut t = Tally::default();
    let setups = [
        read("data/drive_0708/setup.toml").into_bytes(),
        read("data/walk_0827/setup.toml").into_bytes(),
        SensorSetup::template().as_bytes().to_vec(),
    ];
    let raw = [
        kestrel::nav::io::SensorSample {
            t: 0.0,
            gyro: nalgebra::Vector3::new(0.1, 0.2, 0.3),
            accel: nalgebra::Vector3::new(0.0, 0.0, 1.0),
        },
        kestrel::nav::io::SensorSample {
            t: 0.01,
            gyro: nalgebra::Vector3::new(0.1, 0.2, 0.3),
            accel: nalgebra::Vector3::new(0.0, 0.0, 1.0),
        },
    ];
    fuzz(&mut t, "SensorSetup::from_toml", 30, &setups, 1000, &|b| {
        let s = SensorSetup::from_toml(&text(b), "setup.toml").map_err(msg)?;
        s.integrator_config().map_err(msg)?;
        s.describe_axes().map_err(msg)?;
        s.convert_imu(&raw, true).map(|_| ()).map_err(msg)
    });
    let specs: Vec<Vec<u8>> = [
        "none",
        "ma:8",
        "ema:5",
        "fir:31:10",
        "fir:31:10:hann",
        "butter:4:10",
        "cheby1:4:0.5:10",
        "bessel:4:10",
    ]
    .iter()
    .map(|s| s.as_bytes().to_vec())
    .collect();
    fuzz(&mut t, "PrefilterSpec::parse", 31, &specs, 600, &|b| {
        let spec = PrefilterSpec::parse(&text(b)).map_err(msg)?;
        let again = PrefilterSpec::parse(&spec.to_string()).map_err(msg)?;
        assert_eq!(
            spec.to_string(),
            again.to_string(),
            "Display does not round-trip"
        );
        let mut f = spec.build::<f64>(100.0).map_err(msg)?;
        for k in 0..16 {
            f.process(f64::from(k));
        }
        Ok(())
    });
    let axes: Vec<Vec<u8>> = ["FRD", "x=back,y=right,z=up", "RFU", "x=f,y=l,z=u"]
        .iter()
        .map(|s| s.as_bytes().to_vec())
        .collect();
    fuzz(&mut t, "setup::parse_axes", 32, &axes, 500, &|b| {
        setup::parse_axes(&text(b)).map(|_| ())
    });
    fuzz(&mut t, "sim ImuAxes::parse", 33, &axes, 500, &|b| {
        kestrel::sim::axes::ImuAxes::parse(&text(b))
            .map(|_| ())
            .map_err(msg)
    });
    let scenarios: Vec<Vec<u8>> = kestrel::sim::scenario::BUILT_IN
        .iter()
        .map(|n| read(&format!("crates/kestrel-sim/scenarios/{n}.json")).into_bytes())
        .collect();
    fuzz(&mut t, "Scenario::from_json", 34, &scenarios, 500, &|b| {
        Scenario::from_json(&text(b)).map(|_| ()).map_err(msg)
    });
    report("setup/spec/axes/scenario", t, start);
}
