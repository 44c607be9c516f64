//! Zero-phase filtering of a noisy signal (offline) against the same design
//! run causally (as a real-time prefilter must).
//!
//! A 2 Hz motion, a 31 Hz vibration line and white noise at 100 Hz go
//! through `butter:4:8`, built from its spec at run time. The causal filter
//! delays the motion by its group delay; `filtfilt_default` (scipy's
//! `sosfiltfilt` with its default pad) runs it forward and backward, with no
//! lag and the squared magnitude response.
//!
//! ```sh
//! cargo run --release --example filtfilt_zero_phase
//! ```

use kestrel::signal::{PrefilterSpec, SignalError, SignalFilter, default_padlen, filtfilt_default};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

const FS: f64 = 100.0;

fn rms(a: &[f64], b: &[f64]) -> f64 {
    (a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / a.len() as f64).sqrt()
}

/// The lag (samples, 0..40) that best aligns `y` with `clean`.
fn best_lag(clean: &[f64], y: &[f64]) -> usize {
    (0..40)
        .min_by(|&a, &b| {
            let e = |l: usize| rms(&clean[..clean.len() - l], &y[l..]);
            e(a).total_cmp(&e(b))
        })
        .unwrap_or(0)
}

fn main() -> Result<(), SignalError> {
    let n = 1000; // 10 s
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let noise = Normal::new(0.0, 0.2).map_err(|e| SignalError::InvalidInput(e.to_string()))?;
    let w = std::f64::consts::TAU / FS;
    let clean: Vec<f64> = (0..n).map(|k| (w * 2.0 * k as f64).sin()).collect();
    let x: Vec<f64> = clean
        .iter()
        .enumerate()
        .map(|(k, c)| c + 0.5 * (w * 31.0 * k as f64).sin() + noise.sample(&mut rng))
        .collect();

    let spec = PrefilterSpec::parse("butter:4:8")?;
    let mut f = spec.build::<f64>(FS)?;
    let h = f.response_hz(FS, &[2.0, 31.0])?;
    let delay_ms = f.group_delay_hz(FS, &[2.0])?[0] * 1e3;

    let mut causal = x.clone();
    f.settle(causal[0]);
    f.process_block(&mut causal);
    let zero_phase = filtfilt_default(&mut f, &x)?;

    // Compare away from the ends (start-up transient, pad effects).
    let (a, b) = (100, n - 100);
    let lag = best_lag(&clean[a..b], &causal[a..b]);
    let lag_zp = best_lag(&clean[a..b], &zero_phase[a..b]);
    println!(
        "{spec} at {FS} Hz, pad {} samples (scipy's default)",
        default_padlen(f.as_ref()).unwrap_or(0)
    );
    println!(
        "  |H(2 Hz)| = {:.4}, |H(31 Hz)| = {:.2e} ({:.1} dB; zero phase squares it: {:.1} dB)",
        h[0].norm(),
        h[1].norm(),
        20.0 * h[1].norm().log10(),
        40.0 * h[1].norm().log10()
    );
    println!("  group delay at 2 Hz: {delay_ms:.1} ms");
    println!(
        "  lag that best aligns the output with the motion: causal {} ms, zero-phase {} ms",
        lag as f64 * 1e3 / FS,
        lag_zp as f64 * 1e3 / FS
    );
    println!("  RMS error against the clean motion:");
    println!("    raw input          {:.4}", rms(&clean[a..b], &x[a..b]));
    println!(
        "    causal             {:.4}",
        rms(&clean[a..b], &causal[a..b])
    );
    println!(
        "    causal, re-aligned {:.4}  (what its lag costs: the rest is noise)",
        rms(&clean[a..b - lag], &causal[a + lag..b])
    );
    println!(
        "    zero-phase         {:.4}",
        rms(&clean[a..b], &zero_phase[a..b])
    );
    Ok(())
}
