//! Any IMU CSV with a header line: the time, gyro and accelerometer columns
//! are chosen by their header names, not their positions, so files with
//! extra or reordered columns read the same.
//!
//! - Separator: taken from the header line: `,` if it has one, else `;`,
//!   else a tab, else runs of spaces.
//! - Lines starting with `#` and blank lines are skipped (and counted) anywhere;
//!   the first other line is the header. Header names are trimmed and may be
//!   quoted (`"gx"`).
//! - Values are returned as the file has them (sensor axes, the file's
//!   units); time is multiplied by `time_scale` to give seconds. The set-up
//!   ([`crate::setup`]) converts axes and units.
//! - Time must increase strictly; a malformed line is an error naming the
//!   file, the line and the column.

use std::path::Path;

use nalgebra::Vector3;

use super::{SensorSample, check_time, parse_err, read_text, shorten, shorten_to};
use crate::error::NavError;

/// Which header names hold which quantity.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NamedColumns {
    /// The time column.
    pub t: String,
    /// The gyro x, y, z columns (sensor axes).
    pub gyro: [String; 3],
    /// The accelerometer x, y, z columns (sensor axes).
    pub accel: [String; 3],
}

/// What the reader found.
#[derive(Debug, Clone, PartialEq)]
pub struct NamedCsv {
    /// Samples in the file's axes and units, time in seconds.
    pub samples: Vec<SensorSample>,
    /// Blank and comment lines skipped.
    pub skipped_lines: usize,
}

fn split(line: &str, sep: Option<char>) -> Vec<&str> {
    match sep {
        Some(c) => line.split(c).map(str::trim).collect(),
        None => line.split_whitespace().collect(),
    }
}

/// Parse CSV text (`path` only names the source in errors).
pub fn parse(
    path: &Path,
    text: &str,
    cols: &NamedColumns,
    time_scale: f64,
) -> Result<NamedCsv, NavError> {
    let mut lines = text.lines().enumerate();
    let mut skipped = 0;
    let (header_line, header) = loop {
        match lines.next() {
            Some((_, l)) if l.trim().is_empty() || l.trim_start().starts_with('#') => skipped += 1,
            Some((i, l)) => break (i + 1, l),
            None => return Err(parse_err(path, 1, "no header line (empty file)")),
        }
    };
    let sep = [',', ';', '\t'].into_iter().find(|c| header.contains(*c));
    let names: Vec<String> = split(header, sep)
        .into_iter()
        .map(|n| n.trim_matches('"').to_string())
        .collect();
    let wanted: [&str; 7] = [
        &cols.t,
        &cols.gyro[0],
        &cols.gyro[1],
        &cols.gyro[2],
        &cols.accel[0],
        &cols.accel[1],
        &cols.accel[2],
    ];
    let mut idx = [0usize; 7];
    for (k, w) in wanted.iter().enumerate() {
        idx[k] = names.iter().position(|n| n == w).ok_or_else(|| {
            parse_err(
                path,
                header_line,
                format!(
                    "no column named '{}' in the header (columns: {})",
                    shorten(w),
                    shorten_to(&names.join(", "), 200)
                ),
            )
        })?;
    }
    let mut out: Vec<SensorSample> = Vec::new();
    for (i, raw) in lines {
        let line = i + 1;
        let s = raw.trim();
        if s.is_empty() || s.starts_with('#') {
            skipped += 1;
            continue;
        }
        let f = split(s, sep);
        if f.len() != names.len() {
            return Err(parse_err(
                path,
                line,
                format!(
                    "expected {} columns as in the header, found {} (truncated line?)",
                    names.len(),
                    f.len()
                ),
            ));
        }
        let mut v = [0.0; 7];
        for (k, &c) in idx.iter().enumerate() {
            let x: f64 = f[c].trim_matches('"').parse().map_err(|_| {
                parse_err(
                    path,
                    line,
                    format!(
                        "column {} ({}): '{}' is not a number",
                        c + 1,
                        shorten(wanted[k]),
                        shorten(f[c])
                    ),
                )
            })?;
            if !x.is_finite() {
                return Err(parse_err(
                    path,
                    line,
                    format!(
                        "column {} ({}): {x} is not finite",
                        c + 1,
                        shorten(wanted[k])
                    ),
                ));
            }
            v[k] = x;
        }
        let t = v[0] * time_scale;
        check_time(path, line, out.last().map(|s| s.t), t)?;
        out.push(SensorSample {
            t,
            gyro: Vector3::new(v[1], v[2], v[3]),
            accel: Vector3::new(v[4], v[5], v[6]),
        });
    }
    if out.len() < 2 {
        return Err(parse_err(
            path,
            header_line + 1,
            "fewer than two data lines after the header",
        ));
    }
    Ok(NamedCsv {
        samples: out,
        skipped_lines: skipped,
    })
}

/// Read a named-column CSV file.
pub fn read(path: &Path, cols: &NamedColumns, time_scale: f64) -> Result<NamedCsv, NavError> {
    parse(path, &read_text(path)?, cols, time_scale)
}
