//! Output helpers: a command's files staged and committed as one set,
//! progress bars, number formats.
//!
//! # Crash-safe outputs
//!
//! Every file a command writes into its output directory `OUT` (CSV, JSON,
//! plots, report pages, `figures/...`) is first written and synced into a
//! staging place, under the same relative name; nothing in `OUT` itself
//! changes while the command computes or writes. [`Staging::commit`] then
//! puts the set in place in one of two ways.
//!
//! **By exchange** (Linux, the normal case): the staging place is the
//! complete new output directory, built as a hidden sibling
//! `PARENT/.OUTNAME.kestrel-new-<pid>/` (`PARENT` and `OUTNAME` from `OUT`
//! with symbolic links resolved). At the commit, every entry of `OUT` that
//! the new set does not replace (the user's files, other commands' outputs,
//! sub-directories) is hard-linked into it, sub-directories recreated with
//! their permissions; the stale names of the command's set (see
//! [`Staging::remove_stale`]) are left out. Then one
//! `renameat2(RENAME_EXCHANGE)` swaps the two directories: at every instant
//! `OUT` is either the complete old set or the complete new one, and no
//! journal is needed to make it so. The old tree, now at the sibling's name,
//! is deleted: each of its entries is an old file of the command's set or a
//! link whose inode is in `OUT` too; an entry that is neither (a file
//! created or replaced in `OUT` while the new tree was filled) is moved into
//! `OUT` when its name is free there, otherwise the old tree is kept as
//! `PARENT/.OUTNAME.kestrel-old-<pid>/` with a warning that names it. Where
//! `OUT` does not exist yet, one rename (`RENAME_NOREPLACE`) creates it
//! whole. The exchange replaces the directory `OUT` itself: its permissions
//! are copied onto the new one (extended attributes and ACLs are not), and
//! another process whose working directory is inside `OUT`, or that watches
//! it, is left with the old directory, deleted; the files keep their inodes,
//! so files held open stay the same files.
//!
//! **By journal** (the fallback): the staging place is
//! `OUT/.kestrel-staging-<pid>/files/`. The commit writes the journal
//! `OUT/.kestrel-staging-<pid>/COMMIT` (JSON: `put`, the files to move into
//! place, and `remove`, the stale names to delete), syncs it, renames the
//! files into `OUT` one by one, removes the stale ones and deletes the
//! staging directory. These renames are not one atomic step: a `kill -9` (or
//! a power loss) between two leaves a mix in `OUT` *together with* the
//! journal, and every command writing to `OUT` first finishes such a journal
//! (rolls it forward), as does `kestrel recover --out OUT`. The journal is
//! used where an exchange would not leave `OUT` as it was or is not
//! possible: not Linux; the working directory inside `OUT` (the shell would
//! be left in the deleted old tree); `OUT` a mount point, or on a file
//! system that refuses the exchange (any error of the `renameat2` call,
//! which then changed nothing: `EINVAL`, `ENOSYS`, `EXDEV`, `EBUSY`...); no
//! room for the sibling (permissions in `PARENT`); `OUT` or one of its
//! sub-directories owned by another user or group; an entry of `OUT` that
//! cannot be hard-linked; more than [`MAX_CARRIED_ENTRIES`] entries to carry
//! over; a directory the set writes into that is a symbolic link in `OUT`;
//! a running command's staging directory in `OUT`. The exchange then falls
//! back at the commit, moving the staged files into the staging directory
//! first.
//!
//! Either way:
//!
//! - Until the exchange, or the journal, the old set is untouched: an error,
//!   SIGINT, SIGTERM or SIGHUP removes the staging place and leaves `OUT` as
//!   it was (exit 2 for errors, 130 for signals); `kill -9` leaves the
//!   hidden staging place, which the next command writing to `OUT` (or
//!   `kestrel recover`) deletes. A signal that can be caught during the
//!   commit waits for it.
//! - A dead command's sibling is deleted whole whichever it holds: before
//!   the exchange its uncommitted new tree, after it the old tree.
//! - A command never exits non-zero once its outputs are committed: later
//!   failures (deleting the old tree or the staging directory, printing) are
//!   warnings.
//! - A staging place is alive while its process holds an exclusive lock
//!   (`flock`) on it, so concurrent commands on one `OUT` leave each other's
//!   alone; commits into one `OUT` are serialised by a lock on `OUT` (taken
//!   again where an exchange replaced the directory while a command waited),
//!   the creation and the recovery of siblings by a lock on `PARENT`. Files
//!   in `OUT` that are not part of the command's set keep their content and
//!   their inode (hard links).

use std::collections::HashSet;
use std::ffi::{OsStr, OsString};
use std::fs::{self, File, Metadata, TryLockError};
use std::io::{IsTerminal, Write};
use std::path::{Component, Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Mutex, MutexGuard, Once, PoisonError};
use std::time::Duration;

use indicatif::{ProgressBar, ProgressStyle};
use serde::{Deserialize, Serialize};

use crate::CliError;

/// Name prefix of a staging directory (journal path) inside an output
/// directory; the process id of its owner follows.
pub const STAGING_PREFIX: &str = ".kestrel-staging-";
/// Infix of a new output tree beside the output directory:
/// `PARENT/.OUTNAME.kestrel-new-<pid>`.
pub const NEW_TREE_INFIX: &str = ".kestrel-new-";
/// Infix of an old output tree kept after an exchange because files in it
/// changed during the commit: `PARENT/.OUTNAME.kestrel-old-<pid>`. Never
/// deleted by kestrel.
pub const KEPT_TREE_INFIX: &str = ".kestrel-old-";
/// The journal inside a staging directory; once it exists the staged set is
/// committed and is rolled forward, never discarded.
pub const JOURNAL: &str = "COMMIT";
/// The folder of the staged files inside a staging directory.
pub const STAGED_FILES: &str = "files";
/// Most entries (files and directories) of an output directory that a
/// commit carries over into the new tree; with more, the journal path.
pub const MAX_CARRIED_ENTRIES: usize = 10_000;

/// Test hook: an environment variable naming milliseconds to sleep before
/// each step of a commit (each rename of the journal path; each hard link
/// carried over, the exchange and the deletion of the old tree), so that the
/// kill tests can stop a command inside the commit. Unset (always, outside
/// tests) it costs nothing.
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
    /// No staging place (yet, or any more after an error).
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
/// Why the last commit took the journal path instead of an exchange.
static FALLBACK: Mutex<Option<String>> = Mutex::new(None);

fn phase() -> MutexGuard<'static, Phase> {
    PHASE.lock().unwrap_or_else(PoisonError::into_inner)
}

/// Whether this process has committed its outputs; from then on it must not
/// exit non-zero (`main` turns later errors and panics into warnings).
pub fn committed() -> bool {
    COMMITTED.load(Ordering::SeqCst)
}

/// SIGINT, SIGTERM, SIGHUP: remove the staging place and exit 130; during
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

/// Enter the staging phase with `dir` as what an interrupt removes.
fn enter_staging(dir: &Path, created_out: Option<PathBuf>) -> Result<(), CliError> {
    let mut g = phase();
    if !matches!(*g, Phase::Idle) {
        return Err(CliError(
            "internal error: a second output set in one command".into(),
        ));
    }
    *g = Phase::Staging {
        dir: dir.to_path_buf(),
        created_out,
    };
    Ok(())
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

fn warn_all(lines: Vec<String>) {
    for w in lines {
        eprintln!("warning: {w}");
    }
}

/// Sync a directory's entries; best effort (some file systems refuse).
fn sync_dir(dir: &Path) {
    if let Ok(f) = File::open(dir) {
        let _ = f.sync_all();
    }
}

/// Sync every directory of a tree (symbolic links not followed).
fn sync_tree(dir: &Path) {
    if let Ok(rd) = fs::read_dir(dir) {
        for e in rd.flatten() {
            if e.file_type().is_ok_and(|t| t.is_dir()) {
                sync_tree(&e.path());
            }
        }
    }
    sync_dir(dir);
}

/// The test hook's pause, if set.
fn test_pause() -> Option<Duration> {
    std::env::var(TEST_COMMIT_PAUSE_ENV)
        .ok()
        .and_then(|v| v.parse::<u64>().ok())
        .map(Duration::from_millis)
}

fn sleep(pause: Option<Duration>) {
    if let Some(p) = pause {
        std::thread::sleep(p);
    }
}

#[cfg(unix)]
fn same_inode(a: &Metadata, b: &Metadata) -> bool {
    use std::os::unix::fs::MetadataExt;
    a.dev() == b.dev() && a.ino() == b.ino()
}

#[cfg(not(unix))]
fn same_inode(_: &Metadata, _: &Metadata) -> bool {
    true
}

#[cfg(unix)]
fn same_device(a: &Metadata, b: &Metadata) -> bool {
    use std::os::unix::fs::MetadataExt;
    a.dev() == b.dev()
}

#[cfg(not(unix))]
fn same_device(_: &Metadata, _: &Metadata) -> bool {
    false
}

#[cfg(unix)]
fn same_owner(a: &Metadata, b: &Metadata) -> bool {
    use std::os::unix::fs::MetadataExt;
    a.uid() == b.uid() && a.gid() == b.gid()
}

#[cfg(not(unix))]
fn same_owner(_: &Metadata, _: &Metadata) -> bool {
    false
}

/// The directory exchange and the rename that never replaces.
#[cfg(target_os = "linux")]
mod os {
    use std::path::Path;

    use rustix::fs::{CWD, RenameFlags, renameat_with};

    /// Whether this platform can exchange two directories.
    pub const EXCHANGE: bool = true;

    /// `renameat2(a, b, RENAME_EXCHANGE)`: one atomic step, or an error
    /// and nothing changed.
    pub fn exchange(a: &Path, b: &Path) -> std::io::Result<()> {
        Ok(renameat_with(CWD, a, CWD, b, RenameFlags::EXCHANGE)?)
    }

    /// `renameat2(a, b, RENAME_NOREPLACE)`: `AlreadyExists` where `b` exists.
    pub fn rename_noreplace(a: &Path, b: &Path) -> std::io::Result<()> {
        Ok(renameat_with(CWD, a, CWD, b, RenameFlags::NOREPLACE)?)
    }
}

/// No exchange: every commit takes the journal path.
#[cfg(not(target_os = "linux"))]
mod os {
    use std::path::Path;

    /// Whether this platform can exchange two directories.
    pub const EXCHANGE: bool = false;

    fn unsupported() -> std::io::Error {
        std::io::Error::new(
            std::io::ErrorKind::Unsupported,
            "no directory exchange on this platform",
        )
    }

    pub fn exchange(_: &Path, _: &Path) -> std::io::Result<()> {
        Err(unsupported())
    }

    pub fn rename_noreplace(_: &Path, _: &Path) -> std::io::Result<()> {
        Err(unsupported())
    }
}

/// An exclusive lock on `dir` itself, held until the file is dropped; `None`
/// where the file system has no locks (then commits are not serialised).
/// Where the directory was exchanged while this process waited, the lock is
/// taken again on the directory now at that path.
fn lock_dir(dir: &Path) -> Option<File> {
    for _ in 0..64 {
        let f = File::open(dir).ok()?;
        f.lock().ok()?;
        match (f.metadata(), fs::metadata(dir)) {
            (Ok(a), Ok(b)) if same_inode(&a, &b) => return Some(f),
            (Ok(_), Ok(_)) => {}
            _ => return None,
        }
    }
    None
}

/// Whether `dir` is locked by a live process.
fn locked(dir: &Path) -> bool {
    File::open(dir).is_ok_and(|h| matches!(h.try_lock(), Err(TryLockError::WouldBlock)))
}

/// The name of a working directory of kestrel's (a staging directory
/// `.kestrel-staging-<pid>`, a nested output directory's new tree
/// `.NAME.kestrel-new-<pid>`), never part of an output set.
fn is_work_dir(name: &OsStr) -> bool {
    let b = name.as_encoded_bytes();
    let pid = |rest: &[u8]| !rest.is_empty() && rest.iter().all(u8::is_ascii_digit);
    if let Some(rest) = b.strip_prefix(STAGING_PREFIX.as_bytes()) {
        return pid(rest);
    }
    b.starts_with(b".")
        && b.windows(NEW_TREE_INFIX.len())
            .rposition(|w| w == NEW_TREE_INFIX.as_bytes())
            .is_some_and(|i| i > 0 && pid(&b[i + NEW_TREE_INFIX.len()..]))
}

/// An output directory's place: its real parent and its name there.
#[derive(Debug, Clone)]
struct Site {
    /// The parent directory, symbolic links resolved.
    parent: PathBuf,
    /// The output directory's name in `parent`.
    name: OsString,
    /// `parent/name`.
    out: PathBuf,
}

impl Site {
    /// `out`'s place, without creating anything; `None` where it has none
    /// (`/`, a path ending in `..`, a missing parent, a dangling link).
    fn locate(out: &Path) -> Option<Site> {
        let (parent, name) = if fs::symlink_metadata(out).is_ok() {
            let real = fs::canonicalize(out).ok()?;
            (
                real.parent()?.to_path_buf(),
                real.file_name()?.to_os_string(),
            )
        } else {
            let mut comps: Vec<Component> = out.components().collect();
            let Some(Component::Normal(name)) = comps.pop() else {
                return None;
            };
            let parent: PathBuf = comps.iter().collect();
            let parent = if parent.as_os_str().is_empty() {
                PathBuf::from(".")
            } else {
                parent
            };
            (fs::canonicalize(parent).ok()?, name.to_os_string())
        };
        Some(Site {
            out: parent.join(&name),
            parent,
            name,
        })
    }

    /// Whether a commit may exchange this output directory (see the module
    /// documentation for why not).
    fn exchangeable(&self) -> bool {
        if !os::EXCHANGE {
            return false;
        }
        if let Ok(cwd) = std::env::current_dir().and_then(fs::canonicalize)
            && cwd.starts_with(&self.out)
        {
            return false;
        }
        match (fs::symlink_metadata(&self.out), fs::metadata(&self.parent)) {
            (Ok(o), Ok(p)) => o.is_dir() && same_device(&o, &p),
            (Err(e), Ok(_)) => e.kind() == std::io::ErrorKind::NotFound,
            _ => false,
        }
    }

    /// `PARENT/.OUTNAME<infix><pid>`.
    fn sibling(&self, infix: &str, pid: u32) -> PathBuf {
        let mut n = OsString::from(".");
        n.push(&self.name);
        n.push(infix);
        n.push(pid.to_string());
        self.parent.join(n)
    }

    /// Whether `entry` (a name in `parent`) is a new tree of this output
    /// directory.
    fn is_new_tree(&self, entry: &OsStr) -> bool {
        let mut prefix = b".".to_vec();
        prefix.extend_from_slice(self.name.as_encoded_bytes());
        prefix.extend_from_slice(NEW_TREE_INFIX.as_bytes());
        entry
            .as_encoded_bytes()
            .strip_prefix(prefix.as_slice())
            .is_some_and(|pid| !pid.is_empty() && pid.iter().all(u8::is_ascii_digit))
    }
}

/// Delete the new trees beside the output directory that no live command
/// holds (except `own`); the caller holds the lock on the parent. Whatever
/// such a tree holds goes: before its exchange the uncommitted new set,
/// after it the old one. One line per tree.
fn recover_trees(site: &Site, own: Option<&Path>) -> Vec<String> {
    let Ok(entries) = fs::read_dir(&site.parent) else {
        return Vec::new();
    };
    let mut done = Vec::new();
    for e in entries.flatten() {
        let dir = e.path();
        if !site.is_new_tree(&e.file_name())
            || !e.file_type().is_ok_and(|t| t.is_dir())
            || own.is_some_and(|o| o == dir)
        {
            continue;
        }
        let Ok(handle) = File::open(&dir) else {
            continue;
        };
        // Its command is running, or the file system cannot tell: leave it.
        if handle.try_lock().is_err() {
            continue;
        }
        match fs::remove_dir_all(&dir) {
            Ok(()) => done.push(format!(
                "removed {} (left by an interrupted command: its unfinished new outputs, or the old ones it had replaced)",
                dir.display()
            )),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
            Err(e) => done.push(format!("cannot remove {}: {e}", dir.display())),
        }
    }
    done
}

/// [`recover_trees`] beside `out`, under the lock on its parent.
fn recover_beside(out: &Path, own: Option<&Path>) {
    if let Some(site) = Site::locate(out) {
        let _lock = lock_dir(&site.parent);
        warn_all(recover_trees(&site, own));
    }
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
        sleep(pause);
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
fn recover_staging(out: &Path) -> Result<Vec<String>, CliError> {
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

/// Finish or delete what killed commands left in `out` (journals rolled
/// forward, staging directories in it and new trees beside it deleted; see
/// the module documentation). Returns one line per directory.
pub fn recover(out: &Path) -> Result<Vec<String>, CliError> {
    let mut done = Vec::new();
    if out.is_dir() {
        let _lock = lock_dir(out);
        done = recover_staging(out)?;
    }
    if let Some(site) = Site::locate(out) {
        let _lock = lock_dir(&site.parent);
        done.extend(recover_trees(&site, None));
    }
    Ok(done)
}

/// The command's set, as relative paths.
struct Names {
    put: HashSet<PathBuf>,
    remove: HashSet<PathBuf>,
}

impl Names {
    fn new(put: &[String], remove: &[String]) -> Names {
        Names {
            put: put.iter().map(PathBuf::from).collect(),
            remove: remove.iter().map(PathBuf::from).collect(),
        }
    }

    fn contains(&self, r: &Path) -> bool {
        self.put.contains(r) || self.remove.contains(r)
    }
}

/// Hard-link into the new tree `new` every entry of `old/rel` (the output
/// directory) that the command's set does not replace, recreating
/// directories with their permissions. `Err` says why an exchange would not
/// leave the output directory as it was (the commit then takes the journal
/// path); nothing in `old` changes either way.
fn carry_over(
    old: &Path,
    new: &Path,
    rel: &Path,
    names: &Names,
    budget: &mut usize,
    pause: Option<Duration>,
) -> Result<(), String> {
    let here = old.join(rel);
    let rd = fs::read_dir(&here).map_err(|e| format!("cannot read {}: {e}", here.display()))?;
    for e in rd {
        let e = e.map_err(|e| format!("cannot read {}: {e}", here.display()))?;
        let name = e.file_name();
        let r = rel.join(&name);
        let (src, dst) = (old.join(&r), new.join(&r));
        let ft = e
            .file_type()
            .map_err(|e| format!("cannot read {}: {e}", src.display()))?;
        if ft.is_dir() && is_work_dir(&name) {
            if locked(&src) {
                return Err(format!(
                    "{} belongs to a running kestrel command",
                    src.display()
                ));
            }
            // A dead command's leftover: it goes with the old tree.
            continue;
        }
        *budget = budget
            .checked_sub(1)
            .ok_or_else(|| format!("more than {MAX_CARRIED_ENTRIES} entries to carry over"))?;
        if ft.is_dir() {
            let m = fs::symlink_metadata(&src)
                .map_err(|e| format!("cannot read {}: {e}", src.display()))?;
            match fs::symlink_metadata(&dst) {
                Ok(d) if d.is_dir() => {}
                Ok(_) => return Err(format!("{} is a directory", src.display())),
                Err(_) => fs::create_dir(&dst)
                    .map_err(|e| format!("cannot create {}: {e}", dst.display()))?,
            }
            let d = fs::symlink_metadata(&dst)
                .map_err(|e| format!("cannot read {}: {e}", dst.display()))?;
            if !same_owner(&m, &d) {
                return Err(format!(
                    "{} has another owner or group than this command's files",
                    src.display()
                ));
            }
            carry_over(old, new, &r, names, budget, pause)?;
            fs::set_permissions(&dst, m.permissions())
                .map_err(|e| format!("cannot set the permissions of {}: {e}", dst.display()))?;
            continue;
        }
        if names.contains(&r) {
            continue;
        }
        if fs::symlink_metadata(&dst).is_ok() {
            // A symbolic link (to a directory the set writes into).
            return Err(format!(
                "{} is not a directory, and the new set has files under it",
                src.display()
            ));
        }
        sleep(pause);
        fs::hard_link(&src, &dst)
            .map_err(|e| format!("cannot link {} into the new tree: {e}", src.display()))?;
    }
    Ok(())
}

/// After an exchange: empty the old tree `old/rel` of the command's old set
/// and of the links whose inode is in `out` too; move into `out` what is in
/// neither (created in the output directory while the new tree was filled)
/// where its name is free there. What could not be settled (a file
/// replaced meanwhile, an error) is pushed onto `left`.
fn settle(old: &Path, out: &Path, rel: &Path, names: &Names, left: &mut Vec<PathBuf>) {
    let Ok(rd) = fs::read_dir(old.join(rel)) else {
        left.push(rel.to_path_buf());
        return;
    };
    for e in rd.flatten() {
        let name = e.file_name();
        let r = rel.join(&name);
        let (src, dst) = (old.join(&r), out.join(&r));
        let Ok(m) = fs::symlink_metadata(&src) else {
            continue;
        };
        let there = fs::symlink_metadata(&dst);
        let ok = if m.is_dir() && is_work_dir(&name) {
            fs::remove_dir_all(&src).is_ok()
        } else if m.is_dir() {
            match there {
                Ok(d) if d.is_dir() => {
                    settle(old, out, &r, names, left);
                    // Not empty: what is left there is on `left` already.
                    let _ = fs::remove_dir(&src);
                    true
                }
                Ok(_) => false,
                Err(_) => os::rename_noreplace(&src, &dst).is_ok(),
            }
        } else if names.contains(&r) {
            fs::remove_file(&src).is_ok()
        } else {
            match there {
                Ok(d) if same_inode(&m, &d) => fs::remove_file(&src).is_ok(),
                Ok(_) => false,
                Err(_) => os::rename_noreplace(&src, &dst).is_ok(),
            }
        };
        if !ok {
            left.push(r);
        }
    }
}

/// The output set of one command, staged beside or inside `OUT` and put in
/// place by [`Staging::commit`] (see the module documentation). Dropped
/// without a commit (an error), it removes its staging place, and `OUT` too
/// if this command created it and it is still empty.
pub struct Staging {
    /// The output directory as given (messages, returned paths).
    out: PathBuf,
    /// Where the exchange happens; `None` on the journal path.
    site: Option<Site>,
    /// What an error removes: the new tree, or the staging directory.
    dir: PathBuf,
    /// Where the staged files are: the new tree itself, or `dir/files`.
    files: PathBuf,
    created_out: bool,
    /// The lock that marks the staging place as alive.
    _alive: Option<File>,
    put: Vec<String>,
    remove: Vec<String>,
    /// The set is in place, or its journal was written: the staging place
    /// must survive an error.
    decided: bool,
}

impl Staging {
    /// Finish or delete what killed commands left in and beside `out`, and
    /// create this command's staging place: the new tree beside `out` where
    /// the commit can exchange it, else a staging directory in `out` (which
    /// is created if needed).
    pub fn begin(out: &Path) -> Result<Staging, CliError> {
        Self::begin_with(out, true)
    }

    /// [`Staging::begin`]; `exchange: false` takes the journal path.
    fn begin_with(out: &Path, exchange: bool) -> Result<Staging, CliError> {
        // Before the staging place exists: a signal never kills the process
        // by default while one does.
        install_signal_handler();
        if exchange && os::EXCHANGE {
            if fs::symlink_metadata(out).is_err()
                && let Some(p) = out.parent().filter(|p| !p.as_os_str().is_empty())
            {
                // The journal path reports a failure.
                let _ = fs::create_dir_all(p);
            }
            if let Some(site) = Site::locate(out).filter(Site::exchangeable)
                && let Some(st) = Self::begin_exchange(out, site)?
            {
                return Ok(st);
            }
        }
        Self::begin_journal(out)
    }

    /// The new tree `PARENT/.OUTNAME.kestrel-new-<pid>/`; `None` where it
    /// cannot be created (then the journal path).
    fn begin_exchange(out: &Path, site: Site) -> Result<Option<Staging>, CliError> {
        // Absent where the output directory does not exist yet.
        let out_lock = lock_dir(&site.out);
        if site.out.is_dir() {
            warn_all(recover_staging(&site.out)?);
        }
        let parent_lock = lock_dir(&site.parent);
        warn_all(recover_trees(&site, None));
        let tree = site.sibling(NEW_TREE_INFIX, std::process::id());
        enter_staging(&tree, None)?;
        if fs::create_dir(&tree).is_err() {
            *phase() = Phase::Idle;
            return Ok(None);
        }
        let alive = File::open(&tree).ok().filter(|f| f.try_lock().is_ok());
        drop(parent_lock);
        drop(out_lock);
        Ok(Some(Staging {
            out: out.to_path_buf(),
            site: Some(site),
            files: tree.clone(),
            dir: tree,
            created_out: false,
            _alive: alive,
            put: Vec::new(),
            remove: Vec::new(),
            decided: false,
        }))
    }

    /// The staging directory `OUT/.kestrel-staging-<pid>/`.
    fn begin_journal(out: &Path) -> Result<Staging, CliError> {
        let created_out = !out.exists();
        fs::create_dir_all(out).map_err(io_err("cannot create", out))?;
        let out_lock = lock_dir(out);
        warn_all(recover_staging(out)?);
        recover_beside(out, None);
        let dir = out.join(format!("{STAGING_PREFIX}{}", std::process::id()));
        enter_staging(&dir, created_out.then(|| out.to_path_buf()))?;
        let mut st = Staging {
            out: out.to_path_buf(),
            site: None,
            files: dir.join(STAGED_FILES),
            dir: dir.clone(),
            created_out,
            _alive: None,
            put: Vec::new(),
            remove: Vec::new(),
            decided: false,
        };
        fs::create_dir_all(&st.files).map_err(io_err("cannot create", &dir))?;
        st._alive = File::open(&dir).ok().filter(|f| f.try_lock().is_ok());
        drop(out_lock);
        Ok(st)
    }

    /// Where `name` will be once committed (for messages).
    pub fn target(&self, name: &str) -> PathBuf {
        self.out.join(name)
    }

    /// Write and sync the file `name` (relative to the output directory,
    /// e.g. `figures/table1.svg`) into the staging place.
    pub fn add(&mut self, name: &str, content: impl AsRef<[u8]>) -> Result<(), CliError> {
        check_name(name)?;
        if self.put.iter().any(|p| p == name) {
            return Err(CliError(format!(
                "internal error: output {name} written twice"
            )));
        }
        let target = self.target(name);
        let path = self.files.join(name);
        // Under the phase lock, so an interrupt cannot remove the staging
        // place while a file is created in it.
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
            sync_tree(&self.files);
            fs::rename(&part, self.dir.join(JOURNAL))?;
            sync_dir(&self.dir);
            Ok(())
        };
        write().map_err(io_err("cannot write the journal", &part))
    }

    /// Put the staged set in place (see the module documentation) and
    /// return the paths of its files. An error before the exchange, or
    /// before the journal is written, leaves the old set; after the journal,
    /// the staging directory stays for the next command to finish, and the
    /// error says so.
    pub fn commit(self) -> Result<Vec<PathBuf>, CliError> {
        self.check_targets()?;
        let pause = test_pause();
        if let Some(site) = self.site.clone() {
            return self.commit_exchange(&site, pause);
        }
        let out_lock = lock_dir(&self.out);
        // Commands killed since this one began: their sets go in first.
        warn_all(recover_staging(&self.out)?);
        recover_beside(&self.out, None);
        let g = phase();
        self.commit_journal(g, out_lock, pause)
    }

    /// The exchange, or the journal path where it cannot be done.
    fn commit_exchange(
        mut self,
        site: &Site,
        pause: Option<Duration>,
    ) -> Result<Vec<PathBuf>, CliError> {
        let mut out_lock = lock_dir(&site.out);
        if site.out.is_dir() {
            warn_all(recover_staging(&site.out)?);
        }
        {
            let _parent_lock = lock_dir(&site.parent);
            warn_all(recover_trees(site, Some(&self.dir)));
        }
        let mut g = phase();
        if !matches!(*g, Phase::Staging { .. }) {
            return Err(CliError("interrupted".into()));
        }
        let names = Names::new(&self.put, &self.remove);
        let why = match self.swap_in(site, &names, &mut out_lock, pause) {
            Ok(replaced) => {
                self.decided = true;
                COMMITTED.store(true, Ordering::SeqCst);
                *g = Phase::Committed;
                drop(g);
                // The new tree is the output directory now: its lock would
                // hold off the next command's lock on the output directory.
                self._alive = None;
                if replaced {
                    sleep(pause);
                    self.delete_old_tree(site, &names);
                }
                drop(out_lock);
                return Ok(self.put.iter().map(|n| self.out.join(n)).collect());
            }
            Err(why) => why,
        };
        // The journal path, with the staged files moved into a staging
        // directory in the output directory.
        *FALLBACK.lock().unwrap_or_else(PoisonError::into_inner) = Some(why);
        self.move_to_journal(&mut g)?;
        if out_lock.is_none() {
            out_lock = lock_dir(&self.out);
        }
        self.commit_journal(g, out_lock, pause)
    }

    /// Fill the new tree and exchange it with the output directory (or
    /// rename it there, where there is none): `Ok(true)` with the old tree
    /// at the new tree's name, `Ok(false)` where there was no old tree,
    /// `Err` (why not) with the output directory untouched.
    fn swap_in(
        &mut self,
        site: &Site,
        names: &Names,
        out_lock: &mut Option<File>,
        pause: Option<Duration>,
    ) -> Result<bool, String> {
        if fs::symlink_metadata(&site.out).is_err() {
            sync_tree(&self.dir);
            sleep(pause);
            match os::rename_noreplace(&self.dir, &site.out) {
                Ok(()) => {
                    sync_dir(&site.parent);
                    return Ok(false);
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    // Created meanwhile: exchange with it as below.
                    *out_lock = lock_dir(&site.out);
                    warn_all(recover_staging(&site.out).map_err(|e| e.0)?);
                }
                Err(e) => return Err(format!("cannot rename to {}: {e}", site.out.display())),
            }
        }
        let old = fs::symlink_metadata(&site.out)
            .map_err(|e| format!("cannot read {}: {e}", site.out.display()))?;
        let new = fs::symlink_metadata(&self.dir)
            .map_err(|e| format!("cannot read {}: {e}", self.dir.display()))?;
        if !old.is_dir() {
            return Err(format!("{} is not a directory", site.out.display()));
        }
        if !same_owner(&old, &new) {
            return Err(format!(
                "{} has another owner or group than this command's files",
                site.out.display()
            ));
        }
        let mut budget = MAX_CARRIED_ENTRIES;
        carry_over(
            &site.out,
            &self.dir,
            Path::new(""),
            names,
            &mut budget,
            pause,
        )?;
        fs::set_permissions(&self.dir, old.permissions())
            .map_err(|e| format!("cannot set the permissions of {}: {e}", self.dir.display()))?;
        sync_tree(&self.dir);
        sleep(pause);
        os::exchange(&self.dir, &site.out).map_err(|e| {
            format!(
                "cannot exchange {} with {}: {e}",
                self.dir.display(),
                site.out.display()
            )
        })?;
        sync_dir(&site.parent);
        Ok(true)
    }

    /// Delete the old tree (at the new tree's name since the exchange), or
    /// keep it with a warning where files in it changed during the commit.
    fn delete_old_tree(&self, site: &Site, names: &Names) {
        let mut left = Vec::new();
        settle(&self.dir, &site.out, Path::new(""), names, &mut left);
        if left.is_empty() {
            if let Err(e) = fs::remove_dir_all(&self.dir)
                && e.kind() != std::io::ErrorKind::NotFound
            {
                eprintln!(
                    "warning: cannot remove the replaced outputs in {}: {e}",
                    self.dir.display()
                );
            }
            sync_dir(&site.parent);
            return;
        }
        let kept = site.sibling(KEPT_TREE_INFIX, std::process::id());
        let kept = if os::rename_noreplace(&self.dir, &kept).is_ok() {
            kept
        } else {
            self.dir.clone()
        };
        let shown: Vec<String> = left
            .iter()
            .take(5)
            .map(|p| p.display().to_string())
            .collect();
        eprintln!(
            "warning: kept the replaced outputs' directory {}: {} of its entries changed in {} while the new outputs were put in place ({}{}); compare them with {} and delete it",
            kept.display(),
            left.len(),
            self.out.display(),
            shown.join(", "),
            if left.len() > shown.len() {
                ", ..."
            } else {
                ""
            },
            self.out.display()
        );
    }

    /// Move the staged files from the new tree into a staging directory in
    /// the output directory (created if needed) for the journal path, and
    /// delete the new tree. The caller holds the phase lock.
    fn move_to_journal(&mut self, g: &mut MutexGuard<'static, Phase>) -> Result<(), CliError> {
        let created_out = !self.out.exists();
        fs::create_dir_all(&self.out).map_err(io_err("cannot create", &self.out))?;
        let dir = self
            .out
            .join(format!("{STAGING_PREFIX}{}", std::process::id()));
        let files = dir.join(STAGED_FILES);
        let mut alive = None;
        let mut moved = || -> Result<(), CliError> {
            fs::create_dir_all(&files).map_err(io_err("cannot create", &files))?;
            alive = File::open(&dir).ok().filter(|f| f.try_lock().is_ok());
            for name in &self.put {
                let (src, dst) = (self.files.join(name), files.join(name));
                if let Some(p) = dst.parent() {
                    fs::create_dir_all(p).map_err(io_err("cannot create", p))?;
                }
                if fs::rename(&src, &dst).is_err() {
                    // Another file system (a bind mount): copy and sync.
                    fs::copy(&src, &dst)
                        .and_then(|_| File::open(&dst)?.sync_all())
                        .map_err(io_err("cannot write", &dst))?;
                }
            }
            Ok(())
        };
        if let Err(e) = moved() {
            let _ = fs::remove_dir_all(&dir);
            if created_out {
                let _ = fs::remove_dir(&self.out);
            }
            return Err(e);
        }
        let tree = std::mem::replace(&mut self.dir, dir.clone());
        self.files = files;
        self._alive = alive;
        self.site = None;
        self.created_out = created_out;
        **g = Phase::Staging {
            dir,
            created_out: created_out.then(|| self.out.clone()),
        };
        if let Err(e) = fs::remove_dir_all(&tree)
            && e.kind() != std::io::ErrorKind::NotFound
        {
            eprintln!("warning: cannot remove {}: {e}", tree.display());
        }
        Ok(())
    }

    /// The journal path: write the journal, then rename the files into
    /// place. The caller holds the lock on the output directory (`_out_lock`)
    /// and the phase lock `g`.
    fn commit_journal(
        mut self,
        mut g: MutexGuard<'static, Phase>,
        _out_lock: Option<File>,
        pause: Option<Duration>,
    ) -> Result<Vec<PathBuf>, CliError> {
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
        // place to remove or nothing left to do.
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

    /// Reset the process-wide phase after a commit.
    fn reset() {
        *phase() = Phase::Idle;
        COMMITTED.store(false, Ordering::SeqCst);
    }

    fn fallback() -> Option<String> {
        FALLBACK
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .take()
    }

    fn meta(p: &Path) -> Metadata {
        fs::symlink_metadata(p).expect("metadata")
    }

    // One test, so that the process-wide phase is never shared between
    // threads of the test harness.
    #[test]
    fn staging_commits_rolls_forward_and_cleans_up() {
        // An exchange (on Linux) replaces the set, removes stale names and
        // keeps other files, as the same inodes; nothing is left beside.
        let base = tmp("commit");
        let d = base.join("out");
        fs::create_dir_all(d.join("figures")).ok();
        fs::write(d.join("a.csv"), "old a").ok();
        fs::write(d.join("stale.svg"), "old stale").ok();
        fs::write(d.join("user.txt"), "mine").ok();
        fs::write(d.join("figures/user.svg"), "my figure").ok();
        let user = meta(&d.join("user.txt"));
        let out_before = meta(&d);
        let mut st = Staging::begin(&d).expect("begin");
        let tree = format!(".out{NEW_TREE_INFIX}{}", std::process::id());
        if os::EXCHANGE {
            assert!(st.site.is_some());
            assert_eq!(entries(&base), [tree.as_str(), "out"]);
        }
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
        assert_eq!(entries(&d.join("figures")), ["f.svg", "user.svg"]);
        assert_eq!(entries(&base), ["out"]);
        if os::EXCHANGE {
            assert_eq!(fallback(), None);
            assert!(same_inode(&user, &meta(&d.join("user.txt"))));
            assert!(!same_inode(&out_before, &meta(&d)), "exchanged");
            assert_eq!(
                meta(&d).permissions(),
                out_before.permissions(),
                "the permissions carried over"
            );
        }
        reset();

        // An error (drop without commit) leaves the old set and no staging;
        // an output directory this command created is removed again.
        let mut st = Staging::begin(&d).expect("begin");
        st.add("a.csv", "newer a").expect("add");
        drop(st);
        assert_eq!(read(&d.join("a.csv")), "new a");
        assert_eq!(entries(&d), ["a.csv", "figures", "user.txt"]);
        assert_eq!(entries(&base), ["out"]);
        let fresh = base.join("fresh");
        drop(Staging::begin(&fresh).expect("begin"));
        assert!(!fresh.exists());
        assert_eq!(entries(&base), ["out"]);

        // A first commit into an absent directory creates it whole.
        let first = base.join("first");
        let mut st = Staging::begin(&first).expect("begin");
        st.add("x.csv", "x").expect("add");
        st.commit().expect("commit");
        assert_eq!(read(&first.join("x.csv")), "x");
        assert_eq!(entries(&base), ["first", "out"]);
        reset();

        // A target that is a directory fails before anything is decided.
        let mut st = Staging::begin(&d).expect("begin");
        st.add("figures", "not a dir").expect("add");
        assert!(st.commit().is_err());
        assert_eq!(entries(&d), ["a.csv", "figures", "user.txt"]);
        assert_eq!(entries(&base), ["first", "out"]);
        reset();

        // A running command's staging directory in the output directory:
        // the exchange would take it away from under that command, so the
        // commit takes the journal path.
        let live = d.join(format!("{STAGING_PREFIX}999999997"));
        fs::create_dir_all(&live).ok();
        let lock = File::open(&live).expect("open");
        lock.lock().expect("lock");
        let mut st = Staging::begin(&d).expect("begin");
        st.add("a.csv", "newer a").expect("add");
        st.commit().expect("commit");
        if os::EXCHANGE {
            let why = fallback().unwrap_or_default();
            assert!(why.contains("running kestrel command"), "{why}");
        }
        assert_eq!(read(&d.join("a.csv")), "newer a");
        assert_eq!(
            entries(&d),
            [".kestrel-staging-999999997", "a.csv", "figures", "user.txt"]
        );
        assert!(same_inode(&user, &meta(&d.join("user.txt"))));
        assert_eq!(entries(&base), ["first", "out"]);
        reset();
        // Left alone while it is locked, deleted once its command is dead.
        assert!(recover(&d).expect("recover").is_empty());
        drop(lock);
        assert_eq!(recover(&d).expect("recover").len(), 1);
        assert!(!live.exists());

        // The journal path by choice: a kill between two renames leaves the
        // journal, rolled forward by the next command; a staging directory
        // without a journal is deleted, and so is a dead new tree beside.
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
        let dead_tree = base.join(format!(".out{NEW_TREE_INFIX}999999996"));
        fs::create_dir_all(dead_tree.join("figures")).ok();
        fs::write(dead_tree.join("a.csv"), "uncommitted or replaced").ok();
        let mut st = Staging::begin_with(&d, false).expect("begin");
        assert!(st.site.is_none());
        assert_eq!(read(&d.join("figures/f.svg")), "killed f", "rolled forward");
        assert!(!dead_tree.exists());
        assert_eq!(entries(&base), ["first", "out"]);
        assert_eq!(
            entries(&d),
            [
                format!("{STAGING_PREFIX}{}", std::process::id()).as_str(),
                "a.csv",
                "figures",
                "user.txt"
            ]
        );
        st.add("a.csv", "journal a").expect("add");
        st.remove_stale("figures/f.svg");
        st.commit().expect("commit");
        assert_eq!(read(&d.join("a.csv")), "journal a");
        assert_eq!(entries(&d), ["a.csv", "figures", "user.txt"]);
        assert_eq!(entries(&d.join("figures")), ["user.svg"]);
        reset();
        // `recover` alone, on what a killed journal commit left.
        fs::create_dir_all(dead.join(STAGED_FILES)).ok();
        fs::write(dead.join(STAGED_FILES).join("a.csv"), "killed a").ok();
        let j = Journal {
            kestrel_commit: 1,
            put: vec!["a.csv".into()],
            remove: vec![],
        };
        fs::write(
            dead.join(JOURNAL),
            serde_json::to_string(&j).unwrap_or_default(),
        )
        .ok();
        fs::create_dir_all(&dead_tree).ok();
        let done = recover(&d).expect("recover");
        assert_eq!(done.len(), 2, "{done:?}");
        assert_eq!(read(&d.join("a.csv")), "killed a");
        assert_eq!(entries(&d), ["a.csv", "figures", "user.txt"]);
        assert_eq!(entries(&base), ["first", "out"]);
        // Beside an absent output directory too.
        fs::create_dir_all(base.join(format!(".gone{NEW_TREE_INFIX}1"))).ok();
        assert_eq!(recover(&base.join("gone")).expect("recover").len(), 1);
        assert_eq!(entries(&base), ["first", "out"]);

        for bad in ["", "../x", "/abs", "a/../b", ".kestrel-staging-1"] {
            assert!(check_name(bad).is_err(), "{bad}");
        }
        fs::remove_dir_all(&base).ok();
    }

    /// Carrying over refuses what an exchange would change; the old tree's
    /// deletion keeps what changed in the output directory meanwhile.
    #[cfg(target_os = "linux")]
    #[test]
    fn carry_over_and_settle() {
        let base = tmp("settle");
        let (old, new) = (base.join("old"), base.join("new"));
        fs::create_dir_all(old.join("sub")).ok();
        fs::create_dir_all(new.join("figs")).ok();
        fs::create_dir_all(base.join("elsewhere")).ok();
        fs::write(old.join("a.csv"), "old a").ok();
        fs::write(old.join("user.txt"), "mine").ok();
        fs::write(old.join("sub/more.txt"), "more").ok();
        fs::write(new.join("figs/f.svg"), "new f").ok();
        fs::write(new.join("a.csv"), "new a").ok();
        let names = Names::new(&["a.csv".into(), "figs/f.svg".into()], &[]);
        // A symbolic link where the set has a directory.
        std::os::unix::fs::symlink(base.join("elsewhere"), old.join("figs")).ok();
        let undo = || {
            let _ = fs::remove_dir_all(new.join("sub"));
            let _ = fs::remove_file(new.join("user.txt"));
        };
        let mut budget = 100;
        let e = carry_over(&old, &new, Path::new(""), &names, &mut budget, None);
        assert!(e.is_err_and(|e| e.contains("not a directory")));
        fs::remove_file(old.join("figs")).ok();
        undo();
        let mut budget = 2;
        let e = carry_over(&old, &new, Path::new(""), &names, &mut budget, None);
        assert!(e.is_err_and(|e| e.contains("more than")));
        undo();
        let mut budget = 100;
        carry_over(&old, &new, Path::new(""), &names, &mut budget, None).expect("carried");
        assert_eq!(entries(&new), ["a.csv", "figs", "sub", "user.txt"]);
        assert_eq!(read(&new.join("a.csv")), "new a");
        assert!(same_inode(
            &meta(&old.join("sub/more.txt")),
            &meta(&new.join("sub/more.txt"))
        ));
        // Changes in the old directory after the carry-over: a file created,
        // a directory created, a file replaced.
        fs::write(old.join("created.txt"), "created").ok();
        fs::create_dir_all(old.join("made")).ok();
        fs::remove_file(old.join("user.txt")).ok();
        fs::write(old.join("user.txt"), "replaced").ok();
        let mut left = Vec::new();
        settle(&old, &new, Path::new(""), &names, &mut left);
        assert_eq!(left, [PathBuf::from("user.txt")]);
        assert_eq!(entries(&old), ["user.txt"]);
        assert_eq!(read(&new.join("created.txt")), "created");
        assert!(new.join("made").is_dir());
        assert_eq!(read(&new.join("user.txt")), "mine");
        assert_eq!(read(&new.join("a.csv")), "new a");
        fs::remove_dir_all(&base).ok();
    }

    #[test]
    fn sites_and_tree_names() {
        let base = tmp("sites");
        fs::create_dir_all(base.join("real")).ok();
        let s = Site::locate(&base.join("real/../absent")).expect("a site");
        assert_eq!(s.name, OsString::from("absent"));
        assert!(Site::locate(&base.join("real/..")).is_some());
        assert!(Site::locate(Path::new("/")).is_none());
        assert!(Site::locate(&base.join("no/such/parent")).is_none());
        #[cfg(unix)]
        {
            std::os::unix::fs::symlink(base.join("real"), base.join("link")).ok();
            let s = Site::locate(&base.join("link")).expect("a site");
            assert_eq!(s.name, OsString::from("real"), "links resolved");
        }
        let s = Site::locate(&base.join("real")).expect("a site");
        assert!(s.is_new_tree(OsStr::new(".real.kestrel-new-12")));
        for not in [
            ".real.kestrel-new-",
            ".real.kestrel-new-1x",
            ".realx.kestrel-new-1",
            ".real.kestrel-old-1",
            "real",
        ] {
            assert!(!s.is_new_tree(OsStr::new(not)), "{not}");
        }
        assert!(is_work_dir(OsStr::new(".kestrel-staging-3")));
        assert!(is_work_dir(OsStr::new(".sub.kestrel-new-3")));
        for not in [
            "notes.txt",
            ".kestrel-staging-",
            ".kestrel-staging-3x",
            "backup.kestrel-new-3",
            ".sub.kestrel-new-3.old",
            ".kestrel-new-3",
        ] {
            assert!(!is_work_dir(OsStr::new(not)), "{not}");
        }
        fs::remove_dir_all(&base).ok();
    }
}
