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
//!   (`start + t_ms / 1000`). No latency is removed here. Line ends may be LF
//!   or CRLF (each line's CR is counted once either way); tags beyond the end
//!   of the csv are not used.
//! - Checks of the tick: a tick that goes backwards or repeats is an error
//!   naming the line. A tick jump (counter discontinuity) is refused with the
//!   line of the jump: between two consecutive tags, the tick must advance
//!   as the tag times do, within [`TICK_JUMP_TOLERANCE_MS`] plus
//!   [`TICK_RATE_TOLERANCE`] of the interval; before the first and after the
//!   last tag, where no tag can confirm a step, no step may exceed
//!   [`MAX_UNTAGGED_TICK_STEP_MS`]. The fit's RMS residual must not exceed
//!   [`MAX_TICK_FIT_RMS_MS`]; where neighbouring tags' residuals differ by
//!   little (a drift, not a scatter) the error says that the lines have moved
//!   against the tags' byte positions, the mark of a csv edited after logging:
//!   a value rewritten with another number of characters (a frozen channel
//!   written in by hand, a re-formatted column) shifts every later line, and
//!   the time base through the tags is lost from there on.
//! - Duplicates are found on the six measurements, not on the tick: the
//!   bundled recording's 1,138 logger duplicates all come under a new tick
//!   (8 or 9 ms later), none under the same one (a record repeated under its
//!   own tick is dropped all the same). A frozen channel makes a row a
//!   duplicate only where the other five channels repeat too (never in the
//!   bundled recording).
//!
//! Symbols: `tick` logger counter (ms), `tick_0` first kept row's tick,
//! `s` fitted scale (about `1 + 13e-6` on drive_0708), `a` fitted offset (ms).

use std::path::Path;

use nalgebra::Vector3;

use super::{SensorSample, numbers_into, parse_err};
use crate::error::NavError;

/// Largest accepted RMS residual (ms) of the tick-to-time fit. The bundled
/// recordings fit to about 3 ms (ticks are read at the last complete line
/// before each tag, 8 to 19 ms apart); a larger RMS means the ticks and the
/// tags disagree, and the reader refuses the file.
pub const MAX_TICK_FIT_RMS_MS: f64 = 20.0;

/// Fixed part (ms) of the tolerance on the tick advance between two
/// consecutive tags: the bundled recordings stay within 19 ms (one sample
/// period plus the tag jitter).
pub const TICK_JUMP_TOLERANCE_MS: f64 = 200.0;

/// Relative part of the tolerance on the tick advance between two
/// consecutive tags (a logger clock rate error of 0.1 %; the bundled
/// recordings show 13 ppm).
pub const TICK_RATE_TOLERANCE: f64 = 1e-3;

/// Largest tick step (ms) accepted between two kept rows before the first or
/// after the last usable tag, where no tag confirms it (100 sample periods at
/// 100 Hz).
pub const MAX_UNTAGGED_TICK_STEP_MS: f64 = 1000.0;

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
    line: usize,
    v: [f64; 7],
}

/// The kept row between rows `a` and `b` (indices, `a < b`) with the largest
/// tick step from its predecessor: its index and the step.
fn largest_step(rows: &[Row], a: usize, b: usize) -> (usize, f64) {
    (a + 1..=b)
        .map(|k| (k, rows[k].v[6] - rows[k - 1].v[6]))
        .fold(
            (b, f64::NEG_INFINITY),
            |best, x| {
                if x.1 > best.1 { x } else { best }
            },
        )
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
        // The tag positions count CRLF line ends: add the CR where the line
        // has none (an LF copy of the logger's file).
        let cr = u64::from(raw.ends_with('\n') && !raw.ends_with("\r\n"));
        offset += raw.len() as u64 + cr;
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
        // One pass over the bytes (the line's fields are short: a search
        // per comma costs more than it finds); a comma is ASCII, so every
        // cut is a character boundary.
        let mut start = 0;
        for (k, c) in s.bytes().chain([b',']).enumerate() {
            if c == b',' {
                if let Some(slot) = f.get_mut(count) {
                    *slot = s.get(start..k).unwrap_or_default();
                }
                count += 1;
                start = k + 1;
            }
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
            line: i + 1,
            v: arr,
        });
    }
    if rows.len() < 2 {
        return Err(NavError::Data(if dups > 0 {
            format!(
                "{}: fewer than two IMU rows once {dups} logger duplicates (rows repeating the previous row's six measurements) are dropped: is every channel stuck?",
                csv_path.display()
            )
        } else {
            format!("{}: fewer than two IMU rows", csv_path.display())
        }));
    }
    // Pair each tag inside the file with the tick of the last complete row
    // ending at or before it: (row index, tag ms).
    let (mut sx, mut sy, mut sxx, mut sxy, mut m) = (0.0, 0.0, 0.0, 0.0, 0.0);
    let mut tagged: Vec<(usize, f64)> = Vec::new();
    let mut j = 0usize;
    for &(ms, pos) in &tags.tags {
        let pos = u64::from(pos);
        if pos > offset {
            // Beyond the end of the csv (a truncated copy): no row to pair.
            break;
        }
        while j + 1 < rows.len() && rows[j + 1].end_crlf <= pos {
            j += 1;
        }
        if rows[j].end_crlf <= pos {
            tagged.push((j, f64::from(ms)));
        }
    }
    check_ticks(csv_path, &rows, &tagged)?;
    let pairs: Vec<(f64, f64)> = tagged.iter().map(|&(k, ms)| (rows[k].v[6], ms)).collect();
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
    let residual = |&(x, y): &(f64, f64)| y - off - scale * (x - x0);
    let rms = (pairs.iter().map(|p| residual(p).powi(2)).sum::<f64>() / m).sqrt();
    if !(rms <= MAX_TICK_FIT_RMS_MS) {
        // Neighbouring tags' residuals: scattered where the tags and the
        // ticks disagree, nearly equal where the lines have moved against
        // the tags' byte positions (an edited csv).
        let step_rms = (pairs
            .windows(2)
            .map(|w| (residual(&w[1]) - residual(&w[0])).powi(2))
            .sum::<f64>()
            / (2.0 * (m - 1.0)))
            .sqrt();
        let cause = if step_rms <= MAX_TICK_FIT_RMS_MS {
            format!(
                "the residual drifts from tag to tag ({step_rms:.1} ms RMS between neighbours): \
                 the csv's lines have moved against the byte positions its .tag file records, \
                 as when the csv is edited after logging (a line written with more or fewer \
                 characters moves every later line; keep each line's length, or re-log), \
                 or the logger clock's rate changed"
            )
        } else {
            "the ticks and the tags disagree".to_string()
        };
        return Err(NavError::Data(format!(
            "{}: the tick-to-time fit through {} time tags has an RMS residual of {rms:.1} ms \
             (at most {MAX_TICK_FIT_RMS_MS} ms expected): {cause}",
            csv_path.display(),
            pairs.len()
        )));
    }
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

/// Refuse tick jumps: between consecutive tags the tick must advance as the
/// tag times do; outside the tags no step may exceed
/// [`MAX_UNTAGGED_TICK_STEP_MS`]. `tagged` holds (row index, tag ms) in
/// order.
fn check_ticks(path: &Path, rows: &[Row], tagged: &[(usize, f64)]) -> Result<(), NavError> {
    for w in tagged.windows(2) {
        let ((a, ms_a), (b, ms_b)) = (w[0], w[1]);
        if b == a {
            continue;
        }
        let d_tick = rows[b].v[6] - rows[a].v[6];
        let d_ms = ms_b - ms_a;
        if (d_tick - d_ms).abs() > TICK_JUMP_TOLERANCE_MS + TICK_RATE_TOLERANCE * d_ms {
            let (k, step) = largest_step(rows, a, b);
            return Err(parse_err(
                path,
                rows[k].line,
                format!(
                    "tick jump: the tick advances by {d_tick} ms between lines {} and {} \
                     but the time tags by {d_ms} ms (largest step here: {step} ms to this line)",
                    rows[a].line, rows[b].line
                ),
            ));
        }
    }
    let last = rows.len() - 1;
    let (first_tagged, last_tagged) = match (tagged.first(), tagged.last()) {
        (Some(f), Some(l)) => (f.0, l.0),
        _ => (last, last),
    };
    for (a, b) in [(0, first_tagged), (last_tagged, last)] {
        if b > a {
            let (k, step) = largest_step(rows, a, b);
            if step > MAX_UNTAGGED_TICK_STEP_MS {
                return Err(parse_err(
                    path,
                    rows[k].line,
                    format!(
                        "tick jump of {step} ms outside the time tags \
                         (at most {MAX_UNTAGGED_TICK_STEP_MS} ms accepted where no tag confirms it)"
                    ),
                ));
            }
        }
    }
    Ok(())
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

#[cfg(test)]
mod tests {
    use super::*;

    fn data(name: &str) -> std::path::PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../../data/drive_0708")
            .join(name)
    }

    fn bundled_tags() -> TimeTags {
        let p = data("imu_1934.csv.tag");
        let bytes = std::fs::read(&p).expect("bundled tag file");
        parse_tags(&p, &bytes).expect("bundled tags parse")
    }

    fn first_lines(text: &str, n: usize, eol: &str) -> String {
        text.lines().take(n).map(|l| format!("{l}{eol}")).collect()
    }

    /// The whole bundled file reads bit for bit as before the CRLF and tick
    /// checks were added (values recorded from the earlier reader): the fit,
    /// its RMS, the tags used and a hash of every sample's bits.
    #[test]
    fn bundled_file_reads_bit_identically() {
        let r = read(&data("imu_1934.csv"), &data("imu_1934.csv.tag")).expect("reads");
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        for s in &r.samples {
            for x in [
                s.t, s.gyro[0], s.gyro[1], s.gyro[2], s.accel[0], s.accel[1], s.accel[2],
            ] {
                h = (h ^ x.to_bits()).wrapping_mul(0x0100_0000_01b3);
            }
        }
        assert_eq!(
            (r.fit.0.to_bits(), r.fit.1.to_bits(), r.fit_rms_ms.to_bits()),
            (
                13_911_606_515_748_050_934,
                4_607_182_478_010_257_472,
                4_614_397_908_994_264_400
            )
        );
        assert_eq!((r.tags_used, r.samples.len()), (37_631, 53_720));
        assert_eq!(r.samples[0].t.to_bits(), 4_745_135_242_283_581_559);
        assert_eq!(h, 4_148_985_239_418_180_882);
        assert!(r.fit_rms_ms <= MAX_TICK_FIT_RMS_MS);
    }

    /// A CRLF copy reads exactly as the LF file: same times, same values.
    #[test]
    fn crlf_copy_reads_identically() {
        let p = data("imu_1934.csv");
        let text = std::fs::read_to_string(&p).expect("bundled csv");
        let tags = bundled_tags();
        let lf = parse(&p, &first_lines(&text, 6000, "\n"), &tags).expect("LF reads");
        let crlf = parse(&p, &first_lines(&text, 6000, "\r\n"), &tags).expect("CRLF reads");
        assert_eq!(lf, crlf);
        assert!(lf.tags_used > 3000, "{}", lf.tags_used);
    }

    fn shift_ticks_from(text: &str, line: usize, by: f64) -> String {
        text.lines()
            .enumerate()
            .map(|(i, l)| {
                if i + 1 >= line {
                    let (head, tick) = l.rsplit_once(',').expect("7 columns");
                    let tick: f64 = tick.parse().expect("tick");
                    format!("{head},{}\n", tick + by)
                } else {
                    format!("{l}\n")
                }
            })
            .collect()
    }

    /// A tick jump inside the tags (82 s forward) is refused at its line,
    /// and so is a counter reset (backwards).
    #[test]
    fn tick_jump_is_refused_at_its_line() {
        let p = data("imu_1934.csv");
        let text = std::fs::read_to_string(&p).expect("bundled csv");
        let tags = bundled_tags();
        let part = first_lines(&text, 6000, "\n");
        for (by, needle) in [(82_000.0, "tick jump"), (-200_000.0, "backwards")] {
            match parse(&p, &shift_ticks_from(&part, 3000, by), &tags) {
                Err(NavError::Parse { line, message, .. }) => {
                    assert_eq!(line, 3000, "{message}");
                    assert!(message.contains(needle), "{message}");
                }
                other => panic!("expected a parse error at line 3000, got {other:?}"),
            }
        }
    }

    fn tag_bytes(tags: &[(u32, u32)]) -> TimeTags {
        TimeTags {
            start: 1000.0,
            tags: tags.to_vec(),
        }
    }

    /// Synthetic file: `n` rows 10 ms apart (row k has tick 10 k), one
    /// partial line before and after; tags `(ms, after row k)`.
    fn synthetic(n: usize, jump_at: Option<(usize, f64)>) -> (String, Vec<u64>) {
        let mut text = String::from("0.1,0.2\n");
        let mut ends = Vec::new();
        let mut extra = 0.0;
        for k in 0..n {
            if jump_at.is_some_and(|(j, _)| j == k) {
                extra = jump_at.map_or(0.0, |j| j.1);
            }
            let tick = 10.0 * k as f64 + extra;
            text.push_str(&format!("0.{k},0,1,0,0,0,{tick}\n"));
            ends.push(text.len() as u64 + text.lines().count() as u64);
        }
        text.push_str("0.1");
        (text, ends)
    }

    /// A jump before the first tag cannot be confirmed: refused at its line.
    #[test]
    fn untagged_tick_jump_is_refused() {
        let p = Path::new("synthetic.csv");
        let (text, ends) = synthetic(40, Some((3, 5000.0)));
        let tags: Vec<(u32, u32)> = (10..30)
            .map(|k| (5000 + 10 * k as u32, ends[k] as u32))
            .collect();
        match parse(p, &text, &tag_bytes(&tags)) {
            // Row 3 is file line 5 (one partial line, 1-based).
            Err(NavError::Parse { line, message, .. }) => {
                assert_eq!(line, 5, "{message}");
                assert!(message.contains("outside the time tags"), "{message}");
            }
            other => panic!("expected a parse error at line 5, got {other:?}"),
        }
        let (text, ends) = synthetic(40, None);
        let tags: Vec<(u32, u32)> = (10..30).map(|k| (10 * k as u32, ends[k] as u32)).collect();
        let ok = parse(p, &text, &tag_bytes(&tags)).expect("clean synthetic file reads");
        assert_eq!(ok.tags_used, 20);
        assert!(ok.fit_rms_ms < 1e-9);
    }

    /// Tags that scatter by +-60 ms pass the jump test but not the RMS
    /// threshold.
    #[test]
    fn implausible_fit_is_refused() {
        let p = Path::new("synthetic.csv");
        let (text, ends) = synthetic(400, None);
        // Tags every 20 rows (200 ms): the jitter keeps them in order.
        let tags: Vec<(u32, u32)> = (1..19)
            .map(|i| {
                let k = 20 * i;
                let ms = 100 + 10 * k as u32;
                (if i % 2 == 0 { ms + 60 } else { ms - 60 }, ends[k] as u32)
            })
            .collect();
        match parse(p, &text, &tag_bytes(&tags)) {
            Err(NavError::Data(m)) => assert!(m.contains("RMS residual"), "{m}"),
            other => panic!("expected a fit error, got {other:?}"),
        }
    }
}
