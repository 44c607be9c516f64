//! `kestrel simulate`: a seeded realisation of a scenario as files.
//!
//! `imu.csv` is written in the scenario's `imu_axes` (default `RFU`, the
//! body frame); the output line names them, and `scenario.json` carries them.

use std::path::PathBuf;

use clap::Args;
use kestrel_nav::io::kestrel_csv::{TruthRecord, format_gnss, format_imu, format_truth};
use kestrel_sim::scenario::Scenario;

use crate::CliError;
use crate::output::Staging;

/// Arguments of `kestrel simulate`.
#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// Built-in scenario (paper-uav, paper-vehicle, static, pedestrian, ugv,
    /// slow-rover) or a scenario JSON file.
    #[arg(long)]
    pub scenario: String,
    /// Seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Shorten the scenario to this many seconds.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Also write odometer.csv: a wheel-speed sensor's readings (10 Hz, 2 %
    /// scale-factor error, 0.05 m/s noise, 0.01 m/s resolution; for land
    /// vehicles: it reads the body-forward speed), for `kestrel run
    /// --odometer`.
    #[arg(long)]
    pub odometer: bool,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// No progress output.
    #[arg(long)]
    pub quiet: bool,
}

/// A built-in name or a file.
pub fn load_scenario(s: &str) -> Result<Scenario, CliError> {
    if kestrel_sim::scenario::BUILT_IN.contains(&s) {
        return Ok(Scenario::built_in(s)?);
    }
    let p = std::path::Path::new(s);
    if !p.exists() {
        return Err(CliError(format!(
            "unknown scenario '{s}': built-ins are {}, or give a scenario JSON file",
            kestrel_sim::scenario::BUILT_IN.join(", ")
        )));
    }
    let text = std::fs::read_to_string(p).map_err(|e| CliError(format!("cannot read {s}: {e}")))?;
    Scenario::from_json(&text).map_err(|e| CliError(format!("{s}: {e}")))
}

/// `kestrel simulate`: commit imu.csv, gnss.csv, truth.csv,
/// scenario.json (and with `--odometer` odometer.csv) as one set.
pub fn run(a: &SimulateArgs) -> Result<(), CliError> {
    let s = load_scenario(&a.scenario)?;
    if let Some(d) = a.duration
        && !(d > 0.0 && d.is_finite())
    {
        return Err(CliError(format!("invalid --duration {d}: expected > 0 s")));
    }
    let mut st = Staging::begin(&a.out)?;
    let data = s.simulate(a.seed, a.duration)?;
    let truth: Vec<TruthRecord> = data
        .truth
        .iter()
        .map(|t| {
            let (r, p, y) = t.euler();
            TruthRecord {
                t: t.t,
                lat: t.lat,
                lon: t.lon,
                h: t.h,
                vel: t.vel,
                rpy: nalgebra::Vector3::new(r, p, y),
            }
        })
        .collect();
    st.add("imu.csv", format_imu(&s.imu_in_file_axes(&data.imu)))?;
    st.add("gnss.csv", format_gnss(&data.gnss))?;
    st.add("truth.csv", format_truth(&truth))?;
    if a.odometer {
        let w = kestrel_sim::sensors::wheel_speed_for_seed(
            &data.truth,
            &kestrel_sim::sensors::WheelSpeedSpec::default(),
            a.seed,
        )?;
        st.add(
            "odometer.csv",
            kestrel_nav::io::kestrel_csv::format_wheel_speed(&w),
        )?;
    }
    st.add("scenario.json", s.to_json())?;
    st.commit()?;
    if !a.quiet {
        println!(
            "{}: {} IMU samples, {} GNSS fixes, seed {} -> {}",
            s.name,
            data.imu.len(),
            data.gnss.len(),
            a.seed,
            a.out.display()
        );
        let body = if s.imu_axes.is_body() {
            "the body frame"
        } else {
            "not the body frame RFU: reading it needs this axes set-up"
        };
        println!(
            "imu.csv axes: {} ({}; {body})",
            s.imu_axes.as_str(),
            s.imu_axes.describe()
        );
    }
    Ok(())
}
