//! The scalar trait the filters are generic over (`f32`, `f64`).

use core::fmt::Debug;
use num_traits::{Float, FloatConst};

/// A real floating-point sample type: implemented for `f32` and `f64`, and
/// sealed (no other type can implement it): the filters rely on
/// [`as_f64`](Real::as_f64) being exact and on IEEE arithmetic, which only
/// these two guarantee. Code generic over the sample type uses it as a bound:
///
/// ```
/// use kestrel_signal::{Real, SignalFilter, design::{butter, BandType}};
///
/// /// Mean of a filter's output over a block, in either precision.
/// fn mean_output<T: Real>(f: &mut dyn SignalFilter<T>, xs: &[T]) -> f64 {
///     xs.iter().map(|&x| f.process(x).as_f64()).sum::<f64>() / xs.len() as f64
/// }
///
/// let d = butter(2, &[5.0], BandType::Lowpass, 100.0)?;
/// let (mut lp32, mut lp64) = (d.into_filter::<f32>(), d.into_filter::<f64>());
/// lp32.settle(1.0);
/// lp64.settle(1.0);
/// assert!((mean_output(&mut lp32, &[1.0f32; 50]) - 1.0).abs() < 1e-6);
/// assert!((mean_output(&mut lp64, &[1.0f64; 50]) - 1.0).abs() < 1e-12);
/// assert_eq!(<f32 as Real>::from_f64(0.1), 0.1f32);
/// # Ok::<(), kestrel_signal::SignalError>(())
/// ```
pub trait Real:
    Float + FloatConst + Debug + Default + Send + Sync + 'static + private::Sealed
{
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

mod private {
    /// Seals [`super::Real`]: implemented for `f32` and `f64` only.
    pub trait Sealed {}
    impl Sealed for f32 {}
    impl Sealed for f64 {}
}
