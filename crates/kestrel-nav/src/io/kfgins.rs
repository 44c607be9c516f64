//! KF-GINS text formats (i2Nav-WHU/KF-GINS), so its users can switch.
//!
//! - IMU file: `t dtheta_x dtheta_y dtheta_z dvel_x dvel_y dvel_z` per line
//!   (s, rad, m/s), increments over the interval ending at `t`, body frame
//!   forward-right-down. Converted at this boundary to rates (`increment / dt`)
//!   in the right-forward-up frame: `right = y, forward = x, up = -z`.
//! - GNSS file: `t lat_deg lon_deg h sd_n sd_e sd_d` (7 columns) or with
//!   `vn ve vd sd_vn sd_ve sd_vd` appended (13), converted to ENU.
//!
//! Separators may be spaces, tabs or commas.

use std::path::Path;

use nalgebra::Vector3;

use super::{SensorSample, check_time, numbers, parse_err, read_text};
use crate::error::NavError;
use crate::imu::ImuSample;
use crate::integrator::GnssFix;

fn fields(s: &str) -> Vec<&str> {
    s.split(|c: char| c.is_whitespace() || c == ',')
        .filter(|x| !x.is_empty())
        .collect()
}

/// FRD body vector to RFU.
pub fn frd_to_rfu(v: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(v[1], v[0], -v[2])
}

/// Read a KF-GINS IMU increments file as rate samples (RFU). The first line
/// sets the start time (its interval length is unknown) and yields no sample.
pub fn read_imu(path: &Path) -> Result<Vec<ImuSample>, NavError> {
    Ok(read_imu_raw(path)?
        .into_iter()
        .map(|s| ImuSample {
            t: s.t,
            gyro: frd_to_rfu(&s.gyro),
            accel: frd_to_rfu(&s.accel),
        })
        .collect())
}

/// [`read_imu`] without the axis conversion: rates (`increment / dt`, rad/s
/// and m/s^2) in the file's forward-right-down axes.
pub fn read_imu_raw(path: &Path) -> Result<Vec<SensorSample>, NavError> {
    let names = [
        "t", "dtheta_x", "dtheta_y", "dtheta_z", "dvel_x", "dvel_y", "dvel_z",
    ];
    let text = read_text(path)?;
    let mut out = Vec::new();
    let mut prev_t: Option<f64> = None;
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let s = raw.trim();
        if s.is_empty() || s.starts_with('#') || s.starts_with('%') {
            continue;
        }
        let f = fields(s);
        if f.len() != 7 {
            return Err(parse_err(
                path,
                line,
                format!("expected 7 columns, found {} (truncated line?)", f.len()),
            ));
        }
        let v = numbers(path, line, &f, &names)?;
        check_time(path, line, prev_t, v[0])?;
        if let Some(p) = prev_t {
            let dt = v[0] - p;
            out.push(SensorSample {
                t: v[0],
                gyro: Vector3::new(v[1], v[2], v[3]) / dt,
                accel: Vector3::new(v[4], v[5], v[6]) / dt,
            });
        }
        prev_t = Some(v[0]);
    }
    if out.is_empty() {
        return Err(parse_err(path, 1, "need at least two IMU lines"));
    }
    Ok(out)
}

/// Read a KF-GINS GNSS file (7 or 13 columns), NED sigmas to ENU.
pub fn read_gnss(path: &Path) -> Result<Vec<GnssFix>, NavError> {
    let names = [
        "t", "lat", "lon", "h", "sd_n", "sd_e", "sd_d", "vn", "ve", "vd", "sd_vn", "sd_ve", "sd_vd",
    ];
    let text = read_text(path)?;
    let mut out: Vec<GnssFix> = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let s = raw.trim();
        if s.is_empty() || s.starts_with('#') || s.starts_with('%') {
            continue;
        }
        let f = fields(s);
        if f.len() != 7 && f.len() != 13 {
            return Err(parse_err(
                path,
                line,
                format!(
                    "expected 7 or 13 columns, found {} (truncated line?)",
                    f.len()
                ),
            ));
        }
        let v = numbers(path, line, &f, &names)?;
        check_time(path, line, out.last().map(|g| g.t), v[0])?;
        let (vel, sigma_vel) = if v.len() == 13 {
            (
                Some(Vector3::new(v[8], v[7], -v[9])),
                Vector3::new(v[11], v[10], v[12]),
            )
        } else {
            (None, Vector3::repeat(0.1))
        };
        out.push(GnssFix {
            t: v[0],
            lat: v[1].to_radians(),
            lon: v[2].to_radians(),
            h: v[3],
            sigma: Vector3::new(v[5], v[4], v[6]),
            vel,
            sigma_vel,
        });
    }
    if out.is_empty() {
        return Err(parse_err(path, 1, "no GNSS lines"));
    }
    Ok(out)
}
