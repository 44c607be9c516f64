//! The checked response API and the former panics of the public API.
//!
//! - `response_hz` takes Hz like the designs: a Butterworth design's analytic
//!   `|H|` at its cutoff is `1/sqrt(2)`, and it agrees bit for bit with the
//!   cycles-per-sample evaluation at `fc / fs`.
//! - Frequencies outside `[0, 0.5]` cycles per sample (`[0, fs/2]` Hz) are
//!   errors from the checked calls and NaN from the raw trait methods, for
//!   every filter kind: never an aliased value (passing 30.0 used to return
//!   `|H| = 1` for a low-pass).
//! - What used to panic (a design emptied through its public fields, see the
//!   `compile_fail` doctests on `IirDesign` and `FirDesign`; `zpk_to_sos` and
//!   the analog transforms on systems a user can write) returns errors.

use kestrel_signal::design::{
    BandType, IirFamily, Window, Zpk, bessel, butter, cheby1, firwin, iir_design, moving_average,
    zpk_to_sos,
};
use kestrel_signal::{
    Cascade, Chain, Complex, Ema, Fir, FirFixed, Identity, MovingAverage, MovingAverageFixed,
    PrefilterSpec, SignalError, SignalFilter, Sos, SosFixed,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const FS: f64 = 100.0;

#[test]
fn response_hz_gives_butterworth_half_power_at_the_cutoff() {
    let mut worst = 0.0f64;
    for order in 1..=8 {
        for fc in [0.5, 5.0, 10.0, 30.0, 45.0] {
            let f: Sos<f64> = butter(order, &[fc], BandType::Lowpass, FS)
                .expect("design")
                .into_filter();
            let h = f.response_hz(FS, &[0.0, fc, FS / 2.0]).expect("in range");
            let err = (h[1].norm() - std::f64::consts::FRAC_1_SQRT_2).abs();
            worst = worst.max(err);
            assert!(
                err < 1e-12,
                "order {order} fc {fc}: |H(fc)| = {}",
                h[1].norm()
            );
            assert!((h[0].norm() - 1.0).abs() < 1e-12, "DC gain {}", h[0].norm());
            assert!(h[2].norm() < 1e-12, "a zero at Nyquist: {}", h[2].norm());
            // Hz and cycles per sample are the same evaluation.
            assert_eq!(h[1], f.response_cycles(fc / FS).expect("in range"));
            assert_eq!(h[1], f.frequency_response(fc / FS));
            let gd = f.group_delay_hz(FS, &[fc]).expect("in range")[0];
            let samples = f.group_delay_cycles(fc / FS).expect("in range");
            assert!(
                (gd * FS - samples).abs() <= 1e-14 * samples,
                "{gd} s vs {samples}"
            );
        }
    }
    println!("worst | |H(fc)| - 1/sqrt(2) | = {worst:e}");
}

fn is_bad_frequency(e: &SignalError) -> bool {
    matches!(e, SignalError::InvalidParameter { name, .. } if *name == "frequency" || *name == "fs")
}

fn all_kinds() -> Vec<(&'static str, Box<dyn SignalFilter<f64>>)> {
    let lp = || -> Sos<f64> {
        butter(4, &[10.0], BandType::Lowpass, FS)
            .expect("design")
            .into_filter()
    };
    vec![
        ("identity", Box::new(Identity)),
        (
            "ema",
            Box::new(Ema::<f64>::from_cutoff(8.0, FS).expect("ema")),
        ),
        (
            "fir",
            Box::new(Fir::<f64>::new(&[0.25, 0.5, 0.25]).expect("fir")),
        ),
        (
            "fir_fixed",
            Box::new(FirFixed::<f64, 2>::new([0.5, 0.5]).expect("fir")),
        ),
        ("ma", Box::new(MovingAverage::<f64>::new(5).expect("ma"))),
        ("ma_fixed", Box::new(MovingAverageFixed::<f64, 3>::new())),
        ("sos", Box::new(lp())),
        (
            "sos_fixed",
            Box::new(SosFixed::<f64, 2>::from_slice(lp().sections()).expect("2")),
        ),
        ("empty_chain", Box::new(Chain::<f64>::new())),
        ("chain", Box::new(Chain::new().then(lp()).then(Identity))),
        ("cascade", Box::new(Cascade(Identity, lp()))),
        (
            "spec",
            PrefilterSpec::parse("bessel:3:20")
                .expect("spec")
                .build::<f64>(FS)
                .expect("build"),
        ),
    ]
}

#[test]
fn frequencies_outside_nyquist_are_refused_never_aliased() {
    for (name, f) in all_kinds() {
        for bad in [
            30.0,
            0.5 + 1e-12,
            1.0,
            -1e-12,
            -0.25,
            f64::NAN,
            f64::INFINITY,
        ] {
            let e = f.response_cycles(bad).expect_err("out of range");
            assert!(is_bad_frequency(&e), "{name} at {bad}: {e}");
            let e = f.group_delay_cycles(bad).expect_err("out of range");
            assert!(is_bad_frequency(&e), "{name} at {bad}: {e}");
            // The raw evaluation: NaN, not the aliased value.
            let h = f.frequency_response(bad);
            assert!(h.re.is_nan() && h.im.is_nan(), "{name} at {bad}: {h}");
            assert!(f.group_delay(bad).is_nan(), "{name} at {bad}");
        }
        for good in [0.0, 0.1, 0.5] {
            assert!(f.response_cycles(good).is_ok(), "{name} at {good}");
            assert!(f.group_delay_cycles(good).is_ok(), "{name} at {good}");
        }
        // In Hz: [0, fs/2] at fs > 0.
        assert!(f.response_hz(FS, &[0.0, 10.0, 50.0]).is_ok(), "{name}");
        for (fs, freqs) in [
            (FS, vec![10.0, 60.0]),
            (FS, vec![-1.0]),
            (FS, vec![f64::NAN]),
            (0.0, vec![0.0]),
            (-100.0, vec![0.0]),
            (f64::INFINITY, vec![1.0]),
            (f64::NAN, vec![1.0]),
        ] {
            let e = f.response_hz(fs, &freqs).expect_err("refused");
            assert!(is_bad_frequency(&e), "{name} fs {fs} {freqs:?}: {e}");
            let e = f.group_delay_hz(fs, &freqs).expect_err("refused");
            assert!(is_bad_frequency(&e), "{name} fs {fs} {freqs:?}: {e}");
        }
    }
    // The complaint itself: a 10 Hz low-pass at 30 "cycles per sample" was
    // |H| = 1 (30 aliases to 0); now an error that says where Hz go.
    let lp: Sos<f64> = butter(2, &[10.0], BandType::Lowpass, FS)
        .expect("design")
        .into_filter();
    let msg = lp.response_cycles(30.0).expect_err("refused").to_string();
    assert!(msg.contains("response_hz"), "{msg}");
    let at_30hz = lp.response_hz(FS, &[30.0]).expect("in range")[0].norm();
    assert!(at_30hz < 0.11, "|H(30 Hz)| = {at_30hz}");
}

/// `f32` filters take the same checks (the bound is computed in `f64`).
#[test]
fn f32_filters_are_checked_too() {
    let lp: Sos<f32> = butter(4, &[10.0], BandType::Lowpass, FS)
        .expect("design")
        .into_filter();
    assert!(lp.response_cycles(0.5f32).is_ok());
    assert!(lp.response_cycles(0.500_001f32).is_err());
    let h = lp.response_hz(FS, &[10.0]).expect("in range")[0];
    assert!((h.norm() - std::f32::consts::FRAC_1_SQRT_2).abs() < 1e-6);
}

fn c(re: f64, im: f64) -> Complex<f64> {
    Complex::new(re, im)
}

/// Systems a user can write that used to panic (index out of bounds in the
/// section pairing, `usize` underflow in the transforms) are errors.
#[test]
fn former_panics_of_zpk_are_errors() {
    // Three complex poles without their conjugates: `zpk_to_sos` lost them
    // in the pairing and then removed from an empty list.
    let unpaired = Zpk {
        z: vec![],
        p: vec![c(0.5, 0.5), c(0.2, 0.3), c(-0.4, 0.1)],
        k: 1.0,
    };
    assert!(zpk_to_sos(&unpaired).is_err());
    let half_pair = Zpk {
        z: vec![c(0.0, 1.0), c(0.1, -1.0)],
        p: vec![c(0.5, 0.5), c(0.5, -0.5)],
        k: 1.0,
    };
    assert!(zpk_to_sos(&half_pair).is_err());
    for bad in [f64::NAN, f64::INFINITY] {
        let z = Zpk {
            z: vec![],
            p: vec![c(bad, 0.0)],
            k: 1.0,
        };
        assert!(zpk_to_sos(&z).is_err());
        let z = Zpk {
            z: vec![],
            p: vec![c(0.5, 0.0)],
            k: bad,
        };
        assert!(zpk_to_sos(&z).is_err());
    }
    // More zeros than poles: `p.len() - z.len()` underflowed.
    let improper = Zpk {
        z: vec![c(-1.0, 0.0), c(-1.0, 0.0)],
        p: vec![c(-0.5, 0.0)],
        k: 1.0,
    };
    assert!(improper.lp2lp(1.0).is_err());
    assert!(improper.lp2hp(1.0).is_err());
    assert!(improper.lp2bp(1.0, 0.5).is_err());
    assert!(improper.lp2bs(1.0, 0.5).is_err());
    assert!(improper.bilinear(2.0).is_err());
    // A proper system with more zeros than poles in the digital domain is
    // padded with poles at the origin (scipy does the same): fine.
    let sos = zpk_to_sos(&improper).expect("sections");
    assert_eq!(sos.len(), 1);
}

/// Random real systems (conjugate pairs, real roots, any counts up to 9
/// each) always give finite sections whose product has the same response as
/// the zeros, poles and gain; random unpaired ones are errors; none panics.
#[test]
fn zpk_to_sos_never_panics_and_keeps_the_response() {
    let mut rng = ChaCha8Rng::seed_from_u64(18);
    let mut checked = 0;
    for _ in 0..2000 {
        let roots = |rng: &mut ChaCha8Rng| -> Vec<Complex<f64>> {
            let mut v = Vec::new();
            for _ in 0..rng.random_range(0..=4usize) {
                let r = c(rng.random_range(-0.95..0.95), rng.random_range(0.01..0.9));
                v.push(r);
                v.push(r.conj());
            }
            for _ in 0..rng.random_range(0..=3usize) {
                v.push(c(rng.random_range(-0.99..0.99), 0.0));
            }
            v
        };
        let zpk = Zpk {
            z: roots(&mut rng),
            p: roots(&mut rng),
            k: rng.random_range(0.1..2.0),
        };
        let sos = zpk_to_sos(&zpk).expect("a real system");
        assert!(!sos.is_empty());
        let filter = Sos::<f64>::from_sos(&sos).expect("finite sections");
        for f in [0.03, 0.17, 0.41] {
            let z = Complex::from_polar(1.0, 2.0 * std::f64::consts::PI * f);
            let num = zpk.z.iter().fold(c(zpk.k, 0.0), |a, r| a * (z - r));
            let den = zpk.p.iter().fold(c(1.0, 0.0), |a, r| a * (z - r));
            // Both in powers of z^-1: multiply by z^(#p - #z).
            let shift = z.powi(zpk.p.len() as i32 - zpk.z.len() as i32);
            let want = num / den * shift;
            let got = filter.frequency_response(f);
            assert!(
                (got - want).norm() <= 1e-9 * want.norm().max(1.0),
                "{zpk:?} at {f}: {got} vs {want}"
            );
        }
        checked += 1;
        let mut broken = zpk.clone();
        broken.p.push(c(0.3, 0.4)); // no conjugate
        assert!(zpk_to_sos(&broken).is_err());
    }
    assert_eq!(checked, 2000);
}

/// Designs at and beyond every parameter edge: an error or a filter whose
/// response is finite; `into_filter` has no failure left to reach.
#[test]
fn designs_at_the_edges_error_or_build() {
    let nyq = FS / 2.0;
    let cutoffs = [
        0.0,
        1e-300,
        1e-9,
        nyq * (1.0 - 1e-15),
        nyq,
        -1.0,
        f64::NAN,
        f64::INFINITY,
    ];
    let mut built = 0;
    let mut refused = 0;
    let mut check = |r: Result<Box<dyn SignalFilter<f64>>, SignalError>, what: &str| match r {
        Ok(f) => {
            let h = f.response_hz(FS, &[0.0, 1.0, nyq]).expect("in range");
            assert!(
                h.iter().all(|v| v.re.is_finite() && v.im.is_finite()),
                "{what}: {h:?}"
            );
            built += 1;
        }
        Err(_) => refused += 1,
    };
    for order in [0, 1, 2, 12, 13, 24, 25, usize::MAX] {
        for &fc in &cutoffs {
            check(
                butter(order, &[fc], BandType::Lowpass, FS).map(|d| Box::new(d.into_filter()) as _),
                &format!("butter {order} {fc}"),
            );
            check(
                bessel(order, &[fc], BandType::Highpass, FS)
                    .map(|d| Box::new(d.into_filter()) as _),
                &format!("bessel hp {order} {fc}"),
            );
            for rp in [0.0, 1e-13, 1e-12, 0.5, 400.0, f64::NAN] {
                check(
                    cheby1(order, rp, &[fc], BandType::Lowpass, FS)
                        .map(|d| Box::new(d.into_filter()) as _),
                    &format!("cheby1 {order} {rp} {fc}"),
                );
            }
            check(
                iir_design(
                    IirFamily::Butterworth,
                    order,
                    &[fc, 20.0],
                    BandType::Bandstop,
                    FS,
                )
                .map(|d| Box::new(d.into_filter()) as _),
                &format!("butter bs {order} {fc}"),
            );
            for taps in [0, 1, 2, 3] {
                check(
                    firwin(taps, &[fc], BandType::Lowpass, Window::Hann, FS)
                        .map(|d| Box::new(d.into_filter()) as _),
                    &format!("firwin {taps} {fc}"),
                );
            }
        }
        check(
            moving_average(order, FS).map(|d| Box::new(d.into_filter()) as _),
            &format!("ma {order}"),
        );
    }
    for fs in [0.0, -1.0, f64::NAN, f64::INFINITY, 1e-300] {
        check(
            butter(2, &[1.0], BandType::Lowpass, fs).map(|d| Box::new(d.into_filter()) as _),
            &format!("butter fs {fs}"),
        );
        check(
            moving_average(3, fs).map(|d| Box::new(d.into_filter()) as _),
            &format!("ma fs {fs}"),
        );
    }
    assert!(
        built > 20 && refused > 100,
        "built {built}, refused {refused}"
    );
}
