//! The conformance harness every filter kind runs through:
//! - the DFT of its streamed impulse response equals `frequency_response` at
//!   the DFT bins (1e-9);
//! - `reset` restores the initial behaviour exactly;
//! - `settle(x0)` then the constant input `x0` outputs `dc_gain * x0` from the
//!   first sample (1e-12 relative);
//! - block and per-sample processing agree exactly.

use kestrel_signal::design::{BandType, Window, bessel, butter, cheby1, firwin};
use kestrel_signal::{
    Cascade, Chain, Ema, Fir, FirFixed, Identity, MovingAverage, MovingAverageFixed, PrefilterSpec,
    SignalFilter, Sos, SosFixed,
};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;

const FS: f64 = 100.0;
const NFFT: usize = 2048;

type Factory = Box<dyn Fn() -> Box<dyn SignalFilter<f64>>>;

fn lp(order: usize, fc: f64) -> Sos<f64> {
    butter(order, &[fc], BandType::Lowpass, FS)
        .expect("design")
        .into_filter()
}

fn kinds() -> Vec<(&'static str, Factory)> {
    vec![
        ("identity", Box::new(|| Box::new(Identity))),
        (
            "ema",
            Box::new(|| Box::new(Ema::<f64>::from_cutoff(8.0, FS).expect("ema"))),
        ),
        (
            "fir31",
            Box::new(|| {
                Box::new(
                    firwin(31, &[10.0], BandType::Lowpass, Window::Hamming, FS)
                        .expect("fir")
                        .into_filter::<f64>(),
                )
            }),
        ),
        (
            "fir_hp",
            Box::new(|| {
                Box::new(
                    firwin(
                        21,
                        &[20.0],
                        BandType::Highpass,
                        Window::Kaiser { beta: 6.0 },
                        FS,
                    )
                    .expect("fir")
                    .into_filter::<f64>(),
                )
            }),
        ),
        (
            "fir_fixed",
            Box::new(|| Box::new(FirFixed::<f64, 5>::new([0.1, 0.2, 0.4, 0.2, 0.1]).expect("fir"))),
        ),
        (
            "fir_taps",
            Box::new(|| Box::new(Fir::<f64>::new(&[0.5, -0.25, 0.125]).expect("fir"))),
        ),
        (
            "ma7",
            Box::new(|| Box::new(MovingAverage::<f64>::new(7).expect("ma"))),
        ),
        (
            "ma_fixed4",
            Box::new(|| Box::new(MovingAverageFixed::<f64, 4>::new())),
        ),
        ("butter4", Box::new(|| Box::new(lp(4, 10.0)))),
        ("butter1", Box::new(|| Box::new(lp(1, 20.0)))),
        (
            "butter_hp3",
            Box::new(|| {
                Box::new(
                    butter(3, &[5.0], BandType::Highpass, FS)
                        .expect("design")
                        .into_filter::<f64>(),
                )
            }),
        ),
        (
            "butter_bp2",
            Box::new(|| {
                Box::new(
                    butter(2, &[5.0, 20.0], BandType::Bandpass, FS)
                        .expect("design")
                        .into_filter::<f64>(),
                )
            }),
        ),
        (
            "butter_bs2",
            Box::new(|| {
                Box::new(
                    butter(2, &[5.0, 20.0], BandType::Bandstop, FS)
                        .expect("design")
                        .into_filter::<f64>(),
                )
            }),
        ),
        (
            "cheby1_5",
            Box::new(|| {
                Box::new(
                    cheby1(5, 1.0, &[12.0], BandType::Lowpass, FS)
                        .expect("design")
                        .into_filter::<f64>(),
                )
            }),
        ),
        (
            "bessel6",
            Box::new(|| {
                Box::new(
                    bessel(6, &[15.0], BandType::Lowpass, FS)
                        .expect("design")
                        .into_filter::<f64>(),
                )
            }),
        ),
        (
            "sos_fixed",
            Box::new(|| {
                Box::new(
                    SosFixed::<f64, 2>::from_slice(lp(4, 10.0).sections()).expect("2 sections"),
                )
            }),
        ),
        (
            "chain",
            Box::new(|| {
                Box::new(
                    Chain::new()
                        .then(lp(2, 15.0))
                        .then(MovingAverage::<f64>::new(3).expect("ma")),
                )
            }),
        ),
        (
            "cascade",
            Box::new(|| {
                Box::new(Cascade(
                    Ema::<f64>::from_cutoff(20.0, FS).expect("ema"),
                    lp(2, 25.0),
                ))
            }),
        ),
        (
            "spec_bessel",
            Box::new(|| {
                PrefilterSpec::parse("bessel:3:20")
                    .expect("spec")
                    .build::<f64>(FS)
                    .expect("build") as Box<dyn SignalFilter<f64>>
            }),
        ),
    ]
}

#[test]
fn dft_of_impulse_response_matches_frequency_response() {
    for (name, make) in kinds() {
        let mut f = make();
        let h: Vec<f64> = (0..NFFT)
            .map(|n| f.process(if n == 0 { 1.0 } else { 0.0 }))
            .collect();
        let tail: f64 = h[NFFT - 64..].iter().map(|v| v.abs()).sum();
        assert!(
            tail < 1e-13,
            "{name}: impulse response not decayed within {NFFT} samples ({tail:e})"
        );
        for k in (0..=NFFT / 2).step_by(16) {
            let fk = k as f64 / NFFT as f64;
            let (mut re, mut im) = (0.0, 0.0);
            for (n, hn) in h.iter().enumerate() {
                let ang = -2.0 * std::f64::consts::PI * ((k * n) % NFFT) as f64 / NFFT as f64;
                re += hn * ang.cos();
                im += hn * ang.sin();
            }
            let want = f.frequency_response(fk);
            let err = ((want.re - re).powi(2) + (want.im - im).powi(2)).sqrt();
            assert!(
                err < 1e-9,
                "{name}: bin {k}: DFT ({re}, {im}) vs response {want} (err {err:e})"
            );
        }
    }
}

fn random_signal(seed: u64, n: usize) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n).map(|_| rng.random_range(-1.0..1.0) + 3.0).collect()
}

#[test]
fn reset_restores_initial_behaviour() {
    let x = random_signal(1, 500);
    for (name, make) in kinds() {
        let mut f = make();
        let first: Vec<f64> = x.iter().map(|v| f.process(*v)).collect();
        f.reset();
        let second: Vec<f64> = x.iter().map(|v| f.process(*v)).collect();
        assert_eq!(
            first, second,
            "{name}: reset did not restore the initial state"
        );
        assert_eq!(
            make().process(x[0]),
            first[0],
            "{name}: fresh filter differs"
        );
    }
}

#[test]
fn settle_gives_steady_output_from_first_sample() {
    for (name, make) in kinds() {
        for x0 in [9.81, -1.0e-3, 1.0e5] {
            let mut f = make();
            f.settle(x0);
            let g = f.dc_gain();
            for n in 0..50 {
                let y = f.process(x0);
                assert!(
                    (y - g * x0).abs() <= 1e-12 * x0.abs(),
                    "{name}: sample {n} after settle({x0}) gave {y}, expected {}",
                    g * x0
                );
            }
        }
    }
}

#[test]
fn block_and_per_sample_processing_agree() {
    let x = random_signal(2, 777);
    for (name, make) in kinds() {
        let mut a = make();
        let per_sample: Vec<f64> = x.iter().map(|v| a.process(*v)).collect();
        let mut b = make();
        let mut block = x.clone();
        // Uneven blocks, so block boundaries fall everywhere.
        let mut start = 0;
        for len in [1usize, 7, 100, 3, 666] {
            let end = (start + len).min(block.len());
            b.process_block(&mut block[start..end]);
            start = end;
        }
        assert_eq!(start, x.len());
        assert_eq!(
            per_sample, block,
            "{name}: block and per-sample outputs differ"
        );
    }
}

#[test]
fn f32_filters_track_f64() {
    let x = random_signal(3, 300);
    let d = butter(4, &[10.0], BandType::Lowpass, FS).expect("design");
    let mut a: Sos<f64> = d.into_filter();
    let mut b: Sos<f32> = d.into_filter();
    a.settle(x[0]);
    b.settle(x[0] as f32);
    for v in &x {
        let (ya, yb) = (a.process(*v), b.process(*v as f32));
        assert!((ya - f64::from(yb)).abs() < 1e-4, "{ya} vs {yb}");
    }
}

/// The lockstep bank equals independent filters channel by channel, bit for
/// bit, from zero and from settled states.
#[test]
fn sos_bank_equals_independent_channels() {
    use kestrel_signal::SosBank;
    let d = butter(4, &[10.0], BandType::Lowpass, FS).expect("design");
    let proto: Sos<f64> = d.into_filter();
    let mut bank = SosBank::<f64, 6>::new(proto.sections()).expect("bank");
    let mut chans: Vec<Sos<f64>> = (0..6).map(|_| proto.clone()).collect();
    let x0 = [0.1, -0.2, 9.81, 0.0, 1.0, -3.0];
    bank.settle(x0);
    for (c, v) in chans.iter_mut().zip(x0) {
        c.settle(v);
    }
    let sig: Vec<[f64; 6]> = (0..500)
        .map(|k| std::array::from_fn(|c| ((k * (c + 3)) as f64 * 0.37).sin() + x0[c]))
        .collect();
    for f in &sig {
        let y = bank.process(*f);
        for c in 0..6 {
            assert_eq!(y[c], chans[c].process(f[c]));
        }
    }
}

/// The bank's block path equals its per-sample path bit for bit, for every
/// number of sections the grouping distinguishes (1 to 9: groups of four and
/// a remainder), across several calls (state carried between blocks).
#[test]
fn sos_bank_block_equals_per_sample() {
    use kestrel_signal::SosBank;
    for order in 1..=18 {
        let d = butter(order, &[7.0], BandType::Lowpass, FS).expect("design");
        let proto: Sos<f64> = d.into_filter();
        let mut a = SosBank::<f64, 6>::new(proto.sections()).expect("bank");
        let mut b = a.clone();
        let x0 = [0.1, -0.2, 9.81, 0.0, 1.0, -3.0];
        a.settle(x0);
        b.settle(x0);
        let sig: Vec<[f64; 6]> = (0..300)
            .map(|k| std::array::from_fn(|c| ((k * (c + 2)) as f64 * 0.29).sin() + x0[c]))
            .collect();
        let want: Vec<[f64; 6]> = sig.iter().map(|f| a.process(*f)).collect();
        let mut got = sig.clone();
        let (first, rest) = got.split_at_mut(77);
        b.process_frames(first);
        b.process_frames(rest);
        assert_eq!(got, want, "order {order}");
        assert_eq!(a, b, "order {order}: final states");
    }
}
