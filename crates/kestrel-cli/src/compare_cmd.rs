//! `kestrel compare`: prefilter designs side by side on the same seeds.

use std::path::{Path, PathBuf};

use clap::Args;
use kestrel_nav::integrator::GnssFix;
use kestrel_nav::io::{drive0708, rtklib};
use kestrel_signal::{PrefilterSpec, SignalFilter};
use kestrel_sim::experiments::recording_comparison;
use kestrel_sim::monte_carlo::monte_carlo;
use serde_json::json;

use crate::CliError;
use crate::output::Staging;
use crate::plot::{BarSeries, KF_GINS_DRIVE0708_RMS, Marker, RefAt, RefSet, bars};
use crate::run_cmd::Format;

/// Arguments of `kestrel compare`.
#[derive(Debug, Args)]
pub struct CompareArgs {
    /// Built-in scenario or scenario JSON file (Monte Carlo).
    #[arg(long, conflicts_with_all = ["data", "imu"])]
    pub scenario: Option<String>,
    /// A bundled recording: drive0708.
    #[arg(long, conflicts_with = "imu")]
    pub data: Option<String>,
    /// A recording's IMU file (with --gnss as the reference).
    #[arg(long, requires = "gnss")]
    pub imu: Option<PathBuf>,
    /// The recording's accurate GNSS solution (reference).
    #[arg(long)]
    pub gnss: Option<PathBuf>,
    /// Format of --imu.
    #[arg(long, value_enum, default_value_t = Format::Drive0708)]
    pub format: Format,
    /// Prefilter specs to compare (none is always included as the baseline).
    #[arg(long, required = true)]
    pub prefilter: Vec<String>,
    /// Monte Carlo runs per spec (scenarios).
    #[arg(long, default_value_t = 10)]
    pub runs: usize,
    /// Base seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Directory for the plot (compare.svg) and compare.json.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// No progress output.
    #[arg(long)]
    pub quiet: bool,
}

/// The bundled drive_0708 directory: `./data/drive_0708`, else the one in the
/// source tree this binary was built from.
pub fn drive_dir() -> Result<PathBuf, CliError> {
    let here = PathBuf::from("data/drive_0708");
    if here.join("imu_1934.csv").exists() {
        return Ok(here);
    }
    let built = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../data/drive_0708");
    if built.join("imu_1934.csv").exists() {
        return Ok(built);
    }
    Err(CliError(
        "cannot find data/drive_0708 (run from the repository root)".into(),
    ))
}

/// drive_0708's IMU samples and RTK-fixed reference.
pub fn load_drive() -> Result<(Vec<kestrel_nav::imu::ImuSample>, Vec<GnssFix>), CliError> {
    let (imu, fixed) = drive0708::read_recording(&drive_dir()?)?;
    Ok((imu.samples, fixed))
}

fn specs_with_baseline(list: &[String]) -> Result<Vec<String>, CliError> {
    let mut v = vec!["none".to_string()];
    for s in list {
        let p = PrefilterSpec::parse(s)?.to_string();
        if !v.contains(&p) {
            v.push(p);
        }
    }
    Ok(v)
}

/// Group delay at the spec's cutoff (or 1 Hz), in ms.
pub fn delay_ms(spec: &str, fs: f64) -> Result<f64, CliError> {
    let p = PrefilterSpec::parse(spec)?;
    let f = p.build::<f64>(fs)?;
    let fc = p.cutoff_hz().unwrap_or(1.0);
    Ok(f.group_delay_hz(fs, &[fc])?[0] * 1000.0)
}

/// `kestrel compare`: print the table; with `--out`, commit compare.json
/// and compare.svg as one set.
pub fn run(a: &CompareArgs) -> Result<(), CliError> {
    let specs = specs_with_baseline(&a.prefilter)?;
    let mut st = a.out.as_deref().map(Staging::begin).transpose()?;
    if let Some(name) = &a.scenario {
        if a.runs == 0 || a.runs > kestrel_sim::monte_carlo::MAX_RUNS {
            return Err(CliError(format!(
                "invalid --runs {}: expected 1 to {}",
                a.runs,
                kestrel_sim::monte_carlo::MAX_RUNS
            )));
        }
        let s = crate::simulate_cmd::load_scenario(name)?;
        let clean = s.clean(None)?;
        let pb = crate::output::progress(
            (a.runs * specs.len()) as u64,
            "Monte Carlo",
            a.quiet || a.json,
        );
        let tick = || pb.inc(1);
        let mut rows = Vec::new();
        for sp in &specs {
            let mc = monte_carlo(
                &s,
                &clean,
                &PrefilterSpec::parse(sp)?,
                a.runs,
                a.seed,
                Some(&tick),
            )?;
            rows.push((sp.clone(), mc.rms, delay_ms(sp, s.rate_hz)?));
        }
        pb.finish_and_clear();
        let base = rows[0].1.mean;
        let h = |v: &nalgebra::Vector3<f64>| (v[0] * v[0] + v[1] * v[1]).sqrt();
        let js: Vec<_> = rows
            .iter()
            .map(|(sp, r, d)| {
                json!({"spec": sp, "rms_mean_m": r.mean.as_slice(), "rms_ci95_m": r.ci95.as_slice(),
                    "improvement_h_pct": (h(&base) - h(&r.mean)) / h(&base) * 100.0, "group_delay_ms": d})
            })
            .collect();
        let obj = json!({"scenario": s.name, "runs": a.runs, "seed": a.seed, "rows": js});
        if a.json {
            println!("{obj}");
        } else {
            println!(
                "{} ({} runs per spec, seeds {}..{})",
                s.name,
                a.runs,
                a.seed,
                a.seed + a.runs as u64 - 1
            );
            println!(
                "{:<22} {:>16} {:>16} {:>16} {:>9} {:>10}",
                "prefilter", "E RMS [m]", "N RMS [m]", "U RMS [m]", "dH [%]", "delay[ms]"
            );
            for (sp, r, d) in &rows {
                let cell = |i: usize| format!("{:.3} +- {:.3}", r.mean[i], r.ci95[i]);
                println!(
                    "{:<22} {:>16} {:>16} {:>16} {:>+9.1} {:>10.1}",
                    sp,
                    cell(0),
                    cell(1),
                    cell(2),
                    (h(&base) - h(&r.mean)) / h(&base) * 100.0,
                    d
                );
            }
        }
        if let Some(st) = st {
            write_plot(
                st,
                &format!("{}: per-axis RMS (mean of {} runs)", s.name, a.runs),
                &rows
                    .iter()
                    .map(|r| {
                        (
                            r.0.clone(),
                            [r.1.mean[0], r.1.mean[1], r.1.mean[2]],
                            (a.runs > 1).then(|| [r.1.ci95[0], r.1.ci95[1], r.1.ci95[2]]),
                        )
                    })
                    .collect::<Vec<_>>(),
                &[],
                &obj,
            )?;
        }
        return Ok(());
    }
    let (imu, reference, base) = match (&a.data, &a.imu) {
        (Some(d), _) if d == "drive0708" => {
            let (i, r) = load_drive()?;
            (i, r, drive0708::recommended_config())
        }
        (Some(d), _) => {
            return Err(CliError(format!(
                "unknown --data '{d}': expected drive0708"
            )));
        }
        (None, Some(imu)) => {
            let gnss = a
                .gnss
                .clone()
                .ok_or_else(|| CliError("--imu needs --gnss".into()))?;
            let imu_s = match a.format {
                Format::Drive0708 => {
                    drive0708::read(
                        imu,
                        &PathBuf::from(format!("{}.tag", imu.display())),
                        drive0708::setup().imu.time_offset_s,
                    )?
                    .samples
                }
                Format::Kestrel => kestrel_nav::io::kestrel_csv::read_imu(imu)?,
                Format::Kfgins => kestrel_nav::io::kfgins::read_imu(imu)?,
            };
            let pos = rtklib::read_pos(&gnss)
                .map(|v| v.into_iter().filter(|e| e.q == 1).map(|e| e.fix).collect())
                .or_else(|_| kestrel_nav::io::kestrel_csv::read_gnss(&gnss))?;
            let cfg = if a.format == Format::Drive0708 {
                drive0708::recommended_config()
            } else {
                Default::default()
            };
            (imu_s, pos, cfg)
        }
        (None, None) => {
            return Err(CliError(
                "give one of --scenario, --data drive0708, or --imu with --gnss".into(),
            ));
        }
    };
    let pb = crate::output::progress(1, "recording", a.quiet || a.json);
    pb.tick();
    let res = recording_comparison(&imu, &reference, &base, &specs, a.seed)?;
    pb.finish_and_clear();
    let fs = 100.0;
    let js: Vec<_> = res
        .iter()
        .map(|r| json!({"spec": r.spec, "paper_rms_m": r.paper_rms.as_slice(), "outage_rms_h_m": r.outage_rms_h,
            "outage_rms_v_m": r.outage_rms_v, "group_delay_ms": delay_ms(&r.spec, fs).unwrap_or(0.0)}))
        .collect();
    let obj = json!({"data": a.data.clone().unwrap_or_else(|| "recording".into()), "seed": a.seed, "rows": js});
    if a.json {
        println!("{obj}");
    } else {
        println!(
            "paper protocol: GNSS every 3 s with 2 m noise (seed {}); outage protocol: 15 s off / 30 s on",
            a.seed
        );
        println!(
            "{:<22} {:>9} {:>9} {:>9} {:>12} {:>12} {:>10}",
            "prefilter", "E [m]", "N [m]", "U [m]", "outage H [m]", "outage V [m]", "delay[ms]"
        );
        for r in &res {
            println!(
                "{:<22} {:>9.3} {:>9.3} {:>9.3} {:>12.2} {:>12.2} {:>10.1}",
                r.spec,
                r.paper_rms[0],
                r.paper_rms[1],
                r.paper_rms[2],
                r.outage_rms_h,
                r.outage_rms_v,
                delay_ms(&r.spec, fs)?
            );
        }
    }
    if let Some(st) = st.take() {
        // KF-GINS was measured on drive_0708 with this very protocol; on
        // another recording there is no reference to mark.
        let peer: Vec<RefSet> = if a.data.as_deref() == Some("drive0708") {
            vec![RefSet {
                name: "KF-GINS, same protocol".into(),
                marker: Marker::Peer,
                marks: (0..res.len())
                    .flat_map(|g| (0..3).map(move |i| (RefAt::Bar(g, i), KF_GINS_DRIVE0708_RMS[i])))
                    .collect(),
            }]
        } else {
            Vec::new()
        };
        write_plot(
            st,
            &format!(
                "{}: paper-protocol RMS per axis (one run, seed {})",
                if a.data.is_some() {
                    "drive_0708"
                } else {
                    "recording"
                },
                a.seed
            ),
            &res.iter()
                .map(|r| {
                    (
                        r.spec.clone(),
                        [r.paper_rms[0], r.paper_rms[1], r.paper_rms[2]],
                        None,
                    )
                })
                .collect::<Vec<_>>(),
            &peer,
            &obj,
        )?;
    }
    Ok(())
}

/// One compared spec in the plot: its name, E/N/U values and their 95 % CI
/// half-widths where it has them.
type PlotRow = (String, [f64; 3], Option<[f64; 3]>);

fn write_plot(
    mut st: Staging,
    title: &str,
    rows: &[PlotRow],
    refs: &[RefSet],
    obj: &serde_json::Value,
) -> Result<(), CliError> {
    st.add(
        "compare.json",
        serde_json::to_string_pretty(obj).unwrap_or_default(),
    )?;
    let labels: Vec<String> = rows.iter().map(|r| r.0.clone()).collect();
    let series: Vec<BarSeries> = ["east", "north", "up"]
        .iter()
        .enumerate()
        .map(|(i, name)| BarSeries {
            name: (*name).into(),
            values: rows.iter().map(|r| r.1[i]).collect(),
            ci95: rows
                .iter()
                .map(|r| r.2.map(|c| c[i]))
                .collect::<Option<Vec<f64>>>(),
        })
        .collect();
    let svg = bars(
        &st.target("compare.svg"),
        title,
        "RMS [m]",
        &labels,
        &series,
        refs,
    )?;
    st.add("compare.svg", svg)?;
    st.commit()?;
    Ok(())
}
