//! `kestrel demo`: the embedded defaults end to end.

use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use kestrel_nav::io::drive0708;
use kestrel_signal::PrefilterSpec;
use kestrel_sim::experiments::{
    Comparison, PAPER_TABLE1, PAPER_TABLE2, compare, recording_comparison,
};
use kestrel_sim::scenario::Scenario;
use serde_json::json;

use crate::CliError;
use crate::output::Staging;
use crate::plot::{
    BarSeries, KF_GINS_DRIVE0708_OUTAGE_H, KF_GINS_DRIVE0708_RMS, Marker, PaperRef, RefAt, RefSet,
    Series, axis_labels, bars, comparison_bars, horizontal_trace, panels, with_difference,
};

/// Arguments of `kestrel demo`.
#[derive(Debug, Args)]
pub struct DemoArgs {
    /// Output directory for plots and summary.json.
    #[arg(long, default_value = "kestrel-demo")]
    pub out: PathBuf,
    /// Monte Carlo runs per table.
    #[arg(long, default_value_t = 20)]
    pub runs: usize,
    /// The prefilter compared against none.
    #[arg(long, default_value = "butter:2:10")]
    pub prefilter: String,
    /// Base seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// No progress output.
    #[arg(long)]
    pub quiet: bool,
}

fn table(title: &str, c: &Comparison, paper: &[(f64, f64); 3], paper_cols: (&str, &str)) {
    println!("\n{title}");
    println!(
        "{:<5} {:>18} {:>18} {:>8} | {:>10} {:>12}",
        "axis",
        "none [m]",
        format!("{} [m]", c.prefilter),
        "change",
        paper_cols.0,
        paper_cols.1
    );
    let imp = c.improvement_pct();
    for (i, axis) in ["E", "N", "U"].iter().enumerate() {
        println!(
            "{:<5} {:>18} {:>18} {:>+7.1}% | {:>10.3} {:>12.3}",
            axis,
            format!(
                "{:.3} +- {:.3}",
                c.without.rms.mean[i], c.without.rms.ci95[i]
            ),
            format!("{:.3} +- {:.3}", c.with.rms.mean[i], c.with.rms.ci95[i]),
            imp[i],
            paper[i].0,
            paper[i].1
        );
    }
}

fn comparison_json(c: &Comparison, paper: &[(f64, f64); 3]) -> serde_json::Value {
    json!({
        "scenario": c.scenario, "prefilter": c.prefilter, "runs": c.without.runs.len(),
        "rms_none_m": c.without.rms.mean.as_slice(), "rms_none_ci95_m": c.without.rms.ci95.as_slice(),
        "rms_prefilter_m": c.with.rms.mean.as_slice(), "rms_prefilter_ci95_m": c.with.rms.ci95.as_slice(),
        "improvement_pct": c.improvement_pct().as_slice(),
        "paper": paper.iter().map(|p| [p.0, p.1]).collect::<Vec<_>>(),
        "mean_nees": (!c.without.avg_nees.is_empty()).then(|| c.without.mean_nees()),
    })
}

/// `kestrel demo`: the tables and the drive, then commit summary.json and
/// the plots as one set.
pub fn run(a: &DemoArgs) -> Result<(), CliError> {
    if a.runs < 2 || a.runs > kestrel_sim::monte_carlo::MAX_RUNS {
        return Err(CliError(format!(
            "invalid --runs {}: expected 2 to {} (confidence intervals need two runs)",
            a.runs,
            kestrel_sim::monte_carlo::MAX_RUNS
        )));
    }
    let spec = PrefilterSpec::parse(&a.prefilter)?;
    let mut st = Staging::begin(&a.out)?;
    let t0 = Instant::now();
    let pb = crate::output::progress((4 * a.runs + 1) as u64, "demo", a.quiet);
    let tick = || pb.inc(1);
    let uav = Scenario::built_in("paper-uav")?;
    let t1 = compare(&uav, &spec, a.runs, a.seed, Some(&tick))?;
    let veh = Scenario::built_in("paper-vehicle")?;
    let t2 = compare(&veh, &spec, a.runs, a.seed, Some(&tick))?;
    let (imu, reference) = crate::compare_cmd::load_drive()?;
    let specs = vec!["none".to_string(), spec.to_string()];
    let mut drive = recording_comparison(
        &imu,
        &reference,
        &drive0708::recommended_config(),
        &specs,
        a.seed,
    )?;
    // The car's motion constraints as well, as its set-up has them (the
    // NHC's mounting from a calibration pass, ZUPT and ZARU at stops): what
    // a land vehicle can do beyond plain loose coupling.
    let mut constrained = drive0708::recommended_config();
    constrained.nhc.enabled = true;
    constrained.zupt.enabled = true;
    constrained.zaru.enabled = true;
    for mut r in recording_comparison(&imu, &reference, &constrained, &specs[1..], a.seed)? {
        r.spec = format!("{}+nhc,zupt,zaru", r.spec);
        drive.push(r);
    }
    pb.inc(1);
    pb.finish_and_clear();

    table(
        &format!(
            "Table 1 analogue: paper-uav, 80 s, INS only, position RMS ({} runs, mean +- 95 % CI)",
            a.runs
        ),
        &t1,
        &PAPER_TABLE1,
        ("paper INS", "paper LP-INS"),
    );
    table(
        &format!(
            "Table 2 analogue: paper-vehicle, 10 min, GNSS every 3 s (2 m), position RMS ({} runs)",
            a.runs
        ),
        &t2,
        &PAPER_TABLE2,
        ("paper GPS/INS", "paper LP"),
    );
    println!(
        "\ndrive_0708 (real car, consumer MEMS): paper protocol RMS and outage drift, KF-GINS on the same protocols"
    );
    println!(
        "{:<24} {:>8} {:>8} {:>8} {:>14} {:>14}",
        "prefilter", "E [m]", "N [m]", "U [m]", "outage H [m]", "outage V [m]"
    );
    for r in &drive {
        println!(
            "{:<24} {:>8.3} {:>8.3} {:>8.3} {:>14.2} {:>14.2}",
            r.spec, r.paper_rms[0], r.paper_rms[1], r.paper_rms[2], r.outage_rms_h, r.outage_rms_v
        );
    }
    println!(
        "{:<24} {:>8.3} {:>8.3} {:>8.3} {:>14.2} {:>14}",
        "KF-GINS",
        KF_GINS_DRIVE0708_RMS[0],
        KF_GINS_DRIVE0708_RMS[1],
        KF_GINS_DRIVE0708_RMS[2],
        KF_GINS_DRIVE0708_OUTAGE_H,
        "-"
    );

    let summary = json!({
        "table1": comparison_json(&t1, &PAPER_TABLE1),
        "table2": comparison_json(&t2, &PAPER_TABLE2),
        "drive0708": drive.iter().map(|r| json!({"spec": r.spec, "paper_rms_m": r.paper_rms.as_slice(),
            "outage_rms_h_m": r.outage_rms_h, "outage_rms_v_m": r.outage_rms_v, "outage_h_m": r.outage_h})).collect::<Vec<_>>(),
        "seed": a.seed,
        "elapsed_s": t0.elapsed().as_secs_f64(),
    });
    st.add(
        "summary.json",
        serde_json::to_string_pretty(&summary).unwrap_or_default(),
    )?;
    let labels = axis_labels();
    for (name, c, paper) in [
        ("table1", &t1, PaperRef::table1()),
        ("table2", &t2, PaperRef::table2()),
    ] {
        let name = format!("{name}.svg");
        let svg = comparison_bars(&st.target(&name), c, Some(paper))?;
        st.add(&name, svg)?;
    }
    let svg = bars(
        &st.target("drive0708.svg"),
        &format!(
            "drive_0708, paper protocol: position RMS per axis (one run, seed {})",
            a.seed
        ),
        "RMS [m]",
        &labels,
        &drive
            .iter()
            .map(|r| BarSeries {
                name: r.spec.clone(),
                values: r.paper_rms.as_slice().to_vec(),
                ci95: None,
            })
            .collect::<Vec<_>>(),
        &[RefSet {
            name: "KF-GINS, same protocol".into(),
            marker: Marker::Peer,
            marks: (0..3)
                .map(|i| (RefAt::Group(i), KF_GINS_DRIVE0708_RMS[i]))
                .collect(),
        }],
    )?;
    st.add("drive0708.svg", svg)?;
    // Horizontal error against time of the first vehicle run, without and
    // with (and their difference where the two curves overlap).
    let svg = panels(
        &st.target("vehicle_error.svg"),
        &format!("paper-vehicle, seed {}: horizontal position error", a.seed),
        "time [s]",
        &with_difference(
            "horizontal error [m]",
            "difference [m]",
            Series {
                name: "none".into(),
                points: horizontal_trace(&t2.without, 10),
                color: 0,
                light: false,
            },
            Series {
                name: t2.prefilter.clone(),
                points: horizontal_trace(&t2.with, 10),
                color: 1,
                light: false,
            },
        ),
        false,
    )?;
    st.add("vehicle_error.svg", svg)?;
    st.commit()?;
    if !a.quiet {
        println!(
            "\nwrote {} (summary.json, table1.svg, table2.svg, drive0708.svg, vehicle_error.svg) in {:.1} s",
            a.out.display(),
            t0.elapsed().as_secs_f64()
        );
    }
    Ok(())
}
