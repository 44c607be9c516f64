//! The `Simd` backend: the covariance kernels of [`Nalgebra`](crate::Nalgebra)
//! written out for fixed sizes, on the filter's own column-major storage.
//!
//! Every product is a sequence of column updates `c_j += a_k b_kj` over whole
//! columns: with `N` a const generic, the compiler unrolls the row loop, keeps
//! the output column in vector registers and vectorises across rows. On
//! `x86_64` with `std` the kernels are compiled three times ([`SimdTier`]):
//! portable (the build target's features, SSE2 by default), AVX2 + FMA
//! (4-lane columns) and AVX-512 (8-lane columns: 18 rows are two full
//! vectors and a 2-lane tail instead of four and a tail), and the best the CPU
//! has is chosen at run time ([`Simd::tier`]; [`Simd::limit_tier`] caps it,
//! for side-by-side measurements). Every tier evaluates each entry by the
//! same sequence of fused multiply-adds, so the FMA tiers agree bit for bit
//! (tested for every tail length). `no_std` and other architectures get the
//! portable kernels.
//!
//! The `M x M` innovation covariance is factorised by a fixed-size
//! square-root-free Cholesky (`S = L_u D L_u^T`), and the solve for the gain
//! `K = P H^T S^-1` runs over whole columns of `K`; the Cholesky factor the
//! gain step returns is formed from `L_u` and `D` off that chain.
//!
//! With FMA the products round once per multiply-add instead of twice: results
//! differ from [`Nalgebra`](crate::Nalgebra) at the round-off level (tested to
//! 1e-12 relative, `tests/backends.rs`), never in the algorithm: each
//! [`CovarianceForm`] is evaluated as in the reference.
//!
//! # Symbols
//! As in [`backend`](crate::backend): `P`, `Phi`, `Q`, `H`, `R`, `S`, `K`.

use core::mem::MaybeUninit;

use nalgebra::{RealField, SMatrix, SVector};

use crate::backend::{
    Backend, CovarianceForm, Gain, all_finite_inline, committed, ensure_finite_update,
    mirror_lower_into_inline, symmetrize, symmetrize_into_inline,
};
use crate::error::EstimateError;

/// Hand-written fixed-size kernels, vectorised across rows, the best
/// [`SimdTier`] of the CPU chosen at run time (AVX-512, AVX2 + FMA, or the
/// portable build). Zero-sized: no workspace, no allocation.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Simd;

/// Which compilation of the kernels runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum SimdTier {
    /// The build target's own features (SSE2 on the default `x86_64`
    /// target; FMA only if the target has it).
    Portable,
    /// AVX2 + FMA, 4-lane `f64` columns.
    Avx2Fma,
    /// AVX-512 (F, VL) + FMA, 8-lane `f64` columns.
    Avx512,
}

impl SimdTier {
    /// `"portable"`, `"avx2+fma"` or `"avx512"`.
    pub fn as_str(self) -> &'static str {
        match self {
            SimdTier::Portable => "portable",
            SimdTier::Avx2Fma => "avx2+fma",
            SimdTier::Avx512 => "avx512",
        }
    }

    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    fn code(self) -> u8 {
        match self {
            SimdTier::Portable => 0,
            SimdTier::Avx2Fma => 1,
            SimdTier::Avx512 => 2,
        }
    }
}

/// The cap set by [`Simd::limit_tier`] (a [`SimdTier::code`]; 255: none).
#[cfg(all(feature = "std", target_arch = "x86_64"))]
static TIER_CAP: core::sync::atomic::AtomicU8 = core::sync::atomic::AtomicU8::new(255);

impl Simd {
    /// Whether this process runs fused multiply-adds (an FMA tier, or a
    /// build target with FMA).
    pub fn uses_fma() -> bool {
        BUILD_FMA != 0 || Self::tier() != SimdTier::Portable
    }

    /// The best tier this CPU (or the build target) supports.
    pub fn best_tier() -> SimdTier {
        best_tier()
    }

    /// The tier the kernels run now: [`Self::best_tier`], or less where
    /// [`Self::limit_tier`] capped it.
    pub fn tier() -> SimdTier {
        current_tier()
    }

    /// Cap the tier for the whole process (`None`: no cap); returns the tier
    /// now in effect. For measuring tiers side by side on one machine: the
    /// results of the FMA tiers are identical, only their speed differs.
    #[cfg(feature = "std")]
    pub fn limit_tier(cap: Option<SimdTier>) -> SimdTier {
        #[cfg(target_arch = "x86_64")]
        TIER_CAP.store(
            cap.map_or(255, SimdTier::code),
            core::sync::atomic::Ordering::Relaxed,
        );
        #[cfg(not(target_arch = "x86_64"))]
        let _ = cap;
        current_tier()
    }
}

#[cfg(all(feature = "std", target_arch = "x86_64"))]
fn best_tier() -> SimdTier {
    if std::is_x86_feature_detected!("avx512f")
        && std::is_x86_feature_detected!("avx512vl")
        && std::is_x86_feature_detected!("avx2")
        && std::is_x86_feature_detected!("fma")
    {
        SimdTier::Avx512
    } else if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
        SimdTier::Avx2Fma
    } else {
        SimdTier::Portable
    }
}

#[cfg(not(all(feature = "std", target_arch = "x86_64")))]
fn best_tier() -> SimdTier {
    SimdTier::Portable
}

#[cfg(all(feature = "std", target_arch = "x86_64"))]
#[inline]
fn current_tier() -> SimdTier {
    let best = best_tier();
    match TIER_CAP.load(core::sync::atomic::Ordering::Relaxed) {
        0 => SimdTier::Portable,
        1 if best == SimdTier::Avx512 => SimdTier::Avx2Fma,
        _ => best,
    }
}

#[cfg(not(all(feature = "std", target_arch = "x86_64")))]
#[inline]
fn current_tier() -> SimdTier {
    SimdTier::Portable
}

/// `acc + a b`, fused when `FMA > 0`.
///
/// `FMA` is the kernels' level: 0 separate multiply and add, 1 fused with
/// output columns in pairs (AVX2: sixteen registers), 2 fused with columns
/// in fours where that keeps more chains in flight (AVX-512: thirty-two
/// registers, and 18 rows are only three vectors per column). Every level
/// evaluates each entry by the same sequence of operations as level 1; the
/// grouping of columns changes only which run together.
#[inline(always)]
fn madd<T: RealField + Copy, const FMA: u8>(acc: T, a: T, b: T) -> T {
    if FMA > 0 {
        a.mul_add(b, acc)
    } else {
        acc + a * b
    }
}

/// `c <- c + alpha a b` (`a`: `R x K`, `b`: `K x C`, column-major arrays).
#[inline(always)]
fn gemm_nn<T: RealField + Copy, const R: usize, const K: usize, const C: usize, const FMA: u8>(
    c: &mut [[T; R]; C],
    alpha: T,
    a: &[[T; R]; K],
    b: &[[T; K]; C],
) {
    gemm::<T, R, K, C, FMA>(c, alpha, a, |k, j| b[j][k]);
}

/// `c <- c + alpha a b^T` (`a`: `R x K`, `b`: `C x K`).
#[inline(always)]
fn gemm_nt<T: RealField + Copy, const R: usize, const K: usize, const C: usize, const FMA: u8>(
    c: &mut [[T; R]; C],
    alpha: T,
    a: &[[T; R]; K],
    b: &[[T; C]; K],
) {
    gemm::<T, R, K, C, FMA>(c, alpha, a, |k, j| b[k][j]);
}

/// `c <- alpha a b` (`a`: `R x K`, `b`: `K x C`), `c` not read.
#[inline(always)]
fn gemm_nn_set<
    T: RealField + Copy,
    const R: usize,
    const K: usize,
    const C: usize,
    const FMA: u8,
>(
    c: &mut [[T; R]; C],
    alpha: T,
    a: &[[T; R]; K],
    b: &[[T; K]; C],
) {
    gemm_init::<T, R, K, C, FMA>(&mut Out::Init(c), Start::Zero, alpha, a, |k, j| b[j][k]);
}

/// `c <- alpha a b^T` (`a`: `R x K`, `b`: `C x K`), `c` not read.
#[inline(always)]
fn gemm_nt_set<
    T: RealField + Copy,
    const R: usize,
    const K: usize,
    const C: usize,
    const FMA: u8,
>(
    c: &mut [[T; R]; C],
    alpha: T,
    a: &[[T; R]; K],
    b: &[[T; C]; K],
) {
    gemm_init::<T, R, K, C, FMA>(&mut Out::Init(c), Start::Zero, alpha, a, |k, j| b[k][j]);
}

/// Where the accumulators of [`gemm_init`] start. `Zero` and `From` do not
/// read `c`: a product into freshly zeroed storage would otherwise load
/// right behind the zeroing stores, which the CPU cannot forward (measured:
/// a quarter of an 18-state update).
#[derive(Clone, Copy)]
enum Start<'a, T, const R: usize, const C: usize> {
    /// From `c` itself (`c += ...`).
    Acc,
    /// From zero (`c = ...`).
    Zero,
    /// From another matrix (`c = init + ...`).
    From(&'a [[T; R]; C]),
}

impl<T: RealField + Copy, const R: usize, const C: usize> Start<'_, T, R, C> {
    /// The starting value of column `j` of `c` (initialised storage).
    #[inline(always)]
    fn column(self, c: &[[T; R]; C], j: usize) -> [T; R] {
        match self {
            Start::Acc => c[j],
            Start::Zero => [T::zero(); R],
            Start::From(v) => v[j],
        }
    }
}

/// Where [`gemm_init`] writes its columns: into initialised storage, or into
/// new storage ([`gemm_new`]), which it fills column by column without the
/// zeroing that would come first (a memset of the whole matrix per product,
/// measured: about 4 % of an 18-state predict + update).
enum Out<'a, T, const R: usize, const C: usize> {
    /// Initialised storage, read when the product accumulates onto it.
    Init(&'a mut [[T; R]; C]),
    /// Storage every column of which the product writes.
    Uninit(&'a mut MaybeUninit<[[T; R]; C]>),
}

/// `alpha a B`, or `from + alpha a B`, written into the new storage `m`
/// (`B(k, j) = b(k, j)`); returns it, initialised, by reference (a move of
/// the matrix out of the `MaybeUninit` would cost the copy the product
/// saved).
#[inline(always)]
fn gemm_new<
    'm,
    T: RealField + Copy,
    const R: usize,
    const K: usize,
    const C: usize,
    const FMA: u8,
>(
    m: &'m mut MaybeUninit<[[T; R]; C]>,
    from: Option<&[[T; R]; C]>,
    alpha: T,
    a: &[[T; R]; K],
    b: impl Fn(usize, usize) -> T,
) -> &'m mut [[T; R]; C] {
    let init = match from {
        Some(v) => Start::From(v),
        None => Start::Zero,
    };
    gemm_init::<T, R, K, C, FMA>(&mut Out::Uninit(m), init, alpha, a, b);
    // SAFETY: `gemm_init` writes every column of `m`: `j` and `j + C / 2`
    // for each `j < C / 2`, and `C - 1` when `C` is odd; a `[[T; R]; C]` of
    // written `T: Copy` values is initialised.
    #[allow(unsafe_code)]
    unsafe {
        m.assume_init_mut()
    }
}

/// `c <- c + alpha a B` with `B(k, j) = b(k, j)`. Output columns go in
/// pairs `(j, j + C/2)`: two independent chains of multiply-adds per row
/// vector (enough in flight to cover the FMA latency) sharing the loads of
/// `a`'s columns. The pair is not adjacent in memory, so the vectoriser keeps
/// each column's rows aligned with `a`'s instead of fusing the two columns
/// into one misaligned run.
#[inline(always)]
fn gemm<T: RealField + Copy, const R: usize, const K: usize, const C: usize, const FMA: u8>(
    c: &mut [[T; R]; C],
    alpha: T,
    a: &[[T; R]; K],
    b: impl Fn(usize, usize) -> T,
) {
    gemm_init::<T, R, K, C, FMA>(&mut Out::Init(c), Start::Acc, alpha, a, b);
}

/// [`gemm`] with the accumulators started as `init` says.
#[inline(always)]
fn gemm_init<T: RealField + Copy, const R: usize, const K: usize, const C: usize, const FMA: u8>(
    c: &mut Out<'_, T, R, C>,
    init: Start<'_, T, R, C>,
    alpha: T,
    a: &[[T; R]; K],
    b: impl Fn(usize, usize) -> T,
) {
    let start = |c: &Out<'_, T, R, C>, j: usize| match (init, c) {
        (Start::Acc, Out::Init(c)) => c[j],
        // `gemm_new` never starts from uninitialised storage.
        (Start::Acc, Out::Uninit(_)) | (Start::Zero, _) => [T::zero(); R],
        (Start::From(v), _) => v[j],
    };
    let put = |c: &mut Out<'_, T, R, C>, j: usize, col: [T; R]| match c {
        Out::Init(c) => c[j] = col,
        Out::Uninit(m) => {
            assert!(j < C);
            // SAFETY: column `j < C` of the array behind `m`.
            #[allow(unsafe_code)]
            unsafe {
                m.as_mut_ptr().cast::<[T; R]>().add(j).write(col)
            }
        }
    };
    // The columns run as one plain chain each, all but the last of an odd
    // `C` (below); at level 2 in fours `(j, j + q, j + 2q, j + 3q)`, the
    // rest in pairs; else in pairs `(j, j + C/2)`.
    let plain = C - C % 2;
    let quads = if FMA >= 2 { plain / 4 } else { 0 };
    for j in 0..quads {
        let (j0, j1, j2, j3) = (j, j + quads, j + 2 * quads, j + 3 * quads);
        let mut acc0 = start(c, j0);
        let mut acc1 = start(c, j1);
        let mut acc2 = start(c, j2);
        let mut acc3 = start(c, j3);
        for k in 0..K {
            let s0 = alpha * b(k, j0);
            let s1 = alpha * b(k, j1);
            let s2 = alpha * b(k, j2);
            let s3 = alpha * b(k, j3);
            for i in 0..R {
                acc0[i] = madd::<T, FMA>(acc0[i], a[k][i], s0);
                acc1[i] = madd::<T, FMA>(acc1[i], a[k][i], s1);
                acc2[i] = madd::<T, FMA>(acc2[i], a[k][i], s2);
                acc3[i] = madd::<T, FMA>(acc3[i], a[k][i], s3);
            }
        }
        put(c, j0, acc0);
        put(c, j1, acc1);
        put(c, j2, acc2);
        put(c, j3, acc3);
    }
    let done = 4 * quads;
    let half = (plain - done) / 2;
    for j in 0..half {
        let (j0, j1) = (done + j, done + j + half);
        let mut acc0 = start(c, j0);
        let mut acc1 = start(c, j1);
        for k in 0..K {
            let s0 = alpha * b(k, j0);
            let s1 = alpha * b(k, j1);
            for i in 0..R {
                acc0[i] = madd::<T, FMA>(acc0[i], a[k][i], s0);
                acc1[i] = madd::<T, FMA>(acc1[i], a[k][i], s1);
            }
        }
        put(c, j0, acc0);
        put(c, j1, acc1);
    }
    if C % 2 == 1 {
        let j = C - 1;
        let mut even = start(c, j);
        let mut odd = [T::zero(); R];
        let mut k = 0;
        while k + 1 < K {
            let s0 = alpha * b(k, j);
            let s1 = alpha * b(k + 1, j);
            for i in 0..R {
                even[i] = madd::<T, FMA>(even[i], a[k][i], s0);
                odd[i] = madd::<T, FMA>(odd[i], a[k + 1][i], s1);
            }
            k += 2;
        }
        if k < K {
            let s = alpha * b(k, j);
            for i in 0..R {
                even[i] = madd::<T, FMA>(even[i], a[k][i], s);
            }
        }
        let mut col = even;
        for i in 0..R {
            col[i] += odd[i];
        }
        put(c, j, col);
    }
}

/// `c <- init + alpha a B` on the lower part of the square `c` only: column
/// `j` from row `4 floor(j / 4)` down, the rows above left as they were
/// (the commit mirrors the lower triangle, [`Backend::commit_lower`]); about
/// a third fewer multiply-adds than the whole product at N = 18. The columns
/// go in pairs of one 4-column block, sharing the loads of `a`'s columns;
/// each block's first row is a constant of its instantiation (blocks past
/// the sixteenth start at row 0), so that the row loop unrolls into whole
/// vectors as in [`gemm_init`].
#[inline(always)]
fn gemm_lower<T: RealField + Copy, const R: usize, const K: usize, const FMA: u8>(
    c: &mut [[T; R]; R],
    init: Start<'_, T, R, R>,
    alpha: T,
    a: &[[T; R]; K],
    b: impl Fn(usize, usize) -> T,
) {
    let mut j = 0;
    while j < R {
        // Level 2: a whole 4-column block of more than 12 rows at once (same
        // operations per entry as its two pairs).
        let quad = FMA >= 2 && j % 4 == 0 && j + 4 <= R && R - j > 12;
        macro_rules! blocks {
            ($($blk:literal)*) => {
                match (j / 4, quad) {
                    $(($blk, false) => lower_pair::<T, R, K, { $blk * 4 }, FMA>(c, init, alpha, a, &b, j),
                      ($blk, true) => lower_quad::<T, R, K, { $blk * 4 }, FMA>(c, init, alpha, a, &b, j),)*
                    (_, false) => lower_pair::<T, R, K, 0, FMA>(c, init, alpha, a, &b, j),
                    (_, true) => lower_quad::<T, R, K, 0, FMA>(c, init, alpha, a, &b, j),
                }
            };
        }
        blocks!(0 1 2 3 4 5 6 7 8 9 10 11 12 13 14 15);
        j += if quad { 4 } else { 2 };
    }
}

/// Columns `j0` and `j0 + 1` (only `j0` when it is the last) of
/// [`gemm_lower`], rows `R0..R`.
#[inline(always)]
fn lower_pair<
    T: RealField + Copy,
    const R: usize,
    const K: usize,
    const R0: usize,
    const FMA: u8,
>(
    c: &mut [[T; R]; R],
    init: Start<'_, T, R, R>,
    alpha: T,
    a: &[[T; R]; K],
    b: &impl Fn(usize, usize) -> T,
    j0: usize,
) {
    let j1 = if j0 + 1 < R { j0 + 1 } else { j0 };
    let start = |c: &[[T; R]; R], j: usize| init.column(c, j);
    let mut acc0 = start(c, j0);
    let mut acc1 = start(c, j1);
    if R - R0.min(R) > 12 {
        for k in 0..K {
            let s0 = alpha * b(k, j0);
            let s1 = alpha * b(k, j1);
            for i in R0..R {
                acc0[i] = madd::<T, FMA>(acc0[i], a[k][i], s0);
                acc1[i] = madd::<T, FMA>(acc1[i], a[k][i], s1);
            }
        }
    } else {
        // Three vectors or fewer per column: too few chains of
        // multiply-adds in flight to cover their latency, so the even and
        // odd k go into separate accumulators.
        let mut odd0 = [T::zero(); R];
        let mut odd1 = [T::zero(); R];
        let mut k = 0;
        while k + 1 < K {
            let (s0, s1) = (alpha * b(k, j0), alpha * b(k, j1));
            let (t0, t1) = (alpha * b(k + 1, j0), alpha * b(k + 1, j1));
            for i in R0..R {
                acc0[i] = madd::<T, FMA>(acc0[i], a[k][i], s0);
                acc1[i] = madd::<T, FMA>(acc1[i], a[k][i], s1);
                odd0[i] = madd::<T, FMA>(odd0[i], a[k + 1][i], t0);
                odd1[i] = madd::<T, FMA>(odd1[i], a[k + 1][i], t1);
            }
            k += 2;
        }
        if k < K {
            let (s0, s1) = (alpha * b(k, j0), alpha * b(k, j1));
            for i in R0..R {
                acc0[i] = madd::<T, FMA>(acc0[i], a[k][i], s0);
                acc1[i] = madd::<T, FMA>(acc1[i], a[k][i], s1);
            }
        }
        for i in R0..R {
            acc0[i] += odd0[i];
            acc1[i] += odd1[i];
        }
    }
    c[j0][R0..].copy_from_slice(&acc0[R0..]);
    c[j1][R0..].copy_from_slice(&acc1[R0..]);
}

/// Columns `j0..j0 + 4` of [`gemm_lower`], rows `R0..R`, for a block of more
/// than 12 rows: the entries of [`lower_pair`] for the block's two pairs, by
/// the same operations, with four accumulator chains sharing each load of
/// `a`'s column. (Shorter blocks stay in pairs: four columns with split even
/// and odd chains measured slower, 646 against 546 ns for the 18-state
/// predict.)
#[inline(always)]
fn lower_quad<
    T: RealField + Copy,
    const R: usize,
    const K: usize,
    const R0: usize,
    const FMA: u8,
>(
    c: &mut [[T; R]; R],
    init: Start<'_, T, R, R>,
    alpha: T,
    a: &[[T; R]; K],
    b: &impl Fn(usize, usize) -> T,
    j0: usize,
) {
    let start = |c: &[[T; R]; R], j: usize| init.column(c, j);
    let js = [j0, j0 + 1, j0 + 2, j0 + 3];
    let mut acc0 = start(c, js[0]);
    let mut acc1 = start(c, js[1]);
    let mut acc2 = start(c, js[2]);
    let mut acc3 = start(c, js[3]);
    // Only for blocks of more than 12 rows (see `gemm_lower`): one plain
    // chain per entry, as `lower_pair` runs them there.
    debug_assert!(R - R0.min(R) > 12);
    for k in 0..K {
        let (s0, s1) = (alpha * b(k, js[0]), alpha * b(k, js[1]));
        let (s2, s3) = (alpha * b(k, js[2]), alpha * b(k, js[3]));
        for i in R0..R {
            acc0[i] = madd::<T, FMA>(acc0[i], a[k][i], s0);
            acc1[i] = madd::<T, FMA>(acc1[i], a[k][i], s1);
            acc2[i] = madd::<T, FMA>(acc2[i], a[k][i], s2);
            acc3[i] = madd::<T, FMA>(acc3[i], a[k][i], s3);
        }
    }
    c[js[0]][R0..].copy_from_slice(&acc0[R0..]);
    c[js[1]][R0..].copy_from_slice(&acc1[R0..]);
    c[js[2]][R0..].copy_from_slice(&acc2[R0..]);
    c[js[3]][R0..].copy_from_slice(&acc3[R0..]);
}

/// `Phi P Phi^T + Q`, lower part ([`gemm_lower`]; mirrored by the filter,
/// see [`Backend::propagate`]).
#[inline(always)]
fn propagate_kernel<T: RealField + Copy, const N: usize, const FMA: u8>(
    p: &mut SMatrix<T, N, N>,
    phi: &SMatrix<T, N, N>,
    q: &SMatrix<T, N, N>,
) {
    // T = Phi P reads P once; P is then overwritten in place, the products
    // accumulating onto Q's columns (no copies in or out).
    let pd = &p.data.0;
    let mut t = MaybeUninit::uninit();
    let t = gemm_new::<T, N, N, N, FMA>(&mut t, None, T::one(), &phi.data.0, |k, j| pd[j][k]);
    let phi = &phi.data.0;
    gemm_lower::<T, N, N, FMA>(
        &mut p.data.0,
        Start::From(&q.data.0),
        T::one(),
        t,
        |k, j| phi[k][j],
    );
}

/// The gain step into `g`: `P H^T`, `S = H P H^T + R` (symmetrised), its
/// factors ([`ldl_kernel`]), `K` ([`gain_kernel`]) and the Cholesky factor
/// ([`cholesky_from_ldl`]), each written in place.
#[inline(always)]
fn gain_step_kernel<T: RealField + Copy, const N: usize, const M: usize, const FMA: u8>(
    p: &SMatrix<T, N, N>,
    h: &SMatrix<T, M, N>,
    r: &SMatrix<T, M, M>,
    g: &mut Gain<T, N, M>,
) -> Result<(), EstimateError> {
    gemm_nt_set::<T, N, N, M, FMA>(&mut g.pht.data.0, T::one(), &p.data.0, &h.data.0);
    let pht = &g.pht.data.0;
    gemm_init::<T, M, N, M, FMA>(
        &mut Out::Init(&mut g.innovation_cov.data.0),
        Start::From(&r.data.0),
        T::one(),
        &h.data.0,
        |k, j| pht[j][k],
    );
    symmetrize(&mut g.innovation_cov);
    ensure_finite_update(&g.innovation_cov)?;
    let mut lu = [[T::zero(); M]; M];
    let (mut dd, mut inv) = ([T::zero(); M], [T::zero(); M]);
    if !ldl_kernel::<T, M, FMA>(&g.innovation_cov.data.0, &mut lu, &mut dd, &mut inv) {
        return Err(EstimateError::InnovationNotPositiveDefinite);
    }
    gain_kernel::<T, N, M, FMA>(&g.pht.data.0, &lu, &inv, &mut g.gain.data.0);
    cholesky_from_ldl(&lu, &dd, &mut g.innovation_chol.data.0);
    ensure_finite_update(&g.gain)
}

/// `S = L_u D L_u^T` (`L_u` unit lower triangular, `D` diagonal), the
/// square-root-free form of the Cholesky factorisation (Golub & Van Loan,
/// *Matrix Computations*, 4.1.2), left-looking by columns: `lu[k][i]` is
/// `L_u(i, k)` (below the diagonal), `inv[j]` is `1 / D_jj`, `dd[j]` is
/// `D_jj`. Each column costs one division on the dependency chain from one
/// column to the next, where the Cholesky factor costs a square root and a
/// division (the factor itself, [`cholesky_from_ldl`], comes off that
/// chain). False when a pivot is not positive (`S` not positive definite,
/// or NaN).
#[inline(always)]
fn ldl_kernel<T: RealField + Copy, const M: usize, const FMA: u8>(
    s: &[[T; M]; M],
    lu: &mut [[T; M]; M],
    dd: &mut [T; M],
    inv: &mut [T; M],
) -> bool {
    // c[k][i] = L_u(i, k) D_kk for i >= k: the columns as they come out of
    // the updates, before the division. Every L_u(j, k) below the diagonal
    // is written when column j is formed.
    let mut c = [[T::zero(); M]; M];
    for j in 0..M {
        let mut col = s[j];
        for k in 0..j {
            // L_u(j, k), then col -= L_u(j, k) (D_kk L_u(:, k)).
            let ljk = c[k][j] * inv[k];
            lu[k][j] = ljk;
            for i in j..M {
                col[i] = madd::<T, FMA>(col[i], -ljk, c[k][i]);
            }
        }
        let d = col[j];
        if !(d > T::zero()) {
            return false;
        }
        dd[j] = d;
        inv[j] = T::one() / d;
        c[j] = col;
    }
    true
}

/// The lower Cholesky factor `L = L_u D^(1/2)` of `S` from [`ldl_kernel`]
/// (`l[j][i] = L(i, j)`, upper part zeroed).
#[inline(always)]
fn cholesky_from_ldl<T: RealField + Copy, const M: usize>(
    lu: &[[T; M]; M],
    dd: &[T; M],
    l: &mut [[T; M]; M],
) {
    for j in 0..M {
        let r = dd[j].sqrt();
        for i in 0..M {
            l[j][i] = if i < j {
                T::zero()
            } else if i == j {
                r
            } else {
                lu[j][i] * r
            };
        }
    }
}

/// `K = (P H^T) S^-1` with `S = L_u D L_u^T` ([`ldl_kernel`]): `W L_u^T =
/// P H^T` forward over the columns of `W`, `V = W D^-1`, then `K L_u = V`
/// backward over the columns of `K`; every step is a whole-column
/// multiply-add, and the unit diagonal leaves no division on the chain
/// (Golub & Van Loan, *Matrix Computations*, 3.1, column-oriented triangular
/// solves).
#[inline(always)]
fn gain_kernel<T: RealField + Copy, const N: usize, const M: usize, const FMA: u8>(
    u: &[[T; N]; M],
    lu: &[[T; M]; M],
    inv: &[T; M],
    kk: &mut [[T; N]; M],
) {
    // lu[k][j] is L_u(j, k).
    let mut w = [[T::zero(); N]; M];
    for j in 0..M {
        let mut col = u[j];
        for k in 0..j {
            let c = -lu[k][j];
            for i in 0..N {
                col[i] = madd::<T, FMA>(col[i], w[k][i], c);
            }
        }
        w[j] = col;
    }
    for j in (0..M).rev() {
        let mut col = w[j];
        let d = inv[j];
        for v in col.iter_mut() {
            *v *= d;
        }
        for k in (j + 1)..M {
            let c = -lu[j][k];
            for i in 0..N {
                col[i] = madd::<T, FMA>(col[i], kk[k][i], c);
            }
        }
        kk[j] = col;
    }
}

/// Posterior covariance from the gain, written into `out` and returned by
/// reference (not symmetrised: that happens when it is committed).
#[inline(always)]
fn posterior_kernel<'o, T: RealField + Copy, const N: usize, const M: usize, const FMA: u8>(
    p: &SMatrix<T, N, N>,
    h: &SMatrix<T, M, N>,
    r: &SMatrix<T, M, M>,
    gain: &SMatrix<T, N, M>,
    pht: &SMatrix<T, N, M>,
    form: CovarianceForm,
    out: &'o mut MaybeUninit<[[T; N]; N]>,
) -> &'o [[T; N]; N] {
    let (hd, pd, rd, u, g) = (&h.data.0, &p.data.0, &r.data.0, &pht.data.0, &gain.data.0);
    match form {
        CovarianceForm::Joseph => {
            // A = I - K H; P+ = (A P) A^T + (K R) K^T.
            let (mut a, mut ap, mut kr) = (
                MaybeUninit::uninit(),
                MaybeUninit::uninit(),
                MaybeUninit::uninit(),
            );
            let a = gemm_new::<T, N, M, N, FMA>(&mut a, None, -T::one(), g, |k, j| hd[j][k]);
            for i in 0..N {
                a[i][i] += T::one();
            }
            let ap = gemm_new::<T, N, N, N, FMA>(&mut ap, None, T::one(), a, |k, j| pd[j][k]);
            let kr = gemm_new::<T, N, M, M, FMA>(&mut kr, None, T::one(), g, |k, j| rd[j][k]);
            // The two symmetric products: lower parts only, the strict upper
            // part left zero.
            let o = out.write([[T::zero(); N]; N]);
            gemm_lower::<T, N, N, FMA>(o, Start::Zero, T::one(), ap, |k, j| a[k][j]);
            gemm_lower::<T, N, M, FMA>(o, Start::Acc, T::one(), kr, |k, j| g[k][j]);
            o
        }
        CovarianceForm::JosephFactored => {
            // B = P - K (H P) with H P = (P H^T)^T (P is symmetric), then
            // P+ = B + (K R - B H^T) K^T, whole (averaged with its transpose).
            let mut b = MaybeUninit::uninit();
            let b = gemm_new::<T, N, M, N, FMA>(&mut b, Some(pd), -T::one(), g, |k, j| u[k][j]);
            // D = K R - B H^T, with B H^T as a product of its own (started
            // from zero, it keeps its accumulators in registers; accumulated
            // onto K R the compiler spills one of them, measured).
            let (mut d, mut bh) = (MaybeUninit::uninit(), MaybeUninit::uninit());
            let d = gemm_new::<T, N, M, M, FMA>(&mut d, None, T::one(), g, |k, j| rd[j][k]);
            let bh = gemm_new::<T, N, N, M, FMA>(&mut bh, None, T::one(), b, |k, j| hd[k][j]);
            for (dc, bc) in d.iter_mut().zip(bh.iter()) {
                for (x, y) in dc.iter_mut().zip(bc) {
                    *x -= *y;
                }
            }
            gemm_new::<T, N, M, N, FMA>(out, Some(b), T::one(), d, |k, j| g[k][j])
        }
        CovarianceForm::Standard => {
            // P+ = B = P - K (H P), whole (averaged with its transpose).
            gemm_new::<T, N, M, N, FMA>(out, Some(pd), -T::one(), g, |k, j| u[k][j])
        }
    }
}

/// The finiteness check, then `dst <- src` made exactly symmetric: the lower
/// triangle mirrored ([`Backend::commit_lower`]) when `MIRROR`, else the
/// mean of `src` and its transpose
/// ([`symmetrize_into`](crate::backend::symmetrize_into)). For `f64` with
/// `AVX2` in 4 x 4 blocks transposed in registers ([`avx2`]: the compiler
/// builds those transposes from scalar loads, at twice the time), otherwise
/// the generic code. `AVX2` is true only where the CPU has AVX2: in
/// [`dispatch`], chosen at run time, or in a build whose target has it.
#[inline(always)]
fn commit_kernel<T: RealField + Copy, const N: usize, const AVX2: bool, const MIRROR: bool>(
    dst: &mut [[T; N]; N],
    src: &[[T; N]; N],
) -> bool {
    if !all_finite_inline(src) {
        return false;
    }
    #[cfg(target_arch = "x86_64")]
    if AVX2 {
        use core::any::Any;
        let d = (&mut *dst as &mut dyn Any).downcast_mut::<[[f64; N]; N]>();
        let s = (src as &dyn Any).downcast_ref::<[[f64; N]; N]>();
        if let (Some(d), Some(s)) = (d, s) {
            // SAFETY: `AVX2` is true only where the CPU supports AVX2 (see
            // above), the one requirement of the `#[target_feature]` functions.
            #[allow(unsafe_code)]
            unsafe {
                if MIRROR {
                    avx2::mirror_lower_into_f64(d, s)
                } else {
                    avx2::symmetrize_into_f64(d, s)
                }
            };
            return true;
        }
    }
    if MIRROR {
        mirror_lower_into_inline(dst, src);
    } else {
        symmetrize_into_inline(dst, src);
    }
    true
}

#[cfg(target_arch = "x86_64")]
mod avx2 {
    //! `f64` symmetrisation with AVX2 intrinsics.
    #![allow(unsafe_code)]
    use core::arch::x86_64::*;

    /// The transpose of a 4 x 4 block held as four columns.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn transpose(r: [__m256d; 4]) -> [__m256d; 4] {
        let t0 = _mm256_unpacklo_pd(r[0], r[1]);
        let t1 = _mm256_unpackhi_pd(r[0], r[1]);
        let t2 = _mm256_unpacklo_pd(r[2], r[3]);
        let t3 = _mm256_unpackhi_pd(r[2], r[3]);
        [
            _mm256_permute2f128_pd(t0, t2, 0x20),
            _mm256_permute2f128_pd(t1, t3, 0x20),
            _mm256_permute2f128_pd(t0, t2, 0x31),
            _mm256_permute2f128_pd(t1, t3, 0x31),
        ]
    }

    /// Entries `i..i + 4` of column `j` (bounds-checked by the slice).
    #[inline]
    #[target_feature(enable = "avx2")]
    fn ld4<const N: usize>(m: &[[f64; N]; N], j: usize, i: usize) -> __m256d {
        let v = &m[j][i..i + 4];
        // SAFETY: `v` is four initialised f64.
        unsafe { _mm256_loadu_pd(v.as_ptr()) }
    }

    /// Entries `i..i + 2` of column `j`.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn ld2<const N: usize>(m: &[[f64; N]; N], j: usize, i: usize) -> __m128d {
        let v = &m[j][i..i + 2];
        // SAFETY: `v` is two initialised f64.
        unsafe { _mm_loadu_pd(v.as_ptr()) }
    }

    /// Store into entries `i..i + 4` of column `j`.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn st4<const N: usize>(m: &mut [[f64; N]; N], j: usize, i: usize, x: __m256d) {
        let v = &mut m[j][i..i + 4];
        // SAFETY: `v` is four f64 this function may write.
        unsafe { _mm256_storeu_pd(v.as_mut_ptr(), x) }
    }

    /// Store into entries `i..i + 2` of column `j`.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn st2<const N: usize>(m: &mut [[f64; N]; N], j: usize, i: usize, x: __m128d) {
        let v = &mut m[j][i..i + 2];
        // SAFETY: `v` is two f64 this function may write.
        unsafe { _mm_storeu_pd(v.as_mut_ptr(), x) }
    }

    /// `a/2 + b/2`, as [`symmetrize_into`](crate::backend::symmetrize_into)
    /// evaluates it.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn mean4(a: __m256d, b: __m256d) -> __m256d {
        let h = _mm256_set1_pd(0.5);
        _mm256_add_pd(_mm256_mul_pd(a, h), _mm256_mul_pd(b, h))
    }

    /// [`mean4`] on two lanes.
    #[inline]
    #[target_feature(enable = "avx2")]
    fn mean2(a: __m128d, b: __m128d) -> __m128d {
        let h = _mm_set1_pd(0.5);
        _mm_add_pd(_mm_mul_pd(a, h), _mm_mul_pd(b, h))
    }

    /// `d <- s/2 + s^T/2` with the diagonal copied, bit for bit
    /// [`symmetrize_into`](crate::backend::symmetrize_into) (column-major:
    /// `s[j][i]` is `S(i, j)`). Each pair of mirrored 4 x 4 blocks is loaded
    /// once, as column segments, and both are written from one mean and its
    /// transpose; with `N % 4 == 2` the two trailing rows go as 2 x 4 blocks,
    /// other tails element by element.
    #[target_feature(enable = "avx2")]
    pub(super) fn symmetrize_into_f64<const N: usize>(d: &mut [[f64; N]; N], s: &[[f64; N]; N]) {
        let nb = N / 4 * 4;
        let ld4 = |j: usize, i: usize| ld4(s, j, i);
        let ld2 = |j: usize, i: usize| ld2(s, j, i);
        for c0 in (0..nb).step_by(4) {
            for r0 in (0..c0).step_by(4) {
                // x = S(r0.., c0..)/2 + S(c0.., r0..)^T/2 and its transpose.
                let a = [0, 1, 2, 3].map(|c| ld4(c0 + c, r0));
                let bt = transpose([0, 1, 2, 3].map(|c| ld4(r0 + c, c0)));
                let x = [0, 1, 2, 3].map(|c| mean4(a[c], bt[c]));
                let xt = transpose(x);
                for c in 0..4 {
                    st4(d, c0 + c, r0, x[c]);
                    st4(d, r0 + c, c0, xt[c]);
                }
            }
            let a = [0, 1, 2, 3].map(|c| ld4(c0 + c, c0));
            let at = transpose(a);
            for c in 0..4 {
                st4(d, c0 + c, c0, mean4(a[c], at[c]));
            }
        }
        if N - nb == 2 {
            for c0 in (0..nb).step_by(4) {
                // Rows nb, nb + 1 of columns c0..c0 + 4, and their mirror.
                let a = [0, 1, 2, 3].map(|c| ld2(c0 + c, nb));
                let (x, y0, y1) = {
                    let u = _mm256_unpacklo_pd(ld4(nb, c0), ld4(nb + 1, c0));
                    let v = _mm256_unpackhi_pd(ld4(nb, c0), ld4(nb + 1, c0));
                    let bt = [
                        _mm256_castpd256_pd128(u),
                        _mm256_castpd256_pd128(v),
                        _mm256_extractf128_pd(u, 1),
                        _mm256_extractf128_pd(v, 1),
                    ];
                    let x = [0, 1, 2, 3].map(|c| mean2(a[c], bt[c]));
                    let p = _mm256_insertf128_pd(_mm256_castpd128_pd256(x[0]), x[2], 1);
                    let q = _mm256_insertf128_pd(_mm256_castpd128_pd256(x[1]), x[3], 1);
                    (x, _mm256_unpacklo_pd(p, q), _mm256_unpackhi_pd(p, q))
                };
                for c in 0..4 {
                    st2(d, c0 + c, nb, x[c]);
                }
                st4(d, nb, c0, y0);
                st4(d, nb + 1, c0, y1);
            }
            let (a0, a1) = (ld2(nb, nb), ld2(nb + 1, nb));
            let (t0, t1) = (_mm_unpacklo_pd(a0, a1), _mm_unpackhi_pd(a0, a1));
            st2(d, nb, nb, mean2(a0, t0));
            st2(d, nb + 1, nb, mean2(a1, t1));
        } else {
            for j in 0..N {
                let from = if j < nb { nb } else { 0 };
                for i in from..N {
                    d[j][i] = s[j][i] * 0.5 + s[i][j] * 0.5;
                }
            }
        }
        for j in 0..N {
            d[j][j] = s[j][j];
        }
    }

    /// `d <-` the lower triangle of `s` (diagonal included) mirrored over
    /// the upper one, bit for bit
    /// [`mirror_lower_into`](crate::backend::mirror_lower_into)
    /// (column-major: `s[j][i]` is `S(i, j)`). Each 4 x 4 block below the
    /// diagonal is loaded once, as column segments, and written as it is and
    /// transposed; a diagonal block is blended with its transpose. With
    /// `N % 4 == 2` the two trailing rows go as 2 x 4 blocks, other tails
    /// element by element.
    #[target_feature(enable = "avx2")]
    pub(super) fn mirror_lower_into_f64<const N: usize>(d: &mut [[f64; N]; N], s: &[[f64; N]; N]) {
        let nb = N / 4 * 4;
        let ld4 = |j: usize, i: usize| ld4(s, j, i);
        let ld2 = |j: usize, i: usize| ld2(s, j, i);
        for c0 in (0..nb).step_by(4) {
            // The diagonal block: column c takes rows >= c from itself and
            // the rows above from the transpose.
            let a = [0, 1, 2, 3].map(|c| ld4(c0 + c, c0));
            let at = transpose(a);
            st4(d, c0, c0, a[0]);
            st4(d, c0 + 1, c0, _mm256_blend_pd::<0b0001>(a[1], at[1]));
            st4(d, c0 + 2, c0, _mm256_blend_pd::<0b0011>(a[2], at[2]));
            st4(d, c0 + 3, c0, _mm256_blend_pd::<0b0111>(a[3], at[3]));
            for r0 in (c0 + 4..nb).step_by(4) {
                // S(r0.., c0..) as it is, and transposed into (c0.., r0..).
                let a = [0, 1, 2, 3].map(|c| ld4(c0 + c, r0));
                let at = transpose(a);
                for c in 0..4 {
                    st4(d, c0 + c, r0, a[c]);
                    st4(d, r0 + c, c0, at[c]);
                }
            }
        }
        if N - nb == 2 {
            for c0 in (0..nb).step_by(4) {
                // Rows nb, nb + 1 of columns c0..c0 + 4, and their mirror.
                let a = [0, 1, 2, 3].map(|c| ld2(c0 + c, nb));
                for c in 0..4 {
                    st2(d, c0 + c, nb, a[c]);
                }
                let p = _mm256_insertf128_pd(_mm256_castpd128_pd256(a[0]), a[2], 1);
                let q = _mm256_insertf128_pd(_mm256_castpd128_pd256(a[1]), a[3], 1);
                st4(d, nb, c0, _mm256_unpacklo_pd(p, q));
                st4(d, nb + 1, c0, _mm256_unpackhi_pd(p, q));
            }
            // The 2 x 2 corner: S(nb + 1, nb) mirrored into (nb, nb + 1).
            let (a0, a1) = (ld2(nb, nb), ld2(nb + 1, nb));
            st2(d, nb, nb, a0);
            st2(d, nb + 1, nb, _mm_shuffle_pd::<0b11>(a0, a1));
        } else {
            for j in 0..N {
                let from = if j < nb { nb } else { 0 };
                for i in from..N {
                    d[j][i] = if i >= j { s[j][i] } else { s[i][j] };
                }
            }
        }
    }
}

/// The instantiations of one tier: module `$name`, compiled with
/// `$features`.
macro_rules! tier_module {
    ($name:ident, $features:literal, $level:literal) => {
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        mod $name {

            //! A tier's instantiations. Each is a `#[target_feature]` function
            //! whose body is the portable kernel inlined: calling one is sound
            //! only on a CPU with the tier's features, which
            //! [`super::current_tier`] checks.
            use super::*;

            #[target_feature(enable = $features)]
            pub(super) fn gemm_nn<
                T: RealField + Copy,
                const R: usize,
                const K: usize,
                const C: usize,
            >(
                c: &mut [[T; R]; C],
                alpha: T,
                a: &[[T; R]; K],
                b: &[[T; K]; C],
            ) {
                super::gemm_nn::<T, R, K, C, { $level }>(c, alpha, a, b)
            }

            #[target_feature(enable = $features)]
            pub(super) fn gemm_nt<
                T: RealField + Copy,
                const R: usize,
                const K: usize,
                const C: usize,
            >(
                c: &mut [[T; R]; C],
                alpha: T,
                a: &[[T; R]; K],
                b: &[[T; C]; K],
            ) {
                super::gemm_nt::<T, R, K, C, { $level }>(c, alpha, a, b)
            }

            #[target_feature(enable = $features)]
            pub(super) fn gemm_nn_set<
                T: RealField + Copy,
                const R: usize,
                const K: usize,
                const C: usize,
            >(
                c: &mut [[T; R]; C],
                alpha: T,
                a: &[[T; R]; K],
                b: &[[T; K]; C],
            ) {
                super::gemm_nn_set::<T, R, K, C, { $level }>(c, alpha, a, b)
            }

            #[target_feature(enable = $features)]
            pub(super) fn gemm_nt_set<
                T: RealField + Copy,
                const R: usize,
                const K: usize,
                const C: usize,
            >(
                c: &mut [[T; R]; C],
                alpha: T,
                a: &[[T; R]; K],
                b: &[[T; C]; K],
            ) {
                super::gemm_nt_set::<T, R, K, C, { $level }>(c, alpha, a, b)
            }

            #[target_feature(enable = $features)]
            pub(super) fn propagate<T: RealField + Copy, const N: usize>(
                p: &mut SMatrix<T, N, N>,
                phi: &SMatrix<T, N, N>,
                q: &SMatrix<T, N, N>,
            ) {
                propagate_kernel::<T, N, { $level }>(p, phi, q)
            }

            #[target_feature(enable = $features)]
            pub(super) fn gain_step<T: RealField + Copy, const N: usize, const M: usize>(
                p: &SMatrix<T, N, N>,
                h: &SMatrix<T, M, N>,
                r: &SMatrix<T, M, M>,
                g: &mut Gain<T, N, M>,
            ) -> Result<(), EstimateError> {
                gain_step_kernel::<T, N, M, { $level }>(p, h, r, g)
            }

            #[target_feature(enable = $features)]
            pub(super) fn commit<T: RealField + Copy, const N: usize, const MIRROR: bool>(
                dst: &mut [[T; N]; N],
                src: &[[T; N]; N],
            ) -> bool {
                super::commit_kernel::<T, N, true, MIRROR>(dst, src)
            }

            #[target_feature(enable = $features)]
            pub(super) fn posterior<'o, T: RealField + Copy, const N: usize, const M: usize>(
                p: &SMatrix<T, N, N>,
                h: &SMatrix<T, M, N>,
                r: &SMatrix<T, M, M>,
                gain: &SMatrix<T, N, M>,
                pht: &SMatrix<T, N, M>,
                form: CovarianceForm,
                out: &'o mut MaybeUninit<[[T; N]; N]>,
            ) -> &'o [[T; N]; N] {
                posterior_kernel::<T, N, M, { $level }>(p, h, r, gain, pht, form, out)
            }
        }
    };
}

tier_module!(tier_avx2, "avx2,fma", 1);
tier_module!(tier_avx512, "avx512f,avx512vl,avx2,fma", 2);

/// Run `$name(args)` from the tier [`current_tier`] picks: [`tier_avx512`],
/// [`tier_avx2`], or `$portable`.
macro_rules! dispatch {
    ($f:ident $(::<$($g:tt),*>)? ($($a:expr),* $(,)?), $portable:expr) => {{
        #[cfg(all(feature = "std", target_arch = "x86_64"))]
        {
            match current_tier() {
                // SAFETY: `current_tier` returns a tier only where the CPU
                // has its features (detected at run time), the only
                // requirement of the `#[target_feature]` functions.
                #[allow(unsafe_code)]
                SimdTier::Avx512 => unsafe { tier_avx512::$f $(::<$($g),*>)? ($($a),*) },
                #[allow(unsafe_code)]
                SimdTier::Avx2Fma => unsafe { tier_avx2::$f $(::<$($g),*>)? ($($a),*) },
                SimdTier::Portable => $portable,
            }
        }
        #[cfg(not(all(feature = "std", target_arch = "x86_64")))]
        {
            $portable
        }
    }};
}

/// The portable instantiation: FMA only where the build target has it.
const BUILD_FMA: u8 = cfg!(all(target_arch = "x86_64", target_feature = "fma")) as u8;

/// The portable instantiation uses the AVX2 symmetrisation only where the
/// build target has AVX2.
const BUILD_AVX2: bool = cfg!(all(target_arch = "x86_64", target_feature = "avx2"));

/// `c <- c + alpha a b` for fixed-size matrices, with the kernels of this
/// backend (AVX2 + FMA where the CPU has them). For models that write their
/// own structured covariance propagation.
pub fn gemm_nn_into<T: RealField + Copy, const R: usize, const K: usize, const C: usize>(
    c: &mut SMatrix<T, R, C>,
    alpha: T,
    a: &SMatrix<T, R, K>,
    b: &SMatrix<T, K, C>,
) {
    dispatch!(
        gemm_nn(&mut c.data.0, alpha, &a.data.0, &b.data.0),
        gemm_nn::<T, R, K, C, BUILD_FMA>(&mut c.data.0, alpha, &a.data.0, &b.data.0)
    )
}

/// `c <- c + alpha a b^T` for fixed-size matrices (see [`gemm_nn_into`]).
pub fn gemm_nt_into<T: RealField + Copy, const R: usize, const K: usize, const C: usize>(
    c: &mut SMatrix<T, R, C>,
    alpha: T,
    a: &SMatrix<T, R, K>,
    b: &SMatrix<T, C, K>,
) {
    dispatch!(
        gemm_nt(&mut c.data.0, alpha, &a.data.0, &b.data.0),
        gemm_nt::<T, R, K, C, BUILD_FMA>(&mut c.data.0, alpha, &a.data.0, &b.data.0)
    )
}

/// `c <- alpha a b`, `c` not read (see [`gemm_nn_into`]).
pub fn gemm_nn_set_into<T: RealField + Copy, const R: usize, const K: usize, const C: usize>(
    c: &mut SMatrix<T, R, C>,
    alpha: T,
    a: &SMatrix<T, R, K>,
    b: &SMatrix<T, K, C>,
) {
    dispatch!(
        gemm_nn_set(&mut c.data.0, alpha, &a.data.0, &b.data.0),
        gemm_nn_set::<T, R, K, C, BUILD_FMA>(&mut c.data.0, alpha, &a.data.0, &b.data.0)
    )
}

/// `c <- alpha a b^T`, `c` not read (see [`gemm_nn_into`]).
pub fn gemm_nt_set_into<T: RealField + Copy, const R: usize, const K: usize, const C: usize>(
    c: &mut SMatrix<T, R, C>,
    alpha: T,
    a: &SMatrix<T, R, K>,
    b: &SMatrix<T, C, K>,
) {
    dispatch!(
        gemm_nt_set(&mut c.data.0, alpha, &a.data.0, &b.data.0),
        gemm_nt_set::<T, R, K, C, BUILD_FMA>(&mut c.data.0, alpha, &a.data.0, &b.data.0)
    )
}

/// `a x` with this backend's kernels (AVX2 + FMA where the CPU has them):
/// the matrix-vector products of the filters and the linear models, which
/// nalgebra compiles for the portable target only.
pub fn mat_vec<T: RealField + Copy, const R: usize, const C: usize>(
    a: &SMatrix<T, R, C>,
    x: &SVector<T, C>,
) -> SVector<T, R> {
    let mut out = SVector::<T, R>::zeros();
    gemm_nn_set_into(&mut out, T::one(), a, x);
    out
}

/// `y + a x` (see [`mat_vec`]).
pub fn mat_vec_add<T: RealField + Copy, const R: usize, const C: usize>(
    y: &SVector<T, R>,
    a: &SMatrix<T, R, C>,
    x: &SVector<T, C>,
) -> SVector<T, R> {
    let mut out = *y;
    gemm_nn_into(&mut out, T::one(), a, x);
    out
}

/// The commit of a covariance (see [`commit_kernel`]) with the AVX2 kernels
/// where the CPU has them: the lower triangle mirrored when `MIRROR`, else
/// the mean with the transpose.
fn commit<T: RealField + Copy, const N: usize, const MIRROR: bool>(
    dst: &mut [[T; N]; N],
    src: &[[T; N]; N],
) -> bool {
    dispatch!(
        commit::<T, N, MIRROR>(dst, src),
        commit_kernel::<T, N, BUILD_AVX2, MIRROR>(dst, src)
    )
}

impl<T: RealField + Copy> Backend<T> for Simd {
    fn propagate<const N: usize>(
        &mut self,
        p: &mut SMatrix<T, N, N>,
        phi: &SMatrix<T, N, N>,
        q: &SMatrix<T, N, N>,
    ) {
        dispatch!(
            propagate(p, phi, q),
            propagate_kernel::<T, N, BUILD_FMA>(p, phi, q)
        );
    }

    fn gain<const N: usize, const M: usize>(
        &mut self,
        p: &SMatrix<T, N, N>,
        h: &SMatrix<T, M, N>,
        r: &SMatrix<T, M, M>,
        out: &mut Gain<T, N, M>,
    ) -> Result<(), EstimateError> {
        dispatch!(
            gain_step(p, h, r, out),
            gain_step_kernel::<T, N, M, BUILD_FMA>(p, h, r, out)
        )
    }

    fn posterior<const N: usize, const M: usize>(
        &mut self,
        p: &mut SMatrix<T, N, N>,
        h: &SMatrix<T, M, N>,
        r: &SMatrix<T, M, M>,
        g: &Gain<T, N, M>,
        form: CovarianceForm,
    ) -> Result<(), EstimateError> {
        let mut out = MaybeUninit::uninit();
        let out = dispatch!(
            posterior(p, h, r, &g.gain, &g.pht, form, &mut out),
            posterior_kernel::<T, N, M, BUILD_FMA>(p, h, r, &g.gain, &g.pht, form, &mut out)
        );
        // The Joseph product's symmetric products are computed on their
        // lower parts only, and mirrored. The other forms' intermediate B is
        // not symmetric: their whole result is averaged with its transpose,
        // which cancels the part of the round-off that the two triangles do
        // not share (measured: the mirrored lower triangle of the factored
        // form loses 5x in accuracy, `tests/backends.rs`).
        let p = &mut p.data.0;
        let ok = if form == CovarianceForm::Joseph {
            commit::<T, N, true>(p, out)
        } else {
            commit::<T, N, false>(p, out)
        };
        committed(ok)
    }

    fn commit_lower<const N: usize>(
        &mut self,
        dst: &mut SMatrix<T, N, N>,
        src: &SMatrix<T, N, N>,
    ) -> bool {
        commit::<T, N, true>(&mut dst.data.0, &src.data.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Inputs of size `N` x `M` that exercise every element (no zeros, a
    /// spread of magnitudes) and a positive definite `S`.
    /// `(P, Phi, Q, H, R)`.
    type Inputs<const N: usize, const M: usize> = (
        SMatrix<f64, N, N>,
        SMatrix<f64, N, N>,
        SMatrix<f64, N, N>,
        SMatrix<f64, M, N>,
        SMatrix<f64, M, M>,
    );

    fn inputs<const N: usize, const M: usize>() -> Inputs<N, M> {
        let f = |i: usize, j: usize, s: usize| {
            ((((i * 37 + j * 11 + s * 5) % 17) as f64) - 8.3) * 0.07 * (1.0 + (i + j) as f64 * 1e-3)
        };
        let a = SMatrix::<f64, N, N>::from_fn(|i, j| f(i, j, 1));
        let p = a * a.transpose() + SMatrix::identity() * N as f64;
        let phi = SMatrix::<f64, N, N>::identity() + SMatrix::from_fn(|i, j| 0.01 * f(i, j, 2));
        let b = SMatrix::<f64, N, N>::from_fn(|i, j| 0.01 * f(i, j, 3));
        let q = b * b.transpose();
        let h = SMatrix::<f64, M, N>::from_fn(|i, j| f(i, j, 4));
        let c = SMatrix::<f64, M, M>::from_fn(|i, j| f(i, j, 5));
        let r = c * c.transpose() + SMatrix::identity();
        (p, phi, q, h, r)
    }

    fn bits<const R: usize, const C: usize>(m: &SMatrix<f64, R, C>) -> Vec<u64> {
        m.iter().map(|v| v.to_bits()).collect()
    }

    /// Propagate, gain and posterior (all three forms) of one FMA tier
    /// against the portable kernels with fused multiply-adds, bit for bit.
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    fn tier_matches_portable<const N: usize, const M: usize>(tier: SimdTier) {
        let (p0, phi, q, h, r) = inputs::<N, M>();
        let mut want = p0;
        propagate_kernel::<f64, N, 1>(&mut want, &phi, &q);
        let mut got = p0;
        #[allow(unsafe_code)]
        // SAFETY: the caller runs this only for a tier the CPU has.
        unsafe {
            match tier {
                SimdTier::Avx512 => tier_avx512::propagate(&mut got, &phi, &q),
                _ => tier_avx2::propagate(&mut got, &phi, &q),
            }
        }
        assert_eq!(bits(&got), bits(&want), "propagate, N = {N}, {tier:?}");
        let mut gw = Gain::<f64, N, M>::zeros();
        let mut gg = Gain::<f64, N, M>::zeros();
        gain_step_kernel::<f64, N, M, 1>(&p0, &h, &r, &mut gw).expect("pd");
        #[allow(unsafe_code)]
        // SAFETY: as above.
        unsafe {
            match tier {
                SimdTier::Avx512 => tier_avx512::gain_step(&p0, &h, &r, &mut gg),
                _ => tier_avx2::gain_step(&p0, &h, &r, &mut gg),
            }
        }
        .expect("pd");
        assert_eq!(bits(&gg.gain), bits(&gw.gain), "gain, N = {N}, {tier:?}");
        assert_eq!(bits(&gg.pht), bits(&gw.pht), "P H^T, N = {N}, {tier:?}");
        for form in [
            CovarianceForm::Joseph,
            CovarianceForm::JosephFactored,
            CovarianceForm::Standard,
        ] {
            let (mut ow, mut og) = (MaybeUninit::uninit(), MaybeUninit::uninit());
            let w =
                *posterior_kernel::<f64, N, M, 1>(&p0, &h, &r, &gw.gain, &gw.pht, form, &mut ow);
            #[allow(unsafe_code)]
            // SAFETY: as above.
            let g = *unsafe {
                match tier {
                    SimdTier::Avx512 => {
                        tier_avx512::posterior(&p0, &h, &r, &gw.gain, &gw.pht, form, &mut og)
                    }
                    _ => tier_avx2::posterior(&p0, &h, &r, &gw.gain, &gw.pht, form, &mut og),
                }
            };
            let (w, g) = (SMatrix::<f64, N, N>::from(w), SMatrix::<f64, N, N>::from(g));
            assert_eq!(bits(&g), bits(&w), "posterior {form:?}, N = {N}, {tier:?}");
        }
    }

    /// Every FMA tier this CPU has, for N = 1..=17 (every tail of the 4- and
    /// 8-lane columns, twice) and 18, 19, 36, with M = 1, 2, 3, 6. On a CPU
    /// without a tier its half of the test cannot run; it says so.
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    #[test]
    fn fma_tiers_are_the_portable_fma_kernels_bit_for_bit() {
        fn all<const M: usize>(tier: SimdTier) {
            tier_matches_portable::<1, M>(tier);
            tier_matches_portable::<2, M>(tier);
            tier_matches_portable::<3, M>(tier);
            tier_matches_portable::<4, M>(tier);
            tier_matches_portable::<5, M>(tier);
            tier_matches_portable::<6, M>(tier);
            tier_matches_portable::<7, M>(tier);
            tier_matches_portable::<8, M>(tier);
            tier_matches_portable::<9, M>(tier);
            tier_matches_portable::<10, M>(tier);
            tier_matches_portable::<11, M>(tier);
            tier_matches_portable::<12, M>(tier);
            tier_matches_portable::<13, M>(tier);
            tier_matches_portable::<14, M>(tier);
            tier_matches_portable::<15, M>(tier);
            tier_matches_portable::<16, M>(tier);
            tier_matches_portable::<17, M>(tier);
            tier_matches_portable::<18, M>(tier);
            tier_matches_portable::<19, M>(tier);
            tier_matches_portable::<36, M>(tier);
        }
        let best = best_tier();
        for tier in [SimdTier::Avx2Fma, SimdTier::Avx512] {
            if best < tier {
                eprintln!("this CPU has no {}: not tested here", tier.as_str());
                continue;
            }
            all::<1>(tier);
            all::<2>(tier);
            all::<3>(tier);
            all::<6>(tier);
        }
    }

    /// The cap moves the tier down and back, never above what the CPU has.
    #[cfg(all(feature = "std", target_arch = "x86_64"))]
    #[test]
    fn limit_tier_caps_and_restores() {
        let best = Simd::best_tier();
        assert_eq!(
            Simd::limit_tier(Some(SimdTier::Portable)),
            SimdTier::Portable
        );
        assert_eq!(
            Simd::limit_tier(Some(SimdTier::Avx2Fma)),
            best.min(SimdTier::Avx2Fma)
        );
        assert_eq!(Simd::limit_tier(Some(SimdTier::Avx512)), best);
        assert_eq!(Simd::limit_tier(None), best);
    }

    /// Both commits, with the AVX2 kernels where the CPU has them, against
    /// the generic code bit for bit, for sizes with every tail past the 4 x 4
    /// blocks (the mirror is also tested through `commit_lower` in
    /// `tests/backends.rs`).
    #[test]
    fn avx2_commits_are_the_generic_code_bit_for_bit() {
        fn check<const N: usize>() {
            let s = SMatrix::<f64, N, N>::from_fn(|i, j| {
                (((i * 31 + j * 17) % 13) as f64 - 6.5) * 1.1e-3 + 1e-310 * j as f64
            });
            let mut mean = SMatrix::<f64, N, N>::repeat(f64::NAN);
            let mut mirror = mean;
            crate::backend::symmetrize_into(&mut mean, &s);
            crate::backend::mirror_lower_into(&mut mirror, &s);
            let (mut got_mean, mut got_mirror) = (s, s);
            let (gm, gr, sd) = (&mut got_mean.data.0, &mut got_mirror.data.0, &s.data.0);
            assert!(commit::<f64, N, false>(gm, sd) && commit::<f64, N, true>(gr, sd));
            for (g, w) in got_mean.iter().zip(mean.iter()) {
                assert_eq!(g.to_bits(), w.to_bits(), "mean, N = {N}");
            }
            for (g, w) in got_mirror.iter().zip(mirror.iter()) {
                assert_eq!(g.to_bits(), w.to_bits(), "mirror, N = {N}");
            }
        }
        check::<1>();
        check::<2>();
        check::<3>();
        check::<4>();
        check::<5>();
        check::<6>();
        check::<7>();
        check::<8>();
        check::<18>();
        check::<19>();
        check::<36>();
    }
}
