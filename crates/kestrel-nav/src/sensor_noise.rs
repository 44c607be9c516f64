//! Know your sensor: spectra, vibration lines and Allan deviation of an IMU
//! recording, turned into datasheet units and into the noise parameters of
//! the 18- and 15-state models.
//!
//! Welch and Allan assume a constant sample period; recordings with jitter
//! (drive_0708: 8 to 11 ms, plus dropped logger duplicates) are analysed at
//! their median period, which is what the filter assumes too. When the mean
//! period differs from the median by more than 5 % (walk_0827: steps that
//! alternate between about 6 and 12-15 ms, median 12 ms, mean 10 ms), the
//! median is not the rate, and [`NoiseReport::time_base`] says what was done:
//! - no step longer than 2.5 mean steps: the samples are taken as uniform at
//!   the mean rate ([`TimeBase::MeanRate`]). A sensor samples on its own
//!   clock; a logger that tags samples when it reads them jitters. On
//!   walk_0827 interpolating on the tags instead puts images of the motion
//!   (`fs / 2 - f`) into the 40-50 Hz range, 3 to 19 dB above what the
//!   samples taken as uniform show;
//! - longer gaps: the record is interpolated linearly onto a uniform grid at
//!   its mean rate ([`TimeBase::Interpolated`]), which attenuates content near
//!   the Nyquist frequency (`sinc^2(f / fs)`: -1.8 dB at `fs / 4`, -7.8 dB at
//!   `fs / 2`).
//!
//! Vibration in motion ([`NoiseReport::vibration`]): a spectrogram per
//! channel ([`kestrel_signal::vibration`]), its windows labelled standstill
//! or motion with the standstill detector ([`crate::alignment::static_spans`]:
//! a window is standstill when at least 80 % of it is static, motion when at
//! most 20 % is; the rest is left out), and lines and bands tracked
//! separately in each segment.

use kestrel_signal::analysis::{
    AllanCurve, AllanFit, Line, Psd, allan, density_from_psd, find_lines, fit_allan, welch,
};
use kestrel_signal::vibration::{
    Band, BandConfig, BandKind, Spectrogram, SpectrogramConfig, is_round_off, spectrogram,
    track_bands,
};
use kestrel_signal::{PrefilterSpec, SignalFilter};

use crate::alignment::{StandstillConfig, static_spans};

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
    /// Short-time spectra over the record.
    pub spectrogram: Spectrogram,
}

/// Which part of the record a band was found in.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Segment {
    /// Windows the standstill detector found static.
    Standstill,
    /// Windows in motion.
    Motion,
}

impl Segment {
    /// `"standstill"` or `"motion"`.
    pub fn as_str(self) -> &'static str {
        match self {
            Segment::Standstill => "standstill",
            Segment::Motion => "motion",
        }
    }
}

/// A vibration line or band of one channel in one segment.
#[derive(Debug, Clone, PartialEq)]
pub struct VibrationBand {
    /// Channel name (one of [`CHANNELS`]).
    pub channel: &'static str,
    /// Standstill or motion.
    pub segment: Segment,
    /// The band.
    pub band: Band,
}

/// Settings of [`analyse_with`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnalysisConfig {
    /// Spectrogram windows.
    pub spectrogram: SpectrogramConfig,
    /// Band detection and tracking.
    pub bands: BandConfig,
    /// Standstill detector that splits the windows into segments.
    pub standstill: StandstillConfig,
    /// Upper edge of the motion band (Hz): the platform's own motion, which
    /// a prefilter must pass. Harmonics (2 to 6) of a line inside it, in any
    /// channel of the same segment, are marked as harmonics of motion.
    /// Default 5 Hz.
    pub motion_band_hz: f64,
}

impl Default for AnalysisConfig {
    fn default() -> Self {
        Self {
            spectrogram: SpectrogramConfig::default(),
            bands: BandConfig::default(),
            standstill: StandstillConfig::default(),
            motion_band_hz: 5.0,
        }
    }
}

/// A band counts as significant (a prefilter is suggested from it) when it
/// is present in at least half of its segment or stands this much above the
/// detection threshold (dB); weaker ones are reported, marked weak.
pub const SIGNIFICANT_MARGIN_DB: f64 = 3.0;

/// A suggested low-pass prefilter and what it does to the vibration found.
#[derive(Debug, Clone, PartialEq)]
pub struct PrefilterSuggestion {
    /// The filter.
    pub spec: PrefilterSpec,
    /// Lowest frequency of any vibration band above the motion band (Hz):
    /// what the cutoff is placed from.
    pub lowest_hz: f64,
    /// The band that sets `lowest_hz`.
    pub limiting: VibrationBand,
    /// Attenuation at `lowest_hz` (dB, positive = down).
    pub attenuation_db: f64,
    /// Attenuation at each band's lowest edge (its worst case for a
    /// low-pass; the motion band's edge where the band reaches into it), by
    /// index into [`NoiseReport::vibration`], for the bands above the motion
    /// band.
    pub band_attenuation_db: Vec<(usize, f64)>,
    /// Group delay at 1 Hz (ms).
    pub group_delay_ms: f64,
    /// Largest group delay from 0 Hz to the motion band's edge (ms).
    pub max_group_delay_ms: f64,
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
    /// How the samples were put on a uniform grid (see the module
    /// documentation).
    pub time_base: TimeBase,
    /// Segment of each spectrogram window (`None`: partly static, left out).
    pub window_segments: Vec<Option<Segment>>,
    /// Lines and bands of every channel and segment, strongest (highest
    /// prominence) first.
    pub vibration: Vec<VibrationBand>,
    /// The settings the report was made with.
    pub config: AnalysisConfig,
}

/// How an analysis put the samples on a uniform grid.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TimeBase {
    /// Regular: the median period is the rate.
    Median,
    /// Irregular steps without gaps: samples taken as uniform at the mean rate.
    MeanRate,
    /// Gaps: linear interpolation onto a grid at the mean rate.
    Interpolated,
}

impl TimeBase {
    /// `"median"`, `"mean_rate"` or `"interpolated"`.
    pub fn as_str(self) -> &'static str {
        match self {
            TimeBase::Median => "median",
            TimeBase::MeanRate => "mean_rate",
            TimeBase::Interpolated => "interpolated",
        }
    }
}

/// The channels of `imu` on a uniform grid (see the module documentation).
/// Returns `(channels, fs, time base)`.
fn uniform_channels(imu: &[ImuSample]) -> (Vec<Vec<f64>>, f64, TimeBase) {
    let mut d: Vec<f64> = imu.windows(2).map(|w| w[1].t - w[0].t).collect();
    d.sort_by(f64::total_cmp);
    let median = d[d.len() / 2];
    let (t0, t1) = (imu[0].t, imu[imu.len() - 1].t);
    let mean = (t1 - t0) / (imu.len() - 1) as f64;
    let value = |s: &ImuSample, c: usize| if c < 3 { s.gyro[c] } else { s.accel[c - 3] };
    let as_recorded = || {
        (0..6)
            .map(|c| imu.iter().map(|s| value(s, c)).collect())
            .collect()
    };
    if !(mean > 0.0 && (median - mean).abs() > 0.05 * mean) {
        return (as_recorded(), 1.0 / median, TimeBase::Median);
    }
    if d[d.len() - 1] <= 2.5 * mean {
        return (as_recorded(), 1.0 / mean, TimeBase::MeanRate);
    }
    let n = ((t1 - t0) / mean).floor() as usize + 1;
    let mut ch: Vec<Vec<f64>> = (0..6).map(|_| Vec::with_capacity(n)).collect();
    let mut j = 0usize;
    for i in 0..n {
        let t = t0 + i as f64 * mean;
        while j + 2 < imu.len() && imu[j + 1].t <= t {
            j += 1;
        }
        let (a, b) = (&imu[j], &imu[j + 1]);
        let u = if b.t > a.t {
            ((t - a.t) / (b.t - a.t)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        for (c, v) in ch.iter_mut().enumerate() {
            v.push(value(a, c) + u * (value(b, c) - value(a, c)));
        }
    }
    (ch, 1.0 / mean, TimeBase::Interpolated)
}

/// Analyse `imu` with the default [`AnalysisConfig`].
pub fn analyse(imu: &[ImuSample]) -> Result<NoiseReport, NavError> {
    analyse_with(imu, &AnalysisConfig::default())
}

/// Analyse `imu`: spectra, lines, Allan deviation, and the vibration bands of
/// the spectrogram in standstill and in motion.
pub fn analyse_with(imu: &[ImuSample], cfg: &AnalysisConfig) -> Result<NoiseReport, NavError> {
    if imu.len() < 256 {
        return Err(NavError::Data(format!(
            "need at least 256 IMU samples to analyse, got {}",
            imu.len()
        )));
    }
    if imu.windows(2).any(|w| !(w[1].t > w[0].t)) {
        return Err(NavError::Data(
            "IMU times must increase strictly to be analysed".into(),
        ));
    }
    cfg.standstill.validate()?;
    let setting = |what: &'static str| {
        move |e: kestrel_signal::SignalError| NavError::Data(format!("{what}: {e}"))
    };
    cfg.bands.validate().map_err(setting("vibration bands"))?;
    if !(cfg.motion_band_hz > 0.0 && cfg.motion_band_hz.is_finite()) {
        return Err(NavError::Config {
            name: "motion_band_hz",
            message: format!("{}: expected a finite frequency > 0 Hz", cfg.motion_band_hz),
        });
    }
    let (data, fs, time_base) = uniform_channels(imu);
    let tau0 = 1.0 / fs;
    let len = data[0].len();
    // About 0.2 Hz resolution (5 s segments), fewer samples permitting.
    let nperseg = ((5.0 * fs) as usize)
        .next_power_of_two()
        .min(len.next_power_of_two() / 2)
        .max(64);
    let mut channels = Vec::new();
    for (name, x) in CHANNELS.iter().zip(&data) {
        let x = x.as_slice();
        let psd = welch(x, fs, nperseg)?;
        let mut floor: Vec<f64> = psd
            .freqs
            .iter()
            .zip(&psd.density)
            .filter(|(f, _)| **f >= 2.0)
            .map(|(_, p)| *p)
            .collect();
        floor.sort_by(f64::total_cmp);
        let white = density_from_psd(floor.get(floor.len() / 2).copied().unwrap_or(0.0));
        // A channel holding only round-off (constant, stuck) has no lines.
        let mean = x.iter().sum::<f64>() / x.len() as f64;
        let df = psd.freqs.get(1).copied().unwrap_or(0.0);
        let power: f64 = psd.density.iter().map(|p| p * df).sum();
        let lines = if is_round_off(power, mean) {
            Vec::new()
        } else {
            find_lines(&psd, 1.0, 10.0, 5)
        };
        let a = allan(x, tau0)?;
        let fit = fit_allan(&a);
        let spectrogram = spectrogram(x, fs, &cfg.spectrogram).map_err(setting("spectrogram"))?;
        channels.push(ChannelAnalysis {
            name,
            psd,
            white_density: white,
            lines,
            allan: a,
            fit,
            spectrogram,
        });
    }
    // Window segments from the static spans, by time overlap.
    let t0 = imu[0].t;
    let spans = static_spans(imu, &cfg.standstill);
    let sg = &channels[0].spectrogram;
    let window_segments: Vec<Option<Segment>> = sg
        .times
        .iter()
        .map(|&tc| {
            let (a, b) = (tc - sg.window_s / 2.0, tc + sg.window_s / 2.0);
            let still: f64 = spans
                .iter()
                .map(|s| ((s.t_end - t0).min(b) - (s.t_start - t0).max(a)).max(0.0))
                .sum();
            let frac = still / (b - a).max(f64::MIN_POSITIVE);
            if frac >= 0.8 {
                Some(Segment::Standstill)
            } else if frac <= 0.2 {
                Some(Segment::Motion)
            } else {
                None
            }
        })
        .collect();
    let mut vibration = Vec::new();
    for seg in [Segment::Standstill, Segment::Motion] {
        let rows: Vec<usize> = (0..window_segments.len())
            .filter(|&k| window_segments[k] == Some(seg))
            .collect();
        if rows.is_empty() {
            continue;
        }
        for c in &channels {
            for band in track_bands(&c.spectrogram, &rows, &cfg.bands)
                .map_err(setting("vibration bands"))?
            {
                vibration.push(VibrationBand {
                    channel: c.name,
                    segment: seg,
                    band,
                });
            }
        }
    }
    mark_harmonics_of_motion(&mut vibration, cfg, channels[0].spectrogram.df());
    vibration.sort_by(|a, b| b.band.prominence_db.total_cmp(&a.band.prominence_db));
    Ok(NoiseReport {
        fs,
        samples: len,
        channels,
        time_base,
        window_segments,
        vibration,
        config: *cfg,
    })
}

/// Mark as harmonics the bands at `k` (2 to 6) times a line of the motion
/// band (at least `min_freq_hz`, at most `motion_band_hz`) found in any
/// channel of the same segment: a walker's step frequency shows on the
/// accelerometers and its fifth harmonic on a gyro. Only lines: a broad
/// band of vehicle dynamics is not periodic and has no harmonics. Tolerance:
/// a bin, 4 %, or `k` half-bins (the fundamental's own uncertainty, times
/// `k`), whichever is largest.
fn mark_harmonics_of_motion(v: &mut [VibrationBand], cfg: &AnalysisConfig, df: f64) {
    let lines: Vec<(Segment, f64)> = v
        .iter()
        .filter(|b| {
            b.band.kind == BandKind::Line
                && b.band.harmonic.is_none()
                && b.band.f_peak_hz >= cfg.bands.min_freq_hz
                && b.band.f_peak_hz <= cfg.motion_band_hz
        })
        .map(|b| (b.segment, b.band.f_peak_hz))
        .collect();
    for b in v.iter_mut() {
        if b.band.harmonic.is_some() {
            continue;
        }
        let f = b.band.f_peak_hz;
        let best = lines
            .iter()
            .filter(|(seg, f0)| *seg == b.segment && f > 1.5 * f0)
            .filter_map(|(_, f0)| {
                let k = (f / f0).round();
                let tol = df.max(0.04 * f).max(k * df / 2.0);
                let err = (f - k * f0).abs();
                ((2.0..=6.0).contains(&k) && err <= tol).then_some((err, k as u32, *f0))
            })
            .min_by(|a, b| a.0.total_cmp(&b.0));
        if let Some((_, k, f0)) = best {
            b.band.harmonic = Some(k);
            b.band.fundamental_hz = Some(f0);
        }
    }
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
            // Not identifiable at rest: the defaults.
            gyro_scale_gm: crate::model::DEFAULT_SCALE_GM,
            accel_scale_gm: crate::model::DEFAULT_SCALE_GM,
        }
    }

    /// The vibration bands that a prefilter should remove: peak above
    /// `motion_band_hz` and not a harmonic of motion (a harmonic whose
    /// fundamental lies inside the motion band, such as a walker's step
    /// frequency, is motion too). Indices into [`Self::vibration`].
    pub fn bands_above(&self, motion_band_hz: f64) -> Vec<usize> {
        (0..self.vibration.len())
            .filter(|&i| {
                let b = &self.vibration[i].band;
                b.f_peak_hz > motion_band_hz
                    && !b.fundamental_hz.is_some_and(|f0| f0 <= motion_band_hz)
            })
            .collect()
    }

    /// Number of spectrogram windows in segment `seg`.
    pub fn segment_windows(&self, seg: Segment) -> usize {
        self.window_segments
            .iter()
            .filter(|w| **w == Some(seg))
            .count()
    }

    /// Whether band `i` of [`Self::vibration`] is significant: present in
    /// at least half of its segment, or [`SIGNIFICANT_MARGIN_DB`] above the
    /// detection threshold.
    pub fn is_significant(&self, i: usize) -> bool {
        self.vibration.get(i).is_some_and(|v| {
            v.band.present_fraction >= 0.5
                || v.band.prominence_db
                    >= self.config.bands.min_prominence_db + SIGNIFICANT_MARGIN_DB
        })
    }

    /// A suggested low-pass: second-order Butterworth at a third of the
    /// lowest frequency of any significant vibration band above the motion
    /// band ([`Self::bands_above`], [`Self::is_significant`]; over the whole
    /// record, standstill and motion), or of the strongest whole-record line
    /// when the spectrogram found none; `None` for a motion band outside
    /// `(0, 0.4 fs)` or nothing to filter. Cutoff at least
    /// `motion_band_hz`, at most 0.4 fs, rounded to 0.5 Hz. States its
    /// attenuation at that frequency and at every band, and its group delay
    /// at 1 Hz and at worst in the motion band.
    pub fn suggest_prefilter(&self, motion_band_hz: f64) -> Option<PrefilterSuggestion> {
        if !(motion_band_hz > 0.0 && motion_band_hz < 0.4 * self.fs) {
            return None;
        }
        let above = self.bands_above(motion_band_hz);
        let limiting = match above
            .iter()
            .filter(|&&i| self.is_significant(i))
            .min_by(|a, b| {
                let (x, y) = (&self.vibration[**a].band, &self.vibration[**b].band);
                x.f_low_hz.total_cmp(&y.f_low_hz)
            }) {
            Some(&i) => self.vibration[i].clone(),
            None => {
                let (ch, line) = self.strongest_line(motion_band_hz)?;
                VibrationBand {
                    channel: ch,
                    segment: Segment::Motion,
                    band: Band {
                        f_low_hz: line.freq_hz,
                        f_high_hz: line.freq_hz,
                        f_peak_hz: line.freq_hz,
                        centre_range_hz: (line.freq_hz, line.freq_hz),
                        power: line.amplitude * line.amplitude / 2.0,
                        prominence_db: line.prominence_db,
                        present_fraction: 1.0,
                        kind: BandKind::Line,
                        harmonic: None,
                        fundamental_hz: None,
                        span_s: (0.0, 0.0),
                    },
                }
            }
        };
        let lowest = limiting.band.f_low_hz.max(motion_band_hz);
        let fc = (lowest / 3.0).max(motion_band_hz).min(0.4 * self.fs);
        let fc = (fc * 2.0).round() / 2.0;
        let spec = PrefilterSpec::Butter {
            order: 2,
            cutoff_hz: fc,
        };
        let f = spec.build::<f64>(self.fs).ok()?;
        let att = |hz: f64| -20.0 * f.frequency_response(hz / self.fs).norm().log10();
        let gd_ms = |hz: f64| f.group_delay(hz / self.fs) / self.fs * 1e3;
        let max_gd = (0..=50)
            .map(|k| gd_ms(motion_band_hz * k as f64 / 50.0))
            .fold(0.0, f64::max);
        Some(PrefilterSuggestion {
            attenuation_db: att(lowest),
            band_attenuation_db: above
                .iter()
                .map(|&i| (i, att(self.vibration[i].band.f_low_hz.max(motion_band_hz))))
                .collect(),
            group_delay_ms: gd_ms(1.0),
            max_group_delay_ms: max_gd,
            lowest_hz: lowest,
            limiting,
            spec,
        })
    }
}
