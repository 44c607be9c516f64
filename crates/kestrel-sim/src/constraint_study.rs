//! The motion constraints in simulation, as library functions the CLI's
//! `report` and `examples/constraints_study.rs` call: a Monte Carlo of each
//! constraint set (none, NHC, ZUPT, both) in the "3 s + 2 m" and outage
//! protocols, and the NHC where its assumption is wrong (a skid or a crab
//! inserted into the paper vehicle's drive), each against the run without
//! constraints on the same seed.
//!
//! Protocols (as for drive_0708): "3 s + 2 m" is one GNSS fix every 3 s with
//! 2 m of noise per axis (the paper vehicle's own GNSS; other scenarios are
//! degraded to it with [`GnssProtocol`]); the outage protocol removes the
//! fixes of 15 s windows every 45 s from 40 s after the first fix on. Scores
//! against the truth at every IMU epoch the solution has: horizontal RMS per
//! run; outage drift per run = RMS over its outages of each outage's
//! maximum horizontal error. Run `i` uses seed `base + i`; the seeds run in
//! parallel, results in seed order.

use std::fmt::Write as _;

use kestrel_nav::earth::enu_difference;
use kestrel_nav::integrator::{GnssFix, IntegratorConfig, Solution, run};
use kestrel_nav::mechanization::NavState;
use kestrel_nav::navigator::NavEvent;
use kestrel_nav::protocol::{decimate_with_noise, outage_drift, outage_windows, remove_windows};
use kestrel_signal::PrefilterSpec;
use nalgebra::Vector3;
use rayon::prelude::*;

use crate::SimError;
use crate::experiments::GnssProtocol;
use crate::monte_carlo::{check_runs, config_for, t975};
use crate::motion::Segment;
use crate::scenario::{CleanData, Scenario, SimData};

/// Which constraints a run applies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ConstraintSet {
    /// The non-holonomic constraint (with the slip monitor, the default).
    pub nhc: bool,
    /// The zero-velocity update.
    pub zupt: bool,
    /// The zero angular-rate update (at the ZUPT's standstill).
    pub zaru: bool,
}

impl ConstraintSet {
    /// None: the plain filter.
    pub const NONE: Self = Self {
        nhc: false,
        zupt: false,
        zaru: false,
    };
    /// NHC only.
    pub const NHC: Self = Self {
        nhc: true,
        zupt: false,
        zaru: false,
    };
    /// ZUPT only.
    pub const ZUPT: Self = Self {
        nhc: false,
        zupt: true,
        zaru: false,
    };
    /// NHC and ZUPT.
    pub const BOTH: Self = Self {
        nhc: true,
        zupt: true,
        zaru: false,
    };
    /// ZUPT and ZARU (a walker's stops).
    pub const ZUPT_ZARU: Self = Self {
        nhc: false,
        zupt: true,
        zaru: true,
    };
    /// All three (a car's set-up).
    pub const ALL: Self = Self {
        nhc: true,
        zupt: true,
        zaru: true,
    };

    /// The constraints joined by `+` (`nhc+zupt+zaru`), or `none`.
    pub fn label(&self) -> &'static str {
        match (self.nhc, self.zupt, self.zaru) {
            (false, false, false) => "none",
            (true, false, false) => "nhc",
            (false, true, false) => "zupt",
            (true, true, false) => "nhc+zupt",
            (false, false, true) => "zaru",
            (true, false, true) => "nhc+zaru",
            (false, true, true) => "zupt+zaru",
            (true, true, true) => "nhc+zupt+zaru",
        }
    }

    /// `cfg` with these constraints switched on (their defaults otherwise).
    pub fn apply(&self, cfg: &IntegratorConfig) -> IntegratorConfig {
        let mut c = cfg.clone();
        c.nhc.enabled = self.nhc;
        c.zupt.enabled = self.zupt;
        c.zaru.enabled = self.zaru;
        c
    }
}

/// One seed of one constraint set.
#[derive(Debug, Clone, PartialEq)]
pub struct ConstraintRun {
    /// Seed.
    pub seed: u64,
    /// "3 s + 2 m": horizontal RMS (m).
    pub rms_h: f64,
    /// Outage protocol: horizontal RMS (m).
    pub outage_rms_h: f64,
    /// Outage protocol: RMS over the outages of each one's maximum
    /// horizontal error (m).
    pub outage_drift: f64,
    /// "3 s + 2 m": NHC updates applied, rejected, skipped.
    pub nhc: (usize, usize, usize),
    /// "3 s + 2 m": ZUPTs applied, rejected.
    pub zupt: (usize, usize),
}

/// A mean over runs and the half-width of its 95 % confidence interval
/// (Student t).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeanCi {
    /// Mean.
    pub mean: f64,
    /// Half-width of the 95 % confidence interval of the mean.
    pub ci95: f64,
}

impl MeanCi {
    /// Of `v` (NaN for an empty slice, an infinite half-width for one value).
    pub fn of(v: &[f64]) -> Self {
        let n = v.len() as f64;
        let mean = v.iter().sum::<f64>() / n;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0);
        Self {
            mean,
            ci95: t975(v.len().saturating_sub(1)) * (var / n).sqrt(),
        }
    }
}

impl std::fmt::Display for MeanCi {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let p = f.precision().unwrap_or(2);
        write!(f, "{:.p$} ± {:.p$}", self.mean, self.ci95)
    }
}

/// One constraint set over all seeds.
#[derive(Debug, Clone, PartialEq)]
pub struct ConstraintRow {
    /// The set.
    pub set: ConstraintSet,
    /// Per seed, in seed order.
    pub runs: Vec<ConstraintRun>,
}

impl ConstraintRow {
    fn stat(&self, f: impl Fn(&ConstraintRun) -> f64) -> MeanCi {
        MeanCi::of(&self.runs.iter().map(f).collect::<Vec<_>>())
    }
    /// "3 s + 2 m" horizontal RMS over the runs.
    pub fn rms_h(&self) -> MeanCi {
        self.stat(|r| r.rms_h)
    }
    /// Outage-protocol horizontal RMS over the runs.
    pub fn outage_rms_h(&self) -> MeanCi {
        self.stat(|r| r.outage_rms_h)
    }
    /// Outage drift over the runs.
    pub fn outage_drift(&self) -> MeanCi {
        self.stat(|r| r.outage_drift)
    }
}

/// The GNSS of a realisation in the two protocols: "3 s + 2 m" (the
/// scenario's own, or degraded by `protocol`) and with the outages, and the
/// outage windows.
fn protocols(
    s: &Scenario,
    data: &SimData,
    protocol: Option<GnssProtocol>,
) -> (Vec<GnssFix>, Vec<GnssFix>, Vec<(f64, f64)>) {
    let gnss = match protocol {
        Some(p) => {
            let every = ((p.interval_s * s.gnss.rate_hz).round() as usize).max(1);
            decimate_with_noise(&data.gnss, every, p.sigma_m, data.seed)
        }
        None => data.gnss.clone(),
    };
    let (first, last) = (
        gnss.first().map_or(0.0, |f| f.t),
        gnss.last().map_or(0.0, |f| f.t),
    );
    let windows = outage_windows(first, last, 40.0, 15.0, 30.0);
    let outages = remove_windows(&gnss, &windows);
    (gnss, outages, windows)
}

/// ENU position error of every record against the truth.
fn errors(sol: &Solution, truth: &[NavState]) -> Vec<(f64, Vector3<f64>)> {
    let mut walk = crate::sensors::TruthWalk::new(truth);
    sol.records
        .iter()
        .filter_map(|r| {
            let t = walk.position_at(r.t)?;
            Some((r.t, enu_difference((r.lat, r.lon, r.h), t)))
        })
        .collect()
}

fn rms_h(e: &[(f64, Vector3<f64>)]) -> f64 {
    let n = e.len().max(1) as f64;
    (e.iter()
        .map(|(_, d)| d[0] * d[0] + d[1] * d[1])
        .sum::<f64>()
        / n)
        .sqrt()
}

fn drift(e: &[(f64, Vector3<f64>)], windows: &[(f64, f64)]) -> f64 {
    let d = outage_drift(e, windows);
    (d.iter().map(|x| x.0 * x.0).sum::<f64>() / d.len().max(1) as f64).sqrt()
}

/// Each constraint set of `sets` on `runs` seeds of scenario `s` (its own
/// filter set-up; GNSS degraded by `protocol`, if given), both protocols.
/// `progress` is called once per seed.
pub fn constraint_study(
    s: &Scenario,
    sets: &[ConstraintSet],
    protocol: Option<GnssProtocol>,
    runs: usize,
    base_seed: u64,
    progress: Option<&(dyn Fn() + Sync)>,
) -> Result<Vec<ConstraintRow>, SimError> {
    check_runs(runs)?;
    let clean = s.clean(None)?;
    let per_seed: Vec<Vec<ConstraintRun>> = (0..runs as u64)
        .into_par_iter()
        .map(|i| {
            let r = constraint_seed(s, &clean, sets, protocol, base_seed + i);
            if let Some(p) = progress {
                p();
            }
            r
        })
        .collect::<Result<_, _>>()?;
    Ok(sets
        .iter()
        .enumerate()
        .map(|(k, set)| ConstraintRow {
            set: *set,
            runs: per_seed.iter().map(|r| r[k].clone()).collect(),
        })
        .collect())
}

fn constraint_seed(
    s: &Scenario,
    clean: &CleanData,
    sets: &[ConstraintSet],
    protocol: Option<GnssProtocol>,
    seed: u64,
) -> Result<Vec<ConstraintRun>, SimError> {
    let data = s.realise(clean, seed)?;
    let (gnss, outages, windows) = protocols(s, &data, protocol);
    let cfg = config_for(s, &data.truth[0], &PrefilterSpec::None, seed);
    sets.iter()
        .map(|set| {
            let mut c = set.apply(&cfg);
            c.zupt.standstill = standstill_for(s);
            let a = run(&data.imu, &gnss, &c)?;
            let b = run(&data.imu, &outages, &c)?;
            let (ea, eb) = (errors(&a, &data.truth), errors(&b, &data.truth));
            Ok(ConstraintRun {
                seed,
                rms_h: rms_h(&ea),
                outage_rms_h: rms_h(&eb),
                outage_drift: drift(&eb, &windows),
                nhc: a.nhc_updates,
                zupt: a.zupt_updates,
            })
        })
        .collect()
}

/// The standstill detector for the ZUPT on scenario `s`, as its set-up
/// would give it: the default, with the accelerometer's spread at rest
/// raised to the scenario's vibration at rest (the lines and band-limited
/// noise not limited to motion), RMS per axis, where that is larger
/// (`paper-vehicle`'s idling engine: 0.30 m/s^2 against the default 0.1,
/// with which the detector never fires).
pub fn standstill_for(s: &Scenario) -> kestrel_nav::alignment::StandstillConfig {
    let hf = &s.high_frequency;
    let rest = (0..3)
        .map(|i| {
            let lines: f64 = hf
                .accel_lines
                .iter()
                .filter(|l| !l.while_moving)
                .map(|l| (l.amplitude * l.axes[i]).powi(2) / 2.0)
                .sum();
            let noise = if hf.noise_corner_hz > 0.0 && !hf.noise_while_moving {
                hf.accel_noise_rms.powi(2)
            } else {
                0.0
            };
            (lines + noise).sqrt()
        })
        .fold(0.0, f64::max);
    let d = kestrel_nav::alignment::StandstillConfig::default();
    kestrel_nav::alignment::StandstillConfig {
        accel_sigma: d.accel_sigma.max(rest),
        ..d
    }
}

/// The markdown table of a [`constraint_study`]: mean ± 95 % CI per set,
/// and the constraint updates of the "3 s + 2 m" runs (mean per run).
pub fn constraint_table_md(rows: &[ConstraintRow]) -> String {
    let mut md = String::new();
    let _ = writeln!(
        md,
        "| constraints | 3 s + 2 m: horizontal RMS (m) | outages: horizontal RMS (m) | outages: drift (m) | NHC applied / rejected per run | ZUPT applied / rejected per run |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|");
    for r in rows {
        let n = r.runs.len().max(1) as f64;
        let mean = |f: &dyn Fn(&ConstraintRun) -> usize| {
            r.runs.iter().map(|x| f(x) as f64).sum::<f64>() / n
        };
        let nhc = if r.set.nhc {
            format!("{:.0} / {:.0}", mean(&|x| x.nhc.0), mean(&|x| x.nhc.1))
        } else {
            "-".into()
        };
        let zupt = if r.set.zupt {
            format!("{:.0} / {:.0}", mean(&|x| x.zupt.0), mean(&|x| x.zupt.1))
        } else {
            "-".into()
        };
        let _ = writeln!(
            md,
            "| {} | {:.2} | {:.2} | {:.2} | {nhc} | {zupt} |",
            r.set.label(),
            r.rms_h(),
            r.outage_rms_h(),
            r.outage_drift()
        );
    }
    md
}

/// The paper vehicle with `slide` (a [`Segment::Skid`]) 20 s into its
/// minute of straight road after the first turn, i.e. from 129 s: the
/// scenario and the slide's start and end (s from the start of the truth).
pub fn paper_vehicle_with_slide(slide: Segment) -> Result<(Scenario, f64, f64), SimError> {
    let mut s = Scenario::built_in("paper-vehicle")?;
    let Segment::Skid { duration, .. } = slide else {
        return Err(SimError::Motion("a slide is a skid segment".into()));
    };
    let straight =
        matches!(s.motion.segments.get(4), Some(Segment::Hold { duration }) if *duration == 60.0);
    let fits = duration > 0.0 && duration < 40.0;
    if !(straight && fits) {
        return Err(SimError::Motion(format!(
            "a slide of {duration} s does not fit the paper vehicle's straight"
        )));
    }
    s.motion.segments.splice(
        4..5,
        [
            Segment::Hold { duration: 20.0 },
            slide,
            Segment::Hold {
                duration: 40.0 - duration,
            },
        ],
    );
    s.name = "paper-vehicle-slide".into();
    Ok((s, 129.0, 129.0 + duration))
}

/// The two slides of the study and the test: a skid (3 m/s sideways at
/// 15 m/s for 8 s, 2 s ramps: 11 deg of sideslip) and a crab (1.5 m/s for
/// 30 s, 5 s ramps).
pub fn study_slides() -> [(&'static str, Segment); 2] {
    [
        (
            "skid 3 m/s, 8 s",
            Segment::Skid {
                duration: 8.0,
                lateral_speed: 3.0,
                ramp_s: 2.0,
                rate_deg_s: 0.0,
            },
        ),
        (
            "crab 1.5 m/s, 30 s",
            Segment::Skid {
                duration: 30.0,
                lateral_speed: 1.5,
                ramp_s: 5.0,
                rate_deg_s: 0.0,
            },
        ),
    ]
}

/// One seed of a slide: the maximum horizontal error over the slide and the
/// 30 s after it with the NHC against without any constraint, in both
/// protocols (`[3 s + 2 m, outages]`), with the slip monitor and without.
#[derive(Debug, Clone, PartialEq)]
pub struct SlideRun {
    /// Seed.
    pub seed: u64,
    /// That maximum without a constraint (m).
    pub max_without: [f64; 2],
    /// With the NHC, over without.
    pub ratio: [f64; 2],
    /// With the NHC but no slip monitor (gate and watchdogs only), over
    /// without.
    pub ratio_no_monitor: [f64; 2],
    /// "3 s + 2 m" with the NHC: updates rejected.
    pub rejected: usize,
    /// "3 s + 2 m" with the NHC: time of the first `nhc:` warning (s from
    /// the start of the truth).
    pub named_at: Option<f64>,
}

/// A slide scenario from [`paper_vehicle_with_slide`] on `runs` seeds.
pub fn slide_study(
    s: &Scenario,
    (from, to): (f64, f64),
    runs: usize,
    base_seed: u64,
    progress: Option<&(dyn Fn() + Sync)>,
) -> Result<Vec<SlideRun>, SimError> {
    check_runs(runs)?;
    let clean = s.clean(None)?;
    (0..runs as u64)
        .into_par_iter()
        .map(|i| {
            let r = slide_seed(s, &clean, (from, to), base_seed + i);
            if let Some(p) = progress {
                p();
            }
            r
        })
        .collect()
}

fn slide_seed(
    s: &Scenario,
    clean: &CleanData,
    (from, to): (f64, f64),
    seed: u64,
) -> Result<SlideRun, SimError> {
    let data = s.realise(clean, seed)?;
    let t0 = data.truth[0].t;
    let (gnss, outages, _) = protocols(s, &data, None);
    let cfg = config_for(s, &data.truth[0], &PrefilterSpec::None, seed);
    let nhc = ConstraintSet::NHC.apply(&cfg);
    let mut bare = nhc.clone();
    bare.nhc.slip_monitor = false;
    let window = |sol: &Solution| {
        errors(sol, &data.truth)
            .iter()
            .filter(|(t, _)| *t >= t0 + from && *t <= t0 + to + 30.0)
            .map(|(_, d)| d[0].hypot(d[1]))
            .fold(0.0, f64::max)
    };
    let mut out = SlideRun {
        seed,
        max_without: [0.0; 2],
        ratio: [0.0; 2],
        ratio_no_monitor: [0.0; 2],
        rejected: 0,
        named_at: None,
    };
    for (k, g) in [&gnss, &outages].into_iter().enumerate() {
        let base = window(&run(&data.imu, g, &cfg)?);
        let with = run(&data.imu, g, &nhc)?;
        out.max_without[k] = base;
        out.ratio[k] = window(&with) / base;
        out.ratio_no_monitor[k] = window(&run(&data.imu, g, &bare)?) / base;
        if k == 0 {
            out.rejected = with.nhc_updates.1;
            out.named_at = with.events.iter().find_map(|e| match e {
                NavEvent::Warning { t, message } if message.starts_with("nhc: ") => Some(t - t0),
                _ => None,
            });
        }
    }
    Ok(out)
}

/// The markdown table of slide studies (`(label, runs)` each): the ratio of
/// the maximum horizontal error over the slide and the 30 s after it, NHC
/// against none, mean ± 95 % CI, worst, and runs above 1.2, with the slip
/// monitor and without, per protocol.
pub fn slide_table_md(slides: &[(&str, Vec<SlideRun>)]) -> String {
    let mut md = String::new();
    let _ = writeln!(
        md,
        "| slide | protocol | max error without (m) | NHC / none: mean | worst | runs > 1.2 | without the slip monitor: mean | worst | runs > 1.2 |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|---|---|");
    for (label, runs) in slides {
        for (k, protocol) in ["3 s + 2 m", "outages"].iter().enumerate() {
            let cols = |f: &dyn Fn(&SlideRun) -> f64| {
                let v: Vec<f64> = runs.iter().map(f).collect();
                (
                    MeanCi::of(&v),
                    v.iter().copied().fold(0.0, f64::max),
                    v.iter().filter(|x| **x > 1.2).count(),
                )
            };
            let (m, w, n) = cols(&|r| r.ratio[k]);
            let (mb, wb, nb) = cols(&|r| r.ratio_no_monitor[k]);
            let _ = writeln!(
                md,
                "| {label} | {protocol} | {:.2} | {m:.2} | {w:.2} | {n} / {} | {mb:.2} | {wb:.2} | {nb} / {} |",
                MeanCi::of(&runs.iter().map(|r| r.max_without[k]).collect::<Vec<_>>()),
                runs.len(),
                runs.len()
            );
        }
    }
    md
}

/// The pedestrian with three stops of 10 s (standing still, as at a
/// crossing) inserted into its walk: after the first 20 s straight, after
/// the second turn and before the last turn.
pub fn pedestrian_with_stops() -> Result<Scenario, SimError> {
    let mut s = Scenario::built_in("pedestrian")?;
    let stop = |speed: f64| {
        [
            Segment::ReachSpeed {
                speed: 0.0,
                accel: 0.8,
            },
            Segment::Hold { duration: 10.0 },
            Segment::ReachSpeed { speed, accel: 0.8 },
        ]
    };
    // After segment 17 (the hold before the last turn), 6 (the hold after
    // the second turn) and 2 (the first hold), with the speed walked there:
    // from the back so that the indices stay valid.
    for (at, speed) in [(17usize, 1.2), (6, 1.3), (2, 1.3)] {
        if !matches!(s.motion.segments.get(at), Some(Segment::Hold { .. })) {
            return Err(SimError::Motion(format!(
                "pedestrian segment {at} is not a hold"
            )));
        }
        let tail = s.motion.segments.split_off(at + 1);
        s.motion.segments.extend(stop(speed));
        s.motion.segments.extend(tail);
    }
    s.name = "pedestrian-stops".into();
    Ok(s)
}
