//! The error type of the signal crate.

use alloc::string::String;

/// Everything that can go wrong in `kestrel-signal`.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SignalError {
    /// A design parameter is outside its allowed range.
    #[error("invalid {name} = {value}: expected {expected}")]
    InvalidParameter {
        /// Parameter name (`order`, `cutoff`, `taps`, ...).
        name: &'static str,
        /// The rejected value, as given.
        value: String,
        /// The allowed range, in words.
        expected: String,
    },
    /// A textual prefilter spec could not be parsed.
    #[error("bad prefilter spec '{spec}': {reason}; expected one of {expected}")]
    BadSpec {
        /// The spec as given.
        spec: String,
        /// What is wrong with it.
        reason: String,
        /// The accepted grammar.
        expected: &'static str,
    },
    /// Input data cannot be filtered (too short, not finite, ...).
    #[error("invalid input: {0}")]
    InvalidInput(String),
}

/// Shorthand for an [`SignalError::InvalidParameter`].
pub(crate) fn invalid(
    name: &'static str,
    value: impl core::fmt::Display,
    expected: impl core::fmt::Display,
) -> SignalError {
    use alloc::string::ToString;
    SignalError::InvalidParameter {
        name,
        value: value.to_string(),
        expected: expected.to_string(),
    }
}
