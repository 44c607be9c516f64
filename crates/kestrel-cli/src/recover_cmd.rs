//! `kestrel recover`: finish or delete what killed commands left in or
//! beside an output directory (every command writing there does this first
//! anyway).

use std::path::PathBuf;

use clap::Args;

use crate::CliError;

/// Arguments of `kestrel recover`.
#[derive(Debug, Args)]
pub struct RecoverArgs {
    /// The output directory of the interrupted command.
    #[arg(long)]
    pub out: PathBuf,
}

/// Roll interrupted commits forward, delete unfinished staging directories
/// and the trees killed commands left beside the output directory (also
/// where it does not exist: a killed first command leaves only that); one
/// line per directory handled.
pub fn run(a: &RecoverArgs) -> Result<(), CliError> {
    let parent = match a.out.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => std::path::Path::new("."),
    };
    if !a.out.is_dir() && (a.out.exists() || !parent.is_dir()) {
        return Err(CliError(format!("no directory {}", a.out.display())));
    }
    let done = crate::output::recover(&a.out)?;
    if done.is_empty() {
        println!("{}: nothing to recover", a.out.display());
    }
    for line in done {
        println!("{line}");
    }
    Ok(())
}
