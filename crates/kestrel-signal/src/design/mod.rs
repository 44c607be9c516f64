//! Filter design with scipy.signal's algorithms.
//!
//! IIR: analog prototype (zeros, poles, gain) -> frequency transform with
//! pre-warping -> bilinear transform -> second-order sections with scipy's
//! `nearest` pairing (`zpk2sos`). Every step follows scipy 1.17
//! (`buttap`, `cheb1ap`, `besselap`, `lp2lp_zpk`, `lp2hp_zpk`, `lp2bp_zpk`,
//! `lp2bs_zpk`, `bilinear_zpk`, `zpk2sos`), so the sections agree with scipy's
//! to round-off (the golden tests check 1e-10).
//!
//! FIR: the window method (`firwin`) with rectangular, Hann, Hamming, Blackman
//! and Kaiser windows, and the moving average.
//!
//! Frequencies are in Hz with the sample rate `fs` given; every constructor
//! checks its parameters and names the one that is wrong.

mod fir;
mod iir;
mod zpk;

pub use fir::{FirDesign, Window, firwin, kaiser_beta, moving_average, window};
pub use iir::{BandType, IirDesign, IirFamily, bessel, butter, cheby1, iir_design};
pub use zpk::{Zpk, zpk_to_sos};
