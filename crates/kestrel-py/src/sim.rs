//! `kestrel.sim`: scenario simulation and seeded Monte Carlo runs (each run
//! depends on its seed only), and the statistics of `kestrel compare`.

use std::sync::{Arc, Mutex};

use kestrel_signal::PrefilterSpec;
use kestrel_sim::monte_carlo::{RunResult, aggregate, monte_carlo_shared};
use kestrel_sim::scenario::{BUILT_IN, CleanData, Scenario};
use nalgebra::Vector3;
use numpy::ndarray::Array2;
use numpy::prelude::*;
use numpy::{PyArray1, PyArray2, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};

use crate::{KestrelError, err};

/// A scenario by built-in name, JSON file path or JSON text (the CLI's
/// message for an unknown name).
fn load_scenario(s: &str) -> Result<Scenario, String> {
    if BUILT_IN.contains(&s) {
        return Scenario::built_in(s).map_err(|e| e.to_string());
    }
    if s.trim_start().starts_with('{') {
        return Scenario::from_json(s).map_err(|e| e.to_string());
    }
    let p = std::path::Path::new(s);
    if !p.exists() {
        return Err(format!(
            "unknown scenario '{s}': built-ins are {}, or give a scenario JSON file",
            BUILT_IN.join(", ")
        ));
    }
    let text = std::fs::read_to_string(p).map_err(|e| format!("cannot read {s}: {e}"))?;
    Scenario::from_json(&text).map_err(|e| format!("{s}: {e}"))
}

type Prepared = Arc<(Scenario, CleanData)>;

/// The last few scenarios' clean data (truth and error-free IMU), so that a
/// worker running several shards of one study computes it once.
static CACHE: Mutex<Vec<(String, Option<u64>, Prepared)>> = Mutex::new(Vec::new());

fn prepared(scenario: &str, duration: Option<f64>) -> Result<Prepared, String> {
    let key = duration.map(f64::to_bits);
    {
        let cache = CACHE.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((_, _, p)) = cache.iter().find(|(s, d, _)| s == scenario && *d == key) {
            return Ok(p.clone());
        }
    }
    let s = load_scenario(scenario)?;
    if let Some(d) = duration
        && !(d > 0.0 && d.is_finite())
    {
        return Err(format!("invalid duration {d}: expected > 0 s"));
    }
    let clean = s.clean(duration).map_err(|e| e.to_string())?;
    let p = Arc::new((s, clean));
    let mut cache = CACHE.lock().unwrap_or_else(|e| e.into_inner());
    cache.push((scenario.to_string(), key, p.clone()));
    if cache.len() > 4 {
        cache.remove(0);
    }
    Ok(p)
}

/// Simulate one seeded realisation of a scenario (built-in name, JSON file
/// or JSON text): `{"imu", "gnss", "truth", "seed", "rate_hz"}`, the IMU in
/// body axes (right-forward-up), GNSS and truth with `lat`/`lon` in radians;
/// `truth` has `t`, `lat`, `lon`, `h`, `vel` (n x 3 ENU) and `q_nb` (n x 4,
/// w x y z). `duration` (s) shortens the motion.
#[pyfunction]
#[pyo3(signature = (scenario, seed, duration=None))]
fn simulate<'py>(
    py: Python<'py>,
    scenario: &str,
    seed: u64,
    duration: Option<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let data = py
        .detach(|| -> Result<_, String> {
            let p = prepared(scenario, duration)?;
            let (s, clean) = &*p;
            Ok((
                s.realise(clean, seed).map_err(|e| e.to_string())?,
                s.rate_hz,
            ))
        })
        .map_err(KestrelError::new_err)?;
    let (data, rate) = data;
    let d = PyDict::new(py);
    d.set_item("imu", crate::nav::imu_dict(py, &data.imu)?)?;
    d.set_item("gnss", crate::nav::gnss_dict(py, &data.gnss)?)?;
    let t = PyDict::new(py);
    let tr = &data.truth;
    t.set_item(
        "t",
        PyArray1::from_vec(py, tr.iter().map(|s| s.t).collect()),
    )?;
    t.set_item(
        "lat",
        PyArray1::from_vec(py, tr.iter().map(|s| s.lat).collect()),
    )?;
    t.set_item(
        "lon",
        PyArray1::from_vec(py, tr.iter().map(|s| s.lon).collect()),
    )?;
    t.set_item(
        "h",
        PyArray1::from_vec(py, tr.iter().map(|s| s.h).collect()),
    )?;
    t.set_item("vel", rows3(py, tr.iter().map(|s| s.vel)))?;
    let q: Vec<f64> = tr
        .iter()
        .flat_map(|s| {
            let q = s.q_nb.quaternion();
            [q.w, q.i, q.j, q.k]
        })
        .collect();
    let qa = Array2::from_shape_vec((tr.len(), 4), q).map_err(err)?;
    t.set_item("q_nb", qa.into_pyarray(py))?;
    d.set_item("truth", t)?;
    d.set_item("seed", seed)?;
    d.set_item("rate_hz", rate)?;
    Ok(d)
}

fn rows3<'py>(py: Python<'py>, v: impl Iterator<Item = Vector3<f64>>) -> Bound<'py, PyArray2<f64>> {
    let flat: Vec<f64> = v.flat_map(|x| [x[0], x[1], x[2]]).collect();
    let n = flat.len() / 3;
    match Array2::from_shape_vec((n, 3), flat) {
        Ok(a) => a.into_pyarray(py),
        Err(_) => PyArray2::zeros(py, [0, 3], false),
    }
}

/// Per-run results of `prefilters` on `seeds`: for each spec, the runs in
/// seed order. Consecutive seeds share one realisation across the specs
/// (`monte_carlo_shared`, bit for bit the same as separate studies).
fn runs_for(
    scenario: &str,
    prefilters: &[PrefilterSpec],
    seeds: &[u64],
    duration: Option<f64>,
) -> Result<Vec<Vec<RunResult>>, String> {
    let p = prepared(scenario, duration)?;
    let (s, clean) = &*p;
    let mut out: Vec<Vec<RunResult>> = prefilters.iter().map(|_| Vec::new()).collect();
    let mut i = 0;
    while i < seeds.len() {
        let mut j = i + 1;
        while j < seeds.len() && seeds[j - 1].checked_add(1) == Some(seeds[j]) {
            j += 1;
        }
        let studies = monte_carlo_shared(s, clean, prefilters, j - i, seeds[i], None)
            .map_err(|e| e.to_string())?;
        for (o, mc) in out.iter_mut().zip(studies) {
            o.extend(mc.runs);
        }
        i = j;
    }
    Ok(out)
}

/// Monte Carlo runs of a scenario with one prefilter spec (a string) or
/// several (a list): per spec `{"seed": (n,), "rms": (n, 3), "max": (n, 3)}`
/// (ENU position error RMS and maximum per run, m), in the order of `seeds`
/// (ascending, no repeats). A string gives that dict; a list gives
/// `{spec: dict}`. Each run depends on its seed only; runs go in parallel
/// (rayon) with the GIL released.
#[pyfunction]
#[pyo3(signature = (scenario, prefilter, seeds, duration=None))]
fn monte_carlo<'py>(
    py: Python<'py>,
    scenario: &str,
    prefilter: &Bound<'py, PyAny>,
    seeds: Vec<u64>,
    duration: Option<f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let single = prefilter.extract::<String>().ok();
    let specs: Vec<String> = match &single {
        Some(s) => vec![s.clone()],
        None => prefilter.extract()?,
    };
    if specs.is_empty() {
        return Err(KestrelError::new_err(
            "monte_carlo: no prefilter spec given",
        ));
    }
    if seeds.is_empty() || seeds.len() > kestrel_sim::monte_carlo::MAX_RUNS {
        return Err(KestrelError::new_err(format!(
            "{} runs: expected 1 to {}",
            seeds.len(),
            kestrel_sim::monte_carlo::MAX_RUNS
        )));
    }
    if seeds.windows(2).any(|w| w[1] <= w[0]) {
        return Err(KestrelError::new_err(
            "seeds: expected ascending seeds without repeats",
        ));
    }
    let parsed: Vec<PrefilterSpec> = specs
        .iter()
        .map(|s| PrefilterSpec::parse(s))
        .collect::<Result<_, _>>()
        .map_err(err)?;
    let runs = py
        .detach(|| runs_for(scenario, &parsed, &seeds, duration))
        .map_err(KestrelError::new_err)?;
    let per_spec = |rs: &[RunResult]| -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        d.set_item(
            "seed",
            PyArray1::from_vec(py, rs.iter().map(|r| r.seed).collect()),
        )?;
        d.set_item("rms", rows3(py, rs.iter().map(|r| r.rms)))?;
        d.set_item("max", rows3(py, rs.iter().map(|r| r.max)))?;
        Ok(d)
    };
    if single.is_some() {
        return per_spec(&runs[0]);
    }
    let d = PyDict::new(py);
    for (spec, rs) in specs.iter().zip(&runs) {
        d.set_item(spec, per_spec(rs)?)?;
    }
    Ok(d)
}

fn run_results(
    seeds: &[u64],
    rms: &PyReadonlyArray2<'_, f64>,
    max: &PyReadonlyArray2<'_, f64>,
) -> PyResult<Vec<RunResult>> {
    let (r, m) = (rms.as_array(), max.as_array());
    if r.shape() != [seeds.len(), 3] || m.shape() != [seeds.len(), 3] {
        return Err(KestrelError::new_err(format!(
            "rms {:?} and max {:?}: expected ({}, 3) each",
            r.shape(),
            m.shape(),
            seeds.len()
        )));
    }
    Ok((0..seeds.len())
        .map(|i| RunResult {
            seed: seeds[i],
            rms: Vector3::new(r[[i, 0]], r[[i, 1]], r[[i, 2]]),
            max: Vector3::new(m[[i, 0]], m[[i, 1]], m[[i, 2]]),
            nees: Vec::new(),
            error_trace: Vec::new(),
        })
        .collect())
}

/// The statistics `kestrel compare` prints for one study: from per-run
/// `rms` and `max` (n x 3, in run order), `{"rms_mean_m", "rms_ci95_m",
/// "max_mean_m", "max_ci95_m"}` (mean over runs and the Student-t 95 %
/// half-width), computed by the same Rust code as the CLI.
#[pyfunction]
fn statistics<'py>(
    py: Python<'py>,
    seeds: Vec<u64>,
    rms: PyReadonlyArray2<'py, f64>,
    max: PyReadonlyArray2<'py, f64>,
) -> PyResult<Bound<'py, PyDict>> {
    let runs = run_results(&seeds, &rms, &max)?;
    let mc = aggregate(runs).map_err(err)?;
    let d = PyDict::new(py);
    d.set_item("rms_mean_m", PyList::new(py, mc.rms.mean.iter())?)?;
    d.set_item("rms_ci95_m", PyList::new(py, mc.rms.ci95.iter())?)?;
    d.set_item("max_mean_m", PyList::new(py, mc.max.mean.iter())?)?;
    d.set_item("max_ci95_m", PyList::new(py, mc.max.ci95.iter())?)?;
    Ok(d)
}

/// The IMU rate of a scenario (Hz), for the group delay column.
#[pyfunction]
fn scenario_rate(scenario: &str) -> PyResult<f64> {
    Ok(load_scenario(scenario)
        .map_err(KestrelError::new_err)?
        .rate_hz)
}

/// The name of a scenario (built-in, file or JSON text).
#[pyfunction]
fn scenario_name(scenario: &str) -> PyResult<String> {
    Ok(load_scenario(scenario).map_err(KestrelError::new_err)?.name)
}

/// The built-in scenario names.
#[pyfunction]
fn built_in_scenarios() -> Vec<&'static str> {
    BUILT_IN.to_vec()
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_function(wrap_pyfunction!(simulate, m)?)?;
    m.add_function(wrap_pyfunction!(monte_carlo, m)?)?;
    m.add_function(wrap_pyfunction!(statistics, m)?)?;
    m.add_function(wrap_pyfunction!(scenario_rate, m)?)?;
    m.add_function(wrap_pyfunction!(scenario_name, m)?)?;
    m.add_function(wrap_pyfunction!(built_in_scenarios, m)?)?;
    Ok(())
}
