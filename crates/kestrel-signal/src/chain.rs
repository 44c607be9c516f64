//! Cascades of filters: [`Chain`] (run-time, boxed) and [`Cascade`] (static).

use alloc::boxed::Box;
use alloc::vec::Vec;

use num_complex::Complex;

use crate::{Real, SignalFilter};

/// A run-time cascade: the output of each stage feeds the next. The response
/// is the product, the group delay the sum of the stages'.
pub struct Chain<T> {
    stages: Vec<Box<dyn SignalFilter<T> + Send>>,
}

impl<T: Real> core::fmt::Debug for Chain<T> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Chain")
            .field("stages", &self.stages.len())
            .finish()
    }
}

impl<T: Real> Chain<T> {
    /// An empty chain (the identity).
    pub fn new() -> Self {
        Self { stages: Vec::new() }
    }

    /// Append a stage (builder style).
    pub fn then(mut self, stage: impl SignalFilter<T> + Send + 'static) -> Self {
        self.stages.push(Box::new(stage));
        self
    }

    /// Append a boxed stage.
    pub fn push(&mut self, stage: Box<dyn SignalFilter<T> + Send>) {
        self.stages.push(stage);
    }

    /// Number of stages.
    pub fn len(&self) -> usize {
        self.stages.len()
    }

    /// True when there are no stages.
    pub fn is_empty(&self) -> bool {
        self.stages.is_empty()
    }
}

impl<T: Real> Default for Chain<T> {
    fn default() -> Self {
        Self::new()
    }
}

impl<T: Real> SignalFilter<T> for Chain<T> {
    fn process(&mut self, x: T) -> T {
        self.stages.iter_mut().fold(x, |y, s| s.process(y))
    }
    fn process_block(&mut self, xs: &mut [T]) {
        for s in &mut self.stages {
            s.process_block(xs);
        }
    }
    fn reset(&mut self) {
        for s in &mut self.stages {
            s.reset();
        }
    }
    fn settle(&mut self, x0: T) {
        let mut x = x0;
        for s in &mut self.stages {
            s.settle(x);
            x = s.dc_gain() * x;
        }
    }
    fn frequency_response(&self, f: T) -> Complex<T> {
        if !crate::response::in_range(f.as_f64()) {
            // Also for an empty chain: never an aliased value.
            return Complex::new(T::nan(), T::nan());
        }
        self.stages
            .iter()
            .fold(Complex::new(T::one(), T::zero()), |h, s| {
                h * s.frequency_response(f)
            })
    }
    fn group_delay(&self, f: T) -> T {
        if !crate::response::in_range(f.as_f64()) {
            return T::nan();
        }
        self.stages
            .iter()
            .fold(T::zero(), |d, s| d + s.group_delay(f))
    }
    /// The sum of the stages' orders (the degree of the product of their
    /// transfer functions); `None` if a stage does not say.
    fn order(&self) -> Option<usize> {
        self.stages
            .iter()
            .try_fold(0usize, |n, s| Some(n + s.order()?))
    }
}

/// A static two-stage cascade `B(A(x))`, allocation-free; nest for more stages.
#[derive(Debug, Clone, PartialEq)]
pub struct Cascade<A, B>(pub A, pub B);

impl<T: Real, A: SignalFilter<T>, B: SignalFilter<T>> SignalFilter<T> for Cascade<A, B> {
    fn process(&mut self, x: T) -> T {
        self.1.process(self.0.process(x))
    }
    fn process_block(&mut self, xs: &mut [T]) {
        self.0.process_block(xs);
        self.1.process_block(xs);
    }
    fn reset(&mut self) {
        self.0.reset();
        self.1.reset();
    }
    fn settle(&mut self, x0: T) {
        self.0.settle(x0);
        self.1.settle(self.0.dc_gain() * x0);
    }
    fn frequency_response(&self, f: T) -> Complex<T> {
        self.0.frequency_response(f) * self.1.frequency_response(f)
    }
    fn group_delay(&self, f: T) -> T {
        self.0.group_delay(f) + self.1.group_delay(f)
    }
    /// The sum of both stages' orders.
    fn order(&self) -> Option<usize> {
        Some(self.0.order()? + self.1.order()?)
    }
}
