//! Output helpers: files written atomically, progress bars, number formats.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use indicatif::{ProgressBar, ProgressStyle};

use crate::CliError;

/// Files collected in memory and written at the end, each to a temporary name
/// and renamed, so a failure never leaves a half-written file behind.
#[derive(Default)]
pub struct Outputs {
    files: Vec<(PathBuf, Vec<u8>)>,
}

impl Outputs {
    /// Queue a file.
    pub fn add(&mut self, path: PathBuf, content: impl Into<Vec<u8>>) {
        self.files.push((path, content.into()));
    }

    /// Write every queued file (creating the directory first).
    pub fn commit(self, dir: &Path) -> Result<Vec<PathBuf>, CliError> {
        std::fs::create_dir_all(dir)
            .map_err(|e| CliError(format!("cannot create {}: {e}", dir.display())))?;
        let mut tmp = Vec::new();
        for (p, c) in &self.files {
            let t = p.with_extension(format!(
                "{}.part",
                p.extension().and_then(|e| e.to_str()).unwrap_or("")
            ));
            std::fs::write(&t, c)
                .map_err(|e| CliError(format!("cannot write {}: {e}", t.display())))?;
            tmp.push((t, p.clone()));
        }
        for (t, p) in &tmp {
            std::fs::rename(t, p)
                .map_err(|e| CliError(format!("cannot write {}: {e}", p.display())))?;
        }
        Ok(tmp.into_iter().map(|(_, p)| p).collect())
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
