//! Welch spectra, spectral lines and Allan deviation: against scipy, and on
//! simulated sensor data with known parameters.
#![cfg(feature = "analysis")]

use kestrel_signal::analysis::{allan, density_from_psd, find_lines, fit_allan, welch};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde_json::Value;

#[test]
fn welch_matches_scipy() {
    let g: Value = serde_json::from_str(include_str!("golden/welch_golden.json")).expect("golden");
    let x: Vec<f64> = g["x"]
        .as_array()
        .expect("x")
        .iter()
        .map(|v| v.as_f64().expect("f64"))
        .collect();
    let fs = g["fs"].as_f64().expect("fs");
    for case in g["cases"].as_array().expect("cases") {
        let n = case["nperseg"].as_u64().expect("n") as usize;
        let psd = welch(&x, fs, n).expect("welch");
        let want: Vec<f64> = case["psd"]
            .as_array()
            .expect("psd")
            .iter()
            .map(|v| v.as_f64().expect("f64"))
            .collect();
        assert_eq!(psd.density.len(), want.len());
        let scale = want.iter().fold(0.0f64, |a, v| a.max(*v));
        for (k, (a, b)) in psd.density.iter().zip(&want).enumerate() {
            assert!(
                (a - b).abs() <= 1e-10 * scale,
                "nperseg {n} bin {k}: {a} vs scipy {b}"
            );
        }
    }
}

/// White noise of density `d` (two-sided; samples of sigma `d sqrt(fs)`), a
/// first-order Gauss-Markov bias, and a sinusoid.
fn sensor(seed: u64, n: usize, fs: f64, d: f64, gm: (f64, f64), line: (f64, f64)) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut b = 0.0;
    let phi = (-1.0 / (fs * gm.1)).exp();
    (0..n)
        .map(|k| {
            let w: f64 = StandardNormal.sample(&mut rng);
            let v: f64 = StandardNormal.sample(&mut rng);
            b = phi * b + gm.0 * (1.0 - phi * phi).sqrt() * v;
            d * fs.sqrt() * w + b + line.1 * (std::f64::consts::TAU * line.0 * k as f64 / fs).sin()
        })
        .collect()
}

/// Tolerances: the PSD level is the mean of ~600 bins over 10-40 Hz, each
/// averaged over ~90 segments, so its statistical error is ~0.4 %; 3 % is
/// asserted (leakage of the line is excluded by a +-2 Hz notch). The line:
/// frequency within one bin (0.2 Hz), amplitude within 3 % (the Hann main lobe
/// holds the sinusoid's power; the noise under it is ~0.1 %).
#[test]
fn psd_level_and_vibration_line_are_recovered() {
    let (fs, d) = (100.0, 0.02);
    let x = sensor(1, 24_000, fs, d, (0.05, 100.0), (31.0, 0.4));
    let psd = welch(&x, fs, 512).expect("welch");
    let band: Vec<f64> = psd
        .freqs
        .iter()
        .zip(&psd.density)
        .filter(|(f, _)| (10.0..40.0).contains(*f) && (**f - 31.0).abs() > 2.0)
        .map(|(_, p)| *p)
        .collect();
    let level = band.iter().sum::<f64>() / band.len() as f64;
    let est = density_from_psd(level);
    assert!((est - d).abs() < 0.03 * d, "density {est} vs {d}");
    let lines = find_lines(&psd, 1.0, 10.0, 3);
    let l = lines.first().expect("a line");
    assert!((l.freq_hz - 31.0).abs() < 0.2, "line at {} Hz", l.freq_hz);
    assert!(
        (l.amplitude - 0.4).abs() < 0.03 * 0.4,
        "amplitude {}",
        l.amplitude
    );
    assert!(
        lines.len() == 1 || lines[1].amplitude < 0.1 * l.amplitude,
        "spurious lines {lines:?}"
    );
}

/// Tolerance: the overlapping Allan deviation at tau <= 1 s from a 20-minute
/// record has a relative error of ~1 / sqrt(N / m) < 3 % per point; the
/// coefficient is a median over the -1/2 region: 6 % asserted. The
/// Gauss-Markov bias (sigma 0.005, 300 s) shows as the flat minimum.
#[test]
fn allan_random_walk_and_bias_instability_are_recovered() {
    let (fs, d) = (100.0, 0.02);
    let x = sensor(2, 120_000, fs, d, (0.005, 300.0), (0.0, 0.0));
    let c = allan(&x, 1.0 / fs).expect("allan");
    assert!(c.tau[0] == 0.01 && c.tau.len() > 10);
    let fit = fit_allan(&c).expect("fit");
    assert!(
        (fit.random_walk - d).abs() < 0.06 * d,
        "N {} vs {d}",
        fit.random_walk
    );
    // The flat part sits at the Gauss-Markov level: for a first-order process
    // the Allan deviation peaks at about 0.62 sigma near tau = 1.9 T; over a
    // record of 4 T the minimum lies between white noise and that peak.
    assert!(
        fit.bias_instability > 0.0005 && fit.bias_instability < 0.01,
        "B {}",
        fit.bias_instability
    );
    assert!(fit.tau_min > 1.0, "tau_min {}", fit.tau_min);
}

#[test]
fn analysis_rejects_bad_input() {
    assert!(welch(&[1.0; 100], 100.0, 4).is_err());
    assert!(welch(&[1.0; 10], 100.0, 16).is_err());
    assert!(welch(&[f64::NAN; 100], 100.0, 16).is_err());
    assert!(allan(&[1.0; 8], 0.01).is_err());
    assert!(allan(&[1.0; 100], -1.0).is_err());
}
