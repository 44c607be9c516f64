//! The raw IMU logger of the rtklibexplorer GNSS_IMU recordings (drive_0708,
//! walk_0827; BSD-3): a headerless csv plus an RTKLIB `.tag` time-tag file.
//! See `data/drive_0708/README.md`.
//!
//! This reader knows the file format only, no recording: it returns the
//! samples in the sensor's own axes and native units (accelerometer in g,
//! gyro in deg/s, instantaneous values) on the logger's GPST time base. The
//! axes, units and time offset of a recording are in its set-up file
//! ([`crate::setup`]), which converts.
//!
//! - csv: `acc_x, acc_y, acc_z` (g), `gyro_x, gyro_y, gyro_z` (deg/s), `tick`
//!   (logger ms), no header. The first and last lines (which the logger may
//!   cut) are always skipped and counted; a malformed line anywhere else is an
//!   error. Rows that repeat the previous row's six measurements exactly
//!   (logger duplicates, re-sent under a new tick) are dropped and counted.
//! - `.tag`: 60-byte header, `u32 tick_f`, `u32 time` (s), `f64 sec`, then
//!   pairs `(u32 ms since start, u32 byte position)`; little endian. Positions
//!   count CRLF line ends (the csv has LF only: one byte is added per line).
//! - Time: for each tag, the tick of the last complete line before its byte
//!   position is paired with the tag time; a least-squares line
//!   `t_ms = a + s (tick - tick_0)` maps tick to GPST seconds since 1970
//!   (`start + t_ms / 1000`). No latency is removed here.
//!
//! Symbols: `tick` logger counter (ms), `tick_0` first kept row's tick,
//! `s` fitted scale (about `1 + 13e-6` on drive_0708), `a` fitted offset (ms).

use std::path::Path;

use nalgebra::Vector3;

use super::{SensorSample, numbers_into, parse_err};
use crate::error::NavError;

/// What the reader found, next to the samples.
#[derive(Debug, Clone, PartialEq)]
pub struct LoggerImu {
    /// Instantaneous samples: GPST seconds since 1970 (logger time base, no
    /// offset), sensor axes, gyro in deg/s and accelerometer in g.
    pub samples: Vec<SensorSample>,
    /// Partial first/last lines skipped.
    pub skipped_lines: usize,
    /// Exact duplicate rows dropped.
    pub duplicates_dropped: usize,
    /// Tick-to-time fit: `t_ms = offset + scale * tick`.
    pub fit: (f64, f64),
    /// RMS residual of the fit (ms).
    pub fit_rms_ms: f64,
    /// Tags used in the fit.
    pub tags_used: usize,
}

/// Parsed `.tag` file.
#[derive(Debug, Clone, PartialEq)]
pub struct TimeTags {
    /// GPST seconds since 1970 of the start of logging.
    pub start: f64,
    /// `(ms since start, byte position)` pairs.
    pub tags: Vec<(u32, u32)>,
}

/// Parse a `.tag` file's bytes.
pub fn parse_tags(path: &Path, bytes: &[u8]) -> Result<TimeTags, NavError> {
    if bytes.len() < 76 || !bytes.starts_with(b"TIMETAG") {
        return Err(parse_err(
            path,
            1,
            "not an RTKLIB time-tag file (missing TIMETAG header or too short)",
        ));
    }
    let u32_at =
        |i: usize| u32::from_le_bytes([bytes[i], bytes[i + 1], bytes[i + 2], bytes[i + 3]]);
    let time = u32_at(64);
    let mut sec = [0u8; 8];
    sec.copy_from_slice(&bytes[68..76]);
    let sec = f64::from_le_bytes(sec);
    if !sec.is_finite() || !(0.0..1.0).contains(&sec) {
        return Err(parse_err(
            path,
            1,
            format!("bad fractional start second {sec}"),
        ));
    }
    let body = &bytes[76..];
    if !body.len().is_multiple_of(8) {
        return Err(parse_err(
            path,
            1,
            format!("truncated tag list ({} trailing bytes)", body.len() % 8),
        ));
    }
    let tags: Vec<(u32, u32)> = body
        .chunks_exact(8)
        .map(|c| {
            (
                u32::from_le_bytes([c[0], c[1], c[2], c[3]]),
                u32::from_le_bytes([c[4], c[5], c[6], c[7]]),
            )
        })
        .collect();
    for (i, w) in tags.windows(2).enumerate() {
        if w[1].0 < w[0].0 || w[1].1 < w[0].1 {
            return Err(parse_err(
                path,
                1,
                format!("tag {} goes backwards in time or position", i + 1),
            ));
        }
    }
    Ok(TimeTags {
        start: f64::from(time) + sec,
        tags,
    })
}

struct Row {
    end_crlf: u64,
    v: [f64; 7],
}

/// Parse the csv text and the tags into raw samples.
pub fn parse(csv_path: &Path, text: &str, tags: &TimeTags) -> Result<LoggerImu, NavError> {
    let names = [
        "acc_x", "acc_y", "acc_z", "gyro_x", "gyro_y", "gyro_z", "tick",
    ];
    let lines: Vec<&str> = text.split_inclusive('\n').collect();
    let n = lines.len();
    let mut rows: Vec<Row> = Vec::with_capacity(n);
    let mut skipped = 0;
    let mut dups = 0;
    let mut offset: u64 = 0;
    for (i, raw) in lines.iter().enumerate() {
        offset += raw.len() as u64 + 1; // + CR that the tag positions count
        let s = raw.trim_end_matches(['\n', '\r']);
        // The logger may cut the first and last lines anywhere, and a cut line
        // can still parse: both are always skipped (and counted).
        if i == 0 || i + 1 == n {
            skipped += 1;
            continue;
        }
        // Fields and values in fixed arrays: no allocation per line.
        let mut f = [""; 7];
        let mut count = 0;
        for part in s.split(',') {
            if let Some(slot) = f.get_mut(count) {
                *slot = part;
            }
            count += 1;
        }
        if count != 7 {
            return Err(parse_err(
                csv_path,
                i + 1,
                format!("expected 7 columns, found {count} (truncated line?)"),
            ));
        }
        let mut arr = [0.0; 7];
        numbers_into(csv_path, i + 1, &f, &names, &mut arr)?;
        if let Some(last) = rows.last() {
            // Logger duplicates repeat the six measurements under a new tick.
            if last.v[..6] == arr[..6] {
                dups += 1;
                continue;
            }
            if arr[6] <= last.v[6] {
                return Err(parse_err(
                    csv_path,
                    i + 1,
                    format!(
                        "tick goes backwards or repeats: {} after {}",
                        arr[6], last.v[6]
                    ),
                ));
            }
        }
        rows.push(Row {
            end_crlf: offset,
            v: arr,
        });
    }
    if rows.len() < 2 {
        return Err(NavError::Data(format!(
            "{}: fewer than two IMU rows",
            csv_path.display()
        )));
    }
    // Pair each tag with the tick of the last complete row ending at or before it.
    let (mut sx, mut sy, mut sxx, mut sxy, mut m) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let mut pairs = Vec::new();
    let mut j = 0usize;
    for &(ms, pos) in &tags.tags {
        while j + 1 < rows.len() && rows[j + 1].end_crlf <= u64::from(pos) {
            j += 1;
        }
        if rows[j].end_crlf <= u64::from(pos) {
            pairs.push((rows[j].v[6], f64::from(ms)));
        }
    }
    let x0 = rows[0].v[6];
    for &(x, y) in &pairs {
        let x = x - x0;
        sx += x;
        sy += y;
        sxx += x * x;
        sxy += x * y;
        m += 1.0;
    }
    if m < 2.0 {
        return Err(NavError::Data(format!(
            "{}: the time tags do not overlap the IMU rows",
            csv_path.display()
        )));
    }
    let scale = (m * sxy - sx * sy) / (m * sxx - sx * sx);
    let off = (sy - scale * sx) / m;
    if !(scale.is_finite() && off.is_finite()) {
        return Err(NavError::Data(format!(
            "{}: the time tags give no tick-to-time fit (all tags at one tick?)",
            csv_path.display()
        )));
    }
    let rms = (pairs
        .iter()
        .map(|&(x, y)| (y - off - scale * (x - x0)).powi(2))
        .sum::<f64>()
        / m)
        .sqrt();
    let samples = rows
        .iter()
        .map(|r| SensorSample {
            t: tags.start + (off + scale * (r.v[6] - x0)) / 1000.0,
            gyro: Vector3::new(r.v[3], r.v[4], r.v[5]),
            accel: Vector3::new(r.v[0], r.v[1], r.v[2]),
        })
        .collect();
    Ok(LoggerImu {
        samples,
        skipped_lines: skipped,
        duplicates_dropped: dups,
        fit: (off - scale * x0, scale),
        fit_rms_ms: rms,
        tags_used: pairs.len(),
    })
}

/// The time-tag file of a logger csv: the csv's path with `.tag` appended.
pub fn tag_path(csv: &Path) -> std::path::PathBuf {
    let mut s = csv.as_os_str().to_owned();
    s.push(".tag");
    std::path::PathBuf::from(s)
}

/// Read a logger csv and its `.tag` file.
pub fn read(csv: &Path, tag: &Path) -> Result<LoggerImu, NavError> {
    let text = super::read_text(csv)?;
    let bytes = std::fs::read(tag).map_err(|source| NavError::Io {
        path: tag.to_path_buf(),
        source,
    })?;
    let tags = parse_tags(tag, &bytes)?;
    parse(csv, &text, &tags)
}
