//! Motion constraints as measurement models: the non-holonomic constraint
//! (NHC) of a land vehicle, and the zero-velocity (ZUPT) and zero
//! angular-rate (ZARU) updates at a standstill.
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
//!
//! # Where it does not hold
//! A skid, a drift on ice, a crabbing rover: the navigator's gate rejects
//! an update whose lateral velocity is far outside `sigma`, and a window of
//! rejections or a GNSS disagreement suspends the constraint. A slide that
//! starts smoothly passes the gate update by update; [`SlipMonitor`] sees it
//! in the IMU itself and keeps the constraint off until it is over.
//!
//! # ZUPT and ZARU (Groves 2013, sec. 15.3)
//! At a standstill (the [`crate::alignment::StandstillDetector`] and
//! [`at_rest_by_attitude`]) the velocity is zero, `z = 0 - v = -dv`
//! ([`ZeroVelocity`]), and the gyros read the Earth's rate `w_ie` in the body
//! frame plus their bias `b_g`: the mean of a block of raw rates less the
//! estimated bias and `C^T w_ie` is the bias error ([`ZeroAngularRate`]),
//! the vertical one included, which neither the ZUPT nor the GNSS observe
//! while the platform stands.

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
    /// Off below this speed (m/s; default 0.2: at a stop the constraint
    /// says nothing, and a skid-steer robot may pivot on the spot, which
    /// puts the IMU's lever arm to the pivot into lateral velocity; a slow
    /// rover at 0.3-0.5 m/s keeps it. The default was 1 m/s, which kept
    /// such a rover's heading unobserved: drive_0708 measures the same
    /// with either, within 1 cm).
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
    /// Watch for slides with a [`SlipMonitor`] (default true; false is the
    /// constraint with its gate and watchdogs only).
    pub slip_monitor: bool,
    /// Off from the moment the velocity along the vehicle's right axis that
    /// the IMU alone has built up over the last `slip_tau_s` exceeds this
    /// until the slide is over (m/s; default 0.3; see [`SlipMonitor`]).
    pub slip_limit: f64,
    /// Memory of that build-up (s, the time constant of its exponential
    /// forgetting; default 5).
    pub slip_tau_s: f64,
}

impl Default for NhcConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            sigma: 0.1,
            rate_hz: 10.0,
            min_speed: 0.2,
            max_rate: 0.5,
            max_heading_sigma: 8f64.to_radians(),
            mounting: [0.0, 0.0],
            slip_monitor: true,
            slip_limit: 0.3,
            slip_tau_s: 5.0,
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
        positive("nhc.slip_limit", self.slip_limit)?;
        positive("nhc.slip_tau_s", self.slip_tau_s)?;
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

    /// The body-frame unit vector of the direction of travel (vehicle
    /// forward) for [`NhcConfig::mounting`].
    pub fn forward(&self) -> Vector3<f64> {
        let [p, y] = self.mounting;
        Vector3::new(y.sin() * p.cos(), y.cos() * p.cos(), p.sin())
    }

    /// The two body-frame unit vectors orthogonal to the direction of
    /// travel (vehicle right and up), as rows.
    pub fn axes(&self) -> Matrix2x3<f64> {
        let f = self.forward();
        let r = f.cross(&Vector3::z()).normalize();
        let u = r.cross(&f);
        Matrix2x3::from_rows(&[r.transpose(), u.transpose()])
    }
}

/// How many of its own horizontal velocity sigmas a record's speed must
/// reach for [`estimate_mounting`] to take its direction of travel: 5
/// puts that direction within about 11 deg (1/5 rad) per record, and the
/// average over thousands of records removes that noise, at any speed the
/// solution resolves (a car with RTK fixes from 0.2 m/s, with 2 m fixes
/// every 3 s from about 2 m/s; a slow rover with RTK fixes at 0.4 m/s). It
/// replaces a fixed 3 m/s, which no rover below it reached. drive_0708,
/// 2 m fixes every 3 s, seeds 1-6: E / N / U within 0.03 m of the 3 m/s
/// rule's (seed 1's mounting within 0.02 deg); with 10 sigmas seed 3's U
/// was 0.19 m worse (fewer records: 27 000 against 43 000). (Measured with
/// the median that preceded [`estimate_mounting`]'s weighted mean.)
pub const CALIBRATION_SPEED_SIGMAS: f64 = 5.0;

/// The NHC's mounting from a calibration pass: `cfg` run on `imu` and
/// `gnss` without the NHC and without smoothing, then
/// [`estimate_mounting`] above `cfg.nhc.min_speed`. `Ok(None)` when the
/// pass has too few records whose direction of travel it resolves, or does
/// not know its heading well enough (the caller keeps its mounting and
/// should say so); a pass that fails is the run's error.
pub fn calibrate_mounting(
    imu: &[crate::imu::ImuSample],
    gnss: &[crate::integrator::GnssFix],
    cfg: &crate::integrator::IntegratorConfig,
) -> Result<Option<([f64; 2], usize)>, crate::error::NavError> {
    let mut c = cfg.clone();
    c.nhc.enabled = false;
    c.smooth = false;
    let cal = crate::integrator::run(imu, gnss, &c)?;
    Ok(estimate_mounting(&cal.records, cfg.nhc.min_speed))
}

/// The largest median heading sigma of the records [`estimate_mounting`]
/// uses (rad; 3 deg). The pass's heading error drifts slowly, so the median
/// does not average it away: the yaw found is no better than that sigma.
/// drive_0708 with 2 m fixes every 3 s has 2.3 deg (its yaw within 1.1 deg
/// over seeds 1-3); a 0.4 m/s rover with 450 deg/h of vertical gyro bias
/// and no constraint has 4.6 deg, and its pass took the drift for a
/// mounting of up to 7 deg.
pub const CALIBRATION_MAX_HEADING_SIGMA: f64 = 3.0 * core::f64::consts::PI / 180.0;

/// Fewest records [`estimate_mounting`] takes a mounting from.
pub const CALIBRATION_MIN_RECORDS: usize = 100;

/// The warning for a run whose calibration pass told no mounting
/// ([`calibrate_mounting`] returned `None`), naming both reasons and the
/// set-up key that gives the mounting instead.
pub fn calibration_refused_warning() -> String {
    format!(
        "nhc: the calibration pass cannot tell the mounting (fewer than {CALIBRATION_MIN_RECORDS} records faster than filter.nhc_min_speed_mps and {CALIBRATION_SPEED_SIGMAS} of their own velocity sigmas, or its heading sigma above {:.0} deg); 0 deg assumed (give filter.nhc_mounting_deg)",
        CALIBRATION_MAX_HEADING_SIGMA.to_degrees()
    )
}

/// Share of the weight [`estimate_mounting`] trims from each end of the
/// sorted angles before it averages them (0.1: a tenth each side).
pub const CALIBRATION_TRIM: f64 = 0.1;

/// The mounting of the body frame in a land vehicle from a solution
/// without the constraint (a calibration pass): the direction of the
/// body-frame velocity over the records faster than `min_speed` and than
/// [`CALIBRATION_SPEED_SIGMAS`] of their own horizontal velocity sigma
/// (`sd_vel`, finite), as `[pitch, yaw]` (rad), with the records used.
/// `None` with fewer than [`CALIBRATION_MIN_RECORDS`], or when their median
/// heading sigma (`sd_att[2]`) exceeds [`CALIBRATION_MAX_HEADING_SIGMA`]:
/// the pass then does not know its heading well enough to tell a mounting
/// from its own heading error.
///
/// `records` carry ENU velocity and roll, pitch, yaw; the body velocity is
/// `C^T v`. Each angle is the mean of the records' angles weighted by their
/// squared speed, after [`CALIBRATION_TRIM`] of the weight is cut from each
/// end (a weighted trimmed mean): a velocity error `dv` turns the direction
/// by `dv / speed`, so a record's angle has variance proportional to
/// `1 / speed^2`, and the trim leaves out turns, slips and bumps. The
/// unweighted median it replaces gave the slow records (starts, stops) as
/// much say as the fast ones: on drive_0708 with 2 m fixes every 3 s it put
/// the pitch 0.04-0.35 deg under the all-RTK pass's 6.76 deg (seeds 1-6;
/// this estimate: 6.68-6.95), and at 15 m/s 0.2 deg is 0.05 m/s of
/// vertical velocity that the vertical constraint then holds against the
/// GNSS (U 0.81 -> 0.68 m with all three constraints, seed 1).
pub fn estimate_mounting(
    records: &[crate::integrator::SolutionRecord],
    min_speed: f64,
) -> Option<([f64; 2], usize)> {
    let mut p = Vec::new();
    let mut y = Vec::new();
    let mut heading_sigma = Vec::new();
    for r in records {
        let v = r.vel;
        let speed = v[0].hypot(v[1]);
        let sd = r.sd_vel[0].hypot(r.sd_vel[1]);
        if !(speed > min_speed && sd.is_finite() && speed >= CALIBRATION_SPEED_SIGMAS * sd) {
            continue;
        }
        let q = crate::attitude::quat_from_euler(r.rpy[0], r.rpy[1], r.rpy[2]);
        let vb = q.inverse() * v;
        if !(vb[1] > 0.0) {
            continue;
        }
        let h = vb[0].hypot(vb[1]);
        heading_sigma.push(r.sd_att[2]);
        p.push((vb[2].atan2(h), h * h));
        y.push((vb[0].atan2(vb[1]), h * h));
    }
    if p.len() < CALIBRATION_MIN_RECORDS {
        return None;
    }
    heading_sigma.sort_by(f64::total_cmp);
    if !(heading_sigma[heading_sigma.len() / 2] <= CALIBRATION_MAX_HEADING_SIGMA) {
        return None;
    }
    let n = p.len();
    Some((
        [
            trimmed_weighted_mean(&mut p, CALIBRATION_TRIM),
            trimmed_weighted_mean(&mut y, CALIBRATION_TRIM),
        ],
        n,
    ))
}

/// The weighted mean of `(value, weight)` pairs (finite values, positive
/// finite weights, at least one) after `trim` of the total weight is cut
/// from each end of the values in order (`0 <= trim < 0.5`); a pair that
/// straddles a cut counts with the part of its weight inside.
fn trimmed_weighted_mean(pairs: &mut [(f64, f64)], trim: f64) -> f64 {
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let total: f64 = pairs.iter().map(|x| x.1).sum();
    let (lo, hi) = (trim * total, (1.0 - trim) * total);
    let (mut below, mut sum, mut weight) = (0.0, 0.0, 0.0);
    for &(x, w) in pairs.iter() {
        let inside = ((below + w).min(hi) - below.max(lo)).max(0.0);
        below += w;
        sum += inside * x;
        weight += inside;
    }
    sum / weight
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
        Self::with_sigmas(nav, m, Vector2::repeat(sigma))
    }

    /// [`NonHolonomic::new`] with a standard deviation per row (right, up;
    /// m/s).
    pub fn with_sigmas(
        nav: &NavState,
        m: &Matrix2x3<f64>,
        sigma: Vector2<f64>,
    ) -> (Self, Vector2<f64>) {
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
                r: Matrix2::from_diagonal(&sigma.component_mul(&sigma)),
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

/// Skid detection for the NHC: the velocity along the vehicle's right
/// axis that the IMU alone builds up, seen without the filter.
///
/// The gate alone cannot see a slide that starts smoothly: each constraint
/// update finds only the lateral velocity gained since the previous one
/// (0.05 m/s per 10 Hz update at 0.5 m/s^2), inside the gate, and accepts
/// it, so the filter is dragged along with the wrong assumption and puts the
/// slide into its heading, velocity and biases (the simulated paper vehicle
/// crabbing at 1.5 m/s for 30 s, 20 seeds, 3 s + 2 m GNSS: the maximum
/// horizontal error over the slide and the 30 s after it 2.05 times that of
/// the run without the constraint on average, 2.95 at worst; with the
/// monitor 0.96 and 1.41; `examples/constraints_study.rs`).
///
/// The monitor sums the change of the INS lateral velocity `r^T C^T v` (`r`
/// the vehicle right axis in the body frame) over each mechanization step,
/// the IMU's own evidence with the filter's corrections left out, and
/// forgets it with time constant `tau`. On a road that sum is the INS
/// drift, which the constraint is there to remove: a tilt error `phi` and
/// an accelerometer error `nabla` make it drift at
/// `r^T C^T (f^n x phi) + r^T nabla`, so the onset limit is the larger of
/// the configured one and three times the drift over `tau` that the
/// filter's covariance allows (with 0.5 deg of tilt, at a start, 1.3 m/s;
/// converged, the configured 0.3 m/s). In a slide the sum reaches the
/// velocity gained. Below the limit, the build-up beyond `sigma` widens the
/// constraint's lateral sigma ([`SlipMonitor::lateral_sigma`]), so that the
/// slide's first moments drag the filter less.
///
/// From the onset the vehicle counts as sliding, and the lateral velocity
/// gained since then is summed without forgetting, until that sum is back
/// within half the limit (widened by three times the drift the covariance
/// allows over the slide's length, so that a false onset does not lock the
/// constraint out) and the INS lateral velocity itself (GNSS-corrected,
/// IMU-propagated, not dragged while the constraint is off) is within the
/// limit or twice its standard deviation: a steady slide (a crab) keeps the
/// constraint off however long it lasts, one that ends brings it back.
///
/// Only the lateral axis: a car's body-up velocity changes with bumps,
/// suspension travel and the pitch about a point away from the IMU
/// (drive_0708: the same test on the up axis fired at 1.6 % of the updates
/// and cost 17 % of the up RMS in the 3 s + 2 m protocol), so the vertical
/// row is left to the gate. On drive_0708 with the monitor (3 s + 2 m, seed
/// 1, mounting from the calibration pass) E / N / U RMS 1.470 / 1.341 /
/// 1.087 m against 1.476 / 1.349 / 1.096 m without it.
///
/// Not caught: a slide that builds up more slowly than the limit within
/// `tau` (0.6 m/s over 5 s ramps, 2.3 deg of sideslip at 15 m/s, is at the
/// edge, half caught: mean ratio 1.06 against 1.02 without the monitor).
#[derive(Debug, Clone, PartialEq)]
pub struct SlipMonitor {
    axes: Matrix2x3<f64>,
    tau: f64,
    limit: f64,
    built_up: f64,
    /// While sliding: the lateral velocity gained since the slide began
    /// (not forgotten) and the time it began.
    slide: Option<(f64, f64)>,
}

impl SlipMonitor {
    /// A monitor for the axes, limit and memory of `cfg`.
    pub fn new(cfg: &NhcConfig) -> Self {
        Self {
            axes: cfg.axes(),
            tau: cfg.slip_tau_s,
            limit: cfg.slip_limit,
            built_up: 0.0,
            slide: None,
        }
    }

    /// The INS velocity along the vehicle's right axis (m/s).
    fn lateral(&self, nav: &NavState) -> f64 {
        self.axes
            .row(0)
            .dot(&(nav.q_nb.inverse() * nav.vel).transpose())
    }

    /// One mechanization step from `before` to `after` (nothing but the
    /// IMU's increment between them).
    pub fn push(&mut self, before: &NavState, after: &NavState) {
        let dt = (after.t - before.t).max(0.0);
        let d = self.lateral(after) - self.lateral(before);
        if d.is_finite() {
            self.built_up = self.built_up * (-dt / self.tau).exp() + d;
            if let Some((g, _)) = &mut self.slide {
                *g += d;
            }
        }
    }

    /// The lateral velocity built up (m/s).
    pub fn built_up(&self) -> f64 {
        self.built_up
    }

    /// The standard deviation of the constraint's lateral row (m/s) for
    /// its configured `sigma`: the build-up beyond `sigma` (what the
    /// constraint allows anyway) is added in quadrature, so that the updates
    /// of a slide's first moments, before the build-up reaches the limit,
    /// drag the filter less (on drive_0708 the build-up exceeds 0.1 m/s at
    /// 12 % of the updates; without the dead zone of `sigma` the east RMS
    /// of the 3 s + 2 m protocol grew by 8 %).
    pub fn lateral_sigma(&self, sigma: f64) -> f64 {
        sigma.hypot((self.built_up.abs() - sigma).max(0.0))
    }

    /// The standard deviation of the drift rate of the INS lateral
    /// velocity (m/s^2) at `nav`, with the bias-corrected specific force
    /// `f_b` (m/s^2), from the filter covariance `p` of the tilt and of the
    /// accelerometer bias (block at `accel_bias`; `None`: none):
    /// `d/dt (r^T C^T dv) = r^T C^T [f^n x] phi + r^T nabla` to first order.
    pub fn drift_rate_sd<const N: usize>(
        &self,
        nav: &NavState,
        f_b: &Vector3<f64>,
        p: &SMatrix<f64, N, N>,
        accel_bias: Option<usize>,
    ) -> f64 {
        let c = nav.q_nb.to_rotation_matrix().into_inner();
        let r = self.axes.row(0).into_owned();
        let mut j = SMatrix::<f64, 1, N>::zeros();
        j.fixed_view_mut::<1, 3>(0, 0)
            .copy_from(&(r * c.transpose() * skew(&(c * f_b))));
        if let Some(k) = accel_bias.filter(|k| k + 3 <= N) {
            j.fixed_view_mut::<1, 3>(0, k).copy_from(&r);
        }
        (j * p * j.transpose())[(0, 0)].max(0.0).sqrt()
    }

    /// The onset limit (m/s; arguments as for
    /// [`SlipMonitor::drift_rate_sd`]): the configured limit, or three
    /// times the drift over `tau` that the covariance allows, if larger.
    pub fn limit<const N: usize>(
        &self,
        nav: &NavState,
        f_b: &Vector3<f64>,
        p: &SMatrix<f64, N, N>,
        accel_bias: Option<usize>,
    ) -> f64 {
        (3.0 * self.tau * self.drift_rate_sd(nav, f_b, p, accel_bias)).max(self.limit)
    }

    /// Whether the vehicle slides at `nav` (arguments as for
    /// [`SlipMonitor::drift_rate_sd`]): from the update at which the
    /// build-up exceeds the limit to the one at which the lateral velocity
    /// gained since then is back within half the limit (widened by three
    /// times the drift the covariance allows over the slide's length) and
    /// the INS lateral velocity is within the limit or twice the standard
    /// deviation the covariance gives it (the constraint's `H P H^T`).
    pub fn slipping<const N: usize>(
        &mut self,
        nav: &NavState,
        f_b: &Vector3<f64>,
        p: &SMatrix<f64, N, N>,
        accel_bias: Option<usize>,
    ) -> bool {
        let rate = self.drift_rate_sd(nav, f_b, p, accel_bias);
        let limit = (3.0 * self.tau * rate).max(self.limit);
        self.slide = match self.slide {
            None if self.built_up.abs() > limit => Some((self.built_up, nav.t)),
            Some((gained, t0)) => {
                let (m, _) = NonHolonomic::<N>::new(nav, &self.axes, 1.0);
                let sd = (m.h.row(0) * p * m.h.row(0).transpose())[(0, 0)]
                    .max(0.0)
                    .sqrt();
                let drift = 3.0 * rate * (nav.t - t0).max(0.0);
                let over = gained.abs() <= 0.5 * limit + drift
                    && self.lateral(nav).abs() <= limit.max(2.0 * sd);
                if over {
                    // What is left is drift: the next onset starts afresh.
                    self.built_up = 0.0;
                    None
                } else {
                    Some((gained, t0))
                }
            }
            None => None,
        };
        self.slide.is_some()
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
    /// Off when the INS speed exceeds this plus three of the filter's
    /// horizontal velocity sigmas (m/s; default 1), for the ZARU as well:
    /// the standstill detector also fires, rarely, on smooth cruising or
    /// creeping, where a zero velocity would be a gross error, while a
    /// filter on sparse fixes may stop with a speed error of its own.
    pub max_speed: f64,
    /// The standstill detector (the start-up's by default).
    pub standstill: crate::alignment::StandstillConfig,
    /// Applied only once the detector has said "still" this long in a row
    /// (s; default 1): its window statistic lags the start of motion
    /// (drive_0708, 3 s + 2 m: applied at once, the ZUPT made the north RMS
    /// 3.08 m against 2.11 m without; after 1 s still, 2.105 m, and the up
    /// RMS 1.205 m against 1.303 m).
    pub min_still_s: f64,
    /// The acceleration test next to the detector's (in standard
    /// deviations; default 4): a window counts as still only while its mean
    /// specific force, rotated into the navigation frame by the INS attitude
    /// and less the estimated accelerometer bias, is within this many sigmas
    /// of gravity horizontally (see [`at_rest_by_attitude`]). The detector
    /// compares the specific force with its own window mean, so it cannot
    /// tell rest from a constant acceleration: a car pulling away at
    /// 1.5 m/s^2 on a smooth road, or braking, looks still to it, and the
    /// ZUPT then holds the velocity at zero while the car drives off (the
    /// simulated paper vehicle: 3.51 m horizontal RMS with the ZUPT against
    /// 2.51 m without, 3 s + 2 m GNSS).
    pub accel_gate_sigmas: f64,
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
            accel_gate_sigmas: 4.0,
        }
    }
}

/// The ZUPT's acceleration test: whether the window-mean specific force
/// `f_bar` (body frame, m/s^2, accelerometer bias `b_a` already removed)
/// agrees with rest at attitude `q_nb` (body to ENU) and gravity `g`.
///
/// At rest `C_b^n f_bar = [0, 0, g]`; moving, the horizontal part of
/// `a^n = C_b^n f_bar - [0, 0, g]` is the platform's horizontal
/// acceleration. The test is `|a_h| <= k sigma` with
/// `sigma^2 = sigma_f^2 + g^2 sigma_tilt^2 + sigma_ba^2`: the window mean's
/// own noise (`sigma_f`, the detector's per-axis sigma over the square
/// root of the window length), the tilt the filter is unsure of (a tilt
/// `phi` shows gravity as `g phi` horizontally) and the bias it is unsure
/// of, each from the filter's covariance (the larger of the two horizontal
/// tilts and of the three bias axes). Unlike a reference taken when the
/// standstill began, the test is blind to a hand-held device slowly
/// turning in the hand: the INS attitude follows the turn.
pub fn at_rest_by_attitude(
    f_bar: &Vector3<f64>,
    q_nb: &nalgebra::UnitQuaternion<f64>,
    g: f64,
    sigma_f: f64,
    sigma_tilt: f64,
    sigma_ba: f64,
    k: f64,
) -> bool {
    let a = q_nb * f_bar;
    let var = sigma_f * sigma_f + (g * sigma_tilt).powi(2) + sigma_ba * sigma_ba;
    a[0] * a[0] + a[1] * a[1] <= k * k * var
}

impl ZuptConfig {
    /// Check the values.
    pub fn validate(&self) -> Result<(), crate::error::NavError> {
        use crate::error::positive;
        positive("zupt.sigma", self.sigma)?;
        positive("zupt.rate_hz", self.rate_hz)?;
        positive("zupt.max_speed", self.max_speed)?;
        positive("zupt.min_still_s", self.min_still_s)?;
        positive("zupt.accel_gate_sigmas", self.accel_gate_sigmas)?;
        self.standstill.validate()
    }
}

/// Settings of the zero angular-rate update (ZARU): at a standstill found
/// by the same detector, acceleration test and speed limit as the ZUPT's
/// ([`ZuptConfig::standstill`], [`ZuptConfig::min_still_s`],
/// [`ZuptConfig::accel_gate_sigmas`], [`ZuptConfig::max_speed`]), the gyros read the Earth's rate plus
/// their bias, which makes the bias observable, the vertical one included
/// (which neither the ZUPT nor the GNSS observe while the platform stands).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ZaruConfig {
    /// Apply it at all (default false).
    pub enabled: bool,
    /// Rate at which it is applied while standing (Hz; default 10). Each
    /// update uses the mean of the samples since the previous one, so the
    /// updates see disjoint blocks of gyro noise.
    pub rate_hz: f64,
    /// Least standard deviation of a block's mean rate (rad/s per axis;
    /// default 0.001 deg/s): the block's own scatter over the square root of
    /// its length is used when larger (an idling engine's vibration).
    pub sigma_min: f64,
}

impl Default for ZaruConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            rate_hz: 10.0,
            sigma_min: 0.001_f64.to_radians(),
        }
    }
}

impl ZaruConfig {
    /// Check the values.
    pub fn validate(&self) -> Result<(), crate::error::NavError> {
        use crate::error::positive;
        positive("zaru.rate_hz", self.rate_hz)?;
        positive("zaru.sigma_min", self.sigma_min)
    }
}

/// The ZARU measurement: `z = w_bar - b_g - C_n^b w_ie^n`, the mean gyro
/// reading of a block at rest less the estimated bias and the Earth's rate
/// in the body frame; to first order the bias error `db_g` (the bias states'
/// sum where the model splits the drift; the navigator's convention
/// `b_true = b_est + db`). The scale-factor error's share, `ds w_ie`
/// (about 1e-7 rad/s at 2000 ppm), is left out (Groves 2013, sec. 15.3.2,
/// the zero angular rate update).
#[derive(Debug, Clone, PartialEq)]
pub struct ZeroAngularRate<const N: usize> {
    h: SMatrix<f64, 3, N>,
    r: nalgebra::Matrix3<f64>,
}

impl<const N: usize> ZeroAngularRate<N> {
    /// The model and measurement for the block-mean raw rate `w_bar`
    /// (body, rad/s) with per-axis standard deviations `sigma` (rad/s), at
    /// `nav` with estimated gyro bias `bias`.
    pub fn new(
        nav: &NavState,
        w_bar: &Vector3<f64>,
        bias: &Vector3<f64>,
        sigma: &Vector3<f64>,
    ) -> (Self, Vector3<f64>) {
        let lay = crate::model::InsErrorModel::<N>::LAYOUT;
        let mut h = SMatrix::<f64, 3, N>::zeros();
        for i in 0..3 {
            h[(i, lay.gyro_gm + i)] = 1.0;
            if let Some(g0) = lay.gyro_const {
                h[(i, g0 + i)] = 1.0;
            }
        }
        let w_ie_b = nav.q_nb.inverse() * crate::earth::earth_rate_n(nav.lat);
        (
            Self {
                h,
                r: nalgebra::Matrix3::from_diagonal(&sigma.component_mul(sigma)),
            },
            w_bar - bias - w_ie_b,
        )
    }
}

/// The [`MeasurementModel`] of a linear constraint with fixed `h` and `r`
/// fields (`z = H dx`, noise `R`).
macro_rules! linear_measurement {
    ($t:ident, $m:literal) => {
        impl<const N: usize> MeasurementModel<f64, N, $m> for $t<N> {
            fn predict(&self, dx: &SVector<f64, N>) -> SVector<f64, $m> {
                self.h * dx
            }
            fn jacobian(&self, _dx: &SVector<f64, N>) -> SMatrix<f64, $m, N> {
                self.h
            }
            fn noise(&self, _dx: &SVector<f64, N>) -> SMatrix<f64, $m, $m> {
                self.r
            }
        }
    };
}

linear_measurement!(ZeroAngularRate, 3);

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

linear_measurement!(ZeroVelocity, 3);

#[cfg(test)]
mod tests {
    use super::*;
    use crate::attitude::{quat_from_euler, quat_from_rotvec};
    use nalgebra::Vector3;

    /// At rest the gyros read the Earth's rate in the body frame plus their
    /// bias: with the estimated bias off by `db`, the measurement is `db`
    /// and the model predicts it from the bias states (both blocks of the
    /// 18-state model, the one block of the 15- and 21-state ones).
    #[test]
    fn zero_rate_measures_the_bias_error() {
        let q = quat_from_euler(0.02, -0.04, 2.3);
        let nav = NavState {
            t: 0.0,
            lat: 0.9,
            lon: 0.1,
            h: 50.0,
            vel: Vector3::zeros(),
            q_nb: q,
        };
        let b_true = Vector3::new(3e-4, -2e-4, 5e-4);
        let b_est = Vector3::new(1e-4, 1e-4, 1e-4);
        let w_ie_b = q.inverse() * crate::earth::earth_rate_n(nav.lat);
        assert!(w_ie_b.norm() > 7e-5, "the Earth's rate is in: {w_ie_b:?}");
        let w_bar = w_ie_b + b_true;
        let sigma = Vector3::repeat(1e-5);
        let (m, z) = ZeroAngularRate::<18>::new(&nav, &w_bar, &b_est, &sigma);
        let db = b_true - b_est;
        assert!((z - db).norm() < 1e-15, "z {z:?}");
        let mut x = SVector::<f64, 18>::zeros();
        x.fixed_rows_mut::<3>(9).copy_from(&(db * 0.25));
        x.fixed_rows_mut::<3>(12).copy_from(&(db * 0.75));
        assert!((m.predict(&x) - db).norm() < 1e-15);
        assert!((m.noise(&x)[(2, 2)] - 1e-10).abs() < 1e-24);
        let (m21, _) = ZeroAngularRate::<21>::new(&nav, &w_bar, &b_est, &sigma);
        let mut x = SVector::<f64, 21>::zeros();
        x.fixed_rows_mut::<3>(9).copy_from(&db);
        x[15] = 0.1; // a gyro scale-factor error: not in the model
        assert!((m21.predict(&x) - db).norm() < 1e-15);
        assert!(ZaruConfig::default().validate().is_ok());
        let bad = ZaruConfig {
            sigma_min: 0.0,
            ..ZaruConfig::default()
        };
        assert!(
            bad.validate()
                .expect_err("a zero floor is refused")
                .to_string()
                .contains("zaru.sigma_min")
        );
    }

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

    /// A straight drive north at 15 m/s (body = vehicle frame) whose INS
    /// states gain a lateral velocity over 2 s, hold it and lose it again:
    /// the monitor stays quiet on the road, says "sliding" once 0.3 m/s has
    /// built up and until the lateral velocity is gone, and de-weights the
    /// constraint in between.
    #[test]
    fn slip_monitor_sees_a_slide_and_its_end() {
        let cfg = NhcConfig::default();
        let mut m = SlipMonitor::new(&cfg);
        let q = quat_from_euler(0.0, 0.0, 0.0);
        let at = |t: f64, lateral: f64| NavState {
            t,
            lat: 0.7,
            lon: 0.2,
            h: 0.0,
            vel: q * Vector3::new(lateral, 15.0, 0.0),
            q_nb: q,
        };
        let profile = |t: f64| match t {
            t if t < 10.0 => 0.0,
            t if t < 12.0 => 1.5 * (1.0 - (std::f64::consts::PI * (t - 10.0) / 2.0).cos()),
            t if t < 20.0 => 3.0,
            t if t < 22.0 => 1.5 * (1.0 + (std::f64::consts::PI * (t - 20.0) / 2.0).cos()),
            _ => 0.0,
        };
        // A converged filter: 0.01 deg of tilt, 0.1 mg of accelerometer bias.
        let mut p = SMatrix::<f64, 15, 15>::identity() * 1e-4;
        for i in 0..3 {
            p[(i, i)] = 0.01f64.to_radians().powi(2);
            p[(12 + i, 12 + i)] = (1e-4 * 9.81f64).powi(2);
        }
        let f_b = Vector3::new(0.0, 0.0, 9.81);
        assert_eq!(m.limit(&at(0.0, 0.0), &f_b, &p, Some(12)), cfg.slip_limit);
        let mut onset = None;
        let mut end = None;
        let mut prev = at(0.0, 0.0);
        for k in 1..=3000 {
            let t = k as f64 * 0.01;
            let now = at(t, profile(t));
            m.push(&prev, &now);
            prev = now;
            if k % 10 == 0 {
                let s = m.slipping(&now, &f_b, &p, Some(12));
                if s && onset.is_none() {
                    onset = Some(t);
                    assert!(m.lateral_sigma(cfg.sigma) > 0.2, "{}", m.built_up());
                }
                if !s && onset.is_some() && end.is_none() {
                    end = Some(t);
                }
                if t < 10.0 {
                    assert!(!s && m.lateral_sigma(cfg.sigma) == cfg.sigma, "at {t}");
                }
            }
        }
        let (onset, end) = (onset.expect("seen"), end.expect("over"));
        // 0.3 m/s of the raised cosine: 0.64 s into the ramp.
        assert!((10.5..10.8).contains(&onset), "onset at {onset} s");
        // Over once the lateral velocity is back under the limit (0.16 m/s at 21.7 s).
        assert!((21.5..22.5).contains(&end), "over at {end} s");
        // With 0.5 deg of tilt the INS drifts 0.086 m/s^2: 1.3 m/s in 5 s.
        for i in 0..3 {
            p[(i, i)] = 0.5f64.to_radians().powi(2);
        }
        let l = m.limit(&at(0.0, 0.0), &f_b, &p, Some(12));
        assert!(
            (l - 3.0 * 5.0 * 9.81 * 0.5f64.to_radians()).abs() < 0.01,
            "{l}"
        );
    }

    /// The ZUPT's acceleration test: rest at any attitude passes, a
    /// horizontal acceleration beyond k sigmas does not, and the filter's
    /// tilt and bias uncertainty widen the test.
    #[test]
    fn acceleration_test_tells_rest_from_constant_acceleration() {
        let g = 9.8;
        let q = quat_from_euler(0.1, -0.2, 2.0);
        // At rest the body sees gravity along its up axis: C^T [0, 0, g].
        let rest = q.inverse() * Vector3::new(0.0, 0.0, g);
        let ok = |f: &Vector3<f64>, tilt: f64, ba: f64| {
            at_rest_by_attitude(f, &q, g, 0.014, tilt, ba, 4.0)
        };
        assert!(ok(&rest, 0.0, 0.0));
        // Pulling away at 0.1 m/s^2 (over 4 of 0.014 m/s^2) is seen, at
        // 0.05 it is not; along the vertical it is never horizontal.
        let push = |a: Vector3<f64>| rest + q.inverse() * a;
        assert!(!ok(&push(Vector3::new(0.1, 0.0, 0.0)), 0.0, 0.0));
        assert!(ok(&push(Vector3::new(0.0, 0.05, 0.0)), 0.0, 0.0));
        assert!(ok(&push(Vector3::new(0.0, 0.0, 1.0)), 0.0, 0.0));
        // With 0.5 deg of tilt unknown (0.086 m/s^2 of gravity) 0.1 m/s^2
        // is within 4 sigmas; 1.5 m/s^2 is not.
        let tilt = 0.5f64.to_radians();
        assert!(ok(&push(Vector3::new(0.1, 0.0, 0.0)), tilt, 0.0));
        assert!(!ok(&push(Vector3::new(1.5, 0.0, 0.0)), tilt, 0.0));
        assert!(ok(&push(Vector3::new(0.1, 0.0, 0.0)), 0.0, 0.05));
        assert!(!ok(&push(Vector3::new(f64::NAN, 0.0, 0.0)), 0.0, 0.0));
    }

    /// The weighted trimmed mean: plain mean with equal weights and no
    /// trim, a pair cut in part counts with the part inside, and an
    /// outlier beyond the trim does not count at all.
    #[test]
    fn trimmed_weighted_mean_cuts_by_weight() {
        assert_eq!(
            trimmed_weighted_mean(&mut [(3.0, 1.0), (1.0, 1.0)], 0.0),
            2.0
        );
        // Weights 1, 2, 1 (total 4), a quarter cut each side: 0 of the
        // first, 2 of the middle, 0 of the last.
        let m = trimmed_weighted_mean(&mut [(5.0, 1.0), (2.0, 2.0), (-1.0, 1.0)], 0.25);
        assert_eq!(m, 2.0);
        // A tenth each side of 10 equal weights: (2 + ... + 9) / 8.
        let mut v: Vec<(f64, f64)> = (1..=10).map(|k| (k as f64, 1.0)).collect();
        v[9].0 = 1e6;
        assert!((trimmed_weighted_mean(&mut v, 0.1) - 5.5).abs() < 1e-12);
    }

    /// Fast records at the true mounting, three times as many slow ones
    /// whose vertical velocity is 0.03 m/s off (the pass's error, which
    /// turns a slow record's direction most) and a few fast slides 20 deg
    /// off (under a tenth of the weight): the squared-speed weights put the
    /// mounting within 0.05 deg where
    /// the unweighted median of the angles is 1.1 deg off.
    #[test]
    fn mounting_weights_fast_records() {
        let (p, y) = (7f64.to_radians(), -5f64.to_radians());
        let dir = |p: f64, y: f64| Vector3::new(y.sin() * p.cos(), y.cos() * p.cos(), p.sin());
        let record = |k: usize, vb: Vector3<f64>| {
            let yaw = 0.03 * k as f64;
            let rpy = Vector3::new(0.01, -0.02, yaw);
            crate::integrator::SolutionRecord {
                t: k as f64,
                lat: 0.7,
                lon: 0.2,
                h: 0.0,
                vel: quat_from_euler(rpy[0], rpy[1], rpy[2]) * vb,
                rpy,
                sd_pos: Vector3::zeros(),
                sd_vel: Vector3::repeat(0.1),
                sd_att: Vector3::zeros(),
                gyro_bias: Vector3::zeros(),
                accel_bias: Vector3::zeros(),
                antenna: (0.7, 0.2, 0.0),
            }
        };
        let mut records = Vec::new();
        for k in 0..600 {
            let vb = match k % 40 {
                0..10 => dir(p, y) * 10.0,
                10 => dir(p, y + 20f64.to_radians()) * 10.0,
                _ => dir(p, y) * 1.5 + Vector3::new(0.0, 0.0, 0.03),
            };
            records.push(record(k, vb));
        }
        let (est, n) = estimate_mounting(&records, 1.0).expect("enough records");
        assert_eq!(n, 600);
        assert!((est[0] - p).abs() < 0.05f64.to_radians(), "{est:?}");
        assert!((est[1] - y).abs() < 0.05f64.to_radians(), "{est:?}");
        let mut angles: Vec<f64> = records
            .iter()
            .map(|r| {
                let vb = quat_from_euler(r.rpy[0], r.rpy[1], r.rpy[2]).inverse() * r.vel;
                vb[2].atan2(vb[0].hypot(vb[1]))
            })
            .collect();
        angles.sort_by(f64::total_cmp);
        assert!((angles[300] - p).abs() > 1f64.to_radians());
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
        // Records whose speed (10 m/s) is under 5 of their velocity sigmas,
        // or whose sigma is not finite, are left out: 150 of them leave 50.
        let mut noisy = records.clone();
        for (k, r) in noisy.iter_mut().enumerate() {
            r.sd_vel = match k % 4 {
                0 => Vector3::repeat(1.0),
                1 => Vector3::repeat(1.5),
                2 => Vector3::repeat(f64::NAN),
                _ => Vector3::repeat(2.0),
            };
        }
        assert!(estimate_mounting(&noisy, 1.0).is_none());
        noisy
            .iter_mut()
            .for_each(|r| r.sd_vel = Vector3::repeat(1.0));
        assert_eq!(estimate_mounting(&noisy, 1.0).map(|m| m.1), Some(200));
        // A pass whose heading is uncertain by more than 3 deg tells no
        // mounting; 2.9 deg still does.
        noisy
            .iter_mut()
            .for_each(|r| r.sd_att[2] = 3.1f64.to_radians());
        assert!(estimate_mounting(&noisy, 1.0).is_none());
        noisy
            .iter_mut()
            .for_each(|r| r.sd_att[2] = 2.9f64.to_radians());
        assert!(estimate_mounting(&noisy, 1.0).is_some());
    }
}
