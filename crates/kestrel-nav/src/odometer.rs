//! Wheel-speed (odometer) aiding of a land vehicle: its forward speed in
//! its own frame, with a scale-factor state.
//!
//! # Symbols and frames
//! - `n`: the ENU navigation frame; `b`: the IMU body frame; `f`: the
//!   vehicle's forward axis in `b` (unit; from the mounting of the
//!   non-holonomic constraint, [`crate::constraints::NhcConfig::forward`]).
//! - `C = C_b^n`; `v`: ENU velocity (m/s); `phi`: attitude error; `dv =
//!   v_ins - v_true` (the navigator's error conventions, see
//!   [`crate::constraints`]).
//! - `u = f^T C^T v_true`: the forward speed; the sensor reads
//!   `y = (1 + k) u + w` (`k`: the scale-factor error of wheel radius, tyre
//!   pressure, load; `w`: white noise of standard deviation `sigma`).
//! - `k_hat`: the estimate of `k`; the error state `dk = k - k_hat` (true
//!   minus estimate, as the navigator's other sensor-error states; injected
//!   `k_hat += dk`).
//!
//! # Model
//! The speed corrected with the estimate is, to first order,
//! `y / (1 + k_hat) = u (1 + dk / (1 + k_hat)) + w / (1 + k_hat)`; the INS
//! forward speed is `f^T C^T v_ins = u + f^T C^T dv - f^T C^T [v x] phi`
//! (first order, as the NHC's body velocity). So the measurement
//! `z = y / (1 + k_hat) - f^T C^T v_ins` is predicted by
//! `H = [f^T C^T [v x], -f^T C^T]` on `(phi, dv)` and `u / (1 + k_hat)` on
//! `dk`: the forward row of the NHC's body-velocity model (Groves,
//! *Principles of GNSS, Inertial, and Multisensor Integrated Navigation
//! Systems*, 2nd ed., 2013, the odometer-aided INS of chapter 16), with the
//! scale factor as a state (as KF-GINS' odometer update).
//!
//! With a model that carries the scale factor ([`crate::model::Ins16`]) `dk`
//! is estimated. [`Odometer::new`] without the state adds the scale
//! factor's uncertainty to the measurement noise, `R = (sigma^2 + (u
//! sigma_k)^2) / (1 + k_hat)^2`; that treats a constant error as white
//! noise, which a 10 Hz filter averages away: on the simulated paper
//! vehicle with a 2 % scale error it made the 15-state solution worse than
//! no odometer at all (3 s + 2 m GNSS, seed 1: 7.30 m horizontal RMS
//! against 2.48 m), so the navigator uses readings only with the 16-state
//! model and skips them, with a warning, with the others.
//!
//! Not modelled: the lever arm from the IMU to the wheel (its forward
//! component `omega x l` is the yaw rate times the lateral offset: 0.05 m/s at
//! 10 deg/s and 0.3 m; updates above [`OdometerConfig::max_rate`] are
//! skipped), and wheel slip, which the update's gate rejects.

use kestrel_estimate::MeasurementModel;
use nalgebra::{SMatrix, SVector, Vector1, Vector3};

use crate::attitude::skew;
use crate::error::NavError;
use crate::mechanization::NavState;

/// One wheel-speed reading: the vehicle's forward speed (signed: negative
/// when reversing) at time `t`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WheelSpeed {
    /// Time (s, the IMU's time base).
    pub t: f64,
    /// Forward speed as the sensor reports it (m/s).
    pub speed: f64,
}

/// Settings of the odometer update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdometerConfig {
    /// Standard deviation of one reading (m/s; default 0.1).
    pub sigma: f64,
    /// The scale factor the readings carry, as far as it is known (a
    /// fraction: 0.01 reads 1 % fast; default 0).
    pub scale: f64,
    /// Its standard deviation (default 0.02: a tyre's radius is known to a
    /// few percent): the initial sigma of the scale-factor state where the
    /// model has one, the consider term of `R` where it has not.
    pub scale_sigma: f64,
    /// No update above this body rate (rad/s; default 0.5), where the lever
    /// arm to the wheels is no longer negligible.
    pub max_rate: f64,
    /// Nor while the heading's standard deviation is above this (rad;
    /// default 8 deg: the forward axis is not known yet).
    pub max_heading_sigma: f64,
    /// A reading is used at the first IMU sample at or after its time, if
    /// that is no later than this (s; default 0.05); later, it is dropped.
    pub max_age_s: f64,
}

impl Default for OdometerConfig {
    fn default() -> Self {
        Self {
            sigma: 0.1,
            scale: 0.0,
            scale_sigma: 0.02,
            max_rate: 0.5,
            max_heading_sigma: 8f64.to_radians(),
            max_age_s: 0.05,
        }
    }
}

impl OdometerConfig {
    /// Check every field.
    pub fn validate(&self) -> Result<(), NavError> {
        use crate::error::positive;
        positive("odometer.sigma", self.sigma)?;
        positive("odometer.scale_sigma", self.scale_sigma)?;
        positive("odometer.max_rate", self.max_rate)?;
        positive("odometer.max_heading_sigma", self.max_heading_sigma)?;
        positive("odometer.max_age_s", self.max_age_s)?;
        if !(self.scale.is_finite() && self.scale.abs() < 0.5) {
            return Err(NavError::Config {
                name: "odometer.scale",
                message: format!("{}: expected a fraction within (-0.5, 0.5)", self.scale),
            });
        }
        Ok(())
    }
}

/// The odometer measurement `z = y / (1 + k_hat) - f^T C^T v_ins` (see the
/// module docs) for an `N`-state error model.
#[derive(Debug, Clone, PartialEq)]
pub struct Odometer<const N: usize> {
    h: SMatrix<f64, 1, N>,
    r: f64,
}

impl<const N: usize> Odometer<N> {
    /// The model and its measurement at `nav` for the reading `y` (m/s),
    /// the forward axis `f` (body frame, unit), the scale-factor estimate
    /// `k_hat` and the settings `cfg`; `scale_state`: the index of `dk` in
    /// the error state, or `None` (then the scale factor's uncertainty goes
    /// into `R`).
    pub fn new(
        nav: &NavState,
        f: &Vector3<f64>,
        y: f64,
        k_hat: f64,
        scale_state: Option<usize>,
        cfg: &OdometerConfig,
    ) -> (Self, Vector1<f64>) {
        let c = nav.q_nb.to_rotation_matrix().into_inner();
        let fct = f.transpose() * c.transpose();
        let u = (fct * nav.vel)[(0, 0)];
        let g = 1.0 + k_hat;
        let mut h = SMatrix::<f64, 1, N>::zeros();
        h.fixed_view_mut::<1, 3>(0, 0)
            .copy_from(&(fct * skew(&nav.vel)));
        h.fixed_view_mut::<1, 3>(0, 3).copy_from(&(-fct));
        let mut var = cfg.sigma * cfg.sigma;
        match scale_state.filter(|k| *k < N) {
            Some(k) => h[(0, k)] = u / g,
            None => var += (u * cfg.scale_sigma).powi(2),
        }
        (
            Self {
                h,
                r: var / (g * g),
            },
            Vector1::new(y / g - u),
        )
    }
}

impl<const N: usize> MeasurementModel<f64, N, 1> for Odometer<N> {
    fn predict(&self, dx: &SVector<f64, N>) -> Vector1<f64> {
        self.h * dx
    }
    fn jacobian(&self, _dx: &SVector<f64, N>) -> SMatrix<f64, 1, N> {
        self.h
    }
    fn noise(&self, _dx: &SVector<f64, N>) -> nalgebra::Matrix1<f64> {
        nalgebra::Matrix1::new(self.r)
    }
}

/// Check a series of readings: finite, time strictly increasing.
pub fn check_readings(odo: &[WheelSpeed]) -> Result<(), NavError> {
    for (i, w) in odo.iter().enumerate() {
        if !(w.t.is_finite() && w.speed.is_finite()) {
            return Err(NavError::Data(format!(
                "wheel-speed reading {i} (t = {}) is not finite",
                w.t
            )));
        }
        if i > 0 && !(w.t > odo[i - 1].t) {
            return Err(NavError::Data(format!(
                "wheel-speed time does not increase at reading {i} (t = {} after {})",
                w.t,
                odo[i - 1].t
            )));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::attitude::{quat_from_euler, quat_from_rotvec};

    /// The linearised `z = H x` against the exact corrected reading minus
    /// the exact INS forward speed of a perturbed state, with and without
    /// the scale-factor state.
    #[test]
    fn jacobian_matches_the_exact_forward_speed() {
        let q = quat_from_euler(0.04, -0.02, 0.8);
        // 14 m/s forward, 0.2 sideways: the body velocity of a slight crab.
        let truth = NavState {
            t: 0.0,
            lat: 0.7,
            lon: 0.2,
            h: 50.0,
            vel: q * Vector3::new(0.2, 14.0, 0.1),
            q_nb: q,
        };
        let f = Vector3::y();
        let u = (truth.q_nb.inverse() * truth.vel).dot(&f);
        let (k, k_hat) = (0.03, 0.01);
        let y = (1.0 + k) * u;
        let phi = Vector3::new(1e-3, -2e-3, 3e-3);
        let dv = Vector3::new(0.04, -0.03, 0.02);
        let comp = NavState {
            q_nb: quat_from_rotvec(&(-phi)) * truth.q_nb,
            vel: truth.vel + dv,
            ..truth
        };
        let cfg = OdometerConfig::default();
        let (m, z) = Odometer::<16>::new(&comp, &f, y, k_hat, Some(15), &cfg);
        let mut x = SVector::<f64, 16>::zeros();
        x.fixed_rows_mut::<3>(0).copy_from(&phi);
        x.fixed_rows_mut::<3>(3).copy_from(&dv);
        x[15] = k - k_hat;
        let zp = m.predict(&x)[0];
        // Second order: |phi|^2 |v| and dk |dv| ~ 1e-4 m/s.
        assert!((z[0] - zp).abs() < 2e-4, "z {} predicted {zp}", z[0]);
        assert!(z[0].abs() > 0.1, "the perturbation is visible: {}", z[0]);
        // Without the state the scale factor's uncertainty widens R.
        let (m15, _) = Odometer::<15>::new(&comp, &f, y, k_hat, None, &cfg);
        let r15 = m15.noise(&SVector::zeros())[(0, 0)];
        let want = (0.1f64.powi(2) + (14.0 * 0.02f64).powi(2)) / 1.01f64.powi(2);
        assert!((r15 - want).abs() < 2e-3 * want, "{r15} against {want}");
        assert!(
            m15.jacobian(&SVector::zeros())
                .iter()
                .skip(6)
                .all(|v| *v == 0.0)
        );
    }

    #[test]
    fn config_and_readings_are_checked() {
        assert!(OdometerConfig::default().validate().is_ok());
        let bad = OdometerConfig {
            sigma: 0.0,
            ..Default::default()
        };
        assert!(
            bad.validate()
                .expect_err("sigma 0")
                .to_string()
                .contains("odometer.sigma")
        );
        let bad = OdometerConfig {
            scale: f64::NAN,
            ..Default::default()
        };
        assert!(bad.validate().is_err());
        let w = |t, speed| WheelSpeed { t, speed };
        assert!(check_readings(&[w(0.0, 1.0), w(0.1, 1.0)]).is_ok());
        let e = check_readings(&[w(0.0, 1.0), w(0.0, 1.0)]).expect_err("repeated time");
        assert!(e.to_string().contains("reading 1"), "{e}");
        assert!(check_readings(&[w(0.0, f64::INFINITY)]).is_err());
    }
}
