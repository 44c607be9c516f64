//! Start-up: the navigator buffers IMU samples and GNSS fixes until it can
//! decide how to initialise, then hands a start state to the filter loop and
//! replays the buffer.
//!
//! - [`Initialization::Given`]: a known state at the first IMU sample.
//! - [`Initialization::StaticAlignment`]: a fixed static window at the start:
//!   levelling from the mean specific force (at rest
//!   `f^b = g [-cos p sin r, sin p, cos p cos r]`, Groves 2013 eq. 5.101 in
//!   this crate's right-forward-up body frame), gyro bias from the mean rate
//!   minus the earth rate, position from GNSS at the end of the window.
//! - [`Initialization::Auto`]: alignment from any start (see
//!   [`crate::alignment`]).
//!
//! The prefilters are designed at the configured IMU rate or, without one,
//! at the mean rate of the buffered samples (a median step misleads on
//! loggers whose steps alternate).

use nalgebra::Vector3;

use super::AlignmentMethod;
use super::core::Start;
use crate::attitude::quat_from_euler;
use crate::earth::earth_rate_n;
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

/// The outcome of a start-up decision.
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
    },
}

/// The start-up buffers.
pub(crate) struct Initialiser {
    imu: Vec<ImuSample>,
    gnss: Vec<GnssFix>,
    eof: bool,
}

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

/// Mean sample rate of `imu` (Hz), if it spans time.
pub(crate) fn mean_rate(imu: &[ImuSample]) -> Option<f64> {
    let (a, b) = (imu.first()?, imu.last()?);
    let span = b.t - a.t;
    (imu.len() >= 2 && span > 0.0).then(|| (imu.len() - 1) as f64 / span)
}

/// Move an antenna fix to the IMU with the lever arm and attitude of `nav`.
fn imu_at_fix(fix: &GnssFix, nav: &mut NavState, lever: &Vector3<f64>) {
    nav.lat = fix.lat;
    nav.lon = fix.lon;
    nav.h = fix.h;
    let ant = antenna_position(nav, lever);
    nav.lat -= ant.0 - nav.lat;
    nav.lon -= ant.1 - nav.lon;
    nav.h -= ant.2 - nav.h;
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
        Ok(Self {
            imu: Vec::new(),
            gnss: Vec::new(),
            eof: false,
        })
    }

    pub(crate) fn push_imu(&mut self, s: ImuSample) {
        self.imu.push(s);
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
                        heading_known: true,
                        level_sigma: cfg.sigma.level,
                        vel_sigma: cfg.sigma.vel,
                    },
                    raw_index: 0,
                    method: AlignmentMethod::Given,
                    static_span: None,
                    fs,
                })
            }
            Initialization::StaticAlignment { duration, heading } => {
                self.static_window(cfg, duration, heading)
            }
            Initialization::Auto => Err(NavError::Config {
                name: "initialization",
                message: "Auto alignment is being built (use StaticAlignment)".into(),
            }),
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
        let (mut f, mut w) = (Vector3::zeros(), Vector3::zeros());
        for s in &imu[..n] {
            f += s.accel;
            w += s.gyro;
        }
        f /= n as f64;
        w /= n as f64;
        // Levelling: f^b = g [-cos p sin r, sin p, cos p cos r] at rest.
        let pitch = f[1].atan2((f[0] * f[0] + f[2] * f[2]).sqrt());
        let roll = (-f[0]).atan2(f[2]);
        let yaw = heading.or(cfg.heading.initial).unwrap_or(0.0);
        let q = quat_from_euler(roll, pitch, yaw);
        // Position: GNSS at the end of the window, else the latest fix
        // inside the window (the platform is static there).
        let fix = gnss_at(&self.gnss, t0)
            .or_else(|| {
                self.gnss
                    .iter()
                    .rev()
                    .find(|g| g.t <= t0 && g.t >= imu[0].t)
                    .copied()
            })
            .ok_or_else(|| {
                NavError::Data(format!(
                    "static alignment needs a GNSS fix inside the {duration} s window or within {FIX_WINDOW_S} s of its end (t = {t0:.3} s); {} fixes were given",
                    self.gnss.len()
                ))
            })?;
        let mut nav = NavState {
            t: t0,
            lat: fix.lat,
            lon: fix.lon,
            h: fix.h,
            vel: Vector3::zeros(),
            q_nb: q,
        };
        imu_at_fix(&fix, &mut nav, &cfg.lever_arm);
        // Gyro bias: mean rate minus the earth rate seen by the body.
        let c = q.to_rotation_matrix().into_inner();
        let gyro_bias = w - c.transpose() * earth_rate_n(nav.lat);
        let Some(fs) = self.rate(cfg, n) else {
            return Ok(Decision::Wait);
        };
        Ok(Decision::Start {
            start: Start {
                nav,
                gyro_bias,
                heading_known: heading.or(cfg.heading.initial).is_some(),
                level_sigma: cfg.sigma.level,
                vel_sigma: cfg.sigma.vel,
            },
            raw_index: start,
            method: AlignmentMethod::StaticWindow,
            static_span: Some((imu[0].t, t0)),
            fs,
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
