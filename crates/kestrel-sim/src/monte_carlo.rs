//! Seeded Monte Carlo over a scenario, in parallel with rayon. Run `i` uses
//! seed `base_seed + i`, so results do not depend on the thread count; the
//! aggregation runs in run order.
//!
//! Scoring matches each solution record to the truth by its time (the truth
//! sample at that time, or the linear interpolation between two), so a
//! filter whose output starts late (`filter.init = auto`: the end of the
//! detected static span or the first usable GNSS fix) is scored over the
//! epochs it has; `score_from_s` leaves out an initial transient.

use kestrel_estimate::diagnostics::average_chi2_bounds;
use kestrel_nav::attitude::quat_from_rotvec;
use kestrel_nav::earth::{enu_difference, radii};
use kestrel_nav::imu::{ImuSample, units};
use kestrel_nav::integrator::{
    HeadingConfig, InitialSigma, Initialization, IntegratorConfig, ModelKind, Solution,
    SolutionRecord, run_with,
};
use kestrel_nav::mechanization::NavState;
use kestrel_nav::model::InsNoise;
use kestrel_signal::PrefilterSpec;
use nalgebra::{SMatrix, SVector, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use rayon::prelude::*;

use crate::SimError;
use crate::scenario::{CleanData, FilterInit, Scenario, SimData};

/// Errors of one run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunResult {
    /// Seed of the run.
    pub seed: u64,
    /// Per-axis position RMS error over the scored IMU epochs (ENU, m; NaN
    /// when no epoch was scored).
    pub rms: Vector3<f64>,
    /// Per-axis maximum absolute position error (m).
    pub max: Vector3<f64>,
    /// NEES of position and velocity after each GNSS update, with its time.
    pub nees: Vec<(f64, f64)>,
    /// ENU position error at every tenth IMU epoch (for plots): `(t, e)`.
    pub error_trace: Vec<(f64, Vector3<f64>)>,
}

/// Mean and 95 % confidence half-width of a per-axis quantity over runs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisStats {
    /// Mean over runs.
    pub mean: Vector3<f64>,
    /// Half-width of the 95 % confidence interval of the mean (Student t).
    pub ci95: Vector3<f64>,
}

/// The outcome of a Monte Carlo study.
#[derive(Debug, Clone, PartialEq)]
pub struct MonteCarlo {
    /// Per-run results, in run order.
    pub runs: Vec<RunResult>,
    /// RMS statistics over runs.
    pub rms: AxisStats,
    /// Maximum-error statistics over runs.
    pub max: AxisStats,
    /// Average NEES over runs at each GNSS update epoch `(t, avg)`.
    pub avg_nees: Vec<(f64, f64)>,
    /// Two-sided 95 % bounds of the average NEES (6 degrees of freedom).
    pub nees_bounds: (f64, f64),
}

impl MonteCarlo {
    /// Fraction of epochs whose average NEES lies inside the bounds.
    pub fn nees_inside_fraction(&self) -> f64 {
        let n = self.avg_nees.len().max(1) as f64;
        self.avg_nees
            .iter()
            .filter(|(_, v)| (self.nees_bounds.0..=self.nees_bounds.1).contains(v))
            .count() as f64
            / n
    }

    /// Time-average of the average NEES.
    pub fn mean_nees(&self) -> f64 {
        self.avg_nees.iter().map(|x| x.1).sum::<f64>() / self.avg_nees.len().max(1) as f64
    }
}

/// Student t 0.975 quantile for `df` degrees of freedom (table to 30, then normal).
pub fn t975(df: usize) -> f64 {
    const T: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    match df {
        0 => f64::INFINITY,
        1..=30 => T[df - 1],
        _ => 1.96 + 2.4 / df as f64,
    }
}

fn axis_stats(v: &[Vector3<f64>]) -> AxisStats {
    let n = v.len().max(1) as f64;
    let mean = v.iter().fold(Vector3::zeros(), |a, x| a + x) / n;
    let var = v.iter().fold(Vector3::zeros(), |a, x| {
        a + (x - mean).component_mul(&(x - mean))
    }) / (n - 1.0).max(1.0);
    AxisStats {
        mean,
        ci95: var.map(f64::sqrt) * (t975(v.len().saturating_sub(1)) / n.sqrt()),
    }
}

/// The integrator configuration for a scenario run. With `filter.init =
/// given`: starting from `truth0` with initial errors drawn from the
/// scenario's initial sigmas. With `auto`: `Initialization::Auto`, heading
/// unknown (`heading.initial = None`, the yaw estimator on, the course speed
/// of the scenario or `HeadingConfig`'s default); `truth0` is not used.
/// The ZUPT's and ZARU's standstill detector (both off) is
/// [`standstill_for`](crate::constraint_study::standstill_for) the scenario.
pub fn config_for(
    s: &Scenario,
    truth0: &NavState,
    prefilter: &PrefilterSpec,
    seed: u64,
) -> IntegratorConfig {
    let spec = s.imu.to_spec();
    let [lvl, hdg, vel, pos] = s.filter.initial_sigma;
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x1A17_0000_0000_0000);
    let mut n = || -> f64 { StandardNormal.sample(&mut rng) };
    let phi = Vector3::new(n() * lvl, n() * lvl, n() * hdg).map(units::deg);
    let (rm, rn) = radii(truth0.lat);
    let mut init = *truth0;
    init.q_nb = quat_from_rotvec(&(-phi)) * truth0.q_nb;
    init.vel += Vector3::new(n(), n(), n()) * vel;
    init.lat += n() * pos / (rm + truth0.h);
    init.lon += n() * pos / ((rn + truth0.h) * truth0.lat.cos());
    init.h += n() * pos;
    // Accelerometer bias = constant + Gauss-Markov: the filter's single
    // Markov state carries both, with the constant's sigma and a long time.
    let acc_sigma = (spec.accel.bias.powi(2) + spec.accel.gm_sigma.powi(2)).sqrt();
    let noise = InsNoise {
        accel_gm: (acc_sigma, spec.accel.gm_tau.max(3600.0)),
        ..InsNoise::from_spec(&spec)
    };
    IntegratorConfig {
        prefilter: prefilter.clone(),
        model: ModelKind::from_states(s.filter.model).unwrap_or_default(),
        noise,
        propagate_every: s.filter.propagate_every,
        lever_arm: Vector3::from(s.lever_arm),
        init: match s.filter.init {
            FilterInit::Given => Initialization::Given(init),
            FilterInit::Auto => Initialization::Auto,
        },
        heading: match s.filter.init {
            FilterInit::Given => IntegratorConfig::default().heading,
            FilterInit::Auto => HeadingConfig {
                initial: None,
                yaw_estimator: true,
                course_speed: s
                    .filter
                    .course_speed
                    .unwrap_or(HeadingConfig::default().course_speed),
                ..HeadingConfig::default()
            },
        },
        sigma: InitialSigma {
            level: units::deg(lvl.max(1e-6)),
            heading: units::deg(hdg.max(1e-6)),
            vel: vel.max(1e-6),
            pos: pos.max(1e-6),
            gyro_bias: spec.gyro.bias.max(1e-12),
            accel_bias: acc_sigma.max(1e-9),
        },
        ins_only: s.filter.ins_only,
        record_covariance: !s.filter.ins_only,
        // The standstill detector of the ZUPT and ZARU (off unless asked
        // for) as the scenario's vibration at rest needs it.
        zupt: kestrel_nav::constraints::ZuptConfig {
            standstill: crate::constraint_study::standstill_for(s),
            ..IntegratorConfig::default().zupt
        },
        ..IntegratorConfig::default()
    }
}

/// The truth at `t`: the sample at that time when there is one (exactly,
/// so records on the IMU epochs are scored without interpolation), else the
/// interpolation between its neighbours.
fn truth_for(truth: &[NavState], t: f64) -> Option<NavState> {
    let (first, second) = (truth.first()?, truth.get(1)?);
    let dt = second.t - first.t;
    let k = ((t - first.t) / dt).round();
    if k >= 0.0
        && let Some(s) = truth.get(k as usize)
        && (s.t - t).abs() <= 1e-9 * dt.abs()
    {
        return Some(*s);
    }
    crate::sensors::truth_at(truth, t)
}

/// Score a solution against the truth of its realisation, all epochs.
pub fn score(data: &SimData, sol: &Solution) -> RunResult {
    score_from(data, sol, 0.0)
}

/// Score a solution against the truth from `from_s` seconds after the first
/// truth sample on; records and covariance epochs are matched to the truth by
/// time, so the solution may start at any sample.
pub fn score_from(data: &SimData, sol: &Solution, from_s: f64) -> RunResult {
    let mut sc = Scorer::new(&data.truth, from_s);
    sc.push(&sol.records);
    sc.finish(data.seed, &sol.pv_covariance)
}

/// The scoring of [`score_from`] as the records come: position errors
/// reduced to sums and maxima (and every tenth to the trace), nothing kept
/// per epoch.
struct Scorer<'a> {
    truth: &'a [NavState],
    t_from: f64,
    sq: Vector3<f64>,
    mx: Vector3<f64>,
    trace: Vec<(f64, Vector3<f64>)>,
    n: usize,
}

impl<'a> Scorer<'a> {
    fn new(truth: &'a [NavState], from_s: f64) -> Self {
        Self {
            truth,
            t_from: truth.first().map_or(0.0, |s| s.t) + from_s,
            sq: Vector3::zeros(),
            mx: Vector3::zeros(),
            trace: Vec::new(),
            n: 0,
        }
    }

    fn push(&mut self, records: &[SolutionRecord]) {
        for r in records.iter().filter(|r| r.t >= self.t_from) {
            let Some(t) = truth_for(self.truth, r.t) else {
                continue;
            };
            let e = enu_difference((r.lat, r.lon, r.h), (t.lat, t.lon, t.h));
            self.sq += e.component_mul(&e);
            self.mx = self.mx.zip_map(&e.abs(), f64::max);
            if self.n.is_multiple_of(10) {
                self.trace.push((r.t, e));
            }
            self.n += 1;
        }
    }

    fn finish(self, seed: u64, pv_covariance: &[(f64, NavState, SMatrix<f64, 6, 6>)]) -> RunResult {
        let (truth, t_from) = (self.truth, self.t_from);
        let rms = if self.n == 0 {
            Vector3::repeat(f64::NAN)
        } else {
            (self.sq / self.n as f64).map(f64::sqrt)
        };
        let nees = pv_covariance
            .iter()
            .filter(|(t, _, _)| *t >= t_from)
            .filter_map(|(t, nav, p)| {
                // Interpolated first (an update may fall inside an IMU interval).
                let truth = crate::sensors::truth_at(truth, *t).or_else(|| truth_for(truth, *t))?;
                let ep = enu_difference((nav.lat, nav.lon, nav.h), (truth.lat, truth.lon, truth.h));
                let ev = nav.vel - truth.vel;
                let e = SVector::<f64, 6>::from_iterator(ep.iter().chain(ev.iter()).copied());
                let chol = nalgebra::Cholesky::new(*p as SMatrix<f64, 6, 6>)?;
                Some((*t, chol.l().solve_lower_triangular(&e)?.norm_squared()))
            })
            .collect();
        RunResult {
            seed,
            rms,
            max: self.mx,
            nees,
            error_trace: self.trace,
        }
    }
}

thread_local! {
    /// The corrupted IMU samples of the current run, one buffer per worker
    /// thread, reused from run to run.
    static IMU_BUFFER: std::cell::RefCell<Vec<ImuSample>> = const { std::cell::RefCell::new(Vec::new()) };
}

/// `f` with this thread's IMU buffer (a fresh one if it is in use: a nested
/// run on the same thread).
fn with_imu_buffer<R>(f: impl FnOnce(&mut Vec<ImuSample>) -> R) -> R {
    IMU_BUFFER.with(|cell| match cell.try_borrow_mut() {
        Ok(mut imu) => f(&mut imu),
        Err(_) => f(&mut Vec::new()),
    })
}

/// One run: realise, integrate, score. The same result as realising with
/// [`Scenario::realise`], integrating with [`kestrel_nav::integrator::run`]
/// and scoring with [`score_from`], without the copies: the truth is the
/// shared `clean.truth`, the IMU samples go into a per-thread buffer, and the
/// solution records are scored as the integrator produces them.
pub fn run_one(
    s: &Scenario,
    clean: &CleanData,
    prefilter: &PrefilterSpec,
    seed: u64,
) -> Result<RunResult, SimError> {
    with_imu_buffer(|imu| {
        let gnss = s.realise_into(clean, seed, imu)?;
        integrate_and_score(s, clean, prefilter, seed, imu, &gnss)
    })
}

/// Integrate one realisation with `prefilter` and score it.
fn integrate_and_score(
    s: &Scenario,
    clean: &CleanData,
    prefilter: &PrefilterSpec,
    seed: u64,
    imu: &[ImuSample],
    gnss: &[kestrel_nav::integrator::GnssFix],
) -> Result<RunResult, SimError> {
    let Some(truth0) = clean.truth.first() else {
        return Err(SimError::Scenario(
            "the scenario has no truth samples".into(),
        ));
    };
    let cfg = config_for(s, truth0, prefilter, seed);
    let mut sc = Scorer::new(&clean.truth, s.score_from_s);
    let sol = run_with(imu, gnss, &cfg, |r| sc.push(r))?;
    Ok(sc.finish(seed, &sol.pv_covariance))
}

/// `runs` seeded runs (seeds `base_seed..base_seed + runs`) in parallel on the
/// current rayon pool, optionally reporting progress.
pub fn monte_carlo(
    s: &Scenario,
    clean: &CleanData,
    prefilter: &PrefilterSpec,
    runs: usize,
    base_seed: u64,
    progress: Option<&(dyn Fn() + Sync)>,
) -> Result<MonteCarlo, SimError> {
    check_runs(runs)?;
    let results: Vec<RunResult> = (0..runs as u64)
        .into_par_iter()
        .map(|i| {
            let r = run_one(s, clean, prefilter, base_seed + i);
            if let Some(p) = progress {
                p();
            }
            r
        })
        .collect::<Result<_, _>>()?;
    aggregate(results)
}

/// One [`monte_carlo`] per prefilter on the same seeds, each seed realised
/// once: the realisation (sensor errors, vibration, GNSS) does not depend on
/// the prefilter, so run `i` of every study integrates the same samples. In
/// parallel over the seeds; progress is reported once per integration (as
/// `monte_carlo` would, `runs * prefilters.len()` times). The same studies,
/// to the last bit, as calling `monte_carlo` for each prefilter.
pub fn monte_carlo_shared(
    s: &Scenario,
    clean: &CleanData,
    prefilters: &[PrefilterSpec],
    runs: usize,
    base_seed: u64,
    progress: Option<&(dyn Fn() + Sync)>,
) -> Result<Vec<MonteCarlo>, SimError> {
    check_runs(runs)?;
    let per_seed: Vec<Vec<RunResult>> = (0..runs as u64)
        .into_par_iter()
        .map(|i| {
            let seed = base_seed + i;
            with_imu_buffer(|imu| {
                let gnss = s.realise_into(clean, seed, imu)?;
                prefilters
                    .iter()
                    .map(|p| {
                        let r = integrate_and_score(s, clean, p, seed, imu, &gnss);
                        if let Some(p) = progress {
                            p();
                        }
                        r
                    })
                    .collect::<Result<Vec<_>, _>>()
            })
        })
        .collect::<Result<_, _>>()?;
    let mut by_prefilter: Vec<Vec<RunResult>> = prefilters
        .iter()
        .map(|_| Vec::with_capacity(runs))
        .collect();
    for results in per_seed {
        for (study, r) in by_prefilter.iter_mut().zip(results) {
            study.push(r);
        }
    }
    by_prefilter.into_iter().map(aggregate).collect()
}

/// Most runs one study may ask for (checked before anything is allocated).
pub const MAX_RUNS: usize = 100_000;

/// Refuse a run count of 0 or above [`MAX_RUNS`].
pub fn check_runs(runs: usize) -> Result<(), SimError> {
    if runs == 0 || runs > MAX_RUNS {
        return Err(SimError::Scenario(format!(
            "{runs} runs: expected 1 to {MAX_RUNS}"
        )));
    }
    Ok(())
}

/// Aggregate per-run results.
pub fn aggregate(runs: Vec<RunResult>) -> Result<MonteCarlo, SimError> {
    if runs.is_empty() {
        return Err(SimError::Scenario(
            "a Monte Carlo study needs at least one run".into(),
        ));
    }
    let rms = axis_stats(&runs.iter().map(|r| r.rms).collect::<Vec<_>>());
    let max = axis_stats(&runs.iter().map(|r| r.max).collect::<Vec<_>>());
    // Average over runs at the epochs every run has (matched by time: with
    // `auto` start-up the runs' first updates differ).
    let find = |r: &RunResult, t: f64| {
        let i = r.nees.partition_point(|x| x.0 < t - 1e-9);
        r.nees
            .get(i)
            .filter(|x| (x.0 - t).abs() <= 1e-9)
            .map(|x| x.1)
    };
    let avg_nees = runs[0]
        .nees
        .iter()
        .filter_map(|&(t, _)| {
            let sum = runs.iter().map(|r| find(r, t)).sum::<Option<f64>>()?;
            Some((t, sum / runs.len() as f64))
        })
        .collect();
    Ok(MonteCarlo {
        nees_bounds: average_chi2_bounds(0.95, 6, runs.len()),
        runs,
        rms,
        max,
        avg_nees,
    })
}
