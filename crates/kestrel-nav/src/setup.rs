//! Sensor set-up files (TOML): everything that describes one recording's
//! sensors (IMU format, columns, units, axes, rate, time offset; GNSS format,
//! time base, lever arm, quality use; noise; start-up; filter), so that no
//! reader and no default in code knows a recording's constants.
//!
//! The data path is one-way: reader (file axes and units, file time) ->
//! [`SensorSetup::read_imu`] / [`SensorSetup::read_gnss`] (axes, units, time
//! base and offset, quality filter, sigma scale and floor) -> integrator
//! ([`SensorSetup::integrator_config`]).
//!
//! # Conventions
//! - Body frame `b`: right-forward-up (RFU), as everywhere in the crate. The
//!   IMU's own axes are the sensor frame `s`; [`ImuSetup::rotation`] is
//!   `C_s^b`, so `v^b = C_s^b v^s`.
//! - `axes = "x=back,y=right,z=up"` names, for each sensor axis, the body
//!   direction it points to (forward, back, right, left, up, down). The
//!   3-letter form names the directions of x, y, z in order with F, B, R, L,
//!   U, D (or N = F, S = B, E = R, W = L, so "NED" is "FRD" and "ENU" is
//!   "RFU"). It must be a right-handed rotation: each body axis once, and
//!   determinant +1.
//! - `rpy_deg = [r, p, y]`: the "IMU misalignment" angles of Groves (2013)
//!   as rtklibexplorer GNSS_IMU uses them. With the coordinate-transformation
//!   (passive) elementary rotations of Groves eq. 2.22,
//!   `R1(a) = [[1,0,0],[0,c,s],[0,-s,c]]`, `R2(a) = [[c,0,-s],[0,1,0],[s,0,c]]`,
//!   `R3(a) = [[c,s,0],[-s,c,0],[0,0,1]]` (`c = cos a`, `s = sin a`), the
//!   sensor-to-body matrix in forward-right-down (FRD) axes is
//!   `C_s^FRD = R1(r) R2(p) R3(y)` (Groves' `Euler_to_CTM`), i.e. turn the
//!   sensor axes by `y` about z, then by `p` about the new y, then by `r`
//!   about the new x, and they are the FRD body axes. Then
//!   `C_s^b = P C_s^FRD` with `P` taking FRD to RFU (`right = y_FRD,
//!   forward = x_FRD, up = -z_FRD`). Multiples of 90 deg are exact, so
//!   `[180, 0, 180]` gives exactly `x=back,y=right,z=up` (the drive) and
//!   `[180, 0, -90]` gives `x=left,y=back,z=up` (the walk).
//! - Time: IMU times plus `time_offset_s` are GNSS time (GPST seconds);
//!   GNSS times in UTC are converted to GPST by adding `leap_seconds`.
//! - Units: datasheet units in the file, named in each key (`_deg_per_h`,
//!   `_mg`, ...), converted with [`crate::imu::units`]; SI inside.
//!
//! `SensorSetup::template()` is a commented file of every key with its
//! default and unit.

use std::path::Path;

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::alignment::StandstillConfig;
use crate::error::NavError;
use crate::imu::{ImuSample, units};
use crate::integrator::{
    AlignmentConfig, GnssFix, HeadingConfig, ImuFaultConfig, InitialSigma, Initialization,
    IntegratorConfig, ModelKind,
};
use crate::io::{self, SensorSample};
use crate::model::InsNoise;

/// A whole set-up file.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorSetup {
    /// `[imu]`.
    pub imu: ImuSetup,
    /// `[gnss]`.
    pub gnss: GnssSetup,
    /// `[noise]`.
    pub noise: NoiseSetup,
    /// `[startup]`.
    pub startup: StartupSetup,
    /// `[filter]`.
    pub filter: FilterSetup,
    /// `[odometer]`: used when wheel-speed readings are given.
    pub odometer: OdometerSetup,
}

/// `[odometer]`: wheel-speed readings (`kestrel run --odometer FILE`,
/// [`crate::io::kestrel_csv::WHEEL_SPEED_HEADER`]; see
/// [`crate::odometer`]). They need the 16-state model, which estimates
/// their scale factor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OdometerSetup {
    /// Standard deviation of one reading (m/s; default 0.1).
    pub sigma_mps: f64,
    /// Scale factor the readings are known to carry (a fraction; default 0).
    pub scale: f64,
    /// Its standard deviation (default 0.02).
    pub scale_sigma: f64,
    /// Added to the file's times to put them on GNSS time (s; default 0:
    /// already there). A wheel speed logged with the IMU needs the IMU's
    /// `imu.time_offset_s`.
    pub time_offset_s: f64,
}

impl Default for OdometerSetup {
    fn default() -> Self {
        let d = crate::odometer::OdometerConfig::default();
        Self {
            sigma_mps: d.sigma,
            scale: d.scale,
            scale_sigma: d.scale_sigma,
            time_offset_s: 0.0,
        }
    }
}

/// Use of the IMU-to-GNSS lag estimated from the data.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TimeOffsetUse {
    /// Estimate, report and warn when it exceeds 50 ms.
    #[default]
    Check,
    /// Estimate, report and remove it from the IMU times.
    Apply,
    /// Estimate and report it, without a warning: for platforms that do not
    /// head where they move (hand-held, slipping), where the lag of the
    /// gyro's heading rate behind the course rate is the device turning
    /// ahead of the path as much as a clock (walk_0827: 0.48 s, and the
    /// filter is inconsistent when it is applied).
    Report,
    /// Do not estimate.
    Off,
}

/// IMU file formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ImuFormat {
    /// The project's CSV ([`crate::io::kestrel_csv`]): RFU, rad/s, m/s^2.
    #[default]
    Kestrel,
    /// The raw logger csv plus its `.tag` ([`crate::io::logger`]): g, deg/s,
    /// instantaneous samples (averaged in pairs to interval means).
    Logger,
    /// KF-GINS increments ([`crate::io::kfgins`]): FRD, rad, m/s.
    Kfgins,
    /// Any CSV with a header, columns by name ([`crate::io::named_csv`]).
    Csv,
}

/// Gyro units of an IMU file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum GyroUnit {
    /// rad/s.
    #[serde(rename = "rad/s")]
    RadPerS,
    /// deg/s.
    #[serde(rename = "deg/s")]
    DegPerS,
}

/// Accelerometer units of an IMU file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum AccelUnit {
    /// m/s^2.
    #[serde(rename = "m/s^2")]
    MPerS2,
    /// Standard gravity ([`units::G0`]).
    #[serde(rename = "g")]
    G,
}

/// Time unit of a named-column CSV's time column.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TimeUnit {
    /// Seconds.
    #[default]
    S,
    /// Milliseconds.
    Ms,
    /// Microseconds.
    Us,
    /// Nanoseconds.
    Ns,
}

impl TimeUnit {
    /// Seconds per unit.
    pub fn seconds(self) -> f64 {
        match self {
            TimeUnit::S => 1.0,
            TimeUnit::Ms => 1e-3,
            TimeUnit::Us => 1e-6,
            TimeUnit::Ns => 1e-9,
        }
    }
}

/// The columns of a `format = "csv"` file, by header name.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CsvColumns {
    /// Time column.
    pub t: String,
    /// Gyro x, y, z (sensor axes).
    pub gyro: [String; 3],
    /// Accelerometer x, y, z (sensor axes).
    pub accel: [String; 3],
}

/// `[imu]`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImuSetup {
    /// File format (default `kestrel`).
    pub format: ImuFormat,
    /// Time unit of a csv file's time column (default `s`; csv only).
    pub time_unit: TimeUnit,
    /// Gyro unit in the file (default: the format's own: `deg/s` for
    /// `logger`, `rad/s` otherwise).
    pub gyro_unit: Option<GyroUnit>,
    /// Accelerometer unit in the file (default: `g` for `logger`, `m/s^2`
    /// otherwise).
    pub accel_unit: Option<AccelUnit>,
    /// Sensor axes as body directions (see the module docs); at most one of
    /// `axes` and `rpy_deg`. Default: the format's own (`FRD` for `kfgins`,
    /// `RFU` otherwise).
    pub axes: Option<String>,
    /// Sensor-to-body rotation as Groves misalignment angles (deg; see the
    /// module docs).
    pub rpy_deg: Option<[f64; 3]>,
    /// Nominal sample rate (Hz); default: from the data. Only checked
    /// against the data (a warning when 10 % off).
    pub rate_hz: Option<f64>,
    /// Added to IMU times to put them on GNSS time (s).
    pub time_offset_s: f64,
    /// What to do with the IMU-to-GNSS lag estimated from the data
    /// ([`crate::time_offset`]) after `time_offset_s` is applied: `check`
    /// (default: report it, warn when it exceeds 50 ms), `apply` (also
    /// remove it from the IMU times) or `off`.
    pub time_offset_estimate: TimeOffsetUse,
    /// Gyro measurement range (in `gyro_unit`, magnitude per axis): samples
    /// at or beyond it are counted as saturated.
    pub range_gyro: Option<f64>,
    /// Accelerometer measurement range (in `accel_unit`).
    pub range_accel: Option<f64>,
    /// A step longer than this many nominal sample periods counts as a gap
    /// (integrated, counted in a warning; default 5).
    pub gap_periods: Option<f64>,
    /// A gap longer than this (s) is not integrated: position, velocity and
    /// heading are re-initialised from the following GNSS fixes (default 1).
    pub gap_reset_s: Option<f64>,
    /// Columns of a `csv` file.
    pub columns: Option<CsvColumns>,
}

/// GNSS file formats.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GnssFormat {
    /// Recognised from the content ([`crate::io::sniff_gnss`]).
    #[default]
    Auto,
    /// RTKLIB `.pos`.
    Rtklib,
    /// The kestrel GNSS CSV.
    Kestrel,
    /// KF-GINS GNSS file.
    Kfgins,
}

/// Time scale of GNSS times.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TimeBase {
    /// GPS time.
    #[default]
    Gpst,
    /// UTC (converted to GPST by adding `leap_seconds`).
    Utc,
}

/// Frame a lever arm is given in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum LeverFrame {
    /// Right-forward-up.
    #[default]
    #[serde(rename = "RFU")]
    Rfu,
    /// Forward-right-down.
    #[serde(rename = "FRD")]
    Frd,
}

/// `[gnss]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GnssSetup {
    /// File format (default `auto`).
    pub format: GnssFormat,
    /// Time scale of the file (default `gpst`).
    pub time_base: TimeBase,
    /// GPST - UTC (s), used with `time_base = "utc"` (default 18, since 2017).
    pub leap_seconds: i32,
    /// Antenna minus IMU, body frame (m; default zero).
    pub lever_arm: [f64; 3],
    /// Frame of `lever_arm` (default `RFU`).
    pub lever_arm_frame: LeverFrame,
    /// RTKLIB Q values the filter uses (1 fixed, 2 float, ..., 5 single;
    /// default `[1, 2]`). Other formats carry no quality: all epochs are used.
    pub qualities: Vec<u8>,
    /// Multiplies every position and velocity sigma (default 1).
    pub sigma_scale: f64,
    /// Position sigmas below this (after scaling) are raised to it, with a
    /// warning (m; default 0.01): receivers report millimetre sigmas for
    /// RTK-fixed epochs that no antenna model supports.
    pub sigma_floor_m: f64,
    /// Use GNSS velocity where a fix has one (default false).
    pub use_velocity: bool,
}

impl Default for GnssSetup {
    fn default() -> Self {
        Self {
            format: GnssFormat::Auto,
            time_base: TimeBase::Gpst,
            leap_seconds: 18,
            lever_arm: [0.0; 3],
            lever_arm_frame: LeverFrame::Rfu,
            qualities: vec![1, 2],
            sigma_scale: 1.0,
            sigma_floor_m: 0.01,
            use_velocity: false,
        }
    }
}

/// `[noise]`: the error model's noise in datasheet units. Defaults suit a
/// consumer MEMS unit (BMI088 / ICM-class, 100-200 Hz) on a car, a walker
/// or a slow robot, with margin for vibration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseSetup {
    /// Gyro angle random walk (deg/sqrt(h); default 1.0, about
    /// 0.017 (deg/s)/sqrt(Hz)).
    pub gyro_arw_deg_per_sqrt_h: f64,
    /// Accelerometer velocity random walk (m/s/sqrt(h); default 0.1, about
    /// 170 ug/sqrt(Hz)).
    pub accel_vrw_m_per_s_per_sqrt_h: f64,
    /// Gyro Gauss-Markov drift sigma (deg/h; default 50).
    pub gyro_gm_sigma_deg_per_h: f64,
    /// Gyro Gauss-Markov correlation time (s; default 300).
    pub gyro_gm_tau_s: f64,
    /// Accelerometer Gauss-Markov drift sigma (mg; default 2).
    pub accel_gm_sigma_mg: f64,
    /// Accelerometer Gauss-Markov correlation time (s; default 300).
    pub accel_gm_tau_s: f64,
    /// Random walk of the 18-state model's random-constant gyro drift
    /// ((deg/h)/sqrt(h); default 0).
    pub gyro_bias_rw_deg_per_h_per_sqrt_h: f64,
    /// Gyro scale-factor sigma of the 21-state model (ppm; default 1000,
    /// also its initial sigma).
    pub gyro_scale_ppm: f64,
    /// Accelerometer scale-factor sigma of the 21-state model (ppm;
    /// default 1000).
    pub accel_scale_ppm: f64,
    /// Correlation time of both scale factors (s; default 3600; 0 makes
    /// them random constants).
    pub scale_tau_s: f64,
}

impl Default for NoiseSetup {
    fn default() -> Self {
        Self {
            gyro_arw_deg_per_sqrt_h: 1.0,
            accel_vrw_m_per_s_per_sqrt_h: 0.1,
            gyro_gm_sigma_deg_per_h: 50.0,
            gyro_gm_tau_s: 300.0,
            accel_gm_sigma_mg: 2.0,
            accel_gm_tau_s: 300.0,
            gyro_bias_rw_deg_per_h_per_sqrt_h: 0.0,
            gyro_scale_ppm: 1000.0,
            accel_scale_ppm: 1000.0,
            scale_tau_s: crate::model::DEFAULT_SCALE_TAU_S,
        }
    }
}

/// How the start-up alignment runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AlignmentKind {
    /// [`Initialization::Auto`]: any start (standstill detector).
    #[default]
    Auto,
    /// [`Initialization::StaticAlignment`] over the first `static_s`.
    Static,
}

/// `[startup.standstill]`: the standstill detector. A key left out keeps
/// the library's default ([`StandstillConfig::default`]).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StandstillSetup {
    /// Sliding window (s).
    pub window_s: Option<f64>,
    /// Window-mean angular rate tolerated at rest, per axis (deg/s).
    pub gyro_sigma_deg_per_s: Option<f64>,
    /// Spread of the specific force about its window mean at rest, per
    /// axis, vibration included (m/s^2).
    pub accel_sigma_mps2: Option<f64>,
    /// Detection threshold of the test statistic.
    pub threshold: Option<f64>,
}

/// `[startup.sigma]`: initial error-state standard deviations.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SigmaSetup {
    /// Roll and pitch (deg; default 1).
    pub level_deg: f64,
    /// Heading (deg; default 10), also how far the body may point off its
    /// GNSS course (slip, mounting): a course heading gets this and the
    /// chord's own sigma together.
    pub heading_deg: f64,
    /// Velocity per axis (m/s; default 0.1).
    pub vel_mps: f64,
    /// Position per axis (m; default 1).
    pub pos_m: f64,
    /// Gyro bias per axis (deg/h; default 200).
    pub gyro_bias_deg_per_h: f64,
    /// Accelerometer bias per axis (mg; default 20).
    pub accel_bias_mg: f64,
}

impl Default for SigmaSetup {
    fn default() -> Self {
        Self {
            level_deg: 1.0,
            heading_deg: 10.0,
            vel_mps: 0.1,
            pos_m: 1.0,
            gyro_bias_deg_per_h: 200.0,
            accel_bias_mg: 20.0,
        }
    }
}

/// `[startup]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StartupSetup {
    /// `auto` (default) or `static`.
    pub alignment: AlignmentKind,
    /// Static window from the first IMU sample (s; default 10; `static` only).
    pub static_s: f64,
    /// Known initial heading, clockwise from north (deg); default unknown.
    pub heading_deg: Option<f64>,
    /// Horizontal speed above which the GNSS course may set the heading
    /// (m/s; default 1.0).
    pub course_speed: f64,
    /// Minimum course baseline in horizontal position sigmas (default 10).
    pub course_distance_sigmas: f64,
    /// The course may reach back to a fix this much older than the newest
    /// (s; default 30).
    pub course_window_s: f64,
    /// A course is used only when its own sigma (the fixes' cross-track
    /// noise over the chord, a quarter of the gyros' turn over it and half
    /// the heading's swing beyond that turn) is at most this (deg; default
    /// 10).
    pub course_sigma_max_deg: f64,
    /// A heading from a course of more sigma than this is refined by the
    /// best course of the next `course_settle_s` seconds (deg; default 1).
    pub course_sigma_target_deg: f64,
    /// How long a heading from a short course is refined by longer ones (s;
    /// default 5; 0: never).
    pub course_settle_s: f64,
    /// Run the Gaussian-sum yaw estimator while the heading is unknown
    /// (default true).
    pub yaw_estimator: bool,
    /// Yaw estimator hand-over sigma (deg; default 5).
    pub yaw_handover_sigma_deg: f64,
    /// Until the heading is known, hold the horizontal velocity constant in
    /// the body's turning frame instead of mechanizing it with a heading
    /// that may be anything (default true).
    pub constant_velocity_while_unknown: bool,
    /// Once the heading is found, process the data since the start again
    /// with it, if they span at most this long (s; default 600; 0: never).
    pub reprocess_s: f64,
    /// `auto`: look for a static span within this many seconds of the start
    /// (s; default 60).
    pub search_s: f64,
    /// `auto`: shortest static span used (s; default 1).
    pub min_static_s: f64,
    /// The standstill detector.
    pub standstill: StandstillSetup,
    /// Initial sigmas.
    pub sigma: SigmaSetup,
}

impl Default for StartupSetup {
    fn default() -> Self {
        let a = AlignmentConfig::default();
        let h = HeadingConfig::default();
        Self {
            alignment: AlignmentKind::Auto,
            static_s: 10.0,
            heading_deg: None,
            course_speed: 1.0,
            course_distance_sigmas: h.course_distance_sigmas,
            course_window_s: h.course_window_s,
            course_sigma_max_deg: h.course_sigma_max.to_degrees(),
            course_sigma_target_deg: h.course_sigma_target.to_degrees(),
            course_settle_s: h.course_settle_s,
            yaw_estimator: h.yaw_estimator,
            yaw_handover_sigma_deg: 5.0,
            constant_velocity_while_unknown: h.constant_velocity_while_unknown,
            reprocess_s: h.reprocess_s,
            search_s: a.search_s,
            min_static_s: a.min_static_s,
            standstill: StandstillSetup::default(),
            sigma: SigmaSetup::default(),
        }
    }
}

/// An innovation gate as written in a file: `"off"`, `"nis:16"` (a NIS
/// threshold) or a probability such as `0.999` (chi-square quantile).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum GateSetting {
    /// A probability in (0, 1).
    Probability(f64),
    /// `"off"` or `"nis:T"`.
    Text(String),
}

impl Default for GateSetting {
    /// The integrator's default gate,
    /// [`crate::integrator::DEFAULT_GATE_PROBABILITY`].
    fn default() -> Self {
        GateSetting::Probability(crate::integrator::DEFAULT_GATE_PROBABILITY)
    }
}

impl GateSetting {
    /// The estimator's gate, or a one-line reason why not.
    pub fn gate(&self) -> Result<kestrel_estimate::Gate, String> {
        use kestrel_estimate::Gate;
        match self {
            GateSetting::Probability(p) if *p > 0.0 && *p < 1.0 => Ok(Gate::Probability(*p)),
            GateSetting::Probability(p) => Err(format!("{p} is not a probability in (0, 1)")),
            GateSetting::Text(s) if s.trim().eq_ignore_ascii_case("off") => Ok(Gate::Off),
            GateSetting::Text(s) => match s.trim().split_once(':') {
                Some((k, v)) if k.trim().eq_ignore_ascii_case("nis") => v
                    .trim()
                    .parse::<f64>()
                    .ok()
                    .filter(|t| *t > 0.0 && t.is_finite())
                    .map(Gate::Nis)
                    .ok_or_else(|| format!("'{s}': expected nis:T with T > 0")),
                _ => Err(format!(
                    "'{s}': expected \"off\", \"nis:T\" or a probability such as 0.999"
                )),
            },
        }
    }
}

/// `[filter]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FilterSetup {
    /// Error model states: 18 (default), 15, 16 (with an odometer) or 21.
    pub model: u32,
    /// Prefilter spec for every IMU channel (default `none`; e.g. `butter:2:10`).
    pub prefilter: String,
    /// Innovation gate (default 0.999999, the integrator's default).
    pub gate: GateSetting,
    /// Propagate the covariance every `k` IMU samples (default 1).
    pub propagate_every: usize,
    /// Motion constraints to apply: `"nhc"` (a land vehicle's zero lateral
    /// and vertical velocity), `"zupt"` (zero velocity at a detected
    /// standstill), `"zaru"` (zero angular rate there: the gyro biases);
    /// default none.
    pub constraints: Vec<String>,
    /// Standard deviation of the NHC's lateral and vertical velocity (m/s;
    /// default 0.1).
    pub nhc_sigma_mps: f64,
    /// The NHC is off below this speed (m/s; default 0.2, see
    /// `constraints::NhcConfig::min_speed`).
    pub nhc_min_speed_mps: f64,
    /// The direction of travel in the body frame, `[pitch, yaw]` (deg; see
    /// `constraints::NhcConfig::mounting`); default: estimated by a
    /// calibration pass without the constraint.
    pub nhc_mounting_deg: Option<[f64; 2]>,
}

impl Default for FilterSetup {
    fn default() -> Self {
        Self {
            model: 18,
            prefilter: "none".into(),
            gate: GateSetting::default(),
            propagate_every: 1,
            constraints: Vec::new(),
            nhc_sigma_mps: crate::constraints::NhcConfig::default().sigma,
            nhc_min_speed_mps: crate::constraints::NhcConfig::default().min_speed,
            nhc_mounting_deg: None,
        }
    }
}

/// The constraint names a set-up or `--constraints` may give.
pub const CONSTRAINTS: [&str; 3] = ["nhc", "zupt", "zaru"];

/// A set-up's `filter.constraints` naming `c`, which is not one of
/// [`CONSTRAINTS`].
fn constraint_error(origin: &str, c: &str) -> NavError {
    err(
        origin,
        "filter.constraints",
        format!("'{}': expected one of {CONSTRAINTS:?}", io::shorten(c)),
    )
}

/// Switch `cfg`'s motion constraints to exactly those `names` lists (of
/// [`CONSTRAINTS`]; `"none"` adds none): a set-up's `filter.constraints`,
/// `kestrel run --constraints` and the Python `constraints=`. The first
/// other name is the error, and `cfg` is then unchanged.
pub fn set_constraints<'a>(
    cfg: &mut IntegratorConfig,
    names: impl IntoIterator<Item = &'a str>,
) -> Result<(), &'a str> {
    let (mut nhc, mut zupt, mut zaru) = (false, false, false);
    for name in names {
        match name {
            "none" => {}
            "nhc" => nhc = true,
            "zupt" => zupt = true,
            "zaru" => zaru = true,
            other => return Err(other),
        }
    }
    cfg.nhc.enabled = nhc;
    cfg.zupt.enabled = zupt;
    cfg.zaru.enabled = zaru;
    Ok(())
}

/// The IMU as the integrator takes it, with what the reader found.
#[derive(Debug, Clone, PartialEq)]
pub struct ImuRead {
    /// Samples: body RFU, SI, GNSS time (interval means, see [`ImuSample`]).
    pub samples: Vec<ImuSample>,
    /// Lines skipped (partial logger lines, blank and comment lines).
    pub skipped_lines: usize,
    /// Logger duplicates dropped.
    pub duplicates_dropped: usize,
    /// Logger only: tick-to-time fit `t_ms = offset + scale * tick`.
    pub tick_fit: Option<(f64, f64)>,
    /// Logger only: RMS residual of the tick fit (ms).
    pub tick_fit_rms_ms: Option<f64>,
    /// Logger only: time tags used in the fit.
    pub tags_used: Option<usize>,
    /// Mean sample rate, (n - 1) / duration (Hz).
    pub mean_rate_hz: f64,
    /// Median sample step (s).
    pub median_step_s: f64,
    /// Standard deviation of the sample steps (s).
    pub step_jitter_s: f64,
    /// Samples with a channel at or beyond `range_gyro` / `range_accel`.
    pub saturated: usize,
    /// One-line warnings.
    pub warnings: Vec<String>,
}

/// The GNSS as the integrator takes it, with the reference epochs.
#[derive(Debug, Clone, PartialEq)]
pub struct GnssRead {
    /// The epochs the filter uses: GPST, quality-filtered, sigmas scaled and
    /// floored.
    pub fixes: Vec<GnssFix>,
    /// RTK-fixed epochs (Q = 1) as read (GPST, sigmas unchanged), for
    /// scoring; `None` for formats without a quality flag.
    pub fixed: Option<Vec<GnssFix>>,
    /// Epochs in the file.
    pub epochs: usize,
    /// Epochs dropped for their quality.
    pub dropped_quality: usize,
    /// Epochs whose position sigma was floored.
    pub floored: usize,
    /// Epochs in the file with a standard deviation below
    /// [`io::SIGMA_FLOOR_M`] (zero included) that the reader raised to it.
    pub reader_floored: usize,
    /// One-line warnings.
    pub warnings: Vec<String>,
}

impl GnssRead {
    /// The epochs to score against: the RTK-fixed ones where the format
    /// tells, all filter epochs otherwise.
    pub fn reference(&self) -> &[GnssFix] {
        self.fixed.as_deref().unwrap_or(&self.fixes)
    }
}

fn err(origin: &str, key: &str, message: impl std::fmt::Display) -> NavError {
    NavError::Data(format!("{origin}: {key}: {message}"))
}

/// A body direction by name (`forward`, ..., or a letter).
fn direction(name: &str) -> Option<Vector3<f64>> {
    Some(match name.to_ascii_lowercase().as_str() {
        "forward" | "f" | "n" => Vector3::new(0.0, 1.0, 0.0),
        "back" | "backward" | "b" | "s" => Vector3::new(0.0, -1.0, 0.0),
        "right" | "r" | "e" => Vector3::new(1.0, 0.0, 0.0),
        "left" | "l" | "w" => Vector3::new(-1.0, 0.0, 0.0),
        "up" | "u" => Vector3::new(0.0, 0.0, 1.0),
        "down" | "d" => Vector3::new(0.0, 0.0, -1.0),
        _ => return None,
    })
}

fn direction_name(v: &Vector3<f64>) -> Option<&'static str> {
    let names = [
        ("right", [1.0, 0.0, 0.0]),
        ("left", [-1.0, 0.0, 0.0]),
        ("forward", [0.0, 1.0, 0.0]),
        ("back", [0.0, -1.0, 0.0]),
        ("up", [0.0, 0.0, 1.0]),
        ("down", [0.0, 0.0, -1.0]),
    ];
    names
        .iter()
        .find(|(_, d)| (v - Vector3::from(*d)).norm() < 1e-9)
        .map(|(n, _)| *n)
}

/// `C_s^b` from an axes string (see the module docs), or why it is not a
/// rotation.
pub fn parse_axes(text: &str) -> Result<Matrix3<f64>, String> {
    // One line however the text was mangled: control characters as `?`.
    axes_from_text(text).map_err(|m| {
        m.chars()
            .map(|c| if c.is_control() { '?' } else { c })
            .collect()
    })
}

fn axes_from_text(input: &str) -> Result<Matrix3<f64>, String> {
    let s = input.trim();
    // The text as the messages show it (shortened).
    let text = io::shorten(input);
    let bad = |why: String| format!("'{text}' is not a rotation ({why})");
    let mut cols: [Option<Vector3<f64>>; 3] = [None; 3];
    if !s.contains('=') {
        let letters: Vec<char> = s.chars().collect();
        if letters.len() != 3 {
            return Err(format!(
                "'{text}': expected \"x=DIR,y=DIR,z=DIR\" or three letters such as \"FRD\" (F, B, R, L, U, D)"
            ));
        }
        for (i, c) in letters.iter().enumerate() {
            cols[i] = Some(direction(&c.to_string()).ok_or_else(|| {
                format!(
                    "'{text}': '{c}' is not a direction letter (F, B, R, L, U, D, or N, S, E, W)"
                )
            })?);
        }
    } else {
        for part in s.split(',') {
            let (k, v) = part
                .split_once('=')
                .ok_or_else(|| format!("'{text}': '{}' is not AXIS=DIRECTION", part.trim()))?;
            let i = match k.trim().to_ascii_lowercase().as_str() {
                "x" => 0,
                "y" => 1,
                "z" => 2,
                other => {
                    return Err(format!(
                        "'{text}': '{other}' is not a sensor axis (x, y, z)"
                    ));
                }
            };
            if cols[i].is_some() {
                return Err(format!("'{text}': {} is given twice", k.trim()));
            }
            cols[i] = Some(direction(v.trim()).ok_or_else(|| {
                format!(
                    "'{text}': '{}' is not a direction (forward, back, right, left, up, down)",
                    v.trim()
                )
            })?);
        }
    }
    let axis = ["x", "y", "z"];
    let mut m = Matrix3::zeros();
    for i in 0..3 {
        let c = cols[i].ok_or_else(|| format!("'{text}': {} is missing", axis[i]))?;
        for j in 0..i {
            if m.column(j).dot(&c).abs() > 0.5 {
                return Err(bad(format!("{} repeats an axis", axis[i])));
            }
        }
        m.set_column(i, &c);
    }
    if m.determinant() < 0.0 {
        return Err(bad("left-handed: determinant -1".into()));
    }
    Ok(m)
}

/// `(sin, cos)` of an angle in degrees, exact at multiples of 90 deg.
fn sin_cos_deg(a: f64) -> (f64, f64) {
    let q = a / 90.0;
    if q == q.round() && q.abs() < 1e9 {
        match (q as i64).rem_euclid(4) {
            0 => (0.0, 1.0),
            1 => (1.0, 0.0),
            2 => (0.0, -1.0),
            _ => (-1.0, 0.0),
        }
    } else {
        units::deg(a).sin_cos()
    }
}

/// `C_s^b` (body RFU) from Groves misalignment angles in degrees (see the
/// module docs: `C_s^FRD = R1(r) R2(p) R3(y)`, then FRD to RFU).
pub fn rotation_from_rpy_deg(rpy: [f64; 3]) -> Matrix3<f64> {
    let (sr, cr) = sin_cos_deg(rpy[0]);
    let (sp, cp) = sin_cos_deg(rpy[1]);
    let (sy, cy) = sin_cos_deg(rpy[2]);
    let r1 = Matrix3::new(1.0, 0.0, 0.0, 0.0, cr, sr, 0.0, -sr, cr);
    let r2 = Matrix3::new(cp, 0.0, -sp, 0.0, 1.0, 0.0, sp, 0.0, cp);
    let r3 = Matrix3::new(cy, sy, 0.0, -sy, cy, 0.0, 0.0, 0.0, 1.0);
    frd_to_rfu_matrix() * r1 * r2 * r3
}

/// `P`: FRD vector to RFU (`right = y, forward = x, up = -z`).
fn frd_to_rfu_matrix() -> Matrix3<f64> {
    Matrix3::new(0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0)
}

/// `m v`, exact (no rounding, no added zeros) when `m` is a signed
/// permutation, as axis conversions are.
fn rotate(m: &Matrix3<f64>, v: &Vector3<f64>) -> Vector3<f64> {
    let mut out = Vector3::zeros();
    for i in 0..3 {
        let row = m.row(i);
        let mut single = None;
        let mut simple = true;
        for j in 0..3 {
            let e = row[j];
            if e == 0.0 {
                continue;
            }
            if (e == 1.0 || e == -1.0) && single.is_none() {
                single = Some((j, e));
            } else {
                simple = false;
            }
        }
        out[i] = match (simple, single) {
            (true, Some((j, e))) if e > 0.0 => v[j],
            (true, Some((j, _))) => -v[j],
            _ => row.transpose().dot(v),
        };
    }
    out
}

impl ImuSetup {
    /// `C_s^b`: sensor axes to body right-forward-up.
    pub fn rotation(&self) -> Result<Matrix3<f64>, String> {
        match (&self.axes, self.rpy_deg) {
            (Some(_), Some(_)) => Err("give axes or rpy_deg, not both".into()),
            (Some(a), None) => {
                let a = match a.trim().to_ascii_uppercase().as_str() {
                    "NED" => "FRD".to_string(),
                    "ENU" => "RFU".to_string(),
                    _ => a.clone(),
                };
                parse_axes(&a)
            }
            (None, Some(rpy)) => {
                if rpy.iter().all(|v| v.is_finite()) {
                    Ok(rotation_from_rpy_deg(rpy))
                } else {
                    Err(format!("{rpy:?}: angles must be finite"))
                }
            }
            (None, None) => Ok(match self.format {
                ImuFormat::Kfgins => frd_to_rfu_matrix(),
                _ => Matrix3::identity(),
            }),
        }
    }

    /// The gyro unit in effect (the format's own when not given).
    pub fn gyro_unit(&self) -> GyroUnit {
        self.gyro_unit.unwrap_or(match self.format {
            ImuFormat::Logger => GyroUnit::DegPerS,
            _ => GyroUnit::RadPerS,
        })
    }

    /// The accelerometer unit in effect.
    pub fn accel_unit(&self) -> AccelUnit {
        self.accel_unit.unwrap_or(match self.format {
            ImuFormat::Logger => AccelUnit::G,
            _ => AccelUnit::MPerS2,
        })
    }
}

/// Where a TOML error points: `section.key`, from the span and the text.
fn toml_key_path(text: &str, span: Option<std::ops::Range<usize>>) -> String {
    let Some(span) = span else {
        return "file".into();
    };
    let start = span.start.min(text.len());
    let line_start = text[..start].rfind('\n').map_or(0, |i| i + 1);
    let line_end = text[start..].find('\n').map_or(text.len(), |i| start + i);
    let line = &text[line_start..line_end];
    // The key: left of '=' when the span is in a value, the span itself
    // when it is a key.
    let key = match line.find('=') {
        Some(eq) if line_start + eq < start => line[..eq].trim().to_string(),
        _ => text
            .get(span.clone())
            .unwrap_or("")
            .trim()
            .trim_matches(['[', ']'])
            .to_string(),
    };
    let section = text[..line_start]
        .lines()
        .rev()
        .map(str::trim)
        .find(|l| l.starts_with('[') && !l.starts_with("[["))
        .map(|l| l.trim_matches(['[', ']']).trim().to_string());
    let is_header = line.trim_start().starts_with('[');
    let line_no = text[..line_start].matches('\n').count() + 1;
    match section {
        Some(s) if !is_header && !key.is_empty() => format!("{s}.{key}"),
        _ if !key.is_empty()
            && key
                .chars()
                .all(|c| c.is_alphanumeric() || "_.-".contains(c)) =>
        {
            key
        }
        _ => format!("line {line_no}"),
    }
}

fn positive(origin: &str, key: &str, v: f64) -> Result<(), NavError> {
    if v > 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(err(origin, key, format!("{v}: expected a number > 0")))
    }
}

fn non_negative(origin: &str, key: &str, v: f64) -> Result<(), NavError> {
    if v >= 0.0 && v.is_finite() {
        Ok(())
    } else {
        Err(err(origin, key, format!("{v}: expected a number >= 0")))
    }
}

fn mean_std(x: &[f64]) -> (f64, f64) {
    let n = x.len().max(1) as f64;
    let m = x.iter().sum::<f64>() / n;
    let v = x.iter().map(|d| (d - m).powi(2)).sum::<f64>() / n;
    (m, v.sqrt())
}

impl SensorSetup {
    /// Parse and check a set-up file's text; `origin` names it in errors
    /// (`"setup.toml: imu.axes: ..."`). Every error is one line naming the
    /// key.
    pub fn from_toml(text: &str, origin: &str) -> Result<Self, NavError> {
        let s: SensorSetup = toml::from_str(text).map_err(|e| {
            let key = toml_key_path(text, e.span());
            let msg = e.message().replace('\n', " ");
            err(origin, &key, msg.trim())
        })?;
        s.validate(origin)?;
        Ok(s)
    }

    /// Read and parse a set-up file.
    pub fn from_file(path: &Path) -> Result<Self, NavError> {
        let text = io::read_text(path)?;
        Self::from_toml(&text, &path.display().to_string())
    }

    /// The set-up as TOML: every key, defaults included
    /// (`from_toml(to_toml(x)) == x`).
    pub fn to_toml(&self) -> String {
        // Serialising plain data with string keys cannot fail.
        toml::to_string(self).unwrap_or_default()
    }

    /// A commented set-up file of every key with its default and unit; it
    /// parses to `SensorSetup::default()`.
    pub fn template() -> &'static str {
        TEMPLATE
    }

    /// Check every value; errors name `section.key`.
    pub fn validate(&self, origin: &str) -> Result<(), NavError> {
        let i = &self.imu;
        i.rotation().map_err(|m| {
            let key = if i.axes.is_some() {
                "imu.axes"
            } else {
                "imu.rpy_deg"
            };
            err(origin, key, m)
        })?;
        match (i.format, &i.columns) {
            (ImuFormat::Csv, None) => {
                return Err(err(
                    origin,
                    "imu.columns",
                    "format \"csv\" needs columns = { t = \"...\", gyro = [...], accel = [...] }",
                ));
            }
            (ImuFormat::Csv, Some(_)) => {}
            (_, Some(_)) => {
                return Err(err(
                    origin,
                    "imu.columns",
                    "only format \"csv\" takes columns",
                ));
            }
            (_, None) => {}
        }
        if i.format != ImuFormat::Csv && i.time_unit != TimeUnit::S {
            return Err(err(
                origin,
                "imu.time_unit",
                "only format \"csv\" takes a time unit",
            ));
        }
        if let Some(r) = i.rate_hz {
            positive(origin, "imu.rate_hz", r)?;
        }
        if !i.time_offset_s.is_finite() {
            return Err(err(origin, "imu.time_offset_s", "must be finite"));
        }
        if let Some(r) = i.range_gyro {
            positive(origin, "imu.range_gyro", r)?;
        }
        if let Some(v) = i.gap_periods {
            positive(origin, "imu.gap_periods", v)?;
        }
        if let Some(v) = i.gap_reset_s {
            positive(origin, "imu.gap_reset_s", v)?;
        }
        if let Some(r) = i.range_accel {
            positive(origin, "imu.range_accel", r)?;
        }
        let g = &self.gnss;
        if !(0..=100).contains(&g.leap_seconds) {
            return Err(err(
                origin,
                "gnss.leap_seconds",
                format!("{}: expected 0 to 100 s", g.leap_seconds),
            ));
        }
        if g.lever_arm.iter().any(|v| !v.is_finite()) {
            return Err(err(origin, "gnss.lever_arm", "must be finite"));
        }
        if let Some(q) = g.qualities.iter().find(|q| !(1..=6).contains(*q)) {
            return Err(err(
                origin,
                "gnss.qualities",
                format!("{q}: RTKLIB Q values are 1 to 6"),
            ));
        }
        if g.qualities.is_empty() {
            return Err(err(
                origin,
                "gnss.qualities",
                "empty: no epoch would be used",
            ));
        }
        positive(origin, "gnss.sigma_scale", g.sigma_scale)?;
        non_negative(origin, "gnss.sigma_floor_m", g.sigma_floor_m)?;
        let n = &self.noise;
        for (k, v) in [
            ("noise.gyro_arw_deg_per_sqrt_h", n.gyro_arw_deg_per_sqrt_h),
            (
                "noise.accel_vrw_m_per_s_per_sqrt_h",
                n.accel_vrw_m_per_s_per_sqrt_h,
            ),
            ("noise.gyro_gm_sigma_deg_per_h", n.gyro_gm_sigma_deg_per_h),
            ("noise.accel_gm_sigma_mg", n.accel_gm_sigma_mg),
            (
                "noise.gyro_bias_rw_deg_per_h_per_sqrt_h",
                n.gyro_bias_rw_deg_per_h_per_sqrt_h,
            ),
            ("noise.gyro_scale_ppm", n.gyro_scale_ppm),
            ("noise.accel_scale_ppm", n.accel_scale_ppm),
            ("noise.scale_tau_s", n.scale_tau_s),
        ] {
            non_negative(origin, k, v)?;
        }
        positive(origin, "noise.gyro_gm_tau_s", n.gyro_gm_tau_s)?;
        positive(origin, "noise.accel_gm_tau_s", n.accel_gm_tau_s)?;
        let s = &self.startup;
        positive(origin, "startup.static_s", s.static_s)?;
        if let Some(h) = s.heading_deg
            && !h.is_finite()
        {
            return Err(err(origin, "startup.heading_deg", "must be finite"));
        }
        non_negative(origin, "startup.course_speed", s.course_speed)?;
        non_negative(
            origin,
            "startup.course_distance_sigmas",
            s.course_distance_sigmas,
        )?;
        positive(
            origin,
            "startup.yaw_handover_sigma_deg",
            s.yaw_handover_sigma_deg,
        )?;
        positive(origin, "startup.course_window_s", s.course_window_s)?;
        non_negative(origin, "startup.reprocess_s", s.reprocess_s)?;
        positive(
            origin,
            "startup.course_sigma_max_deg",
            s.course_sigma_max_deg,
        )?;
        non_negative(
            origin,
            "startup.course_sigma_target_deg",
            s.course_sigma_target_deg,
        )?;
        non_negative(origin, "startup.course_settle_s", s.course_settle_s)?;
        positive(origin, "startup.search_s", s.search_s)?;
        positive(origin, "startup.min_static_s", s.min_static_s)?;
        if s.min_static_s > s.search_s {
            return Err(err(
                origin,
                "startup.min_static_s",
                format!(
                    "{} s is longer than startup.search_s = {} s: no static span could qualify",
                    s.min_static_s, s.search_s
                ),
            ));
        }
        for (k, v) in [
            ("startup.standstill.window_s", s.standstill.window_s),
            (
                "startup.standstill.gyro_sigma_deg_per_s",
                s.standstill.gyro_sigma_deg_per_s,
            ),
            (
                "startup.standstill.accel_sigma_mps2",
                s.standstill.accel_sigma_mps2,
            ),
            ("startup.standstill.threshold", s.standstill.threshold),
        ] {
            if let Some(v) = v {
                positive(origin, k, v)?;
            }
        }
        let sg = &s.sigma;
        for (k, v) in [
            ("startup.sigma.level_deg", sg.level_deg),
            ("startup.sigma.heading_deg", sg.heading_deg),
            ("startup.sigma.vel_mps", sg.vel_mps),
            ("startup.sigma.pos_m", sg.pos_m),
            ("startup.sigma.gyro_bias_deg_per_h", sg.gyro_bias_deg_per_h),
            ("startup.sigma.accel_bias_mg", sg.accel_bias_mg),
        ] {
            positive(origin, k, v)?;
        }
        let f = &self.filter;
        if ModelKind::from_states(f.model).is_none() {
            return Err(err(
                origin,
                "filter.model",
                format!("{}: expected {}", f.model, ModelKind::CHOICES),
            ));
        }
        kestrel_signal::PrefilterSpec::parse(&f.prefilter)
            .map_err(|e| err(origin, "filter.prefilter", e))?;
        f.gate.gate().map_err(|m| err(origin, "filter.gate", m))?;
        if f.propagate_every == 0 {
            return Err(err(origin, "filter.propagate_every", "0: expected >= 1"));
        }
        for c in &f.constraints {
            if !CONSTRAINTS.contains(&c.as_str()) {
                return Err(constraint_error(origin, c));
            }
        }
        positive(origin, "filter.nhc_sigma_mps", f.nhc_sigma_mps)?;
        positive(origin, "filter.nhc_min_speed_mps", f.nhc_min_speed_mps)?;
        let o = &self.odometer;
        positive(origin, "odometer.sigma_mps", o.sigma_mps)?;
        positive(origin, "odometer.scale_sigma", o.scale_sigma)?;
        if !(o.scale.is_finite() && o.scale.abs() < 0.5) {
            return Err(err(
                origin,
                "odometer.scale",
                format!("{}: expected a fraction within (-0.5, 0.5)", o.scale),
            ));
        }
        if !o.time_offset_s.is_finite() {
            return Err(err(
                origin,
                "odometer.time_offset_s",
                "expected a finite number of seconds",
            ));
        }
        if let Some(m) = f.nhc_mounting_deg
            && !m.iter().all(|a| a.is_finite() && a.abs() < 45.0)
        {
            return Err(err(
                origin,
                "filter.nhc_mounting_deg",
                format!("{m:?}: expected finite angles within 45 deg"),
            ));
        }
        Ok(())
    }

    /// The lever arm in body RFU (m).
    pub fn lever_arm_rfu(&self) -> Vector3<f64> {
        let l = Vector3::from(self.gnss.lever_arm);
        match self.gnss.lever_arm_frame {
            LeverFrame::Rfu => l,
            LeverFrame::Frd => rotate(&frd_to_rfu_matrix(), &l),
        }
    }

    /// The error model's noise in SI units.
    pub fn ins_noise(&self) -> InsNoise {
        let n = &self.noise;
        InsNoise {
            gyro_arw: units::deg_per_sqrt_h(n.gyro_arw_deg_per_sqrt_h),
            accel_vrw: units::m_per_s_per_sqrt_h(n.accel_vrw_m_per_s_per_sqrt_h),
            gyro_gm: (units::deg_per_h(n.gyro_gm_sigma_deg_per_h), n.gyro_gm_tau_s),
            accel_gm: (units::mg(n.accel_gm_sigma_mg), n.accel_gm_tau_s),
            // (deg/h)/sqrt(h) = (deg/h)/(60 sqrt(s)).
            gyro_bias_rw: units::deg_per_h(n.gyro_bias_rw_deg_per_h_per_sqrt_h) / 60.0,
            gyro_scale_gm: (units::ppm(n.gyro_scale_ppm), n.scale_tau_s),
            accel_scale_gm: (units::ppm(n.accel_scale_ppm), n.scale_tau_s),
        }
    }

    /// The integrator configuration of this set-up, on
    /// `IntegratorConfig::default()` for everything a set-up does not say
    /// (discretization, INS-only, covariance recording, smoothing).
    pub fn integrator_config(&self) -> Result<IntegratorConfig, NavError> {
        let origin = "set-up";
        let s = &self.startup;
        let heading = s.heading_deg.map(units::deg);
        let init = match s.alignment {
            AlignmentKind::Auto => Initialization::Auto,
            AlignmentKind::Static => Initialization::StaticAlignment {
                duration: s.static_s,
                heading,
            },
        };
        let defaults = IntegratorConfig::default();
        let mut cfg = IntegratorConfig {
            prefilter: kestrel_signal::PrefilterSpec::parse(&self.filter.prefilter)
                .map_err(|e| err(origin, "filter.prefilter", e))?,
            model: ModelKind::from_states(self.filter.model).ok_or_else(|| {
                err(
                    origin,
                    "filter.model",
                    format!("{}: expected {}", self.filter.model, ModelKind::CHOICES),
                )
            })?,
            noise: self.ins_noise(),
            propagate_every: self.filter.propagate_every,
            lever_arm: self.lever_arm_rfu(),
            gate: self
                .filter
                .gate
                .gate()
                .map_err(|m| err(origin, "filter.gate", m))?,
            use_gnss_velocity: self.gnss.use_velocity,
            zupt: crate::constraints::ZuptConfig {
                standstill: standstill_config(&s.standstill),
                ..crate::constraints::ZuptConfig::default()
            },
            nhc: crate::constraints::NhcConfig {
                sigma: self.filter.nhc_sigma_mps,
                min_speed: self.filter.nhc_min_speed_mps,
                mounting: self
                    .filter
                    .nhc_mounting_deg
                    .map_or([0.0, 0.0], |m| [units::deg(m[0]), units::deg(m[1])]),
                ..crate::constraints::NhcConfig::default()
            },
            odometer: crate::odometer::OdometerConfig {
                sigma: self.odometer.sigma_mps,
                scale: self.odometer.scale,
                scale_sigma: self.odometer.scale_sigma,
                ..crate::odometer::OdometerConfig::default()
            },
            init,
            sigma: InitialSigma {
                level: units::deg(s.sigma.level_deg),
                heading: units::deg(s.sigma.heading_deg),
                vel: s.sigma.vel_mps,
                pos: s.sigma.pos_m,
                gyro_bias: units::deg_per_h(s.sigma.gyro_bias_deg_per_h),
                accel_bias: units::mg(s.sigma.accel_bias_mg),
            },
            alignment: AlignmentConfig {
                standstill: standstill_config(&s.standstill),
                search_s: s.search_s,
                min_static_s: s.min_static_s,
            },
            heading: HeadingConfig {
                initial: heading,
                course_speed: s.course_speed,
                course_distance_sigmas: s.course_distance_sigmas,
                course_window_s: s.course_window_s,
                course_sigma_max: units::deg(s.course_sigma_max_deg),
                course_sigma_target: units::deg(s.course_sigma_target_deg),
                course_settle_s: s.course_settle_s,
                yaw_estimator: s.yaw_estimator,
                yaw_handover_sigma: units::deg(s.yaw_handover_sigma_deg),
                constant_velocity_while_unknown: s.constant_velocity_while_unknown,
                reprocess_s: s.reprocess_s,
                ..HeadingConfig::default()
            },
            imu_rate_hz: self.imu.rate_hz,
            imu_faults: ImuFaultConfig {
                gap_periods: self
                    .imu
                    .gap_periods
                    .unwrap_or(defaults.imu_faults.gap_periods),
                gap_reset_s: self
                    .imu
                    .gap_reset_s
                    .unwrap_or(defaults.imu_faults.gap_reset_s),
                gyro_range: self.imu.range_gyro.map(|r| match self.imu.gyro_unit() {
                    GyroUnit::RadPerS => r,
                    GyroUnit::DegPerS => units::deg_per_s(r),
                }),
                accel_range: self.imu.range_accel.map(|r| match self.imu.accel_unit() {
                    AccelUnit::MPerS2 => r,
                    AccelUnit::G => units::g(r),
                }),
                ..defaults.imu_faults
            },
            ..defaults
        };
        set_constraints(&mut cfg, self.filter.constraints.iter().map(String::as_str))
            .map_err(|c| constraint_error(origin, c))?;
        Ok(cfg)
    }

    /// Read an IMU file: samples in body RFU, SI units, GNSS time, plus what
    /// the reader found. For `logger`, the time tags are `<path>.tag`.
    pub fn read_imu(&self, path: &Path) -> Result<ImuRead, NavError> {
        let i = &self.imu;
        let mut read = ImuRead {
            samples: Vec::new(),
            skipped_lines: 0,
            duplicates_dropped: 0,
            tick_fit: None,
            tick_fit_rms_ms: None,
            tags_used: None,
            mean_rate_hz: 0.0,
            median_step_s: 0.0,
            step_jitter_s: 0.0,
            saturated: 0,
            warnings: Vec::new(),
        };
        let (raw, instantaneous): (Vec<SensorSample>, bool) = match i.format {
            ImuFormat::Kestrel => (
                io::kestrel_csv::read_imu(path)?
                    .into_iter()
                    .map(|s| SensorSample {
                        t: s.t,
                        gyro: s.gyro,
                        accel: s.accel,
                    })
                    .collect(),
                false,
            ),
            ImuFormat::Kfgins => (io::kfgins::read_imu_raw(path)?, false),
            ImuFormat::Logger => {
                let l = io::logger::read(path, &io::logger::tag_path(path))?;
                read.skipped_lines = l.skipped_lines;
                read.duplicates_dropped = l.duplicates_dropped;
                read.tick_fit = Some(l.fit);
                read.tick_fit_rms_ms = Some(l.fit_rms_ms);
                read.tags_used = Some(l.tags_used);
                (l.samples, true)
            }
            ImuFormat::Csv => {
                let c = i
                    .columns
                    .as_ref()
                    .ok_or_else(|| err("set-up", "imu.columns", "missing for format \"csv\""))?;
                let cols = io::named_csv::NamedColumns {
                    t: c.t.clone(),
                    gyro: c.gyro.clone(),
                    accel: c.accel.clone(),
                };
                let r = io::named_csv::read(path, &cols, i.time_unit.seconds())?;
                read.skipped_lines = r.skipped_lines;
                (r.samples, false)
            }
        };
        // Saturation, in the file's units.
        let sat = |v: &Vector3<f64>, r: Option<f64>| r.is_some_and(|r| v.amax() >= r);
        read.saturated = raw
            .iter()
            .filter(|s| sat(&s.gyro, i.range_gyro) || sat(&s.accel, i.range_accel))
            .count();
        read.samples = self.convert_imu(&raw, instantaneous)?;
        let steps: Vec<f64> = read.samples.windows(2).map(|w| w[1].t - w[0].t).collect();
        if let (Some(first), Some(last)) = (read.samples.first(), read.samples.last())
            && last.t > first.t
        {
            read.mean_rate_hz = (read.samples.len() - 1) as f64 / (last.t - first.t);
        }
        let mut sorted = steps.clone();
        sorted.sort_by(f64::total_cmp);
        read.median_step_s = sorted.get(sorted.len() / 2).copied().unwrap_or(0.0);
        read.step_jitter_s = mean_std(&steps).1;
        if let Some(r) = i.rate_hz
            && read.mean_rate_hz > 0.0
            && (read.mean_rate_hz / r - 1.0).abs() > 0.1
        {
            read.warnings.push(format!(
                "imu: mean sample rate {:.1} Hz differs from rate_hz = {r} Hz by more than 10 %",
                read.mean_rate_hz
            ));
        }
        if read.saturated > 0 {
            read.warnings.push(format!(
                "imu: {} samples at or beyond range_gyro / range_accel (saturated)",
                read.saturated
            ));
        }
        Ok(read)
    }

    /// The set-up's conversion of raw samples (file axes, units and time):
    /// rotate to body RFU, scale to SI, add `time_offset_s`, and, for
    /// `instantaneous` samples, average neighbours into interval means.
    pub fn convert_imu(
        &self,
        raw: &[SensorSample],
        instantaneous: bool,
    ) -> Result<Vec<ImuSample>, NavError> {
        let i = &self.imu;
        let rot = i.rotation().map_err(|m| err("set-up", "imu.axes", m))?;
        let gyro_si = match i.gyro_unit() {
            GyroUnit::RadPerS => None,
            GyroUnit::DegPerS => Some(units::deg_per_s as fn(f64) -> f64),
        };
        let accel_si = match i.accel_unit() {
            AccelUnit::MPerS2 => None,
            AccelUnit::G => Some(units::g as fn(f64) -> f64),
        };
        let identity = rot == Matrix3::identity();
        let convert = |s: &SensorSample| {
            let (mut g, mut a) = if identity {
                (s.gyro, s.accel)
            } else {
                (rotate(&rot, &s.gyro), rotate(&rot, &s.accel))
            };
            if let Some(f) = gyro_si {
                g = g.map(f);
            }
            if let Some(f) = accel_si {
                a = a.map(f);
            }
            ImuSample {
                t: s.t + i.time_offset_s,
                gyro: g,
                accel: a,
            }
        };
        let inst: Vec<ImuSample> = raw.iter().map(convert).collect();
        Ok(if instantaneous {
            // Instantaneous samples to the crate's interval-mean convention
            // (see `ImuSample`): the trapezoid of neighbouring samples.
            let mut out = inst.clone();
            for k in 1..out.len() {
                out[k].gyro = (inst[k - 1].gyro + inst[k].gyro) * 0.5;
                out[k].accel = (inst[k - 1].accel + inst[k].accel) * 0.5;
            }
            out
        } else {
            inst
        })
    }

    /// Read a GNSS file: GPST, quality filter, sigma scale and floor, and the
    /// RTK-fixed epochs for scoring.
    pub fn read_gnss_report(&self, path: &Path) -> Result<GnssRead, NavError> {
        let g = &self.gnss;
        let text = io::read_text(path)?;
        let kind = match g.format {
            GnssFormat::Auto => io::sniff_gnss(&text)
                .ok_or_else(|| NavError::Data(format!("{}: empty GNSS file", path.display())))?,
            GnssFormat::Rtklib => io::GnssFileKind::Rtklib,
            GnssFormat::Kestrel => io::GnssFileKind::Kestrel,
            GnssFormat::Kfgins => io::GnssFileKind::Kfgins,
        };
        let (epochs, reader_floored): (Vec<(GnssFix, Option<u8>)>, usize) = match kind {
            io::GnssFileKind::Rtklib => {
                let e = io::rtklib::parse_pos(path, &text)?;
                let floored = e.iter().filter(|e| e.floored).count();
                (e.into_iter().map(|e| (e.fix, Some(e.q))).collect(), floored)
            }
            io::GnssFileKind::Kestrel | io::GnssFileKind::Kfgins => {
                let g = if kind == io::GnssFileKind::Kestrel {
                    io::kestrel_csv::parse_gnss(path, &text)?
                } else {
                    io::kfgins::parse_gnss(path, &text)?
                };
                (g.fixes.into_iter().map(|f| (f, None)).collect(), g.floored)
            }
        };
        let shift = match g.time_base {
            TimeBase::Gpst => 0.0,
            TimeBase::Utc => f64::from(g.leap_seconds),
        };
        let n = epochs.len();
        let has_q = epochs.iter().any(|e| e.1.is_some());
        let mut fixes = Vec::with_capacity(n);
        let mut fixed = Vec::new();
        let (mut dropped, mut floored) = (0, 0);
        for (mut f, q) in epochs {
            if shift != 0.0 {
                f.t += shift;
            }
            if q == Some(1) {
                fixed.push(f);
            }
            if let Some(q) = q
                && !g.qualities.contains(&q)
            {
                dropped += 1;
                continue;
            }
            if g.sigma_scale != 1.0 {
                f.sigma *= g.sigma_scale;
                f.sigma_vel *= g.sigma_scale;
            }
            if f.sigma.iter().any(|s| *s < g.sigma_floor_m) {
                floored += 1;
                f.sigma = f.sigma.map(|s| s.max(g.sigma_floor_m));
            }
            fixes.push(f);
        }
        let mut warnings = Vec::new();
        if reader_floored > 0 {
            warnings.push(format!(
                "gnss: {reader_floored} of {n} epochs in the file had a standard deviation below {} m (zero included; raised to it by the reader)",
                io::SIGMA_FLOOR_M
            ));
        }
        if floored > 0 {
            warnings.push(format!(
                "gnss: {floored} of {} epochs had a position sigma below sigma_floor_m = {} m (raised to it)",
                fixes.len(),
                g.sigma_floor_m
            ));
        }
        if fixes.is_empty() {
            return Err(NavError::Data(format!(
                "{}: no GNSS epoch has a quality in gnss.qualities = {:?}",
                path.display(),
                g.qualities
            )));
        }
        Ok(GnssRead {
            fixes,
            fixed: has_q.then_some(fixed),
            epochs: n,
            dropped_quality: dropped,
            floored,
            reader_floored,
            warnings,
        })
    }

    /// [`Self::read_gnss_report`]'s epochs for the filter.
    pub fn read_gnss(&self, path: &Path) -> Result<Vec<GnssFix>, NavError> {
        Ok(self.read_gnss_report(path)?.fixes)
    }

    /// The resolved sensor axes in words, e.g.
    /// `"sensor x -> back, y -> right, z -> up (body right-forward-up)"`.
    pub fn describe_axes(&self) -> Result<String, NavError> {
        let m = self
            .imu
            .rotation()
            .map_err(|e| err("set-up", "imu.axes", e))?;
        let parts: Vec<String> = ["x", "y", "z"]
            .iter()
            .enumerate()
            .map(|(i, a)| {
                let c: Vector3<f64> = m.column(i).into_owned();
                match direction_name(&c) {
                    Some(n) => format!("{a} -> {n}"),
                    None => format!("{a} -> [{:.4}, {:.4}, {:.4}] RFU", c[0], c[1], c[2]),
                }
            })
            .collect();
        Ok(format!(
            "sensor {} (body right-forward-up)",
            parts.join(", ")
        ))
    }
}

/// The standstill detector's configuration: the library default with the
/// keys a set-up gives (the one place that knows [`StandstillConfig`]'s
/// fields).
pub fn standstill_config(s: &StandstillSetup) -> StandstillConfig {
    let mut c = StandstillConfig::default();
    if let Some(v) = s.window_s {
        c.window_s = v;
    }
    if let Some(v) = s.gyro_sigma_deg_per_s {
        c.gyro_sigma = units::deg_per_s(v);
    }
    if let Some(v) = s.accel_sigma_mps2 {
        c.accel_sigma = v;
    }
    if let Some(v) = s.threshold {
        c.threshold = v;
    }
    c
}

const TEMPLATE: &str = r#"# Kestrel sensor set-up (TOML). Every key is shown with its default;
# delete what you do not need. Units are in the key names or comments.
# Body frame: right-forward-up (RFU). Times: GPST seconds.

[imu]
# File format: "kestrel" (t,gyro_x..,accel_x.. in rad/s, m/s^2, RFU),
# "logger" (raw logger csv in g and deg/s, with <file>.tag time tags),
# "kfgins" (increments, FRD), or "csv" (any CSV with a header; see columns).
format = "kestrel"
# Time unit of the csv time column: "s", "ms", "us" or "ns" (csv only).
time_unit = "s"
# Units in the file (default: the format's own: logger "deg/s" and "g",
# every other format "rad/s" and "m/s^2").
# gyro_unit = "rad/s"        # or "deg/s"
# accel_unit = "m/s^2"       # or "g"
# Sensor axes as body directions, one of:
# axes = "x=back,y=right,z=up"   # each of x, y, z: forward/back/right/left/up/down
# axes = "FRD"                   # 3 letters for x, y, z: F B R L U D (NED = FRD)
# rpy_deg = [180.0, 0.0, 180.0]  # Groves misalignment angles (deg):
#                                # C_s^FRD = R1(r) R2(p) R3(y), then FRD -> RFU
# (default: the format's own axes: FRD for kfgins, RFU otherwise)
# Nominal sample rate (Hz); default: from the data (a warning when 10 % off).
# rate_hz = 100.0
# Added to IMU times to put them on GNSS time (s).
time_offset_s = 0.0
# The lag left after time_offset_s, estimated from the data (gyro heading
# rate against the GNSS course rate): "check" (report it, warn above 50 ms),
# "apply" (also remove it from the IMU times), "report" (report it, no
# warning: a hand-held or slipping platform, whose heading is not its course)
# or "off".
time_offset_estimate = "check"
# Measurement ranges per axis, in gyro_unit / accel_unit: samples at the
# range are saturated, replaced by the last good value with the covariance
# grown, and named in a warning (checked in body axes: exact for axis
# permutations, approximate for other mountings).
# range_gyro = 2000.0
# range_accel = 16.0
# A step longer than gap_periods sample periods is a gap (integrated and
# counted); one longer than gap_reset_s (s) is not integrated: position,
# velocity and heading are re-initialised from the following GNSS fixes.
# gap_periods = 5.0
# gap_reset_s = 1.0
# Columns of a "csv" file, matched by header name:
# columns = { t = "time", gyro = ["gx", "gy", "gz"], accel = ["ax", "ay", "az"] }

[gnss]
# "auto" (recognised from the content), "rtklib", "kestrel" or "kfgins".
format = "auto"
# Time scale of the file: "gpst" or "utc" (UTC + leap_seconds = GPST).
time_base = "gpst"
leap_seconds = 18
# Antenna minus IMU in the body frame (m), in lever_arm_frame ("RFU" or "FRD").
lever_arm = [0.0, 0.0, 0.0]
lever_arm_frame = "RFU"
# RTKLIB Q values used (1 fixed, 2 float, 3 SBAS, 4 DGPS, 5 single, 6 PPP).
qualities = [1, 2]
# Every position and velocity sigma is multiplied by sigma_scale; position
# sigmas below sigma_floor_m (m) are raised to it, with a warning.
sigma_scale = 1.0
sigma_floor_m = 0.01
# Use the GNSS velocity where a fix has one.
use_velocity = false

[noise]
# Consumer MEMS defaults (BMI088 / ICM-class with vibration margin).
gyro_arw_deg_per_sqrt_h = 1.0
accel_vrw_m_per_s_per_sqrt_h = 0.1
gyro_gm_sigma_deg_per_h = 50.0
gyro_gm_tau_s = 300.0
accel_gm_sigma_mg = 2.0
accel_gm_tau_s = 300.0
gyro_bias_rw_deg_per_h_per_sqrt_h = 0.0
# Scale factors of the 21-state model (ppm; correlation time in s, 0 for a
# random constant).
gyro_scale_ppm = 1000.0
accel_scale_ppm = 1000.0
scale_tau_s = 3600.0

[startup]
# "auto" (standstill detector, any start) or "static" (first static_s seconds).
alignment = "auto"
static_s = 10.0
# Known initial heading, clockwise from north (deg); default: unknown.
# heading_deg = 90.0
# The GNSS course sets the heading above course_speed (m/s) over a baseline
# of course_distance_sigmas horizontal sigmas, reaching back to a fix at most
# course_window_s (s) older than the newest; of those chords the one whose
# sigma (the fixes' noise over its length, a quarter of the gyros' turn
# over it, half the heading's swing beyond that turn) is smallest, when at
# most course_sigma_max_deg. The heading it gives is the chord's direction
# plus half that turn, with the sigma startup.sigma.heading_deg (the body's
# offset from its course) and the chord's together.
course_speed = 1.0
course_distance_sigmas = 10.0
course_window_s = 30.0
course_sigma_max_deg = 10.0
# A heading from a course of more than course_sigma_target_deg is refined,
# course_settle_s (s; 0: never) later or at the first course within the
# target, by the best course since (a chord grows with the distance
# travelled: on 2 cm fixes at 0.4 m/s the first has 5 deg of noise, one 4 s
# later 1 deg); and again, at most every course_settle_s, by a course within
# the target once the heading has drifted past it.
course_sigma_target_deg = 1.0
course_settle_s = 5.0
# Gaussian-sum yaw estimator while the heading is unknown; hand-over sigma (deg).
yaw_estimator = true
yaw_handover_sigma_deg = 5.0
# Until the heading is known the horizontal velocity is held constant,
# turning with the gyros (a random walk as large as the accelerations left
# out): with an unknown heading the strapdown's would point anywhere. Once
# it is found, the data since the start (up to reprocess_s seconds; 0:
# never) are processed again with it.
constant_velocity_while_unknown = true
reprocess_s = 600.0
# "auto": static span searched within search_s (s) of the start, at least
# min_static_s (s) long.
search_s = 60.0
min_static_s = 1.0

[startup.standstill]
# Standstill detector; a key left out keeps the library's default.
# window_s = 0.5                  # sliding window (s)
# gyro_sigma_deg_per_s = 1.0      # window-mean rate tolerated at rest (deg/s)
# accel_sigma_mps2 = 0.1          # specific-force spread at rest, vibration included (m/s^2)
# threshold = 4.0                 # test statistic threshold

[startup.sigma]
# Initial error-state standard deviations.
level_deg = 1.0
heading_deg = 10.0
vel_mps = 0.1
pos_m = 1.0
gyro_bias_deg_per_h = 200.0
accel_bias_mg = 20.0

[filter]
# Error model: 18, 15, 16 or 21 states (21: the 15 plus gyro and
# accelerometer scale factors, as KF-GINS carries; 16: the 15 plus the
# odometer scale factor, chosen by itself with --odometer).
model = 18
# Prefilter spec for every IMU channel: none, ma:LEN, ema:HZ, fir:TAPS:HZ,
# butter:ORDER:HZ, cheby1:ORDER:RIPPLE_DB:HZ, bessel:ORDER:HZ.
prefilter = "none"
# Innovation gate: "off", "nis:T", or a probability such as 0.999 (the
# chi-square quantile of the NIS); after 5 consecutive
# rejections the filter re-acquires from GNSS, with a warning.
gate = 0.999999
# Propagate the covariance every k IMU samples.
propagate_every = 1
# Motion constraints: any of "nhc" (a car's zero lateral and vertical
# velocity, at 10 Hz above nhc_min_speed_mps, off in hard turns, gated)
# "zupt" (zero velocity at a standstill, by [startup.standstill]'s
# detector) and "zaru" (zero angular rate there: the gyro biases, the
# vertical one included).
constraints = []
nhc_sigma_mps = 0.1
# Below this speed (m/s) the NHC is off: at a stop it says nothing, and a
# skid-steer robot may pivot on the spot.
nhc_min_speed_mps = 0.2
# Direction of travel in the body frame [pitch, yaw] (deg); without it a
# calibration pass without the constraint estimates it.
# nhc_mounting_deg = [0.0, 0.0]

[odometer]
# Wheel-speed readings, used with `kestrel run --odometer FILE` (CSV with
# the header t,speed: s, forward m/s). Standard deviation of one reading:
sigma_mps = 0.1
# Scale factor the readings are known to carry (0.01: 1 % fast), and its
# standard deviation: the 16-state model estimates it from there.
scale = 0.0
scale_sigma = 0.02
# Added to the file's times to put them on GNSS time (s); a wheel speed
# logged with the IMU needs the same value as imu.time_offset_s.
time_offset_s = 0.0
"#;

#[cfg(test)]
mod tests {
    use super::*;

    /// A mangled axes text gives a one-line error (found by
    /// tests/fuzz_inputs.rs: the text was echoed verbatim).
    #[test]
    fn axes_errors_stay_on_one_line() {
        let long = "F".repeat(5000);
        for text in ["FR\nD", "F\nF", "x=f,y=l\n,z=q", long.as_str()] {
            let m = parse_axes(text).expect_err("not axes");
            assert!(!m.contains(['\n', '\r']) && m.len() < 1000, "{m:?}");
        }
    }
}
