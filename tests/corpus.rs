//! The broken-input corpus (issue 16 item 8): broken or faulty inputs run
//! through the `kestrel` command as a user would. Each case asserts one of:
//! - *refused*: exit status 2, exactly one `error:` line on stderr (the
//!   last), naming the fault, and no panic;
//! - *warned*: exit status 0, the fault named in summary.json's
//!   `"warnings"`, and, where the truth applies, the solution still sane: its
//!   maximum horizontal error under 3x that of the same run on clean data;
//! - *same*: exit status 0 and the solution identical to the clean run's
//!   (inputs that differ only in form: CRLF, reordered columns);
//! - *strict*: `--strict` with a warning exits with status 3.
//!
//! The base data are the simulated paper vehicle (seed 1, 200 s; GNSS every
//! 3 s with 2 m noise), made by `kestrel simulate` at the start, run with the
//! scenario's filter set-up (`--config`), and the bundled drive_0708 for its
//! reader. The `kestrel` binary is the one `cargo test --workspace` builds
//! next to this test (target/<profile>/kestrel).

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicUsize, Ordering};

/// The `kestrel` binary built beside this test.
fn bin() -> PathBuf {
    let exe = std::env::current_exe().expect("test executable path");
    let dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("target/<profile>/deps/<test>");
    let b = dir.join(format!("kestrel{}", std::env::consts::EXE_SUFFIX));
    assert!(
        b.exists(),
        "{} not found: run this test through `cargo test --workspace` (which builds the kestrel binary), or `cargo build -p kestrel-cli` first",
        b.display()
    );
    b
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Exit code and stderr of `kestrel args`.
fn kestrel(args: &[String]) -> (i32, String) {
    let out = Command::new(bin())
        .args(args)
        .output()
        .expect("the kestrel binary runs");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A scratch directory under the target dir, fresh.
fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("kestrel-corpus-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("scratch dir");
    d
}

/// The files a run reads.
#[derive(Clone)]
struct Files {
    imu: PathBuf,
    gnss: PathBuf,
    truth: Option<PathBuf>,
    config: Option<PathBuf>,
    setup: Option<PathBuf>,
    format: Option<&'static str>,
}

impl Files {
    fn args(&self, out: &Path, extra: &[&str]) -> Vec<String> {
        let mut a = vec![
            "run".to_string(),
            "--imu".into(),
            self.imu.display().to_string(),
            "--gnss".into(),
            self.gnss.display().to_string(),
            "--out".into(),
            out.display().to_string(),
            "--quiet".into(),
        ];
        let opt = |a: &mut Vec<String>, k: &str, v: &Option<PathBuf>| {
            if let Some(p) = v {
                a.push(k.into());
                a.push(p.display().to_string());
            }
        };
        opt(&mut a, "--truth", &self.truth);
        opt(&mut a, "--config", &self.config);
        opt(&mut a, "--setup", &self.setup);
        if let Some(f) = self.format {
            a.push("--format".into());
            a.push(f.into());
        }
        a.extend(extra.iter().map(|s| s.to_string()));
        a
    }
}

/// How a case makes its inputs from the base, in its scratch directory.
type Make = Box<dyn Fn(&Base, &Path) -> Files + Sync>;

/// What a case must end in.
#[derive(Clone, Copy, Debug)]
enum Expect {
    /// Exit 2, one error line containing this (lower case).
    Refused(&'static str),
    /// Exit 0, a warning containing this; with `true`, sane against the truth.
    Warned(&'static str, bool),
    /// Exit 0, solution.csv identical to the clean run's.
    Same,
    /// Exit 3 under `--strict`.
    Strict,
}

/// A case: name, how to make its inputs from the base, extra options, and
/// the expectation.
struct Case {
    name: &'static str,
    make: Make,
    extra: &'static [&'static str],
    expect: Expect,
}

/// The clean inputs.
struct Base {
    sim: Files,
    drive: Files,
}

/// Rewrite a CSV: `f(header, row_index, fields)` edits each data row
/// (return false to drop it).
fn edit_csv(
    src: &Path,
    dst: &Path,
    f: impl Fn(&[String], usize, &mut Vec<String>) -> bool,
) -> PathBuf {
    let text = std::fs::read_to_string(src).expect("base file");
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap_or("")
        .split(',')
        .map(str::to_string)
        .collect();
    let mut out = header.join(",") + "\n";
    for (i, l) in lines.enumerate() {
        let mut row: Vec<String> = l.split(',').map(str::to_string).collect();
        if f(&header, i, &mut row) {
            out.push_str(&row.join(","));
            out.push('\n');
        }
    }
    std::fs::write(dst, out).expect("write case file");
    dst.to_path_buf()
}

fn col(h: &[String], name: &str) -> usize {
    h.iter()
        .position(|c| c == name)
        .unwrap_or_else(|| panic!("column {name}"))
}

fn num(s: &str) -> f64 {
    s.parse().unwrap_or(f64::NAN)
}

/// A case that edits the simulated IMU file.
fn imu_edit(f: impl Fn(&[String], usize, &mut Vec<String>) -> bool + Sync + 'static) -> Make {
    Box::new(move |b, d| Files {
        imu: edit_csv(&b.sim.imu, &d.join("imu.csv"), &f),
        ..b.sim.clone()
    })
}

/// A case that edits the simulated GNSS file.
fn gnss_edit(f: impl Fn(&[String], usize, &mut Vec<String>) -> bool + Sync + 'static) -> Make {
    Box::new(move |b, d| Files {
        gnss: edit_csv(&b.sim.gnss, &d.join("gnss.csv"), &f),
        ..b.sim.clone()
    })
}

/// A case that sets one cell of the simulated IMU file (data row `row`).
fn imu_cell(row: usize, column: &'static str, value: &'static str) -> Make {
    imu_edit(move |h, i, r| {
        if i == row {
            r[col(h, column)] = value.into();
        }
        true
    })
}

/// A case that sets one cell of the simulated GNSS file (data row `row`).
fn gnss_cell(row: usize, column: &'static str, value: &'static str) -> Make {
    gnss_edit(move |h, i, r| {
        if i == row {
            r[col(h, column)] = value.into();
        }
        true
    })
}

/// A case with data row 60 of the simulated GNSS 10 km north (0.09 deg).
fn outlier_10km() -> Make {
    gnss_edit(|h, i, r| {
        if i == 60 {
            let c = col(h, "lat_deg");
            r[c] = format!("{:.12}", num(&r[c]) + 0.09);
        }
        true
    })
}

/// A case writing the IMU file from text.
fn imu_text(text: &'static str) -> Make {
    Box::new(move |b, d| {
        let p = d.join("imu.csv");
        std::fs::write(&p, text).expect("write");
        Files {
            imu: p,
            ..b.sim.clone()
        }
    })
}

/// A case writing the GNSS file from text.
fn gnss_text(text: &'static str) -> Make {
    Box::new(move |b, d| {
        let p = d.join("gnss.csv");
        std::fs::write(&p, text).expect("write");
        Files {
            gnss: p,
            ..b.sim.clone()
        }
    })
}

/// A case with the sim files and a set-up file of this text.
fn with_setup(text: &'static str) -> Make {
    Box::new(move |b, d| {
        let p = d.join("setup.toml");
        std::fs::write(&p, text).expect("write");
        Files {
            setup: Some(p),
            config: None,
            ..b.sim.clone()
        }
    })
}

/// The clean simulated files as they are.
fn clean() -> Make {
    Box::new(|b, _| b.sim.clone())
}

/// The same case without the scenario's filter set-up and truth (the
/// defaults a user without them gets).
fn no_config(make: Make) -> Make {
    Box::new(move |b, d| Files {
        config: None,
        truth: None,
        ..make(b, d)
    })
}

/// The .tag file the drive_0708 logger would have written for `edited` (the
/// lines of `orig` with other lengths): each tag stays on its line, at its
/// offset into it (positions count CRLF line ends).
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

fn cases() -> Vec<Case> {
    let mut v: Vec<Case> = Vec::new();
    let mut add = |name, make, extra, expect| {
        v.push(Case {
            name,
            make,
            extra,
            expect,
        })
    };
    // --- IMU file ---
    add("imu empty", imu_text(""), &[], Expect::Refused("imu"));
    add(
        "imu header only",
        imu_text("t,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z\n"),
        &[],
        Expect::Refused("imu"),
    );
    add(
        "imu binary garbage",
        imu_text("\u{1}\u{2}\u{3}\u{fffd}PK\u{3}\u{4}\n\u{0}\u{0}"),
        &[],
        Expect::Refused("imu"),
    );
    add(
        "imu text in a number",
        imu_cell(5000, "gyro_x", "abc"),
        &[],
        Expect::Refused("not a number"),
    );
    add(
        "imu NaN gyro",
        imu_cell(5000, "gyro_x", "NaN"),
        &[],
        Expect::Refused("imu"),
    );
    add(
        "imu inf accel",
        imu_cell(7000, "accel_z", "inf"),
        &[],
        Expect::Refused("imu"),
    );
    add(
        "imu time backwards",
        imu_cell(6000, "t", "1.0"),
        &[],
        Expect::Refused("time"),
    );
    add(
        "imu missing column",
        Box::new(|b, d| {
            let text = std::fs::read_to_string(&b.sim.imu).expect("base");
            let mut out = String::new();
            for l in text.lines() {
                let (keep, _) = l.rsplit_once(',').unwrap_or((l, ""));
                out.push_str(keep);
                out.push('\n');
            }
            let p = d.join("imu.csv");
            std::fs::write(&p, out).expect("write");
            Files {
                imu: p,
                ..b.sim.clone()
            }
        }),
        &[],
        Expect::Refused("accel_z"),
    );
    add(
        "imu short rows",
        imu_edit(|_, i, r| {
            if i == 3000 {
                r.pop();
            }
            true
        }),
        &[],
        Expect::Refused("columns"),
    );
    add(
        "imu one sample",
        imu_edit(|_, i, _| i == 0),
        &[],
        Expect::Refused("imu"),
    );
    add(
        "imu time in ms",
        imu_edit(|h, _, r| {
            let c = col(h, "t");
            r[c] = format!("{}", num(&r[c]) * 1000.0);
            true
        }),
        &[],
        Expect::Refused("time_unit"),
    );
    add(
        "imu reordered columns",
        Box::new(|b, d| {
            let text = std::fs::read_to_string(&b.sim.imu).expect("base");
            let mut out = String::new();
            for l in text.lines() {
                let f: Vec<&str> = l.split(',').collect();
                let order = [0, 4, 5, 6, 1, 2, 3];
                out.push_str(&order.map(|k| f[k]).join(","));
                out.push('\n');
            }
            let p = d.join("imu.csv");
            std::fs::write(&p, out).expect("write");
            Files {
                imu: p,
                ..b.sim.clone()
            }
        }),
        &[],
        Expect::Same,
    );
    add(
        "imu CRLF",
        Box::new(|b, d| {
            let text = std::fs::read_to_string(&b.sim.imu).expect("base");
            let p = d.join("imu.csv");
            std::fs::write(&p, text.replace('\n', "\r\n")).expect("write");
            Files {
                imu: p,
                ..b.sim.clone()
            }
        }),
        &[],
        Expect::Same,
    );
    add(
        "imu 5 s gap",
        imu_edit(|_, i, _| !(i > 12000 && i < 12500)),
        &[],
        // Not "sane": until the second fix after the gap gives a course the
        // heading is unknown (77 m at most here against 6 m clean, GNSS
        // every 3 s); tests/imu_faults.rs bounds the error from 10 s after
        // a gap on.
        Expect::Warned("imu gap of", false),
    );
    add(
        "imu short gaps",
        imu_edit(|_, i, _| !(i > 100 && i % 5000 < 20)),
        &[],
        Expect::Warned("gaps longer than", true),
    );
    add(
        "imu gyro spike",
        imu_cell(15000, "gyro_z", "1e6"),
        &[],
        Expect::Warned("spike", true),
    );
    add(
        "imu accel spike",
        imu_cell(15000, "accel_x", "-3e4"),
        &[],
        Expect::Warned("spike", true),
    );
    add(
        "imu frozen gyro",
        imu_edit(|h, i, r| {
            let c = col(h, "gyro_z");
            if (15000..21000).contains(&i) {
                r[c] = "0.0123".into();
            }
            true
        }),
        &[],
        Expect::Warned("stuck", true),
    );
    add(
        "imu frozen accelerometer",
        imu_edit(|h, i, r| {
            let c = col(h, "accel_y");
            if (15000..17000).contains(&i) {
                r[c] = "0.25".into();
            }
            true
        }),
        &[],
        Expect::Warned("stuck", true),
    );
    add(
        "imu gyro in deg/s",
        imu_edit(|h, _, r| {
            for c in ["gyro_x", "gyro_y", "gyro_z"] {
                let k = col(h, c);
                r[k] = format!("{}", num(&r[k]).to_degrees());
            }
            true
        }),
        &[],
        Expect::Refused("gyro units"),
    );
    add(
        "imu accelerometer in g",
        imu_edit(|h, _, r| {
            for c in ["accel_x", "accel_y", "accel_z"] {
                let k = col(h, c);
                r[k] = format!("{}", num(&r[k]) / 9.80665);
            }
            true
        }),
        &[],
        Expect::Refused("specific force"),
    );
    add(
        "imu axes upside down",
        no_config(imu_edit(|h, _, r| {
            for c in ["gyro_y", "gyro_z", "accel_y", "accel_z"] {
                let k = col(h, c);
                r[k] = format!("{}", -num(&r[k]));
            }
            true
        })),
        &[],
        Expect::Warned("tilted", false),
    );
    // (that case and the next without the scenario's given start: the
    // alignment checks the tilt, and the truth would not cover the start)
    add(
        "imu starts after the gnss ends",
        no_config(imu_edit(|h, _, r| {
            let c = col(h, "t");
            r[c] = format!("{}", num(&r[c]) + 1e5);
            true
        })),
        &[],
        Expect::Refused("overlap"),
    );
    // --- GNSS file ---
    add("gnss empty", gnss_text(""), &[], Expect::Refused("gnss"));
    add(
        "gnss header only",
        gnss_text("t,lat_deg,lon_deg,h,sd_e,sd_n,sd_u\n"),
        &[],
        Expect::Refused("gnss"),
    );
    add(
        "gnss garbage",
        gnss_text("<html><body>404 Not Found</body></html>\n"),
        &[],
        Expect::Refused("gnss"),
    );
    add(
        "gnss outside the imu span",
        gnss_edit(|h, _, r| {
            let c = col(h, "t");
            r[c] = format!("{}", num(&r[c]) + 1e6);
            true
        }),
        &[],
        Expect::Refused("overlap"),
    );
    add(
        "gnss in UTC (18 s early)",
        gnss_edit(|h, _, r| {
            let c = col(h, "t");
            r[c] = format!("{}", num(&r[c]) - 18.0);
            true
        }),
        &[],
        // 200 s of fixes every 3 s give too few course rates for a
        // significant time-base estimate (drive_0708 below is refused): the
        // run is named inconsistent instead.
        Expect::Warned("over-confident", false),
    );
    add(
        "gnss one fix 10 km off",
        outlier_10km(),
        &[],
        Expect::Warned("rejected", true),
    );
    add(
        "gnss 50 m jump",
        gnss_edit(|h, i, r| {
            if i >= 60 {
                let c = col(h, "lon_deg");
                r[c] = format!("{:.12}", num(&r[c]) + 0.00052);
            }
            true
        }),
        &[],
        Expect::Warned("rejected", false),
    );
    add(
        "gnss latitude 91",
        gnss_cell(10, "lat_deg", "91.0"),
        &[],
        Expect::Refused("latitude"),
    );
    add(
        "gnss longitude 181",
        gnss_cell(10, "lon_deg", "181.0"),
        &[],
        Expect::Refused("longitude"),
    );
    add(
        "gnss height 1e9",
        gnss_cell(10, "h", "1e9"),
        &[],
        Expect::Refused("height"),
    );
    add(
        "gnss sigma zero",
        gnss_edit(|h, _, r| {
            for c in ["sd_e", "sd_n", "sd_u"] {
                r[col(h, c)] = "0".into();
            }
            true
        }),
        &[],
        Expect::Warned("estimated from the innovations", true),
    );
    add(
        "gnss sigma 1e-12",
        gnss_edit(|h, _, r| {
            for c in ["sd_e", "sd_n", "sd_u"] {
                r[col(h, c)] = "1e-12".into();
            }
            true
        }),
        &[],
        Expect::Warned("estimated from the innovations", true),
    );
    add(
        "gnss sigma negative",
        gnss_cell(20, "sd_n", "-2"),
        &[],
        Expect::Refused("sd_n"),
    );
    add(
        "gnss NaN position",
        gnss_cell(20, "lat_deg", "nan"),
        &[],
        Expect::Refused("gnss"),
    );
    add(
        "gnss time backwards",
        gnss_cell(30, "t", "5"),
        &[],
        Expect::Refused("time"),
    );
    add(
        "gnss duplicate epoch",
        Box::new(|b, d| {
            let text = std::fs::read_to_string(&b.sim.gnss).expect("base");
            let mut lines: Vec<&str> = text.lines().collect();
            let dup = lines[40];
            lines.insert(40, dup);
            let p = d.join("gnss.csv");
            std::fs::write(&p, lines.join("\n") + "\n").expect("write");
            Files {
                gnss: p,
                ..b.sim.clone()
            }
        }),
        &[],
        Expect::Refused("time"),
    );
    add(
        "gnss unknown column",
        gnss_edit(|_, _, r| {
            r.push("1".into());
            true
        }),
        &[],
        Expect::Refused("column"),
    );
    add(
        "gnss single fix",
        gnss_edit(|_, i, _| i == 0),
        &[],
        Expect::Warned("cover only", false),
    );
    add(
        "gnss CRLF",
        Box::new(|b, d| {
            let text = std::fs::read_to_string(&b.sim.gnss).expect("base");
            let p = d.join("gnss.csv");
            std::fs::write(&p, text.replace('\n', "\r\n")).expect("write");
            Files {
                gnss: p,
                ..b.sim.clone()
            }
        }),
        &[],
        Expect::Same,
    );
    // --- set-up files ---
    add(
        "setup not toml",
        with_setup("[imu\nformat = kestrel"),
        &[],
        Expect::Refused("setup"),
    );
    add(
        "setup unknown key",
        with_setup("[imu]\nformt = \"kestrel\"\n"),
        &[],
        Expect::Refused("formt"),
    );
    add(
        "setup gate 2",
        with_setup("[filter]\ngate = 2.0\n"),
        &[],
        Expect::Refused("filter.gate"),
    );
    add(
        "setup bad axes",
        with_setup("[imu]\naxes = \"x=left,y=left,z=up\"\n"),
        &[],
        Expect::Refused("imu.axes"),
    );
    add(
        "setup negative range",
        with_setup("[imu]\nrange_accel = -16.0\n"),
        &[],
        Expect::Refused("imu.range_accel"),
    );
    add(
        "accelerometer at its range",
        Box::new(|b, d| {
            let p = d.join("setup.toml");
            std::fs::write(&p, "[imu]\naccel_unit = \"m/s^2\"\nrange_accel = 30.0\n")
                .expect("write");
            let imu = edit_csv(&b.sim.imu, &d.join("imu.csv"), |h, i, r| {
                if (15000..15200).contains(&i) {
                    r[col(h, "accel_x")] = "30.0".into();
                }
                true
            });
            Files {
                imu,
                setup: Some(p),
                config: None,
                ..b.sim.clone()
            }
        }),
        &[],
        Expect::Warned("saturated", true),
    );
    // --- options ---
    add(
        "prefilter order 0",
        clean(),
        &["--prefilter", "butter:0:10"],
        Expect::Refused("order"),
    );
    add(
        "prefilter ripple 1e-20 dB",
        clean(),
        &["--prefilter", "cheby1:2:1e-20:10"],
        Expect::Refused("ripple"),
    );
    add(
        "prefilter 3e8 taps",
        clean(),
        &["--prefilter", "fir:300000000:10"],
        Expect::Refused("taps"),
    );
    add(
        "prefilter cutoff above nyquist",
        clean(),
        &["--prefilter", "butter:2:80"],
        Expect::Refused("fs/2"),
    );
    add(
        "gnss interval negative",
        clean(),
        &["--gnss-interval", "-1"],
        Expect::Refused("--gnss-interval"),
    );
    add(
        "gnss noise NaN",
        clean(),
        &["--gnss-noise", "NaN"],
        Expect::Refused("--gnss-noise"),
    );
    add(
        "outage longer than its period",
        clean(),
        &["--outage", "50/10"],
        Expect::Refused("--outage"),
    );
    add(
        "model 17",
        clean(),
        &["--model", "17"],
        Expect::Refused("--model"),
    );
    add(
        "gate 1.5",
        clean(),
        &["--gate", "1.5"],
        Expect::Refused("--gate"),
    );
    add(
        "imu file missing",
        Box::new(|b, d| Files {
            imu: d.join("nope.csv"),
            ..b.sim.clone()
        }),
        &[],
        Expect::Refused("nope.csv"),
    );
    add(
        "noise file without keys",
        Box::new(|b, d| {
            let p = d.join("noise.json");
            std::fs::write(&p, "{\"ins_noise\": {\"gyro_arw\": 1}}").expect("write");
            b.sim.clone()
        }),
        &["--noise", "NOISE"],
        Expect::Refused("ins_noise"),
    );
    add(
        "strict with a warning",
        outlier_10km(),
        &["--strict"],
        Expect::Strict,
    );
    // --- drive_0708 reader ---
    add(
        "drive0708 CRLF",
        Box::new(|b, d| {
            let text = std::fs::read_to_string(&b.drive.imu).expect("drive");
            let p = d.join("imu_1934.csv");
            std::fs::write(&p, text.replace('\n', "\r\n")).expect("write");
            let tag = std::fs::read(b.drive.imu.with_extension("csv.tag")).expect("tag");
            std::fs::write(p.with_extension("csv.tag"), tag).expect("write");
            Files {
                imu: p,
                ..b.drive.clone()
            }
        }),
        &[],
        Expect::Same,
    );
    add(
        "drive0708 tick jump",
        Box::new(|b, d| {
            let text = std::fs::read_to_string(&b.drive.imu).expect("drive");
            let mut out = String::new();
            for (i, l) in text.lines().enumerate() {
                let mut f: Vec<String> = l.split(',').map(str::to_string).collect();
                if i >= 20000
                    && let Some(t) = f.last_mut()
                    && let Ok(v) = t.parse::<u64>()
                {
                    *t = (v + 82_000).to_string();
                }
                out.push_str(&f.join(","));
                out.push('\n');
            }
            let p = d.join("imu_1934.csv");
            std::fs::write(&p, out).expect("write");
            let tag = std::fs::read(b.drive.imu.with_extension("csv.tag")).expect("tag");
            std::fs::write(p.with_extension("csv.tag"), tag).expect("write");
            Files {
                imu: p,
                ..b.drive.clone()
            }
        }),
        &[],
        Expect::Refused("tick"),
    );
    add(
        "drive0708 frozen gyro",
        Box::new(|b, d| {
            // gyro_z frozen for 60 s (6000 rows from about 200 s in), ticks
            // kept; the tags where the logger would have put them for this
            // file (the frozen value has other lengths than the values it
            // replaces: under the bundled tags the lines move against them,
            // and the reader refuses the time base).
            let text = std::fs::read_to_string(&b.drive.imu).expect("drive");
            let mut v = String::new();
            let frozen: String = text
                .split_inclusive('\n')
                .enumerate()
                .map(|(i, l)| {
                    if !(20_000..26_000).contains(&i) {
                        return l.to_string();
                    }
                    let mut f: Vec<String> = l.trim_end().split(',').map(str::to_string).collect();
                    if i == 20_000 {
                        v = f[5].clone();
                    }
                    f[5] = v.clone();
                    format!("{}\n", f.join(","))
                })
                .collect();
            let tag = std::fs::read(b.drive.imu.with_extension("csv.tag")).expect("tag");
            let p = d.join("imu_1934.csv");
            std::fs::write(p.with_extension("csv.tag"), retag(&text, &frozen, &tag))
                .expect("write");
            std::fs::write(&p, frozen).expect("write");
            Files {
                imu: p,
                ..b.drive.clone()
            }
        }),
        &[],
        Expect::Warned("gyro z stuck", false),
    );
    add(
        "drive0708 truncated mid-line",
        Box::new(|b, d| {
            let text = std::fs::read_to_string(&b.drive.imu).expect("drive");
            let p = d.join("imu_1934.csv");
            std::fs::write(&p, &text[..text.len() / 2 + 3]).expect("write");
            let tag = std::fs::read(b.drive.imu.with_extension("csv.tag")).expect("tag");
            std::fs::write(p.with_extension("csv.tag"), tag).expect("write");
            Files {
                imu: p,
                ..b.drive.clone()
            }
        }),
        &[],
        Expect::Warned("outside the imu span", false),
    );
    add(
        "drive0708 gnss in UTC",
        Box::new(|b, d| {
            // .pos times: "GPST" week and seconds; 18 s earlier.
            let text = std::fs::read_to_string(&b.drive.gnss).expect("drive");
            let mut out = String::new();
            for l in text.lines() {
                if l.starts_with('%') || l.trim().is_empty() {
                    out.push_str(l);
                } else {
                    // "2025/07/08 19:34:18.499 ...": the clock part.
                    let mut f: Vec<String> = l.split_whitespace().map(str::to_string).collect();
                    let hms: Vec<f64> = f[1].split(':').map(num).collect();
                    let s = hms[0] * 3600.0 + hms[1] * 60.0 + hms[2] - 18.0;
                    f[1] = format!(
                        "{:02}:{:02}:{:06.3}",
                        (s / 3600.0).floor(),
                        ((s % 3600.0) / 60.0).floor(),
                        s % 60.0
                    );
                    out.push_str(&f.join(" "));
                }
                out.push('\n');
            }
            let p = d.join("gnss.pos");
            std::fs::write(&p, out).expect("write");
            Files {
                gnss: p,
                ..b.drive.clone()
            }
        }),
        &[],
        Expect::Refused("utc"),
    );
    v
}

#[test]
fn broken_inputs_are_refused_or_named() {
    let base_dir = scratch("base");
    let (code, err) = kestrel(&[
        "simulate".into(),
        "--scenario".into(),
        "paper-vehicle".into(),
        "--seed".into(),
        "1".into(),
        "--duration".into(),
        "200".into(),
        "--out".into(),
        base_dir.display().to_string(),
        "--quiet".into(),
    ]);
    assert_eq!(code, 0, "simulate: {err}");
    let drive = root().join("data/drive_0708");
    let base = Base {
        sim: Files {
            imu: base_dir.join("imu.csv"),
            gnss: base_dir.join("gnss.csv"),
            truth: Some(base_dir.join("truth.csv")),
            config: Some(base_dir.join("scenario.json")),
            setup: None,
            format: None,
        },
        drive: Files {
            imu: drive.join("imu_1934.csv"),
            gnss: drive.join("gnss_1934_sf.pos"),
            truth: None,
            config: None,
            setup: None,
            format: Some("drive0708"),
        },
    };
    let cases = cases();
    assert!(cases.len() >= 60, "{} cases", cases.len());
    let next = AtomicUsize::new(0);
    let failures = std::sync::Mutex::new(Vec::<String>::new());
    let t0 = std::time::Instant::now();
    std::thread::scope(|s| {
        for _ in 0..2 {
            s.spawn(|| {
                loop {
                    let k = next.fetch_add(1, Ordering::SeqCst);
                    let Some(case) = cases.get(k) else {
                        break;
                    };
                    if let Err(m) = check(&base, case, k) {
                        failures
                            .lock()
                            .expect("lock")
                            .push(format!("{}: {m}", case.name));
                    }
                }
            });
        }
    });
    let failures = failures.into_inner().expect("lock");
    eprintln!(
        "corpus: {} cases in {:.1} s, {} failed",
        cases.len(),
        t0.elapsed().as_secs_f64(),
        failures.len()
    );
    let _ = std::fs::remove_dir_all(&base_dir);
    assert!(failures.is_empty(), "\n{}", failures.join("\n"));
}

/// Maximum horizontal error of a run's summary (m).
fn max_h(out: &Path) -> Option<f64> {
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).ok()?).ok()?;
    s["max_m"]["horizontal"].as_f64()
}

fn check(base: &Base, case: &Case, k: usize) -> Result<(), String> {
    let dir = scratch(&format!("case{k}"));
    let files = (case.make)(base, &dir);
    let out = dir.join("out");
    let extra: Vec<String> = case
        .extra
        .iter()
        .map(|e| {
            if *e == "NOISE" {
                dir.join("noise.json").display().to_string()
            } else {
                e.to_string()
            }
        })
        .collect();
    let extra: Vec<&str> = extra.iter().map(String::as_str).collect();
    let (code, err) = kestrel(&files.args(&out, &extra));
    if err.contains("panicked") {
        return Err(format!("panicked: {err}"));
    }
    let result = match case.expect {
        Expect::Refused(key) => {
            let errors: Vec<&str> = err.lines().filter(|l| l.starts_with("error:")).collect();
            let last = err.lines().last().unwrap_or("");
            if code != 2 || errors.len() != 1 || !last.starts_with("error:") {
                Err(format!(
                    "expected exit 2 and one error line, got {code}: {err}"
                ))
            } else if !last.to_lowercase().contains(key) {
                Err(format!("the error does not name '{key}': {last}"))
            } else {
                Ok(())
            }
        }
        Expect::Strict => {
            if code == 3 {
                Ok(())
            } else {
                Err(format!("expected exit 3, got {code}: {err}"))
            }
        }
        Expect::Same => {
            let clean_out = dir.join("clean");
            let clean = match files.format {
                Some(_) => base.drive.clone(),
                None => base.sim.clone(),
            };
            let (c2, e2) = kestrel(&clean.args(&clean_out, &extra));
            let a = std::fs::read(out.join("solution.csv")).unwrap_or_default();
            let b = std::fs::read(clean_out.join("solution.csv")).unwrap_or_default();
            if code != 0 || c2 != 0 {
                Err(format!("exit {code} / clean {c2}: {err} {e2}"))
            } else if a.is_empty() || a != b {
                Err("solution differs from the clean run's".into())
            } else {
                Ok(())
            }
        }
        Expect::Warned(key, sane) => {
            let summary: serde_json::Value = std::fs::read_to_string(out.join("summary.json"))
                .ok()
                .and_then(|t| serde_json::from_str(&t).ok())
                .unwrap_or_default();
            let warnings: Vec<String> = summary["warnings"]
                .as_array()
                .map(|a| {
                    a.iter()
                        .filter_map(|w| w.as_str().map(str::to_lowercase))
                        .collect()
                })
                .unwrap_or_default();
            if code != 0 {
                Err(format!("expected exit 0, got {code}: {err}"))
            } else if !warnings.iter().any(|w| w.contains(key)) {
                Err(format!("no warning names '{key}': {warnings:?}"))
            } else if sane {
                // The same options on the clean files.
                let clean = Files {
                    imu: base.sim.imu.clone(),
                    gnss: base.sim.gnss.clone(),
                    ..files.clone()
                };
                let clean_out = dir.join("clean");
                let (c2, e2) = kestrel(&clean.args(&clean_out, &extra));
                match (max_h(&out), max_h(&clean_out)) {
                    _ if c2 != 0 => Err(format!("clean run failed: {e2}")),
                    (Some(m), Some(c)) if m < 3.0 * c => Ok(()),
                    (m, c) => Err(format!(
                        "max horizontal error {m:?} m against clean {c:?} m"
                    )),
                }
            } else {
                Ok(())
            }
        }
    };
    let _ = std::fs::remove_dir_all(&dir);
    result
}
