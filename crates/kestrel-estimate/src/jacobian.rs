//! A finite-difference Jacobian checker for users' models.
//!
//! Central differences with a per-coordinate step `h_j = step * max(1, |x_j|)`;
//! truncation error is `O(h^2)`, round-off `O(eps / h)`, so a step near
//! `eps^(1/3)` (about `6e-6` for `f64`) balances the two.

use core::fmt;

use nalgebra::{RealField, SMatrix, SVector};

use crate::model::{MeasurementModel, ProcessModel};

/// The outcome of a Jacobian check: the worst entry and its errors.
#[derive(Debug, Clone, PartialEq)]
pub struct JacobianReport<T> {
    /// Row of the worst entry.
    pub row: usize,
    /// Column of the worst entry.
    pub col: usize,
    /// Analytic value at the worst entry.
    pub analytic: T,
    /// Finite-difference value at the worst entry.
    pub numeric: T,
    /// `|analytic - numeric|` at the worst entry.
    pub abs_error: T,
    /// Scaled error `|analytic - numeric| / max(1, |numeric|)` at the worst entry;
    /// the entry with the largest scaled error is the one reported.
    pub scaled_error: T,
}

impl<T: RealField + Copy> JacobianReport<T> {
    /// True when the worst scaled error is at most `tol`.
    pub fn passes(&self, tol: T) -> bool {
        self.scaled_error <= tol
    }
}

impl<T: fmt::LowerExp> fmt::Display for JacobianReport<T> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "worst Jacobian entry ({}, {}): analytic {:.9e}, finite difference {:.9e}, abs error {:.2e}, scaled error {:.2e}",
            self.row, self.col, self.analytic, self.numeric, self.abs_error, self.scaled_error
        )
    }
}

/// Numerical Jacobian of `f` at `x` by central differences.
pub fn numerical_jacobian<T, F, const N: usize, const M: usize>(
    f: F,
    x: &SVector<T, N>,
    step: T,
) -> SMatrix<T, M, N>
where
    T: RealField + Copy,
    F: Fn(&SVector<T, N>) -> SVector<T, M>,
{
    let mut jac = SMatrix::<T, M, N>::zeros();
    let two = T::one() + T::one();
    for j in 0..N {
        let h = step * x[j].abs().max(T::one());
        let mut xp = *x;
        let mut xm = *x;
        xp[j] += h;
        xm[j] -= h;
        let d = (f(&xp) - f(&xm)) / (two * h);
        jac.set_column(j, &d);
    }
    jac
}

/// Compare an analytic Jacobian with the central-difference Jacobian of `f` at `x`.
pub fn check_jacobian<T, F, const N: usize, const M: usize>(
    f: F,
    analytic: &SMatrix<T, M, N>,
    x: &SVector<T, N>,
    step: T,
) -> JacobianReport<T>
where
    T: RealField + Copy,
    F: Fn(&SVector<T, N>) -> SVector<T, M>,
{
    let numeric = numerical_jacobian(f, x, step);
    let mut report = JacobianReport {
        row: 0,
        col: 0,
        analytic: T::zero(),
        numeric: T::zero(),
        abs_error: T::zero(),
        scaled_error: -T::one(),
    };
    for j in 0..N {
        for i in 0..M {
            let a = analytic[(i, j)];
            let n = numeric[(i, j)];
            let abs_error = (a - n).abs();
            let scaled_error = abs_error / n.abs().max(T::one());
            // `!(<=)` also catches NaN, which must be reported as the worst.
            if !(scaled_error <= report.scaled_error) {
                report = JacobianReport {
                    row: i,
                    col: j,
                    analytic: a,
                    numeric: n,
                    abs_error,
                    scaled_error,
                };
            }
        }
    }
    report
}

/// Check a process model's `transition` against its `propagate` at `x` over `dt`.
pub fn check_process_jacobian<T, P, const N: usize>(
    model: &P,
    x: &SVector<T, N>,
    dt: T,
    step: T,
) -> JacobianReport<T>
where
    T: RealField + Copy,
    P: ProcessModel<T, N> + ?Sized,
{
    check_jacobian(
        |v| model.propagate(v, dt),
        &model.transition(x, dt),
        x,
        step,
    )
}

/// Check a measurement model's `jacobian` against its `predict` at `x`.
pub fn check_measurement_jacobian<T, Mm, const N: usize, const M: usize>(
    model: &Mm,
    x: &SVector<T, N>,
    step: T,
) -> JacobianReport<T>
where
    T: RealField + Copy,
    Mm: MeasurementModel<T, N, M> + ?Sized,
{
    check_jacobian(|v| model.predict(v), &model.jacobian(x), x, step)
}
