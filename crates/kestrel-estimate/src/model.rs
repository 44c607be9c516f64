//! The model traits users implement, and ready-made linear models.
//!
//! # Symbols
//! | symbol | meaning | shape |
//! |---|---|---|
//! | `x` | state (or error state) | `N` |
//! | `Phi` | discrete transition matrix, the Jacobian of `propagate` at `x` | `N x N` |
//! | `Q` | discrete process noise covariance over `dt` | `N x N` |
//! | `z` | measurement | `M` |
//! | `h(x)` | predicted measurement | `M` |
//! | `H` | measurement Jacobian `dh/dx` | `M x N` |
//! | `R` | measurement noise covariance | `M x M` |
//!
//! A model that depends on an input (an IMU sample, a nominal trajectory, a
//! control) holds it as data: build or refresh the model value before each call.
//! That keeps the traits free of input type parameters.
//!
//! Implementing both traits for a user system (a falling body with a known
//! drag coefficient, observed by its height squared):
//!
//! ```
//! use kestrel_estimate::nalgebra::{Matrix1, Matrix1x2, Matrix2, Vector1, Vector2};
//! use kestrel_estimate::{Estimator, KalmanFilter, MeasurementModel, ProcessModel};
//!
//! /// State [height (m), vertical speed (m/s)]; dv/dt = -g - c v, Euler step.
//! struct Falling { c: f64 }
//!
//! impl ProcessModel<f64, 2> for Falling {
//!     fn propagate(&self, x: &Vector2<f64>, dt: f64) -> Vector2<f64> {
//!         Vector2::new(x[0] + x[1] * dt, x[1] + (-9.81 - self.c * x[1]) * dt)
//!     }
//!     fn transition(&self, _x: &Vector2<f64>, dt: f64) -> Matrix2<f64> {
//!         Matrix2::new(1.0, dt, 0.0, 1.0 - self.c * dt)
//!     }
//!     fn noise(&self, _x: &Vector2<f64>, dt: f64) -> Matrix2<f64> {
//!         Matrix2::new(0.0, 0.0, 0.0, 0.01 * dt)
//!     }
//! }
//!
//! /// z = h^2 with 1 m^2 noise.
//! struct HeightSquared;
//!
//! impl MeasurementModel<f64, 2, 1> for HeightSquared {
//!     fn predict(&self, x: &Vector2<f64>) -> Vector1<f64> { Vector1::new(x[0] * x[0]) }
//!     fn jacobian(&self, x: &Vector2<f64>) -> Matrix1x2<f64> { Matrix1x2::new(2.0 * x[0], 0.0) }
//!     fn noise(&self, _x: &Vector2<f64>) -> Matrix1<f64> { Matrix1::new(1.0) }
//! }
//!
//! let mut ekf = KalmanFilter::new(Vector2::new(100.0, 0.0), Matrix2::identity())?;
//! ekf.predict(&Falling { c: 0.1 }, 0.1)?;
//! let report = ekf.update(&HeightSquared, &Vector1::new(99.9 * 99.9))?;
//! assert!(report.accepted && (ekf.state()[0] - 99.9).abs() < 0.1);
//! # Ok::<(), kestrel_estimate::EstimateError>(())
//! ```

use nalgebra::{RealField, SMatrix, SVector};

use crate::backend::Backend;

/// A discrete-time process (motion) model with `N` states.
///
/// Only [`transition`](Self::transition) and [`noise`](Self::noise) are required;
/// the mean propagation defaults to the linear `Phi x`, and the covariance
/// propagation to the dense `Phi P Phi^T + Q` computed by the filter's backend.
pub trait ProcessModel<T: RealField + Copy, const N: usize> {
    /// Propagate the mean over `dt` (default: `Phi x`).
    fn propagate(&self, x: &SVector<T, N>, dt: T) -> SVector<T, N> {
        self.transition(x, dt) * x
    }

    /// Transition matrix `Phi`: the Jacobian of [`propagate`](Self::propagate) at `x`.
    fn transition(&self, x: &SVector<T, N>, dt: T) -> SMatrix<T, N, N>;

    /// Discrete process noise covariance `Q` accumulated over `dt`.
    fn noise(&self, x: &SVector<T, N>, dt: T) -> SMatrix<T, N, N>;

    /// Covariance propagation `P <- Phi P Phi^T + Q`, evaluated at the prior `x`.
    /// Only the lower triangle (diagonal included) of the result is used: the
    /// filter mirrors it over the upper one ([`Backend::propagate`]); the
    /// upper triangle may be left as it was, but must stay finite.
    ///
    /// The default calls the backend's dense kernel. Override it when the model
    /// knows a structure (zero or diagonal blocks of `Phi`) that does better; the
    /// dense default is the reference such an override must be tested against.
    fn propagate_covariance<B: Backend<T>>(
        &self,
        backend: &mut B,
        p: &mut SMatrix<T, N, N>,
        x: &SVector<T, N>,
        dt: T,
    ) {
        let phi = self.transition(x, dt);
        let q = self.noise(x, dt);
        backend.propagate(p, &phi, &q);
    }
}

/// A measurement model mapping `N` states to `M` measurements.
pub trait MeasurementModel<T: RealField + Copy, const N: usize, const M: usize> {
    /// Predicted measurement `h(x)`.
    fn predict(&self, x: &SVector<T, N>) -> SVector<T, M>;

    /// Jacobian `H = dh/dx` at `x`.
    fn jacobian(&self, x: &SVector<T, N>) -> SMatrix<T, M, N>;

    /// Measurement noise covariance `R` (may depend on `x`).
    fn noise(&self, x: &SVector<T, N>) -> SMatrix<T, M, M>;

    /// Residual `z - zhat`; override for angles (wrap to `(-pi, pi]`) or manifolds.
    fn residual(&self, z: &SVector<T, M>, zhat: &SVector<T, M>) -> SVector<T, M> {
        z - zhat
    }
}

/// A time-invariant linear process `x_k = Phi x_{k-1} + w`, `w ~ N(0, Q)`,
/// with `Phi` and `Q` given for one fixed step (the `dt` argument is ignored).
#[derive(Debug, Clone, PartialEq)]
pub struct LinearProcess<T: RealField + Copy, const N: usize> {
    /// Transition matrix.
    pub phi: SMatrix<T, N, N>,
    /// Process noise covariance per step.
    pub q: SMatrix<T, N, N>,
}

impl<T: RealField + Copy, const N: usize> ProcessModel<T, N> for LinearProcess<T, N> {
    fn transition(&self, _x: &SVector<T, N>, _dt: T) -> SMatrix<T, N, N> {
        self.phi
    }
    fn noise(&self, _x: &SVector<T, N>, _dt: T) -> SMatrix<T, N, N> {
        self.q
    }
    fn propagate(&self, x: &SVector<T, N>, _dt: T) -> SVector<T, N> {
        crate::simd_backend::mat_vec(&self.phi, x)
    }
    /// The backend's kernel on the model's own `Phi` and `Q` (no copies).
    fn propagate_covariance<B: Backend<T>>(
        &self,
        backend: &mut B,
        p: &mut SMatrix<T, N, N>,
        _x: &SVector<T, N>,
        _dt: T,
    ) {
        backend.propagate(p, &self.phi, &self.q);
    }
}

/// A linear measurement `z = H x + v`, `v ~ N(0, R)`.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearMeasurement<T: RealField + Copy, const N: usize, const M: usize> {
    /// Measurement matrix.
    pub h: SMatrix<T, M, N>,
    /// Measurement noise covariance.
    pub r: SMatrix<T, M, M>,
}

impl<T: RealField + Copy, const N: usize, const M: usize> MeasurementModel<T, N, M>
    for LinearMeasurement<T, N, M>
{
    fn predict(&self, x: &SVector<T, N>) -> SVector<T, M> {
        crate::simd_backend::mat_vec(&self.h, x)
    }
    fn jacobian(&self, _x: &SVector<T, N>) -> SMatrix<T, M, N> {
        self.h
    }
    fn noise(&self, _x: &SVector<T, N>) -> SMatrix<T, M, M> {
        self.r
    }
}

/// The white-noise-acceleration ("constant velocity") model along `N / 2` axes,
/// state ordered `[p_1..p_D, v_1..v_D]` with `D = N / 2`.
///
/// Discrete noise from the continuous acceleration noise density `q` (units^2/s^3)
/// per axis: `Q = q [[dt^3/3, dt^2/2], [dt^2/2, dt]]` (Bar-Shalom, Li &
/// Kirubarajan 2001, eq. 6.2.2-12). `Phi = [[I, dt I], [0, I]]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConstantVelocity<T, const N: usize> {
    accel_psd: T,
}

impl<T: RealField + Copy, const N: usize> ConstantVelocity<T, N> {
    /// A constant-velocity model with acceleration noise density `accel_psd`.
    ///
    /// `N` must be even and positive (checked at compile time).
    pub fn new(accel_psd: T) -> Self {
        const {
            assert!(
                N > 0 && N.is_multiple_of(2),
                "ConstantVelocity needs an even N"
            )
        };
        Self { accel_psd }
    }

    /// The continuous acceleration noise density per axis.
    pub fn accel_psd(&self) -> T {
        self.accel_psd
    }
}

impl<T: RealField + Copy, const N: usize> ProcessModel<T, N> for ConstantVelocity<T, N> {
    fn transition(&self, _x: &SVector<T, N>, dt: T) -> SMatrix<T, N, N> {
        let d = N / 2;
        let mut phi = SMatrix::<T, N, N>::identity();
        for i in 0..d {
            phi[(i, i + d)] = dt;
        }
        phi
    }
    fn noise(&self, _x: &SVector<T, N>, dt: T) -> SMatrix<T, N, N> {
        let d = N / 2;
        let mut q = SMatrix::<T, N, N>::zeros();
        let two = T::one() + T::one();
        let three = two + T::one();
        let dt2 = dt * dt;
        for i in 0..d {
            q[(i, i)] = self.accel_psd * dt2 * dt / three;
            q[(i, i + d)] = self.accel_psd * dt2 / two;
            q[(i + d, i)] = self.accel_psd * dt2 / two;
            q[(i + d, i + d)] = self.accel_psd * dt;
        }
        q
    }
}
