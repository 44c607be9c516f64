//! SVG plots (plotters), rendered into memory: the caller stages them with
//! the rest of the command's outputs (see `output.rs`).

use std::path::Path;

use plotters::coord::ranged1d::{AsRangedCoord, ValueFormatter};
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
    /// Legend label (an empty name or one repeated gets no legend entry).
    pub name: String,
    /// Points.
    pub points: Vec<(f64, f64)>,
    /// Colour index into the palette.
    pub color: usize,
    /// Draw thin and light (envelopes, bounds, baselines).
    pub light: bool,
}

fn color(i: usize) -> RGBColor {
    const P: [RGBColor; 6] = [
        RGBColor(31, 119, 180),
        RGBColor(214, 39, 40),
        RGBColor(44, 160, 44),
        RGBColor(255, 127, 14),
        RGBColor(148, 103, 189),
        RGBColor(90, 90, 90),
    ];
    P[i % P.len()]
}

/// Legend font size (px) and the width reserved per character: generous
/// for DejaVu/Liberation sans, so that entries never run into each other.
const LEGEND_FONT: u32 = 14;
const LEGEND_CHAR_PX: f64 = 8.0;

/// What a legend entry shows in front of its label.
#[derive(Clone, Copy)]
enum Key {
    Line { color: RGBColor, light: bool },
    Fill(RGBColor),
    Whisker,
    Mark(Marker),
}

/// Reference mark shapes.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum Marker {
    /// The paper's value: a black bar with a diamond.
    Paper,
    /// A peer's value (KF-GINS): a dashed magenta bar with a triangle.
    Peer,
}

const PAPER_INK: RGBColor = RGBColor(0, 0, 0);
const PEER_INK: RGBColor = RGBColor(190, 0, 160);

fn marker_ink(m: Marker) -> RGBColor {
    match m {
        Marker::Paper => PAPER_INK,
        Marker::Peer => PEER_INK,
    }
}

type Area<'a> = DrawingArea<SVGBackend<'a>, plotters::coord::Shift>;

fn legend_item_px(label: &str) -> i32 {
    (34.0 + LEGEND_CHAR_PX * label.chars().count() as f64 + 18.0) as i32
}

/// Rows of legend items that fit `width` px, each row a list of indices.
fn legend_rows(items: &[(Key, String)], width: i32) -> Vec<Vec<usize>> {
    let mut rows: Vec<Vec<usize>> = Vec::new();
    let mut x = 0;
    for (i, (_, label)) in items.iter().enumerate() {
        let w = legend_item_px(label);
        if rows.is_empty() || (x + w > width - 20 && x > 0) {
            rows.push(Vec::new());
            x = 0;
        }
        if let Some(r) = rows.last_mut() {
            r.push(i);
        }
        x += w;
    }
    rows
}

const LEGEND_ROW_PX: i32 = 22;

/// Height of the legend strip for `items` across `width` px.
fn legend_height(items: &[(Key, String)], width: u32) -> u32 {
    if items.is_empty() {
        return 0;
    }
    (legend_rows(items, width as i32).len() as i32 * LEGEND_ROW_PX + 12) as u32
}

fn draw_key(area: &Area<'_>, key: Key, x: i32, y: i32) -> Result<(), String> {
    let e = |e: DrawingAreaErrorKind<_>| e.to_string();
    match key {
        Key::Line { color, light } => {
            let style = if light {
                color.mix(0.7).stroke_width(2)
            } else {
                color.stroke_width(3)
            };
            area.draw(&PathElement::new(vec![(x, y), (x + 26, y)], style))
                .map_err(e)?;
        }
        Key::Fill(c) => {
            area.draw(&Rectangle::new(
                [(x + 4, y - 7), (x + 22, y + 7)],
                c.filled(),
            ))
            .map_err(e)?;
        }
        Key::Whisker => {
            let s = BLACK.stroke_width(1);
            area.draw(&PathElement::new(vec![(x + 13, y - 8), (x + 13, y + 8)], s))
                .map_err(e)?;
            area.draw(&PathElement::new(vec![(x + 8, y - 8), (x + 18, y - 8)], s))
                .map_err(e)?;
            area.draw(&PathElement::new(vec![(x + 8, y + 8), (x + 18, y + 8)], s))
                .map_err(e)?;
        }
        Key::Mark(m) => {
            area.draw(&PathElement::new(
                vec![(x, y), (x + 26, y)],
                marker_ink(m).stroke_width(2),
            ))
            .map_err(e)?;
            area.draw(&Polygon::new(
                marker_shape(m, (x + 13, y)),
                marker_ink(m).filled(),
            ))
            .map_err(e)?;
        }
    }
    Ok(())
}

/// The marker's outline around pixel (x, y).
fn marker_shape(m: Marker, (x, y): (i32, i32)) -> Vec<(i32, i32)> {
    match m {
        Marker::Paper => vec![(x, y - 6), (x + 6, y), (x, y + 6), (x - 6, y)],
        Marker::Peer => vec![(x, y - 6), (x + 6, y + 5), (x - 6, y + 5)],
    }
}

/// Draw the legend as rows of entries, left-aligned, in `area` (a strip
/// below the charts: it covers no data).
fn draw_legend(area: &Area<'_>, items: &[(Key, String)]) -> Result<(), String> {
    if items.is_empty() {
        return Ok(());
    }
    let (w, _) = area.dim_in_pixel();
    let font = ("sans-serif", LEGEND_FONT).into_font().color(&BLACK);
    for (r, row) in legend_rows(items, w as i32).iter().enumerate() {
        let y = 6 + LEGEND_ROW_PX / 2 + r as i32 * LEGEND_ROW_PX;
        let mut x = 70;
        for &i in row {
            let (key, label) = &items[i];
            draw_key(area, *key, x, y)?;
            area.draw(&Text::new(
                label.clone(),
                (x + 32, y),
                font.pos(plotters::style::text_anchor::Pos::new(
                    plotters::style::text_anchor::HPos::Left,
                    plotters::style::text_anchor::VPos::Center,
                )),
            ))
            .map_err(|e| e.to_string())?;
            x += legend_item_px(label);
        }
    }
    Ok(())
}

/// A tick label with as many decimals as ticks about a tenth of `span`
/// apart need, and no "-0".
fn tick_label(v: f64, span: f64) -> String {
    let step = (span.abs() / 10.0).max(1e-12);
    let decimals = (-step.log10().floor()).clamp(0.0, 9.0) as usize;
    let s = format!("{v:.decimals$}");
    if s.trim_start_matches('-')
        .chars()
        .all(|c| c == '0' || c == '.')
    {
        "0".into()
    } else {
        s
    }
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

/// The legend of line panels: one entry per distinct non-empty name.
fn line_legend(panels: &[(&str, Vec<Series>)]) -> Vec<(Key, String)> {
    let mut items: Vec<(Key, String)> = Vec::new();
    for (_, series) in panels {
        for s in series {
            if s.name.is_empty() || items.iter().any(|(_, n)| *n == s.name) {
                continue;
            }
            items.push((
                Key::Line {
                    color: color(s.color),
                    light: s.light,
                },
                s.name.clone(),
            ));
        }
    }
    items
}

/// Several panels of line plots stacked vertically, sharing the x label,
/// with one legend for all of them below the panels (SVG text; `path` names
/// it in errors). `equal_axes`: the same scale on x and y (maps).
pub fn panels(
    path: &Path,
    title: &str,
    x_label: &str,
    panels: &[(&str, Vec<Series>)],
    equal_axes: bool,
) -> Result<String, CliError> {
    let width = 900u32;
    let legend = line_legend(panels);
    let lh = legend_height(&legend, width);
    let h = (260 * panels.len() as u32 + 40).max(400) + lh;
    render_svg(path, (width, h), |root| {
        let err = plot_err(path);
        let root = root.titled(title, ("sans-serif", 20)).map_err(&err)?;
        let (_, rh) = root.dim_in_pixel();
        let (charts, legend_area) = root.split_vertically(rh - lh);
        let areas = charts.split_evenly((panels.len(), 1));
        for (area, (ylab, series)) in areas.iter().zip(panels) {
            let ((x0, x1), (mut y0, mut y1)) = bounds(series);
            let (mut x0, mut x1) = (x0, x1);
            if equal_axes {
                // The same metres per pixel on both axes: widen the axis
                // whose span is the smaller at the plot's own size.
                let (w, h) = area.dim_in_pixel();
                let (pw, ph) = (
                    (w as f64 - 70.0 - 28.0).max(1.0),
                    (h as f64 - 40.0 - 16.0).max(1.0),
                );
                let scale = ((x1 - x0) / pw).max((y1 - y0) / ph);
                let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
                x0 = cx - scale * pw / 2.0;
                x1 = cx + scale * pw / 2.0;
                y0 = cy - scale * ph / 2.0;
                y1 = cy + scale * ph / 2.0;
            }
            let mut c = ChartBuilder::on(area)
                .margin(8)
                .margin_right(20)
                .x_label_area_size(40)
                .y_label_area_size(70)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(&err)?;
            let (xs, ys) = (x1 - x0, y1 - y0);
            c.configure_mesh()
                .x_desc(x_label)
                .y_desc(*ylab)
                .x_label_formatter(&|v| tick_label(*v, xs))
                .y_label_formatter(&|v| tick_label(*v, ys))
                .light_line_style(RGBColor(242, 242, 242))
                .label_style(("sans-serif", 13))
                .axis_desc_style(("sans-serif", 14))
                .draw()
                .map_err(&err)?;
            if y0 < 0.0 && y1 > 0.0 {
                c.draw_series(LineSeries::new([(x0, 0.0), (x1, 0.0)], BLACK.mix(0.4)))
                    .map_err(&err)?;
            }
            for s in series {
                let col = color(s.color);
                let style = if s.light {
                    col.mix(0.7).stroke_width(1)
                } else {
                    col.stroke_width(2)
                };
                let pts = s
                    .points
                    .iter()
                    .copied()
                    .filter(|(a, b)| a.is_finite() && b.is_finite());
                c.draw_series(LineSeries::new(pts, style)).map_err(&err)?;
            }
        }
        draw_legend(&legend_area, &legend).map_err(plot_err(path))?;
        Ok(())
    })
}

/// `b` minus `a` at `b`'s abscissae, `a` linearly interpolated (points of
/// `b` outside `a`'s span are left out). Both sorted by x.
pub fn difference(b: &[(f64, f64)], a: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut out = Vec::with_capacity(b.len());
    let mut j = 0;
    for &(x, yb) in b {
        while j + 1 < a.len() && a[j + 1].0 < x {
            j += 1;
        }
        if j + 1 >= a.len() {
            if let Some(&(xa, ya)) = a.last()
                && xa == x
            {
                out.push((x, yb - ya));
            }
            continue;
        }
        let (x0, y0) = a[j];
        let (x1, y1) = a[j + 1];
        if x < x0 || x > x1 {
            continue;
        }
        let ya = if x1 > x0 {
            y0 + (y1 - y0) * (x - x0) / (x1 - x0)
        } else {
            y0
        };
        out.push((x, yb - ya));
    }
    out
}

/// Whether two curves lie on top of each other at plot scale: their median
/// separation is under 3 % of the range the two span together.
pub fn curves_overlap(a: &[(f64, f64)], b: &[(f64, f64)]) -> bool {
    let d = difference(b, a);
    if d.is_empty() {
        return false;
    }
    let (lo, hi) = a
        .iter()
        .chain(b)
        .fold((f64::INFINITY, f64::NEG_INFINITY), |m, p| {
            (m.0.min(p.1), m.1.max(p.1))
        });
    let mut sep: Vec<f64> = d.iter().map(|p| p.1.abs()).collect();
    sep.sort_by(f64::total_cmp);
    sep[sep.len() / 2] < 0.03 * (hi - lo)
}

/// The panels of a without/with pair of curves: the two curves, and when
/// they lie on top of each other, a second panel with `with` minus
/// `without` (labelled `diff_label`), where the difference is visible.
pub fn with_difference<'a>(
    y_label: &'a str,
    diff_label: &'a str,
    without: Series,
    with: Series,
) -> Vec<(&'a str, Vec<Series>)> {
    let overlap = curves_overlap(&without.points, &with.points);
    let diff = overlap.then(|| Series {
        name: format!("{} minus {}", with.name, without.name),
        points: difference(&with.points, &without.points),
        color: 4,
        light: false,
    });
    let mut v = vec![(y_label, vec![without, with])];
    if let Some(d) = diff {
        v.push((diff_label, vec![d]));
    }
    v
}

/// The x axis of grouped bars: groups `0..n`, one tick (and label) at the
/// centre of each.
struct Groups(usize);

impl Ranged for Groups {
    type FormatOption = plotters::coord::ranged1d::DefaultFormatting;
    type ValueType = f64;
    fn map(&self, v: &f64, limit: (i32, i32)) -> i32 {
        let f = v / self.0.max(1) as f64;
        limit.0 + ((limit.1 - limit.0) as f64 * f).round() as i32
    }
    fn key_points<H: plotters::coord::ranged1d::KeyPointHint>(&self, _hint: H) -> Vec<f64> {
        (0..self.0).map(|i| i as f64 + 0.5).collect()
    }
    fn range(&self) -> std::ops::Range<f64> {
        0.0..self.0 as f64
    }
}

/// One series of grouped bars.
pub struct BarSeries {
    /// Legend label.
    pub name: String,
    /// One value per group.
    pub values: Vec<f64>,
    /// Half-widths of the 95 % confidence intervals (drawn as whiskers).
    pub ci95: Option<Vec<f64>>,
}

/// Where a reference value is drawn.
#[derive(Clone, Copy, Debug)]
pub enum RefAt {
    /// Across one bar (`group`, `series`).
    Bar(usize, usize),
    /// Across a whole group.
    Group(usize),
    /// Across the whole chart.
    All,
}

/// A set of reference values (one legend entry), e.g. the paper's.
pub struct RefSet {
    /// Legend label.
    pub name: String,
    /// Shape.
    pub marker: Marker,
    /// The values and where each goes.
    pub marks: Vec<(RefAt, f64)>,
}

/// Grouped bars: one labelled group per `labels` entry, one bar per series,
/// 95 % CI whiskers where the series has them, reference marks, and the
/// legend in a strip below the chart (SVG text; `path` names it in errors).
/// Group labels that would run into each other alternate between two rows;
/// where the values (bars and marks) span more than a factor of 30, the y
/// axis is logarithmic so that small reference values stay readable.
pub fn bars(
    path: &Path,
    title: &str,
    y_label: &str,
    labels: &[String],
    series: &[BarSeries],
    refs: &[RefSet],
) -> Result<String, CliError> {
    let n = labels.len().max(1);
    let width = 900u32;
    let longest = labels.iter().map(|l| l.chars().count()).max().unwrap_or(1);
    let group_px = (width as f64 - 110.0) / n as f64;
    let staggered = longest as f64 * 8.5 + 8.0 > group_px;
    let x_area = if staggered { 60 } else { 40 };
    let mut legend: Vec<(Key, String)> = series
        .iter()
        .enumerate()
        .map(|(i, s)| (Key::Fill(color(i)), s.name.clone()))
        .collect();
    if series.iter().any(|s| s.ci95.is_some()) {
        legend.push((Key::Whisker, "95 % confidence interval".into()));
    }
    for r in refs {
        legend.push((Key::Mark(r.marker), r.name.clone()));
    }
    let lh = legend_height(&legend, width);
    // The y range: bar tops with their whiskers, and the marks.
    let finite_pos = |v: &f64| v.is_finite() && *v > 0.0;
    let tops: Vec<f64> = series
        .iter()
        .flat_map(|s| {
            s.values.iter().enumerate().map(|(i, v)| {
                v + s
                    .ci95
                    .as_ref()
                    .and_then(|c| c.get(i))
                    .copied()
                    .unwrap_or(0.0)
            })
        })
        .chain(refs.iter().flat_map(|r| r.marks.iter().map(|m| m.1)))
        .filter(finite_pos)
        .collect();
    let lows: Vec<f64> = series
        .iter()
        .flat_map(|s| s.values.iter().copied())
        .chain(refs.iter().flat_map(|r| r.marks.iter().map(|m| m.1)))
        .filter(finite_pos)
        .collect();
    let ymax = tops.iter().copied().fold(0.0f64, f64::max);
    let ymin = lows.iter().copied().fold(f64::INFINITY, f64::min);
    let log = ymin.is_finite() && ymax > 30.0 * ymin;
    let layout = BarLayout {
        labels,
        series,
        refs,
        legend: &legend,
        legend_h: lh,
        x_area,
        staggered,
    };
    render_svg(path, (width, 440 + x_area + lh), |root| {
        let root = root
            .titled(title, ("sans-serif", 20))
            .map_err(plot_err(path))?;
        if log {
            let lo = 10f64.powf((ymin / 1.5).log10().floor());
            let hi = ymax * 1.5;
            draw_bars(
                path,
                &root,
                (lo..hi).log_scale(),
                (lo, hi, true),
                &format!("{y_label}, log scale"),
                &layout,
            )
        } else {
            draw_bars(
                path,
                &root,
                0f64..(ymax * 1.08).max(1e-9),
                (0.0, (ymax * 1.08).max(1e-9), false),
                y_label,
                &layout,
            )
        }
    })
}

/// What `bars` draws, whatever the y axis.
struct BarLayout<'a> {
    labels: &'a [String],
    series: &'a [BarSeries],
    refs: &'a [RefSet],
    legend: &'a [(Key, String)],
    legend_h: u32,
    x_area: u32,
    staggered: bool,
}

fn draw_bars<Y>(
    path: &Path,
    root: &Area<'_>,
    y: Y,
    (floor, span, log): (f64, f64, bool),
    y_label: &str,
    l: &BarLayout<'_>,
) -> Result<(), CliError>
where
    Y: AsRangedCoord<Value = f64>,
    Y::CoordDescType: ValueFormatter<f64>,
{
    let err = plot_err(path);
    let n = l.labels.len().max(1);
    let k = l.series.len().max(1) as f64;
    let (_, rh) = root.dim_in_pixel();
    let (chart, legend_area) = root.split_vertically(rh - l.legend_h);
    let mut c = ChartBuilder::on(&chart)
        .margin(10)
        .margin_right(20)
        .x_label_area_size(l.x_area)
        .y_label_area_size(70)
        .build_cartesian_2d(Groups(n), y)
        .map_err(&err)?;
    let y_fmt = |v: &f64| {
        if log {
            // 0.1, 1, 10, 100, ...: as many decimals as the value needs.
            let d = (-v.log10().floor()).clamp(0.0, 9.0) as usize;
            format!("{v:.d$}")
        } else {
            tick_label(*v, span)
        }
    };
    c.configure_mesh()
        .disable_x_mesh()
        .light_line_style(RGBColor(242, 242, 242))
        .x_label_formatter(&|_| String::new())
        .y_label_formatter(&y_fmt)
        .y_label_style(("sans-serif", 13))
        .axis_desc_style(("sans-serif", 14))
        .y_desc(y_label)
        .draw()
        .map_err(&err)?;
    // Group labels, centred under each group; alternate rows where they
    // would touch.
    let font =
        ("sans-serif", 15)
            .into_font()
            .color(&BLACK)
            .pos(plotters::style::text_anchor::Pos::new(
                plotters::style::text_anchor::HPos::Center,
                plotters::style::text_anchor::VPos::Top,
            ));
    for (g, label) in l.labels.iter().enumerate() {
        let dy = if l.staggered && g % 2 == 1 { 28 } else { 8 };
        let t = EmptyElement::at((g as f64 + 0.5, floor))
            + Text::new(label.clone(), (0, dy), font.clone());
        c.draw_series(std::iter::once(t)).map_err(&err)?;
    }
    let bar_x = |g: usize, s: usize| {
        let x0 = g as f64 + 0.1 + 0.8 * s as f64 / k;
        (x0, x0 + 0.8 / k)
    };
    for (si, s) in l.series.iter().enumerate() {
        let col = color(si);
        c.draw_series(
            s.values
                .iter()
                .enumerate()
                .filter(|v| v.1.is_finite() && *v.1 > floor)
                .map(|(g, v)| {
                    let (x0, x1) = bar_x(g, si);
                    Rectangle::new([(x0 + 0.01, floor), (x1 - 0.01, *v)], col.filled())
                }),
        )
        .map_err(&err)?;
    }
    // Whiskers on top of the bars.
    for (si, s) in l.series.iter().enumerate() {
        let Some(ci) = &s.ci95 else { continue };
        for (g, (v, h)) in s.values.iter().zip(ci).enumerate() {
            if !(v.is_finite() && h.is_finite()) {
                continue;
            }
            let (x0, x1) = bar_x(g, si);
            let xm = (x0 + x1) / 2.0;
            let cap = (x1 - x0) * 0.2;
            let (lo, hi) = ((v - h).max(floor), v + h);
            let st = RGBColor(60, 60, 60).stroke_width(1);
            for seg in [
                vec![(xm, lo), (xm, hi)],
                vec![(xm - cap, lo), (xm + cap, lo)],
                vec![(xm - cap, hi), (xm + cap, hi)],
            ] {
                c.draw_series(std::iter::once(PathElement::new(seg, st)))
                    .map_err(&err)?;
            }
        }
    }
    // Reference marks over everything.
    for r in l.refs {
        let ink = marker_ink(r.marker);
        for &(at, v) in &r.marks {
            if !(v.is_finite() && v > floor) {
                continue;
            }
            let (x0, x1) = match at {
                RefAt::Bar(g, s) => {
                    let (a, b) = bar_x(g, s);
                    (a - 0.02, b + 0.02)
                }
                RefAt::Group(g) => (g as f64 + 0.06, g as f64 + 0.94),
                RefAt::All => (0.0, n as f64),
            };
            let line = vec![(x0, v), (x1, v)];
            match r.marker {
                Marker::Paper => {
                    c.draw_series(std::iter::once(PathElement::new(line, ink.stroke_width(3))))
                        .map_err(&err)?;
                }
                Marker::Peer => {
                    c.draw_series(DashedLineSeries::new(line, 8, 5, ink.stroke_width(3)))
                        .map_err(&err)?;
                }
            }
            let m = EmptyElement::at(((x0 + x1) / 2.0, v))
                + Polygon::new(marker_shape(r.marker, (0, 0)), ink.filled());
            c.draw_series(std::iter::once(m)).map_err(&err)?;
        }
    }
    draw_legend(&legend_area, l.legend).map_err(plot_err(path))?;
    Ok(())
}

/// The E/N/U axis labels of per-axis bar charts.
pub fn axis_labels() -> Vec<String> {
    vec!["E".to_string(), "N".into(), "U".into()]
}

/// KF-GINS on drive_0708 fed the same degraded GNSS (position-only, every 3 s
/// with 2 m noise): E / N / U position RMS in metres (issue 17's table).
pub const KF_GINS_DRIVE0708_RMS: [f64; 3] = [3.44, 2.79, 1.17];
/// KF-GINS on drive_0708, 15 s off / 30 s on outages: RMS of the per-outage
/// maximum horizontal drift in metres (issue 17's table).
pub const KF_GINS_DRIVE0708_OUTAGE_H: f64 = 6.54;

/// The paper's column pair of a table (without, with its low-pass), for
/// reference marks: the values per axis and the legend label.
pub struct PaperRef<'a> {
    /// (without, with) per axis E, N, U.
    pub values: &'a [(f64, f64); 3],
    /// Legend label.
    pub name: String,
}

impl PaperRef<'static> {
    /// The paper's Table 1 (INS, without and with its low-pass).
    pub fn table1() -> Self {
        Self {
            values: &kestrel_sim::experiments::PAPER_TABLE1,
            name: "paper's Table 1 (INS / LP-INS)".into(),
        }
    }

    /// The paper's Table 2 (GPS/INS, without and with its low-pass).
    pub fn table2() -> Self {
        Self {
            values: &kestrel_sim::experiments::PAPER_TABLE2,
            name: "paper's Table 2 (GPS/INS / LP)".into(),
        }
    }
}

/// Per-axis RMS bars of a without/with comparison (mean over its runs, with
/// 95 % CI whiskers), the paper's values marked on the matching bars.
pub fn comparison_bars(
    path: &Path,
    c: &kestrel_sim::experiments::Comparison,
    paper: Option<PaperRef<'_>>,
) -> Result<String, CliError> {
    let refs: Vec<RefSet> = paper
        .into_iter()
        .map(|p| RefSet {
            name: p.name,
            marker: Marker::Paper,
            marks: (0..3)
                .flat_map(|i| {
                    [
                        (RefAt::Bar(i, 0), p.values[i].0),
                        (RefAt::Bar(i, 1), p.values[i].1),
                    ]
                })
                .collect(),
        })
        .collect();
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
            BarSeries {
                name: "none".into(),
                values: c.without.rms.mean.as_slice().to_vec(),
                ci95: Some(c.without.rms.ci95.as_slice().to_vec()),
            },
            BarSeries {
                name: c.prefilter.clone(),
                values: c.with.rms.mean.as_slice().to_vec(),
                ci95: Some(c.with.rms.ci95.as_slice().to_vec()),
            },
        ],
        &refs,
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The y of every `<text>` element whose content is exactly `s`.
    fn text_ys(svg: &str, s: &str) -> Vec<f64> {
        svg.split("<text")
            .skip(1)
            .filter(|t| {
                t.split_once('>')
                    .and_then(|(_, r)| r.split_once("</text>"))
                    .is_some_and(|(c, _)| c.trim() == s)
            })
            .filter_map(|t| {
                let y = t.split("y=\"").nth(1)?.split('"').next()?;
                y.parse().ok()
            })
            .collect()
    }

    #[test]
    fn every_bar_group_is_labelled_and_the_legend_sits_below_the_bars() {
        let svg = bars(
            Path::new("t.svg"),
            "t",
            "RMS [m]",
            &axis_labels(),
            &[
                BarSeries {
                    name: "none".into(),
                    values: vec![2.0, 1.7, 1.2],
                    ci95: Some(vec![0.2, 0.2, 0.1]),
                },
                BarSeries {
                    name: "butter:2:10".into(),
                    values: vec![1.9, 1.7, 1.2],
                    ci95: Some(vec![0.2, 0.2, 0.1]),
                },
            ],
            &[],
        )
        .expect("renders");
        let ys: Vec<f64> = ["E", "N", "U"]
            .iter()
            .map(|l| {
                let y = text_ys(&svg, l);
                assert_eq!(y.len(), 1, "group {l} labelled once: {y:?}");
                y[0]
            })
            .collect();
        // One row (three short labels fit side by side).
        assert!(ys.iter().all(|y| (y - ys[0]).abs() < 1e-9), "{ys:?}");
        let legend = text_ys(&svg, "none");
        assert_eq!(legend.len(), 1);
        assert!(legend[0] > ys[0] + 10.0, "legend below the axis labels");
        assert!(text_ys(&svg, "95 % confidence interval").len() == 1);
    }

    #[test]
    fn difference_interpolates_and_overlap_is_detected() {
        let a = vec![(0.0, 1.0), (1.0, 2.0), (2.0, 3.0)];
        let b = vec![(0.5, 1.6), (1.5, 2.4)];
        let d = difference(&b, &a);
        assert_eq!(d.len(), 2);
        assert!((d[0].1 - 0.1).abs() < 1e-12 && (d[1].1 + 0.1).abs() < 1e-12);
        let near: Vec<(f64, f64)> = a.iter().map(|p| (p.0, p.1 + 0.01)).collect();
        assert!(curves_overlap(&a, &near));
        let far: Vec<(f64, f64)> = a.iter().map(|p| (p.0, p.1 + 1.0)).collect();
        assert!(!curves_overlap(&a, &far));
    }

    #[test]
    fn tick_labels_have_the_decimals_their_spacing_needs() {
        assert_eq!(tick_label(-0.000_01, 0.3), "0");
        assert_eq!(tick_label(0.05, 0.3), "0.05");
        assert_eq!(tick_label(250.0, 1600.0), "250");
        assert_eq!(tick_label(2.5, 3.0), "2.5");
    }
}
