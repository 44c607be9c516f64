//! Zeros-poles-gain systems, the analog-to-digital transforms and `zpk2sos`.

use alloc::vec::Vec;

use num_complex::Complex64 as C64;
use num_traits::Float;

use crate::error::{SignalError, invalid};

/// A system as zeros, poles and gain: `k prod(s - z_i) / prod(s - p_i)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Zpk {
    /// Zeros.
    pub z: Vec<C64>,
    /// Poles.
    pub p: Vec<C64>,
    /// Gain.
    pub k: f64,
}

/// `#poles - #zeros`, or scipy's error for an improper system (`_relative_degree`).
fn relative_degree(zpk: &Zpk) -> Result<usize, SignalError> {
    zpk.p.len().checked_sub(zpk.z.len()).ok_or_else(|| {
        invalid(
            "zpk",
            alloc::format!("{} zeros, {} poles", zpk.z.len(), zpk.p.len()),
            "a proper system: at least as many poles as zeros",
        )
    })
}

fn prod_neg(v: &[C64]) -> C64 {
    v.iter().fold(C64::new(1.0, 0.0), |a, x| a * (-*x))
}

impl Zpk {
    /// Low-pass to low-pass with cutoff `wo` rad/s (scipy `lp2lp_zpk`).
    /// Fails for an improper system (more zeros than poles), as scipy does.
    pub fn lp2lp(&self, wo: f64) -> Result<Zpk, SignalError> {
        let degree = relative_degree(self)?;
        Ok(Zpk {
            z: self.z.iter().map(|z| z * wo).collect(),
            p: self.p.iter().map(|p| p * wo).collect(),
            k: self.k * Float::powi(wo, degree as i32),
        })
    }

    /// Low-pass to high-pass (scipy `lp2hp_zpk`); fails for an improper system.
    pub fn lp2hp(&self, wo: f64) -> Result<Zpk, SignalError> {
        let degree = relative_degree(self)?;
        let mut z: Vec<C64> = self.z.iter().map(|z| C64::new(wo, 0.0) / z).collect();
        let p = self.p.iter().map(|p| C64::new(wo, 0.0) / p).collect();
        z.extend(core::iter::repeat_n(C64::new(0.0, 0.0), degree));
        let k = self.k * (prod_neg(&self.z) / prod_neg(&self.p)).re;
        Ok(Zpk { z, p, k })
    }

    /// Low-pass to band-pass with centre `wo` and width `bw` (scipy
    /// `lp2bp_zpk`); fails for an improper system.
    pub fn lp2bp(&self, wo: f64, bw: f64) -> Result<Zpk, SignalError> {
        let degree = relative_degree(self)?;
        let split = |v: &[C64]| -> Vec<C64> {
            let lp: Vec<C64> = v.iter().map(|x| x * (bw / 2.0)).collect();
            let root: Vec<C64> = lp.iter().map(|x| (x * x - wo * wo).sqrt()).collect();
            let mut out: Vec<C64> = lp.iter().zip(&root).map(|(a, r)| a + r).collect();
            out.extend(lp.iter().zip(&root).map(|(a, r)| a - r));
            out
        };
        let mut z = split(&self.z);
        let p = split(&self.p);
        z.extend(core::iter::repeat_n(C64::new(0.0, 0.0), degree));
        Ok(Zpk {
            z,
            p,
            k: self.k * Float::powi(bw, degree as i32),
        })
    }

    /// Low-pass to band-stop with centre `wo` and width `bw` (scipy
    /// `lp2bs_zpk`); fails for an improper system.
    pub fn lp2bs(&self, wo: f64, bw: f64) -> Result<Zpk, SignalError> {
        let degree = relative_degree(self)?;
        let split = |v: &[C64]| -> Vec<C64> {
            let hp: Vec<C64> = v.iter().map(|x| C64::new(bw / 2.0, 0.0) / x).collect();
            let root: Vec<C64> = hp.iter().map(|x| (x * x - wo * wo).sqrt()).collect();
            let mut out: Vec<C64> = hp.iter().zip(&root).map(|(a, r)| a + r).collect();
            out.extend(hp.iter().zip(&root).map(|(a, r)| a - r));
            out
        };
        let mut z = split(&self.z);
        let p = split(&self.p);
        z.extend(core::iter::repeat_n(C64::new(0.0, wo), degree));
        z.extend(core::iter::repeat_n(C64::new(0.0, -wo), degree));
        let k = self.k * (prod_neg(&self.z) / prod_neg(&self.p)).re;
        Ok(Zpk { z, p, k })
    }

    /// Bilinear transform `s = 2 fs (z - 1) / (z + 1)` (scipy `bilinear_zpk`);
    /// fails for an improper system.
    pub fn bilinear(&self, fs: f64) -> Result<Zpk, SignalError> {
        let degree = relative_degree(self)?;
        let fs2 = 2.0 * fs;
        let map = |x: &C64| (fs2 + x) / (fs2 - x);
        let mut z: Vec<C64> = self.z.iter().map(map).collect();
        let p = self.p.iter().map(map).collect();
        z.extend(core::iter::repeat_n(C64::new(-1.0, 0.0), degree));
        let num = self.z.iter().fold(C64::new(1.0, 0.0), |a, x| a * (fs2 - x));
        let den = self.p.iter().fold(C64::new(1.0, 0.0), |a, x| a * (fs2 - x));
        Ok(Zpk {
            z,
            p,
            k: self.k * (num / den).re,
        })
    }
}

/// Split into complex roots with positive imaginary part (conjugate pairs
/// averaged) and real roots, each sorted by real part (scipy `_cplxreal`).
/// Fails, as scipy does, if a complex root has no matching conjugate.
fn cplxreal(v: &[C64]) -> Result<(Vec<C64>, Vec<f64>), SignalError> {
    let tol = 100.0 * f64::EPSILON;
    let mut z: Vec<C64> = v.to_vec();
    // lexsort((|imag|, real)): by real part, then |imag|; stable.
    z.sort_by(|a, b| {
        a.re.total_cmp(&b.re)
            .then(Float::abs(a.im).total_cmp(&Float::abs(b.im)))
    });
    let is_real = |x: &C64| Float::abs(x.im) <= tol * x.norm();
    let zr: Vec<f64> = z.iter().filter(|x| is_real(x)).map(|x| x.re).collect();
    let rest: Vec<C64> = z.iter().copied().filter(|x| !is_real(x)).collect();
    let mut zp: Vec<C64> = rest.iter().copied().filter(|x| x.im > 0.0).collect();
    let mut zn: Vec<C64> = rest.iter().copied().filter(|x| x.im < 0.0).collect();
    // Runs of (approximately) equal real part are sorted by |imag|.
    let mut start = 0;
    while start < zp.len() {
        let mut stop = start + 1;
        while stop < zp.len() && zp[stop].re - zp[stop - 1].re <= tol * zp[stop - 1].norm() {
            stop += 1;
        }
        if stop - start > 1 {
            zp[start..stop].sort_by(|a, b| Float::abs(a.im).total_cmp(&Float::abs(b.im)));
            if stop <= zn.len() {
                zn[start..stop].sort_by(|a, b| Float::abs(a.im).total_cmp(&Float::abs(b.im)));
            }
        }
        start = stop;
    }
    let unmatched = zp.len() != zn.len()
        || zp
            .iter()
            .zip(&zn)
            .any(|(a, b)| !((a - b.conj()).norm() <= tol * a.norm()));
    if unmatched {
        return Err(invalid(
            "zpk",
            "a complex zero or pole without its conjugate",
            "complex roots in conjugate pairs (a real filter)",
        ));
    }
    let zc = zp
        .iter()
        .zip(&zn)
        .map(|(a, b)| (a + b.conj()) / 2.0)
        .collect();
    Ok((zc, zr))
}

/// Index in `from` nearest to `to`, restricted to real, complex or any entries
/// (scipy `_nearest_real_complex_idx`).
#[derive(Clone, Copy, PartialEq)]
enum Which {
    Any,
    Real,
    Complex,
}

fn nearest_idx(from: &[C64], to: C64, which: Which) -> Option<usize> {
    let mut order: Vec<usize> = (0..from.len()).collect();
    order.sort_by(|&a, &b| (from[a] - to).norm().total_cmp(&(from[b] - to).norm()));
    order.into_iter().find(|&i| match which {
        Which::Any => true,
        Which::Real => from[i].im == 0.0,
        Which::Complex => from[i].im != 0.0,
    })
}

fn idx_worst(p: &[C64]) -> usize {
    let mut best = 0;
    for (i, x) in p.iter().enumerate() {
        if Float::abs(1.0 - x.norm()) < Float::abs(1.0 - p[best].norm()) {
            best = i;
        }
    }
    best
}

/// Monic polynomial coefficients `[1, c1, ...]` with the given roots, real part.
fn poly(roots: &[C64]) -> Vec<f64> {
    let mut c = alloc::vec![C64::new(1.0, 0.0)];
    for r in roots {
        let mut next = alloc::vec![C64::new(0.0, 0.0); c.len() + 1];
        for (i, ci) in c.iter().enumerate() {
            next[i] += ci;
            next[i + 1] -= ci * r;
        }
        c = next;
    }
    c.into_iter().map(|x| x.re).collect()
}

/// One section from up to two zeros and two poles (scipy `_single_zpksos`:
/// coefficients right-aligned).
fn single_section(z: &[C64], p: &[C64]) -> [f64; 6] {
    let b = poly(z);
    let a = poly(p);
    let mut row = [0.0; 6];
    row[3 - b.len()..3].copy_from_slice(&b);
    row[6 - a.len()..6].copy_from_slice(&a);
    row
}

/// Digital zeros-poles-gain to second-order sections with scipy's `nearest`
/// pairing: poles closest to the unit circle go into the last sections, each
/// paired with its nearest zero; the gain goes into the first section.
///
/// Fails unless the system is that of a real filter: finite gain, zeros and
/// poles, complex ones in conjugate pairs (scipy raises there too).
pub fn zpk_to_sos(zpk: &Zpk) -> Result<Vec<[f64; 6]>, SignalError> {
    let finite = |c: &C64| c.re.is_finite() && c.im.is_finite();
    if !(zpk.k.is_finite() && zpk.z.iter().all(finite) && zpk.p.iter().all(finite)) {
        return Err(invalid(
            "zpk",
            "a non-finite gain, zero or pole",
            "finite gain, zeros and poles",
        ));
    }
    let (mut z, mut p) = (zpk.z.clone(), zpk.p.clone());
    if z.is_empty() && p.is_empty() {
        return Ok(alloc::vec![[zpk.k, 0.0, 0.0, 1.0, 0.0, 0.0]]);
    }
    while p.len() < z.len() {
        p.push(C64::new(0.0, 0.0));
    }
    while z.len() < p.len() {
        z.push(C64::new(0.0, 0.0));
    }
    let n_sections = p.len().div_ceil(2);
    if p.len() % 2 == 1 {
        p.push(C64::new(0.0, 0.0));
        z.push(C64::new(0.0, 0.0));
    }
    let join = |(c, r): (Vec<C64>, Vec<f64>)| -> Vec<C64> {
        c.into_iter()
            .chain(r.into_iter().map(|x| C64::new(x, 0.0)))
            .collect()
    };
    let mut z = join(cplxreal(&z)?);
    let mut p = join(cplxreal(&p)?);
    let is_real = |x: &C64| x.im == 0.0;
    let mut sos = alloc::vec![[0.0; 6]; n_sections];
    for si in (0..n_sections).rev() {
        let p1 = p.remove(idx_worst(&p));
        let n_real_p = p.iter().filter(|x| is_real(x)).count();
        let n_real_z = z.iter().filter(|x| is_real(x)).count();
        if is_real(&p1) && n_real_p == 0 {
            // Special case 1: the last remaining real pole.
            let i = nearest_idx(&z, p1, Which::Real).unwrap_or(0);
            let z1 = z.remove(i);
            sos[si] = single_section(&[z1, C64::new(0.0, 0.0)], &[p1, C64::new(0.0, 0.0)]);
        } else if p.len() + 1 == z.len() && !is_real(&p1) && n_real_p == 1 && n_real_z == 1 {
            // Special case 2: one real pole and one real zero left; pair the
            // complex pole with a complex zero.
            let i = nearest_idx(&z, p1, Which::Complex).unwrap_or(0);
            let z1 = z.remove(i);
            sos[si] = single_section(&[z1, z1.conj()], &[p1, p1.conj()]);
        } else {
            let p2 = if is_real(&p1) {
                let reals: Vec<usize> = (0..p.len()).filter(|&i| is_real(&p[i])).collect();
                let sub: Vec<C64> = reals.iter().map(|&i| p[i]).collect();
                p.remove(reals[idx_worst(&sub)])
            } else {
                p1.conj()
            };
            if z.is_empty() {
                sos[si] = single_section(&[], &[p1, p2]);
            } else {
                let i = nearest_idx(&z, p1, Which::Any).unwrap_or(0);
                let z1 = z.remove(i);
                if !is_real(&z1) {
                    sos[si] = single_section(&[z1, z1.conj()], &[p1, p2]);
                } else if let Some(j) = nearest_idx(&z, p1, Which::Real) {
                    let z2 = z.remove(j);
                    sos[si] = single_section(&[z1, z2], &[p1, p2]);
                } else {
                    sos[si] = single_section(&[z1], &[p1, p2]);
                }
            }
        }
    }
    for c in &mut sos[0][..3] {
        *c *= zpk.k;
    }
    Ok(sos)
}
