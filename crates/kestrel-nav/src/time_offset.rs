//! IMU-to-GNSS time offset from the data: cross-correlation of the gyro's
//! vertical rate with the rate of the GNSS course.
//!
//! # Symbols
//! - `w_k`: gyro rate of IMU sample `k` (rad/s, body, the mean over
//!   `(t_{k-1}, t_k]`); `u_k`: the up direction in the body, the unit vector
//!   of the specific force averaged over [`TimeOffsetConfig::gravity_window_s`]
//!   centred on `t_k` (so any IMU mounting works, and a walker's or a car's
//!   accelerations average out).
//! - `r_k = -w_k . u_k`: the heading rate, clockwise from north positive (the
//!   rotation rate about the local up is counter-clockwise positive); `H(t)`:
//!   its integral (the gyro heading up to a constant, exact at the samples
//!   and linear between them); `G(t)`: the integral of `H` (exactly
//!   piecewise quadratic).
//! - `psi_j`: the course of the GNSS chord `j` between two epochs at least
//!   [`TimeOffsetConfig::chord_s`] apart (one chord ends at the epoch of a
//!   course rate, the next starts there),
//!   `atan2(dE, dN)` of the ENU position difference (or of the mean receiver
//!   velocity), used where the chord's horizontal speed exceeds
//!   [`TimeOffsetConfig::min_speed`]; `m_j`: the chord's mid time.
//! - `tau`: a trial lag; `lag`: the estimate, positive when the IMU time
//!   stamps are late (an event at GNSS time `T` is stamped `T + lag` in the
//!   IMU record; correct by subtracting `lag` from the IMU times).
//!
//! # Method
//! The course of a chord is, to first order in the heading change across
//! it, the mean heading over the chord's interval, so the GNSS course rate
//! at the epoch between two chords is
//! `c_j = wrap(psi_{j+1} - psi_j) / (m_{j+1} - m_j)`. The matched IMU series
//! at a trial lag takes the same means of the gyro heading over the same
//! intervals shifted by `tau`:
//!
//! ```text
//! Hbar_j(tau) = (G(e_j + tau) - G(s_j + tau)) / (e_j - s_j)   chord j = [s_j, e_j]
//! i_j(tau)    = (Hbar_{j+1}(tau) - Hbar_j(tau)) / (m_{j+1} - m_j)
//! ```
//!
//! (exact interpolation of the IMU series at any `tau`: no resampling grid).
//! The Pearson correlation `rho(tau)` of `c` and `i(tau)` over the usable
//! epochs is evaluated on a grid of step [`TimeOffsetConfig::step_s`] over
//! `[-max_lag_s, max_lag_s]`; the peak is refined by the parabola through it
//! and its two neighbours. The gyro bias only adds a constant to `i`, which
//! the correlation ignores. This is the classical
//! time-delay estimate by cross-correlation (Knapp & Carter, IEEE TASSP
//! 24(4), 1976) on the heading rate, the signal that both sensors see
//! independently of the mounting.
//!
//! Limits: the estimate is the delay of the heading rate behind the course
//! rate, which equals the time-stamp lag only where the course follows the
//! heading (a rigid vehicle; drive_0708: 0.258 s, correlation 0.996, stable
//! to +-0.01 s over `chord_s` 0.5-1 s and across the drive's halves). For a
//! handheld unit the two differ by gait sway and by the hand turning ahead
//! of the path, and the figure depends on the bandwidth (`chord_s`):
//! walk_0827 gives 0.33 s to 0.65 s for `chord_s` 0.25 s to 1.5 s.

use nalgebra::Vector3;

use crate::earth::enu_difference;
use crate::error::NavError;
use crate::imu::ImuSample;
use crate::integrator::GnssFix;

/// Gyro rates beyond this (rad/s, 4000 deg/s) are spikes, left out of the
/// heading integral.
const SPIKE_RATE: f64 = 69.8;

/// Parameters of [`estimate_imu_lag`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimeOffsetConfig {
    /// Largest lag searched, either sign (s). Default 1 s: loggers that
    /// time-tag over a serial or USB link are off by tenths of a second.
    pub max_lag_s: f64,
    /// Horizontal speed below which a GNSS chord has no usable course (m/s).
    /// Default 1 m/s, low enough for walking; with centimetre RTK positions
    /// at 4 Hz the course noise is then about 2 deg.
    pub min_speed: f64,
    /// Grid step of the lag search (s). Default 5 ms; the parabola refines
    /// the peak below it.
    pub step_s: f64,
    /// Length of the centred mean of the specific force that gives the up
    /// direction (s). Default 2 s: several steps of a gait, several seconds
    /// of car manoeuvres are averaged out (a 0.3 g lateral acceleration
    /// sustained over the whole window tilts the axis by 17 deg, which
    /// scales the rate by cos 17 deg = 0.96 and does not shift it in time).
    pub gravity_window_s: f64,
    /// Shortest time between the two fixes of a course chord (s). Default
    /// 0.5 s (two epochs at 4 Hz): over a single 0.25 s epoch a roof
    /// antenna's sideways sway (body roll) and the position noise add course
    /// changes the gyro heading does not have, which lowered the drive_0708
    /// lag by 0.03 s and its correlation from 0.996 to 0.96; 0.5 s still
    /// resolves a walker's tight turns.
    pub chord_s: f64,
    /// Longest extra time a chord may span beyond `chord_s` (GNSS gaps, s).
    /// Default 1 s.
    pub max_gap_s: f64,
    /// Course from the receiver's velocities instead of position
    /// differences. Default false: receiver velocities are often filtered
    /// and late (drive_0708: 0.13 s behind its positions), which would bias
    /// the lag.
    pub use_receiver_velocity: bool,
    /// Fewest usable GNSS epochs (course rates). Default 40 (10 s at 4 Hz).
    pub min_epochs: usize,
    /// Smallest peak correlation accepted. Default 0.5.
    pub min_correlation: f64,
}

impl Default for TimeOffsetConfig {
    fn default() -> Self {
        Self {
            max_lag_s: 1.0,
            min_speed: 1.0,
            step_s: 0.005,
            gravity_window_s: 2.0,
            chord_s: 0.5,
            max_gap_s: 1.0,
            use_receiver_velocity: false,
            min_epochs: 40,
            min_correlation: 0.5,
        }
    }
}

impl TimeOffsetConfig {
    /// Check the parameters.
    pub fn validate(&self) -> Result<(), NavError> {
        let positive = crate::error::positive;
        positive("time offset max_lag_s", self.max_lag_s)?;
        positive("time offset step_s", self.step_s)?;
        positive("time offset gravity_window_s", self.gravity_window_s)?;
        positive("time offset chord_s", self.chord_s)?;
        positive("time offset max_gap_s", self.max_gap_s)?;
        if !(self.min_speed.is_finite() && self.min_speed >= 0.0) {
            return Err(NavError::Config {
                name: "time offset min_speed",
                message: format!("{}: expected a finite value >= 0", self.min_speed),
            });
        }
        if self.step_s > self.max_lag_s {
            return Err(NavError::Config {
                name: "time offset step_s",
                message: format!(
                    "{} s is larger than max_lag_s = {} s",
                    self.step_s, self.max_lag_s
                ),
            });
        }
        if !(self.min_correlation.is_finite() && self.min_correlation <= 1.0) {
            return Err(NavError::Config {
                name: "time offset min_correlation",
                message: format!("{}: expected a finite value <= 1", self.min_correlation),
            });
        }
        if self.max_lag_s / self.step_s > 1e5 {
            return Err(NavError::Config {
                name: "time offset step_s",
                message: format!(
                    "{} s gives more than 2e5 trial lags over +-{} s",
                    self.step_s, self.max_lag_s
                ),
            });
        }
        if self.min_epochs < 3 {
            return Err(NavError::Config {
                name: "time offset min_epochs",
                message: format!("{}: expected >= 3", self.min_epochs),
            });
        }
        Ok(())
    }
}

/// The estimated time offset.
#[derive(Debug, Clone, PartialEq)]
pub struct TimeOffset {
    /// Lag of the IMU time stamps behind GNSS time (s): subtract it from the
    /// IMU times to correct them.
    pub lag_s: f64,
    /// Peak Pearson correlation of the gyro heading rate and the GNSS course
    /// rate.
    pub correlation: f64,
    /// GNSS course rates used.
    pub epochs_used: usize,
    /// Gain of the gyro heading rate over the GNSS course rate at the peak
    /// lag: 1 for a consistent gyro scale, about 57.3 for a deg/s gyro read
    /// as rad/s (a plausibility check of the set-up). It is the inverse
    /// slope of the regression of the course rate on the gyro rate,
    /// `var(i) / cov(c, i)`, unbiased when the noise is in the course (GNSS
    /// position noise), which it is: the plain gain `cov / var(c)` shrinks
    /// with the correlation (0.07 instead of 1 for 2 m fixes every 3 s).
    pub rate_ratio: f64,
    /// The correlation at every lag of the search grid, `(lag_s,
    /// correlation)` in increasing lag, over the same course rates as the
    /// peak (`-inf` where it is undefined).
    pub curve: Vec<(f64, f64)>,
}

impl TimeOffset {
    /// The highest correlation of [`TimeOffset::curve`] at lags within
    /// `+-max_abs_lag_s` (0 where none is defined): what a consistent time
    /// base gives, from the same epochs as the peak, to compare a distant
    /// peak with.
    pub fn correlation_within(&self, max_abs_lag_s: f64) -> f64 {
        self.curve
            .iter()
            .filter(|(lag, r)| lag.abs() <= max_abs_lag_s && r.is_finite())
            .map(|(_, r)| *r)
            .fold(0.0, f64::max)
    }
}

/// The gyro heading `H` and its integral `G` at the IMU sample times.
struct HeadingIntegral<'a> {
    t: &'a [f64],
    h: Vec<f64>,
    g: Vec<f64>,
}

impl HeadingIntegral<'_> {
    /// `G(t)` (exact for piecewise-linear `H`), `t` inside the samples' span.
    fn g_at(&self, t: f64) -> f64 {
        let k = self
            .t
            .partition_point(|&x| x <= t)
            .clamp(1, self.t.len() - 1);
        let (t0, t1) = (self.t[k - 1], self.t[k]);
        let s = t - t0;
        let dt = t1 - t0;
        self.g[k - 1] + self.h[k - 1] * s + (self.h[k] - self.h[k - 1]) * s * s / (2.0 * dt)
    }
}

/// Two consecutive course chords `(start, end)` and the GNSS course rate
/// between them (rad/s).
type CoursePair = ((f64, f64), (f64, f64), f64);

fn wrap(a: f64) -> f64 {
    let w = a.rem_euclid(std::f64::consts::TAU);
    if w > std::f64::consts::PI {
        w - std::f64::consts::TAU
    } else {
        w
    }
}

fn pearson(x: &[f64], y: &[f64]) -> f64 {
    let n = x.len() as f64;
    let mx = x.iter().sum::<f64>() / n;
    let my = y.iter().sum::<f64>() / n;
    let (mut sxy, mut sxx, mut syy) = (0.0, 0.0, 0.0);
    for (a, b) in x.iter().zip(y) {
        let (da, db) = (a - mx, b - my);
        sxy += da * db;
        sxx += da * da;
        syy += db * db;
    }
    sxy / (sxx * syy).sqrt()
}

/// Estimate how late the IMU time stamps are against GNSS time (see the
/// module documentation). `gnss` should hold only good fixes (e.g. RTK fixed):
/// float-solution jumps add course noise.
pub fn estimate_imu_lag(
    imu: &[ImuSample],
    gnss: &[GnssFix],
    cfg: &TimeOffsetConfig,
) -> Result<TimeOffset, NavError> {
    cfg.validate()?;
    if imu.len() < 2 {
        return Err(NavError::Data(format!(
            "time offset: need at least 2 IMU samples, got {}",
            imu.len()
        )));
    }
    for (i, s) in imu.iter().enumerate() {
        let finite = s.t.is_finite()
            && s.gyro.iter().all(|x| x.is_finite())
            && s.accel.iter().all(|x| x.is_finite());
        if !finite || (i > 0 && !(s.t > imu[i - 1].t)) {
            return Err(NavError::Data(format!(
                "time offset: IMU sample {i} (t = {}) is non-finite or not after its predecessor",
                s.t
            )));
        }
    }
    for (j, w) in gnss.windows(2).enumerate() {
        if !(w[1].t > w[0].t) {
            return Err(NavError::Data(format!(
                "time offset: GNSS time does not increase at epoch {} (t = {} after {})",
                j + 1,
                w[1].t,
                w[0].t
            )));
        }
    }
    // Up direction: centred mean of the specific force over the window.
    let times: Vec<f64> = imu.iter().map(|s| s.t).collect();
    let mut prefix = Vec::with_capacity(imu.len() + 1);
    prefix.push(Vector3::zeros());
    for s in imu {
        let last: Vector3<f64> = prefix[prefix.len() - 1];
        prefix.push(last + s.accel);
    }
    let half = 0.5 * cfg.gravity_window_s;
    let (mut lo, mut hi) = (0usize, 0usize);
    let mut h = Vec::with_capacity(imu.len());
    let mut g = Vec::with_capacity(imu.len());
    h.push(0.0);
    g.push(0.0);
    for k in 0..imu.len() {
        let t = times[k];
        while times[lo] < t - half {
            lo += 1;
        }
        while hi < imu.len() && times[hi] <= t + half {
            hi += 1;
        }
        let f = prefix[hi] - prefix[lo];
        let n = f.norm();
        if k == 0 {
            continue;
        }
        let rate = if n > 0.0 {
            -imu[k].gyro.dot(&(f / n))
        } else {
            0.0
        };
        // A spike beyond any gyro's range (the navigator's default physical
        // limit) would put a step into the heading integral: left out.
        let rate = if rate.abs() <= SPIKE_RATE { rate } else { 0.0 };
        let dt = times[k] - times[k - 1];
        let hk = h[k - 1] + rate * dt;
        g.push(g[k - 1] + 0.5 * (h[k - 1] + hk) * dt);
        h.push(hk);
    }
    let hi_int = HeadingIntegral { t: &times, h, g };

    // GNSS chords: (t_start, t_end, course) between epochs a < c, where
    // usable (short enough, fast enough).
    let pos = |f: &GnssFix| (f.lat, f.lon, f.h);
    let chord = |a: usize, c: usize| -> Option<(f64, f64, f64)> {
        let (fa, fc) = (&gnss[a], &gnss[c]);
        let dt = fc.t - fa.t;
        if !(dt > 0.0 && dt <= cfg.chord_s + cfg.max_gap_s) {
            return None;
        }
        let v = match (cfg.use_receiver_velocity, fa.vel, fc.vel) {
            (true, Some(va), Some(vc)) => 0.5 * (va + vc),
            _ => enu_difference(pos(fc), pos(fa)) / dt,
        };
        let speed = v[0].hypot(v[1]);
        (speed.is_finite() && speed > cfg.min_speed).then(|| (fa.t, fc.t, v[0].atan2(v[1])))
    };
    let tol = 1e-6 * cfg.chord_s;
    let (t_first, t_last) = (times[0], times[times.len() - 1]);
    // A course rate at epoch b from the chord ending there (from the latest
    // epoch at least chord_s earlier) and the chord starting there (to the
    // earliest epoch at least chord_s later), both inside the IMU span at
    // every trial lag.
    let mut pairs: Vec<CoursePair> = Vec::new();
    for b in 1..gnss.len().saturating_sub(1) {
        let tb = gnss[b].t;
        let Some(a) = gnss[..b]
            .partition_point(|f| f.t <= tb - cfg.chord_s + tol)
            .checked_sub(1)
        else {
            continue;
        };
        let c = b + 1 + gnss[b + 1..].partition_point(|f| f.t < tb + cfg.chord_s - tol);
        if c >= gnss.len() {
            continue;
        }
        let (Some(c1), Some(c2)) = (chord(a, b), chord(b, c)) else {
            continue;
        };
        if !(c1.0 - cfg.max_lag_s >= t_first && c2.1 + cfg.max_lag_s <= t_last) {
            continue;
        }
        let dm = 0.5 * (c2.0 + c2.1) - 0.5 * (c1.0 + c1.1);
        let rate = wrap(c2.2 - c1.2) / dm;
        if rate.is_finite() {
            pairs.push(((c1.0, c1.1), (c2.0, c2.1), rate));
        }
    }
    if pairs.len() < cfg.min_epochs {
        return Err(NavError::Data(format!(
            "time offset: {} usable GNSS course rates (speed > {} m/s, inside the IMU span), need {}",
            pairs.len(),
            cfg.min_speed,
            cfg.min_epochs
        )));
    }
    let gnss_rate: Vec<f64> = pairs.iter().map(|p| p.2).collect();
    let hbar =
        |(a, b): (f64, f64), tau: f64| (hi_int.g_at(b + tau) - hi_int.g_at(a + tau)) / (b - a);
    let steps = (cfg.max_lag_s / cfg.step_s).floor() as i64;
    let mut rho = Vec::with_capacity((2 * steps + 1) as usize);
    let mut imu_rate = vec![0.0; pairs.len()];
    for j in -steps..=steps {
        let tau = j as f64 * cfg.step_s;
        for (x, p) in imu_rate.iter_mut().zip(&pairs) {
            let dm = 0.5 * (p.1.0 + p.1.1) - 0.5 * (p.0.0 + p.0.1);
            *x = (hbar(p.1, tau) - hbar(p.0, tau)) / dm;
        }
        let r = pearson(&gnss_rate, &imu_rate);
        rho.push(if r.is_finite() { r } else { f64::NEG_INFINITY });
    }
    let (jmax, &rmax) = rho
        .iter()
        .enumerate()
        .max_by(|a, b| a.1.total_cmp(b.1))
        .ok_or_else(|| NavError::Data("time offset: empty lag grid".into()))?;
    if !rmax.is_finite() {
        return Err(NavError::Data(
            "time offset: no turning in the usable GNSS epochs (constant course rate)".into(),
        ));
    }
    if jmax == 0 || jmax + 1 == rho.len() {
        return Err(NavError::Data(format!(
            "time offset: correlation peak ({rmax:.3}) at the edge of the search range +-{} s; increase max_lag_s",
            cfg.max_lag_s
        )));
    }
    let (rm, rp) = (rho[jmax - 1], rho[jmax + 1]);
    let den = rm - 2.0 * rmax + rp;
    let delta = if den < 0.0 {
        (0.5 * (rm - rp) / den).clamp(-0.5, 0.5)
    } else {
        0.0
    };
    let lag = ((jmax as i64 - steps) as f64 + delta) * cfg.step_s;
    let peak = rmax - 0.25 * (rm - rp) * delta;
    if !(peak >= cfg.min_correlation) {
        return Err(NavError::Data(format!(
            "time offset: peak correlation {peak:.3} at lag {lag:.3} s is below min_correlation = {} (too little turning or motion)",
            cfg.min_correlation
        )));
    }
    // The gyro's heading rate against the course rate at the peak lag: the
    // least-squares gain (1 for a consistent gyro scale).
    let tau = (jmax as i64 - steps) as f64 * cfg.step_s;
    for (x, p) in imu_rate.iter_mut().zip(&pairs) {
        let dm = 0.5 * (p.1.0 + p.1.1) - 0.5 * (p.0.0 + p.0.1);
        *x = (hbar(p.1, tau) - hbar(p.0, tau)) / dm;
    }
    let n = gnss_rate.len() as f64;
    let (mg, mi) = (
        gnss_rate.iter().sum::<f64>() / n,
        imu_rate.iter().sum::<f64>() / n,
    );
    let (mut sgi, mut sii) = (0.0, 0.0);
    for (g, i) in gnss_rate.iter().zip(&imu_rate) {
        sgi += (g - mg) * (i - mi);
        sii += (i - mi) * (i - mi);
    }
    Ok(TimeOffset {
        lag_s: lag,
        correlation: peak,
        epochs_used: pairs.len(),
        rate_ratio: sii / sgi,
        curve: rho
            .iter()
            .enumerate()
            .map(|(j, r)| ((j as i64 - steps) as f64 * cfg.step_s, *r))
            .collect(),
    })
}
