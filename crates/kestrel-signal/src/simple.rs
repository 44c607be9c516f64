//! The simplest filters: identity and first-order exponential smoothing.

use num_complex::Complex;

use crate::error::{SignalError, invalid};
use crate::response::{in_range, poly_eval, poly_group_delay};
use crate::{Real, SignalFilter, cplx};

/// Passes samples through unchanged (the `none` prefilter).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Identity;

impl<T: Real> SignalFilter<T> for Identity {
    fn process(&mut self, x: T) -> T {
        x
    }
    fn process_block(&mut self, _xs: &mut [T]) {}
    fn reset(&mut self) {}
    fn settle(&mut self, _x0: T) {}
    fn frequency_response(&self, f: T) -> Complex<T> {
        if in_range(f.as_f64()) {
            Complex::new(T::one(), T::zero())
        } else {
            Complex::new(T::nan(), T::nan())
        }
    }
    fn group_delay(&self, f: T) -> T {
        if in_range(f.as_f64()) {
            T::zero()
        } else {
            T::nan()
        }
    }
    fn order(&self) -> Option<usize> {
        Some(0)
    }
}

/// First-order low-pass (exponential smoothing):
/// `y[n] = y[n-1] + alpha (x[n] - y[n-1])`, `H(z) = alpha / (1 - (1 - alpha) z^-1)`.
///
/// From a cutoff, `alpha = 1 - exp(-2 pi fc / fs)` (the impulse-invariant
/// discretisation of an RC low-pass with time constant `1 / (2 pi fc)`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ema<T> {
    alpha: T,
    y: T,
}

impl<T: Real> Ema<T> {
    /// Exponential smoothing with factor `alpha` in (0, 1].
    pub fn new(alpha: f64) -> Result<Self, SignalError> {
        if !(alpha > 0.0 && alpha <= 1.0) {
            return Err(invalid("alpha", alpha, "a smoothing factor in (0, 1]"));
        }
        Ok(Self {
            alpha: T::from_f64(alpha),
            y: T::zero(),
        })
    }

    /// The smoothing factor for cutoff `fc` at sample rate `fs` (both Hz).
    pub fn alpha_for_cutoff(fc: f64, fs: f64) -> Result<f64, SignalError> {
        if !(fs > 0.0 && fs.is_finite()) {
            return Err(invalid("fs", fs, "a finite sample rate > 0 Hz"));
        }
        if !(fc > 0.0 && fc < fs / 2.0) {
            return Err(invalid(
                "cutoff",
                fc,
                alloc::format!("a frequency in (0, {}) Hz (fs/2)", fs / 2.0),
            ));
        }
        Ok(1.0 - num_traits::Float::exp(-2.0 * core::f64::consts::PI * fc / fs))
    }

    /// Exponential smoothing with cutoff `fc` at sample rate `fs`.
    pub fn from_cutoff(fc: f64, fs: f64) -> Result<Self, SignalError> {
        Self::new(Self::alpha_for_cutoff(fc, fs)?)
    }

    /// The smoothing factor.
    pub fn alpha(&self) -> T {
        self.alpha
    }

    fn polys(&self) -> ([f64; 1], [f64; 2]) {
        let a = self.alpha.as_f64();
        ([a], [1.0, -(1.0 - a)])
    }
}

impl<T: Real> SignalFilter<T> for Ema<T> {
    fn process(&mut self, x: T) -> T {
        self.y = self.y + self.alpha * (x - self.y);
        self.y
    }
    fn reset(&mut self) {
        self.y = T::zero();
    }
    fn settle(&mut self, x0: T) {
        self.y = x0;
    }
    fn frequency_response(&self, f: T) -> Complex<T> {
        let (b, a) = self.polys();
        let f = f.as_f64();
        cplx(poly_eval(&b, f) / poly_eval(&a, f))
    }
    fn group_delay(&self, f: T) -> T {
        let (b, a) = self.polys();
        let f = f.as_f64();
        T::from_f64(poly_group_delay(&b, f) - poly_group_delay(&a, f))
    }
    fn order(&self) -> Option<usize> {
        Some(1)
    }
}
