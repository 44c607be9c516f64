//! `kestrel analyze`: spectra, vibration lines, Allan deviation, noise parameters.

use std::path::PathBuf;

use clap::Args;
use kestrel_nav::imu::ImuSample;
use kestrel_nav::sensor_noise::{CHANNELS, NoiseReport, analyse};
use kestrel_signal::{PrefilterSpec, SignalFilter};
use plotters::prelude::*;
use serde_json::json;

use crate::CliError;
use crate::output::Staging;
use crate::run_cmd::{Format, load_imu};

/// Arguments of `kestrel analyze`.
#[derive(Debug, Args)]
pub struct AnalyzeArgs {
    /// IMU file.
    #[arg(long)]
    pub imu: PathBuf,
    /// Format of the IMU file.
    #[arg(long, value_enum, default_value_t = Format::Kestrel)]
    pub format: Format,
    /// Start of the window, seconds from the first sample.
    #[arg(long)]
    pub from: Option<f64>,
    /// End of the window, seconds from the first sample.
    #[arg(long)]
    pub to: Option<f64>,
    /// A prefilter whose response is drawn over the spectra.
    #[arg(long)]
    pub prefilter: Option<String>,
    /// Upper edge of the motion band the prefilter must pass (Hz).
    #[arg(long, default_value_t = 5.0)]
    pub motion_band: f64,
    /// Print noise.json to stdout instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Output directory (spectrum.svg, allan.svg, noise.json).
    #[arg(long)]
    pub out: PathBuf,
    /// No progress output.
    #[arg(long)]
    pub quiet: bool,
}

fn window(
    imu: Vec<ImuSample>,
    from: Option<f64>,
    to: Option<f64>,
) -> Result<Vec<ImuSample>, CliError> {
    let t0 = imu.first().map_or(0.0, |s| s.t);
    let (a, b) = (from.unwrap_or(0.0), to.unwrap_or(f64::INFINITY));
    if !(a >= 0.0 && b > a) {
        return Err(CliError(format!(
            "invalid window --from {a} --to {b}: expected 0 <= from < to"
        )));
    }
    let w: Vec<ImuSample> = imu
        .into_iter()
        .filter(|s| s.t - t0 >= a && s.t - t0 <= b)
        .collect();
    if w.len() < 256 {
        return Err(CliError(format!(
            "the window holds {} samples; at least 256 are needed",
            w.len()
        )));
    }
    Ok(w)
}

fn noise_json(
    r: &NoiseReport,
    from: f64,
    to: f64,
    suggestion: &Option<(PrefilterSpec, f64, f64)>,
) -> serde_json::Value {
    let n = r.ins_noise();
    let chans: Vec<_> = r
        .channels
        .iter()
        .map(|c| {
            json!({
                "name": c.name, "unit": if c.name.starts_with("gyro") { "rad/s" } else { "m/s^2" },
                "white_density": c.white_density,
                "random_walk": c.fit.map(|f| f.random_walk),
                "bias_instability": c.fit.map(|f| f.bias_instability),
                "tau_min_s": c.fit.map(|f| f.tau_min),
                "rate_random_walk": c.fit.and_then(|f| f.rate_random_walk),
                "lines": c.lines.iter().map(|l| json!({"freq_hz": l.freq_hz, "amplitude": l.amplitude, "prominence_db": l.prominence_db})).collect::<Vec<_>>(),
            })
        })
        .collect();
    json!({
        "fs_hz": r.fs, "samples": r.samples, "window_s": [from, to],
        "channels": chans,
        "datasheet": {
            "gyro_arw_deg_per_sqrt_h": r.gyro_arw_deg_sqrt_h(),
            "gyro_bias_instability_deg_per_h": r.gyro_bias_instability_deg_h(),
            "accel_vrw_m_per_s_per_sqrt_h": r.accel_vrw_m_s_sqrt_h(),
            "accel_bias_instability_mg": r.accel_bias_instability_mg(),
        },
        "ins_noise": {
            "gyro_arw": n.gyro_arw, "accel_vrw": n.accel_vrw,
            "gyro_gm_sigma": n.gyro_gm.0, "gyro_gm_tau_s": n.gyro_gm.1,
            "accel_gm_sigma": n.accel_gm.0, "accel_gm_tau_s": n.accel_gm.1,
        },
        "suggested_prefilter": suggestion.as_ref().map(|s| s.0.to_string()),
        "suggested_attenuation_db": suggestion.as_ref().map(|s| s.1),
        "suggested_group_delay_ms": suggestion.as_ref().map(|s| s.2),
    })
}

/// A named line `(label, points, thin)`.
type LogSeries = (String, Vec<(f64, f64)>, bool);

/// Log-log panels as SVG text; `path` names the plot in errors.
fn loglog(
    path: &std::path::Path,
    title: &str,
    xlab: &str,
    panels: &[(&str, Vec<LogSeries>)],
) -> Result<String, CliError> {
    let err =
        |e: &dyn std::fmt::Display| CliError(format!("cannot write plot {}: {e}", path.display()));
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (900, 300 * panels.len() as u32 + 40))
            .into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(&e))?;
        let root = root
            .titled(title, ("sans-serif", 20))
            .map_err(|e| err(&e))?;
        let colors = [
            RGBColor(31, 119, 180),
            RGBColor(214, 39, 40),
            RGBColor(44, 160, 44),
            RGBColor(80, 80, 80),
        ];
        for (area, (ylab, series)) in root.split_evenly((panels.len(), 1)).iter().zip(panels) {
            let pts = series
                .iter()
                .flat_map(|s| s.1.iter())
                .filter(|(x, y)| *x > 0.0 && *y > 0.0 && y.is_finite());
            let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, 0.0f64, f64::INFINITY, 0.0f64);
            for &(x, y) in pts {
                x0 = x0.min(x);
                x1 = x1.max(x);
                y0 = y0.min(y);
                y1 = y1.max(y);
            }
            if !(x1 > x0 && y1 > y0) {
                continue;
            }
            let mut c = ChartBuilder::on(area)
                .margin(8)
                .x_label_area_size(35)
                .y_label_area_size(70)
                .build_cartesian_2d((x0..x1).log_scale(), (y0 * 0.5..y1 * 2.0).log_scale())
                .map_err(|e| err(&e))?;
            c.configure_mesh()
                .x_desc(xlab)
                .y_desc(*ylab)
                .y_label_formatter(&|v| format!("{v:.0e}"))
                .draw()
                .map_err(|e| err(&e))?;
            for (i, (name, p, dashed)) in series.iter().enumerate() {
                let col = colors[i % colors.len()];
                let style = if *dashed {
                    col.mix(0.6).stroke_width(1)
                } else {
                    col.stroke_width(2)
                };
                c.draw_series(LineSeries::new(
                    p.iter().copied().filter(|(x, y)| *x > 0.0 && *y > 0.0),
                    style,
                ))
                .map_err(|e| err(&e))?
                .label(name.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 18, y)], col.stroke_width(2))
                });
            }
            c.configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(|e| err(&e))?;
        }
        root.present().map_err(|e| err(&e))?;
    }
    Ok(svg)
}

/// `kestrel analyze`: commit spectrum.svg, allan.svg and noise.json as one
/// set.
pub fn run(a: &AnalyzeArgs) -> Result<(), CliError> {
    let mut st = Staging::begin(&a.out)?;
    let imu = window(load_imu(&a.imu, a.format)?, a.from, a.to)?;
    let overlay = a
        .prefilter
        .as_deref()
        .map(PrefilterSpec::parse)
        .transpose()?;
    let pb = crate::output::progress(1, "analysing", a.quiet || a.json);
    pb.tick();
    let r = analyse(&imu)?;
    pb.finish_and_clear();
    let overlay_filter = overlay.as_ref().map(|s| s.build::<f64>(r.fs)).transpose()?;
    let suggestion = r.suggest_prefilter(a.motion_band);
    let t0 = imu.first().map_or(0.0, |s| s.t);
    let from = a.from.unwrap_or(0.0);
    let to = imu.last().map_or(0.0, |s| s.t - t0);
    let nj = noise_json(&r, from, to, &suggestion);
    // Spectra, with the prefiltered spectrum |H|^2 PSD where a prefilter is given.
    let mut spec_panels = Vec::new();
    for (title, range) in [
        ("gyro PSD [(rad/s)^2/Hz]", 0..3),
        ("accel PSD [(m/s^2)^2/Hz]", 3..6),
    ] {
        let mut series = Vec::new();
        for i in range {
            let c = &r.channels[i];
            let pts: Vec<(f64, f64)> = c
                .psd
                .freqs
                .iter()
                .copied()
                .zip(c.psd.density.iter().copied())
                .skip(1)
                .collect();
            if let Some(f) = &overlay_filter {
                let filtered = pts
                    .iter()
                    .map(|(fr, p)| (*fr, p * f.frequency_response(fr / r.fs).norm_sqr()))
                    .collect();
                series.push((
                    format!(
                        "{} through {}",
                        c.name,
                        overlay.as_ref().map(|s| s.to_string()).unwrap_or_default()
                    ),
                    filtered,
                    true,
                ));
            }
            series.push((c.name.to_string(), pts, false));
        }
        spec_panels.push((title, series));
    }
    let svg = loglog(
        &st.target("spectrum.svg"),
        "Welch spectra (Hann, 50 % overlap)",
        "frequency [Hz]",
        &spec_panels,
    )?;
    st.add("spectrum.svg", svg)?;
    let mut al_panels = Vec::new();
    for (title, range) in [
        ("gyro Allan deviation [rad/s]", 0..3),
        ("accel Allan deviation [m/s^2]", 3..6),
    ] {
        let mut series = Vec::new();
        for i in range {
            let c = &r.channels[i];
            series.push((
                c.name.to_string(),
                c.allan
                    .tau
                    .iter()
                    .copied()
                    .zip(c.allan.adev.iter().copied())
                    .collect(),
                false,
            ));
            if let Some(f) = c.fit {
                let line: Vec<(f64, f64)> = c
                    .allan
                    .tau
                    .iter()
                    .map(|t| (*t, f.random_walk / t.sqrt()))
                    .collect();
                series.push((
                    format!("{} N/sqrt(tau), N = {:.2e}", c.name, f.random_walk),
                    line,
                    true,
                ));
            }
        }
        al_panels.push((title, series));
    }
    let svg = loglog(
        &st.target("allan.svg"),
        "overlapping Allan deviation with the fitted random-walk lines",
        "tau [s]",
        &al_panels,
    )?;
    st.add("allan.svg", svg)?;
    st.add(
        "noise.json",
        serde_json::to_string_pretty(&nj).unwrap_or_default(),
    )?;
    st.commit()?;
    if a.json {
        println!("{nj}");
        return Ok(());
    }
    if !a.quiet {
        println!(
            "{} samples at {:.1} Hz ({:.1} s)",
            r.samples,
            r.fs,
            to - from
        );
        println!(
            "{:<8} {:>14} {:>16} {:>12} {:>28}",
            "channel", "white density", "random walk", "bias inst.", "strongest line"
        );
        let arw = r.gyro_arw_deg_sqrt_h();
        let vrw = r.accel_vrw_m_s_sqrt_h();
        let bg = r.gyro_bias_instability_deg_h();
        let ba = r.accel_bias_instability_mg();
        for (i, c) in r.channels.iter().enumerate() {
            let (rw, bi) = if i < 3 {
                (
                    format!("{:.3} deg/rt(h)", arw[i]),
                    format!("{:.1} deg/h", bg[i]),
                )
            } else {
                (
                    format!("{:.4} m/s/rt(h)", vrw[i - 3]),
                    format!("{:.3} mg", ba[i - 3]),
                )
            };
            let line = c.lines.first().map_or("-".to_string(), |l| {
                format!("{:.2} Hz, amp {:.3e}", l.freq_hz, l.amplitude)
            });
            println!(
                "{:<8} {:>14.3e} {:>16} {:>12} {:>28}",
                CHANNELS[i], c.white_density, rw, bi, line
            );
        }
        if let Some((spec, att, delay)) = &suggestion {
            if let Some((ch, l)) = r.strongest_line(a.motion_band) {
                println!(
                    "strongest vibration line: {:.2} Hz on {ch}; suggested prefilter {spec} (passes {} Hz, {:.0} dB down at the line, group delay {:.1} ms at 1 Hz)",
                    l.freq_hz, a.motion_band, att, delay
                );
            }
        } else {
            println!(
                "no vibration line above {} Hz: a prefilter would only add group delay",
                a.motion_band
            );
        }
        println!(
            "wrote {}/{{spectrum.svg, allan.svg, noise.json}}",
            a.out.display()
        );
    }
    Ok(())
}
