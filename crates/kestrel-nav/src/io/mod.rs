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
//! | logger | [`logger`] | raw IMU csv + RTKLIB `.tag` time tags (sensor axes, g, deg/s) |
//! | drive_0708 | [`drive0708`] | the bundled drive through its set-up file |
//! | KF-GINS | [`kfgins`] | IMU increments file (FRD) and GNSS file |
//! | named columns | [`named_csv`] | any IMU CSV with a header, columns chosen by name |
//!
//! Every GNSS reader also checks positions (finite, `|lat| <= 90` deg,
//! `|lon| <= 180` deg, height within [`HEIGHT_RANGE_M`]) and raises standard
//! deviations below [`SIGMA_FLOOR_M`] (zero included) to it, counting the
//! fixes so raised ([`GnssFile::floored`], [`rtklib::PosEpoch::floored`]);
//! a negative standard deviation is an error.
//!
//! Readers of raw formats ([`logger`], [`named_csv`], [`kfgins::read_imu_raw`])
//! return [`SensorSample`]s in the file's own axes and units; a set-up file
//! ([`crate::setup`]) converts them to body right-forward-up, SI and GNSS time.

pub mod drive0708;
pub mod kestrel_csv;
pub mod kfgins;
pub mod logger;
pub mod named_csv;
pub mod rtklib;

use std::path::Path;

use nalgebra::Vector3;

use crate::error::NavError;
use crate::integrator::GnssFix;

/// The smallest standard deviation (m for positions, m/s for velocities) a
/// GNSS reader passes on: smaller ones, zero included, are raised to it and
/// the fix is counted as floored (the navigator refuses a sigma <= 0). The
/// RTKLIB `.pos` files write 4 decimals, so a sigma of 0 there means "below
/// 0.5 mm". The set-up's `gnss.sigma_floor_m` (default 0.01 m) applies on
/// top of this.
pub const SIGMA_FLOOR_M: f64 = 1e-3;

/// Ellipsoidal heights (m) the GNSS readers accept: from the Dead Sea shore
/// with margin to well above any aircraft (a larger value is a unit or
/// column error).
pub const HEIGHT_RANGE_M: (f64, f64) = (-1000.0, 1e5);

/// GNSS fixes as a reader returns them, with what it changed.
#[derive(Debug, Clone, PartialEq)]
pub struct GnssFile {
    /// The fixes in file order.
    pub fixes: Vec<GnssFix>,
    /// Fixes with a standard deviation raised to [`SIGMA_FLOOR_M`].
    pub floored: usize,
}

/// Check a position read from `line`: all finite, `|lat| <= 90` deg,
/// `|lon| <= 180` deg, height within [`HEIGHT_RANGE_M`].
pub(crate) fn check_position(
    path: &Path,
    line: usize,
    lat_deg: f64,
    lon_deg: f64,
    h: f64,
) -> Result<(), NavError> {
    if !(lat_deg.abs() <= 90.0) {
        return Err(parse_err(
            path,
            line,
            format!("latitude {lat_deg} deg out of range (|lat| <= 90)"),
        ));
    }
    if !(lon_deg.abs() <= 180.0) {
        return Err(parse_err(
            path,
            line,
            format!("longitude {lon_deg} deg out of range (|lon| <= 180)"),
        ));
    }
    let (lo, hi) = HEIGHT_RANGE_M;
    if !(lo..=hi).contains(&h) {
        return Err(parse_err(
            path,
            line,
            format!("height {h} m out of range ({lo} to {hi} m)"),
        ));
    }
    Ok(())
}

/// Floor standard deviations at [`SIGMA_FLOOR_M`]; `names` name them in
/// the error for a negative or non-finite one. Returns the floored values
/// and whether any was raised.
pub(crate) fn floor_sigmas(
    path: &Path,
    line: usize,
    names: [&str; 3],
    v: Vector3<f64>,
) -> Result<(Vector3<f64>, bool), NavError> {
    let mut raised = false;
    let mut out = v;
    for (k, s) in out.iter_mut().enumerate() {
        if !(*s >= 0.0 && s.is_finite()) {
            return Err(parse_err(
                path,
                line,
                format!(
                    "{}: standard deviation {s} must be finite and >= 0",
                    names[k]
                ),
            ));
        }
        if *s < SIGMA_FLOOR_M {
            *s = SIGMA_FLOOR_M;
            raised = true;
        }
    }
    Ok((out, raised))
}

/// One IMU sample as a file holds it: time in the file's scale, gyro and
/// accelerometer triads in the sensor's own axes and the file's units
/// (see the reader for which).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorSample {
    /// Time (the file's time base and unit converted to seconds).
    pub t: f64,
    /// Angular rate, sensor axes, file units.
    pub gyro: Vector3<f64>,
    /// Specific force, sensor axes, file units.
    pub accel: Vector3<f64>,
}

/// The GNSS file formats that [`sniff_gnss`] tells apart.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GnssFileKind {
    /// RTKLIB `.pos`.
    Rtklib,
    /// The kestrel GNSS CSV.
    Kestrel,
    /// A KF-GINS GNSS file.
    Kfgins,
}

/// Recognise a GNSS file from its first non-empty line: `%` or a
/// `YYYY/MM/DD` date first is RTKLIB, a `t,` header or one with a
/// `lat_deg` column (the kestrel columns in any order) is kestrel, anything
/// else is read as KF-GINS. `None` for an empty file.
pub fn sniff_gnss(text: &str) -> Option<GnssFileKind> {
    let first = text.lines().map(str::trim).find(|l| !l.is_empty())?;
    Some(
        if first.starts_with('%')
            || first
                .split_whitespace()
                .next()
                .is_some_and(|t| t.contains('/'))
        {
            GnssFileKind::Rtklib
        } else if first.starts_with("t,") || first.split(',').any(|c| c.trim() == "lat_deg") {
            GnssFileKind::Kestrel
        } else {
            GnssFileKind::Kfgins
        },
    )
}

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
        *o = number(path, line, i, names.get(i).copied().unwrap_or("value"), f)?;
    }
    Ok(())
}

/// Parse the field of 0-based column `col` named `name` as a finite number.
pub(crate) fn number(
    path: &Path,
    line: usize,
    col: usize,
    name: &str,
    field: &str,
) -> Result<f64, NavError> {
    // Fields that start and end on a visible ASCII character need no trim
    // (the common case; `trim` handles any Unicode white space).
    let f = match field.as_bytes() {
        [a, .., b] if a.is_ascii_graphic() && b.is_ascii_graphic() => field,
        [a] if a.is_ascii_graphic() => field,
        _ => field.trim(),
    };
    let v: f64 = match plain_decimal(f) {
        Some(v) => v,
        None => f.parse().map_err(|_| {
            parse_err(
                path,
                line,
                format!(
                    "column {} ({name}): '{}' is not a number",
                    col + 1,
                    shorten(f)
                ),
            )
        })?,
    };
    if !v.is_finite() {
        return Err(parse_err(
            path,
            line,
            format!("column {} ({name}): {v} is not finite", col + 1),
        ));
    }
    Ok(v)
}

/// `s` as an `f64` when it is a plain decimal (`[-+]digits[.digits]`, at
/// least one digit) with at most 22 digits after the point and an integer
/// mantissa (its digits without the point) of at most 2^53; else `None`,
/// and the caller takes the standard parser. Clinger's fast path (Clinger
/// 1990, "How to read floating point numbers accurately", section 5): the
/// mantissa and `10^k` (k <= 22) are exact doubles, so their one IEEE
/// division is the correctly rounded value, bit for bit what
/// `str::parse::<f64>` returns, at a fraction of its cost on the short
/// fields of IMU logs.
pub(crate) fn plain_decimal(s: &str) -> Option<f64> {
    const POW10: [f64; 23] = [
        1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16,
        1e17, 1e18, 1e19, 1e20, 1e21, 1e22,
    ];
    let b = s.as_bytes();
    let (neg, mut i) = match b.first() {
        Some(b'-') => (true, 1),
        Some(b'+') => (false, 1),
        _ => (false, 0),
    };
    let mut m: u64 = 0;
    let (mut digits, mut frac) = (0usize, None::<usize>);
    while let Some(&c) = b.get(i) {
        match c {
            b'0'..=b'9' => {
                // m * 10 + 9 fits a u64 below 10^18; larger mantissas take
                // the slow path (leading zeros cost nothing).
                if m >= 1_000_000_000_000_000_000 {
                    return None;
                }
                m = m * 10 + u64::from(c - b'0');
                digits += 1;
            }
            b'.' if frac.is_none() => frac = Some(digits),
            _ => return None,
        }
        i += 1;
    }
    let k = frac.map_or(0, |at| digits - at);
    if digits == 0 || k >= POW10.len() || m > 1 << 53 {
        return None;
    }
    let v = m as f64 / POW10[k];
    Some(if neg { -v } else { v })
}

/// `s` for an error message: cut to at most 40 characters (with `...`),
/// control characters shown as `?` so that the message stays one line.
pub(crate) fn shorten(s: &str) -> String {
    shorten_to(s, 40)
}

/// [`shorten`] to at most `n` characters.
pub(crate) fn shorten_to(s: &str, n: usize) -> String {
    let mut out: String = s
        .chars()
        .take(n)
        .map(|c| if c.is_control() { '?' } else { c })
        .collect();
    if s.chars().nth(n).is_some() {
        out.push_str("...");
    }
    out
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

#[cfg(test)]
mod tests {
    use super::plain_decimal;
    use proptest::prelude::*;

    /// The fast path and the standard parser, bit for bit, or the fast path
    /// declines.
    fn agrees(s: &str) -> bool {
        match (plain_decimal(s), s.parse::<f64>()) {
            (Some(a), Ok(b)) => a.to_bits() == b.to_bits(),
            (None, _) => true,
            (Some(_), Err(_)) => false,
        }
    }

    #[test]
    fn plain_decimals_parse_as_the_standard_parser_does() {
        for s in [
            "0",
            "-0",
            "-0.000",
            "+1.5",
            "0.1",
            "0.119",
            "-0.671",
            "261906",
            "5.",
            ".5",
            "1234567890.123456",
            "9007199254740992",
            "0.0000000000000000000001",
        ] {
            assert_eq!(
                plain_decimal(s).map(f64::to_bits),
                Some(s.parse::<f64>().expect("valid").to_bits()),
                "{s}"
            );
        }
        // Beyond the fast path: the standard parser's (or its error).
        for s in [
            "9007199254740993",
            "12345678901234567890",
            "1.00000000000000000000001",
            "1e5",
            "inf",
            "NaN",
            "",
            "-",
            ".",
            "1.2.3",
            "1,5",
            " 1",
            "0x10",
        ] {
            assert_eq!(plain_decimal(s), None, "{s}");
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]
        #[test]
        fn fast_path_is_bit_identical(
            sign in prop::sample::select(vec!["", "-", "+"]),
            whole in "[0-9]{0,12}",
            frac in prop::option::of("[0-9]{0,12}"),
        ) {
            let s = match &frac {
                Some(f) => format!("{sign}{whole}.{f}"),
                None => format!("{sign}{whole}"),
            };
            prop_assert!(agrees(&s), "{}", s);
            if whole.len() + frac.as_ref().map_or(0, String::len) > 0
                && whole.len() + frac.as_ref().map_or(0, String::len) <= 15
            {
                prop_assert!(plain_decimal(&s).is_some(), "{}", s);
            }
        }

        #[test]
        fn printed_doubles_read_back(x in -1e6f64..1e6, d in 0usize..10) {
            let s = format!("{x:.d$}");
            prop_assert!(agrees(&s), "{}", s);
        }
    }
}
