//! The axes an IMU file is written in: a signed permutation of the body
//! frame (right-forward-up, RFU), so that a simulated `imu.csv` can look like
//! a sensor mounted forward-right-down (FRD) or any other way.
//!
//! Math. Each sensor axis `x_s, y_s, z_s` is one body axis with a sign. The
//! rows of `M` (3 x 3) are those axes written in body components, so a vector
//! in body components `v^b` reads `v^s = M v^b` in the sensor axes and
//! `v^b = M^T v^s` back (Groves 2013, Sec. 2.2.1: a coordinate transformation
//! matrix is orthonormal, its inverse is its transpose). `M` must be a proper
//! rotation (`det M = +1`): a left-handed triple such as `RFD` is not a
//! mounting and is rejected.
//!
//! Glossary: `b` body frame (RFU: x right, y forward, z up); `s` the file's
//! sensor axes; `M = C_b^s`.
//!
//! Accepted spellings (case-insensitive):
//! - three letters, one per sensor axis x, y, z, from `F` forward, `B` back,
//!   `R` right, `L` left, `U` up, `D` down; `N`, `E`, `S`, `W` are read as
//!   forward, right, back, left (the body of a platform heading north), so
//!   `NED` = `FRD` and `ENU` = `RFU`;
//! - `x=back,y=right,z=up`: each of `x`, `y`, `z` once, named with
//!   `forward`/`back`/`right`/`left`/`up`/`down` (or their letters).

use kestrel_nav::imu::ImuSample;
use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::SimError;

/// The axes an IMU file is written in (default `RFU`, the body frame).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "String", into = "String")]
pub struct ImuAxes {
    text: String,
    body_to_sensor: Matrix3<f64>,
}

impl Default for ImuAxes {
    fn default() -> Self {
        Self {
            text: "RFU".into(),
            body_to_sensor: Matrix3::identity(),
        }
    }
}

impl TryFrom<String> for ImuAxes {
    type Error = String;
    fn try_from(text: String) -> Result<Self, String> {
        Ok(Self {
            body_to_sensor: axes_matrix(&text)?,
            text: text.trim().to_string(),
        })
    }
}

impl From<ImuAxes> for String {
    fn from(a: ImuAxes) -> String {
        a.text
    }
}

/// A direction name as a signed body (RFU) unit vector.
fn direction(name: &str) -> Option<Vector3<f64>> {
    let v = match name.to_ascii_lowercase().as_str() {
        "r" | "right" | "e" => Vector3::x(),
        "l" | "left" | "w" => -Vector3::x(),
        "f" | "forward" | "n" => Vector3::y(),
        "b" | "back" | "s" => -Vector3::y(),
        "u" | "up" => Vector3::z(),
        "d" | "down" => -Vector3::z(),
        _ => return None,
    };
    Some(v)
}

/// Parse an axes spelling into `C_b^s` (rows: the sensor axes in body
/// components). The error names the `imu_axes` field and the value.
pub fn parse_axes(text: &str) -> Result<Matrix3<f64>, SimError> {
    axes_matrix(text).map_err(SimError::Scenario)
}

/// [`axes_matrix_of`] with an error that stays one line however the text
/// was mangled (control characters shown as `?`).
fn axes_matrix(text: &str) -> Result<Matrix3<f64>, String> {
    axes_matrix_of(text).map_err(|m| {
        m.chars()
            .map(|c| if c.is_control() { '?' } else { c })
            .collect()
    })
}

fn axes_matrix_of(input: &str) -> Result<Matrix3<f64>, String> {
    let text: String = input.chars().take(40).collect();
    let text = if input.chars().nth(40).is_some() {
        text + "..."
    } else {
        text
    };
    let bad = |why: &str| {
        format!(
            "imu_axes '{text}': {why} (expected three letters from F/B/R/L/U/D such as RFU or FRD, or x=...,y=...,z=... with forward/back/right/left/up/down)"
        )
    };
    let t = input.trim();
    let mut rows: [Option<Vector3<f64>>; 3] = [None; 3];
    if t.contains('=') {
        for part in t.split(',') {
            let (k, v) = part
                .split_once('=')
                .ok_or_else(|| bad(&format!("'{}' is not axis=direction", part.trim())))?;
            let i = match k.trim().to_ascii_lowercase().as_str() {
                "x" => 0,
                "y" => 1,
                "z" => 2,
                other => return Err(bad(&format!("unknown sensor axis '{other}'"))),
            };
            if rows[i].is_some() {
                return Err(bad(&format!("sensor axis '{}' given twice", k.trim())));
            }
            rows[i] = Some(
                direction(v.trim())
                    .ok_or_else(|| bad(&format!("unknown direction '{}'", v.trim())))?,
            );
        }
    } else {
        let letters: Vec<char> = t.chars().collect();
        if letters.len() != 3 {
            return Err(bad("not three letters"));
        }
        for (i, c) in letters.iter().enumerate() {
            rows[i] = Some(
                direction(&c.to_string())
                    .ok_or_else(|| bad(&format!("unknown direction '{c}'")))?,
            );
        }
    }
    let mut m = Matrix3::zeros();
    for (i, r) in rows.iter().enumerate() {
        let r = r.ok_or_else(|| bad(&format!("sensor axis '{}' missing", ["x", "y", "z"][i])))?;
        m.set_row(i, &r.transpose());
    }
    // Each row is a signed unit vector; the rows are a rotation iff they are
    // mutually orthogonal (distinct body axes) and right-handed.
    if (m * m.transpose() - Matrix3::identity()).abs().max() > 1e-12 {
        return Err(bad("two sensor axes lie along the same body axis"));
    }
    if m.determinant() < 0.0 {
        return Err(bad("left-handed (determinant -1), not a rotation"));
    }
    Ok(m)
}

impl ImuAxes {
    /// Parse an axes spelling (see the module documentation).
    pub fn parse(text: &str) -> Result<Self, SimError> {
        Self::try_from(text.to_string()).map_err(SimError::Scenario)
    }

    /// The spelling as given.
    pub fn as_str(&self) -> &str {
        &self.text
    }

    /// `C_b^s`: body (RFU) components to the file's axes.
    pub fn body_to_sensor(&self) -> Matrix3<f64> {
        self.body_to_sensor
    }

    /// Whether the file axes are the body frame.
    pub fn is_body(&self) -> bool {
        self.body_to_sensor == Matrix3::identity()
    }

    /// A body-frame sample in the file's axes.
    pub fn to_sensor(&self, s: &ImuSample) -> ImuSample {
        ImuSample {
            t: s.t,
            gyro: self.body_to_sensor * s.gyro,
            accel: self.body_to_sensor * s.accel,
        }
    }

    /// A sample in the file's axes back in the body frame.
    pub fn to_body(&self, s: &ImuSample) -> ImuSample {
        let m = self.body_to_sensor.transpose();
        ImuSample {
            t: s.t,
            gyro: m * s.gyro,
            accel: m * s.accel,
        }
    }

    /// One line naming each file axis, e.g. `x=forward, y=right, z=down`.
    pub fn describe(&self) -> String {
        let name = |r: Vector3<f64>| {
            let names = [("right", "left"), ("forward", "back"), ("up", "down")];
            let i = r.iamax();
            if r[i] > 0.0 { names[i].0 } else { names[i].1 }
        };
        (0..3)
            .map(|i| {
                format!(
                    "{}={}",
                    ["x", "y", "z"][i],
                    name(self.body_to_sensor.row(i).transpose())
                )
            })
            .collect::<Vec<_>>()
            .join(", ")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spellings_agree_and_mistakes_are_named() {
        let frd = parse_axes("FRD").expect("FRD");
        assert_eq!(frd, parse_axes("x=forward,y=right,z=down").expect("long"));
        assert_eq!(frd, parse_axes("ned").expect("NED"));
        assert_eq!(parse_axes("ENU").expect("ENU"), Matrix3::identity());
        // Forward in the body is +x in FRD; up is -z.
        assert_eq!(frd * Vector3::y(), Vector3::x());
        assert_eq!(frd * Vector3::z(), -Vector3::z());
        assert!(parse_axes("x=back,y=right,z=up").is_ok());
        for bad in [
            "RFD",
            "RRU",
            "FR",
            "x=up,y=up,z=left",
            "x=fwd,y=r,z=u",
            "x=f,y=r",
        ] {
            let e = parse_axes(bad).expect_err(bad).to_string();
            assert!(e.contains("imu_axes") && e.contains(bad), "{e}");
        }
        let a = ImuAxes::parse("FLU").expect("FLU");
        assert_eq!(a.describe(), "x=forward, y=left, z=up");
    }

    /// A mangled spelling gives a one-line error (found by
    /// tests/fuzz_inputs.rs: the text was echoed verbatim).
    #[test]
    fn errors_stay_on_one_line() {
        let long = "F".repeat(5000);
        for text in ["FR\nD", "F\rRD", "x=f,y=l\n,z=q", long.as_str()] {
            let m = ImuAxes::parse(text).expect_err("not axes").to_string();
            assert!(!m.contains(['\n', '\r']) && m.len() < 1000, "{m:?}");
        }
    }
}
