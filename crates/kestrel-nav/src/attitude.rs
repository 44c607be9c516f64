//! Attitude: the body-to-navigation rotation `C_b^n`, its quaternion, Euler
//! angles and rotation-vector updates.
//!
//! Frames: body `b` is right-forward-up (x right, y forward, z up); navigation
//! `n` is East-North-Up. Euler angles (the Chinese-literature ENU convention of
//! the source paper): `C_b^n = R_z(-yaw) R_x(pitch) R_y(roll)` where
//! - `pitch` rotates about the body x (right) axis, positive nose up,
//! - `roll` rotates about the body y (forward) axis, positive right wing down,
//! - `yaw` is the heading, clockwise from north (0 = north, pi/2 = east).

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

/// An angle wrapped into `[-pi, pi)` (rad).
pub(crate) fn wrap_pi(a: f64) -> f64 {
    (a + core::f64::consts::PI).rem_euclid(core::f64::consts::TAU) - core::f64::consts::PI
}

/// Skew-symmetric matrix `[v x]` with `[v x] w = v x w`.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v[2], v[1], v[2], 0.0, -v[0], -v[1], v[0], 0.0)
}

/// `C_b^n` from roll, pitch and yaw (rad) in the convention above.
pub fn dcm_from_euler(roll: f64, pitch: f64, yaw: f64) -> Matrix3<f64> {
    let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), -yaw);
    let rx = Rotation3::from_axis_angle(&Vector3::x_axis(), pitch);
    let ry = Rotation3::from_axis_angle(&Vector3::y_axis(), roll);
    (rz * rx * ry).into_inner()
}

/// The body-to-ENU quaternion from roll, pitch and yaw (rad).
pub fn quat_from_euler(roll: f64, pitch: f64, yaw: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_matrix(&dcm_from_euler(roll, pitch, yaw))
}

/// Roll, pitch and yaw (rad; yaw in `[0, 2 pi)`) from `C_b^n`.
///
/// With `C = R_z(-y) R_x(p) R_y(r)`: `C[2][1] = sin p`, `C[2][0] = -cos p sin r`,
/// `C[2][2] = cos p cos r`, `C[0][1] = sin y cos p`, `C[1][1] = cos y cos p`.
pub fn euler_from_dcm(c: &Matrix3<f64>) -> (f64, f64, f64) {
    let pitch = c[(2, 1)].clamp(-1.0, 1.0).asin();
    let roll = (-c[(2, 0)]).atan2(c[(2, 2)]);
    let yaw = c[(0, 1)].atan2(c[(1, 1)]).rem_euclid(std::f64::consts::TAU);
    (roll, pitch, yaw)
}

/// Roll, pitch, yaw (rad) of a body-to-ENU quaternion.
pub fn euler_from_quat(q: &UnitQuaternion<f64>) -> (f64, f64, f64) {
    euler_from_dcm(q.to_rotation_matrix().matrix())
}

/// The quaternion of a rotation vector `phi` (exact, any magnitude).
pub fn quat_from_rotvec(phi: &Vector3<f64>) -> UnitQuaternion<f64> {
    UnitQuaternion::from_scaled_axis(*phi)
}
