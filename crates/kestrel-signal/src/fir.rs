//! Finite impulse response filters: `y[n] = sum_k h[k] x[n - k]`.

use alloc::vec;
use alloc::vec::Vec;

use num_complex::Complex;

use crate::error::{SignalError, invalid};
use crate::response::{poly_eval, poly_group_delay};
use crate::{Real, SignalFilter, cplx};

/// `sum_k taps[k] * ring[(head + k) % L]`, the ring holding the newest sample
/// at `head` and older ones after it, as two contiguous dot products.
#[inline]
fn ring_dot<T: Real>(taps: &[T], ring: &[T], head: usize) -> T {
    let l = taps.len();
    let (first, second) = taps.split_at(l - head);
    let mut acc = T::zero();
    for (t, x) in first.iter().zip(&ring[head..]) {
        acc = acc + *t * *x;
    }
    for (t, x) in second.iter().zip(&ring[..head]) {
        acc = acc + *t * *x;
    }
    acc
}

#[inline]
fn fir_step<T: Real>(taps: &[T], ring: &mut [T], head: &mut usize, x: T) -> T {
    let l = taps.len();
    *head = if *head == 0 { l - 1 } else { *head - 1 };
    ring[*head] = x;
    ring_dot(taps, ring, *head)
}

fn taps_f64<T: Real>(taps: &[T]) -> Vec<f64> {
    taps.iter().map(|t| t.as_f64()).collect()
}

fn validate_taps(taps: &[f64]) -> Result<(), SignalError> {
    if taps.is_empty() {
        return Err(invalid("taps", 0, "at least one tap"));
    }
    if taps.iter().any(|t| !t.is_finite()) {
        return Err(invalid("taps", "a non-finite value", "finite taps"));
    }
    Ok(())
}

/// An FIR filter with a run-time number of taps.
#[derive(Debug, Clone, PartialEq)]
pub struct Fir<T> {
    taps: Vec<T>,
    taps64: Vec<f64>,
    ring: Vec<T>,
    head: usize,
}

impl<T: Real> Fir<T> {
    /// A filter with the given taps `h[0..L]` (at least one, all finite).
    pub fn new(taps: &[f64]) -> Result<Self, SignalError> {
        validate_taps(taps)?;
        Ok(Self::from_validated(taps))
    }

    /// The taps.
    pub fn taps(&self) -> &[T] {
        &self.taps
    }

    /// From taps a design has already checked (at least one, all finite).
    pub(crate) fn from_validated(taps: &[f64]) -> Self {
        let t: Vec<T> = taps.iter().map(|v| T::from_f64(*v)).collect();
        Self {
            taps64: taps_f64(&t),
            ring: vec![T::zero(); t.len()],
            taps: t,
            head: 0,
        }
    }
}

impl<T: Real> SignalFilter<T> for Fir<T> {
    fn process(&mut self, x: T) -> T {
        fir_step(&self.taps, &mut self.ring, &mut self.head, x)
    }
    fn reset(&mut self) {
        self.ring.fill(T::zero());
        self.head = 0;
    }
    fn settle(&mut self, x0: T) {
        self.ring.fill(x0);
    }
    fn frequency_response(&self, f: T) -> Complex<T> {
        cplx(poly_eval(&self.taps64, f.as_f64()))
    }
    fn group_delay(&self, f: T) -> T {
        T::from_f64(poly_group_delay(&self.taps64, f.as_f64()))
    }
    fn order(&self) -> Option<usize> {
        Some(self.taps.len() - 1)
    }
}

/// An FIR filter with exactly `L` taps, allocation-free.
#[derive(Debug, Clone, PartialEq)]
pub struct FirFixed<T, const L: usize> {
    taps: [T; L],
    ring: [T; L],
    head: usize,
}

impl<T: Real, const L: usize> FirFixed<T, L> {
    /// A filter with the given taps; fails unless `L >= 1` and all are finite.
    pub fn new(taps: [f64; L]) -> Result<Self, SignalError> {
        validate_taps(&taps)?;
        Ok(Self {
            taps: taps.map(T::from_f64),
            ring: [T::zero(); L],
            head: 0,
        })
    }
}

impl<T: Real, const L: usize> SignalFilter<T> for FirFixed<T, L> {
    fn process(&mut self, x: T) -> T {
        fir_step(&self.taps, &mut self.ring, &mut self.head, x)
    }
    fn reset(&mut self) {
        self.ring = [T::zero(); L];
        self.head = 0;
    }
    fn settle(&mut self, x0: T) {
        self.ring = [x0; L];
    }
    fn frequency_response(&self, f: T) -> Complex<T> {
        let t = self.taps.map(|v| v.as_f64());
        cplx(poly_eval(&t, f.as_f64()))
    }
    fn group_delay(&self, f: T) -> T {
        let t = self.taps.map(|v| v.as_f64());
        T::from_f64(poly_group_delay(&t, f.as_f64()))
    }
    fn order(&self) -> Option<usize> {
        Some(L.saturating_sub(1))
    }
}
