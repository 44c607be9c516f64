//! IMU sample faults on the simulated paper vehicle over several seeds: for
//! each fault (a channel frozen for 60 s, the accelerometer at a rail with
//! no range in the configuration, a 60 s hole) the maximum horizontal error
//! against the clean run's, and whether the fault was named.
//!
//! `cargo run --release --example imu_fault_study [SEEDS]` (default 5);
//! `DUMP=<fault name prefix>` also prints that case's time series to stderr
//! every 0.5 s: seed, time from the start (s), horizontal error (m),
//! reported heading sigma (deg), heading error (deg).

use kestrel::nav::earth::enu_difference;
use kestrel::nav::imu::ImuSample;
use kestrel::nav::integrator::{Solution, run};
use kestrel::nav::mechanization::NavState;
use kestrel::nav::navigator::NavEvent;
use kestrel::signal::PrefilterSpec;
use kestrel::sim::monte_carlo::config_for;
use kestrel::sim::scenario::Scenario;

fn max_h_error(sol: &Solution, truth: &[NavState]) -> f64 {
    sol.records
        .iter()
        .filter_map(|r| {
            let t = kestrel::sim::sensors::truth_at(truth, r.t)?;
            let e = enu_difference((r.lat, r.lon, r.h), (t.lat, t.lon, t.h));
            Some(e[0].hypot(e[1]))
        })
        .fold(0.0, f64::max)
}

type Fault = (&'static str, fn(&mut Vec<ImuSample>, f64));

fn freeze(imu: &mut [ImuSample], t0: f64, from: f64, to: f64, ch: usize) {
    kestrel::sim::faults::freeze(imu, ch, t0 + from, t0 + to);
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let seeds: u64 = std::env::args()
        .nth(1)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(5);
    let faults: &[Fault] = &[
        ("gyro z frozen 150-210 s", |v, t0| {
            freeze(v, t0, 150.0, 210.0, 2)
        }),
        ("gyro z frozen 200-260 s", |v, t0| {
            freeze(v, t0, 200.0, 260.0, 2)
        }),
        ("gyro x frozen 200-260 s", |v, t0| {
            freeze(v, t0, 200.0, 260.0, 0)
        }),
        ("accel x frozen 150-210 s", |v, t0| {
            freeze(v, t0, 150.0, 210.0, 3)
        }),
        ("accel y frozen 200-260 s", |v, t0| {
            freeze(v, t0, 200.0, 260.0, 4)
        }),
        ("accel z frozen 200-260 s", |v, t0| {
            freeze(v, t0, 200.0, 260.0, 5)
        }),
        ("accel x at 16 g 2 s, no range", |v, t0| {
            for x in v
                .iter_mut()
                .filter(|x| x.t >= t0 + 150.0 && x.t < t0 + 152.0)
            {
                x.accel[0] = 16.0 * 9.80665;
            }
        }),
        ("gyro z at 0 for 2 s", |v, t0| {
            for x in v
                .iter_mut()
                .filter(|x| x.t >= t0 + 250.0 && x.t < t0 + 252.0)
            {
                x.gyro[2] = 0.0;
            }
        }),
    ];
    println!("| fault | seed | clean max (m) | max (m) | ratio | named |");
    println!("|---|---|---|---|---|---|");
    let s = Scenario::built_in("paper-vehicle")?;
    for seed in 1..=seeds {
        let data = s.simulate(seed, None)?;
        let cfg = config_for(&s, &data.truth[0], &PrefilterSpec::None, seed);
        let t0 = data.imu[0].t;
        let clean = run(&data.imu, &data.gnss, &cfg)?;
        let clean_max = max_h_error(&clean, &data.truth);
        for (name, f) in faults {
            let mut imu = data.imu.clone();
            f(&mut imu, t0);
            let sol = run(&imu, &data.gnss, &cfg)?;
            let m = max_h_error(&sol, &data.truth);
            if std::env::var("DUMP").is_ok_and(|d| name.starts_with(&d)) {
                for r in sol.records.iter().step_by(50) {
                    if let Some(t) = kestrel::sim::sensors::truth_at(&data.truth, r.t) {
                        let e = enu_difference((r.lat, r.lon, r.h), (t.lat, t.lon, t.h));
                        let (_, _, yt) = t.euler();
                        eprintln!(
                            "{seed} {:.2} {:.2} {:.2} {:.1}",
                            r.t - t0,
                            e[0].hypot(e[1]),
                            r.sd_att[2].to_degrees(),
                            ((r.rpy[2] - yt + 540f64.to_radians()) % std::f64::consts::TAU
                                - std::f64::consts::PI)
                                .to_degrees()
                        );
                    }
                }
            }
            let named = sol
                .events
                .iter()
                .filter(|e| matches!(e, NavEvent::Warning { message, .. } if message.starts_with("IMU")))
                .count();
            println!(
                "| {name} | {seed} | {clean_max:.2} | {m:.2} | {:.2}{} | {named} |",
                m / clean_max,
                if m > 3.0 * clean_max { " FAIL" } else { "" }
            );
        }
    }
    Ok(())
}
