//! RTKLIB `.pos` solution files (`rnx2rtkp`/`rtkpost` output with
//! latitude/longitude/height and, optionally, velocity columns).
//!
//! Lines starting with `%` are headers. Data columns: date `YYYY/MM/DD`, time
//! `HH:MM:SS.sss` (GPST), latitude and longitude (deg), ellipsoidal height (m),
//! Q (1 fixed, 2 float, ...), ns, sdn, sde, sdu, sdne, sdeu, sdun (m), age (s),
//! ratio, then optionally vn, ve, vu (m/s, up positive) and their sigmas. Times
//! are returned as GPST seconds since 1970-01-01 (no leap seconds).

use std::path::Path;

use nalgebra::Vector3;

use super::{
    check_position, check_time, civil_to_seconds, floor_sigmas, numbers, parse_err, read_text,
};
use crate::error::NavError;
use crate::integrator::GnssFix;

/// One `.pos` epoch: the fix plus RTKLIB's quality flag and satellite count.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PosEpoch {
    /// The solution as a fix (sigmas floored at [`super::SIGMA_FLOOR_M`]).
    pub fix: GnssFix,
    /// Whether a standard deviation was raised to [`super::SIGMA_FLOOR_M`].
    pub floored: bool,
    /// Quality: 1 fixed, 2 float, 3 SBAS, 4 DGPS, 5 single, 6 PPP.
    pub q: u8,
    /// Number of satellites.
    pub ns: u32,
}

fn parse_time(path: &Path, line: usize, date: &str, time: &str) -> Result<f64, NavError> {
    let bad = || {
        parse_err(
            path,
            line,
            format!("bad date/time '{date} {time}' (expected YYYY/MM/DD HH:MM:SS.sss)"),
        )
    };
    let d: Vec<&str> = date.split('/').collect();
    let t: Vec<&str> = time.split(':').collect();
    if d.len() != 3 || t.len() != 3 {
        return Err(bad());
    }
    let p = |s: &str| s.parse::<i64>().map_err(|_| bad());
    let ss: f64 = t[2].parse().map_err(|_| bad())?;
    let (y, mo, dd, hh, mm) = (p(d[0])?, p(d[1])?, p(d[2])?, p(t[0])?, p(t[1])?);
    if !(1..=12).contains(&mo)
        || !(1..=31).contains(&dd)
        || !(0..24).contains(&hh)
        || !(0..60).contains(&mm)
        || !(0.0..61.0).contains(&ss)
    {
        return Err(bad());
    }
    Ok(civil_to_seconds(y, mo, dd, hh, mm, ss))
}

/// Parse `.pos` text (`path` only names the source in errors).
pub fn parse_pos(path: &Path, text: &str) -> Result<Vec<PosEpoch>, NavError> {
    const NAMES: [&str; 22] = [
        "lat", "lon", "height", "Q", "ns", "sdn", "sde", "sdu", "sdne", "sdeu", "sdun", "age",
        "ratio", "vn", "ve", "vu", "sdvn", "sdve", "sdvu", "sdvne", "sdveu", "sdvun",
    ];
    let mut out: Vec<PosEpoch> = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let s = raw.trim();
        if s.is_empty() || s.starts_with('%') {
            continue;
        }
        let f: Vec<&str> = s.split_whitespace().collect();
        if f.len() < 15 {
            return Err(parse_err(
                path,
                line,
                format!(
                    "expected at least 15 columns, found {} (truncated line?)",
                    f.len()
                ),
            ));
        }
        let t = parse_time(path, line, f[0], f[1])?;
        let v = numbers(path, line, &f[2..], &NAMES)?;
        check_time(path, line, out.last().map(|e| e.fix.t), t)?;
        check_position(path, line, v[0], v[1], v[2])?;
        let (sigma, mut floored) = floor_sigmas(
            path,
            line,
            ["sde", "sdn", "sdu"],
            Vector3::new(v[6], v[5], v[7]),
        )?;
        let (vel, sigma_vel) = if v.len() >= 19 {
            let (sv, f) = floor_sigmas(
                path,
                line,
                ["sdve", "sdvn", "sdvu"],
                Vector3::new(v[17], v[16], v[18]),
            )?;
            floored |= f;
            (Some(Vector3::new(v[14], v[13], v[15])), sv)
        } else {
            (None, Vector3::repeat(0.1))
        };
        out.push(PosEpoch {
            fix: GnssFix {
                t,
                lat: v[0].to_radians(),
                lon: v[1].to_radians(),
                h: v[2],
                sigma,
                vel,
                sigma_vel,
            },
            floored,
            q: v[3] as u8,
            ns: v[4] as u32,
        });
    }
    if out.is_empty() {
        return Err(parse_err(
            path,
            1,
            "no solution epochs (only headers or empty)",
        ));
    }
    Ok(out)
}

/// Read a `.pos` file.
pub fn read_pos(path: &Path) -> Result<Vec<PosEpoch>, NavError> {
    parse_pos(path, &read_text(path)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    const LINE: &str = "2025/07/08 19:34:18.499 40.0966268 -105.1474483 1601.4740000 1 21 0.0099 0.0099 0.0100 0.0 0.0 0.0 0.0 0.0 0.0100 -0.0020 0.0090 0.05 0.05 0.05 0.0 0.0 0.0";

    #[test]
    fn range_checks_and_sigma_floor() {
        let p = Path::new("x.pos");
        let zero = LINE.replace("0.0099 0.0099 0.0100", "0.0000 0.0099 0.0100");
        let e = parse_pos(p, &zero).expect("reads");
        assert!(e[0].floored);
        assert_eq!(e[0].fix.sigma[1], super::super::SIGMA_FLOOR_M);
        assert!(!parse_pos(p, LINE).expect("reads")[0].floored);
        for (from, to, needle) in [
            ("40.0966268", "-90.01", "latitude"),
            ("-105.1474483", "181.0", "longitude"),
            ("1601.4740000", "-2000", "height"),
            ("0.0099 0.0099 0.0100", "0.0099 -0.0099 0.0100", "sde"),
        ] {
            match parse_pos(p, &format!("% h\n{}", LINE.replace(from, to))) {
                Err(NavError::Parse { line, message, .. }) => {
                    assert!(line == 2 && message.contains(needle), "{message}");
                }
                other => panic!("expected a parse error for {to}, got {other:?}"),
            }
        }
    }
}
