//! Simulation for kestrel: trajectories from motion definitions, error-free
//! IMU output by inverse mechanization, sensor and GNSS simulation, the
//! built-in scenarios, seeded Monte Carlo in parallel, and the experiments of
//! the source paper plus the prefilter study. Built-in platforms beside the
//! paper's: `pedestrian`, `ugv`, `slow-rover` (consumer MEMS, GNSS every 3 s
//! with 2 m noise, filter start-up `auto`); `axes` writes the IMU file in a
//! sensor mounting other than the body frame.
//!
//! ```
//! use kestrel_sim::scenario::Scenario;
//! let s = Scenario::built_in("static")?;
//! let data = s.simulate(1, Some(2.0))?;
//! assert_eq!(data.imu.len(), data.truth.len());
//! # Ok::<(), kestrel_sim::SimError>(())
//! ```
//!
//! Bounds reached by the error-free round trip (mechanizing the inverse
//! mechanization's output from the true initial state): see
//! `tests/round_trip.rs` (80 s `paper-uav`, 10 min `paper-vehicle`).

pub mod axes;
pub mod constraint_study;
pub mod experiments;
pub mod faults;
pub mod inverse;
pub mod monte_carlo;
pub mod motion;
pub mod scenario;
pub mod sensors;

/// Everything that can go wrong in `kestrel-sim`.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    /// An invalid motion definition.
    #[error("motion: {0}")]
    Motion(String),
    /// An invalid scenario file.
    #[error("scenario: {0}")]
    Scenario(String),
    /// A scenario name that is not built in.
    #[error("{0}")]
    UnknownScenario(String),
    /// A prefilter or design error.
    #[error("prefilter: {0}")]
    Signal(#[from] kestrel_signal::SignalError),
    /// A navigation error.
    #[error(transparent)]
    Nav(#[from] kestrel_nav::NavError),
}
