//! Readers and writers of IMU, GNSS and solution files.
//!
//! Every reader reports malformed lines with file and 1-based line number,
//! rejects non-finite values, and detects non-increasing or duplicated
//! timestamps instead of silently using them.
//!
//! | format | module | content |
//! |---|---|---|
//! | kestrel CSV | [`kestrel_csv`] | IMU, GNSS and truth, header line, SI units, ENU / RFU |
//! | RTKLIB `.pos` | [`rtklib`] | GNSS solutions (date/time GPST) |
//! | drive_0708 | [`drive0708`] | raw IMU csv + RTKLIB `.tag` time tags |
//! | KF-GINS | [`kfgins`] | IMU increments file (FRD) and GNSS file |

pub mod drive0708;
pub mod kestrel_csv;
pub mod kfgins;
pub mod rtklib;

use std::path::Path;

use crate::error::NavError;

pub(crate) fn read_text(path: &Path) -> Result<String, NavError> {
    std::fs::read_to_string(path).map_err(|source| NavError::Io {
        path: path.to_path_buf(),
        source,
    })
}

pub(crate) fn parse_err(path: &Path, line: usize, message: impl Into<String>) -> NavError {
    NavError::Parse {
        path: path.to_path_buf(),
        line,
        message: message.into(),
    }
}

/// Parse `fields` as finite numbers, naming the column on failure.
pub(crate) fn numbers(
    path: &Path,
    line: usize,
    fields: &[&str],
    names: &[&str],
) -> Result<Vec<f64>, NavError> {
    let mut out = vec![0.0; fields.len()];
    numbers_into(path, line, fields, names, &mut out)?;
    Ok(out)
}

/// [`numbers`] into `out` (as long as `fields`), without allocating.
pub(crate) fn numbers_into(
    path: &Path,
    line: usize,
    fields: &[&str],
    names: &[&str],
    out: &mut [f64],
) -> Result<(), NavError> {
    for (i, (f, o)) in fields.iter().zip(out.iter_mut()).enumerate() {
        let name = names.get(i).copied().unwrap_or("value");
        let v: f64 = f.trim().parse().map_err(|_| {
            parse_err(
                path,
                line,
                format!("column {} ({name}): '{}' is not a number", i + 1, f.trim()),
            )
        })?;
        if !v.is_finite() {
            return Err(parse_err(
                path,
                line,
                format!("column {} ({name}): {v} is not finite", i + 1),
            ));
        }
        *o = v;
    }
    Ok(())
}

/// Check that a new timestamp increases strictly.
pub(crate) fn check_time(
    path: &Path,
    line: usize,
    prev: Option<f64>,
    t: f64,
) -> Result<(), NavError> {
    if let Some(p) = prev {
        if t == p {
            return Err(parse_err(path, line, format!("duplicated timestamp {t}")));
        }
        if t < p {
            return Err(parse_err(
                path,
                line,
                format!("time goes backwards: {t} after {p}"),
            ));
        }
    }
    Ok(())
}

/// Seconds since 1970-01-01 of a civil date and time in the same time scale
/// (no leap seconds: GPST in, GPST out).
pub fn civil_to_seconds(y: i64, mo: i64, d: i64, hh: i64, mm: i64, ss: f64) -> f64 {
    // Days from civil (Howard Hinnant's algorithm).
    let y = if mo <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (mo + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    let days = era * 146_097 + doe - 719_468;
    days as f64 * 86_400.0 + (hh * 3600 + mm * 60) as f64 + ss
}
