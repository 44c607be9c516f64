//! Output helpers: a command's files staged and committed as one set,
//! progress bars, number formats.
//!
//! # Crash-safe outputs
//!
//! Every file a command writes into its output directory `OUT` (CSV, JSON,
//! plots, report pages, `figures/...`) is first written and synced into the
//! staging directory `OUT/.kestrel-staging-<pid>/files/`, under the same
//! relative name. Nothing in `OUT` itself changes while the command computes
//! or writes. When every file is complete, [`Staging::commit`] writes the
//! journal `OUT/.kestrel-staging-<pid>/COMMIT` (JSON: `put`, the files to
//! move into place, and `remove`, stale files of the command's set that the
//! new set does not have), syncs it, and only then renames the files into
//! `OUT`, removes the stale ones and deletes the staging directory.
//!
//! - Before the journal exists the old set is untouched: an error, SIGINT,
//!   SIGTERM or SIGHUP removes the staging directory and leaves `OUT` as it
//!   was (exit 2 for errors, 130 for signals); `kill -9` leaves the hidden
//!   staging directory, which the next command writing to `OUT` deletes.
//! - Once the journal exists the new set is decided. The renames are not one
//!   atomic step: a `kill -9` (or a power loss) between two renames leaves a
//!   mix in `OUT` *together with* the journal, and every command writing to
//!   `OUT` first finishes such a journal (rolls it forward), as does
//!   `kestrel recover --out OUT`. A signal that can be caught waits for the
//!   renames to finish.
//! - A command never exits non-zero once its outputs are committed: later
//!   failures (removing the staging directory, printing) are warnings.
//! - A staging directory is alive while its process holds an exclusive lock
//!   (`flock`) on it, so concurrent commands on one `OUT` leave each other's
//!   staging alone; commits into one `OUT` are serialised by a lock on `OUT`.
//!   Files in `OUT` that are not part of the command's set are never touched.

use std::fs::{self, File, TryLockError};
use std::io::{IsTerminal, Write};
use std::path::{Component, Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Mutex, MutexGuard, Once, PoisonError};
use std::time::Duration;

use indicatif::{ProgressBar, ProgressStyle};
use serde::{Deserialize, Serialize};

use crate::CliError;

/// Name prefix of a staging directory inside an output directory; the
/// process id of its owner follows.
pub const STAGING_PREFIX: &str = ".kestrel-staging-";
/// The journal inside a staging directory; once it exists the staged set is
/// committed and is rolled forward, never discarded.
pub const JOURNAL: &str = "COMMIT";
/// The folder of the staged files inside a staging directory.
pub const STAGED_FILES: &str = "files";

/// Test hook: an environment variable naming milliseconds to sleep before
/// each rename of a commit, so that the kill tests can stop a command between
/// two renames. Unset (always, outside tests) it costs nothing.
pub const TEST_COMMIT_PAUSE_ENV: &str = "KESTREL_TEST_COMMIT_PAUSE_MS";

/// The exit status of a command stopped by SIGINT, SIGTERM or SIGHUP before
/// it committed its outputs.
pub const INTERRUPTED_STATUS: i32 = 130;

/// The journal's content.
#[derive(Debug, Serialize, Deserialize)]
struct Journal {
    /// Format version (1).
    kestrel_commit: u32,
    /// Staged files to rename into place, relative to the output directory.
    put: Vec<String>,
    /// Files of the command's set that the new set lacks, to remove.
    remove: Vec<String>,
}

/// Where this process stands with its output set (read by the signal handler).
enum Phase {
    /// No staging directory (yet, or any more after an error).
    Idle,
    /// Files are being staged; an interrupt removes `dir` (and `created_out`,
    /// the output directory, if this command created it and it is empty).
    Staging {
        dir: PathBuf,
        created_out: Option<PathBuf>,
    },
    /// The outputs are in place: the command finishes normally.
    Committed,
}

static PHASE: Mutex<Phase> = Mutex::new(Phase::Idle);
static COMMITTED: AtomicBool = AtomicBool::new(false);
static HANDLER: Once = Once::new();

fn phase() -> MutexGuard<'static, Phase> {
    PHASE.lock().unwrap_or_else(PoisonError::into_inner)
}

/// Whether this process has committed its outputs; from then on it must not
/// exit non-zero (`main` turns later errors and panics into warnings).
pub fn committed() -> bool {
    COMMITTED.load(Ordering::SeqCst)
}

/// SIGINT, SIGTERM, SIGHUP: remove the staging directory and exit 130; during
/// a commit wait for it (the handler blocks on the phase lock, which the
/// commit holds) and then let the command finish.
fn on_signal() {
    let mut g = phase();
    match std::mem::replace(&mut *g, Phase::Idle) {
        Phase::Committed => {
            *g = Phase::Committed;
            eprintln!("warning: interrupted after the outputs were committed; finishing");
            return;
        }
        Phase::Staging { dir, created_out } => {
            let _ = fs::remove_dir_all(&dir);
            if let Some(o) = created_out {
                let _ = fs::remove_dir(o);
            }
            eprintln!("error: interrupted; no outputs written");
        }
        Phase::Idle => eprintln!("error: interrupted"),
    }
    std::process::exit(INTERRUPTED_STATUS);
}

fn install_signal_handler() {
    HANDLER.call_once(|| {
        if let Err(e) = ctrlc::set_handler(on_signal) {
            eprintln!("warning: cannot handle interrupts ({e}): an interrupted command may leave its staging directory until the next one");
        }
    });
}

/// A relative output name: normal components only, not a staging directory.
fn check_name(name: &str) -> Result<(), CliError> {
    let p = Path::new(name);
    let ok = !name.is_empty()
        && !name.starts_with(STAGING_PREFIX)
        && p.components().all(|c| matches!(c, Component::Normal(_)));
    if ok {
        Ok(())
    } else {
        Err(CliError(format!(
            "invalid output name '{name}': expected a relative path without '..'"
        )))
    }
}

fn io_err<'a>(what: &str, path: &'a Path) -> impl Fn(std::io::Error) -> CliError + 'a {
    let what = what.to_string();
    move |e| CliError(format!("{what} {}: {e}", path.display()))
}

/// Sync a directory's entries; best effort (some file systems refuse).
fn sync_dir(dir: &Path) {
    if let Ok(f) = File::open(dir) {
        let _ = f.sync_all();
    }
}

/// An exclusive lock on `dir` itself, held until the file is dropped; `None`
/// where the file system has no locks (then commits are not serialised).
fn lock_dir(dir: &Path) -> Option<File> {
    let f = File::open(dir).ok()?;
    f.lock().ok()?;
    Some(f)
}

/// Rename the journal's staged files into `out` and remove its stale files,
/// sleeping `pause` before each (the test hook). Idempotent: a file no
/// longer staged was moved by an earlier attempt.
fn roll_forward(
    out: &Path,
    staging: &Path,
    j: &Journal,
    pause: Option<Duration>,
) -> Result<(), CliError> {
    let mut dirs = vec![out.to_path_buf()];
    for name in &j.put {
        check_name(name)?;
        if let Some(p) = pause {
            std::thread::sleep(p);
        }
        let src = staging.join(STAGED_FILES).join(name);
        let dst = out.join(name);
        match fs::symlink_metadata(&src) {
            Ok(_) => {
                if let Some(parent) = dst.parent() {
                    fs::create_dir_all(parent).map_err(io_err("cannot create", parent))?;
                    if !dirs.iter().any(|d| d == parent) {
                        dirs.push(parent.to_path_buf());
                    }
                }
                fs::rename(&src, &dst).map_err(io_err("cannot move into place", &dst))?;
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => return Err(io_err("cannot read", &src)(e)),
        }
    }
    for name in &j.remove {
        check_name(name)?;
        let p = out.join(name);
        if fs::symlink_metadata(&p).is_ok_and(|m| !m.is_dir()) {
            match fs::remove_file(&p) {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                    return Err(io_err("cannot remove the stale", &p)(e));
                }
                _ => {}
            }
        }
    }
    for d in &dirs {
        sync_dir(d);
    }
    Ok(())
}

/// Delete a staging directory whose set is in place: the journal first (so a
/// later recovery never repeats its removals), then the rest.
fn discard(staging: &Path) -> Result<(), std::io::Error> {
    match fs::remove_file(staging.join(JOURNAL)) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(e),
        _ => {}
    }
    fs::remove_dir_all(staging)
}

/// Finish or delete the staging directories of dead commands in `out`; the
/// caller holds the lock on `out`. Returns one line per directory handled.
fn recover_locked(out: &Path) -> Result<Vec<String>, CliError> {
    let entries = match fs::read_dir(out) {
        Ok(e) => e,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => return Err(io_err("cannot read", out)(e)),
    };
    let mut done = Vec::new();
    for entry in entries {
        let entry = entry.map_err(io_err("cannot read", out))?;
        let is_staging = entry
            .file_name()
            .to_str()
            .is_some_and(|n| n.starts_with(STAGING_PREFIX));
        if !is_staging || !entry.file_type().is_ok_and(|t| t.is_dir()) {
            continue;
        }
        let dir = entry.path();
        let Ok(handle) = File::open(&dir) else {
            continue;
        };
        match handle.try_lock() {
            Ok(()) => {}
            // Its command is running, or the file system cannot tell: leave it.
            Err(TryLockError::WouldBlock | TryLockError::Error(_)) => continue,
        }
        let journal = dir.join(JOURNAL);
        if journal.exists() {
            let text = fs::read_to_string(&journal).map_err(io_err("cannot read", &journal))?;
            let j: Journal = serde_json::from_str(&text).map_err(|e| {
                CliError(format!(
                    "{}: {e} (an interrupted commit whose journal cannot be read; move that directory away)",
                    journal.display()
                ))
            })?;
            roll_forward(out, &dir, &j, None)?;
            done.push(format!(
                "finished the interrupted commit of {} in {} ({} files)",
                dir.display(),
                out.display(),
                j.put.len()
            ));
            if let Err(e) = discard(&dir) {
                done.push(format!("cannot remove {}: {e}", dir.display()));
            }
        } else {
            fs::remove_dir_all(&dir).map_err(io_err("cannot remove", &dir))?;
            done.push(format!(
                "removed {} (the unfinished outputs of an interrupted command)",
                dir.display()
            ));
        }
    }
    Ok(done)
}

/// Finish or delete the staging directories that killed commands left in
/// `out` (see the module documentation). Returns one line per directory.
pub fn recover(out: &Path) -> Result<Vec<String>, CliError> {
    let _lock = lock_dir(out);
    recover_locked(out)
}

/// The output set of one command, staged in `OUT/.kestrel-staging-<pid>/`
/// and moved into `OUT` by [`Staging::commit`]. Dropped without a commit
/// (an error), it removes its staging directory, and `OUT` too if this
/// command created it and it is still empty.
pub struct Staging {
    out: PathBuf,
    dir: PathBuf,
    created_out: bool,
    /// The lock that marks the staging directory as alive.
    _alive: Option<File>,
    put: Vec<String>,
    remove: Vec<String>,
    /// The journal was written: the staging directory must survive an error.
    decided: bool,
}

impl Staging {
    /// Create `out` if needed, finish or delete what killed commands left in
    /// it, and create this command's staging directory.
    pub fn begin(out: &Path) -> Result<Staging, CliError> {
        let created_out = !out.exists();
        fs::create_dir_all(out).map_err(io_err("cannot create", out))?;
        let out_lock = lock_dir(out);
        for w in recover_locked(out)? {
            eprintln!("warning: {w}");
        }
        let dir = out.join(format!("{STAGING_PREFIX}{}", std::process::id()));
        // Before the staging directory exists: a signal never kills the
        // process by default while one does.
        install_signal_handler();
        {
            let mut g = phase();
            if !matches!(*g, Phase::Idle) {
                return Err(CliError(
                    "internal error: a second output set in one command".into(),
                ));
            }
            *g = Phase::Staging {
                dir: dir.clone(),
                created_out: created_out.then(|| out.to_path_buf()),
            };
        }
        let mut st = Staging {
            out: out.to_path_buf(),
            dir: dir.clone(),
            created_out,
            _alive: None,
            put: Vec::new(),
            remove: Vec::new(),
            decided: false,
        };
        fs::create_dir_all(dir.join(STAGED_FILES)).map_err(io_err("cannot create", &dir))?;
        st._alive = File::open(&dir).ok().filter(|f| f.try_lock().is_ok());
        drop(out_lock);
        Ok(st)
    }

    /// Where `name` will be once committed (for messages).
    pub fn target(&self, name: &str) -> PathBuf {
        self.out.join(name)
    }

    /// Write and sync the file `name` (relative to the output directory,
    /// e.g. `figures/table1.svg`) into the staging directory.
    pub fn add(&mut self, name: &str, content: impl AsRef<[u8]>) -> Result<(), CliError> {
        check_name(name)?;
        if self.put.iter().any(|p| p == name) {
            return Err(CliError(format!(
                "internal error: output {name} written twice"
            )));
        }
        let target = self.target(name);
        let path = self.dir.join(STAGED_FILES).join(name);
        // Under the phase lock, so an interrupt cannot remove the staging
        // directory while a file is created in it.
        let g = phase();
        if !matches!(*g, Phase::Staging { .. }) {
            return Err(CliError("interrupted".into()));
        }
        let write = || -> std::io::Result<()> {
            if let Some(parent) = path.parent() {
                fs::create_dir_all(parent)?;
            }
            let mut f = File::create(&path)?;
            f.write_all(content.as_ref())?;
            f.sync_all()
        };
        write().map_err(io_err("cannot write", &target))?;
        drop(g);
        self.remove.retain(|r| r != name);
        self.put.push(name.to_string());
        Ok(())
    }

    /// Mark `name` as part of the command's set though this run does not
    /// produce it (e.g. `errors.svg` without a reference): a file of that
    /// name left by an earlier run is removed at the commit, so the
    /// directory never mixes the new set with an old file.
    pub fn remove_stale(&mut self, name: &str) {
        if !self.put.iter().any(|p| p == name) && !self.remove.iter().any(|p| p == name) {
            self.remove.push(name.to_string());
        }
    }

    /// Check that every staged file can be moved into place.
    fn check_targets(&self) -> Result<(), CliError> {
        for name in &self.put {
            let target = self.target(name);
            if fs::symlink_metadata(&target).is_ok_and(|m| m.is_dir()) {
                return Err(CliError(format!(
                    "cannot write {}: it is a directory",
                    target.display()
                )));
            }
            let mut p = target.parent();
            while let Some(d) = p {
                if d == self.out {
                    break;
                }
                if fs::metadata(d).is_ok_and(|m| !m.is_dir()) {
                    return Err(CliError(format!(
                        "cannot write {}: {} is not a directory",
                        target.display(),
                        d.display()
                    )));
                }
                p = d.parent();
            }
        }
        Ok(())
    }

    /// Write and sync the journal: from here on the set is committed.
    fn write_journal(&self) -> Result<(), CliError> {
        let j = Journal {
            kestrel_commit: 1,
            put: self.put.clone(),
            remove: self.remove.clone(),
        };
        let text = serde_json::to_string_pretty(&j)?;
        let part = self.dir.join(format!("{JOURNAL}.part"));
        let write = || -> std::io::Result<()> {
            let mut f = File::create(&part)?;
            f.write_all(text.as_bytes())?;
            f.sync_all()?;
            sync_dir(&self.dir.join(STAGED_FILES));
            fs::rename(&part, self.dir.join(JOURNAL))?;
            sync_dir(&self.dir);
            Ok(())
        };
        write().map_err(io_err("cannot write the journal", &part))
    }

    /// Move every staged file into place (see the module documentation) and
    /// return their paths. An error before the journal is written leaves the
    /// old set; after it, the staging directory stays for the next command
    /// to finish, and the error says so.
    pub fn commit(mut self) -> Result<Vec<PathBuf>, CliError> {
        self.check_targets()?;
        let _out_lock = lock_dir(&self.out);
        // Commands killed since this one began: their sets go in first.
        for w in recover_locked(&self.out)? {
            eprintln!("warning: {w}");
        }
        let mut g = phase();
        if !matches!(*g, Phase::Staging { .. }) {
            return Err(CliError("interrupted".into()));
        }
        if let Err(e) = self.write_journal() {
            drop(g);
            return Err(e);
        }
        self.decided = true;
        let j = Journal {
            kestrel_commit: 1,
            put: std::mem::take(&mut self.put),
            remove: std::mem::take(&mut self.remove),
        };
        let pause = std::env::var(TEST_COMMIT_PAUSE_ENV)
            .ok()
            .and_then(|v| v.parse::<u64>().ok())
            .map(Duration::from_millis);
        if let Err(CliError(e)) = roll_forward(&self.out, &self.dir, &j, pause) {
            *g = Phase::Idle;
            drop(g);
            return Err(CliError(format!(
                "{e}; the complete new outputs are in {}: the next kestrel command writing to {} (or `kestrel recover --out {}`) moves them into place",
                self.dir.display(),
                self.out.display(),
                self.out.display()
            )));
        }
        COMMITTED.store(true, Ordering::SeqCst);
        *g = Phase::Committed;
        drop(g);
        if let Err(e) = discard(&self.dir) {
            eprintln!("warning: cannot remove {}: {e}", self.dir.display());
        }
        Ok(j.put.iter().map(|n| self.out.join(n)).collect())
    }
}

impl Drop for Staging {
    fn drop(&mut self) {
        // Under the phase lock: an interrupt now finds either the staging
        // directory to remove or nothing left to do.
        let mut g = phase();
        if matches!(*g, Phase::Staging { .. }) {
            *g = Phase::Idle;
        }
        if self.decided {
            return;
        }
        if let Err(e) = fs::remove_dir_all(&self.dir)
            && e.kind() != std::io::ErrorKind::NotFound
        {
            eprintln!("warning: cannot remove {}: {e}", self.dir.display());
        }
        if self.created_out {
            let _ = fs::remove_dir(&self.out);
        }
        drop(g);
    }
}

/// A progress bar on stderr, hidden when stderr is not a terminal or `quiet`.
pub fn progress(len: u64, what: &str, quiet: bool) -> ProgressBar {
    if quiet || !std::io::stderr().is_terminal() {
        return ProgressBar::hidden();
    }
    let pb = ProgressBar::new(len);
    if let Ok(style) =
        ProgressStyle::with_template("{msg:>18} [{bar:40}] {pos}/{len} {elapsed_precise}")
    {
        pb.set_style(style.progress_chars("=> "));
    }
    pb.set_message(what.to_string());
    pb
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("kestrel-output-{}-{name}", std::process::id()));
        let _ = fs::remove_dir_all(&d);
        d
    }

    fn entries(d: &Path) -> Vec<String> {
        let mut v: Vec<String> = fs::read_dir(d)
            .map(|r| {
                r.filter_map(Result::ok)
                    .map(|e| e.file_name().to_string_lossy().into_owned())
                    .collect()
            })
            .unwrap_or_default();
        v.sort();
        v
    }

    fn read(p: &Path) -> String {
        fs::read_to_string(p).unwrap_or_default()
    }

    // One test, so that the process-wide phase is never shared between
    // threads of the test harness.
    #[test]
    fn staging_commits_rolls_forward_and_cleans_up() {
        // A commit replaces the set, removes stale names, keeps other files.
        let d = tmp("commit");
        fs::create_dir_all(d.join("figures")).ok();
        fs::write(d.join("a.csv"), "old a").ok();
        fs::write(d.join("stale.svg"), "old stale").ok();
        fs::write(d.join("user.txt"), "mine").ok();
        let mut st = Staging::begin(&d).expect("begin");
        st.add("a.csv", "new a").expect("add");
        st.add("figures/f.svg", "new f").expect("add");
        st.remove_stale("stale.svg");
        assert_eq!(
            read(&d.join("a.csv")),
            "old a",
            "nothing moves before the commit"
        );
        let paths = st.commit().expect("commit");
        assert_eq!(paths.len(), 2);
        assert_eq!(read(&d.join("a.csv")), "new a");
        assert_eq!(read(&d.join("figures/f.svg")), "new f");
        assert_eq!(read(&d.join("user.txt")), "mine");
        assert!(!d.join("stale.svg").exists());
        assert_eq!(entries(&d), ["a.csv", "figures", "user.txt"]);
        // Reset the process-wide phase for the next parts.
        *phase() = Phase::Idle;
        COMMITTED.store(false, Ordering::SeqCst);

        // An error (drop without commit) leaves the old set and no staging;
        // an output directory this command created is removed again.
        let mut st = Staging::begin(&d).expect("begin");
        st.add("a.csv", "newer a").expect("add");
        drop(st);
        assert_eq!(read(&d.join("a.csv")), "new a");
        assert_eq!(entries(&d), ["a.csv", "figures", "user.txt"]);
        let fresh = tmp("fresh");
        drop(Staging::begin(&fresh).expect("begin"));
        assert!(!fresh.exists());

        // A target that is a directory fails before anything is decided.
        let mut st = Staging::begin(&d).expect("begin");
        st.add("figures", "not a dir").expect("add");
        assert!(st.commit().is_err());
        assert_eq!(entries(&d), ["a.csv", "figures", "user.txt"]);

        // A kill between two renames: the journal is rolled forward by the
        // next command; a staging directory without a journal is deleted.
        let dead = d.join(format!("{STAGING_PREFIX}999999999"));
        fs::create_dir_all(dead.join(STAGED_FILES).join("figures")).ok();
        fs::write(d.join("a.csv"), "killed a").ok(); // already moved
        fs::write(dead.join(STAGED_FILES).join("figures/f.svg"), "killed f").ok();
        fs::write(d.join("stale.svg"), "old stale").ok();
        let j = Journal {
            kestrel_commit: 1,
            put: vec!["a.csv".into(), "figures/f.svg".into()],
            remove: vec!["stale.svg".into()],
        };
        fs::write(
            dead.join(JOURNAL),
            serde_json::to_string(&j).unwrap_or_default(),
        )
        .ok();
        let unfinished = d.join(format!("{STAGING_PREFIX}999999998"));
        fs::create_dir_all(unfinished.join(STAGED_FILES)).ok();
        fs::write(unfinished.join(STAGED_FILES).join("a.csv"), "partial").ok();
        let done = recover(&d).expect("recover");
        assert_eq!(done.len(), 2, "{done:?}");
        assert_eq!(read(&d.join("a.csv")), "killed a");
        assert_eq!(read(&d.join("figures/f.svg")), "killed f");
        assert!(!d.join("stale.svg").exists());
        assert_eq!(entries(&d), ["a.csv", "figures", "user.txt"]);

        // A live command's staging directory (locked) is left alone.
        let live = d.join(format!("{STAGING_PREFIX}999999997"));
        fs::create_dir_all(&live).ok();
        let lock = File::open(&live).expect("open");
        lock.lock().expect("lock");
        assert!(recover(&d).expect("recover").is_empty());
        assert!(live.exists());
        drop(lock);
        assert_eq!(recover(&d).expect("recover").len(), 1);
        assert!(!live.exists());

        for bad in ["", "../x", "/abs", "a/../b", ".kestrel-staging-1"] {
            assert!(check_name(bad).is_err(), "{bad}");
        }
        fs::remove_dir_all(&d).ok();
    }
}
