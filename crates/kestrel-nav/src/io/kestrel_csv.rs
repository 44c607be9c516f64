//! The project's own CSV formats (comma separated, one header line, SI units,
//! body frame right-forward-up, navigation frame ENU, angles of position in
//! degrees for readability).
//!
//! - IMU: `t,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z`
//!   (s, rad/s, m/s^2; rates, not increments).
//! - GNSS: `t,lat_deg,lon_deg,h,sd_e,sd_n,sd_u` optionally followed by
//!   `ve,vn,vu,sd_ve,sd_vn,sd_vu` (s, deg, m, m; m/s).
//! - Truth: `t,lat_deg,lon_deg,h,ve,vn,vu,roll_deg,pitch_deg,yaw_deg`.
//!
//! The readers match columns by their header names, so a file with its
//! columns reordered reads the same; an unknown, repeated or missing column
//! is an error naming it.

use std::fmt::Write as _;
use std::path::Path;

use nalgebra::Vector3;

use super::{
    GnssFile, check_position, check_time, floor_sigmas, number, parse_err, read_text, shorten,
    shorten_to,
};
use crate::error::NavError;
use crate::imu::ImuSample;
use crate::integrator::{GnssFix, SolutionRecord};

/// IMU header line.
pub const IMU_HEADER: &str = "t,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z";
/// GNSS header line (with velocity columns).
pub const GNSS_HEADER: &str = "t,lat_deg,lon_deg,h,sd_e,sd_n,sd_u,ve,vn,vu,sd_ve,sd_vn,sd_vu";
/// Truth header line.
pub const TRUTH_HEADER: &str = "t,lat_deg,lon_deg,h,ve,vn,vu,roll_deg,pitch_deg,yaw_deg";
/// Wheel-speed header line: time (s), forward speed (m/s, negative when
/// reversing).
pub const WHEEL_SPEED_HEADER: &str = "t,speed";

/// One truth epoch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthRecord {
    /// Time (s).
    pub t: f64,
    /// Latitude (rad).
    pub lat: f64,
    /// Longitude (rad).
    pub lon: f64,
    /// Height (m).
    pub h: f64,
    /// Velocity ENU (m/s).
    pub vel: Vector3<f64>,
    /// Roll, pitch, yaw (rad).
    pub rpy: Vector3<f64>,
}

/// The data lines of a kestrel CSV with, for each of `expected`'s names,
/// its column in the file (matched by header name, in any order).
/// `expected[..required]` must all be present; the rest (optional) all or
/// none. Unknown and repeated names are errors naming them; every data line
/// must have as many fields as the header.
struct Table<'a> {
    /// (1-based line, fields).
    rows: Vec<(usize, Vec<&'a str>)>,
    /// Column of each expected name, `None` for an absent optional one.
    cols: Vec<Option<usize>>,
}

fn table<'a>(
    path: &Path,
    text: &'a str,
    header: &str,
    required: usize,
) -> Result<Table<'a>, NavError> {
    let expected: Vec<&str> = header.split(',').collect();
    let mut lines = text.lines().enumerate();
    let head = match lines.next() {
        Some((_, h)) if !h.trim().is_empty() => h.trim_start_matches('\u{feff}'),
        _ => return Err(parse_err(path, 1, "empty file (expected a header line)")),
    };
    let names: Vec<&str> = head.split(',').map(str::trim).collect();
    let mut cols: Vec<Option<usize>> = vec![None; expected.len()];
    for (i, n) in names.iter().enumerate() {
        let k = expected.iter().position(|e| e == n).ok_or_else(|| {
            parse_err(
                path,
                1,
                format!(
                    "unknown column '{}' in the header (expected the columns '{header}')",
                    shorten(n)
                ),
            )
        })?;
        if cols[k].replace(i).is_some() {
            return Err(parse_err(
                path,
                1,
                format!("column '{}' appears twice in the header", shorten(n)),
            ));
        }
    }
    let missing = |range: std::ops::Range<usize>| {
        range
            .filter(|&k| cols[k].is_none())
            .map(|k| expected[k])
            .collect::<Vec<_>>()
    };
    let absent = missing(0..required);
    if !absent.is_empty() {
        return Err(parse_err(
            path,
            1,
            format!(
                "no column named '{}' in the header (columns: {})",
                absent.join("', '"),
                shorten_to(&names.join(", "), 200)
            ),
        ));
    }
    let absent = missing(required..expected.len());
    if !absent.is_empty() && absent.len() < expected.len() - required {
        return Err(parse_err(
            path,
            1,
            format!(
                "no column named '{}' in the header: the optional columns '{}' come all or none",
                absent.join("', '"),
                expected[required..].join(",")
            ),
        ));
    }
    let mut rows = Vec::new();
    for (i, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != names.len() {
            return Err(parse_err(
                path,
                i + 1,
                format!(
                    "expected {} columns as in the header, found {} (truncated line?)",
                    names.len(),
                    f.len()
                ),
            ));
        }
        rows.push((i + 1, f));
    }
    if rows.is_empty() {
        return Err(parse_err(path, 2, "no data lines after the header"));
    }
    Ok(Table { rows, cols })
}

impl Table<'_> {
    /// The values of row `r` in the order of the expected names (absent
    /// optional ones left at 0), each a finite number.
    fn values<const N: usize>(
        &self,
        path: &Path,
        r: usize,
        names: &[&str],
    ) -> Result<[f64; N], NavError> {
        let (line, f) = &self.rows[r];
        let mut v = [0.0; N];
        for (k, (c, o)) in self.cols.iter().zip(v.iter_mut()).enumerate() {
            if let Some(c) = *c {
                *o = number(
                    path,
                    *line,
                    c,
                    names.get(k).copied().unwrap_or("value"),
                    f[c],
                )?;
            }
        }
        Ok(v)
    }
}

/// Read an IMU file.
pub fn read_imu(path: &Path) -> Result<Vec<ImuSample>, NavError> {
    parse_imu(path, &read_text(path)?)
}

/// Parse IMU CSV text (`path` only names the source in errors). Columns
/// are matched by their header names ([`IMU_HEADER`], any order).
pub fn parse_imu(path: &Path, text: &str) -> Result<Vec<ImuSample>, NavError> {
    let names: Vec<&str> = IMU_HEADER.split(',').collect();
    let tab = table(path, text, IMU_HEADER, 7)?;
    let mut out: Vec<ImuSample> = Vec::with_capacity(tab.rows.len());
    for r in 0..tab.rows.len() {
        let v: [f64; 7] = tab.values(path, r, &names)?;
        check_time(path, tab.rows[r].0, out.last().map(|s| s.t), v[0])?;
        out.push(ImuSample {
            t: v[0],
            gyro: Vector3::new(v[1], v[2], v[3]),
            accel: Vector3::new(v[4], v[5], v[6]),
        });
    }
    Ok(out)
}

/// Read a GNSS file (7 or 13 columns).
pub fn read_gnss(path: &Path) -> Result<Vec<GnssFix>, NavError> {
    Ok(parse_gnss(path, &read_text(path)?)?.fixes)
}

/// Parse GNSS CSV text (`path` only names the source in errors): the
/// columns of [`GNSS_HEADER`] by name in any order, the velocity columns
/// all or none. Positions are range-checked and sigmas floored at
/// [`super::SIGMA_FLOOR_M`] (counted in [`GnssFile::floored`]).
pub fn parse_gnss(path: &Path, text: &str) -> Result<GnssFile, NavError> {
    let names: Vec<&str> = GNSS_HEADER.split(',').collect();
    let tab = table(path, text, GNSS_HEADER, 7)?;
    let has_vel = tab.cols[7].is_some();
    let mut out: Vec<GnssFix> = Vec::with_capacity(tab.rows.len());
    let mut floored = 0;
    for r in 0..tab.rows.len() {
        let line = tab.rows[r].0;
        let v: [f64; 13] = tab.values(path, r, &names)?;
        check_time(path, line, out.last().map(|s| s.t), v[0])?;
        check_position(path, line, v[1], v[2], v[3])?;
        let (sigma, mut raised) = floor_sigmas(
            path,
            line,
            ["sd_e", "sd_n", "sd_u"],
            Vector3::new(v[4], v[5], v[6]),
        )?;
        let no_vel = [v[10], v[11], v[12]]
            .iter()
            .all(|s| *s >= NO_VELOCITY_SIGMA);
        let (vel, sigma_vel) = if has_vel && no_vel {
            // What format_gnss writes for a fix without velocity.
            (None, Vector3::repeat(0.1))
        } else if has_vel {
            let (sv, f) = floor_sigmas(
                path,
                line,
                ["sd_ve", "sd_vn", "sd_vu"],
                Vector3::new(v[10], v[11], v[12]),
            )?;
            raised |= f;
            (Some(Vector3::new(v[7], v[8], v[9])), sv)
        } else {
            (None, Vector3::repeat(0.1))
        };
        floored += usize::from(raised);
        out.push(GnssFix {
            t: v[0],
            lat: v[1].to_radians(),
            lon: v[2].to_radians(),
            h: v[3],
            sigma,
            vel,
            sigma_vel,
        });
    }
    Ok(GnssFile {
        fixes: out,
        floored,
    })
}

/// Read a wheel-speed file ([`WHEEL_SPEED_HEADER`]).
pub fn read_wheel_speed(path: &Path) -> Result<Vec<crate::odometer::WheelSpeed>, NavError> {
    parse_wheel_speed(path, &read_text(path)?)
}

/// Parse wheel-speed CSV text (`path` only names the source in errors):
/// the columns of [`WHEEL_SPEED_HEADER`] by name, time increasing, speeds
/// finite and within 150 m/s (a larger one is a unit or column mistake).
pub fn parse_wheel_speed(
    path: &Path,
    text: &str,
) -> Result<Vec<crate::odometer::WheelSpeed>, NavError> {
    let names: Vec<&str> = WHEEL_SPEED_HEADER.split(',').collect();
    let tab = table(path, text, WHEEL_SPEED_HEADER, 2)?;
    let mut out: Vec<crate::odometer::WheelSpeed> = Vec::with_capacity(tab.rows.len());
    for r in 0..tab.rows.len() {
        let line = tab.rows[r].0;
        let v: [f64; 2] = tab.values(path, r, &names)?;
        check_time(path, line, out.last().map(|s| s.t), v[0])?;
        if v[1].abs() > 150.0 {
            return Err(parse_err(
                path,
                line,
                format!(
                    "speed {} m/s is beyond any wheeled vehicle's (km/h or mph? the column is m/s)",
                    v[1]
                ),
            ));
        }
        out.push(crate::odometer::WheelSpeed {
            t: v[0],
            speed: v[1],
        });
    }
    Ok(out)
}

/// Wheel-speed readings as [`WHEEL_SPEED_HEADER`] CSV text.
pub fn format_wheel_speed(readings: &[crate::odometer::WheelSpeed]) -> String {
    let mut s = String::with_capacity(24 * (readings.len() + 1));
    s.push_str(WHEEL_SPEED_HEADER);
    s.push('\n');
    for w in readings {
        let _ = writeln!(s, "{:.6},{:.4}", w.t, w.speed);
    }
    s
}

/// Read a truth file.
pub fn read_truth(path: &Path) -> Result<Vec<TruthRecord>, NavError> {
    parse_truth(path, &read_text(path)?)
}

/// Parse truth CSV text (`path` only names the source in errors): the
/// columns of [`TRUTH_HEADER`] by name in any order.
pub fn parse_truth(path: &Path, text: &str) -> Result<Vec<TruthRecord>, NavError> {
    let names: Vec<&str> = TRUTH_HEADER.split(',').collect();
    let tab = table(path, text, TRUTH_HEADER, 10)?;
    let mut out: Vec<TruthRecord> = Vec::with_capacity(tab.rows.len());
    for r in 0..tab.rows.len() {
        let line = tab.rows[r].0;
        let v: [f64; 10] = tab.values(path, r, &names)?;
        check_time(path, line, out.last().map(|s| s.t), v[0])?;
        check_position(path, line, v[1], v[2], v[3])?;
        out.push(TruthRecord {
            t: v[0],
            lat: v[1].to_radians(),
            lon: v[2].to_radians(),
            h: v[3],
            vel: Vector3::new(v[4], v[5], v[6]),
            rpy: Vector3::new(v[7].to_radians(), v[8].to_radians(), v[9].to_radians()),
        });
    }
    Ok(out)
}

/// Format IMU samples as the kestrel IMU CSV.
pub fn format_imu(samples: &[ImuSample]) -> String {
    let mut s = String::with_capacity(samples.len() * 120);
    s.push_str(IMU_HEADER);
    s.push('\n');
    for x in samples {
        let _ = writeln!(
            s,
            "{:.6},{:.12e},{:.12e},{:.12e},{:.12e},{:.12e},{:.12e}",
            x.t, x.gyro[0], x.gyro[1], x.gyro[2], x.accel[0], x.accel[1], x.accel[2]
        );
    }
    s
}

/// Velocity sigma (m/s, all three axes) that marks a fix without velocity in
/// the kestrel GNSS CSV: written by [`format_gnss`], read back as none.
pub const NO_VELOCITY_SIGMA: f64 = 1e6;

/// Format GNSS fixes as the kestrel GNSS CSV (13 columns; velocity 0 and
/// sigma [`NO_VELOCITY_SIGMA`] where a fix has none).
pub fn format_gnss(fixes: &[GnssFix]) -> String {
    let mut s = String::new();
    s.push_str(GNSS_HEADER);
    s.push('\n');
    for g in fixes {
        let (v, sv) = match g.vel {
            Some(v) => (v, g.sigma_vel),
            None => (Vector3::zeros(), Vector3::repeat(NO_VELOCITY_SIGMA)),
        };
        let _ = writeln!(
            s,
            "{:.6},{:.12},{:.12},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6},{:.6}",
            g.t,
            g.lat.to_degrees(),
            g.lon.to_degrees(),
            g.h,
            g.sigma[0],
            g.sigma[1],
            g.sigma[2],
            v[0],
            v[1],
            v[2],
            sv[0],
            sv[1],
            sv[2]
        );
    }
    s
}

/// Format truth records as the kestrel truth CSV.
pub fn format_truth(records: &[TruthRecord]) -> String {
    let mut s = String::new();
    s.push_str(TRUTH_HEADER);
    s.push('\n');
    for r in records {
        let _ = writeln!(
            s,
            "{:.6},{:.12},{:.12},{:.6},{:.6},{:.6},{:.6},{:.8},{:.8},{:.8}",
            r.t,
            r.lat.to_degrees(),
            r.lon.to_degrees(),
            r.h,
            r.vel[0],
            r.vel[1],
            r.vel[2],
            r.rpy[0].to_degrees(),
            r.rpy[1].to_degrees(),
            r.rpy[2].to_degrees()
        );
    }
    s
}

/// A solution as CSV with a header naming each column and its unit (time,
/// position, ENU velocity, attitude, their standard deviations, and the
/// estimated sensor errors in deg/h and m/s^2).
pub fn format_solution(records: &[SolutionRecord]) -> String {
    let mut out = Vec::with_capacity(320 + records.len() * 224);
    out.extend_from_slice(
        b"t_s,lat_deg,lon_deg,h_m,ve_mps,vn_mps,vu_mps,roll_deg,pitch_deg,yaw_deg,sd_e_m,sd_n_m,sd_u_m,sd_ve_mps,sd_vn_mps,sd_vu_mps,sd_phi_e_deg,sd_phi_n_deg,sd_phi_u_deg,gyro_bias_x_dph,gyro_bias_y_dph,gyro_bias_z_dph,accel_bias_x_mps2,accel_bias_y_mps2,accel_bias_z_mps2\n",
    );
    let dph = 180.0 / std::f64::consts::PI * 3600.0;
    let mut line = [0u8; 25 * (FIXED_MAX + 1)];
    for r in records {
        let fields: [(f64, u32); 25] = [
            (r.t, 4),
            (r.lat.to_degrees(), 10),
            (r.lon.to_degrees(), 10),
            (r.h, 4),
            (r.vel[0], 4),
            (r.vel[1], 4),
            (r.vel[2], 4),
            (r.rpy[0].to_degrees(), 5),
            (r.rpy[1].to_degrees(), 5),
            (r.rpy[2].to_degrees(), 5),
            (r.sd_pos[0], 4),
            (r.sd_pos[1], 4),
            (r.sd_pos[2], 4),
            (r.sd_vel[0], 4),
            (r.sd_vel[1], 4),
            (r.sd_vel[2], 4),
            (r.sd_att[0].to_degrees(), 5),
            (r.sd_att[1].to_degrees(), 5),
            (r.sd_att[2].to_degrees(), 5),
            (r.gyro_bias[0] * dph, 3),
            (r.gyro_bias[1] * dph, 3),
            (r.gyro_bias[2] * dph, 3),
            (r.accel_bias[0], 6),
            (r.accel_bias[1], 6),
            (r.accel_bias[2], 6),
        ];
        // The record in one line buffer, copied out once; a field the fast
        // writer declines goes out through the standard formatter.
        let mut at = 0;
        for (k, (v, d)) in fields.into_iter().enumerate() {
            if k > 0 {
                line[at] = b',';
                at += 1;
            }
            match fixed_into(&mut line[at..], v, d) {
                Some(len) => at += len,
                None => {
                    out.extend_from_slice(&line[..at]);
                    at = 0;
                    write_std(&mut out, v, d);
                }
            }
        }
        line[at] = b'\n';
        out.extend_from_slice(&line[..=at]);
    }
    // Only ASCII was written; the lossy conversion never replaces anything.
    String::from_utf8(out).unwrap_or_else(|e| String::from_utf8_lossy(e.as_bytes()).into_owned())
}

/// Append `x` with `decimals` digits after the point, byte for byte what
/// `format!("{x:.decimals$}")` writes, at a fraction of its cost: the value is
/// scaled to an integer and written digit by digit. Values whose scaled form
/// is near a rounding tie, beyond `1e15`, or not finite take the standard
/// formatter (`decimals <= 15`).
pub fn push_fixed(s: &mut String, x: f64, decimals: u32) {
    let mut buf = Vec::with_capacity(32);
    write_fixed(&mut buf, x, decimals);
    s.push_str(&String::from_utf8_lossy(&buf));
}

fn write_fixed(out: &mut Vec<u8>, x: f64, decimals: u32) {
    let mut buf = [0u8; FIXED_MAX];
    match fixed_into(&mut buf, x, decimals) {
        Some(len) => out.extend_from_slice(&buf[..len]),
        None => write_std(out, x, decimals),
    }
}

/// `x` as the standard formatter writes it with `decimals` digits after the
/// point: where [`fixed_into`] declines.
fn write_std(out: &mut Vec<u8>, x: f64, decimals: u32) {
    let d = decimals as usize;
    out.extend_from_slice(format!("{x:.d$}").as_bytes());
}

/// The buffer [`fixed_into`] needs: it writes at most 18 bytes (a sign, 16
/// digits and the point).
const FIXED_MAX: usize = 24;

/// `x` with `decimals` digits after the point written at the start of
/// `buf`, its length returned; `None` where the standard formatter must
/// write it (see [`push_fixed`]; nothing written then) or `buf` is shorter
/// than [`FIXED_MAX`].
#[inline]
fn fixed_into(buf: &mut [u8], x: f64, decimals: u32) -> Option<usize> {
    let buf: &mut [u8; FIXED_MAX] = buf.get_mut(..FIXED_MAX)?.try_into().ok()?;
    // The precisions the writers use with constant divisors (the compiler
    // turns those divisions into multiplications).
    match decimals {
        3 => fixed_digits::<3>(buf, x),
        4 => fixed_digits::<4>(buf, x),
        5 => fixed_digits::<5>(buf, x),
        6 => fixed_digits::<6>(buf, x),
        10 => fixed_digits::<10>(buf, x),
        d => fixed_digits_any(buf, x, d),
    }
}

#[inline(always)]
fn fixed_digits<const D: u32>(buf: &mut [u8; FIXED_MAX], x: f64) -> Option<usize> {
    fixed_digits_any(buf, x, D)
}

#[inline(always)]
fn fixed_digits_any(buf: &mut [u8; FIXED_MAX], x: f64, decimals: u32) -> Option<usize> {
    const POW10: [f64; 16] = [
        1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15,
    ];
    let d = decimals as usize;
    if d >= POW10.len() || !x.is_finite() {
        return None;
    }
    let scaled = x.abs() * POW10[d];
    if !(scaled < 1e15) {
        return None;
    }
    // Truncation is the floor here (0 <= scaled < 2^63).
    let whole = scaled as u64;
    let frac = scaled - whole as f64;
    // The product is within an ulp of the exact decimal value: only a
    // fraction near one half can round differently from the exact value.
    if (frac - 0.5).abs() <= scaled * 4.0 * f64::EPSILON + f64::MIN_POSITIVE {
        return None;
    }
    // n <= 1e15: at most 16 digits, 18 bytes with the sign and the point.
    let n = if frac > 0.5 { whole + 1 } else { whole };
    let p = 10u64.pow(decimals);
    let (whole_part, frac_part) = (n / p, n % p);
    let mut whole_digits = 1;
    while whole_digits < 16 && whole_part >= 10u64.pow(whole_digits) {
        whole_digits += 1;
    }
    let neg = usize::from(x.is_sign_negative());
    let len = neg + whole_digits as usize + if d > 0 { d + 1 } else { 0 };
    // The digits from the right, with the point `d` digits from the right
    // and at least one digit before it.
    if d > 0 {
        put_digits(buf, frac_part, len, d);
        buf[len - d - 1] = b'.';
    }
    put_digits(
        buf,
        whole_part,
        neg + whole_digits as usize,
        whole_digits as usize,
    );
    if neg == 1 {
        buf[0] = b'-';
    }
    Some(len)
}

/// The last `k` decimal digits of `v`, leading zeros included, into
/// `buf[end - k..end]`, two at a time.
#[inline(always)]
fn put_digits(buf: &mut [u8; FIXED_MAX], mut v: u64, end: usize, k: usize) {
    const PAIRS: &[u8; 200] = b"0001020304050607080910111213141516171819\
        2021222324252627282930313233343536373839\
        4041424344454647484950515253545556575859\
        6061626364656667686970717273747576777879\
        8081828384858687888990919293949596979899";
    let (mut i, stop) = (end, end - k);
    while i > stop + 1 {
        let r = (v % 100) as usize;
        v /= 100;
        buf[i - 2..i].copy_from_slice(&PAIRS[2 * r..2 * r + 2]);
        i -= 2;
    }
    if i > stop {
        buf[i - 1] = b'0' + (v % 10) as u8;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `text` with its comma-separated columns taken in `order`.
    fn reorder(text: &str, order: &[usize]) -> String {
        text.lines()
            .map(|l| {
                let f: Vec<&str> = l.split(',').collect();
                order.iter().map(|&k| f[k]).collect::<Vec<_>>().join(",") + "\n"
            })
            .collect()
    }

    fn parse_message<T: std::fmt::Debug>(r: Result<T, NavError>) -> (usize, String) {
        match r {
            Err(NavError::Parse { line, message, .. }) => (line, message),
            other => panic!("expected a parse error, got {other:?}"),
        }
    }

    /// The solution writer's bytes are those of `format!` field by field,
    /// including records where one field takes the standard formatter (huge
    /// or not finite) between fast ones.
    #[test]
    fn solution_csv_is_the_standard_formatters_bytes() {
        use crate::integrator::SolutionRecord;
        use nalgebra::Vector3;
        let v = |a: f64, b: f64, c: f64| Vector3::new(a, b, c);
        let base = SolutionRecord {
            t: 1_700_000_000.123_456,
            lat: 0.5,
            lon: -1.9,
            h: 1612.34567,
            vel: v(-12.345_678, 0.000_04, -0.0),
            rpy: v(0.01, -0.2, 3.1),
            sd_pos: v(0.123, 1.5e-7, 99.9),
            sd_vel: v(0.01, 0.02, 0.03),
            sd_att: v(1e-4, 2e-4, 0.3),
            gyro_bias: v(1e-6, -2e-6, 3e-5),
            accel_bias: v(0.01, -0.137, 1e-9),
            antenna: (0.5, -1.9, 1612.0),
        };
        let mut odd = base;
        odd.h = 3e20;
        odd.vel[1] = f64::NAN;
        odd.sd_pos[2] = f64::INFINITY;
        odd.accel_bias[2] = -1e300;
        let records = [base, odd, base];
        let dph = 180.0 / std::f64::consts::PI * 3600.0;
        let mut want = String::from(format_solution(&[]).as_str());
        for r in &records {
            let f = [
                format!("{:.4}", r.t),
                format!("{:.10}", r.lat.to_degrees()),
                format!("{:.10}", r.lon.to_degrees()),
                format!("{:.4}", r.h),
                format!("{:.4}", r.vel[0]),
                format!("{:.4}", r.vel[1]),
                format!("{:.4}", r.vel[2]),
                format!("{:.5}", r.rpy[0].to_degrees()),
                format!("{:.5}", r.rpy[1].to_degrees()),
                format!("{:.5}", r.rpy[2].to_degrees()),
                format!("{:.4}", r.sd_pos[0]),
                format!("{:.4}", r.sd_pos[1]),
                format!("{:.4}", r.sd_pos[2]),
                format!("{:.4}", r.sd_vel[0]),
                format!("{:.4}", r.sd_vel[1]),
                format!("{:.4}", r.sd_vel[2]),
                format!("{:.5}", r.sd_att[0].to_degrees()),
                format!("{:.5}", r.sd_att[1].to_degrees()),
                format!("{:.5}", r.sd_att[2].to_degrees()),
                format!("{:.3}", r.gyro_bias[0] * dph),
                format!("{:.3}", r.gyro_bias[1] * dph),
                format!("{:.3}", r.gyro_bias[2] * dph),
                format!("{:.6}", r.accel_bias[0]),
                format!("{:.6}", r.accel_bias[1]),
                format!("{:.6}", r.accel_bias[2]),
            ];
            want.push_str(&f.join(","));
            want.push('\n');
        }
        assert_eq!(format_solution(&records), want);
    }

    const GNSS: &str = "t,lat_deg,lon_deg,h,sd_e,sd_n,sd_u,ve,vn,vu,sd_ve,sd_vn,sd_vu\n\
        1.0,40.0,-105.0,1600.0,0.5,0.6,1.0,1,2,3,0.1,0.2,0.3\n\
        2.0,40.00001,-105.0,1600.1,0.5,0.6,1.0,1,2,3,0.1,0.2,0.3\n";

    #[test]
    fn reordered_columns_read_identically() {
        let p = Path::new("x.csv");
        let imu = format!("{IMU_HEADER}\n0,1,2,3,4,5,6\n0.01,1.5,2,3,4,5,6\n");
        let order = [3, 0, 6, 1, 5, 2, 4];
        assert_eq!(
            parse_imu(p, &imu).expect("reads"),
            parse_imu(p, &reorder(&imu, &order)).expect("reordered reads")
        );
        let order = [12, 5, 0, 7, 1, 9, 2, 11, 3, 4, 6, 8, 10];
        let a = parse_gnss(p, GNSS).expect("reads");
        assert_eq!(a, parse_gnss(p, &reorder(GNSS, &order)).expect("reads"));
        assert_eq!(a.fixes[0].sigma, Vector3::new(0.5, 0.6, 1.0));
        let seven: String = reorder(GNSS, &[0, 1, 2, 3, 4, 5, 6]);
        assert!(parse_gnss(p, &seven).expect("reads").fixes[0].vel.is_none());
        let truth = format!("{TRUTH_HEADER}\n0,40,-105,1600,1,2,3,0.5,1.5,90\n");
        assert_eq!(
            parse_truth(p, &truth).expect("reads"),
            parse_truth(p, &reorder(&truth, &[9, 8, 7, 6, 5, 4, 3, 2, 1, 0])).expect("reads")
        );
    }

    /// Wheel speeds: written and read back, columns in any order, and the
    /// mistakes a user makes named with their line.
    #[test]
    fn wheel_speed_round_trips_and_names_its_faults() {
        let p = Path::new("odo.csv");
        let w = [
            crate::odometer::WheelSpeed {
                t: 0.1,
                speed: 12.5,
            },
            crate::odometer::WheelSpeed {
                t: 0.2,
                speed: -1.25,
            },
        ];
        let text = format_wheel_speed(&w);
        assert_eq!(parse_wheel_speed(p, &text).expect("reads"), w);
        assert_eq!(
            parse_wheel_speed(p, &reorder(&text, &[1, 0])).expect("reads"),
            w
        );
        let (line, m) = parse_message(parse_wheel_speed(p, "t,speed\n0.1,45\n0.2,200\n"));
        assert!(line == 3 && m.contains("km/h"), "{line}: {m}");
        let (line, m) = parse_message(parse_wheel_speed(p, "t,speed\n0.2,1\n0.1,1\n"));
        assert_eq!(line, 3, "{m}");
        let (line, m) = parse_message(parse_wheel_speed(p, "t,v\n0.1,1\n"));
        assert!(line == 1 && m.contains("unknown column 'v'"), "{m}");
        let (line, _) = parse_message(parse_wheel_speed(p, "t,speed\n0.1,nan\n"));
        assert_eq!(line, 2);
    }

    #[test]
    fn unknown_missing_or_repeated_columns_are_named() {
        let p = Path::new("x.csv");
        let unknown = GNSS.replacen("sd_u", "sd_up", 1);
        let (line, m) = parse_message(parse_gnss(p, &unknown));
        assert!(line == 1 && m.contains("unknown column 'sd_up'"), "{m}");
        let missing = reorder(GNSS, &[0, 1, 2, 4, 5, 6]);
        let (line, m) = parse_message(parse_gnss(p, &missing));
        assert!(line == 1 && m.contains("no column named 'h'"), "{m}");
        let partial = reorder(GNSS, &[0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11]);
        let (_, m) = parse_message(parse_gnss(p, &partial));
        assert!(m.contains("'sd_vu'") && m.contains("all or none"), "{m}");
        let twice = reorder(GNSS, &[0, 1, 2, 3, 4, 5, 6, 6]);
        let (_, m) = parse_message(parse_gnss(p, &twice));
        assert!(m.contains("'sd_u' appears twice"), "{m}");
        let (_, m) = parse_message(parse_imu(p, "0,1,2,3,4,5,6\n"));
        assert!(m.contains("unknown column '0'"), "{m}");
    }

    #[test]
    fn positions_are_range_checked() {
        let p = Path::new("x.csv");
        for (bad, needle) in [
            ("40.00001,-105.0,1600.1", "ok"),
            ("90.5,-105.0,1600.1", "latitude 90.5"),
            ("40.0,180.5,1600.1", "longitude 180.5"),
            ("40.0,-105.0,-1500", "height -1500"),
            ("40.0,-105.0,2e5", "height 200000"),
        ] {
            let text = GNSS.replace("40.00001,-105.0,1600.1", bad);
            let r = parse_gnss(p, &text);
            if needle == "ok" {
                assert!(r.is_ok());
                continue;
            }
            let (line, m) = parse_message(r);
            assert!(line == 3 && m.contains(needle), "{line}: {m}");
        }
        let truth = format!("{TRUTH_HEADER}\n0,-91,-105,1600,1,2,3,0.5,1.5,90\n");
        let (line, m) = parse_message(parse_truth(p, &truth));
        assert!(line == 2 && m.contains("latitude -91"), "{m}");
    }

    #[test]
    fn fixes_without_velocity_round_trip() {
        let f = GnssFix {
            t: 1.0,
            lat: 0.5,
            lon: 0.1,
            h: 10.0,
            sigma: Vector3::repeat(2.0),
            vel: None,
            sigma_vel: Vector3::repeat(0.1),
        };
        let with = GnssFix {
            vel: Some(Vector3::new(1.0, 2.0, 0.0)),
            ..f
        };
        let text = format_gnss(&[f, GnssFix { t: 2.0, ..with }]);
        let back = parse_gnss(Path::new("x.csv"), &text).expect("parses");
        assert_eq!(back.fixes[0].vel, None);
        assert_eq!(back.fixes[1].vel, with.vel);
    }

    #[test]
    fn sigmas_are_floored_and_counted() {
        let p = Path::new("x.csv");
        let text = GNSS.replacen(
            "0.5,0.6,1.0,1,2,3,0.1,0.2,0.3",
            "0,0.6,1.0,1,2,3,0.1,0.0001,0.3",
            1,
        );
        let g = parse_gnss(p, &text).expect("reads");
        assert_eq!(g.floored, 1);
        assert_eq!(g.fixes[0].sigma[0], super::super::SIGMA_FLOOR_M);
        assert_eq!(g.fixes[0].sigma_vel[1], super::super::SIGMA_FLOOR_M);
        assert_eq!(g.fixes[1].sigma[0], 0.5);
        let text = GNSS.replacen("0.5,0.6,1.0", "0.5,-0.6,1.0", 1);
        let (line, m) = parse_message(parse_gnss(p, &text));
        assert!(line == 2 && m.contains("sd_n"), "{m}");
    }
}
