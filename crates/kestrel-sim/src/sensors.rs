//! Sensor simulation: the IMU error model of kestrel-nav (bias, scale factor,
//! cross-coupling, white noise, Gauss-Markov drift, drawn per run from the
//! specs), explicit high-frequency content (vibration lines with random phase
//! and slow frequency wander; band-limited noise above a corner), and GNSS
//! position/velocity with a rate, noise, latency and outage windows.
//!
//! Vibration lines may sit at any frequency below Nyquist (rotor and engine
//! lines above 20 Hz, a walker's step content at 1.5-2.5 Hz). Content marked
//! "while moving" is scaled by `g(v) = min(v / v_full, 1)`, `v` the truth
//! speed over the sample interval and `v_full` = `HighFrequency::moving_speed`,
//! so a platform at rest sees only its sensor errors (a step-synchronous line
//! on a standing walker would be wrong: there are no steps).
//!
//! All randomness comes from a `ChaCha8Rng` seeded by the caller: the same
//! seed gives the same data on any machine and thread count.

use kestrel_nav::earth::radii;
use kestrel_nav::imu::{ImuSample, ImuSpec, TriadErrors, TriadSpec, TriadStep};
use kestrel_nav::integrator::GnssFix;
use kestrel_nav::mechanization::NavState;
use kestrel_signal::SignalFilter;
use kestrel_signal::design::{BandType, butter};
use nalgebra::{Matrix3, Vector3};
use rand::RngExt;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::SimError;

fn normal3(rng: &mut ChaCha8Rng) -> Vector3<f64> {
    Vector3::new(
        StandardNormal.sample(rng),
        StandardNormal.sample(rng),
        StandardNormal.sample(rng),
    )
}

/// Draw one triad's realised errors from its spec.
pub fn draw_triad(spec: &TriadSpec, rng: &mut ChaCha8Rng) -> TriadErrors {
    let s = normal3(rng) * spec.scale;
    let mut gain = Matrix3::identity() + Matrix3::from_diagonal(&s);
    for i in 0..3 {
        for j in 0..3 {
            if i != j {
                let m: f64 = StandardNormal.sample(rng);
                gain[(i, j)] += m * spec.cross_coupling;
            }
        }
    }
    TriadErrors {
        gain,
        bias: normal3(rng) * spec.bias,
        gm: normal3(rng) * spec.gm_sigma,
        gm_tau: spec.gm_tau,
        gm_sigma: spec.gm_sigma,
        noise_density: spec.noise_density,
    }
}

/// One vibration line.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VibrationLine {
    /// Centre frequency (Hz).
    pub freq_hz: f64,
    /// Amplitude per axis (deg/s for gyros, m/s^2 for accelerometers).
    pub amplitude: f64,
    /// Peak frequency wander (Hz), a slow sinusoidal drift of the line.
    #[serde(default)]
    pub wander_hz: f64,
    /// Gain per sensor axis (body right, forward, up; default 1 each), for
    /// content that is stronger on one axis (a walker's vertical bounce).
    #[serde(default = "unit_axes")]
    pub axes: [f64; 3],
    /// Present only while the platform moves (scaled by the truth speed, see
    /// the module documentation).
    #[serde(default)]
    pub while_moving: bool,
}

fn unit_axes() -> [f64; 3] {
    [1.0; 3]
}

fn default_moving_speed() -> f64 {
    0.5
}

/// High-frequency content added on every axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HighFrequency {
    /// Gyro vibration lines.
    #[serde(default)]
    pub gyro_lines: Vec<VibrationLine>,
    /// Accelerometer vibration lines.
    #[serde(default)]
    pub accel_lines: Vec<VibrationLine>,
    /// Corner of the band-limited noise (Hz); 0 disables it.
    #[serde(default)]
    pub noise_corner_hz: f64,
    /// RMS of the band-limited gyro noise (deg/s).
    #[serde(default)]
    pub gyro_noise_rms_deg_s: f64,
    /// RMS of the band-limited accelerometer noise (m/s^2).
    #[serde(default)]
    pub accel_noise_rms: f64,
    /// The band-limited noise is present only while moving.
    #[serde(default)]
    pub noise_while_moving: bool,
    /// Speed (m/s) from which "while moving" content has its full amplitude
    /// (default 0.5 m/s); below it the amplitude scales with the speed.
    #[serde(default = "default_moving_speed")]
    pub moving_speed: f64,
}

impl Default for HighFrequency {
    fn default() -> Self {
        Self {
            gyro_lines: Vec::new(),
            accel_lines: Vec::new(),
            noise_corner_hz: 0.0,
            gyro_noise_rms_deg_s: 0.0,
            accel_noise_rms: 0.0,
            noise_while_moving: false,
            moving_speed: default_moving_speed(),
        }
    }
}

impl HighFrequency {
    /// Check the content against the IMU rate; errors name the field.
    pub fn validate(&self, rate_hz: f64) -> Result<(), SimError> {
        let nyq = rate_hz / 2.0;
        for (name, lines) in [
            ("gyro_lines", &self.gyro_lines),
            ("accel_lines", &self.accel_lines),
        ] {
            for (i, l) in lines.iter().enumerate() {
                let f = format!("high_frequency.{name}[{i}]");
                if !(l.freq_hz > 0.0 && l.freq_hz < nyq) {
                    return Err(SimError::Scenario(format!(
                        "{f}.freq_hz {} must be in (0, {nyq}) (below Nyquist)",
                        l.freq_hz
                    )));
                }
                if !(l.amplitude >= 0.0 && l.amplitude.is_finite()) {
                    return Err(SimError::Scenario(format!(
                        "{f}.amplitude {} must be >= 0",
                        l.amplitude
                    )));
                }
                if !(l.wander_hz >= 0.0 && l.wander_hz < l.freq_hz) {
                    return Err(SimError::Scenario(format!(
                        "{f}.wander_hz {} must be in [0, freq_hz)",
                        l.wander_hz
                    )));
                }
                if l.axes.iter().any(|a| !a.is_finite()) {
                    return Err(SimError::Scenario(format!("{f}.axes must be finite")));
                }
            }
        }
        if !(self.noise_corner_hz >= 0.0 && self.noise_corner_hz < nyq) {
            return Err(SimError::Scenario(format!(
                "high_frequency.noise_corner_hz {} must be in [0, {nyq})",
                self.noise_corner_hz
            )));
        }
        if !(self.moving_speed > 0.0 && self.moving_speed.is_finite()) {
            return Err(SimError::Scenario(format!(
                "high_frequency.moving_speed {} must be > 0",
                self.moving_speed
            )));
        }
        Ok(())
    }
}

/// GNSS receiver simulation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GnssSpec {
    /// Output rate (Hz); 0 for no GNSS.
    pub rate_hz: f64,
    /// Position noise per ENU axis, 1 sigma (m).
    pub sigma_m: [f64; 3],
    /// Velocity noise per ENU axis, 1 sigma (m/s); 0 for position-only fixes.
    #[serde(default)]
    pub vel_sigma: f64,
    /// Latency (s): a fix labelled `t` measures the truth at `t - latency`.
    #[serde(default)]
    pub latency_s: f64,
    /// Outage windows `[start, end)` (s).
    #[serde(default)]
    pub outages: Vec<[f64; 2]>,
}

struct Line {
    amp: f64,
    /// `2 pi f0` (rad/s).
    w0: f64,
    /// The phase excursion of the wander, `wander / (wp / 2 pi)` (rad).
    wander_amp: f64,
    phase: f64,
    wander_phase: f64,
    while_moving: bool,
}

/// Angular rate of the slow frequency wander of a line: a 20 s period.
const WANDER_RATE: f64 = std::f64::consts::TAU / 20.0;

/// Per-axis high-pass filters (gyro, accel) and their output scales.
type BandNoise = ([Vec<kestrel_signal::Sos<f64>>; 2], [f64; 2]);

/// The IMU corruption of one run.
pub struct ImuCorruptor {
    gyro: TriadErrors,
    accel: TriadErrors,
    lines: [Vec<Line>; 2],
    hf: Option<BandNoise>,
    noise_while_moving: bool,
    moving_speed: f64,
    /// The step constants of both triads for the last `dt` (gyro, accel).
    steps: Option<(TriadStep, TriadStep)>,
}

impl ImuCorruptor {
    /// Draw a run's sensor errors and high-frequency phases.
    pub fn new(
        spec: &ImuSpec,
        hf: &HighFrequency,
        rate_hz: f64,
        rng: &mut ChaCha8Rng,
    ) -> Result<Self, SimError> {
        let gyro = draw_triad(&spec.gyro, rng);
        let accel = draw_triad(&spec.accel, rng);
        let mut mk = |ls: &[VibrationLine], scale: f64| -> Vec<Line> {
            let mut v = Vec::new();
            for l in ls {
                for axis in 0..3 {
                    v.push(Line {
                        amp: l.amplitude * scale * l.axes[axis],
                        while_moving: l.while_moving,
                        w0: std::f64::consts::TAU * l.freq_hz,
                        wander_amp: l.wander_hz / (WANDER_RATE / std::f64::consts::TAU),
                        phase: rng.random_range(0.0..std::f64::consts::TAU),
                        wander_phase: rng.random_range(0.0..std::f64::consts::TAU),
                    });
                }
            }
            v
        };
        let lines = [
            mk(&hf.gyro_lines, 1f64.to_radians()),
            mk(&hf.accel_lines, 1.0),
        ];
        let hf_filters = if hf.noise_corner_hz > 0.0 {
            let d = butter(4, &[hf.noise_corner_hz], BandType::Highpass, rate_hz)?;
            // Unit white noise through the high-pass keeps about 1 - 2 fc / fs of
            // its variance; scale so the output has the requested RMS.
            let keep = (1.0 - 2.0 * hf.noise_corner_hz / rate_hz).max(1e-6).sqrt();
            let f: [Vec<kestrel_signal::Sos<f64>>; 2] = [
                (0..3).map(|_| d.into_filter()).collect(),
                (0..3).map(|_| d.into_filter()).collect(),
            ];
            Some((
                f,
                [
                    hf.gyro_noise_rms_deg_s.to_radians() / keep,
                    hf.accel_noise_rms / keep,
                ],
            ))
        } else {
            None
        };
        Ok(Self {
            gyro,
            accel,
            lines,
            hf: hf_filters,
            noise_while_moving: hf.noise_while_moving,
            moving_speed: hf.moving_speed,
            steps: None,
        })
    }

    /// The realised gyro errors.
    pub fn gyro_errors(&self) -> &TriadErrors {
        &self.gyro
    }

    /// The realised accelerometer errors.
    pub fn accel_errors(&self) -> &TriadErrors {
        &self.accel
    }

    fn hf_term(&mut self, which: usize, t: f64, gain: f64, rng: &mut ChaCha8Rng) -> Vector3<f64> {
        let mut v = Vector3::zeros();
        let wt = WANDER_RATE * t;
        for line in self.lines[which].chunks_exact(3) {
            for (axis, l) in line.iter().enumerate() {
                // Phase of a line whose frequency wanders sinusoidally with a 20 s period.
                let phase = l.w0 * t + l.wander_amp * (1.0 - (wt + l.wander_phase).cos()) + l.phase;
                if l.while_moving {
                    v[axis] += gain * l.amp * phase.sin();
                } else {
                    v[axis] += l.amp * phase.sin();
                }
            }
        }
        if let Some((filters, scale)) = &mut self.hf {
            for axis in 0..3 {
                let w: f64 = StandardNormal.sample(rng);
                // The filter runs at rest too, so its state is continuous.
                let x = filters[which][axis].process(w) * scale[which];
                v[axis] += if self.noise_while_moving { gain * x } else { x };
            }
        }
        v
    }

    /// Corrupt one error-free sample (interval mean over `dt`), with all
    /// "while moving" content at full amplitude.
    pub fn corrupt(&mut self, s: &ImuSample, dt: f64, rng: &mut ChaCha8Rng) -> ImuSample {
        self.corrupt_at_speed(s, dt, f64::INFINITY, rng)
    }

    /// Corrupt one error-free sample whose interval has truth speed `speed`
    /// (m/s): "while moving" content is scaled by `min(speed / moving_speed, 1)`.
    pub fn corrupt_at_speed(
        &mut self,
        s: &ImuSample,
        dt: f64,
        speed: f64,
        rng: &mut ChaCha8Rng,
    ) -> ImuSample {
        let gain = (speed / self.moving_speed).clamp(0.0, 1.0);
        let (wg, dg, wa, da) = (normal3(rng), normal3(rng), normal3(rng), normal3(rng));
        // The interval's constants once per rate, not per sample.
        let (kg, ka) = match self.steps {
            Some((kg, ka)) if kg.dt.to_bits() == dt.to_bits() => (kg, ka),
            _ => {
                let k = (self.gyro.step_constants(dt), self.accel.step_constants(dt));
                self.steps = Some(k);
                k
            }
        };
        let mut gyro = self.gyro.apply_step(&s.gyro, &kg, &wg, &dg);
        let mut accel = self.accel.apply_step(&s.accel, &ka, &wa, &da);
        let t_mid = s.t - dt / 2.0;
        gyro += self.hf_term(0, t_mid, gain, rng);
        accel += self.hf_term(1, t_mid, gain, rng);
        ImuSample {
            t: s.t,
            gyro,
            accel,
        }
    }
}

/// The true antenna position (lat, lon, h) at `t`: [`truth_at`] moved by
/// the lever arm `lever` (body frame, m).
pub fn truth_antenna_at(
    truth: &[NavState],
    t: f64,
    lever: &nalgebra::Vector3<f64>,
) -> Option<(f64, f64, f64)> {
    truth_at(truth, t).map(|s| kestrel_nav::gnss::antenna_position(&s, lever))
}

/// Linear interpolation of the truth at `t` (inside the trajectory).
pub fn truth_at(truth: &[NavState], t: f64) -> Option<NavState> {
    match bracket(truth, truth.partition_point(|s| s.t < t), t)? {
        Bracket::At(s) => Some(*s),
        Bracket::Between(a, b, w) => {
            let (lat, lon, h) = lerp_position(a, b, w);
            Some(NavState {
                t,
                lat,
                lon,
                h,
                vel: a.vel + (b.vel - a.vel) * w,
                q_nb: a.q_nb.slerp(&b.q_nb, w),
            })
        }
    }
}

/// Where `t` falls in `truth`, given `i`, the first sample at or after it.
enum Bracket<'a> {
    /// On the first sample.
    At(&'a NavState),
    /// Between two samples, at weight `w` from the first.
    Between(&'a NavState, &'a NavState, f64),
}

/// [`truth_at`]'s bracket of `t` (`None` outside the trajectory).
fn bracket(truth: &[NavState], i: usize, t: f64) -> Option<Bracket<'_>> {
    if i == 0 {
        return truth.first().filter(|s| s.t == t).map(Bracket::At);
    }
    let (a, b) = (truth.get(i - 1)?, truth.get(i)?);
    Some(Bracket::Between(a, b, (t - a.t) / (b.t - a.t)))
}

/// The position `w` of the way from `a` to `b`.
fn lerp_position(a: &NavState, b: &NavState, w: f64) -> (f64, f64, f64) {
    (
        a.lat + w * (b.lat - a.lat),
        a.lon + w * (b.lon - a.lon),
        a.h + w * (b.h - a.h),
    )
}

/// The truth's position `(lat, lon, h)` at times that mostly increase, bit
/// for bit that of [`truth_at`] (the same interpolation, without the
/// attitude's slerp), found by walking on from the previous time's index
/// instead of a search over the whole trajectory (a time earlier than the
/// previous one, or not a number, searches again).
#[derive(Debug, Clone)]
pub struct TruthWalk<'a> {
    truth: &'a [NavState],
    /// `truth_at`'s index for `last_t`: the first sample at or after it.
    i: usize,
    last_t: f64,
}

impl<'a> TruthWalk<'a> {
    /// A walk over `truth` (sorted by time, as the simulator writes it).
    pub fn new(truth: &'a [NavState]) -> Self {
        Self {
            truth,
            i: 0,
            last_t: f64::NEG_INFINITY,
        }
    }

    /// The position of [`truth_at`]`(truth, t)`.
    pub fn position_at(&mut self, t: f64) -> Option<(f64, f64, f64)> {
        let truth = self.truth;
        if t >= self.last_t {
            while self.i < truth.len() && truth[self.i].t < t {
                self.i += 1;
            }
        } else {
            self.i = truth.partition_point(|s| s.t < t);
        }
        self.last_t = t;
        Some(match bracket(truth, self.i, t)? {
            Bracket::At(s) => (s.lat, s.lon, s.h),
            Bracket::Between(a, b, w) => lerp_position(a, b, w),
        })
    }
}

/// Simulated GNSS fixes of the antenna at `lever` (body frame).
pub fn simulate_gnss(
    truth: &[NavState],
    spec: &GnssSpec,
    lever: &Vector3<f64>,
    rng: &mut ChaCha8Rng,
) -> Vec<GnssFix> {
    if !(spec.rate_hz > 0.0) || truth.len() < 2 {
        return Vec::new();
    }
    let (t0, t1) = (truth[0].t, truth[truth.len() - 1].t);
    let mut out = Vec::new();
    let mut k = 1u64;
    loop {
        let t = t0 + k as f64 / spec.rate_hz;
        k += 1;
        if t > t1 {
            break;
        }
        let noise = normal3(rng).component_mul(&Vector3::from(spec.sigma_m));
        let vnoise = normal3(rng) * spec.vel_sigma;
        if spec.outages.iter().any(|w| t >= w[0] && t < w[1]) {
            continue;
        }
        let Some(s) = truth_at(truth, t - spec.latency_s) else {
            continue;
        };
        let ant = kestrel_nav::gnss::antenna_position(&s, lever);
        let (rm, rn) = radii(ant.0);
        out.push(GnssFix {
            t,
            lat: ant.0 + noise[1] / (rm + ant.2),
            lon: ant.1 + noise[0] / ((rn + ant.2) * ant.0.cos()),
            h: ant.2 + noise[2],
            sigma: Vector3::from(spec.sigma_m),
            vel: (spec.vel_sigma > 0.0).then(|| s.vel + vnoise),
            sigma_vel: Vector3::repeat(spec.vel_sigma.max(1e-3)),
        });
    }
    out
}

/// A simulated wheel-speed sensor (odometer) of a land vehicle.
///
/// It reads the truth's forward speed in the body frame (the simulator's
/// vehicles have body = vehicle frame and do not slide outside a
/// [`crate::motion::Segment::Skid`], whose sideways velocity the wheels do
/// not see), with a scale-factor error, white noise and a resolution:
/// `y = round((1 + scale) u + sigma n, quantum)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WheelSpeedSpec {
    /// Readings per second (default 10; at most the truth's rate).
    pub rate_hz: f64,
    /// Scale-factor error (a fraction: 0.02 reads 2 % fast; default 0.02,
    /// a tyre a few millimetres larger than its nominal radius).
    pub scale: f64,
    /// White noise per reading (m/s; default 0.05).
    pub sigma: f64,
    /// Resolution (m/s; default 0.01; 0: none).
    pub quantum: f64,
}

impl Default for WheelSpeedSpec {
    fn default() -> Self {
        Self {
            rate_hz: 10.0,
            scale: 0.02,
            sigma: 0.05,
            quantum: 0.01,
        }
    }
}

/// [`simulate_wheel_speed`] with its own generator for run `seed` (a
/// stream apart from the IMU's and the GNSS's: the same seed gives the same
/// readings whatever else was drawn).
pub fn wheel_speed_for_seed(
    truth: &[NavState],
    spec: &WheelSpeedSpec,
    seed: u64,
) -> Result<Vec<kestrel_nav::odometer::WheelSpeed>, SimError> {
    use rand::SeedableRng;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(0x6f64_6f6d);
    simulate_wheel_speed(truth, spec, &mut rng)
}

/// Simulated wheel-speed readings over `truth` (see [`WheelSpeedSpec`]),
/// the noise drawn from `rng`.
pub fn simulate_wheel_speed(
    truth: &[NavState],
    spec: &WheelSpeedSpec,
    rng: &mut ChaCha8Rng,
) -> Result<Vec<kestrel_nav::odometer::WheelSpeed>, SimError> {
    let finite = [spec.rate_hz, spec.scale, spec.sigma, spec.quantum]
        .iter()
        .all(|v| v.is_finite());
    if !finite || !(spec.rate_hz > 0.0) || spec.sigma < 0.0 || spec.quantum < 0.0 {
        return Err(SimError::Scenario(format!(
            "wheel-speed sensor: rate {} Hz, sigma {} m/s, quantum {} m/s: expected a rate > 0 and sigma, quantum >= 0",
            spec.rate_hz, spec.sigma, spec.quantum
        )));
    }
    if truth.len() < 2 {
        return Ok(Vec::new());
    }
    let (t0, t1) = (truth[0].t, truth[truth.len() - 1].t);
    let mut out = Vec::new();
    let mut k = 1u64;
    loop {
        let t = t0 + k as f64 / spec.rate_hz;
        k += 1;
        if t > t1 {
            break;
        }
        let n: f64 = StandardNormal.sample(rng);
        let Some(s) = truth_at(truth, t) else {
            continue;
        };
        let u = (s.q_nb.inverse() * s.vel)[1];
        let mut y = (1.0 + spec.scale) * u + spec.sigma * n;
        if spec.quantum > 0.0 {
            y = (y / spec.quantum).round() * spec.quantum;
        }
        out.push(kestrel_nav::odometer::WheelSpeed { t, speed: y });
    }
    Ok(out)
}
