//! Strapdown mechanization in the local-level ENU frame.
//!
//! The "one plus previous sample" algorithm of Shin (2001, *Accuracy
//! Improvement of Low Cost INS/GPS for Land Applications*, sec. 2.3; also
//! Savage 1998, *Strapdown Inertial Navigation Integration Algorithm Design*):
//! - velocity: rotational and sculling compensation
//!   `dv_fb = dv + dtheta x dv / 2 + (dtheta_prev x dv + dv_prev x dtheta) / 12`,
//!   navigation-frame rotation `zeta = (omega_ie + omega_en) dt` at the interval
//!   midpoint, `dv_fn = (I - [zeta x] / 2) C_b^n dv_fb`, gravity and Coriolis
//!   `(g - (2 omega_ie + omega_en) x v) dt` at the midpoint;
//! - position: midpoint velocity, midpoint radii;
//! - attitude: rotation vector with two-sample coning correction
//!   `phi = dtheta + dtheta_prev x dtheta / 12`,
//!   `q_nb(k) = exp(-zeta) q_nb(k-1) exp(phi)`.
//!
//! Frames and units as in the crate docs: ENU navigation frame, right-forward-up
//! body frame, latitude/longitude in rad, height in m, velocity ENU in m/s.

use nalgebra::{UnitQuaternion, Vector3};

use crate::attitude::{euler_from_quat, quat_from_rotvec, skew};
use crate::earth::{earth_rate_n, gravity_n, radii, transport_rate_n};
use crate::imu::ImuIncrement;

/// The navigation state the mechanization integrates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavState {
    /// Time (s).
    pub t: f64,
    /// Geodetic latitude (rad).
    pub lat: f64,
    /// Longitude (rad).
    pub lon: f64,
    /// Ellipsoidal height (m).
    pub h: f64,
    /// Velocity ENU (m/s).
    pub vel: Vector3<f64>,
    /// Body-to-ENU attitude.
    pub q_nb: UnitQuaternion<f64>,
}

impl NavState {
    /// Roll, pitch, yaw (rad) in the crate's Euler convention.
    pub fn euler(&self) -> (f64, f64, f64) {
        euler_from_quat(&self.q_nb)
    }

    /// Position as `(lat, lon, h)`.
    pub fn position(&self) -> (f64, f64, f64) {
        (self.lat, self.lon, self.h)
    }
}

/// Advance position from `(lat, lon, h)` with a constant velocity `v` over `dt`,
/// using midpoint height and latitude for the radii.
fn integrate_position(lat: f64, lon: f64, h: f64, v: &Vector3<f64>, dt: f64) -> (f64, f64, f64) {
    let h1 = h + v[2] * dt;
    let h_mid = 0.5 * (h + h1);
    let (rm, _) = radii(lat);
    let mut lat1 = lat + v[1] / (rm + h_mid) * dt;
    // One refinement with the radius at the mid latitude.
    let (rm_mid, _) = radii(0.5 * (lat + lat1));
    lat1 = lat + v[1] / (rm_mid + h_mid) * dt;
    let lat_mid = 0.5 * (lat + lat1);
    let (_, rn_mid) = radii(lat_mid);
    let lon1 = lon + v[0] / ((rn_mid + h_mid) * lat_mid.cos()) * dt;
    (lat1, lon1, h1)
}

/// A strapdown integrator: the nominal state plus the previous increment the
/// coning and sculling corrections need.
#[derive(Debug, Clone, PartialEq)]
pub struct Strapdown {
    state: NavState,
    prev: Option<ImuIncrement>,
}

impl Strapdown {
    /// Start from `state`; the first step has no previous increment (its
    /// coning and sculling terms are zero).
    pub fn new(state: NavState) -> Self {
        Self { state, prev: None }
    }

    /// The current state.
    pub fn state(&self) -> &NavState {
        &self.state
    }

    /// Replace the state (feedback of filter corrections); keeps the previous
    /// increment.
    pub fn set_state(&mut self, state: NavState) {
        self.state = state;
    }

    /// Forget the previous increment (after a data gap).
    pub fn clear_history(&mut self) {
        self.prev = None;
    }

    /// Integrate one increment. Intervals of zero length are ignored.
    pub fn step(&mut self, inc: &ImuIncrement) {
        if !(inc.dt > 0.0) {
            return;
        }
        let prev = self.prev.unwrap_or(*inc);
        // Scale the previous increment to this interval's length so that the
        // two-sample corrections stay consistent under a varying dt.
        let r = if prev.dt > 0.0 { inc.dt / prev.dt } else { 1.0 };
        let (dth_p, dv_p) = (prev.dtheta * r, prev.dv * r);
        self.state = mechanize(&self.state, inc, &dth_p, &dv_p);
        self.prev = Some(*inc);
    }
}

/// One mechanization step from `s` with increment `inc` and the previous
/// increments `dth_p`, `dv_p` (equal-length interval).
pub fn mechanize(
    s: &NavState,
    inc: &ImuIncrement,
    dth_p: &Vector3<f64>,
    dv_p: &Vector3<f64>,
) -> NavState {
    let dt = inc.dt;
    let (dth, dv) = (inc.dtheta, inc.dv);
    let c_pre = s.q_nb.to_rotation_matrix().into_inner();
    // Velocity increment in the body frame at t_{k-1}: rotation + sculling.
    let dv_fb = dv + dth.cross(&dv) * 0.5 + (dth_p.cross(&dv) + dv_p.cross(&dth)) / 12.0;
    let vel_terms = |lat: f64, h: f64, v: &Vector3<f64>| {
        let wie = earth_rate_n(lat);
        let wen = transport_rate_n(lat, h, v);
        let zeta = (wie + wen) * dt;
        let dv_fn = (nalgebra::Matrix3::identity() - skew(&zeta) * 0.5) * (c_pre * dv_fb);
        let dv_gcor = (gravity_n(lat, h) - (wie * 2.0 + wen).cross(v)) * dt;
        (dv_fn, dv_gcor, zeta)
    };
    // First pass at t_{k-1}, to extrapolate the midpoint.
    let (dv_fn0, dv_g0, _) = vel_terms(s.lat, s.h, &s.vel);
    let v_mid0 = s.vel + (dv_fn0 + dv_g0) * 0.5;
    let (lat_m, _, h_m) = integrate_position(s.lat, s.lon, s.h, &v_mid0, 0.5 * dt);
    // Second pass at the midpoint.
    let (dv_fn, dv_g, _) = vel_terms(lat_m, h_m, &v_mid0);
    let vel = s.vel + dv_fn + dv_g;
    let v_mid = (s.vel + vel) * 0.5;
    let (lat, lon, h) = integrate_position(s.lat, s.lon, s.h, &v_mid, dt);
    // Attitude with the navigation-frame rotation at the true midpoint.
    let lat_mid = 0.5 * (s.lat + lat);
    let h_mid = 0.5 * (s.h + h);
    let zeta = (earth_rate_n(lat_mid) + transport_rate_n(lat_mid, h_mid, &v_mid)) * dt;
    let phi = dth + dth_p.cross(&dth) / 12.0;
    let q = quat_from_rotvec(&(-zeta)) * s.q_nb * quat_from_rotvec(&phi);
    NavState {
        t: inc.t,
        lat,
        lon,
        h,
        vel,
        q_nb: UnitQuaternion::new_normalize(q.into_inner()),
    }
}
