//! `kestrel.nav`: the batch GNSS/INS run over a sensor set-up, on files or
//! arrays, and the readers into arrays.
//!
//! `run` follows `kestrel run`'s path for the options it takes (set-up,
//! readers, unit check, the set-up's `time_offset_estimate = "apply"`,
//! prefilter, GNSS interval and noise, gate, constraints with the NHC
//! mounting calibration, smoothing), so that on the same files and options
//! the solution equals the CLI's `solution.csv`.

use std::path::PathBuf;

use kestrel_nav::imu::ImuSample;
use kestrel_nav::integrator::{GnssFix, IntegratorConfig, ModelKind, Solution, SolutionRecord};
use kestrel_nav::navigator::NavEvent;
use kestrel_nav::setup::{GateSetting, SensorSetup, TimeOffsetUse};
use kestrel_signal::PrefilterSpec;
use nalgebra::Vector3;
use numpy::ndarray::Array2;
use numpy::prelude::*;
use numpy::{PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::{KestrelError, err};

/// The solution.csv columns, in order.
pub(crate) const COLUMNS: [&str; 25] = [
    "t_s",
    "lat_deg",
    "lon_deg",
    "h_m",
    "ve_mps",
    "vn_mps",
    "vu_mps",
    "roll_deg",
    "pitch_deg",
    "yaw_deg",
    "sd_e_m",
    "sd_n_m",
    "sd_u_m",
    "sd_ve_mps",
    "sd_vn_mps",
    "sd_vu_mps",
    "sd_phi_e_deg",
    "sd_phi_n_deg",
    "sd_phi_u_deg",
    "gyro_bias_x_dph",
    "gyro_bias_y_dph",
    "gyro_bias_z_dph",
    "accel_bias_x_mps2",
    "accel_bias_y_mps2",
    "accel_bias_z_mps2",
];

/// The 25 solution.csv values of a record, in its units (full precision).
fn record_row(r: &SolutionRecord) -> [f64; 25] {
    let dph = 180.0 / std::f64::consts::PI * 3600.0;
    [
        r.t,
        r.lat.to_degrees(),
        r.lon.to_degrees(),
        r.h,
        r.vel[0],
        r.vel[1],
        r.vel[2],
        r.rpy[0].to_degrees(),
        r.rpy[1].to_degrees(),
        r.rpy[2].to_degrees(),
        r.sd_pos[0],
        r.sd_pos[1],
        r.sd_pos[2],
        r.sd_vel[0],
        r.sd_vel[1],
        r.sd_vel[2],
        r.sd_att[0].to_degrees(),
        r.sd_att[1].to_degrees(),
        r.sd_att[2].to_degrees(),
        r.gyro_bias[0] * dph,
        r.gyro_bias[1] * dph,
        r.gyro_bias[2] * dph,
        r.accel_bias[0],
        r.accel_bias[1],
        r.accel_bias[2],
    ]
}

/// A dict of the solution.csv columns (one numpy array each).
fn columns<'py>(py: Python<'py>, records: &[SolutionRecord]) -> PyResult<Bound<'py, PyDict>> {
    let rows: Vec<[f64; 25]> = records.iter().map(record_row).collect();
    let d = PyDict::new(py);
    for (k, name) in COLUMNS.iter().enumerate() {
        let col: Vec<f64> = rows.iter().map(|r| r[k]).collect();
        d.set_item(*name, PyArray1::from_vec(py, col))?;
    }
    Ok(d)
}

fn vec3_array<'py>(
    py: Python<'py>,
    v: impl Iterator<Item = Vector3<f64>>,
) -> Bound<'py, PyArray2<f64>> {
    let flat: Vec<f64> = v.flat_map(|x| [x[0], x[1], x[2]]).collect();
    let n = flat.len() / 3;
    match Array2::from_shape_vec((n, 3), flat) {
        Ok(a) => a.into_pyarray(py),
        Err(_) => PyArray2::zeros(py, [0, 3], false),
    }
}

/// IMU samples as a dict: `t` (s), `gyro` (n x 3, rad/s), `accel` (n x 3, m/s^2).
pub(crate) fn imu_dict<'py>(py: Python<'py>, imu: &[ImuSample]) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item(
        "t",
        PyArray1::from_vec(py, imu.iter().map(|s| s.t).collect()),
    )?;
    d.set_item("gyro", vec3_array(py, imu.iter().map(|s| s.gyro)))?;
    d.set_item("accel", vec3_array(py, imu.iter().map(|s| s.accel)))?;
    Ok(d)
}

/// GNSS fixes as a dict: `t`, `lat`, `lon` (rad), `h` (m), `sigma` (n x 3,
/// ENU m), `vel` (n x 3, ENU m/s, NaN without a velocity), `sigma_vel`.
pub(crate) fn gnss_dict<'py>(py: Python<'py>, gnss: &[GnssFix]) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item(
        "t",
        PyArray1::from_vec(py, gnss.iter().map(|f| f.t).collect()),
    )?;
    d.set_item(
        "lat",
        PyArray1::from_vec(py, gnss.iter().map(|f| f.lat).collect()),
    )?;
    d.set_item(
        "lon",
        PyArray1::from_vec(py, gnss.iter().map(|f| f.lon).collect()),
    )?;
    d.set_item(
        "h",
        PyArray1::from_vec(py, gnss.iter().map(|f| f.h).collect()),
    )?;
    d.set_item("sigma", vec3_array(py, gnss.iter().map(|f| f.sigma)))?;
    d.set_item(
        "vel",
        vec3_array(
            py,
            gnss.iter()
                .map(|f| f.vel.unwrap_or(Vector3::repeat(f64::NAN))),
        ),
    )?;
    d.set_item(
        "sigma_vel",
        vec3_array(py, gnss.iter().map(|f| f.sigma_vel)),
    )?;
    Ok(d)
}

fn get_1d(d: &Bound<'_, PyDict>, key: &str, what: &str) -> PyResult<Vec<f64>> {
    let v = d
        .get_item(key)?
        .ok_or_else(|| KestrelError::new_err(format!("{what}: missing key '{key}'")))?;
    let a: PyReadonlyArray1<'_, f64> = v.extract().map_err(|_| {
        KestrelError::new_err(format!("{what}['{key}']: expected a 1-D float64 array"))
    })?;
    Ok(a.as_array().to_vec())
}

fn get_nx3(
    d: &Bound<'_, PyDict>,
    key: &str,
    what: &str,
    n: usize,
) -> PyResult<Option<Vec<Vector3<f64>>>> {
    let Some(v) = d.get_item(key)? else {
        return Ok(None);
    };
    let a: PyReadonlyArray2<'_, f64> = v.extract().map_err(|_| {
        KestrelError::new_err(format!("{what}['{key}']: expected an (n, 3) float64 array"))
    })?;
    let arr = a.as_array();
    if arr.shape() != [n, 3] {
        return Err(KestrelError::new_err(format!(
            "{what}['{key}'] of shape {:?}: expected ({n}, 3)",
            arr.shape()
        )));
    }
    Ok(Some(
        arr.rows()
            .into_iter()
            .map(|r| Vector3::new(r[0], r[1], r[2]))
            .collect(),
    ))
}

/// IMU samples from a dict of arrays (body right-forward-up, SI, GNSS time).
fn imu_from_dict(d: &Bound<'_, PyDict>) -> PyResult<Vec<ImuSample>> {
    let t = get_1d(d, "t", "imu")?;
    let n = t.len();
    let need = |k: &str| {
        get_nx3(d, k, "imu", n)?
            .ok_or_else(|| KestrelError::new_err(format!("imu: missing key '{k}'")))
    };
    let (gyro, accel) = (need("gyro")?, need("accel")?);
    Ok((0..n)
        .map(|i| ImuSample {
            t: t[i],
            gyro: gyro[i],
            accel: accel[i],
        })
        .collect())
}

/// GNSS fixes from a dict of arrays (`lat`/`lon` in rad).
fn gnss_from_dict(d: &Bound<'_, PyDict>) -> PyResult<Vec<GnssFix>> {
    let t = get_1d(d, "t", "gnss")?;
    let n = t.len();
    let lat = get_1d(d, "lat", "gnss")?;
    let lon = get_1d(d, "lon", "gnss")?;
    let h = get_1d(d, "h", "gnss")?;
    if lat.len() != n || lon.len() != n || h.len() != n {
        return Err(KestrelError::new_err(
            "gnss: t, lat, lon and h must have the same length",
        ));
    }
    let sigma = get_nx3(d, "sigma", "gnss", n)?
        .ok_or_else(|| KestrelError::new_err("gnss: missing key 'sigma'"))?;
    let vel = get_nx3(d, "vel", "gnss", n)?;
    let sigma_vel = get_nx3(d, "sigma_vel", "gnss", n)?;
    Ok((0..n)
        .map(|i| GnssFix {
            t: t[i],
            lat: lat[i],
            lon: lon[i],
            h: h[i],
            sigma: sigma[i],
            vel: vel
                .as_ref()
                .map(|v| v[i])
                .filter(|v| v.iter().all(|x| x.is_finite())),
            sigma_vel: sigma_vel.as_ref().map_or(Vector3::repeat(0.1), |v| v[i]),
        })
        .collect())
}

/// The set-up (file or defaults) and whether it configures the run.
fn resolve_setup(setup: Option<PathBuf>) -> PyResult<(SensorSetup, bool, String)> {
    Ok(match setup {
        Some(p) => (
            SensorSetup::from_file(&p).map_err(err)?,
            true,
            p.display().to_string(),
        ),
        None => {
            let mut s = SensorSetup::default();
            s.gnss.qualities = (1..=6).collect();
            s.gnss.sigma_floor_m = 0.0;
            (s, false, "none (readers only)".to_string())
        }
    })
}

/// Read an IMU file through a set-up (its format, axes, units, time offset):
/// a dict `t`, `gyro`, `accel` (body right-forward-up, SI, GNSS time) plus
/// `mean_rate_hz`, `median_step_s` and `warnings`.
#[pyfunction]
#[pyo3(signature = (path, setup=None))]
fn read_imu<'py>(
    py: Python<'py>,
    path: PathBuf,
    setup: Option<PathBuf>,
) -> PyResult<Bound<'py, PyDict>> {
    let (s, _, _) = resolve_setup(setup)?;
    let r = py.detach(|| s.read_imu(&path)).map_err(err)?;
    let d = imu_dict(py, &r.samples)?;
    d.set_item("mean_rate_hz", r.mean_rate_hz)?;
    d.set_item("median_step_s", r.median_step_s)?;
    d.set_item("warnings", PyList::new(py, &r.warnings)?)?;
    Ok(d)
}

/// Read a GNSS file (kestrel CSV, RTKLIB .pos, KF-GINS; recognised from the
/// content) through a set-up: a dict `t`, `lat`, `lon` (rad), `h`, `sigma`,
/// `vel` (NaN where absent), `sigma_vel`, plus `fixed` (the RTK-fixed epochs
/// as the same kind of dict, or None) and `warnings`.
#[pyfunction]
#[pyo3(signature = (path, setup=None))]
fn read_gnss<'py>(
    py: Python<'py>,
    path: PathBuf,
    setup: Option<PathBuf>,
) -> PyResult<Bound<'py, PyDict>> {
    let (s, _, _) = resolve_setup(setup)?;
    let r = py.detach(|| s.read_gnss_report(&path)).map_err(err)?;
    let d = gnss_dict(py, &r.fixes)?;
    match &r.fixed {
        Some(f) => d.set_item("fixed", gnss_dict(py, f)?)?,
        None => d.set_item("fixed", py.None())?,
    }
    d.set_item("warnings", PyList::new(py, &r.warnings)?)?;
    Ok(d)
}

/// The options of [`run`] beyond the inputs.
struct RunOptions {
    prefilter: Option<String>,
    gnss_interval: Option<f64>,
    gnss_noise: Option<f64>,
    seed: u64,
    smooth: bool,
    model: Option<u32>,
    gate: Option<String>,
    constraints: Option<String>,
}

/// The GNSS the filter sees: every n-th fix and seeded noise, as `kestrel
/// run --gnss-interval --gnss-noise`.
fn degrade(
    gnss: &[GnssFix],
    o: &RunOptions,
    warnings: &mut Vec<String>,
) -> Result<Vec<GnssFix>, String> {
    let (out, warning) = kestrel_nav::protocol::degrade(
        gnss,
        o.gnss_interval,
        o.gnss_noise,
        o.seed,
        ["gnss_interval", "gnss_noise"],
    )?;
    warnings.extend(warning);
    Ok(out)
}

/// What a run produced besides the solution.
struct Outcome {
    solution: Solution,
    warnings: Vec<String>,
    prefilter: String,
    setup: String,
    reference: Option<Vec<GnssFix>>,
    /// The fixes' and the solution's RMS `[E, N, U, H]` at the fixes'
    /// epochs (summary.json's `at_gnss_epochs`).
    gnss_errors: Option<([f64; 4], [f64; 4])>,
    first_imu_t: f64,
}

enum Input {
    Path(PathBuf),
    Imu(Vec<ImuSample>),
    Gnss(Vec<GnssFix>),
}

fn execute(
    imu_in: Input,
    gnss_in: Input,
    setup: Option<PathBuf>,
    o: &RunOptions,
) -> Result<Outcome, String> {
    let (setup, configures, setup_name) = resolve_setup(setup).map_err(|e| e.to_string())?;
    let mut warnings = Vec::new();
    let mut imu = match imu_in {
        Input::Path(p) => {
            let r = setup.read_imu(&p).map_err(|e| e.to_string())?;
            warnings.extend(r.warnings.iter().cloned());
            r.samples
        }
        Input::Imu(v) => v,
        Input::Gnss(_) => return Err("imu: expected a path or a dict of arrays".into()),
    };
    let (gnss_all, floored, n_read, fixed) = match gnss_in {
        Input::Path(p) => {
            let r = setup.read_gnss_report(&p).map_err(|e| e.to_string())?;
            warnings.extend(r.warnings.iter().cloned());
            let n = r.fixes.len();
            (r.fixes, r.reader_floored, n, r.fixed)
        }
        Input::Gnss(v) => {
            let n = v.len();
            (v, 0, n, None)
        }
        Input::Imu(_) => return Err("gnss: expected a path or a dict of arrays".into()),
    };
    kestrel_nav::imu::check_units(&imu).map_err(|e| e.to_string())?;
    if setup.imu.time_offset_estimate == TimeOffsetUse::Apply {
        use kestrel_nav::time_offset::{TimeOffsetConfig, estimate_imu_lag};
        if let Ok(to) = estimate_imu_lag(&imu, &gnss_all, &TimeOffsetConfig::default()) {
            for s in imu.iter_mut() {
                s.t -= to.lag_s;
            }
        }
    }
    let prefilter = match (&o.prefilter, configures) {
        (Some(p), _) => p.clone(),
        (None, true) => setup.filter.prefilter.clone(),
        (None, false) => "none".to_string(),
    };
    let spec = PrefilterSpec::parse(&prefilter).map_err(|e| e.to_string())?;
    let gnss = degrade(&gnss_all, o, &mut warnings)?;
    let mut cfg: IntegratorConfig = if configures {
        setup.integrator_config().map_err(|e| e.to_string())?
    } else {
        IntegratorConfig::default()
    };
    cfg.prefilter = spec;
    if let Some(m) = o.model {
        cfg.model = ModelKind::from_states(m)
            .ok_or_else(|| format!("invalid model {m}: expected {}", ModelKind::CHOICES))?;
    }
    cfg.smooth = o.smooth;
    if 10 * floored >= n_read && floored > 0 {
        cfg.adaptive_gnss_sigma = true;
    }
    if let Some(list) = &o.constraints {
        let names = list.split(',').map(str::trim).filter(|c| !c.is_empty());
        kestrel_nav::setup::set_constraints(&mut cfg, names).map_err(|c| {
            format!(
                "invalid constraints '{c}': expected a comma-separated list of {:?}, or none",
                kestrel_nav::setup::CONSTRAINTS
            )
        })?;
    }
    if let Some(g) = &o.gate {
        let setting = match g.trim().parse::<f64>() {
            Ok(p) => GateSetting::Probability(p),
            Err(_) => GateSetting::Text(g.clone()),
        };
        cfg.gate = setting.gate().map_err(|m| format!("invalid gate {m}"))?;
    }
    if cfg.nhc.enabled {
        match (configures, setup.filter.nhc_mounting_deg) {
            (true, Some(_)) => {}
            _ => {
                match kestrel_nav::constraints::calibrate_mounting(&imu, &gnss, &cfg)
                    .map_err(|e| e.to_string())?
                {
                    Some((m, _)) => cfg.nhc.mounting = m,
                    None => warnings.push(kestrel_nav::constraints::calibration_refused_warning()),
                }
            }
        }
    }
    let solution = kestrel_nav::integrator::run(&imu, &gnss, &cfg).map_err(|e| e.to_string())?;
    let first_imu_t = imu.first().map_or(0.0, |s| s.t);
    for e in &solution.events {
        if let NavEvent::Warning { t, message } = e {
            warnings.push(format!(
                "{message} (at {:.1} s into the IMU record)",
                t - first_imu_t
            ));
        }
    }
    let reference = if configures { fixed } else { None };
    // As `kestrel run`: with noise added to the fixes, they and the forward
    // solution right after each update, scored at their epochs against the
    // file's fixed epochs (without noise the fixes are the reference).
    let gnss_errors = match &reference {
        Some(r) if o.gnss_noise.is_some_and(|n| n > 0.0) => {
            use kestrel_nav::protocol::{accuracy_warning, errors_against_fixes, score_at_fixes};
            let scored = score_at_fixes(&solution.records, &gnss, |f, rec| {
                errors_against_fixes(r, f, rec)
            });
            if let Some(w) = scored.as_ref().and_then(|(g, s)| accuracy_warning(g, s)) {
                warnings.push(w);
            }
            scored
        }
        _ => None,
    };
    Ok(Outcome {
        solution,
        warnings,
        prefilter,
        setup: setup_name,
        reference,
        gnss_errors,
        first_imu_t,
    })
}

fn input(obj: &Bound<'_, PyAny>, imu: bool) -> PyResult<Input> {
    if let Ok(d) = obj.cast::<PyDict>() {
        return Ok(if imu {
            Input::Imu(imu_from_dict(d)?)
        } else {
            Input::Gnss(gnss_from_dict(d)?)
        });
    }
    match obj.extract::<PathBuf>() {
        Ok(p) => Ok(Input::Path(p)),
        Err(_) => Err(KestrelError::new_err(format!(
            "{}: expected a file path or a dict of arrays",
            if imu { "imu" } else { "gnss" }
        ))),
    }
}

fn axes<'py>(py: Python<'py>, rms: [f64; 4]) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    for (k, v) in ["east", "north", "up", "horizontal"].iter().zip(rms) {
        d.set_item(*k, v)?;
    }
    Ok(d)
}

/// Run the GNSS/INS integrator as `kestrel run` does. `imu` and `gnss` are
/// file paths (read through the set-up) or dicts of arrays (as `read_imu` /
/// `read_gnss` return them: body right-forward-up, SI, GNSS time, radians);
/// `setup` a set-up TOML path (None: defaults, as the CLI without
/// `--setup`). Returns `{column: array}` for the solution.csv columns (full
/// precision), `"smoothed"` (the same, with `smooth=True`) and `"summary"`.
#[pyfunction]
#[pyo3(signature = (imu, gnss, setup=None, *, prefilter=None, gnss_interval=None, gnss_noise=None, seed=1, smooth=false, model=None, gate=None, constraints=None))]
#[allow(clippy::too_many_arguments)]
fn run<'py>(
    py: Python<'py>,
    imu: &Bound<'py, PyAny>,
    gnss: &Bound<'py, PyAny>,
    setup: Option<PathBuf>,
    prefilter: Option<String>,
    gnss_interval: Option<f64>,
    gnss_noise: Option<f64>,
    seed: u64,
    smooth: bool,
    model: Option<u32>,
    gate: Option<String>,
    constraints: Option<String>,
) -> PyResult<Bound<'py, PyDict>> {
    let imu_in = input(imu, true)?;
    let gnss_in = input(gnss, false)?;
    let o = RunOptions {
        prefilter,
        gnss_interval,
        gnss_noise,
        seed,
        smooth,
        model,
        gate,
        constraints,
    };
    let t = std::time::Instant::now();
    let out = py
        .detach(|| execute(imu_in, gnss_in, setup, &o))
        .map_err(KestrelError::new_err)?;
    let elapsed = t.elapsed().as_secs_f64();
    let sol = &out.solution;
    let d = columns(py, &sol.records)?;
    if smooth {
        d.set_item("smoothed", columns(py, &sol.smoothed)?)?;
    }
    let s = PyDict::new(py);
    s.set_item("imu_samples", sol.imu_samples)?;
    s.set_item("gnss_updates", sol.gnss_updates)?;
    s.set_item("gnss_rejected", sol.gnss_rejected)?;
    s.set_item("heading_set_at", sol.heading_set_at)?;
    s.set_item("elapsed_s", elapsed)?;
    s.set_item("prefilter", &out.prefilter)?;
    s.set_item("setup", &out.setup)?;
    s.set_item("first_imu_t", out.first_imu_t)?;
    s.set_item("warnings", PyList::new(py, &out.warnings)?)?;
    let c = PyDict::new(py);
    c.set_item("updates", sol.consistency.updates)?;
    // No update, nothing to average: None, not a perfect 0 (as the CLI).
    let updated = sol.consistency.updates > 0;
    c.set_item(
        "nis_per_dof",
        updated.then_some(sol.consistency.nis_per_dof),
    )?;
    c.set_item("windows", sol.consistency.windows)?;
    c.set_item("windows_over_confident", sol.consistency.windows_over)?;
    c.set_item(
        "outside_3sigma_fraction",
        updated.then_some(sol.consistency.outside_3sigma),
    )?;
    c.set_item("gnss_sigma_factor", sol.consistency.gnss_sigma_factor)?;
    s.set_item("consistency", c)?;
    if let Some(reference) = &out.reference {
        // None where no epoch could be scored (no solution): not RMS 0.
        let score = |records: &[SolutionRecord]| {
            let e = kestrel_nav::protocol::errors_at(records, reference);
            let st = kestrel_nav::protocol::stats(&e);
            (!e.is_empty()).then_some((
                [st.rms[0], st.rms[1], st.rms[2], st.rms_h],
                [st.max[0], st.max[1], st.max[2], st.max_h],
            ))
        };
        s.set_item("reference", "the RTK-fixed epochs (Q = 1) of the GNSS file")?;
        if let Some((rms, max)) = score(&sol.records) {
            s.set_item("rms_m", axes(py, rms)?)?;
            s.set_item("max_m", axes(py, max)?)?;
        }
        if smooth && let Some((rms, max)) = score(&sol.smoothed) {
            s.set_item("smoothed_rms_m", axes(py, rms)?)?;
            s.set_item("smoothed_max_m", axes(py, max)?)?;
        }
    }
    if let Some((g, rms)) = &out.gnss_errors {
        // summary.json's block: the fixes and the solution right after each
        // fix's update, at the fixes' epochs, against the same reference.
        let a = PyDict::new(py);
        a.set_item("gnss_rms_m", axes(py, *g)?)?;
        a.set_item("rms_m", axes(py, *rms)?)?;
        s.set_item("at_gnss_epochs", a)?;
    }
    d.set_item("summary", s)?;
    Ok(d)
}

/// The streaming navigator: push IMU samples and GNSS fixes in time order,
/// take the solution records as they come (`kestrel_nav::navigator`).
/// `Navigator(setup=None, *, prefilter=None, model=None, gate=None)`: the
/// set-up's configuration (None: defaults, as `run` without a set-up). A
/// set-up's NHC without `filter.nhc_mounting_deg` is left off, with a
/// warning in `events`: the calibration pass `run` makes to find the
/// mounting needs the whole recording.
#[pyclass(module = "kestrel._kestrel")]
pub struct Navigator {
    /// (In a mutex only to make the class `Sync`, as pyo3 requires; it is
    /// reached through `get_mut`, never locked.)
    nav: std::sync::Mutex<kestrel_nav::navigator::Navigator>,
    records: Vec<SolutionRecord>,
    events: Vec<String>,
    pending: Vec<GnssFix>,
}

impl Navigator {
    fn nav(&mut self) -> &mut kestrel_nav::navigator::Navigator {
        self.nav.get_mut().unwrap_or_else(|e| e.into_inner())
    }

    fn push_event(&mut self, ev: kestrel_nav::navigator::Event) -> Result<usize, String> {
        let o = self.nav().push(ev).map_err(|e| e.to_string())?;
        let n = o.records.len();
        let (recs, evs) = (o.records.to_vec(), o.events.to_vec());
        self.records.extend(recs);
        self.events.extend(evs.iter().map(|e| format!("{e:?}")));
        Ok(n)
    }

    /// Push IMU samples, each after the GNSS fixes up to its time (the batch
    /// run's order).
    fn push_all(&mut self, imu: &[ImuSample], gnss: &[GnssFix]) -> Result<usize, String> {
        use kestrel_nav::navigator::Event;
        self.pending.extend_from_slice(gnss);
        let mut n = 0;
        let mut j = 0;
        let pending = std::mem::take(&mut self.pending);
        for s in imu {
            while j < pending.len() && pending[j].t <= s.t {
                n += self.push_event(Event::Gnss(pending[j]))?;
                j += 1;
            }
            n += self.push_event(Event::Imu(*s))?;
        }
        self.pending = pending[j..].to_vec();
        Ok(n)
    }
}

#[pymethods]
impl Navigator {
    #[new]
    #[pyo3(signature = (setup=None, *, prefilter=None, model=None, gate=None))]
    fn new(
        setup: Option<PathBuf>,
        prefilter: Option<String>,
        model: Option<u32>,
        gate: Option<String>,
    ) -> PyResult<Self> {
        let (setup, configures, _) = resolve_setup(setup)?;
        let mut cfg = if configures {
            setup.integrator_config().map_err(err)?
        } else {
            IntegratorConfig::default()
        };
        let spec = match (&prefilter, configures) {
            (Some(p), _) => p.clone(),
            (None, true) => setup.filter.prefilter.clone(),
            (None, false) => "none".to_string(),
        };
        cfg.prefilter = PrefilterSpec::parse(&spec).map_err(err)?;
        if let Some(m) = model {
            cfg.model = match ModelKind::from_states(m) {
                Some(k) => k,
                None => {
                    return Err(KestrelError::new_err(format!(
                        "invalid model {m}: expected {}",
                        ModelKind::CHOICES
                    )));
                }
            };
        }
        if let Some(g) = &gate {
            let setting = match g.trim().parse::<f64>() {
                Ok(p) => GateSetting::Probability(p),
                Err(_) => GateSetting::Text(g.clone()),
            };
            cfg.gate = setting
                .gate()
                .map_err(|m| KestrelError::new_err(format!("invalid gate {m}")))?;
        }
        let mut events = Vec::new();
        if cfg.nhc.enabled && setup.filter.nhc_mounting_deg.is_none() {
            cfg.nhc.enabled = false;
            events.push(
                "Warning: nhc: off in the streaming navigator: the set-up gives no filter.nhc_mounting_deg, and the calibration pass that run() makes to find the mounting needs the whole recording".to_string(),
            );
        }
        Ok(Self {
            nav: std::sync::Mutex::new(kestrel_nav::navigator::Navigator::new(&cfg).map_err(err)?),
            records: Vec::new(),
            events,
            pending: Vec::new(),
        })
    }

    /// Push one IMU sample: time (s), gyro (3, rad/s), accel (3, m/s^2), body
    /// right-forward-up. Returns the number of new solution records.
    fn push_imu(&mut self, t: f64, gyro: [f64; 3], accel: [f64; 3]) -> PyResult<usize> {
        let s = ImuSample {
            t,
            gyro: Vector3::from(gyro),
            accel: Vector3::from(accel),
        };
        self.push_all(&[s], &[]).map_err(KestrelError::new_err)
    }

    /// Push one GNSS fix (lat/lon in rad, sigma ENU m); it is applied when
    /// the IMU sample whose interval holds its time arrives.
    #[pyo3(signature = (t, lat, lon, h, sigma, vel=None, sigma_vel=None))]
    #[allow(clippy::too_many_arguments)]
    fn push_gnss(
        &mut self,
        t: f64,
        lat: f64,
        lon: f64,
        h: f64,
        sigma: [f64; 3],
        vel: Option<[f64; 3]>,
        sigma_vel: Option<[f64; 3]>,
    ) -> PyResult<usize> {
        use kestrel_nav::navigator::Event;
        let f = GnssFix {
            t,
            lat,
            lon,
            h,
            sigma: Vector3::from(sigma),
            vel: vel.map(Vector3::from),
            sigma_vel: Vector3::from(sigma_vel.unwrap_or([0.1; 3])),
        };
        self.push_event(Event::Gnss(f))
            .map_err(KestrelError::new_err)
    }

    /// Push blocks: `imu` and `gnss` dicts of arrays (as `read_imu` /
    /// `read_gnss` give them; either may be None), in time order: each IMU
    /// sample after the fixes up to its time (fixes later than the block's
    /// last sample wait for the next block). Returns the number of new
    /// records. The GIL is released.
    #[pyo3(signature = (imu=None, gnss=None))]
    fn push(
        &mut self,
        py: Python<'_>,
        imu: Option<&Bound<'_, PyDict>>,
        gnss: Option<&Bound<'_, PyDict>>,
    ) -> PyResult<usize> {
        let imu = imu.map(imu_from_dict).transpose()?.unwrap_or_default();
        let gnss = gnss.map(gnss_from_dict).transpose()?.unwrap_or_default();
        py.detach(|| self.push_all(&imu, &gnss))
            .map_err(KestrelError::new_err)
    }

    /// End of data: push the waiting fixes' start-up, if any (see the Rust
    /// `Navigator::flush`). Returns the number of new records.
    fn flush(&mut self) -> PyResult<usize> {
        let o = self.nav().flush().map_err(err)?;
        let n = o.records.len();
        let (recs, evs) = (o.records.to_vec(), o.events.to_vec());
        self.records.extend(recs);
        self.events.extend(evs.iter().map(|e| format!("{e:?}")));
        Ok(n)
    }

    /// The records so far as solution.csv columns (dict of arrays); with
    /// `clear=True` they are dropped from the navigator after.
    #[pyo3(signature = (clear=false))]
    fn records<'py>(&mut self, py: Python<'py>, clear: bool) -> PyResult<Bound<'py, PyDict>> {
        let d = columns(py, &self.records)?;
        if clear {
            self.records.clear();
        }
        Ok(d)
    }

    /// The navigator's events so far (aligned, heading set, fix rejected,
    /// warnings), one line each.
    #[getter]
    fn events(&self) -> Vec<String> {
        self.events.clone()
    }

    /// `"initialising"`, `"heading unknown"` or `"navigating"`.
    #[getter]
    fn status(&mut self) -> &'static str {
        use kestrel_nav::navigator::NavStatus;
        match self.nav().status() {
            NavStatus::Initialising => "initialising",
            NavStatus::HeadingUnknown => "heading unknown",
            _ => "navigating",
        }
    }
}

/// The solution.csv column names, in order.
#[pyfunction]
fn solution_columns() -> Vec<&'static str> {
    COLUMNS.to_vec()
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Navigator>()?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(read_imu, m)?)?;
    m.add_function(wrap_pyfunction!(read_gnss, m)?)?;
    m.add_function(wrap_pyfunction!(solution_columns, m)?)?;
    Ok(())
}
