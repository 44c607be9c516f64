//! Vibration in motion: a spectrogram (short-time Welch spectra over sliding
//! windows), the peaks of each window, and their tracking across windows into
//! lines (a fixed frequency) and bands (a frequency that moves, such as an
//! engine order with the engine speed). Feature `analysis`.
//!
//! Glossary: `fs` sample rate (Hz); a *window* is one column of the
//! spectrogram (`window_s` long, advanced by `step_s`); each window's PSD is
//! [`welch`] over it with segments of `segment_s` (Hann, 50 % overlap), so
//! its bin width is `df = fs / nperseg`. Densities are one-sided,
//! `units^2 / Hz`, as in [`crate::analysis`].
//!
//! The detector, per window:
//! 1. the floor is the running median of the PSD in dB over a quarter of the
//!    spectrum on each side (broad enough that a hump several hertz wide
//!    stays above it);
//! 2. a peak is a local maximum at least `min_prominence_db` above the floor;
//!    its extent is the run of bins within 3 dB of its maximum, its power the
//!    density above the floor summed over that extent, its frequency the
//!    power-weighted centre.
//!
//! Across windows, peaks are linked into tracks by nearest centre (at most
//! `max_step_hz` per window, or the peak's half width when larger, with gaps
//! of up to `max_gap` windows); tracks whose frequency ranges overlap are
//! merged into one [`Band`]. A band is a [`BandKind::Line`] when its centre
//! stays within `line_spread_hz` (or two bins), else a [`BandKind::Band`].
//! Integer multiples (2 to [`MAX_HARMONIC`], within a bin or 4 %) of a lower
//! band's peak are marked as its harmonics. Windows holding only round-off
//! (a constant channel) have no peaks ([`Spectrogram::is_quiet`]).
//!
//! False alarms, measured on white noise (`tests/vibration.rs`, 40 records of
//! 10 minutes at 100 Hz, one channel, default windows): no band at the
//! default 8 dB (0 noise peaks per window; with 0 of 40, the rate per
//! record is below 7.5 % at 95 % confidence), none at 5 or 6 dB, 0.2 bands
//! per record at 4 dB and 1.0 at 3 dB. A coloured floor (a real sensor in
//! motion) is less kind: expect weak bands a dB or two over the threshold.

use alloc::vec::Vec;

use crate::analysis::welch;
use crate::error::{SignalError, invalid};

/// Spectrogram layout.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpectrogramConfig {
    /// Length of one window (s).
    pub window_s: f64,
    /// Advance between windows (s).
    pub step_s: f64,
    /// Welch segment length inside a window (s), rounded to a power of two
    /// of samples; sets the frequency resolution `df ~ 1 / segment_s`.
    pub segment_s: f64,
}

impl Default for SpectrogramConfig {
    /// 20 s windows every 5 s, 5 s segments (0.2 Hz bins at 100 Hz, 7
    /// averages at 50 % overlap): fine enough to separate a walker's step
    /// (about 2 Hz) from the stride (about 1 Hz), and 7 averages keep the
    /// chance of a noise peak 8 dB over the floor small.
    fn default() -> Self {
        Self {
            window_s: 20.0,
            step_s: 5.0,
            segment_s: 5.0,
        }
    }
}

/// Whether a record of variance `power` about its `mean` holds nothing but
/// round-off: `power` below `1e-18 mean^2` (a relative RMS of 1e-9), or
/// zero. Its spectrum is the arithmetic's, not the sensor's.
pub fn is_round_off(power: f64, mean: f64) -> bool {
    !(power > 1e-18 * mean * mean && power > f64::MIN_POSITIVE)
}

/// Most windows a spectrogram may have (a 10-hour record at the default
/// 5 s step has 7200).
pub const MAX_WINDOWS: usize = 20_000;

/// Short-time Welch spectra.
#[derive(Debug, Clone, PartialEq)]
pub struct Spectrogram {
    /// Window centres (s from the first sample).
    pub times: Vec<f64>,
    /// Bin frequencies (Hz), `0 ..= fs / 2`.
    pub freqs: Vec<f64>,
    /// Densities, row-major: window `k` is `density[k * freqs.len()..][..freqs.len()]`.
    pub density: Vec<f64>,
    /// Window length (s).
    pub window_s: f64,
    /// Advance between windows (s).
    pub step_s: f64,
    /// Samples per Welch segment.
    pub nperseg: usize,
    /// Sample rate (Hz).
    pub fs: f64,
    /// Mean of each window's samples.
    pub mean: Vec<f64>,
}

impl Spectrogram {
    /// Whether window `k` holds nothing but round-off ([`is_round_off`] of
    /// its power and mean). Such a window (a constant or stuck channel) has
    /// no peaks.
    pub fn is_quiet(&self, k: usize) -> bool {
        let df = self.df();
        let power: f64 = self.row(k).iter().map(|p| p * df).sum();
        is_round_off(power, self.mean.get(k).copied().unwrap_or(0.0))
    }

    /// Number of windows (columns).
    pub fn windows(&self) -> usize {
        self.times.len()
    }

    /// The PSD of window `k` (empty when out of range).
    pub fn row(&self, k: usize) -> &[f64] {
        let n = self.freqs.len();
        self.density.get(k * n..(k + 1) * n).unwrap_or(&[])
    }

    /// Bin width (Hz).
    pub fn df(&self) -> f64 {
        self.fs / self.nperseg as f64
    }
}

/// The spectrogram of `x` sampled at `fs`: window `k` covers samples
/// `[k s, k s + w)` with `w = round(window_s fs)` and `s = round(step_s fs)`,
/// and its row is exactly [`welch`]`(&x[k s..k s + w], fs, nperseg)`.
/// A record shorter than one window gives one window over the whole record.
pub fn spectrogram(
    x: &[f64],
    fs: f64,
    cfg: &SpectrogramConfig,
) -> Result<Spectrogram, SignalError> {
    if !(fs > 0.0 && fs.is_finite()) {
        return Err(invalid("fs", fs, "a finite sample rate > 0 Hz"));
    }
    for (name, v) in [
        ("window_s", cfg.window_s),
        ("step_s", cfg.step_s),
        ("segment_s", cfg.segment_s),
    ] {
        if !(v > 0.0 && v.is_finite()) {
            return Err(invalid(name, v, "a finite length > 0 s"));
        }
    }
    if cfg.segment_s > cfg.window_s {
        return Err(invalid(
            "segment_s",
            cfg.segment_s,
            alloc::format!("at most window_s = {}", cfg.window_s),
        ));
    }
    // Sizes are bounded by the record (the window) and by MAX_WINDOWS (the
    // number of windows), so no allocation follows from the configuration
    // alone.
    let w = (cfg.window_s * fs)
        .round()
        .clamp(1.0, x.len().max(1) as f64) as usize;
    let step_f = (cfg.step_s * fs).round();
    if step_f < 1.0 {
        return Err(invalid(
            "step_s",
            cfg.step_s,
            alloc::format!("at least one sample period ({} s)", 1.0 / fs),
        ));
    }
    let step = step_f.min(x.len().max(1) as f64) as usize;
    let windows = x.len().saturating_sub(w) / step + 1;
    if windows > MAX_WINDOWS {
        return Err(invalid(
            "step_s",
            cfg.step_s,
            alloc::format!(
                "a step that gives at most {MAX_WINDOWS} windows ({windows} over this record)"
            ),
        ));
    }
    let seg_target = (cfg.segment_s * fs).max(8.0);
    let mut nperseg = 8usize;
    while nperseg * 2 <= w && (nperseg * 2) as f64 <= seg_target * 1.414 {
        nperseg *= 2;
    }
    if x.len() < nperseg || w < nperseg {
        return Err(invalid(
            "record length",
            x.len(),
            alloc::format!("at least {nperseg} samples (one Welch segment)"),
        ));
    }
    let nb = nperseg / 2 + 1;
    let (mut times, mut density, mut mean) = (Vec::new(), Vec::new(), Vec::new());
    let mut freqs = Vec::new();
    for k in 0..windows {
        let start = k * step;
        let seg = &x[start..start + w];
        let p = welch(seg, fs, nperseg)?;
        if freqs.is_empty() {
            freqs = p.freqs;
        }
        density.extend_from_slice(&p.density[..nb]);
        times.push((start as f64 + w as f64 / 2.0) / fs);
        mean.push(seg.iter().sum::<f64>() / w as f64);
    }
    Ok(Spectrogram {
        times,
        freqs,
        density,
        window_s: w as f64 / fs,
        step_s: step as f64 / fs,
        nperseg,
        fs,
        mean,
    })
}

/// A peak of one PSD.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Peak {
    /// Power-weighted centre (Hz).
    pub freq_hz: f64,
    /// Lower -3 dB edge (Hz, bin edge).
    pub f_low_hz: f64,
    /// Upper -3 dB edge (Hz, bin edge).
    pub f_high_hz: f64,
    /// Power above the floor over the -3 dB extent (`units^2`); a sinusoid
    /// of amplitude `A` has `A^2 / 2`.
    pub power: f64,
    /// Maximum over the floor (dB).
    pub prominence_db: f64,
}

/// Running median of `v` over `+-half` samples, evaluated at about 64
/// anchors and interpolated linearly (the floor is smooth by construction).
fn running_median(v: &[f64], half: usize) -> Vec<f64> {
    let n = v.len();
    let anchors = n.clamp(2, 64);
    let mut buf = Vec::with_capacity(2 * half + 1);
    let at = |i: usize, buf: &mut Vec<f64>| {
        let (a, b) = (i.saturating_sub(half), (i + half + 1).min(n));
        buf.clear();
        buf.extend_from_slice(&v[a..b]);
        buf.sort_by(f64::total_cmp);
        buf[buf.len() / 2]
    };
    let idx: Vec<usize> = (0..anchors).map(|k| k * (n - 1) / (anchors - 1)).collect();
    let vals: Vec<f64> = idx.iter().map(|&i| at(i, &mut buf)).collect();
    let mut out = Vec::with_capacity(n);
    let mut seg = 0usize;
    for i in 0..n {
        while seg + 2 < idx.len() && i > idx[seg + 1] {
            seg += 1;
        }
        let (i0, i1) = (idx[seg], idx[seg + 1]);
        let u = if i1 > i0 {
            (i as f64 - i0 as f64) / (i1 - i0) as f64
        } else {
            0.0
        };
        out.push(vals[seg] + u * (vals[seg + 1] - vals[seg]));
    }
    out
}

/// The peaks of one PSD (`freqs` evenly spaced from 0) at or above
/// `min_freq_hz` and at least `min_prominence_db` over the running-median
/// floor, most prominent first (see the module documentation).
pub fn find_peaks(
    freqs: &[f64],
    density: &[f64],
    min_freq_hz: f64,
    min_prominence_db: f64,
) -> Vec<Peak> {
    let n = density.len().min(freqs.len());
    if n < 8 {
        return Vec::new();
    }
    let df = freqs[1] - freqs[0];
    let db: Vec<f64> = density[..n]
        .iter()
        .map(|p| 10.0 * p.max(1e-300).log10())
        .collect();
    let floor_db = running_median(&db, (n / 4).max(8));
    let mut cand: Vec<(usize, f64)> = (1..n - 1)
        .filter(|&i| {
            freqs[i] >= min_freq_hz
                && density[i] >= density[i - 1]
                && density[i] >= density[i + 1]
                && db[i] - floor_db[i] >= min_prominence_db
        })
        .map(|i| (i, db[i] - floor_db[i]))
        .collect();
    cand.sort_by(|a, b| b.1.total_cmp(&a.1));
    let mut used = alloc::vec![false; n];
    let mut out = Vec::new();
    for (i, prom) in cand {
        if used[i] {
            continue;
        }
        let half = density[i] / 2.0;
        let (mut a, mut b) = (i, i);
        while a > 1 && !used[a - 1] && density[a - 1] >= half {
            a -= 1;
        }
        while b + 2 < n && !used[b + 1] && density[b + 1] >= half {
            b += 1;
        }
        let (mut pw, mut fw) = (0.0, 0.0);
        for k in a..=b {
            let excess = (density[k] - 10f64.powf(floor_db[k] / 10.0)).max(0.0);
            pw += excess * df;
            fw += freqs[k] * excess * df;
        }
        for u in &mut used[a..=b] {
            *u = true;
        }
        out.push(Peak {
            freq_hz: if pw > 0.0 { fw / pw } else { freqs[i] },
            f_low_hz: (freqs[a] - df / 2.0).max(0.0),
            f_high_hz: freqs[b] + df / 2.0,
            power: pw,
            prominence_db: prom,
        });
    }
    out
}

/// Detection and tracking settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BandConfig {
    /// Ignore peaks below this frequency (Hz).
    pub min_freq_hz: f64,
    /// Peak height over the floor (dB).
    pub min_prominence_db: f64,
    /// Largest move of a track's centre from one window to the next (Hz).
    pub max_step_hz: f64,
    /// Windows a track may miss and still continue.
    pub max_gap: usize,
    /// Fewest windows a band must be present in.
    pub min_windows: usize,
    /// Smallest fraction of the windows a band must be present in.
    pub min_present_fraction: f64,
    /// A band whose centre stays within this spread (Hz, or two bins if
    /// larger) is a line.
    pub line_spread_hz: f64,
}

impl Default for BandConfig {
    fn default() -> Self {
        Self {
            min_freq_hz: 1.0,
            min_prominence_db: 8.0,
            max_step_hz: 1.5,
            max_gap: 2,
            min_windows: 4,
            min_present_fraction: 0.2,
            line_spread_hz: 0.5,
        }
    }
}

impl BandConfig {
    /// Check every field.
    pub fn validate(&self) -> Result<(), SignalError> {
        for (name, v) in [
            ("min_freq_hz", self.min_freq_hz),
            ("min_prominence_db", self.min_prominence_db),
            ("max_step_hz", self.max_step_hz),
            ("line_spread_hz", self.line_spread_hz),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return Err(invalid(name, v, "a finite value >= 0"));
            }
        }
        if !(0.0..=1.0).contains(&self.min_present_fraction) {
            return Err(invalid(
                "min_present_fraction",
                self.min_present_fraction,
                "0 ..= 1",
            ));
        }
        Ok(())
    }
}

/// Whether a band keeps its frequency.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BandKind {
    /// A fixed frequency.
    Line,
    /// A frequency that moves over the record (or a broad hump).
    Band,
}

impl BandKind {
    /// `"line"` or `"band"`.
    pub fn as_str(self) -> &'static str {
        match self {
            BandKind::Line => "line",
            BandKind::Band => "band",
        }
    }
}

/// A vibration found across the windows of a spectrogram.
#[derive(Debug, Clone, PartialEq)]
pub struct Band {
    /// Lowest -3 dB edge over the windows where present (Hz).
    pub f_low_hz: f64,
    /// Highest -3 dB edge (Hz).
    pub f_high_hz: f64,
    /// Power-weighted median of the centres (Hz).
    pub f_peak_hz: f64,
    /// Lowest and highest centre (Hz): the frequency range of the moving
    /// line itself, without the width of each peak.
    pub centre_range_hz: (f64, f64),
    /// Mean power while present (`units^2`).
    pub power: f64,
    /// Median prominence over the floor (dB).
    pub prominence_db: f64,
    /// Fraction of the analysed windows in which it is present.
    pub present_fraction: f64,
    /// Line or band.
    pub kind: BandKind,
    /// `Some(k)` when `f_peak_hz` is `k` (>= 2) times the peak of a lower
    /// band of the same analysis: a harmonic, not a source of its own.
    pub harmonic: Option<u32>,
    /// Fundamental's peak frequency when `harmonic` is set (Hz).
    pub fundamental_hz: Option<f64>,
    /// First and last window centre where present (s).
    pub span_s: (f64, f64),
}

/// The peaks of a track or band, with their window indices.
type Members = Vec<(usize, Peak)>;

/// Highest harmonic order marked.
pub const MAX_HARMONIC: u32 = 6;

struct Track {
    last_window: usize,
    last_freq: f64,
    peaks: Vec<(usize, Peak)>,
}

/// Bands over the windows `rows` of `spec` (a segment: for example the
/// standstill windows), strongest first. Windows are linked in the order
/// given; a gap in the indices does not break a track.
pub fn track_bands(
    spec: &Spectrogram,
    rows: &[usize],
    cfg: &BandConfig,
) -> Result<Vec<Band>, SignalError> {
    cfg.validate()?;
    let df = spec.df();
    let mut done: Vec<Track> = Vec::new();
    let mut active: Vec<Track> = Vec::new();
    let rows: Vec<usize> = rows
        .iter()
        .copied()
        .filter(|&k| k < spec.windows())
        .collect();
    for (pos, &k) in rows.iter().enumerate() {
        // Retire tracks that missed more than max_gap windows.
        let (keep, old): (Vec<Track>, Vec<Track>) = active
            .into_iter()
            .partition(|t| pos - t.last_window <= cfg.max_gap + 1);
        done.extend(old);
        active = keep;
        let peaks = if spec.is_quiet(k) {
            Vec::new()
        } else {
            find_peaks(
                &spec.freqs,
                spec.row(k),
                cfg.min_freq_hz,
                cfg.min_prominence_db,
            )
        };
        let mut taken = alloc::vec![false; active.len()];
        let mut born = Vec::new();
        for p in peaks {
            let tol = cfg
                .max_step_hz
                .max(3.0 * df)
                .max((p.f_high_hz - p.f_low_hz) / 2.0);
            let best = active
                .iter()
                .enumerate()
                .filter(|(i, t)| !taken[*i] && (t.last_freq - p.freq_hz).abs() <= tol)
                .min_by(|a, b| {
                    (a.1.last_freq - p.freq_hz)
                        .abs()
                        .total_cmp(&(b.1.last_freq - p.freq_hz).abs())
                })
                .map(|(i, _)| i);
            match best {
                Some(i) => {
                    taken[i] = true;
                    let t = &mut active[i];
                    t.last_window = pos;
                    t.last_freq = p.freq_hz;
                    t.peaks.push((k, p));
                }
                None => born.push(Track {
                    last_window: pos,
                    last_freq: p.freq_hz,
                    peaks: alloc::vec![(k, p)],
                }),
            }
        }
        active.extend(born);
    }
    done.extend(active);
    // Merge tracks whose ranges overlap (within a bin) into groups.
    let mut groups: Vec<Members> = Vec::new();
    let mut ranges: Vec<(f64, f64)> = Vec::new();
    let mut tracks: Vec<(f64, f64, Members)> = done
        .into_iter()
        .filter(|t| t.peaks.len() >= 2)
        .map(|t| {
            let lo = t
                .peaks
                .iter()
                .map(|p| p.1.f_low_hz)
                .fold(f64::INFINITY, f64::min);
            let hi = t.peaks.iter().map(|p| p.1.f_high_hz).fold(0.0, f64::max);
            (lo, hi, t.peaks)
        })
        .collect();
    tracks.sort_by(|a, b| a.0.total_cmp(&b.0));
    for (lo, hi, peaks) in tracks {
        match ranges.last_mut() {
            Some(r) if lo <= r.1 + df => {
                r.1 = r.1.max(hi);
                if let Some(g) = groups.last_mut() {
                    g.extend(peaks);
                }
            }
            _ => {
                ranges.push((lo, hi));
                groups.push(peaks);
            }
        }
    }
    let total = rows.len().max(1);
    let mut bands: Vec<Band> = Vec::new();
    for mut g in groups {
        g.sort_by_key(|p| p.0);
        let mut windows: Vec<usize> = g.iter().map(|p| p.0).collect();
        windows.dedup();
        let present = windows.len() as f64 / total as f64;
        if windows.len() < cfg.min_windows || present < cfg.min_present_fraction {
            continue;
        }
        let lo = g.iter().map(|p| p.1.f_low_hz).fold(f64::INFINITY, f64::min);
        let hi = g.iter().map(|p| p.1.f_high_hz).fold(0.0, f64::max);
        let cmin = g.iter().map(|p| p.1.freq_hz).fold(f64::INFINITY, f64::min);
        let cmax = g.iter().map(|p| p.1.freq_hz).fold(0.0, f64::max);
        let total_power: f64 = g.iter().map(|p| p.1.power).sum();
        let mut by_f: Vec<(f64, f64)> = g.iter().map(|p| (p.1.freq_hz, p.1.power)).collect();
        by_f.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut acc = 0.0;
        let mut f_peak = by_f.last().map_or(0.0, |p| p.0);
        for (f, w) in &by_f {
            acc += w;
            if acc >= total_power / 2.0 {
                f_peak = *f;
                break;
            }
        }
        let mut proms: Vec<f64> = g.iter().map(|p| p.1.prominence_db).collect();
        proms.sort_by(f64::total_cmp);
        let kind = if cmax - cmin <= cfg.line_spread_hz.max(2.0 * df) {
            BandKind::Line
        } else {
            BandKind::Band
        };
        let t = |k: usize| spec.times.get(k).copied().unwrap_or(0.0);
        bands.push(Band {
            f_low_hz: lo,
            f_high_hz: hi,
            f_peak_hz: f_peak,
            centre_range_hz: (cmin, cmax),
            power: total_power / windows.len() as f64,
            prominence_db: proms[proms.len() / 2],
            present_fraction: present,
            kind,
            harmonic: None,
            fundamental_hz: None,
            span_s: (t(windows[0]), t(windows[windows.len() - 1])),
        });
    }
    // Harmonics: a multiple of a lower band's peak, within a bin or 4 %.
    bands.sort_by(|a, b| a.f_peak_hz.total_cmp(&b.f_peak_hz));
    for i in 0..bands.len() {
        let f = bands[i].f_peak_hz;
        let fund = bands[..i].iter().find_map(|b| {
            // A fundamental resolved to a few bins, and low orders only: with
            // a coarse fundamental any high frequency is "some multiple".
            if b.harmonic.is_some() || b.f_peak_hz < (3.0 * df).max(cfg.min_freq_hz) {
                return None;
            }
            let k = (f / b.f_peak_hz).round();
            (k >= 2.0
                && k <= MAX_HARMONIC as f64
                && (f - k * b.f_peak_hz).abs() <= df.max(0.04 * f))
            .then_some((k as u32, b.f_peak_hz))
        });
        if let Some((k, f0)) = fund {
            bands[i].harmonic = Some(k);
            bands[i].fundamental_hz = Some(f0);
        }
    }
    bands.sort_by(|a, b| b.power.total_cmp(&a.power));
    Ok(bands)
}
