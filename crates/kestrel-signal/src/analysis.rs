//! Analysis of recordings: Welch power spectral density, spectral lines, and
//! the overlapping Allan deviation (feature `analysis`).
//!
//! Conventions:
//! - [`welch`] returns the one-sided PSD in `units^2 / Hz`, as scipy's
//!   `signal.welch(x, fs, window='hann', nperseg, noverlap=nperseg/2,
//!   detrend='constant', scaling='density')`: white noise whose samples have
//!   variance `s^2` at rate `fs` has a level of `2 s^2 / fs`.
//! - A sensor "noise density" `d` (units/sqrt(Hz), the Allan random-walk
//!   coefficient) is the two-sided one: samples of variance `d^2 fs`, so the
//!   one-sided PSD level is `2 d^2` ([`density_from_psd`]).
//! - [`allan`] works on rate samples at a constant period `tau0`
//!   (IEEE Std 952, overlapping estimator):
//!   `s^2(m tau0) = sum_k (theta_{k+2m} - 2 theta_{k+m} + theta_k)^2 / (2 tau^2 (N - 2m))`
//!   with `theta` the integral of the rate.

use alloc::vec::Vec;

use rustfft::FftPlanner;
use rustfft::num_complex::Complex64;

use crate::error::{SignalError, invalid};

/// A one-sided power spectral density.
#[derive(Debug, Clone, PartialEq)]
pub struct Psd {
    /// Frequencies (Hz), `0 ..= fs/2` in steps of `fs / nperseg`.
    pub freqs: Vec<f64>,
    /// Density (`units^2 / Hz`).
    pub density: Vec<f64>,
    /// Equivalent noise bandwidth of one bin (Hz).
    pub enbw_hz: f64,
}

/// Welch's method with a periodic Hann window and 50 % overlap.
pub fn welch(x: &[f64], fs: f64, nperseg: usize) -> Result<Psd, SignalError> {
    if !(fs > 0.0 && fs.is_finite()) {
        return Err(invalid("fs", fs, "a finite sample rate > 0 Hz"));
    }
    if nperseg < 8 || x.len() < nperseg {
        return Err(invalid(
            "nperseg",
            nperseg,
            alloc::format!("8 ..= the record length {}", x.len()),
        ));
    }
    if x.iter().any(|v| !v.is_finite()) {
        return Err(SignalError::InvalidInput(
            "the record contains NaN or infinity".into(),
        ));
    }
    // scipy get_window('hann', n) is periodic: 0.5 - 0.5 cos(2 pi k / n).
    let w: Vec<f64> = (0..nperseg)
        .map(|k| 0.5 - 0.5 * (core::f64::consts::TAU * k as f64 / nperseg as f64).cos())
        .collect();
    let s2: f64 = w.iter().map(|v| v * v).sum();
    let s1: f64 = w.iter().sum();
    let step = nperseg - nperseg / 2;
    let fft = FftPlanner::<f64>::new().plan_fft_forward(nperseg);
    let nbins = nperseg / 2 + 1;
    let mut acc = alloc::vec![0.0; nbins];
    let mut count = 0usize;
    let mut buf = alloc::vec![Complex64::new(0.0, 0.0); nperseg];
    let mut start = 0;
    while start + nperseg <= x.len() {
        let seg = &x[start..start + nperseg];
        let mean = seg.iter().sum::<f64>() / nperseg as f64;
        for (b, (v, wk)) in buf.iter_mut().zip(seg.iter().zip(&w)) {
            *b = Complex64::new((v - mean) * wk, 0.0);
        }
        fft.process(&mut buf);
        for (a, b) in acc.iter_mut().zip(&buf) {
            *a += b.norm_sqr();
        }
        count += 1;
        start += step;
    }
    let scale = 1.0 / (fs * s2 * count as f64);
    let density = acc
        .iter()
        .enumerate()
        .map(|(k, v)| {
            let one_sided = if k == 0 || (nperseg.is_multiple_of(2) && k == nbins - 1) {
                1.0
            } else {
                2.0
            };
            v * scale * one_sided
        })
        .collect();
    Ok(Psd {
        freqs: (0..nbins).map(|k| k as f64 * fs / nperseg as f64).collect(),
        density,
        enbw_hz: fs * s2 / (s1 * s1),
    })
}

/// The two-sided noise density `d` of a one-sided PSD level `p`: `sqrt(p / 2)`.
pub fn density_from_psd(p: f64) -> f64 {
    (p / 2.0).sqrt()
}

/// A spectral line found in a PSD.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Line {
    /// Frequency (Hz), power-weighted over the peak's bins.
    pub freq_hz: f64,
    /// Amplitude of the equivalent sinusoid (units), from the power in the peak.
    pub amplitude: f64,
    /// Peak height over the local median floor (dB).
    pub prominence_db: f64,
}

/// Lines standing `min_db` above the running median of the PSD (a window of
/// a fifth of the spectrum, at least 31 bins, so that broad humps such as a
/// varying engine speed still stand out), strongest first, at frequencies at or above `min_freq_hz`.
/// Amplitude: `A = sqrt(2 sum_k P_k df)` over the peak bin and two on each
/// side (a Hann window's main lobe), the power of a sinusoid being `A^2 / 2`.
pub fn find_lines(psd: &Psd, min_freq_hz: f64, min_db: f64, max_lines: usize) -> Vec<Line> {
    let n = psd.density.len();
    if n < 8 {
        return Vec::new();
    }
    let df = psd.freqs[1] - psd.freqs[0];
    let half = (n / 10).max(15);
    let floor: Vec<f64> = (0..n)
        .map(|i| {
            let (a, b) = (i.saturating_sub(half), (i + half + 1).min(n));
            let mut v: Vec<f64> = psd.density[a..b].to_vec();
            v.sort_by(f64::total_cmp);
            v[v.len() / 2]
        })
        .collect();
    let mut lines = Vec::new();
    let mut i = 1;
    while i + 1 < n {
        let p = psd.density[i];
        let is_peak = p >= psd.density[i - 1] && p >= psd.density[i + 1];
        let prom = 10.0 * (p / floor[i].max(f64::MIN_POSITIVE)).log10();
        if is_peak && prom >= min_db && psd.freqs[i] >= min_freq_hz {
            let (a, b) = (i.saturating_sub(2), (i + 3).min(n));
            let power: f64 = psd.density[a..b].iter().map(|v| v * df).sum();
            let fw: f64 = (a..b).map(|k| psd.freqs[k] * psd.density[k]).sum::<f64>()
                / psd.density[a..b].iter().sum::<f64>();
            lines.push(Line {
                freq_hz: fw,
                amplitude: (2.0 * power).sqrt(),
                prominence_db: prom,
            });
            i += 3;
        } else {
            i += 1;
        }
    }
    lines.sort_by(|x, y| y.amplitude.total_cmp(&x.amplitude));
    lines.truncate(max_lines);
    lines
}

/// An Allan deviation curve.
#[derive(Debug, Clone, PartialEq)]
pub struct AllanCurve {
    /// Cluster times (s), octave spaced.
    pub tau: Vec<f64>,
    /// Allan deviation (rate units).
    pub adev: Vec<f64>,
}

/// Overlapping Allan deviation of rate samples at period `tau0`, for cluster
/// sizes `m = 1, 2, 4, ...` up to `N / 4`.
pub fn allan(rate: &[f64], tau0: f64) -> Result<AllanCurve, SignalError> {
    if !(tau0 > 0.0 && tau0.is_finite()) {
        return Err(invalid("tau0", tau0, "a sample period > 0 s"));
    }
    if rate.len() < 16 {
        return Err(invalid("record length", rate.len(), "at least 16 samples"));
    }
    if rate.iter().any(|v| !v.is_finite()) {
        return Err(SignalError::InvalidInput(
            "the record contains NaN or infinity".into(),
        ));
    }
    let mut theta = Vec::with_capacity(rate.len() + 1);
    theta.push(0.0);
    let mut s = 0.0;
    for r in rate {
        s += r * tau0;
        theta.push(s);
    }
    let n = theta.len();
    let (mut tau, mut adev) = (Vec::new(), Vec::new());
    let mut m = 1usize;
    while 2 * m < n && m <= n / 4 {
        let t = m as f64 * tau0;
        let mut sum = 0.0;
        for k in 0..(n - 2 * m) {
            let d = theta[k + 2 * m] - 2.0 * theta[k + m] + theta[k];
            sum += d * d;
        }
        tau.push(t);
        adev.push((sum / (2.0 * t * t * (n - 2 * m) as f64)).sqrt());
        m *= 2;
    }
    Ok(AllanCurve { tau, adev })
}

/// Noise coefficients fitted on an Allan curve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AllanFit {
    /// Random-walk coefficient `N` (rate units x sqrt(s)): `s(tau) = N / sqrt(tau)`,
    /// fitted on the points whose local slope is within 0.15 of -1/2.
    pub random_walk: f64,
    /// Bias instability `B = min s / 0.664` (rate units).
    pub bias_instability: f64,
    /// Cluster time of the minimum (s).
    pub tau_min: f64,
    /// Rate random walk `K` (rate units / sqrt(s)): `s = K sqrt(tau / 3)` on a
    /// slope of +1/2, if the record is long enough to show one.
    pub rate_random_walk: Option<f64>,
}

/// Fit the standard slopes (IEEE Std 952 annex C).
pub fn fit_allan(c: &AllanCurve) -> Option<AllanFit> {
    if c.tau.len() < 3 {
        return None;
    }
    let slope = |i: usize| -> f64 {
        let (a, b) = if i + 1 < c.tau.len() {
            (i, i + 1)
        } else {
            (i - 1, i)
        };
        (c.adev[b] / c.adev[a]).ln() / (c.tau[b] / c.tau[a]).ln()
    };
    let mut ns = Vec::new();
    let mut ks = Vec::new();
    for i in 0..c.tau.len() {
        let s = slope(i);
        if (s + 0.5).abs() < 0.15 {
            ns.push(c.adev[i] * c.tau[i].sqrt());
        }
        if (s - 0.5).abs() < 0.15 {
            ks.push(c.adev[i] * (3.0 / c.tau[i]).sqrt());
        }
    }
    let (imin, &amin) = c
        .adev
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    let median = |mut v: Vec<f64>| -> Option<f64> {
        if v.is_empty() {
            return None;
        }
        v.sort_by(f64::total_cmp);
        Some(v[v.len() / 2])
    };
    // Without a clean -1/2 region, the first point bounds the white noise.
    let random_walk = median(ns).unwrap_or(c.adev[0] * c.tau[0].sqrt());
    Some(AllanFit {
        random_walk,
        bias_instability: amin / 0.664,
        tau_min: c.tau[imin],
        rate_random_walk: median(ks),
    })
}
