//! Streaming signal filters for sensor prefiltering, with scipy-compatible
//! design and analysis.
//!
//! Every filter implements the object-safe [`SignalFilter`]: per-sample
//! [`process`](SignalFilter::process), in-place blocks, [`reset`](SignalFilter::reset),
//! [`settle`](SignalFilter::settle) (steady state for a constant input, like
//! scipy's `sosfilt_zi`), the complex response and group delay in Hz
//! ([`response_hz`](SignalFilter::response_hz),
//! [`group_delay_hz`](SignalFilter::group_delay_hz), the unit designs take) or
//! in cycles per sample ([`response_cycles`](SignalFilter::response_cycles),
//! checked to lie in 0 to 0.5).
//!
//! ```
//! use kestrel_signal::{SignalFilter, design::{butter, BandType}};
//!
//! // 4th-order Butterworth low-pass, 10 Hz cutoff at 100 Hz, as second-order sections.
//! let mut lp = butter(4, &[10.0], BandType::Lowpass, 100.0)?.into_filter::<f64>();
//! lp.settle(9.81); // an accelerometer axis at rest: no start-up transient
//! assert!((lp.process(9.81) - 9.81).abs() < 1e-12);
//! let h = lp.response_hz(100.0, &[10.0])?; // Hz, like the design
//! assert!((h[0].norm() - 0.5f64.sqrt()).abs() < 1e-12);
//! assert!(lp.response_hz(100.0, &[60.0]).is_err()); // above fs/2: refused
//! assert!(lp.response_cycles(30.0).is_err()); // Hz passed as cycles/sample: refused
//! # Ok::<(), kestrel_signal::SignalError>(())
//! ```
//!
//! Coefficients are immutable configuration; delay lines are the mutable state.
//! Designs ([`design`]) are validated values (private fields, getters) whose
//! `into_filter` builds a filter and cannot fail. [`Chain`] cascades filters,
//! [`Bank`] runs one design over `C` channels. [`spec::PrefilterSpec`] parses
//! the one textual prefilter syntax used across the project (`butter:4:10`,
//! `ma:5`, ...). [`filtfilt_default`] filters offline with zero phase and
//! scipy's default pad.
//!
//! `no_std` (with `alloc`): build with `--no-default-features`. The `*Fixed`
//! variants are const-generic and allocation-free.
#![cfg_attr(not(feature = "std"), no_std)]

extern crate alloc;

use alloc::vec::Vec;

#[cfg(feature = "analysis")]
pub mod analysis;
pub mod bank;
pub mod chain;
pub mod design;
pub mod error;
pub mod filtfilt;
pub mod fir;
pub mod iir;
pub mod moving_average;
pub mod real;
mod response;
pub mod simple;
pub mod spec;
#[cfg(feature = "analysis")]
pub mod vibration;

pub use bank::Bank;
pub use chain::{Cascade, Chain};
pub use error::SignalError;
pub use filtfilt::{
    default_padlen, filtfilt, filtfilt_default, filtfilt_padlen_fir, filtfilt_padlen_sos,
};
pub use fir::{Fir, FirFixed};
pub use iir::{Biquad, Sos, SosBank, SosFixed};
pub use moving_average::{MovingAverage, MovingAverageFixed};
pub use num_complex::Complex;
pub use real::Real;
pub use simple::{Ema, Identity};
pub use spec::PrefilterSpec;

/// A streaming single-channel filter. Object safe: a chain chosen at run time
/// is a `Box<dyn SignalFilter<T>>`.
///
/// An implementation provides the streaming part (`process`, `reset`,
/// `settle`) and the analytic response at a frequency in cycles per sample
/// (`frequency_response`, `group_delay`); the checked entry points
/// ([`response_cycles`](Self::response_cycles), [`response_hz`](Self::response_hz),
/// ...) and `dc_gain` come with the trait. [`order`](Self::order) is optional:
/// it gives [`filtfilt_default`](crate::filtfilt_default) its pad length.
///
/// ```
/// use kestrel_signal::{Complex, SignalFilter, filtfilt_default};
///
/// /// Two-tap average `y[n] = (x[n] + x[n-1]) / 2`: `H(z) = (1 + z^-1) / 2`.
/// struct Pair { prev: f64 }
///
/// impl SignalFilter<f64> for Pair {
///     fn process(&mut self, x: f64) -> f64 {
///         let y = 0.5 * (x + self.prev);
///         self.prev = x;
///         y
///     }
///     fn reset(&mut self) { self.prev = 0.0; }
///     fn settle(&mut self, x0: f64) { self.prev = x0; }
///     fn frequency_response(&self, f: f64) -> Complex<f64> {
///         let w = 2.0 * std::f64::consts::PI * f;
///         Complex::new(0.5 * (1.0 + w.cos()), -0.5 * w.sin())
///     }
///     fn group_delay(&self, _f: f64) -> f64 { 0.5 }
///     fn order(&self) -> Option<usize> { Some(1) } // one delay element
/// }
///
/// let mut f = Pair { prev: 0.0 };
/// // Checked, in Hz: |H| = cos(pi f / fs), zero at Nyquist.
/// let h = f.response_hz(100.0, &[0.0, 25.0, 50.0])?;
/// assert!((h[1].norm() - 0.5f64.sqrt()).abs() < 1e-15 && h[2].norm() < 1e-15);
/// assert_eq!(f.group_delay_hz(100.0, &[10.0])?, vec![0.005]); // 0.5 samples = 5 ms
/// assert!(f.response_cycles(0.75).is_err()); // above Nyquist: refused, not aliased
/// assert!(f.response_hz(100.0, &[60.0]).is_err());
/// // Streaming, boxed, and zero-phase with scipy's default pad (3 (order + 1)).
/// let mut boxed: Box<dyn SignalFilter<f64>> = Box::new(Pair { prev: 0.0 });
/// assert_eq!(boxed.process(2.0), 1.0);
/// let y = filtfilt_default(&mut f, &[1.0; 10])?;
/// assert!(y.iter().all(|v| (v - 1.0).abs() < 1e-15));
/// # Ok::<(), kestrel_signal::SignalError>(())
/// ```
pub trait SignalFilter<T: Real> {
    /// Filter one sample.
    fn process(&mut self, x: T) -> T;

    /// Filter a block in place; equal to calling [`process`](Self::process) on
    /// each sample in turn.
    fn process_block(&mut self, xs: &mut [T]) {
        for x in xs {
            *x = self.process(*x);
        }
    }

    /// Return to the initial (all-zero) state.
    fn reset(&mut self);

    /// Set the state to the steady state for the constant input `x0`, so that
    /// feeding `x0` outputs `dc_gain * x0` from the first sample.
    fn settle(&mut self, x0: T);

    /// Complex frequency response at `f` cycles per sample, `f` in `[0, 0.5]`:
    /// the evaluation an implementation provides, unchecked. The filters of
    /// this crate return NaN for `f` outside `[0, 0.5]` (never an aliased
    /// value); callers with user frequencies use the checked
    /// [`response_cycles`](Self::response_cycles) or, in Hz,
    /// [`response_hz`](Self::response_hz).
    fn frequency_response(&self, f: T) -> Complex<T>;

    /// Group delay in samples at `f` cycles per sample, `f` in `[0, 0.5]`
    /// (unchecked, NaN outside for this crate's filters; see
    /// [`group_delay_cycles`](Self::group_delay_cycles) and
    /// [`group_delay_hz`](Self::group_delay_hz)).
    fn group_delay(&self, f: T) -> T;

    /// Gain at DC (`frequency_response(0)`, real part).
    fn dc_gain(&self) -> T {
        self.frequency_response(T::zero()).re
    }

    /// The filter order as scipy counts it for zero-phase padding: the
    /// number of delay elements of the direct form, `max(len(b), len(a)) - 1`
    /// (for second-order sections `2 n_sections` less the sections that are
    /// first order in both numerator and denominator). `None` (the default)
    /// for a filter that does not say; [`filtfilt_default`](crate::filtfilt_default)
    /// then refuses it.
    fn order(&self) -> Option<usize> {
        None
    }

    /// Checked [`frequency_response`](Self::frequency_response): `f` in cycles
    /// per sample must lie in `[0, 0.5]`, else [`SignalError::InvalidParameter`]
    /// (a frequency in Hz passed here by mistake is refused, not aliased).
    fn response_cycles(&self, f: T) -> Result<Complex<T>, SignalError> {
        check_cycles(f.as_f64())?;
        Ok(self.frequency_response(f))
    }

    /// Checked [`group_delay`](Self::group_delay) in samples at `f` cycles per
    /// sample in `[0, 0.5]`.
    fn group_delay_cycles(&self, f: T) -> Result<T, SignalError> {
        check_cycles(f.as_f64())?;
        Ok(self.group_delay(f))
    }

    /// Complex frequency response at each of `freqs_hz` (Hz) for the sample
    /// rate `fs` (Hz), the unit designs take. Fails unless `fs` is finite and
    /// positive and every frequency lies in `[0, fs/2]`.
    fn response_hz(&self, fs: f64, freqs_hz: &[f64]) -> Result<Vec<Complex<T>>, SignalError> {
        freqs_hz
            .iter()
            .map(|&f| Ok(self.frequency_response(T::from_f64(hz_to_cycles(fs, f)?))))
            .collect()
    }

    /// Group delay in seconds at each of `freqs_hz` (Hz) for the sample rate
    /// `fs` (Hz): `group_delay / fs`. (scipy's `group_delay(..., fs=fs)`
    /// returns samples: multiply by `fs` for those.) Fails as
    /// [`response_hz`](Self::response_hz) does.
    fn group_delay_hz(&self, fs: f64, freqs_hz: &[f64]) -> Result<Vec<T>, SignalError> {
        freqs_hz
            .iter()
            .map(|&f| {
                let d = self.group_delay(T::from_f64(hz_to_cycles(fs, f)?));
                Ok(d / T::from_f64(fs))
            })
            .collect()
    }
}

/// `f` (cycles per sample) in `[0, 0.5]`, or the error naming it.
pub(crate) fn check_cycles(f: f64) -> Result<(), SignalError> {
    if (0.0..=0.5).contains(&f) {
        Ok(())
    } else {
        Err(error::invalid(
            "frequency",
            alloc::format!("{f} cycles/sample"),
            "0 to 0.5 cycles per sample (Nyquist); a frequency in Hz goes to response_hz",
        ))
    }
}

/// `f_hz / fs` after checking `fs > 0` finite and `f_hz` in `[0, fs/2]`.
pub(crate) fn hz_to_cycles(fs: f64, f_hz: f64) -> Result<f64, SignalError> {
    if !(fs > 0.0 && fs.is_finite()) {
        return Err(error::invalid("fs", fs, "a finite sample rate > 0 Hz"));
    }
    if !(f_hz >= 0.0 && f_hz <= fs / 2.0) {
        return Err(error::invalid(
            "frequency",
            alloc::format!("{f_hz} Hz"),
            alloc::format!("0 to {} Hz (fs/2 at fs = {fs} Hz)", fs / 2.0),
        ));
    }
    // Division is monotone: f_hz <= fs/2 gives f_hz / fs <= 0.5 exactly.
    Ok(f_hz / fs)
}

impl<T: Real, F: SignalFilter<T> + ?Sized> SignalFilter<T> for alloc::boxed::Box<F> {
    fn process(&mut self, x: T) -> T {
        (**self).process(x)
    }
    fn process_block(&mut self, xs: &mut [T]) {
        (**self).process_block(xs)
    }
    fn reset(&mut self) {
        (**self).reset()
    }
    fn settle(&mut self, x0: T) {
        (**self).settle(x0)
    }
    fn frequency_response(&self, f: T) -> Complex<T> {
        (**self).frequency_response(f)
    }
    fn group_delay(&self, f: T) -> T {
        (**self).group_delay(f)
    }
    fn dc_gain(&self) -> T {
        (**self).dc_gain()
    }
    fn order(&self) -> Option<usize> {
        (**self).order()
    }
}

/// Complex `f64` to `Complex<T>`.
pub(crate) fn cplx<T: Real>(c: Complex<f64>) -> Complex<T> {
    Complex::new(T::from_f64(c.re), T::from_f64(c.im))
}
