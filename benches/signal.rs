//! Prefilter throughput at the paper's use: 100 Hz, 6 IMU channels.
//!
//! Run: `cargo bench --bench signal`. Throughput is in samples (channel-samples).
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use kestrel::signal::{Bank, PrefilterSpec, SignalFilter};
use rand::{RngExt, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::hint::black_box;

const FS: f64 = 100.0;
const FRAMES: usize = 4096;
const SPECS: [&str; 7] = [
    "ma:5",
    "ema:10",
    "fir:31:10:hamming",
    "butter:2:10",
    "butter:4:10",
    "cheby1:4:0.5:10",
    "bessel:4:10",
];

fn benches(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let frames: Vec<[f64; 6]> = (0..FRAMES)
        .map(|_| std::array::from_fn(|_| rng.random_range(-1.0..1.0)))
        .collect();
    let mut group = c.benchmark_group("prefilter_6ch");
    group.throughput(Throughput::Elements((FRAMES * 6) as u64));
    for spec in SPECS {
        let parsed = PrefilterSpec::parse(spec).expect("valid spec");
        let proto: [_; 6] = std::array::from_fn(|_| parsed.build::<f64>(FS).expect("valid design"));
        let mut bank = Bank::from_channels(proto);
        group.bench_function(format!("{spec}/per_sample"), |b| {
            b.iter(|| {
                for fr in &frames {
                    black_box(bank.process(black_box(*fr)));
                }
            })
        });
        // Per block: channel-major buffers, one process_block call per channel.
        let mut chans: [Box<dyn SignalFilter<f64> + Send>; 6] =
            std::array::from_fn(|_| parsed.build::<f64>(FS).expect("valid design"));
        let mut blocks: Vec<Vec<f64>> = (0..6)
            .map(|ch| frames.iter().map(|f| f[ch]).collect())
            .collect();
        group.bench_function(format!("{spec}/per_block"), |b| {
            b.iter(|| {
                for (f, blk) in chans.iter_mut().zip(blocks.iter_mut()) {
                    f.process_block(black_box(blk));
                }
            })
        });
    }
    // SIMD across channels: the lockstep bank of one IIR design.
    for spec in ["butter:2:10", "butter:4:10", "bessel:4:10"] {
        let p = PrefilterSpec::parse(spec).expect("valid spec");
        let (order, cutoff) = match p {
            PrefilterSpec::Butter { order, cutoff_hz }
            | PrefilterSpec::Bessel { order, cutoff_hz } => (order, cutoff_hz),
            _ => unreachable!("IIR specs above"),
        };
        let d = if spec.starts_with("butter") {
            kestrel::signal::design::butter(
                order,
                &[cutoff],
                kestrel::signal::design::BandType::Lowpass,
                FS,
            )
        } else {
            kestrel::signal::design::bessel(
                order,
                &[cutoff],
                kestrel::signal::design::BandType::Lowpass,
                FS,
            )
        }
        .expect("design");
        let sos: kestrel::signal::Sos<f64> = d.into_filter();
        let mut bank = kestrel::signal::SosBank::<f64, 6>::new(sos.sections()).expect("bank");
        group.bench_function(format!("{spec}/bank_lockstep"), |b| {
            b.iter(|| {
                for fr in &frames {
                    black_box(bank.process(black_box(*fr)));
                }
            })
        });
        // The same bank over a block of frames (states in registers).
        group.bench_function(format!("{spec}/bank_block"), |b| {
            b.iter_batched_ref(
                || frames.clone(),
                |block| bank.process_frames(black_box(block)),
                criterion::BatchSize::LargeInput,
            )
        });
    }
    group.finish();
}

criterion_group!(signal, benches);
criterion_main!(signal);
