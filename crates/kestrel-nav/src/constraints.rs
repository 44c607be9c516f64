//! Motion constraints as measurement models: the non-holonomic constraint
//! (NHC) of a land vehicle and the zero-velocity update (ZUPT) at a
//! standstill.
//!
//! # Symbols and frames
//! - `n`: local ENU navigation frame; `b`: body right-forward-up (the
//!   vehicle frame: the set-up's axes rotate the sensor into it).
//! - `C = C_b^n` (body to navigation), `v` the INS velocity in `n`,
//!   `v_b = C^T v` the velocity in the body frame.
//! - Error state `x = [phi, dv, ...]` with the navigator's convention
//!   "computed minus true": `C_comp = (I - [phi x]) C_true`,
//!   `v_comp = v_true + dv`.
//!
//! # NHC (Groves, *Principles of GNSS, Inertial, and Multisensor Integrated
//! Navigation Systems*, 2nd ed., 2013, sec. 16.2.5; Shin, *Estimation
//! Techniques for Low-Cost Inertial Navigation*, 2005, sec. 5.2)
//! A wheeled vehicle on a road neither slides sideways nor leaves the road:
//! the right and up components of `v_b` are zero (up to noise `sigma`).
//! To first order
//! `v_b,comp = v_b,true + C^T dv - C^T [v x] phi`, so the measurement
//! `z = 0 - v_b,comp` (rows right and up) is predicted by
//! `H = [C^T [v x], -C^T]` on `(phi, dv)`, zero elsewhere.

use kestrel_estimate::MeasurementModel;
use nalgebra::{Matrix2, Matrix2x3, SMatrix, SVector, Vector2, Vector3};

use crate::attitude::skew;
use crate::mechanization::NavState;

/// Settings of the non-holonomic constraint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NhcConfig {
    /// Apply it at all (default false).
    pub enabled: bool,
    /// Standard deviation of the lateral and vertical body velocity (m/s;
    /// default 0.1: tyre slip, suspension and mounting residuals).
    pub sigma: f64,
    /// Rate at which it is applied (Hz; default 10).
    pub rate_hz: f64,
    /// Off below this speed (m/s; default 1: at a stop the constraint
    /// says nothing and a creeping vehicle may pivot).
    pub min_speed: f64,
    /// Off while the body turns faster than this about any axis (rad/s;
    /// default 0.5, about 29 deg/s: hard turns skid, and the lever arm of
    /// the IMU to the rear axle adds lateral velocity).
    pub max_rate: f64,
    /// Off while the filter's heading sigma exceeds this (rad; default
    /// 8 deg): with a heading still converging, the constraint pulls the
    /// velocity along a wrong direction and fights the GNSS (drive_0708
    /// with the course taken at 2 m/s and a 15 s outage right after it:
    /// 250 m off with no limit, 11.7 m with 8 deg; 3 deg costs 0.15 m of
    /// E / N RMS in the 3 s + 2 m protocol).
    pub max_heading_sigma: f64,
    /// Mounting of the body frame in the vehicle: the direction of travel
    /// in the body frame as `[pitch, yaw]` (rad; pitch up, yaw to the right
    /// of the body forward axis; default `[0, 0]`). See
    /// [`estimate_mounting`].
    pub mounting: [f64; 2],
}

impl Default for NhcConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            sigma: 0.1,
            rate_hz: 10.0,
            min_speed: 1.0,
            max_rate: 0.5,
            max_heading_sigma: 8f64.to_radians(),
            mounting: [0.0, 0.0],
        }
    }
}

impl NhcConfig {
    /// Check the values.
    pub fn validate(&self) -> Result<(), crate::error::NavError> {
        use crate::error::positive;
        positive("nhc.sigma", self.sigma)?;
        positive("nhc.rate_hz", self.rate_hz)?;
        positive("nhc.min_speed", self.min_speed)?;
        positive("nhc.max_rate", self.max_rate)?;
        positive("nhc.max_heading_sigma", self.max_heading_sigma)?;
        if !self
            .mounting
            .iter()
            .all(|a| a.is_finite() && a.abs() < std::f64::consts::FRAC_PI_4)
        {
            return Err(crate::error::NavError::Config {
                name: "nhc.mounting",
                message: format!(
                    "{:?} rad: expected finite angles within 45 deg (larger ones are axes, for imu.axes)",
                    self.mounting
                ),
            });
        }
        Ok(())
    }

    /// The two body-frame unit vectors orthogonal to the direction of
    /// travel (vehicle right and up), as rows.
    pub fn axes(&self) -> Matrix2x3<f64> {
        let [p, y] = self.mounting;
        let f = Vector3::new(y.sin() * p.cos(), y.cos() * p.cos(), p.sin());
        let r = f.cross(&Vector3::z()).normalize();
        let u = r.cross(&f);
        Matrix2x3::from_rows(&[r.transpose(), u.transpose()])
    }
}

/// The mounting of the body frame in a land vehicle from a solution
/// without the constraint (a calibration pass): the median direction of
/// the body-frame velocity over the records faster than `min_speed`, as
/// `[pitch, yaw]` (rad), with the records used. `None` with fewer than 100.
///
/// `records` carry ENU velocity and roll, pitch, yaw; the body velocity is
/// `C^T v`. The median makes turns, slips and bumps irrelevant.
pub fn estimate_mounting(
    records: &[crate::integrator::SolutionRecord],
    min_speed: f64,
) -> Option<([f64; 2], usize)> {
    let mut p = Vec::new();
    let mut y = Vec::new();
    for r in records {
        let v = r.vel;
        if !(v[0].hypot(v[1]) > min_speed) {
            continue;
        }
        let q = crate::attitude::quat_from_euler(r.rpy[0], r.rpy[1], r.rpy[2]);
        let vb = q.inverse() * v;
        if !(vb[1] > 0.0) {
            continue;
        }
        p.push(vb[2].atan2(vb[0].hypot(vb[1])));
        y.push(vb[0].atan2(vb[1]));
    }
    if p.len() < 100 {
        return None;
    }
    let med = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let n = p.len();
    Some(([med(&mut p), med(&mut y)], n))
}

/// The NHC measurement at a nominal state: `z` and the model.
#[derive(Debug, Clone, PartialEq)]
pub struct NonHolonomic<const N: usize> {
    h: SMatrix<f64, 2, N>,
    r: Matrix2<f64>,
}

impl<const N: usize> NonHolonomic<N> {
    /// The model at `nav` with standard deviation `sigma` (m/s) per row,
    /// for the vehicle's right and up axes `m` in the body frame (rows, see
    /// [`NhcConfig::axes`]), and the measurement `z = -m v_b`.
    pub fn new(nav: &NavState, m: &Matrix2x3<f64>, sigma: f64) -> (Self, Vector2<f64>) {
        let c = nav.q_nb.to_rotation_matrix().into_inner();
        let mct = m * c.transpose();
        let h_phi = mct * skew(&nav.vel);
        let mut h = SMatrix::<f64, 2, N>::zeros();
        h.fixed_view_mut::<2, 3>(0, 0).copy_from(&h_phi);
        h.fixed_view_mut::<2, 3>(0, 3).copy_from(&(-mct));
        let z = -(mct * nav.vel);
        (
            Self {
                h,
                r: Matrix2::identity() * sigma * sigma,
            },
            z,
        )
    }
}

impl<const N: usize> MeasurementModel<f64, N, 2> for NonHolonomic<N> {
    fn predict(&self, dx: &SVector<f64, N>) -> Vector2<f64> {
        self.h * dx
    }
    fn jacobian(&self, _dx: &SVector<f64, N>) -> SMatrix<f64, 2, N> {
        self.h
    }
    fn noise(&self, _dx: &SVector<f64, N>) -> Matrix2<f64> {
        self.r
    }
}

/// Settings of the zero-velocity update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ZuptConfig {
    /// Apply it at all (default false).
    pub enabled: bool,
    /// Standard deviation of the velocity at a standstill (m/s per axis;
    /// default 0.02: an idling engine, a hand holding a device).
    pub sigma: f64,
    /// Rate at which it is applied while standing (Hz; default 10).
    pub rate_hz: f64,
    /// Off when the INS speed exceeds this (m/s; default 1): the standstill
    /// detector also fires, rarely, on smooth cruising or creeping, where a
    /// zero velocity would be a gross error.
    pub max_speed: f64,
    /// The standstill detector (the start-up's by default).
    pub standstill: crate::alignment::StandstillConfig,
    /// Applied only once the detector has said "still" this long in a row
    /// (s; default 1): its window statistic lags the start of motion
    /// (drive_0708, 3 s + 2 m: applied at once, the ZUPT made the north RMS
    /// 3.08 m against 2.11 m without; after 1 s still, 2.105 m, and the up
    /// RMS 1.205 m against 1.303 m).
    pub min_still_s: f64,
}

impl Default for ZuptConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            sigma: 0.02,
            rate_hz: 10.0,
            max_speed: 1.0,
            standstill: crate::alignment::StandstillConfig::default(),
            min_still_s: 1.0,
        }
    }
}

impl ZuptConfig {
    /// Check the values.
    pub fn validate(&self) -> Result<(), crate::error::NavError> {
        use crate::error::positive;
        positive("zupt.sigma", self.sigma)?;
        positive("zupt.rate_hz", self.rate_hz)?;
        positive("zupt.max_speed", self.max_speed)?;
        positive("zupt.min_still_s", self.min_still_s)?;
        self.standstill.validate()
    }
}

/// The ZUPT measurement `z = 0 - v` (ENU) at a nominal state; to first
/// order `-dv` (Groves 2013, sec. 15.3.1).
#[derive(Debug, Clone, PartialEq)]
pub struct ZeroVelocity<const N: usize> {
    h: SMatrix<f64, 3, N>,
    r: nalgebra::Matrix3<f64>,
}

impl<const N: usize> ZeroVelocity<N> {
    /// The model with standard deviation `sigma` (m/s per axis) and the
    /// measurement at `nav`.
    pub fn new(nav: &NavState, sigma: f64) -> (Self, Vector3<f64>) {
        let mut h = SMatrix::<f64, 3, N>::zeros();
        for i in 0..3 {
            h[(i, 3 + i)] = -1.0;
        }
        (
            Self {
                h,
                r: nalgebra::Matrix3::identity() * sigma * sigma,
            },
            -nav.vel,
        )
    }
}

impl<const N: usize> MeasurementModel<f64, N, 3> for ZeroVelocity<N> {
    fn predict(&self, dx: &SVector<f64, N>) -> Vector3<f64> {
        self.h * dx
    }
    fn jacobian(&self, _dx: &SVector<f64, N>) -> SMatrix<f64, 3, N> {
        self.h
    }
    fn noise(&self, _dx: &SVector<f64, N>) -> nalgebra::Matrix3<f64> {
        self.r
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::attitude::{quat_from_euler, quat_from_rotvec};
    use nalgebra::Vector3;

    /// The linearised `z = H x` against the exact body velocity of a state
    /// perturbed from one that obeys the constraint.
    #[test]
    fn jacobian_matches_the_exact_body_velocity() {
        let q = quat_from_euler(0.05, -0.03, 1.1);
        // Forward 12 m/s in the body (y), nothing sideways or up.
        let truth = NavState {
            t: 0.0,
            lat: 0.7,
            lon: 0.2,
            h: 100.0,
            vel: q * Vector3::new(0.0, 12.0, 0.0),
            q_nb: q,
        };
        let phi = Vector3::new(2e-3, -1e-3, 4e-3);
        let dv = Vector3::new(0.05, -0.02, 0.03);
        // Computed = truth perturbed by the error (the inverse of the
        // navigator's injection q <- exp(phi) q, v <- v - dv).
        let comp = NavState {
            q_nb: quat_from_rotvec(&(-phi)) * truth.q_nb,
            vel: truth.vel + dv,
            ..truth
        };
        let axes = NhcConfig::default().axes();
        assert!((axes - Matrix2x3::new(1.0, 0.0, 0.0, 0.0, 0.0, 1.0)).norm() < 1e-15);
        let (m, z) = NonHolonomic::<15>::new(&comp, &axes, 0.1);
        let mut x = SVector::<f64, 15>::zeros();
        x.fixed_rows_mut::<3>(0).copy_from(&phi);
        x.fixed_rows_mut::<3>(3).copy_from(&dv);
        let zp = m.predict(&x);
        // Second-order small: |phi|^2 |v| ~ 2e-4 m/s.
        assert!((z - zp).norm() < 3e-4, "z {z:?} predicted {zp:?}");
        assert!(z.norm() > 1e-2, "the perturbation is visible: {z:?}");
    }

    /// A body mounted 7 deg nose-up and 5 deg to the left of the travel
    /// direction: the axes are orthogonal to it, and the mounting is found
    /// again from records of such a drive.
    #[test]
    fn mounting_axes_and_estimate() {
        let cfg = NhcConfig {
            mounting: [7f64.to_radians(), -5f64.to_radians()],
            ..NhcConfig::default()
        };
        let [p, y] = cfg.mounting;
        let f = Vector3::new(y.sin() * p.cos(), y.cos() * p.cos(), p.sin());
        let m = cfg.axes();
        assert!((m * f).norm() < 1e-15);
        assert!((m * m.transpose() - Matrix2::identity()).norm() < 1e-15);
        let records: Vec<crate::integrator::SolutionRecord> = (0..200)
            .map(|k| {
                let yaw = 0.03 * k as f64;
                let q = quat_from_euler(0.01, -0.02, yaw);
                let v = q * (f * 10.0);
                crate::integrator::SolutionRecord {
                    t: k as f64,
                    lat: 0.7,
                    lon: 0.2,
                    h: 0.0,
                    vel: v,
                    rpy: Vector3::new(0.01, -0.02, yaw),
                    sd_pos: Vector3::zeros(),
                    sd_vel: Vector3::zeros(),
                    sd_att: Vector3::zeros(),
                    gyro_bias: Vector3::zeros(),
                    accel_bias: Vector3::zeros(),
                    antenna: (0.7, 0.2, 0.0),
                }
            })
            .collect();
        let (est, n) = estimate_mounting(&records, 1.0).expect("enough records");
        assert_eq!(n, 200);
        assert!(
            (est[0] - p).abs() < 1e-9 && (est[1] - y).abs() < 1e-9,
            "{est:?}"
        );
    }
}
