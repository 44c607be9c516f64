//! Golden tests against scipy 1.17.1: designs, responses and zero-phase
//! filtering agree to 1e-10. The data comes from `golden/generate.py` (its
//! header says exactly how it was made).

use kestrel_signal::design::{BandType, IirFamily, Window, firwin, iir_design, kaiser_beta};
use kestrel_signal::{
    PrefilterSpec, SignalFilter, Sos, default_padlen, filtfilt, filtfilt_default,
    filtfilt_padlen_sos,
};
use serde_json::Value;

const TOL: f64 = 1e-10;

fn golden() -> Value {
    let text = include_str!("golden/scipy_golden.json");
    serde_json::from_str(text).expect("golden JSON parses")
}

fn f64s(v: &Value) -> Vec<f64> {
    v.as_array()
        .expect("array")
        .iter()
        .map(|x| x.as_f64().expect("number"))
        .collect()
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= TOL * b.abs().max(1.0)
}

#[test]
fn iir_sections_match_scipy() {
    let g = golden();
    let fs = g["fs"].as_f64().expect("fs");
    let mut checked = 0;
    for case in g["iir"].as_array().expect("iir") {
        let order = case["order"].as_u64().expect("order") as usize;
        let band = BandType::parse(case["band"].as_str().expect("band")).expect("band");
        let cutoff = f64s(&case["cutoff"]);
        let family = match case["family"].as_str().expect("family") {
            "butter" => IirFamily::Butterworth,
            "cheby1" => IirFamily::Chebyshev1 {
                ripple_db: case["ripple"].as_f64().expect("ripple"),
            },
            "bessel" => IirFamily::Bessel,
            other => panic!("unknown family {other}"),
        };
        let design = iir_design(family, order, &cutoff, band, fs).expect("valid design");
        let want: Vec<Vec<f64>> = case["sos"]
            .as_array()
            .expect("sos")
            .iter()
            .map(f64s)
            .collect();
        assert_eq!(
            design.sos().len(),
            want.len(),
            "{}: section count",
            design.describe()
        );
        for (s, (got, exp)) in design.sos().iter().zip(&want).enumerate() {
            for c in 0..6 {
                assert!(
                    close(got[c], exp[c]),
                    "{}: section {s} coefficient {c}: got {}, scipy {}",
                    design.describe(),
                    got[c],
                    exp[c]
                );
            }
        }
        checked += 1;
    }
    assert_eq!(checked, 196);
}

#[test]
fn firwin_matches_scipy() {
    let g = golden();
    let fs = g["fs"].as_f64().expect("fs");
    for case in g["fir"].as_array().expect("fir") {
        let window = Window::parse(case["window"].as_str().expect("window")).expect("window");
        let numtaps = case["numtaps"].as_u64().expect("numtaps") as usize;
        let band = BandType::parse(case["band"].as_str().expect("band")).expect("band");
        let cutoff = f64s(&case["cutoff"]);
        let d = firwin(numtaps, &cutoff, band, window, fs).expect("valid FIR");
        let want = f64s(&case["taps"]);
        assert_eq!(d.taps().len(), want.len());
        for (i, (a, b)) in d.taps().iter().zip(&want).enumerate() {
            assert!(
                close(*a, *b),
                "{window:?} {numtaps} {band:?} tap {i}: {a} vs scipy {b}"
            );
        }
    }
    for pair in g["kaiser_beta"].as_array().expect("kaiser_beta") {
        let p = f64s(pair);
        assert!(close(kaiser_beta(p[0]), p[1]), "kaiser_beta({})", p[0]);
    }
}

#[test]
fn frequency_response_and_group_delay_match_scipy() {
    let g = golden();
    let fs = g["fs"].as_f64().expect("fs");
    for case in g["responses"].as_array().expect("responses") {
        let spec = PrefilterSpec::parse(case["spec"].as_str().expect("spec")).expect("spec");
        let filter = spec.build::<f64>(fs).expect("design");
        let (freqs, re, im, gd) = (
            f64s(&case["freqs"]),
            f64s(&case["re"]),
            f64s(&case["im"]),
            f64s(&case["group_delay"]),
        );
        for i in 0..freqs.len() {
            let h = filter.frequency_response(freqs[i] / fs);
            assert!(
                close(h.re, re[i]) && close(h.im, im[i]),
                "{spec} at {} Hz: {h} vs ({}, {})",
                freqs[i],
                re[i],
                im[i]
            );
            // Group delay is ill-conditioned where |H| is small (both scipy and
            // this crate lose digits like 1 / |H|; scipy warns there): 1e-10 in
            // the pass and transition bands (|H| > 1e-2), 1e-7 down to |H| = 1e-6,
            // not compared below that (scipy evaluates the expanded polynomial
            // there, which has no correct digits left).
            let mag = (re[i] * re[i] + im[i] * im[i]).sqrt();
            if mag < 1e-6 {
                continue;
            }
            let tol = if mag > 1e-2 { 1e-10 } else { 1e-7 };
            let d = filter.group_delay(freqs[i] / fs);
            assert!(
                (d - gd[i]).abs() <= tol * gd[i].abs().max(1.0),
                "{spec} group delay at {} Hz: {d} vs {} (|H| = {mag:e})",
                freqs[i],
                gd[i]
            );
        }
    }
}

#[test]
fn zero_phase_and_settled_filtering_match_scipy() {
    let g = golden();
    let fs = g["fs"].as_f64().expect("fs");
    let case = &g["sosfiltfilt"];
    let x = f64s(&case["x"]);
    let want = f64s(&case["y"]);
    let design = kestrel_signal::design::butter(4, &[10.0], BandType::Lowpass, fs).expect("design");
    let mut f: Sos<f64> = design.into_filter();
    let y = filtfilt(&mut f, &x, filtfilt_padlen_sos(design.sos())).expect("long enough");
    for (i, (a, b)) in y.iter().zip(&want).enumerate() {
        assert!(close(*a, *b), "sosfiltfilt sample {i}: {a} vs scipy {b}");
    }
    let want = f64s(&g["sosfilt_settled"]["y"]);
    f.settle(x[0]);
    for (i, (xi, b)) in x.iter().zip(&want).enumerate() {
        let a = f.process(*xi);
        assert!(close(a, *b), "sosfilt with zi sample {i}: {a} vs scipy {b}");
    }
}

/// `filtfilt_default` on filters built from specs at run time (no pad length
/// given) equals scipy's `sosfiltfilt(sos, x)` / `filtfilt(b, a, x)` with
/// their default pads, and the pad is scipy's: `golden/generate_filtfilt.py`
/// made the data (its header says how). The cases cover a section that is
/// first order in both numerator and denominator (odd orders: scipy's
/// `min(#(b2 == 0), #(a2 == 0))` term), FIR, moving average and EMA.
#[test]
fn filtfilt_default_matches_scipy() {
    let g: Value = serde_json::from_str(include_str!("golden/filtfilt_golden.json"))
        .expect("golden JSON parses");
    let fs = g["fs"].as_f64().expect("fs");
    let x = f64s(&g["x"]);
    let mut worst = 0.0f64;
    let cases = g["cases"].as_array().expect("cases");
    for case in cases {
        let spec = PrefilterSpec::parse(case["spec"].as_str().expect("spec")).expect("spec");
        let mut f = spec.build::<f64>(fs).expect("design");
        let padlen = case["padlen"].as_u64().expect("padlen") as usize;
        assert_eq!(
            default_padlen(f.as_ref()),
            Some(padlen),
            "{spec}: pad length"
        );
        let want = f64s(&case["y"]);
        let y = filtfilt_default(&mut f, &x).expect("long enough");
        assert_eq!(y.len(), want.len());
        for (i, (a, b)) in y.iter().zip(&want).enumerate() {
            let err = (a - b).abs() / b.abs().max(1.0);
            worst = worst.max(err);
            assert!(
                err <= 1e-12,
                "{spec} sample {i}: {a} vs scipy {b} ({err:e})"
            );
        }
        // For the recursive filters a different pad gives a different result
        // near the ends (the pad really is scipy's, not just any pad); an FIR
        // forgets a pad longer than its taps, so there it cannot show.
        if matches!(
            spec,
            PrefilterSpec::Fir { .. } | PrefilterSpec::MovingAverage { .. }
        ) {
            continue;
        }
        let other = filtfilt(&mut f, &x, padlen + 3).expect("long enough");
        let moved = other
            .iter()
            .zip(&want)
            .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(
            moved > 1e-9,
            "{spec}: pad {padlen} + 3 agrees with scipy ({moved:e})"
        );
    }
    assert_eq!(cases.len(), 7);
    println!("filtfilt_default vs scipy: worst relative difference {worst:e}");
}
