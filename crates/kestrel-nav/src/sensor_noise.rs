//! Know your sensor: spectra, vibration lines and Allan deviation of an IMU
//! recording, turned into datasheet units and into the noise parameters of
//! the 18- and 15-state models.
//!
//! Welch and Allan assume a constant sample period; recordings with jitter
//! (drive_0708: 8 to 11 ms, plus dropped logger duplicates) are analysed at
//! their median period, which is what the filter assumes too.

use kestrel_signal::PrefilterSpec;
use kestrel_signal::analysis::{
    AllanCurve, AllanFit, Line, Psd, allan, density_from_psd, find_lines, fit_allan, welch,
};

use crate::error::NavError;
use crate::imu::ImuSample;
use crate::model::InsNoise;

/// Channel names in order: gyro x, y, z (rad/s), accel x, y, z (m/s^2).
pub const CHANNELS: [&str; 6] = [
    "gyro_x", "gyro_y", "gyro_z", "accel_x", "accel_y", "accel_z",
];

/// The analysis of one channel.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelAnalysis {
    /// Channel name.
    pub name: &'static str,
    /// One-sided PSD (SI units^2 / Hz).
    pub psd: Psd,
    /// White-noise density from the PSD floor above 2 Hz (two-sided, SI/sqrt(Hz)).
    pub white_density: f64,
    /// Spectral lines, strongest first.
    pub lines: Vec<Line>,
    /// Allan deviation.
    pub allan: AllanCurve,
    /// Its fitted coefficients.
    pub fit: Option<AllanFit>,
}

/// The whole report.
#[derive(Debug, Clone, PartialEq)]
pub struct NoiseReport {
    /// Sample rate used (Hz).
    pub fs: f64,
    /// Number of samples analysed.
    pub samples: usize,
    /// Per channel.
    pub channels: Vec<ChannelAnalysis>,
}

/// Analyse `imu` (constant-period assumption at the median period).
pub fn analyse(imu: &[ImuSample]) -> Result<NoiseReport, NavError> {
    if imu.len() < 256 {
        return Err(NavError::Data(format!(
            "need at least 256 IMU samples to analyse, got {}",
            imu.len()
        )));
    }
    let mut d: Vec<f64> = imu.windows(2).map(|w| w[1].t - w[0].t).collect();
    d.sort_by(f64::total_cmp);
    let tau0 = d[d.len() / 2];
    let fs = 1.0 / tau0;
    // About 0.2 Hz resolution (5 s segments), fewer samples permitting.
    let nperseg = ((5.0 * fs) as usize)
        .next_power_of_two()
        .min(imu.len().next_power_of_two() / 2)
        .max(64);
    let mut channels = Vec::new();
    for (c, name) in CHANNELS.iter().enumerate() {
        let x: Vec<f64> = imu
            .iter()
            .map(|s| if c < 3 { s.gyro[c] } else { s.accel[c - 3] })
            .collect();
        let psd = welch(&x, fs, nperseg)?;
        let mut floor: Vec<f64> = psd
            .freqs
            .iter()
            .zip(&psd.density)
            .filter(|(f, _)| **f >= 2.0)
            .map(|(_, p)| *p)
            .collect();
        floor.sort_by(f64::total_cmp);
        let white = density_from_psd(floor.get(floor.len() / 2).copied().unwrap_or(0.0));
        let lines = find_lines(&psd, 1.0, 10.0, 5);
        let a = allan(&x, tau0)?;
        let fit = fit_allan(&a);
        channels.push(ChannelAnalysis {
            name,
            psd,
            white_density: white,
            lines,
            allan: a,
            fit,
        });
    }
    Ok(NoiseReport {
        fs,
        samples: imu.len(),
        channels,
    })
}

impl NoiseReport {
    /// Gyro angle random walk per axis (deg/sqrt(h)).
    pub fn gyro_arw_deg_sqrt_h(&self) -> [f64; 3] {
        core::array::from_fn(|i| {
            self.channels[i]
                .fit
                .map_or(f64::NAN, |f| f.random_walk.to_degrees() * 60.0)
        })
    }
    /// Accelerometer velocity random walk per axis (m/s/sqrt(h)).
    pub fn accel_vrw_m_s_sqrt_h(&self) -> [f64; 3] {
        core::array::from_fn(|i| {
            self.channels[3 + i]
                .fit
                .map_or(f64::NAN, |f| f.random_walk * 60.0)
        })
    }
    /// Gyro bias instability per axis (deg/h).
    pub fn gyro_bias_instability_deg_h(&self) -> [f64; 3] {
        core::array::from_fn(|i| {
            self.channels[i]
                .fit
                .map_or(f64::NAN, |f| f.bias_instability.to_degrees() * 3600.0)
        })
    }
    /// Accelerometer bias instability per axis (mg).
    pub fn accel_bias_instability_mg(&self) -> [f64; 3] {
        core::array::from_fn(|i| {
            self.channels[3 + i].fit.map_or(f64::NAN, |f| {
                f.bias_instability / crate::imu::units::G0 * 1e3
            })
        })
    }

    /// The most prominent line above `min_hz` over all channels, with its
    /// channel (prominence, since gyro and accelerometer units differ).
    pub fn strongest_line(&self, min_hz: f64) -> Option<(&'static str, Line)> {
        self.channels
            .iter()
            .flat_map(|c| {
                c.lines
                    .iter()
                    .filter(|l| l.freq_hz > min_hz)
                    .map(|l| (c.name, *l))
            })
            .max_by(|a, b| a.1.prominence_db.total_cmp(&b.1.prominence_db))
    }

    /// Noise parameters for the error models: the worst axis of each triad;
    /// Gauss-Markov sigma = bias instability, correlation time = the cluster
    /// time of the Allan minimum, but at least 100 s: a short static record
    /// (drive_0708 has 30 s) puts the minimum at a few seconds, and a bias
    /// model that decorrelates that fast lets the filter chase noise.
    pub fn ins_noise(&self) -> InsNoise {
        let worst = |r: std::ops::Range<usize>, f: &dyn Fn(&AllanFit) -> f64| {
            r.filter_map(|i| self.channels[i].fit.as_ref().map(f))
                .fold(0.0, f64::max)
        };
        let tau = |r: std::ops::Range<usize>| {
            r.filter_map(|i| {
                self.channels[i]
                    .fit
                    .map(|f| (f.bias_instability, f.tau_min))
            })
            .max_by(|a, b| a.0.total_cmp(&b.0))
            .map_or(300.0, |x| x.1)
            .max(100.0)
        };
        InsNoise {
            gyro_arw: worst(0..3, &|f| f.random_walk),
            accel_vrw: worst(3..6, &|f| f.random_walk),
            gyro_gm: (worst(0..3, &|f| f.bias_instability), tau(0..3)),
            accel_gm: (worst(3..6, &|f| f.bias_instability), tau(3..6)),
            gyro_bias_rw: 0.0,
        }
    }

    /// A suggested low-pass: second-order Butterworth at a third of the
    /// strongest line above the motion band (cutoff at least `motion_band_hz`,
    /// at most 0.4 fs), with its
    /// attenuation at the line (dB) and group delay at 1 Hz (ms).
    pub fn suggest_prefilter(&self, motion_band_hz: f64) -> Option<(PrefilterSpec, f64, f64)> {
        let (_, line) = self.strongest_line(motion_band_hz)?;
        let fc = (line.freq_hz / 3.0).max(motion_band_hz).min(0.4 * self.fs);
        let fc = (fc * 2.0).round() / 2.0;
        let spec = PrefilterSpec::Butter {
            order: 2,
            cutoff_hz: fc,
        };
        let f = spec.build::<f64>(self.fs).ok()?;
        let att = -20.0 * f.frequency_response(line.freq_hz / self.fs).norm().log10();
        let delay = f.group_delay(1.0 / self.fs) / self.fs * 1e3;
        Some((spec, att, delay))
    }
}
