//! `kestrel recover`: finish or delete what killed commands left in an
//! output directory (every command writing there does this first anyway).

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

/// Roll interrupted commits forward and delete unfinished staging
/// directories; one line per directory handled.
pub fn run(a: &RecoverArgs) -> Result<(), CliError> {
    if !a.out.is_dir() {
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
