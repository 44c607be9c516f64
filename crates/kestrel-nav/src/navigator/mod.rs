//! The streaming navigator: a loosely coupled GNSS/INS that takes IMU samples
//! and GNSS fixes one at a time, in time order, and returns the solution as
//! it goes.
//!
//! ```text
//! push(Event::Imu | Event::Gnss) ─► initialising: buffer until the start-up
//!                                   can be decided (static window, standstill,
//!                                   first fix), then replay the buffer
//!                                ─► running: prefilter, strapdown, propagate,
//!                                   GNSS update at the epoch time, feedback
//! ```
//! Parts a reader can find: [`init`] (set-up and alignment), `core` (the
//! filter loop, feedback and the heading reset), `smoothing` (the RTS log the
//! batch run replays), and the heading sources in [`HeadingSource`].
//!
//! A fix is applied when the first IMU sample at or after its time arrives
//! (the IMU interval is split at the fix time), so push each fix before the
//! first IMU sample at or after its time; a fix at or before the IMU time
//! already processed is not used and reported with a [`NavEvent::Warning`].
//! After an error the navigator refuses every further call. [`crate::integrator::run`]
//! is a loop over this type and gives the same solution.
//!
//! ```
//! use kestrel_nav::integrator::{GnssFix, IntegratorConfig, Initialization};
//! use kestrel_nav::mechanization::NavState;
//! use kestrel_nav::navigator::{Event, Navigator};
//! use kestrel_nav::imu::ImuSample;
//! use nalgebra::{UnitQuaternion, Vector3};
//!
//! let start = NavState { t: 0.0, lat: 0.5, lon: 0.1, h: 10.0, vel: Vector3::zeros(),
//!                        q_nb: UnitQuaternion::identity() };
//! let cfg = IntegratorConfig { init: Initialization::Given(start), ..Default::default() };
//! let mut nav = Navigator::new(&cfg).unwrap();
//! let g = kestrel_nav::earth::gravity(0.5, 10.0);
//! let w = kestrel_nav::earth::earth_rate_n(0.5); // at rest, body = ENU
//! for k in 0..300 {
//!     let s = ImuSample { t: k as f64 * 0.01, gyro: w, accel: Vector3::new(0.0, 0.0, g) };
//!     nav.push(Event::Imu(s)).unwrap();
//! }
//! let sol = nav.solution().unwrap();
//! assert!((sol.lat - 0.5).abs() < 1e-9 && sol.vel.norm() < 1e-3);
//! ```

mod consistency;
mod core;
mod faults;
pub mod init;
mod smoothing;

use nalgebra::DMatrix;

use self::core::Core;
use self::init::{Decision, Initialiser};
use crate::error::NavError;
use crate::imu::ImuSample;
use crate::integrator::{GnssFix, IntegratorConfig, ModelKind, SolutionRecord};
use crate::mechanization::NavState;

pub use self::consistency::{Consistency, ConsistencyConfig};
pub use self::core::UNKNOWN_HEADING_SIGMA;

/// Roll or pitch at the start beyond which the set-up's axes are suspect
/// (rad): 60 deg, more than a hand-held device or a vehicle on a slope.
const MAX_START_TILT: f64 = std::f64::consts::FRAC_PI_3;

/// One input of the navigator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Event {
    /// An IMU sample (body frame, SI, interval mean ending at `t`).
    Imu(ImuSample),
    /// A GNSS fix (antenna).
    Gnss(GnssFix),
    /// A wheel-speed reading ([`crate::odometer`]).
    Odometer(crate::odometer::WheelSpeed),
}

/// How the navigation state was initialised.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum AlignmentMethod {
    /// A state given in the configuration.
    Given,
    /// A fixed static window at the start.
    StaticWindow,
    /// A static span found by the standstill detector.
    Standstill,
    /// Levelled in motion (the platform moved from the start).
    InMotion,
}

/// Where the heading came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum HeadingSource {
    /// Given in the configuration (or the initial state).
    Given,
    /// The GNSS course while moving.
    Course,
    /// The Gaussian-sum yaw estimator.
    YawEstimator,
    /// A heading from a short GNSS course refined by a longer one, or a
    /// heading from the course refined by a later one once it has drifted
    /// (see `HeadingConfig::course_settle_s`).
    CourseRefined,
}

/// Something the navigator reports.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum NavEvent {
    /// Initialisation is complete; the solution starts at `t`.
    Aligned {
        /// Time of the first solution state (s).
        t: f64,
        /// How.
        method: AlignmentMethod,
        /// The static span used, if any `(start, end)` (s).
        static_span: Option<(f64, f64)>,
        /// Roll and pitch at the start (rad).
        roll_pitch: (f64, f64),
    },
    /// The heading was set.
    HeadingSet {
        /// Time (s).
        t: f64,
        /// Source.
        source: HeadingSource,
        /// Heading, clockwise from north (rad).
        heading: f64,
        /// Its standard deviation (rad).
        sigma: f64,
    },
    /// The innovation gate rejected a fix.
    FixRejected {
        /// Fix time (s).
        t: f64,
        /// Its normalised innovation squared.
        nis: f64,
    },
    /// Something the user should know about (one line).
    Warning {
        /// Time (s).
        t: f64,
        /// What happened.
        message: String,
    },
}

/// The navigator's phase.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum NavStatus {
    /// Collecting data for the start-up.
    Initialising,
    /// Navigating; the heading is not known yet.
    HeadingUnknown,
    /// Navigating with a known heading.
    Navigating,
}

enum Running {
    Ins18(Box<Core<18>>),
    Ins15(Box<Core<15>>),
    Ins21(Box<Core<21>>),
    Ins16(Box<Core<16>>),
}

impl Running {
    /// The core of `cfg.model`'s state count.
    fn new(
        cfg: &IntegratorConfig,
        start: &self::core::Start,
        raw0: &ImuSample,
        fs: f64,
        last_fix: Option<GnssFix>,
    ) -> Result<Self, NavError> {
        Ok(match cfg.model {
            ModelKind::Ins18 => {
                Running::Ins18(Box::new(Core::<18>::new(cfg, start, raw0, fs, last_fix)?))
            }
            ModelKind::Ins15 => {
                Running::Ins15(Box::new(Core::<15>::new(cfg, start, raw0, fs, last_fix)?))
            }
            ModelKind::Ins21 => {
                Running::Ins21(Box::new(Core::<21>::new(cfg, start, raw0, fs, last_fix)?))
            }
            ModelKind::Ins16 => {
                Running::Ins16(Box::new(Core::<16>::new(cfg, start, raw0, fs, last_fix)?))
            }
        })
    }
}

macro_rules! with_core {
    ($r:expr, $c:ident => $e:expr) => {
        match $r {
            Running::Ins18($c) => $e,
            Running::Ins15($c) => $e,
            Running::Ins21($c) => $e,
            Running::Ins16($c) => $e,
        }
    };
}

/// What one push produced: the new solution records (one per IMU sample
/// from the start on; a push that ends initialisation replays the buffered
/// samples) and the events. Both are valid until the next push.
#[derive(Debug, Clone, Copy)]
pub struct Output<'a> {
    /// New solution records, in time order.
    pub records: &'a [SolutionRecord],
    /// New events, in time order.
    pub events: &'a [NavEvent],
}

/// The streaming loosely coupled GNSS/INS.
pub struct Navigator {
    cfg: IntegratorConfig,
    init: Option<Initialiser>,
    run: Option<Running>,
    records: Vec<SolutionRecord>,
    events: Vec<NavEvent>,
    last_imu_t: Option<f64>,
    last_gnss_t: Option<f64>,
    last_odometer_t: Option<f64>,
    /// Wheel-speed readings before the start (not used).
    odometer_before_start: usize,
    rate_hz: Option<f64>,
    heading_set_at: Option<f64>,
    /// Set by the first error: the navigator refuses everything after it.
    failed: Option<String>,
    /// While the heading is unknown: what the run started from and every
    /// input since, to be processed again once the heading is found.
    replay: Option<Replay>,
}

/// One input, as it arrived.
#[derive(Debug, Clone, Copy)]
enum Logged {
    Imu(ImuSample),
    Gnss(GnssFix),
    Odometer(crate::odometer::WheelSpeed),
}

/// The start of a run whose heading is unknown and its inputs since (see
/// [`HeadingConfig::reprocess_s`](crate::integrator::HeadingConfig::reprocess_s)).
struct Replay {
    start: self::core::Start,
    method: AlignmentMethod,
    raw0: ImuSample,
    fs: f64,
    last_fix: Option<GnssFix>,
    log: Vec<Logged>,
}

impl Navigator {
    /// A navigator for `cfg` (validated here).
    pub fn new(cfg: &IntegratorConfig) -> Result<Self, NavError> {
        if cfg.propagate_every == 0 {
            return Err(NavError::Config {
                name: "propagate_every",
                message: "0: expected >= 1".into(),
            });
        }
        if cfg.reacquire_after == 0 {
            return Err(NavError::Config {
                name: "reacquire_after",
                message: "0: expected >= 1".into(),
            });
        }
        if !(cfg.heading.reprocess_s.is_finite() && cfg.heading.reprocess_s >= 0.0) {
            return Err(NavError::Config {
                name: "heading.reprocess_s",
                message: format!(
                    "{}: expected a finite number of seconds >= 0",
                    cfg.heading.reprocess_s
                ),
            });
        }
        for (name, v) in [
            ("heading.course_settle_s", cfg.heading.course_settle_s),
            (
                "heading.course_sigma_target",
                cfg.heading.course_sigma_target,
            ),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(NavError::Config {
                    name,
                    message: format!("{v}: expected a finite number >= 0"),
                });
            }
        }
        Ok(Self {
            cfg: cfg.clone(),
            init: Some(Initialiser::new(cfg)?),
            run: None,
            records: Vec::new(),
            events: Vec::new(),
            last_imu_t: None,
            last_gnss_t: None,
            last_odometer_t: None,
            odometer_before_start: 0,
            rate_hz: None,
            heading_set_at: None,
            failed: None,
            replay: None,
        })
    }

    /// Push one input.
    pub fn push(&mut self, ev: Event) -> Result<Output<'_>, NavError> {
        match ev {
            Event::Imu(s) => self.push_imu(s),
            Event::Gnss(f) => self.push_gnss(f),
            Event::Odometer(w) => self.push_odometer(w),
        }
    }

    /// Refuse any call after an error (the state may be half updated).
    fn check_alive(&self) -> Result<(), NavError> {
        match &self.failed {
            Some(m) => Err(NavError::Data(format!(
                "the navigator stopped after an earlier error: {m}"
            ))),
            None => Ok(()),
        }
    }

    /// Remember an error so that later calls are refused.
    fn note_failure<T>(&mut self, r: Result<T, NavError>) -> Result<T, NavError> {
        if let Err(e) = &r {
            self.failed = Some(e.to_string());
        }
        r
    }

    /// Push an IMU sample (its time must increase).
    pub fn push_imu(&mut self, s: ImuSample) -> Result<Output<'_>, NavError> {
        self.check_alive()?;
        self.records.clear();
        self.events.clear();
        if let Some(t0) = self.last_imu_t
            && !(s.t > t0)
        {
            return Err(NavError::Data(format!(
                "IMU time does not increase (t = {} after {t0})",
                s.t
            )));
        }
        if !(s.t.is_finite() && s.gyro.iter().chain(s.accel.iter()).all(|v| v.is_finite())) {
            return Err(NavError::Data(format!(
                "IMU sample at t = {} is not finite",
                s.t
            )));
        }
        self.last_imu_t = Some(s.t);
        let r = self.step_imu(s);
        self.note_failure(r)?;
        Ok(Output {
            records: &self.records,
            events: &self.events,
        })
    }

    fn step_imu(&mut self, s: ImuSample) -> Result<(), NavError> {
        if let Some(run) = &mut self.run {
            let rec = with_core!(run, c => c.push_imu(&s, &mut self.events))?;
            self.records.push(rec);
            self.note_events();
            self.log(Logged::Imu(s));
            self.reprocess_if_found()?;
        } else if let Some(init) = &mut self.init {
            init.push_imu(s, &self.cfg)?;
            self.try_start()?;
        }
        Ok(())
    }

    /// Push a GNSS fix (its time must increase). It is applied when the IMU
    /// sample whose interval holds its time arrives.
    pub fn push_gnss(&mut self, f: GnssFix) -> Result<Output<'_>, NavError> {
        self.check_alive()?;
        self.records.clear();
        self.events.clear();
        let finite = [f.t, f.lat, f.lon, f.h]
            .iter()
            .chain(f.sigma.iter())
            .chain(f.vel.iter().flat_map(|v| v.iter()))
            .chain(f.sigma_vel.iter())
            .all(|v| v.is_finite());
        if !finite || !f.sigma.iter().all(|s| *s > 0.0) {
            return Err(NavError::Data(format!(
                "GNSS fix at t = {} is not finite or has a sigma <= 0 (sigma {:?} m)",
                f.t,
                f.sigma.as_slice()
            )));
        }
        if let Some(t0) = self.last_gnss_t
            && !(f.t > t0)
        {
            return Err(NavError::Data(format!(
                "GNSS time does not increase (t = {} after {t0})",
                f.t
            )));
        }
        self.last_gnss_t = Some(f.t);
        if let Some(run) = &mut self.run {
            let now = with_core!(run, c => c.time());
            if self.cfg.ins_only {
                // INS only: fixes after the start are not used (not queued).
            } else if f.t <= now {
                self.events.push(NavEvent::Warning {
                    t: f.t,
                    message: format!(
                        "GNSS fix at t = {:.3} s arrived after IMU time {now:.3} s: not used (push fixes in time order)",
                        f.t
                    ),
                });
            } else {
                with_core!(run, c => c.queue_fix(f));
                self.log(Logged::Gnss(f));
            }
        } else if let Some(init) = &mut self.init {
            init.push_gnss(f);
            let r = self.try_start();
            self.note_failure(r)?;
        }
        Ok(Output {
            records: &self.records,
            events: &self.events,
        })
    }

    /// Push a wheel-speed reading (its time must increase). It is applied
    /// at the first IMU sample at or after its time (dropped, and counted
    /// as skipped, if that is more than
    /// [`OdometerConfig::max_age_s`](crate::odometer::OdometerConfig) later);
    /// readings before the start are not used.
    pub fn push_odometer(
        &mut self,
        w: crate::odometer::WheelSpeed,
    ) -> Result<Output<'_>, NavError> {
        self.check_alive()?;
        self.records.clear();
        self.events.clear();
        if !(w.t.is_finite() && w.speed.is_finite()) {
            return Err(NavError::Data(format!(
                "wheel-speed reading at t = {} is not finite ({} m/s)",
                w.t, w.speed
            )));
        }
        if let Some(t0) = self.last_odometer_t
            && !(w.t > t0)
        {
            return Err(NavError::Data(format!(
                "wheel-speed time does not increase (t = {} after {t0})",
                w.t
            )));
        }
        self.last_odometer_t = Some(w.t);
        match &mut self.run {
            Some(run) => {
                with_core!(run, c => c.queue_odometer(w));
                self.log(Logged::Odometer(w));
            }
            None => self.odometer_before_start += 1,
        }
        Ok(Output {
            records: &self.records,
            events: &self.events,
        })
    }

    /// End of data: start with what is buffered if the start-up is still
    /// waiting (a static window longer than the record, say). Records of
    /// the replay come back as usual.
    pub fn flush(&mut self) -> Result<Output<'_>, NavError> {
        self.check_alive()?;
        self.records.clear();
        self.events.clear();
        if let Some(init) = &mut self.init {
            init.end_of_data();
            let r = self.try_start();
            self.note_failure(r)?;
        }
        Ok(Output {
            records: &self.records,
            events: &self.events,
        })
    }

    fn note_events(&mut self) {
        for e in &self.events {
            if let NavEvent::HeadingSet {
                t,
                source: HeadingSource::Course | HeadingSource::YawEstimator,
                ..
            } = e
            {
                self.heading_set_at.get_or_insert(*t);
            }
        }
    }

    fn try_start(&mut self) -> Result<(), NavError> {
        let Some(init) = &mut self.init else {
            return Ok(());
        };
        let Decision::Start {
            start,
            raw_index,
            method,
            static_span,
            fs,
            checks,
        } = init.decide(&self.cfg)?
        else {
            return Ok(());
        };
        let Some(init) = self.init.take() else {
            return Ok(());
        };
        let (imu, gnss) = init.into_buffers();
        let raw0 = imu[raw_index];
        let last_fix = gnss.iter().rev().find(|g| g.t <= start.nav.t).copied();
        let mut run = Running::new(&self.cfg, &start, &raw0, fs, last_fix)?;
        let mut log = Vec::new();
        self.rate_hz = Some(fs);
        let (r, p, y) = start.nav.euler();
        self.events.push(NavEvent::Aligned {
            t: start.nav.t,
            method,
            static_span,
            roll_pitch: (r, p),
        });
        if r.abs().max(p.abs()) > MAX_START_TILT {
            self.events.push(NavEvent::Warning {
                t: start.nav.t,
                message: format!(
                    "start: the body frame is tilted by roll {:.1} deg, pitch {:.1} deg: its up axis is not up (check imu.axes or imu.rpy_deg; a platform at rest reads +1 g on body up)",
                    r.to_degrees(),
                    p.to_degrees()
                ),
            });
        }
        for message in checks {
            self.events.push(NavEvent::Warning {
                t: start.nav.t,
                message,
            });
        }
        if raw_index + 1 >= imu.len() && method == AlignmentMethod::StaticWindow {
            self.events.push(NavEvent::Warning {
                t: start.nav.t,
                message: "start: the static window covers the whole record: no solution after it"
                    .into(),
            });
        }
        if start.heading_known {
            self.events.push(NavEvent::HeadingSet {
                t: start.nav.t,
                source: HeadingSource::Given,
                heading: y,
                sigma: self.cfg.sigma.heading,
            });
        }
        for f in gnss.into_iter().filter(|g| g.t > start.nav.t) {
            with_core!(&mut run, c => c.queue_fix(f));
            log.push(Logged::Gnss(f));
        }
        for s in &imu[raw_index + 1..] {
            let rec = with_core!(&mut run, c => c.push_imu(s, &mut self.events))?;
            self.records.push(rec);
            log.push(Logged::Imu(*s));
        }
        self.replay =
            (!start.heading_known && !self.cfg.ins_only && self.cfg.heading.reprocess_s > 0.0)
                .then_some(Replay {
                    start,
                    method,
                    raw0,
                    fs,
                    last_fix,
                    log,
                });
        self.run = Some(run);
        self.note_events();
        self.reprocess_if_found()
    }

    /// Keep `input` for processing again, while the heading is unknown and
    /// the inputs span at most `reprocess_s`.
    fn log(&mut self, input: Logged) {
        let Some(r) = &mut self.replay else {
            return;
        };
        let t = match input {
            Logged::Imu(s) => s.t,
            Logged::Gnss(f) => f.t,
            Logged::Odometer(w) => w.t,
        };
        // Against the filter's own time: fixes may come ahead of the IMU.
        let now = self
            .run
            .as_ref()
            .map_or(t, |run| with_core!(run, c => c.time()))
            .min(t);
        if now - r.start.nav.t > self.cfg.heading.reprocess_s {
            self.replay = None;
        } else {
            r.log.push(input);
        }
    }

    /// Once the heading has been found (from the GNSS course or the yaw
    /// estimator), process the inputs since the start again with the
    /// heading at the start known: the heading found less the nominal
    /// heading's change over the strapdown steps since the start (Earth and
    /// transport rate included), with the sigma it was found with, and a
    /// static start's gyro bias freed of the north Earth rate it still held.
    /// Not after a bridged IMU gap, a stuck or taken-back heading gyro (the
    /// turn across them is not known), nor when the inputs span more than
    /// `reprocess_s`.
    ///
    /// Until then the horizontal solution was the GNSS's alone (see
    /// `HeadingConfig::constant_velocity_while_unknown`); from now on the
    /// filter is the one that would have run had the heading been given,
    /// tilt, biases and (with `smooth`) the smoother's nodes included. The
    /// solution records already returned stay as they were, and the second
    /// pass's own events are not reported (the first pass reported the same
    /// inputs). Should the second pass fail or end without a heading, the
    /// run goes on as it was and says so.
    fn reprocess_if_found(&mut self) -> Result<(), NavError> {
        let Some(run) = &self.run else {
            return Ok(());
        };
        if self.replay.is_none() || !with_core!(run, c => c.heading_known) {
            return Ok(());
        }
        let Some(r) = self.replay.take() else {
            return Ok(());
        };
        let Some(sigma) = self.events.iter().rev().find_map(|e| match e {
            NavEvent::HeadingSet { sigma, .. } => Some(*sigma),
            _ => None,
        }) else {
            return Ok(());
        };
        let (yaw_now, change) = with_core!(run, c => (c.state().euler().2, c.heading_change()));
        let Some(change) = change else {
            // A gap bridged or a heading gyro stuck: the strapdown's turn
            // since the start is not known well enough to carry back.
            return Ok(());
        };
        let (roll, pitch, _) = r.start.nav.euler();
        let mut start = r.start;
        start.nav.q_nb = crate::attitude::quat_from_euler(roll, pitch, yaw_now - change);
        start.heading_known = true;
        if matches!(
            r.method,
            AlignmentMethod::StaticWindow | AlignmentMethod::Standstill
        ) {
            // The static gyro bias took out only the vertical part of the
            // Earth rate, the heading being unknown; with it known, the
            // north part too (`alignment::static_level`).
            let c = start.nav.q_nb.to_rotation_matrix().into_inner();
            let mut north = crate::earth::earth_rate_n(start.nav.lat);
            north[2] = 0.0;
            start.gyro_bias -= c.transpose() * north;
        }
        let again = (|| -> Result<(Running, Option<SolutionRecord>), NavError> {
            let mut run = Running::new(&self.cfg, &start, &r.raw0, r.fs, r.last_fix)?;
            with_core!(&mut run, c => c.set_heading_sigma(sigma, start.nav.t))?;
            let mut events = Vec::new();
            let mut last = None;
            for input in &r.log {
                match input {
                    Logged::Imu(s) => {
                        last = Some(with_core!(&mut run, c => c.push_imu(s, &mut events))?);
                    }
                    Logged::Gnss(f) => with_core!(&mut run, c => c.queue_fix(*f)),
                    Logged::Odometer(w) => with_core!(&mut run, c => c.queue_odometer(*w)),
                }
            }
            Ok((run, last))
        })();
        match again {
            Ok((run, _)) if !with_core!(&run, c => c.heading_known) => {
                self.events.push(NavEvent::Warning {
                    t: start.nav.t,
                    message: "heading found: processing the data since the start again lost the heading; the run goes on without it".into(),
                });
            }
            Ok((mut run, last)) => {
                if let (Some(rec), Some(slot)) = (last, self.records.last_mut()) {
                    *slot = rec;
                }
                // A heading from a short course is still to be refined by
                // longer ones, in the filter that goes on.
                if let Some(old) = &self.run {
                    let wait = with_core!(old, c => c.course_refinement());
                    with_core!(&mut run, c => c.continue_course_refinement(wait));
                    let since = with_core!(old, c => c.course_heading());
                    with_core!(&mut run, c => c.continue_course_heading(since));
                    let found = with_core!(old, c => c.heading_found_at());
                    with_core!(&mut run, c => c.continue_heading_found_at(found));
                }
                self.run = Some(run);
            }
            Err(e) => self.events.push(NavEvent::Warning {
                t: start.nav.t,
                message: format!(
                    "heading found: processing the data since the start again failed ({e}); the run goes on without it"
                ),
            }),
        }
        Ok(())
    }

    /// The phase.
    pub fn status(&self) -> NavStatus {
        match &self.run {
            None => NavStatus::Initialising,
            Some(r) => {
                if with_core!(r, c => c.heading_known) {
                    NavStatus::Navigating
                } else {
                    NavStatus::HeadingUnknown
                }
            }
        }
    }

    /// The latest solution record (None while initialising).
    pub fn solution(&self) -> Option<SolutionRecord> {
        self.run
            .as_ref()
            .and_then(|r| with_core!(r, c => c.last_record().copied()))
    }

    /// The current nominal state (None while initialising).
    pub fn state(&self) -> Option<NavState> {
        self.run.as_ref().map(|r| with_core!(r, c => *c.state()))
    }

    /// The current error-state covariance (`N x N`, the layout of the model;
    /// None while initialising).
    pub fn covariance(&self) -> Option<DMatrix<f64>> {
        self.run.as_ref().map(|r| {
            with_core!(r, c => {
                let p = c.covariance();
                DMatrix::from_column_slice(p.nrows(), p.ncols(), p.as_slice())
            })
        })
    }

    /// The IMU rate the prefilters were designed at (Hz; the mean rate of
    /// the start-up buffer unless the configuration gives one).
    pub fn imu_rate_hz(&self) -> Option<f64> {
        self.rate_hz
    }

    /// Finish the run: counts, and with `smooth` the smoothed solution.
    pub fn finish(mut self) -> Result<Finished, NavError> {
        self.check_alive()?;
        let Some(run) = &mut self.run else {
            let why = self
                .init
                .as_ref()
                .map(|i| i.why_not_started(&self.cfg))
                .unwrap_or_default();
            return Err(NavError::Data(format!(
                "the navigator never started: {why}"
            )));
        };
        let smoothed = with_core!(run, c => c.smooth())?;
        let events = with_core!(run, c => c.final_events());
        let nhc_updates = with_core!(run, c => c.nhc);
        let zupt_updates = with_core!(run, c => c.zupt);
        let zaru_updates = with_core!(run, c => c.zaru);
        let (odometer_updates, odometer_scale) = with_core!(run, c => c.odometer_stats());
        let odometer_updates = (
            odometer_updates.0,
            odometer_updates.1,
            odometer_updates.2 + self.odometer_before_start,
        );
        let (imu_samples, gnss_updates, gnss_rejected, pv, heading_known, consistency) = with_core!(run, c => (
            c.imu_samples,
            c.gnss_updates,
            c.gnss_rejected,
            std::mem::take(&mut c.pv_covariance),
            c.heading_known,
            {
                let mut s = c.consistency.stats();
                s.gnss_sigma_factor = c.r_scale.unwrap_or(1.0).sqrt();
                s
            },
        ));
        Ok(Finished {
            imu_samples,
            gnss_updates,
            gnss_rejected,
            heading_set_at: self.heading_set_at,
            heading_known,
            pv_covariance: pv,
            smoothed,
            events,
            consistency,
            nhc_updates,
            zupt_updates,
            zaru_updates,
            odometer_updates,
            odometer_scale,
        })
    }
}

/// What [`Navigator::finish`] returns.
#[derive(Debug, Clone, PartialEq)]
pub struct Finished {
    /// IMU samples processed after the start.
    pub imu_samples: usize,
    /// GNSS updates applied.
    pub gnss_updates: usize,
    /// GNSS epochs rejected by the gate.
    pub gnss_rejected: usize,
    /// Time at which the heading was set in flight (from the GNSS course or
    /// the yaw estimator), if it was.
    pub heading_set_at: Option<f64>,
    /// Whether the heading was known at the end.
    pub heading_known: bool,
    /// With `record_covariance`: position/velocity covariance after each update.
    pub pv_covariance: Vec<(f64, NavState, nalgebra::SMatrix<f64, 6, 6>)>,
    /// With `smooth`: the smoothed solution at the smoother's nodes.
    pub smoothed: Vec<SolutionRecord>,
    /// What the whole run shows (e.g. a body axis that is not the direction
    /// of travel).
    pub events: Vec<NavEvent>,
    /// Filter consistency over the run (windowed NIS, 3-sigma residuals).
    pub consistency: Consistency,
    /// Non-holonomic constraint updates: applied, rejected, skipped.
    pub nhc_updates: (usize, usize, usize),
    /// Zero-velocity updates: applied, rejected.
    pub zupt_updates: (usize, usize),
    /// Zero angular-rate updates: applied, rejected.
    pub zaru_updates: (usize, usize),
    /// Wheel-speed updates: applied, rejected, skipped (before the start,
    /// turning hard, heading not known, reading too old).
    pub odometer_updates: (usize, usize, usize),
    /// The odometer scale factor at the end (`None` without readings).
    pub odometer_scale: Option<f64>,
}
