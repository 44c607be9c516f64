//! `kestrel response`: magnitude, phase and group delay of a spec.

use std::path::{Path, PathBuf};

use clap::Args;
use kestrel_signal::{PrefilterSpec, SignalFilter};
use serde_json::json;

use crate::output::Staging;
use crate::{CliError, parse_list, plot};

/// Arguments of `kestrel response`.
#[derive(Debug, Args)]
pub struct ResponseArgs {
    /// Prefilter spec, e.g. butter:4:10.
    spec: String,
    /// Sample rate in Hz.
    #[arg(long)]
    fs: f64,
    /// Comma-separated frequencies in Hz (default: 11 points from 0 to fs/2).
    #[arg(long)]
    freqs: Option<String>,
    /// Print one JSON object instead of a table.
    #[arg(long)]
    json: bool,
    /// Write a Bode plot (magnitude and group delay) to this SVG file.
    #[arg(long)]
    plot: Option<PathBuf>,
}

/// One evaluated frequency.
pub struct Point {
    pub f: f64,
    pub mag: f64,
    pub mag_db: f64,
    pub phase_rad: f64,
    pub group_delay_samples: f64,
}

/// Evaluate `filter` at `f` Hz for sample rate `fs` (checked: `f` in
/// `[0, fs/2]`).
pub fn evaluate(filter: &dyn SignalFilter<f64>, f: f64, fs: f64) -> Result<Point, CliError> {
    let h = filter.response_hz(fs, &[f])?[0];
    let mag = h.norm();
    Ok(Point {
        f,
        mag,
        // Floor at -300 dB: exact zeros (e.g. at Nyquist) have no finite dB value.
        mag_db: 20.0 * mag.max(1e-15).log10(),
        phase_rad: h.arg(),
        group_delay_samples: filter.group_delay_cycles(f / fs)?,
    })
}

/// `kestrel response`: print the table or JSON; with `--plot FILE`, the Bode
/// plot is staged beside FILE and moved into place at the end.
pub fn run(a: &ResponseArgs) -> Result<(), CliError> {
    if !(a.fs > 0.0 && a.fs.is_finite()) {
        return Err(CliError(format!(
            "invalid --fs {}: expected a finite sample rate > 0 Hz",
            a.fs
        )));
    }
    let spec = PrefilterSpec::parse(&a.spec)?;
    let filter = spec.build::<f64>(a.fs)?;
    let freqs = match &a.freqs {
        Some(s) => parse_list(s, "--freqs")?,
        None => (0..=10).map(|i| a.fs / 2.0 * i as f64 / 10.0).collect(),
    };
    if let Some(bad) = freqs.iter().find(|f| !(**f >= 0.0 && **f <= a.fs / 2.0)) {
        return Err(CliError(format!(
            "invalid frequency {bad} Hz: expected 0..={} Hz (fs/2)",
            a.fs / 2.0
        )));
    }
    let points: Vec<Point> = freqs
        .iter()
        .map(|f| evaluate(filter.as_ref(), *f, a.fs))
        .collect::<Result<_, _>>()?;
    if a.json {
        let pts: Vec<_> = points
            .iter()
            .map(|p| {
                json!({"f": p.f, "mag": p.mag, "mag_db": p.mag_db, "phase_rad": p.phase_rad,
                "group_delay_samples": p.group_delay_samples})
            })
            .collect();
        println!(
            "{}",
            json!({"spec": spec.to_string(), "fs": a.fs, "points": pts})
        );
    } else {
        println!("{spec} at fs {} Hz", a.fs);
        println!(
            "{:>10} {:>12} {:>10} {:>11} {:>14} {:>10}",
            "f [Hz]", "|H|", "|H| [dB]", "phase [rad]", "delay [samp]", "delay [s]"
        );
        for p in &points {
            println!(
                "{:>10.4} {:>12.6} {:>10.3} {:>11.5} {:>14.4} {:>10.5}",
                p.f,
                p.mag,
                p.mag_db,
                p.phase_rad,
                p.group_delay_samples,
                p.group_delay_samples / a.fs
            );
        }
    }
    if let Some(path) = &a.plot {
        let grid: Vec<Point> = (0..=512)
            .map(|i| evaluate(filter.as_ref(), a.fs / 2.0 * i as f64 / 512.0, a.fs))
            .collect::<Result<_, _>>()?;
        let svg = plot::bode(path, &spec.to_string(), a.fs, &grid)?;
        stage_plot(path, &svg)?;
        if !a.json {
            println!("wrote {}", path.display());
        }
    }
    Ok(())
}

/// Write `svg` to `path` through a staging directory beside it (the parent
/// directory must exist, as before).
fn stage_plot(path: &Path, svg: &str) -> Result<(), CliError> {
    let name = path.file_name().and_then(|n| n.to_str()).ok_or_else(|| {
        CliError(format!(
            "cannot write plot {}: expected a file name in UTF-8",
            path.display()
        ))
    })?;
    let dir = match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    if !dir.is_dir() {
        return Err(CliError(format!(
            "cannot write plot {}: no directory {}",
            path.display(),
            dir.display()
        )));
    }
    let mut st = Staging::begin(dir)?;
    st.add(name, svg)?;
    st.commit()?;
    Ok(())
}
