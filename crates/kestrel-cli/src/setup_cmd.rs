//! `kestrel setup`: the set-up file template, and a check of a set-up file.

use std::path::PathBuf;

use clap::Args;
use kestrel_nav::setup::SensorSetup;

use crate::CliError;

/// Arguments of `kestrel setup`.
#[derive(Debug, Args)]
pub struct SetupArgs {
    /// Print a commented set-up file of every key with its default and unit.
    #[arg(long, conflicts_with = "check")]
    pub template: bool,
    /// Parse FILE and print the resolved set-up: every key with the value in
    /// effect (defaults filled in), and the sensor axes in words.
    #[arg(long, value_name = "FILE")]
    pub check: Option<PathBuf>,
}

/// The resolved set-up as text: a header of comment lines, then the TOML.
pub fn resolved(path: &std::path::Path) -> Result<String, CliError> {
    let s = SensorSetup::from_file(path)?;
    // Mapping onto the integrator checks what parsing cannot.
    s.integrator_config()?;
    let mut out = format!(
        "# {}: ok\n# {}\n# IMU time + {} s = GNSS time; GNSS time base {}\n",
        path.display(),
        s.describe_axes()?,
        s.imu.time_offset_s,
        format!("{:?}", s.gnss.time_base).to_lowercase()
    );
    out.push_str(&s.to_toml());
    Ok(out)
}

pub fn run(a: &SetupArgs) -> Result<(), CliError> {
    match (&a.check, a.template) {
        (_, true) => print!("{}", SensorSetup::template()),
        (Some(p), false) => print!("{}", resolved(p)?),
        (None, false) => {
            return Err(CliError("give --template or --check FILE".into()));
        }
    }
    Ok(())
}
