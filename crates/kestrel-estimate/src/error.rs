//! The error type of the estimation crate.

/// Which input of a filter operation was rejected.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum Quantity {
    /// The time step `dt`.
    TimeStep,
    /// The measurement vector `z`.
    Measurement,
    /// The measurement noise covariance `R`.
    MeasurementNoise,
    /// The measurement Jacobian `H`.
    MeasurementJacobian,
    /// The predicted measurement `h(x)` or the residual.
    PredictedMeasurement,
    /// The transition matrix `Phi`.
    Transition,
    /// The discrete process noise `Q`.
    ProcessNoise,
    /// The propagated state or covariance.
    PropagatedState,
    /// The state covariance `P`.
    Covariance,
    /// The state vector `x`.
    State,
    /// The updated state or covariance.
    UpdatedState,
    /// The reset Jacobian of an error-state injection.
    ResetJacobian,
}

impl core::fmt::Display for Quantity {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            Quantity::TimeStep => "time step dt",
            Quantity::Measurement => "measurement z",
            Quantity::MeasurementNoise => "measurement noise R",
            Quantity::MeasurementJacobian => "measurement Jacobian H",
            Quantity::PredictedMeasurement => "predicted measurement / residual",
            Quantity::Transition => "transition matrix Phi",
            Quantity::ProcessNoise => "process noise Q",
            Quantity::PropagatedState => "propagated state or covariance",
            Quantity::Covariance => "state covariance P",
            Quantity::State => "state x",
            Quantity::UpdatedState => "updated state or covariance",
            Quantity::ResetJacobian => "reset Jacobian",
        })
    }
}

/// Everything that can go wrong in `kestrel-estimate`.
///
/// Every fallible filter operation leaves the filter exactly as it was when it
/// returns one of these.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum EstimateError {
    /// An input or intermediate result contained NaN or an infinity.
    #[error("{what} is not finite (NaN or infinity)")]
    NonFinite {
        /// The offending quantity.
        what: Quantity,
    },
    /// The innovation covariance `S = H P H^T + R` has no Cholesky factor.
    #[error("innovation covariance S = H P H^T + R is not positive definite (Cholesky failed)")]
    InnovationNotPositiveDefinite,
    /// A matrix that must be symmetric positive (semi-)definite is not.
    #[error("{what} is not symmetric positive definite")]
    NotPositiveDefinite {
        /// The offending quantity.
        what: Quantity,
    },
    /// The time step is negative.
    #[error("time step dt = {dt} must be finite and >= 0")]
    NegativeTimeStep {
        /// The rejected step, in the model's time unit.
        dt: f64,
    },
    /// A configuration value is outside its allowed range.
    #[error("invalid parameter {name} = {value}: expected {expected}")]
    InvalidParameter {
        /// Parameter name.
        name: &'static str,
        /// The rejected value.
        value: f64,
        /// The allowed range, in words.
        expected: &'static str,
    },
    /// Matrices handed to a function have incompatible sizes.
    #[error("dimension mismatch for {what}: expected {expected}, got {got}")]
    DimensionMismatch {
        /// What was being sized.
        what: &'static str,
        /// Expected size.
        expected: usize,
        /// Size received.
        got: usize,
    },
}
