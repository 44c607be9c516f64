//! The whole pipeline: drive_0708 end to end (parse, prefilter, mechanize,
//! filter, write the solution CSV) and a simulated 1-hour 100 Hz run, per
//! IMU epoch.
//!
//! Run: `cargo bench --bench pipeline`.
use std::path::Path;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use kestrel::nav::integrator::{IntegratorConfig, run};
use kestrel::nav::io::{drive0708, kestrel_csv};
use kestrel::signal::PrefilterSpec;
use kestrel::sim::monte_carlo::config_for;
use kestrel::sim::scenario::Scenario;
use std::hint::black_box;

fn benches(c: &mut Criterion) {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/drive_0708");
    let (imu, fixes) = drive0708::read_recording(&dir).expect("data");
    let n = imu.samples.len() as u64;
    let mut g = c.benchmark_group("pipeline");
    g.sample_size(10);
    g.throughput(Throughput::Elements(n));
    // Covariance propagated at every IMU epoch (as KF-GINS does), and every
    // 4th (25 Hz, 6x the GNSS rate: all-RTK and paper-protocol errors the
    // same to the millimetre, outage drift 6.71 vs 6.74 m; docs/performance.md).
    for (spec, every) in [("none", 1), ("butter:2:10", 1), ("none", 4)] {
        let name = if every == 1 {
            format!("drive0708_end_to_end/{spec}")
        } else {
            format!("drive0708_end_to_end/{spec}_cov_every_{every}")
        };
        g.bench_function(name, |b| {
            b.iter(|| {
                let (imu, fixes) = drive0708::read_recording(&dir).expect("data");
                let cfg = IntegratorConfig {
                    prefilter: PrefilterSpec::parse(spec).expect("spec"),
                    propagate_every: every,
                    ..drive0708::recommended_config()
                };
                let sol = run(&imu.samples, &fixes, &cfg).expect("runs");
                let csv = kestrel_csv::format_solution(&sol.records);
                black_box(csv.len())
            })
        });
    }
    g.bench_function("drive0708_filter_only/none", |b| {
        let cfg = drive0708::recommended_config();
        b.iter(|| black_box(run(&imu.samples, &fixes, &cfg).expect("runs").records.len()))
    });
    // One hour at 100 Hz: the paper-vehicle drive (10 minutes) six times over.
    let mut s = Scenario::built_in("paper-vehicle").expect("scenario");
    let lap = s.motion.segments.clone();
    for _ in 1..6 {
        s.motion.segments.extend(lap.iter().cloned());
    }
    let data = s.simulate(1, None).expect("simulate");
    g.throughput(Throughput::Elements(data.imu.len() as u64));
    g.bench_function("paper_vehicle_1h/none", |b| {
        let cfg = config_for(&s, &data.truth[0], &PrefilterSpec::None, 1);
        b.iter(|| {
            black_box(
                run(&data.imu, &data.gnss, &cfg)
                    .expect("runs")
                    .records
                    .len(),
            )
        })
    });
    g.finish();
}

criterion_group!(pipeline, benches);
criterion_main!(pipeline);
