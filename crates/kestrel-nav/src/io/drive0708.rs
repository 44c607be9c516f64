//! The bundled drive_0708 recording (rtklibexplorer/GNSS_IMU, BSD-3), read
//! through its set-up file `data/drive_0708/setup.toml` (embedded here):
//! the logger format ([`super::logger`]), sensor axes x back, y right, z up,
//! the measured 0.26 s IMU lag, the 0.05 m lever arm and the drive's tuning.
//! Nothing about the car is in this code; see `data/drive_0708/README.md`.

use std::path::Path;

use super::logger;
use crate::error::NavError;
use crate::imu::ImuSample;
use crate::integrator::{GnssFix, IntegratorConfig};
use crate::setup::SensorSetup;

pub use super::logger::{TimeTags, parse_tags};

/// The recording's set-up file, as committed in `data/drive_0708`.
pub const SETUP_TOML: &str = include_str!("../../../../data/drive_0708/setup.toml");

/// The recording's set-up ([`SETUP_TOML`] parsed).
pub fn setup() -> SensorSetup {
    // The embedded file is part of the source; tests/setup.rs parses it.
    SensorSetup::from_toml(SETUP_TOML, "data/drive_0708/setup.toml")
        .expect("the bundled drive_0708 set-up parses")
}

/// The integrator configuration this recording needs: that of its set-up
/// (antenna lever arm 0.05 m left of the IMU, static alignment over the
/// first 30 s with the heading from the GNSS course above 1 m/s, and noise
/// parameters of a consumer MEMS unit with strong vibration).
///
/// Without the set-up's motion constraints (`filter.constraints`: NHC,
/// ZUPT, ZARU), which `kestrel run` applies: the NHC needs the IMU's
/// mounting in the car, which the set-up leaves to a calibration pass
/// ([`crate::constraints::calibrate_mounting`]); turn them on here after
/// that pass. This is the plain loosely coupled filter the tests and
/// benchmarks compare against.
pub fn recommended_config() -> IntegratorConfig {
    let mut cfg = setup()
        .integrator_config()
        .expect("the bundled drive_0708 set-up maps onto the integrator");
    cfg.nhc.enabled = false;
    cfg.zupt.enabled = false;
    cfg.zaru.enabled = false;
    cfg
}

/// What the reader found, next to the samples.
#[derive(Debug, Clone, PartialEq)]
pub struct DriveImu {
    /// Samples in GPST seconds since 1970, body right-forward-up, SI units.
    pub samples: Vec<ImuSample>,
    /// Partial first/last lines skipped.
    pub skipped_lines: usize,
    /// Exact duplicate rows dropped.
    pub duplicates_dropped: usize,
    /// Tick-to-time fit: `t_ms = offset + scale * tick`.
    pub fit: (f64, f64),
    /// RMS residual of the fit (ms).
    pub fit_rms_ms: f64,
    /// Tags used in the fit.
    pub tags_used: usize,
}

fn convert(raw: logger::LoggerImu, time_offset: f64) -> Result<DriveImu, NavError> {
    // The set-up's conversion, with the caller's time offset.
    let mut s = setup();
    s.imu.time_offset_s = time_offset;
    let samples = s.convert_imu(&raw.samples, true)?;
    Ok(DriveImu {
        samples,
        skipped_lines: raw.skipped_lines,
        duplicates_dropped: raw.duplicates_dropped,
        fit: raw.fit,
        fit_rms_ms: raw.fit_rms_ms,
        tags_used: raw.tags_used,
    })
}

/// Parse the csv text and the tags into body samples with the recording's
/// axes and units, `time_offset` (s) added to the times.
pub fn parse(
    csv_path: &Path,
    text: &str,
    tags: &TimeTags,
    time_offset: f64,
) -> Result<DriveImu, NavError> {
    convert(logger::parse(csv_path, text, tags)?, time_offset)
}

/// The file names of the recording inside its directory.
pub const IMU_FILE: &str = "imu_1934.csv";
/// The time-tag file.
pub const TAG_FILE: &str = "imu_1934.csv.tag";
/// The RTKLIB solution file.
pub const POS_FILE: &str = "gnss_1934_sf.pos";

/// The whole recording from its directory through its set-up: the IMU (on
/// GNSS time) and the RTK-fixed epochs (Q = 1) that serve as the reference.
pub fn read_recording(dir: &Path) -> Result<(DriveImu, Vec<GnssFix>), NavError> {
    let s = setup();
    let imu = read(
        &dir.join(IMU_FILE),
        &dir.join(TAG_FILE),
        s.imu.time_offset_s,
    )?;
    let gnss = s.read_gnss_report(&dir.join(POS_FILE))?;
    let fixed = gnss.reference().to_vec();
    Ok((imu, fixed))
}

/// Read `imu_1934.csv` and its `.tag` file (or any logger file with the
/// drive's axes), `time_offset` (s) added to the times.
pub fn read(csv: &Path, tag: &Path, time_offset: f64) -> Result<DriveImu, NavError> {
    convert(logger::read(csv, tag)?, time_offset)
}
