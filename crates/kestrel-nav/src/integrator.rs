//! The loosely coupled GNSS/INS integrator: its configuration
//! ([`IntegratorConfig`], start-up, heading sources), its output
//! ([`Solution`]) and the batch [`run`] over whole recordings, a loop over
//! the streaming [`Navigator`], where the filter loop lives
//! (prefilter -> compensation -> strapdown -> propagation -> GNSS update at
//! the epoch time -> closed-loop feedback; see [`crate::navigator`]).
//!
//! Error convention: "computed minus true"; corrections subtract (attitude:
//! `C <- exp([phi x]) C`).

use kestrel_estimate::Gate;
use kestrel_signal::PrefilterSpec;
use nalgebra::{SMatrix, Vector3};

use crate::error::NavError;
use crate::imu::ImuSample;
use crate::mechanization::NavState;
use crate::model::{Discretization, InsNoise};
use crate::navigator::{Event, NavEvent, Navigator};

/// One GNSS solution epoch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GnssFix {
    /// Time (s, same scale as the IMU).
    pub t: f64,
    /// Antenna latitude (rad).
    pub lat: f64,
    /// Antenna longitude (rad).
    pub lon: f64,
    /// Antenna ellipsoidal height (m).
    pub h: f64,
    /// Position standard deviation per ENU axis (m).
    pub sigma: Vector3<f64>,
    /// Antenna velocity ENU (m/s), if the receiver gives one.
    pub vel: Option<Vector3<f64>>,
    /// Velocity standard deviation per ENU axis (m/s).
    pub sigma_vel: Vector3<f64>,
}

/// Which error model the integrator runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum ModelKind {
    /// The paper's 18 states.
    #[default]
    Ins18,
    /// 15 states (no random-constant gyro states).
    Ins15,
    /// 21 states: the 15 plus gyro and accelerometer scale factors (as
    /// KF-GINS carries).
    Ins21,
    /// 16 states: the 15 plus the odometer scale factor
    /// ([`crate::odometer`]).
    Ins16,
}

impl ModelKind {
    /// The state counts there are models for, in words (for messages).
    pub const CHOICES: &'static str = "18, 15, 16 or 21";

    /// The model with `n` states, if there is one.
    pub fn from_states(n: u32) -> Option<Self> {
        match n {
            18 => Some(Self::Ins18),
            15 => Some(Self::Ins15),
            21 => Some(Self::Ins21),
            16 => Some(Self::Ins16),
            _ => None,
        }
    }

    /// Its number of states.
    pub fn states(self) -> usize {
        match self {
            Self::Ins18 => 18,
            Self::Ins15 => 15,
            Self::Ins21 => 21,
            Self::Ins16 => 16,
        }
    }
}

/// How the navigation state is initialised.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum Initialization {
    /// A known state at the time of the first IMU sample.
    Given(NavState),
    /// Static coarse alignment over the first `duration` seconds: levelling
    /// from the mean specific force, gyro bias from the mean rate, position
    /// from GNSS; heading given, or taken from the GNSS course once moving.
    StaticAlignment {
        /// Length of the static window (s).
        duration: f64,
        /// Heading clockwise from north (rad), if known.
        heading: Option<f64>,
    },
    /// Alignment from any start (see [`AlignmentConfig`]): a static span
    /// found by the standstill detector near the start gives levelling and
    /// the gyro bias; a platform that moves from the start is levelled in
    /// motion. The heading follows [`HeadingConfig`].
    Auto,
}

/// How [`Initialization::Auto`] finds and uses a static span.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AlignmentConfig {
    /// The standstill detector.
    pub standstill: crate::alignment::StandstillConfig,
    /// Look for a static span within this many seconds of the first IMU
    /// sample (s).
    pub search_s: f64,
    /// Shortest static span used for static levelling and gyro bias (s).
    pub min_static_s: f64,
}

impl Default for AlignmentConfig {
    fn default() -> Self {
        Self {
            standstill: crate::alignment::StandstillConfig::default(),
            search_s: 60.0,
            min_static_s: 1.0,
        }
    }
}

/// Where the initial heading comes from, in this order: given, the GNSS
/// course, the Gaussian-sum yaw estimator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadingConfig {
    /// Known initial heading, clockwise from north (rad).
    pub initial: Option<f64>,
    /// Horizontal speed (m/s) above which the GNSS course may set the
    /// heading (default 1 m/s, low enough for walking).
    pub course_speed: f64,
    /// Minimum horizontal distance between the two fixes of a course, as a
    /// multiple of one fix's horizontal position sigma (default 10).
    pub course_distance_sigmas: f64,
    /// The course may be taken from the newest fix back to any fix up to
    /// this much older (s; default 30): slow platforms and noisy fixes need
    /// a longer baseline than one fix interval; the gyros' turn over it
    /// corrects the chord or, where the path bends, rejects it (see
    /// `course_sigma_max`). Measured on the simulated ugv (2 m fixes every
    /// 3 s, 20 seeds): heading error 60 s into motion median 3.9 deg with
    /// 30 s, 25 deg with 3 s; drive_0708 the same with 3, 15 or 30 s.
    pub course_window_s: f64,
    /// A course whose own sigma (the fixes' cross-track noise over the
    /// chord, a quarter of the gyros' turn over it and half the heading's
    /// swing beyond that turn; rad) is above this is not used (default 10
    /// deg): the heading waits for a straighter or longer chord.
    pub course_sigma_max: f64,
    /// A heading taken from a course of more sigma than this (rad; default
    /// 1 deg) is refined by a longer course (see `course_settle_s`).
    pub course_sigma_target: f64,
    /// The heading is taken from the first course within
    /// `course_sigma_max`; when that course's sigma is above
    /// `course_sigma_target`, the best course of the fixes in the next
    /// `course_settle_s` seconds (s; default 5; 0: never), or the first
    /// within the target, refines it: the two see the same offset of the
    /// body from its course, so only their noises are weighed. A chord grows
    /// with the distance travelled: on 2 cm fixes at 0.4 m/s the first has
    /// 5 deg of noise, one 4 s later 1 deg (the simulated slow rover's
    /// heading 60 s into motion: median 4.5 deg, was 6.3). Waiting instead
    /// of refining would leave a platform that enters a GNSS outage in the
    /// meantime without a heading. Later, at most every `course_settle_s`,
    /// a course within `course_sigma_target` refines a heading from the
    /// course again once the part of the filter's heading variance beyond
    /// the offset's (`sigma.heading`) exceeds four times the course's: the
    /// heading drifts with an unobserved vertical gyro bias (the slow
    /// rover: median 1.3 deg, max 7.5, 17 of 20 runs under 5 deg; 11 of 20
    /// with the first refinement only).
    pub course_settle_s: f64,
    /// Run the Gaussian-sum yaw estimator while the heading is unknown.
    pub yaw_estimator: bool,
    /// The yaw estimator hands its heading to the main filter once its
    /// sigma is below this (rad; default 5 deg).
    pub yaw_handover_sigma: f64,
    /// The yaw estimator's parameters.
    pub yaw: crate::yaw::YawEstimatorConfig,
    /// Until the heading is known (at the start, and again after an IMU gap
    /// bridged), hold the horizontal velocity constant, turning with the
    /// gyros (a random walk driven by the left-out increments), instead of
    /// mechanizing it with a heading that may be anything.
    pub constant_velocity_while_unknown: bool,
    /// Once the heading is found, process the data since the start again
    /// with the heading at the start known (the heading found less the
    /// strapdown's turn since), if they span at most this long (s; default
    /// 600; 0: never) and no IMU gap was bridged and no heading gyro stuck
    /// in between. Costs a second pass over that span, within the call
    /// that finds the heading, and memory for its inputs (about 120 bytes
    /// each).
    pub reprocess_s: f64,
}

impl Default for HeadingConfig {
    fn default() -> Self {
        Self {
            initial: None,
            course_speed: 1.0,
            course_distance_sigmas: 10.0,
            course_window_s: 30.0,
            course_sigma_max: 10f64.to_radians(),
            course_sigma_target: 1f64.to_radians(),
            course_settle_s: 5.0,
            yaw_estimator: true,
            yaw_handover_sigma: 5f64.to_radians(),
            yaw: crate::yaw::YawEstimatorConfig::default(),
            constant_velocity_while_unknown: true,
            reprocess_s: 600.0,
        }
    }
}

/// How IMU sampling faults are handled.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuFaultConfig {
    /// A step longer than this many nominal sample periods is a gap: it is
    /// mechanized as it is (the covariance grows with its length) and
    /// counted in a warning (default 5).
    pub gap_periods: f64,
    /// A gap longer than this (s; default 1) is not mechanized at all: the
    /// rates before it say nothing about the motion across it. The
    /// position and velocity uncertainty is reopened so that the next GNSS
    /// fixes re-initialise them, and the event is a warning.
    pub gap_reset_s: f64,
    /// Physical limit of a gyro sample (rad/s; default 4000 deg/s, above
    /// the largest range of common MEMS gyros): a sample beyond it is a
    /// spike, replaced by the channel's last good value.
    pub gyro_limit: f64,
    /// Physical limit of an accelerometer sample (m/s^2; default 50 g).
    pub accel_limit: f64,
    /// Gyro range of the sensor (rad/s), if known: samples at 99.9 % of it
    /// or more are saturated and replaced by the last good value.
    pub gyro_range: Option<f64>,
    /// Accelerometer range of the sensor (m/s^2), if known.
    pub accel_range: Option<f64>,
    /// A channel that repeats exactly the same value for this long is stuck
    /// (s; default 1: the bundled recordings' quantised accelerometers
    /// repeat values for 0.3 s at most, at rest).
    pub stuck_s: f64,
    /// Rate error a bad gyro sample may hide (rad/s; default 0.5): the
    /// attitude covariance grows by it over a bad episode.
    pub gyro_fault_rate: f64,
    /// Specific-force error a bad accelerometer sample may hide (m/s^2;
    /// default 5): the velocity covariance grows by it over a bad episode.
    pub accel_fault: f64,
}

impl Default for ImuFaultConfig {
    fn default() -> Self {
        Self {
            gap_periods: 5.0,
            gap_reset_s: 1.0,
            gyro_limit: 4000f64.to_radians(),
            accel_limit: 50.0 * 9.80665,
            gyro_range: None,
            accel_range: None,
            stuck_s: 1.0,
            gyro_fault_rate: 0.5,
            accel_fault: 5.0,
        }
    }
}

impl ImuFaultConfig {
    /// Check the values: one line naming the first invalid field.
    pub fn validate(&self) -> Result<(), NavError> {
        use crate::error::positive;
        positive("imu_faults.gap_periods", self.gap_periods)?;
        positive("imu_faults.gap_reset_s", self.gap_reset_s)?;
        positive("imu_faults.gyro_limit", self.gyro_limit)?;
        positive("imu_faults.accel_limit", self.accel_limit)?;
        positive("imu_faults.stuck_s", self.stuck_s)?;
        positive("imu_faults.gyro_fault_rate", self.gyro_fault_rate)?;
        positive("imu_faults.accel_fault", self.accel_fault)?;
        if let Some(r) = self.gyro_range {
            positive("imu_faults.gyro_range", r)?;
        }
        if let Some(r) = self.accel_range {
            positive("imu_faults.accel_range", r)?;
        }
        Ok(())
    }
}

/// Initial standard deviations of the error state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InitialSigma {
    /// Roll and pitch (rad).
    pub level: f64,
    /// Heading (rad).
    pub heading: f64,
    /// Velocity per axis (m/s).
    pub vel: f64,
    /// Position per axis (m).
    pub pos: f64,
    /// Gyro bias per axis (rad/s).
    pub gyro_bias: f64,
    /// Accelerometer bias per axis (m/s^2).
    pub accel_bias: f64,
}

impl Default for InitialSigma {
    fn default() -> Self {
        Self {
            level: 0.5f64.to_radians(),
            heading: 5f64.to_radians(),
            vel: 0.1,
            pos: 1.0,
            gyro_bias: crate::imu::units::deg_per_h(100.0),
            accel_bias: crate::imu::units::mg(10.0),
        }
    }
}

/// Integrator configuration.
#[derive(Debug, Clone, PartialEq)]
pub struct IntegratorConfig {
    /// Prefilter applied to every raw IMU channel (default `none`).
    pub prefilter: PrefilterSpec,
    /// Error model.
    pub model: ModelKind,
    /// Noise parameters of the error model.
    pub noise: InsNoise,
    /// Transition-matrix order.
    pub discretization: Discretization,
    /// Propagate the covariance every `k` IMU samples (1 = every sample).
    pub propagate_every: usize,
    /// Nominal IMU rate the prefilters are designed at (Hz); `None`: the
    /// mean rate of the samples buffered during start-up.
    pub imu_rate_hz: Option<f64>,
    /// Antenna lever arm in the body frame, right-forward-up (m).
    pub lever_arm: Vector3<f64>,
    /// Innovation gate for GNSS updates (default: the chi-square quantile of
    /// [`DEFAULT_GATE_PROBABILITY`], a false alarm in a million epochs of a
    /// consistent filter; a 10 km outlier is rejected, clean fixes are not).
    pub gate: Gate,
    /// After this many consecutive fixes rejected by the gate, the position
    /// and velocity uncertainty is reopened and the filter re-acquires from
    /// the next fix, with a warning (default 5).
    pub reacquire_after: usize,
    /// Use GNSS velocity when a fix has one.
    pub use_gnss_velocity: bool,
    /// Estimate the GNSS sigmas from the innovations: the fixes' variances
    /// are scaled by a factor driven to a mean NIS of 1 per degree of
    /// freedom (for files whose sigmas are missing, zero or meaningless;
    /// the CLI turns it on when the reader had to floor most of them).
    /// Default false.
    pub adaptive_gnss_sigma: bool,
    /// Initialisation.
    pub init: Initialization,
    /// Initial error-state standard deviations.
    pub sigma: InitialSigma,
    /// Alignment from any start ([`Initialization::Auto`]).
    pub alignment: AlignmentConfig,
    /// Heading initialisation.
    pub heading: HeadingConfig,
    /// IMU sampling faults (gaps).
    pub imu_faults: ImuFaultConfig,
    /// Limits of the consistency monitor (windowed NIS, 3-sigma residuals).
    pub consistency: crate::navigator::ConsistencyConfig,
    /// The non-holonomic constraint of a land vehicle (off by default).
    pub nhc: crate::constraints::NhcConfig,
    /// Zero-velocity updates at a standstill (off by default).
    pub zupt: crate::constraints::ZuptConfig,
    /// Zero angular-rate updates at a standstill (off by default; the
    /// standstill as the ZUPT's settings find it).
    pub zaru: crate::constraints::ZaruConfig,
    /// Wheel-speed updates, used when readings are given
    /// ([`run_aided`], [`crate::navigator::Navigator::push_odometer`]).
    pub odometer: crate::odometer::OdometerConfig,
    /// Ignore GNSS after initialisation (INS only).
    pub ins_only: bool,
    /// Record the position/velocity covariance after every GNSS update (for
    /// NEES studies).
    pub record_covariance: bool,
    /// Also compute the Rauch-Tung-Striebel smoothed solution (post-processing).
    pub smooth: bool,
}

impl Default for IntegratorConfig {
    fn default() -> Self {
        Self {
            prefilter: PrefilterSpec::None,
            model: ModelKind::Ins18,
            noise: InsNoise::from_spec(&crate::imu::ImuSpec::paper_vehicle()),
            discretization: Discretization::FirstOrder,
            propagate_every: 1,
            imu_rate_hz: None,
            lever_arm: Vector3::zeros(),
            gate: Gate::Probability(DEFAULT_GATE_PROBABILITY),
            reacquire_after: 5,
            use_gnss_velocity: false,
            adaptive_gnss_sigma: false,
            init: Initialization::Auto,
            sigma: InitialSigma::default(),
            alignment: AlignmentConfig::default(),
            heading: HeadingConfig::default(),
            imu_faults: ImuFaultConfig::default(),
            consistency: crate::navigator::ConsistencyConfig::default(),
            nhc: crate::constraints::NhcConfig::default(),
            zupt: crate::constraints::ZuptConfig::default(),
            zaru: crate::constraints::ZaruConfig::default(),
            odometer: crate::odometer::OdometerConfig::default(),
            ins_only: false,
            record_covariance: false,
            smooth: false,
        }
    }
}

/// The default GNSS innovation gate: reject a fix whose NIS exceeds the
/// chi-square quantile of this probability (1 - 1e-6: 24.5 for a
/// position fix, 35.9 for position and velocity).
///
/// Chosen on clean data, where it changes nothing measurable: drive_0708
/// (paper and outage protocols identical to the gate off; the all-RTK run
/// rejects 2 of 2056 fixes), the simulated pedestrian, ugv and slow-rover
/// with native RTK and 3 s + 2 m GNSS (RMS identical over 8 seeds). A
/// tighter 0.9999 rejected good fixes while the heading converged (ugv,
/// 3 s + 2 m: 2.93 / 2.39 m E / N against 2.39 / 2.05 m).
pub const DEFAULT_GATE_PROBABILITY: f64 = 1.0 - 1e-6;

/// One output epoch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolutionRecord {
    /// Time (s, input time scale).
    pub t: f64,
    /// IMU latitude, longitude (rad), height (m).
    pub lat: f64,
    /// Longitude (rad).
    pub lon: f64,
    /// Height (m).
    pub h: f64,
    /// Velocity ENU (m/s).
    pub vel: Vector3<f64>,
    /// Roll, pitch, yaw (rad).
    pub rpy: Vector3<f64>,
    /// Position standard deviation ENU (m).
    pub sd_pos: Vector3<f64>,
    /// Velocity standard deviation ENU (m/s).
    pub sd_vel: Vector3<f64>,
    /// Attitude error standard deviation (phi E, N, U; rad).
    pub sd_att: Vector3<f64>,
    /// Estimated gyro bias (rad/s).
    pub gyro_bias: Vector3<f64>,
    /// Estimated accelerometer bias (m/s^2).
    pub accel_bias: Vector3<f64>,
    /// Antenna position `(lat, lon, h)` of this epoch.
    pub antenna: (f64, f64, f64),
}

/// The integrator's output.
#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    /// One record per IMU sample from the end of initialisation on.
    pub records: Vec<SolutionRecord>,
    /// IMU samples processed.
    pub imu_samples: usize,
    /// GNSS updates applied.
    pub gnss_updates: usize,
    /// GNSS epochs rejected by the gate.
    pub gnss_rejected: usize,
    /// Time at which the heading was set in flight (from the GNSS course or
    /// the yaw estimator), if it was.
    pub heading_set_at: Option<f64>,
    /// With `record_covariance`: after each GNSS update, the time, the IMU
    /// position and velocity, and their covariance in ENU metres and m/s
    /// (order E, N, U, vE, vN, vU).
    pub pv_covariance: Vec<(f64, NavState, SMatrix<f64, 6, 6>)>,
    /// With `smooth`: the RTS-smoothed solution at the smoother's nodes (every
    /// GNSS epoch and every 10 covariance propagations), in segments between
    /// heading resets.
    pub smoothed: Vec<SolutionRecord>,
    /// What the navigator reported, in time order.
    pub events: Vec<NavEvent>,
    /// Filter consistency over the run (windowed NIS, 3-sigma residuals).
    pub consistency: crate::navigator::Consistency,
    /// Non-holonomic constraint updates: applied, rejected by its gate,
    /// skipped (slow or turning).
    pub nhc_updates: (usize, usize, usize),
    /// Zero-velocity updates: applied, rejected by their gate.
    pub zupt_updates: (usize, usize),
    /// Zero angular-rate updates: applied, rejected by their gate.
    pub zaru_updates: (usize, usize),
    /// Wheel-speed updates: applied, rejected by their gate, skipped
    /// (turning hard, heading not known, reading too old).
    pub odometer_updates: (usize, usize, usize),
    /// The odometer scale factor at the end (the configured one where the
    /// model does not estimate it; `None` without readings).
    pub odometer_scale: Option<f64>,
}

fn check_inputs(imu: &[ImuSample], gnss: &[GnssFix]) -> Result<(), NavError> {
    if imu.len() < 2 {
        return Err(NavError::Data(format!(
            "need at least 2 IMU samples, got {}",
            imu.len()
        )));
    }
    for (i, w) in imu.windows(2).enumerate() {
        if !(w[1].t > w[0].t) {
            return Err(NavError::Data(format!(
                "IMU time does not increase at sample {} (t = {} after {})",
                i + 1,
                w[1].t,
                w[0].t
            )));
        }
    }
    for (i, w) in gnss.windows(2).enumerate() {
        if !(w[1].t > w[0].t) {
            return Err(NavError::Data(format!(
                "GNSS time does not increase at epoch {} (t = {} after {})",
                i + 1,
                w[1].t,
                w[0].t
            )));
        }
    }
    Ok(())
}

/// Run the loosely coupled integration over a recording: a loop over
/// [`Navigator`] that pushes each fix before the IMU samples later than it.
pub fn run(
    imu: &[ImuSample],
    gnss: &[GnssFix],
    cfg: &IntegratorConfig,
) -> Result<Solution, NavError> {
    let mut records = Vec::with_capacity(imu.len());
    let mut sol = run_with(imu, gnss, cfg, |r| records.extend_from_slice(r))?;
    sol.records = records;
    Ok(sol)
}

/// [`run`] without storing the records: each batch of new solution records
/// (in time order, one per IMU sample from the start on) goes to `sink` as
/// it is produced, and the returned solution's `records` is empty. The same
/// computation as [`run`], for callers that reduce the records as they come
/// (a Monte Carlo run scored against its truth) instead of keeping 200 bytes
/// per IMU epoch.
pub fn run_with(
    imu: &[ImuSample],
    gnss: &[GnssFix],
    cfg: &IntegratorConfig,
    sink: impl FnMut(&[SolutionRecord]),
) -> Result<Solution, NavError> {
    run_aided_with(imu, gnss, &[], cfg, sink)
}

/// [`run`] with wheel-speed readings (see [`crate::odometer`]; in time
/// order, on the IMU's time base), each applied at the first IMU sample at
/// or after its time. With [`ModelKind::Ins16`] the odometer scale factor
/// is estimated.
pub fn run_aided(
    imu: &[ImuSample],
    gnss: &[GnssFix],
    odometer: &[crate::odometer::WheelSpeed],
    cfg: &IntegratorConfig,
) -> Result<Solution, NavError> {
    let mut records = Vec::with_capacity(imu.len());
    let mut sol = run_aided_with(imu, gnss, odometer, cfg, |r| records.extend_from_slice(r))?;
    sol.records = records;
    Ok(sol)
}

/// [`run_aided`] with the records going to `sink` (as [`run_with`]).
pub fn run_aided_with(
    imu: &[ImuSample],
    gnss: &[GnssFix],
    odometer: &[crate::odometer::WheelSpeed],
    cfg: &IntegratorConfig,
    mut sink: impl FnMut(&[SolutionRecord]),
) -> Result<Solution, NavError> {
    check_inputs(imu, gnss)?;
    crate::odometer::check_readings(odometer)?;
    if let (Some(i0), Some(i1), Some(g0), Some(g1)) =
        (imu.first(), imu.last(), gnss.first(), gnss.last())
        && (g1.t < i0.t || g0.t > i1.t)
    {
        let gap = if g1.t < i0.t {
            i0.t - g1.t
        } else {
            g0.t - i1.t
        };
        return Err(NavError::Data(format!(
            "the GNSS times [{:.3}, {:.3}] s do not overlap the IMU times [{:.3}, {:.3}] s (apart by {gap:.3} s; a UTC time base read as GPST is off by the leap seconds, 18 s; check imu.time_offset_s and gnss.time_base)",
            g0.t, g1.t, i0.t, i1.t
        )));
    }
    // A prefilter that cannot be designed at this record's rate is a
    // configuration error, reported before any start-up decision.
    let fs = cfg
        .imu_rate_hz
        .or_else(|| crate::navigator::init::mean_rate(imu))
        .unwrap_or(1.0);
    cfg.prefilter.build::<f64>(fs)?;
    let mut nav = Navigator::new(cfg)?;
    let mut events = Vec::new();
    let mut j = 0;
    let mut k = 0;
    for s in imu {
        while k < odometer.len() && odometer[k].t <= s.t {
            nav.push(Event::Odometer(odometer[k]))?;
            k += 1;
        }
        while j < gnss.len() && gnss[j].t <= s.t {
            let o = nav.push(Event::Gnss(gnss[j]))?;
            if !o.records.is_empty() {
                sink(o.records);
            }
            events.extend_from_slice(o.events);
            j += 1;
        }
        let o = nav.push(Event::Imu(*s))?;
        if !o.records.is_empty() {
            sink(o.records);
        }
        events.extend_from_slice(o.events);
    }
    let o = nav.flush()?;
    if !o.records.is_empty() {
        sink(o.records);
    }
    events.extend_from_slice(o.events);
    let mut f = nav.finish()?;
    events.append(&mut f.events);
    Ok(Solution {
        records: Vec::new(),
        imu_samples: f.imu_samples,
        gnss_updates: f.gnss_updates,
        gnss_rejected: f.gnss_rejected,
        heading_set_at: f.heading_set_at,
        pv_covariance: f.pv_covariance,
        smoothed: f.smoothed,
        events,
        consistency: f.consistency,
        nhc_updates: f.nhc_updates,
        zupt_updates: f.zupt_updates,
        zaru_updates: f.zaru_updates,
        odometer_updates: f.odometer_updates,
        odometer_scale: f.odometer_scale,
    })
}
