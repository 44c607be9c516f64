//! Streaming signal filters for sensor prefiltering, with scipy-compatible
//! design and analysis.
//!
//! Every filter implements the object-safe [`SignalFilter`]: per-sample
//! [`process`](SignalFilter::process), in-place blocks, [`reset`](SignalFilter::reset),
//! [`settle`](SignalFilter::settle) (steady state for a constant input, like
//! scipy's `sosfilt_zi`), complex [`frequency_response`](SignalFilter::frequency_response)
//! and [`group_delay`](SignalFilter::group_delay), with frequency `f` in cycles
//! per sample (0 to 0.5).
//!
//! ```
//! use kestrel_signal::{SignalFilter, design::{butter, BandType}};
//!
//! // 4th-order Butterworth low-pass, 10 Hz cutoff at 100 Hz, as second-order sections.
//! let mut lp = butter(4, &[10.0], BandType::Lowpass, 100.0)?.into_filter::<f64>();
//! lp.settle(9.81); // an accelerometer axis at rest: no start-up transient
//! assert!((lp.process(9.81) - 9.81).abs() < 1e-12);
//! let h = lp.frequency_response(10.0 / 100.0);
//! assert!((h.norm() - 0.5f64.sqrt()).abs() < 1e-12);
//! # Ok::<(), kestrel_signal::SignalError>(())
//! ```
//!
//! Coefficients are immutable configuration; delay lines are the mutable state.
//! Designs ([`design`]) return plain coefficient values; `into_filter` builds a
//! filter. [`Chain`] cascades filters, [`Bank`] runs one design over `C`
//! channels. [`spec::PrefilterSpec`] parses the one textual prefilter syntax used
//! across the project (`butter:4:10`, `ma:5`, ...).
//!
//! `no_std` (with `alloc`): build with `--no-default-features`. The `*Fixed`
//! variants are const-generic and allocation-free.
#![cfg_attr(not(feature = "std"), no_std)]

extern crate alloc;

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
pub use filtfilt::{filtfilt, filtfilt_padlen_fir, filtfilt_padlen_sos};
pub use fir::{Fir, FirFixed};
pub use iir::{Biquad, Sos, SosBank, SosFixed};
pub use moving_average::{MovingAverage, MovingAverageFixed};
pub use num_complex::Complex;
pub use real::Real;
pub use simple::{Ema, Identity};
pub use spec::PrefilterSpec;

/// A streaming single-channel filter. Object safe: a chain chosen at run time
/// is a `Box<dyn SignalFilter<T>>`.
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

    /// Complex frequency response at `f` cycles per sample (0 to 0.5).
    fn frequency_response(&self, f: T) -> Complex<T>;

    /// Group delay in samples at `f` cycles per sample.
    fn group_delay(&self, f: T) -> T;

    /// Gain at DC (`frequency_response(0)`, real part).
    fn dc_gain(&self) -> T {
        self.frequency_response(T::zero()).re
    }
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
}

/// Complex `f64` to `Complex<T>`.
pub(crate) fn cplx<T: Real>(c: Complex<f64>) -> Complex<T> {
    Complex::new(T::from_f64(c.re), T::from_f64(c.im))
}
