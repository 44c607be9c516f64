//! SVG plots (plotters).

use std::path::Path;

use plotters::prelude::*;

use crate::CliError;
use crate::response_cmd::Point;

fn plot_err<E: std::fmt::Display>(path: &Path) -> impl Fn(E) -> CliError + '_ {
    move |e| CliError(format!("cannot write plot {}: {e}", path.display()))
}

/// Write the SVG to a temporary name and rename it into place, so a failed
/// run never leaves a half-written file that looks complete.
fn with_temp_svg(
    path: &Path,
    size: (u32, u32),
    draw: impl FnOnce(&DrawingArea<SVGBackend<'_>, plotters::coord::Shift>) -> Result<(), CliError>,
) -> Result<(), CliError> {
    let tmp = path.with_extension("svg.part");
    {
        let root = SVGBackend::new(&tmp, size).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err(path))?;
        draw(&root)?;
        root.present().map_err(plot_err(path))?;
    }
    std::fs::rename(&tmp, path).map_err(plot_err(path))
}

/// Bode plot: magnitude in dB and group delay in samples against frequency.
pub fn bode(path: &Path, title: &str, fs: f64, pts: &[Point]) -> Result<(), CliError> {
    with_temp_svg(path, (800, 640), |root| {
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
