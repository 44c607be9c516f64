//! IMU samples, increments, datasheet units and the sensor error model of the
//! source paper (eqs. 1-4).
//!
//! Body frame right-forward-up; SI units inside (rad/s, m/s^2, s). Datasheet
//! units are converted only at the edges, through [`units`].

use nalgebra::{Matrix3, Vector3};

/// One IMU sample as rates: angular rate (rad/s) and specific force (m/s^2),
/// body frame, at time `t` (s, in the source's time scale).
///
/// Convention: a sample at `t_k` is the mean over the interval
/// `(t_{k-1}, t_k]` (what an IMU that integrates internally reports at its data
/// rate, and exactly `increment / dt` for increment files), so the increment
/// of that interval is `rate * dt`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuSample {
    /// Time (s).
    pub t: f64,
    /// Angular rate `omega_ib^b` (rad/s).
    pub gyro: Vector3<f64>,
    /// Specific force `f_ib^b` (m/s^2).
    pub accel: Vector3<f64>,
}

/// One IMU interval as increments over `(t - dt, t]`: `dtheta` (rad) and
/// `dv` (m/s), body frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuIncrement {
    /// End time of the interval (s).
    pub t: f64,
    /// Interval length (s).
    pub dt: f64,
    /// Angle increment (rad).
    pub dtheta: Vector3<f64>,
    /// Velocity increment (m/s).
    pub dv: Vector3<f64>,
}

impl ImuIncrement {
    /// The increment of the interval `(prev.t, cur.t]` from the mean rates
    /// reported at `cur.t` (see [`ImuSample`]).
    pub fn from_rates(prev: &ImuSample, cur: &ImuSample) -> Self {
        let dt = cur.t - prev.t;
        Self {
            t: cur.t,
            dt,
            dtheta: cur.gyro * dt,
            dv: cur.accel * dt,
        }
    }

    /// Split at `t_mid` (inside the interval) assuming constant rates:
    /// returns the parts before and after.
    pub fn split(&self, t_mid: f64) -> (ImuIncrement, ImuIncrement) {
        let a = ((t_mid - (self.t - self.dt)) / self.dt).clamp(0.0, 1.0);
        (
            ImuIncrement {
                t: t_mid,
                dt: self.dt * a,
                dtheta: self.dtheta * a,
                dv: self.dv * a,
            },
            ImuIncrement {
                t: self.t,
                dt: self.dt * (1.0 - a),
                dtheta: self.dtheta * (1.0 - a),
                dv: self.dv * (1.0 - a),
            },
        )
    }
}

/// Median specific-force magnitude, as a fraction of standard gravity,
/// outside which [`check_units`] refuses a recording (0.5 to 2: no platform
/// that navigates spends half its time in free fall or at 2 g).
pub const SPECIFIC_FORCE_RANGE: (f64, f64) = (0.5, 2.0);

/// Mean IMU sample rates [`check_units`] accepts (Hz): 1 Hz to 100 kHz.
pub const RATE_RANGE_HZ: (f64, f64) = (1.0, 1e5);

/// Median angular-rate magnitude above which [`check_units`] refuses a
/// recording (rad/s; 1 rad/s = 57 deg/s: a vehicle, a walker or a drone
/// turns much less than that half of the time, a deg/s gyro read as rad/s
/// reads 57 times its rate).
pub const MAX_MEDIAN_RATE: f64 = 1.0;

/// Check the units of a whole recording (SI, body axes, s): the mean sample
/// rate must be plausible, the median specific force about gravity and the
/// median angular rate modest.
/// A one-line error names the likely unit mistake.
pub fn check_units(imu: &[ImuSample]) -> Result<(), crate::error::NavError> {
    if imu.len() < 2 {
        return Ok(());
    }
    let (t0, t1) = (imu[0].t, imu[imu.len() - 1].t);
    let rate = (imu.len() - 1) as f64 / (t1 - t0);
    if !(RATE_RANGE_HZ.0..=RATE_RANGE_HZ.1).contains(&rate) {
        return Err(crate::error::NavError::Data(format!(
            "plausibility: the IMU's mean sample rate is {rate:.3} Hz over [{t0:.3}, {t1:.3}] s, outside {} to {} Hz: are the times in ms or us (check imu.time_unit in the set-up)?",
            RATE_RANGE_HZ.0, RATE_RANGE_HZ.1
        )));
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let f = median(imu.iter().map(|s| s.accel.norm()).collect());
    let w = median(imu.iter().map(|s| s.gyro.norm()).collect());
    let ratio = f / units::G0;
    if !(SPECIFIC_FORCE_RANGE.0..=SPECIFIC_FORCE_RANGE.1).contains(&ratio) {
        let hint = if (ratio * units::G0 - 1.0).abs() < 0.2 {
            "it looks like g read as m/s^2"
        } else if (ratio / units::G0 - 1.0).abs() < 0.2 {
            "it looks like m/s^2 read as g"
        } else {
            "a unit or scale mistake"
        };
        return Err(crate::error::NavError::Data(format!(
            "plausibility: the median specific force of the IMU is {f:.3} m/s^2, {ratio:.3} of gravity ({hint}): check imu.accel_unit in the set-up"
        )));
    }
    if w > MAX_MEDIAN_RATE {
        return Err(crate::error::NavError::Data(format!(
            "plausibility: the median angular rate of the IMU is {w:.2} rad/s ({:.0} deg/s; a deg/s gyro read as rad/s reads 57 times its rate): check imu.gyro_unit in the set-up",
            w.to_degrees()
        )));
    }
    Ok(())
}

/// Datasheet units to SI. Each function names the unit it converts from.
pub mod units {
    /// Standard gravity used by datasheets for `g` and `mg` (m/s^2).
    pub const G0: f64 = 9.806_65;
    const DEG: f64 = std::f64::consts::PI / 180.0;

    /// mg to m/s^2.
    pub fn mg(v: f64) -> f64 {
        v * 1e-3 * G0
    }
    /// ug/sqrt(Hz) (accelerometer noise density) to (m/s^2)/sqrt(Hz).
    pub fn ug_per_sqrt_hz(v: f64) -> f64 {
        v * 1e-6 * G0
    }
    /// ppm to a dimensionless scale factor.
    pub fn ppm(v: f64) -> f64 {
        v * 1e-6
    }
    /// deg to rad.
    pub fn deg(v: f64) -> f64 {
        v * DEG
    }
    /// deg/s to rad/s.
    pub fn deg_per_s(v: f64) -> f64 {
        v * DEG
    }
    /// deg/h to rad/s.
    pub fn deg_per_h(v: f64) -> f64 {
        v * DEG / 3600.0
    }
    /// deg/sqrt(h) (angle random walk) to rad/sqrt(s).
    pub fn deg_per_sqrt_h(v: f64) -> f64 {
        v * DEG / 60.0
    }
    /// (deg/s)/sqrt(Hz) (gyro noise density) to rad/sqrt(s).
    ///
    /// The paper's "random walk 0.05 deg/sqrt(Hz)" is read as this unit:
    /// 0.05 (deg/s)/sqrt(Hz) = 0.05 deg/sqrt(s) = 3 deg/sqrt(h).
    pub fn deg_per_s_per_sqrt_hz(v: f64) -> f64 {
        v * DEG
    }
    /// m/s/sqrt(h) (velocity random walk) to (m/s^2)/sqrt(Hz).
    pub fn m_per_s_per_sqrt_h(v: f64) -> f64 {
        v / 60.0
    }
    /// g to m/s^2.
    pub fn g(v: f64) -> f64 {
        v * G0
    }
}

/// Datasheet-level description of one sensor triad's errors (SI units).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TriadSpec {
    /// Constant bias `B_f`, 1 sigma per axis (rad/s or m/s^2).
    pub bias: f64,
    /// Scale-factor error `S`, 1 sigma (dimensionless).
    pub scale: f64,
    /// Cross-coupling `M`, 1 sigma (dimensionless).
    pub cross_coupling: f64,
    /// White-noise density (rad/s/sqrt(Hz) or m/s^2/sqrt(Hz)).
    pub noise_density: f64,
    /// First-order Gauss-Markov drift: steady-state sigma.
    pub gm_sigma: f64,
    /// First-order Gauss-Markov drift: correlation time (s).
    pub gm_tau: f64,
}

/// Specifications of a whole IMU.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ImuSpec {
    /// Gyroscopes (rad/s based).
    pub gyro: TriadSpec,
    /// Accelerometers (m/s^2 based).
    pub accel: TriadSpec,
}

impl ImuSpec {
    /// The paper's simulated small-UAV unit: accelerometer bias 8 mg, scale
    /// 1000 ppm, noise 100 ug/sqrt(Hz); gyro drift 100 deg/h, scale 1000 ppm,
    /// noise 0.05 (deg/s)/sqrt(Hz) (read as such; see [`units`]).
    pub fn paper_uav() -> Self {
        Self {
            gyro: TriadSpec {
                bias: units::deg_per_h(100.0),
                scale: units::ppm(1000.0),
                cross_coupling: 0.0,
                noise_density: units::deg_per_s_per_sqrt_hz(0.05),
                gm_sigma: units::deg_per_h(10.0),
                gm_tau: 300.0,
            },
            accel: TriadSpec {
                bias: units::mg(8.0),
                scale: units::ppm(1000.0),
                cross_coupling: 0.0,
                noise_density: units::ug_per_sqrt_hz(100.0),
                gm_sigma: units::mg(0.5),
                gm_tau: 300.0,
            },
        }
    }

    /// The paper's vehicle unit: accelerometer bias 4 mg, scale 400 ppm, noise
    /// 80 ug/sqrt(Hz); gyro drift 30 deg/h, scale 500 ppm, noise
    /// 0.03 (deg/s)/sqrt(Hz).
    pub fn paper_vehicle() -> Self {
        Self {
            gyro: TriadSpec {
                bias: units::deg_per_h(30.0),
                scale: units::ppm(500.0),
                cross_coupling: 0.0,
                noise_density: units::deg_per_s_per_sqrt_hz(0.03),
                gm_sigma: units::deg_per_h(5.0),
                gm_tau: 300.0,
            },
            accel: TriadSpec {
                bias: units::mg(4.0),
                scale: units::ppm(400.0),
                cross_coupling: 0.0,
                noise_density: units::ug_per_sqrt_hz(80.0),
                gm_sigma: units::mg(0.3),
                gm_tau: 300.0,
            },
        }
    }
}

/// The realised errors of one sensor triad (eqs. 1 and 3 of the paper,
/// without the vibro-pendulous term):
/// `measured = (I + diag(S) + M) true + B_f + b_gm + n`, with `M` the
/// off-diagonal cross-coupling and `b_gm` a first-order Gauss-Markov process
/// `b_gm[k+1] = exp(-dt/tau) b_gm[k] + w`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TriadErrors {
    /// `I + diag(S) + M`.
    pub gain: Matrix3<f64>,
    /// Constant bias.
    pub bias: Vector3<f64>,
    /// Current Gauss-Markov drift.
    pub gm: Vector3<f64>,
    /// Gauss-Markov correlation time (s); non-positive disables the drift.
    pub gm_tau: f64,
    /// Gauss-Markov steady-state sigma.
    pub gm_sigma: f64,
    /// White-noise density.
    pub noise_density: f64,
}

impl TriadErrors {
    /// No errors at all.
    pub fn none() -> Self {
        Self {
            gain: Matrix3::identity(),
            bias: Vector3::zeros(),
            gm: Vector3::zeros(),
            gm_tau: 0.0,
            gm_sigma: 0.0,
            noise_density: 0.0,
        }
    }

    /// Corrupt a true rate over a sample interval `dt` given three standard
    /// normal draws for the white noise and three for the Gauss-Markov step.
    /// The white noise of a density `d` sampled at `1/dt` has sigma `d / sqrt(dt)`.
    pub fn apply(
        &mut self,
        truth: &Vector3<f64>,
        dt: f64,
        white: &Vector3<f64>,
        gm_drive: &Vector3<f64>,
    ) -> Vector3<f64> {
        let k = self.step_constants(dt);
        self.apply_step(truth, &k, white, gm_drive)
    }

    /// The constants [`TriadErrors::apply`] derives from `dt` (the
    /// Gauss-Markov decay and drive gain, the white-noise sigma), computed
    /// once for a fixed-rate record and given to
    /// [`TriadErrors::apply_step`]: the same result as `apply` with that `dt`.
    pub fn step_constants(&self, dt: f64) -> TriadStep {
        TriadStep {
            dt,
            gm: (self.gm_tau > 0.0 && dt > 0.0).then(|| {
                let phi = (-dt / self.gm_tau).exp();
                (phi, self.gm_sigma * (1.0 - phi * phi).sqrt())
            }),
            noise: (dt > 0.0).then(|| self.noise_density / dt.sqrt()),
        }
    }

    /// [`TriadErrors::apply`] with the constants of its interval precomputed
    /// by [`TriadErrors::step_constants`].
    pub fn apply_step(
        &mut self,
        truth: &Vector3<f64>,
        k: &TriadStep,
        white: &Vector3<f64>,
        gm_drive: &Vector3<f64>,
    ) -> Vector3<f64> {
        if let Some((phi, q)) = k.gm {
            self.gm = self.gm * phi + gm_drive * q;
        }
        let noise = match k.noise {
            Some(sigma) => white * sigma,
            None => Vector3::zeros(),
        };
        self.gain * truth + self.bias + self.gm + noise
    }
}

/// The per-interval constants of [`TriadErrors::apply`] for one `dt`
/// ([`TriadErrors::step_constants`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TriadStep {
    /// The interval (s).
    pub dt: f64,
    /// Gauss-Markov decay `exp(-dt / tau)` and drive gain, when it drifts.
    pub gm: Option<(f64, f64)>,
    /// White-noise sigma `density / sqrt(dt)` (None for `dt <= 0`).
    pub noise: Option<f64>,
}
