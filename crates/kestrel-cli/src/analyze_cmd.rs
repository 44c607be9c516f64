//! `kestrel analyze`: spectra, spectrograms, vibration lines and bands (in
//! standstill and in motion), Allan deviation, noise parameters.

use std::path::PathBuf;

use clap::Args;
use kestrel_nav::imu::ImuSample;
use kestrel_nav::sensor_noise::{
    AnalysisConfig, CHANNELS, NoiseReport, PrefilterSuggestion, Segment, analyse_with,
};
use kestrel_signal::vibration::{BandConfig, SpectrogramConfig};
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
    /// Spectrogram window length (s).
    #[arg(long, default_value_t = SpectrogramConfig::default().window_s)]
    pub window: f64,
    /// Advance between spectrogram windows (s).
    #[arg(long, default_value_t = SpectrogramConfig::default().step_s)]
    pub step: f64,
    /// Welch segment inside a window (s): sets the frequency resolution.
    #[arg(long, default_value_t = SpectrogramConfig::default().segment_s)]
    pub segment: f64,
    /// Height a vibration peak must stand above the spectrum's floor (dB).
    #[arg(long, default_value_t = BandConfig::default().min_prominence_db)]
    pub min_prominence: f64,
    /// Print noise.json to stdout instead of a table.
    #[arg(long)]
    pub json: bool,
    /// Output directory (spectrum.svg, spectrogram_<channel>.svg, allan.svg,
    /// noise.json).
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
    suggestion: &Option<PrefilterSuggestion>,
    motion_band: f64,
) -> serde_json::Value {
    let sg = &r.channels[0].spectrogram;
    let vibration: Vec<_> = r
        .vibration
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let b = &v.band;
            json!({
                "significant": r.is_significant(i),
                "channel": v.channel,
                "segment": v.segment.as_str(),
                "kind": b.kind.as_str(),
                "f_low_hz": b.f_low_hz,
                "f_high_hz": b.f_high_hz,
                "f_peak_hz": b.f_peak_hz,
                "centre_range_hz": [b.centre_range_hz.0, b.centre_range_hz.1],
                "power": b.power,
                "prominence_db": b.prominence_db,
                "present_fraction": b.present_fraction,
                "span_s": [b.span_s.0, b.span_s.1],
                "harmonic": b.harmonic,
                "fundamental_hz": b.fundamental_hz,
                "above_motion_band": b.f_peak_hz > motion_band,
            })
        })
        .collect();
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
        "time_base": r.time_base.as_str(),
        "spectrogram": {
            "window_s": sg.window_s, "step_s": sg.step_s, "bin_hz": sg.df(),
            "windows": sg.windows(),
            "standstill_windows": r.segment_windows(Segment::Standstill),
            "motion_windows": r.segment_windows(Segment::Motion),
        },
        "motion_band_hz": motion_band,
        "vibration": vibration,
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
        "suggested_prefilter": suggestion.as_ref().map(|s| s.spec.to_string()),
        "suggested_from": suggestion.as_ref().map(|s| json!({
            "channel": s.limiting.channel, "segment": s.limiting.segment.as_str(),
            "lowest_hz": s.lowest_hz,
        })),
        "suggested_attenuation_db": suggestion.as_ref().map(|s| s.attenuation_db),
        "suggested_band_attenuation_db": suggestion.as_ref().map(|s| s.band_attenuation_db.iter()
            .map(|(i, db)| json!({"vibration_index": i, "attenuation_db": db})).collect::<Vec<_>>()),
        "suggested_group_delay_ms": suggestion.as_ref().map(|s| s.group_delay_ms),
        "suggested_max_group_delay_ms": suggestion.as_ref().map(|s| s.max_group_delay_ms),
        "warnings": noise_warnings(r),
    })
}

/// A named line `(label, points, thin, colour index)`: a channel and its
/// derived line (prefiltered spectrum, fitted slope) share the colour.
type LogSeries = (String, Vec<(f64, f64)>, bool, usize);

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
                .margin_right(300)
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
            for (name, p, dashed, ci) in series.iter() {
                let col = colors[ci % colors.len()];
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
                .label(name.clone());
            }
            // The legend right of the chart, where there is no data.
            let (w, _) = area.dim_in_pixel();
            let x = w as i32 - 290;
            for (k, (name, _, dashed, ci)) in series.iter().enumerate() {
                let col = colors[ci % colors.len()];
                let y = 20 + 18 * k as i32;
                let style = if *dashed {
                    col.mix(0.6).stroke_width(1)
                } else {
                    col.stroke_width(2)
                };
                area.draw(&PathElement::new(vec![(x, y), (x + 22, y)], style))
                    .map_err(|e| err(&e))?;
                area.draw(&Text::new(
                    name.clone(),
                    (x + 28, y - 7),
                    ("sans-serif", 12),
                ))
                .map_err(|e| err(&e))?;
            }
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
    let cfg = AnalysisConfig {
        spectrogram: SpectrogramConfig {
            window_s: a.window,
            step_s: a.step,
            segment_s: a.segment,
        },
        bands: BandConfig {
            min_prominence_db: a.min_prominence,
            ..BandConfig::default()
        },
        motion_band_hz: a.motion_band,
        ..AnalysisConfig::default()
    };
    if !(a.motion_band > 0.0 && a.motion_band.is_finite()) {
        return Err(CliError(format!(
            "invalid --motion-band {}: expected a frequency > 0 Hz",
            a.motion_band
        )));
    }
    let r = analyse_with(&imu, &cfg)?;
    if a.motion_band >= 0.4 * r.fs {
        return Err(CliError(format!(
            "invalid --motion-band {} Hz: a prefilter's cutoff must stay below 0.4 x the {:.1} Hz sample rate ({:.1} Hz)",
            a.motion_band,
            r.fs,
            0.4 * r.fs
        )));
    }
    pb.finish_and_clear();
    let overlay_filter = overlay.as_ref().map(|s| s.build::<f64>(r.fs)).transpose()?;
    let suggestion = r.suggest_prefilter(a.motion_band);
    let t0 = imu.first().map_or(0.0, |s| s.t);
    let from = a.from.unwrap_or(0.0);
    let to = imu.last().map_or(0.0, |s| s.t - t0);
    let nj = noise_json(&r, from, to, &suggestion, a.motion_band);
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
                    i % 3,
                ));
            }
            series.push((c.name.to_string(), pts, false, i % 3));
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
    // Spectrograms, with the given prefilter's -3 dB frequency (else the
    // suggested one's) drawn across.
    let cutoff = match (&overlay, &overlay_filter) {
        (Some(spec), Some(f)) => {
            minus_3db_hz(f.as_ref(), r.fs).map(|fc| (fc, format!("{spec}: -3 dB at {fc:.1} Hz")))
        }
        _ => suggestion.as_ref().and_then(|s| {
            s.spec
                .build::<f64>(r.fs)
                .ok()
                .and_then(|f| minus_3db_hz(f.as_ref(), r.fs))
                .map(|fc| (fc, format!("suggested {}: -3 dB at {fc:.1} Hz", s.spec)))
        }),
    };
    let above = r.bands_above(a.motion_band);
    for (i, c) in r.channels.iter().enumerate() {
        let name = format!("spectrogram_{}.svg", c.name);
        let plot = crate::spectrogram_plot::SpectrogramPlot {
            channel: c.name,
            unit: if i < 3 { "rad/s" } else { "m/s^2" },
            spec: &c.spectrogram,
            segments: &r.window_segments,
            // The vibration a prefilter is for: bands above the motion band
            // (not harmonics of motion); the rest is in noise.json.
            bands: above
                .iter()
                .map(|&k| &r.vibration[k])
                .filter(|v| v.channel == c.name)
                .collect(),
            cutoff: cutoff.clone(),
        };
        let svg = crate::spectrogram_plot::spectrogram_svg(&st.target(&name), &plot)?;
        st.add(&name, svg)?;
    }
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
                i % 3,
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
                    i % 3,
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
        for w in noise_warnings(&r) {
            eprintln!("warning: {w}");
        }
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
        let rows = vibration_rows(&r, a.motion_band);
        print_vibration(&r, &rows);
        if let Some(sg) = &suggestion {
            let b = &sg.limiting.band;
            println!(
                "lowest vibration above {} Hz: {:.1} Hz ({} {:.1}-{:.1} Hz on {}, {}); suggested prefilter {}: group delay {:.1} ms at 1 Hz, at most {:.1} ms up to {} Hz; attenuation:",
                a.motion_band,
                sg.lowest_hz,
                b.kind.as_str(),
                b.f_low_hz,
                b.f_high_hz,
                sg.limiting.channel,
                sg.limiting.segment.as_str(),
                sg.spec,
                sg.group_delay_ms,
                sg.max_group_delay_ms,
                a.motion_band
            );
            println!(
                "  {:>5.1} dB at {:.1} Hz (the lowest edge; each row below at its own lowest edge)",
                sg.attenuation_db, sg.lowest_hz
            );
            for row in rows.iter().filter(|r| r.class == 0) {
                let att = sg
                    .band_attenuation_db
                    .iter()
                    .filter(|(k, _)| row.members.contains(k))
                    .map(|(_, db)| *db)
                    .fold(f64::INFINITY, f64::min);
                if att.is_finite() {
                    println!(
                        "  {:>5.1} dB at {:.1} Hz ({} {}, {})",
                        att,
                        row.lo.max(a.motion_band),
                        row.kind,
                        row.segment,
                        row.channels.join(" ")
                    );
                }
            }
        } else {
            println!(
                "no significant vibration line or band above {} Hz: a prefilter would only add group delay",
                a.motion_band
            );
        }
        println!(
            "wrote {}/{{spectrum.svg, spectrogram_<channel>.svg, allan.svg, noise.json}}",
            a.out.display()
        );
    }
    Ok(())
}

/// What the report must not be taken for: noise parameters (white density,
/// Allan fits, `ins_noise`) assume a record at rest, and a record mostly in
/// motion measures the motion.
fn noise_warnings(r: &NoiseReport) -> Vec<String> {
    let n = r.window_segments.len().max(1);
    let still = r.segment_windows(Segment::Standstill);
    let moving = r.window_segments.len() - still;
    if moving * 5 > n {
        vec![format!(
            "{:.0} % of the record is not at rest: the white density, the Allan fits and the noise parameters measure the motion too; take them from a standstill (--from/--to) before using noise.json with run --noise",
            100.0 * moving as f64 / n as f64
        )]
    } else {
        Vec::new()
    }
}

/// The lowest frequency where `|H|` falls below `1/sqrt(2)` (Hz), on a grid
/// of 2000 points up to Nyquist; `None` for a filter that never does.
fn minus_3db_hz(f: &dyn SignalFilter<f64>, fs: f64) -> Option<f64> {
    (1..=2000)
        .map(|k| 0.5 * k as f64 / 2000.0)
        .find(|&u| f.frequency_response(u).norm() < std::f64::consts::FRAC_1_SQRT_2)
        .map(|u| u * fs)
}

/// One printed vibration row: the bands of several channels at one
/// frequency in one segment.
struct VibrationRow {
    /// 0: above the motion band (to be filtered), 1: harmonic of motion,
    /// 2: inside the motion band.
    class: u8,
    segment: &'static str,
    kind: &'static str,
    lo: f64,
    hi: f64,
    /// The union of the members' ranges, for display (matching uses the
    /// first member's edges, `lo` and `hi`).
    shown: (f64, f64),
    significant: bool,
    peak: f64,
    present: f64,
    prominence: f64,
    channels: Vec<&'static str>,
    note: String,
    /// Indices into `NoiseReport::vibration`.
    members: Vec<usize>,
}

/// Rows of the vibration table: bands of the same segment and class whose
/// edges and peaks agree (within 1 Hz or 10 %) are one row
/// listing the channels; rows to filter first, then harmonics of motion,
/// then motion; motion before standstill; by prominence.
fn vibration_rows(r: &NoiseReport, motion_band: f64) -> Vec<VibrationRow> {
    let above = r.bands_above(motion_band);
    let mut rows: Vec<VibrationRow> = Vec::new();
    for (i, v) in r.vibration.iter().enumerate() {
        let b = &v.band;
        let class = if above.contains(&i) {
            0
        } else if b.fundamental_hz.is_some() {
            1
        } else {
            2
        };
        let kind = b.kind.as_str();
        let seg = v.segment.as_str();
        let tol = (0.1 * b.f_peak_hz).max(1.0);
        let same = rows.iter_mut().find(|row| {
            row.class == class
                && row.segment == seg
                && (b.f_low_hz - row.lo).abs() <= tol
                && (b.f_high_hz - row.hi).abs() <= tol
                && (b.f_peak_hz - row.peak).abs() <= tol
        });
        match same {
            Some(row) => {
                // The row keeps its first (most prominent) member's edges
                // for matching, and shows the union.
                row.shown = (row.shown.0.min(b.f_low_hz), row.shown.1.max(b.f_high_hz));
                row.significant |= r.is_significant(i);
                row.present = row.present.max(b.present_fraction);
                row.prominence = row.prominence.max(b.prominence_db);
                if kind == "band" {
                    row.kind = "band";
                }
                if !row.channels.contains(&v.channel) {
                    row.channels.push(v.channel);
                }
                row.members.push(i);
            }
            None => rows.push(VibrationRow {
                class,
                segment: seg,
                kind,
                lo: b.f_low_hz,
                hi: b.f_high_hz,
                shown: (b.f_low_hz, b.f_high_hz),
                significant: r.is_significant(i),
                peak: b.f_peak_hz,
                present: b.present_fraction,
                prominence: b.prominence_db,
                channels: vec![v.channel],
                note: match (b.harmonic, b.fundamental_hz) {
                    (Some(k), Some(f0)) => format!("harmonic {k} of {f0:.1} Hz"),
                    _ if class == 2 => "inside the motion band".to_string(),
                    _ => String::new(),
                },
                members: vec![i],
            }),
        }
    }
    rows.sort_by(|a, b| {
        a.class
            .cmp(&b.class)
            .then((a.segment != "motion").cmp(&(b.segment != "motion")))
            .then(b.prominence.total_cmp(&a.prominence))
    });
    rows
}

/// The vibration table (at most 20 rows; noise.json has every band of
/// every channel).
fn print_vibration(r: &NoiseReport, rows: &[VibrationRow]) {
    if rows.is_empty() {
        println!("vibration: no line or band found in the spectrogram");
        return;
    }
    let sg = &r.channels[0].spectrogram;
    println!(
        "vibration ({} windows of {:.0} s every {:.1} s{}):",
        sg.windows(),
        sg.window_s,
        sg.step_s,
        match r.time_base {
            kestrel_nav::sensor_noise::TimeBase::Median => "",
            kestrel_nav::sensor_noise::TimeBase::MeanRate =>
                ", irregular time tags: samples taken as uniform at the mean rate",
            kestrel_nav::sensor_noise::TimeBase::Interpolated =>
                ", gaps: interpolated onto a uniform grid at the mean rate",
        }
    );
    println!(
        "  {:<10} {:<5} {:>11} {:>9} {:>7} {:>10}  {:<28} note",
        "segment", "kind", "range [Hz]", "peak [Hz]", "present", "prominence", "channels"
    );
    for row in rows.iter().take(20) {
        println!(
            "  {:<10} {:<5} {:>11} {:>9.1} {:>6.0}% {:>7.1} dB  {:<28} {}",
            row.segment,
            row.kind,
            format!("{:.1}-{:.1}", row.shown.0, row.shown.1),
            row.peak,
            100.0 * row.present,
            row.prominence,
            row.channels.join(" "),
            if row.significant || row.class != 0 {
                row.note.clone()
            } else {
                format!(
                    "weak: {:.0} % of the {}, {:.1} dB over the {:.0} dB threshold",
                    100.0 * row.present,
                    row.segment,
                    row.prominence - r.config.bands.min_prominence_db,
                    r.config.bands.min_prominence_db
                )
            }
        );
    }
    if rows.len() > 20 {
        println!(
            "  ... {} more rows; noise.json lists every band",
            rows.len() - 20
        );
    }
}
