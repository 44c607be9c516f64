//! IIR designs: Butterworth, Chebyshev type I, Bessel (scipy `iirfilter`).

use alloc::format;
use alloc::string::String;
use alloc::vec::Vec;

use num_complex::Complex64 as C64;
use num_traits::Float;

use super::zpk::{Zpk, zpk_to_sos};
use crate::Real;
use crate::error::{SignalError, invalid};
use crate::iir::Sos;

/// The highest order accepted by the IIR designs.
pub const MAX_ORDER: usize = 24;

/// The pass-band shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum BandType {
    /// Pass below the cutoff.
    Lowpass,
    /// Pass above the cutoff.
    Highpass,
    /// Pass between two cutoffs.
    Bandpass,
    /// Stop between two cutoffs.
    Bandstop,
}

impl BandType {
    /// The name scipy uses (`lowpass`, ...).
    pub fn name(&self) -> &'static str {
        match self {
            BandType::Lowpass => "lowpass",
            BandType::Highpass => "highpass",
            BandType::Bandpass => "bandpass",
            BandType::Bandstop => "bandstop",
        }
    }

    /// Parse `lowpass|highpass|bandpass|bandstop` (also `lp|hp|bp|bs`).
    pub fn parse(s: &str) -> Result<Self, SignalError> {
        match s {
            "lowpass" | "lp" | "low" => Ok(BandType::Lowpass),
            "highpass" | "hp" | "high" => Ok(BandType::Highpass),
            "bandpass" | "bp" => Ok(BandType::Bandpass),
            "bandstop" | "bs" => Ok(BandType::Bandstop),
            _ => Err(invalid(
                "band",
                s,
                "lowpass, highpass, bandpass or bandstop",
            )),
        }
    }

    fn n_edges(&self) -> usize {
        match self {
            BandType::Lowpass | BandType::Highpass => 1,
            BandType::Bandpass | BandType::Bandstop => 2,
        }
    }
}

/// The IIR family and its family-specific parameter.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum IirFamily {
    /// Maximally flat magnitude (scipy `buttap`).
    Butterworth,
    /// Equiripple pass band with the given ripple in dB (scipy `cheb1ap`).
    Chebyshev1 {
        /// Peak-to-peak pass-band ripple, dB (> 0).
        ripple_db: f64,
    },
    /// Maximally flat group delay, phase-normalised (scipy `besselap(norm='phase')`):
    /// the low-delay choice for navigation prefilters.
    Bessel,
}

impl IirFamily {
    /// Short name (`butter`, `cheby1`, `bessel`).
    pub fn name(&self) -> &'static str {
        match self {
            IirFamily::Butterworth => "butter",
            IirFamily::Chebyshev1 { .. } => "cheby1",
            IirFamily::Bessel => "bessel",
        }
    }
}

/// An IIR design: second-order sections in scipy's layout plus its provenance.
///
/// Only the design functions ([`iir_design`], [`butter`], [`cheby1`],
/// [`bessel`]) make one, and the fields are read through getters, so a design
/// always holds at least one finite, strictly stable section with `a0 = 1`
/// and [`into_filter`](Self::into_filter) cannot fail. Emptying the sections,
/// which used to make `into_filter` panic, no longer compiles:
///
/// ```compile_fail,E0616
/// use kestrel_signal::design::{BandType, butter};
/// let mut d = butter(4, &[10.0], BandType::Lowpass, 100.0).expect("valid");
/// d.sos.clear(); // error[E0616]: field `sos` is private
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct IirDesign {
    family: IirFamily,
    order: usize,
    band: BandType,
    cutoff_hz: Vec<f64>,
    fs: f64,
    sos: Vec<[f64; 6]>,
}

impl IirDesign {
    /// A streaming filter of this design.
    pub fn into_filter<T: Real>(&self) -> Sos<T> {
        Sos::from_validated_rows(&self.sos)
    }

    /// The family.
    pub fn family(&self) -> IirFamily {
        self.family
    }

    /// The filter order.
    pub fn order(&self) -> usize {
        self.order
    }

    /// The band type.
    pub fn band(&self) -> BandType {
        self.band
    }

    /// The cutoff(s) in Hz (one, or two for band-pass and band-stop).
    pub fn cutoff_hz(&self) -> &[f64] {
        &self.cutoff_hz
    }

    /// The sample rate in Hz.
    pub fn fs(&self) -> f64 {
        self.fs
    }

    /// The sections `[b0, b1, b2, a0 = 1, a1, a2]` (scipy's `sos` layout; at
    /// least one, all finite).
    pub fn sos(&self) -> &[[f64; 6]] {
        &self.sos
    }

    /// A one-line description, e.g. `butter order 4 lowpass 10 Hz at fs 100 Hz`.
    pub fn describe(&self) -> String {
        let cut: Vec<String> = self.cutoff_hz.iter().map(|c| format!("{c}")).collect();
        format!(
            "{} order {} {} {} Hz at fs {} Hz",
            self.family.name(),
            self.order,
            self.band.name(),
            cut.join("-"),
            self.fs
        )
    }
}

/// Butterworth analog prototype: poles `-exp(j pi m / (2N))`, `m = -N+1, -N+3, ..., N-1`.
fn buttap(n: usize) -> Zpk {
    let p = (0..n)
        .map(|i| {
            let m = -(n as f64) + 1.0 + 2.0 * i as f64;
            -C64::from_polar(1.0, core::f64::consts::PI * m / (2.0 * n as f64))
        })
        .collect();
    Zpk {
        z: Vec::new(),
        p,
        k: 1.0,
    }
}

/// Chebyshev type I analog prototype with ripple `rp` dB (scipy `cheb1ap`).
fn cheb1ap(n: usize, rp: f64) -> Zpk {
    let eps = Float::sqrt(Float::powf(10.0, 0.1 * rp) - 1.0);
    let mu = Float::asinh(1.0 / eps) / n as f64;
    let p: Vec<C64> = (0..n)
        .map(|i| {
            let m = -(n as f64) + 1.0 + 2.0 * i as f64;
            let theta = core::f64::consts::PI * m / (2.0 * n as f64);
            -(C64::new(mu, theta)).sinh()
        })
        .collect();
    let mut k = p.iter().fold(C64::new(1.0, 0.0), |a, x| a * (-*x)).re;
    if n.is_multiple_of(2) {
        k /= Float::sqrt(1.0 + eps * eps);
    }
    Zpk {
        z: Vec::new(),
        p,
        k,
    }
}

/// Roots of the reverse Bessel polynomial `theta_N`, i.e. the delay-normalised
/// Bessel poles, by Durand-Kerner iteration polished with Newton's method,
/// made exactly conjugate-symmetric.
fn reverse_bessel_roots(n: usize) -> Vec<C64> {
    // theta_N(s) = sum_k a_k s^k, a_k = (2N - k)! / (2^(N-k) k! (N-k)!), a_N = 1.
    let mut a = alloc::vec![0.0f64; n + 1];
    for (k, ak) in a.iter_mut().enumerate() {
        let mut v = 1.0f64;
        // (2N-k)! / ((N-k)! k!) / 2^(N-k), accumulated to avoid overflow.
        for i in 1..=(2 * n - k) {
            v *= i as f64;
            if i <= n - k {
                v /= i as f64;
            }
            if i <= k {
                v /= i as f64;
            }
        }
        *ak = v / Float::powi(2.0, (n - k) as i32);
    }
    let eval = |s: C64| -> (C64, C64) {
        let mut f = C64::new(a[n], 0.0);
        let mut df = C64::new(0.0, 0.0);
        for k in (0..n).rev() {
            df = df * s + f;
            f = f * s + a[k];
        }
        (f, df)
    };
    // Initial guesses on a circle of the roots' typical radius.
    let radius = Float::powf(a[0], 1.0 / n as f64);
    let mut roots: Vec<C64> = (0..n)
        .map(|i| C64::from_polar(radius, 0.4 + core::f64::consts::TAU * i as f64 / n as f64))
        .collect();
    for _ in 0..500 {
        let mut delta = 0.0f64;
        for i in 0..n {
            let (f, _) = eval(roots[i]);
            let mut den = C64::new(1.0, 0.0);
            for j in 0..n {
                if j != i {
                    den *= roots[i] - roots[j];
                }
            }
            let step = f / den;
            roots[i] -= step;
            delta = delta.max(step.norm() / roots[i].norm());
        }
        if delta < 1e-15 {
            break;
        }
    }
    for r in &mut roots {
        for _ in 0..3 {
            let (f, df) = eval(*r);
            if df.norm() > 0.0 {
                *r -= f / df;
            }
        }
    }
    // Exact conjugate symmetry: keep upper-half roots and mirror them.
    let tol = 1e-9;
    let mut upper: Vec<C64> = roots
        .iter()
        .copied()
        .filter(|r| r.im > tol * r.norm())
        .collect();
    let reals: Vec<C64> = roots
        .iter()
        .filter(|r| Float::abs(r.im) <= tol * r.norm())
        .map(|r| C64::new(r.re, 0.0))
        .collect();
    upper.sort_by(|x, y| x.re.total_cmp(&y.re));
    let mut out: Vec<C64> = Vec::with_capacity(n);
    for u in &upper {
        out.push(*u);
        out.push(u.conj());
    }
    out.extend(reals);
    out
}

/// Bessel analog prototype, phase-normalised (scipy `besselap(norm='phase')`):
/// delay-normalised poles scaled by `a_0^(-1/N)` so the asymptotes match
/// Butterworth; `k = 1`.
fn besselap(n: usize) -> Zpk {
    let p = reverse_bessel_roots(n);
    // a_0 = (2N)! / (2^N N!)
    let mut a0 = 1.0f64;
    for i in (n + 1)..=(2 * n) {
        a0 *= i as f64;
    }
    a0 /= Float::powi(2.0, n as i32);
    let scale = Float::powf(10.0, -Float::log10(a0) / n as f64);
    Zpk {
        z: Vec::new(),
        p: p.into_iter().map(|x| x * scale).collect(),
        k: 1.0,
    }
}

fn check_design(
    order: usize,
    cutoff_hz: &[f64],
    band: BandType,
    fs: f64,
) -> Result<(), SignalError> {
    if !(fs > 0.0 && fs.is_finite()) {
        return Err(invalid("fs", fs, "a finite sample rate > 0 Hz"));
    }
    if order == 0 || order > MAX_ORDER {
        return Err(invalid(
            "order",
            order,
            format!("an integer in 1..={MAX_ORDER}"),
        ));
    }
    if cutoff_hz.len() != band.n_edges() {
        return Err(invalid(
            "cutoff",
            format!("{} value(s)", cutoff_hz.len()),
            format!(
                "{} cutoff frequenc{} for {}",
                band.n_edges(),
                if band.n_edges() == 1 { "y" } else { "ies" },
                band.name()
            ),
        ));
    }
    let nyq = fs / 2.0;
    for &c in cutoff_hz {
        if !(c > 0.0 && c < nyq) {
            return Err(invalid(
                "cutoff",
                format!("{c} Hz"),
                format!("strictly inside (0, {nyq}) Hz, i.e. (0, fs/2)"),
            ));
        }
    }
    if cutoff_hz.len() == 2 && cutoff_hz[0] >= cutoff_hz[1] {
        return Err(invalid(
            "cutoff",
            format!("{:?} Hz", cutoff_hz),
            "low edge < high edge",
        ));
    }
    Ok(())
}

/// A digital IIR design (scipy `iirfilter(..., output='sos', fs=fs)`).
pub fn iir_design(
    family: IirFamily,
    order: usize,
    cutoff_hz: &[f64],
    band: BandType,
    fs: f64,
) -> Result<IirDesign, SignalError> {
    check_design(order, cutoff_hz, band, fs)?;
    let proto = match family {
        IirFamily::Butterworth => buttap(order),
        IirFamily::Chebyshev1 { ripple_db } => {
            if !(ripple_db > 0.0 && ripple_db.is_finite()) {
                return Err(invalid(
                    "ripple",
                    format!("{ripple_db} dB"),
                    "a finite pass-band ripple > 0 dB",
                ));
            }
            // eps^2 = 10^(rp/10) - 1 must be well represented: below about
            // 1e-15 dB it rounds to 0 and the poles become infinite.
            if ripple_db < 1e-12 {
                return Err(invalid(
                    "ripple",
                    format!("{ripple_db} dB"),
                    "a pass-band ripple of at least 1e-12 dB (smaller rounds to a flat band)",
                ));
            }
            cheb1ap(order, ripple_db)
        }
        IirFamily::Bessel => {
            if order > 12 {
                return Err(invalid("order", order, "an integer in 1..=12 for bessel"));
            }
            besselap(order)
        }
    };
    // Pre-warp on the normalised scale scipy uses (fs = 2 after normalising by Nyquist).
    let warped: Vec<f64> = cutoff_hz
        .iter()
        .map(|c| 4.0 * Float::tan(core::f64::consts::PI * (2.0 * c / fs) / 2.0))
        .collect();
    let analog = match band {
        BandType::Lowpass => proto.lp2lp(warped[0])?,
        BandType::Highpass => proto.lp2hp(warped[0])?,
        BandType::Bandpass | BandType::Bandstop => {
            let bw = warped[1] - warped[0];
            let wo = Float::sqrt(warped[0] * warped[1]);
            if band == BandType::Bandpass {
                proto.lp2bp(wo, bw)?
            } else {
                proto.lp2bs(wo, bw)?
            }
        }
    };
    let digital = analog.bilinear(2.0)?;
    let finite = |c: &C64| c.re.is_finite() && c.im.is_finite();
    if !(digital.k.is_finite() && digital.p.iter().all(finite) && digital.z.iter().all(finite)) {
        return Err(invalid(
            "design",
            format!("{family:?} order {order}"),
            "parameters whose poles and zeros are finite",
        ));
    }
    let sos = zpk_to_sos(&digital)?;
    // A cutoff too close to 0 (or fs/2) for f64 puts a section's poles on
    // the unit circle once rounded: a marginally stable filter whose gain at
    // DC is 0/0. Each section must lie strictly inside the stability
    // triangle `|a2| < 1`, `|a1| < 1 + a2`.
    if sos
        .iter()
        .any(|r| !(r[5].abs() < 1.0 && r[4].abs() < 1.0 + r[5]))
    {
        return Err(invalid(
            "cutoff",
            format!("{cutoff_hz:?} Hz"),
            format!(
                "a cutoff far enough from 0 and fs/2 = {} Hz that the sections' poles \
                 stay strictly inside the unit circle in f64",
                fs / 2.0
            ),
        ));
    }
    // The invariant `into_filter` relies on, checked rather than assumed.
    if sos.is_empty()
        || sos
            .iter()
            .any(|r| r[3] != 1.0 || r.iter().any(|v| !v.is_finite()))
    {
        return Err(invalid(
            "design",
            format!("{family:?} order {order}"),
            "parameters whose sections are finite",
        ));
    }
    Ok(IirDesign {
        family,
        order,
        band,
        cutoff_hz: cutoff_hz.to_vec(),
        fs,
        sos,
    })
}

/// Butterworth design (scipy `butter(order, cutoff, btype, output='sos', fs=fs)`).
pub fn butter(
    order: usize,
    cutoff_hz: &[f64],
    band: BandType,
    fs: f64,
) -> Result<IirDesign, SignalError> {
    iir_design(IirFamily::Butterworth, order, cutoff_hz, band, fs)
}

/// Chebyshev type I design (scipy `cheby1(order, ripple_db, cutoff, ...)`).
pub fn cheby1(
    order: usize,
    ripple_db: f64,
    cutoff_hz: &[f64],
    band: BandType,
    fs: f64,
) -> Result<IirDesign, SignalError> {
    iir_design(
        IirFamily::Chebyshev1 { ripple_db },
        order,
        cutoff_hz,
        band,
        fs,
    )
}

/// Bessel design, phase-normalised (scipy `bessel(order, cutoff, ..., norm='phase')`).
pub fn bessel(
    order: usize,
    cutoff_hz: &[f64],
    band: BandType,
    fs: f64,
) -> Result<IirDesign, SignalError> {
    iir_design(IirFamily::Bessel, order, cutoff_hz, band, fs)
}
