//! The loosely coupled GNSS/INS integrator.
//!
//! Data flow per IMU sample: prefilter (any `SignalFilter` per channel) ->
//! sensor-error compensation -> increments (rate times interval) -> strapdown
//! mechanization -> covariance propagation (every sample or every `k`) ->
//! at a GNSS epoch: the IMU interval is split at the epoch time (never snapped
//! to a sample), the filter is propagated to it and updated with
//! `z = GNSS - INS` at the antenna -> closed-loop feedback of attitude,
//! velocity, position and sensor errors -> reset.
//!
//! Error convention: "computed minus true"; corrections subtract (attitude:
//! `C <- exp([phi x]) C`).

use kestrel_estimate::{ErrorInjection, ErrorStateFilter, Gate, ProcessModel, RtsLog, RtsStep};
use kestrel_signal::{PrefilterSpec, SignalFilter};
use nalgebra::{SMatrix, SVector, UnitQuaternion, Vector3};

use crate::attitude::{euler_from_quat, quat_from_euler, quat_from_rotvec};
use crate::earth::{earth_rate_n, enu_difference, radii};
use crate::error::NavError;
use crate::gnss::{GnssPosVel, GnssPosition, antenna_position, antenna_velocity};
use crate::imu::{ImuIncrement, ImuSample};
use crate::mechanization::{NavState, Strapdown};
use crate::model::{Discretization, InsErrorModel, InsNoise, Linearization};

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
    /// Run the Gaussian-sum yaw estimator while the heading is unknown.
    pub yaw_estimator: bool,
    /// The yaw estimator hands its heading to the main filter once its
    /// sigma is below this (rad; default 5 deg).
    pub yaw_handover_sigma: f64,
}

impl Default for HeadingConfig {
    fn default() -> Self {
        Self {
            initial: None,
            course_speed: 1.0,
            course_distance_sigmas: 10.0,
            yaw_estimator: true,
            yaw_handover_sigma: 5f64.to_radians(),
        }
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
    /// Antenna lever arm in the body frame, right-forward-up (m).
    pub lever_arm: Vector3<f64>,
    /// Innovation gate for GNSS updates.
    pub gate: Gate,
    /// Use GNSS velocity when a fix has one.
    pub use_gnss_velocity: bool,
    /// Initialisation.
    pub init: Initialization,
    /// Initial error-state standard deviations.
    pub sigma: InitialSigma,
    /// Alignment from any start ([`Initialization::Auto`]).
    pub alignment: AlignmentConfig,
    /// Heading initialisation.
    pub heading: HeadingConfig,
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
            lever_arm: Vector3::zeros(),
            gate: Gate::Off,
            use_gnss_velocity: false,
            init: Initialization::StaticAlignment {
                duration: 30.0,
                heading: None,
            },
            sigma: InitialSigma::default(),
            alignment: AlignmentConfig::default(),
            heading: HeadingConfig {
                course_speed: 5.0,
                ..HeadingConfig::default()
            },
            ins_only: false,
            record_covariance: false,
            smooth: false,
        }
    }
}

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
    /// Time at which the heading was set from the GNSS course, if it was.
    pub heading_from_course_at: Option<f64>,
    /// With `record_covariance`: after each GNSS update, the time, the IMU
    /// position and velocity, and their covariance in ENU metres and m/s
    /// (order E, N, U, vE, vN, vU).
    pub pv_covariance: Vec<(f64, NavState, SMatrix<f64, 6, 6>)>,
    /// With `smooth`: the RTS-smoothed solution at the smoother's nodes (every
    /// GNSS epoch and every 10 covariance propagations, from the moment the
    /// heading is known).
    pub smoothed: Vec<SolutionRecord>,
}

/// Nodes of the fixed-interval smoother: the corrected nominal state at each
/// node and one RTS step (accumulated transition) between consecutive nodes.
struct Smoother<const N: usize> {
    log: RtsLog<f64, N>,
    nodes: Vec<(NavState, Vector3<f64>, Vector3<f64>)>,
    phi: SMatrix<f64, N, N>,
    p_start: SMatrix<f64, N, N>,
    count: usize,
}

impl<const N: usize> Smoother<N> {
    fn new() -> Self {
        Self {
            log: RtsLog::new(),
            nodes: Vec::new(),
            phi: SMatrix::identity(),
            p_start: SMatrix::zeros(),
            count: 0,
        }
    }

    fn start(
        &mut self,
        nav: &NavState,
        gb: &Vector3<f64>,
        ab: &Vector3<f64>,
        p: &SMatrix<f64, N, N>,
    ) {
        self.nodes.push((*nav, *gb, *ab));
        self.p_start = *p;
        self.phi = SMatrix::identity();
        self.count = 0;
    }

    fn accumulate(&mut self, phi: &SMatrix<f64, N, N>) {
        self.phi = phi * self.phi;
        self.count += 1;
    }

    fn close(&mut self, p_pred: &SMatrix<f64, N, N>) {
        if self.nodes.is_empty() {
            return;
        }
        self.log.push(RtsStep {
            x_filt: SVector::zeros(),
            p_filt: self.p_start,
            phi: self.phi,
            x_pred: SVector::zeros(),
            p_pred: *p_pred,
            injected: SVector::zeros(),
        });
    }

    fn reset(&mut self) {
        *self = Self::new();
    }
}

/// The nominal state an error-state correction is injected into.
struct Nominal<'a, const N: usize> {
    nav: &'a mut NavState,
    gyro_bias: &'a mut Vector3<f64>,
    accel_bias: &'a mut Vector3<f64>,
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
    }
}

fn median_dt(imu: &[ImuSample]) -> f64 {
    let mut d: Vec<f64> = imu.windows(2).map(|w| w[1].t - w[0].t).collect();
    d.sort_by(f64::total_cmp);
    d[d.len() / 2]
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

/// Run the loosely coupled integration over a recording.
pub fn run(
    imu: &[ImuSample],
    gnss: &[GnssFix],
    cfg: &IntegratorConfig,
) -> Result<Solution, NavError> {
    match cfg.model {
        ModelKind::Ins18 => run_n::<18>(imu, gnss, cfg),
        ModelKind::Ins15 => run_n::<15>(imu, gnss, cfg),
    }
}

/// Linear interpolation of the GNSS antenna position at `t` (fixes within 1 s).
fn gnss_at(gnss: &[GnssFix], t: f64) -> Option<GnssFix> {
    let i = gnss.partition_point(|g| g.t < t);
    let near = |g: &GnssFix| (g.t - t).abs() <= 1.0;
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

struct Setup {
    start: usize,
    nav: NavState,
    gyro_bias: Vector3<f64>,
    heading_known: bool,
}

fn initialise(
    imu: &[ImuSample],
    gnss: &[GnssFix],
    cfg: &IntegratorConfig,
) -> Result<Setup, NavError> {
    match cfg.init {
        Initialization::Given(nav) => Ok(Setup {
            start: 0,
            nav: NavState { t: imu[0].t, ..nav },
            gyro_bias: Vector3::zeros(),
            heading_known: true,
        }),
        Initialization::Auto => Err(NavError::Config {
            name: "initialization",
            message: "Auto alignment is being built (use StaticAlignment)".into(),
        }),
        Initialization::StaticAlignment { duration, heading } => {
            if !(duration > 0.0) {
                return Err(NavError::Config {
                    name: "alignment duration",
                    message: format!("{duration} s: expected > 0"),
                });
            }
            let t_end = imu[0].t + duration;
            let n = imu.partition_point(|s| s.t <= t_end).max(2);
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
            let yaw = heading.unwrap_or(0.0);
            let q = quat_from_euler(roll, pitch, yaw);
            let start = n - 1;
            let t0 = imu[start].t;
            let fix = gnss_at(gnss, t0).ok_or_else(|| {
                NavError::Data(format!(
                    "static alignment needs a GNSS fix within 1 s of t = {t0:.3} s (end of the {duration} s window)"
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
            // The fix is the antenna: move to the IMU.
            let ant = antenna_position(&nav, &cfg.lever_arm);
            nav.lat -= ant.0 - nav.lat;
            nav.lon -= ant.1 - nav.lon;
            nav.h -= ant.2 - nav.h;
            // Gyro bias: mean rate minus the earth rate seen by the body.
            let c = q.to_rotation_matrix().into_inner();
            let gyro_bias = w - c.transpose() * earth_rate_n(nav.lat);
            Ok(Setup {
                start,
                nav,
                gyro_bias,
                heading_known: heading.is_some(),
            })
        }
    }
}

fn run_n<const N: usize>(
    imu: &[ImuSample],
    gnss: &[GnssFix],
    cfg: &IntegratorConfig,
) -> Result<Solution, NavError> {
    check_inputs(imu, gnss)?;
    if cfg.propagate_every == 0 {
        return Err(NavError::Config {
            name: "propagate_every",
            message: "0: expected >= 1".into(),
        });
    }
    let lay = InsErrorModel::<N>::LAYOUT;
    let fs = 1.0 / median_dt(imu);
    let mut pre: Vec<Box<dyn SignalFilter<f64> + Send>> = (0..6)
        .map(|_| cfg.prefilter.build::<f64>(fs))
        .collect::<Result<_, _>>()?;
    let setup = initialise(imu, gnss, cfg)?;
    let mut gyro_bias = setup.gyro_bias;
    let mut accel_bias = Vector3::zeros();
    let mut heading_known = setup.heading_known;
    let mut heading_from_course_at = None;

    // Initial covariance.
    let s = &cfg.sigma;
    let (rm, rn) = radii(setup.nav.lat);
    let mut d = SVector::<f64, N>::zeros();
    d[0] = s.level.powi(2);
    d[1] = s.level.powi(2);
    // An unknown heading is not estimated from position fixes while static (the
    // EKF would chase noise through a huge, nonlinear uncertainty): it keeps a
    // small sigma until the GNSS course resets it.
    d[2] = s.heading.powi(2);
    for i in 3..6 {
        d[i] = s.vel.powi(2);
    }
    d[6] = (s.pos / (rm + setup.nav.h)).powi(2);
    d[7] = (s.pos / ((rn + setup.nav.h) * setup.nav.lat.cos())).powi(2);
    d[8] = s.pos.powi(2);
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
    }
    let mut kf = ErrorStateFilter::new(SMatrix::from_diagonal(&d))
        .map_err(|e| NavError::Filter {
            t: setup.nav.t,
            source: e,
        })?
        .with_gate(cfg.gate);

    let mut ins = Strapdown::new(setup.nav);
    let compensate = |raw: &ImuSample,
                      pre: &mut [Box<dyn SignalFilter<f64> + Send>],
                      gb: &Vector3<f64>,
                      ab: &Vector3<f64>| {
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
            gyro: g - gb,
            accel: a - ab,
        }
    };
    for (i, f) in pre.iter_mut().enumerate() {
        let x0 = if i < 3 {
            imu[setup.start].gyro[i]
        } else {
            imu[setup.start].accel[i - 3]
        };
        f.settle(x0);
    }
    let mut prev = compensate(&imu[setup.start], &mut pre, &gyro_bias, &accel_bias);
    let mut next_fix = gnss.partition_point(|g| g.t <= setup.nav.t);
    let mut last_fix: Option<GnssFix> = next_fix.checked_sub(1).map(|i| gnss[i]);
    let mut pending_dt = 0.0;
    let mut steps_since = 0usize;
    let mut last_inc: Option<ImuIncrement> = None;
    let mut out = Solution {
        records: Vec::with_capacity(imu.len() - setup.start),
        imu_samples: 0,
        gnss_updates: 0,
        gnss_rejected: 0,
        heading_from_course_at: None,
        pv_covariance: Vec::new(),
        smoothed: Vec::new(),
    };
    let mut sm = Smoother::<N>::new();
    if cfg.smooth && heading_known {
        sm.start(ins.state(), &gyro_bias, &accel_bias, kf.covariance());
    }

    let linearization = |ins: &Strapdown, inc: &ImuIncrement| {
        let n = ins.state();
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
        }
    };
    let model_at = |lin: Linearization| InsErrorModel::<N>::new(lin, cfg.noise, cfg.discretization);

    for raw in &imu[setup.start + 1..] {
        let cur = compensate(raw, &mut pre, &gyro_bias, &accel_bias);
        let mut inc = ImuIncrement::from_rates(&prev, &cur);
        // GNSS epochs inside (prev.t, cur.t]: split the interval at each.
        while !cfg.ins_only && next_fix < gnss.len() && gnss[next_fix].t <= cur.t {
            let fix = gnss[next_fix];
            next_fix += 1;
            let (a, b) = inc.split(fix.t);
            ins.step(&a);
            pending_dt += a.dt;
            if pending_dt > 0.0 {
                let m = model_at(linearization(&ins, &a));
                if cfg.smooth {
                    sm.accumulate(&m.transition(&SVector::zeros(), pending_dt));
                }
                kf.predict(&m, pending_dt).map_err(|e| NavError::Filter {
                    t: fix.t,
                    source: e,
                })?;
                pending_dt = 0.0;
                steps_since = 0;
            }
            if cfg.smooth {
                sm.close(kf.covariance());
            }
            // Heading from the GNSS course, once moving.
            if !heading_known && let Some(lf) = last_fix {
                let dp = enu_difference((fix.lat, fix.lon, fix.h), (lf.lat, lf.lon, lf.h));
                let dt = fix.t - lf.t;
                let dist = (dp[0] * dp[0] + dp[1] * dp[1]).sqrt();
                let noise = (fix.sigma[0].powi(2) + fix.sigma[1].powi(2)).sqrt();
                if dt > 0.0
                    && dist / dt > cfg.heading.course_speed
                    && dist > cfg.heading.course_distance_sigmas * noise
                {
                    let course = dp[0].atan2(dp[1]);
                    let mut nav = *ins.state();
                    let (r, p, y_old) = euler_from_quat(&nav.q_nb);
                    nav.q_nb = quat_from_euler(r, p, course);
                    // Rotate the horizontal velocity by the same heading change.
                    let rot =
                        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -(course - y_old));
                    nav.vel = rot * nav.vel;
                    ins.set_state(nav);
                    let mut pm = *kf.covariance();
                    for j in 0..N {
                        pm[(2, j)] = 0.0;
                        pm[(j, 2)] = 0.0;
                    }
                    pm[(2, 2)] = cfg.sigma.heading.powi(2);
                    for j in 3..5 {
                        pm[(j, j)] = pm[(j, j)].max(1.0);
                    }
                    kf.set_covariance(pm).map_err(|e| NavError::Filter {
                        t: fix.t,
                        source: e,
                    })?;
                    heading_known = true;
                    heading_from_course_at = Some(fix.t);
                    // The reset breaks the linear chain: smooth from here on.
                    sm.reset();
                }
            }
            last_fix = Some(fix);
            let nav = *ins.state();
            let ant = antenna_position(&nav, &cfg.lever_arm);
            let dz = enu_difference((fix.lat, fix.lon, fix.h), ant);
            let report_ok = match (cfg.use_gnss_velocity, fix.vel) {
                (true, Some(v)) => {
                    let w = if a.dt > 0.0 {
                        a.dtheta / a.dt
                    } else {
                        cur.gyro
                    };
                    let va = antenna_velocity(&nav, &cfg.lever_arm, &w);
                    let mut z = SVector::<f64, 6>::zeros();
                    z.fixed_rows_mut::<3>(0).copy_from(&dz);
                    z.fixed_rows_mut::<3>(3).copy_from(&(v - va));
                    let m =
                        GnssPosVel::<N>::new(&nav, &cfg.lever_arm, &w, &fix.sigma, &fix.sigma_vel);
                    kf.update(&m, &z)
                        .map_err(|e| NavError::Filter {
                            t: fix.t,
                            source: e,
                        })?
                        .accepted
                }
                _ => {
                    let m = GnssPosition::<N>::new(&nav, &cfg.lever_arm, &fix.sigma);
                    kf.update(&m, &dz)
                        .map_err(|e| NavError::Filter {
                            t: fix.t,
                            source: e,
                        })?
                        .accepted
                }
            };
            if report_ok {
                out.gnss_updates += 1;
                let mut nav = *ins.state();
                let mut nominal = Nominal::<N> {
                    nav: &mut nav,
                    gyro_bias: &mut gyro_bias,
                    accel_bias: &mut accel_bias,
                };
                let dx = kf.inject(&mut nominal).map_err(|e| NavError::Filter {
                    t: fix.t,
                    source: e,
                })?;
                ins.set_state(nav);
                if cfg.smooth {
                    sm.log.record_injection(&dx);
                }
                if cfg.record_covariance {
                    out.pv_covariance
                        .push((fix.t, nav, pv_covariance(&nav, kf.covariance())));
                }
            } else {
                out.gnss_rejected += 1;
            }
            if cfg.smooth && heading_known {
                sm.start(ins.state(), &gyro_bias, &accel_bias, kf.covariance());
            }
            inc = b;
        }
        ins.step(&inc);
        pending_dt += inc.dt;
        steps_since += 1;
        if steps_since >= cfg.propagate_every && pending_dt > 0.0 {
            let m = model_at(linearization(&ins, &inc));
            if cfg.smooth {
                sm.accumulate(&m.transition(&SVector::zeros(), pending_dt));
            }
            kf.predict(&m, pending_dt).map_err(|e| NavError::Filter {
                t: cur.t,
                source: e,
            })?;
            pending_dt = 0.0;
            steps_since = 0;
            if cfg.smooth && !sm.nodes.is_empty() && sm.count >= 10 {
                sm.close(kf.covariance());
                sm.start(ins.state(), &gyro_bias, &accel_bias, kf.covariance());
            }
        }
        last_inc = Some(inc);
        prev = cur;
        out.imu_samples += 1;
        out.records.push(record::<N>(
            &ins,
            &kf,
            &gyro_bias,
            &accel_bias,
            &cfg.lever_arm,
        ));
    }
    let _ = last_inc;
    out.heading_from_course_at = heading_from_course_at;
    if cfg.smooth && !sm.nodes.is_empty() {
        sm.close(kf.covariance());
        sm.start(ins.state(), &gyro_bias, &accel_bias, kf.covariance());
        sm.log.finish(SVector::zeros(), *kf.covariance());
        let t_end = ins.state().t;
        let smoothed = sm.log.smooth().map_err(|e| NavError::Filter {
            t: t_end,
            source: e,
        })?;
        for ((nav, gb, ab), (dx, p)) in sm.nodes.iter().zip(&smoothed) {
            let (mut nav, mut gb, mut ab) = (*nav, *gb, *ab);
            let mut nominal = Nominal::<N> {
                nav: &mut nav,
                gyro_bias: &mut gb,
                accel_bias: &mut ab,
            };
            nominal.inject(dx);
            out.smoothed
                .push(record_from::<N>(&nav, p, &gb, &ab, &cfg.lever_arm));
        }
    }
    Ok(out)
}

/// Position (ENU metres) and velocity covariance from the error-state `P`.
fn pv_covariance<const N: usize>(nav: &NavState, p: &SMatrix<f64, N, N>) -> SMatrix<f64, 6, 6> {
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

fn record<const N: usize>(
    ins: &Strapdown,
    kf: &ErrorStateFilter<f64, N>,
    gyro_bias: &Vector3<f64>,
    accel_bias: &Vector3<f64>,
    lever: &Vector3<f64>,
) -> SolutionRecord {
    record_from::<N>(ins.state(), kf.covariance(), gyro_bias, accel_bias, lever)
}

fn record_from<const N: usize>(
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
