//! KF-GINS text formats (i2Nav-WHU/KF-GINS), so its users can switch.
//!
//! - IMU file: `t dtheta_x dtheta_y dtheta_z dvel_x dvel_y dvel_z` per line
//!   (s, rad, m/s), increments over the interval ending at `t`, body frame
//!   forward-right-down. Converted at this boundary to rates (`increment / dt`)
//!   in the right-forward-up frame: `right = y, forward = x, up = -z`.
//! - GNSS file: `t lat_deg lon_deg h sd_n sd_e sd_d` (7 columns) or with
//!   `vn ve vd sd_vn sd_ve sd_vd` appended (13), converted to ENU. Positions
//!   are range-checked and sigmas floored at [`super::SIGMA_FLOOR_M`].
//!
//! Separators may be spaces, tabs or commas.

use std::path::Path;

use nalgebra::Vector3;

use super::{
    GnssFile, SensorSample, check_position, check_time, floor_sigmas, numbers, parse_err, read_text,
};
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
    parse_imu(path, &read_text(path)?)
}

/// [`read_imu`] of text (`path` only names the source in errors).
pub fn parse_imu(path: &Path, text: &str) -> Result<Vec<ImuSample>, NavError> {
    Ok(parse_imu_raw(path, text)?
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
    parse_imu_raw(path, &read_text(path)?)
}

/// [`read_imu_raw`] of text (`path` only names the source in errors).
pub fn parse_imu_raw(path: &Path, text: &str) -> Result<Vec<SensorSample>, NavError> {
    let names = [
        "t", "dtheta_x", "dtheta_y", "dtheta_z", "dvel_x", "dvel_y", "dvel_z",
    ];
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
            let gyro = Vector3::new(v[1], v[2], v[3]) / dt;
            let accel = Vector3::new(v[4], v[5], v[6]) / dt;
            if !(gyro.iter().chain(accel.iter()).all(|x| x.is_finite())) {
                return Err(parse_err(
                    path,
                    line,
                    format!("the increments over dt = {dt} s give a rate that is not finite"),
                ));
            }
            out.push(SensorSample {
                t: v[0],
                gyro,
                accel,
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
    Ok(parse_gnss(path, &read_text(path)?)?.fixes)
}

/// [`read_gnss`] of text (`path` only names the source in errors), with
/// the count of fixes whose sigmas were floored at [`super::SIGMA_FLOOR_M`].
pub fn parse_gnss(path: &Path, text: &str) -> Result<GnssFile, NavError> {
    let names = [
        "t", "lat", "lon", "h", "sd_n", "sd_e", "sd_d", "vn", "ve", "vd", "sd_vn", "sd_ve", "sd_vd",
    ];
    let mut out: Vec<GnssFix> = Vec::new();
    let mut floored = 0;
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
        check_position(path, line, v[1], v[2], v[3])?;
        let (sigma, mut raised) = floor_sigmas(
            path,
            line,
            ["sd_e", "sd_n", "sd_d"],
            Vector3::new(v[5], v[4], v[6]),
        )?;
        let (vel, sigma_vel) = if v.len() == 13 {
            let (sv, f) = floor_sigmas(
                path,
                line,
                ["sd_ve", "sd_vn", "sd_vd"],
                Vector3::new(v[11], v[10], v[12]),
            )?;
            raised |= f;
            (Some(Vector3::new(v[8], v[7], -v[9])), sv)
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
    if out.is_empty() {
        return Err(parse_err(path, 1, "no GNSS lines"));
    }
    Ok(GnssFile {
        fixes: out,
        floored,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gnss_range_and_sigma_floor() {
        let p = Path::new("k.txt");
        let good = "100.0 30.5 114.3 20.0 0.01 0.02 0.03\n101.0 30.5 114.3 20.0 0 0.02 0.03\n";
        let g = parse_gnss(p, good).expect("reads");
        assert_eq!(g.floored, 1);
        assert_eq!(g.fixes[1].sigma[1], super::super::SIGMA_FLOOR_M);
        for (bad, needle) in [
            ("101.0 95 114.3 20.0 0.01 0.02 0.03", "latitude"),
            ("101.0 30.5 -181 20.0 0.01 0.02 0.03", "longitude"),
            ("101.0 30.5 114.3 1e6 0.01 0.02 0.03", "height"),
            ("101.0 30.5 114.3 20.0 0.01 -0.02 0.03", "sd_e"),
        ] {
            let text = format!("100.0 30.5 114.3 20.0 0.01 0.02 0.03\n{bad}\n");
            match parse_gnss(p, &text) {
                Err(NavError::Parse { line, message, .. }) => {
                    assert!(line == 2 && message.contains(needle), "{message}");
                }
                other => panic!("expected a parse error for '{bad}', got {other:?}"),
            }
        }
    }

    /// Increments over a subnormal interval give infinite rates: refused.
    #[test]
    fn infinite_rate_is_refused() {
        let p = Path::new("k.txt");
        let text = "0 0 0 0 0 0 0\n5e-324 1 0 0 0 0 0\n";
        match parse_imu(p, text) {
            Err(NavError::Parse { line, message, .. }) => {
                assert!(line == 2 && message.contains("not finite"), "{message}");
            }
            other => panic!("expected a parse error, got {other:?}"),
        }
    }
}
