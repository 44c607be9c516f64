//! Scenarios: a motion, a sensor description in datasheet units, the
//! high-frequency content, the GNSS receiver and the filter set-up, as one
//! JSON file a user can copy and edit. Built-ins: `paper-uav`,
//! `paper-vehicle`, `static`, and the consumer-MEMS platforms `pedestrian`,
//! `ugv` and `slow-rover` (the files under `crates/kestrel-sim/scenarios/`).
//!
//! A scenario also says how the IMU is written in the files (`imu_axes`, a
//! signed permutation of the body frame, see [`crate::axes`]; default `RFU`,
//! the body frame) and how the filter starts (`filter.init`: `given`, the
//! truth-perturbed state, or `auto`, alignment from the data alone). The
//! in-memory realisation ([`SimData`]) is always in the body frame.

use kestrel_nav::imu::{ImuSample, ImuSpec, TriadSpec, units};
use kestrel_nav::integrator::GnssFix;
use kestrel_nav::mechanization::NavState;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::SimError;
use crate::axes::ImuAxes;
use crate::inverse;
use crate::motion::Motion;
use crate::sensors::{GnssSpec, HighFrequency, ImuCorruptor, simulate_gnss};

/// Accelerometer errors in datasheet units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AccelSheet {
    /// Bias, 1 sigma (mg).
    pub bias_mg: f64,
    /// Scale-factor error, 1 sigma (ppm).
    pub scale_ppm: f64,
    /// Cross-coupling, 1 sigma (ppm).
    #[serde(default)]
    pub cross_coupling_ppm: f64,
    /// White noise density (ug/sqrt(Hz)).
    pub noise_ug_per_sqrt_hz: f64,
    /// Gauss-Markov sigma (mg).
    #[serde(default)]
    pub gm_sigma_mg: f64,
    /// Gauss-Markov correlation time (s).
    #[serde(default)]
    pub gm_tau_s: f64,
}

/// Gyro errors in datasheet units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GyroSheet {
    /// Bias (drift), 1 sigma (deg/h).
    pub bias_deg_h: f64,
    /// Scale-factor error, 1 sigma (ppm).
    pub scale_ppm: f64,
    /// Cross-coupling, 1 sigma (ppm).
    #[serde(default)]
    pub cross_coupling_ppm: f64,
    /// White noise density ((deg/s)/sqrt(Hz); the paper's "deg/sqrt(Hz)").
    pub noise_deg_s_per_sqrt_hz: f64,
    /// Gauss-Markov sigma (deg/h).
    #[serde(default)]
    pub gm_sigma_deg_h: f64,
    /// Gauss-Markov correlation time (s).
    #[serde(default)]
    pub gm_tau_s: f64,
}

/// Both triads.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImuSheet {
    /// Accelerometers.
    pub accel: AccelSheet,
    /// Gyroscopes.
    pub gyro: GyroSheet,
}

impl ImuSheet {
    /// To SI.
    pub fn to_spec(&self) -> ImuSpec {
        let (a, g) = (&self.accel, &self.gyro);
        ImuSpec {
            accel: TriadSpec {
                bias: units::mg(a.bias_mg),
                scale: units::ppm(a.scale_ppm),
                cross_coupling: units::ppm(a.cross_coupling_ppm),
                noise_density: units::ug_per_sqrt_hz(a.noise_ug_per_sqrt_hz),
                gm_sigma: units::mg(a.gm_sigma_mg),
                gm_tau: a.gm_tau_s,
            },
            gyro: TriadSpec {
                bias: units::deg_per_h(g.bias_deg_h),
                scale: units::ppm(g.scale_ppm),
                cross_coupling: units::ppm(g.cross_coupling_ppm),
                noise_density: units::deg_per_s_per_sqrt_hz(g.noise_deg_s_per_sqrt_hz),
                gm_sigma: units::deg_per_h(g.gm_sigma_deg_h),
                gm_tau: g.gm_tau_s,
            },
        }
    }
}

/// How the filter of a scenario run starts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FilterInit {
    /// The true initial state perturbed by errors drawn from
    /// `initial_sigma` (`Initialization::Given`).
    #[default]
    Given,
    /// No truth: `Initialization::Auto` (static span or levelling in
    /// motion), heading unknown (GNSS course or the yaw estimator).
    Auto,
}

/// How the filter of a scenario run is set up.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FilterSetup {
    /// `18` or `15`.
    #[serde(default = "default_model")]
    pub model: u32,
    /// Ignore GNSS (INS only).
    #[serde(default)]
    pub ins_only: bool,
    /// Initial errors, 1 sigma: level attitude (deg), heading (deg),
    /// velocity (m/s), position (m). With `init = given` they are drawn per
    /// run and given to the filter as P0; with `auto` they are the filter's
    /// P0 once aligned.
    pub initial_sigma: [f64; 4],
    /// Propagate the covariance every k samples.
    #[serde(default = "one")]
    pub propagate_every: usize,
    /// Start-up: `given` (default) or `auto`.
    #[serde(default)]
    pub init: FilterInit,
    /// With `auto`: horizontal speed (m/s) above which the GNSS course may
    /// set the heading; default `HeadingConfig::default().course_speed`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub course_speed: Option<f64>,
}

fn default_model() -> u32 {
    18
}
fn one() -> usize {
    1
}

/// A whole scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Name.
    pub name: String,
    /// What it reproduces.
    #[serde(default)]
    pub description: String,
    /// IMU rate (Hz).
    pub rate_hz: f64,
    /// Motion.
    pub motion: Motion,
    /// IMU errors.
    pub imu: ImuSheet,
    /// High-frequency content.
    #[serde(default)]
    pub high_frequency: HighFrequency,
    /// GNSS receiver.
    pub gnss: GnssSpec,
    /// Antenna lever arm, body right-forward-up (m), whatever `imu_axes`.
    #[serde(default)]
    pub lever_arm: [f64; 3],
    /// The axes `imu.csv` is written in (default `RFU`, the body frame).
    #[serde(default)]
    pub imu_axes: ImuAxes,
    /// Filter set-up.
    pub filter: FilterSetup,
    /// Score from this many seconds after the first sample on (default 0).
    #[serde(default)]
    pub score_from_s: f64,
}

/// Most IMU samples a scenario may ask for (duration times rate), checked
/// before anything is allocated: about 28 hours at 100 Hz.
pub const MAX_SAMPLES: usize = 10_000_000;

/// Highest GNSS rate a scenario may ask for (Hz).
pub const MAX_GNSS_RATE_HZ: f64 = 100.0;

/// The built-in scenario names.
pub const BUILT_IN: [&str; 6] = [
    "paper-uav",
    "paper-vehicle",
    "static",
    "pedestrian",
    "ugv",
    "slow-rover",
];

impl Scenario {
    /// A built-in scenario by name.
    pub fn built_in(name: &str) -> Result<Self, SimError> {
        let text = match name {
            "paper-uav" => include_str!("../scenarios/paper-uav.json"),
            "paper-vehicle" => include_str!("../scenarios/paper-vehicle.json"),
            "static" => include_str!("../scenarios/static.json"),
            "pedestrian" => include_str!("../scenarios/pedestrian.json"),
            "ugv" => include_str!("../scenarios/ugv.json"),
            "slow-rover" => include_str!("../scenarios/slow-rover.json"),
            _ => {
                return Err(SimError::UnknownScenario(format!(
                    "unknown scenario '{name}': built-ins are {}, or give a JSON file",
                    BUILT_IN.join(", ")
                )));
            }
        };
        Self::from_json(text)
    }

    /// Parse a scenario file's text.
    pub fn from_json(text: &str) -> Result<Self, SimError> {
        let s: Scenario =
            serde_json::from_str(text).map_err(|e| SimError::Scenario(e.to_string()))?;
        s.validate()?;
        Ok(s)
    }

    /// The scenario as pretty JSON (the exact parameters, for reproduction).
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    fn validate(&self) -> Result<(), SimError> {
        if !(self.rate_hz > 0.0 && self.rate_hz <= 10_000.0) {
            return Err(SimError::Scenario(format!(
                "rate_hz {} must be in (0, 10000]",
                self.rate_hz
            )));
        }
        if kestrel_nav::integrator::ModelKind::from_states(self.filter.model).is_none() {
            return Err(SimError::Scenario(format!(
                "filter.model {} must be {}",
                self.filter.model,
                kestrel_nav::integrator::ModelKind::CHOICES
            )));
        }
        if self.gnss.sigma_m.iter().any(|s| !(*s > 0.0)) {
            return Err(SimError::Scenario("gnss.sigma_m must be > 0".into()));
        }
        if let Some(v) = self.filter.course_speed
            && !(v >= 0.0 && v.is_finite())
        {
            return Err(SimError::Scenario(format!(
                "filter.course_speed {v} must be >= 0 m/s"
            )));
        }
        if !(self.score_from_s >= 0.0 && self.score_from_s.is_finite()) {
            return Err(SimError::Scenario(format!(
                "score_from_s {} must be >= 0 s",
                self.score_from_s
            )));
        }
        self.high_frequency.validate(self.rate_hz)?;
        if !(self.gnss.rate_hz >= 0.0 && self.gnss.rate_hz <= MAX_GNSS_RATE_HZ) {
            return Err(SimError::Scenario(format!(
                "gnss.rate_hz {} must be in [0, {MAX_GNSS_RATE_HZ}]",
                self.gnss.rate_hz
            )));
        }
        let duration = self.motion.duration()?;
        let samples = duration * self.rate_hz;
        if !(samples <= MAX_SAMPLES as f64) {
            return Err(SimError::Scenario(format!(
                "{duration} s at {} Hz is {samples:.3e} IMU samples: at most {MAX_SAMPLES:.0e} (shorten the motion or lower rate_hz)",
                self.rate_hz
            )));
        }
        Ok(())
    }
}

/// The error-free part of a scenario, computed once and shared by all runs.
#[derive(Debug, Clone)]
pub struct CleanData {
    /// Truth at the IMU rate.
    pub truth: Vec<NavState>,
    /// Error-free IMU samples (interval means).
    pub imu: Vec<ImuSample>,
}

/// One seeded realisation.
#[derive(Debug, Clone)]
pub struct SimData {
    /// Truth at the IMU rate.
    pub truth: Vec<NavState>,
    /// Corrupted IMU samples.
    pub imu: Vec<ImuSample>,
    /// GNSS fixes (antenna).
    pub gnss: Vec<GnssFix>,
    /// The seed of this realisation.
    pub seed: u64,
}

impl Scenario {
    /// Truth and error-free IMU output, `duration` optionally shortened.
    pub fn clean(&self, duration: Option<f64>) -> Result<CleanData, SimError> {
        let truth = self.motion.generate(self.rate_hz, duration)?;
        let incs = inverse::increments(&truth);
        let imu = inverse::rates(truth[0].t, &incs);
        Ok(CleanData { truth, imu })
    }

    /// A seeded realisation from precomputed clean data.
    pub fn realise(&self, clean: &CleanData, seed: u64) -> Result<SimData, SimError> {
        let mut imu = Vec::new();
        let gnss = self.realise_into(clean, seed, &mut imu)?;
        Ok(SimData {
            truth: clean.truth.clone(),
            imu,
            gnss,
            seed,
        })
    }

    /// The sensor part of [`Scenario::realise`] without copying the truth
    /// (it is `clean.truth`): the corrupted IMU samples are written into
    /// `imu` (cleared first, its allocation reused across runs) and the GNSS
    /// fixes returned. The same numbers as `realise` for the same seed.
    pub fn realise_into(
        &self,
        clean: &CleanData,
        seed: u64,
        imu: &mut Vec<ImuSample>,
    ) -> Result<Vec<GnssFix>, SimError> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut corr = ImuCorruptor::new(
            &self.imu.to_spec(),
            &self.high_frequency,
            self.rate_hz,
            &mut rng,
        )?;
        let dt = 1.0 / self.rate_hz;
        // Truth speed over each sample's interval (mean of its two ends; the
        // first sample's interval is its own end twice).
        let v = |j: usize| clean.truth.get(j).map_or(0.0, |s| s.vel.norm());
        let mut v_prev = v(0);
        imu.clear();
        imu.reserve(clean.imu.len());
        imu.extend(clean.imu.iter().enumerate().map(|(k, s)| {
            let vk = v(k);
            let speed = 0.5 * (v_prev + vk);
            v_prev = vk;
            corr.corrupt_at_speed(s, dt, speed, &mut rng)
        }));
        let mut grng = ChaCha8Rng::seed_from_u64(seed ^ 0x6e55_0000_0000_0001);
        Ok(simulate_gnss(
            &clean.truth,
            &self.gnss,
            &nalgebra::Vector3::from(self.lever_arm),
            &mut grng,
        ))
    }

    /// IMU samples (body frame) in the axes of the scenario's files.
    pub fn imu_in_file_axes(&self, imu: &[ImuSample]) -> Vec<ImuSample> {
        imu.iter().map(|s| self.imu_axes.to_sensor(s)).collect()
    }

    /// Truth, IMU (body frame) and GNSS of one seeded run.
    pub fn simulate(&self, seed: u64, duration: Option<f64>) -> Result<SimData, SimError> {
        let clean = self.clean(duration)?;
        self.realise(&clean, seed)
    }
}
