//! The filter loop of the navigator once it is initialised: prefilter ->
//! sensor-error compensation -> increments -> strapdown -> covariance
//! propagation (every sample or every `k`) -> at a GNSS epoch the IMU interval
//! is split at the epoch time (never snapped to a sample), the filter is
//! propagated to it and updated with `z = GNSS - INS` at the antenna ->
//! closed-loop feedback -> reset.
//!
//! Error convention: "computed minus true"; corrections subtract (attitude:
//! `C <- exp([phi x]) C`). Symbols: `P` the error-state covariance, `Phi`
//! its transition over `dt`, `x = [phi, dv, dL, dlambda, dh, sensor errors]`
//! in the layout of [`InsErrorModel::LAYOUT`].

use std::collections::VecDeque;

use kestrel_estimate::{
    Backend, CovarianceForm, ErrorInjection, ErrorStateFilter, EstimateError, Estimator, Gain,
    Gate, ProcessModel, Simd,
};
use kestrel_signal::SignalFilter;
use nalgebra::{Matrix3, SMatrix, SVector, UnitQuaternion, Vector2, Vector3};

use super::consistency::Monitor;
use super::faults::FaultDetector;
use super::smoothing::Smoother;
use super::{HeadingSource, NavEvent};
use crate::attitude::{euler_from_quat, quat_from_euler, quat_from_rotvec, wrap_pi};
use crate::earth::{EnuScale, enu_difference, radii};
use crate::error::NavError;
use crate::gnss::{GnssPosVel, GnssPosition, antenna_position, antenna_velocity};
use crate::imu::{ImuIncrement, ImuSample};
use crate::integrator::{GnssFix, IntegratorConfig, SolutionRecord};
use crate::mechanization::{NavState, Strapdown};
use crate::model::{InsErrorModel, Linearization};
use crate::yaw::YawEstimator;

/// Heading sigma reported while the heading is unknown (rad): the standard
/// deviation of a heading uniform on the circle, `pi / sqrt(3)`.
pub const UNKNOWN_HEADING_SIGMA: f64 = std::f64::consts::PI / 1.732_050_807_568_877_2;

/// The GNSS sigma an adaptive run starts from (m): conservative for any
/// receiver, and driven to the data's level within tens of fixes.
const UNKNOWN_GNSS_SIGMA: f64 = 10.0;

/// Gate of the motion constraints, NHC and ZUPT (chi-square probability).
const CONSTRAINT_GATE: f64 = 0.9999;

/// Constraint updates over which its rejections are counted.
const NHC_WINDOW: usize = 50;

/// Fraction of rejected constraint updates in the window that suspends it.
const NHC_MAX_REJECTED: f64 = 0.2;

/// Whether each of a constraint's latest [`NHC_WINDOW`] updates was
/// rejected: its assumption fails once more than [`NHC_MAX_REJECTED`] of
/// a full window were.
#[derive(Debug, Clone, Default)]
struct Rejections(VecDeque<bool>);

impl Rejections {
    /// Record one update; `Some(rejected in the window)` when the window is
    /// full and too many were rejected.
    fn push(&mut self, accepted: bool) -> Option<usize> {
        self.0.push_back(!accepted);
        if self.0.len() > NHC_WINDOW {
            self.0.pop_front();
        }
        let rejected = self.0.iter().filter(|x| **x).count();
        (self.0.len() == NHC_WINDOW && rejected as f64 > NHC_MAX_REJECTED * NHC_WINDOW as f64)
            .then_some(rejected)
    }
}

/// How long a suspension lasts (s).
const NHC_SUSPEND_S: f64 = 10.0;

/// Fixes over which the GNSS NIS watchdog of the NHC averages.
const NHC_GNSS_NIS_FIXES: f64 = 5.0;

/// GNSS NIS per degree of freedom above which the NHC is suspended (8:
/// drive_0708's own RTK fixes reach 4 with a correct mounting).
const NHC_MAX_GNSS_NIS: f64 = 8.0;

/// How long a suspension by the GNSS watchdog lasts (s).
const NHC_GNSS_SUSPEND_S: f64 = 30.0;

/// The GNSS watchdog of the NHC is armed this long after the heading was
/// found in flight (s): a heading just taken from a course, uncertain by
/// several degrees, makes large innovations while the vehicle accelerates,
/// with the constraint or without it (drive_0708, 4 Hz RTK, heading from
/// the course at 36.3 s: the watchdog's NIS average reached 11.2 per degree
/// of freedom at 41.3 s without the NHC, 13.8 with it, and the NHC was
/// blamed; later in the drive it stays under 6, the limit being 8).
const NHC_GNSS_SETTLE_S: f64 = 20.0;

/// Gain of the adaptive GNSS variance factor per fix
/// ([`IntegratorConfig::adaptive_gnss_sigma`]).
const R_SCALE_GAIN: f64 = 0.1;

/// Fixes over which the gate's NIS level is averaged (exponential weight).
const GATE_LEVEL_UPDATES: f64 = 20.0;

/// The previous fix must be at most this far back (s) for a course (one
/// across a GNSS outage is none), and a stuck heading gyro's chord at most
/// this long.
const MAX_COURSE_CHORD_S: f64 = 5.0;

/// Speed above which a stuck heading gyro takes the turn rate of the
/// direction of travel from the horizontal acceleration (m/s): below it the
/// rate `a / v` is mostly the accelerometers' noise over a small speed.
const STUCK_TURN_MIN_SPEED: f64 = 3.0;

/// After a heading from a course of more than `course_sigma_target`: the
/// best course since, while `course_settle_s` run (see
/// `Core::refine_course`).
#[derive(Debug, Clone, Copy)]
pub(crate) struct CourseWait {
    /// When the heading was taken from the first course (s).
    since: f64,
    /// The sigma of that course (rad).
    used: f64,
    /// The best course since, of fixes the gate accepted.
    best: WaitCourse,
    /// The course ending on the fix being processed, until the gate has
    /// judged that fix.
    candidate: Option<WaitCourse>,
    /// The wait is over: refine at the next fix.
    done: bool,
}

/// The ZARU's block of raw gyro samples at rest: their sum, sum of squares
/// and count.
#[derive(Debug, Clone, Copy, Default)]
struct RateBlock {
    sum: Vector3<f64>,
    sq: Vector3<f64>,
    n: usize,
}

impl RateBlock {
    /// Add a sample's rate.
    fn push(&mut self, w: &Vector3<f64>) {
        self.sum += w;
        self.sq += w.component_mul(w);
        self.n += 1;
    }

    /// The mean rate and its sigma, the block's own scatter over the square
    /// root of its length, at least `floor`; `None` below two samples.
    fn mean_and_sigma(&self, floor: f64) -> Option<(Vector3<f64>, Vector3<f64>)> {
        if self.n < 2 {
            return None;
        }
        let nf = self.n as f64;
        let mean = self.sum / nf;
        let sigma = (self.sq / nf - mean.component_mul(&mean))
            .map(|v| (v.max(0.0) / (nf - 1.0)).sqrt().max(floor));
        Some((mean, sigma))
    }
}

/// A course kept while [`CourseWait`] runs.
#[derive(Debug, Clone, Copy)]
pub(crate) struct WaitCourse {
    /// The body heading at its fix (rad), its sigma (rad).
    heading: f64,
    sigma: f64,
    /// [`Core::turn`] at its fix (rad), to carry it to a later one, and the
    /// fix's time (s).
    turn: f64,
    t: f64,
}

/// A heading from the GNSS course (see `Core::course_chord`).
#[derive(Debug, Clone, Copy)]
struct Course {
    /// The chord, ENU (m).
    dp: Vector3<f64>,
    /// Its length in time (s).
    dt: f64,
    /// Its direction, clockwise from north (rad).
    chord: f64,
    /// The heading of travel at its newer fix: `chord` plus half the turn
    /// over it (rad).
    heading: f64,
    /// The sigma of `heading` from the fixes' noise and the turn (rad).
    sigma: f64,
}

/// A fix that may start a GNSS course (see `Core::course_chord`).
#[derive(Debug, Clone, Copy)]
struct CourseFix {
    fix: GnssFix,
    /// `Core::turn` at the fix (rad).
    turn: f64,
    /// The lowest and highest `Core::turn` between the fix before and this
    /// one (rad).
    range: (f64, f64),
    /// The metres per radian at the fix, for the chords ending on later
    /// fixes.
    scale: EnuScale,
}

impl CourseFix {
    fn new(fix: GnssFix, turn: f64, range: (f64, f64)) -> Self {
        let scale = EnuScale::at((fix.lat, fix.lon, fix.h));
        Self {
            fix,
            turn,
            range,
            scale,
        }
    }
}

/// Course checks needed before the mounting check speaks.
const MIN_COURSE_CHECKS: usize = 20;

/// Median |heading - course| above which the mounting check warns (rad).
const MAX_COURSE_MISMATCH: f64 = std::f64::consts::FRAC_PI_4;

/// The nominal state an error-state correction is injected into.
pub(crate) struct Nominal<'a, const N: usize> {
    pub(crate) nav: &'a mut NavState,
    pub(crate) gyro_bias: &'a mut Vector3<f64>,
    pub(crate) accel_bias: &'a mut Vector3<f64>,
    /// Gyro and accelerometer scale factors (21 states; `None` where they
    /// are not carried on, as in the smoother's nodes).
    pub(crate) scale: Option<&'a mut [Vector3<f64>; 2]>,
    /// The odometer scale factor (16 states; `None` where it is not
    /// carried on).
    pub(crate) odo_scale: Option<&'a mut f64>,
}

impl<const N: usize> ErrorInjection<f64, N> for Nominal<'_, N> {
    fn inject(&mut self, dx: &SVector<f64, N>) {
        let lay = InsErrorModel::<N>::LAYOUT;
        let phi = Vector3::new(dx[0], dx[1], dx[2]);
        self.nav.q_nb = quat_from_rotvec(&phi) * self.nav.q_nb;
        self.nav.vel -= Vector3::new(dx[3], dx[4], dx[5]);
        self.nav.lat -= dx[6];
        self.nav.lon -= dx[7];
        self.nav.h -= dx[8];
        let mut g = dx.fixed_rows::<3>(lay.gyro_gm).into_owned();
        if let Some(g0) = lay.gyro_const {
            g += dx.fixed_rows::<3>(g0);
        }
        *self.gyro_bias += g;
        *self.accel_bias += dx.fixed_rows::<3>(lay.accel_gm);
        if let Some(s) = self.scale.as_deref_mut() {
            if let Some(gs) = lay.gyro_scale {
                s[0] += dx.fixed_rows::<3>(gs);
            }
            if let Some(a) = lay.accel_scale {
                s[1] += dx.fixed_rows::<3>(a);
            }
        }
        if let (Some(k), Some(s)) = (lay.odo_scale, self.odo_scale.as_deref_mut()) {
            *s += dx[k];
        }
    }
}

/// The navigator's filter backend: [`Simd`]'s kernels for the propagation,
/// the gain and the posterior (the error model's structured propagation
/// runs on them already) and for the commit of each covariance (after the
/// finiteness check, a copy of the lower triangle over the upper one, in
/// 4 x 4 blocks). The FMA tiers give the same bits on every AVX2 or AVX-512
/// CPU; the portable tier rounds differently in the last bits. Against
/// the reference [`kestrel_estimate::Nalgebra`] products it had before:
/// drive_0708, all RTK epochs, the filter alone 81 -> 75 ms (AMD EPYC, 2
/// cores), the simulated constraint study (6 runs) 12.2 -> 10.5 s, results
/// equal to 1e-12 m.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct NavBackend;

impl Backend<f64> for NavBackend {
    fn propagate<const N: usize>(
        &mut self,
        p: &mut SMatrix<f64, N, N>,
        phi: &SMatrix<f64, N, N>,
        q: &SMatrix<f64, N, N>,
    ) {
        Simd.propagate(p, phi, q)
    }

    fn gain<const N: usize, const M: usize>(
        &mut self,
        p: &SMatrix<f64, N, N>,
        h: &SMatrix<f64, M, N>,
        r: &SMatrix<f64, M, M>,
        out: &mut Gain<f64, N, M>,
    ) -> Result<(), EstimateError> {
        Simd.gain(p, h, r, out)
    }

    fn posterior<const N: usize, const M: usize>(
        &mut self,
        p: &mut SMatrix<f64, N, N>,
        h: &SMatrix<f64, M, N>,
        r: &SMatrix<f64, M, M>,
        g: &Gain<f64, N, M>,
        form: CovarianceForm,
    ) -> Result<(), EstimateError> {
        Simd.posterior(p, h, r, g, form)
    }

    fn commit_lower<const N: usize>(
        &mut self,
        dst: &mut SMatrix<f64, N, N>,
        src: &SMatrix<f64, N, N>,
    ) -> bool {
        Simd.commit_lower(dst, src)
    }
}

/// The horizontal velocity while the heading is unknown: a random walk
/// instead of the strapdown's.
///
/// With the heading wrong by an unknown `d_psi`, the strapdown puts every
/// horizontal velocity increment `d` in a direction `d_psi` off; over a
/// turn-free stretch the velocity it builds is `R(d_psi) D` for the sum `D`
/// of the increments, which is as wrong as it is large (a walker's device
/// swinging and a car pulling away alike). The error-state model covers
/// `d_psi` only to first order, and a filter that believes it puts the
/// mis-rotated accelerations into tilt, biases and the velocity. Here the
/// horizontal increments are left out of the nominal velocity altogether:
/// the velocity is held constant in the body's turning frame (turned by the
/// gyros' heading change at every step, which needs no absolute heading: a
/// vehicle's or a walker's velocity stays put in its body), the horizontal
/// velocity and position errors are decoupled from the other states
/// ([`CvMasked`]), and the velocity is driven by noise as large as what was
/// left out: per propagation, half of (the sum of the increments' squares,
/// plus the growth of `|D|^2` since the last GNSS fix, for a coherent
/// acceleration, after taking off what a constant speed turned by the
/// gyros explains and what the INS's own tilt and bias errors build; a
/// direction uniform over the circle puts half of a squared length on each
/// axis). The GNSS
/// fixes then carry the horizontal solution until the heading is found,
/// and the velocity they gave stays when it is (it is not rotated).
///
/// drive_0708, 3 s + 2 m: without the turn the car park's 150 deg bend
/// left the constant velocity 14 m off between fixes (E / N RMS 2.59 /
/// 2.31 m); with it 2.51 / 2.11 m, and 2.53 / 2.06 m with the turn also
/// taken out of the noise. The simulated pedestrian (20 seeds): 1.78 / 1.75
/// m, and 1.77 / 1.74 m with the turn taken out of the noise.
#[derive(Debug, Clone, Copy, Default)]
struct CvChannel {
    /// Sum of the horizontal increments since the last fix (m/s).
    sum: Vector2<f64>,
    /// Sum of the increments' squares since the last propagation.
    sq: f64,
    /// Time since the last fix (s).
    since_fix: f64,
    /// The gyros' clockwise heading change since the last fix (rad).
    turn_since_fix: f64,
    /// The gyros' clockwise heading change since the last propagation (rad).
    rot: f64,
    /// Whether the platform has moved since the start (the channel is
    /// engaged from then on; standing, the strapdown's velocity is right
    /// whatever the heading, and its drift tells the tilt).
    engaged: bool,
    /// The coherent excess at the last propagation (m^2/s^2).
    excess_prev: f64,
}

impl CvChannel {
    fn push(&mut self, dv: Vector2<f64>, dt: f64) {
        self.sum += dv;
        self.since_fix += dt;
        self.sq += dv.norm_squared();
    }

    /// A GNSS fix: the coherent sum restarts.
    fn fix(&mut self) {
        self.sum = Vector2::zeros();
        self.since_fix = 0.0;
        self.turn_since_fix = 0.0;
        self.excess_prev = 0.0;
    }

    /// The velocity noise variance per horizontal axis since the last
    /// call (m^2/s^2) at horizontal speed `speed` (m/s), `sigma_a` the
    /// standard deviation of the INS's own horizontal acceleration error
    /// (tilt and bias; m/s^2).
    fn take_noise(&mut self, speed: f64, sigma_a: f64) -> f64 {
        // A constant speed turned by the gyros' turn since the fix changes
        // the velocity by 2 |v| sin(turn / 2) in some direction: as much of
        // the sum is explained whatever the body's direction of travel
        // (walk_0827, 3 s + 2 m seeds 1-3: E / N 2.05-2.46 / 2.00-2.40 m
        // without, 1.78-2.06 / 1.68-1.97 m with it).
        let turned = 2.0 * speed * (0.5 * self.turn_since_fix).sin().abs();
        let s2 = (self.sum.norm() - turned).max(0.0).powi(2);
        // The part of |D|^2 beyond twice what the INS's own acceleration
        // error builds over the time since the fix is taken for motion
        // (the simulated slow rover, whose sum is its tilt error's: 2.25 /
        // 2.23 m with all of it counted, 1.37 / 1.57 m with this).
        let excess = (s2 - (CV_ERROR_SIGMAS * self.since_fix * sigma_a).powi(2)).max(0.0);
        let coherent = (excess - self.excess_prev).max(0.0);
        self.excess_prev = self.excess_prev.max(excess);
        let q = 0.5 * (self.sq + coherent);
        self.sq = 0.0;
        q
    }
}

/// How many standard deviations of the INS's own horizontal acceleration
/// error (tilt times gravity, accelerometer bias) over the time since the
/// last fix the constant-velocity channel's coherent sum may reach before
/// the rest is taken for motion.
const CV_ERROR_SIGMAS: f64 = 2.0;

/// The horizontal velocity and position error states (east, north;
/// latitude, longitude).
const CV_STATES: [usize; 4] = [3, 4, 6, 7];

/// An INS error model with the horizontal velocity and position errors
/// decoupled from all other states and the velocity driven by white noise of
/// variance `q` per axis over the interval ([`CvChannel`]).
struct CvMasked<'a, const N: usize> {
    inner: &'a InsErrorModel<N>,
    q: f64,
    /// The clockwise heading change over the interval (rad): the
    /// horizontal velocity and its error turn with it.
    rot: f64,
}

/// `v` (east, north) turned clockwise by `dpsi` (rad): the velocity of a
/// course `chi` becomes that of `chi + dpsi`.
fn rotate_heading(dpsi: f64, v: Vector2<f64>) -> Vector2<f64> {
    heading_rotation(dpsi) * v
}

/// The matrix of [`rotate_heading`] (east, north).
fn heading_rotation(dpsi: f64) -> nalgebra::Matrix2<f64> {
    let (s, c) = dpsi.sin_cos();
    nalgebra::Matrix2::new(c, s, -s, c)
}

impl<const N: usize> CvMasked<'_, N> {
    /// Zero the covariance between the horizontal velocity and position
    /// errors and all other states.
    fn decouple(m: &mut SMatrix<f64, N, N>) {
        for i in CV_STATES {
            for j in (0..N).filter(|j| !CV_STATES.contains(j)) {
                m[(i, j)] = 0.0;
                m[(j, i)] = 0.0;
            }
        }
    }
}

impl<const N: usize> ProcessModel<f64, N> for CvMasked<'_, N> {
    fn transition(&self, x: &SVector<f64, N>, dt: f64) -> SMatrix<f64, N, N> {
        let mut phi = self.inner.transition(x, dt);
        Self::decouple(&mut phi);
        let vv = heading_rotation(self.rot) * phi.fixed_view::<2, 2>(3, 3);
        phi.fixed_view_mut::<2, 2>(3, 3).copy_from(&vv);
        phi
    }

    fn noise(&self, x: &SVector<f64, N>, dt: f64) -> SMatrix<f64, N, N> {
        let mut q = self.inner.noise(x, dt);
        Self::decouple(&mut q);
        for i in CV_STATES {
            for j in CV_STATES {
                q[(i, j)] = 0.0;
            }
        }
        q[(3, 3)] = self.q;
        q[(4, 4)] = self.q;
        q
    }
}

/// The heading row and column of the covariance `pm` restarted with
/// standard deviation `sigma` (rad), uncorrelated with the other states.
fn restart_heading_row<const N: usize>(pm: &mut SMatrix<f64, N, N>, sigma: f64) {
    for j in 0..N {
        pm[(2, j)] = 0.0;
        pm[(j, 2)] = 0.0;
    }
    pm[(2, 2)] = sigma * sigma;
}

/// What initialisation hands to the filter loop.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Start {
    /// The nominal state at the start sample.
    pub(crate) nav: NavState,
    /// Gyro bias estimate (rad/s).
    pub(crate) gyro_bias: Vector3<f64>,
    /// Accelerometer bias estimate (m/s^2, body) and, from a static start,
    /// the body's up direction with the sigma of the bias along it (the
    /// horizontal parts keep the set-up's sigma).
    pub(crate) accel_bias: Vector3<f64>,
    pub(crate) accel_up: Option<(Vector3<f64>, f64)>,
    /// Position sigma per ENU axis (m): the set-up's, or the sigma of the
    /// fix the start was taken from where that is larger.
    pub(crate) pos_sigma: Vector3<f64>,
    /// Whether the heading of `nav` is known.
    pub(crate) heading_known: bool,
    /// Level (roll, pitch) sigma to start with (rad).
    pub(crate) level_sigma: f64,
    /// Velocity sigma to start with (m/s).
    pub(crate) vel_sigma: f64,
}

/// The running filter over `N` error states.
pub(crate) struct Core<const N: usize> {
    cfg: IntegratorConfig,
    /// `cfg.gate`'s thresholds for position (3) and position-velocity (6)
    /// fixes, computed once (a probability gate's quantile is iterative).
    gate_thresholds: [Option<f64>; 2],
    kf: ErrorStateFilter<f64, N, NavBackend>,
    ins: Strapdown,
    pre: Vec<Box<dyn SignalFilter<f64> + Send>>,
    gyro_bias: Vector3<f64>,
    accel_bias: Vector3<f64>,
    /// Gyro and accelerometer scale-factor estimates (21 states; zero for
    /// the others).
    scale: [Vector3<f64>; 2],
    /// The odometer scale-factor estimate (estimated with 16 states; the
    /// configured one for the others).
    odo_scale: f64,
    /// Wheel-speed readings not yet applied, in time order.
    odo_queue: VecDeque<crate::odometer::WheelSpeed>,
    /// Whether any reading arrived.
    odo_seen: bool,
    /// Odometer updates: applied, rejected by the gate, skipped.
    pub(crate) odo: (usize, usize, usize),
    /// Whether each of the latest odometer updates was rejected.
    odo_recent: Rejections,
    /// Whether the odometer warning was given.
    odo_warned: bool,
    pub(crate) heading_known: bool,
    /// While the heading is unknown and the set-up asks for it: the
    /// horizontal velocity is held constant (see [`CvChannel`]).
    cv: Option<CvChannel>,
    /// The standstill detector that engages it.
    cv_still: Option<crate::alignment::StandstillDetector>,
    /// See [`heading_change`](Self::heading_change).
    heading_steps: Option<f64>,
    /// Heading sigma reported while the heading is unknown (rad).
    pub(crate) unknown_heading_sigma: f64,
    /// While a heading gyro is stuck: the last course taken, `(t, course)`
    /// at its chord's middle, for the course rate that stands in for it.
    /// (And the course's sigma.)
    stuck_course: Option<(f64, f64, f64)>,
    /// While a heading from a short course is refined by longer ones (see
    /// `HeadingConfig::course_settle_s`).
    course_wait: Option<CourseWait>,
    /// The heading came from the GNSS course: later courses refine it again
    /// whenever the filter's heading has drifted past their noise (see
    /// `rearm_course`), with the time of the last refinement (s).
    course_heading: Option<f64>,
    prev: ImuSample,
    /// Nominal sample period (s).
    period: f64,
    /// Gaps mechanized as they were: count, and the longest `(length, t)`.
    gaps: (usize, f64, f64),
    pending_dt: f64,
    steps_since: usize,
    /// Recent fixes (newest last) within the course window, each with
    /// [`turn`](Self::turn) at its time and its range since the fix before.
    recent: VecDeque<CourseFix>,
    /// Clockwise heading change the gyros measured since the start (rad):
    /// a chord's turn is the difference between its fixes' values.
    turn: f64,
    /// The lowest and highest [`turn`](Self::turn) since the newest entry
    /// of `recent`.
    turn_range: (f64, f64),
    /// Whether a heading gyro was stuck at the previous sample.
    heading_gyro_was_stuck: bool,
    queue: VecDeque<GnssFix>,
    sm: Option<Smoother<N>>,
    /// Heading minus GNSS course (rad) at the fixes where a course was
    /// measurable after the heading was set.
    course_diffs: Vec<f64>,
    /// Consecutive fixes the gate rejected.
    rejections: usize,
    /// The next update is a re-acquisition: no gate.
    force_next: bool,
    /// Time of the first rejected fix, and the largest rejected NIS.
    first_rejection: Option<f64>,
    max_rejected_nis: f64,
    /// Spike, saturation and stuck-channel checks of the raw samples.
    faults: FaultDetector,
    /// Windowed NIS and 3-sigma residual monitor.
    pub(crate) consistency: Monitor,
    /// Running mean NIS per degree of freedom of the accepted fixes (the
    /// gate's scale; starts at 1).
    nis_level: f64,
    /// Non-holonomic constraint: updates applied, rejected by its gate,
    /// skipped (slow or turning).
    pub(crate) nhc: (usize, usize, usize),
    /// Time to the next constraint update (s).
    nhc_due: f64,
    /// With ZUPT: the standstill detector on the raw samples.
    standstill: Option<crate::alignment::StandstillDetector>,
    /// Time to the next ZUPT (s).
    zupt_due: f64,
    /// ZUPTs applied, rejected.
    pub(crate) zupt: (usize, usize),
    /// Time to the next ZARU (s).
    zaru_due: f64,
    /// With ZARU: the raw gyro samples at rest since the last block was
    /// closed.
    zaru_block: RateBlock,
    /// Closed blocks waiting for a detector window of rest after them:
    /// (end time, mean rate, its sigma).
    zaru_queue: VecDeque<(f64, Vector3<f64>, Vector3<f64>)>,
    /// ZARUs applied, rejected.
    pub(crate) zaru: (usize, usize),
    /// How long the standstill detector has said "still" (s).
    still_for: f64,
    /// Whether each of the latest constraint updates was rejected.
    nhc_recent: Rejections,
    /// With NHC: the lateral velocity the IMU alone builds up (a skid).
    slip: Option<crate::constraints::SlipMonitor>,
    /// The constraint is suspended until this time (s).
    nhc_suspended_until: f64,
    /// Times it was suspended.
    pub(crate) nhc_suspensions: usize,
    /// Running mean GNSS NIS per degree of freedom (the NHC's watchdog).
    gnss_nis_ema: f64,
    /// Suspensions of the NHC by the GNSS watchdog.
    nhc_gnss_suspensions: usize,
    /// When the heading was found in flight (s; minus infinity when it was
    /// known from the start).
    heading_found_at: f64,
    /// With `adaptive_gnss_sigma`: the factor on the fixes' variances (set
    /// at the first fix).
    pub(crate) r_scale: Option<f64>,
    /// The Gaussian-sum yaw estimator, while the heading is unknown.
    yaw: Option<YawEstimator>,
    pub(crate) gnss_updates: usize,
    pub(crate) gnss_rejected: usize,
    pub(crate) imu_samples: usize,
    pub(crate) pv_covariance: Vec<(f64, NavState, SMatrix<f64, 6, 6>)>,
    last_record: Option<SolutionRecord>,
}

impl<const N: usize> Core<N> {
    /// The filter at `start` (the raw IMU sample the nominal state refers to).
    pub(crate) fn new(
        cfg: &IntegratorConfig,
        st: &Start,
        raw0: &ImuSample,
        fs: f64,
        last_fix: Option<GnssFix>,
    ) -> Result<Self, NavError> {
        let lay = InsErrorModel::<N>::LAYOUT;
        // The constant-velocity channel while the heading is unknown (not
        // in an INS-only run: no fix would carry it), engaged by a
        // standstill detector of its own.
        let cv_on =
            !st.heading_known && cfg.heading.constant_velocity_while_unknown && !cfg.ins_only;
        let detector = || crate::alignment::StandstillDetector::new(cfg.zupt.standstill, fs);
        let mut pre: Vec<Box<dyn SignalFilter<f64> + Send>> = (0..6)
            .map(|_| cfg.prefilter.build::<f64>(fs))
            .collect::<Result<_, _>>()?;
        // Initial covariance.
        let s = &cfg.sigma;
        let (rm, rn) = radii(st.nav.lat);
        let mut d = SVector::<f64, N>::zeros();
        d[0] = st.level_sigma.powi(2);
        d[1] = st.level_sigma.powi(2);
        // An unknown heading is not estimated from position fixes (the EKF
        // would chase noise through a huge, nonlinear uncertainty): the
        // filter keeps a small sigma internally until the course or the yaw
        // estimator sets the heading, and the solution reports the honest one.
        d[2] = s.heading.powi(2);
        for i in 3..6 {
            d[i] = st.vel_sigma.powi(2);
        }
        let ps = st.pos_sigma;
        d[6] = (ps[1] / (rm + st.nav.h)).powi(2);
        d[7] = (ps[0] / ((rn + st.nav.h) * st.nav.lat.cos())).powi(2);
        d[8] = ps[2].powi(2);
        for i in 0..3 {
            d[lay.gyro_gm + i] = if lay.gyro_const.is_some() {
                cfg.noise.gyro_gm.0.powi(2).max(1e-20)
            } else {
                s.gyro_bias.powi(2)
            };
            if let Some(g0) = lay.gyro_const {
                d[g0 + i] = s.gyro_bias.powi(2);
            }
            d[lay.accel_gm + i] = s.accel_bias.powi(2);
            // Scale factors start at their Gauss-Markov sigma.
            if let Some(gs) = lay.gyro_scale {
                d[gs + i] = cfg.noise.gyro_scale_gm.0.powi(2).max(1e-20);
            }
            if let Some(a) = lay.accel_scale {
                d[a + i] = cfg.noise.accel_scale_gm.0.powi(2).max(1e-20);
            }
        }
        if let Some(k) = lay.odo_scale {
            d[k] = cfg.odometer.scale_sigma.powi(2);
        }
        let mut p0 = SMatrix::from_diagonal(&d);
        if let Some((u, sigma)) = st.accel_up {
            // Along up the static start measured the bias: sigma^2 u u^T
            // there, the set-up's sigma across. With scale-factor states
            // what it measured is the bias plus g times the scale error
            // along up, which the filter splits: the scale's sigma times g
            // is added.
            let sigma = match lay.accel_scale {
                Some(_) => sigma.hypot(
                    crate::earth::gravity(st.nav.lat, st.nav.h) * cfg.noise.accel_scale_gm.0,
                ),
                None => sigma,
            };
            let a = lay.accel_gm;
            let block = (Matrix3::identity() - u * u.transpose()) * s.accel_bias.powi(2)
                + u * u.transpose() * sigma.powi(2);
            p0.fixed_view_mut::<3, 3>(a, a).copy_from(&block);
        }
        let kf = ErrorStateFilter::with_backend(p0, NavBackend)
            .map_err(|e| NavError::Filter {
                t: st.nav.t,
                source: e,
            })?
            .with_gate(cfg.gate);
        for (i, f) in pre.iter_mut().enumerate() {
            let x0 = if i < 3 {
                raw0.gyro[i]
            } else {
                raw0.accel[i - 3]
            };
            f.settle(x0);
        }
        let gyro_bias = st.gyro_bias;
        let accel_bias = st.accel_bias;
        let prev = compensate(
            raw0,
            &mut pre,
            &gyro_bias,
            &accel_bias,
            &[Vector3::zeros(); 2],
        );
        let ins = Strapdown::new(st.nav);
        let mut core = Self {
            cfg: cfg.clone(),
            kf,
            ins,
            pre,
            gyro_bias,
            accel_bias,
            scale: [Vector3::zeros(); 2],
            odo_scale: cfg.odometer.scale,
            odo_queue: VecDeque::new(),
            odo_seen: false,
            odo: (0, 0, 0),
            odo_recent: Rejections::default(),
            odo_warned: false,
            heading_known: st.heading_known,
            unknown_heading_sigma: UNKNOWN_HEADING_SIGMA,
            cv: cv_on.then(CvChannel::default),
            heading_steps: (!st.heading_known).then_some(0.0),
            cv_still: cv_on.then(detector).transpose()?,
            stuck_course: None,
            course_wait: None,
            course_heading: None,
            prev,
            period: 1.0 / fs,
            gaps: (0, 0.0, 0.0),
            pending_dt: 0.0,
            steps_since: 0,
            recent: last_fix
                .into_iter()
                .map(|fix| CourseFix::new(fix, 0.0, (0.0, 0.0)))
                .collect(),
            turn: 0.0,
            turn_range: (0.0, 0.0),
            heading_gyro_was_stuck: false,
            queue: VecDeque::new(),
            sm: cfg.smooth.then(|| Smoother::new(st.heading_known)),
            yaw: None,
            rejections: 0,
            force_next: false,
            first_rejection: None,
            max_rejected_nis: 0.0,
            consistency: Monitor::new(cfg.consistency),
            faults: FaultDetector::new(cfg.imu_faults),
            nis_level: 1.0,
            gate_thresholds: [cfg.gate.threshold(3), cfg.gate.threshold(6)],
            r_scale: None,
            nhc: (0, 0, 0),
            nhc_due: 0.0,
            standstill: (cfg.zupt.enabled || cfg.zaru.enabled)
                .then(detector)
                .transpose()?,
            zupt_due: 0.0,
            zupt: (0, 0),
            zaru_due: 0.0,
            zaru_block: RateBlock::default(),
            zaru_queue: VecDeque::new(),
            zaru: (0, 0),
            still_for: 0.0,
            nhc_recent: Rejections::default(),
            slip: (cfg.nhc.enabled && cfg.nhc.slip_monitor)
                .then(|| crate::constraints::SlipMonitor::new(&cfg.nhc)),
            nhc_suspended_until: f64::NEG_INFINITY,
            nhc_suspensions: 0,
            gnss_nis_ema: 1.0,
            nhc_gnss_suspensions: 0,
            heading_found_at: f64::NEG_INFINITY,
            course_diffs: Vec::new(),
            gnss_updates: 0,
            gnss_rejected: 0,
            imu_samples: 0,
            pv_covariance: Vec::new(),
            last_record: None,
        };
        if !st.heading_known && cfg.heading.yaw_estimator {
            let (r, p, _) = st.nav.euler();
            core.yaw = Some(YawEstimator::new(cfg.heading.yaw, r, p)?);
        }
        core.open_smoother_node();
        Ok(core)
    }

    /// With smoothing: a smoother node at the current corrected state.
    fn open_smoother_node(&mut self) {
        if let Some(sm) = &mut self.sm {
            sm.start(
                self.ins.state(),
                &self.gyro_bias,
                &self.accel_bias,
                self.kf.covariance(),
            );
        }
    }

    /// The change of the nominal heading (rad, clockwise) over every
    /// strapdown step since the start, Earth and transport rate included:
    /// with no filter correction of the heading and no heading set, the
    /// heading now less this is the heading the start had; `None` once a
    /// data gap was bridged or a heading gyro was stuck or taken back (the
    /// sum no longer says how the heading turned), and from the sample after
    /// the heading became known (nothing asks for it then; not summed on
    /// every step of a run that knows its heading).
    pub(crate) fn heading_change(&self) -> Option<f64> {
        self.heading_steps
    }

    /// The refinement of a heading from a short GNSS course still running
    /// (see `refine_course`), with [`turn`](Self::turn) now.
    pub(crate) fn course_refinement(&self) -> Option<(CourseWait, f64)> {
        self.course_wait.map(|w| (w, self.turn))
    }

    /// When the heading was last taken or refined from the GNSS course, if
    /// it came from the course (see `rearm_course`).
    pub(crate) fn course_heading(&self) -> Option<f64> {
        self.course_heading
    }

    /// When the heading was found in flight (s; minus infinity when known
    /// from the start).
    pub(crate) fn heading_found_at(&self) -> f64 {
        self.heading_found_at
    }

    /// Go on with another core's [`heading_found_at`](Self::heading_found_at).
    pub(crate) fn continue_heading_found_at(&mut self, t: f64) {
        self.heading_found_at = t;
    }

    /// Go on with another core's [`course_heading`](Self::course_heading).
    pub(crate) fn continue_course_heading(&mut self, t: Option<f64>) {
        self.course_heading = t;
    }

    /// Go on with another core's [`course_refinement`](Self::course_refinement)
    /// (the second pass over the same inputs), its turns moved onto this
    /// core's.
    pub(crate) fn continue_course_refinement(&mut self, wait: Option<(CourseWait, f64)>) {
        self.course_wait = wait.map(|(mut w, turn)| {
            w.best.turn += self.turn - turn;
            if let Some(c) = &mut w.candidate {
                c.turn += self.turn - turn;
            }
            w
        });
    }

    /// Restart the heading row of the covariance with standard deviation
    /// `sigma` (rad), uncorrelated with the other states.
    pub(crate) fn set_heading_sigma(&mut self, sigma: f64, t: f64) -> Result<(), NavError> {
        let mut pm = *self.kf.covariance();
        restart_heading_row(&mut pm, sigma);
        self.kf
            .set_covariance(pm)
            .map_err(|e| NavError::Filter { t, source: e })
    }

    pub(crate) fn state(&self) -> &NavState {
        self.ins.state()
    }

    /// The current error-state covariance.
    pub(crate) fn covariance(&self) -> &SMatrix<f64, N, N> {
        self.kf.covariance()
    }

    /// The record of the latest IMU sample.
    pub(crate) fn last_record(&self) -> Option<&SolutionRecord> {
        self.last_record.as_ref()
    }

    /// Time of the latest IMU sample processed.
    pub(crate) fn time(&self) -> f64 {
        self.prev.t
    }

    /// Queue a fix; it is applied when the IMU sample whose interval holds
    /// its time arrives.
    pub(crate) fn queue_fix(&mut self, fix: GnssFix) {
        self.queue.push_back(fix);
    }

    /// `fix` with the sigmas the filter uses: with `adaptive_gnss_sigma`,
    /// the fix's scaled by the running factor estimated from the innovations
    /// (started from a conservative prior, the fix's sigma as
    /// [`UNKNOWN_GNSS_SIGMA`], then driven down by the innovations); else
    /// the fix as it is.
    fn with_estimated_sigma(&mut self, fix: &GnssFix) -> GnssFix {
        if !self.cfg.adaptive_gnss_sigma {
            return *fix;
        }
        if self.r_scale.is_none() {
            let s = fix.sigma.max().max(1e-9);
            self.r_scale = Some((UNKNOWN_GNSS_SIGMA / s).powi(2).max(1.0));
        }
        let k = self.r_scale.unwrap_or(1.0).sqrt();
        GnssFix {
            sigma: fix.sigma * k,
            sigma_vel: fix.sigma_vel * k,
            ..*fix
        }
    }

    /// Use the heading `yaw` (rad) with standard deviation `sigma` from now
    /// on: rotate the attitude and the horizontal velocity by the heading
    /// change and restart the heading rows of `P` (a reset that the smoother
    /// treats as the end of a segment; `fix` is the epoch at which it
    /// happens, `a`, `cur` its IMU interval).
    pub(crate) fn set_heading(
        &mut self,
        yaw: f64,
        sigma: f64,
        fix: &GnssFix,
        ctx: (&ImuIncrement, &ImuSample),
    ) -> Result<(), NavError> {
        self.reset_heading(yaw, sigma, fix, ctx, true)
    }

    /// [`set_heading`](Self::set_heading); with `new` false, a refinement of
    /// a heading the filter has been using: the velocity, held by the fixes
    /// meanwhile, is neither turned nor reopened.
    fn reset_heading(
        &mut self,
        yaw: f64,
        sigma: f64,
        fix: &GnssFix,
        (a, cur): (&ImuIncrement, &ImuSample),
        new: bool,
    ) -> Result<(), NavError> {
        let t = fix.t;
        if self.sm.is_some() {
            // The smoother's segment ends on this fix's update at the old
            // heading (computed on a copy): a consistent, filtered last node,
            // with the sigmas the real update uses.
            let fix = &self.with_estimated_sigma(fix);
            let mut kf = self.kf.clone();
            let mut nav = *self.ins.state();
            let (mut gb, mut ab) = (self.gyro_bias, self.accel_bias);
            let gate = self.gate(fix);
            let dx = gnss_update(
                &mut kf, &mut nav, &mut gb, &mut ab, None, None, &self.cfg, gate, fix, a, cur,
            )?
            .dx;
            if let Some(sm) = &mut self.sm {
                if let Some(dx) = dx {
                    sm.record_injection(&dx);
                }
                sm.break_segment(&nav, &gb, &ab, kf.covariance(), true);
            }
        }
        let mut nav = *self.ins.state();
        let (r, p, y_old) = euler_from_quat(&nav.q_nb);
        nav.q_nb = quat_from_euler(r, p, yaw);
        // The velocity was mechanized with the old heading; the
        // constant-velocity channel's is the GNSS's and stays.
        let was_cv = self.cv.take().is_some_and(|c| c.engaged) || !new;
        self.cv_still = None;
        if !was_cv {
            let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -(yaw - y_old));
            nav.vel = rot * nav.vel;
        }
        self.ins.set_state(nav);
        let mut pm = *self.kf.covariance();
        restart_heading_row(&mut pm, sigma);
        if !was_cv {
            for j in 3..5 {
                pm[(j, j)] = pm[(j, j)].max(1.0);
            }
        }
        self.kf
            .set_covariance(pm)
            .map_err(|e| NavError::Filter { t, source: e })?;
        self.heading_known = true;
        if new {
            self.heading_found_at = t;
        }
        self.course_wait = None;
        self.yaw = None;
        Ok(())
    }

    fn linearization(&self, inc: &ImuIncrement) -> Linearization {
        let n = self.ins.state();
        let c = n.q_nb.to_rotation_matrix().into_inner();
        // Mid-interval specific force (with the rotational compensation).
        let dv = inc.dv + inc.dtheta.cross(&inc.dv) * 0.5;
        let f_b = if inc.dt > 0.0 {
            dv / inc.dt
        } else {
            Vector3::zeros()
        };
        Linearization {
            lat: n.lat,
            h: n.h,
            vel: n.vel,
            c_bn: c,
            f_n: c * f_b,
            omega_b: if inc.dt > 0.0 {
                inc.dtheta / inc.dt
            } else {
                Vector3::zeros()
            },
        }
    }

    fn propagate(&mut self, inc: &ImuIncrement, t: f64) -> Result<(), NavError> {
        let m = InsErrorModel::<N>::new(
            self.linearization(inc),
            self.cfg.noise,
            self.cfg.discretization,
        );
        if let Some(cv) = self.cv.as_mut().filter(|c| c.engaged) {
            let p = self.kf.covariance();
            let g = crate::earth::gravity(self.ins.state().lat, self.ins.state().h);
            let ab = InsErrorModel::<N>::LAYOUT.accel_gm;
            let sigma_a = (g * g * p[(0, 0)].max(p[(1, 1)]) + p[(ab, ab)].max(p[(ab + 1, ab + 1)]))
                .max(0.0)
                .sqrt();
            let v = self.ins.state().vel;
            let q = cv.take_noise(v[0].hypot(v[1]), sigma_a);
            let m = CvMasked {
                inner: &m,
                q,
                rot: cv.rot,
            };
            cv.rot = 0.0;
            if let Some(sm) = &mut self.sm {
                sm.accumulate(&m.transition(&SVector::zeros(), self.pending_dt));
            }
            self.decouple_cv(t)?;
            self.kf
                .predict(&m, self.pending_dt)
                .map_err(|e| NavError::Filter { t, source: e })?;
            self.pending_dt = 0.0;
            self.steps_since = 0;
            return Ok(());
        }
        if let Some(sm) = &mut self.sm {
            sm.accumulate(&m.transition(&SVector::zeros(), self.pending_dt));
        }
        self.kf
            .predict(&m, self.pending_dt)
            .map_err(|e| NavError::Filter { t, source: e })?;
        self.pending_dt = 0.0;
        self.steps_since = 0;
        Ok(())
    }

    /// Zero the covariance between the constant-velocity channel's states
    /// and all others (see [`CvMasked::decouple`]); `t` for the error.
    fn decouple_cv(&mut self, t: f64) -> Result<(), NavError> {
        let mut pm = *self.kf.covariance();
        CvMasked::<N>::decouple(&mut pm);
        self.kf
            .set_covariance(pm)
            .map_err(|e| NavError::Filter { t, source: e })
    }

    /// One strapdown step over `inc`, with what watches it: the gyros' turn,
    /// the slip monitor, the yaw estimator and the constant-velocity channel
    /// while the heading is unknown.
    fn mechanize(&mut self, inc: &ImuIncrement) {
        let before = *self.ins.state();
        // Clockwise heading change of the step (the rotation about up is
        // its negative).
        let dpsi = -(before.q_nb * inc.dtheta)[2];
        self.add_turn(dpsi);
        self.ins.step(inc);
        if let Some(h) = &mut self.heading_steps {
            *h += wrap_pi(
                euler_from_quat(&self.ins.state().q_nb).2 - euler_from_quat(&before.q_nb).2,
            );
        }
        if let Some(m) = &mut self.slip {
            m.push(&before, self.ins.state());
        }
        if let Some(y) = &mut self.yaw {
            y.push_imu(inc);
        }
        if let Some(cv) = self.cv.as_mut().filter(|c| c.engaged) {
            let mut after = *self.ins.state();
            let dv = Vector2::new(after.vel[0] - before.vel[0], after.vel[1] - before.vel[1]);
            if dv.iter().all(|v| v.is_finite()) {
                let v = rotate_heading(dpsi, Vector2::new(before.vel[0], before.vel[1]));
                after.vel[0] = v[0];
                after.vel[1] = v[1];
                cv.rot += dpsi;
                self.ins.set_state(after);
                cv.turn_since_fix += dpsi;
                cv.push(dv, inc.dt);
            }
        }
    }

    /// Process one raw IMU sample (later than the previous one): apply the
    /// queued fixes inside its interval, then mechanize to its time.
    /// Events go to `events`.
    pub(crate) fn push_imu(
        &mut self,
        raw: &ImuSample,
        events: &mut Vec<NavEvent>,
    ) -> Result<SolutionRecord, NavError> {
        let step = raw.t - self.prev.t;
        if self.heading_gyro_stuck()
            && let Some(rate) = self.travel_turn_rate()
        {
            self.set_stuck_heading_rate(rate);
        }
        let mut found = Vec::new();
        let checked = self.faults.check(raw, self.period, &mut found);
        for message in found {
            events.push(NavEvent::Warning { t: raw.t, message });
        }
        let raw = &checked.sample;
        let stuck = self.heading_gyro_stuck();
        if stuck || self.heading_known {
            // A stuck gyro's turn is made up; and once the heading has been
            // known over a whole sample the second pass has been decided.
            self.heading_steps = None;
        }
        if stuck {
            self.course_wait = None;
        } else {
            self.stuck_course = None;
        }
        if self.heading_gyro_was_stuck && !stuck {
            // The turn recorded with the fixes spans the stuck time: no
            // chord reaches back across it.
            self.recent.clear();
        }
        self.heading_gyro_was_stuck = stuck;
        if self.heading_known && self.heading_gyro_stuck() {
            // The gyro no longer measures the turns: the heading comes from
            // the GNSS course at every fix that gives one, until it recovers.
            self.heading_known = false;
            self.unknown_heading_sigma = UNKNOWN_HEADING_SIGMA;
        }
        if step > self.cfg.imu_faults.gap_reset_s {
            self.bridge_gap(raw, events)?;
        } else if step > self.cfg.imu_faults.gap_periods * self.period {
            self.gaps.0 += 1;
            if step > self.gaps.1 {
                self.gaps = (self.gaps.0, step, raw.t);
            }
        }
        if checked.retro.iter().any(|d| d[0] != 0.0 || d[1] != 0.0) {
            self.remove_stuck_content(&checked.retro, raw)?;
        }
        if let (Some(cv), Some(d)) = (self.cv.as_mut(), self.cv_still.as_mut())
            && !cv.engaged
            && d.push(raw) == Some(false)
        {
            cv.engaged = true;
            self.cv_still = None;
            self.decouple_cv(raw.t)?;
        }
        let cur = compensate(
            raw,
            &mut self.pre,
            &self.gyro_bias,
            &self.accel_bias,
            &self.scale,
        );
        if checked.inflation.iter().any(|v| *v > 0.0) {
            self.inflate(&checked.inflation, raw.t)?;
        }
        let mut inc = ImuIncrement::from_rates(&self.prev, &cur);
        // GNSS epochs inside (prev.t, cur.t]: split the interval at each.
        while !self.cfg.ins_only && self.queue.front().is_some_and(|g| g.t <= cur.t) {
            let Some(fix) = self.queue.pop_front() else {
                break;
            };
            let (a, b) = inc.split(fix.t);
            self.mechanize(&a);
            self.pending_dt += a.dt;
            if self.pending_dt > 0.0 {
                self.propagate(&a, fix.t)?;
            }
            if let Some(sm) = &mut self.sm {
                sm.close(self.kf.covariance());
            }
            if self.heading_known {
                // One course per fix for the refinement and the monitor.
                let chord = self.course_chord(&fix);
                self.refine_course(&fix, chord.as_ref(), (&a, &cur), events)?;
                self.rearm_course(&fix, chord.as_ref());
                self.monitor_course(chord.as_ref());
            } else {
                self.heading_from_course(&fix, (&a, &cur), events)?;
            }
            if !self.heading_known {
                self.heading_from_yaw_estimator(&fix, (&a, &cur), events)?;
            }
            if let Some(cv) = self.cv.as_mut().filter(|c| c.engaged) {
                cv.fix();
            }
            let accepted = self.update(&fix, &a, &cur, events)?;
            self.confirm_course(accepted, fix.t);
            if self.cv.as_ref().is_some_and(|c| c.engaged) {
                // A lever arm ties the fix to the attitude: the update
                // couples what the channel keeps apart, and the smoother's
                // next node must start from the decoupled covariance the
                // filter propagates.
                self.decouple_cv(fix.t)?;
            }
            if accepted {
                // Only fixes the gate accepted may form a course.
                self.recent
                    .push_back(CourseFix::new(fix, self.turn, self.turn_range));
                self.turn_range = (self.turn, self.turn);
                let window = self.cfg.heading.course_window_s;
                while self.recent.len() > 1
                    && self
                        .recent
                        .front()
                        .is_some_and(|g| fix.t - g.fix.t > window)
                {
                    self.recent.pop_front();
                }
            }
            self.open_smoother_node();
            inc = b;
        }
        self.mechanize(&inc);
        self.pending_dt += inc.dt;
        self.steps_since += 1;
        if self.steps_since >= self.cfg.propagate_every && self.pending_dt > 0.0 {
            self.propagate(&inc, cur.t)?;
            if let Some(sm) = &mut self.sm
                && sm.open_nodes() > 0
                && sm.cur.count >= 10
            {
                sm.close(self.kf.covariance());
                self.open_smoother_node();
            }
        }
        if let Some(d) = &mut self.standstill {
            // Standing for min_still_s in a row: the window statistic lags
            // the start of motion by up to a window. A window still by the
            // detector must also show no horizontal acceleration at the INS
            // attitude (a constant acceleration passes the detector).
            let f_bar = (d.push(raw) == Some(true))
                .then(|| d.window_mean_force())
                .flatten();
            let sigma_f = self.cfg.zupt.standstill.accel_sigma / (d.window_len() as f64).sqrt();
            let at_rest = f_bar.is_some_and(|f| {
                let lay = InsErrorModel::<N>::LAYOUT;
                let p = self.kf.covariance();
                let nav = self.ins.state();
                let tilt = p[(0, 0)].max(p[(1, 1)]).max(0.0).sqrt();
                let ba = (0..3)
                    .map(|i| p[(lay.accel_gm + i, lay.accel_gm + i)])
                    .fold(0.0, f64::max)
                    .sqrt();
                crate::constraints::at_rest_by_attitude(
                    &(f - self.accel_bias),
                    &nav.q_nb,
                    crate::earth::gravity(nav.lat, nav.h),
                    sigma_f,
                    tilt,
                    ba,
                    self.cfg.zupt.accel_gate_sigmas,
                )
            });
            if at_rest {
                self.still_for += inc.dt;
            } else {
                self.still_for = 0.0;
            }
            // Not while the heading is unknown: ZUPTs at a walker's stops
            // before the yaw estimator had settled set the heading 25 deg
            // off (simulated pedestrian with stops, seed 4).
            let still = self.still_for >= self.cfg.zupt.min_still_s && self.heading_known;
            self.zupt_due -= inc.dt;
            if self.cfg.zupt.enabled && still && self.zupt_due <= 0.0 {
                self.zupt_due = 1.0 / self.cfg.zupt.rate_hz;
                self.zupt_update(&inc, &cur)?;
            }
            if self.cfg.zaru.enabled {
                self.zaru_step(
                    raw,
                    at_rest && self.slow_enough_for_rest(),
                    still,
                    &inc,
                    &cur,
                )?;
            }
        }
        while let Some(w) = self.odo_queue.front().copied()
            && w.t <= cur.t
        {
            self.odo_queue.pop_front();
            self.odometer_update(&w, &inc, &cur, events)?;
        }
        if self.cfg.nhc.enabled && self.heading_known {
            self.nhc_due -= inc.dt;
            if self.nhc_due <= 0.0 {
                self.nhc_due += 1.0 / self.cfg.nhc.rate_hz;
                if cur.t >= self.nhc_suspended_until {
                    self.nhc_update(&inc, &cur, events)?;
                } else {
                    self.nhc.2 += 1;
                }
            }
        }
        self.prev = cur;
        self.imu_samples += 1;
        let mut rec = record_from::<N>(
            self.ins.state(),
            self.kf.covariance(),
            &self.gyro_bias,
            &self.accel_bias,
            &self.cfg.lever_arm,
        );
        if !self.heading_known {
            rec.sd_att[2] = self.unknown_heading_sigma;
        }
        self.last_record = Some(rec);
        Ok(rec)
    }

    /// Whether the INS speed allows rest: within the ZUPT's `max_speed` of
    /// zero, plus three of the filter's own horizontal velocity sigmas. The
    /// standstill detector also fires, rarely, while cruising smoothly (the
    /// simulated paper vehicle at 15 m/s on its perfect road); but a filter
    /// fed 2 m fixes every 3 s may stop with a speed error of 1.5-2.3 m/s
    /// (sigma 0.5-1.3 m/s), which a fixed 1 m/s limit kept from the ZUPT
    /// for the first 15 s of the stop.
    fn slow_enough_for_rest(&self) -> bool {
        let p = self.kf.covariance();
        let sigma_v = (p[(3, 3)] + p[(4, 4)]).max(0.0).sqrt();
        self.ins.state().vel.norm() <= self.cfg.zupt.max_speed + 3.0 * sigma_v
    }

    /// A zero-velocity update at the current sample (standing still by the
    /// detector), unless the INS moves faster than the ZUPT's limit allows
    /// ([`slow_enough_for_rest`](Self::slow_enough_for_rest)); gated.
    fn zupt_update(&mut self, inc: &ImuIncrement, cur: &ImuSample) -> Result<(), NavError> {
        let c = self.cfg.zupt;
        let nav = *self.ins.state();
        if !self.slow_enough_for_rest() {
            return Ok(());
        }
        let (m, z) = crate::constraints::ZeroVelocity::<N>::new(&nav, c.sigma);
        let accepted = self.constraint_update(&m, &z, inc, cur)?;
        if accepted {
            self.zupt.0 += 1;
        } else {
            self.zupt.1 += 1;
        }
        Ok(())
    }

    /// The ZARU at raw sample `raw`: `rest` when the detector's window and
    /// the acceleration test say rest and the INS is slow enough for it (as
    /// the ZUPT: the detector also fires, rarely, while cruising; what it
    /// saw then is not rest), `still` once that has held for `min_still_s`
    /// with the heading known. The samples at rest gather in a block, closed
    /// into the queue at the ZARU's rate (its mean and the mean's sigma, at
    /// least the set-up's `sigma_min`); a block is used once the detector
    /// has seen a whole window of rest after it: the detector lags the start
    /// of motion, and the first turn of a car pulling away passed as rest.
    fn zaru_step(
        &mut self,
        raw: &ImuSample,
        rest: bool,
        still: bool,
        inc: &ImuIncrement,
        cur: &ImuSample,
    ) -> Result<(), NavError> {
        self.zaru_due -= inc.dt;
        if !rest {
            self.zaru_block = RateBlock::default();
            self.zaru_queue.clear();
            return Ok(());
        }
        self.zaru_block.push(&raw.gyro);
        if !still {
            return Ok(());
        }
        if self.zaru_due <= 0.0 {
            self.zaru_due = 1.0 / self.cfg.zaru.rate_hz;
            let block = std::mem::take(&mut self.zaru_block);
            if let Some((mean, sigma)) = block.mean_and_sigma(self.cfg.zaru.sigma_min) {
                self.zaru_queue.push_back((cur.t, mean, sigma));
            }
        }
        let lag = self.cfg.zupt.standstill.window_s;
        if let Some(&(t_end, mean, sigma)) = self.zaru_queue.front()
            && t_end <= cur.t - lag
        {
            self.zaru_queue.pop_front();
            self.zaru_update(&mean, &sigma, inc, cur)?;
        }
        Ok(())
    }

    /// A zero angular-rate update at the current sample with a block's mean
    /// raw rate and its sigma (see
    /// [`crate::constraints::ZeroAngularRate`]); gated.
    fn zaru_update(
        &mut self,
        mean: &Vector3<f64>,
        sigma: &Vector3<f64>,
        inc: &ImuIncrement,
        cur: &ImuSample,
    ) -> Result<(), NavError> {
        let nav = *self.ins.state();
        let (m, z) =
            crate::constraints::ZeroAngularRate::<N>::new(&nav, mean, &self.gyro_bias, sigma);
        let accepted = self.constraint_update(&m, &z, inc, cur)?;
        if accepted {
            self.zaru.0 += 1;
        } else {
            self.zaru.1 += 1;
        }
        Ok(())
    }

    /// Queue a wheel-speed reading (applied at the first IMU sample at or
    /// after its time).
    pub(crate) fn queue_odometer(&mut self, w: crate::odometer::WheelSpeed) {
        self.odo_seen = true;
        self.odo_queue.push_back(w);
    }

    /// Odometer updates (applied, rejected, skipped, the readings still
    /// queued counted as skipped) and the scale factor (`None` without
    /// readings).
    pub(crate) fn odometer_stats(&self) -> ((usize, usize, usize), Option<f64>) {
        let (a, r, k) = self.odo;
        (
            (a, r, k + self.odo_queue.len()),
            self.odo_seen.then_some(self.odo_scale),
        )
    }

    /// A wheel-speed update with reading `w` at the current sample (see
    /// [`crate::odometer`]): skipped if the reading is older than
    /// `max_age_s`, above the turn rate or while the heading is not known;
    /// gated (a wheel that slips or locks: rejected and counted, a warning
    /// when most of a window are).
    fn odometer_update(
        &mut self,
        w: &crate::odometer::WheelSpeed,
        inc: &ImuIncrement,
        cur: &ImuSample,
        events: &mut Vec<NavEvent>,
    ) -> Result<(), NavError> {
        let c = self.cfg.odometer;
        let Some(k) = InsErrorModel::<N>::LAYOUT.odo_scale else {
            // Without the scale-factor state its error would be white noise
            // to the filter, which averages it away (see crate::odometer).
            self.odo.2 += 1;
            if !self.odo_warned {
                self.odo_warned = true;
                events.push(NavEvent::Warning {
                    t: cur.t,
                    message: format!(
                        "odometer: wheel-speed readings are used only with the 16-state model (filter.model = 16), which estimates their scale factor; with {N} states they are skipped"
                    ),
                });
            }
            return Ok(());
        };
        let heading_sigma = self.kf.covariance()[(2, 2)].max(0.0).sqrt();
        if cur.t - w.t > c.max_age_s
            || !self.heading_known
            || heading_sigma > c.max_heading_sigma
            || cur.gyro.amax() > c.max_rate
        {
            self.odo.2 += 1;
            return Ok(());
        }
        let nav = *self.ins.state();
        let (m, z) = crate::odometer::Odometer::<N>::new(
            &nav,
            &self.cfg.nhc.forward(),
            w.speed,
            self.odo_scale,
            Some(k),
            &c,
        );
        let accepted = self.constraint_update(&m, &z, inc, cur)?;
        if accepted {
            self.odo.0 += 1;
        } else {
            self.odo.1 += 1;
        }
        if let Some(rejected) = self.odo_recent.push(accepted)
            && !self.odo_warned
        {
            self.odo_warned = true;
            events.push(NavEvent::Warning {
                t: cur.t,
                message: format!(
                    "odometer: {rejected} of the last {NHC_WINDOW} wheel-speed updates rejected: the wheels slip or lock, the readings are late, in other units or scaled (odometer.scale, now {:.4})",
                    self.odo_scale
                ),
            });
        }
        Ok(())
    }

    /// A constraint update at the current sample, gated at [`CONSTRAINT_GATE`]:
    /// propagate to it, close the smoother node, update, inject, open the
    /// next node. Returns whether the gate accepted it.
    fn constraint_update<Mm, const M: usize>(
        &mut self,
        m: &Mm,
        z: &SVector<f64, M>,
        inc: &ImuIncrement,
        cur: &ImuSample,
    ) -> Result<bool, NavError>
    where
        Mm: kestrel_estimate::MeasurementModel<f64, N, M>,
    {
        if self.pending_dt > 0.0 {
            self.propagate(inc, cur.t)?;
        }
        if let Some(sm) = &mut self.sm {
            sm.close(self.kf.covariance());
        }
        let err = |e| NavError::Filter {
            t: cur.t,
            source: e,
        };
        let r = self
            .kf
            .update_gated(m, z, Gate::Probability(CONSTRAINT_GATE))
            .map_err(err)?;
        if r.accepted {
            let mut nav = *self.ins.state();
            let mut nominal = Nominal::<N> {
                nav: &mut nav,
                gyro_bias: &mut self.gyro_bias,
                accel_bias: &mut self.accel_bias,
                scale: Some(&mut self.scale),
                odo_scale: Some(&mut self.odo_scale),
            };
            let dx = self.kf.inject(&mut nominal).map_err(err)?;
            self.ins.set_state(nav);
            if let Some(sm) = &mut self.sm {
                sm.record_injection(&dx);
            }
        }
        self.open_smoother_node();
        Ok(r.accepted)
    }

    /// The non-holonomic constraint at the current sample (see
    /// [`crate::constraints`]): skipped below the minimum speed or above the
    /// turn rate, rejected while the slip monitor says the vehicle slides,
    /// gated (a skid, a ferry or a train: its assumption is wrong, the
    /// update is rejected and counted).
    fn nhc_update(
        &mut self,
        inc: &ImuIncrement,
        cur: &ImuSample,
        events: &mut Vec<NavEvent>,
    ) -> Result<(), NavError> {
        let c = self.cfg.nhc;
        let nav = *self.ins.state();
        let heading_sigma = self.kf.covariance()[(2, 2)].max(0.0).sqrt();
        if nav.vel.norm() < c.min_speed
            || cur.gyro.amax() > c.max_rate
            || heading_sigma > c.max_heading_sigma
        {
            self.nhc.2 += 1;
            return Ok(());
        }
        // The IMU itself says the vehicle slides: rejected without the gate.
        let p = self.kf.covariance();
        let accel_bias = Some(InsErrorModel::<N>::LAYOUT.accel_gm);
        let slipping = self
            .slip
            .as_mut()
            .is_some_and(|m| m.slipping(&nav, &cur.accel, p, accel_bias));
        let accepted = if slipping {
            false
        } else {
            let lateral = self
                .slip
                .as_ref()
                .map_or(c.sigma, |m| m.lateral_sigma(c.sigma));
            let sigmas = nalgebra::Vector2::new(lateral, c.sigma);
            let (m, z) =
                crate::constraints::NonHolonomic::<N>::with_sigmas(&nav, &c.axes(), sigmas);
            self.constraint_update(&m, &z, inc, cur)?
        };
        if accepted {
            self.nhc.0 += 1;
        } else {
            self.nhc.1 += 1;
        }
        // Its assumption does not hold (skidding, crabbing, a wrong
        // mounting, a platform that is not a car): suspended for a while.
        if let Some(rejected) = self.nhc_recent.push(accepted) {
            self.nhc_recent = Rejections::default();
            self.nhc_suspended_until = cur.t + NHC_SUSPEND_S;
            self.nhc_suspensions += 1;
            if self.nhc_suspensions == 1 {
                events.push(NavEvent::Warning {
                    t: cur.t,
                    message: format!(
                        "nhc: {rejected} of the last {NHC_WINDOW} constraint updates rejected: the vehicle slides sideways or the mounting is wrong (filter.nhc_mounting_deg); suspended for {NHC_SUSPEND_S} s each time this happens"
                    ),
                });
            }
        }
        Ok(())
    }

    /// Add the variance a bad IMU sample leaves (see [`super::faults`]):
    /// per body axis, rotated into the navigation frame, to the attitude
    /// (gyro) and velocity (accelerometer) blocks of `P`.
    fn inflate(&mut self, inc: &[f64; 6], t: f64) -> Result<(), NavError> {
        let c = self.ins.state().q_nb.to_rotation_matrix().into_inner();
        let mut p = *self.kf.covariance();
        for (block, off) in [(0usize, 0usize), (3, 3)] {
            let d = nalgebra::Matrix3::from_diagonal(&Vector3::new(
                inc[off],
                inc[off + 1],
                inc[off + 2],
            ));
            let add = c * d * c.transpose();
            for i in 0..3 {
                for j in 0..3 {
                    p[(block + i, block + j)] += add[(i, j)];
                }
            }
        }
        self.kf
            .set_covariance(p)
            .map_err(|e| NavError::Filter { t, source: e })
    }

    /// Whether a stuck gyro channel's axis is within 60 deg of the vertical:
    /// it no longer measures the turns (a stuck roll or pitch gyro of a level
    /// platform leaves the heading to the others).
    fn heading_gyro_stuck(&self) -> bool {
        let stuck = self.faults.gyro_stuck();
        if !stuck.iter().any(|s| *s) {
            return false;
        }
        let c = self.ins.state().q_nb.to_rotation_matrix().into_inner();
        (0..3).any(|i| stuck[i] && c[(2, i)].abs() > 0.5)
    }

    /// Take out of the nominal state what the samples of a stuck run found
    /// only now put into it beyond their replacement (`retro`, see
    /// [`super::faults`]), to first order, as a closed-loop correction the
    /// smoothing log records like an update's: a gyro's extra rotation
    /// `d1` about its body axis (and the velocity the tilt `d2` leaves,
    /// `f^n x`), an accelerometer's velocity `d1` and position `d2` along
    /// its axis, all rotated into ENU with the current attitude.
    fn remove_stuck_content(
        &mut self,
        retro: &[[f64; 2]; 6],
        raw: &ImuSample,
    ) -> Result<(), NavError> {
        let t = raw.t;
        self.heading_steps = None;
        let nav0 = *self.ins.state();
        let c = nav0.q_nb.to_rotation_matrix().into_inner();
        let f_n = c * (raw.accel - self.accel_bias);
        let mut dx = SVector::<f64, N>::zeros();
        let (rm, rn) = crate::earth::radii(nav0.lat);
        for (i, d) in retro.iter().enumerate() {
            let axis = c.column(i % 3).into_owned();
            if i < 3 {
                // q_true = rotvec(phi) q_est with phi = -C e_i d1; the tilt
                // leaves v_est - v_true = f^n x phi integrated: -(f^n x C e_i) d2.
                let phi = -axis * d[0];
                for k in 0..3 {
                    dx[k] += phi[k];
                }
                let dv = -f_n.cross(&axis) * d[1];
                for k in 0..3 {
                    dx[3 + k] += dv[k];
                }
            } else {
                let dv = axis * d[0];
                let dp = axis * d[1];
                for k in 0..3 {
                    dx[3 + k] += dv[k];
                }
                dx[6] += dp[1] / (rm + nav0.h);
                dx[7] += dp[0] / ((rn + nav0.h) * nav0.lat.cos());
                dx[8] += dp[2];
            }
        }
        if !dx.iter().all(|v| v.is_finite()) {
            return Ok(());
        }
        if self.pending_dt > 0.0 {
            // The rates of the propagation still pending are the previous
            // sample's (its linearisation point).
            let dt = self.pending_dt;
            let inc = ImuIncrement {
                t: self.prev.t,
                dt,
                dtheta: self.prev.gyro * dt,
                dv: self.prev.accel * dt,
            };
            self.propagate(&inc, t)?;
        }
        if let Some(sm) = &mut self.sm {
            sm.close(self.kf.covariance());
        }
        let mut nav = nav0;
        let mut nominal = Nominal::<N> {
            nav: &mut nav,
            gyro_bias: &mut self.gyro_bias,
            accel_bias: &mut self.accel_bias,
            scale: Some(&mut self.scale),
            odo_scale: Some(&mut self.odo_scale),
        };
        nominal.inject(&dx);
        self.ins.set_state(nav);
        if let Some(sm) = &mut self.sm {
            sm.record_injection(&dx);
        }
        self.open_smoother_node();
        Ok(())
    }

    /// A gap too long to mechanize: the nominal state is carried to the
    /// sample before `raw` unchanged (no integration of stale rates), the
    /// position and velocity uncertainty is reopened (velocity 5 m/s per
    /// axis or more, position the distance the current speed covers over the
    /// gap plus 10 m), the heading is found again as at the start (course or
    /// yaw estimator), fixes inside the gap are dropped, the smoother's
    /// segment ends, and the event is a warning.
    fn bridge_gap(&mut self, raw: &ImuSample, events: &mut Vec<NavEvent>) -> Result<(), NavError> {
        let gap = raw.t - self.prev.t;
        if let Some(sm) = &mut self.sm {
            sm.break_segment(
                self.ins.state(),
                &self.gyro_bias,
                &self.accel_bias,
                self.kf.covariance(),
                false,
            );
        }
        // Carry the state to one nominal period before the new sample.
        let t_new = raw.t - self.period.min(gap);
        let mut nav = *self.ins.state();
        nav.t = t_new;
        self.ins.set_state(nav);
        self.prev.t = t_new;
        self.pending_dt = 0.0;
        self.steps_since = 0;
        self.reopen_position_velocity(nav.vel.norm() * gap + 10.0, raw.t)?;
        // The platform may have turned: the heading is found again (course
        // or yaw estimator), as at the start.
        self.heading_steps = None;
        self.heading_known = false;
        self.unknown_heading_sigma = UNKNOWN_HEADING_SIGMA;
        self.recent.clear();
        self.course_wait = None;
        self.course_heading = None;
        if self.cfg.heading.yaw_estimator {
            let (r, p, _) = nav.euler();
            self.yaw = Some(YawEstimator::new(self.cfg.heading.yaw, r, p)?);
        }
        if self.cfg.heading.constant_velocity_while_unknown && !self.cfg.ins_only {
            // As at the start: the horizontal velocity is the fixes' until
            // the heading is found again (engaged at once: the platform
            // may be moving).
            self.cv = Some(CvChannel {
                engaged: true,
                ..CvChannel::default()
            });
            self.cv_still = None;
            self.decouple_cv(raw.t)?;
        }
        // Fixes inside the gap refer to states never computed: dropped.
        let before = self.queue.len();
        self.queue.retain(|g| g.t > t_new);
        let dropped = before - self.queue.len();
        events.push(NavEvent::Warning {
            t: raw.t,
            message: format!(
                "IMU gap of {gap:.3} s: not integrated ({dropped} GNSS fixes inside it dropped); position, velocity and heading re-initialised from the following fixes"
            ),
        });
        Ok(())
    }

    /// Reopen the position (to at least `pos_sigma` m per axis) and velocity
    /// (5 m/s per axis) uncertainty, without their correlations, so that the
    /// next fixes re-initialise them.
    fn reopen_position_velocity(&mut self, pos_sigma: f64, t: f64) -> Result<(), NavError> {
        let nav = *self.ins.state();
        let (rm, rn) = radii(nav.lat);
        let mut p = *self.kf.covariance();
        let floor = [
            (3, 25.0),
            (4, 25.0),
            (5, 25.0),
            (6, (pos_sigma / (rm + nav.h)).powi(2)),
            (7, (pos_sigma / ((rn + nav.h) * nav.lat.cos())).powi(2)),
            (8, pos_sigma.powi(2)),
        ];
        for (i, v) in floor {
            let d = p[(i, i)].max(v);
            for j in 0..N {
                p[(i, j)] = 0.0;
                p[(j, i)] = 0.0;
            }
            p[(i, i)] = d;
        }
        self.kf
            .set_covariance(p)
            .map_err(|e| NavError::Filter { t, source: e })
    }

    /// The best GNSS course ending at `fix`: over the chords to the earlier
    /// fixes within the course window that pass the speed and distance
    /// tests, the one of smallest sigma, when that is at most the course's
    /// limit; none when the previous fix is more than
    /// [`MAX_COURSE_CHORD_S`] back (a chord that starts across a GNSS
    /// outage is not a course).
    ///
    /// The chord of a circular arc points midway between the headings at
    /// its ends, so the heading at `fix` is the chord's direction plus half
    /// the turn the gyros measured over it. Its sigma combines the fixes'
    /// cross-track noise over its length (`sqrt(s_a^2 + s_b^2) / d`, each
    /// fix's `s^2` the mean of its east and north variances) with a quarter
    /// of that turn (a turn that is not a steady arc) and half of the
    /// heading's swing beyond it (the range of the gyros' heading over the
    /// chord, at every IMU step, less the net turn: an S-bend whose net
    /// turn is small is no arc, and its chord says little about either
    /// end); the body's own offset from its course (slip, mounting) is
    /// added by the caller. Not in it: the heading an unestimated gyro bias
    /// adds over the chord (`b dt / 2`; 0.75 deg for 0.1 deg/s over 15 s).
    fn course_chord(&self, fix: &GnssFix) -> Option<Course> {
        let hc = &self.cfg.heading;
        let noise = (fix.sigma[0].powi(2) + fix.sigma[1].powi(2)).sqrt();
        let newest = self.recent.len().saturating_sub(1);
        let stuck = self.heading_gyro_stuck();
        let mut best: Option<Course> = None;
        // The range of the gyros' heading over the chord so far: wider
        // than the net turn where the path is not one arc.
        let (mut lo, mut hi) = (
            self.turn_range.0.min(self.turn),
            self.turn_range.1.max(self.turn),
        );
        for (i, cf) in self.recent.iter().enumerate().rev() {
            let (lf, lturn) = (&cf.fix, &cf.turn);
            lo = lo.min(*lturn);
            hi = hi.max(*lturn);
            let dt = fix.t - lf.t;
            if i == newest && dt > MAX_COURSE_CHORD_S {
                return None;
            }
            if i != newest && dt > hc.course_window_s {
                break;
            }
            // Without the gyros' turn only a short chord is a course.
            if stuck && dt > MAX_COURSE_CHORD_S {
                break;
            }
            let dp = cf
                .scale
                .difference((fix.lat, fix.lon, fix.h), (lf.lat, lf.lon, lf.h));
            // Both tests grow with the distance: a chord that fails them
            // at an upper bound of its length fails them at its length (the
            // bound's margin covers the rounding of both), without the
            // cost of `hypot`.
            let passes = |dist: f64| {
                dt > 0.0 && dist / dt > hc.course_speed && dist > hc.course_distance_sigmas * noise
            };
            if !passes((dp[0].abs() + dp[1].abs()) * (1.0 + 1e-12)) {
                continue;
            }
            let dist = dp[0].hypot(dp[1]);
            if !passes(dist) {
                continue;
            }
            // A stuck heading gyro measures no turn: the chord's own
            // direction, uncorrected (see `course_for_stuck_gyro`).
            let turn = if stuck { 0.0 } else { self.turn - lturn };
            let cross = ((fix.sigma[0].powi(2)
                + fix.sigma[1].powi(2)
                + lf.sigma[0].powi(2)
                + lf.sigma[1].powi(2))
                / 2.0)
                .sqrt();
            let bend = if stuck {
                0.0
            } else {
                (hi - lo - turn.abs()).max(0.0)
            };
            let (u, w) = (cross / dist, 0.25 * turn.abs() + 0.5 * bend);
            // hypot(u, w) >= max(u, w) for a hypot within an ulp (glibc's,
            // musl's and Apple's are: its rounding cannot fall below a double
            // the exact value exceeds): a chord no better by that bound is no
            // candidate, without the cost of `hypot`. Both are finite here
            // (the readers refuse non-finite fixes).
            if !best.is_some_and(|b| u.max(w) >= b.sigma) {
                let sigma = u.hypot(w);
                if best.is_none_or(|b| sigma < b.sigma) {
                    let chord = dp[0].atan2(dp[1]);
                    best = Some(Course {
                        dp,
                        dt,
                        chord,
                        heading: wrap_pi(chord + 0.5 * turn),
                        sigma,
                    });
                }
            }
            // Without the gyros' turn a longer chord is not a better one:
            // the newest that passes, as the stuck gyro's rate expects.
            if stuck {
                break;
            }
            // Older chords also span the interval before this fix.
            lo = lo.min(cf.range.0);
            hi = hi.max(cf.range.1);
        }
        best.filter(|b| b.sigma <= hc.course_sigma_max)
    }

    /// Once the heading is known: record heading minus course where the
    /// fix gives one (`chord`, its [`course_chord`](Self::course_chord)),
    /// for the mounting check at the end.
    fn monitor_course(&mut self, chord: Option<&Course>) {
        if let Some(c) = chord {
            let course = c.heading - self.cfg.nhc.mounting[1];
            let (_, _, y) = euler_from_quat(&self.ins.state().q_nb);
            self.course_diffs.push(wrap_pi(y - course));
        }
    }

    /// Events about the whole run: a heading that keeps differing from the
    /// direction of travel (axes, mounting, or a hand-held device).
    pub(crate) fn final_events(&self) -> Vec<NavEvent> {
        let mut out = Vec::new();
        if self.gaps.0 > 0 {
            out.push(NavEvent::Warning {
                t: self.gaps.2,
                message: format!(
                    "IMU: {} gaps longer than {} sample periods ({:.1} ms) were integrated; the longest {:.3} s",
                    self.gaps.0,
                    self.cfg.imu_faults.gap_periods,
                    self.cfg.imu_faults.gap_periods * self.period * 1e3,
                    self.gaps.1
                ),
            });
        }
        for (t, message) in self.faults.summary(self.period) {
            out.push(NavEvent::Warning { t, message });
        }
        if let Some(t) = self.first_rejection {
            out.push(NavEvent::Warning {
                t,
                message: format!(
                    "GNSS: {} fix{} rejected by the innovation gate ({}), the first at this time, largest NIS {:.3e}",
                    self.gnss_rejected,
                    if self.gnss_rejected == 1 { "" } else { "es" },
                    match self.cfg.gate {
                        Gate::Probability(p) => format!("chi-square probability {p}"),
                        Gate::Nis(t) => format!("NIS above {t}"),
                        _ => "off".to_string(),
                    },
                    self.max_rejected_nis
                ),
            });
        }
        if let Some(w) = self.consistency.final_warning() {
            out.push(NavEvent::Warning {
                t: self.prev.t,
                message: w,
            });
        }
        let mut d: Vec<f64> = self.course_diffs.iter().map(|x| x.abs()).collect();
        if d.len() < MIN_COURSE_CHECKS {
            return out;
        }
        d.sort_by(f64::total_cmp);
        let median = d[d.len() / 2];
        if median <= MAX_COURSE_MISMATCH {
            return out;
        }
        out.push(NavEvent::Warning {
            t: self.prev.t,
            message: format!(
                "mounting: the body forward axis is a median {:.0} deg off the GNSS course over {} epochs: check imu.axes or imu.rpy_deg (expected for a hand-held or sideways-moving platform)",
                median.to_degrees(),
                d.len()
            ),
        });
        out
    }

    /// Heading from the GNSS course ending at `fix` (see
    /// [`course_chord`](Self::course_chord)), once moving fast and far
    /// enough.
    fn heading_from_course(
        &mut self,
        fix: &GnssFix,
        ctx: (&ImuIncrement, &ImuSample),
        events: &mut Vec<NavEvent>,
    ) -> Result<(), NavError> {
        let chord = self.course_chord(fix);
        if let Some(c) = chord {
            // The body heading: the course less the direction of travel in
            // the body frame (the mounting's yaw, to the right of the body
            // forward axis), where the set-up or a calibration gives it.
            let mut course = c.heading - self.cfg.nhc.mounting[1];
            if self.heading_gyro_stuck() {
                let noise = (2.0 * (fix.sigma[0].powi(2) + fix.sigma[1].powi(2))).sqrt();
                let sigma_course = noise / c.dp[0].hypot(c.dp[1]);
                course = self.course_for_stuck_gyro(
                    c.chord - self.cfg.nhc.mounting[1],
                    sigma_course,
                    fix.t,
                    c.dt,
                );
            }
            // The set-up's sigma is how far the body may point off its
            // course (slip, mounting); the chord's own adds to it.
            let sigma = self.cfg.sigma.heading.hypot(c.sigma);
            self.set_heading(course, sigma, fix, ctx)?;
            self.course_heading = Some(fix.t);
            events.push(NavEvent::HeadingSet {
                t: fix.t,
                source: HeadingSource::Course,
                heading: course,
                sigma,
            });
            let hc = &self.cfg.heading;
            if !self.heading_gyro_stuck()
                && c.sigma > hc.course_sigma_target
                && hc.course_settle_s > 0.0
            {
                self.course_wait = Some(CourseWait {
                    since: fix.t,
                    used: c.sigma,
                    best: WaitCourse {
                        heading: course,
                        sigma: c.sigma,
                        turn: self.turn,
                        t: fix.t,
                    },
                    candidate: None,
                    done: false,
                });
            }
        } else if self.heading_gyro_stuck() {
            // No course now (slow, stopped): the rate from the last ones is
            // stale; a stuck heading gyro stands for no turning.
            self.stuck_course = None;
            self.set_stuck_heading_rate(0.0);
        }
        Ok(())
    }

    /// While [`course_wait`](Self::course_wait) runs: keep the best course
    /// of the fixes since the heading was taken from a short one, and once
    /// one is within `course_sigma_target` or `course_settle_s` have passed,
    /// refine the heading with the best at the next fix (a chord that grows
    /// with the distance travelled gets better quickly: on 2 cm fixes at 0.4
    /// m/s the first 0.3 m chord has 5 deg of noise, one 4 s later 1 deg).
    /// Called before `fix`'s update with its course `chord` (see
    /// [`course_chord`](Self::course_chord)), which is only a candidate until [`confirm_course`](Self::confirm_course) hears that
    /// the gate accepted it. A best course more than
    /// [`MAX_COURSE_CHORD_S`] older than `fix` (a GNSS outage came) ends the
    /// wait without a refinement.
    ///
    /// Both courses see the same offset of the body from its course (the
    /// set-up's heading sigma `s_o`): only their noises differ, so the
    /// refinement weighs the course against the part of the filter's
    /// heading variance beyond `s_o^2`, `p_n`: the heading moves by
    /// `p_n / (p_n + s_b^2)` of its difference from the best course `s_b`
    /// (carried to this fix by the gyros' turn since its own), and its sigma
    /// becomes `sqrt(s_o^2 + p_n s_b^2 / (p_n + s_b^2))`. The velocity, held
    /// by the fixes since, is not turned. Nothing is done when the filter
    /// already knows the heading better than the course.
    fn refine_course(
        &mut self,
        fix: &GnssFix,
        chord: Option<&Course>,
        ctx: (&ImuIncrement, &ImuSample),
        events: &mut Vec<NavEvent>,
    ) -> Result<(), NavError> {
        let Some(mut w) = self.course_wait else {
            return Ok(());
        };
        if fix.t - w.best.t > MAX_COURSE_CHORD_S {
            self.course_wait = None;
            return Ok(());
        }
        if !w.done {
            w.candidate = chord
                .filter(|c| c.sigma < w.best.sigma)
                .map(|c| WaitCourse {
                    heading: c.heading - self.cfg.nhc.mounting[1],
                    sigma: c.sigma,
                    turn: self.turn,
                    t: fix.t,
                });
            self.course_wait = Some(w);
            return Ok(());
        }
        self.course_wait = None;
        let b = w.best;
        if b.sigma >= w.used {
            return Ok(());
        }
        let (s_o2, p_n) = self.heading_variance_split();
        let s_b2 = b.sigma * b.sigma;
        if p_n <= s_b2 {
            return Ok(());
        }
        let (_, _, yaw) = euler_from_quat(&self.ins.state().q_nb);
        let course = wrap_pi(b.heading + self.turn - b.turn);
        let k = p_n / (p_n + s_b2);
        let heading = wrap_pi(yaw + k * wrap_pi(course - yaw));
        let sigma = (s_o2 + p_n * s_b2 / (p_n + s_b2)).sqrt();
        self.reset_heading(heading, sigma, fix, ctx, false)?;
        events.push(NavEvent::HeadingSet {
            t: fix.t,
            source: HeadingSource::CourseRefined,
            heading,
            sigma,
        });
        Ok(())
    }

    /// The filter's heading variance split into the set-up's offset of the
    /// body from its course, `s_o^2` (which no course removes), and the part
    /// beyond it, `p_n` (at least 0), which a course can refine.
    fn heading_variance_split(&self) -> (f64, f64) {
        let s_o2 = self.cfg.sigma.heading.powi(2);
        (s_o2, (self.kf.covariance()[(2, 2)] - s_o2).max(0.0))
    }

    /// A heading from the course, refined or not, drifts with the gyros'
    /// unobserved vertical bias; once the part of its variance beyond the
    /// set-up's offset of the body from its course has grown past four
    /// times the variance of the course ending on `fix`, and no wait runs,
    /// start another refinement with that course as its candidate.
    fn rearm_course(&mut self, fix: &GnssFix, chord: Option<&Course>) {
        let (Some(last), Some(c)) = (self.course_heading, chord) else {
            return;
        };
        let hc = &self.cfg.heading;
        if self.course_wait.is_some()
            || self.heading_gyro_stuck()
            || hc.course_settle_s <= 0.0
            || fix.t - last < hc.course_settle_s
            || c.sigma > hc.course_sigma_target
        {
            return;
        }
        let (_, p_n) = self.heading_variance_split();
        if p_n <= 4.0 * c.sigma * c.sigma {
            return;
        }
        self.course_heading = Some(fix.t);
        let cand = WaitCourse {
            heading: c.heading - self.cfg.nhc.mounting[1],
            sigma: c.sigma,
            turn: self.turn,
            t: fix.t,
        };
        self.course_wait = Some(CourseWait {
            since: fix.t,
            used: p_n.sqrt(),
            best: WaitCourse {
                sigma: f64::INFINITY,
                ..cand
            },
            candidate: Some(cand),
            done: false,
        });
    }

    /// After the update of the fix at `t`: a candidate course ending on it
    /// becomes the best if the gate `accepted` the fix, and the wait is over
    /// once the best is within `course_sigma_target` or `course_settle_s`
    /// have passed.
    fn confirm_course(&mut self, accepted: bool, t: f64) {
        let hc = &self.cfg.heading;
        let Some(w) = &mut self.course_wait else {
            return;
        };
        if let Some(c) = w.candidate.take()
            && accepted
        {
            w.best = c;
        }
        if w.best.sigma <= hc.course_sigma_target || t - w.since >= hc.course_settle_s {
            w.done = true;
        }
    }

    /// A heading gyro is stuck, and `course` is the direction of the chord of
    /// length `dt` ending at `t`: the course of the chord's middle. With the
    /// previous such course (within 10 s) their rate stands in for the stuck
    /// channel until the next fix (projected on its axis, the bias added
    /// back since it is removed downstream), and the heading returned is
    /// carried from the chord's middle to `t` at that rate: in a 10 deg/s
    /// turn with fixes 3 s apart the chord lags the heading by 15 deg, and a
    /// stuck replacement that does not turn misses 30 deg between fixes.
    ///
    /// The rate is shrunk towards zero by its noise (`sigma_course`, rad,
    /// of each course): `w^2 / (w^2 + s^2)`, so that the noise of short
    /// chords does not spin the heading on a straight road.
    fn course_for_stuck_gyro(&mut self, course: f64, sigma_course: f64, t: f64, dt: f64) -> f64 {
        let t_mid = t - 0.5 * dt;
        let rate = self.stuck_course.and_then(|(t0, c0, s0)| {
            let h = t_mid - t0;
            (h > 0.0 && h <= 10.0).then(|| {
                let w = wrap_pi(course - c0) / h;
                let s2 = (s0 * s0 + sigma_course * sigma_course) / (h * h);
                w * w * w / (w * w + s2)
            })
        });
        self.stuck_course = Some((t_mid, course, sigma_course));
        let rate = rate.filter(|r| r.is_finite()).unwrap_or(0.0);
        self.set_stuck_heading_rate(rate);
        course + rate * (t - t_mid)
    }

    /// Add the clockwise heading change of one mechanization step (the
    /// rotation about up is its negative) to [`turn`](Self::turn) and its
    /// range.
    fn add_turn(&mut self, dpsi: f64) {
        self.turn += dpsi;
        self.turn_range = (
            self.turn_range.0.min(self.turn),
            self.turn_range.1.max(self.turn),
        );
    }

    /// The clockwise turn rate of the direction of travel (rad/s) from the
    /// INS's own horizontal acceleration, `(v_N a_E - v_E a_N) / |v_h|^2`
    /// with `a = C f` of the last sample (gravity has no horizontal part);
    /// `None` below [`STUCK_TURN_MIN_SPEED`]. The stand-in for a stuck
    /// heading gyro between GNSS courses: a body that points along its
    /// course turns with it, and this rate has none of the lag of the rate
    /// between two courses a fix interval apart. Its errors: the GNSS holds
    /// the velocity near the truth while `C f` carries the heading and tilt
    /// errors, so an along-track acceleration `a` reads as a turn of
    /// `a sin(d_psi) / v` (3 m/s^2 at 5 m/s with 5 deg: 3 deg/s) and a tilt
    /// error `d` as `g d / v`; the GNSS course re-sets the heading at every
    /// fix that gives one.
    fn travel_turn_rate(&self) -> Option<f64> {
        let n = self.ins.state();
        let v = n.vel;
        let s2 = v[0] * v[0] + v[1] * v[1];
        if !(s2 >= STUCK_TURN_MIN_SPEED * STUCK_TURN_MIN_SPEED) {
            return None;
        }
        let a = n.q_nb * self.prev.accel;
        let rate = (v[1] * a[0] - v[0] * a[1]) / s2;
        rate.is_finite().then_some(rate)
    }

    /// A stuck heading gyro stands for the clockwise heading rate `rate`
    /// (rad/s) from now on: projected on each stuck axis within 60 deg of the
    /// vertical (the rotation about up is the rate's negative), the bias
    /// added back since it is removed downstream.
    fn set_stuck_heading_rate(&mut self, rate: f64) {
        let c = self.ins.state().q_nb.to_rotation_matrix().into_inner();
        let stuck = self.faults.gyro_stuck();
        for i in 0..3 {
            if stuck[i] && c[(2, i)].abs() > 0.5 {
                self.faults
                    .set_stuck_replacement(i, -rate * c[(2, i)] + self.gyro_bias[i]);
            }
        }
    }

    /// Feed the yaw estimator a fix and hand its heading over once its sigma
    /// is below the configured threshold; until then its sigma is the
    /// reported heading sigma.
    fn heading_from_yaw_estimator(
        &mut self,
        fix: &GnssFix,
        ctx: (&ImuIncrement, &ImuSample),
        events: &mut Vec<NavEvent>,
    ) -> Result<(), NavError> {
        let Some(y) = &mut self.yaw else {
            return Ok(());
        };
        y.push_gnss(fix);
        let Some(e) = y.estimate() else {
            return Ok(());
        };
        self.unknown_heading_sigma = e.sigma.min(UNKNOWN_HEADING_SIGMA);
        if e.sigma < self.cfg.heading.yaw_handover_sigma {
            let sigma = e.sigma;
            self.set_heading(e.yaw, sigma, fix, ctx)?;
            events.push(NavEvent::HeadingSet {
                t: fix.t,
                source: HeadingSource::YawEstimator,
                heading: e.yaw,
                sigma,
            });
        }
        Ok(())
    }

    /// The gate in force for `fix`: off while the heading is unknown (the
    /// horizontal solution is knowingly wrong then, and a gate would reject
    /// the very fixes that carry it); else the configured threshold times
    /// the recent NIS level `max(1, nbar)`, where `nbar` is the running mean
    /// NIS per degree of freedom of the accepted fixes (exponential, over
    /// about [`GATE_LEVEL_UPDATES`] fixes).
    ///
    /// The scaling is the covariance-matching idea (Mehra, IEEE TAC 17(5),
    /// 1972) applied to the gate only: a filter whose noise is understated
    /// (unknown IMU, correlated RTK errors, a time offset) sees NIS values
    /// well above their chi-square law at every fix, and an unscaled gate
    /// would reject good fixes one after another (walk_0827: 344 of 552
    /// with a 1 - 1e-6 gate). Gross outliers stay orders of magnitude above
    /// the scaled threshold. The consistency monitor reports the level.
    fn gate(&self, fix: &GnssFix) -> Gate {
        if !self.heading_known {
            return Gate::Off;
        }
        let threshold = if self.cfg.use_gnss_velocity && fix.vel.is_some() {
            self.gate_thresholds[1]
        } else {
            self.gate_thresholds[0]
        };
        match threshold {
            Some(t) => Gate::Nis(t * self.nis_level.max(1.0)),
            None => Gate::Off,
        }
    }

    /// Apply a fix; true when the gate accepted it.
    fn update(
        &mut self,
        fix: &GnssFix,
        a: &ImuIncrement,
        cur: &ImuSample,
        events: &mut Vec<NavEvent>,
    ) -> Result<bool, NavError> {
        let mut nav = *self.ins.state();
        // A re-acquisition takes the fix whatever its NIS.
        let gate = if self.force_next {
            Gate::Off
        } else {
            self.gate(fix)
        };
        let scaled = self.with_estimated_sigma(fix);
        let fix = &scaled;
        let UpdateOutcome {
            accepted,
            nis,
            dof,
            outside_3sigma,
            dx,
        } = gnss_update(
            &mut self.kf,
            &mut nav,
            &mut self.gyro_bias,
            &mut self.accel_bias,
            Some(&mut self.scale),
            Some(&mut self.odo_scale),
            &self.cfg,
            gate,
            fix,
            a,
            cur,
        )?;
        if let Some(dx) = dx {
            self.gnss_updates += 1;
            self.ins.set_state(nav);
            if let Some(sm) = &mut self.sm {
                sm.record_injection(&dx);
            }
            if self.cfg.record_covariance {
                self.pv_covariance
                    .push((fix.t, nav, pv_covariance(&nav, self.kf.covariance())));
            }
        }
        if self.cfg.adaptive_gnss_sigma && self.heading_known && nis.is_finite() {
            // Covariance matching (Mehra, IEEE TAC 17(5), 1972): drive the
            // mean NIS per degree of freedom to 1 by scaling R, at most 4x
            // up or 2x down per fix, within [1e-4, 1e12].
            let f = (1.0 + R_SCALE_GAIN * (nis / dof as f64 - 1.0)).clamp(0.5, 4.0);
            self.r_scale = self.r_scale.map(|r| (r * f).clamp(1e-4, 1e12));
        }
        if self.heading_known && nis.is_finite() {
            let a = 1.0 / NHC_GNSS_NIS_FIXES;
            self.gnss_nis_ema = (1.0 - a) * self.gnss_nis_ema + a * (nis / dof as f64).min(1e6);
            // The GNSS disagrees while the constraint is on: its assumption
            // (or the mounting) is wrong; it is suspended.
            if self.cfg.nhc.enabled
                && self.gnss_nis_ema > NHC_MAX_GNSS_NIS
                && fix.t >= self.heading_found_at + NHC_GNSS_SETTLE_S
                && fix.t >= self.nhc_suspended_until
                && self.nhc.0 > 0
            {
                // Each time longer: 30 s, 60 s, 120 s, ...
                let n = self.nhc_gnss_suspensions.min(16) as i32;
                self.nhc_suspended_until = fix.t + NHC_GNSS_SUSPEND_S * 2f64.powi(n);
                self.nhc_gnss_suspensions += 1;
                self.nhc_suspensions += 1;
                if self.nhc_suspensions == 1 {
                    events.push(NavEvent::Warning {
                        t: fix.t,
                        message: format!(
                            "nhc: the GNSS innovations grew to {:.1} per degree of freedom with the constraint on: the vehicle slides or the mounting is wrong (filter.nhc_mounting_deg); suspended for {NHC_GNSS_SUSPEND_S} s, twice as long each time this happens again",
                            self.gnss_nis_ema
                        ),
                    });
                }
            }
        }
        if accepted {
            self.rejections = 0;
            if self.heading_known && nis.is_finite() {
                let decay = (-1.0 / GATE_LEVEL_UPDATES).exp();
                self.nis_level = (self.nis_level * decay).max(nis / dof as f64);
            }
            if self.heading_known
                && let Some(w) = self.consistency.push(fix.t, nis, dof, outside_3sigma)
            {
                events.push(NavEvent::Warning {
                    t: fix.t,
                    message: w,
                });
            }
            return Ok(true);
        }
        self.gnss_rejected += 1;
        self.rejections += 1;
        if self.first_rejection.is_none() {
            self.first_rejection = Some(fix.t);
        }
        self.max_rejected_nis = self.max_rejected_nis.max(nis);
        events.push(NavEvent::FixRejected { t: fix.t, nis });
        if self.rejections < self.cfg.reacquire_after {
            return Ok(false);
        }
        // The filter no longer agrees with GNSS: trust GNSS again.
        let before = *self.ins.state();
        self.reopen_position_velocity(
            (fix.sigma.norm() * 10.0).max(10.0) + nav.vel.norm() * 1.0,
            fix.t,
        )?;
        let n = self.rejections;
        self.rejections = 0;
        self.force_next = true;
        let accepted = self.update(fix, a, cur, events);
        self.force_next = false;
        let accepted = accepted?;
        // The fix was used after all: an update, not a rejection.
        self.gnss_rejected -= 1;
        let moved = {
            let now = self.ins.state();
            enu_difference(
                (now.lat, now.lon, now.h),
                (before.lat, before.lon, before.h),
            )
            .norm()
        };
        events.push(NavEvent::Warning {
            t: fix.t,
            message: format!(
                "GNSS: {n} consecutive fixes rejected by the gate: position and velocity re-acquired from the fix at this time (moved {moved:.1} m)"
            ),
        });
        Ok(accepted)
    }

    /// The smoothed solution (with `smooth`), from the nodes logged so far.
    pub(crate) fn smooth(&mut self) -> Result<Vec<SolutionRecord>, NavError> {
        let Some(sm) = self.sm.take() else {
            return Ok(Vec::new());
        };
        sm.finish(
            self.ins.state(),
            &self.gyro_bias,
            &self.accel_bias,
            self.kf.covariance(),
            &self.cfg.lever_arm,
        )
    }
}

/// The GNSS update of `fix` (position, or position and velocity when
/// configured and present) at the nominal state `nav`, through `gate`, and
/// the closed-loop
/// injection into `nav` and the sensor-error estimates: returns whether the
/// gate accepted it, its NIS and the injected correction.
#[allow(clippy::too_many_arguments)]
fn gnss_update<const N: usize>(
    kf: &mut ErrorStateFilter<f64, N, NavBackend>,
    nav: &mut NavState,
    gyro_bias: &mut Vector3<f64>,
    accel_bias: &mut Vector3<f64>,
    scale: Option<&mut [Vector3<f64>; 2]>,
    odo_scale: Option<&mut f64>,
    cfg: &IntegratorConfig,
    gate: Gate,
    fix: &GnssFix,
    a: &ImuIncrement,
    cur: &ImuSample,
) -> Result<UpdateOutcome<N>, NavError> {
    let lever = cfg.lever_arm;
    let ant = antenna_position(nav, &lever);
    let dz = enu_difference((fix.lat, fix.lon, fix.h), ant);
    let err = |e| NavError::Filter {
        t: fix.t,
        source: e,
    };
    // Any horizontal innovation component outside 3 sigma of S.
    let outside =
        |y: &[f64], s: &dyn Fn(usize) -> f64| (0..2).any(|i| y[i].abs() > 3.0 * s(i).sqrt());
    let (accepted, nis, dof, out3) = match (cfg.use_gnss_velocity, fix.vel) {
        (true, Some(v)) => {
            let w = if a.dt > 0.0 {
                a.dtheta / a.dt
            } else {
                cur.gyro
            };
            let va = antenna_velocity(nav, &lever, &w);
            let mut z = SVector::<f64, 6>::zeros();
            z.fixed_rows_mut::<3>(0).copy_from(&dz);
            z.fixed_rows_mut::<3>(3).copy_from(&(v - va));
            let m = GnssPosVel::<N>::new(nav, &lever, &w, &fix.sigma, &fix.sigma_vel);
            let r = kf.update_gated(&m, &z, gate).map_err(err)?;
            let o = outside(r.innovation.as_slice(), &|i| r.innovation_cov[(i, i)]);
            (r.accepted, r.nis, 6, o)
        }
        _ => {
            let m = GnssPosition::<N>::new(nav, &lever, &fix.sigma);
            let r = kf.update_gated(&m, &dz, gate).map_err(err)?;
            let o = outside(r.innovation.as_slice(), &|i| r.innovation_cov[(i, i)]);
            (r.accepted, r.nis, 3, o)
        }
    };
    let mut outcome = UpdateOutcome {
        accepted,
        nis,
        dof,
        outside_3sigma: out3,
        dx: None,
    };
    if !accepted {
        return Ok(outcome);
    }
    let mut nominal = Nominal::<N> {
        nav,
        gyro_bias,
        accel_bias,
        scale,
        odo_scale,
    };
    outcome.dx = Some(kf.inject(&mut nominal).map_err(err)?);
    Ok(outcome)
}

/// What [`gnss_update`] did.
struct UpdateOutcome<const N: usize> {
    /// Whether the gate accepted the fix.
    accepted: bool,
    /// Its NIS.
    nis: f64,
    /// The measurement dimension.
    dof: usize,
    /// Whether a horizontal innovation component was outside 3 sigma.
    outside_3sigma: bool,
    /// The injected correction (when accepted).
    dx: Option<SVector<f64, N>>,
}

/// Prefilter a raw sample and remove the estimated sensor errors.
/// The prefiltered sample with the sensor errors removed: `(x - b) / (1 +
/// s)` per axis (the sensors measure `(1 + s) x + b`).
fn compensate(
    raw: &ImuSample,
    pre: &mut [Box<dyn SignalFilter<f64> + Send>],
    gb: &Vector3<f64>,
    ab: &Vector3<f64>,
    scale: &[Vector3<f64>; 2],
) -> ImuSample {
    let g = Vector3::new(
        pre[0].process(raw.gyro[0]),
        pre[1].process(raw.gyro[1]),
        pre[2].process(raw.gyro[2]),
    );
    let a = Vector3::new(
        pre[3].process(raw.accel[0]),
        pre[4].process(raw.accel[1]),
        pre[5].process(raw.accel[2]),
    );
    ImuSample {
        t: raw.t,
        gyro: (g - gb).component_div(&scale[0].add_scalar(1.0)),
        accel: (a - ab).component_div(&scale[1].add_scalar(1.0)),
    }
}

/// Position (ENU metres) and velocity covariance from the error-state `P`.
pub(crate) fn pv_covariance<const N: usize>(
    nav: &NavState,
    p: &SMatrix<f64, N, N>,
) -> SMatrix<f64, 6, 6> {
    let (rm, rn) = radii(nav.lat);
    let mut t = SMatrix::<f64, 6, N>::zeros();
    t[(0, 7)] = (rn + nav.h) * nav.lat.cos();
    t[(1, 6)] = rm + nav.h;
    t[(2, 8)] = 1.0;
    for i in 0..3 {
        t[(3 + i, 3 + i)] = 1.0;
    }
    t * p * t.transpose()
}

/// One output record from a nominal state and its error covariance.
pub(crate) fn record_from<const N: usize>(
    n: &NavState,
    p: &SMatrix<f64, N, N>,
    gyro_bias: &Vector3<f64>,
    accel_bias: &Vector3<f64>,
    lever: &Vector3<f64>,
) -> SolutionRecord {
    let (rm, rn) = radii(n.lat);
    let (r, pch, y) = n.euler();
    SolutionRecord {
        t: n.t,
        lat: n.lat,
        lon: n.lon,
        h: n.h,
        vel: n.vel,
        rpy: Vector3::new(r, pch, y),
        sd_pos: Vector3::new(
            p[(7, 7)].max(0.0).sqrt() * (rn + n.h) * n.lat.cos(),
            p[(6, 6)].max(0.0).sqrt() * (rm + n.h),
            p[(8, 8)].max(0.0).sqrt(),
        ),
        sd_vel: Vector3::new(p[(3, 3)], p[(4, 4)], p[(5, 5)]).map(|v| v.max(0.0).sqrt()),
        sd_att: Vector3::new(p[(0, 0)], p[(1, 1)], p[(2, 2)]).map(|v| v.max(0.0).sqrt()),
        gyro_bias: *gyro_bias,
        accel_bias: *accel_bias,
        antenna: antenna_position(n, lever),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A clockwise heading change turns a velocity's course by as much:
    /// north at 90 deg becomes east, east becomes south.
    #[test]
    fn rotate_heading_turns_the_course_clockwise() {
        let q = std::f64::consts::FRAC_PI_2;
        let east = rotate_heading(q, Vector2::new(0.0, 2.0));
        assert!((east - Vector2::new(2.0, 0.0)).norm() < 1e-12, "{east}");
        let south = rotate_heading(q, Vector2::new(2.0, 0.0));
        assert!((south - Vector2::new(0.0, -2.0)).norm() < 1e-12, "{south}");
        let back = rotate_heading(-0.3, rotate_heading(0.3, Vector2::new(1.0, -4.0)));
        assert!((back - Vector2::new(1.0, -4.0)).norm() < 1e-12);
    }

    /// The masked model leaves no coupling between the horizontal
    /// velocity and position errors and the other states, in the
    /// transition and the noise, and turns the velocity rows.
    #[test]
    fn cv_masked_model_is_decoupled_and_turns_the_velocity() {
        let lin = Linearization {
            lat: 0.7,
            h: 100.0,
            vel: Vector3::new(3.0, 4.0, 0.1),
            c_bn: nalgebra::Rotation3::from_euler_angles(0.05, -0.02, 1.0).into_inner(),
            f_n: Vector3::new(1.5, -0.5, 9.8),
            omega_b: Vector3::new(0.01, 0.02, 0.3),
        };
        let inner = InsErrorModel::<18>::new(
            lin,
            crate::model::InsNoise::from_spec(&crate::imu::ImuSpec::paper_vehicle()),
            crate::model::Discretization::FirstOrder,
        );
        let m = CvMasked {
            inner: &inner,
            q: 0.25,
            rot: 0.1,
        };
        let x = SVector::<f64, 18>::zeros();
        let (phi, q) = (m.transition(&x, 0.01), m.noise(&x, 0.01));
        let full = inner.transition(&x, 0.01);
        for i in CV_STATES {
            for j in (0..18).filter(|j| !CV_STATES.contains(j)) {
                assert_eq!(phi[(i, j)], 0.0, "Phi {i},{j}");
                assert_eq!(phi[(j, i)], 0.0, "Phi {j},{i}");
                assert_eq!(q[(i, j)], 0.0, "Q {i},{j}");
            }
        }
        assert_eq!((q[(3, 3)], q[(4, 4)], q[(3, 4)]), (0.25, 0.25, 0.0));
        let (s, c) = 0.1f64.sin_cos();
        let vv = nalgebra::Matrix2::new(c, s, -s, c) * full.fixed_view::<2, 2>(3, 3);
        assert!((phi.fixed_view::<2, 2>(3, 3) - vv).norm() < 1e-15);
        // The other states keep their transition.
        assert_eq!(phi[(0, 0)], full[(0, 0)]);
        assert_eq!(phi[(8, 5)], full[(8, 5)]);
    }
}
