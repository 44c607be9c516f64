//! Start-up: the navigator buffers IMU samples and GNSS fixes until it can
//! decide how to initialise, then hands a start state to the filter loop and
//! replays the buffer.
//!
//! - [`Initialization::Given`]: a known state at the first IMU sample.
//! - [`Initialization::StaticAlignment`]: a fixed static window at the start:
//!   levelling from the mean specific force (at rest
//!   `f^b = g [-cos p sin r, sin p, cos p cos r]`, Groves 2013 eq. 5.101 in
//!   this crate's right-forward-up body frame), gyro bias from the mean rate
//!   minus the earth rate ([`crate::alignment::static_level`]: only its
//!   vertical part while the heading is unknown), position from GNSS at the
//!   end of the window or, failing that, the latest fix inside it.
//! - [`Initialization::Auto`]: alignment from any start (see
//!   [`crate::alignment`]).
//!
//! The prefilters are designed at the configured IMU rate or, without one,
//! at the mean rate of the buffered samples (a median step misleads on
//! loggers whose steps alternate).

use nalgebra::Vector3;

use super::AlignmentMethod;
use super::core::Start;
use crate::alignment::{
    StandstillDetector, StaticSpan, confirm_span_with_gnss, level_in_motion, static_level,
};
use crate::attitude::quat_from_euler;
use crate::earth::enu_difference;
use crate::error::NavError;
use crate::gnss::antenna_position;
use crate::imu::ImuSample;
use crate::integrator::{GnssFix, Initialization, IntegratorConfig};
use crate::mechanization::NavState;

/// How long a navigator with a given start state buffers to measure the IMU
/// rate when the configuration gives none (s).
const RATE_BUFFER_S: f64 = 1.0;

/// A fix within this time of an epoch may give its position (s).
const FIX_WINDOW_S: f64 = 1.0;

/// The outcome of a start-up decision (one per push during start-up, moved
/// once: its size does not matter).
#[allow(clippy::large_enum_variant)]
pub(crate) enum Decision {
    /// Not yet: more data is needed.
    Wait,
    /// Start the filter.
    Start {
        /// The start state.
        start: Start,
        /// Index of the buffered raw sample the start state refers to.
        raw_index: usize,
        /// How.
        method: AlignmentMethod,
        /// The static span used, if any.
        static_span: Option<(f64, f64)>,
        /// IMU rate the prefilters are designed at (Hz).
        fs: f64,
        /// Plausibility findings of the start-up data (one line each).
        checks: Vec<String>,
    },
}

/// Plausibility of IMU data at rest: the specific force should be gravity
/// and the rate small. A ratio near 1/g0 names an accelerometer in g read as
/// m/s^2; a rate of several deg/s at rest a gyro in deg/s read as rad/s.
pub(crate) fn rest_checks(lvl: &crate::alignment::StaticLevel, lat: f64, h: f64) -> Vec<String> {
    let mut out = Vec::new();
    let g = crate::earth::gravity(lat, h);
    let ratio = lvl.accel_norm / g;
    if !(0.9..=1.1).contains(&ratio) {
        let hint = if (ratio * crate::imu::units::G0 - 1.0).abs() < 0.1 {
            " (it looks like g read as m/s^2: check imu.accel_unit)"
        } else {
            " (check imu.accel_unit, or the platform was not at rest)"
        };
        out.push(format!(
            "plausibility: mean specific force at rest is {:.3} m/s^2, {ratio:.3} of local gravity{hint}",
            lvl.accel_norm
        ));
    }
    let w = lvl.gyro_bias.norm();
    if w > MAX_REST_RATE {
        out.push(format!(
            "plausibility: mean angular rate at rest is {w:.3} rad/s ({:.1} deg/s): a deg/s gyro read as rad/s (check imu.gyro_unit), or the platform was turning",
            w.to_degrees()
        ));
    }
    out
}

/// The accelerometer bias a static start measures: along the body's up
/// direction, the specific force's norm less normal gravity at the fix
/// (`StaticLevel::vertical_accel_bias`), with its sigma; none when that is
/// more than 3 of the set-up's accelerometer-bias sigmas (the platform was
/// not at rest, a unit or scale is wrong, or the set-up's sigma is too
/// small), which is pushed onto `checks`, and the filter finds the bias as
/// from a moving start.
fn rest_accel_bias(
    lvl: &crate::alignment::StaticLevel,
    fix: &GnssFix,
    cfg: &IntegratorConfig,
    checks: &mut Vec<String>,
) -> (Vector3<f64>, Option<(Vector3<f64>, f64)>) {
    let b = lvl.vertical_accel_bias(fix.lat, fix.h);
    if !(b.abs() <= 3.0 * cfg.sigma.accel_bias) {
        checks.push(format!(
            "start: the specific force at rest is {b:.3} m/s^2 off normal gravity, more than 3 of startup.sigma.accel_bias_mg ({:.3} m/s^2): not used as the accelerometers' bias along up (not at rest, a unit or scale error, or a sigma too small)",
            cfg.sigma.accel_bias
        ));
        return (Vector3::zeros(), None);
    }
    let u = lvl.up_body();
    (u * b, Some((u, lvl.vertical_accel_bias_sigma())))
}

/// The position sigma per ENU axis of a start taken from `fix`: the
/// set-up's, or the fix's own where that is larger.
fn start_pos_sigma(fix: &GnssFix, cfg: &IntegratorConfig) -> Vector3<f64> {
    fix.sigma.map(|x| x.max(cfg.sigma.pos))
}

/// Largest plausible gyro bias at rest (rad/s): 5 deg/s, more than any MEMS
/// turn-on bias.
const MAX_REST_RATE: f64 = 0.087;

/// The start-up buffers.
pub(crate) struct Initialiser {
    imu: Vec<ImuSample>,
    gnss: Vec<GnssFix>,
    eof: bool,
    auto: Option<AutoState>,
}

/// The standstill search of [`Initialization::Auto`].
struct AutoState {
    det: Option<StandstillDetector>,
    /// Samples pushed into the detector.
    fed: usize,
    /// The static run being built, `[start, end)` sample indices.
    open: Option<(usize, usize)>,
    /// Static runs that ended, oldest first, not yet tried.
    closed: Vec<(usize, usize)>,
}

/// An automatic start that is still waiting this long after the search
/// window gives up with an error (s): the start-up buffer stays bounded.
const GIVE_UP_AFTER_SEARCH_S: f64 = 60.0;

/// GNSS speed above which an epoch contradicts a detected standstill (m/s).
const STILL_GNSS_SPEED: f64 = 0.2;

/// The GNSS horizontal speed above which an epoch contradicts a standstill:
/// [`STILL_GNSS_SPEED`] or three times the speed noise of central position
/// differences of these fixes, whichever is larger (m/s).
fn still_speed(gnss: &[GnssFix]) -> f64 {
    if gnss.len() < 3 {
        return STILL_GNSS_SPEED;
    }
    let mut dts: Vec<f64> = gnss.windows(2).map(|w| w[1].t - w[0].t).collect();
    dts.sort_by(f64::total_cmp);
    let mut sig: Vec<f64> = gnss.iter().map(|g| g.sigma[0].hypot(g.sigma[1])).collect();
    sig.sort_by(f64::total_cmp);
    let (dt, s) = (dts[dts.len() / 2], sig[sig.len() / 2]);
    let from_pos = if dt > 0.0 {
        3.0 * std::f64::consts::SQRT_2 * s / (2.0 * dt)
    } else {
        0.0
    };
    let from_vel = gnss
        .iter()
        .filter(|g| g.vel.is_some())
        .map(|g| 3.0 * g.sigma_vel[0].hypot(g.sigma_vel[1]))
        .fold(0.0, f64::max);
    let v = if gnss.iter().all(|g| g.vel.is_some()) {
        from_vel
    } else {
        from_pos
    };
    STILL_GNSS_SPEED.max(v)
}

/// Samples the detector's rate is taken from when the set-up gives none.
const RATE_SAMPLES: usize = 20;

/// Level sigma of an in-motion start without a GNSS acceleration bound (rad).
const IN_MOTION_LEVEL_SIGMA: f64 = 0.05;

/// Linear interpolation of the GNSS antenna position at `t` (fixes within
/// [`FIX_WINDOW_S`]).
pub(crate) fn gnss_at(gnss: &[GnssFix], t: f64) -> Option<GnssFix> {
    let i = gnss.partition_point(|g| g.t < t);
    let near = |g: &GnssFix| (g.t - t).abs() <= FIX_WINDOW_S;
    match (i.checked_sub(1).map(|j| gnss[j]), gnss.get(i).copied()) {
        (Some(a), Some(b)) if near(&a) && near(&b) && b.t > a.t => {
            let w = (t - a.t) / (b.t - a.t);
            Some(GnssFix {
                t,
                lat: a.lat + w * (b.lat - a.lat),
                lon: a.lon + w * (b.lon - a.lon),
                h: a.h + w * (b.h - a.h),
                ..a
            })
        }
        (Some(a), _) if near(&a) => Some(a),
        (_, Some(b)) if near(&b) => Some(b),
        _ => None,
    }
}

/// Mean sample rate of `imu` (Hz), if it spans time: `(n - 1) / (t_last - t_first)`.
pub fn mean_rate(imu: &[ImuSample]) -> Option<f64> {
    let (a, b) = (imu.first()?, imu.last()?);
    let span = b.t - a.t;
    (imu.len() >= 2 && span > 0.0).then(|| (imu.len() - 1) as f64 / span)
}

/// The nominal state at time `t` whose antenna is at `fix`: the fix moved to
/// the IMU with the lever arm and the attitude `q`.
fn state_at_fix(
    t: f64,
    fix: &GnssFix,
    q: nalgebra::UnitQuaternion<f64>,
    vel: Vector3<f64>,
    lever: &Vector3<f64>,
) -> NavState {
    let mut nav = NavState {
        t,
        lat: fix.lat,
        lon: fix.lon,
        h: fix.h,
        vel,
        q_nb: q,
    };
    let ant = antenna_position(&nav, lever);
    nav.lat -= ant.0 - nav.lat;
    nav.lon -= ant.1 - nav.lon;
    nav.h -= ant.2 - nav.h;
    nav
}

/// The position fix for a start at the end `t_end` of a static span that
/// began at `t_start`: GNSS interpolated at `t_end`, else the latest fix
/// inside the span (the platform is static there).
fn fix_at_static_end(gnss: &[GnssFix], t_start: f64, t_end: f64) -> Option<GnssFix> {
    gnss_at(gnss, t_end).or_else(|| {
        gnss.iter()
            .rev()
            .find(|g| g.t <= t_end && g.t >= t_start)
            .copied()
    })
}

impl Initialiser {
    pub(crate) fn new(cfg: &IntegratorConfig) -> Result<Self, NavError> {
        if let Initialization::StaticAlignment { duration, .. } = cfg.init
            && !(duration > 0.0)
        {
            return Err(NavError::Config {
                name: "alignment duration",
                message: format!("{duration} s: expected > 0"),
            });
        }
        if let Some(r) = cfg.imu_rate_hz
            && !(r > 0.0 && r.is_finite())
        {
            return Err(NavError::Config {
                name: "imu rate",
                message: format!("{r} Hz: expected > 0"),
            });
        }
        let auto = matches!(cfg.init, Initialization::Auto).then(|| AutoState {
            det: None,
            fed: 0,
            open: None,
            closed: Vec::new(),
        });
        cfg.imu_faults.validate()?;
        cfg.nhc.validate()?;
        cfg.zupt.validate()?;
        cfg.zaru.validate()?;
        cfg.odometer.validate()?;
        if auto.is_some() {
            cfg.alignment.standstill.validate()?;
            for (name, v) in [
                ("alignment search_s", cfg.alignment.search_s),
                ("alignment min_static_s", cfg.alignment.min_static_s),
            ] {
                if !(v > 0.0 && v.is_finite()) {
                    return Err(NavError::Config {
                        name,
                        message: format!("{v} s: expected > 0"),
                    });
                }
            }
            if cfg.alignment.min_static_s > cfg.alignment.search_s {
                return Err(NavError::Config {
                    name: "alignment min_static_s",
                    message: format!(
                        "{} s is longer than search_s = {} s",
                        cfg.alignment.min_static_s, cfg.alignment.search_s
                    ),
                });
            }
        }
        Ok(Self {
            imu: Vec::new(),
            gnss: Vec::new(),
            eof: false,
            auto,
        })
    }

    pub(crate) fn push_imu(
        &mut self,
        s: ImuSample,
        cfg: &IntegratorConfig,
    ) -> Result<(), NavError> {
        self.imu.push(s);
        if let Some(a) = &mut self.auto {
            a.feed(&self.imu, cfg)?;
        }
        Ok(())
    }

    pub(crate) fn push_gnss(&mut self, f: GnssFix) {
        self.gnss.push(f);
    }

    /// No more data will come: decide with what is buffered.
    pub(crate) fn end_of_data(&mut self) {
        self.eof = true;
    }

    pub(crate) fn into_buffers(self) -> (Vec<ImuSample>, Vec<GnssFix>) {
        (self.imu, self.gnss)
    }

    fn rate(&self, cfg: &IntegratorConfig, upto: usize) -> Option<f64> {
        cfg.imu_rate_hz
            .or_else(|| mean_rate(&self.imu[..upto.min(self.imu.len())]))
    }

    /// Decide whether the buffered data allow a start.
    pub(crate) fn decide(&self, cfg: &IntegratorConfig) -> Result<Decision, NavError> {
        let Some(first) = self.imu.first() else {
            return Ok(Decision::Wait);
        };
        let last_t = self.imu.last().map_or(first.t, |s| s.t);
        match cfg.init {
            Initialization::Given(nav) => {
                if cfg.imu_rate_hz.is_none() && !self.eof && last_t - first.t < RATE_BUFFER_S {
                    return Ok(Decision::Wait);
                }
                let Some(fs) = self.rate(cfg, self.imu.len()) else {
                    return Ok(Decision::Wait);
                };
                Ok(Decision::Start {
                    start: Start {
                        nav: NavState { t: first.t, ..nav },
                        gyro_bias: Vector3::zeros(),
                        accel_bias: Vector3::zeros(),
                        accel_up: None,
                        pos_sigma: Vector3::repeat(cfg.sigma.pos),
                        heading_known: true,
                        level_sigma: cfg.sigma.level,
                        vel_sigma: cfg.sigma.vel,
                    },
                    raw_index: 0,
                    method: AlignmentMethod::Given,
                    static_span: None,
                    fs,
                    checks: Vec::new(),
                })
            }
            Initialization::StaticAlignment { duration, heading } => {
                self.static_window(cfg, duration, heading)
            }
            Initialization::Auto => self.auto_start(cfg),
        }
    }

    fn static_window(
        &self,
        cfg: &IntegratorConfig,
        duration: f64,
        heading: Option<f64>,
    ) -> Result<Decision, NavError> {
        let imu = &self.imu;
        let t_end = imu[0].t + duration;
        let last_t = imu.last().map_or(t_end, |s| s.t);
        // The window is complete once a sample past its end has arrived.
        if !self.eof && (last_t <= t_end || imu.len() < 3) {
            return Ok(Decision::Wait);
        }
        let n = imu.partition_point(|s| s.t <= t_end).max(2);
        if n > imu.len() {
            return Ok(Decision::Wait);
        }
        let start = n - 1;
        let t0 = imu[start].t;
        // Every fix that can lie within FIX_WINDOW_S of t0 has arrived once the
        // IMU is past t0 + FIX_WINDOW_S or a fix after t0 is buffered.
        let have_after = self.gnss.last().is_some_and(|g| g.t >= t0);
        if !self.eof && !have_after && last_t <= t0 + FIX_WINDOW_S {
            return Ok(Decision::Wait);
        }
        let heading = heading.or(cfg.heading.initial);
        // Position: GNSS at the end of the window, else the latest fix
        // inside the window (the platform is static there).
        let fix = fix_at_static_end(&self.gnss, imu[0].t, t0).ok_or_else(|| {
                NavError::Data(format!(
                    "static alignment needs a GNSS fix inside the {duration} s window or within {FIX_WINDOW_S} s of its end (t = {t0:.3} s); {} fixes were given",
                    self.gnss.len()
                ))
            })?;
        let lvl = static_level(&imu[..n], fix.lat, heading)?;
        let mut checks = rest_checks(&lvl, fix.lat, fix.h);
        let rest_bias = rest_accel_bias(&lvl, &fix, cfg, &mut checks);
        let q = quat_from_euler(lvl.roll, lvl.pitch, heading.unwrap_or(0.0));
        let nav = state_at_fix(t0, &fix, q, Vector3::zeros(), &cfg.lever_arm);
        let Some(fs) = self.rate(cfg, n) else {
            return Ok(Decision::Wait);
        };
        Ok(Decision::Start {
            start: Start {
                nav,
                gyro_bias: lvl.gyro_bias,
                accel_bias: rest_bias.0,
                accel_up: rest_bias.1,
                pos_sigma: start_pos_sigma(&fix, cfg),
                heading_known: heading.is_some(),
                level_sigma: cfg.sigma.level,
                vel_sigma: cfg.sigma.vel,
            },
            raw_index: start,
            method: AlignmentMethod::StaticWindow,
            static_span: Some((imu[0].t, t0)),
            fs,
            checks,
        })
    }

    /// [`Initialization::Auto`]: a static span near the start if the
    /// detector finds one (confirmed by GNSS speed where fixes exist), else an
    /// in-motion start.
    fn auto_start(&self, cfg: &IntegratorConfig) -> Result<Decision, NavError> {
        let Some(a) = &self.auto else {
            return Ok(Decision::Wait);
        };
        let imu = &self.imu;
        let al = &cfg.alignment;
        let t0 = imu[0].t;
        let last_t = imu.last().map_or(t0, |s| s.t);
        let elapsed = last_t - t0;
        // Spans that ended, then (at the end of the search or of the data)
        // the one still open.
        let mut candidates: Vec<(usize, usize)> = a.closed.clone();
        if (elapsed >= al.search_s || self.eof)
            && let Some(o) = a.open
        {
            candidates.push(o);
        }
        let still = still_speed(&self.gnss);
        for (s0, s1) in candidates {
            let span = StaticSpan {
                start: s0,
                end: s1,
                t_start: imu[s0].t,
                t_end: imu[s1 - 1].t,
            };
            if span.t_start - t0 > al.search_s || span.duration() < al.min_static_s {
                continue;
            }
            let Some(span) = confirm_span_with_gnss(imu, &span, &self.gnss, still) else {
                continue;
            };
            if span.duration() < al.min_static_s {
                continue;
            }
            if let Some(d) = self.static_start(cfg, &span)? {
                return Ok(d);
            }
        }
        // Moving: no static run open once the first min_static_s plus two
        // windows have passed (or the open one is contradicted by GNSS).
        let open_ok = a.open.is_some_and(|(s0, s1)| {
            let span = StaticSpan {
                start: s0,
                end: s1,
                t_start: imu[s0].t,
                t_end: imu[s1 - 1].t,
            };
            confirm_span_with_gnss(imu, &span, &self.gnss, still).is_some_and(|c| c.end == s1)
        });
        let early = al.min_static_s + 2.0 * al.standstill.window_s;
        let moving = (!open_ok && elapsed >= early) || elapsed >= al.search_s || self.eof;
        if !moving {
            return Ok(Decision::Wait);
        }
        let d = self.in_motion_start(cfg)?;
        if matches!(d, Decision::Wait) && elapsed > al.search_s + GIVE_UP_AFTER_SEARCH_S {
            return Err(NavError::Data(format!(
                "no start after {elapsed:.1} s of IMU data: no usable static span and {} GNSS fixes (an in-motion start needs two)",
                self.gnss.len()
            )));
        }
        Ok(d)
    }

    /// Start at the end of a static span: static levelling and gyro bias,
    /// position from GNSS at the end of the span or inside it.
    fn static_start(
        &self,
        cfg: &IntegratorConfig,
        span: &StaticSpan,
    ) -> Result<Option<Decision>, NavError> {
        let imu = &self.imu;
        let end = span.end - 1;
        let t_end = imu[end].t;
        let last_t = imu.last().map_or(t_end, |s| s.t);
        let fix = fix_at_static_end(&self.gnss, span.t_start, t_end);
        let Some(fix) = fix else {
            // A fix may still come within FIX_WINDOW_S of the end.
            if !self.eof && last_t <= t_end + FIX_WINDOW_S {
                return Ok(Some(Decision::Wait));
            }
            return Ok(None);
        };
        let heading = cfg.heading.initial;
        let lvl = static_level(&imu[span.start..span.end], fix.lat, heading)?;
        let mut checks = rest_checks(&lvl, fix.lat, fix.h);
        let rest_bias = rest_accel_bias(&lvl, &fix, cfg, &mut checks);
        let q = quat_from_euler(lvl.roll, lvl.pitch, heading.unwrap_or(0.0));
        let nav = state_at_fix(t_end, &fix, q, Vector3::zeros(), &cfg.lever_arm);
        let Some(fs) = self.rate(cfg, span.end) else {
            return Ok(Some(Decision::Wait));
        };
        // An IMU-only detector cannot tell smooth constant-velocity motion
        // from rest; GNSS excludes only speeds above its own noise, so the
        // initial velocity sigma covers what it cannot exclude.
        let vel_sigma = cfg.sigma.vel.max(still_speed(&self.gnss) / 3.0);
        Ok(Some(Decision::Start {
            start: Start {
                nav,
                gyro_bias: lvl.gyro_bias,
                accel_bias: rest_bias.0,
                accel_up: rest_bias.1,
                pos_sigma: start_pos_sigma(&fix, cfg),
                heading_known: heading.is_some(),
                level_sigma: cfg.sigma.level,
                vel_sigma,
            },
            raw_index: end,
            method: AlignmentMethod::Standstill,
            static_span: Some((span.t_start, t_end)),
            fs,
            checks,
        }))
    }

    /// Start a moving platform at the first IMU sample at or after the latest
    /// fix: position from that fix, velocity from the last two (or the
    /// receiver's velocity), level from GNSS-compensated specific force when
    /// the fixes are dense enough, else from the mean specific force; the
    /// gyro bias is left to the filter.
    fn in_motion_start(&self, cfg: &IntegratorConfig) -> Result<Decision, NavError> {
        let imu = &self.imu;
        let n = self.gnss.len();
        let Some(last) = self.gnss.last().copied() else {
            return Ok(Decision::Wait);
        };
        let vel = match (last.vel, n.checked_sub(2).map(|k| self.gnss[k])) {
            (Some(v), _) => Some((v, last.sigma_vel.norm())),
            (None, Some(prev)) if last.t > prev.t => {
                let dt = last.t - prev.t;
                let dp = enu_difference((last.lat, last.lon, last.h), (prev.lat, prev.lon, prev.h));
                let sig = (last.sigma.norm_squared() + prev.sigma.norm_squared()).sqrt() / dt;
                Some((dp / dt, sig))
            }
            _ => None,
        };
        let Some((v, v_sigma)) = vel else {
            if self.eof {
                return Err(NavError::Data(format!(
                    "in-motion alignment needs two GNSS fixes (or one with a velocity); {n} given"
                )));
            }
            return Ok(Decision::Wait);
        };
        let start = imu.partition_point(|s| s.t < last.t);
        if start >= imu.len() {
            return Ok(Decision::Wait);
        }
        let t_s = imu[start].t;
        let (roll, pitch, level_sigma) = match level_in_motion(&imu[..=start], &self.gnss, 2.0) {
            Some(m) => (m.roll, m.pitch, m.tilt_bound.max(cfg.sigma.level)),
            None => {
                let f = imu[..=start]
                    .iter()
                    .fold(Vector3::zeros(), |a, s| a + s.accel)
                    / (start + 1) as f64;
                // f^b = g [-cos p sin r, sin p, cos p cos r] (roll, then pitch).
                (
                    (-f[0]).atan2(f[2]),
                    f[1].atan2((f[0] * f[0] + f[2] * f[2]).sqrt()),
                    IN_MOTION_LEVEL_SIGMA.max(cfg.sigma.level),
                )
            }
        };
        let known = cfg.heading.initial;
        // Unknown heading: start along the course (a guess the filter does
        // not trust; the course test or the yaw estimator sets it).
        let yaw = known.unwrap_or_else(|| v[0].atan2(v[1]));
        let nav = state_at_fix(
            t_s,
            &last,
            quat_from_euler(roll, pitch, yaw),
            v,
            &cfg.lever_arm,
        );
        let Some(fs) = self.rate(cfg, start + 1) else {
            return Ok(Decision::Wait);
        };
        Ok(Decision::Start {
            start: Start {
                nav,
                gyro_bias: Vector3::zeros(),
                accel_bias: Vector3::zeros(),
                accel_up: None,
                pos_sigma: start_pos_sigma(&last, cfg),
                heading_known: known.is_some(),
                level_sigma,
                vel_sigma: v_sigma.max(cfg.sigma.vel),
            },
            raw_index: start,
            method: AlignmentMethod::InMotion,
            static_span: None,
            fs,
            checks: Vec::new(),
        })
    }

    /// Why no start was possible with the data buffered so far (one line).
    pub(crate) fn why_not_started(&self, cfg: &IntegratorConfig) -> String {
        let (Some(a), Some(b)) = (self.imu.first(), self.imu.last()) else {
            return "no IMU samples were given".into();
        };
        match cfg.init {
            Initialization::StaticAlignment { duration, .. } => format!(
                "the IMU covers {:.3} s, the static window needs {duration} s",
                b.t - a.t
            ),
            _ => format!(
                "{} IMU samples over {:.3} s and {} GNSS fixes were not enough to start",
                self.imu.len(),
                b.t - a.t,
                self.gnss.len()
            ),
        }
    }
}

impl AutoState {
    /// Feed the detector the samples not seen yet.
    fn feed(&mut self, imu: &[ImuSample], cfg: &IntegratorConfig) -> Result<(), NavError> {
        let al = &cfg.alignment;
        if self.det.is_none() {
            let rate = match cfg.imu_rate_hz {
                Some(r) => r,
                None if imu.len() >= RATE_SAMPLES => match mean_rate(imu) {
                    Some(r) => r,
                    None => return Ok(()),
                },
                None => return Ok(()),
            };
            self.det = Some(StandstillDetector::new(al.standstill, rate)?);
        }
        let Some(det) = &mut self.det else {
            return Ok(());
        };
        let n = det.window_len();
        while self.fed < imu.len() {
            let i = self.fed;
            self.fed += 1;
            match det.push(&imu[i]) {
                Some(true) => {
                    let w0 = i + 1 - n;
                    self.open = match self.open {
                        Some((a, b)) if w0 <= b => Some((a, i + 1)),
                        Some(o) => {
                            if imu[o.1 - 1].t - imu[o.0].t >= al.min_static_s {
                                self.closed.push(o);
                            }
                            Some((w0, i + 1))
                        }
                        None => Some((w0, i + 1)),
                    };
                }
                Some(false) => {
                    if let Some(o) = self.open.take() {
                        // Spans shorter than the minimum can never qualify.
                        let long = imu[o.1 - 1].t - imu[o.0].t >= al.min_static_s;
                        if long {
                            self.closed.push(o);
                        }
                    }
                }
                None => {}
            }
        }
        Ok(())
    }
}
