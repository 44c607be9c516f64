//! Evaluation protocols for a recording with an accurate GNSS reference
//! (drive_0708's README): degrade what the filter sees, score against the
//! untouched reference.

use nalgebra::Vector3;

use crate::earth::enu_difference;
use crate::integrator::{GnssFix, SolutionRecord};

/// A small deterministic Gaussian generator (SplitMix64 + Box-Muller), so
/// that protocols are reproducible from a seed on any machine.
#[derive(Debug, Clone)]
pub struct SeededNormal {
    state: u64,
    spare: Option<f64>,
}

impl SeededNormal {
    /// A generator from `seed`.
    pub fn new(seed: u64) -> Self {
        Self {
            state: seed ^ 0x9E37_79B9_7F4A_7C15,
            spare: None,
        }
    }

    fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    fn uniform(&mut self) -> f64 {
        ((self.next_u64() >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    /// One standard normal draw.
    pub fn sample(&mut self) -> f64 {
        if let Some(s) = self.spare.take() {
            return s;
        }
        let (u1, u2) = (self.uniform(), self.uniform());
        let r = (-2.0 * u1.ln()).sqrt();
        let a = std::f64::consts::TAU * u2;
        self.spare = Some(r * a.sin());
        r * a.cos()
    }
}

/// The paper protocol: every `every`-th fix, position only, with seeded
/// Gaussian noise of `sigma` metres per ENU axis (and that sigma as the fix's).
pub fn decimate_with_noise(fixes: &[GnssFix], every: usize, sigma: f64, seed: u64) -> Vec<GnssFix> {
    let mut rng = SeededNormal::new(seed);
    fixes
        .iter()
        .step_by(every.max(1))
        .map(|f| {
            let d = Vector3::new(rng.sample(), rng.sample(), rng.sample()) * sigma;
            let (rm, rn) = crate::earth::radii(f.lat);
            GnssFix {
                lat: f.lat + d[1] / (rm + f.h),
                lon: f.lon + d[0] / ((rn + f.h) * f.lat.cos()),
                h: f.h + d[2],
                sigma: Vector3::repeat(sigma),
                vel: None,
                ..*f
            }
        })
        .collect()
}

/// A degraded GNSS protocol from a dense record, as `kestrel run
/// --gnss-interval S --gnss-noise SIGMA --seed N`: one fix every `interval_s`
/// (rounded to a whole number of the fixes' median step; `None` keeps every
/// fix) with seeded Gaussian noise of `sigma_m` per ENU axis (`None` or 0:
/// none, and the fixes' own sigmas). A non-positive interval, a negative
/// noise or a record whose median step is not positive is an error naming
/// `names` (the option names of the caller, interval then noise); an
/// interval under half the median step keeps every fix and says so in the
/// returned warning.
pub fn degrade(
    fixes: &[GnssFix],
    interval_s: Option<f64>,
    sigma_m: Option<f64>,
    seed: u64,
    names: [&str; 2],
) -> Result<(Vec<GnssFix>, Option<String>), String> {
    if interval_s.is_none() && sigma_m.is_none() {
        return Ok((fixes.to_vec(), None));
    }
    let mut warning = None;
    let every = match interval_s {
        Some(s) if !(s > 0.0 && s.is_finite()) => {
            return Err(format!("invalid {} {s}: expected > 0 s", names[0]));
        }
        Some(s) => {
            let mut d: Vec<f64> = fixes.windows(2).map(|w| w[1].t - w[0].t).collect();
            d.sort_by(f64::total_cmp);
            let med = d.get(d.len() / 2).copied().unwrap_or(1.0);
            if !(med > 0.0) {
                return Err(format!(
                    "{}: the GNSS file's median step is {med} s",
                    names[0]
                ));
            }
            if s < 0.5 * med {
                warning = Some(format!(
                    "{} {s} s is shorter than the fixes' median step {med:.3} s: every fix is kept",
                    names[0]
                ));
            }
            ((s / med).round() as usize).max(1)
        }
        None => 1,
    };
    let sigma = sigma_m.unwrap_or(0.0);
    if !(sigma >= 0.0 && sigma.is_finite()) {
        return Err(format!("invalid {} {sigma}: expected >= 0 m", names[1]));
    }
    let out = if sigma > 0.0 {
        decimate_with_noise(fixes, every, sigma, seed)
    } else {
        fixes.iter().step_by(every).copied().collect()
    };
    Ok((out, warning))
}

/// Outage windows `[start, end)`: from `t0 + lead`, `off` seconds without GNSS
/// then `on` seconds with it, repeated until `t_end`.
pub fn outage_windows(t0: f64, t_end: f64, lead: f64, off: f64, on: f64) -> Vec<(f64, f64)> {
    let mut w = Vec::new();
    let mut s = t0 + lead;
    while s < t_end {
        w.push((s, (s + off).min(t_end)));
        s += off + on;
    }
    w
}

/// The fixes outside every window.
pub fn remove_windows(fixes: &[GnssFix], windows: &[(f64, f64)]) -> Vec<GnssFix> {
    fixes
        .iter()
        .copied()
        .filter(|f| !windows.iter().any(|(a, b)| f.t >= *a && f.t < *b))
        .collect()
}

/// How long after a fix at `t` the record that holds its update may come
/// (s): [`record_after_update`].
pub const UPDATE_RECORD_WINDOW_S: f64 = 0.1;

/// The first record of `sol` at or after `t`, within
/// [`UPDATE_RECORD_WINDOW_S`]: for a GNSS fix at `t`, the solution right
/// after its update (the update is applied within the IMU interval that
/// ends at that record).
pub fn record_after_update(sol: &[SolutionRecord], t: f64) -> Option<&SolutionRecord> {
    let k = sol.partition_point(|r| r.t < t);
    sol.get(k).filter(|r| r.t - t <= UPDATE_RECORD_WINDOW_S)
}

/// An ENU error as `[E, N, U, horizontal]`.
pub fn axes4(e: &Vector3<f64>) -> [f64; 4] {
    [e[0], e[1], e[2], (e[0] * e[0] + e[1] * e[1]).sqrt()]
}

/// How much worse than its own fixes (horizontal RMS at their epochs) the
/// forward solution may be before [`accuracy_warning`] speaks: by chance
/// alone about 1 in 20 simulated pedestrian runs is worse at all.
pub const ACCURACY_MARGIN: f64 = 1.1;

/// At the epochs of `fixes`: the RMS `[E, N, U, H]` of the fixes and of the
/// solution's antenna position right after each ([`record_after_update`]),
/// with `errors(fix, record)` giving both errors against one reference
/// (`None`: the epoch is not scored); `None` when no epoch is.
/// [`errors_against_fixes`] is the reference of a GNSS file's fixed epochs.
pub fn score_at_fixes(
    records: &[SolutionRecord],
    fixes: &[GnssFix],
    errors: impl Fn(&GnssFix, &SolutionRecord) -> Option<(Vector3<f64>, Vector3<f64>)>,
) -> Option<([f64; 4], [f64; 4])> {
    let (mut fix_sq, mut sol_sq) = ([0.0f64; 4], [0.0f64; 4]);
    let mut n = 0usize;
    let add = |sq: &mut [f64; 4], e: Vector3<f64>| {
        for (s, v) in sq.iter_mut().zip(axes4(&e)) {
            *s += v * v;
        }
    };
    for f in fixes {
        let Some(rec) = record_after_update(records, f.t) else {
            continue;
        };
        let Some((e_fix, e_sol)) = errors(f, rec) else {
            continue;
        };
        add(&mut fix_sq, e_fix);
        add(&mut sol_sq, e_sol);
        n += 1;
    }
    let rms = |sq: [f64; 4]| sq.map(|v| (v / n as f64).sqrt());
    (n > 0).then(|| (rms(fix_sq), rms(sol_sq)))
}

/// The errors of [`score_at_fixes`] against `reference` (sorted by time,
/// e.g. a GNSS file's fixed epochs): the fix and the record's antenna
/// against the reference fix of the same epoch (within 1 us), the record
/// moved back to the fix's time with its velocity.
pub fn errors_against_fixes(
    reference: &[GnssFix],
    f: &GnssFix,
    rec: &SolutionRecord,
) -> Option<(Vector3<f64>, Vector3<f64>)> {
    let i = reference.partition_point(|x| x.t < f.t);
    let x = reference.get(i).filter(|x| (x.t - f.t).abs() <= 1e-6)?;
    let at = (x.lat, x.lon, x.h);
    Some((
        enu_difference((f.lat, f.lon, f.h), at),
        enu_difference(rec.antenna, at) - rec.vel * (rec.t - f.t),
    ))
}

/// The `accuracy:` warning where the solution's horizontal RMS at the fixes'
/// epochs (`solution`, from [`score_at_fixes`]) is more than
/// [`ACCURACY_MARGIN`] times the fixes' own (`fixes`).
pub fn accuracy_warning(fixes: &[f64; 4], solution: &[f64; 4]) -> Option<String> {
    (solution[3] > ACCURACY_MARGIN * fixes[3]).then(|| {
        format!(
            "accuracy: right after the updates of the GNSS fixes it was given, the forward solution's horizontal RMS ({:.3} m; E/N {:.3}/{:.3}) is worse than the fixes' own ({:.3} m; E/N {:.3}/{:.3}): check the set-up's noise, lever arm, axes and time offset (and the heading: see heading)",
            solution[3], solution[0], solution[1], fixes[3], fixes[0], fixes[1]
        )
    })
}

/// The antenna position of a solution interpolated linearly at `t`, or `None`
/// outside it.
pub fn antenna_at(sol: &[SolutionRecord], t: f64) -> Option<(f64, f64, f64)> {
    let i = sol.partition_point(|r| r.t < t);
    if i == 0 || i >= sol.len() {
        return sol.get(i).filter(|r| r.t == t).map(|r| r.antenna);
    }
    let (a, b) = (&sol[i - 1], &sol[i]);
    let w = (t - a.t) / (b.t - a.t);
    Some((
        a.antenna.0 + w * (b.antenna.0 - a.antenna.0),
        a.antenna.1 + w * (b.antenna.1 - a.antenna.1),
        a.antenna.2 + w * (b.antenna.2 - a.antenna.2),
    ))
}

/// ENU antenna errors (solution minus reference) at each reference epoch the
/// solution covers, with their times.
pub fn errors_at(sol: &[SolutionRecord], reference: &[GnssFix]) -> Vec<(f64, Vector3<f64>)> {
    reference
        .iter()
        .filter_map(|r| antenna_at(sol, r.t).map(|p| (r.t, enu_difference(p, (r.lat, r.lon, r.h)))))
        .collect()
}

/// Per-axis RMS and maximum absolute error, and horizontal RMS / maximum.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorStats {
    /// RMS per ENU axis (m).
    pub rms: Vector3<f64>,
    /// Maximum absolute error per axis (m).
    pub max: Vector3<f64>,
    /// Horizontal RMS (m).
    pub rms_h: f64,
    /// Horizontal maximum (m).
    pub max_h: f64,
    /// Number of epochs scored.
    pub n: usize,
}

/// Statistics of ENU errors.
pub fn stats(errors: &[(f64, Vector3<f64>)]) -> ErrorStats {
    let n = errors.len().max(1) as f64;
    let mut sq = Vector3::zeros();
    let mut mx = Vector3::zeros();
    let (mut sqh, mut mxh) = (0.0f64, 0.0f64);
    for (_, e) in errors {
        sq += e.component_mul(e);
        mx = mx.zip_map(&e.abs(), f64::max);
        let h2 = e[0] * e[0] + e[1] * e[1];
        sqh += h2;
        mxh = mxh.max(h2.sqrt());
    }
    ErrorStats {
        rms: (sq / n).map(f64::sqrt),
        max: mx,
        rms_h: (sqh / n).sqrt(),
        max_h: mxh,
        n: errors.len(),
    }
}

/// Drift during each outage window: the maximum horizontal and vertical error.
pub fn outage_drift(errors: &[(f64, Vector3<f64>)], windows: &[(f64, f64)]) -> Vec<(f64, f64)> {
    windows
        .iter()
        .filter_map(|(a, b)| {
            let inside: Vec<&Vector3<f64>> = errors
                .iter()
                .filter(|(t, _)| t >= a && t < b)
                .map(|(_, e)| e)
                .collect();
            if inside.is_empty() {
                return None;
            }
            let h = inside
                .iter()
                .map(|e| (e[0] * e[0] + e[1] * e[1]).sqrt())
                .fold(0.0, f64::max);
            let v = inside.iter().map(|e| e[2].abs()).fold(0.0, f64::max);
            Some((h, v))
        })
        .collect()
}
