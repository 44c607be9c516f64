//! The error type of the navigation crate.

use std::path::PathBuf;

/// Everything that can go wrong in `kestrel-nav`.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum NavError {
    /// A malformed line in an input file.
    #[error("{}:{line}: {message}", path.display())]
    Parse {
        /// File.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// An input file cannot be read.
    #[error("cannot read {}: {source}", path.display())]
    Io {
        /// File.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The data cannot be used (too short, no GNSS near the start, ...).
    #[error("{0}")]
    Data(String),
    /// An invalid configuration value.
    #[error("invalid {name}: {message}")]
    Config {
        /// Parameter.
        name: &'static str,
        /// What is wrong and what is allowed.
        message: String,
    },
    /// The estimator rejected an operation.
    #[error("filter error at t = {t:.3} s: {source}")]
    Filter {
        /// Time of the failed operation.
        t: f64,
        /// The estimator's error.
        source: kestrel_estimate::EstimateError,
    },
    /// A prefilter design failed.
    #[error("prefilter: {0}")]
    Signal(#[from] kestrel_signal::SignalError),
}

/// `Ok` when `v` is finite and positive, else a [`NavError::Config`] naming
/// the parameter.
pub(crate) fn positive(name: &'static str, v: f64) -> Result<(), NavError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(NavError::Config {
            name,
            message: format!("{v}: expected a finite value > 0"),
        })
    }
}
