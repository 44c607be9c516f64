//! Window-method FIR design (scipy `firwin`, `get_window(..., fftbins=False)`).

use alloc::format;
use alloc::string::String;
use alloc::vec::Vec;

use num_traits::Float;

use super::iir::BandType;
use crate::Real;
use crate::error::{SignalError, invalid};
use crate::fir::Fir;

/// FIR window functions (symmetric, as for filter design).
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum Window {
    /// All ones (`boxcar`).
    Rectangular,
    /// `0.5 - 0.5 cos` (von Hann).
    Hann,
    /// `0.54 - 0.46 cos`.
    Hamming,
    /// `0.42 - 0.5 cos + 0.08 cos 2`.
    Blackman,
    /// Kaiser with shape parameter `beta >= 0`.
    Kaiser {
        /// Shape parameter.
        beta: f64,
    },
}

impl Window {
    /// Parse `rect|boxcar|hann|hamming|blackman|kaiser<BETA>` (e.g. `kaiser8.6`).
    pub fn parse(s: &str) -> Result<Self, SignalError> {
        let bad = || {
            invalid(
                "window",
                s,
                "rect, hann, hamming, blackman or kaiserBETA (e.g. kaiser8.6)",
            )
        };
        match s {
            "rect" | "rectangular" | "boxcar" => Ok(Window::Rectangular),
            "hann" | "hanning" => Ok(Window::Hann),
            "hamming" => Ok(Window::Hamming),
            "blackman" => Ok(Window::Blackman),
            _ => {
                let beta: f64 = s
                    .strip_prefix("kaiser")
                    .ok_or_else(bad)?
                    .parse()
                    .map_err(|_| bad())?;
                if !(beta >= 0.0 && beta.is_finite()) {
                    return Err(invalid("kaiser beta", beta, "a finite beta >= 0"));
                }
                Ok(Window::Kaiser { beta })
            }
        }
    }

    /// Canonical name (`hamming`, `kaiser8.6`, ...).
    pub fn name(&self) -> String {
        match self {
            Window::Rectangular => "rect".into(),
            Window::Hann => "hann".into(),
            Window::Hamming => "hamming".into(),
            Window::Blackman => "blackman".into(),
            Window::Kaiser { beta } => format!("kaiser{beta}"),
        }
    }
}

/// Modified Bessel function of the first kind, order 0, by its power series
/// `sum ((x/2)^k / k!)^2` (all terms positive: accurate to round-off).
fn bessel_i0(x: f64) -> f64 {
    let q = x * x / 4.0;
    let mut term = 1.0;
    let mut sum = 1.0;
    let mut k = 1.0;
    while term > sum * 1e-17 {
        term *= q / (k * k);
        sum += term;
        k += 1.0;
    }
    sum
}

/// The symmetric window of length `m` (scipy `get_window(w, m, fftbins=False)`).
pub fn window(w: Window, m: usize) -> Vec<f64> {
    if m <= 1 {
        return alloc::vec![1.0; m];
    }
    let general_cosine = |a: &[f64]| -> Vec<f64> {
        (0..m)
            .map(|i| {
                // linspace(-pi, pi, m)
                let fac = if i == m - 1 {
                    core::f64::consts::PI
                } else {
                    -core::f64::consts::PI
                        + i as f64 * (2.0 * core::f64::consts::PI / (m - 1) as f64)
                };
                a.iter()
                    .enumerate()
                    .map(|(k, ak)| ak * Float::cos(k as f64 * fac))
                    .sum()
            })
            .collect()
    };
    match w {
        Window::Rectangular => alloc::vec![1.0; m],
        Window::Hann => general_cosine(&[0.5, 0.5]),
        Window::Hamming => general_cosine(&[0.54, 0.46]),
        Window::Blackman => general_cosine(&[0.42, 0.50, 0.08]),
        Window::Kaiser { beta } => {
            let alpha = (m - 1) as f64 / 2.0;
            let den = bessel_i0(beta);
            (0..m)
                .map(|n| {
                    let r = (n as f64 - alpha) / alpha;
                    bessel_i0(beta * Float::sqrt((1.0 - r * r).max(0.0))) / den
                })
                .collect()
        }
    }
}

/// Kaiser's empirical beta for a stop-band attenuation of `atten_db` dB
/// (scipy `kaiser_beta`).
pub fn kaiser_beta(atten_db: f64) -> f64 {
    if atten_db > 50.0 {
        0.1102 * (atten_db - 8.7)
    } else if atten_db > 21.0 {
        0.5842 * Float::powf(atten_db - 21.0, 0.4) + 0.07886 * (atten_db - 21.0)
    } else {
        0.0
    }
}

/// An FIR design: taps plus provenance.
///
/// Only [`firwin`] and [`moving_average`] make one, and the fields are read
/// through getters, so a design always holds at least one finite tap and
/// [`into_filter`](Self::into_filter) cannot fail. Emptying the taps, which
/// used to make `into_filter` panic, no longer compiles:
///
/// ```compile_fail,E0616
/// use kestrel_signal::design::{BandType, Window, firwin};
/// let mut d = firwin(31, &[10.0], BandType::Lowpass, Window::Hamming, 100.0).expect("valid");
/// d.taps.clear(); // error[E0616]: field `taps` is private
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct FirDesign {
    family: &'static str,
    band: BandType,
    cutoff_hz: Vec<f64>,
    window: Window,
    fs: f64,
    taps: Vec<f64>,
}

impl FirDesign {
    /// A streaming filter of this design.
    pub fn into_filter<T: Real>(&self) -> Fir<T> {
        Fir::from_validated(&self.taps)
    }

    /// The family name (`fir` or `ma`).
    pub fn family(&self) -> &'static str {
        self.family
    }

    /// The band type.
    pub fn band(&self) -> BandType {
        self.band
    }

    /// The cutoff(s) in Hz (empty for a moving average).
    pub fn cutoff_hz(&self) -> &[f64] {
        &self.cutoff_hz
    }

    /// The window (rectangular for a moving average).
    pub fn window(&self) -> Window {
        self.window
    }

    /// The sample rate in Hz.
    pub fn fs(&self) -> f64 {
        self.fs
    }

    /// The taps `h[0..L]` (at least one, all finite).
    pub fn taps(&self) -> &[f64] {
        &self.taps
    }
}

fn sinc(x: f64) -> f64 {
    if x == 0.0 {
        1.0
    } else {
        let px = core::f64::consts::PI * x;
        Float::sin(px) / px
    }
}

/// Most taps a FIR design may have (checked before anything is allocated).
pub const MAX_TAPS: usize = 100_000;

/// Window-method FIR (scipy `firwin(numtaps, cutoff, window=..., pass_zero=...,
/// scale=True, fs=fs)`): the pass band is scaled to unit gain at DC (low-pass,
/// band-stop), Nyquist (high-pass) or the band centre (band-pass).
pub fn firwin(
    numtaps: usize,
    cutoff_hz: &[f64],
    band: BandType,
    win: Window,
    fs: f64,
) -> Result<FirDesign, SignalError> {
    if !(fs > 0.0 && fs.is_finite()) {
        return Err(invalid("fs", fs, "a finite sample rate > 0 Hz"));
    }
    if numtaps == 0 || numtaps > MAX_TAPS {
        return Err(invalid(
            "taps",
            numtaps,
            format_args!("1 to {MAX_TAPS} taps"),
        ));
    }
    let nyq = fs / 2.0;
    let need = match band {
        BandType::Lowpass | BandType::Highpass => 1,
        _ => 2,
    };
    if cutoff_hz.len() != need {
        return Err(invalid(
            "cutoff",
            format!("{} value(s)", cutoff_hz.len()),
            format!("{need} for {}", band.name()),
        ));
    }
    for &c in cutoff_hz {
        if !(c > 0.0 && c < nyq) {
            return Err(invalid(
                "cutoff",
                format!("{c} Hz"),
                format!("strictly inside (0, {nyq}) Hz, i.e. (0, fs/2)"),
            ));
        }
    }
    if need == 2 && cutoff_hz[0] >= cutoff_hz[1] {
        return Err(invalid(
            "cutoff",
            format!("{cutoff_hz:?} Hz"),
            "low edge < high edge",
        ));
    }
    let pass_nyquist = matches!(band, BandType::Highpass | BandType::Bandstop);
    if pass_nyquist && numtaps.is_multiple_of(2) {
        return Err(invalid(
            "taps",
            numtaps,
            format!(
                "an odd number of taps for a {} FIR (even taps force a zero at Nyquist)",
                band.name()
            ),
        ));
    }
    let pass_zero = matches!(band, BandType::Lowpass | BandType::Bandstop);
    let mut edges: Vec<f64> = Vec::new();
    if pass_zero {
        edges.push(0.0);
    }
    edges.extend(cutoff_hz.iter().map(|c| c / nyq));
    if pass_nyquist {
        edges.push(1.0);
    }
    let alpha = 0.5 * (numtaps as f64 - 1.0);
    let m: Vec<f64> = (0..numtaps).map(|i| i as f64 - alpha).collect();
    let mut h = alloc::vec![0.0; numtaps];
    for band_edges in edges.chunks(2) {
        let (left, right) = (band_edges[0], band_edges[1]);
        for (hi, mi) in h.iter_mut().zip(&m) {
            *hi += right * sinc(right * mi);
            *hi -= left * sinc(left * mi);
        }
    }
    for (hi, wi) in h.iter_mut().zip(window(win, numtaps)) {
        *hi *= wi;
    }
    let (left, right) = (edges[0], edges[1]);
    let scale_frequency = if left == 0.0 {
        0.0
    } else if right == 1.0 {
        1.0
    } else {
        0.5 * (left + right)
    };
    let s: f64 = h
        .iter()
        .zip(&m)
        .map(|(hi, mi)| hi * Float::cos(core::f64::consts::PI * mi * scale_frequency))
        .sum();
    // A window that vanishes on every tap (Hann or Blackman with 2 taps)
    // leaves nothing to scale: refuse instead of dividing by zero.
    if !(s.abs() > 1e-300) || h.iter().any(|v| !v.is_finite()) {
        return Err(invalid(
            "taps",
            numtaps,
            format!(
                "more taps: the {} window is zero on all {numtaps} taps",
                win.name()
            ),
        ));
    }
    for hi in &mut h {
        *hi /= s;
    }
    Ok(FirDesign {
        family: "fir",
        band,
        cutoff_hz: cutoff_hz.to_vec(),
        window: win,
        fs,
        taps: h,
    })
}

/// A moving average of `len` samples (1 to [`MAX_TAPS`]) as FIR taps `1/len`.
pub fn moving_average(len: usize, fs: f64) -> Result<FirDesign, SignalError> {
    if len == 0 || len > MAX_TAPS {
        return Err(invalid(
            "len",
            len,
            format_args!("a window length from 1 to {MAX_TAPS}"),
        ));
    }
    if !(fs > 0.0 && fs.is_finite()) {
        return Err(invalid("fs", fs, "a finite sample rate > 0 Hz"));
    }
    Ok(FirDesign {
        family: "ma",
        band: BandType::Lowpass,
        cutoff_hz: Vec::new(),
        window: Window::Rectangular,
        fs,
        taps: alloc::vec![1.0 / len as f64; len],
    })
}
