//! IIR filters as cascades of second-order sections (biquads) in transposed
//! direct form II.
//!
//! Section `s`: `H_s(z) = (b0 + b1 z^-1 + b2 z^-2) / (1 + a1 z^-1 + a2 z^-2)`,
//! run as (Oppenheim & Schafer, fig. 6.26):
//! `y = b0 x + s1; s1 <- b1 x - a1 y + s2; s2 <- b2 x - a2 y`.
//! This is scipy's `sosfilt` recursion, and the row layout
//! `[b0, b1, b2, a0 = 1, a1, a2]` is scipy's `sos` layout.

use alloc::vec;
use alloc::vec::Vec;

use num_complex::Complex;

use crate::error::{SignalError, invalid};
use crate::response::{poly_eval, poly_group_delay};
use crate::{Real, SignalFilter, cplx};

/// Coefficients of one second-order section, normalised so that `a0 = 1`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Biquad<T> {
    /// Numerator `b0`.
    pub b0: T,
    /// Numerator `b1`.
    pub b1: T,
    /// Numerator `b2`.
    pub b2: T,
    /// Denominator `a1`.
    pub a1: T,
    /// Denominator `a2`.
    pub a2: T,
}

impl<T: Real> Biquad<T> {
    /// From a scipy `sos` row `[b0, b1, b2, a0, a1, a2]`, normalising by `a0`.
    pub fn from_sos_row(row: [f64; 6]) -> Result<Self, SignalError> {
        if row.iter().any(|v| !v.is_finite()) {
            return Err(invalid(
                "sos row",
                alloc::format!("{row:?}"),
                "finite coefficients",
            ));
        }
        let a0 = row[3];
        if a0 == 0.0 {
            return Err(invalid(
                "a0",
                a0,
                "a non-zero leading denominator coefficient",
            ));
        }
        Ok(Self {
            b0: T::from_f64(row[0] / a0),
            b1: T::from_f64(row[1] / a0),
            b2: T::from_f64(row[2] / a0),
            a1: T::from_f64(row[4] / a0),
            a2: T::from_f64(row[5] / a0),
        })
    }

    /// The scipy `sos` row `[b0, b1, b2, 1, a1, a2]`.
    pub fn to_sos_row(&self) -> [f64; 6] {
        [
            self.b0.as_f64(),
            self.b1.as_f64(),
            self.b2.as_f64(),
            1.0,
            self.a1.as_f64(),
            self.a2.as_f64(),
        ]
    }

    /// Whether both poles lie strictly inside the unit circle (stability
    /// triangle: `|a2| < 1` and `|a1| < 1 + a2`).
    pub fn is_stable(&self) -> bool {
        let (a1, a2) = (self.a1.as_f64(), self.a2.as_f64());
        a2.abs() < 1.0 && a1.abs() < 1.0 + a2
    }

    #[inline(always)]
    fn step(&self, s: &mut [T; 2], x: T) -> T {
        let y = self.b0 * x + s[0];
        // `(b1 x + s1) - a1 y`: the loop-carried chain y -> s0 -> y is one
        // multiply, one subtraction and one addition (scipy: `b1 x - a1 y + s1`,
        // the same to round-off).
        s[0] = (self.b1 * x + s[1]) - self.a1 * y;
        s[1] = self.b2 * x - self.a2 * y;
        y
    }

    fn dc_gain_f64(&self) -> f64 {
        let r = self.to_sos_row();
        (r[0] + r[1] + r[2]) / (1.0 + r[4] + r[5])
    }

    /// Steady state of this section for constant input `x` (output `g x`).
    fn steady_state(&self, x: T) -> [T; 2] {
        let y = T::from_f64(self.dc_gain_f64()) * x;
        let s2 = self.b2 * x - self.a2 * y;
        let s1 = y - self.b0 * x;
        [s1, s2]
    }

    fn response_f64(&self, f: f64) -> Complex<f64> {
        let r = self.to_sos_row();
        poly_eval(&r[..3], f) / poly_eval(&r[3..], f)
    }

    fn group_delay_f64(&self, f: f64) -> f64 {
        let r = self.to_sos_row();
        poly_group_delay(&r[..3], f) - poly_group_delay(&r[3..], f)
    }
}

fn sos_process<T: Real>(sections: &[Biquad<T>], state: &mut [[T; 2]], x: T) -> T {
    let mut y = x;
    for (c, s) in sections.iter().zip(state.iter_mut()) {
        y = c.step(s, y);
    }
    y
}

fn sos_process_block<T: Real>(sections: &[Biquad<T>], state: &mut [[T; 2]], xs: &mut [T]) {
    // Section-major order: each section runs over the whole block, which keeps
    // its coefficients and state in registers.
    for (c, s) in sections.iter().zip(state.iter_mut()) {
        let mut st = *s;
        for x in xs.iter_mut() {
            *x = c.step(&mut st, *x);
        }
        *s = st;
    }
}

fn sos_settle<T: Real>(sections: &[Biquad<T>], state: &mut [[T; 2]], x0: T) {
    let mut x = x0;
    for (c, s) in sections.iter().zip(state.iter_mut()) {
        *s = c.steady_state(x);
        x = T::from_f64(c.dc_gain_f64()) * x;
    }
}

fn sos_response<T: Real>(sections: &[Biquad<T>], f: T) -> Complex<T> {
    let f = f.as_f64();
    cplx(
        sections
            .iter()
            .fold(Complex::new(1.0, 0.0), |h, c| h * c.response_f64(f)),
    )
}

fn sos_group_delay<T: Real>(sections: &[Biquad<T>], f: T) -> T {
    let f = f.as_f64();
    T::from_f64(sections.iter().map(|c| c.group_delay_f64(f)).sum())
}

/// scipy's count of delay elements in `sosfiltfilt`'s default pad:
/// `2 n_sections - min(#(b2 == 0), #(a2 == 0))`.
fn sos_order<T: Real>(sections: &[Biquad<T>]) -> usize {
    let zb = sections.iter().filter(|s| s.b2 == T::zero()).count();
    let za = sections.iter().filter(|s| s.a2 == T::zero()).count();
    2 * sections.len() - zb.min(za)
}

/// A cascade of biquads with a run-time number of sections.
#[derive(Debug, Clone, PartialEq)]
pub struct Sos<T> {
    sections: Vec<Biquad<T>>,
    state: Vec<[T; 2]>,
}

impl<T: Real> Sos<T> {
    /// A filter from sections (at least one).
    pub fn new(sections: Vec<Biquad<T>>) -> Result<Self, SignalError> {
        if sections.is_empty() {
            return Err(invalid("sections", 0, "at least one second-order section"));
        }
        let state = vec![[T::zero(); 2]; sections.len()];
        Ok(Self { sections, state })
    }

    /// A filter from scipy `sos` rows `[b0, b1, b2, a0, a1, a2]`.
    pub fn from_sos(rows: &[[f64; 6]]) -> Result<Self, SignalError> {
        Self::new(
            rows.iter()
                .map(|r| Biquad::from_sos_row(*r))
                .collect::<Result<Vec<_>, _>>()?,
        )
    }

    /// The sections.
    pub fn sections(&self) -> &[Biquad<T>] {
        &self.sections
    }

    /// From rows a design has already checked: at least one, all finite,
    /// `a0 = 1` (what `IirDesign` guarantees), so nothing can fail.
    pub(crate) fn from_validated_rows(rows: &[[f64; 6]]) -> Self {
        let sections: Vec<Biquad<T>> = rows
            .iter()
            .map(|r| Biquad {
                b0: T::from_f64(r[0]),
                b1: T::from_f64(r[1]),
                b2: T::from_f64(r[2]),
                a1: T::from_f64(r[4]),
                a2: T::from_f64(r[5]),
            })
            .collect();
        let state = vec![[T::zero(); 2]; sections.len()];
        Self { sections, state }
    }

    /// The sections as scipy `sos` rows.
    pub fn to_sos(&self) -> Vec<[f64; 6]> {
        self.sections.iter().map(Biquad::to_sos_row).collect()
    }
}

impl<T: Real> SignalFilter<T> for Sos<T> {
    fn process(&mut self, x: T) -> T {
        sos_process(&self.sections, &mut self.state, x)
    }
    fn process_block(&mut self, xs: &mut [T]) {
        sos_process_block(&self.sections, &mut self.state, xs)
    }
    fn reset(&mut self) {
        self.state.fill([T::zero(); 2]);
    }
    fn settle(&mut self, x0: T) {
        sos_settle(&self.sections, &mut self.state, x0)
    }
    fn frequency_response(&self, f: T) -> Complex<T> {
        sos_response(&self.sections, f)
    }
    fn group_delay(&self, f: T) -> T {
        sos_group_delay(&self.sections, f)
    }
    fn order(&self) -> Option<usize> {
        Some(sos_order(&self.sections))
    }
}

/// A cascade of exactly `S` biquads, allocation-free (for `no_std` targets).
#[derive(Debug, Clone, PartialEq)]
pub struct SosFixed<T, const S: usize> {
    sections: [Biquad<T>; S],
    state: [[T; 2]; S],
}

impl<T: Real, const S: usize> SosFixed<T, S> {
    /// A filter from `S` sections.
    pub fn new(sections: [Biquad<T>; S]) -> Self {
        Self {
            sections,
            state: [[T::zero(); 2]; S],
        }
    }

    /// From a run-time section list; fails unless it has exactly `S` sections.
    pub fn from_slice(sections: &[Biquad<T>]) -> Result<Self, SignalError> {
        let arr: [Biquad<T>; S] = sections
            .try_into()
            .map_err(|_| invalid("sections", sections.len(), alloc::format!("exactly {S}")))?;
        Ok(Self::new(arr))
    }

    /// The sections.
    pub fn sections(&self) -> &[Biquad<T>; S] {
        &self.sections
    }
}

impl<T: Real, const S: usize> SignalFilter<T> for SosFixed<T, S> {
    fn process(&mut self, x: T) -> T {
        sos_process(&self.sections, &mut self.state, x)
    }
    fn process_block(&mut self, xs: &mut [T]) {
        sos_process_block(&self.sections, &mut self.state, xs)
    }
    fn reset(&mut self) {
        self.state = [[T::zero(); 2]; S];
    }
    fn settle(&mut self, x0: T) {
        sos_settle(&self.sections, &mut self.state, x0)
    }
    fn frequency_response(&self, f: T) -> Complex<T> {
        sos_response(&self.sections, f)
    }
    fn group_delay(&self, f: T) -> T {
        sos_group_delay(&self.sections, f)
    }
    fn order(&self) -> Option<usize> {
        Some(sos_order(&self.sections))
    }
}

/// [`run_group`] compiled with AVX (256-bit vectors, no FMA: the same
/// roundings, so the same bits) when the CPU has it, portable otherwise.
#[inline(always)]
fn run_group_dispatch<T: Real, const C: usize, const S: usize>(
    sections: &[Biquad<T>],
    state: &mut [[[T; C]; 2]],
    frames: &mut [[T; C]],
) {
    #[cfg(all(feature = "std", target_arch = "x86_64", not(target_feature = "avx")))]
    if std::is_x86_feature_detected!("avx") {
        // SAFETY: the CPU supports AVX (checked just above), the only
        // requirement of the `#[target_feature]` function.
        #[allow(unsafe_code)]
        unsafe {
            avx::run_group::<T, C, S>(sections, state, frames)
        };
        return;
    }
    run_group::<T, C, S>(sections, state, frames)
}

#[cfg(all(feature = "std", target_arch = "x86_64", not(target_feature = "avx")))]
mod avx {
    use super::{Biquad, Real};

    /// [`super::run_group`] with AVX enabled; sound to call only on a CPU
    /// with AVX.
    #[target_feature(enable = "avx")]
    pub(super) fn run_group<T: Real, const C: usize, const S: usize>(
        sections: &[Biquad<T>],
        state: &mut [[[T; C]; 2]],
        frames: &mut [[T; C]],
    ) {
        super::run_group::<T, C, S>(sections, state, frames)
    }
}

/// `S` sections of a bank over a block of frames, states in locals.
#[inline(always)]
fn run_group<T: Real, const C: usize, const S: usize>(
    sections: &[Biquad<T>],
    state: &mut [[[T; C]; 2]],
    frames: &mut [[T; C]],
) {
    let coef: [Biquad<T>; S] = core::array::from_fn(|s| sections[s]);
    let mut st: [[[T; C]; 2]; S] = core::array::from_fn(|s| state[s]);
    for f in frames.iter_mut() {
        let mut y = *f;
        for s in 0..S {
            let c = &coef[s];
            let mut out = [T::zero(); C];
            for k in 0..C {
                let v = c.b0 * y[k] + st[s][0][k];
                st[s][0][k] = (c.b1 * y[k] + st[s][1][k]) - c.a1 * v;
                st[s][1][k] = c.b2 * y[k] - c.a2 * v;
                out[k] = v;
            }
            y = out;
        }
        *f = y;
    }
    state[..S].copy_from_slice(&st);
}

/// One design run over `C` channels in lockstep: shared coefficients, one
/// state per channel and section, channels innermost so that the compiler
/// vectorises across them (SIMD across channels, the 6-axis IMU case) while the
/// per-sample API stays: `[T; C]` in, `[T; C]` out. Equal, channel by channel,
/// to `C` independent [`Sos`] filters.
#[derive(Debug, Clone, PartialEq)]
pub struct SosBank<T, const C: usize> {
    sections: Vec<Biquad<T>>,
    state: Vec<[[T; C]; 2]>,
}

impl<T: Real, const C: usize> SosBank<T, C> {
    /// A bank of `C` channels of the given sections.
    pub fn new(sections: &[Biquad<T>]) -> Result<Self, SignalError> {
        if sections.is_empty() {
            return Err(invalid("sections", 0, "at least one second-order section"));
        }
        Ok(Self {
            sections: sections.to_vec(),
            state: vec![[[T::zero(); C]; 2]; sections.len()],
        })
    }

    /// Filter one frame.
    #[inline]
    pub fn process(&mut self, x: [T; C]) -> [T; C] {
        let mut y = x;
        for (c, s) in self.sections.iter().zip(self.state.iter_mut()) {
            let mut out = [T::zero(); C];
            for k in 0..C {
                let v = c.b0 * y[k] + s[0][k];
                s[0][k] = (c.b1 * y[k] + s[1][k]) - c.a1 * v;
                s[1][k] = c.b2 * y[k] - c.a2 * v;
                out[k] = v;
            }
            y = out;
        }
        y
    }

    /// Filter frames in place: the same result as [`process`](Self::process)
    /// frame by frame (bit for bit), faster. The sections run in groups of up
    /// to four with their coefficients and states in locals (registers) for
    /// the whole block, every section of a group advancing in the same frame
    /// loop, so that the dependency chains of the sections and channels
    /// overlap instead of queueing.
    pub fn process_frames(&mut self, frames: &mut [[T; C]]) {
        let mut start = 0;
        while start < self.sections.len() {
            let n = (self.sections.len() - start).min(4);
            let (sec, st) = (&self.sections[start..], &mut self.state[start..]);
            match n {
                1 => run_group_dispatch::<T, C, 1>(sec, st, frames),
                2 => run_group_dispatch::<T, C, 2>(sec, st, frames),
                3 => run_group_dispatch::<T, C, 3>(sec, st, frames),
                _ => run_group_dispatch::<T, C, 4>(sec, st, frames),
            }
            start += n;
        }
    }

    /// Zero state.
    pub fn reset(&mut self) {
        self.state.fill([[T::zero(); C]; 2]);
    }

    /// Steady state for the constant frame `x0` (per channel, as [`Sos::settle`]).
    pub fn settle(&mut self, x0: [T; C]) {
        let mut x = x0;
        for (c, s) in self.sections.iter().zip(self.state.iter_mut()) {
            let g = T::from_f64(c.dc_gain_f64());
            for k in 0..C {
                let st = c.steady_state(x[k]);
                s[0][k] = st[0];
                s[1][k] = st[1];
                x[k] = g * x[k];
            }
        }
    }

    /// The sections.
    pub fn sections(&self) -> &[Biquad<T>] {
        &self.sections
    }
}
