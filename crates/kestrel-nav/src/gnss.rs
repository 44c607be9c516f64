//! GNSS measurement models of the INS error state (loosely coupled).
//!
//! The measurement is `z = GNSS - INS` at the antenna, in local ENU metres
//! (position) and m/s (velocity). With "computed minus true" INS errors the
//! predicted measurement is `H dx` with
//! - position: `H = [-(C l)x, 0, -D, 0...]`, `D` mapping `(dL, dlambda, dh)` to
//!   ENU metres (`E: (R_N + h) cos L`, `N: R_M + h`, `U: 1`), `l` the antenna
//!   lever arm in the body frame, since `r_ant = r_imu + C_b^n l` and
//!   `C(computed) l = C l + (C l) x phi`;
//! - velocity: `H = [-(C (omega_ib x l)) x, -I, 0...]`.
//!
//! Note the source paper's `H = [I_6 0]` selects attitude and velocity; that
//! is its defect 2, not repeated here.

use kestrel_estimate::MeasurementModel;
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

use crate::attitude::skew;
use crate::earth::{earth_rate_n, radii, transport_rate_n};
use crate::mechanization::NavState;

/// Antenna position `(lat, lon, h)` of an INS state with lever arm `l`
/// (body frame, m).
pub fn antenna_position(nav: &NavState, lever: &Vector3<f64>) -> (f64, f64, f64) {
    let d = nav.q_nb * lever;
    let (rm, rn) = radii(nav.lat);
    (
        nav.lat + d[1] / (rm + nav.h),
        nav.lon + d[0] / ((rn + nav.h) * nav.lat.cos()),
        nav.h + d[2],
    )
}

/// Antenna velocity ENU of an INS state with lever arm `l` and body rate `omega_ib^b`.
pub fn antenna_velocity(
    nav: &NavState,
    lever: &Vector3<f64>,
    omega_ib: &Vector3<f64>,
) -> Vector3<f64> {
    let c = nav.q_nb.to_rotation_matrix().into_inner();
    let w_in = earth_rate_n(nav.lat) + transport_rate_n(nav.lat, nav.h, &nav.vel);
    nav.vel + c * omega_ib.cross(lever) - w_in.cross(&(c * lever))
}

fn position_rows<const N: usize>(nav: &NavState, lever: &Vector3<f64>) -> SMatrix<f64, 3, N> {
    let c = nav.q_nb.to_rotation_matrix().into_inner();
    let (rm, rn) = radii(nav.lat);
    let mut h = SMatrix::<f64, 3, N>::zeros();
    h.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&(-skew(&(c * lever))));
    h[(0, 7)] = -(rn + nav.h) * nav.lat.cos();
    h[(1, 6)] = -(rm + nav.h);
    h[(2, 8)] = -1.0;
    h
}

/// GNSS position: `z = r_GNSS - r_INS,antenna` in ENU metres (`M = 3`).
#[derive(Debug, Clone, PartialEq)]
pub struct GnssPosition<const N: usize> {
    h: SMatrix<f64, 3, N>,
    r: Matrix3<f64>,
}

impl<const N: usize> GnssPosition<N> {
    /// The model at the INS state `nav`, lever arm `lever` (body, m) and
    /// per-axis ENU standard deviations `sigma` (m).
    pub fn new(nav: &NavState, lever: &Vector3<f64>, sigma: &Vector3<f64>) -> Self {
        Self {
            h: position_rows(nav, lever),
            r: Matrix3::from_diagonal(&sigma.component_mul(sigma)),
        }
    }
}

impl<const N: usize> MeasurementModel<f64, N, 3> for GnssPosition<N> {
    fn predict(&self, dx: &SVector<f64, N>) -> Vector3<f64> {
        self.h * dx
    }
    fn jacobian(&self, _dx: &SVector<f64, N>) -> SMatrix<f64, 3, N> {
        self.h
    }
    fn noise(&self, _dx: &SVector<f64, N>) -> Matrix3<f64> {
        self.r
    }
}

/// GNSS position and velocity: `z = [r_GNSS - r_INS; v_GNSS - v_INS]` at the
/// antenna (`M = 6`).
#[derive(Debug, Clone, PartialEq)]
pub struct GnssPosVel<const N: usize> {
    h: SMatrix<f64, 6, N>,
    r: SMatrix<f64, 6, 6>,
}

impl<const N: usize> GnssPosVel<N> {
    /// The model at `nav` with lever arm, body rate and per-axis ENU sigmas of
    /// position (m) and velocity (m/s).
    pub fn new(
        nav: &NavState,
        lever: &Vector3<f64>,
        omega_ib: &Vector3<f64>,
        sigma_pos: &Vector3<f64>,
        sigma_vel: &Vector3<f64>,
    ) -> Self {
        let c = nav.q_nb.to_rotation_matrix().into_inner();
        let mut h = SMatrix::<f64, 6, N>::zeros();
        h.fixed_view_mut::<3, N>(0, 0)
            .copy_from(&position_rows::<N>(nav, lever));
        h.fixed_view_mut::<3, 3>(3, 0)
            .copy_from(&(-skew(&(c * omega_ib.cross(lever)))));
        h.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&(-Matrix3::identity()));
        let mut d = SVector::<f64, 6>::zeros();
        d.fixed_rows_mut::<3>(0)
            .copy_from(&sigma_pos.component_mul(sigma_pos));
        d.fixed_rows_mut::<3>(3)
            .copy_from(&sigma_vel.component_mul(sigma_vel));
        Self {
            h,
            r: SMatrix::from_diagonal(&d),
        }
    }
}

impl<const N: usize> MeasurementModel<f64, N, 6> for GnssPosVel<N> {
    fn predict(&self, dx: &SVector<f64, N>) -> SVector<f64, 6> {
        self.h * dx
    }
    fn jacobian(&self, _dx: &SVector<f64, N>) -> SMatrix<f64, 6, N> {
        self.h
    }
    fn noise(&self, _dx: &SVector<f64, N>) -> SMatrix<f64, 6, 6> {
        self.r
    }
}
