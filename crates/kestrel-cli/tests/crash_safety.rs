//! Crash-safe outputs: `run`, `compare` and `report` killed at seeded
//! pseudo-random points, interrupted with SIGINT, or failing after their
//! files were produced.
//!
//! What is asserted, per kill point, with the output directory `D` holding a
//! complete old set (and a user file `notes.txt`) beforehand:
//!
//! - Immediately after `SIGKILL`, on the exchange path (the normal one on
//!   Linux): no `*.part` file, no staging directory or journal in `D`, and
//!   `D` *is* the old set or the new set exactly: the same file names, each
//!   with the old or the new content throughout, whether the kill came
//!   during the computation or inside the commit. The commits are slowed by
//!   the test hook `KESTREL_TEST_COMMIT_PAUSE_MS` (a pause before each hard
//!   link carried over, before the exchange and before the old tree's
//!   deletion), and some kills are timed from the moment the user file
//!   appears in the new tree beside `D` (`.D.kestrel-new-<pid>/notes.txt`:
//!   the commit has begun): such a kill leaves that tree beside `D`,
//!   holding either the complete new set (killed before the exchange; `D`
//!   is the old set) or the old one (killed after it; `D` is the new set).
//! - On the journal path (the fallback; taken here by running in `D` with
//!   `--out .`, where an exchange would leave the shell in a deleted
//!   directory): without a journal in `D` the set is the old one or the new
//!   one exactly; with one (a kill between two renames) each visible file is
//!   the old or the new version, and the journal completes the set.
//! - After recovery (`kestrel recover --out D`, or the next command writing
//!   to `D`): no staging directory, no tree beside `D` and no `*.part` file;
//!   the set is the old set or the new set exactly, the new one wherever it
//!   was before the recovery or a journal existed.
//! - After SIGINT (no recovery step): no staging directory and no tree
//!   beside `D`; status 130 (or death by the signal before the handler was
//!   installed) with the old set exactly, or status 0 with the new set
//!   exactly.
//!
//! "Exactly" compares bytes, except the wall times in summary.json
//! (`elapsed_s`) and results.md (digits masked), which differ between runs.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::{Duration, Instant};

const PAUSE_ENV: &str = "KESTREL_TEST_COMMIT_PAUSE_MS";
const STAGING: &str = ".kestrel-staging-";
const NEW_TREE: &str = ".kestrel-new-";

/// File name (relative, `/`-separated) to content.
type Set = BTreeMap<String, Vec<u8>>;

/// xorshift64*: a fixed-seed generator, so the kill points are reproducible.
struct Rng(u64);

impl Rng {
    fn uniform(&mut self, a: f64, b: f64) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let u = (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64;
        a + (b - a) * u
    }
}

fn kestrel() -> Command {
    Command::new(env!("CARGO_BIN_EXE_kestrel"))
}

fn ok(out: &Output, what: &str) {
    assert!(
        out.status.success(),
        "{what} failed ({:?}): {}",
        out.status,
        String::from_utf8_lossy(&out.stderr)
    );
}

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("kestrel-crash-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn s(p: &Path) -> String {
    p.to_str().expect("utf-8 temp path").to_string()
}

fn walk(root: &Path, rel: &str, set: &mut Set, parts: &mut Vec<String>) {
    let Ok(rd) = std::fs::read_dir(root.join(rel)) else {
        return;
    };
    for e in rd.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let r = if rel.is_empty() {
            name.clone()
        } else {
            format!("{rel}/{name}")
        };
        if rel.is_empty() && name.starts_with(STAGING) {
            continue;
        }
        if name.ends_with(".part") {
            parts.push(r.clone());
        }
        if e.file_type().is_ok_and(|t| t.is_dir()) {
            walk(root, &r, set, parts);
        } else {
            set.insert(r, std::fs::read(e.path()).unwrap_or_default());
        }
    }
}

/// The visible files of `d` (staging directories left out) and the names of
/// `*.part` files among them.
fn visible(d: &Path) -> (Set, Vec<String>) {
    let (mut set, mut parts) = (Set::new(), Vec::new());
    walk(d, "", &mut set, &mut parts);
    (set, parts)
}

/// The staging directories in `d`, and whether any holds a commit journal.
fn staging(d: &Path) -> (usize, bool) {
    let mut n = 0;
    let mut journal = false;
    for e in std::fs::read_dir(d).into_iter().flatten().flatten() {
        if e.file_name().to_string_lossy().starts_with(STAGING) {
            n += 1;
            journal |= e.path().join("COMMIT").exists();
        }
    }
    (n, journal)
}

/// The new trees beside `d` (`.NAME.kestrel-new-<pid>`), and whether any
/// holds the user file `notes.txt` (carried over: the commit had begun).
fn trees(d: &Path) -> (usize, bool) {
    let name = d.file_name().expect("a name").to_string_lossy();
    let prefix = format!(".{name}{NEW_TREE}");
    let mut n = 0;
    let mut carried = false;
    let parent = d.parent().expect("a parent");
    for e in std::fs::read_dir(parent).into_iter().flatten().flatten() {
        if e.file_name().to_string_lossy().starts_with(&prefix) {
            n += 1;
            carried |= e.path().join("notes.txt").exists();
        }
    }
    (n, carried)
}

fn restore(d: &Path, set: &Set) {
    let _ = std::fs::remove_dir_all(d);
    for (name, content) in set {
        let p = d.join(name);
        std::fs::create_dir_all(p.parent().expect("a parent")).expect("create");
        std::fs::write(&p, content).expect("write");
    }
}

/// Content with the wall times masked.
fn normal(name: &str, content: &[u8]) -> Vec<u8> {
    if name.ends_with("summary.json")
        && let Ok(mut v) = serde_json::from_slice::<serde_json::Value>(content)
    {
        if let Some(o) = v.as_object_mut() {
            o.remove("elapsed_s");
        }
        return v.to_string().into_bytes();
    }
    if name.ends_with(".md") {
        // Every run of digits becomes one '#'.
        let mut v = Vec::with_capacity(content.len());
        for (i, b) in content.iter().enumerate() {
            if !b.is_ascii_digit() {
                v.push(*b);
            } else if i == 0 || !content[i - 1].is_ascii_digit() {
                v.push(b'#');
            }
        }
        return v;
    }
    content.to_vec()
}

fn is_version(name: &str, content: &[u8], set: &Set) -> bool {
    set.get(name)
        .is_some_and(|c| normal(name, c) == normal(name, content))
}

fn is_set(got: &Set, want: &Set) -> bool {
    got.len() == want.len() && got.iter().all(|(n, c)| is_version(n, c, want))
}

/// What a kill left.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Left {
    /// The old set, before the commit.
    Old,
    /// The new set, after the commit.
    New,
    /// The old set, killed inside the commit before the exchange (the new
    /// tree, with the user file carried over, left beside).
    OldInCommit,
    /// The new set, killed inside the commit after the exchange (the old
    /// tree left beside).
    NewInCommit,
    /// Journal path: a journal, and visible files each old or new.
    MidCommit,
}

fn differ<'a>(got: &'a Set, want: &Set) -> Vec<&'a String> {
    got.iter()
        .filter(|(n, c)| !is_version(n, c, want))
        .map(|(n, _)| n)
        .collect()
}

/// The checks right after a kill (see the file documentation).
fn after_kill(d: &Path, old: &Set, new: &Set, journal_path: bool, what: &str) -> Left {
    let (got, parts) = visible(d);
    assert!(parts.is_empty(), "{what}: partial files {parts:?}");
    let (staged, journal) = staging(d);
    if !journal_path {
        assert_eq!(staged, 0, "{what}: a staging directory in the output");
    }
    if journal {
        assert!(journal_path, "{what}: a journal on the exchange path");
        for (n, c) in &got {
            assert!(
                is_version(n, c, old) || is_version(n, c, new),
                "{what}: {n} is neither the old nor the new version"
            );
        }
        return Left::MidCommit;
    }
    let inside = trees(d).1;
    if is_set(&got, old) {
        if inside { Left::OldInCommit } else { Left::Old }
    } else if is_set(&got, new) {
        if inside { Left::NewInCommit } else { Left::New }
    } else {
        panic!(
            "{what}: a mixed directory: {:?}, not old: {:?}, not new: {:?}",
            got.keys().collect::<Vec<_>>(),
            differ(&got, old),
            differ(&got, new)
        );
    }
}

/// The checks after recovery.
fn after_recovery(d: &Path, old: &Set, new: &Set, left: Left, what: &str) {
    let (got, parts) = visible(d);
    assert!(parts.is_empty(), "{what}: partial files {parts:?}");
    assert_eq!(staging(d).0, 0, "{what}: a staging directory survived");
    assert_eq!(trees(d).0, 0, "{what}: a tree beside the output survived");
    match left {
        Left::Old | Left::OldInCommit => {
            assert!(is_set(&got, old), "{what}: not the old set after recovery")
        }
        Left::New | Left::NewInCommit | Left::MidCommit => assert!(
            is_set(&got, new),
            "{what}: not the new set after recovery ({} files, {} expected; differ: {:?})",
            got.len(),
            new.len(),
            differ(&got, new)
        ),
    }
}

fn recover(d: &Path) {
    ok(
        &kestrel()
            .args(["recover", "--out", &s(d)])
            .output()
            .expect("runs"),
        "recover",
    );
}

fn spawn(args: &[String], pause_ms: u64) -> Child {
    kestrel()
        .args(args)
        .env(PAUSE_ENV, pause_ms.to_string())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("spawns")
}

/// Wait until the commit into `d` has begun (or the child ended): a journal
/// in `d` on the journal path; on the exchange path the user file carried
/// over into the new tree beside `d`.
fn wait_for_commit(child: &mut Child, d: &Path, journal_path: bool) {
    let t = Instant::now();
    let begun = || {
        if journal_path {
            staging(d).1
        } else {
            trees(d).1
        }
    };
    while !begun() && t.elapsed() < Duration::from_secs(120) {
        if child.try_wait().ok().flatten().is_some() {
            return;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// One command under test.
struct Case<'a> {
    what: &'a str,
    /// The command with `{}` for the output directory.
    args: Vec<String>,
    /// Milliseconds slept before each step of a commit.
    pause_ms: u64,
    /// Run in the output directory with `--out .`: the journal path.
    journal_path: bool,
    /// Paused steps of the commit after the point `wait_for_commit` sees
    /// (the exchange and the deletion of the old tree: 2; on the journal
    /// path, one per file of the new set).
    steps: usize,
    /// Kills at uniform points of [0, spread T] of the measured duration T.
    spread_kills: usize,
    /// See `spread_kills`.
    spread: f64,
    /// Kills inside the commit: from the point `wait_for_commit` sees, at
    /// points spread evenly (one uniform point per equal part) over the
    /// first 80 % of the rest of the commit.
    commit_kills: usize,
    /// Recover every other kill point by running the command again instead
    /// of `kestrel recover` (for the quick commands).
    rerun: bool,
}

impl Case<'_> {
    /// The command writing into `d`.
    fn command(&self, d: &Path) -> Command {
        let out = if self.journal_path { ".".into() } else { s(d) };
        let mut c = kestrel();
        c.args(
            self.args
                .iter()
                .map(|a| if a == "{}" { out.clone() } else { a.clone() }),
        );
        if self.journal_path {
            c.current_dir(d);
        }
        c
    }
}

/// The new set (completed in a fresh directory, plus the user file) and its
/// duration; then every kill point into `d`, restored to `old` each time.
/// Returns what each kill left.
fn kill_at_random_points(case: &Case, d: &Path, old: &Set, rng: &mut Rng) -> Vec<Left> {
    let fresh = d.with_extension("reference");
    restore(
        &fresh,
        &old.iter()
            .filter(|(n, _)| *n == "notes.txt")
            .map(|(n, c)| (n.clone(), c.clone()))
            .collect(),
    );
    let t = Instant::now();
    let out = case
        .command(&fresh)
        .env(PAUSE_ENV, case.pause_ms.to_string())
        .output()
        .expect("runs");
    let duration = t.elapsed().as_secs_f64();
    ok(&out, case.what);
    let new = visible(&fresh).0;
    std::fs::remove_dir_all(&fresh).ok();
    assert_ne!(new.len(), 0);
    let window = (case.pause_ms as usize * case.steps) as f64 / 1000.0;
    let mut seen = Vec::new();
    for k in 0..case.spread_kills + case.commit_kills {
        restore(d, old);
        let mut child = case
            .command(d)
            .env(PAUSE_ENV, case.pause_ms.to_string())
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .expect("spawns");
        let what = format!("{} kill {k}", case.what);
        if k < case.spread_kills {
            std::thread::sleep(Duration::from_secs_f64(
                rng.uniform(0.0, case.spread * duration),
            ));
        } else {
            wait_for_commit(&mut child, d, case.journal_path);
            // Short of the window's end, so that the kill lands inside it.
            let part = 0.8 * window / case.commit_kills as f64;
            let i = (k - case.spread_kills) as f64;
            std::thread::sleep(Duration::from_secs_f64(part * rng.uniform(i, i + 1.0)));
        }
        let _ = child.kill();
        let _ = child.wait();
        let left = after_kill(d, old, &new, case.journal_path, &what);
        // Recovery: alternately the recover command and the command itself
        // (which then completes the new set).
        if k % 2 == 0 || !case.rerun {
            recover(d);
            after_recovery(d, old, &new, left, &what);
        } else {
            ok(&case.command(d).output().expect("runs"), &what);
            after_recovery(d, old, &new, Left::New, &what);
        }
        seen.push(left);
    }
    seen
}

fn simulated(d: &Path) -> (String, String, String, String) {
    let sim = d.join("sim");
    ok(
        &kestrel()
            .args([
                "simulate",
                "--scenario",
                "paper-vehicle",
                "--duration",
                "60",
                "--quiet",
                "--out",
                &s(&sim),
            ])
            .output()
            .expect("runs"),
        "simulate",
    );
    let f = |n: &str| s(&sim.join(n));
    (
        f("imu.csv"),
        f("gnss.csv"),
        f("truth.csv"),
        f("scenario.json"),
    )
}

fn strs(v: &[&str]) -> Vec<String> {
    v.iter().map(|x| x.to_string()).collect()
}

/// The old set: `args` completed into `d`, plus a user file.
fn old_set(d: &Path, args: &[String]) -> Set {
    let _ = std::fs::remove_dir_all(d);
    std::fs::create_dir_all(d).expect("create");
    std::fs::write(d.join("notes.txt"), "the user's own file\n").expect("write");
    let a: Vec<String> = args
        .iter()
        .map(|x| if x == "{}" { s(d) } else { x.clone() })
        .collect();
    ok(&kestrel().args(&a).output().expect("runs"), "old set");
    visible(d).0
}

fn summary(seen: &[Left]) -> String {
    let n = |l: Left| seen.iter().filter(|x| **x == l).count();
    format!(
        "old {}, new {}, old with the new tree beside (killed in the commit, before the exchange) {}, new with the old tree beside (after it) {}, mid-commit with a journal {}",
        n(Left::Old),
        n(Left::New),
        n(Left::OldInCommit),
        n(Left::NewInCommit),
        n(Left::MidCommit)
    )
}

/// Some kill landed inside the commit.
fn in_commit(seen: &[Left]) -> bool {
    seen.iter()
        .any(|l| matches!(l, Left::OldInCommit | Left::NewInCommit | Left::MidCommit))
}

#[test]
fn killed_run_and_compare_leave_the_old_or_the_new_set() {
    let base = dir("run");
    std::fs::create_dir_all(&base).expect("create");
    let (imu, gnss, truth, config) = simulated(&base);
    let mut rng = Rng(0x5eed_0007);
    let run = |extra: &[&str]| {
        let mut v = strs(&[
            "run", "--imu", &imu, "--gnss", &gnss, "--truth", &truth, "--config", &config,
            "--quiet", "--out", "{}",
        ]);
        v.extend(strs(extra));
        v
    };
    // The old set has solution_smoothed.csv, the new one not: the commit
    // removes it.
    let d = base.join("out");
    let old = old_set(&d, &run(&["--seed", "2", "--smooth"]));
    assert!(old.contains_key("solution_smoothed.csv"));
    let case = Case {
        what: "run",
        args: run(&["--seed", "3"]),
        pause_ms: 25,
        journal_path: false,
        steps: 2,
        spread_kills: 16,
        spread: 1.3,
        commit_kills: 4,
        rerun: true,
    };
    let seen = kill_at_random_points(&case, &d, &old, &mut rng);
    eprintln!("run: {}", summary(&seen));
    assert!(in_commit(&seen), "run: {}", summary(&seen));
    assert!(seen.contains(&Left::Old), "run: {}", summary(&seen));
    assert!(!seen.contains(&Left::MidCommit), "run: {}", summary(&seen));
    // The journal path (the fallback): run in the output directory.
    let case = Case {
        what: "run, journal path",
        journal_path: true,
        steps: 4,
        spread_kills: 6,
        commit_kills: 3,
        ..case
    };
    let seen = kill_at_random_points(&case, &d, &old, &mut rng);
    eprintln!("run, journal path: {}", summary(&seen));
    assert!(
        seen.contains(&Left::MidCommit),
        "run, journal path: {}",
        summary(&seen)
    );

    let d = base.join("cmp");
    let cmp = |runs: &str| {
        strs(&[
            "compare",
            "--scenario",
            "paper-uav",
            "--prefilter",
            "butter:2:10",
            "--runs",
            runs,
            "--quiet",
            "--out",
            "{}",
        ])
    };
    let old = old_set(&d, &cmp("2"));
    let case = Case {
        what: "compare",
        args: cmp("3"),
        pause_ms: 40,
        journal_path: false,
        steps: 2,
        spread_kills: 10,
        spread: 1.3,
        commit_kills: 3,
        rerun: true,
    };
    let seen = kill_at_random_points(&case, &d, &old, &mut rng);
    eprintln!("compare: {}", summary(&seen));
    assert!(in_commit(&seen), "compare: {}", summary(&seen));
    std::fs::remove_dir_all(&base).ok();
}

#[test]
fn killed_report_leaves_the_old_or_the_new_set() {
    let d = dir("report");
    // A stand-in old set (a real one costs a full report): the same names.
    let mut old = Set::new();
    old.insert("notes.txt".into(), b"the user's own file\n".to_vec());
    old.insert("results.md".into(), b"# old results\n".to_vec());
    for f in [
        "table1",
        "table1_calibrated",
        "table2",
        "vehicle_error",
        "vehicle_nees",
        "rms_vs_cutoff",
        "drive0708_outage",
        "constraints_outage_drift",
    ] {
        old.insert(
            format!("figures/{f}.svg"),
            format!("<svg>old {f}</svg>").into_bytes(),
        );
    }
    let case = Case {
        what: "report",
        args: strs(&[
            "report",
            "--runs",
            "2",
            "--study-runs",
            "2",
            "--constraint-runs",
            "2",
            "--quiet",
            "--out",
            "{}",
        ]),
        pause_ms: 100,
        journal_path: false,
        steps: 2,
        spread_kills: 1,
        spread: 0.9,
        commit_kills: 1,
        rerun: false,
    };
    let mut rng = Rng(0x5eed_0008);
    let seen = kill_at_random_points(&case, &d, &old, &mut rng);
    eprintln!("report: {}", summary(&seen));
    assert!(in_commit(&seen), "report: {}", summary(&seen));
    std::fs::remove_dir_all(&d).ok();
    std::fs::remove_dir_all(d.with_extension("reference")).ok();
}

#[test]
fn interrupted_run_leaves_the_old_set_or_commits_the_new_one() {
    let base = dir("sigint");
    std::fs::create_dir_all(&base).expect("create");
    let (imu, gnss, truth, config) = simulated(&base);
    let run = |seed: &str| {
        strs(&[
            "run", "--imu", &imu, "--gnss", &gnss, "--truth", &truth, "--config", &config,
            "--quiet", "--seed", seed, "--out", "{}",
        ])
    };
    let d = base.join("out");
    let old = old_set(&d, &run("2"));
    let fresh = base.join("fresh");
    let t = Instant::now();
    let new = {
        let args: Vec<String> = run("3")
            .into_iter()
            .map(|a| if a == "{}" { s(&fresh) } else { a })
            .collect();
        ok(
            &kestrel()
                .args(&args)
                .env(PAUSE_ENV, "25")
                .output()
                .expect("runs"),
            "run",
        );
        let mut new = visible(&fresh).0;
        new.insert("notes.txt".into(), old["notes.txt"].clone());
        new
    };
    let duration = t.elapsed().as_secs_f64();
    let args: Vec<String> = run("3")
        .into_iter()
        .map(|a| if a == "{}" { s(&d) } else { a })
        .collect();
    let mut rng = Rng(0x5eed_0009);
    let (mut interrupted, mut completed) = (0, 0);
    for k in 0..12 {
        restore(&d, &old);
        let child = spawn(&args, 25);
        // The first points land in the computation, the rest anywhere.
        let hi = if k < 4 { 0.5 } else { 1.3 };
        std::thread::sleep(Duration::from_secs_f64(rng.uniform(0.0, hi * duration)));
        let sent = Command::new("kill")
            .args(["-INT", &child.id().to_string()])
            .status()
            .expect("kill runs");
        let status = child.wait_with_output().expect("waits").status;
        let what = format!("SIGINT {k} ({status:?}, kill {sent:?})");
        let (got, parts) = visible(&d);
        assert!(parts.is_empty(), "{what}: partial files {parts:?}");
        assert_eq!(staging(&d).0, 0, "{what}: a staging directory survived");
        assert_eq!(trees(&d).0, 0, "{what}: a tree beside the output survived");
        if status.success() {
            completed += 1;
            assert!(is_set(&got, &new), "{what}: exit 0 without the new set");
        } else {
            use std::os::unix::process::ExitStatusExt;
            assert!(
                status.code() == Some(130) || status.signal() == Some(2),
                "{what}: neither 130 nor the signal"
            );
            interrupted += 1;
            assert!(
                is_set(&got, &old),
                "{what}: interrupted without the old set"
            );
        }
    }
    eprintln!("SIGINT: {interrupted} interrupted, {completed} completed");
    assert!(interrupted > 0);
    std::fs::remove_dir_all(&base).ok();
}

/// An error after every file was produced (a directory where errors.svg
/// goes): status 2, the old set untouched, no staging directory.
#[test]
fn a_failed_commit_leaves_the_old_set() {
    let base = dir("fail");
    std::fs::create_dir_all(&base).expect("create");
    let (imu, gnss, truth, config) = simulated(&base);
    let d = base.join("out");
    // Without --truth there is no errors.svg in the old set.
    let old = old_set(
        &d,
        &strs(&[
            "run", "--imu", &imu, "--gnss", &gnss, "--quiet", "--out", "{}",
        ]),
    );
    assert!(!old.contains_key("errors.svg"));
    std::fs::create_dir_all(d.join("errors.svg")).expect("create");
    let out = kestrel()
        .args([
            "run",
            "--imu",
            &imu,
            "--gnss",
            &gnss,
            "--truth",
            &truth,
            "--config",
            &config,
            "--quiet",
            "--out",
            &s(&d),
        ])
        .output()
        .expect("runs");
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("errors.svg") && err.contains("directory"),
        "{err}"
    );
    let (got, parts) = visible(&d);
    assert!(parts.is_empty());
    assert_eq!(staging(&d).0, 0);
    assert_eq!(trees(&d).0, 0);
    assert!(is_set(&got, &old), "the old set changed");
    assert!(d.join("errors.svg").is_dir());
    std::fs::remove_dir_all(&base).ok();
}
