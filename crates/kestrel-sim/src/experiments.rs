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

/// One prefilter on a recording with an accurate reference, in the README
/// protocols of drive_0708.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordingResult {
    /// The spec.
    pub spec: String,
    /// Paper protocol (every 12th epoch, 2 m seeded noise): per-axis RMS (m).
    pub paper_rms: Vector3<f64>,
    /// Outage protocol: RMS over outages of the maximum horizontal drift (m).
    pub outage_rms_h: f64,
    /// Outage protocol: RMS over outages of the maximum vertical drift (m).
    pub outage_rms_v: f64,
    /// Outage protocol: maximum horizontal drift per outage (m).
    pub outage_h: Vec<f64>,
    /// With smoothing: the RTS-smoothed paper-protocol RMS (m).
    pub smoothed_paper_rms: Option<Vector3<f64>>,
    /// With smoothing: the smoothed outage drift, RMS of the maxima (m).
    pub smoothed_outage_rms_h: Option<f64>,
    /// Wall time of the runs (s).
    pub elapsed_s: f64,
}

/// Run `specs` on a recording in the paper and outage protocols (seeded);
/// with `base.smooth`, the RTS-smoothed figures too.
pub fn recording_comparison(
    imu: &[kestrel_nav::imu::ImuSample],
    reference: &[kestrel_nav::integrator::GnssFix],
    base: &kestrel_nav::integrator::IntegratorConfig,
    specs: &[String],
    seed: u64,
) -> Result<Vec<RecordingResult>, SimError> {
    use kestrel_nav::protocol::{
        decimate_with_noise, errors_at, outage_drift, outage_windows, remove_windows, stats,
    };
    let (Some(first), Some(last)) = (reference.first(), reference.last()) else {
        return Err(SimError::Scenario("the reference has no epochs".into()));
    };
    let paper = decimate_with_noise(reference, 12, 2.0, seed);
    let windows = outage_windows(first.t, last.t, 40.0, 15.0, 30.0);
    let visible = remove_windows(reference, &windows);
    specs
        .iter()
        .map(|s| {
            let t = std::time::Instant::now();
            let cfg = kestrel_nav::integrator::IntegratorConfig {
                prefilter: PrefilterSpec::parse(s)?,
                ..base.clone()
            };
            let sol = kestrel_nav::integrator::run(imu, &paper, &cfg)?;
            let p = stats(&errors_at(&sol.records, reference));
            let smoothed_paper_rms = cfg
                .smooth
                .then(|| stats(&errors_at(&sol.smoothed, reference)).rms);
            let sol = kestrel_nav::integrator::run(imu, &visible, &cfg)?;
            let d = outage_drift(&errors_at(&sol.records, reference), &windows);
            let n = d.len().max(1) as f64;
            let smoothed_outage_rms_h = cfg.smooth.then(|| {
                let ds = outage_drift(&errors_at(&sol.smoothed, reference), &windows);
                (ds.iter().map(|x| x.0 * x.0).sum::<f64>() / ds.len().max(1) as f64).sqrt()
            });
            Ok(RecordingResult {
                spec: s.clone(),
                paper_rms: p.rms,
                outage_rms_h: (d.iter().map(|x| x.0 * x.0).sum::<f64>() / n).sqrt(),
                outage_rms_v: (d.iter().map(|x| x.1 * x.1).sum::<f64>() / n).sqrt(),
                outage_h: d.iter().map(|x| x.0).collect(),
                smoothed_paper_rms,
                smoothed_outage_rms_h,
                elapsed_s: t.elapsed().as_secs_f64(),
            })
        })
        .collect()
}
