//! The linear-algebra seam: every covariance kernel of the filters goes through
//! [`Backend`], so another implementation (faer, a dynamic-size one) can slot in
//! without touching the filter API or any model.
//!
//! # Symbols
//! `P` state covariance (`N x N`), `Phi` transition, `Q` process noise, `H`
//! measurement Jacobian (`M x N`), `R` measurement noise (`M x M`),
//! `S = H P H^T + R` innovation covariance, `K = P H^T S^-1` Kalman gain,
//! `L` the lower Cholesky factor of `S` (`S = L L^T`).

use nalgebra::{RealField, SMatrix};

use crate::error::{EstimateError, Quantity};

/// How the posterior covariance is formed from the optimal gain.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum CovarianceForm {
    /// `P+ = (I - K H) P (I - K H)^T + K R K^T` (Joseph, Bucy & Joseph 1968):
    /// symmetric and positive semi-definite by construction, valid for any gain.
    #[default]
    Joseph,
    /// The Joseph expression evaluated by associativity with rank-`M` factors,
    /// never forming `I - K H`: `B = P - K (H P)`, then
    /// `P+ = B + (K R - B H^T) K^T`. About `3 N^2 M` multiply-adds instead of
    /// the product's `2 N^3`; like [`Joseph`](Self::Joseph) it is exact for any
    /// gain (it does not use `K S = P H^T`), so a gain error still enters `P+`
    /// only to second order. Its round-off lies between the two others: for a
    /// near-perfect measurement in `f32` about 10x the product's and 100x
    /// below the standard form's (`tests/backends.rs`).
    JosephFactored,
    /// `P+ = P - K S K^T = (I - K H) P`: cheaper, exact only for the optimal gain,
    /// and the form whose round-off breaks positive definiteness first.
    Standard,
}

/// The gain step of an update: everything computed before the posterior.
#[derive(Debug, Clone, PartialEq)]
pub struct Gain<T: RealField + Copy, const N: usize, const M: usize> {
    /// `P H^T`.
    pub pht: SMatrix<T, N, M>,
    /// Kalman gain `K = P H^T S^-1`.
    pub gain: SMatrix<T, N, M>,
    /// Innovation covariance `S` (symmetrised).
    pub innovation_cov: SMatrix<T, M, M>,
    /// Lower Cholesky factor `L` of `S`.
    pub innovation_chol: SMatrix<T, M, M>,
}

impl<T: RealField + Copy, const N: usize, const M: usize> Gain<T, N, M> {
    /// All zeros: storage for [`Backend::gain`] to fill.
    pub fn zeros() -> Self {
        Self {
            pht: SMatrix::zeros(),
            gain: SMatrix::zeros(),
            innovation_cov: SMatrix::zeros(),
            innovation_chol: SMatrix::zeros(),
        }
    }
}

/// The result of a whole covariance update ([`Backend::update`]).
#[derive(Debug, Clone, PartialEq)]
pub struct GainUpdate<T: RealField + Copy, const N: usize, const M: usize> {
    /// Kalman gain `K`.
    pub gain: SMatrix<T, N, M>,
    /// Innovation covariance `S` (symmetrised).
    pub innovation_cov: SMatrix<T, M, M>,
    /// Lower Cholesky factor `L` of `S`.
    pub innovation_chol: SMatrix<T, M, M>,
    /// Posterior covariance (symmetrised).
    pub covariance: SMatrix<T, N, N>,
}

/// Covariance kernels of the Kalman family.
///
/// An update is two steps, so that a filter can gate on the innovation
/// before paying for the posterior and can have the posterior written into
/// its own covariance: [`gain`](Self::gain), then
/// [`posterior`](Self::posterior). Implementations must not allocate per call
/// on the hot path, must return an error (not garbage) when `S` is not
/// positive definite or a result is not finite, and must leave `P` unchanged
/// when they fail. The reference implementation is [`Nalgebra`]; others are
/// tested against it.
///
/// A backend that counts the work it is given, delegating the arithmetic:
///
/// ```
/// use kestrel_estimate::nalgebra::{Matrix2, SMatrix, Vector2};
/// use kestrel_estimate::{
///     Backend, ConstantVelocity, CovarianceForm, EstimateError, Estimator, Gain,
///     KalmanFilter, Nalgebra,
/// };
///
/// #[derive(Default)]
/// struct Counting { propagations: usize, posteriors: usize }
///
/// impl Backend<f64> for Counting {
///     fn propagate<const N: usize>(
///         &mut self, p: &mut SMatrix<f64, N, N>, phi: &SMatrix<f64, N, N>, q: &SMatrix<f64, N, N>,
///     ) {
///         self.propagations += 1;
///         Nalgebra.propagate(p, phi, q);
///     }
///     fn gain<const N: usize, const M: usize>(
///         &mut self, p: &SMatrix<f64, N, N>, h: &SMatrix<f64, M, N>, r: &SMatrix<f64, M, M>,
///         out: &mut Gain<f64, N, M>,
///     ) -> Result<(), EstimateError> {
///         Nalgebra.gain(p, h, r, out)
///     }
///     fn posterior<const N: usize, const M: usize>(
///         &mut self, p: &mut SMatrix<f64, N, N>, h: &SMatrix<f64, M, N>, r: &SMatrix<f64, M, M>,
///         gain: &Gain<f64, N, M>, form: CovarianceForm,
///     ) -> Result<(), EstimateError> {
///         self.posteriors += 1;
///         Nalgebra.posterior(p, h, r, gain, form)
///     }
/// }
///
/// let mut kf = KalmanFilter::with_backend(Vector2::zeros(), Matrix2::identity(), Counting::default())?;
/// kf.predict(&ConstantVelocity::<f64, 2>::new(0.1), 1.0)?;
/// assert_eq!(kf.backend().propagations, 1);
/// # Ok::<(), EstimateError>(())
/// ```
pub trait Backend<T: RealField + Copy> {
    /// `P <- Phi P Phi^T + Q`. `P` is only written on return. Only the
    /// lower triangle (diagonal included) of the result is used: the filters
    /// commit it with [`commit_lower`](Self::commit_lower), which mirrors it
    /// over the upper triangle, once after any model's
    /// [`propagate_covariance`](crate::ProcessModel::propagate_covariance).
    /// A kernel may write the whole product or leave the strict upper
    /// triangle as it was; either way it must stay finite.
    fn propagate<const N: usize>(
        &mut self,
        p: &mut SMatrix<T, N, N>,
        phi: &SMatrix<T, N, N>,
        q: &SMatrix<T, N, N>,
    );

    /// `P H^T`, `S = H P H^T + R` (symmetrised), the Cholesky factor of `S`
    /// and the gain `K = P H^T S^-1`, written into `out` (storage the caller
    /// owns, so that nothing large is returned by value). Fails when `S` is
    /// not finite or not positive definite, or `K` is not finite; `out` is
    /// then unspecified.
    fn gain<const N: usize, const M: usize>(
        &mut self,
        p: &SMatrix<T, N, N>,
        h: &SMatrix<T, M, N>,
        r: &SMatrix<T, M, M>,
        out: &mut Gain<T, N, M>,
    ) -> Result<(), EstimateError>;

    /// The posterior covariance in `form` for `gain` (computed by
    /// [`gain`](Self::gain) from the same `P`, `H`, `R`), made exactly
    /// symmetric and written into `p`: the mean with its transpose
    /// ([`symmetrize_into`]), or, for the products of the Joseph form, which
    /// are symmetric by construction, the lower triangle mirrored
    /// ([`commit_lower`](Self::commit_lower)). Fails, leaving `p` unchanged,
    /// when it is not finite.
    fn posterior<const N: usize, const M: usize>(
        &mut self,
        p: &mut SMatrix<T, N, N>,
        h: &SMatrix<T, M, N>,
        r: &SMatrix<T, M, M>,
        gain: &Gain<T, N, M>,
        form: CovarianceForm,
    ) -> Result<(), EstimateError>;

    /// `dst <-` the lower triangle of `src` (diagonal included) mirrored over
    /// the upper one ([`mirror_lower_into`]), when every entry of `src` is
    /// finite; false, leaving `dst` unchanged, otherwise. The filters commit
    /// every covariance they compute through this, so that kernels need only
    /// compute the lower triangle of a symmetric product; a backend may
    /// override it with faster code of the same result, bit for bit.
    fn commit_lower<const N: usize>(
        &mut self,
        dst: &mut SMatrix<T, N, N>,
        src: &SMatrix<T, N, N>,
    ) -> bool {
        if !all_finite(src) {
            return false;
        }
        mirror_lower_into(dst, src);
        true
    }

    /// Both steps on a copy of `p`: gain, innovation covariance and
    /// posterior, for callers without a filter (the filters call the two
    /// steps themselves).
    fn update<const N: usize, const M: usize>(
        &mut self,
        p: &SMatrix<T, N, N>,
        h: &SMatrix<T, M, N>,
        r: &SMatrix<T, M, M>,
        form: CovarianceForm,
    ) -> Result<GainUpdate<T, N, M>, EstimateError> {
        let mut g = Gain::zeros();
        self.gain(p, h, r, &mut g)?;
        let mut covariance = *p;
        self.posterior(&mut covariance, h, r, &g, form)?;
        Ok(GainUpdate {
            gain: g.gain,
            innovation_cov: g.innovation_cov,
            innovation_chol: g.innovation_chol,
            covariance,
        })
    }
}

/// `dst(i, j) <- src(max(i, j), min(i, j))`: the lower triangle of `src`
/// (diagonal included) copied and mirrored over the upper triangle, exactly
/// symmetric. The commit of every covariance the filters compute
/// ([`Backend::commit_lower`]).
pub fn mirror_lower_into<T: RealField + Copy, const N: usize>(
    dst: &mut SMatrix<T, N, N>,
    src: &SMatrix<T, N, N>,
) {
    mirror_lower_into_inline(&mut dst.data.0, &src.data.0)
}

/// [`mirror_lower_into`], inlined into the caller.
#[inline(always)]
pub(crate) fn mirror_lower_into_inline<T: RealField + Copy, const N: usize>(
    d: &mut [[T; N]; N],
    s: &[[T; N]; N],
) {
    // Column j of dst: rows above the diagonal from row j of src, the rest
    // from column j of src (d[j][i] is dst(i, j)).
    for j in 0..N {
        for i in 0..j {
            d[j][i] = s[i][j];
        }
        d[j][j..].copy_from_slice(&s[j][j..]);
    }
}

/// `dst <- (src + src^T) / 2`, evaluated as `src/2 + src^T/2` (no overflow
/// for finite entries; the diagonal is copied), in one pass that writes
/// `dst` column by column: the symmetrisation and the copy into place at
/// once. The interior goes in 4 x 4 blocks, each read as whole column
/// segments of the block and of its mirror (the transposition happens in
/// registers instead of through strided loads).
pub fn symmetrize_into<T: RealField + Copy, const N: usize>(
    dst: &mut SMatrix<T, N, N>,
    src: &SMatrix<T, N, N>,
) {
    symmetrize_into_inline(&mut dst.data.0, &src.data.0)
}

/// [`symmetrize_into`], inlined into the caller (a backend's kernels compiled
/// for other target features).
#[inline(always)]
pub(crate) fn symmetrize_into_inline<T: RealField + Copy, const N: usize>(
    d: &mut [[T; N]; N],
    s: &[[T; N]; N],
) {
    let half = T::one() / (T::one() + T::one());
    let nb = N / 4 * 4;
    for c0 in (0..nb).step_by(4) {
        for r0 in (0..nb).step_by(4) {
            // a[c][r] = src(r0 + r, c0 + c); b[c][r] = src(c0 + r, r0 + c).
            let mut a = [[T::zero(); 4]; 4];
            let mut b = [[T::zero(); 4]; 4];
            for c in 0..4 {
                a[c].copy_from_slice(&s[c0 + c][r0..r0 + 4]);
                b[c].copy_from_slice(&s[r0 + c][c0..c0 + 4]);
            }
            for c in 0..4 {
                let mut out = [T::zero(); 4];
                for r in 0..4 {
                    out[r] = a[c][r] * half + b[r][c] * half;
                }
                d[c0 + c][r0..r0 + 4].copy_from_slice(&out);
            }
        }
    }
    // The rows and columns past the last whole block.
    for j in 0..N {
        let from = if j < nb { nb } else { 0 };
        for i in from..N {
            d[j][i] = s[j][i] * half + s[i][j] * half;
        }
    }
    for j in 0..N {
        d[j][j] = s[j][j];
    }
}

/// Make a square matrix exactly symmetric: `A <- (A + A^T) / 2`.
pub fn symmetrize<T: RealField + Copy, const N: usize>(a: &mut SMatrix<T, N, N>) {
    let half = T::one() / (T::one() + T::one());
    // On the raw column-major storage (`d[j][i]` is `a(i, j)`): indices the
    // compiler can check once, instead of per element.
    let d = &mut a.data.0;
    for j in 0..N {
        for i in (j + 1)..N {
            let v = (d[j][i] + d[i][j]) * half;
            d[j][i] = v;
            d[i][j] = v;
        }
    }
}

/// True when every entry is finite.
pub fn all_finite<T: RealField + Copy, const R: usize, const C: usize>(
    a: &SMatrix<T, R, C>,
) -> bool {
    all_finite_inline(&a.data.0)
}

/// [`all_finite`], inlined into the caller.
#[inline(always)]
pub(crate) fn all_finite_inline<T: RealField + Copy, const R: usize, const C: usize>(
    a: &[[T; R]; C],
) -> bool {
    // `v * 0` is zero for finite `v` and NaN for infinities and NaN; summed
    // per row over the columns (lane-wise, no reassociation), the check
    // vectorises instead of branching on every entry.
    let mut acc = [T::zero(); R];
    for col in a {
        for (s, v) in acc.iter_mut().zip(col) {
            *s += *v * T::zero();
        }
    }
    acc.iter().all(|s| *s == T::zero())
}

/// The default backend: nalgebra's stack-allocated const-generic matrices.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Nalgebra;

impl<T: RealField + Copy> Backend<T> for Nalgebra {
    fn propagate<const N: usize>(
        &mut self,
        p: &mut SMatrix<T, N, N>,
        phi: &SMatrix<T, N, N>,
        q: &SMatrix<T, N, N>,
    ) {
        let phi_p = phi * *p;
        let mut out = q.clone_owned();
        out.gemm(T::one(), &phi_p, &phi.transpose(), T::one());
        *p = out;
    }

    fn gain<const N: usize, const M: usize>(
        &mut self,
        p: &SMatrix<T, N, N>,
        h: &SMatrix<T, M, N>,
        r: &SMatrix<T, M, M>,
        out: &mut Gain<T, N, M>,
    ) -> Result<(), EstimateError> {
        let pht: SMatrix<T, N, M> = p * h.transpose();
        let mut s: SMatrix<T, M, M> = h * pht + r;
        symmetrize(&mut s);
        *out = gain_checked(pht, s)?;
        Ok(())
    }

    fn posterior<const N: usize, const M: usize>(
        &mut self,
        p: &mut SMatrix<T, N, N>,
        h: &SMatrix<T, M, N>,
        r: &SMatrix<T, M, M>,
        g: &Gain<T, N, M>,
        form: CovarianceForm,
    ) -> Result<(), EstimateError> {
        let (gain, pht) = (&g.gain, &g.pht);
        let covariance: SMatrix<T, N, N> = match form {
            CovarianceForm::Joseph => {
                let a = SMatrix::<T, N, N>::identity() - gain * h;
                let kr = gain * r;
                a * *p * a.transpose() + kr * gain.transpose()
            }
            CovarianceForm::JosephFactored | CovarianceForm::Standard => {
                // B = P - K (H P) with H P = (P H^T)^T (P is symmetric): the
                // standard form; the factored Joseph form adds
                // (K R - B H^T) K^T.
                let b = *p - gain * pht.transpose();
                if form == CovarianceForm::JosephFactored {
                    b + (gain * r - b * h.transpose()) * gain.transpose()
                } else {
                    b
                }
            }
        };
        committed(commit_mean(p, &covariance))
    }
}

/// `Err(NonFinite { what: UpdatedState })` unless every entry of `m` is
/// finite: the check of each intermediate of an update. Shared by the
/// backends.
pub(crate) fn ensure_finite_update<T: RealField + Copy, const R: usize, const C: usize>(
    m: &SMatrix<T, R, C>,
) -> Result<(), EstimateError> {
    if all_finite(m) {
        Ok(())
    } else {
        Err(EstimateError::NonFinite {
            what: Quantity::UpdatedState,
        })
    }
}

/// The Cholesky factor of the (symmetrised) `S`, which must be finite and
/// positive definite.
fn factor<T: RealField + Copy, const M: usize>(
    s: &SMatrix<T, M, M>,
) -> Result<nalgebra::Cholesky<T, nalgebra::Const<M>>, EstimateError> {
    ensure_finite_update(s)?;
    nalgebra::Cholesky::new(*s).ok_or(EstimateError::InnovationNotPositiveDefinite)
}

/// The gain from `P H^T` and the symmetrised `S`, checked for finiteness, as
/// a [`Gain`]: `K^T = S^-1 (P H^T)^T` is solved with the Cholesky factor of
/// `S` ([`factor`]) instead of an inverse. Shared by the nalgebra-based
/// backends.
pub(crate) fn gain_checked<T: RealField + Copy, const N: usize, const M: usize>(
    pht: SMatrix<T, N, M>,
    s: SMatrix<T, M, M>,
) -> Result<Gain<T, N, M>, EstimateError> {
    let chol = factor(&s)?;
    let gain = chol.solve(&pht.transpose()).transpose();
    ensure_finite_update(&gain)?;
    Ok(Gain {
        pht,
        gain,
        innovation_cov: s,
        innovation_chol: chol.l(),
    })
}

/// `dst <- (src + src^T) / 2` if `src` is finite (false, `dst` unchanged,
/// otherwise): the commit of a posterior whose intermediates are not
/// symmetric. Shared by the backends.
pub(crate) fn commit_mean<T: RealField + Copy, const N: usize>(
    dst: &mut SMatrix<T, N, N>,
    src: &SMatrix<T, N, N>,
) -> bool {
    if !all_finite(src) {
        return false;
    }
    symmetrize_into(dst, src);
    true
}

/// The result of a backend's posterior from its commit ([`commit_mean`] or
/// [`Backend::commit_lower`]): `Err(NonFinite { what: UpdatedState })` when
/// the posterior was not finite (and `P` was left unchanged). Shared by the
/// backends.
pub(crate) fn committed(ok: bool) -> Result<(), EstimateError> {
    if ok {
        Ok(())
    } else {
        Err(EstimateError::NonFinite {
            what: Quantity::UpdatedState,
        })
    }
}
