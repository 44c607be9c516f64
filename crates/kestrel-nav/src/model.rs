//! The INS error-state models: 18 states (the source paper's), 15 states and
//! 21 states (the 15 plus gyro and accelerometer scale factors, as KF-GINS
//! carries), all ordinary [`ProcessModel`]s of `kestrel-estimate`.
//!
//! # Error convention
//! Errors are "computed minus true"; corrections subtract. The attitude error
//! `phi` (the phi angle) is defined by `C_b^n(computed) = (I - [phi x]) C_b^n(true)`.
//! Sensor errors are "measured minus true".
//!
//! # States
//! | index | 18-state | 15-state | 21-state |
//! |---|---|---|---|
//! | 0-2 | `phi_E, phi_N, phi_U` (rad) | same | same |
//! | 3-5 | `dv_E, dv_N, dv_U` (m/s) | same | same |
//! | 6-8 | `dL, dlambda` (rad), `dh` (m) | same | same |
//! | 9-11 | gyro random-constant drift `eps_b` (rad/s) | gyro Gauss-Markov drift (rad/s) | as 15 |
//! | 12-14 | gyro Gauss-Markov drift `eps_r` (rad/s) | accel Gauss-Markov bias (m/s^2) | as 15 |
//! | 15-17 | accel Gauss-Markov bias `nabla` (m/s^2) | - | gyro scale factor `s_g` (1) |
//! | 18-20 | - | - | accel scale factor `s_a` (1) |
//!
//! Scale factors (21 states): the sensors measure `(1 + s) x + b` per axis,
//! so a scale-factor error adds `diag(omega_ib^b) s_g` to the gyro error and
//! `diag(f^b) s_a` to the accelerometer error: the attitude rows get
//! `-C_b^n diag(omega_ib^b)`, the velocity rows `C_b^n diag(f^b)` (Shin 2005,
//! *Estimation techniques for low-cost inertial navigation*, eq. 4.46; the
//! KF-GINS model). Each is a first-order Gauss-Markov process like the
//! biases (a random constant when its correlation time is 0).
//!
//! # Equations (derived, not copied from the paper's eq. 8; see its defects)
//! Titterton & Weston (2004), *Strapdown Inertial Navigation Technology*, 12.2:
//! - `phi' = -omega_in x phi + d omega_in - C_b^n eps`
//! - `dv' = f^n x phi - (2 omega_ie + omega_en) x dv - (2 d omega_ie + d omega_en) x v + C_b^n nabla + dg`
//! - `dL' = dv_N / (R_M + h) - v_N dh / (R_M + h)^2`
//! - `dlambda' = dv_E sec L / (R_N + h) + v_E sec L tan L dL / (R_N + h) - v_E sec L dh / (R_N + h)^2`
//! - `dh' = dv_U`
//!
//! with `d omega_ie = [0, -w sin L dL, w cos L dL]`, `d omega_en` from
//! differentiating the transport rate (radius derivatives neglected), and the
//! gravity error `dg_U = -(dg/dL dL + dg/dh dh)`.
//! Gauss-Markov states: `x' = -x / T + w`, `E[w^2] = 2 sigma^2 / T`.
//!
//! Noise `w = [gyro white (3), accel white (3), gyro GM drive (3), accel GM drive (3)]`
//! (and the scale factors' GM drives for 21 states)
//! enters through `G`: `-C_b^n` on the attitude rows, `C_b^n` on the velocity
//! rows, identity on the Markov rows. The paper's `G` has no accelerometer white
//! noise; it is included here because every sensor spec has one.
//!
//! # Discretisation
//! `Phi = I + F dt` (the paper's eq. 9) or `I + F dt + (F dt)^2 / 2`; discrete
//! noise by the trapezoidal rule `Q = (Phi G Qc G^T Phi^T + G Qc G^T) dt / 2`
//! (Groves 2013, eq. 14.83 family).

use kestrel_estimate::{Backend, ProcessModel};
use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

use crate::attitude::skew;
use crate::earth::{OMEGA_IE, gravity_with_derivatives, radii_from_sin};

/// Transition-matrix order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
#[non_exhaustive]
pub enum Discretization {
    /// `Phi = I + F dt` (the paper's).
    #[default]
    FirstOrder,
    /// `Phi = I + F dt + (F dt)^2 / 2`.
    SecondOrder,
}

/// Noise parameters of the error model (SI units).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InsNoise {
    /// Gyro white noise (angle random walk) density, rad/s/sqrt(Hz).
    pub gyro_arw: f64,
    /// Accelerometer white noise (velocity random walk) density, m/s^2/sqrt(Hz).
    pub accel_vrw: f64,
    /// Gyro Gauss-Markov sigma (rad/s) and correlation time (s).
    pub gyro_gm: (f64, f64),
    /// Accelerometer Gauss-Markov sigma (m/s^2) and correlation time (s).
    pub accel_gm: (f64, f64),
    /// Random walk on the gyro random-constant drift (rad/s/sqrt(s)); 0 for a
    /// true random constant (18-state only).
    pub gyro_bias_rw: f64,
    /// Gyro scale-factor Gauss-Markov sigma (1, e.g. 1e-3 for 1000 ppm) and
    /// correlation time (s; 0: a random constant). 21-state only.
    pub gyro_scale_gm: (f64, f64),
    /// Accelerometer scale-factor Gauss-Markov sigma (1) and correlation
    /// time (s). 21-state only.
    pub accel_scale_gm: (f64, f64),
}

/// Scale-factor sigma when a datasheet gives none (1000 ppm, KF-GINS's
/// default for a MEMS unit).
pub const DEFAULT_SCALE_SIGMA: f64 = 1e-3;

/// Scale-factor correlation time when none is given (s; one hour, as
/// KF-GINS).
pub const DEFAULT_SCALE_TAU_S: f64 = 3600.0;

/// The scale-factor Gauss-Markov `(sigma, tau)` when none is given.
pub const DEFAULT_SCALE_GM: (f64, f64) = (DEFAULT_SCALE_SIGMA, DEFAULT_SCALE_TAU_S);

impl InsNoise {
    /// From an IMU datasheet description.
    pub fn from_spec(spec: &crate::imu::ImuSpec) -> Self {
        Self {
            gyro_arw: spec.gyro.noise_density,
            accel_vrw: spec.accel.noise_density,
            gyro_gm: (spec.gyro.gm_sigma, spec.gyro.gm_tau),
            accel_gm: (spec.accel.gm_sigma, spec.accel.gm_tau),
            gyro_bias_rw: 0.0,
            gyro_scale_gm: (
                if spec.gyro.scale > 0.0 {
                    spec.gyro.scale
                } else {
                    DEFAULT_SCALE_SIGMA
                },
                DEFAULT_SCALE_TAU_S,
            ),
            accel_scale_gm: (
                if spec.accel.scale > 0.0 {
                    spec.accel.scale
                } else {
                    DEFAULT_SCALE_SIGMA
                },
                DEFAULT_SCALE_TAU_S,
            ),
        }
    }
}

/// The nominal quantities the error model is linearised about.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Linearization {
    /// Latitude (rad).
    pub lat: f64,
    /// Height (m).
    pub h: f64,
    /// Velocity ENU (m/s).
    pub vel: Vector3<f64>,
    /// `C_b^n`.
    pub c_bn: Matrix3<f64>,
    /// Specific force in ENU, `C_b^n f^b` (m/s^2).
    pub f_n: Vector3<f64>,
    /// Body angular rate `omega_ib^b` (rad/s): the gyro scale-factor
    /// coupling of the 21-state model (unused by the others).
    pub omega_b: Vector3<f64>,
}

/// The INS error-state model with `N = 18`, `N = 15`, `N = 16` or `N = 21` states.
#[derive(Debug, Clone, PartialEq)]
pub struct InsErrorModel<const N: usize> {
    /// Linearisation point (refresh every propagation).
    pub at: Linearization,
    /// Noise parameters.
    pub noise: InsNoise,
    /// Transition order.
    pub discretization: Discretization,
}

/// The paper's 18-state model.
pub type Ins18 = InsErrorModel<18>;
/// The 15-state variant (no random-constant gyro states).
pub type Ins15 = InsErrorModel<15>;
/// The 21-state variant: the 15 plus gyro and accelerometer scale factors.
pub type Ins21 = InsErrorModel<21>;
/// The 16-state variant: the 15 plus the odometer scale factor (a random
/// constant; [`crate::odometer`]).
pub type Ins16 = InsErrorModel<16>;

/// Indices of the sensor-error blocks in an `N`-state layout.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    /// Gyro random-constant drift block start, if any.
    pub gyro_const: Option<usize>,
    /// Gyro Gauss-Markov block start.
    pub gyro_gm: usize,
    /// Accelerometer Gauss-Markov block start.
    pub accel_gm: usize,
    /// Gyro scale-factor block start, if any.
    pub gyro_scale: Option<usize>,
    /// Accelerometer scale-factor block start, if any.
    pub accel_scale: Option<usize>,
    /// The odometer scale-factor state, if any (a random constant: no
    /// coupling into the navigation states, no process noise; see
    /// [`crate::odometer`]).
    pub odo_scale: Option<usize>,
}

impl<const N: usize> InsErrorModel<N> {
    /// The state layout of this model size.
    pub const LAYOUT: Layout = {
        assert!(
            N == 15 || N == 16 || N == 18 || N == 21,
            "INS error models have 15, 16, 18 or 21 states"
        );
        if N == 18 {
            Layout {
                gyro_const: Some(9),
                gyro_gm: 12,
                accel_gm: 15,
                gyro_scale: None,
                accel_scale: None,
                odo_scale: None,
            }
        } else if N == 21 {
            Layout {
                gyro_const: None,
                gyro_gm: 9,
                accel_gm: 12,
                gyro_scale: Some(15),
                accel_scale: Some(18),
                odo_scale: None,
            }
        } else {
            Layout {
                gyro_const: None,
                gyro_gm: 9,
                accel_gm: 12,
                gyro_scale: None,
                accel_scale: None,
                odo_scale: if N == 16 { Some(15) } else { None },
            }
        }
    };

    /// A model linearised at `at`.
    pub fn new(at: Linearization, noise: InsNoise, discretization: Discretization) -> Self {
        Self {
            at,
            noise,
            discretization,
        }
    }

    /// The 9 x 9 navigation block `F_N` of the continuous model.
    pub fn nav_block(at: &Linearization) -> SMatrix<f64, 9, 9> {
        let (lat, h, v) = (at.lat, at.h, at.vel);
        // One sin/cos for the radii (Groves eqs. 2.105, 2.106), the earth and
        // transport rates and the secant/tangent terms.
        let (sl, cl) = lat.sin_cos();
        let (rm, rn) = radii_from_sin(sl);
        let (rmh, rnh) = (rm + h, rn + h);
        let tl = sl / cl;
        let sec = 1.0 / cl;
        let wie = Vector3::new(0.0, OMEGA_IE * cl, OMEGA_IE * sl);
        let wen = Vector3::new(-v[1] / rmh, v[0] / rnh, v[0] * tl / rnh);
        let win = wie + wen;
        // d omega_en / d dv and / d dp (columns dL, dlambda, dh).
        let den_dv = Matrix3::new(
            0.0,
            -1.0 / rmh,
            0.0,
            1.0 / rnh,
            0.0,
            0.0,
            tl / rnh,
            0.0,
            0.0,
        );
        let den_dp = Matrix3::new(
            0.0,
            0.0,
            v[1] / (rmh * rmh),
            0.0,
            0.0,
            -v[0] / (rnh * rnh),
            v[0] * sec * sec / rnh,
            0.0,
            -v[0] * tl / (rnh * rnh),
        );
        let die_dp = Matrix3::new(
            0.0,
            0.0,
            0.0,
            -OMEGA_IE * sl,
            0.0,
            0.0,
            OMEGA_IE * cl,
            0.0,
            0.0,
        );
        // Gravity error: dg_U = -(dg/dL dL + dg/dh dh), analytic derivatives.
        let (_, dgdl, dgdh) = gravity_with_derivatives(lat, h);
        let mut dg_dp = Matrix3::zeros();
        dg_dp[(2, 0)] = -dgdl;
        dg_dp[(2, 2)] = -dgdh;
        let sv = skew(&v);
        let f_pp = Matrix3::new(
            0.0,
            0.0,
            -v[1] / (rmh * rmh),
            v[0] * sec * tl / rnh,
            0.0,
            -v[0] * sec / (rnh * rnh),
            0.0,
            0.0,
            0.0,
        );
        let f_pv = Matrix3::new(0.0, 1.0 / rmh, 0.0, sec / rnh, 0.0, 0.0, 0.0, 0.0, 1.0);
        let mut f = SMatrix::<f64, 9, 9>::zeros();
        f.fixed_view_mut::<3, 3>(0, 0).copy_from(&(-skew(&win)));
        f.fixed_view_mut::<3, 3>(0, 3).copy_from(&den_dv);
        f.fixed_view_mut::<3, 3>(0, 6).copy_from(&(die_dp + den_dp));
        f.fixed_view_mut::<3, 3>(3, 0).copy_from(&skew(&at.f_n));
        f.fixed_view_mut::<3, 3>(3, 3)
            .copy_from(&(-skew(&(wie * 2.0 + wen)) + sv * den_dv));
        f.fixed_view_mut::<3, 3>(3, 6)
            .copy_from(&(sv * (die_dp * 2.0 + den_dp) + dg_dp));
        f.fixed_view_mut::<3, 3>(6, 3).copy_from(&f_pv);
        f.fixed_view_mut::<3, 3>(6, 6).copy_from(&f_pp);
        f
    }

    /// Continuous `F` and `G Qc G^T`.
    pub fn continuous(&self) -> (SMatrix<f64, N, N>, SMatrix<f64, N, N>) {
        let (f12, f22) = self.sensor_blocks();
        let mut f = SMatrix::<f64, N, N>::zeros();
        f.fixed_view_mut::<9, N>(0, 0).copy_from(&f12);
        f.fixed_view_mut::<9, 9>(0, 0)
            .copy_from(&Self::nav_block(&self.at));
        let (w_att, w_vel, w_sensor) = self.noise_blocks();
        let mut gqg = SMatrix::<f64, N, N>::zeros();
        gqg.fixed_view_mut::<3, 3>(0, 0).copy_from(&w_att);
        gqg.fixed_view_mut::<3, 3>(3, 3).copy_from(&w_vel);
        for s in 9..N {
            f[(s, s)] = f22[s];
            gqg[(s, s)] = w_sensor[s];
        }
        (f, gqg)
    }

    /// The sensor-error blocks of `F`: the coupling `F_12` in the first 9
    /// rows (its columns `9..N`; the navigation columns are zero), `-C` on
    /// the gyro drifts and `C` on the accelerometer biases, and the diagonal
    /// `F_22` (entries `9..N`), `-1 / T` for the Gauss-Markov states and 0
    /// for the random constant.
    fn sensor_blocks(&self) -> (SMatrix<f64, 9, N>, SVector<f64, N>) {
        let lay = Self::LAYOUT;
        let c = self.at.c_bn;
        let mut f12 = SMatrix::<f64, 9, N>::zeros();
        let mut f22 = SVector::<f64, N>::zeros();
        let (tg, ta) = (self.noise.gyro_gm.1, self.noise.accel_gm.1);
        let (tsg, tsa) = (self.noise.gyro_scale_gm.1, self.noise.accel_scale_gm.1);
        // Body specific force for the accelerometer scale factor.
        let f_b = c.transpose() * self.at.f_n;
        let w_b = self.at.omega_b;
        for i in 0..3 {
            if tg > 0.0 {
                f22[lay.gyro_gm + i] = -1.0 / tg;
            }
            if ta > 0.0 {
                f22[lay.accel_gm + i] = -1.0 / ta;
            }
            if let (Some(gs), true) = (lay.gyro_scale, tsg > 0.0) {
                f22[gs + i] = -1.0 / tsg;
            }
            if let (Some(as_), true) = (lay.accel_scale, tsa > 0.0) {
                f22[as_ + i] = -1.0 / tsa;
            }
            for j in 0..3 {
                if let Some(g0) = lay.gyro_const {
                    f12[(i, g0 + j)] = -c[(i, j)];
                }
                f12[(i, lay.gyro_gm + j)] = -c[(i, j)];
                f12[(3 + i, lay.accel_gm + j)] = c[(i, j)];
                if let Some(gs) = lay.gyro_scale {
                    f12[(i, gs + j)] = -c[(i, j)] * w_b[j];
                }
                if let Some(as_) = lay.accel_scale {
                    f12[(3 + i, as_ + j)] = c[(i, j)] * f_b[j];
                }
            }
        }
        (f12, f22)
    }

    /// The nonzero blocks of `Phi` without forming `F` or `Phi`: the first 9
    /// rows `[Phi_11, Phi_12]` and the diagonal of `Phi_22` (entries `9..N`
    /// of the vector; `Phi_21 = 0`). With `A = F dt = [[A_11, A_12], [0, D]]`
    /// (`D` diagonal): first order `Phi = I + A`; second order adds
    /// `A^2 / 2 = [[A_11^2, A_11 A_12 + A_12 D], [0, D^2]] / 2`. Equal to the
    /// rows of [`transition`](ProcessModel::transition) (tested).
    pub fn transition_blocks(&self, dt: f64) -> (SMatrix<f64, 9, N>, SVector<f64, N>) {
        let a11 = Self::nav_block(&self.at) * dt;
        // A_12 and D: the sensor blocks of F times dt, rounded as F dt is.
        let (f12, f22) = self.sensor_blocks();
        let mut top = f12 * dt;
        let mut d = f22 * dt;
        let mut phi11 = a11;
        if self.discretization == Discretization::SecondOrder {
            let a11_a12 = a11 * top;
            for j in 9..N {
                for i in 0..9 {
                    top[(i, j)] += (a11_a12[(i, j)] + top[(i, j)] * d[j]) * 0.5;
                }
                d[j] += d[j] * d[j] * 0.5;
            }
            phi11 += a11 * a11 * 0.5;
        }
        for j in 0..9 {
            for i in 0..9 {
                top[(i, j)] = phi11[(i, j)];
            }
            top[(j, j)] += 1.0;
        }
        let mut g = d;
        for j in 9..N {
            g[j] += 1.0;
        }
        (top, g)
    }

    /// The nonzero blocks of `W = G Qc G^T` (see [`continuous`](Self::continuous)):
    /// the attitude and velocity `3 x 3` blocks and the sensor diagonal
    /// (entries `9..N`).
    pub fn noise_blocks(&self) -> (Matrix3<f64>, Matrix3<f64>, SVector<f64, N>) {
        let lay = Self::LAYOUT;
        let c = self.at.c_bn;
        let cc = c * c.transpose();
        let (sg, tg) = self.noise.gyro_gm;
        let (sa, ta) = self.noise.accel_gm;
        let gm_q = |(s, t): (f64, f64)| if t > 0.0 { 2.0 * s * s / t } else { 0.0 };
        let (qg, qa) = (gm_q((sg, tg)), gm_q((sa, ta)));
        let (qsg, qsa) = (
            gm_q(self.noise.gyro_scale_gm),
            gm_q(self.noise.accel_scale_gm),
        );
        let mut w = SVector::<f64, N>::zeros();
        for i in 0..3 {
            w[lay.gyro_gm + i] = qg;
            w[lay.accel_gm + i] = qa;
            if let Some(gs) = lay.gyro_scale {
                w[gs + i] = qsg;
            }
            if let Some(as_) = lay.accel_scale {
                w[as_ + i] = qsa;
            }
            if let Some(g0) = lay.gyro_const {
                w[g0 + i] = self.noise.gyro_bias_rw.powi(2);
            }
        }
        (
            cc * self.noise.gyro_arw.powi(2),
            cc * self.noise.accel_vrw.powi(2),
            w,
        )
    }

    fn phi_of(&self, f: &SMatrix<f64, N, N>, dt: f64) -> SMatrix<f64, N, N> {
        let mut phi = *f;
        phi *= dt;
        if self.discretization == Discretization::SecondOrder {
            phi += phi * phi * 0.5;
        }
        for i in 0..N {
            phi[(i, i)] += 1.0;
        }
        phi
    }
}

impl<const N: usize> ProcessModel<f64, N> for InsErrorModel<N> {
    /// `Phi dx`; a zero error state (the closed-loop filter's, after every
    /// injection) stays zero without building `Phi`.
    fn propagate(&self, x: &SVector<f64, N>, dt: f64) -> SVector<f64, N> {
        if x.iter().all(|v| *v == 0.0) {
            return *x;
        }
        self.transition(x, dt) * x
    }

    fn transition(&self, _x: &SVector<f64, N>, dt: f64) -> SMatrix<f64, N, N> {
        let (f, _) = self.continuous();
        self.phi_of(&f, dt)
    }

    fn noise(&self, _x: &SVector<f64, N>, dt: f64) -> SMatrix<f64, N, N> {
        let (f, gqg) = self.continuous();
        let phi = self.phi_of(&f, dt);
        let mut q = (phi * gqg * phi.transpose() + gqg) * (0.5 * dt);
        kestrel_estimate::backend::symmetrize(&mut q);
        q
    }

    fn propagate_covariance<B: Backend<f64>>(
        &self,
        backend: &mut B,
        p: &mut SMatrix<f64, N, N>,
        _x: &SVector<f64, N>,
        dt: f64,
    ) {
        // The trapezoidal Q = (Phi W Phi^T + W) dt / 2 (W = G Qc G^T) folds
        // into one propagation: Phi P Phi^T + Q = Phi (P + W dt/2) Phi^T + W dt/2.
        // W is block-diagonal (two 3 x 3 blocks and the sensor diagonal), so
        // adding it costs a few dozen additions, and Phi comes as its nonzero
        // blocks: no N x N F, Phi or Q is formed.
        let _ = backend;
        let (top, g) = self.transition_blocks(dt);
        let (w_att, w_vel, w_sensor) = self.noise_blocks();
        let h = 0.5 * dt;
        let add_w = |m: &mut SMatrix<f64, N, N>| {
            for j in 0..3 {
                for i in 0..3 {
                    m[(i, j)] += w_att[(i, j)] * h;
                    m[(3 + i, 3 + j)] += w_vel[(i, j)] * h;
                }
            }
            for s in 9..N {
                m[(s, s)] += w_sensor[s] * h;
            }
        };
        add_w(p);
        structured_in_place(p, &top, &g, None);
        add_w(p);
    }
}

/// `P <- Phi P Phi^T + Q` for the INS block structure
/// `Phi = [[Phi_11 (9 x 9), Phi_12], [0, Phi_22 diagonal]]` (both
/// discretisations keep it: the sensor states only decay), exactly
/// symmetric (the lower triangle mirrored). Costs
/// `9 N^2 + 81 N` multiply-adds instead of the dense `2 N^3` (see
/// `structured_in_place`); other sizes fall back to the dense product. Tested
/// equal to the dense product (`tests/error_model.rs`).
pub fn structured_propagate<const N: usize>(
    p: &mut SMatrix<f64, N, N>,
    phi: &SMatrix<f64, N, N>,
    q: &SMatrix<f64, N, N>,
) {
    if N == 18 || N == 15 || N == 21 {
        // Column-major raw storage: `m.data.0[j][i]` is `m(i, j)`.
        let mut top = SMatrix::<f64, 9, N>::zeros();
        for (tc, pc) in top.data.0.iter_mut().zip(phi.data.0.iter()) {
            tc.copy_from_slice(&pc[..9]);
        }
        let mut g = SVector::<f64, N>::zeros();
        for i in 9..N {
            g[i] = phi.data.0[i][i];
        }
        structured_in_place(p, &top, &g, Some(q));
        // The whole matrix, for callers outside a filter: the lower
        // triangle mirrored.
        let o = &mut p.data.0;
        for j in 1..N {
            for i in 0..j {
                o[j][i] = o[i][j];
            }
        }
    } else {
        let out = phi * *p * phi.transpose() + q;
        *p = out;
    }
}

/// `P <- Phi P Phi^T + Q` in place (`Q = 0` when `None`) for `N = 9 + S`
/// with `Phi_21 = 0` and `Phi_22` diagonal, `Phi` given as its blocks: the
/// first 9 rows `top` (`Phi_top`, `9 x N`) and the diagonal `g` of `Phi_22`
/// (entries `9..N`). Writes the lower triangle only, the one the filter
/// commits ([`Backend::commit_lower`]
/// mirrors it); the strict upper triangle keeps `P`'s values. Two
/// fixed-size products (`kestrel_estimate`'s `Simd` kernels) read all of
/// `P` they need before anything is written: `W = P Phi_top^T` (`N x 9`,
/// whole columns of `N` rows; `W^T = Phi_top P` as `P` is symmetric) and
/// the navigation block `Phi_top W`; the cross block `W_{s,:} g_s` (rows
/// `s >= 9` of `W`'s columns, contiguous) and the sensor block
/// `g_r g_s P_rs` (elementwise) follow.
fn structured_in_place<const N: usize>(
    p: &mut SMatrix<f64, N, N>,
    top: &SMatrix<f64, 9, N>,
    g: &SVector<f64, N>,
    q: Option<&SMatrix<f64, N, N>>,
) {
    use kestrel_estimate::simd_backend::{gemm_nn_set_into, gemm_nt_set_into};
    let mut w = SMatrix::<f64, N, 9>::zeros();
    gemm_nt_set_into(&mut w, 1.0, p, top);
    let mut nav = SMatrix::<f64, 9, 9>::zeros();
    gemm_nn_set_into(&mut nav, 1.0, top, &w);
    // Column-major raw storage: `o[j][i]` is `P(i, j)`; lower triangle: i >= j.
    let o = &mut p.data.0;
    let (nv, wd) = (&nav.data.0, &w.data.0);
    let base = |j: usize, i: usize| q.map_or(0.0, |q| q.data.0[j][i]);
    for j in 0..9 {
        for i in j..9 {
            o[j][i] = base(j, i) + nv[j][i];
        }
        for s in 9..N {
            o[j][s] = base(j, s) + wd[j][s] * g[s];
        }
    }
    for s in 9..N {
        let gs = g[s];
        for r in s..N {
            o[s][r] = base(s, r) + (g[r] * gs) * o[s][r];
        }
    }
}
