//! The project's own CSV formats (comma separated, one header line, SI units,
//! body frame right-forward-up, navigation frame ENU, angles of position in
//! degrees for readability).
//!
//! - IMU: `t,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z`
//!   (s, rad/s, m/s^2; rates, not increments).
//! - GNSS: `t,lat_deg,lon_deg,h,sd_e,sd_n,sd_u` optionally followed by
//!   `ve,vn,vu,sd_ve,sd_vn,sd_vu` (s, deg, m, m; m/s).
//! - Truth: `t,lat_deg,lon_deg,h,ve,vn,vu,roll_deg,pitch_deg,yaw_deg`.

use std::fmt::Write as _;
use std::path::Path;

use nalgebra::Vector3;

use super::{check_time, numbers, parse_err, read_text};
use crate::error::NavError;
use crate::imu::ImuSample;
use crate::integrator::{GnssFix, SolutionRecord};

/// IMU header line.
pub const IMU_HEADER: &str = "t,gyro_x,gyro_y,gyro_z,accel_x,accel_y,accel_z";
/// GNSS header line (with velocity columns).
pub const GNSS_HEADER: &str = "t,lat_deg,lon_deg,h,sd_e,sd_n,sd_u,ve,vn,vu,sd_ve,sd_vn,sd_vu";
/// Truth header line.
pub const TRUTH_HEADER: &str = "t,lat_deg,lon_deg,h,ve,vn,vu,roll_deg,pitch_deg,yaw_deg";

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

fn rows<'a>(
    path: &Path,
    text: &'a str,
    header: &str,
    min_cols: usize,
    max_cols: usize,
) -> Result<Vec<(usize, Vec<&'a str>)>, NavError> {
    let mut out = Vec::new();
    let mut lines = text.lines().enumerate();
    match lines.next() {
        Some((_, h))
            if h.trim()
                .starts_with(header.split(',').next().unwrap_or("t")) => {}
        Some(_) => {
            return Err(parse_err(
                path,
                1,
                format!("expected the header line '{header}'"),
            ));
        }
        None => return Err(parse_err(path, 1, "empty file")),
    }
    for (i, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').collect();
        if f.len() < min_cols || f.len() > max_cols {
            let want = if min_cols == max_cols {
                format!("{min_cols}")
            } else {
                format!("{min_cols} or {max_cols}")
            };
            return Err(parse_err(
                path,
                i + 1,
                format!(
                    "expected {want} columns, found {} (truncated line?)",
                    f.len()
                ),
            ));
        }
        out.push((i + 1, f));
    }
    if out.is_empty() {
        return Err(parse_err(path, 2, "no data lines after the header"));
    }
    Ok(out)
}

/// Read an IMU file.
pub fn read_imu(path: &Path) -> Result<Vec<ImuSample>, NavError> {
    let text = read_text(path)?;
    let names: Vec<&str> = IMU_HEADER.split(',').collect();
    let mut out: Vec<ImuSample> = Vec::new();
    for (line, f) in rows(path, &text, IMU_HEADER, 7, 7)? {
        let v = numbers(path, line, &f, &names)?;
        check_time(path, line, out.last().map(|s| s.t), v[0])?;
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
    let text = read_text(path)?;
    let names: Vec<&str> = GNSS_HEADER.split(',').collect();
    let mut out: Vec<GnssFix> = Vec::new();
    for (line, f) in rows(path, &text, GNSS_HEADER, 7, 13)? {
        if f.len() != 7 && f.len() != 13 {
            return Err(parse_err(
                path,
                line,
                format!("expected 7 or 13 columns, found {}", f.len()),
            ));
        }
        let v = numbers(path, line, &f, &names)?;
        check_time(path, line, out.last().map(|s| s.t), v[0])?;
        let sigma = Vector3::new(v[4], v[5], v[6]);
        if sigma.iter().any(|s| *s <= 0.0) {
            return Err(parse_err(path, line, "standard deviations must be > 0"));
        }
        let (vel, sigma_vel) = if v.len() == 13 {
            (
                Some(Vector3::new(v[7], v[8], v[9])),
                Vector3::new(v[10], v[11], v[12]),
            )
        } else {
            (None, Vector3::repeat(0.1))
        };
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
    Ok(out)
}

/// Read a truth file.
pub fn read_truth(path: &Path) -> Result<Vec<TruthRecord>, NavError> {
    let text = read_text(path)?;
    let names: Vec<&str> = TRUTH_HEADER.split(',').collect();
    let mut out: Vec<TruthRecord> = Vec::new();
    for (line, f) in rows(path, &text, TRUTH_HEADER, 10, 10)? {
        let v = numbers(path, line, &f, &names)?;
        check_time(path, line, out.last().map(|s| s.t), v[0])?;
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

/// Format GNSS fixes as the kestrel GNSS CSV (13 columns; velocity 0 and
/// sigma 1e6 where a fix has none).
pub fn format_gnss(fixes: &[GnssFix]) -> String {
    let mut s = String::new();
    s.push_str(GNSS_HEADER);
    s.push('\n');
    for g in fixes {
        let (v, sv) = match g.vel {
            Some(v) => (v, g.sigma_vel),
            None => (Vector3::zeros(), Vector3::repeat(1e6)),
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
        for (k, (v, d)) in fields.into_iter().enumerate() {
            if k > 0 {
                out.push(b',');
            }
            write_fixed(&mut out, v, d);
        }
        out.push(b'\n');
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
    const POW10: [f64; 16] = [
        1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15,
    ];
    let d = decimals as usize;
    let fallback = |out: &mut Vec<u8>| {
        out.extend_from_slice(format!("{x:.d$}").as_bytes());
    };
    if d >= POW10.len() || !x.is_finite() {
        return fallback(out);
    }
    let scaled = x.abs() * POW10[d];
    if !(scaled < 1e15) {
        return fallback(out);
    }
    // Truncation is the floor here (0 <= scaled < 2^63).
    let whole = scaled as u64;
    let frac = scaled - whole as f64;
    // The product is within an ulp of the exact decimal value: only a
    // fraction near one half can round differently from the exact value.
    if (frac - 0.5).abs() <= scaled * 4.0 * f64::EPSILON + f64::MIN_POSITIVE {
        return fallback(out);
    }
    let n = if frac > 0.5 { whole + 1 } else { whole };
    if x.is_sign_negative() {
        out.push(b'-');
    }
    // Digits of n written from the right, two at a time, with the point
    // inserted `d` digits from the right and leading zeros so that there is
    // at least one digit before it; then one copy into `out`.
    const PAIRS: &[u8; 200] = b"0001020304050607080910111213141516171819\
        2021222324252627282930313233343536373839\
        4041424344454647484950515253545556575859\
        6061626364656667686970717273747576777879\
        8081828384858687888990919293949596979899";
    let p = 10u64.pow(decimals);
    let (whole_part, frac_part) = (n / p, n % p);
    let mut buf = [b'0'; 40];
    let mut i = buf.len();
    if d > 0 {
        let mut v = frac_part;
        let stop = buf.len() - d;
        while i > stop + 1 {
            let r = (v % 100) as usize;
            v /= 100;
            buf[i - 2..i].copy_from_slice(&PAIRS[2 * r..2 * r + 2]);
            i -= 2;
        }
        if i > stop {
            buf[i - 1] = b'0' + (v % 10) as u8;
            i -= 1;
        }
        i -= 1;
        buf[i] = b'.';
    }
    let mut v = whole_part;
    loop {
        if v >= 10 {
            let r = (v % 100) as usize;
            v /= 100;
            buf[i - 2..i].copy_from_slice(&PAIRS[2 * r..2 * r + 2]);
            i -= 2;
            if v == 0 {
                // v was 10..=99 here: the pair leads with a non-zero digit.
                break;
            }
        } else {
            i -= 1;
            buf[i] = b'0' + v as u8;
            break;
        }
    }
    out.extend_from_slice(&buf[i..]);
}
