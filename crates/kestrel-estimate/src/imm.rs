//! The interacting multiple model estimator (IMM): `R` estimators of the
//! same state, each with its own motion model, mixed by a Markov chain of
//! mode switches (Blom & Bar-Shalom 1988; Bar-Shalom, Li & Kirubarajan 2001,
//! sec. 11.6.6).
//!
//! # Symbols
//! `mu_i` probability of mode `i`; `p_ij` probability of a switch from mode
//! `i` to mode `j` in one prediction (rows sum to one); `c_j = sum_i p_ij mu_i`
//! the predicted mode probability; `mu_i|j = p_ij mu_i / c_j` the mixing
//! weights; `x_i, P_i` mode `i`'s estimate; `L_j` mode `j`'s measurement
//! likelihood.
//!
//! One cycle:
//! 1. mixing, at each prediction: `x0_j = sum_i mu_i|j x_i`,
//!    `P0_j = sum_i mu_i|j (P_i + (x_i - x0_j)(x_i - x0_j)^T)`; each mode
//!    restarts from `(x0_j, P0_j)` and predicts with its own model;
//!    `mu <- c`;
//! 2. at each update every mode updates with the same measurement;
//!    `mu_j <- L_j mu_j / sum_k L_k mu_k` (in logarithms);
//! 3. the output is the moment-matched mixture `x = sum mu_j x_j`,
//!    `P = sum mu_j (P_j + (x_j - x)(x_j - x)^T)`.
//!
//! The modes are any one [`Estimator`] type (KF, UKF, square-root, ...);
//! their models come per call as a [`ModeModels`] value: a tuple of
//! different [`ProcessModel`]s, an array of one type, or [`SameModel`]. As
//! an [`Estimator`] itself, [`Imm::predict`](Estimator::predict) gives every
//! mode the same model (so an IMM of identical modes is the single filter).

use nalgebra::{RealField, SMatrix, SVector};

use crate::backend::symmetrize;
use crate::common::estimator_accessors;
use crate::common::{finite, validate_covariance};
use crate::diagnostics::{Gate, GateCache, UpdateReport};
use crate::error::{EstimateError, Quantity};
use crate::estimator::Estimator;
use crate::model::{MeasurementModel, ProcessModel};

/// The motion models of an IMM's `R` modes, one per mode. Implemented for
/// tuples of up to four [`ProcessModel`]s, arrays `[P; R]` and
/// [`SameModel`]; a user type can choose models at run time:
///
/// ```
/// use kestrel_estimate::nalgebra::{Matrix2, Vector1, Matrix1, Matrix1x2, Vector2};
/// use kestrel_estimate::{
///     ConstantVelocity, EstimateError, Estimator, Imm, KalmanFilter, LinearMeasurement,
///     ModeModels,
/// };
///
/// /// Quiet and agile constant-velocity models, noise densities in a list.
/// struct Agility(Vec<ConstantVelocity<f64, 2>>);
///
/// impl ModeModels<f64, 2, 2> for Agility {
///     fn predict_mode<E: Estimator<f64, 2>>(
///         &self, mode: usize, filter: &mut E, dt: f64,
///     ) -> Result<(), EstimateError> {
///         filter.predict(&self.0[mode], dt)
///     }
/// }
///
/// let kf = KalmanFilter::new(Vector2::zeros(), Matrix2::identity())?;
/// let mut imm = Imm::new([kf.clone(), kf], [0.9, 0.1], [[0.95, 0.05], [0.05, 0.95]])?;
/// let models = Agility(vec![ConstantVelocity::new(0.01), ConstantVelocity::new(10.0)]);
/// let gps = LinearMeasurement { h: Matrix1x2::new(1.0, 0.0), r: Matrix1::new(0.01) };
/// for k in 1..=10 {
///     imm.predict_modes(&models, 1.0)?;
///     // A jump at k = 6: the agile mode explains it better.
///     let z = if k < 6 { 0.0 } else { 20.0 };
///     imm.update(&gps, &Vector1::new(z))?;
/// }
/// assert!(imm.mode_probabilities()[1] > 0.5);
/// # Ok::<(), EstimateError>(())
/// ```
pub trait ModeModels<T: RealField + Copy, const N: usize, const R: usize> {
    /// Predict `filter`, which runs mode `mode` (`0..R`), over `dt`.
    fn predict_mode<E: Estimator<T, N>>(
        &self,
        mode: usize,
        filter: &mut E,
        dt: T,
    ) -> Result<(), EstimateError>;
}

/// One model for every mode.
#[derive(Debug, Clone, Copy)]
pub struct SameModel<'a, P: ?Sized>(pub &'a P);

impl<T: RealField + Copy, const N: usize, const R: usize, P: ProcessModel<T, N> + ?Sized>
    ModeModels<T, N, R> for SameModel<'_, P>
{
    fn predict_mode<E: Estimator<T, N>>(
        &self,
        _mode: usize,
        filter: &mut E,
        dt: T,
    ) -> Result<(), EstimateError> {
        filter.predict(self.0, dt)
    }
}

impl<T: RealField + Copy, const N: usize, const R: usize, P: ProcessModel<T, N>> ModeModels<T, N, R>
    for [P; R]
{
    fn predict_mode<E: Estimator<T, N>>(
        &self,
        mode: usize,
        filter: &mut E,
        dt: T,
    ) -> Result<(), EstimateError> {
        filter.predict(&self[mode], dt)
    }
}

macro_rules! tuple_modes {
    ($r:literal; $($idx:tt $ty:ident),+) => {
        impl<T: RealField + Copy, const N: usize, $($ty: ProcessModel<T, N>),+>
            ModeModels<T, N, $r> for ($($ty,)+)
        {
            fn predict_mode<E: Estimator<T, N>>(
                &self,
                mode: usize,
                filter: &mut E,
                dt: T,
            ) -> Result<(), EstimateError> {
                match mode {
                    $($idx => filter.predict(&self.$idx, dt),)+
                    _ => Err(EstimateError::DimensionMismatch {
                        what: "IMM mode index",
                        expected: $r,
                        got: mode,
                    }),
                }
            }
        }
    };
}

tuple_modes!(2; 0 A, 1 B);
tuple_modes!(3; 0 A, 1 B, 2 C);
tuple_modes!(4; 0 A, 1 B, 2 C, 3 D);

/// An interacting multiple model estimator of `R` modes of one estimator
/// type `E` over `N` states. See the [module docs](self).
#[derive(Debug, Clone)]
pub struct Imm<T: RealField + Copy, const N: usize, E, const R: usize> {
    modes: [E; R],
    mu: [T; R],
    switch: [[T; R]; R],
    x: SVector<T, N>,
    p: SMatrix<T, N, N>,
    gate: Gate,
    gate_cache: GateCache,
}

fn check_probabilities<T: RealField + Copy>(
    name: &'static str,
    p: &[T],
) -> Result<(), EstimateError> {
    let mut sum = T::zero();
    for v in p {
        if !v.is_finite() || *v < T::zero() {
            return Err(EstimateError::InvalidParameter {
                name,
                value: nalgebra::try_convert::<T, f64>(*v).unwrap_or(f64::NAN),
                expected: "finite probabilities >= 0",
            });
        }
        sum += *v;
    }
    if (sum - T::one()).abs() > nalgebra::convert(1e-9) {
        return Err(EstimateError::InvalidParameter {
            name,
            value: nalgebra::try_convert::<T, f64>(sum).unwrap_or(f64::NAN),
            expected: "probabilities summing to 1",
        });
    }
    Ok(())
}

impl<T, const N: usize, E, const R: usize> Imm<T, N, E, R>
where
    T: RealField + Copy,
    E: Estimator<T, N> + Clone,
{
    /// An IMM over the given mode filters, initial mode probabilities `mu0`
    /// and mode-switch matrix `switch` (`switch[i][j]` = probability of going
    /// from mode `i` to mode `j` per prediction; every row sums to one).
    pub fn new(modes: [E; R], mu0: [T; R], switch: [[T; R]; R]) -> Result<Self, EstimateError> {
        if R == 0 {
            return Err(EstimateError::DimensionMismatch {
                what: "IMM modes (at least one)",
                expected: 1,
                got: 0,
            });
        }
        check_probabilities("IMM initial mode probabilities", &mu0)?;
        for row in &switch {
            check_probabilities("IMM mode-switch matrix row", row)?;
        }
        let mut imm = Self {
            x: SVector::zeros(),
            p: SMatrix::zeros(),
            modes,
            mu: mu0,
            switch,
            gate: Gate::Off,
            gate_cache: GateCache::default(),
        };
        let (modes, mu) = (imm.modes.clone(), imm.mu);
        imm.commit(modes, mu, Quantity::UpdatedState)?;
        Ok(imm)
    }

    /// Choose the gate on the combined innovation (builder style).
    pub fn with_gate(mut self, gate: Gate) -> Self {
        self.gate = gate;
        self
    }

    /// The mode probabilities `mu`.
    pub fn mode_probabilities(&self) -> &[T; R] {
        &self.mu
    }

    /// The mode filters.
    pub fn modes(&self) -> &[E; R] {
        &self.modes
    }

    /// The moment-matched mixture of the modes' estimates.
    /// Take `modes` with probabilities `mu` and their mixture as the
    /// estimate, if the mixture is finite (else `NonFinite { what }`,
    /// nothing changed).
    fn commit(&mut self, modes: [E; R], mu: [T; R], what: Quantity) -> Result<(), EstimateError> {
        let (x, p) = mixture(&modes, &mu);
        finite(&x, what)?;
        finite(&p, what)?;
        self.modes = modes;
        self.mu = mu;
        self.x = x;
        self.p = p;
        Ok(())
    }

    /// Mixing, then each mode's prediction with its own model from
    /// `models`. On error nothing changes.
    pub fn predict_modes<Mm: ModeModels<T, N, R> + ?Sized>(
        &mut self,
        models: &Mm,
        dt: T,
    ) -> Result<(), EstimateError> {
        // c_j = sum_i p_ij mu_i.
        let mut c = [T::zero(); R];
        for (j, cj) in c.iter_mut().enumerate() {
            for i in 0..R {
                *cj += self.switch[i][j] * self.mu[i];
            }
        }
        let mut modes = self.modes.clone();
        for (j, mode) in modes.iter_mut().enumerate() {
            if c[j] > T::zero() {
                let mut w = [T::zero(); R];
                for i in 0..R {
                    w[i] = self.switch[i][j] * self.mu[i] / c[j];
                }
                let (x0, p0) = mixture(&self.modes, &w);
                mode.set_state(x0)?;
                mode.set_covariance(p0)?;
            }
            models.predict_mode(j, mode, dt)?;
        }
        self.commit(modes, c, Quantity::PropagatedState)
    }
}

/// `x = sum w_i x_i`, `P = sum w_i (P_i + (x_i - x)(x_i - x)^T)`.
fn mixture<T, const N: usize, E, const R: usize>(
    modes: &[E; R],
    w: &[T; R],
) -> (SVector<T, N>, SMatrix<T, N, N>)
where
    T: RealField + Copy,
    E: Estimator<T, N>,
{
    let mut x = SVector::<T, N>::zeros();
    for (m, wi) in modes.iter().zip(w) {
        x += m.state() * *wi;
    }
    let mut p = SMatrix::<T, N, N>::zeros();
    for (m, wi) in modes.iter().zip(w) {
        if *wi == T::zero() {
            continue;
        }
        let d = m.state() - x;
        p += (m.covariance() + d * d.transpose()) * *wi;
    }
    symmetrize(&mut p);
    (x, p)
}

impl<T, const N: usize, E, const R: usize> Estimator<T, N> for Imm<T, N, E, R>
where
    T: RealField + Copy,
    E: Estimator<T, N> + Clone,
{
    // The state and covariance are the combined (mixture) ones, the spread
    // of the modes included.
    estimator_accessors!(read_only);

    /// Set every mode's state to `x`.
    fn set_state(&mut self, x: SVector<T, N>) -> Result<(), EstimateError> {
        let mut modes = self.modes.clone();
        for m in modes.iter_mut() {
            m.set_state(x)?;
        }
        self.commit(modes, self.mu, Quantity::State)
    }

    /// Set every mode's covariance to `p`.
    fn set_covariance(&mut self, p: SMatrix<T, N, N>) -> Result<(), EstimateError> {
        validate_covariance(&p)?;
        let mut modes = self.modes.clone();
        for m in modes.iter_mut() {
            m.set_covariance(p)?;
        }
        self.commit(modes, self.mu, Quantity::Covariance)
    }

    /// Mixing and prediction with `model` for every mode ([`SameModel`]).
    fn predict<P: ProcessModel<T, N> + ?Sized>(
        &mut self,
        model: &P,
        dt: T,
    ) -> Result<(), EstimateError> {
        self.predict_modes(&SameModel(model), dt)
    }

    /// Every mode updates (ungated: the gate applies to the combined
    /// innovation `y = sum c_j y_j` with `S = sum c_j (S_j + dy_j dy_j^T)`);
    /// the mode probabilities follow the likelihoods. The report's
    /// log-likelihood is that of the mixture, `ln sum_j c_j L_j`.
    fn update_gated<Z: MeasurementModel<T, N, M> + ?Sized, const M: usize>(
        &mut self,
        model: &Z,
        z: &SVector<T, M>,
        gate: Gate,
    ) -> Result<UpdateReport<T, M>, EstimateError> {
        let mut modes = self.modes.clone();
        let mut reports = alloc::vec::Vec::with_capacity(R);
        for m in modes.iter_mut() {
            reports.push(m.update_gated(model, z, Gate::Off)?);
        }
        // Combined innovation and its covariance, under the predicted mu.
        let mut y = SVector::<T, M>::zeros();
        for (r, c) in reports.iter().zip(&self.mu) {
            y += r.innovation * *c;
        }
        let mut s = SMatrix::<T, M, M>::zeros();
        for (r, c) in reports.iter().zip(&self.mu) {
            let d = r.innovation - y;
            s += (r.innovation_cov + d * d.transpose()) * *c;
        }
        symmetrize(&mut s);
        let chol =
            nalgebra::Cholesky::new(s).ok_or(EstimateError::InnovationNotPositiveDefinite)?;
        let mut report = crate::common::gated_report(&mut self.gate_cache, gate, y, s, &chol.l())?;
        // mu_j <- L_j mu_j / sum, with the largest log term factored out.
        let mut max_ll = None::<T>;
        for (r, c) in reports.iter().zip(&self.mu) {
            if *c > T::zero() {
                max_ll = Some(max_ll.map_or(r.log_likelihood, |m| m.max(r.log_likelihood)));
            }
        }
        let max_ll = max_ll.unwrap_or(T::zero());
        let mut mu = [T::zero(); R];
        let mut total = T::zero();
        for (j, (r, c)) in reports.iter().zip(&self.mu).enumerate() {
            mu[j] = *c * (r.log_likelihood - max_ll).exp();
            total += mu[j];
        }
        if !(total > T::zero()) || !total.is_finite() {
            return Err(EstimateError::NonFinite {
                what: Quantity::UpdatedState,
            });
        }
        for v in mu.iter_mut() {
            *v /= total;
        }
        report.log_likelihood = max_ll + total.ln();
        if report.accepted {
            self.commit(modes, mu, Quantity::UpdatedState)?;
        }
        Ok(report)
    }
}
