//! The scalar trait the filters are generic over (`f32`, `f64`).

use core::fmt::Debug;
use num_traits::{Float, FloatConst};

/// A real floating-point sample type: implemented for `f32` and `f64`.
///
/// Designs are computed in `f64` and converted with [`Real::from_f64`].
pub trait Real: Float + FloatConst + Debug + Default + Send + Sync + 'static {
    /// Convert from `f64` (rounding for `f32`).
    fn from_f64(v: f64) -> Self;
    /// Convert to `f64` (exact).
    fn as_f64(self) -> f64;
}

impl Real for f64 {
    fn from_f64(v: f64) -> Self {
        v
    }
    fn as_f64(self) -> f64 {
        self
    }
}

impl Real for f32 {
    fn from_f64(v: f64) -> Self {
        v as f32
    }
    fn as_f64(self) -> f64 {
        f64::from(self)
    }
}
