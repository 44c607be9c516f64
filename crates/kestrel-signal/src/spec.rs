//! The one textual prefilter spec used across the project (CLI, configs,
//! reports).
//!
//! | spec | filter |
//! |---|---|
//! | `none` | identity |
//! | `ma:LEN` | moving average over `LEN` samples |
//! | `ema:CUTOFF_HZ` | first-order exponential smoothing |
//! | `fir:TAPS:CUTOFF_HZ[:WINDOW]` | window-method FIR low-pass (default window `hamming`) |
//! | `butter:ORDER:CUTOFF_HZ` | Butterworth low-pass |
//! | `cheby1:ORDER:RIPPLE_DB:CUTOFF_HZ` | Chebyshev type I low-pass |
//! | `bessel:ORDER:CUTOFF_HZ` | Bessel (phase-normalised) low-pass |

use alloc::boxed::Box;
use alloc::format;
use alloc::string::{String, ToString};
use alloc::vec::Vec;
use core::fmt;
use core::str::FromStr;

use crate::design::{BandType, Window, bessel, butter, cheby1, firwin};
use crate::error::SignalError;
use crate::{Ema, Identity, MovingAverage, Real, SignalFilter};

/// The accepted grammar, for error messages and help texts.
pub const SPEC_GRAMMAR: &str = "none, ma:LEN, ema:CUTOFF_HZ, fir:TAPS:CUTOFF_HZ[:WINDOW], \
butter:ORDER:CUTOFF_HZ, cheby1:ORDER:RIPPLE_DB:CUTOFF_HZ, bessel:ORDER:CUTOFF_HZ";

/// A parsed prefilter spec (low-pass designs; the sample rate comes at build time).
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum PrefilterSpec {
    /// No filtering.
    None,
    /// Moving average over `len` samples.
    MovingAverage {
        /// Window length in samples.
        len: usize,
    },
    /// Exponential smoothing.
    Ema {
        /// Cutoff, Hz.
        cutoff_hz: f64,
    },
    /// Window-method FIR low-pass.
    Fir {
        /// Number of taps.
        taps: usize,
        /// Cutoff, Hz.
        cutoff_hz: f64,
        /// Window.
        window: Window,
    },
    /// Butterworth low-pass.
    Butter {
        /// Order.
        order: usize,
        /// Cutoff, Hz.
        cutoff_hz: f64,
    },
    /// Chebyshev type I low-pass.
    Cheby1 {
        /// Order.
        order: usize,
        /// Pass-band ripple, dB.
        ripple_db: f64,
        /// Cutoff, Hz.
        cutoff_hz: f64,
    },
    /// Bessel (phase-normalised) low-pass.
    Bessel {
        /// Order.
        order: usize,
        /// Cutoff, Hz.
        cutoff_hz: f64,
    },
}

/// `s` for an error message: at most `n` characters (then `...`), control
/// characters (line breaks included) shown as `?`, so that the message
/// stays one line however the spec was mangled.
fn one_line(s: &str, n: usize) -> String {
    let mut out: String = s
        .chars()
        .take(n)
        .map(|c| if c.is_control() { '?' } else { c })
        .collect();
    if s.chars().nth(n).is_some() {
        out.push_str("...");
    }
    out
}

fn bad(spec: &str, reason: impl Into<String>) -> SignalError {
    SignalError::BadSpec {
        spec: one_line(spec, 60),
        reason: one_line(&reason.into(), 200),
        expected: SPEC_GRAMMAR,
    }
}

fn num<V: FromStr>(spec: &str, field: &str, what: &str) -> Result<V, SignalError> {
    field
        .parse()
        .map_err(|_| bad(spec, format!("{what} '{field}' is not a valid number")))
}

impl PrefilterSpec {
    /// Parse a spec such as `butter:4:10` (case-insensitive family name).
    pub fn parse(spec: &str) -> Result<Self, SignalError> {
        let s = spec.trim();
        let parts: Vec<&str> = s.split(':').collect();
        let family = parts[0].to_ascii_lowercase();
        let args = &parts[1..];
        let arity = |n: &[usize], form: &str| -> Result<(), SignalError> {
            if n.contains(&args.len()) {
                Ok(())
            } else {
                Err(bad(spec, format!("'{family}' takes the form {form}")))
            }
        };
        let parsed = match family.as_str() {
            "none" | "" => {
                arity(&[0], "none")?;
                PrefilterSpec::None
            }
            "ma" => {
                arity(&[1], "ma:LEN")?;
                PrefilterSpec::MovingAverage {
                    len: num(spec, args[0], "LEN")?,
                }
            }
            "ema" => {
                arity(&[1], "ema:CUTOFF_HZ")?;
                PrefilterSpec::Ema {
                    cutoff_hz: num(spec, args[0], "CUTOFF_HZ")?,
                }
            }
            "fir" => {
                arity(&[2, 3], "fir:TAPS:CUTOFF_HZ[:WINDOW]")?;
                PrefilterSpec::Fir {
                    taps: num(spec, args[0], "TAPS")?,
                    cutoff_hz: num(spec, args[1], "CUTOFF_HZ")?,
                    window: match args.get(2) {
                        Some(w) => Window::parse(w).map_err(|e| bad(spec, e.to_string()))?,
                        None => Window::Hamming,
                    },
                }
            }
            "butter" => {
                arity(&[2], "butter:ORDER:CUTOFF_HZ")?;
                PrefilterSpec::Butter {
                    order: num(spec, args[0], "ORDER")?,
                    cutoff_hz: num(spec, args[1], "CUTOFF_HZ")?,
                }
            }
            "cheby1" => {
                arity(&[3], "cheby1:ORDER:RIPPLE_DB:CUTOFF_HZ")?;
                PrefilterSpec::Cheby1 {
                    order: num(spec, args[0], "ORDER")?,
                    ripple_db: num(spec, args[1], "RIPPLE_DB")?,
                    cutoff_hz: num(spec, args[2], "CUTOFF_HZ")?,
                }
            }
            "bessel" => {
                arity(&[2], "bessel:ORDER:CUTOFF_HZ")?;
                PrefilterSpec::Bessel {
                    order: num(spec, args[0], "ORDER")?,
                    cutoff_hz: num(spec, args[1], "CUTOFF_HZ")?,
                }
            }
            other => return Err(bad(spec, format!("unknown family '{other}'"))),
        };
        Ok(parsed)
    }

    /// Build the streaming filter at sample rate `fs` (Hz), validating the
    /// parameters against it (e.g. the cutoff must lie inside (0, fs/2)).
    pub fn build<T: Real>(&self, fs: f64) -> Result<Box<dyn SignalFilter<T> + Send>, SignalError> {
        let lp = BandType::Lowpass;
        Ok(match *self {
            PrefilterSpec::None => Box::new(Identity),
            PrefilterSpec::MovingAverage { len } => Box::new(MovingAverage::<T>::new(len)?),
            PrefilterSpec::Ema { cutoff_hz } => Box::new(Ema::<T>::from_cutoff(cutoff_hz, fs)?),
            PrefilterSpec::Fir {
                taps,
                cutoff_hz,
                window,
            } => Box::new(firwin(taps, &[cutoff_hz], lp, window, fs)?.into_filter::<T>()),
            PrefilterSpec::Butter { order, cutoff_hz } => {
                Box::new(butter(order, &[cutoff_hz], lp, fs)?.into_filter::<T>())
            }
            PrefilterSpec::Cheby1 {
                order,
                ripple_db,
                cutoff_hz,
            } => Box::new(cheby1(order, ripple_db, &[cutoff_hz], lp, fs)?.into_filter::<T>()),
            PrefilterSpec::Bessel { order, cutoff_hz } => {
                Box::new(bessel(order, &[cutoff_hz], lp, fs)?.into_filter::<T>())
            }
        })
    }

    /// The nominal cutoff in Hz (`None` for `none` and `ma`).
    pub fn cutoff_hz(&self) -> Option<f64> {
        match *self {
            PrefilterSpec::None | PrefilterSpec::MovingAverage { .. } => None,
            PrefilterSpec::Ema { cutoff_hz }
            | PrefilterSpec::Fir { cutoff_hz, .. }
            | PrefilterSpec::Butter { cutoff_hz, .. }
            | PrefilterSpec::Cheby1 { cutoff_hz, .. }
            | PrefilterSpec::Bessel { cutoff_hz, .. } => Some(cutoff_hz),
        }
    }
}

impl FromStr for PrefilterSpec {
    type Err = SignalError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::parse(s)
    }
}

impl fmt::Display for PrefilterSpec {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PrefilterSpec::None => write!(f, "none"),
            PrefilterSpec::MovingAverage { len } => write!(f, "ma:{len}"),
            PrefilterSpec::Ema { cutoff_hz } => write!(f, "ema:{cutoff_hz}"),
            PrefilterSpec::Fir {
                taps,
                cutoff_hz,
                window,
            } => write!(f, "fir:{taps}:{cutoff_hz}:{}", window.name()),
            PrefilterSpec::Butter { order, cutoff_hz } => write!(f, "butter:{order}:{cutoff_hz}"),
            PrefilterSpec::Cheby1 {
                order,
                ripple_db,
                cutoff_hz,
            } => write!(f, "cheby1:{order}:{ripple_db}:{cutoff_hz}"),
            PrefilterSpec::Bessel { order, cutoff_hz } => write!(f, "bessel:{order}:{cutoff_hz}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A spec with line breaks or of any length gives a one-line error
    /// (found by tests/fuzz_inputs.rs: the spec was echoed verbatim).
    #[test]
    fn errors_stay_on_one_line() {
        let long = "x".repeat(10_000);
        for spec in ["none\nnone", "no\rne", "ma:\n3", long.as_str()] {
            let e = PrefilterSpec::parse(spec).expect_err("not a spec");
            let m = e.to_string();
            assert!(!m.contains(['\n', '\r']), "{m:?}");
            assert!(m.len() < 1000, "{} bytes", m.len());
        }
    }
}
