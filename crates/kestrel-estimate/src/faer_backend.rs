//! The faer backend (feature `faer`): the same covariance kernels as
//! [`Nalgebra`](crate::Nalgebra), computed with faer's matrix products on views
//! of the filter's own column-major nalgebra storage, sequentially
//! (`Par::Seq`: faer's rayon parallelism is many times slower at these sizes),
//! with a workspace allocated once per size and reused.
//!
//! The small `M x M` innovation covariance is factorised with nalgebra's
//! Cholesky (M <= a few); the `N x N` and `N x M` products, which carry the
//! flops, go through faer.

use std::vec::Vec;

use faer::linalg::matmul::matmul;
use faer::reborrow::{Reborrow, ReborrowMut};
use faer::{Accum, MatMut, MatRef, Par};
use nalgebra::SMatrix;

use crate::backend::{
    Backend, CovarianceForm, Gain, commit_mean, committed, gain_checked, symmetrize,
};
use crate::error::EstimateError;

/// The faer backend with its reusable workspace.
#[derive(Debug, Clone, Default)]
pub struct Faer {
    work: Vec<f64>,
}

impl Faer {
    /// A backend with an empty workspace (grown on first use).
    pub fn new() -> Self {
        Self::default()
    }

    fn scratch(&mut self, len: usize) -> &mut [f64] {
        if self.work.len() < len {
            self.work.resize(len, 0.0);
        }
        &mut self.work[..len]
    }
}

fn view<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> MatRef<'_, f64> {
    MatRef::from_column_major_slice(m.as_slice(), R, C)
}

fn view_mut<const R: usize, const C: usize>(m: &mut SMatrix<f64, R, C>) -> MatMut<'_, f64> {
    MatMut::from_column_major_slice_mut(m.as_mut_slice(), R, C)
}

impl Backend<f64> for Faer {
    fn propagate<const N: usize>(
        &mut self,
        p: &mut SMatrix<f64, N, N>,
        phi: &SMatrix<f64, N, N>,
        q: &SMatrix<f64, N, N>,
    ) {
        // T = Phi P in the workspace; P is then overwritten in place.
        let tmp = self.scratch(N * N);
        let mut t = MatMut::from_column_major_slice_mut(tmp, N, N);
        matmul(
            t.rb_mut(),
            Accum::Replace,
            view(phi),
            view(p),
            1.0,
            Par::Seq,
        );
        *p = *q;
        matmul(
            view_mut(p),
            Accum::Add,
            t.rb(),
            view(phi).transpose(),
            1.0,
            Par::Seq,
        );
    }

    fn gain<const N: usize, const M: usize>(
        &mut self,
        p: &SMatrix<f64, N, N>,
        h: &SMatrix<f64, M, N>,
        r: &SMatrix<f64, M, M>,
        out: &mut Gain<f64, N, M>,
    ) -> Result<(), EstimateError> {
        let mut pht = SMatrix::<f64, N, M>::zeros();
        matmul(
            view_mut(&mut pht),
            Accum::Replace,
            view(p),
            view(h).transpose(),
            1.0,
            Par::Seq,
        );
        let mut s = *r;
        matmul(
            view_mut(&mut s),
            Accum::Add,
            view(h),
            view(&pht),
            1.0,
            Par::Seq,
        );
        symmetrize(&mut s);
        *out = gain_checked(pht, s)?;
        Ok(())
    }

    fn posterior<const N: usize, const M: usize>(
        &mut self,
        p: &mut SMatrix<f64, N, N>,
        h: &SMatrix<f64, M, N>,
        r: &SMatrix<f64, M, M>,
        g: &Gain<f64, N, M>,
        form: CovarianceForm,
    ) -> Result<(), EstimateError> {
        let (gain, pht) = (g.gain, g.pht);
        let mut covariance = *p;
        match form {
            CovarianceForm::Joseph => {
                // A = I - K H; P+ = A P A^T + K R K^T.
                let mut a = SMatrix::<f64, N, N>::identity();
                matmul(
                    view_mut(&mut a),
                    Accum::Add,
                    view(&gain),
                    view(h),
                    -1.0,
                    Par::Seq,
                );
                let mut kr = SMatrix::<f64, N, M>::zeros();
                matmul(
                    view_mut(&mut kr),
                    Accum::Replace,
                    view(&gain),
                    view(r),
                    1.0,
                    Par::Seq,
                );
                let tmp = self.scratch(N * N);
                let mut ap = MatMut::from_column_major_slice_mut(tmp, N, N);
                matmul(
                    ap.rb_mut(),
                    Accum::Replace,
                    view(&a),
                    view(p),
                    1.0,
                    Par::Seq,
                );
                let mut out = view_mut(&mut covariance);
                matmul(
                    out.rb_mut(),
                    Accum::Replace,
                    ap.rb(),
                    view(&a).transpose(),
                    1.0,
                    Par::Seq,
                );
                matmul(
                    out.rb_mut(),
                    Accum::Add,
                    view(&kr),
                    view(&gain).transpose(),
                    1.0,
                    Par::Seq,
                );
            }
            CovarianceForm::JosephFactored | CovarianceForm::Standard => {
                // B = P - K (H P), H P = (P H^T)^T: the standard form; the
                // factored Joseph form adds (K R - B H^T) K^T.
                matmul(
                    view_mut(&mut covariance),
                    Accum::Add,
                    view(&gain),
                    view(&pht).transpose(),
                    -1.0,
                    Par::Seq,
                );
                if form == CovarianceForm::JosephFactored {
                    let mut d = SMatrix::<f64, N, M>::zeros();
                    matmul(
                        view_mut(&mut d),
                        Accum::Replace,
                        view(&gain),
                        view(r),
                        1.0,
                        Par::Seq,
                    );
                    matmul(
                        view_mut(&mut d),
                        Accum::Add,
                        view(&covariance),
                        view(h).transpose(),
                        -1.0,
                        Par::Seq,
                    );
                    matmul(
                        view_mut(&mut covariance),
                        Accum::Add,
                        view(&d),
                        view(&gain).transpose(),
                        1.0,
                        Par::Seq,
                    );
                }
            }
        }
        committed(commit_mean(p, &covariance))
    }
}
