//! Zero-phase forward-backward filtering for offline studies (scipy
//! `sosfiltfilt` / `filtfilt` with `padtype='odd'`).
//!
//! The signal is extended at both ends by odd reflection (`2 x[0] - x[padlen..1]`),
//! filtered forward from the settled state for the first sample, reversed,
//! filtered again from the settled state for the last output, reversed back and
//! trimmed. The result has zero phase and the squared magnitude response.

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
