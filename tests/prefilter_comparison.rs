//! Prefilter comparison end to end, through the facade: designs built from
//! textual specs at run time as `Box<dyn SignalFilter>` chains, run on a
//! simulated IMU accelerometer axis (kestrel-sim's corruption of the paper's
//! UAV unit: bias, scale factor, white noise, Gauss-Markov drift, plus a
//! 23 Hz vibration line) over a slow 1.5 Hz motion.
//!
//! For each design the streamed output, lock-in demodulated over a whole
//! number of periods after the start-up transient, must equal the analytic
//! `response_hz` (complex: magnitude and phase) at the motion and at the
//! vibration line; the zero-phase `filtfilt_default` output must equal
//! `|H|^2` with no phase. Either check fails if the streaming filter and the
//! analytic response disagree (a wrong unit, a missing stage, a wrong delay).
//! Then the design intents: the vibration line attenuated by at least the
//! design's own figure, the motion passed within 0.3 dB.

use kestrel::estimate::nalgebra::Vector3;
use kestrel::nav::imu::{ImuSample, ImuSpec};
use kestrel::signal::{Chain, Complex, PrefilterSpec, SignalFilter, filtfilt_default};
use kestrel::sim::sensors::{HighFrequency, ImuCorruptor, VibrationLine};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

const FS: f64 = 100.0;
const F_MOTION: f64 = 1.5;
const F_LINE: f64 = 23.0;
const A_MOTION: f64 = 0.5;
const A_LINE: f64 = 2.0;
/// 10 s of start-up, then 60 s demodulated (90 periods of the motion, 1380
/// of the line), then 10 s more, so that the window is also clear of the
/// backward pass's start in zero-phase filtering.
const SKIP: usize = 1000;
const N: usize = 6000;

/// The forward (vertical-free) accelerometer axis of a simulated IMU.
fn simulated_axis() -> Vec<f64> {
    let hf = HighFrequency {
        accel_lines: vec![VibrationLine {
            freq_hz: F_LINE,
            amplitude: A_LINE,
            wander_hz: 0.0,
            axes: [1.0; 3],
            while_moving: false,
        }],
        ..HighFrequency::default()
    };
    let mut rng = ChaCha8Rng::seed_from_u64(18);
    let mut imu = ImuCorruptor::new(&ImuSpec::paper_uav(), &hf, FS, &mut rng).expect("valid IMU");
    let dt = 1.0 / FS;
    (1..=SKIP + N + SKIP)
        .map(|n| {
            let t = n as f64 * dt;
            let tm = t - dt / 2.0; // the interval's middle, where the line is sampled
            let clean = ImuSample {
                t,
                gyro: Vector3::zeros(),
                accel: Vector3::new(
                    0.0,
                    A_MOTION * (std::f64::consts::TAU * F_MOTION * tm).sin(),
                    9.81,
                ),
            };
            imu.corrupt(&clean, dt, &mut rng).accel[1]
        })
        .collect()
}

/// Complex amplitude of `x[SKIP..SKIP + N]` at `f` Hz (single-bin DFT).
fn lock_in(x: &[f64], f: f64) -> Complex<f64> {
    let w = std::f64::consts::TAU * f / FS;
    x[SKIP..SKIP + N]
        .iter()
        .enumerate()
        .map(|(k, v)| Complex::from_polar(*v, -w * (SKIP + k) as f64))
        .sum::<Complex<f64>>()
        * (2.0 / N as f64)
}

fn chain(specs: &[&str]) -> Chain<f64> {
    let mut c = Chain::new();
    for s in specs {
        c.push(
            PrefilterSpec::parse(s)
                .expect("spec")
                .build::<f64>(FS)
                .expect("design"),
        );
    }
    c
}

#[test]
fn streamed_and_zero_phase_prefilters_match_their_analytic_response() {
    let x = simulated_axis();
    let (xm, xl) = (lock_in(&x, F_MOTION), lock_in(&x, F_LINE));
    // The simulated signal has what it should (scale factor 1000 ppm, noise).
    assert!(
        (xm.norm() - A_MOTION).abs() < 0.01 * A_MOTION,
        "motion {}",
        xm.norm()
    );
    assert!(
        (xl.norm() - A_LINE).abs() < 0.01 * A_LINE,
        "line {}",
        xl.norm()
    );

    // (specs, least attenuation at the line in dB that the design promises)
    let designs: [(&[&str], f64); 3] = [
        (&["butter:4:10"], 25.0),
        (&["bessel:4:12", "ma:3"], 20.0),
        (&["cheby1:3:0.5:12", "fir:9:20"], 28.0),
    ];
    for (specs, min_att_db) in designs {
        let name = specs.join(" + ");
        let mut f = chain(specs);
        let h = f.response_hz(FS, &[F_MOTION, F_LINE]).expect("in range");
        // Streaming, settled on the first sample.
        let mut y = x.clone();
        f.settle(y[0]);
        f.process_block(&mut y);
        let (gm, gl) = (lock_in(&y, F_MOTION) / xm, lock_in(&y, F_LINE) / xl);
        let (em, el) = (
            (gm - h[0]).norm() / h[0].norm(),
            (gl - h[1]).norm() / h[1].norm(),
        );
        println!(
            "{name}: |H| {:.6} / {:.3e} analytic, {:.6} / {:.3e} streamed \
             (relative complex error {em:.1e} / {el:.1e})",
            h[0].norm(),
            h[1].norm(),
            gm.norm(),
            gl.norm()
        );
        assert!(
            em < 1e-3,
            "{name}: at the motion {gm} streamed vs {} analytic",
            h[0]
        );
        assert!(
            el < 1e-3,
            "{name}: at the line {gl} streamed vs {} analytic",
            h[1]
        );

        // Zero phase with scipy's default pad: |H|^2, phase 0.
        let z = filtfilt_default(&mut f, &x).expect("long enough");
        let (zm, zl) = (lock_in(&z, F_MOTION) / xm, lock_in(&z, F_LINE) / xl);
        let (hm2, hl2) = (h[0].norm_sqr(), h[1].norm_sqr());
        let (ezm, ezl) = ((zm - hm2).norm() / hm2, (zl - hl2).norm() / hl2);
        println!("{name}: zero phase vs |H|^2, relative complex error {ezm:.1e} / {ezl:.1e}");
        assert!(ezm < 1e-3, "{name}: zero-phase {zm} vs |H|^2 {hm2}");
        assert!(ezl < 5e-3, "{name}: zero-phase {zl} vs |H|^2 {hl2}");

        // The design intents, from the analytic response.
        let att_db = -20.0 * h[1].norm().log10();
        let pass_db = 20.0 * h[0].norm().log10();
        println!("{name}: line attenuated {att_db:.1} dB, motion {pass_db:+.3} dB");
        assert!(
            att_db >= min_att_db,
            "{name}: only {att_db:.1} dB at {F_LINE} Hz"
        );
        assert!(
            pass_db.abs() < 0.3,
            "{name}: {pass_db:+.3} dB at {F_MOTION} Hz"
        );
    }
}
