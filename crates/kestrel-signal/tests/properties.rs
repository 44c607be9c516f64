//! Property tests of designs and filters (proptest, fixed seeds).

use kestrel_signal::design::{BandType, Window, butter, firwin};
use kestrel_signal::{MovingAverage, SignalFilter, Sos};
use proptest::prelude::*;
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const FS: f64 = 100.0;

proptest! {
    #![proptest_config(ProptestConfig { rng_seed: proptest::test_runner::RngSeed::Fixed(3), ..ProptestConfig::with_cases(256) })]

    /// Butterworth low-pass: gain 1 at DC and 1/sqrt(2) at the cutoff (1e-9),
    /// never above 1, non-increasing with frequency, all poles inside the unit circle.
    #[test]
    fn butterworth_lowpass_magnitude_facts(order in 1usize..=10, frac in 0.001f64..0.49) {
        let fc = frac * FS;
        let design = butter(order, &[fc], BandType::Lowpass, FS).expect("valid");
        let f: Sos<f64> = design.into_filter();
        prop_assert!((f.frequency_response(0.0).norm() - 1.0).abs() < 1e-9);
        let at_cut = f.frequency_response(frac).norm();
        prop_assert!((at_cut - std::f64::consts::FRAC_1_SQRT_2).abs() < 1e-9, "|H(fc)| = {at_cut}");
        let mut prev = f64::INFINITY;
        for i in 0..=400 {
            let m = f.frequency_response(0.5 * i as f64 / 400.0).norm();
            prop_assert!(m <= 1.0 + 1e-12, "|H| = {m} > 1");
            prop_assert!(m <= prev + 1e-12, "|H| increased: {prev} -> {m}");
            prev = m;
        }
        for s in f.sections() {
            prop_assert!(s.is_stable(), "section {s:?} has a pole on or outside the unit circle");
        }
    }

    /// Window FIR low-pass: symmetric taps, group delay (taps - 1) / 2, DC gain 1.
    #[test]
    fn fir_lowpass_linear_phase(taps in 3usize..=128, frac in 0.01f64..0.45, w in 0usize..5) {
        let window = [Window::Rectangular, Window::Hann, Window::Hamming, Window::Blackman, Window::Kaiser { beta: 8.0 }][w];
        let d = firwin(taps, &[frac * FS], BandType::Lowpass, window, FS).expect("valid");
        let n = d.taps().len();
        for i in 0..n {
            prop_assert!((d.taps()[i] - d.taps()[n - 1 - i]).abs() <= 1e-15 * d.taps().iter().fold(0.0f64, |a, t| a.max(t.abs())));
        }
        let dc: f64 = d.taps().iter().sum();
        prop_assert!((dc - 1.0).abs() < 1e-12, "DC gain {dc}");
        let f = d.into_filter::<f64>();
        for fr in [0.0, 0.25 * frac, 0.5 * frac] {
            let gd = f.group_delay(fr);
            prop_assert!((gd - (n as f64 - 1.0) / 2.0).abs() < 1e-9, "group delay {gd} at {fr}");
        }
    }

    /// Moving average response equals the Dirichlet kernel
    /// `e^{-j pi f (L-1)} sin(pi f L) / (L sin(pi f))`.
    #[test]
    fn moving_average_is_dirichlet(len in 1usize..=64, f in 0.0f64..0.5) {
        let ma = MovingAverage::<f64>::new(len).expect("valid");
        let h = ma.frequency_response(f);
        let l = len as f64;
        let x = std::f64::consts::PI * f;
        let amp = if f == 0.0 { 1.0 } else { (x * l).sin() / (l * x.sin()) };
        let phase = -x * (l - 1.0);
        prop_assert!((h.re - amp * phase.cos()).abs() < 1e-12 && (h.im - amp * phase.sin()).abs() < 1e-12,
            "H = {h}, Dirichlet = {}", amp);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { rng_seed: proptest::test_runner::RngSeed::Fixed(4), ..ProptestConfig::with_cases(2) })]

    /// Ten million samples through the O(1) moving average agree with the direct
    /// windowed sum to 1e-9 relative (no round-off drift).
    #[test]
    fn moving_average_does_not_drift(len in 2usize..=32, seed in any::<u64>()) {
        let n = 10_000_000;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let mut ma = MovingAverage::<f64>::new(len).expect("valid");
        let mut window = std::collections::VecDeque::with_capacity(len);
        let mut worst = 0.0f64;
        for i in 0..n {
            // Rare huge spikes on a small signal: each spike leaves ~1e-10 of
            // round-off in a naive running sum, which random-walks past 1e-8
            // over the run; the recomputed sum forgets it at the next wrap.
            let spike = if i % 1000 == 0 { rng.random_range(-1.0e6..1.0e6) } else { 0.0 };
            let x = 10.0 + rng.random_range(-1.0..1.0) + spike;
            let y = ma.process(x);
            if window.len() == len {
                window.pop_front();
            }
            window.push_back(x);
            let direct: f64 = window.iter().sum::<f64>() / len as f64;
            worst = worst.max((y - direct).abs() / direct.abs());
        }
        prop_assert!(worst < 1e-9, "worst relative error {worst:e}");
    }
}

#[test]
fn invalid_designs_name_the_parameter() {
    let cases: Vec<(Result<(), kestrel_signal::SignalError>, &str)> = vec![
        (
            butter(0, &[10.0], BandType::Lowpass, FS).map(|_| ()),
            "order",
        ),
        (
            butter(4, &[50.0], BandType::Lowpass, FS).map(|_| ()),
            "cutoff",
        ),
        (
            butter(4, &[0.0], BandType::Lowpass, FS).map(|_| ()),
            "cutoff",
        ),
        (
            butter(4, &[10.0], BandType::Bandpass, FS).map(|_| ()),
            "cutoff",
        ),
        (
            butter(4, &[20.0, 10.0], BandType::Bandpass, FS).map(|_| ()),
            "cutoff",
        ),
        (
            butter(4, &[10.0], BandType::Lowpass, -1.0).map(|_| ()),
            "fs",
        ),
        (
            firwin(16, &[10.0], BandType::Highpass, Window::Hann, FS).map(|_| ()),
            "taps",
        ),
        (
            firwin(0, &[10.0], BandType::Lowpass, Window::Hann, FS).map(|_| ()),
            "taps",
        ),
        (
            kestrel_signal::design::cheby1(3, -1.0, &[10.0], BandType::Lowpass, FS).map(|_| ()),
            "ripple",
        ),
        (
            kestrel_signal::design::cheby1(4, 1e-18, &[10.0], BandType::Lowpass, FS).map(|_| ()),
            "ripple",
        ),
        (
            kestrel_signal::design::bessel(13, &[10.0], BandType::Lowpass, FS).map(|_| ()),
            "order",
        ),
        (MovingAverage::<f64>::new(0).map(|_| ()), "len"),
        (
            firwin(2, &[10.0], BandType::Lowpass, Window::Hann, FS).map(|_| ()),
            "taps",
        ),
    ];
    for (res, name) in cases {
        let msg = res.expect_err("must be rejected").to_string();
        assert!(
            msg.starts_with(&format!("invalid {name} =")),
            "message '{msg}' does not name {name}"
        );
        assert!(
            msg.contains("expected"),
            "message '{msg}' does not give the allowed range"
        );
    }
}
