//! SVG plots (plotters), rendered into memory: the caller stages them with
//! the rest of the command's outputs (see `output.rs`).

use std::path::Path;

use plotters::prelude::*;

use crate::CliError;
use crate::response_cmd::Point;

fn plot_err<E: std::fmt::Display>(path: &Path) -> impl Fn(E) -> CliError + '_ {
    move |e| CliError(format!("cannot write plot {}: {e}", path.display()))
}

/// Render an SVG into a string; `path` (where it will be written) names it
/// in error messages.
fn render_svg(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&DrawingArea<SVGBackend<'_>, plotters::coord::Shift>) -> Result<(), CliError>,
) -> Result<String, CliError> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, size).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err(path))?;
        draw(&root)?;
        root.present().map_err(plot_err(path))?;
    }
    Ok(svg)
}

/// Bode plot (SVG text; `path` names it in errors): magnitude in dB and group delay in samples against frequency.
pub fn bode(path: &Path, title: &str, fs: f64, pts: &[Point]) -> Result<String, CliError> {
    render_svg(path, (800, 640), |root| {
        let (top, bottom) = root.split_vertically(320);
        let err = plot_err(path);
        let lo_db = pts
            .iter()
            .map(|p| p.mag_db)
            .fold(0.0f64, f64::min)
            .max(-120.0);
        let mut c = ChartBuilder::on(&top)
            .caption(format!("{title} at fs {fs} Hz"), ("sans-serif", 20))
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(55)
            .build_cartesian_2d(0.0..fs / 2.0, (lo_db - 5.0)..5.0)
            .map_err(&err)?;
        c.configure_mesh()
            .x_desc("frequency [Hz]")
            .y_desc("|H| [dB]")
            .draw()
            .map_err(&err)?;
        c.draw_series(LineSeries::new(
            pts.iter().map(|p| (p.f, p.mag_db.max(lo_db - 5.0))),
            &BLUE,
        ))
        .map_err(&err)?;
        let gd_max = pts
            .iter()
            .map(|p| p.group_delay_samples)
            .fold(1.0f64, f64::max);
        let gd_min = pts
            .iter()
            .map(|p| p.group_delay_samples)
            .fold(0.0f64, f64::min);
        let mut c = ChartBuilder::on(&bottom)
            .margin(10)
            .x_label_area_size(35)
            .y_label_area_size(55)
            .build_cartesian_2d(0.0..fs / 2.0, gd_min..(gd_max * 1.1))
            .map_err(&err)?;
        c.configure_mesh()
            .x_desc("frequency [Hz]")
            .y_desc("group delay [samples]")
            .draw()
            .map_err(&err)?;
        c.draw_series(LineSeries::new(
            pts.iter().map(|p| (p.f, p.group_delay_samples)),
            &RED,
        ))
        .map_err(&err)?;
        Ok(())
    })
}

/// One named line.
pub struct Series {
    /// Legend label.
    pub name: String,
    /// Points.
    pub points: Vec<(f64, f64)>,
    /// Colour index into the palette.
    pub color: usize,
    /// Draw dashed-looking (thin, light) for envelopes.
    pub light: bool,
}

fn color(i: usize) -> RGBColor {
    const P: [RGBColor; 6] = [
        RGBColor(31, 119, 180),
        RGBColor(214, 39, 40),
        RGBColor(44, 160, 44),
        RGBColor(255, 127, 14),
        RGBColor(148, 103, 189),
        RGBColor(127, 127, 127),
    ];
    P[i % P.len()]
}

fn bounds(series: &[Series]) -> ((f64, f64), (f64, f64)) {
    let mut x = (f64::INFINITY, f64::NEG_INFINITY);
    let mut y = (f64::INFINITY, f64::NEG_INFINITY);
    for s in series {
        for &(a, b) in &s.points {
            if a.is_finite() && b.is_finite() {
                x = (x.0.min(a), x.1.max(a));
                y = (y.0.min(b), y.1.max(b));
            }
        }
    }
    if !x.0.is_finite() {
        return ((0.0, 1.0), (0.0, 1.0));
    }
    let pad = ((y.1 - y.0) * 0.05).max(1e-9);
    let xr = if x.1 > x.0 { x } else { (x.0 - 1.0, x.1 + 1.0) };
    (xr, (y.0 - pad, y.1 + pad))
}

/// Several panels of line plots stacked vertically, sharing the x label
/// (SVG text; `path` names it in errors).
pub fn panels(
    path: &Path,
    title: &str,
    x_label: &str,
    panels: &[(&str, Vec<Series>)],
    equal_axes: bool,
) -> Result<String, CliError> {
    let h = 260 * panels.len() as u32 + 40;
    render_svg(path, (900, h.max(400)), |root| {
        let err = plot_err(path);
        let root = root.titled(title, ("sans-serif", 20)).map_err(&err)?;
        let areas = root.split_evenly((panels.len(), 1));
        for (area, (ylab, series)) in areas.iter().zip(panels) {
            let ((x0, x1), (mut y0, mut y1)) = bounds(series);
            let (mut x0, mut x1) = (x0, x1);
            if equal_axes {
                let span = (x1 - x0).max(y1 - y0) / 2.0;
                let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
                x0 = cx - span;
                x1 = cx + span;
                y0 = cy - span;
                y1 = cy + span;
            }
            let mut c = ChartBuilder::on(area)
                .margin(8)
                .x_label_area_size(35)
                .y_label_area_size(60)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(&err)?;
            c.configure_mesh()
                .x_desc(x_label)
                .y_desc(*ylab)
                .draw()
                .map_err(&err)?;
            for s in series {
                let col = color(s.color);
                let style = if s.light {
                    col.mix(0.5).stroke_width(1)
                } else {
                    col.stroke_width(2)
                };
                let pts = s
                    .points
                    .iter()
                    .copied()
                    .filter(|(a, b)| a.is_finite() && b.is_finite());
                c.draw_series(LineSeries::new(pts, style))
                    .map_err(&err)?
                    .label(s.name.clone())
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 18, y)], col.stroke_width(2))
                    });
            }
            c.configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .draw()
                .map_err(&err)?;
        }
        Ok(())
    })
}

/// Grouped bars: one group per label, one bar per series (e.g. E, N, U)
/// (SVG text; `path` names it in errors).
pub fn bars(
    path: &Path,
    title: &str,
    y_label: &str,
    labels: &[String],
    series: &[(&str, Vec<f64>)],
) -> Result<String, CliError> {
    render_svg(path, (900, 480), |root| {
        let err = plot_err(path);
        let ymax = series
            .iter()
            .flat_map(|s| s.1.iter())
            .copied()
            .filter(|v| v.is_finite())
            .fold(0.0f64, f64::max)
            * 1.15;
        let n = labels.len().max(1);
        let mut c = ChartBuilder::on(root)
            .caption(title, ("sans-serif", 20))
            .margin(10)
            .x_label_area_size(60)
            .y_label_area_size(60)
            .build_cartesian_2d(0f64..n as f64, 0f64..ymax.max(1e-9))
            .map_err(&err)?;
        let labels_owned: Vec<String> = labels.to_vec();
        c.configure_mesh()
            .disable_x_mesh()
            .x_labels(n)
            .x_label_formatter(&|x| {
                let i = x.floor() as usize;
                labels_owned.get(i).cloned().unwrap_or_default()
            })
            .y_desc(y_label)
            .draw()
            .map_err(&err)?;
        let k = series.len().max(1) as f64;
        for (si, (name, vals)) in series.iter().enumerate() {
            let col = color(si);
            c.draw_series(vals.iter().enumerate().map(|(i, v)| {
                let x0 = i as f64 + 0.1 + 0.8 * si as f64 / k;
                Rectangle::new([(x0, 0.0), (x0 + 0.8 / k, *v)], col.filled())
            }))
            .map_err(&err)?
            .label(*name)
            .legend(move |(x, y)| Rectangle::new([(x, y - 5), (x + 12, y + 5)], col.filled()));
        }
        c.configure_series_labels()
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .draw()
            .map_err(&err)?;
        Ok(())
    })
}

/// The E/N/U axis labels of per-axis bar charts.
pub fn axis_labels() -> Vec<String> {
    vec!["E".to_string(), "N".into(), "U".into()]
}

/// Per-axis RMS bars of a without/with comparison (mean over its runs).
pub fn comparison_bars(
    path: &Path,
    c: &kestrel_sim::experiments::Comparison,
) -> Result<String, CliError> {
    bars(
        path,
        &format!(
            "{}: position RMS per axis, mean of {} runs",
            c.scenario,
            c.without.runs.len()
        ),
        "RMS [m]",
        &axis_labels(),
        &[
            ("none", c.without.rms.mean.as_slice().to_vec()),
            (c.prefilter.as_str(), c.with.rms.mean.as_slice().to_vec()),
        ],
    )
}

/// Horizontal position error against time of a study's first run, every
/// `step`-th traced point.
pub fn horizontal_trace(mc: &kestrel_sim::monte_carlo::MonteCarlo, step: usize) -> Vec<(f64, f64)> {
    mc.runs[0]
        .error_trace
        .iter()
        .step_by(step)
        .map(|(t, e)| (*t, (e[0] * e[0] + e[1] * e[1]).sqrt()))
        .collect()
}
