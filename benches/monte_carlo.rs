//! Monte Carlo studies end to end: paper-vehicle runs (10 minutes at 100 Hz:
//! realise the sensor errors, integrate, score), one at a time and as a
//! study of 10 runs on the rayon pool (`RAYON_NUM_THREADS` sets the
//! threads), and the clean part made once per scenario (truth and
//! error-free IMU).
//!
//! Run: `cargo bench --bench monte_carlo`.
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use kestrel::signal::PrefilterSpec;
use kestrel::sim::monte_carlo::{monte_carlo, monte_carlo_shared, run_one};
use kestrel::sim::scenario::Scenario;
use std::hint::black_box;

fn benches(c: &mut Criterion) {
    let s = Scenario::built_in("paper-vehicle").expect("scenario");
    let clean = s.clean(None).expect("clean");
    let mut g = c.benchmark_group("monte_carlo");
    g.sample_size(10);
    g.bench_function("paper_vehicle_clean", |b| {
        b.iter(|| black_box(s.clean(None).expect("clean").imu.len()))
    });
    g.throughput(Throughput::Elements(1));
    g.bench_function("paper_vehicle_run/none", |b| {
        let mut seed = 0;
        b.iter(|| {
            seed += 1;
            black_box(run_one(&s, &clean, &PrefilterSpec::None, seed).expect("run"))
        })
    });
    g.throughput(Throughput::Elements(10));
    g.bench_function("paper_vehicle_10_runs/none", |b| {
        b.iter(|| {
            black_box(monte_carlo(&s, &clean, &PrefilterSpec::None, 10, 1, None).expect("study"))
        })
    });
    // Two prefilters on the same seeds, each seed realised once.
    let specs = [
        PrefilterSpec::None,
        PrefilterSpec::parse("butter:2:10").expect("spec"),
    ];
    g.throughput(Throughput::Elements(20));
    g.bench_function("paper_vehicle_10_runs_shared/none+butter:2:10", |b| {
        b.iter(|| black_box(monte_carlo_shared(&s, &clean, &specs, 10, 1, None).expect("studies")))
    });
    g.finish();
}

criterion_group!(monte_carlo_benches, benches);
criterion_main!(monte_carlo_benches);
