//! Spectrogram, peaks and band tracking on simulated records with known
//! content: a chirped line is one band with the chirp's range, a fixed line
//! is a line, white noise gives (almost) nothing, with the false-alarm rate
//! measured here.
#![cfg(feature = "analysis")]

use kestrel_signal::analysis::welch;
use kestrel_signal::vibration::{
    BandConfig, BandKind, SpectrogramConfig, find_peaks, spectrogram, track_bands,
};
use proptest::prelude::*;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

const FS: f64 = 100.0;

fn noise(n: usize, sigma: f64, seed: u64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| {
            let z: f64 = StandardNormal.sample(&mut rng);
            sigma * z
        })
        .collect()
}

/// `amp sin(phase(t))` with a frequency going linearly from `f0` to `f1`
/// over the record, plus white noise of `sigma`.
fn chirp(secs: f64, f0: f64, f1: f64, amp: f64, sigma: f64, seed: u64) -> Vec<f64> {
    let n = (secs * FS) as usize;
    let k = (f1 - f0) / secs;
    noise(n, sigma, seed)
        .into_iter()
        .enumerate()
        .map(|(i, e)| {
            let t = i as f64 / FS;
            let ph = core::f64::consts::TAU * (f0 * t + 0.5 * k * t * t);
            amp * ph.sin() + e
        })
        .collect()
}

fn all_rows(n: usize) -> Vec<usize> {
    (0..n).collect()
}

#[test]
fn each_row_is_welch_over_its_window() {
    let x = noise(6000, 1.0, 1);
    let cfg = SpectrogramConfig::default();
    let s = spectrogram(&x, FS, &cfg).expect("spectrogram");
    // 60 s, 20 s windows every 5 s: 9 windows.
    assert_eq!(s.windows(), 9);
    assert_eq!(s.nperseg, 512);
    for k in [0, 4, 8] {
        let a = k * 500;
        let w = welch(&x[a..a + 2000], FS, 512).expect("welch");
        assert_eq!(s.row(k), w.density.as_slice(), "window {k}");
        assert!((s.times[k] - (a as f64 + 1000.0) / FS).abs() < 1e-12);
    }
    assert!(s.row(9).is_empty());
}

#[test]
fn spectrogram_rejects_bad_settings() {
    let x = noise(3000, 1.0, 2);
    let bad = |c: SpectrogramConfig| spectrogram(&x, FS, &c).is_err();
    let d = SpectrogramConfig::default();
    assert!(bad(SpectrogramConfig {
        window_s: f64::NAN,
        ..d
    }));
    assert!(bad(SpectrogramConfig { step_s: 0.0, ..d }));
    assert!(bad(SpectrogramConfig {
        segment_s: 30.0,
        ..d
    }));
    assert!(spectrogram(&x, -1.0, &d).is_err());
    assert!(spectrogram(&x[..4], FS, &d).is_err());
    // A record shorter than a window: one window over the whole record.
    let s = spectrogram(&x[..1500], FS, &d).expect("short record");
    assert_eq!(s.windows(), 1);
    // A step under one sample is refused; a huge one gives one window (no
    // overflow); a step that would give more than MAX_WINDOWS is refused
    // before anything is allocated.
    assert!(bad(SpectrogramConfig { step_s: 1e-9, ..d }));
    let s = spectrogram(&x, FS, &SpectrogramConfig { step_s: 1e300, ..d }).expect("huge step");
    assert_eq!(s.windows(), 1);
    let long = noise(kestrel_signal::vibration::MAX_WINDOWS * 2 + 4000, 1.0, 9);
    let e = spectrogram(&long, FS, &SpectrogramConfig { step_s: 0.01, ..d }).expect_err("too many");
    assert!(e.to_string().contains("windows"), "{e}");
}

#[test]
fn a_constant_channel_has_no_lines() {
    // Round-off only: a constant 9.81 m/s^2 with a 1e-13 wobble.
    let x: Vec<f64> = (0..30_000)
        .map(|i| 9.81 + 1e-13 * ((i * 7919 % 13) as f64 - 6.0))
        .collect();
    let s = spectrogram(&x, FS, &SpectrogramConfig::default()).expect("spectrogram");
    assert!((0..s.windows()).all(|k| s.is_quiet(k)));
    let bands = track_bands(&s, &all_rows(s.windows()), &BandConfig::default()).expect("bands");
    assert!(bands.is_empty(), "{bands:#?}");
    // The same wobble on a signal with real noise is not quiet.
    let y: Vec<f64> = x
        .iter()
        .zip(noise(30_000, 0.01, 10))
        .map(|(a, b)| a + b)
        .collect();
    let s = spectrogram(&y, FS, &SpectrogramConfig::default()).expect("spectrogram");
    assert!((0..s.windows()).all(|k| !s.is_quiet(k)));
}

#[test]
fn a_chirped_line_is_one_band_with_the_chirp_range() {
    // 20 -> 35 Hz over 300 s, amplitude 0.05 in noise of 0.1 (per sample).
    let x = chirp(300.0, 20.0, 35.0, 0.05, 0.1, 3);
    let s = spectrogram(&x, FS, &SpectrogramConfig::default()).expect("spectrogram");
    let bands = track_bands(&s, &all_rows(s.windows()), &BandConfig::default()).expect("bands");
    assert_eq!(bands.len(), 1, "{bands:#?}");
    let b = &bands[0];
    assert_eq!(b.kind, BandKind::Band);
    // Window centres run from 10 s to 290 s: the chirp's frequency there is
    // 20.5 and 34.5 Hz, each window smearing it over +-0.5 Hz.
    assert!(b.f_low_hz <= 20.3 && b.f_low_hz >= 19.0, "{b:?}");
    assert!(b.f_high_hz >= 34.7 && b.f_high_hz <= 36.0, "{b:?}");
    assert!((b.centre_range_hz.0 - 20.5).abs() < 0.4, "{b:?}");
    assert!((b.centre_range_hz.1 - 34.5).abs() < 0.4, "{b:?}");
    assert!(b.present_fraction >= 0.95, "{b:?}");
    assert!(b.harmonic.is_none());
}

#[test]
fn a_fixed_line_is_a_line() {
    let x = chirp(300.0, 30.8, 30.8, 0.05, 0.1, 4);
    let s = spectrogram(&x, FS, &SpectrogramConfig::default()).expect("spectrogram");
    let bands = track_bands(&s, &all_rows(s.windows()), &BandConfig::default()).expect("bands");
    assert_eq!(bands.len(), 1, "{bands:#?}");
    let b = &bands[0];
    assert_eq!(b.kind, BandKind::Line);
    assert!((b.f_peak_hz - 30.8).abs() < 0.1, "{b:?}");
    assert!(b.f_low_hz >= 30.2 && b.f_high_hz <= 31.4, "{b:?}");
    assert_eq!(b.present_fraction, 1.0);
    // Power of a sinusoid of amplitude A: A^2 / 2 (within the leakage the
    // -3 dB extent leaves out and the noise it takes in).
    let want = 0.05f64 * 0.05 / 2.0;
    assert!(
        (b.power / want - 1.0).abs() < 0.35,
        "power {} vs {want}",
        b.power
    );
}

#[test]
fn a_harmonic_is_marked_with_its_order() {
    let n = 30_000;
    let e = noise(n, 0.1, 5);
    let x: Vec<f64> = (0..n)
        .map(|i| {
            let t = i as f64 / FS;
            0.05 * (core::f64::consts::TAU * 8.0 * t).sin()
                + 0.03 * (core::f64::consts::TAU * 24.0 * t).sin()
                + e[i]
        })
        .collect();
    let s = spectrogram(&x, FS, &SpectrogramConfig::default()).expect("spectrogram");
    let mut bands = track_bands(&s, &all_rows(s.windows()), &BandConfig::default()).expect("bands");
    bands.sort_by(|a, b| a.f_peak_hz.total_cmp(&b.f_peak_hz));
    assert_eq!(bands.len(), 2, "{bands:#?}");
    assert_eq!(bands[0].harmonic, None);
    assert_eq!(bands[1].harmonic, Some(3));
    assert!((bands[1].fundamental_hz.expect("f0") - 8.0).abs() < 0.1);
}

#[test]
fn a_track_continues_across_the_windows_of_another_segment() {
    // A 15 Hz line in the first and last 100 s, silence between: rows of
    // the two ends only (a "segment" in two pieces) give one line.
    let n = 30_000;
    let e = noise(n, 0.1, 6);
    let x: Vec<f64> = (0..n)
        .map(|i| {
            let t = i as f64 / FS;
            let on = !(100.0..200.0).contains(&t);
            f64::from(u8::from(on)) * 0.05 * (core::f64::consts::TAU * 15.0 * t).sin() + e[i]
        })
        .collect();
    let s = spectrogram(&x, FS, &SpectrogramConfig::default()).expect("spectrogram");
    let rows: Vec<usize> = (0..s.windows())
        .filter(|&k| s.times[k] + 10.0 <= 100.0 || s.times[k] - 10.0 >= 200.0)
        .collect();
    let bands = track_bands(&s, &rows, &BandConfig::default()).expect("bands");
    assert_eq!(bands.len(), 1, "{bands:#?}");
    assert_eq!(bands[0].present_fraction, 1.0);
    // Over every window, the line is present in the two ends only.
    let bands = track_bands(&s, &all_rows(s.windows()), &BandConfig::default()).expect("bands");
    assert_eq!(bands.len(), 1);
    assert!(bands[0].present_fraction < 0.75 && bands[0].present_fraction > 0.5);
}

/// White noise: how often does a 10-minute record (one channel) give a
/// band, at the default threshold and at lower ones? Measured over 40 seeds;
/// the rates are printed (`--nocapture`) and bounded: none at the default,
/// and the detector must be able to raise alarms at all (at 3 dB it does),
/// or the bound says nothing.
#[test]
fn white_noise_gives_no_band_false_alarm_rate() {
    let seeds = 40;
    let d = BandConfig::default();
    let thresholds = [3.0, 4.0, 5.0, 6.0, d.min_prominence_db];
    let mut bands = [0usize; 5];
    let mut peaks = [0usize; 5];
    let mut windows = 0usize;
    for seed in 0..seeds {
        let x = noise(60_000, 1.0, 100 + seed);
        let s = spectrogram(&x, FS, &SpectrogramConfig::default()).expect("spectrogram");
        windows += s.windows();
        for (j, &th) in thresholds.iter().enumerate() {
            let cfg = BandConfig {
                min_prominence_db: th,
                ..d
            };
            for k in 0..s.windows() {
                peaks[j] += find_peaks(&s.freqs, s.row(k), cfg.min_freq_hz, th).len();
            }
            bands[j] += track_bands(&s, &all_rows(s.windows()), &cfg)
                .expect("bands")
                .len();
        }
    }
    for (j, th) in thresholds.iter().enumerate() {
        eprintln!(
            "white noise, 10 min at 100 Hz, {seeds} seeds, threshold {th} dB: {} bands ({:.1} per record), {:.4} peaks per window",
            bands[j],
            bands[j] as f64 / seeds as f64,
            peaks[j] as f64 / windows as f64
        );
    }
    assert!(peaks[0] > 0, "the detector never fires, even at 3 dB");
    assert_eq!(bands[4], 0, "false bands at the default threshold");
    assert!(
        (peaks[4] as f64) / (windows as f64) < 0.01,
        "noise peaks per window at the default"
    );
}

#[test]
fn band_config_validates() {
    let d = BandConfig::default();
    assert!(d.validate().is_ok());
    assert!(
        BandConfig {
            min_present_fraction: 1.5,
            ..d
        }
        .validate()
        .is_err()
    );
    assert!(
        BandConfig {
            min_prominence_db: f64::NAN,
            ..d
        }
        .validate()
        .is_err()
    );
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]
    /// On any positive spectrum, every peak lies inside its own -3 dB
    /// extent, has non-negative power, meets the threshold, and no two
    /// peaks share a bin.
    #[test]
    fn peaks_are_well_formed(
        psd in prop::collection::vec(1e-6f64..1e3, 16..300),
        min_db in 0.0f64..15.0,
    ) {
        let df = 0.25;
        let freqs: Vec<f64> = (0..psd.len()).map(|k| k as f64 * df).collect();
        let peaks = find_peaks(&freqs, &psd, 0.5, min_db);
        for p in &peaks {
            prop_assert!(p.f_low_hz <= p.freq_hz + 1e-12 && p.freq_hz <= p.f_high_hz + 1e-12);
            prop_assert!(p.power >= 0.0 && p.power.is_finite());
            prop_assert!(p.prominence_db >= min_db);
            prop_assert!(p.f_low_hz >= 0.0);
        }
        let mut ranges: Vec<(f64, f64)> = peaks.iter().map(|p| (p.f_low_hz, p.f_high_hz)).collect();
        ranges.sort_by(|a, b| a.0.total_cmp(&b.0));
        for w in ranges.windows(2) {
            prop_assert!(w[1].0 >= w[0].1 - 1e-9, "overlapping peaks {:?}", w);
        }
    }
}
