//! Moving average: `y[n] = (1/L) sum_{k<L} x[n-k]`, O(1) per sample.
//!
//! A running sum drifts by round-off over long runs; here the sum is recomputed
//! exactly from the window each time the ring buffer wraps (every `L` samples),
//! so the error stays bounded by one window's round-off forever, at an
//! amortised cost of one extra addition per sample.

use alloc::vec;
use alloc::vec::Vec;

use num_complex::Complex;

use crate::error::{SignalError, invalid};
use crate::response::{poly_eval, poly_group_delay};
use crate::{Real, SignalFilter, cplx};

/// Longest moving-average window (checked before anything is allocated).
pub const MAX_LEN: usize = 1_000_000;

fn check_len(len: usize) -> Result<(), SignalError> {
    if len == 0 || len > MAX_LEN {
        return Err(invalid(
            "len",
            len,
            format_args!("a window length from 1 to {MAX_LEN}"),
        ));
    }
    Ok(())
}

#[inline]
fn ma_step<T: Real>(ring: &mut [T], pos: &mut usize, sum: &mut T, inv_len: T, x: T) -> T {
    let old = ring[*pos];
    ring[*pos] = x;
    *pos += 1;
    if *pos == ring.len() {
        *pos = 0;
        *sum = ring.iter().fold(T::zero(), |a, v| a + *v);
    } else {
        *sum = *sum + x - old;
    }
    *sum * inv_len
}

fn ma_taps(len: usize) -> Vec<f64> {
    vec![1.0 / len as f64; len]
}

/// A moving average over a run-time window length.
#[derive(Debug, Clone, PartialEq)]
pub struct MovingAverage<T> {
    ring: Vec<T>,
    pos: usize,
    sum: T,
    inv_len: T,
}

impl<T: Real> MovingAverage<T> {
    /// A moving average over `len >= 1` samples.
    pub fn new(len: usize) -> Result<Self, SignalError> {
        check_len(len)?;
        Ok(Self {
            ring: vec![T::zero(); len],
            pos: 0,
            sum: T::zero(),
            inv_len: T::one() / T::from_f64(len as f64),
        })
    }

    /// The window length.
    pub fn len(&self) -> usize {
        self.ring.len()
    }

    /// Always false: a window holds at least one sample.
    pub fn is_empty(&self) -> bool {
        false
    }
}

impl<T: Real> SignalFilter<T> for MovingAverage<T> {
    fn process(&mut self, x: T) -> T {
        ma_step(
            &mut self.ring,
            &mut self.pos,
            &mut self.sum,
            self.inv_len,
            x,
        )
    }
    fn reset(&mut self) {
        self.ring.fill(T::zero());
        self.pos = 0;
        self.sum = T::zero();
    }
    fn settle(&mut self, x0: T) {
        self.ring.fill(x0);
        self.sum = self.ring.iter().fold(T::zero(), |a, v| a + *v);
    }
    fn frequency_response(&self, f: T) -> Complex<T> {
        cplx(poly_eval(&ma_taps(self.ring.len()), f.as_f64()))
    }
    fn group_delay(&self, f: T) -> T {
        T::from_f64(poly_group_delay(&ma_taps(self.ring.len()), f.as_f64()))
    }
    fn order(&self) -> Option<usize> {
        Some(self.ring.len() - 1)
    }
}

/// A moving average over exactly `L` samples, allocation-free.
#[derive(Debug, Clone, PartialEq)]
pub struct MovingAverageFixed<T, const L: usize> {
    ring: [T; L],
    pos: usize,
    sum: T,
}

impl<T: Real, const L: usize> MovingAverageFixed<T, L> {
    /// A moving average over `L >= 1` samples (checked at compile time).
    pub fn new() -> Self {
        const { assert!(L >= 1, "a moving average needs L >= 1") };
        Self {
            ring: [T::zero(); L],
            pos: 0,
            sum: T::zero(),
        }
    }
}

impl<T: Real, const L: usize> Default for MovingAverageFixed<T, L> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T: Real, const L: usize> SignalFilter<T> for MovingAverageFixed<T, L> {
    fn process(&mut self, x: T) -> T {
        let inv = T::one() / T::from_f64(L as f64);
        ma_step(&mut self.ring, &mut self.pos, &mut self.sum, inv, x)
    }
    fn reset(&mut self) {
        *self = Self::new();
    }
    fn settle(&mut self, x0: T) {
        self.ring = [x0; L];
        self.sum = self.ring.iter().fold(T::zero(), |a, v| a + *v);
    }
    fn frequency_response(&self, f: T) -> Complex<T> {
        cplx(poly_eval(&ma_taps(L), f.as_f64()))
    }
    fn group_delay(&self, f: T) -> T {
        T::from_f64(poly_group_delay(&ma_taps(L), f.as_f64()))
    }
    fn order(&self) -> Option<usize> {
        Some(L - 1)
    }
}
