//! The experiments, as library functions the CLI and the examples call.

use kestrel_signal::PrefilterSpec;
use nalgebra::Vector3;

use crate::SimError;
use crate::monte_carlo::{AxisStats, MonteCarlo, monte_carlo_shared};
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

/// Run a scenario without and with `prefilter` on the same `runs` seeds
/// (each seed realised once, [`monte_carlo_shared`]).
pub fn compare(
    scenario: &Scenario,
    prefilter: &PrefilterSpec,
    runs: usize,
    seed: u64,
    progress: Option<&(dyn Fn() + Sync)>,
) -> Result<Comparison, SimError> {
    let clean = scenario.clean(None)?;
    let mut studies = monte_carlo_shared(
        scenario,
        &clean,
        &[PrefilterSpec::None, prefilter.clone()],
        runs,
        seed,
        progress,
    )?
    .into_iter();
    let (Some(without), Some(with)) = (studies.next(), studies.next()) else {
        return Err(SimError::Scenario("a comparison needs two studies".into()));
    };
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

/// Score every spec on the same seeds (each seed realised once and
/// integrated once per spec, [`monte_carlo_shared`]).
pub fn prefilter_study(
    scenario: &Scenario,
    specs: &[String],
    runs: usize,
    seed: u64,
    progress: Option<&(dyn Fn() + Sync)>,
) -> Result<Vec<StudyRow>, SimError> {
    let clean = scenario.clean(None)?;
    // Every spec parsed and designed first, in order (the first bad one is
    // the error, before any run).
    let designed = specs
        .iter()
        .map(|s| {
            let spec = PrefilterSpec::parse(s)?;
            let f = spec.build::<f64>(scenario.rate_hz)?;
            // At 1 Hz (at Nyquist for a rate under 2 Hz), in Hz as the design.
            let at = (scenario.rate_hz / 2.0).min(1.0);
            let delay_ms = f.group_delay_hz(scenario.rate_hz, &[at])?[0] * 1000.0;
            Ok((spec, delay_ms))
        })
        .collect::<Result<Vec<_>, SimError>>()?;
    let prefilters: Vec<PrefilterSpec> = designed.iter().map(|d| d.0.clone()).collect();
    let studies = if specs.is_empty() {
        Vec::new()
    } else {
        monte_carlo_shared(scenario, &clean, &prefilters, runs, seed, progress)?
    };
    Ok(specs
        .iter()
        .zip(designed)
        .zip(studies)
        .map(|((s, (_, group_delay_ms)), mc)| StudyRow {
            spec: s.clone(),
            rms: mc.rms,
            group_delay_ms,
        })
        .collect())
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
    /// Wall time of the runs (s; the specs run in parallel, so it includes
    /// time shared with the others).
    pub elapsed_s: f64,
}

/// Run `specs` on a recording in the paper and outage protocols (seeded);
/// with `base.smooth`, the RTS-smoothed figures too. With the NHC on in
/// `base`, each run takes its mounting from a calibration pass on the GNSS
/// of its protocol ([`kestrel_nav::constraints::calibrate_mounting`], as
/// `kestrel run` does; `base`'s mounting where the pass drives too little).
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
    // The specs are independent: in parallel, results in spec order.
    use rayon::prelude::*;
    specs
        .par_iter()
        .map(|s| {
            let t = std::time::Instant::now();
            let cfg = kestrel_nav::integrator::IntegratorConfig {
                prefilter: PrefilterSpec::parse(s)?,
                ..base.clone()
            };
            let calibrated = |gnss: &[kestrel_nav::integrator::GnssFix]| {
                let mut c = cfg.clone();
                if c.nhc.enabled
                    && let Some((m, _)) =
                        kestrel_nav::constraints::calibrate_mounting(imu, gnss, &c)?
                {
                    c.nhc.mounting = m;
                }
                Ok::<_, SimError>(c)
            };
            let sol = kestrel_nav::integrator::run(imu, &paper, &calibrated(&paper)?)?;
            let p = stats(&errors_at(&sol.records, reference));
            let smoothed_paper_rms = cfg
                .smooth
                .then(|| stats(&errors_at(&sol.smoothed, reference)).rms);
            let sol = kestrel_nav::integrator::run(imu, &visible, &calibrated(&visible)?)?;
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

/// One run of a platform scenario as a user without truth runs it (the
/// scenario's own start-up, usually `auto` with the heading unknown), judged
/// against the truth.
#[derive(Debug, Clone, PartialEq)]
pub struct PlatformRun {
    /// Seed.
    pub seed: u64,
    /// Time from the first truth sample at which the platform first moves
    /// (speed above 0.1 m/s; s).
    pub motion_start_s: f64,
    /// How the navigator started.
    pub start: Option<kestrel_nav::navigator::AlignmentMethod>,
    /// Time after the start of motion at which the heading was set in flight
    /// (course or yaw estimator), if it was (s).
    pub heading_set_after_s: Option<f64>,
    /// Absolute heading error of the forward solution 60 s after the start
    /// of motion (deg); `None` when the solution does not reach that time.
    pub heading_error_60_deg: Option<f64>,
    /// Forward solution position RMS per ENU axis after the score start (m).
    pub rms: Vector3<f64>,
    /// Smoothed solution position RMS after the score start (m).
    pub smoothed_rms: Vector3<f64>,
    /// RMS of the raw GNSS fixes the filter was given, after the score start
    /// (antenna against the true antenna; m).
    pub gnss_rms: Vector3<f64>,
    /// The forward solution's antenna RMS at the same fixes' epochs, right
    /// after each update (the first record at or after the fix, within 0.1
    /// s; m): the like-for-like comparison with `gnss_rms`, where `rms`
    /// also counts the predictions between fixes.
    pub rms_at_fixes: Vector3<f64>,
}

/// Position RMS of `records` against the truth from `t_from` on.
fn rms_from(
    truth: &[kestrel_nav::mechanization::NavState],
    records: &[kestrel_nav::integrator::SolutionRecord],
    t_from: f64,
) -> Vector3<f64> {
    let mut sq = Vector3::zeros();
    let mut n = 0usize;
    let mut walk = crate::sensors::TruthWalk::new(truth);
    for r in records.iter().filter(|r| r.t >= t_from) {
        if let Some(t) = walk.position_at(r.t) {
            let e = kestrel_nav::earth::enu_difference((r.lat, r.lon, r.h), t);
            sq += e.component_mul(&e);
            n += 1;
        }
    }
    if n == 0 {
        Vector3::repeat(f64::NAN)
    } else {
        (sq / n as f64).map(f64::sqrt)
    }
}

/// A GNSS degradation protocol: keep one fix every `interval_s` seconds and
/// add seeded Gaussian noise of `sigma_m` metres per ENU axis (the "3 s +
/// 2 m" protocol of the source paper is `interval_s = 3, sigma_m = 2`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GnssProtocol {
    /// Interval between the fixes kept (s).
    pub interval_s: f64,
    /// Noise added per axis (m).
    pub sigma_m: f64,
}

/// Run a platform scenario once (forward and smoothed), on its own GNSS or
/// on a degraded copy (`protocol`), scoring from `score_from_s` seconds after
/// the first truth sample.
pub fn platform_run(
    s: &Scenario,
    clean: &crate::scenario::CleanData,
    seed: u64,
    protocol: Option<GnssProtocol>,
    score_from_s: f64,
) -> Result<PlatformRun, SimError> {
    platform_run_with(s, clean, seed, protocol, score_from_s, &|_| {})
}

/// [`platform_run`] with `adjust` applied to the filter's configuration
/// (as a set-up file would: constraints on, another model, ...) after the
/// scenario's defaults. With the NHC on, its mounting comes from a
/// calibration pass on the run's own GNSS, as `kestrel run` does when the
/// set-up gives none ([`kestrel_nav::constraints::calibrate_mounting`];
/// the scenario's mounting, 0, when the pass cannot tell).
pub fn platform_run_with(
    s: &Scenario,
    clean: &crate::scenario::CleanData,
    seed: u64,
    protocol: Option<GnssProtocol>,
    score_from_s: f64,
    adjust: &(dyn Fn(&mut kestrel_nav::integrator::IntegratorConfig) + Sync),
) -> Result<PlatformRun, SimError> {
    let mut data = s.realise(clean, seed)?;
    if let Some(p) = protocol {
        let every = if s.gnss.rate_hz > 0.0 {
            ((p.interval_s * s.gnss.rate_hz).round() as usize).max(1)
        } else {
            1
        };
        data.gnss = kestrel_nav::protocol::decimate_with_noise(&data.gnss, every, p.sigma_m, seed);
    }
    let t0 = data.truth.first().map_or(0.0, |x| x.t);
    let mut cfg = crate::monte_carlo::config_for(s, &data.truth[0], &PrefilterSpec::None, seed);
    cfg.smooth = true;
    adjust(&mut cfg);
    if cfg.nhc.enabled
        && let Some((m, _)) =
            kestrel_nav::constraints::calibrate_mounting(&data.imu, &data.gnss, &cfg)?
    {
        cfg.nhc.mounting = m;
    }
    let sol = kestrel_nav::integrator::run(&data.imu, &data.gnss, &cfg)?;
    let t_move = data
        .truth
        .iter()
        .find(|x| x.vel.norm() > 0.1)
        .map_or(t0, |x| x.t);
    let t_from = t0 + score_from_s;
    let heading_error_60_deg = sol
        .records
        .iter()
        .find(|r| r.t >= t_move + 60.0)
        .and_then(|r| {
            let tr = crate::sensors::truth_at(&data.truth, r.t)?;
            let (_, _, y) = tr.euler();
            let d = (r.rpy[2] - y).rem_euclid(std::f64::consts::TAU);
            Some(d.min(std::f64::consts::TAU - d).to_degrees())
        });
    let lever = Vector3::from(s.lever_arm);
    let mut sq = Vector3::zeros();
    let mut sq_sol = Vector3::zeros();
    let mut n = 0usize;
    let mut n_sol = 0usize;
    let antenna = |t: f64| crate::sensors::truth_antenna_at(&data.truth, t, &lever);
    for f in data.gnss.iter().filter(|f| f.t >= t_from) {
        if let Some(ant) = antenna(f.t) {
            let e = kestrel_nav::earth::enu_difference((f.lat, f.lon, f.h), ant);
            sq += e.component_mul(&e);
            n += 1;
        }
        if let Some(r) = kestrel_nav::protocol::record_after_update(&sol.records, f.t)
            && let Some(ant) = antenna(r.t)
        {
            let e = kestrel_nav::earth::enu_difference(r.antenna, ant);
            sq_sol += e.component_mul(&e);
            n_sol += 1;
        }
    }
    let start = sol.events.iter().find_map(|e| match e {
        kestrel_nav::navigator::NavEvent::Aligned { method, .. } => Some(*method),
        _ => None,
    });
    Ok(PlatformRun {
        seed,
        start,
        motion_start_s: t_move - t0,
        heading_set_after_s: sol.heading_set_at.map(|t| t - t_move),
        heading_error_60_deg,
        rms: rms_from(&data.truth, &sol.records, t_from),
        smoothed_rms: rms_from(&data.truth, &sol.smoothed, t_from),
        gnss_rms: (sq / n.max(1) as f64).map(f64::sqrt),
        rms_at_fixes: (sq_sol / n_sol.max(1) as f64).map(f64::sqrt),
    })
}

/// [`platform_run`] for seeds `base_seed..base_seed + runs`, in parallel,
/// in seed order.
pub fn platform_study(
    s: &Scenario,
    runs: usize,
    base_seed: u64,
    protocol: Option<GnssProtocol>,
    score_from_s: f64,
) -> Result<Vec<PlatformRun>, SimError> {
    platform_study_with(s, runs, base_seed, protocol, score_from_s, &|_| {})
}

/// [`platform_study`] with `adjust` applied to each run's filter
/// configuration ([`platform_run_with`]).
pub fn platform_study_with(
    s: &Scenario,
    runs: usize,
    base_seed: u64,
    protocol: Option<GnssProtocol>,
    score_from_s: f64,
    adjust: &(dyn Fn(&mut kestrel_nav::integrator::IntegratorConfig) + Sync),
) -> Result<Vec<PlatformRun>, SimError> {
    use rayon::prelude::*;
    crate::monte_carlo::check_runs(runs)?;
    let clean = s.clean(None)?;
    (0..runs as u64)
        .into_par_iter()
        .map(|i| platform_run_with(s, &clean, base_seed + i, protocol, score_from_s, adjust))
        .collect()
}
