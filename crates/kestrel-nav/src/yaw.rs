//! A Gaussian-sum yaw estimator: a bank of small filters over yaw hypotheses
//! around the circle, weighted by GNSS innovations, for a platform whose
//! heading is unknown and that has no magnetometer.
//!
//! # Method
//! In the spirit of PX4's EKF-GSF yaw estimator (P. Riseborough,
//! `EKFGSF_yaw.cpp` in PX4-Autopilot's `ekf2` module, v1.11 and later;
//! the Gaussian-sum filter of Alspach & Sorenson, "Nonlinear Bayesian
//! estimation using Gaussian sum approximations", IEEE TAC 17(4), 1972):
//!
//! - `M` models start at yaws `psi_i = 2 pi i / M` with `sigma_psi = pi / M`
//!   and equal weights `w_i = 1 / M`.
//! - Each model has its own attitude `C_i`, integrated from the gyro
//!   increments and corrected in two ways:
//!   1. by its own EKF, which carries the tilt error `phi = [phi_E, phi_N]`
//!      (`C_true = (I + [phi x]) C_i`) and the accelerometer bias
//!      `b = [b_x, b_y]` on the body x and y axes as error states, observed
//!      through the GNSS innovations and fed back after every update
//!      (`C_i <- exp([phi x]) C_i`, `b_i <- b_i + db`; the closed-loop
//!      loosely coupled correction of Groves 2013, ch. 14);
//!   2. while two recent fixes carry velocity, by an AHRS tilt correction
//!      (Mahony et al., "Nonlinear complementary filters on the special
//!      orthogonal group", IEEE TAC 53(5), 2008)
//!      `delta_theta_corr = k_tilt dt (f_hat x u_b)`, with `u_b = C_i^T e_up`
//!      the model's up direction in the body frame and `f_hat` the unit vector
//!      of `f_c = f_b - C_i^T a_n`, the specific force less the GNSS
//!      acceleration `a_n` (difference of the last two fix velocities)
//!      rotated into the body by the model's own attitude. It has full gain
//!      while `| |f_c| - g | <= accel_gate g / 2`, none beyond `accel_gate g`,
//!      and is perpendicular to `u_b`, so it does not move yaw.
//!
//!   PX4 compensates the centripetal acceleration with airspeed times yaw
//!   rate instead and always corrects; for a walker with position-only fixes
//!   an uncompensated start (0.5 m/s^2 for 2.4 s) pulled the tilt by about
//!   2 deg with a 3 s gain, which is as large in velocity as the signal, so
//!   without GNSS velocity the tilt is left to the EKF states.
//! - Each model is an EKF with state
//!   `x_i = [p_E, p_N, v_E, v_N, psi, phi_E, phi_N, b_x, b_y]`
//!   (horizontal position relative to the estimator's own origin, the first
//!   accepted fix; velocity; yaw, the yaw of `C_i`; the error states above,
//!   zero after each feedback). Propagation over one increment (the
//!   local-navigation-frame equations of Groves 2013, ch. 5, and the error
//!   model of ch. 14, reduced to the horizontal channel), with
//!   `dv' = dv - [b_x, b_y, 0] dt`:
//!   `dv_n = horiz(C_i (dv' + dtheta x dv' / 2))`, `v += dv_n`,
//!   `p += v dt + dv_n dt / 2`; Jacobians
//!   `d dv_n / d psi = [dv_N, -dv_E]` (because `C = R_z(-psi) C_tilt`),
//!   `d dv_n / d phi = [[0, dv_U], [-dv_U, 0]]`,
//!   `d dv_n / d b = -C_h dt` (`C_h` the upper-left 2x2 block of `C_i`);
//!   process noise `q_a dt` on each velocity axis, `q_g dt` on yaw and each
//!   tilt axis, and `b^2 dt / 3600` on each bias axis.
//! - Prior: `sigma_psi = pi / M`, bias `sigma_b`, tilt `sigma_level`; when
//!   the caller levelled from the accelerometer
//!   ([`YawEstimatorConfig::level_from_accel`]) the tilt error is the one
//!   that cancels the bias at the start, `g [phi_N, -phi_E] = R_h(psi_i) b`,
//!   so the prior correlates them (`phi = J R_h b / g + n`,
//!   `J = [[0, -1], [1, 0]]`): the bias is then seen only once the platform
//!   turns.
//! - A GNSS fix gives `z = [p_E, p_N]` (and `[v_E, v_N]` when present) with
//!   the fix's sigmas, floored at [`YawEstimatorConfig::pos_sigma_min`] and
//!   [`YawEstimatorConfig::vel_sigma_min`]; the prediction is moved to the fix
//!   time by `p + v (t_fix - t_imu)`. Position innovations carry the yaw
//!   information even when fixes are seconds apart and metres noisy, because
//!   each model's predicted track follows from its own yaw.
//! - Re-weighting by the Gaussian likelihood of the innovation `nu` with
//!   covariance `S`:
//!   `log w_i += -(min(nu^T S^-1 nu, nis_cap) + ln det(2 pi S)) / 2`, normalised;
//!   log weights are kept within 50 of the best (a model can come back).
//! - The estimate is the circular weighted mean
//!   `psi = atan2(sum w_i sin psi_i, sum w_i cos psi_i)` with the mixture
//!   variance `sigma^2 = sum w_i (P_psi,i + wrap(psi_i - psi)^2)` (PX4's
//!   composite yaw variance): about `(104 deg)^2` for equal weights around the
//!   circle, and the models' own covariance once one hypothesis dominates.
//!
//! Earth rate (at most 15 deg/h) is not compensated: it is below the
//! residual bias of the gyros this is meant for, and the tilt states absorb
//! its horizontal part. The antenna lever arm is ignored (a lever arm of `l`
//! m looks like a velocity error of `l omega` during turns). Positions are
//! first-order differences from the first fix (`earth::enu_difference`),
//! meant for the minutes before a hand-over, not for tens of kilometres.
//!
//! # What to expect
//! Measured in `tests/yaw_estimator.rs` (consumer MEMS, 8 headings, 3
//! seeds): with 4 Hz fixes with velocity a car is within 5 deg about 1 s
//! after its first speed change, and within 41 s with position-only fixes
//! every 3 s at 2 m; with those fixes
//! a walker at 1.2 m/s with four turns is within 5 deg 31-58 s after it
//! starts walking in 14 of 24 runs, and 6-20 deg off after 60 s in the
//! others, with the sigma saying so (error within 3 sigma throughout).
//!
//! # Rejected input
//! [`YawEstimator::push_imu`] ignores (and counts in
//! [`YawEstimator::rejected_imu`]) an increment with a non-finite field, a
//! `dt` that is not in `(0, max_imu_dt]`, or an end time not after the
//! previous one. [`YawEstimator::push_gnss`] ignores (and counts in
//! [`YawEstimator::rejected_gnss`]) a fix with a non-finite or non-positive
//! position sigma, a non-finite time, position or (when present) velocity or
//! velocity sigma, or a time more than [`YawEstimatorConfig::max_fix_lag`]
//! away from the last IMU time; a model update whose innovation covariance is
//! not positive definite leaves that model unchanged.
//! [`YawEstimator::push_zero_velocity`] refuses (and counts in
//! [`YawEstimator::rejected_gnss`]) a sigma that is not finite and > 0.
//!
//! # Symbols
//! - `M`: number of models; `w_i`: weight of model `i`.
//! - `psi`: yaw, clockwise from north (rad); `C_i = C_b^n` of model `i`.
//! - `f_b`, `f_c`: body specific force, and after removing `a_n` (m/s^2).
//! - `a_n`: navigation-frame (ENU) acceleration estimate (m/s^2).
//! - `u_b`: up direction in the body frame; `e_up = [0, 0, 1]`.
//! - `k_tilt`: tilt correction gain (1/s); `g`: gravity (m/s^2).
//! - `phi`: tilt error (rad, ENU, true minus computed rotation); `b`:
//!   accelerometer bias on the body x, y axes (measured minus true, m/s^2);
//!   `sigma_b`, `sigma_level`: their prior sigmas; `R_h`: the horizontal
//!   rotation body to ENU at yaw `psi`.
//! - `p`, `v`: horizontal ENU position (m) and velocity (m/s).
//! - `q_a`, `q_g`: velocity ((m/s^2)^2/Hz) and yaw ((rad/s)^2/Hz) process
//!   noise densities, the squares of `accel_noise` and `gyro_noise`.
//! - `nu`, `S`: innovation and its covariance; `P`: model covariance.

use std::f64::consts::{PI, TAU};

use nalgebra::{SMatrix, SVector, UnitQuaternion, Vector2, Vector3};

use crate::attitude::{euler_from_quat, quat_from_euler, wrap_pi};
use crate::earth::{enu_difference, gravity};
use crate::error::NavError;
use crate::imu::ImuIncrement;
use crate::integrator::GnssFix;

/// Model state size: `[p_E, p_N, v_E, v_N, psi, phi_E, phi_N, b_x, b_y]`.
const N: usize = 9;
type Mat = SMatrix<f64, N, N>;
type Vecn = SVector<f64, N>;

/// Parameters of the [`YawEstimator`]. The defaults suit consumer MEMS IMUs
/// at 50-400 Hz on walkers, slow robots and cars.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct YawEstimatorConfig {
    /// Number of yaw hypotheses `M`, spread evenly around the circle
    /// (default 8; 3 to 64).
    pub models: usize,
    /// Yaw process noise density (rad/s/sqrt(Hz)); covers gyro white noise
    /// and the residual bias of gyro-bias-compensated increments over a
    /// convergence (default 0.05 (deg/s)/sqrt(Hz): 0.4 deg after 60 s).
    pub gyro_noise: f64,
    /// Velocity process noise density ((m/s^2)/sqrt(Hz)); covers
    /// accelerometer noise, vibration and what the tilt and bias states do
    /// not model (default 0.05 (m/s^2)/sqrt(Hz): 0.16 m/s after 10 s).
    pub accel_noise: f64,
    /// Initial tilt sigma per axis (rad; default 0.1 deg): the caller's
    /// levelling error beyond the part that cancels the accelerometer bias
    /// (see [`Self::level_from_accel`]); raise it (e.g. to 1 deg) for a
    /// level from elsewhere.
    pub level_sigma: f64,
    /// The roll and pitch given to [`YawEstimator::new`] come from the
    /// mean specific force at rest or at constant velocity (default true):
    /// their error then cancels the accelerometer bias at the starting
    /// attitude, and the prior correlates the two.
    pub level_from_accel: bool,
    /// Horizontal accelerometer bias, 1 sigma (m/s^2; default 0.1, 10 mg,
    /// a consumer part after factory calibration): the prior of the bias
    /// states. A levelling from the accelerometer cancels it at the starting
    /// attitude only; turns reveal it.
    pub accel_bias: f64,
    /// AHRS tilt correction gain `k_tilt` (1/s; default 0.3, a 3 s time
    /// constant), applied only while fixes carry velocity; 0 disables it.
    pub tilt_gain: f64,
    /// Specific force magnitude band for the tilt correction, as a fraction
    /// of `g` (default 0.2: full gain within 0.1 g of `g`, none beyond 0.2 g).
    pub accel_gate: f64,
    /// Initial velocity sigma per axis when the first fix has no velocity
    /// (m/s; default 3, walkers and robots starting at or near rest;
    /// raise it for a vehicle that is already fast at the first
    /// position-only fix).
    pub initial_vel_sigma: f64,
    /// Floor on a fix's position sigma (m; default 0.3): guards against
    /// receivers whose sigmas ignore correlated errors.
    pub pos_sigma_min: f64,
    /// Floor on a fix's velocity sigma (m/s; default 0.05).
    pub vel_sigma_min: f64,
    /// Cap on the normalised innovation squared used in the re-weighting
    /// (default 25): one outlier fix cannot remove a hypothesis at once.
    pub nis_cap: f64,
    /// Largest accepted IMU interval (s; default 0.5).
    pub max_imu_dt: f64,
    /// Largest accepted distance in time between a fix and the last IMU
    /// sample (s; default 1).
    pub max_fix_lag: f64,
    /// Two fixes with velocity at most this far apart (s) give the
    /// acceleration the tilt correction removes (default 1.5).
    pub accel_from_vel_max_dt: f64,
}

impl Default for YawEstimatorConfig {
    fn default() -> Self {
        Self {
            models: 8,
            gyro_noise: 0.05f64.to_radians(),
            accel_noise: 0.05,
            level_sigma: 0.1f64.to_radians(),
            level_from_accel: true,
            accel_bias: 0.1,
            tilt_gain: 0.3,
            accel_gate: 0.2,
            initial_vel_sigma: 3.0,
            pos_sigma_min: 0.3,
            vel_sigma_min: 0.05,
            nis_cap: 25.0,
            max_imu_dt: 0.5,
            max_fix_lag: 1.0,
            accel_from_vel_max_dt: 1.5,
        }
    }
}

impl YawEstimatorConfig {
    /// Check every field; the error names the first invalid one.
    pub fn validate(&self) -> Result<(), NavError> {
        let cfg = |name: &'static str, message: String| Err(NavError::Config { name, message });
        if !(3..=64).contains(&self.models) {
            return cfg(
                "yaw.models",
                format!("{} must be between 3 and 64", self.models),
            );
        }
        let positive: [(&'static str, f64); 9] = [
            ("yaw.level_sigma", self.level_sigma),
            ("yaw.gyro_noise", self.gyro_noise),
            ("yaw.accel_noise", self.accel_noise),
            ("yaw.initial_vel_sigma", self.initial_vel_sigma),
            ("yaw.pos_sigma_min", self.pos_sigma_min),
            ("yaw.vel_sigma_min", self.vel_sigma_min),
            ("yaw.nis_cap", self.nis_cap),
            ("yaw.max_imu_dt", self.max_imu_dt),
            ("yaw.max_fix_lag", self.max_fix_lag),
        ];
        for (name, v) in positive {
            if !(v > 0.0 && v.is_finite()) {
                return cfg(name, format!("{v} must be finite and > 0"));
            }
        }
        let non_negative: [(&'static str, f64); 4] = [
            ("yaw.accel_bias", self.accel_bias),
            ("yaw.tilt_gain", self.tilt_gain),
            ("yaw.accel_gate", self.accel_gate),
            ("yaw.accel_from_vel_max_dt", self.accel_from_vel_max_dt),
        ];
        for (name, v) in non_negative {
            if !(v >= 0.0 && v.is_finite()) {
                return cfg(name, format!("{v} must be finite and >= 0"));
            }
        }
        Ok(())
    }
}

/// The estimator's output.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct YawEstimate {
    /// Yaw of the body (IMU) frame, clockwise from north, in `[0, 2 pi)` (rad).
    pub yaw: f64,
    /// Standard deviation of the mixture (rad); about 1.8 rad (104 deg) while
    /// the hypotheses are equally likely.
    pub sigma: f64,
    /// GNSS updates of the bank so far (the fix that sets the origin is not
    /// one).
    pub updates: usize,
}

/// One hypothesis of the bank, for diagnostics.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct YawHypothesis {
    /// The model's yaw in `[0, 2 pi)` (rad).
    pub yaw: f64,
    /// The model's own yaw standard deviation (rad).
    pub sigma: f64,
    /// Its normalised weight.
    pub weight: f64,
}

#[derive(Debug, Clone)]
struct Model {
    q_nb: UnitQuaternion<f64>,
    /// Estimated accelerometer bias on the body x and y axes (m/s^2).
    bias: Vector2<f64>,
    x: Vecn,
    p: Mat,
    log_w: f64,
}

/// The reference and the memory of the last fix.
#[derive(Debug, Clone, Copy)]
struct FixMemory {
    origin: (f64, f64, f64),
    last_vel: Option<(f64, Vector2<f64>)>,
}

/// The Gaussian-sum yaw estimator (see the module docs).
#[derive(Debug, Clone)]
pub struct YawEstimator {
    cfg: YawEstimatorConfig,
    models: Vec<Model>,
    fix: Option<FixMemory>,
    /// Navigation-frame acceleration from GNSS velocities and its time.
    accel_n: Option<(f64, Vector2<f64>)>,
    t_imu: Option<f64>,
    g: f64,
    updates: usize,
    rejected_imu: usize,
    rejected_gnss: usize,
}

fn finite3(v: &Vector3<f64>) -> bool {
    v.iter().all(|x| x.is_finite())
}

impl YawEstimator {
    /// A bank of `cfg.models` hypotheses, all levelled at `roll`, `pitch`
    /// (rad, from the caller's levelling).
    pub fn new(cfg: YawEstimatorConfig, roll: f64, pitch: f64) -> Result<Self, NavError> {
        cfg.validate()?;
        if !roll.is_finite() {
            return Err(NavError::Config {
                name: "roll",
                message: format!("{roll} must be finite"),
            });
        }
        if !(pitch.is_finite() && pitch.abs() < 85f64.to_radians()) {
            return Err(NavError::Config {
                name: "pitch",
                message: format!("{pitch} rad must be finite and within +-85 deg"),
            });
        }
        let m = cfg.models;
        let sigma0 = PI / m as f64;
        let models = (0..m)
            .map(|i| {
                let yaw = TAU * i as f64 / m as f64;
                let mut p = Mat::zeros();
                p[(4, 4)] = sigma0 * sigma0;
                let sb2 = cfg.accel_bias * cfg.accel_bias;
                p[(7, 7)] = sb2;
                p[(8, 8)] = sb2;
                let mut p_tilt = SMatrix::<f64, 2, 2>::identity() * cfg.level_sigma.powi(2);
                if cfg.level_from_accel {
                    // Static levelling: phi = M b cancels the bias at the start.
                    let (sy, cy) = yaw.sin_cos();
                    let g0 = gravity(0.0, 0.0);
                    let r_h = SMatrix::<f64, 2, 2>::new(cy, sy, -sy, cy);
                    let j = SMatrix::<f64, 2, 2>::new(0.0, -1.0, 1.0, 0.0);
                    let mm = j * r_h / g0;
                    p_tilt += mm * mm.transpose() * sb2;
                    let cross = mm * sb2;
                    p.fixed_view_mut::<2, 2>(5, 7).copy_from(&cross);
                    p.fixed_view_mut::<2, 2>(7, 5).copy_from(&cross.transpose());
                }
                p.fixed_view_mut::<2, 2>(5, 5).copy_from(&p_tilt);
                let mut x = Vecn::zeros();
                x[4] = yaw;
                Model {
                    q_nb: quat_from_euler(roll, pitch, yaw),
                    bias: Vector2::zeros(),
                    x,
                    p,
                    log_w: 0.0,
                }
            })
            .collect();
        Ok(Self {
            cfg,
            models,
            fix: None,
            accel_n: None,
            t_imu: None,
            g: gravity(0.0, 0.0),
            updates: 0,
            rejected_imu: 0,
            rejected_gnss: 0,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &YawEstimatorConfig {
        &self.cfg
    }

    /// IMU increments ignored so far (see the module docs).
    pub fn rejected_imu(&self) -> usize {
        self.rejected_imu
    }

    /// GNSS fixes ignored so far (see the module docs).
    pub fn rejected_gnss(&self) -> usize {
        self.rejected_gnss
    }

    /// Propagate every model over one gyro-bias-compensated increment (body
    /// frame). Before the first accepted fix only the attitudes move.
    pub fn push_imu(&mut self, inc: &ImuIncrement) {
        let ok = inc.t.is_finite()
            && inc.dt.is_finite()
            && inc.dt > 0.0
            && inc.dt <= self.cfg.max_imu_dt
            && finite3(&inc.dtheta)
            && finite3(&inc.dv)
            && self.t_imu.is_none_or(|t| inc.t > t);
        if !ok {
            self.rejected_imu += 1;
            return;
        }
        self.t_imu = Some(inc.t);
        let dt = inc.dt;
        let gnss_accel = self
            .accel_n
            .filter(|(t, _)| (inc.t - t).abs() <= 2.0 * self.cfg.accel_from_vel_max_dt.max(dt))
            .map(|(_, a)| a);
        let (k_tilt, gate, g) = (self.cfg.tilt_gain, self.cfg.accel_gate, self.g);
        let (qa, qg) = (
            self.cfg.accel_noise * self.cfg.accel_noise,
            self.cfg.gyro_noise * self.cfg.gyro_noise,
        );
        // Tilt noise from the accelerometer bias turning with the body:
        // variance (b / g)^2 (4 / pi) |d psi| (2 (b/g)^2 after 90 deg, 4 after 180).
        // The bias wanders by its own sigma in an hour.
        let qb = self.cfg.accel_bias.powi(2) / 3600.0;
        let started = self.fix.is_some();
        for m in &mut self.models {
            let c = m.q_nb.to_rotation_matrix().into_inner();
            // Horizontal velocity increment with rotation compensation.
            let dv = inc.dv - Vector3::new(m.bias[0], m.bias[1], 0.0) * dt;
            let f_b = dv / dt;
            let dv_n3 = c * (dv + inc.dtheta.cross(&dv) * 0.5);
            let dv_n = Vector2::new(dv_n3[0], dv_n3[1]);
            // Tilt correction.
            let mut corr = Vector3::zeros();
            if let (true, Some(a)) = (k_tilt > 0.0, gnss_accel) {
                let a_n = Vector3::new(a[0], a[1], 0.0);
                let f_c = f_b - c.transpose() * a_n;
                let norm = f_c.norm();
                let dev = (norm - g).abs() / g;
                let weight = if gate <= 0.0 {
                    0.0
                } else {
                    (2.0 - 2.0 * dev / gate).clamp(0.0, 1.0)
                };
                if weight > 0.0 && norm > 0.0 {
                    let u_b = c.transpose() * Vector3::z();
                    corr = (f_c / norm).cross(&u_b) * (k_tilt * weight * dt);
                }
            }
            m.q_nb *= UnitQuaternion::from_scaled_axis(inc.dtheta + corr);
            m.x[4] = euler_from_quat(&m.q_nb).2;
            if !started {
                continue;
            }
            // State and covariance propagation.
            let v_old = Vector2::new(m.x[2], m.x[3]);
            m.x[0] += v_old[0] * dt + 0.5 * dv_n[0] * dt;
            m.x[1] += v_old[1] * dt + 0.5 * dv_n[1] * dt;
            m.x[2] += dv_n[0];
            m.x[3] += dv_n[1];
            let du = dv_n3[2];
            let mut f = Mat::identity();
            f[(0, 2)] = dt;
            f[(1, 3)] = dt;
            f[(0, 4)] = 0.5 * dt * dv_n[1];
            f[(1, 4)] = -0.5 * dt * dv_n[0];
            f[(2, 4)] = dv_n[1];
            f[(3, 4)] = -dv_n[0];
            // v_true = v + phi x dv_n3 (horizontal part, phi_U = 0).
            f[(0, 6)] = 0.5 * dt * du;
            f[(1, 5)] = -0.5 * dt * du;
            f[(2, 6)] = du;
            f[(3, 5)] = -du;
            // v_true = v - C_h b dt (the bias as measured minus true).
            for (row, col) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                f[(2 + row, 7 + col)] = -c[(row, col)] * dt;
                f[(row, 7 + col)] = -0.5 * c[(row, col)] * dt * dt;
            }
            let mut p = f * m.p * f.transpose();
            let qv = qa * dt;
            p[(0, 0)] += qv * dt * dt / 3.0;
            p[(1, 1)] += qv * dt * dt / 3.0;
            p[(0, 2)] += qv * dt / 2.0;
            p[(2, 0)] += qv * dt / 2.0;
            p[(1, 3)] += qv * dt / 2.0;
            p[(3, 1)] += qv * dt / 2.0;
            p[(2, 2)] += qv;
            p[(3, 3)] += qv;
            p[(4, 4)] += qg * dt;
            p[(5, 5)] += qg * dt;
            p[(6, 6)] += qg * dt;
            p[(7, 7)] += qb * dt;
            p[(8, 8)] += qb * dt;
            m.p = (p + p.transpose()) * 0.5;
        }
    }

    /// Update the bank with one GNSS fix (antenna position and, when
    /// present, velocity). The first accepted fix sets the estimator's
    /// origin and initialises the models' position and velocity.
    pub fn push_gnss(&mut self, fix: &GnssFix) {
        let vel = fix.vel.map(|v| (v, fix.sigma_vel));
        let ok = fix.t.is_finite()
            && fix.lat.is_finite()
            && fix.lon.is_finite()
            && fix.h.is_finite()
            && fix.lat.abs() < 89f64.to_radians()
            && fix.sigma.iter().all(|s| s.is_finite() && *s > 0.0)
            && vel.is_none_or(|(v, s)| finite3(&v) && s.iter().all(|s| s.is_finite() && *s >= 0.0))
            && self
                .t_imu
                .is_none_or(|t| (fix.t - t).abs() <= self.cfg.max_fix_lag);
        if !ok {
            self.rejected_gnss += 1;
            return;
        }
        let sp_e = fix.sigma[0].max(self.cfg.pos_sigma_min);
        let sp_n = fix.sigma[1].max(self.cfg.pos_sigma_min);
        let vel2 = vel.map(|(v, s)| {
            (
                Vector2::new(v[0], v[1]),
                Vector2::new(
                    s[0].max(self.cfg.vel_sigma_min),
                    s[1].max(self.cfg.vel_sigma_min),
                ),
            )
        });
        let Some(mem) = self.fix.as_mut() else {
            self.g = gravity(fix.lat, fix.h);
            let (v0, sv) = match vel2 {
                Some((v, s)) => (v, s),
                None => (
                    Vector2::zeros(),
                    Vector2::repeat(self.cfg.initial_vel_sigma),
                ),
            };
            for m in &mut self.models {
                m.x[0] = 0.0;
                m.x[1] = 0.0;
                m.x[2] = v0[0];
                m.x[3] = v0[1];
                let p_yaw = m.p[(4, 4)];
                // Position and velocity start here; yaw, tilt and bias keep
                // their (correlated) prior.
                m.p.fixed_view_mut::<4, N>(0, 0).fill(0.0);
                m.p.fixed_view_mut::<N, 4>(0, 0).fill(0.0);
                m.p[(0, 0)] = sp_e * sp_e;
                m.p[(1, 1)] = sp_n * sp_n;
                m.p[(2, 2)] = sv[0] * sv[0];
                m.p[(3, 3)] = sv[1] * sv[1];
                let _ = p_yaw;
            }
            self.fix = Some(FixMemory {
                origin: (fix.lat, fix.lon, fix.h),
                last_vel: vel2.map(|(v, _)| (fix.t, v)),
            });
            return;
        };
        // Acceleration for the tilt correction from consecutive velocities.
        if let Some((v, _)) = vel2 {
            if let Some((t_prev, v_prev)) = mem.last_vel {
                let dt = fix.t - t_prev;
                if dt > 1e-3 && dt <= self.cfg.accel_from_vel_max_dt {
                    self.accel_n = Some((fix.t, (v - v_prev) / dt));
                }
            }
            mem.last_vel = Some((fix.t, v));
        } else {
            mem.last_vel = None;
        }
        let d = enu_difference((fix.lat, fix.lon, fix.h), mem.origin);
        let pos = Vector2::new(d[0], d[1]);
        let lag = self.t_imu.map_or(0.0, |t| fix.t - t);
        let nis_cap = self.cfg.nis_cap;
        let mut any = false;
        for m in &mut self.models {
            let ll = match vel2 {
                Some((v, sv)) => {
                    let mut h = SMatrix::<f64, 4, N>::zeros();
                    h[(0, 0)] = 1.0;
                    h[(1, 1)] = 1.0;
                    h[(0, 2)] = lag;
                    h[(1, 3)] = lag;
                    h[(2, 2)] = 1.0;
                    h[(3, 3)] = 1.0;
                    let z = SVector::<f64, 4>::new(pos[0], pos[1], v[0], v[1]);
                    let r = SMatrix::<f64, 4, 4>::from_diagonal(&SVector::<f64, 4>::new(
                        sp_e * sp_e,
                        sp_n * sp_n,
                        sv[0] * sv[0],
                        sv[1] * sv[1],
                    ));
                    update(m, &h, &z, &r, nis_cap)
                }
                None => {
                    let mut h = SMatrix::<f64, 2, N>::zeros();
                    h[(0, 0)] = 1.0;
                    h[(1, 1)] = 1.0;
                    h[(0, 2)] = lag;
                    h[(1, 3)] = lag;
                    let r = SMatrix::<f64, 2, 2>::from_diagonal(&Vector2::new(
                        sp_e * sp_e,
                        sp_n * sp_n,
                    ));
                    update(m, &h, &pos, &r, nis_cap)
                }
            };
            if let Some(ll) = ll {
                m.log_w += ll;
                any = true;
            }
        }
        if any {
            self.updates += 1;
            let best = self
                .models
                .iter()
                .map(|m| m.log_w)
                .fold(f64::NEG_INFINITY, f64::max);
            for m in &mut self.models {
                m.log_w = (m.log_w - best).max(-50.0);
            }
        }
    }

    /// A zero-velocity pseudo-measurement `v = 0` with `sigma` (m/s) per
    /// horizontal axis, for a caller whose standstill detector says the
    /// platform is at rest (e.g. [`crate::alignment::StandstillConfig`]).
    /// It does not re-weight the bank: at rest every hypothesis predicts the
    /// same velocity. Call it at a modest rate (the GNSS rate up to about
    /// 10 Hz); the updates are treated as independent. Returns whether it
    /// was applied: not before the first accepted fix, nor with a sigma that
    /// is not finite and > 0 (counted in [`Self::rejected_gnss`]).
    pub fn push_zero_velocity(&mut self, sigma: f64) -> bool {
        if !(sigma.is_finite() && sigma > 0.0) {
            self.rejected_gnss += 1;
            return false;
        }
        if self.fix.is_none() {
            return false;
        }
        let mut h = SMatrix::<f64, 2, N>::zeros();
        h[(0, 2)] = 1.0;
        h[(1, 3)] = 1.0;
        let r = SMatrix::<f64, 2, 2>::identity() * (sigma * sigma);
        let z = Vector2::zeros();
        for m in &mut self.models {
            let _ = update(m, &h, &z, &r, self.cfg.nis_cap);
        }
        true
    }

    fn weights(&self) -> Vec<f64> {
        let w: Vec<f64> = self.models.iter().map(|m| m.log_w.exp()).collect();
        let sum: f64 = w.iter().sum();
        if sum > 0.0 && sum.is_finite() {
            w.iter().map(|x| x / sum).collect()
        } else {
            vec![1.0 / self.models.len() as f64; self.models.len()]
        }
    }

    /// The hypotheses with their normalised weights.
    pub fn hypotheses(&self) -> Vec<YawHypothesis> {
        self.models
            .iter()
            .zip(self.weights())
            .map(|(m, w)| YawHypothesis {
                yaw: m.x[4].rem_euclid(TAU),
                sigma: m.p[(4, 4)].max(0.0).sqrt(),
                weight: w,
            })
            .collect()
    }

    /// The weighted circular mean of the models' yaws and the mixture sigma;
    /// `None` before the first GNSS update of the bank.
    pub fn estimate(&self) -> Option<YawEstimate> {
        if self.updates == 0 {
            return None;
        }
        let w = self.weights();
        let (mut s, mut c) = (0.0, 0.0);
        for (m, wi) in self.models.iter().zip(&w) {
            s += wi * m.x[4].sin();
            c += wi * m.x[4].cos();
        }
        let mean = s.atan2(c);
        let var: f64 = self
            .models
            .iter()
            .zip(&w)
            .map(|(m, wi)| wi * (m.p[(4, 4)].max(0.0) + wrap_pi(m.x[4] - mean).powi(2)))
            .sum();
        Some(YawEstimate {
            yaw: mean.rem_euclid(TAU),
            sigma: var.sqrt(),
            updates: self.updates,
        })
    }

    /// Whether an estimate exists and its sigma is at most `sigma_max` (rad).
    pub fn is_converged(&self, sigma_max: f64) -> bool {
        self.estimate().is_some_and(|e| e.sigma <= sigma_max)
    }
}

/// EKF update of one model with a linear measurement `z = H x + n`; returns
/// the log-likelihood of the innovation (NIS capped), or `None` (model
/// unchanged) when `S` is not positive definite.
fn update<const D: usize>(
    m: &mut Model,
    h: &SMatrix<f64, D, N>,
    z: &SVector<f64, D>,
    r: &SMatrix<f64, D, D>,
    nis_cap: f64,
) -> Option<f64> {
    let nu = z - h * m.x;
    let s = h * m.p * h.transpose() + r;
    let chol = s.cholesky()?;
    let s_inv_nu = chol.solve(&nu);
    let nis = nu.dot(&s_inv_nu);
    let log_det: f64 = chol.l().diagonal().iter().map(|d| 2.0 * d.ln()).sum();
    let k = m.p * h.transpose() * chol.inverse();
    let dx = k * nu;
    if !dx.iter().all(|v| v.is_finite()) || !nis.is_finite() {
        return None;
    }
    let i_kh = Mat::identity() - k * h;
    let p = i_kh * m.p * i_kh.transpose() + k * r * k.transpose();
    m.x += dx;
    m.p = (p + p.transpose()) * 0.5;
    // Apply the yaw correction to the attitude: rotate about the up axis.
    let dpsi = dx[4];
    let tilt = Vector3::new(dx[5], dx[6], 0.0);
    m.q_nb = UnitQuaternion::from_scaled_axis(tilt)
        * UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -dpsi)
        * m.q_nb;
    m.bias += Vector2::new(dx[7], dx[8]);
    for i in 5..N {
        m.x[i] = 0.0;
    }
    m.x[4] = euler_from_quat(&m.q_nb).2;
    let ll = -0.5 * (nis.min(nis_cap) + log_det + D as f64 * TAU.ln());
    Some(ll)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_bad_fields_are_named() {
        assert!(YawEstimatorConfig::default().validate().is_ok());
        let bad = YawEstimatorConfig {
            models: 2,
            ..Default::default()
        };
        let e = bad.validate().expect_err("2 models");
        assert!(e.to_string().contains("yaw.models"), "{e}");
        let bad = YawEstimatorConfig {
            accel_noise: f64::NAN,
            ..Default::default()
        };
        let e = bad.validate().expect_err("NaN noise");
        assert!(e.to_string().contains("yaw.accel_noise"), "{e}");
        assert!(YawEstimator::new(YawEstimatorConfig::default(), 0.0, f64::NAN).is_err());
    }

    #[test]
    fn uniform_bank_reports_about_104_deg() {
        let mut est = YawEstimator::new(YawEstimatorConfig::default(), 0.0, 0.0).expect("new");
        assert!(est.estimate().is_none());
        let fix = GnssFix {
            t: 0.0,
            lat: 0.5,
            lon: 0.2,
            h: 10.0,
            sigma: Vector3::repeat(1.0),
            vel: None,
            sigma_vel: Vector3::repeat(0.1),
        };
        est.push_gnss(&fix);
        est.push_gnss(&GnssFix { t: 0.5, ..fix });
        let e = est.estimate().expect("one update");
        // Equal weights over 8 points on the circle: sqrt(mean d^2) with d in
        // {0, +-45, +-90, +-135, 180} deg is 103.5 deg, plus the models' own 22.5 deg.
        let deg = e.sigma.to_degrees();
        assert!(deg > 100.0 && deg < 110.0, "{deg}");
        assert_eq!(e.updates, 1);
    }

    #[test]
    fn tilt_correction_levels_a_tilted_start() {
        // True level, bank started with 3 deg of roll error, at rest with
        // 4 Hz zero-velocity fixes: the AHRS correction (k = 0.3 /s, e^-6 of
        // the error left after 20 s) and the tilt states must bring every
        // model's up axis back within 0.3 deg.
        let mut est =
            YawEstimator::new(YawEstimatorConfig::default(), 3f64.to_radians(), 0.0).expect("new");
        let g = gravity(0.5, 10.0);
        for k in 1..=2000 {
            let t = k as f64 * 0.01;
            est.push_imu(&ImuIncrement {
                t,
                dt: 0.01,
                dtheta: Vector3::zeros(),
                dv: Vector3::new(0.0, 0.0, g * 0.01),
            });
            if k % 25 == 0 {
                est.push_gnss(&GnssFix {
                    t,
                    lat: 0.5,
                    lon: 0.2,
                    h: 10.0,
                    sigma: Vector3::repeat(0.02),
                    vel: Some(Vector3::zeros()),
                    sigma_vel: Vector3::repeat(0.02),
                });
            }
        }
        for m in &est.models {
            let (r, p, _) = euler_from_quat(&m.q_nb);
            assert!(r.abs() < 0.3f64.to_radians() && p.abs() < 0.3f64.to_radians());
        }
        assert_eq!(est.rejected_imu(), 0);
    }
}
