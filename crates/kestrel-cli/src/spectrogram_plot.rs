//! The spectrogram plot of `kestrel analyze`: time on x, frequency on y, PSD
//! in dB as colour (viridis), with the prefilter's cutoff, the bands found
//! and the standstill windows drawn on it.
//!
//! The colour field is one PNG image (one pixel per window and bin) embedded
//! in the SVG, so a 10-minute recording gives a file of tens of kilobytes
//! rather than tens of thousands of rectangles; axes, labels and marks are
//! ordinary SVG drawn by plotters.

use std::path::Path;

use kestrel_nav::sensor_noise::{Segment, VibrationBand};
use kestrel_signal::vibration::Spectrogram;
use plotters::prelude::*;

use crate::CliError;

/// Viridis at nine stops.
const VIRIDIS: [(u8, u8, u8); 9] = [
    (68, 1, 84),
    (71, 44, 122),
    (59, 81, 139),
    (44, 113, 142),
    (33, 144, 141),
    (39, 173, 129),
    (92, 200, 99),
    (170, 220, 50),
    (253, 231, 37),
];

/// The colour of `u` in 0..=1.
fn viridis(u: f64) -> (u8, u8, u8) {
    let u = if u.is_finite() {
        u.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = u * (VIRIDIS.len() - 1) as f64;
    let i = (x.floor() as usize).min(VIRIDIS.len() - 2);
    let w = x - i as f64;
    let (a, b) = (VIRIDIS[i], VIRIDIS[i + 1]);
    let mix = |p: u8, q: u8| (p as f64 + w * (q as f64 - p as f64)).round() as u8;
    (mix(a.0, b.0), mix(a.1, b.1), mix(a.2, b.2))
}

/// CRC-32 (ISO 3309, as PNG uses it).
fn crc32(data: &[u8]) -> u32 {
    let mut c = 0xffff_ffffu32;
    for &b in data {
        c ^= b as u32;
        for _ in 0..8 {
            c = if c & 1 != 0 {
                0xedb8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
        }
    }
    !c
}

/// An 8-bit RGB PNG (zlib stream of stored deflate blocks: no compression,
/// which is fine at a pixel per spectrogram cell).
fn png_rgb(width: usize, height: usize, rgb: &[u8]) -> Vec<u8> {
    let mut raw = Vec::with_capacity(height * (3 * width + 1));
    for row in rgb.chunks(3 * width) {
        raw.push(0); // filter: none
        raw.extend_from_slice(row);
    }
    let mut z = vec![0x78, 0x01];
    let blocks: Vec<&[u8]> = raw.chunks(65_535).collect();
    for (i, b) in blocks.iter().enumerate() {
        z.push(u8::from(i + 1 == blocks.len()));
        let len = b.len() as u16;
        z.extend_from_slice(&len.to_le_bytes());
        z.extend_from_slice(&(!len).to_le_bytes());
        z.extend_from_slice(b);
    }
    let (mut a, mut b) = (1u32, 0u32);
    for &x in &raw {
        a = (a + x as u32) % 65_521;
        b = (b + a) % 65_521;
    }
    z.extend_from_slice(&((b << 16) | a).to_be_bytes());
    let mut out = vec![0x89, b'P', b'N', b'G', 0x0d, 0x0a, 0x1a, 0x0a];
    let mut chunk = |kind: &[u8; 4], data: &[u8]| {
        out.extend_from_slice(&(data.len() as u32).to_be_bytes());
        let mut body = kind.to_vec();
        body.extend_from_slice(data);
        out.extend_from_slice(&body);
        out.extend_from_slice(&crc32(&body).to_be_bytes());
    };
    let mut ihdr = Vec::new();
    ihdr.extend_from_slice(&(width as u32).to_be_bytes());
    ihdr.extend_from_slice(&(height as u32).to_be_bytes());
    ihdr.extend_from_slice(&[8, 2, 0, 0, 0]);
    chunk(b"IHDR", &ihdr);
    chunk(b"IDAT", &z);
    chunk(b"IEND", &[]);
    out
}

/// Standard base64 with padding.
fn base64(data: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::with_capacity(data.len().div_ceil(3) * 4);
    for c in data.chunks(3) {
        let n = (c[0] as u32) << 16
            | (*c.get(1).unwrap_or(&0) as u32) << 8
            | *c.get(2).unwrap_or(&0) as u32;
        for k in 0..4 {
            if k <= c.len() {
                s.push(A[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                s.push('=');
            }
        }
    }
    s
}

/// Percentile `q` (0..=1) of `v` (sorted in place).
fn percentile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v.get(((v.len().saturating_sub(1)) as f64 * q).round() as usize)
        .copied()
        .unwrap_or(0.0)
}

/// Width in pixels of a [`tag`] for `text` (13 px sans-serif, generously).
fn tag_width(text: &str) -> i32 {
    7 * text.chars().count() as i32 + 6
}

/// The chart of a spectrogram: time and frequency, linear.
type Chart<'a, 'b> = ChartContext<
    'a,
    SVGBackend<'b>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// Draw `text` on a dark box whose top-left corner is `offset` pixels from
/// the data point `at`: readable over any colour of the spectrogram.
fn draw_tag(
    c: &mut Chart<'_, '_>,
    at: (f64, f64),
    offset: (i32, i32),
    text: String,
    col: RGBColor,
) -> Result<(), String> {
    let (dx, dy) = offset;
    let w = tag_width(&text);
    c.draw_series(std::iter::once(
        EmptyElement::at(at)
            + Rectangle::new(
                [(dx, dy), (dx + w, dy + 17)],
                RGBColor(0, 0, 0).mix(0.75).filled(),
            )
            + Text::new(
                text,
                (dx + 3, dy + 2),
                ("sans-serif", 13).into_font().color(&col),
            ),
    ))
    .map(|_| ())
    .map_err(|e| e.to_string())
}

/// What to draw on one channel's spectrogram.
pub struct SpectrogramPlot<'a> {
    /// Channel name, for the title.
    pub channel: &'a str,
    /// Unit of the channel's samples, for the colour scale.
    pub unit: &'a str,
    /// The spectrogram.
    pub spec: &'a Spectrogram,
    /// Segment of each window.
    pub segments: &'a [Option<Segment>],
    /// The bands of this channel.
    pub bands: Vec<&'a VibrationBand>,
    /// A horizontal line: (frequency Hz, label).
    pub cutoff: Option<(f64, String)>,
}

/// The SVG text of a spectrogram plot; `path` names it in errors.
pub fn spectrogram_svg(path: &Path, p: &SpectrogramPlot) -> Result<String, CliError> {
    let err =
        |e: &dyn std::fmt::Display| CliError(format!("cannot write plot {}: {e}", path.display()));
    let s = p.spec;
    let (nw, nb) = (s.windows(), s.freqs.len());
    if nw == 0 || nb < 2 {
        return Err(CliError(format!(
            "cannot write plot {}: the spectrogram is empty",
            path.display()
        )));
    }
    let db: Vec<f64> = s
        .density
        .iter()
        .map(|v| 10.0 * v.max(1e-300).log10())
        .collect();
    let mut vals: Vec<f64> = (0..nw)
        .flat_map(|k| db[k * nb + 1..(k + 1) * nb].iter().copied())
        .collect();
    let lo = percentile(&mut vals, 0.05);
    let hi = percentile(&mut vals, 0.997).max(lo + 1.0);
    let mut rgb = Vec::with_capacity(nw * nb * 3);
    for row in (0..nb).rev() {
        for k in 0..nw {
            let (r, g, b) = viridis((db[k * nb + row] - lo) / (hi - lo));
            rgb.extend_from_slice(&[r, g, b]);
        }
    }
    let png = base64(&png_rgb(nw, nb, &rgb));
    let half = s.step_s / 2.0;
    let (x0, x1) = (s.times[0] - half, s.times[nw - 1] + half);
    let fmax = s.freqs[nb - 1];
    let df = s.df();
    let (y0, y1) = (-df / 2.0, fmax + df / 2.0);
    let mut svg = String::new();
    let area_px;
    {
        let root = SVGBackend::with_string(&mut svg, (1150, 480)).into_drawing_area();
        root.fill(&WHITE).map_err(|e| err(&e))?;
        let (main, bar) = root.split_horizontally(1010);
        let mut c = ChartBuilder::on(&main)
            .caption(
                format!(
                    "spectrogram of {} ({:.0} s windows every {:.1} s, {:.2} Hz bins)",
                    p.channel, s.window_s, s.step_s, df
                ),
                ("sans-serif", 18),
            )
            .margin(10)
            .x_label_area_size(40)
            .y_label_area_size(55)
            .build_cartesian_2d(x0..x1, y0..y1)
            .map_err(|e| err(&e))?;
        c.configure_mesh()
            .disable_mesh()
            .x_desc("time [s from the first sample]   (top strip: light grey standstill, dark grey partly static)")
            .y_desc("frequency [Hz]")
            .draw()
            .map_err(|e| err(&e))?;
        area_px = c.plotting_area().get_pixel_range();
        // Standstill windows: a grey strip along the top edge.
        let strip = (y1 - y0) * 0.025;
        c.draw_series(p.segments.iter().enumerate().filter_map(|(k, sg)| {
            let t = *s.times.get(k)?;
            let col = match sg {
                Some(Segment::Standstill) => RGBColor(200, 200, 200),
                Some(Segment::Motion) => return None,
                None => RGBColor(120, 120, 120),
            };
            Some(Rectangle::new(
                [(t - half, y1 - strip), (t + half, y1)],
                col.filled(),
            ))
        }))
        .map_err(|e| err(&e))?;
        // Labels in pixels, each moved up until it overlaps none placed before.
        let mut placed: Vec<(i32, i32, i32, i32)> = Vec::new();
        for b in &p.bands {
            let band = &b.band;
            let col = match b.segment {
                Segment::Standstill => RGBColor(255, 255, 255),
                Segment::Motion => RGBColor(255, 140, 140),
            };
            c.draw_series(std::iter::once(Rectangle::new(
                [
                    (band.span_s.0 - s.window_s / 2.0, band.f_low_hz),
                    (band.span_s.1 + s.window_s / 2.0, band.f_high_hz),
                ],
                col.stroke_width(1),
            )))
            .map_err(|e| err(&e))?;
            let kind = band.kind.as_str();
            let label = match band.harmonic {
                Some(k) => format!("{kind} {:.1} Hz (x{k})", band.f_peak_hz),
                None => format!(
                    "{kind} {:.1}-{:.1} Hz ({})",
                    band.f_low_hz,
                    band.f_high_hz,
                    b.segment.as_str()
                ),
            };
            let at = ((band.span_s.0 - s.window_s / 2.0).max(x0), band.f_high_hz);
            let (px, py) = c.as_coord_spec().translate(&at);
            let w = tag_width(&label);
            let mut dy = -19;
            while placed
                .iter()
                .any(|r| px < r.2 && px + w > r.0 && py + dy < r.3 && py + dy + 17 > r.1)
            {
                dy -= 19;
            }
            placed.push((px, py + dy, px + w, py + dy + 17));
            draw_tag(&mut c, at, (0, dy), label, col).map_err(|e| err(&e))?;
        }
        if let Some((fc, label)) = &p.cutoff
            && *fc > y0
            && *fc < y1
        {
            let col = RGBColor(255, 255, 255);
            let n = 60;
            c.draw_series((0..n).step_by(2).map(|i| {
                let xa = x0 + (x1 - x0) * i as f64 / n as f64;
                let xb = x0 + (x1 - x0) * (i + 1) as f64 / n as f64;
                PathElement::new(vec![(xa, *fc), (xb, *fc)], col.stroke_width(2))
            }))
            .map_err(|e| err(&e))?;
            let at = (x1 - (x1 - x0) * 0.01, fc + (y1 - y0) * 0.05);
            // Right-aligned at `at`.
            let dx = -tag_width(label);
            draw_tag(&mut c, at, (dx, 0), label.clone(), col).map_err(|e| err(&e))?;
        }
        // Colour bar, its unit above it.
        bar.draw(&Text::new(
            format!("PSD [dB re 1 ({})^2/Hz]", p.unit),
            (0, 14),
            ("sans-serif", 12),
        ))
        .map_err(|e| err(&e))?;
        let mut cb = ChartBuilder::on(&bar)
            .margin_top(40)
            .margin_bottom(50)
            .margin_left(10)
            .margin_right(60)
            .y_label_area_size(0)
            .right_y_label_area_size(45)
            .build_cartesian_2d(0.0..1.0, lo..hi)
            .map_err(|e| err(&e))?;
        cb.configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_label_style(("sans-serif", 12))
            .y_label_formatter(&|v| format!("{v:.0}"))
            .draw()
            .map_err(|e| err(&e))?;
        let steps = 64;
        cb.draw_series((0..steps).map(|i| {
            let a = lo + (hi - lo) * i as f64 / steps as f64;
            let b = lo + (hi - lo) * (i + 1) as f64 / steps as f64;
            let (r, g, bl) = viridis((i as f64 + 0.5) / steps as f64);
            Rectangle::new([(0.0, a), (1.0, b)], RGBColor(r, g, bl).filled())
        }))
        .map_err(|e| err(&e))?;
        root.present().map_err(|e| err(&e))?;
    }
    let (xr, yr) = area_px;
    let image = format!(
        "<image x=\"{}\" y=\"{}\" width=\"{}\" height=\"{}\" preserveAspectRatio=\"none\" \
         style=\"image-rendering:pixelated\" href=\"data:image/png;base64,{png}\"/>\n",
        xr.start,
        yr.start,
        xr.end - xr.start,
        yr.end - yr.start
    );
    // Under everything but the white background: after the first element
    // that follows the <svg> tag.
    let at = svg
        .find("<svg")
        .and_then(|i| svg[i..].find('>').map(|j| i + j + 1))
        .and_then(|i| svg[i..].find("/>").map(|j| i + j + 2))
        .unwrap_or(0);
    svg.insert_str(at, &format!("\n{image}"));
    Ok(svg)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc_and_base64_match_their_standard_vectors() {
        // RFC 1952 / PNG check value of "123456789"; RFC 4648 test vectors.
        assert_eq!(crc32(b"123456789"), 0xcbf4_3926);
        assert_eq!(base64(b""), "");
        assert_eq!(base64(b"f"), "Zg==");
        assert_eq!(base64(b"fo"), "Zm8=");
        assert_eq!(base64(b"foobar"), "Zm9vYmFy");
    }

    #[test]
    fn png_has_the_layout_a_decoder_expects() {
        let png = png_rgb(2, 1, &[255, 0, 0, 0, 255, 0]);
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
        assert_eq!(&png[12..16], b"IHDR");
        assert_eq!(u32::from_be_bytes([png[16], png[17], png[18], png[19]]), 2);
        // zlib stream: stored block of 7 bytes (filter byte + 2 pixels).
        let idat = png.windows(4).position(|w| w == b"IDAT").expect("IDAT");
        assert_eq!(&png[idat + 4..idat + 7], &[0x78, 0x01, 0x01]);
        assert_eq!(u16::from_le_bytes([png[idat + 7], png[idat + 8]]), 7);
        assert!(png.ends_with(&[0xae, 0x42, 0x60, 0x82]), "IEND CRC");
    }

    #[test]
    fn viridis_ends_and_clamps() {
        assert_eq!(viridis(0.0), VIRIDIS[0]);
        assert_eq!(viridis(1.0), VIRIDIS[8]);
        assert_eq!(viridis(7.0), VIRIDIS[8]);
        assert_eq!(viridis(f64::NAN), VIRIDIS[0]);
    }
}
