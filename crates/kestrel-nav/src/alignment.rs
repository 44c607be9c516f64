//! Alignment from any start: a standstill detector on accelerometer and gyro
//! statistics, static levelling with a gyro-bias estimate over a detected
//! span, and levelling in motion from GNSS-velocity-compensated specific
//! force.
//!
//! # Symbols
//! - `f_k`, `w_k`: specific force (m/s^2) and angular rate (rad/s) of sample
//!   `k`, body frame right-forward-up; `N` samples per detector window.
//! - `f_bar`, `w_bar`: their means over the window (or the span).
//! - `sigma_a`, `sigma_w`: [`StandstillConfig::accel_sigma`] and
//!   [`StandstillConfig::gyro_sigma`]; `gamma`: [`StandstillConfig::threshold`].
//! - `g`: gravity magnitude; `L`: latitude; `Omega`: the earth rate
//!   ([`crate::earth::OMEGA_IE`]); `u^b = f_bar / |f_bar|`: the up direction
//!   seen in the body at rest.
//!
//! # Standstill test
//! The statistic of one window is, per axis,
//!
//! ```text
//! T = (1 / 3) [ (1/N) sum_k |f_k - f_bar|^2 / sigma_a^2  +  |w_bar|^2 / sigma_w^2 ]
//! ```
//!
//! and the window is static when `T < gamma`. This is the structure of the
//! generalised likelihood-ratio ("SHOE") detector of Skog et al., "Zero-
//! velocity detection: an algorithm evaluation", IEEE TBME 57(11), 2010,
//! SHOE detector), changed in two places so that it survives the vibration and the
//! sensor errors of consumer units on real platforms:
//! - the gyro enters through its *window mean*, not the per-sample rates:
//!   engine or hand vibration (drive_0708 idles with about 2 deg/s near
//!   31 Hz) is zero-mean and averages out over a window of many periods,
//!   while any real rotation of the platform (turning, tilting) survives the
//!   mean. `sigma_w` is therefore the window-mean rate tolerated at rest: the
//!   uncalibrated gyro bias plus the vibration residual (a sinusoid of
//!   amplitude `A` and frequency `F` leaves at most `A / (pi F T)` in a window
//!   of length `T`);
//! - the accelerometer enters through its deviation from its *own* window
//!   mean rather than from `g u^b`: an accelerometer bias or scale error of
//!   the order of 0.1 m/s^2 (typical for consumer MEMS) changes `|f_bar|` but
//!   is not motion, and must not be confused with it. `sigma_a` is the
//!   per-axis standard deviation at rest, vibration included.
//!
//! A batch of samples is static over the union of its static windows
//! ([`static_spans`]).
//!
//! Limits (of any IMU-only test): motion at constant specific force and
//! constant attitude (a smooth straight cruise on a perfect road) is
//! indistinguishable from rest; real roads and gaits add vibration and
//! rotation that the test sees, but a caller that has GNSS speed should
//! confirm a span with it.
//!
//! # Static levelling (Groves 2013, §5.6.2; Titterton & Weston 2004, ch. 10)
//! At rest `f^b = C_n^b [0, 0, g] = g [-cos p sin r, sin p, cos p cos r]`
//! with the crate's convention `C_b^n = R_z(-yaw) R_x(pitch) R_y(roll)`, so
//! `roll = atan2(-f_x, f_z)` and `pitch = atan2(f_y, sqrt(f_x^2 + f_z^2))` from
//! the mean specific force. The gyro bias is the mean rate minus the earth
//! rate seen by the body, `b_w = w_bar - C_n^b omega_ie^n` with
//! `omega_ie^n = Omega [0, cos L, sin L]`. Without a heading only the vertical
//! part `Omega sin L u^b` (heading independent) can be removed; the
//! horizontal part `Omega cos L` (15.04 deg/h at the equator) then remains in
//! the bias estimate, in the horizontal plane of the body: that is the bound
//! [`StaticLevel::gyro_bias_bound`] reports.
//!
//! # Levelling in motion (Groves 2013, §5.6.2)
//! Moving, `f^n = a^n - g^n` (Coriolis and transport terms are below
//! 1e-3 m/s^2 at road speeds), so the mean specific force points along the
//! local up only when the platform's acceleration `a^n` is small. GNSS
//! measures `a^n`, but rotating its horizontal part into the body frame needs
//! the heading, which is not known at this stage. The compensation is done by
//! selection instead: over every window of the requested length the GNSS
//! velocity differences give the mean horizontal acceleration magnitude
//! `a_h`; the window with the smallest `a_h` is used, and since
//! `|mean_t C_n^b(t) a_h^n(t)| <= mean_t |a_h^n(t)|` whatever the heading and
//! its changes, `atan(a_h / g)` bounds the tilt error from the residual
//! acceleration (the vertical acceleration only scales `|f|`, it does not
//! tilt it). The bound holds for the acceleration GNSS resolves (epoch
//! differences of velocity); faster components (vibration, steps) are
//! averaged out of the mean specific force as long as the attitude varies
//! little over their period. A rotation alone does not tilt the mean (the
//! up direction in the body does not change when the platform turns about
//! the vertical), and the centripetal acceleration of a turn is in `a_h`, so
//! the least-acceleration window is also the one least disturbed by turns.

use std::collections::VecDeque;

use nalgebra::Vector3;

use crate::attitude::dcm_from_euler;
use crate::earth::{OMEGA_IE, earth_rate_n, enu_difference, gravity};
use crate::error::NavError;
use crate::imu::ImuSample;
use crate::integrator::GnssFix;

/// Parameters of the standstill detector (see the module documentation for
/// the statistic).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StandstillConfig {
    /// Length of the sliding window the statistics are taken over (s).
    /// Default 0.5 s: many periods of engine or hand vibration (above a few
    /// Hz), short enough to place a start or stop to within half a second.
    pub window_s: f64,
    /// Window-mean angular rate tolerated at rest, per axis (rad/s): the
    /// uncalibrated gyro bias plus the vibration left in the window mean.
    /// Default 1 deg/s, above the turn-on bias of consumer MEMS gyros
    /// (hundreds of deg/h) and below the slowest deliberate turns of a car
    /// or a walker (several deg/s).
    pub gyro_sigma: f64,
    /// Standard deviation of the specific force about its window mean at
    /// rest, per axis (m/s^2), vibration included. Default 0.1 m/s^2: a
    /// consumer MEMS accelerometer on an idling car (drive_0708: 0.085 m/s^2)
    /// or in a standing person's hand; a quieter unit only lowers the
    /// statistic at rest.
    pub accel_sigma: f64,
    /// Detection threshold of the statistic `T` (a window is static when
    /// `T < threshold`). Default 4. Measured with the defaults: at rest `T`
    /// is 0.3 (median) to 0.8 (90th percentile) on the idling car of
    /// drive_0708 and up to 3.5 (90th percentile) for the hand-held unit of
    /// walk_0827 standing; moving, the drive gives a median of 21 (1 % of
    /// the windows below 3, smooth cruising) and the walk never goes below
    /// 25.
    pub threshold: f64,
}

impl Default for StandstillConfig {
    fn default() -> Self {
        Self {
            window_s: 0.5,
            gyro_sigma: 1f64.to_radians(),
            accel_sigma: 0.1,
            threshold: 4.0,
        }
    }
}

impl StandstillConfig {
    /// Check that every parameter is finite and positive.
    pub fn validate(&self) -> Result<(), NavError> {
        let check = crate::error::positive;
        check("standstill window_s", self.window_s)?;
        check("standstill gyro_sigma", self.gyro_sigma)?;
        check("standstill accel_sigma", self.accel_sigma)?;
        check("standstill threshold", self.threshold)
    }

    /// Window length in samples at the given rate (at least 2).
    fn window_len(&self, rate_hz: f64) -> usize {
        let n = (self.window_s * rate_hz).round();
        if n.is_finite() && n >= 2.0 {
            n as usize
        } else {
            2
        }
    }
}

/// The detector statistic `T` of one window (see the module documentation).
fn window_statistic<'a>(
    cfg: &StandstillConfig,
    samples: impl Iterator<Item = &'a ImuSample> + Clone,
) -> f64 {
    let (mut n, mut f_sum, mut w_sum) = (0usize, Vector3::zeros(), Vector3::zeros());
    for s in samples.clone() {
        n += 1;
        f_sum += s.accel;
        w_sum += s.gyro;
    }
    if n == 0 {
        return f64::NAN;
    }
    let inv = 1.0 / n as f64;
    let f_bar = f_sum * inv;
    let w_bar = w_sum * inv;
    let dev: f64 = samples
        .map(|s| (s.accel - f_bar).norm_squared())
        .sum::<f64>()
        * inv;
    (dev / (cfg.accel_sigma * cfg.accel_sigma)
        + w_bar.norm_squared() / (cfg.gyro_sigma * cfg.gyro_sigma))
        / 3.0
}

/// Streaming standstill detector over a sliding window of a fixed number of
/// samples (`window_s` times the nominal rate; with irregular sample steps
/// the window covers `window_s` on average).
#[derive(Debug, Clone)]
pub struct StandstillDetector {
    cfg: StandstillConfig,
    n: usize,
    buf: VecDeque<ImuSample>,
    last: Option<f64>,
}

impl StandstillDetector {
    /// A detector for samples arriving at about `nominal_rate_hz`.
    pub fn new(cfg: StandstillConfig, nominal_rate_hz: f64) -> Result<Self, NavError> {
        cfg.validate()?;
        if !(nominal_rate_hz.is_finite() && nominal_rate_hz > 0.0) {
            return Err(NavError::Config {
                name: "nominal_rate_hz",
                message: format!("{nominal_rate_hz}: expected a finite rate > 0"),
            });
        }
        let n = cfg.window_len(nominal_rate_hz);
        Ok(Self {
            cfg,
            n,
            buf: VecDeque::with_capacity(n + 1),
            last: None,
        })
    }

    /// Window length in samples.
    pub fn window_len(&self) -> usize {
        self.n
    }

    /// Add a sample; returns whether the window ending at it is static, or
    /// `None` until the window is full. Non-finite samples give "not static".
    pub fn push(&mut self, s: &ImuSample) -> Option<bool> {
        if self.buf.len() == self.n {
            self.buf.pop_front();
        }
        self.buf.push_back(*s);
        if self.buf.len() < self.n {
            self.last = None;
            return None;
        }
        let t = window_statistic(&self.cfg, self.buf.iter());
        self.last = Some(t);
        Some(t < self.cfg.threshold)
    }

    /// The statistic `T` of the last full window, if any.
    pub fn last_statistic(&self) -> Option<f64> {
        self.last
    }

    /// The mean specific force over the current window (body frame, m/s^2),
    /// or `None` until the window is full.
    pub fn window_mean_force(&self) -> Option<Vector3<f64>> {
        (self.buf.len() == self.n && self.n > 0)
            .then(|| self.buf.iter().map(|s| s.accel).sum::<Vector3<f64>>() / self.n as f64)
    }

    /// Forget all samples.
    pub fn reset(&mut self) {
        self.buf.clear();
        self.last = None;
    }
}

/// A run of consecutive samples found static.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StaticSpan {
    /// Index of the first static sample.
    pub start: usize,
    /// One past the index of the last static sample (exclusive).
    pub end: usize,
    /// Time of the first static sample (s).
    pub t_start: f64,
    /// Time of the last static sample (s).
    pub t_end: f64,
}

impl StaticSpan {
    /// Length in seconds (`t_end - t_start`).
    pub fn duration(&self) -> f64 {
        self.t_end - self.t_start
    }
}

/// The static spans of a recording: the union of the detector's static
/// windows (a sample is static when some static window contains it), as
/// maximal runs of samples. The window length follows from the mean sample
/// rate of `imu`. Fewer than two samples, non-increasing times or an invalid
/// configuration (see [`StandstillConfig::validate`]) give no spans.
pub fn static_spans(imu: &[ImuSample], cfg: &StandstillConfig) -> Vec<StaticSpan> {
    let mut spans = Vec::new();
    if imu.len() < 2 {
        return spans;
    }
    let (Some(first), Some(last)) = (imu.first(), imu.last()) else {
        return spans;
    };
    let rate = (imu.len() - 1) as f64 / (last.t - first.t);
    let Ok(mut det) = StandstillDetector::new(*cfg, rate) else {
        return spans;
    };
    let n = det.window_len();
    // `open`: the span being built as [start, end).
    let mut open: Option<(usize, usize)> = None;
    for (i, s) in imu.iter().enumerate() {
        if det.push(s) != Some(true) {
            continue;
        }
        let w0 = i + 1 - n;
        match open {
            Some((a, b)) if w0 <= b => open = Some((a, i + 1)),
            Some((a, b)) => {
                spans.push(span_of(imu, a, b));
                open = Some((w0, i + 1));
            }
            None => open = Some((w0, i + 1)),
        }
    }
    if let Some((a, b)) = open {
        spans.push(span_of(imu, a, b));
    }
    spans
}

fn span_of(imu: &[ImuSample], start: usize, end: usize) -> StaticSpan {
    StaticSpan {
        start,
        end,
        t_start: imu[start].t,
        t_end: imu[end - 1].t,
    }
}

/// The longest part of a detected static span that GNSS confirms: the span
/// is cut at every GNSS epoch inside it whose horizontal speed exceeds
/// `max_speed` (m/s; the receiver's velocity, else central position
/// differences), back to the neighbouring still epochs, and the longest
/// piece is returned. An IMU-only detector cannot see a smooth, gentle start
/// (drive_0708 creeps off at a few 0.1 m/s^2 about 2 s before its detected
/// span ends, which tilts the levelling by 0.18 deg); GNSS can. Suggested
/// `max_speed`: a few times the velocity noise, e.g. 0.2 m/s for RTK and
/// good code receivers. Only epochs inside the span count: a span without
/// any is returned whole (nothing contradicts it; check for that if GNSS
/// confirmation is required). `None` when nothing of the span is left
/// (fewer than 2 samples) or `span` does not index `imu`.
pub fn confirm_span_with_gnss(
    imu: &[ImuSample],
    span: &StaticSpan,
    gnss: &[GnssFix],
    max_speed: f64,
) -> Option<StaticSpan> {
    if span.end > imu.len() || span.start + 2 > span.end || !(max_speed >= 0.0) {
        return None;
    }
    let vel = fix_velocities(gnss);
    // Piece boundaries in time: [lo, hi] free of moving epochs.
    let (mut lo, mut best): (f64, Option<(f64, f64)>) = (span.t_start, None);
    let consider = |a: f64, b: f64, best: &mut Option<(f64, f64)>| {
        if b > a && best.is_none_or(|(x, y)| b - a > y - x) {
            *best = Some((a, b));
        }
    };
    let mut last_still = span.t_start;
    let mut cut = false;
    for (f, v) in gnss.iter().zip(&vel) {
        if f.t < span.t_start || f.t > span.t_end {
            continue;
        }
        // An epoch without a velocity (first or last, no receiver velocity)
        // is no evidence either way.
        let Some(v) = v else { continue };
        let moving = !(v[0].hypot(v[1]) <= max_speed);
        if moving {
            if !cut {
                consider(lo, last_still, &mut best);
            }
            cut = true;
        } else {
            if cut {
                lo = f.t;
                cut = false;
            }
            last_still = f.t;
        }
    }
    if !cut {
        consider(lo, span.t_end, &mut best);
    }
    let (a, b) = best?;
    let start = span.start + imu[span.start..span.end].partition_point(|s| s.t < a);
    let end = span.start + imu[span.start..span.end].partition_point(|s| s.t <= b);
    (end >= start + 2).then(|| span_of(imu, start, end))
}

/// Result of static levelling over a span of samples at rest.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StaticLevel {
    /// Roll (rad), crate convention.
    pub roll: f64,
    /// Pitch (rad), crate convention.
    pub pitch: f64,
    /// Gyro bias estimate (rad/s, body): mean rate minus the earth rate seen
    /// by the body (all of it with a heading, its vertical part without).
    pub gyro_bias: Vector3<f64>,
    /// Bound on the gyro-bias error from the part of the earth rate that
    /// could not be removed (rad/s): `Omega cos L` without a heading, 0 with
    /// one. Sensor noise and bias drift over the span come on top.
    pub gyro_bias_bound: f64,
    /// Norm of the mean specific force (m/s^2); compare with
    /// [`crate::earth::gravity`] for an accelerometer scale/bias check.
    pub accel_norm: f64,
    /// Standard deviation of the angular rate per axis (rad/s).
    pub gyro_std: Vector3<f64>,
    /// Standard deviation of the specific force per axis (m/s^2).
    pub accel_std: Vector3<f64>,
    /// Time from the first to the last sample (s).
    pub duration: f64,
    /// Samples used.
    pub samples: usize,
}

impl StaticLevel {
    /// The body's up direction seen at rest: the unit mean specific force,
    /// `(-sin r cos p, sin p, cos r cos p)` in the crate's convention.
    pub fn up_body(&self) -> Vector3<f64> {
        let (sr, cr) = self.roll.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        Vector3::new(-sr * cp, sp, cr * cp)
    }

    /// The accelerometers' bias along [`up_body`](Self::up_body) (m/s^2):
    /// the norm of the mean specific force less normal gravity at `lat`
    /// (rad), `h` (m). At rest the specific force is gravity, so this part
    /// of the bias is observable (to the gravity anomaly, typically under
    /// 50 mGal = 5e-4 m/s^2) while the horizontal parts are not (they read
    /// as tilt).
    pub fn vertical_accel_bias(&self, lat: f64, h: f64) -> f64 {
        self.accel_norm - gravity(lat, h)
    }

    /// The sigma of [`vertical_accel_bias`](Self::vertical_accel_bias)
    /// (m/s^2): the mean's noise (the specific force's spread along up, per
    /// axis projected on it, over the square root of the samples: white
    /// noise; vibration that is not averages less) and 1e-3 m/s^2 (100
    /// mGal, twice a typical gravity anomaly) for normal gravity against
    /// the true one.
    pub fn vertical_accel_bias_sigma(&self) -> f64 {
        let along = self.up_body().component_mul(&self.accel_std).norm();
        let noise = along / (self.samples.max(1) as f64).sqrt();
        noise.hypot(REST_GRAVITY_SIGMA)
    }
}

/// Normal gravity against the true one at a place, as a sigma (m/s^2; 100
/// mGal, about twice a typical gravity anomaly).
const REST_GRAVITY_SIGMA: f64 = 1e-3;

/// Level from samples at rest (see the module documentation): roll and pitch
/// from the mean specific force, the gyro bias from the mean rate. `lat` is
/// the latitude (rad); `heading` (clockwise from north, rad) if known.
pub fn static_level(
    samples: &[ImuSample],
    lat: f64,
    heading: Option<f64>,
) -> Result<StaticLevel, NavError> {
    if samples.len() < 2 {
        return Err(NavError::Data(format!(
            "static levelling needs at least 2 IMU samples, got {}",
            samples.len()
        )));
    }
    if !lat.is_finite() {
        return Err(NavError::Config {
            name: "latitude",
            message: format!("{lat}: expected a finite value (rad)"),
        });
    }
    if let Some(h) = heading.filter(|h| !h.is_finite()) {
        return Err(NavError::Config {
            name: "heading",
            message: format!("{h}: expected a finite value (rad)"),
        });
    }
    let (mut f, mut w) = (Vector3::zeros(), Vector3::zeros());
    for (i, s) in samples.iter().enumerate() {
        let finite = s.t.is_finite()
            && s.gyro.iter().all(|x| x.is_finite())
            && s.accel.iter().all(|x| x.is_finite());
        if !finite {
            return Err(NavError::Data(format!(
                "static levelling: non-finite IMU sample {i} (t = {})",
                s.t
            )));
        }
        f += s.accel;
        w += s.gyro;
    }
    let n = samples.len() as f64;
    f /= n;
    w /= n;
    let accel_norm = f.norm();
    if !(accel_norm > 0.1 * gravity(lat, 0.0)) {
        return Err(NavError::Data(format!(
            "static levelling: mean specific force {accel_norm:.3} m/s^2 is far below gravity (not at rest, or wrong units)"
        )));
    }
    let pitch = f[1].atan2((f[0] * f[0] + f[2] * f[2]).sqrt());
    let roll = (-f[0]).atan2(f[2]);
    let (gyro_bias, gyro_bias_bound) = match heading {
        Some(yaw) => {
            let c = dcm_from_euler(roll, pitch, yaw);
            (w - c.transpose() * earth_rate_n(lat), 0.0)
        }
        None => {
            let up_b = f / accel_norm;
            (
                w - up_b * (OMEGA_IE * lat.sin()),
                OMEGA_IE * lat.cos().abs(),
            )
        }
    };
    let (mut vg, mut va) = (Vector3::zeros(), Vector3::zeros());
    for s in samples {
        vg += (s.gyro - w).component_mul(&(s.gyro - w));
        va += (s.accel - f).component_mul(&(s.accel - f));
    }
    let dof = n - 1.0;
    let first_t = samples[0].t;
    let last_t = samples[samples.len() - 1].t;
    Ok(StaticLevel {
        roll,
        pitch,
        gyro_bias,
        gyro_bias_bound,
        accel_norm,
        gyro_std: (vg / dof).map(f64::sqrt),
        accel_std: (va / dof).map(f64::sqrt),
        duration: last_t - first_t,
        samples: samples.len(),
    })
}

/// Result of levelling in motion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionLevel {
    /// Roll (rad), crate convention: the mean over the window.
    pub roll: f64,
    /// Pitch (rad), crate convention: the mean over the window.
    pub pitch: f64,
    /// Start of the window (s; a GNSS epoch).
    pub t_start: f64,
    /// End of the window (s; a GNSS epoch).
    pub t_end: f64,
    /// Mean horizontal acceleration magnitude over the window from GNSS
    /// (m/s^2): the acceleration left in the mean specific force.
    pub residual_accel: f64,
    /// Tilt error bound from the residual acceleration, `atan(a_h / g)` (rad).
    pub tilt_bound: f64,
    /// Mean horizontal speed over the window (m/s).
    pub mean_speed: f64,
    /// IMU samples averaged.
    pub samples: usize,
}

/// ENU velocity of every fix: the receiver's when present, else central
/// position differences. `None` where it cannot be formed (the first and
/// last fix without a receiver velocity).
fn fix_velocities(gnss: &[GnssFix]) -> Vec<Option<Vector3<f64>>> {
    let pos = |f: &GnssFix| (f.lat, f.lon, f.h);
    (0..gnss.len())
        .map(|k| {
            if let Some(v) = gnss[k].vel {
                return Some(v);
            }
            // Central differences only: a one-sided difference is the
            // velocity half an interval away, biased by a dt / 2.
            let (a, b) = (k.checked_sub(1)?, k + 1);
            let fb = gnss.get(b)?;
            let dt = fb.t - gnss[a].t;
            (dt > 0.0).then(|| enu_difference(pos(fb), pos(&gnss[a])) / dt)
        })
        .collect()
}

/// Level a platform that may be moving (see the module documentation): over
/// every window of `window_s` seconds between GNSS epochs (with IMU samples
/// and no GNSS gap longer than half the window), the mean horizontal GNSS
/// acceleration is formed; the window where it is smallest gives roll and
/// pitch from the mean specific force. The whole overlap of `imu` and `gnss`
/// is searched: slice them to restrict the search. `None` when no window
/// qualifies (too little data, `window_s` not positive, non-finite data).
pub fn level_in_motion(imu: &[ImuSample], gnss: &[GnssFix], window_s: f64) -> Option<MotionLevel> {
    if !(window_s.is_finite() && window_s > 0.0) || gnss.len() < 2 || imu.len() < 2 {
        return None;
    }
    let vel = fix_velocities(gnss);
    // Horizontal acceleration and speed of each interval [k, k+1].
    let seg: Vec<Option<(f64, f64, f64)>> = (0..gnss.len() - 1)
        .map(|k| {
            let dt = gnss[k + 1].t - gnss[k].t;
            let (v0, v1) = (vel[k]?, vel[k + 1]?);
            if !(dt > 0.0 && dt <= 0.5 * window_s) {
                return None;
            }
            let a = (v1 - v0) / dt;
            let ah = a[0].hypot(a[1]);
            let sp = 0.5 * (v0[0].hypot(v0[1]) + v1[0].hypot(v1[1]));
            (ah.is_finite() && sp.is_finite()).then_some((dt, ah, sp))
        })
        .collect();
    let g = gravity(gnss[0].lat, gnss[0].h);
    let mut best: Option<(f64, usize, usize, f64, usize, usize)> = None;
    for k in 0..gnss.len() - 1 {
        let (mut tsum, mut asum, mut ssum) = (0.0, 0.0, 0.0);
        let mut end = None;
        for j in k..gnss.len() - 1 {
            let Some((dt, ah, sp)) = seg[j] else { break };
            tsum += dt;
            asum += ah * dt;
            ssum += sp * dt;
            if tsum >= window_s {
                end = Some(j + 1);
                break;
            }
        }
        let Some(j) = end else { continue };
        let (t0, t1) = (gnss[k].t, gnss[j].t);
        let i0 = imu.partition_point(|s| s.t <= t0);
        let i1 = imu.partition_point(|s| s.t <= t1);
        if i1 < i0 + 2 {
            continue;
        }
        let a_mean = asum / tsum;
        if best.as_ref().is_none_or(|b| a_mean < b.0) {
            best = Some((a_mean, k, j, ssum / tsum, i0, i1));
        }
    }
    let (a_mean, k, j, speed, i0, i1) = best?;
    let (t0, t1) = (gnss[k].t, gnss[j].t);
    let mut f = Vector3::zeros();
    for s in &imu[i0..i1] {
        f += s.accel;
    }
    f /= (i1 - i0) as f64;
    if !f.iter().all(|x| x.is_finite()) || f.norm() < 0.1 * g {
        return None;
    }
    Some(MotionLevel {
        roll: (-f[0]).atan2(f[2]),
        pitch: f[1].atan2((f[0] * f[0] + f[2] * f[2]).sqrt()),
        t_start: t0,
        t_end: t1,
        residual_accel: a_mean,
        tilt_bound: (a_mean / g).atan(),
        mean_speed: speed,
        samples: i1 - i0,
    })
}
