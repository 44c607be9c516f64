//! WGS-84 earth model: radii of curvature, normal gravity, earth and transport
//! rates, and geodetic / ECEF / local ENU conversions.
//!
//! Frames: `n` is the local-level navigation frame East-North-Up; `e` is ECEF.
//! Position is geodetic latitude `L`, longitude `lambda` (rad) and ellipsoidal
//! height `h` (m). Sources: Groves, *Principles of GNSS, Inertial, and
//! Multisensor Integrated Navigation Systems*, 2nd ed. (2013), chapter 2.

use nalgebra::{Matrix3, Vector3};

/// WGS-84 semi-major axis `a` (m).
pub const A: f64 = 6_378_137.0;
/// WGS-84 flattening `f`.
pub const F: f64 = 1.0 / 298.257_223_563;
/// First eccentricity squared `e^2 = f (2 - f)`.
pub const E2: f64 = F * (2.0 - F);
/// Earth rotation rate `omega_ie` (rad/s).
pub const OMEGA_IE: f64 = 7.292_115e-5;
/// Earth gravitational constant `GM` (m^3/s^2).
pub const GM: f64 = 3.986_004_418e14;
/// Normal gravity at the equator (m/s^2).
pub const G_EQUATOR: f64 = 9.780_325_335_9;
/// Somigliana constant `k = (b g_p) / (a g_e) - 1`.
const SOMIGLIANA_K: f64 = 0.001_931_853;

/// Meridian radius `R_M` and prime-vertical radius `R_N` at latitude `lat`
/// (Groves eqs. 2.105, 2.106).
pub fn radii(lat: f64) -> (f64, f64) {
    radii_from_sin(lat.sin())
}

/// [`radii`] from `sin L`, for callers that already have it.
pub fn radii_from_sin(sin_lat: f64) -> (f64, f64) {
    let w = 1.0 - E2 * (sin_lat * sin_lat);
    let rn = A / w.sqrt();
    let rm = A * (1.0 - E2) / (w * w.sqrt());
    (rm, rn)
}

/// Magnitude of normal gravity (gravitation plus centrifugal) at `lat`, `h`:
/// Somigliana's surface formula (Groves eq. 2.134) with the second-order height
/// correction (Groves eq. 2.139).
pub fn gravity(lat: f64, h: f64) -> f64 {
    let (g0, _, corr) = gravity_terms(lat.sin().powi(2), h);
    g0 * corr
}

/// The terms of [`gravity`] from `sin^2 L`: the surface value `g0`
/// (Groves eq. 2.134), the first-order height coefficient `k1` and the
/// height correction `1 - k1 h + 3 h^2 / a^2` (Groves eq. 2.139).
fn gravity_terms(s2: f64, h: f64) -> (f64, f64, f64) {
    let g0 = G_EQUATOR * (1.0 + SOMIGLIANA_K * s2) / (1.0 - E2 * s2).sqrt();
    let m = OMEGA_IE * OMEGA_IE * A * A * (1.0 - F) / GM;
    let k1 = 2.0 / A * (1.0 + F + m - 2.0 * F * s2);
    (g0, k1, 1.0 - k1 * h + 3.0 * h * h / (A * A))
}

/// Normal gravity with its partial derivatives, `(g, dg/dL, dg/dh)`: the
/// analytic derivatives of [`gravity`] (tested against central differences).
pub fn gravity_with_derivatives(lat: f64, h: f64) -> (f64, f64, f64) {
    let (sl, cl) = lat.sin_cos();
    let s2 = sl * sl;
    let (g0, k1, corr) = gravity_terms(s2, h);
    // d g0 / d(sin^2 L).
    let w = 1.0 - E2 * s2;
    let sw = w.sqrt();
    let dg0 = G_EQUATOR * (SOMIGLIANA_K / sw + (1.0 + SOMIGLIANA_K * s2) * 0.5 * E2 / (w * sw));
    // d(sin^2 L)/dL = 2 sin L cos L; d corr / d(sin^2 L) = 4 F h / A.
    let dgdl = 2.0 * sl * cl * (dg0 * corr + g0 * 4.0 * F * h / A);
    let dgdh = g0 * (-k1 + 6.0 * h / (A * A));
    (g0 * corr, dgdl, dgdh)
}

/// Gravity vector in ENU: `[0, 0, -g]`.
pub fn gravity_n(lat: f64, h: f64) -> Vector3<f64> {
    Vector3::new(0.0, 0.0, -gravity(lat, h))
}

/// Earth rate in ENU: `omega_ie^n = [0, w cos L, w sin L]`.
pub fn earth_rate_n(lat: f64) -> Vector3<f64> {
    Vector3::new(0.0, OMEGA_IE * lat.cos(), OMEGA_IE * lat.sin())
}

/// Transport rate in ENU for velocity `v = [vE, vN, vU]`:
/// `omega_en^n = [-vN / (R_M + h), vE / (R_N + h), vE tan L / (R_N + h)]`.
pub fn transport_rate_n(lat: f64, h: f64, v: &Vector3<f64>) -> Vector3<f64> {
    let (rm, rn) = radii(lat);
    Vector3::new(
        -v[1] / (rm + h),
        v[0] / (rn + h),
        v[0] * lat.tan() / (rn + h),
    )
}

/// Geodetic to ECEF (Groves eq. 2.112).
pub fn geodetic_to_ecef(lat: f64, lon: f64, h: f64) -> Vector3<f64> {
    let (_, rn) = radii(lat);
    let (sl, cl) = lat.sin_cos();
    let (so, co) = lon.sin_cos();
    Vector3::new(
        (rn + h) * cl * co,
        (rn + h) * cl * so,
        ((1.0 - E2) * rn + h) * sl,
    )
}

/// ECEF to geodetic by Bowring's initial value and fixed-point iteration
/// (converges to below 1e-12 rad in a few steps for terrestrial heights).
pub fn ecef_to_geodetic(r: &Vector3<f64>) -> (f64, f64, f64) {
    let lon = r[1].atan2(r[0]);
    let p = (r[0] * r[0] + r[1] * r[1]).sqrt();
    let mut lat = r[2].atan2(p * (1.0 - E2));
    let mut h = 0.0;
    for _ in 0..10 {
        let (_, rn) = radii(lat);
        h = if lat.cos().abs() > 1e-6 {
            p / lat.cos() - rn
        } else {
            r[2] / lat.sin() - rn * (1.0 - E2)
        };
        lat = r[2].atan2(p * (1.0 - E2 * rn / (rn + h)));
    }
    (lat, lon, h)
}

/// Rotation from ECEF to ENU at `lat`, `lon` (`C_e^n`, Groves eq. 2.150 with
/// rows reordered to ENU).
pub fn ecef_to_enu_matrix(lat: f64, lon: f64) -> Matrix3<f64> {
    let (sl, cl) = lat.sin_cos();
    let (so, co) = lon.sin_cos();
    Matrix3::new(-so, co, 0.0, -sl * co, -sl * so, cl, cl * co, cl * so, sl)
}

/// East, north, up offset (m) of `(lat, lon, h)` from the reference point,
/// exact (through ECEF).
pub fn enu_offset(reference: (f64, f64, f64), point: (f64, f64, f64)) -> Vector3<f64> {
    let r0 = geodetic_to_ecef(reference.0, reference.1, reference.2);
    let r = geodetic_to_ecef(point.0, point.1, point.2);
    ecef_to_enu_matrix(reference.0, reference.1) * (r - r0)
}

/// Small-offset ENU difference `a - b` in metres using the local radii at `b`
/// (first order; used for filter residuals, where offsets are metres).
pub fn enu_difference(a: (f64, f64, f64), b: (f64, f64, f64)) -> Vector3<f64> {
    EnuScale::at(b).difference(a, b)
}

/// The local metres per radian of [`enu_difference`] at one point `b`, for
/// many differences from the same point (the trigonometry once): the same
/// values bit for bit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnuScale {
    /// `R_N + h` (m).
    rn_h: f64,
    /// `cos L`.
    cos_lat: f64,
    /// `R_M + h` (m).
    rm_h: f64,
}

impl EnuScale {
    /// The scale at `b = (lat, lon, h)` (rad, rad, m).
    pub fn at(b: (f64, f64, f64)) -> Self {
        let (rm, rn) = radii(b.0);
        Self {
            rn_h: rn + b.2,
            cos_lat: b.0.cos(),
            rm_h: rm + b.2,
        }
    }

    /// [`enu_difference`] `a - b`, where `b` is the point of [`at`](Self::at).
    pub fn difference(&self, a: (f64, f64, f64), b: (f64, f64, f64)) -> Vector3<f64> {
        Vector3::new(
            (a.1 - b.1) * self.rn_h * self.cos_lat,
            (a.0 - b.0) * self.rm_h,
            a.2 - b.2,
        )
    }
}
