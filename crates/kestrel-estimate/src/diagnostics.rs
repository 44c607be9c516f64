//! Update diagnostics, innovation gating and chi-square helpers.
//!
//! # Symbols
//! `y = z - h(x)` innovation (residual), `S` its covariance, `NIS = y^T S^-1 y`
//! the normalised innovation squared (chi-square with `M` degrees of freedom for
//! a consistent filter), `NEES = e^T P^-1 e` the normalised estimation error
//! squared (chi-square with `N` degrees of freedom).

use nalgebra::{RealField, SMatrix, SVector};
use num_traits::Float;

/// What one measurement update did.
#[derive(Debug, Clone, PartialEq)]
pub struct UpdateReport<T: RealField + Copy, const M: usize> {
    /// Innovation `y = residual(z, h(x))`.
    pub innovation: SVector<T, M>,
    /// Innovation covariance `S = H P H^T + R`.
    pub innovation_cov: SMatrix<T, M, M>,
    /// Normalised innovation squared `y^T S^-1 y`.
    pub nis: T,
    /// Gaussian log-likelihood of the innovation, `-(NIS + ln det S + M ln 2 pi) / 2`.
    pub log_likelihood: T,
    /// False when the gate rejected the measurement (the filter is unchanged).
    pub accepted: bool,
    /// The NIS threshold applied, if any.
    pub gate_threshold: Option<T>,
}

/// Innovation gating: reject a measurement whose NIS exceeds a threshold.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
#[non_exhaustive]
pub enum Gate {
    /// Accept every measurement.
    #[default]
    Off,
    /// Reject when NIS exceeds this value.
    Nis(f64),
    /// Reject when NIS exceeds the chi-square quantile of this probability
    /// (e.g. 0.999) for `M` degrees of freedom.
    Probability(f64),
}

impl Gate {
    /// The NIS threshold for `m` degrees of freedom, or `None` when gating is off.
    pub fn threshold(&self, m: usize) -> Option<f64> {
        match *self {
            Gate::Off => None,
            Gate::Nis(t) => Some(t),
            Gate::Probability(p) => Some(chi2_quantile(p, m as f64)),
        }
    }
}

/// Measurement sizes whose thresholds a [`GateCache`] keeps.
const GATE_CACHE_SIZES: usize = 16;

/// The NIS thresholds of one [`Gate`] for measurement sizes `1..16`,
/// computed once: [`Gate::Probability`] needs a chi-square quantile (a
/// bisection of about 1.8 us), which an update must not pay every call.
/// Every estimator keeps one; a custom estimator can too.
///
/// ```
/// use kestrel_estimate::{Gate, GateCache, chi2_quantile};
/// let mut cache = GateCache::default();
/// let gate = Gate::Probability(0.99);
/// let t = cache.threshold(gate, 2).unwrap();
/// assert!((t - chi2_quantile(0.99, 2.0)).abs() < 1e-12);
/// assert_eq!(cache.threshold(gate, 2), Some(t)); // from the cache
/// assert_eq!(cache.threshold(Gate::Off, 2), None);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GateCache {
    gate: Gate,
    thresholds: [f64; GATE_CACHE_SIZES],
}

impl Default for GateCache {
    fn default() -> Self {
        Self {
            gate: Gate::Off,
            thresholds: [f64::NAN; GATE_CACHE_SIZES],
        }
    }
}

impl GateCache {
    /// `gate.threshold(m)`, from the cache when `gate` is the one cached
    /// (a different gate replaces it).
    #[inline]
    pub fn threshold(&mut self, gate: Gate, m: usize) -> Option<f64> {
        let Gate::Probability(_) = gate else {
            return gate.threshold(m);
        };
        if gate != self.gate {
            self.gate = gate;
            self.thresholds = [f64::NAN; GATE_CACHE_SIZES];
        }
        match self.thresholds.get(m) {
            Some(t) if !t.is_nan() => Some(*t),
            Some(_) => {
                let t = gate.threshold(m)?;
                self.thresholds[m] = t;
                Some(t)
            }
            None => gate.threshold(m),
        }
    }
}

/// `ln Gamma(a)` for `a > 0` (Lanczos approximation, g = 7, n = 9; about 1e-15 relative).
pub fn ln_gamma(a: f64) -> f64 {
    const G: f64 = 7.0;
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if a < 0.5 {
        // Reflection: Gamma(a) Gamma(1 - a) = pi / sin(pi a).
        let pi = core::f64::consts::PI;
        return Float::ln(pi / Float::abs(Float::sin(pi * a))) - ln_gamma(1.0 - a);
    }
    let a = a - 1.0;
    let mut sum = C[0];
    for (i, c) in C.iter().enumerate().skip(1) {
        sum += c / (a + i as f64);
    }
    let t = a + G + 0.5;
    0.5 * Float::ln(2.0 * core::f64::consts::PI) + (a + 0.5) * Float::ln(t) - t + Float::ln(sum)
}

/// Regularised lower incomplete gamma function `P(a, x)` (series for `x < a + 1`,
/// Lentz continued fraction otherwise; Numerical Recipes 3rd ed., 6.2).
pub fn gamma_p(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    let gln = ln_gamma(a);
    if x < a + 1.0 {
        let mut ap = a;
        let mut del = 1.0 / a;
        let mut sum = del;
        for _ in 0..10_000 {
            ap += 1.0;
            del *= x / ap;
            sum += del;
            if Float::abs(del) < Float::abs(sum) * 1e-16 {
                break;
            }
        }
        sum * Float::exp(-x + a * Float::ln(x) - gln)
    } else {
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..10_000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if Float::abs(d) < tiny {
                d = tiny;
            }
            c = b + an / c;
            if Float::abs(c) < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let del = d * c;
            h *= del;
            if Float::abs(del - 1.0) < 1e-16 {
                break;
            }
        }
        1.0 - Float::exp(-x + a * Float::ln(x) - gln) * h
    }
}

/// Chi-square cumulative distribution function with `dof` degrees of freedom.
pub fn chi2_cdf(x: f64, dof: f64) -> f64 {
    gamma_p(dof / 2.0, x / 2.0)
}

/// Chi-square quantile (inverse CDF) for probability `p` in (0, 1) and `dof > 0`
/// degrees of freedom, by bracketing and bisection on [`chi2_cdf`] (relative
/// accuracy about 1e-12). Returns NaN for `p` outside (0, 1).
pub fn chi2_quantile(p: f64, dof: f64) -> f64 {
    if !(p > 0.0 && p < 1.0 && dof > 0.0) {
        return f64::NAN;
    }
    let mut lo = 0.0;
    let mut hi = dof.max(1.0);
    while chi2_cdf(hi, dof) < p {
        lo = hi;
        hi *= 2.0;
    }
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if chi2_cdf(mid, dof) < p {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-13 * hi {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// The two-sided `confidence` interval of the *average* of `runs` independent
/// chi-square variables with `dof` degrees of freedom each (Bar-Shalom, Li &
/// Kirubarajan 2001, sec. 5.4.2): the bounds an average NEES or NIS must lie in.
pub fn average_chi2_bounds(confidence: f64, dof: usize, runs: usize) -> (f64, f64) {
    let total = (dof * runs) as f64;
    let tail = (1.0 - confidence) / 2.0;
    (
        chi2_quantile(tail, total) / runs as f64,
        chi2_quantile(1.0 - tail, total) / runs as f64,
    )
}

/// Normalised estimation error squared `e^T P^-1 e`, or `None` when `P` is not
/// positive definite.
pub fn nees<T: RealField + Copy, const N: usize>(
    error: &SVector<T, N>,
    p: &SMatrix<T, N, N>,
) -> Option<T> {
    let chol = nalgebra::Cholesky::new(*p)?;
    let w = chol.l().solve_lower_triangular(error)?;
    Some(w.norm_squared())
}

/// NIS `|L^-1 y|^2` and the Gaussian log-likelihood
/// `-(NIS + 2 sum ln L_ii + M ln 2 pi) / 2` of an innovation `y` whose
/// covariance has the lower Cholesky factor `l`.
pub(crate) fn innovation_stats<T: RealField + Copy, const M: usize>(
    y: &SVector<T, M>,
    l: &SMatrix<T, M, M>,
) -> Result<(T, T), crate::error::EstimateError> {
    // w = L^-1 y by forward substitution on L's columns (column-major:
    // ld[k][i] is L(i, k)), NIS = |w|^2.
    let ld = &l.data.0;
    let mut w = y.data.0[0];
    let mut nis = T::zero();
    for k in 0..M {
        let d = ld[k][k];
        if d == T::zero() {
            return Err(crate::error::EstimateError::InnovationNotPositiveDefinite);
        }
        w[k] /= d;
        let wk = w[k];
        nis += wk * wk;
        for i in (k + 1)..M {
            w[i] -= ld[k][i] * wk;
        }
    }
    let two = T::one() + T::one();
    // ln det S = 2 ln prod L_ii: one logarithm of the product, unless the
    // product leaves the normal range (then the sum of the logarithms).
    let mut prod = T::one();
    for i in 0..M {
        prod *= l[(i, i)];
    }
    let tiny: T = nalgebra::convert(1e-30);
    let log_det = if prod.is_finite() && prod >= tiny {
        prod.ln() * two
    } else {
        let mut sum = T::zero();
        for i in 0..M {
            sum += l[(i, i)].ln();
        }
        sum * two
    };
    let m_t: T = nalgebra::convert(M as f64);
    Ok((nis, -(nis + log_det + m_t * T::two_pi().ln()) / two))
}
