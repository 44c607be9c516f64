//! Shared helpers of the estimation tests: random matrices and the batch
//! weighted least-squares (information form) reference.
#![allow(dead_code)]

use nalgebra::{DMatrix, DVector, SMatrix, SVector};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

pub fn mat<const R: usize, const C: usize>(rng: &mut ChaCha8Rng) -> SMatrix<f64, R, C> {
    SMatrix::from_fn(|_, _| rng.random_range(-1.0..1.0))
}

pub fn spd<const N: usize>(rng: &mut ChaCha8Rng, scale: f64) -> SMatrix<f64, N, N> {
    let a = mat::<N, N>(rng);
    (a * a.transpose() + SMatrix::identity() * 0.5) * scale
}

pub fn gaussian<const N: usize>(rng: &mut ChaCha8Rng, cov: &SMatrix<f64, N, N>) -> SVector<f64, N> {
    let l = nalgebra::Cholesky::new(*cov).expect("SPD").l();
    l * SVector::<f64, N>::from_fn(|_, _| rng.sample(StandardNormal))
}

pub fn rel_err(a: &[f64], b: &[f64]) -> f64 {
    let num: f64 = a
        .iter()
        .zip(b)
        .map(|(x, y)| (x - y).powi(2))
        .sum::<f64>()
        .sqrt();
    let den: f64 = b.iter().map(|y| y * y).sum::<f64>().sqrt();
    num / den
}

/// A random linear-Gaussian problem: prior, transition, noise, measurements.
pub struct Problem<const N: usize, const M: usize> {
    pub f: SMatrix<f64, N, N>,
    pub q: SMatrix<f64, N, N>,
    pub h: SMatrix<f64, M, N>,
    pub r: SMatrix<f64, M, M>,
    pub m0: SVector<f64, N>,
    pub p0: SMatrix<f64, N, N>,
    pub zs: Vec<SVector<f64, M>>,
}

pub fn problem<const N: usize, const M: usize>(seed: u64, k: usize) -> Problem<N, M> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let f = SMatrix::<f64, N, N>::identity() + mat::<N, N>(&mut rng) * 0.3;
    let q = spd::<N>(&mut rng, 0.1);
    let h = mat::<M, N>(&mut rng);
    let r = spd::<M>(&mut rng, 0.5);
    let m0 = SVector::<f64, N>::from_fn(|_, _| rng.random_range(-1.0..1.0));
    let p0 = spd::<N>(&mut rng, 2.0);
    let mut x = m0 + gaussian(&mut rng, &p0);
    let mut zs = Vec::new();
    for _ in 0..k {
        x = f * x + gaussian(&mut rng, &q);
        zs.push(h * x + gaussian(&mut rng, &r));
    }
    Problem {
        f,
        q,
        h,
        r,
        m0,
        p0,
        zs,
    }
}

/// The batch solution over `x_0..x_K`: every state and its covariance block.
pub fn batch<const N: usize, const M: usize>(p: &Problem<N, M>) -> Vec<(Vec<f64>, Vec<f64>)> {
    let k = p.zs.len();
    let dim = N * (k + 1);
    let mut lam = DMatrix::<f64>::zeros(dim, dim);
    let mut eta = DVector::<f64>::zeros(dim);
    let p0i = p.p0.try_inverse().expect("invertible");
    let qi = p.q.try_inverse().expect("invertible");
    let ri = p.r.try_inverse().expect("invertible");
    let add = |lam: &mut DMatrix<f64>, i: usize, j: usize, b: &SMatrix<f64, N, N>| {
        let mut v = lam.view_mut((i * N, j * N), (N, N));
        v += b;
    };
    add(&mut lam, 0, 0, &p0i);
    eta.rows_mut(0, N).copy_from(&(p0i * p.m0));
    for s in 1..=k {
        add(&mut lam, s - 1, s - 1, &(p.f.transpose() * qi * p.f));
        add(&mut lam, s - 1, s, &(-p.f.transpose() * qi));
        add(&mut lam, s, s - 1, &(-qi * p.f));
        add(&mut lam, s, s, &qi);
        add(&mut lam, s, s, &(p.h.transpose() * ri * p.h));
        let mut e = eta.rows_mut(s * N, N);
        e += p.h.transpose() * ri * p.zs[s - 1];
    }
    let chol = lam.cholesky().expect("information matrix SPD");
    let sol = chol.solve(&eta);
    let cov = chol.inverse();
    (0..=k)
        .map(|s| {
            (
                sol.rows(s * N, N).iter().copied().collect(),
                cov.view((s * N, s * N), (N, N)).iter().copied().collect(),
            )
        })
        .collect()
}
