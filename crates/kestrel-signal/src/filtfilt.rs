//! Zero-phase forward-backward filtering for offline studies (scipy
//! `sosfiltfilt` / `filtfilt` with `padtype='odd'`).
//!
//! The signal is extended at both ends by odd reflection (`2 x[0] - x[padlen..1]`),
//! filtered forward from the settled state for the first sample, reversed,
//! filtered again from the settled state for the last output, reversed back and
//! trimmed. The result has zero phase and the squared magnitude response.
//!
//! [`filtfilt_default`] takes scipy's default pad from the filter itself
//! ([`SignalFilter::order`]): `3 (order + 1)`, which is
//! `3 max(len(a), len(b))` for `filtfilt(b, a, x)` and
//! `3 (2 n_sections + 1 - min(#(b2 == 0), #(a2 == 0)))` for `sosfiltfilt`,
//! so a filter built from a spec at run time needs no pad length from its
//! caller.

use alloc::format;
use alloc::vec::Vec;

use crate::error::SignalError;
use crate::{Real, SignalFilter};

/// scipy's default pad length for second-order sections:
/// `3 (2 n_sections + 1 - min(#(b2 == 0), #(a2 == 0)))`.
pub fn filtfilt_padlen_sos(sos: &[[f64; 6]]) -> usize {
    let zb = sos.iter().filter(|r| r[2] == 0.0).count();
    let za = sos.iter().filter(|r| r[5] == 0.0).count();
    3 * (2 * sos.len() + 1 - zb.min(za))
}

/// scipy's default pad length for an FIR of `ntaps` taps: `3 ntaps`.
pub fn filtfilt_padlen_fir(ntaps: usize) -> usize {
    3 * ntaps
}

/// Zero-phase filtering of `x` with `filter` (its state is overwritten), padding
/// `padlen` samples by odd extension at each end. Fails if `x` is not longer
/// than `padlen` or contains non-finite values.
pub fn filtfilt<T: Real, F: SignalFilter<T> + ?Sized>(
    filter: &mut F,
    x: &[T],
    padlen: usize,
) -> Result<Vec<T>, SignalError> {
    let n = x.len();
    if n <= padlen {
        return Err(SignalError::InvalidInput(format!(
            "zero-phase filtering needs more than padlen = {padlen} samples, got {n}"
        )));
    }
    if x.iter().any(|v| !v.is_finite()) {
        return Err(SignalError::InvalidInput(
            "input contains NaN or infinity".into(),
        ));
    }
    let two = T::one() + T::one();
    let mut ext: Vec<T> = Vec::with_capacity(n + 2 * padlen);
    ext.extend((1..=padlen).rev().map(|i| two * x[0] - x[i]));
    ext.extend_from_slice(x);
    ext.extend((1..=padlen).map(|i| two * x[n - 1] - x[n - 1 - i]));
    filter.settle(ext[0]);
    filter.process_block(&mut ext);
    ext.reverse();
    // scipy: zi * y0, the steady state for the constant input y0 = y[-1].
    filter.settle(ext[0]);
    filter.process_block(&mut ext);
    ext.reverse();
    Ok(ext[padlen..padlen + n].to_vec())
}

/// scipy's default pad length for `filter`: `3 (order + 1)` with the order
/// from [`SignalFilter::order`] (see the module docs); `None` if the filter
/// does not report its order.
pub fn default_padlen<T: Real, F: SignalFilter<T> + ?Sized>(filter: &F) -> Option<usize> {
    filter.order()?.checked_add(1)?.checked_mul(3)
}

/// [`filtfilt`] with scipy's default pad length ([`default_padlen`]): equal to
/// `scipy.signal.sosfiltfilt(sos, x)` for an [`Sos`](crate::Sos) and to
/// `scipy.signal.filtfilt(b, a, x)` for the direct-form filters (FIR, moving
/// average, EMA). Fails if the filter does not report its order, if `x` is not
/// longer than the pad, or if `x` is not finite.
///
/// ```
/// use kestrel_signal::{PrefilterSpec, filtfilt_default};
///
/// let mut lp = PrefilterSpec::parse("butter:4:10")?.build::<f64>(100.0)?;
/// let x: Vec<f64> = (0..200).map(|n| (n as f64 * 0.05).sin()).collect();
/// let y = filtfilt_default(&mut lp, &x)?; // pad 3 (4 + 1) = 15, as scipy
/// assert!((y[100] - x[100]).abs() < 1e-3); // 0.8 Hz passes, with zero phase
/// assert!(filtfilt_default(&mut lp, &x[..15]).is_err()); // not longer than the pad
/// # Ok::<(), kestrel_signal::SignalError>(())
/// ```
pub fn filtfilt_default<T: Real, F: SignalFilter<T> + ?Sized>(
    filter: &mut F,
    x: &[T],
) -> Result<Vec<T>, SignalError> {
    let padlen = default_padlen(filter).ok_or_else(|| {
        SignalError::InvalidInput(
            "the filter does not report its order (SignalFilter::order), so it has no \
             default pad length: pass one to filtfilt"
                .into(),
        )
    })?;
    filtfilt(filter, x, padlen)
}
