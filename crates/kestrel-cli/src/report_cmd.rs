//! `kestrel report`: regenerates docs/results.md and its figures.

use std::fmt::Write as _;
use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use kestrel_nav::io::drive0708;
use kestrel_signal::PrefilterSpec;
use kestrel_sim::constraint_study::{
    ConstraintRow, ConstraintSet, SlideRun, constraint_study, constraint_table_md,
    paper_vehicle_with_slide, pedestrian_with_stops, slide_study, slide_table_md, study_slides,
};
use kestrel_sim::experiments::GnssProtocol;
use kestrel_sim::experiments::{
    Comparison, PAPER_TABLE1, PAPER_TABLE2, RecordingResult, StudyRow, best, compare,
    default_sweep, prefilter_study, recording_comparison,
};
use kestrel_sim::monte_carlo::monte_carlo;
use kestrel_sim::scenario::Scenario;

use crate::CliError;
use crate::output::Staging;
use crate::plot::{
    BarSeries, KF_GINS_DRIVE0708_OUTAGE_H, KF_GINS_DRIVE0708_RMS, Marker, PaperRef, RefAt, RefSet,
    Series, bars, comparison_bars, horizontal_trace, panels, with_difference,
};

/// Arguments of `kestrel report`.
#[derive(Debug, Args)]
pub struct ReportArgs {
    /// Output directory (results.md, figures/).
    #[arg(long, default_value = "docs")]
    pub out: PathBuf,
    /// Monte Carlo runs for the two tables.
    #[arg(long, default_value_t = 100)]
    pub runs: usize,
    /// Monte Carlo runs per spec in the prefilter study.
    #[arg(long, default_value_t = 20)]
    pub study_runs: usize,
    /// Monte Carlo runs per scenario and per slide in the constraints study.
    #[arg(long, default_value_t = 30)]
    pub constraint_runs: usize,
    /// No progress output.
    #[arg(long)]
    pub quiet: bool,
}

fn cell(mean: f64, ci: f64) -> String {
    format!("{mean:.3} ± {ci:.3}")
}

fn table_md(md: &mut String, c: &Comparison, paper: &[(f64, f64); 3], cols: (&str, &str)) {
    let imp = c.improvement_pct();
    let _ = writeln!(
        md,
        "| axis | none (m) | {} (m) | change | {} (m) | {} (m) |",
        c.prefilter, cols.0, cols.1
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|");
    for (i, axis) in ["E (X)", "N (Y)", "U (Z)"].iter().enumerate() {
        let _ = writeln!(
            md,
            "| {axis} | {} | {} | {:+.1} % | {:.3} | {:.3} |",
            cell(c.without.rms.mean[i], c.without.rms.ci95[i]),
            cell(c.with.rms.mean[i], c.with.rms.ci95[i]),
            imp[i],
            paper[i].0,
            paper[i].1
        );
    }
}

fn study_md(md: &mut String, rows: &[StudyRow]) {
    let _ = writeln!(
        md,
        "| prefilter | E RMS (m) | N RMS (m) | U RMS (m) | group delay at 1 Hz (ms) |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|");
    for r in rows {
        let _ = writeln!(
            md,
            "| `{}` | {} | {} | {} | {:.1} |",
            r.spec,
            cell(r.rms.mean[0], r.rms.ci95[0]),
            cell(r.rms.mean[1], r.rms.ci95[1]),
            cell(r.rms.mean[2], r.rms.ci95[2]),
            r.group_delay_ms
        );
    }
}

/// The constraints study: per scenario its constraint sets, and the slides.
struct ConstraintsStudy {
    scenarios: Vec<(String, Vec<ConstraintRow>)>,
    slides: Vec<(&'static str, Vec<SlideRun>, (f64, f64))>,
}

const CONSTRAINTS_FIGURE: &str = "figures/constraints_outage_drift.svg";

/// `paper-vehicle` with none / NHC / ZUPT / both, `pedestrian` and
/// `pedestrian-stops` (3 s + 2 m from their RTK) with none / ZUPT, and the
/// two slides; `tick` once per seed of each (5 x `runs`).
fn constraints_study(runs: usize, tick: &(dyn Fn() + Sync)) -> Result<ConstraintsStudy, CliError> {
    let proto = GnssProtocol {
        interval_s: 3.0,
        sigma_m: 2.0,
    };
    let all = [
        ConstraintSet::NONE,
        ConstraintSet::NHC,
        ConstraintSet::ZUPT,
        ConstraintSet::BOTH,
        ConstraintSet::ALL,
    ];
    // The plain pedestrian never stands after its start-up: the ZARU, like
    // the ZUPT, has nothing to do there.
    let walk = [ConstraintSet::NONE, ConstraintSet::ZUPT];
    let stops = [
        ConstraintSet::NONE,
        ConstraintSet::ZUPT,
        ConstraintSet::ZUPT_ZARU,
    ];
    let mut scenarios = Vec::new();
    for (s, sets, p) in [
        (Scenario::built_in("paper-vehicle")?, &all[..], None),
        (Scenario::built_in("pedestrian")?, &walk[..], Some(proto)),
        (pedestrian_with_stops()?, &stops[..], Some(proto)),
    ] {
        let rows = constraint_study(&s, sets, p, runs, 1, Some(tick))?;
        scenarios.push((s.name.clone(), rows));
    }
    let mut slides = Vec::new();
    for (label, seg) in study_slides() {
        let (s, from, to) = paper_vehicle_with_slide(seg)?;
        slides.push((
            label,
            slide_study(&s, (from, to), runs, 1, Some(tick))?,
            (from, to),
        ));
    }
    Ok(ConstraintsStudy { scenarios, slides })
}

/// Outage drift per constraint set and scenario, with CI whiskers.
fn constraints_plot(path: &std::path::Path, c: &ConstraintsStudy) -> Result<String, CliError> {
    let labels: Vec<String> = c.scenarios.iter().map(|(n, _)| n.clone()).collect();
    let series: Vec<BarSeries> = [
        ConstraintSet::NONE,
        ConstraintSet::NHC,
        ConstraintSet::ZUPT,
        ConstraintSet::BOTH,
        ConstraintSet::ZUPT_ZARU,
        ConstraintSet::ALL,
    ]
    .iter()
    .map(|set| {
        let stat = |rows: &Vec<ConstraintRow>| {
            rows.iter()
                .find(|r| r.set == *set)
                .map_or((f64::NAN, f64::NAN), |r| {
                    let d = r.outage_drift();
                    (d.mean, d.ci95)
                })
        };
        BarSeries {
            name: set.label().into(),
            values: c.scenarios.iter().map(|(_, r)| stat(r).0).collect(),
            ci95: Some(c.scenarios.iter().map(|(_, r)| stat(r).1).collect()),
        }
    })
    .collect();
    bars(
        path,
        "outage drift per constraint set (15 s outages every 45 s, 3 s + 2 m GNSS)",
        "drift: RMS over outages of the max horizontal error [m]",
        &labels,
        &series,
        &[],
    )
}

fn constraints_md(md: &mut String, c: &ConstraintsStudy, runs: usize) {
    let _ = writeln!(md, "## Constraints\n");
    let _ = writeln!(
        md,
        "The non-holonomic constraint (NHC: no lateral or vertical velocity in the vehicle frame, 0.1 m/s, 10 Hz, off below 0.2 m/s, above 29 deg/s and while the slip monitor sees a slide), the zero-velocity update (ZUPT: at the standstill detector's stops, 0.02 m/s, 10 Hz) and the zero angular-rate update (ZARU: the gyro biases at the same stops, from each 0.1 s block's mean rate with the block's own scatter as its sigma, used once a detector window of rest has followed the block) in simulation, {runs} runs each, seeds 1-{runs}, the same seeds for every configuration (`kestrel_sim::constraint_study`; the tables alone: `cargo run --release --example constraints_study`). Protocols as for drive_0708: GNSS every 3 s with 2 m noise per axis (`paper-vehicle`'s own; the pedestrians' 4 Hz RTK degraded to it), and on that the outage protocol (15 s without GNSS, then 30 s with it, from 40 s on). Horizontal RMS over every epoch the solution has; drift = RMS over a run's outages of each outage's maximum horizontal error. Mean over runs ± the half-width of the 95 % confidence interval of the mean. The ZUPT's standstill detector gets each scenario's vibration at rest as its accelerometer spread (`paper-vehicle`'s idling engine: 0.30 m/s^2; with the default 0.1 it never fires). No NHC on the pedestrians: the device is hand-held, its body axes are not the direction of walking.\n"
    );
    for (name, rows) in &c.scenarios {
        let _ = writeln!(md, "### `{name}`\n");
        let _ = writeln!(md, "{}", constraint_table_md(rows));
    }
    let _ = writeln!(
        md,
        "`pedestrian` never stops after its first 10 s (standing during the start-up, before the heading is known, where the ZUPT is not applied); `pedestrian-stops` is the same walk with three 10 s stops. `paper-vehicle` brakes and pulls away at constant specific force on a perfect road, which passes the IMU standstill test (a limit of any IMU-only test, see `kestrel_nav::alignment`); the ZUPT therefore also asks that the window's mean specific force, at the INS attitude, show no horizontal acceleration beyond 4 sigmas of the filter's tilt and bias uncertainty (`kestrel_nav::constraints::at_rest_by_attitude`). Without that test the ZUPT held the velocity at zero while the car drove off, and cost accuracy (3.51 ± 0.22 m against 2.51 m without, 3 s + 2 m; `tests/constraints.rs`).\n"
    );
    let _ = writeln!(
        md,
        "![outage drift per constraint set]({CONSTRAINTS_FIGURE})\n"
    );
    let _ = writeln!(md, "### The NHC where it does not hold\n");
    let _ = writeln!(
        md,
        "`paper-vehicle` with a slide from 129 s, 20 s into its minute of straight road at 15 m/s (a `skid` motion segment: lateral velocity in the body frame, raised-cosine ramps): the maximum horizontal error over the slide and the 30 s after it with the NHC, over that of the run without constraints on the same seed; with the slip monitor (`kestrel_nav::constraints::SlipMonitor`, the default) and without it (gate and watchdogs only). Inside an outage both runs are unaided INS for most of the window (the constraint is off during the slide), so there the ratio scatters with the two filters' states.\n"
    );
    let table: Vec<(&str, Vec<SlideRun>)> =
        c.slides.iter().map(|(l, r, _)| (*l, r.clone())).collect();
    let _ = writeln!(md, "{}", slide_table_md(&table));
    for (label, r, (from, to)) in &c.slides {
        let named = r
            .iter()
            .filter(|x| x.named_at.is_some_and(|t| t >= *from && t <= *to))
            .count();
        let rejected = r.iter().map(|x| x.rejected).sum::<usize>() as f64 / r.len().max(1) as f64;
        let _ = writeln!(
            md,
            "- {label} ({from:.0}-{to:.0} s): named (an `nhc:` warning) within the slide in {named} of {} runs; {rejected:.0} constraint updates rejected per run (3 s + 2 m).",
            r.len()
        );
    }
    let _ = writeln!(md);
}

/// A drive row's figures as table cells: paper-protocol E / N / U RMS,
/// outage drift horizontal and vertical.
fn drive_cells(r: &RecordingResult) -> String {
    format!(
        "{:.3} | {:.3} | {:.3} | {:.2} | {:.2}",
        r.paper_rms[0], r.paper_rms[1], r.paper_rms[2], r.outage_rms_h, r.outage_rms_v
    )
}

fn without_constant_errors(mut s: Scenario) -> Scenario {
    s.name = format!("{}-calibrated", s.name);
    s.imu.accel.bias_mg = 0.0;
    s.imu.accel.scale_ppm = 0.0;
    s.imu.accel.gm_sigma_mg = 0.0;
    s.imu.gyro.bias_deg_h = 0.0;
    s.imu.gyro.scale_ppm = 0.0;
    s.imu.gyro.gm_sigma_deg_h = 0.0;
    s
}

/// `kestrel report`: run the studies, then commit results.md and
/// figures/*.svg as one set.
pub fn run(a: &ReportArgs) -> Result<(), CliError> {
    let max = kestrel_sim::monte_carlo::MAX_RUNS;
    if [a.runs, a.study_runs, a.constraint_runs]
        .iter()
        .any(|r| *r < 2 || *r > max)
    {
        return Err(CliError(format!(
            "invalid --runs/--study-runs/--constraint-runs: expected 2 to {max}"
        )));
    }
    let t_all = Instant::now();
    let figs = a.out.join("figures");
    let mut st = Staging::begin(&a.out)?;
    let sweep = default_sweep();
    let total =
        4 * a.runs + 2 * a.runs + 2 * sweep.len() * a.study_runs + 5 * a.constraint_runs + 1;
    let pb = crate::output::progress(total as u64, "report", a.quiet);
    let tick = || pb.inc(1);
    let spec = PrefilterSpec::parse("butter:2:10")?;
    let uav = Scenario::built_in("paper-uav")?;
    let veh = Scenario::built_in("paper-vehicle")?;
    // Wall time per part, for the header (what a shorter report would cut).
    let mut parts: Vec<(&str, f64)> = Vec::new();
    let mut lap = Instant::now();
    let mut part = |name: &'static str, parts: &mut Vec<(&str, f64)>| {
        parts.push((name, lap.elapsed().as_secs_f64()));
        lap = Instant::now();
    };
    let t = Instant::now();
    let t1 = compare(&uav, &spec, a.runs, 1, Some(&tick))?;
    let t1c = compare(
        &without_constant_errors(uav.clone()),
        &spec,
        a.runs,
        1,
        Some(&tick),
    )?;
    let t1_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let clean = veh.clean(None)?;
    let mc_none = monte_carlo(&veh, &clean, &PrefilterSpec::None, a.runs, 1, Some(&tick))?;
    let mc_time = t.elapsed().as_secs_f64();
    let mc_with = monte_carlo(&veh, &clean, &spec, a.runs, 1, Some(&tick))?;
    part("paper-uav and paper-vehicle tables", &mut parts);
    let t2 = Comparison {
        scenario: veh.name.clone(),
        prefilter: spec.to_string(),
        without: mc_none,
        with: mc_with,
    };
    let study_uav = prefilter_study(
        &without_constant_errors(uav.clone()),
        &sweep,
        a.study_runs,
        1,
        Some(&tick),
    )?;
    let study_veh = prefilter_study(&veh, &sweep, a.study_runs, 1, Some(&tick))?;
    part("prefilter studies", &mut parts);
    let (imu, reference) = crate::compare_cmd::load_drive()?;
    let drive_all = recording_comparison(
        &imu,
        &reference,
        &drive0708::recommended_config(),
        &sweep,
        1,
    )?;
    let best_drive_spec = drive_all
        .iter()
        .min_by(|x, y| x.outage_rms_h.total_cmp(&y.outage_rms_h))
        .map(|r| r.spec.clone())
        .unwrap_or_else(|| "none".into());
    let smooth_cfg = kestrel_nav::integrator::IntegratorConfig {
        smooth: true,
        ..drive0708::recommended_config()
    };
    let drive_smoothed = recording_comparison(
        &imu,
        &reference,
        &smooth_cfg,
        &["none".to_string(), best_drive_spec],
        1,
    )?;
    // The car's constraints on the drive: none and butter:2:10, each
    // without, with the NHC (mounting from a calibration pass per
    // protocol) and with the NHC and ZUPT.
    let pair = ["none".to_string(), "butter:2:10".to_string()];
    let mut drive_constrained: Vec<(&str, RecordingResult)> = drive_all
        .iter()
        .filter(|r| pair.contains(&r.spec))
        .map(|r| ("-", r.clone()))
        .collect();
    for (label, zupt, zaru) in [
        ("nhc", false, false),
        ("nhc, zupt", true, false),
        ("nhc, zupt, zaru (the set-up's)", true, true),
    ] {
        let mut base = drive0708::recommended_config();
        base.nhc.enabled = true;
        base.zupt.enabled = zupt;
        base.zaru.enabled = zaru;
        for r in recording_comparison(&imu, &reference, &base, &pair, 1)? {
            drive_constrained.push((label, r));
        }
    }
    pb.inc(1);
    part("drive_0708", &mut parts);
    let constraints = constraints_study(a.constraint_runs, &tick)?;
    part("constraints study", &mut parts);
    pb.finish_and_clear();
    let best_uav = best(&study_uav)
        .map(|r| r.spec.clone())
        .unwrap_or_else(|| "none".into());
    let best_veh = best(&study_veh)
        .map(|r| r.spec.clone())
        .unwrap_or_else(|| "none".into());
    let best_drive = drive_all
        .iter()
        .min_by(|x, y| x.outage_rms_h.total_cmp(&y.outage_rms_h))
        .map(|r| r.spec.clone())
        .unwrap_or_else(|| "none".into());

    // Figures.
    for (name, c, paper) in [
        ("table1", &t1, PaperRef::table1()),
        ("table1_calibrated", &t1c, PaperRef::table1()),
        ("table2", &t2, PaperRef::table2()),
    ] {
        let name = format!("figures/{name}.svg");
        let svg = comparison_bars(&st.target(&name), c, Some(paper))?;
        st.add(&name, svg)?;
    }
    let svg = panels(
        &st.target("figures/vehicle_error.svg"),
        "paper-vehicle, seed 1: horizontal position error against time",
        "time [s]",
        &with_difference(
            "horizontal error [m]",
            "difference [m]",
            Series {
                name: "none".into(),
                points: horizontal_trace(&t2.without, 5),
                color: 0,
                light: false,
            },
            Series {
                name: "butter:2:10".into(),
                points: horizontal_trace(&t2.with, 5),
                color: 1,
                light: false,
            },
        ),
        false,
    )?;
    st.add("figures/vehicle_error.svg", svg)?;
    let svg = panels(
        &st.target("figures/vehicle_nees.svg"),
        &format!(
            "paper-vehicle: average NEES over {} runs (position + velocity, 6 dof)",
            a.runs
        ),
        "time [s]",
        &[(
            "average NEES",
            vec![
                Series {
                    name: "average NEES".into(),
                    points: t2.without.avg_nees.clone(),
                    color: 0,
                    light: false,
                },
                Series {
                    name: "95 % bounds".into(),
                    points: t2
                        .without
                        .avg_nees
                        .iter()
                        .map(|(t, _)| (*t, t2.without.nees_bounds.0))
                        .collect(),
                    color: 1,
                    light: true,
                },
                Series {
                    name: "".into(),
                    points: t2
                        .without
                        .avg_nees
                        .iter()
                        .map(|(t, _)| (*t, t2.without.nees_bounds.1))
                        .collect(),
                    color: 1,
                    light: true,
                },
            ],
        )],
        false,
    )?;
    st.add("figures/vehicle_nees.svg", svg)?;
    // RMS against cutoff for Butterworth orders, both scenarios.
    let cutoff_series = |rows: &[StudyRow], family: &str, color: usize| -> Series {
        let pts = rows
            .iter()
            .filter(|r| r.spec.starts_with(family))
            .filter_map(|r| {
                let p = PrefilterSpec::parse(&r.spec).ok()?;
                Some((
                    p.cutoff_hz()?,
                    (r.rms.mean[0].powi(2) + r.rms.mean[1].powi(2)).sqrt(),
                ))
            })
            .collect();
        Series {
            name: family.trim_end_matches(':').to_string(),
            points: pts,
            color,
            light: false,
        }
    };
    let base_h = |rows: &[StudyRow]| {
        rows.first().map_or(0.0, |r| {
            (r.rms.mean[0].powi(2) + r.rms.mean[1].powi(2)).sqrt()
        })
    };
    let flat = |rows: &[StudyRow]| Series {
        name: "none".into(),
        points: vec![(5.0, base_h(rows)), (20.0, base_h(rows))],
        color: 5,
        light: true,
    };
    let svg = panels(
        &st.target("figures/rms_vs_cutoff.svg"),
        "horizontal RMS against cutoff frequency",
        "cutoff [Hz]",
        &[
            (
                "uav (calibrated) H RMS [m]",
                vec![
                    cutoff_series(&study_uav, "butter:2:", 0),
                    cutoff_series(&study_uav, "butter:4:", 1),
                    cutoff_series(&study_uav, "bessel:4:", 2),
                    flat(&study_uav),
                ],
            ),
            (
                "vehicle H RMS [m]",
                vec![
                    cutoff_series(&study_veh, "butter:2:", 0),
                    cutoff_series(&study_veh, "butter:4:", 1),
                    cutoff_series(&study_veh, "bessel:4:", 2),
                    flat(&study_veh),
                ],
            ),
        ],
        false,
    )?;
    st.add("figures/rms_vs_cutoff.svg", svg)?;
    let svg = bars(
        &st.target("figures/drive0708_outage.svg"),
        "drive_0708, outage protocol: RMS of the per-outage maximum drift (one run)",
        "drift [m]",
        &drive_all.iter().map(|r| r.spec.clone()).collect::<Vec<_>>(),
        &[
            BarSeries {
                name: "horizontal".into(),
                values: drive_all.iter().map(|r| r.outage_rms_h).collect(),
                ci95: None,
            },
            BarSeries {
                name: "vertical".into(),
                values: drive_all.iter().map(|r| r.outage_rms_v).collect(),
                ci95: None,
            },
        ],
        &[RefSet {
            name: "KF-GINS horizontal, same protocol".into(),
            marker: Marker::Peer,
            marks: vec![(RefAt::All, KF_GINS_DRIVE0708_OUTAGE_H)],
        }],
    )?;
    st.add("figures/drive0708_outage.svg", svg)?;
    let svg = constraints_plot(&st.target(CONSTRAINTS_FIGURE), &constraints)?;
    st.add(CONSTRAINTS_FIGURE, svg)?;

    // The document.
    part("figures", &mut parts);
    let mut md = String::new();
    let _ = writeln!(md, "# Results\n");
    let by_part = parts
        .iter()
        .map(|(n, s)| format!("{n} {s:.0} s"))
        .collect::<Vec<_>>()
        .join(", ");
    let _ = writeln!(
        md,
        "Generated by `cargo run --release -p kestrel-cli -- report --out docs` (this file and `docs/figures/`); seeds 1..{} for the tables, 1..{} per spec in the study. Machine: the project's 2-core build machine. Total wall time {:.0} s ({by_part}).\n",
        a.runs,
        a.study_runs,
        t_all.elapsed().as_secs_f64()
    );
    let _ = writeln!(
        md,
        "Numbers are per-axis position RMS over the whole run, mean over runs ± the half-width of the 95 % confidence interval of the mean (Student t). Axes: E, N, U of the local frame, which the paper calls X, Y, Z.\n"
    );
    let _ = writeln!(md, "## Table 1 analogue: `paper-uav`, INS only\n");
    let _ = writeln!(
        md,
        "80 s flight at 100 Hz with the paper's sensor specification and explicit rotor vibration and band-limited noise ({} runs, {:.1} s for both columns).\n",
        a.runs, t1_s
    );
    table_md(&mut md, &t1, &PAPER_TABLE1, ("paper INS", "paper LP-INS"));
    let _ = writeln!(md, "\n![table 1](figures/table1.svg)\n");
    let _ = writeln!(
        md,
        "An uncompensated 8 mg accelerometer bias alone moves an INS by `0.5 b t^2` = 250 m in 80 s, and a 100 deg/h gyro drift tilts it enough to add tens of metres more: the tens to hundreds of metres here are what the paper's specification implies for free inertial navigation. The paper's 2-6 m cannot come from that specification without its turn-on errors removed, and no prefilter touches these errors: they sit at DC, where a unit-gain low-pass passes everything. To isolate what a prefilter can do, the same flight with the constant and slowly varying errors calibrated out (white noise and high-frequency content only):\n"
    );
    table_md(&mut md, &t1c, &PAPER_TABLE1, ("paper INS", "paper LP-INS"));
    let _ = writeln!(
        md,
        "\n![table 1, calibrated](figures/table1_calibrated.svg)\n"
    );
    let _ = writeln!(md, "## Table 2 analogue: `paper-vehicle`, GPS/INS\n");
    let _ = writeln!(
        md,
        "10-minute drive, vehicle-grade specification, engine vibration, GNSS every 3 s with 2 m per axis. {} runs; one Monte Carlo of {} runs took {:.1} s on 2 cores.\n",
        a.runs, a.runs, mc_time
    );
    table_md(
        &mut md,
        &t2,
        &PAPER_TABLE2,
        ("paper GPS/INS", "paper GPS/LP-INS"),
    );
    let _ = writeln!(
        md,
        "\nFilter consistency over the {} runs: time-averaged NEES of position and velocity {:.2} (expected 6; 95 % bounds of the {}-run average [{:.2}, {:.2}]), {:.0} % of the GNSS epochs individually inside the bounds.\n",
        a.runs,
        t2.without.mean_nees(),
        a.runs,
        t2.without.nees_bounds.0,
        t2.without.nees_bounds.1,
        100.0 * t2.without.nees_inside_fraction()
    );
    let _ = writeln!(
        md,
        "![table 2](figures/table2.svg)\n\n![error against time](figures/vehicle_error.svg)\n\n![NEES](figures/vehicle_nees.svg)\n"
    );
    let _ = writeln!(md, "## Prefilter study\n");
    let _ = writeln!(
        md,
        "Every design scored on the same seeds ({} runs each), with its group delay at 1 Hz (in the motion band) next to the accuracy.\n",
        a.study_runs
    );
    let _ = writeln!(
        md,
        "### `paper-uav`, INS only, constant errors calibrated out (best: `{best_uav}`)\n"
    );
    study_md(&mut md, &study_uav);
    let _ = writeln!(md, "\n### `paper-vehicle`, GPS/INS (best: `{best_veh}`)\n");
    study_md(&mut md, &study_veh);
    let _ = writeln!(md, "\n![RMS against cutoff](figures/rms_vs_cutoff.svg)\n");
    let _ = writeln!(md, "## drive_0708, the real drive\n");
    let _ = writeln!(
        md,
        "Paper protocol: GNSS every 3 s (every 12th RTK epoch) with 2 m seeded noise per axis, scored against the untouched RTK-fixed positions. Outage protocol: 15 s without GNSS then 30 s with it, from 40 s on; drift = maximum error during each outage, RMS over the outages. Static alignment on the first 30 s, heading from the GNSS course.\n"
    );
    let _ = writeln!(
        md,
        "| prefilter | E (m) | N (m) | U (m) | outage H (m) | outage V (m) |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|");
    for r in &drive_all {
        let _ = writeln!(md, "| `{}` | {} |", r.spec, drive_cells(r));
    }
    let _ = writeln!(
        md,
        "\nBest outage drift: `{best_drive}`.\n\n![drive outage](figures/drive0708_outage.svg)\n"
    );
    let _ = writeln!(md, "### Forward filter and RTS smoother\n");
    let _ = writeln!(
        md,
        "The same protocols post-processed with the Rauch-Tung-Striebel smoother (nodes at every GNSS epoch and every 0.1 s, closed-loop resets accounted for):\n"
    );
    let _ = writeln!(
        md,
        "| prefilter | paper E/N/U forward (m) | paper E/N/U smoothed (m) | outage H forward (m) | outage H smoothed (m) |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|");
    for r in &drive_smoothed {
        let sp = r.smoothed_paper_rms.unwrap_or_default();
        let _ = writeln!(
            md,
            "| `{}` | {:.3} / {:.3} / {:.3} | {:.3} / {:.3} / {:.3} | {:.2} | {:.2} |",
            r.spec,
            r.paper_rms[0],
            r.paper_rms[1],
            r.paper_rms[2],
            sp[0],
            sp[1],
            sp[2],
            r.outage_rms_h,
            r.smoothed_outage_rms_h.unwrap_or(f64::NAN)
        );
    }
    let _ = writeln!(md);
    let _ = writeln!(md, "### With the car's constraints\n");
    let _ = writeln!(
        md,
        "The same protocols, forward filter only, with the non-holonomic constraint (its mounting from a calibration pass on each protocol's GNSS, as `kestrel run` does) and the zero-velocity and zero angular-rate updates at stops (see the Constraints section below; all three are in the drive's set-up file, `kestrel run` applies them), against KF-GINS on the same degraded GNSS. The heading comes from the GNSS course at 1 m/s (the set-up), so the constraint holds through the first outage.\n"
    );
    let _ = writeln!(
        md,
        "| constraints | prefilter | E (m) | N (m) | U (m) | outage H (m) | outage V (m) |"
    );
    let _ = writeln!(md, "|---|---|---|---|---|---|---|");
    for (label, r) in &drive_constrained {
        let _ = writeln!(md, "| {label} | `{}` | {} |", r.spec, drive_cells(r));
    }
    let _ = writeln!(
        md,
        "| KF-GINS | - | {:.2} | {:.2} | {:.2} | {:.2} | - |\n",
        KF_GINS_DRIVE0708_RMS[0],
        KF_GINS_DRIVE0708_RMS[1],
        KF_GINS_DRIVE0708_RMS[2],
        KF_GINS_DRIVE0708_OUTAGE_H
    );
    constraints_md(&mut md, &constraints, a.constraint_runs);
    let _ = writeln!(md, "## Discussion\n");
    let _ = writeln!(
        md,
        "- The paper reports 21-25 % better GPS/INS position with a low-pass prefilter. With the paper's own sensor specification simulated faithfully, including explicit vibration, the GPS/INS error is set by the 2 m GNSS noise and the filter's averaging, and the prefilter changes it by well under the confidence interval: a unit-gain low-pass leaves the white-noise density at DC, where integration builds the random walk (the paper's defect 9)."
    );
    let _ = writeln!(
        md,
        "- Where the prefilter does help is genuinely high-frequency content that the mechanization would otherwise integrate: on the real drive, the 31 Hz idle vibration of the consumer MEMS unit. There a 10 Hz low-pass shortens the free-inertial drift during outages; its group delay (a few samples) costs little at car dynamics, while aggressive cutoffs and long moving averages add lag that hurts under manoeuvres (see the study tables)."
    );
    let _ = writeln!(
        md,
        "- Free-inertial errors over tens of seconds are dominated by turn-on biases; no prefilter can reduce them. The paper's Table 1 is only reproducible in magnitude once those are calibrated out."
    );
    st.add("results.md", md)?;
    st.commit()?;
    if !a.quiet {
        println!(
            "wrote {} and {} in {:.0} s",
            a.out.join("results.md").display(),
            figs.display(),
            t_all.elapsed().as_secs_f64()
        );
    }
    Ok(())
}
