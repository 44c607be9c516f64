//! `kestrel.estimate`: a run-time-sized linear Kalman filter with filterpy's
//! attribute names and calls.
//!
//! The matrices live in Rust (`DMatrix`); the attributes are properties that
//! return numpy copies and copy assigned values in, so `kf.P *= 1000` works
//! as in filterpy (read, multiply, assign), while an in-place edit of an
//! element (`kf.x[0] = 1`) changes only the copy: assign the whole array.
//!
//! The equations are filterpy's `KalmanFilter` (predict `x = F x + B u`,
//! `P = F P F' + Q`; update `y = z - H x`, `S = H P H' + R`, `K = P H' S^-1`,
//! `x = x + K y`, Joseph form `P = (I - K H) P (I - K H)' + K R K'`), with
//! `S^-1` from a Cholesky factor (a non-positive-definite `S` is an error that
//! leaves the filter unchanged), the NIS `y' S^-1 y` and an optional
//! chi-square gate.
//
// This implementation is local to the bindings until kestrel-estimate's
// run-time-sized filter is available; the Python API does not depend on it.

use kestrel_estimate::diagnostics::chi2_quantile;
use nalgebra::{DMatrix, SMatrix};
use numpy::prelude::*;
use numpy::{PyArray2, PyArrayDyn, PyReadonlyArrayDyn};
use pyo3::prelude::*;

use crate::KestrelError;

/// Values of a Python object (scalar, sequence or array) in C order, with the
/// array's shape (empty for a scalar).
fn values(obj: &Bound<'_, PyAny>) -> PyResult<(Vec<f64>, Vec<usize>)> {
    if let Ok(s) = obj.extract::<f64>() {
        return Ok((vec![s], Vec::new()));
    }
    let arr = match obj.cast::<PyArrayDyn<f64>>() {
        Ok(a) => a.clone(),
        Err(_) => {
            let np = obj.py().import("numpy")?;
            let a = np.call_method1("ascontiguousarray", (obj, "float64"))?;
            a.cast::<PyArrayDyn<f64>>()?.clone()
        }
    };
    let ro: PyReadonlyArrayDyn<'_, f64> = arr.readonly();
    let shape = ro.shape().to_vec();
    let data = match ro.as_slice() {
        Ok(s) => s.to_vec(),
        Err(_) => ro.as_array().iter().copied().collect(),
    };
    Ok((data, shape))
}

/// A `rows x cols` matrix from a Python value: an array with that many
/// entries (C order; vectors may be `(n,)`, `(n, 1)` or `(1, n)`), or for a
/// square matrix a scalar `s` (meaning `s I`, as filterpy's `R=5` argument).
fn matrix(obj: &Bound<'_, PyAny>, rows: usize, cols: usize, name: &str) -> PyResult<DMatrix<f64>> {
    let (v, shape) = values(obj)?;
    let m = if shape.is_empty() {
        if rows == cols {
            DMatrix::identity(rows, cols) * v[0]
        } else if rows * cols == 1 {
            DMatrix::from_element(1, 1, v[0])
        } else {
            return Err(KestrelError::new_err(format!(
                "{name}: a scalar, expected a {rows} x {cols} array"
            )));
        }
    } else {
        if shape.len() > 2 || v.len() != rows * cols {
            return Err(KestrelError::new_err(format!(
                "{name} of shape {shape:?}: expected {rows} x {cols}"
            )));
        }
        DMatrix::from_row_slice(rows, cols, &v)
    };
    if m.iter().any(|x| !x.is_finite()) {
        return Err(KestrelError::new_err(format!(
            "{name} is not finite (NaN or infinity)"
        )));
    }
    Ok(m)
}

/// A numpy copy (C order) of a matrix; `column = false` gives a vector
/// (`(n,)`) for a one-column matrix.
fn to_numpy<'py>(py: Python<'py>, m: &DMatrix<f64>, column: bool) -> Bound<'py, PyAny> {
    let (r, c) = m.shape();
    let out = PyArray2::<f64>::zeros(py, [r, c], false);
    {
        let mut rw = out.readwrite();
        if let Ok(s) = rw.as_slice_mut() {
            for i in 0..r {
                for j in 0..c {
                    s[i * c + j] = m[(i, j)];
                }
            }
        }
    }
    if !column
        && c == 1
        && let Ok(v) = out.reshape([r])
    {
        return v.into_any();
    }
    out.into_any()
}

/// `out = F P F' + Q` (n x n, column major) with kestrel-estimate's `Simd`
/// fixed-size kernels (AVX2 + FMA chosen at run time) when `n` is one of the
/// instantiated sizes; false (nothing written) otherwise.
fn simd_covariance(n: usize, f: &[f64], p: &[f64], q: &[f64], out: &mut [f64]) -> bool {
    fn run<const N: usize>(f: &[f64], p: &[f64], q: &[f64], out: &mut [f64]) {
        use kestrel_estimate::simd_backend::{gemm_nn_set_into, gemm_nt_into};
        let fm = SMatrix::<f64, N, N>::from_column_slice(f);
        let pm = SMatrix::<f64, N, N>::from_column_slice(p);
        let mut t = SMatrix::<f64, N, N>::zeros();
        gemm_nn_set_into(&mut t, 1.0, &fm, &pm);
        let mut o = SMatrix::<f64, N, N>::from_column_slice(q);
        gemm_nt_into(&mut o, 1.0, &t, &fm);
        out.copy_from_slice(o.as_slice());
    }
    macro_rules! sizes {
        ($($k:literal),*) => {
            match n {
                $($k => run::<$k>(f, p, q, out),)*
                _ => return false,
            }
        };
    }
    sizes!(2, 3, 4, 5, 6, 8, 9, 10, 12, 15, 16, 18, 21, 24);
    true
}

/// Where a fixed-size update writes (column major, the filter's buffers).
struct UpdateOut<'a> {
    y: &'a mut [f64],
    s: &'a mut [f64],
    si: &'a mut [f64],
    k: &'a mut [f64],
    x: &'a mut [f64],
    p: &'a mut [f64],
}

/// The operands of an update, column major.
struct UpdateIn<'a> {
    h: &'a [f64],
    r: &'a [f64],
    z: &'a [f64],
    gate: f64,
}

/// What a fixed-size update found: NIS, `log det S`, accepted.
type UpdateFound = (f64, f64, bool);

/// [`KalmanFilter::update_with`]'s equations with kestrel-estimate's `Simd`
/// fixed-size kernels and stack matrices, for an instantiated `(n, m)`.
/// `None`: not instantiated; `Some(None)`: `S` is not positive definite.
/// `x` and `P` are read from `o` and overwritten there only when the
/// measurement is accepted and the result is finite.
fn simd_update(
    n: usize,
    m: usize,
    a: &UpdateIn<'_>,
    o: &mut UpdateOut<'_>,
) -> Option<Result<UpdateFound, &'static str>> {
    fn run<const N: usize, const M: usize>(
        a: &UpdateIn<'_>,
        o: &mut UpdateOut<'_>,
    ) -> Result<UpdateFound, &'static str> {
        use kestrel_estimate::simd_backend::{
            gemm_nn_into, gemm_nn_set_into, gemm_nt_into, gemm_nt_set_into,
        };
        let xm = SMatrix::<f64, N, 1>::from_column_slice(o.x);
        let pm = SMatrix::<f64, N, N>::from_column_slice(o.p);
        let hm = SMatrix::<f64, M, N>::from_column_slice(a.h);
        let rm = SMatrix::<f64, M, M>::from_column_slice(a.r);
        let y = SMatrix::<f64, M, 1>::from_column_slice(a.z) - hm * xm;
        let mut pht = SMatrix::<f64, N, M>::zeros();
        gemm_nt_set_into(&mut pht, 1.0, &pm, &hm);
        let mut sm = rm;
        gemm_nn_into(&mut sm, 1.0, &hm, &pht);
        let chol = sm.cholesky().ok_or(NOT_PD)?;
        let log_det = 2.0
            * chol
                .l_dirty()
                .diagonal()
                .iter()
                .map(|d| d.ln())
                .sum::<f64>();
        let si = chol.inverse();
        let nis = y.dot(&(si * y));
        o.y.copy_from_slice(y.as_slice());
        o.s.copy_from_slice(sm.as_slice());
        o.si.copy_from_slice(si.as_slice());
        if !(nis <= a.gate) {
            return Ok((nis, log_det, false));
        }
        let mut k = SMatrix::<f64, N, M>::zeros();
        gemm_nn_set_into(&mut k, 1.0, &pht, &si);
        let xn = xm + k * y;
        // A P = P - K (P H')', then (A P) A' + K R K' = A P + (K R - A P H') K'.
        let mut ap = pm;
        gemm_nt_into(&mut ap, -1.0, &k, &pht);
        let mut aph = SMatrix::<f64, N, M>::zeros();
        gemm_nt_set_into(&mut aph, 1.0, &ap, &hm);
        let mut d = SMatrix::<f64, N, M>::zeros();
        gemm_nn_set_into(&mut d, 1.0, &k, &rm);
        d -= aph;
        let mut pn = ap;
        gemm_nt_into(&mut pn, 1.0, &d, &k);
        if !(all_finite(xn.as_slice()) && all_finite(pn.as_slice())) {
            return Err(NOT_FINITE);
        }
        o.k.copy_from_slice(k.as_slice());
        o.x.copy_from_slice(xn.as_slice());
        o.p.copy_from_slice(pn.as_slice());
        Ok((nis, log_det, true))
    }
    macro_rules! pairs {
        ($($n:literal => [$($m:literal),*]),*) => {
            match (n, m) {
                $($(($n, $m) => Some(run::<$n, $m>(a, o)),)*)*
                _ => None,
            }
        };
    }
    pairs!(
        4 => [1, 2],
        6 => [1, 2, 3, 6],
        9 => [1, 3, 6],
        12 => [1, 3, 6],
        15 => [1, 3, 6],
        18 => [1, 3, 6],
        24 => [3, 6]
    )
}

const NOT_PD: &str =
    "innovation covariance S = H P H^T + R is not positive definite (Cholesky failed)";
const NOT_FINITE: &str = "the updated state or covariance is not finite (NaN or infinity)";

/// Whether every value is finite, without a branch per value (a short-
/// circuiting `any` took 0.6 us on an 18 x 18 covariance): `v * 0` is 0 for
/// finite `v` and NaN otherwise, summed in eight independent lanes.
fn all_finite(v: &[f64]) -> bool {
    let mut acc = [0.0f64; 8];
    let chunks = v.chunks_exact(8);
    let rest = chunks.remainder();
    for c in chunks {
        for i in 0..8 {
            acc[i] += c[i] * 0.0;
        }
    }
    for (a, x) in acc.iter_mut().zip(rest) {
        *a += x * 0.0;
    }
    acc.iter().sum::<f64>() == 0.0
}

/// Which products the filter uses.
#[derive(Clone, Copy, PartialEq, Eq)]
enum BackendKind {
    /// The default: the `Simd` fixed-size kernels for the predict's
    /// covariance where `dim_x` is one of their sizes (2-6, 8-10, 12, 15,
    /// 16, 18, 21, 24), faer for everything else.
    Auto,
    /// nalgebra's `gemm` on strided views (matrixmultiply above 5 x 5).
    Nalgebra,
    /// faer's `matmul`, sequential.
    Faer,
}

/// A matrix operand: `d` holds a `rows x cols` column-major matrix; `t`
/// uses its transpose.
#[derive(Clone, Copy)]
struct Op<'a> {
    d: &'a [f64],
    rows: usize,
    cols: usize,
    t: bool,
}

fn op(m: &DMatrix<f64>) -> Op<'_> {
    Op {
        d: m.as_slice(),
        rows: m.nrows(),
        cols: m.ncols(),
        t: false,
    }
}

fn op_t(m: &DMatrix<f64>) -> Op<'_> {
    Op { t: true, ..op(m) }
}

impl Op<'_> {
    /// The operand's shape (after the transpose).
    fn shape(&self) -> (usize, usize) {
        if self.t {
            (self.cols, self.rows)
        } else {
            (self.rows, self.cols)
        }
    }
}

fn na_view(o: Op<'_>) -> nalgebra::DMatrixView<'_, f64, nalgebra::Dyn, nalgebra::Dyn> {
    let (vr, vc) = o.shape();
    if o.t {
        nalgebra::DMatrixView::from_slice_with_strides(o.d, vr, vc, o.rows, 1)
    } else {
        nalgebra::DMatrixView::from_slice_with_strides(o.d, vr, vc, 1, o.rows)
    }
}

fn faer_view(o: Op<'_>) -> faer::MatRef<'_, f64> {
    let m = faer::MatRef::from_column_major_slice(o.d, o.rows, o.cols);
    if o.t { m.transpose() } else { m }
}

/// `dst = alpha a b + beta dst` (`beta` 0 or 1), `dst` a column-major
/// matrix of the product's shape. Shapes are the caller's invariant.
fn gemm(kind: BackendKind, dst: &mut DMatrix<f64>, alpha: f64, a: Op<'_>, b: Op<'_>, beta: f64) {
    let (r, inner) = a.shape();
    let (_, c) = b.shape();
    let dst = dst.as_mut_slice();
    if c == 1 && !a.t {
        // Matrix-vector: axpy over the columns of `a` (contiguous).
        if beta == 0.0 {
            dst[..r].fill(0.0);
        }
        for k in 0..inner {
            let bk = alpha * if b.t { b.d[k * b.rows] } else { b.d[k] };
            let col = &a.d[k * a.rows..k * a.rows + r];
            for (d, v) in dst[..r].iter_mut().zip(col) {
                *d += v * bk;
            }
        }
        return;
    }
    if c == 1 || r * inner * c <= 64 {
        // Matrix-vector and tiny products: a plain loop beats a dispatch.
        let at = |i: usize, k: usize| {
            if a.t {
                a.d[k + i * a.rows]
            } else {
                a.d[i + k * a.rows]
            }
        };
        let bt = |k: usize, j: usize| {
            if b.t {
                b.d[j + k * b.rows]
            } else {
                b.d[k + j * b.rows]
            }
        };
        for j in 0..c {
            for i in 0..r {
                let mut acc = 0.0;
                for k in 0..inner {
                    acc += at(i, k) * bt(k, j);
                }
                let d = &mut dst[i + j * r];
                *d = if beta == 0.0 {
                    alpha * acc
                } else {
                    *d + alpha * acc
                };
            }
        }
        return;
    }
    match kind {
        BackendKind::Nalgebra => {
            let mut y = nalgebra::DMatrixViewMut::from_slice_with_strides_mut(dst, r, c, 1, r);
            y.gemm(alpha, &na_view(a), &na_view(b), beta);
        }
        BackendKind::Faer | BackendKind::Auto => {
            use faer::{Accum, MatMut, Par};
            let y = MatMut::from_column_major_slice_mut(dst, r, c);
            let accum = if beta == 0.0 {
                Accum::Replace
            } else {
                Accum::Add
            };
            faer::linalg::matmul::matmul(y, accum, faer_view(a), faer_view(b), alpha, Par::Seq);
        }
    }
}

/// Preallocated products of a step.
struct Work {
    /// n x 1.
    x: DMatrix<f64>,
    /// n x n.
    t: DMatrix<f64>,
    /// n x n.
    p: DMatrix<f64>,
    /// n x m.
    pht: DMatrix<f64>,
    /// n x m.
    aph: DMatrix<f64>,
    /// n x m.
    kr: DMatrix<f64>,
    /// m x 1.
    y: DMatrix<f64>,
    /// m x 1: the measurement of the call.
    z: DMatrix<f64>,
    /// m x m.
    s: DMatrix<f64>,
    /// m x 1: `S^-1 y`.
    siy: DMatrix<f64>,
}

impl Work {
    fn new(n: usize, m: usize) -> Self {
        Self {
            x: DMatrix::zeros(n, 1),
            t: DMatrix::zeros(n, n),
            p: DMatrix::zeros(n, n),
            pht: DMatrix::zeros(n, m),
            aph: DMatrix::zeros(n, m),
            kr: DMatrix::zeros(n, m),
            y: DMatrix::zeros(m, 1),
            z: DMatrix::zeros(m, 1),
            s: DMatrix::zeros(m, m),
            siy: DMatrix::zeros(m, 1),
        }
    }
}

/// A linear Kalman filter of run-time size, a drop-in for
/// `filterpy.kalman.KalmanFilter`: `KalmanFilter(dim_x, dim_z, dim_u=0,
/// backend="nalgebra", gate=None)`; attributes `x`, `P`, `F`, `Q`, `H`, `R`,
/// `B`, `y`, `S`, `SI`, `K`, `z`, `x_prior`, `P_prior`, `x_post`, `P_post`,
/// `log_likelihood`, `likelihood`, `mahalanobis`; `predict(u=None, B=None,
/// F=None, Q=None)`, `update(z, R=None, H=None)` (returns whether the
/// measurement was accepted by the gate). Kestrel's additions: `nis`,
/// `accepted`, `gate` (a chi-square probability such as 0.999, or None).
#[pyclass(module = "kestrel._kestrel")]
pub struct KalmanFilter {
    dim_x: usize,
    dim_z: usize,
    dim_u: usize,
    x: DMatrix<f64>,
    x_is_vector: bool,
    p: DMatrix<f64>,
    f: DMatrix<f64>,
    q: DMatrix<f64>,
    h: DMatrix<f64>,
    r: DMatrix<f64>,
    b: Option<DMatrix<f64>>,
    y: DMatrix<f64>,
    s: DMatrix<f64>,
    si: DMatrix<f64>,
    k: DMatrix<f64>,
    z: Option<DMatrix<f64>>,
    x_prior: DMatrix<f64>,
    p_prior: DMatrix<f64>,
    x_post: DMatrix<f64>,
    p_post: DMatrix<f64>,
    nis: f64,
    log_det_s: f64,
    accepted: bool,
    gate: Option<f64>,
    gate_threshold: f64,
    backend: BackendKind,
    work: Work,
}

impl KalmanFilter {
    fn set_gate(&mut self, gate: Option<f64>) -> PyResult<()> {
        match gate {
            None => {
                self.gate = None;
                self.gate_threshold = f64::INFINITY;
            }
            Some(p) if p > 0.0 && p < 1.0 => {
                self.gate = Some(p);
                self.gate_threshold = chi2_quantile(p, self.dim_z as f64);
            }
            Some(p) => {
                return Err(KestrelError::new_err(format!(
                    "invalid parameter gate = {p}: expected a probability in (0, 1), or None"
                )));
            }
        }
        Ok(())
    }

    /// The update on a validated `z` (dim_z x 1) with `r`, `h`: filterpy's
    /// equations, the Joseph product `(I - K H) P (I - K H)'` taken in its
    /// rank-`dim_z` factors (`A P = P - K (P H')'`, then `A P - (A P H') K'`),
    /// which is the same product in `O(n^2 m)` instead of `O(n^3)`.
    fn update_with(
        &mut self,
        z: &DMatrix<f64>,
        r: &DMatrix<f64>,
        h: &DMatrix<f64>,
    ) -> PyResult<bool> {
        let kind = self.backend;
        if kind == BackendKind::Auto {
            let a = UpdateIn {
                h: h.as_slice(),
                r: r.as_slice(),
                z: z.as_slice(),
                gate: self.gate_threshold,
            };
            let mut o = UpdateOut {
                y: self.y.as_mut_slice(),
                s: self.s.as_mut_slice(),
                si: self.si.as_mut_slice(),
                k: self.k.as_mut_slice(),
                x: self.x.as_mut_slice(),
                p: self.p.as_mut_slice(),
            };
            if let Some(res) = simd_update(self.dim_x, self.dim_z, &a, &mut o) {
                let (nis, log_det, accepted) = res.map_err(KestrelError::new_err)?;
                self.nis = nis;
                self.log_det_s = log_det;
                self.accepted = accepted;
                match &mut self.z {
                    Some(old) => old.copy_from(z),
                    None => self.z = Some(z.clone()),
                }
                self.x_post.copy_from(&self.x);
                self.p_post.copy_from(&self.p);
                return Ok(accepted);
            }
        }
        let w = &mut self.work;
        // y = z - H x
        w.y.copy_from(z);
        gemm(kind, &mut w.y, -1.0, op(h), op(&self.x), 1.0);
        // P H', S = H P H' + R
        gemm(kind, &mut w.pht, 1.0, op(&self.p), op_t(h), 0.0);
        w.s.copy_from(r);
        gemm(kind, &mut w.s, 1.0, op(h), op(&w.pht), 1.0);
        let chol = w.s.clone().cholesky().ok_or_else(|| {
            KestrelError::new_err(
                "innovation covariance S = H P H^T + R is not positive definite (Cholesky failed)",
            )
        })?;
        let log_det = 2.0
            * chol
                .l_dirty()
                .diagonal()
                .iter()
                .map(|d| d.ln())
                .sum::<f64>();
        let si = chol.inverse();
        gemm(kind, &mut w.siy, 1.0, op(&si), op(&w.y), 0.0);
        let nis = w.y.dot(&w.siy);
        self.y.copy_from(&w.y);
        self.s.copy_from(&w.s);
        self.nis = nis;
        self.log_det_s = log_det;
        match &mut self.z {
            Some(old) => old.copy_from(z),
            None => self.z = Some(z.clone()),
        }
        self.si = si;
        let accepted = nis <= self.gate_threshold;
        self.accepted = accepted;
        if !accepted {
            self.x_post.copy_from(&self.x);
            self.p_post.copy_from(&self.p);
            return Ok(false);
        }
        // K = P H' S^-1, x + K y
        let mut k = std::mem::replace(&mut self.k, DMatrix::zeros(0, 0));
        gemm(kind, &mut k, 1.0, op(&w.pht), op(&self.si), 0.0);
        w.x.copy_from(&self.x);
        gemm(kind, &mut w.x, 1.0, op(&k), op(&w.y), 1.0);
        // A P = P - K (P H')'
        w.t.copy_from(&self.p);
        gemm(kind, &mut w.t, -1.0, op(&k), op_t(&w.pht), 1.0);
        // (A P) A' = A P - (A P H') K', plus K R K'
        // as A P + (K R - A P H') K' (one product instead of two).
        gemm(kind, &mut w.aph, 1.0, op(&w.t), op_t(h), 0.0);
        gemm(kind, &mut w.kr, 1.0, op(&k), op(r), 0.0);
        w.kr -= &w.aph;
        w.p.copy_from(&w.t);
        gemm(kind, &mut w.p, 1.0, op(&w.kr), op_t(&k), 1.0);
        self.k = k;
        if !(all_finite(w.x.as_slice()) && all_finite(w.p.as_slice())) {
            return Err(KestrelError::new_err(
                "the updated state or covariance is not finite (NaN or infinity)",
            ));
        }
        std::mem::swap(&mut self.x, &mut w.x);
        std::mem::swap(&mut self.p, &mut w.p);
        self.x_post.copy_from(&self.x);
        self.p_post.copy_from(&self.p);
        Ok(true)
    }
}

#[pymethods]
impl KalmanFilter {
    /// `KalmanFilter(dim_x, dim_z, dim_u=0, backend="auto", gate=None)`
    /// (`"auto"`: kestrel-estimate's `Simd` kernels for the predict at their
    /// sizes, faer elsewhere; `"faer"`, `"nalgebra"`: those products only):
    /// `x = 0`, `P = I`, `F = I`, `Q = I`, `H = 0`, `R = I` as in filterpy.
    #[new]
    #[pyo3(signature = (dim_x, dim_z, dim_u=0, backend="auto", gate=None))]
    fn new(
        dim_x: usize,
        dim_z: usize,
        dim_u: usize,
        backend: &str,
        gate: Option<f64>,
    ) -> PyResult<Self> {
        if !(1..=2048).contains(&dim_x) {
            return Err(KestrelError::new_err(format!(
                "invalid parameter dim_x = {dim_x}: expected 1 to 2048"
            )));
        }
        if !(1..=2048).contains(&dim_z) {
            return Err(KestrelError::new_err(format!(
                "invalid parameter dim_z = {dim_z}: expected 1 to 2048"
            )));
        }
        let backend = match backend {
            "auto" => BackendKind::Auto,
            "nalgebra" => BackendKind::Nalgebra,
            "faer" => BackendKind::Faer,
            other => {
                return Err(KestrelError::new_err(format!(
                    "invalid parameter backend = {other}: expected auto, faer or nalgebra"
                )));
            }
        };
        let (n, m) = (dim_x, dim_z);
        let mut kf = Self {
            dim_x,
            dim_z,
            dim_u,
            x: DMatrix::zeros(n, 1),
            x_is_vector: false,
            p: DMatrix::identity(n, n),
            f: DMatrix::identity(n, n),
            q: DMatrix::identity(n, n),
            h: DMatrix::zeros(m, n),
            r: DMatrix::identity(m, m),
            b: None,
            y: DMatrix::zeros(m, 1),
            s: DMatrix::zeros(m, m),
            si: DMatrix::zeros(m, m),
            k: DMatrix::zeros(n, m),
            z: None,
            x_prior: DMatrix::zeros(n, 1),
            p_prior: DMatrix::identity(n, n),
            x_post: DMatrix::zeros(n, 1),
            p_post: DMatrix::identity(n, n),
            nis: 0.0,
            log_det_s: 0.0,
            accepted: false,
            gate: None,
            gate_threshold: f64::INFINITY,
            backend,
            work: Work::new(n, m),
        };
        kf.set_gate(gate)?;
        Ok(kf)
    }

    /// Predict: `x = F x + B u`, `P = F P F' + Q` (the arguments override
    /// the attributes for this call only).
    #[pyo3(signature = (u=None, B=None, F=None, Q=None))]
    #[allow(non_snake_case)]
    fn predict(
        &mut self,
        u: Option<&Bound<'_, PyAny>>,
        B: Option<&Bound<'_, PyAny>>,
        F: Option<&Bound<'_, PyAny>>,
        Q: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        let n = self.dim_x;
        let kind = self.backend;
        let f_arg = F.map(|v| matrix(v, n, n, "F")).transpose()?;
        let q_arg = Q.map(|v| matrix(v, n, n, "Q")).transpose()?;
        let bu = match u.filter(|u| !u.is_none()) {
            None => None,
            Some(u) => {
                let b = match B {
                    Some(b) => {
                        let (_, shape) = values(b)?;
                        let cols = shape.get(1).copied().unwrap_or(1);
                        Some(matrix(b, n, cols, "B")?)
                    }
                    None => self.b.clone(),
                };
                match b {
                    Some(b) => {
                        let uu = matrix(u, b.ncols(), 1, "u")?;
                        Some(b * uu)
                    }
                    None => None,
                }
            }
        };
        let f = f_arg.as_ref().unwrap_or(&self.f);
        let q = q_arg.as_ref().unwrap_or(&self.q);
        let w = &mut self.work;
        // x = F x + B u
        gemm(kind, &mut w.x, 1.0, op(f), op(&self.x), 0.0);
        if let Some(bu) = bu {
            w.x += bu;
        }
        // P = (F P) F' + Q
        let simd = kind == BackendKind::Auto
            && simd_covariance(
                n,
                f.as_slice(),
                self.p.as_slice(),
                q.as_slice(),
                w.p.as_mut_slice(),
            );
        if !simd {
            gemm(kind, &mut w.t, 1.0, op(f), op(&self.p), 0.0);
            w.p.copy_from(q);
            gemm(kind, &mut w.p, 1.0, op(&w.t), op_t(f), 1.0);
        }
        if !(all_finite(w.x.as_slice()) && all_finite(w.p.as_slice())) {
            return Err(KestrelError::new_err(
                "the predicted state or covariance is not finite (NaN or infinity)",
            ));
        }
        std::mem::swap(&mut self.x, &mut w.x);
        std::mem::swap(&mut self.p, &mut w.p);
        self.x_prior.copy_from(&self.x);
        self.p_prior.copy_from(&self.p);
        Ok(())
    }

    /// Update with the measurement `z` (a scalar, `(dim_z,)` or `(dim_z, 1)`;
    /// None skips the update). Returns True when the measurement was applied,
    /// False when the gate rejected it (the state is then unchanged; `nis`,
    /// `y` and `S` still describe it).
    #[pyo3(signature = (z, R=None, H=None))]
    #[allow(non_snake_case)]
    fn update(
        &mut self,
        z: &Bound<'_, PyAny>,
        R: Option<&Bound<'_, PyAny>>,
        H: Option<&Bound<'_, PyAny>>,
    ) -> PyResult<bool> {
        let m = self.dim_z;
        if z.is_none() {
            self.z = None;
            self.accepted = false;
            self.x_post = self.x.clone();
            self.p_post = self.p.clone();
            self.y = DMatrix::zeros(m, 1);
            return Ok(false);
        }
        // Fast paths: a float64 array (no conversion), or a float. (The
        // array is tried first: a failed extraction builds a Python error,
        // which costs more than the whole update at small sizes.)
        let zv = if let Ok(a) = z.cast::<PyArrayDyn<f64>>() {
            if a.len() != m || a.ndim() > 2 {
                return Err(KestrelError::new_err(format!(
                    "z of shape {:?}: expected {m} values (dim_z)",
                    a.shape()
                )));
            }
            match a.to_vec() {
                Ok(v) => self.work.z.as_mut_slice().copy_from_slice(&v),
                Err(_) => {
                    let ro = a.readonly();
                    for (d, v) in self.work.z.iter_mut().zip(ro.as_array().iter()) {
                        *d = *v;
                    }
                }
            }
            std::mem::replace(&mut self.work.z, DMatrix::zeros(0, 0))
        } else if let Ok(s) = z.cast::<pyo3::types::PyFloat>().map(|f| f.value()) {
            if m != 1 {
                return Err(KestrelError::new_err(format!(
                    "z: a scalar, expected {m} values (dim_z)"
                )));
            }
            DMatrix::from_element(1, 1, s)
        } else {
            matrix(z, m, 1, "z")?
        };
        if zv.iter().any(|v| !v.is_finite()) {
            return Err(KestrelError::new_err("z is not finite (NaN or infinity)"));
        }
        let r_arg = R.map(|v| matrix(v, m, m, "R")).transpose()?;
        let h_arg = H.map(|v| matrix(v, m, self.dim_x, "H")).transpose()?;
        // The attributes are moved out for the call (no copies) and back.
        let r = r_arg.unwrap_or_else(|| std::mem::replace(&mut self.r, DMatrix::zeros(0, 0)));
        let h = h_arg.unwrap_or_else(|| std::mem::replace(&mut self.h, DMatrix::zeros(0, 0)));
        let res = self.update_with(&zv, &r, &h);
        self.work.z = zv;
        if R.is_none() {
            self.r = r;
        }
        if H.is_none() {
            self.h = h;
        }
        res
    }

    /// State dimension.
    #[getter]
    fn dim_x(&self) -> usize {
        self.dim_x
    }
    /// Measurement dimension.
    #[getter]
    fn dim_z(&self) -> usize {
        self.dim_z
    }
    /// Control dimension.
    #[getter]
    fn dim_u(&self) -> usize {
        self.dim_u
    }
    /// The backend (`"auto"`, `"faer"` or `"nalgebra"`).
    #[getter]
    fn backend(&self) -> &'static str {
        match self.backend {
            BackendKind::Auto => "auto",
            BackendKind::Nalgebra => "nalgebra",
            BackendKind::Faer => "faer",
        }
    }

    /// State estimate, `(dim_x, 1)` (or `(dim_x,)` if assigned so).
    #[getter]
    fn get_x<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        to_numpy(py, &self.x, !self.x_is_vector)
    }
    #[setter]
    fn set_x(&mut self, v: &Bound<'_, PyAny>) -> PyResult<()> {
        let (_, shape) = values(v)?;
        self.x = matrix(v, self.dim_x, 1, "x")?;
        self.x_is_vector = shape.len() == 1;
        Ok(())
    }
    /// State covariance.
    #[getter]
    #[allow(non_snake_case)]
    fn get_P<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        to_numpy(py, &self.p, true)
    }
    #[setter]
    #[allow(non_snake_case)]
    fn set_P(&mut self, v: &Bound<'_, PyAny>) -> PyResult<()> {
        self.p = matrix(v, self.dim_x, self.dim_x, "P")?;
        Ok(())
    }
    /// State transition matrix.
    #[getter]
    #[allow(non_snake_case)]
    fn get_F<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        to_numpy(py, &self.f, true)
    }
    #[setter]
    #[allow(non_snake_case)]
    fn set_F(&mut self, v: &Bound<'_, PyAny>) -> PyResult<()> {
        self.f = matrix(v, self.dim_x, self.dim_x, "F")?;
        Ok(())
    }
    /// Process noise covariance.
    #[getter]
    #[allow(non_snake_case)]
    fn get_Q<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        to_numpy(py, &self.q, true)
    }
    #[setter]
    #[allow(non_snake_case)]
    fn set_Q(&mut self, v: &Bound<'_, PyAny>) -> PyResult<()> {
        self.q = matrix(v, self.dim_x, self.dim_x, "Q")?;
        Ok(())
    }
    /// Measurement matrix.
    #[getter]
    #[allow(non_snake_case)]
    fn get_H<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        to_numpy(py, &self.h, true)
    }
    #[setter]
    #[allow(non_snake_case)]
    fn set_H(&mut self, v: &Bound<'_, PyAny>) -> PyResult<()> {
        self.h = matrix(v, self.dim_z, self.dim_x, "H")?;
        Ok(())
    }
    /// Measurement noise covariance (a scalar `s` means `s I`).
    #[getter]
    #[allow(non_snake_case)]
    fn get_R<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        to_numpy(py, &self.r, true)
    }
    #[setter]
    #[allow(non_snake_case)]
    fn set_R(&mut self, v: &Bound<'_, PyAny>) -> PyResult<()> {
        self.r = matrix(v, self.dim_z, self.dim_z, "R")?;
        Ok(())
    }
    /// Control input matrix (None without control).
    #[getter]
    #[allow(non_snake_case)]
    fn get_B<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyAny>> {
        self.b.as_ref().map(|b| to_numpy(py, b, true))
    }
    #[setter]
    #[allow(non_snake_case)]
    fn set_B(&mut self, v: Option<&Bound<'_, PyAny>>) -> PyResult<()> {
        self.b = match v.filter(|v| !v.is_none()) {
            None => None,
            Some(v) => {
                let (_, shape) = values(v)?;
                let cols = shape.get(1).copied().unwrap_or(self.dim_u.max(1));
                Some(matrix(v, self.dim_x, cols, "B")?)
            }
        };
        Ok(())
    }
    /// Residual of the last update, `z - H x`.
    #[getter]
    fn y<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        to_numpy(py, &self.y, true)
    }
    /// Innovation covariance of the last update.
    #[getter]
    #[allow(non_snake_case)]
    fn S<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        to_numpy(py, &self.s, true)
    }
    /// Inverse of `S`.
    #[getter]
    #[allow(non_snake_case)]
    fn SI<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        to_numpy(py, &self.si, true)
    }
    /// Kalman gain of the last accepted update.
    #[getter]
    #[allow(non_snake_case)]
    fn K<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        to_numpy(py, &self.k, true)
    }
    /// The last measurement (None before the first update or after `update(None)`).
    #[getter]
    fn z<'py>(&self, py: Python<'py>) -> Option<Bound<'py, PyAny>> {
        self.z.as_ref().map(|z| to_numpy(py, z, true))
    }
    /// State after the last predict.
    #[getter]
    fn x_prior<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        to_numpy(py, &self.x_prior, !self.x_is_vector)
    }
    /// Covariance after the last predict.
    #[getter]
    #[allow(non_snake_case)]
    fn P_prior<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        to_numpy(py, &self.p_prior, true)
    }
    /// State after the last update.
    #[getter]
    fn x_post<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        to_numpy(py, &self.x_post, !self.x_is_vector)
    }
    /// Covariance after the last update.
    #[getter]
    #[allow(non_snake_case)]
    fn P_post<'py>(&self, py: Python<'py>) -> Bound<'py, PyAny> {
        to_numpy(py, &self.p_post, true)
    }
    /// Normalised innovation squared of the last update, `y' S^-1 y`.
    #[getter]
    fn nis(&self) -> f64 {
        self.nis
    }
    /// `sqrt(nis)` (filterpy's `mahalanobis`).
    #[getter]
    fn mahalanobis(&self) -> f64 {
        self.nis.sqrt()
    }
    /// Log-likelihood of the last residual, `log N(y; 0, S)`.
    #[getter]
    fn log_likelihood(&self) -> f64 {
        -0.5 * (self.nis + self.dim_z as f64 * (2.0 * std::f64::consts::PI).ln() + self.log_det_s)
    }
    /// Likelihood of the last residual (`exp(log_likelihood)`, at least the
    /// smallest positive float, as filterpy).
    #[getter]
    fn likelihood(&self) -> f64 {
        self.log_likelihood().exp().max(f64::MIN_POSITIVE)
    }
    /// Whether the last update was applied (False: rejected by the gate or skipped).
    #[getter]
    fn accepted(&self) -> bool {
        self.accepted
    }
    /// The NIS threshold the gate applies (infinity without a gate).
    #[getter]
    fn gate_threshold(&self) -> f64 {
        self.gate_threshold
    }
    /// The gate: a chi-square probability (NIS above its `dim_z` quantile is
    /// rejected), or None.
    #[getter]
    fn get_gate(&self) -> Option<f64> {
        self.gate
    }
    #[setter(gate)]
    fn set_gate_py(&mut self, gate: Option<f64>) -> PyResult<()> {
        self.set_gate(gate)
    }

    fn __repr__(&self) -> String {
        format!(
            "KalmanFilter(dim_x={}, dim_z={}, backend='{}')",
            self.dim_x,
            self.dim_z,
            self.backend()
        )
    }
}

pub(crate) fn register(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<KalmanFilter>()?;
    Ok(())
}
