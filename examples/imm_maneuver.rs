//! A manoeuvring target tracked by an interacting multiple model estimator
//! (constant velocity + coordinated turns left and right), compared with
//! each of its models alone: Monte Carlo RMS position and velocity error with
//! 95 % confidence intervals, and the average NEES.
//!
//! Truth (2-D, state `[x, y, vx, vy]`, 1 s steps, 160 s): straight, a 3 deg/s
//! left turn, straight, a 3 deg/s right turn, straight; position measured
//! with 10 m noise. Models (Bar-Shalom, Li & Kirubarajan 2001): constant
//! velocity (eq. 6.2.2-12) and the coordinated turn at a known rate
//! (sec. 11.7.1, eq. 11.7.1-4), all Kalman filters; switch probability 0.02
//! per step.
//!
//! ```text
//! cargo run --release --example imm_maneuver -- [runs]     (default 100)
//! ```

use kestrel::estimate::nalgebra::{Matrix2, Matrix2x4, Matrix4, SVector, Vector2, Vector4};
use kestrel::estimate::{
    ConstantVelocity, EstimateError, Estimator, Imm, KalmanFilter, LinearMeasurement, ProcessModel,
    nees,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;

const DT: f64 = 1.0;
const STEPS: usize = 160;
const TURN: f64 = 3.0 * std::f64::consts::PI / 180.0;
const R_POS: f64 = 100.0; // (10 m)^2
const Q_TRUTH: f64 = 0.01; // truth acceleration noise density, m^2/s^3

/// The coordinated turn at a known rate `omega` (rad/s), `[x, y, vx, vy]`,
/// with white acceleration noise of density `q` as for constant velocity.
#[derive(Debug, Clone, Copy)]
struct CoordinatedTurn {
    omega: f64,
    cv: ConstantVelocity<f64, 4>,
}

impl CoordinatedTurn {
    fn new(omega: f64, q: f64) -> Self {
        Self {
            omega,
            cv: ConstantVelocity::new(q),
        }
    }
}

impl ProcessModel<f64, 4> for CoordinatedTurn {
    fn transition(&self, _x: &Vector4<f64>, dt: f64) -> Matrix4<f64> {
        let w = self.omega;
        if w.abs() < 1e-12 {
            return self.cv.transition(_x, dt);
        }
        let (s, c) = (w * dt).sin_cos();
        // Bar-Shalom et al. (2001), eq. 11.7.1-4, state order [x, y, vx, vy].
        Matrix4::new(
            1.0,
            0.0,
            s / w,
            -(1.0 - c) / w, //
            0.0,
            1.0,
            (1.0 - c) / w,
            s / w, //
            0.0,
            0.0,
            c,
            -s, //
            0.0,
            0.0,
            s,
            c,
        )
    }
    fn noise(&self, x: &Vector4<f64>, dt: f64) -> Matrix4<f64> {
        self.cv.noise(x, dt)
    }
}

fn gps() -> LinearMeasurement<f64, 4, 2> {
    let mut h = Matrix2x4::zeros();
    h[(0, 0)] = 1.0;
    h[(1, 1)] = 1.0;
    LinearMeasurement {
        h,
        r: Matrix2::identity() * R_POS,
    }
}

/// The truth's turn rate at step `k`.
fn truth_rate(k: usize) -> f64 {
    match k {
        30..60 => TURN,
        90..120 => -TURN,
        _ => 0.0,
    }
}

fn normal<const D: usize>(rng: &mut ChaCha8Rng) -> SVector<f64, D> {
    SVector::from_fn(|_, _| rng.sample(StandardNormal))
}

struct Run {
    truth: Vec<Vector4<f64>>,
    z: Vec<Vector2<f64>>,
}

fn simulate(seed: u64) -> Run {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut x = Vector4::new(0.0, 0.0, 60.0, 0.0);
    let mut truth = vec![x];
    let mut z = Vec::new();
    for k in 0..STEPS {
        let model = CoordinatedTurn::new(truth_rate(k), Q_TRUTH);
        let q = model
            .noise(&x, DT)
            .cholesky()
            .map(|c| c.l())
            .unwrap_or_default();
        x = model.propagate(&x, DT) + q * normal::<4>(&mut rng);
        truth.push(x);
        z.push(x.fixed_rows::<2>(0).into_owned() + normal::<2>(&mut rng) * R_POS.sqrt());
    }
    Run { truth, z }
}

fn kf_start(run: &Run) -> Result<KalmanFilter<f64, 4>, EstimateError> {
    // Started from the first fix, velocity loosely known.
    let x0 = Vector4::new(run.z[0][0], run.z[0][1], 60.0, 0.0);
    KalmanFilter::new(
        x0,
        Matrix4::from_diagonal(&Vector4::new(R_POS, R_POS, 25.0, 25.0)),
    )
}

/// Position and velocity squared errors and NEES summed over one run.
#[derive(Default, Clone, Copy)]
struct Score {
    pos2: f64,
    vel2: f64,
    nees: f64,
    n: usize,
}

fn score<E: Estimator<f64, 4>>(
    e: &mut E,
    run: &Run,
    mut predict: impl FnMut(&mut E) -> Result<(), EstimateError>,
) -> Result<Score, EstimateError> {
    let mut s = Score::default();
    for (k, z) in run.z.iter().enumerate().skip(1) {
        predict(e)?;
        e.update(&gps(), z)?;
        let err = e.state() - run.truth[k + 1];
        s.pos2 += err.fixed_rows::<2>(0).norm_squared();
        s.vel2 += err.fixed_rows::<2>(2).norm_squared();
        s.nees += nees(&err, e.covariance()).unwrap_or(f64::NAN);
        s.n += 1;
    }
    Ok(s)
}

/// Mean and 95 % half-width (normal approximation over runs) of per-run RMS.
fn mean_ci(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / (n - 1.0).max(1.0);
    (m, 1.96 * (var / n).sqrt())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let runs: usize = match std::env::args().nth(1) {
        Some(a) => a
            .parse()
            .map_err(|_| format!("runs must be a positive integer, got {a:?}"))?,
        None => 100,
    };
    if runs < 2 {
        return Err("runs must be at least 2".into());
    }
    // Each single model tuned as one would alone: CV with enough noise to
    // follow turns, a turn model at the right rate.
    let q_cv = 5.0;
    let cv = ConstantVelocity::<f64, 4>::new(q_cv);
    let cv_quiet = ConstantVelocity::<f64, 4>::new(Q_TRUTH);
    let left = CoordinatedTurn::new(TURN, Q_TRUTH);
    let right = CoordinatedTurn::new(-TURN, Q_TRUTH);
    let stay = 0.98;
    let off = (1.0 - stay) / 2.0;
    let switch = [[stay, off, off], [off, stay, off], [off, off, stay]];

    let names = [
        "IMM (CV + CT left + CT right)",
        "CV alone (q 5)",
        "CV alone (q 0.01)",
        "CT left alone",
    ];
    let mut pos: [Vec<f64>; 4] = Default::default();
    let mut vel: [Vec<f64>; 4] = Default::default();
    let mut ne: [Vec<f64>; 4] = Default::default();
    for seed in 0..runs as u64 {
        let run = simulate(seed);
        let start = kf_start(&run)?;
        let mut imm = Imm::new(
            [start.clone(), start.clone(), start.clone()],
            [0.8, 0.1, 0.1],
            switch,
        )?;
        let models = (cv_quiet, left, right);
        let scores = [
            score(&mut imm, &run, |e| e.predict_modes(&models, DT))?,
            score(&mut start.clone(), &run, |e| e.predict(&cv, DT))?,
            score(&mut start.clone(), &run, |e| e.predict(&cv_quiet, DT))?,
            score(&mut start.clone(), &run, |e| e.predict(&left, DT))?,
        ];
        for (i, s) in scores.iter().enumerate() {
            pos[i].push((s.pos2 / s.n as f64).sqrt());
            vel[i].push((s.vel2 / s.n as f64).sqrt());
            ne[i].push(s.nees / s.n as f64);
        }
    }
    println!("{runs} runs x {STEPS} s, turns of 3 deg/s at 60 m/s, 10 m position noise");
    println!(
        "{:<32} {:>18} {:>18} {:>10}",
        "estimator", "RMS pos (m)", "RMS vel (m/s)", "ANEES (4)"
    );
    for i in 0..4 {
        let (p, pc) = mean_ci(&pos[i]);
        let (v, vc) = mean_ci(&vel[i]);
        let (n, _) = mean_ci(&ne[i]);
        println!(
            "{:<32} {:>9.2} +- {:<5.2} {:>9.3} +- {:<5.3} {:>10.2}",
            names[i], p, pc, v, vc, n
        );
    }
    Ok(())
}
