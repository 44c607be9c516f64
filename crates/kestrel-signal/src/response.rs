//! Frequency response and group delay of polynomials in `z^-1`.
//!
//! For `B(z) = sum_k b_k z^-k` at `z = e^{j w}`, `w = 2 pi f` (`f` in cycles per
//! sample): `B(e^{jw}) = sum_k b_k e^{-j w k}` and its group delay
//! `tau_B = Re( sum_k k b_k e^{-jwk} / sum_k b_k e^{-jwk} )` samples (the
//! derivative of the phase; scipy.signal.group_delay uses the same identity).
//! A ratio `B/A` has delay `tau_B - tau_A`.
//!
//! Both return NaN for `f` outside `[0, 0.5]` (or NaN): the unchecked trait
//! methods built on them never alias a frequency in Hz onto the unit circle.

use num_complex::Complex;
use num_traits::Float;

/// `sum_k c_k e^{-j w k}` for taps `c`, in `f64`.
pub(crate) fn poly_eval(c: &[f64], f: f64) -> Complex<f64> {
    if !in_range(f) {
        return Complex::new(f64::NAN, f64::NAN);
    }
    let w = 2.0 * core::f64::consts::PI * f;
    let mut s = Complex::new(0.0, 0.0);
    for (k, &ck) in c.iter().enumerate() {
        let kf = k as f64;
        s += Complex::new(Float::cos(w * kf), -Float::sin(w * kf)) * ck;
    }
    s
}

/// Group delay in samples of the polynomial `c` at `f`.
///
/// Exactly at a zero on the unit circle the phase jumps and the delay is
/// undefined (scipy returns 0 there); this returns the limit from below
/// (evaluated `1e-6` cycles/sample away), which is what a plot or a table of a
/// filter with zeros at Nyquist should show.
///
/// The sums are taken about the centre `m = (L - 1) / 2`
/// (`tau = m + Re(sum (k - m) c_k e^{-jw(k-m)} / sum c_k e^{-jw(k-m)})`), which
/// keeps the terms small and makes a linear-phase FIR exact to round-off even
/// deep in its stop band.
pub(crate) fn poly_group_delay(c: &[f64], f: f64) -> f64 {
    if !in_range(f) {
        return f64::NAN;
    }
    let scale: f64 = c.iter().map(|v| v.abs()).sum();
    match centred_group_delay(c, f) {
        Some((d, mag2)) if mag2 > (1e-10 * scale) * (1e-10 * scale) => d,
        _ => {
            let g = if f >= 1e-6 { f - 1e-6 } else { f + 1e-6 };
            centred_group_delay(c, g).map_or(0.0, |(d, _)| d)
        }
    }
}

/// Group delay and `|B|^2` at `f`, or `None` where `B = 0` exactly.
fn centred_group_delay(c: &[f64], f: f64) -> Option<(f64, f64)> {
    let w = 2.0 * core::f64::consts::PI * f;
    let m = (c.len() as f64 - 1.0) / 2.0;
    let mut s = Complex::new(0.0, 0.0);
    let mut ds = Complex::new(0.0, 0.0);
    for (k, &ck) in c.iter().enumerate() {
        let d = k as f64 - m;
        let e = Complex::new(Float::cos(w * d), -Float::sin(w * d));
        s += e * ck;
        ds += e * (ck * d);
    }
    let n = s.norm_sqr();
    if n <= f64::MIN_POSITIVE {
        return None;
    }
    Some((m + (ds * s.conj()).re / n, n))
}

/// `f` in `[0, 0.5]` cycles per sample.
pub(crate) fn in_range(f: f64) -> bool {
    (0.0..=0.5).contains(&f)
}
