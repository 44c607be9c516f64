//! A bank of identical filters over `C` channels (the 6-axis IMU case).

use crate::{Real, SignalFilter};

/// One filter per channel; `[T; C]` in, `[T; C]` out.
#[derive(Debug, Clone, PartialEq)]
pub struct Bank<F, const C: usize> {
    channels: [F; C],
}

impl<F, const C: usize> Bank<F, C> {
    /// A bank from one filter per channel.
    pub fn from_channels(channels: [F; C]) -> Self {
        Self { channels }
    }

    /// A bank running copies of `prototype` on every channel.
    pub fn new(prototype: F) -> Self
    where
        F: Clone,
    {
        Self {
            channels: core::array::from_fn(|_| prototype.clone()),
        }
    }

    /// The per-channel filters.
    pub fn channels(&self) -> &[F; C] {
        &self.channels
    }

    /// Filter one frame of `C` samples.
    pub fn process<T: Real>(&mut self, x: [T; C]) -> [T; C]
    where
        F: SignalFilter<T>,
    {
        let mut y = x;
        for (c, v) in self.channels.iter_mut().zip(y.iter_mut()) {
            *v = c.process(*v);
        }
        y
    }

    /// Filter frames in place (frame-major, as an IMU log is stored).
    pub fn process_frames<T: Real>(&mut self, frames: &mut [[T; C]])
    where
        F: SignalFilter<T>,
    {
        for fr in frames {
            *fr = self.process(*fr);
        }
    }

    /// Reset every channel.
    pub fn reset<T: Real>(&mut self)
    where
        F: SignalFilter<T>,
    {
        for c in &mut self.channels {
            c.reset();
        }
    }

    /// Settle every channel to its own constant input.
    pub fn settle<T: Real>(&mut self, x0: [T; C])
    where
        F: SignalFilter<T>,
    {
        for (c, v) in self.channels.iter_mut().zip(x0) {
            c.settle(v);
        }
    }
}
