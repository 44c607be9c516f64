//! The experiments, as library functions the CLI and the examples call.

use kestrel_signal::PrefilterSpec;
use nalgebra::Vector3;

use crate::SimError;
use crate::monte_carlo::{AxisStats, MonteCarlo, monte_carlo};
use crate::scenario::Scenario;

/// The paper's Table 1 (INS only, 80 s UAV flight). (6.280 m is the paper's
/// number, not 2 pi.)
#[allow(clippy::approx_constant)]
pub const PAPER_TABLE1: [(f64, f64); 3] = [(1.952, 1.1967), (6.280, 6.9100), (0.285, 0.3590)];
/// The paper's Table 2 (GPS/INS vehicle test).
pub const PAPER_TABLE2: [(f64, f64); 3] = [(2.037, 1.526), (1.686, 1.319), (2.356, 1.854)];

/// Without and with a prefilter on the same seeds.
#[derive(Debug, Clone, PartialEq)]
pub struct Comparison {
    /// Scenario name.
    pub scenario: String,
    /// The prefilter compared against `none`.
    pub prefilter: String,
    /// Without the prefilter.
    pub without: MonteCarlo,
    /// With it.
    pub with: MonteCarlo,
}

impl Comparison {
    /// Improvement of the mean per-axis RMS in percent (positive: better).
    pub fn improvement_pct(&self) -> Vector3<f64> {
        (self.without.rms.mean - self.with.rms.mean).component_div(&self.without.rms.mean) * 100.0
    }
}

/// Run a scenario without and with `prefilter` on the same `runs` seeds.
pub fn compare(
    scenario: &Scenario,
    prefilter: &PrefilterSpec,
    runs: usize,
    seed: u64,
    progress: Option<&(dyn Fn() + Sync)>,
) -> Result<Comparison, SimError> {
    let clean = scenario.clean(None)?;
    let without = monte_carlo(scenario, &clean, &PrefilterSpec::None, runs, seed, progress)?;
    let with = monte_carlo(scenario, &clean, prefilter, runs, seed, progress)?;
    Ok(Comparison {
        scenario: scenario.name.clone(),
        prefilter: prefilter.to_string(),
        without,
        with,
    })
}

/// One row of the prefilter study.
#[derive(Debug, Clone, PartialEq)]
pub struct StudyRow {
    /// The spec.
    pub spec: String,
    /// Per-axis RMS statistics.
    pub rms: AxisStats,
    /// Group delay at 1 Hz (ms), the motion band.
    pub group_delay_ms: f64,
}

/// The default sweep: moving averages, FIR taps/cutoffs, Butterworth and
/// Bessel orders/cutoffs, against `none`.
pub fn default_sweep() -> Vec<String> {
    let mut v = vec!["none".to_string()];
    for l in [3, 5, 10] {
        v.push(format!("ma:{l}"));
    }
    for (t, c) in [(15, 15.0), (31, 10.0), (31, 20.0)] {
        v.push(format!("fir:{t}:{c}"));
    }
    for o in [2, 4] {
        for c in [5.0, 10.0, 20.0] {
            v.push(format!("butter:{o}:{c}"));
        }
    }
    for o in [2, 4] {
        for c in [10.0, 20.0] {
            v.push(format!("bessel:{o}:{c}"));
        }
    }
    v
}

/// Score every spec on the same seeds.
pub fn prefilter_study(
    scenario: &Scenario,
    specs: &[String],
    runs: usize,
    seed: u64,
    progress: Option<&(dyn Fn() + Sync)>,
) -> Result<Vec<StudyRow>, SimError> {
    let clean = scenario.clean(None)?;
    specs
        .iter()
        .map(|s| {
            let spec = PrefilterSpec::parse(s)?;
            let f = spec.build::<f64>(scenario.rate_hz)?;
            let mc = monte_carlo(scenario, &clean, &spec, runs, seed, progress)?;
            Ok(StudyRow {
                spec: s.clone(),
                rms: mc.rms,
                group_delay_ms: f.group_delay(1.0 / scenario.rate_hz) / scenario.rate_hz * 1000.0,
            })
        })
        .collect()
}

/// The best row by mean horizontal RMS.
pub fn best(rows: &[StudyRow]) -> Option<&StudyRow> {
    rows.iter().min_by(|a, b| {
        let h = |r: &StudyRow| (r.rms.mean[0].powi(2) + r.rms.mean[1].powi(2)).sqrt();
        h(a).total_cmp(&h(b))
    })
}
