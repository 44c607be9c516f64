//! Inverse mechanization: the error-free IMU increments that make
//! kestrel-nav's forward mechanization follow a truth trajectory.
//!
//! For each interval the increment is solved so that `mechanize(truth_{k-1},
//! inc, prev_inc)` reproduces `truth_k`'s attitude and velocity: starting from
//! `dtheta = log(q_{k-1}^-1 q_k)` and `dv = C^T (v_k - v_{k-1} - g dt)`, four
//! fixed-point corrections (body-frame attitude residual into `dtheta`,
//! velocity residual rotated into `dv`) converge to round-off, because the
//! mechanization is a near-identity map of the increments. Position follows
//! from the velocities; the residual position error is the bound stated in
//! the crate docs and enforced by the tests.

use kestrel_nav::earth::gravity_n;
use kestrel_nav::imu::{ImuIncrement, ImuSample};
use kestrel_nav::mechanization::{NavState, mechanize};
use nalgebra::Vector3;

/// The increments, one per interval `(t_{k-1}, t_k]`.
pub fn increments(truth: &[NavState]) -> Vec<ImuIncrement> {
    let mut out: Vec<ImuIncrement> = Vec::with_capacity(truth.len().saturating_sub(1));
    for w in truth.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        let dt = b.t - a.t;
        let c = a.q_nb.to_rotation_matrix().into_inner();
        let mut inc = ImuIncrement {
            t: b.t,
            dt,
            dtheta: (a.q_nb.inverse() * b.q_nb).scaled_axis(),
            dv: c.transpose() * (b.vel - a.vel - gravity_n(a.lat, a.h) * dt),
        };
        let (dth_p, dv_p) = match out.last() {
            Some(p) => (p.dtheta * (dt / p.dt), p.dv * (dt / p.dt)),
            None => (inc.dtheta, inc.dv),
        };
        for _ in 0..4 {
            // The first step of a run uses its own increment as the previous one.
            let (tp, vp) = if out.is_empty() {
                (inc.dtheta, inc.dv)
            } else {
                (dth_p, dv_p)
            };
            let m = mechanize(a, &inc, &tp, &vp);
            inc.dtheta += (m.q_nb.inverse() * b.q_nb).scaled_axis();
            inc.dv += c.transpose() * (b.vel - m.vel);
        }
        out.push(inc);
    }
    out
}

/// Error-free rate samples (interval means) from increments, with a first
/// sample at the trajectory start carrying the first interval's rates.
pub fn rates(t0: f64, incs: &[ImuIncrement]) -> Vec<ImuSample> {
    let mut out = Vec::with_capacity(incs.len() + 1);
    if let Some(f) = incs.first() {
        out.push(ImuSample {
            t: t0,
            gyro: f.dtheta / f.dt,
            accel: f.dv / f.dt,
        });
    }
    out.extend(incs.iter().map(|i| ImuSample {
        t: i.t,
        gyro: i.dtheta / i.dt,
        accel: i.dv / i.dt,
    }));
    out
}

/// Zero vector helper for callers building error-free data.
pub fn zero() -> Vector3<f64> {
    Vector3::zeros()
}
