//! `kestrel run`: the integrator on a recording.

use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::{Args, ValueEnum};
use kestrel_nav::earth::enu_difference;
use kestrel_nav::imu::ImuSample;
use kestrel_nav::integrator::{GnssFix, IntegratorConfig, ModelKind, Solution, SolutionRecord};
use kestrel_nav::io::{drive0708, kestrel_csv, kfgins};
use kestrel_nav::mechanization::NavState;
use kestrel_nav::navigator::NavEvent;
use kestrel_nav::protocol::{outage_windows, remove_windows};
use kestrel_nav::setup::{ImuFormat, SensorSetup};
use kestrel_signal::PrefilterSpec;
use kestrel_sim::scenario::Scenario;
use nalgebra::Vector3;
use serde_json::json;

use crate::CliError;
use crate::output::Staging;
use crate::plot::{Series, panels};

/// Input formats of the IMU file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Format {
    /// The project's CSV (see kestrel-nav io::kestrel_csv).
    Kestrel,
    /// The raw logger csv of drive_0708 / walk_0827 (its `.tag` file next to
    /// it; also accepted as `logger`). Without --setup, the drive's set-up
    /// (data/drive_0708/setup.toml) gives its axes, time offset, lever arm
    /// and tuning, so the drive's numbers stay as they were.
    #[value(alias = "logger")]
    Drive0708,
    /// KF-GINS IMU increments file.
    Kfgins,
}

/// Arguments of `kestrel run`.
#[derive(Debug, Args)]
pub struct RunArgs {
    /// IMU file.
    #[arg(long)]
    pub imu: PathBuf,
    /// GNSS file: kestrel CSV, RTKLIB .pos or KF-GINS (recognised from the content).
    #[arg(long)]
    pub gnss: PathBuf,
    /// Truth file (kestrel truth CSV) to score against.
    #[arg(long)]
    pub truth: Option<PathBuf>,
    /// Sensor set-up file (TOML; `kestrel setup --template`): formats, axes,
    /// units, time offset, lever arm, noise, start-up and filter. Every other
    /// option given overrides it.
    #[arg(long)]
    pub setup: Option<PathBuf>,
    /// Format of the IMU file [default: the set-up's, else kestrel]. Without
    /// --setup, drive0708 (alias logger) uses data/drive_0708/setup.toml as
    /// its set-up.
    #[arg(long, value_enum)]
    pub format: Option<Format>,
    /// Prefilter spec applied to every IMU channel [default: the set-up's, else none].
    #[arg(long)]
    pub prefilter: Option<String>,
    /// Error model: 18, 15, 16 or 21 states (21: with IMU scale factors;
    /// 16: with the odometer scale factor, the one --odometer takes).
    #[arg(long)]
    pub model: Option<u32>,
    /// Keep one GNSS epoch every S seconds.
    #[arg(long)]
    pub gnss_interval: Option<f64>,
    /// Add seeded Gaussian noise of M metres per axis to the GNSS the filter sees.
    #[arg(long)]
    pub gnss_noise: Option<f64>,
    /// Seed for the GNSS noise and for initial errors of scenario runs.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// GNSS outages OFF/PERIOD seconds (e.g. 15/45: 15 s off in every 45 s, from 40 s on).
    #[arg(long)]
    pub outage: Option<String>,
    /// Ignore GNSS after initialisation.
    #[arg(long)]
    pub ins_only: bool,
    /// Scenario JSON (from `kestrel simulate`) giving the filter set-up.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Noise parameters identified by `kestrel analyze` (its noise.json).
    #[arg(long)]
    pub noise: Option<PathBuf>,
    /// Also write the RTS-smoothed solution (solution_smoothed.csv).
    #[arg(long)]
    pub smooth: bool,
    /// GNSS innovation gate: "off", "nis:T" (a NIS threshold) or a
    /// probability such as 0.999 (the chi-square quantile) [default: the
    /// set-up's, else 0.999999].
    #[arg(long)]
    pub gate: Option<String>,
    /// Wheel-speed file (CSV with the header t,speed: s, forward m/s) for
    /// odometer aiding; its times plus the set-up's odometer.time_offset_s
    /// must be on GNSS time. Selects the 16-state model (the 15 plus the
    /// odometer scale factor); another --model (18 included) is refused, and
    /// so is a set-up model other than 16 or 18 (the set-up's default).
    #[arg(long)]
    pub odometer: Option<PathBuf>,
    /// Motion constraints, comma-separated: "nhc" (a land vehicle's zero
    /// lateral and vertical velocity), "zupt" (zero velocity at a detected
    /// standstill), "zaru" (zero angular rate there), or "none" [default:
    /// the set-up's, else none].
    #[arg(long)]
    pub constraints: Option<String>,
    /// Exit with status 3 when the run raised any warning (the outputs and
    /// summary.json are written as usual), for scripts that must not accept
    /// a questionable result.
    #[arg(long)]
    pub strict: bool,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// No progress output.
    #[arg(long)]
    pub quiet: bool,
}

fn truth_states(path: &Path) -> Result<Vec<NavState>, CliError> {
    Ok(kestrel_csv::read_truth(path)?
        .into_iter()
        .map(|r| NavState {
            t: r.t,
            lat: r.lat,
            lon: r.lon,
            h: r.h,
            vel: r.vel,
            q_nb: kestrel_nav::attitude::quat_from_euler(r.rpy[0], r.rpy[1], r.rpy[2]),
        })
        .collect())
}

/// Parse `OFF/PERIOD`.
pub fn parse_outage(s: &str) -> Result<(f64, f64), CliError> {
    let bad = || {
        CliError(format!(
            "invalid --outage '{s}': expected OFF/PERIOD seconds, e.g. 15/45, with 0 < OFF < PERIOD"
        ))
    };
    let (a, b) = s.split_once('/').ok_or_else(bad)?;
    let (off, period): (f64, f64) = (
        a.trim().parse().map_err(|_| bad())?,
        b.trim().parse().map_err(|_| bad())?,
    );
    if !(off > 0.0 && period > off && period.is_finite()) {
        return Err(bad());
    }
    Ok((off, period))
}

/// One scored epoch: time, ENU error, 3-sigma envelope.
pub type TracePoint = (f64, Vector3<f64>, Vector3<f64>);
/// A scored run: trace, RMS and max per axis (E, N, U, horizontal).
type Scored = (Vec<TracePoint>, [f64; 4], [f64; 4]);

/// What a run produced, for the summary and the tests.
pub struct RunOutcome {
    /// The solution.
    pub solution: Solution,
    /// Per-axis RMS and max against the truth, if any: ([E, N, U, H], [E, N, U, H]).
    pub errors: Option<([f64; 4], [f64; 4])>,
    /// The same for the smoothed solution, with `--smooth`.
    pub smoothed_errors: Option<([f64; 4], [f64; 4])>,
    /// At the epochs of the GNSS fixes the filter was given: the per-axis
    /// RMS [E, N, U, H] of the fixes and of the forward solution against
    /// the same reference; with a truth file, or with the reference epochs
    /// and `--gnss-noise` (the fixes are the reference otherwise); not with
    /// `--ins-only`.
    pub gnss_errors: Option<([f64; 4], [f64; 4])>,
    /// With `--outage` and a reference: per outage window its start and the
    /// maximum horizontal and vertical error inside it (m).
    pub outage_drift: Vec<(f64, f64, f64)>,
    /// Error trace `(t, e, 3 sigma)` for plots.
    pub trace: Vec<TracePoint>,
    /// Wall time (s).
    pub elapsed_s: f64,
    /// The prefilter spec in effect.
    pub prefilter: String,
    /// Where the set-up came from.
    pub setup: String,
    /// One-line warnings of the readers and the set-up.
    pub warnings: Vec<String>,
    /// The IMU-to-GNSS lag estimated from the data, as a summary object.
    pub time_offset: serde_json::Value,
    /// The IMU timing as a summary object (mean rate, step median, jitter).
    pub imu_timing: serde_json::Value,
    /// The NHC mounting and where it came from (null without the NHC).
    pub nhc_mounting: serde_json::Value,
    /// Time of the first IMU sample (s).
    pub first_imu_t: f64,
    /// The odometer file and its settings (null without `--odometer`).
    pub odometer: serde_json::Value,
}

/// A lag estimate above this is reported as a warning (s).
const LAG_WARNING_S: f64 = 0.05;

/// Where the fine lag search finds nothing, a coarse lag (0.1 s grid,
/// sparse courses) above this is reported as a warning (s).
const COARSE_LAG_WARNING_S: f64 = 0.5;

/// With the NHC on: the mounting from the set-up, or from a calibration
/// pass (the same run without the constraint; the median direction of the
/// body velocity over the records that resolve it, see
/// `constraints::CALIBRATION_SPEED_SIGMAS`). Returns the summary object.
fn nhc_mounting(
    setup: &SensorSetup,
    configures: bool,
    imu: &[ImuSample],
    gnss: &[GnssFix],
    cfg: &mut IntegratorConfig,
    warnings: &mut Vec<String>,
) -> Result<serde_json::Value, CliError> {
    if !cfg.nhc.enabled {
        return Ok(serde_json::Value::Null);
    }
    if let (true, Some(m)) = (configures, setup.filter.nhc_mounting_deg) {
        return Ok(json!({"mounting_deg": m, "source": "set-up"}));
    }
    match kestrel_nav::constraints::calibrate_mounting(imu, gnss, cfg)? {
        Some((m, n)) => {
            cfg.nhc.mounting = m;
            let deg = [m[0].to_degrees(), m[1].to_degrees()];
            Ok(json!({
                "mounting_deg": deg,
                "source": format!("calibration pass ({n} records that resolve the direction of travel)"),
            }))
        }
        None => {
            warnings.push(kestrel_nav::constraints::calibration_refused_warning());
            Ok(json!({"mounting_deg": [0.0, 0.0], "source": "default (calibration failed)"}))
        }
    }
}

/// Fraction of the GNSS fixes that may lie outside the IMU span without a
/// warning.
const MAX_GNSS_OUTSIDE: f64 = 0.05;

/// Fraction of the IMU span the GNSS fixes must cover without a warning.
const MIN_GNSS_COVERAGE: f64 = 0.5;

/// Warnings about how the GNSS fixes cover the IMU record: fixes outside
/// it (unused), and a record mostly without fixes (INS only there).
/// Records that do not overlap at all are refused by the integrator.
fn coverage(imu: &[ImuSample], gnss: &[GnssFix], warnings: &mut Vec<String>) {
    let (Some(a), Some(b)) = (imu.first(), imu.last()) else {
        return;
    };
    let inside: Vec<f64> = gnss
        .iter()
        .map(|f| f.t)
        .filter(|t| *t >= a.t && *t <= b.t)
        .collect();
    let outside = gnss.len() - inside.len();
    // A few at either end are normal (receivers start and stop apart).
    if outside as f64 > MAX_GNSS_OUTSIDE * gnss.len() as f64 && !inside.is_empty() {
        warnings.push(format!(
            "GNSS: {outside} of {} fixes lie outside the IMU span [{:.3}, {:.3}] s and are not used (a truncated IMU file?)",
            gnss.len(),
            a.t,
            b.t
        ));
    }
    let span = b.t - a.t;
    if let (Some(f), Some(l)) = (inside.first(), inside.last())
        && span > 0.0
        && (l - f) / span < MIN_GNSS_COVERAGE
    {
        warnings.push(format!(
            "GNSS: the {} fixes inside the IMU record cover only {:.0} % of it ([{f:.3}, {l:.3}] s of [{:.3}, {:.3}] s): the rest is INS only",
            inside.len(),
            100.0 * (l - f) / span,
            a.t,
            b.t
        ));
    }
}

/// A coarse lag estimate beyond this is a different time base (s).
const TIME_BASE_LAG_S: f64 = 2.0;

/// Correlation the coarse estimate needs to refuse a run, and the factor by
/// which it must exceed the best correlation within +-1 s.
const TIME_BASE_CORRELATION: f64 = 0.2;
const TIME_BASE_FACTOR: f64 = 2.0;

/// Significance (`r sqrt(n)`) and course rates a coarse estimate needs.
const TIME_BASE_Z: f64 = 3.0;
const TIME_BASE_MIN_EPOCHS: usize = 40;

/// Gyro-to-course turn ratios beyond this factor (either way) are a unit
/// error (deg/s read as rad/s gives 57.3), refused.
const GYRO_UNIT_RATIO: f64 = 20.0;

/// Estimate the IMU-to-GNSS lag left after the set-up's `time_offset_s` and
/// check or apply it (the set-up's `imu.time_offset_estimate`). Refused: a
/// gyro turning 20 times faster or slower than the GNSS course (a unit
/// error), and GNSS and IMU time bases more than 2 s apart (UTC against GPS
/// time is 18 s), found by a coarse search over +-30 s.
fn time_offset(
    setup: &SensorSetup,
    imu: &mut [ImuSample],
    gnss: &[GnssFix],
    warnings: &mut Vec<String>,
) -> Result<serde_json::Value, CliError> {
    use kestrel_nav::setup::TimeOffsetUse;
    use kestrel_nav::time_offset::{TimeOffsetConfig, estimate_imu_lag};
    let mode = setup.imu.time_offset_estimate;
    let configured = setup.imu.time_offset_s;
    if mode == TimeOffsetUse::Off {
        return Ok(json!({"configured_s": configured, "estimate": "off"}));
    }
    let fine = estimate_imu_lag(imu, gnss, &TimeOffsetConfig::default());
    // Coarse: +-30 s on a 0.1 s grid, chords of 1 s or more and up to 5 s
    // (GNSS every 3 s still gives course rates).
    let coarse_cfg = TimeOffsetConfig {
        max_lag_s: 30.0,
        step_s: 0.1,
        chord_s: 1.0,
        max_gap_s: 4.0,
        min_correlation: TIME_BASE_CORRELATION,
        ..TimeOffsetConfig::default()
    };
    let coarse = estimate_imu_lag(imu, gnss, &coarse_cfg);
    // The correlation a consistent time base gives: the coarse curve's
    // highest within +-1 s, over the same course rates as its peak.
    let near = coarse
        .as_ref()
        .map_or(0.0, |c| c.correlation_within(1.0).max(0.0));
    let time_base = match &coarse {
        Ok(c) => json!({
            "lag_s": c.lag_s,
            "correlation": c.correlation,
            "correlation_within_1s": near,
            "gyro_to_course_rate": c.rate_ratio,
            "epochs_used": c.epochs_used,
        }),
        Err(e) => json!(format!("not estimated: {e}")),
    };
    // A coarse peak counts only when significant: z = r sqrt(n) against
    // the ~600 lags searched (noise alone reaches z = 3 rarely), over 40
    // course rates or more (a short overlap gave a false 26 s at r = 0.34
    // over 45: z = 2.3).
    let significant = |c: &kestrel_nav::time_offset::TimeOffset| {
        c.epochs_used >= TIME_BASE_MIN_EPOCHS
            && c.correlation * (c.epochs_used as f64).sqrt() >= TIME_BASE_Z
    };
    if let Ok(c) = &coarse
        && significant(c)
        && c.lag_s.abs() > TIME_BASE_LAG_S
        && c.correlation > TIME_BASE_FACTOR * near
    {
        return Err(CliError(format!(
            "time bases: the IMU turns match the GNSS course {:.1} s apart (correlation {:.2} against {near:.2} within +-1 s, {} epochs): are the GNSS times UTC and the IMU's GPS time (GPS - UTC = 18 s since 2017), or the other way round? Set imu.time_offset_s = {:.1} in the set-up (or imu.time_offset_estimate = \"off\" to skip this check)",
            c.lag_s,
            c.correlation,
            c.epochs_used,
            configured - c.lag_s
        )));
    }
    // Gyro units: from the fine estimate, else the coarse one (sparse GNSS).
    if let Some(to) = fine
        .as_ref()
        .ok()
        .or(coarse.as_ref().ok().filter(|c| significant(c)))
    {
        let r = to.rate_ratio;
        if r > GYRO_UNIT_RATIO || (r > 0.0 && r < 1.0 / GYRO_UNIT_RATIO) {
            return Err(CliError(format!(
                "gyro units: the gyro turns {r:.2} times as fast as the GNSS course ({} epochs, correlation {:.2}): {}; set imu.gyro_unit in the set-up",
                to.epochs_used,
                to.correlation,
                if r > 1.0 {
                    "deg/s read as rad/s gives 57.3"
                } else {
                    "rad/s read as deg/s gives 0.017"
                }
            )));
        }
    }
    match fine {
        Ok(to) => {
            let apply = mode == TimeOffsetUse::Apply;
            if apply {
                for s in imu.iter_mut() {
                    s.t -= to.lag_s;
                }
            } else if mode == TimeOffsetUse::Check && to.lag_s.abs() > LAG_WARNING_S {
                warnings.push(format!(
                    "time offset: the IMU time stamps lag GNSS by a further {:.3} s (correlation {:.2}, {} epochs) beyond imu.time_offset_s = {configured} s; if the platform heads where it moves (not hand-held or slipping), set imu.time_offset_s = {:.3} or imu.time_offset_estimate = \"apply\"",
                    to.lag_s,
                    to.correlation,
                    to.epochs_used,
                    configured - to.lag_s
                ));
            }
            if !(0.8..=1.25).contains(&to.rate_ratio) {
                warnings.push(format!(
                    "plausibility: the gyro turns {:.2} times as fast as the GNSS course ({} epochs): check imu.gyro_unit (deg/s read as rad/s gives 57.3) and imu.axes",
                    to.rate_ratio, to.epochs_used
                ));
            }
            Ok(json!({
                "configured_s": configured,
                "gyro_to_course_rate": to.rate_ratio,
                "estimated_lag_s": to.lag_s,
                "correlation": to.correlation,
                "epochs_used": to.epochs_used,
                "applied": apply,
                "use": format!("{mode:?}").to_lowercase(),
                "time_base_check": time_base,
            }))
        }
        Err(e) => {
            // The fine search (+-1 s) found nothing, while the coarse one
            // may have: a lag of a second or so is no time-base mistake but
            // still wrecks a fast platform (16 m of error at 16 m/s).
            if let Ok(c) = &coarse
                && significant(c)
                && c.lag_s.abs() > COARSE_LAG_WARNING_S
                && c.lag_s.abs() <= TIME_BASE_LAG_S
            {
                warnings.push(format!(
                    "time offset: the IMU time stamps lag GNSS by about {:.1} s (coarse search, correlation {:.2}, {} epochs; the fine one found nothing within its range: {e}) beyond imu.time_offset_s = {configured} s; if the platform heads where it moves, set imu.time_offset_s = {:.1}",
                    c.lag_s,
                    c.correlation,
                    c.epochs_used,
                    configured - c.lag_s
                ));
            }
            Ok(json!({
                "configured_s": configured,
                "estimate": format!("not estimated: {e}"),
                "time_base_check": time_base,
            }))
        }
    }
}

/// The set-up of a run: the file given, else for drive0708 the drive's
/// bundled one, else defaults that only choose the readers (all GNSS
/// qualities, no sigma floor) and leave the configuration to
/// `IntegratorConfig::default()`. Returns the set-up, whether it also gives
/// the configuration, and its name.
pub fn resolve_setup(a: &RunArgs) -> Result<(SensorSetup, bool, String), CliError> {
    let (mut setup, configures, name) = match (&a.setup, a.format) {
        (Some(p), _) => (SensorSetup::from_file(p)?, true, p.display().to_string()),
        (None, Some(Format::Drive0708)) => (
            drive0708::setup(),
            true,
            "data/drive_0708/setup.toml (built in)".to_string(),
        ),
        (None, _) => {
            let mut s = SensorSetup::default();
            s.gnss.qualities = (1..=6).collect();
            s.gnss.sigma_floor_m = 0.0;
            (s, false, "none (readers only)".to_string())
        }
    };
    if let Some(f) = a.format {
        setup.imu.format = match f {
            Format::Kestrel => ImuFormat::Kestrel,
            Format::Drive0708 => ImuFormat::Logger,
            Format::Kfgins => ImuFormat::Kfgins,
        };
        setup
            .validate(&name)
            .map_err(|e| CliError(format!("with --format: {e}")))?;
    }
    Ok((setup, configures, name))
}

fn score_truth(records: &[SolutionRecord], truth: &[NavState]) -> Scored {
    let mut trace = Vec::new();
    let (mut sq, mut mx) = ([0.0f64; 4], [0.0f64; 4]);
    let mut n = 0.0;
    for r in records {
        let Some(t) = kestrel_sim::sensors::truth_at(truth, r.t) else {
            continue;
        };
        let e = enu_difference((r.lat, r.lon, r.h), (t.lat, t.lon, t.h));
        for (i, v) in kestrel_nav::protocol::axes4(&e).into_iter().enumerate() {
            sq[i] += v * v;
            mx[i] = mx[i].max(v.abs());
        }
        n += 1.0;
        trace.push((r.t, e, r.sd_pos * 3.0));
    }
    let n = f64::max(n, 1.0);
    (trace, sq.map(|v| (v / n).sqrt()), mx)
}

/// At the epochs of `fixes`: the RMS [E, N, U, H] of the fixes and of the
/// solution's antenna position right after each
/// (`protocol::score_at_fixes`), against the truth's antenna position
/// (lever arm `lever`, body frame) or the reference fix of the same epoch
/// (`protocol::errors_against_fixes`); `None` when no epoch has both.
fn score_at_fixes(
    records: &[SolutionRecord],
    fixes: &[GnssFix],
    truth: Option<&[NavState]>,
    reference: Option<&[GnssFix]>,
    lever: &Vector3<f64>,
) -> Option<([f64; 4], [f64; 4])> {
    use kestrel_nav::protocol::{errors_against_fixes, score_at_fixes};
    match (truth, reference) {
        (Some(truth), _) => score_at_fixes(records, fixes, |f, rec| {
            let at = |t: f64| kestrel_sim::sensors::truth_antenna_at(truth, t, lever);
            let (a, b) = (at(f.t)?, at(rec.t)?);
            Some((
                enu_difference((f.lat, f.lon, f.h), a),
                enu_difference(rec.antenna, b),
            ))
        }),
        (None, Some(r)) => score_at_fixes(records, fixes, |f, rec| errors_against_fixes(r, f, rec)),
        (None, None) => None,
    }
}

fn score_reference(records: &[SolutionRecord], reference: &[GnssFix]) -> Scored {
    let errs = kestrel_nav::protocol::errors_at(records, reference);
    let s = kestrel_nav::protocol::stats(&errs);
    let trace = errs
        .iter()
        .map(|(t, e)| {
            let i = records
                .partition_point(|r| r.t < *t)
                .min(records.len().saturating_sub(1));
            (
                *t,
                *e,
                records.get(i).map_or(Vector3::zeros(), |r| r.sd_pos * 3.0),
            )
        })
        .collect();
    (
        trace,
        [s.rms[0], s.rms[1], s.rms[2], s.rms_h],
        [s.max[0], s.max[1], s.max[2], s.max_h],
    )
}

/// Read an IMU file in `format` (drive_0708: its `.tag` next to it).
pub fn load_imu(path: &Path, format: Format) -> Result<Vec<ImuSample>, CliError> {
    Ok(match format {
        Format::Kestrel => kestrel_csv::read_imu(path)?,
        Format::Kfgins => kfgins::read_imu(path)?,
        Format::Drive0708 => {
            let tag = PathBuf::from(format!("{}.tag", path.display()));
            drive0708::read(path, &tag, drive0708::setup().imu.time_offset_s)?.samples
        }
    })
}

/// The `ins_noise` object of a `noise.json` written by `kestrel analyze`.
pub fn load_noise(path: &Path) -> Result<kestrel_nav::model::InsNoise, CliError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| CliError(format!("cannot read {}: {e}", path.display())))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| CliError(format!("{}: {e}", path.display())))?;
    let n = &v["ins_noise"];
    let get = |k: &str| -> Result<f64, CliError> {
        n[k].as_f64()
            .filter(|x| x.is_finite() && *x >= 0.0)
            .ok_or_else(|| {
                CliError(format!(
                    "{}: ins_noise.{k} missing or not a number >= 0",
                    path.display()
                ))
            })
    };
    Ok(kestrel_nav::model::InsNoise {
        gyro_arw: get("gyro_arw")?,
        accel_vrw: get("accel_vrw")?,
        gyro_gm: (get("gyro_gm_sigma")?, get("gyro_gm_tau_s")?),
        accel_gm: (get("accel_gm_sigma")?, get("accel_gm_tau_s")?),
        gyro_bias_rw: 0.0,
        gyro_scale_gm: kestrel_nav::model::DEFAULT_SCALE_GM,
        accel_scale_gm: kestrel_nav::model::DEFAULT_SCALE_GM,
    })
}

/// Load, degrade, configure and run; no files written.
pub fn execute(a: &RunArgs) -> Result<RunOutcome, CliError> {
    let (setup, configures, setup_name) = resolve_setup(a)?;
    let imu_read = setup.read_imu(&a.imu)?;
    let gnss_read = setup.read_gnss_report(&a.gnss)?;
    let mut warnings = imu_read.warnings.clone();
    warnings.extend(gnss_read.warnings.iter().cloned());
    let mut imu = imu_read.samples;
    kestrel_nav::imu::check_units(&imu)?;
    let gnss_all = gnss_read.fixes.clone();
    let time_offset = time_offset(&setup, &mut imu, &gnss_all, &mut warnings)?;
    coverage(&imu, &gnss_all, &mut warnings);
    let imu_timing = json!({
        "mean_rate_hz": imu_read.mean_rate_hz,
        "median_step_s": imu_read.median_step_s,
        "step_jitter_s": imu_read.step_jitter_s,
    });
    let truth = a.truth.as_deref().map(truth_states).transpose()?;
    let prefilter = match (&a.prefilter, configures) {
        (Some(p), _) => p.clone(),
        (None, true) => setup.filter.prefilter.clone(),
        (None, false) => "none".to_string(),
    };
    let spec = PrefilterSpec::parse(&prefilter)?;
    if a.ins_only && (a.outage.is_some() || a.gnss_interval.is_some() || a.gnss_noise.is_some()) {
        return Err(CliError(
            "--ins-only cannot be combined with --outage, --gnss-interval or --gnss-noise".into(),
        ));
    }
    // What the filter sees.
    let mut gnss = gnss_all.clone();
    if a.gnss_interval.is_some() || a.gnss_noise.is_some() {
        let (degraded, warning) = kestrel_nav::protocol::degrade(
            &gnss,
            a.gnss_interval,
            a.gnss_noise,
            a.seed,
            ["--gnss-interval", "--gnss-noise"],
        )
        .map_err(CliError)?;
        warnings.extend(warning);
        gnss = degraded;
    }
    let mut windows = Vec::new();
    if let Some(o) = &a.outage {
        let (off, period) = parse_outage(o)?;
        if let (Some(f), Some(l)) = (gnss.first(), gnss.last()) {
            windows = outage_windows(f.t, l.t, 40.0, off, period - off);
            gnss = remove_windows(&gnss, &windows);
        }
    }
    // Configuration.
    let mut cfg: IntegratorConfig = match (&a.config, &truth) {
        (Some(path), Some(tr)) => {
            let text = std::fs::read_to_string(path)
                .map_err(|e| CliError(format!("cannot read {}: {e}", path.display())))?;
            let s = Scenario::from_json(&text)
                .map_err(|e| CliError(format!("{}: {e}", path.display())))?;
            let t0 = imu.first().map_or(0.0, |s| s.t);
            let tr0 = kestrel_sim::sensors::truth_at(tr, t0)
                .ok_or_else(|| CliError("the truth does not cover the first IMU sample".into()))?;
            // The scenario's file axes, unless a set-up already rotated them.
            if !s.imu_axes.is_body() && a.setup.is_none() {
                for x in imu.iter_mut() {
                    *x = s.imu_axes.to_body(x);
                }
            }
            let mut c = kestrel_sim::monte_carlo::config_for(&s, &tr0, &spec, a.seed);
            // A set-up given too still says what the sensor is (its ranges)
            // and which motion constraints the platform allows.
            if a.setup.is_some() {
                c.imu_faults = setup.integrator_config()?.imu_faults;
                kestrel_nav::setup::set_constraints(
                    &mut c,
                    setup.filter.constraints.iter().map(String::as_str),
                )
                .map_err(|n| CliError(format!("set-up filter.constraints: '{n}'")))?;
            }
            c
        }
        (Some(_), None) => {
            return Err(CliError(
                "--config (a scenario file) needs --truth for the initial state".into(),
            ));
        }
        (None, _) if configures => setup.integrator_config()?,
        (None, _) => IntegratorConfig::default(),
    };
    cfg.prefilter = spec;
    if let Some(m) = a.model {
        cfg.model = ModelKind::from_states(m).ok_or_else(|| {
            CliError(format!(
                "invalid --model {m}: expected {}",
                ModelKind::CHOICES
            ))
        })?;
    }
    if a.ins_only {
        cfg.ins_only = true;
    }
    if let Some(p) = &a.noise {
        cfg.noise = load_noise(p)?;
    }
    cfg.smooth = a.smooth;
    // Sigmas the file did not really give (below the reader's 1 mm floor,
    // zero included, for a tenth of the fixes or more): estimated from the
    // innovations. The set-up's own floor is a deliberate choice, not this.
    let floored = gnss_read.reader_floored;
    if 10 * floored >= gnss_read.fixes.len() && floored > 0 {
        cfg.adaptive_gnss_sigma = true;
    }
    if let Some(list) = &a.constraints {
        let names = list.split(',').map(str::trim).filter(|c| !c.is_empty());
        kestrel_nav::setup::set_constraints(&mut cfg, names).map_err(|c| {
            CliError(format!(
                "invalid --constraints '{c}': expected a comma-separated list of {:?}, or none",
                kestrel_nav::setup::CONSTRAINTS
            ))
        })?;
    }
    if let Some(g) = &a.gate {
        let setting = match g.trim().parse::<f64>() {
            Ok(p) => kestrel_nav::setup::GateSetting::Probability(p),
            Err(_) => kestrel_nav::setup::GateSetting::Text(g.clone()),
        };
        cfg.gate = setting
            .gate()
            .map_err(|m| CliError(format!("invalid --gate {m}")))?;
    }
    let (odometer, odometer_json) = match &a.odometer {
        Some(p) => {
            // An explicit --model other than 16 is refused; the set-up's
            // 18 is its default (a file need not say it), taken as 16.
            let model_given = match a.model {
                Some(m) => (m != 16).then_some(m),
                None => configures
                    .then_some(setup.filter.model)
                    .filter(|m| *m != 16 && *m != 18),
            };
            if let Some(m) = model_given {
                return Err(CliError(format!(
                    "--odometer needs the 16-state model (the 15 plus the odometer scale factor), not {m} states: drop --model / filter.model or set it to 16"
                )));
            }
            cfg.model = ModelKind::Ins16;
            let mut w = kestrel_nav::io::kestrel_csv::read_wheel_speed(p)?;
            let dt = setup.odometer.time_offset_s;
            for x in &mut w {
                x.t += dt;
            }
            let json = json!({
                "file": p.display().to_string(),
                "readings": w.len(),
                "time_offset_s": dt,
                "sigma_mps": cfg.odometer.sigma,
                "scale_prior": cfg.odometer.scale,
                "scale_sigma": cfg.odometer.scale_sigma,
            });
            (w, json)
        }
        None => (Vec::new(), serde_json::Value::Null),
    };
    let nhc_mounting = nhc_mounting(&setup, configures, &imu, &gnss, &mut cfg, &mut warnings)?;
    let t = Instant::now();
    let solution = kestrel_nav::integrator::run_aided(&imu, &gnss, &odometer, &cfg)?;
    let elapsed_s = t.elapsed().as_secs_f64();
    if !odometer.is_empty() && solution.odometer_updates.0 == 0 {
        warnings.push(format!(
            "odometer: none of the {} wheel-speed readings was used ({} rejected, {} skipped): are their times on GNSS time (odometer.time_offset_s) and the speeds in m/s?",
            odometer.len(),
            solution.odometer_updates.1,
            solution.odometer_updates.2
        ));
    }
    if cfg.adaptive_gnss_sigma {
        warnings.push(format!(
            "GNSS sigmas: {floored} of {} fixes had sigmas below the reader's floor (missing or meaningless): all sigmas were estimated from the innovations instead (covariance matching; final factor {:.3e} on the file's variances)",
            gnss_read.fixes.len(),
            solution.consistency.gnss_sigma_factor
        ));
    }
    for e in &solution.events {
        if let NavEvent::Warning { t, message } = e {
            let t0 = imu.first().map_or(0.0, |s| s.t);
            warnings.push(format!(
                "{message} (at {:.1} s into the IMU record)",
                t - t0
            ));
        }
    }
    let heading_known = solution
        .events
        .iter()
        .any(|e| matches!(e, NavEvent::HeadingSet { .. }));
    if !heading_known {
        warnings.push(if cfg.ins_only {
            "heading: never determined (--ins-only: no GNSS course and no yaw estimator): horizontal results are unreliable; give startup.heading_deg".to_string()
        } else {
            format!(
                "heading: never determined (no heading given, the GNSS course never passed {} m/s with the distance test, the yaw estimator never converged): horizontal results are unreliable; give startup.heading_deg",
                cfg.heading.course_speed
            )
        });
    }
    // A constraint asked for and never applied: name it, with the reasons
    // it can have (all of them wait for a known heading).
    let why_heading = if heading_known {
        ""
    } else {
        "; the heading was never known, and the constraints wait for it"
    };
    if cfg.nhc.enabled && solution.nhc_updates.0 == 0 {
        warnings.push(format!(
            "nhc: on, but never applied ({} rejected, {} skipped: slower than filter.nhc_min_speed_mps = {} m/s or turning hard){why_heading}",
            solution.nhc_updates.1, solution.nhc_updates.2, cfg.nhc.min_speed
        ));
    }
    for (name, on, (applied, rejected)) in [
        ("zupt", cfg.zupt.enabled, solution.zupt_updates),
        ("zaru", cfg.zaru.enabled, solution.zaru_updates),
    ] {
        if on && applied == 0 {
            warnings.push(format!(
                "{name}: on, but never applied ({rejected} rejected): the standstill detector found no rest slower than {} m/s (is startup.standstill's accel_sigma_mps2 below the vibration at rest?){why_heading}",
                cfg.zupt.max_speed
            ));
        }
    }
    if a.smooth && solution.smoothed.is_empty() {
        warnings
            .push("smoothing: no smoothed solution (the run logged no smoother nodes)".to_string());
    }
    // The reference: the truth file, or with a set-up the RTK-fixed epochs
    // of the GNSS file itself (the recordings' README protocol).
    let reference = match (&truth, configures) {
        (None, true) => gnss_read.fixed.clone(),
        _ => None,
    };
    let score = |records: &[SolutionRecord]| -> Option<Scored> {
        match (&truth, &reference) {
            (Some(tr), _) => Some(score_truth(records, tr)),
            (None, Some(pos)) => Some(score_reference(records, pos)),
            _ => None,
        }
    };
    let (trace, errors) = match score(&solution.records) {
        Some((trace, rms, max)) if !trace.is_empty() => (trace, Some((rms, max))),
        Some(_) => {
            warnings.push(
                "accuracy: no solution epoch could be scored against the reference (no solution, or none inside it): rms_m and max_m are left out".to_string(),
            );
            (Vec::new(), None)
        }
        None => (Vec::new(), None),
    };
    let errs: Vec<(f64, Vector3<f64>)> = trace.iter().map(|(t, e, _)| (*t, *e)).collect();
    // One window at a time, to keep each result with its window (a window
    // without scored epochs gives none).
    let outage_drift = windows
        .iter()
        .filter_map(|w| {
            let (h, v) =
                *kestrel_nav::protocol::outage_drift(&errs, std::slice::from_ref(w)).first()?;
            Some((w.0 - imu.first().map_or(0.0, |s| s.t), h, v))
        })
        .collect();
    let smoothed_errors = if a.smooth {
        score(&solution.smoothed)
            .filter(|(trace, _, _)| !trace.is_empty())
            .map(|(_, r, m)| (r, m))
    } else {
        None
    };
    // The fixes the filter was given, scored the same way: the forward
    // solution should beat them (it has them and the IMU). Not in an
    // outage run (its drift counts against the solution only), and not
    // where the fixes are the reference itself (decimation alone).
    let noisy = a.gnss_noise.is_some_and(|n| n > 0.0);
    let gnss_errors = if !cfg.ins_only && (truth.is_some() || noisy) {
        score_at_fixes(
            &solution.records,
            &gnss,
            truth.as_deref(),
            reference.as_deref(),
            &cfg.lever_arm,
        )
    } else {
        None
    };
    if let Some((g, rms)) = &gnss_errors
        && windows.is_empty()
        && let Some(w) = kestrel_nav::protocol::accuracy_warning(g, rms)
    {
        warnings.push(w);
    }
    Ok(RunOutcome {
        solution,
        errors,
        smoothed_errors,
        gnss_errors,
        outage_drift,
        trace,
        elapsed_s,
        prefilter,
        setup: setup_name,
        warnings,
        time_offset,
        imu_timing,
        nhc_mounting,
        first_imu_t: imu.first().map_or(0.0, |s| s.t),
        odometer: odometer_json,
    })
}

/// The start-up and heading events of a run as summary objects.
fn events_json(events: &[NavEvent], t0: f64) -> (serde_json::Value, serde_json::Value) {
    let mut start = serde_json::Value::Null;
    let mut heading = serde_json::Value::Null;
    for e in events {
        match e {
            NavEvent::Aligned {
                t,
                method,
                static_span,
                roll_pitch,
            } if start.is_null() => {
                start = json!({
                    "t_s": t,
                    "after_first_imu_s": t - t0,
                    "method": format!("{method:?}"),
                    "static_span_s": static_span.map(|(a, b)| vec![a, b]),
                    "roll_deg": roll_pitch.0.to_degrees(),
                    "pitch_deg": roll_pitch.1.to_degrees(),
                });
            }
            NavEvent::HeadingSet {
                t,
                source,
                heading: h,
                sigma,
            } if heading.is_null() => {
                heading = json!({
                    "t_s": t,
                    "after_first_imu_s": t - t0,
                    "source": format!("{source:?}"),
                    "heading_deg": h.to_degrees(),
                    "sigma_deg": sigma.to_degrees(),
                });
            }
            _ => {}
        }
    }
    (start, heading)
}

/// The axes object of a summary.
pub fn axes_json(v: &[f64; 4]) -> serde_json::Value {
    json!({"east": v[0], "north": v[1], "up": v[2], "horizontal": v[3]})
}

/// `kestrel run`: integrate, then commit solution.csv (and
/// solution_smoothed.csv), summary.json, trajectory.svg and errors.svg as
/// one set. `Ok(n)` with `n > 0` when `--strict` is given and the run raised
/// `n` warnings (the caller exits with status 3).
pub fn run(a: &RunArgs) -> Result<usize, CliError> {
    let mut st = Staging::begin(&a.out)?;
    let pb = crate::output::progress(1, "integrating", a.quiet);
    pb.tick();
    let o = execute(a)?;
    pb.finish_and_clear();
    // Warnings are printed even with --quiet (which silences progress only).
    for w in &o.warnings {
        eprintln!("warning: {w}");
    }
    let sol = &o.solution;
    let (start, heading) = events_json(&sol.events, o.first_imu_t);
    let mut summary = json!({
        "imu_samples": sol.imu_samples,
        "gnss_updates": sol.gnss_updates,
        "gnss_rejected": sol.gnss_rejected,
        "consistency": {
            "updates": sol.consistency.updates,
            // No update, nothing to average: null, not a perfect 0.
            "nis_per_dof": (sol.consistency.updates > 0).then_some(sol.consistency.nis_per_dof),
            "windows": sol.consistency.windows,
            "windows_over_confident": sol.consistency.windows_over,
            "outside_3sigma_fraction": (sol.consistency.updates > 0).then_some(sol.consistency.outside_3sigma),
            "worst_window_nis_per_dof": sol.consistency.worst_window.map(|w| w.0),
            "worst_window_end_s": sol.consistency.worst_window.map(|w| w.1 - o.first_imu_t),
            "gnss_sigma_factor": sol.consistency.gnss_sigma_factor,
        },
        "constraints": {
            "nhc": {
                "updates": sol.nhc_updates.0,
                "rejected": sol.nhc_updates.1,
                "skipped_slow_or_turning": sol.nhc_updates.2,
                "mounting": o.nhc_mounting,
            },
            "zupt": {
                "updates": sol.zupt_updates.0,
                "rejected": sol.zupt_updates.1,
            },
            "zaru": {
                "updates": sol.zaru_updates.0,
                "rejected": sol.zaru_updates.1,
            },
            "odometer": if o.odometer.is_null() {
                serde_json::Value::Null
            } else {
                json!({
                    "updates": sol.odometer_updates.0,
                    "rejected": sol.odometer_updates.1,
                    "skipped": sol.odometer_updates.2,
                    "scale": sol.odometer_scale,
                    "input": o.odometer,
                })
            },
        },
        "elapsed_s": o.elapsed_s,
        "prefilter": o.prefilter,
        "setup": o.setup,
        "warnings": o.warnings,
        "start": start,
        "heading": heading,
        "time_offset": o.time_offset,
        "imu": o.imu_timing,
        "gnss_protocol": {
            "interval_s": a.gnss_interval,
            "noise_m": a.gnss_noise,
            "outage": a.outage,
            "seed": a.seed,
        },
        "reference": match (&a.truth, &o.errors) {
            (Some(p), _) => json!(format!("truth file {}", p.display())),
            (None, Some(_)) => json!("the RTK-fixed epochs (Q = 1) of the GNSS file"),
            _ => serde_json::Value::Null,
        },
    });
    if let Some((rms, max)) = &o.errors {
        summary["rms_m"] = axes_json(rms);
        summary["max_m"] = axes_json(max);
    }
    if !o.outage_drift.is_empty() {
        let d = &o.outage_drift;
        let rms = (d.iter().map(|x| x.1 * x.1).sum::<f64>() / d.len() as f64).sqrt();
        summary["outage_drift_m"] = json!({
            "what": "per --outage window, the maximum horizontal (and vertical) error inside it; rms_horizontal is their RMS",
            "rms_horizontal": rms,
            "max_horizontal": d.iter().map(|x| x.1).fold(0.0, f64::max),
            "windows": d.len(),
            "start_after_first_imu_s": d.iter().map(|x| x.0).collect::<Vec<_>>(),
            "horizontal": d.iter().map(|x| x.1).collect::<Vec<_>>(),
            "vertical": d.iter().map(|x| x.2).collect::<Vec<_>>(),
        });
    }
    if let Some((g, rms)) = &o.gnss_errors {
        summary["at_gnss_epochs"] = json!({
            "what": "RMS at the epochs of the GNSS fixes given to the filter (after --gnss-interval, --gnss-noise, --outage), against the same reference: the fixes themselves, and the forward solution right after each fix's update",
            "gnss_rms_m": axes_json(g),
            "rms_m": axes_json(rms),
        });
    }
    if let Some((rms, max)) = &o.smoothed_errors {
        summary["smoothed_rms_m"] = axes_json(rms);
        summary["smoothed_max_m"] = axes_json(max);
    }
    st.add("solution.csv", kestrel_csv::format_solution(&sol.records))?;
    if a.smooth {
        st.add(
            "solution_smoothed.csv",
            kestrel_csv::format_solution(&sol.smoothed),
        )?;
    } else {
        st.remove_stale("solution_smoothed.csv");
    }
    st.add(
        "summary.json",
        serde_json::to_string_pretty(&summary).unwrap_or_default(),
    )?;
    plots(&mut st, sol, &o.trace)?;
    st.commit()?;
    if !a.quiet {
        println!(
            "{} IMU samples, {} GNSS updates in {:.2} s -> {}",
            sol.imu_samples,
            sol.gnss_updates,
            o.elapsed_s,
            a.out.display()
        );
        if let Some((rms, _)) = &o.smoothed_errors {
            println!(
                "smoothed position error RMS E/N/U/H {:.3}/{:.3}/{:.3}/{:.3} m",
                rms[0], rms[1], rms[2], rms[3]
            );
        }
        if let Some((rms, max)) = &o.errors {
            println!(
                "position error RMS E/N/U/H {:.3}/{:.3}/{:.3}/{:.3} m, max {:.3}/{:.3}/{:.3}/{:.3} m",
                rms[0], rms[1], rms[2], rms[3], max[0], max[1], max[2], max[3]
            );
        }
        if let Some(d) = summary.get("outage_drift_m") {
            println!(
                "outage drift (maximum horizontal error per outage): RMS {:.2} m over {} outages, worst {:.2} m",
                d["rms_horizontal"].as_f64().unwrap_or(f64::NAN),
                d["windows"],
                d["max_horizontal"].as_f64().unwrap_or(f64::NAN)
            );
        }
    }
    Ok(if a.strict { o.warnings.len() } else { 0 })
}

fn plots(
    st: &mut Staging,
    sol: &Solution,
    trace: &[(f64, Vector3<f64>, Vector3<f64>)],
) -> Result<(), CliError> {
    let Some(first) = sol.records.first() else {
        st.remove_stale("trajectory.svg");
        st.remove_stale("errors.svg");
        return Ok(());
    };
    let o = (first.lat, first.lon, first.h);
    let path: Vec<(f64, f64)> = sol
        .records
        .iter()
        .step_by(10)
        .map(|r| {
            let d = enu_difference((r.lat, r.lon, r.h), o);
            (d[0], d[1])
        })
        .collect();
    let svg = panels(
        &st.target("trajectory.svg"),
        "trajectory (east/north from the start)",
        "east [m]",
        &[(
            "north [m]",
            vec![Series {
                name: "solution".into(),
                points: path,
                color: 0,
                light: false,
            }],
        )],
        true,
    )?;
    st.add("trajectory.svg", svg)?;
    if trace.is_empty() {
        st.remove_stale("errors.svg");
        return Ok(());
    }
    let t0 = trace[0].0;
    let step = (trace.len() / 4000).max(1);
    let mk = |i: usize, name: &str| -> (&'static str, Vec<Series>) {
        let pts = |f: &dyn Fn(&TracePoint) -> f64| {
            trace
                .iter()
                .step_by(step)
                .map(|x| (x.0 - t0, f(x)))
                .collect::<Vec<_>>()
        };
        let label: &'static str = match i {
            0 => "east error [m]",
            1 => "north error [m]",
            _ => "up error [m]",
        };
        (
            label,
            vec![
                Series {
                    name: name.into(),
                    points: pts(&|x| x.1[i]),
                    color: 0,
                    light: false,
                },
                Series {
                    name: "filter's 3 sigma".into(),
                    points: pts(&|x| x.2[i]),
                    color: 1,
                    light: true,
                },
                Series {
                    name: "filter's 3 sigma".into(),
                    points: pts(&|x| -x.2[i]),
                    color: 1,
                    light: true,
                },
            ],
        )
    };
    let svg = panels(
        &st.target("errors.svg"),
        "position error and the filter's 3-sigma envelope",
        "time [s]",
        &[mk(0, "error"), mk(1, "error"), mk(2, "error")],
        false,
    )?;
    st.add("errors.svg", svg)
}
