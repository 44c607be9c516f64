//! The 21-state model (the 15 plus gyro and accelerometer scale factors, as
//! KF-GINS carries) on a simulated vehicle on S-bends whose sensors have
//! large scale factors (gyro 20000 ppm, accelerometer 5000 ppm per axis, 1
//! sigma: an uncalibrated cheap MEMS unit), 15 s GNSS outages every 45 s: it must drift less in the
//! outages than the 15-state model, which has no place for the error a turn
//! makes, and no worse where GNSS is present. The filter is told the
//! datasheet's scale sigmas (`config_for`), nothing else changes.
//!
//! Outage drift = RMS over the outages of each outage's maximum horizontal
//! error, mean over seeds 1-4; the figures are printed and given at the
//! test.

use kestrel::nav::earth::enu_difference;
use kestrel::nav::integrator::{ModelKind, Solution, run};
use kestrel::nav::mechanization::NavState;
use kestrel::nav::protocol::{outage_windows, remove_windows};
use kestrel::signal::PrefilterSpec;
use kestrel::sim::monte_carlo::config_for;
use kestrel::sim::scenario::Scenario;

/// RMS over the windows of the maximum horizontal error inside each.
fn outage_drift(sol: &Solution, truth: &[NavState], windows: &[(f64, f64)]) -> f64 {
    let mut sum = 0.0;
    for &(a, b) in windows {
        let m = sol
            .records
            .iter()
            .filter(|r| r.t >= a && r.t <= b)
            .filter_map(|r| {
                let t = kestrel::sim::sensors::truth_at(truth, r.t)?;
                let e = enu_difference((r.lat, r.lon, r.h), (t.lat, t.lon, t.h));
                Some(e[0].hypot(e[1]))
            })
            .fold(0.0, f64::max);
        sum += m * m;
    }
    (sum / windows.len() as f64).sqrt()
}

/// The paper vehicle's unit and GNSS on a road of S-bends: after a 30 s
/// standstill and the run-up to 10 m/s, 12 times a 180 deg left turn (18 s
/// at 10 deg/s), 5 s straight, a 180 deg right turn and 5 s straight.
fn s_bends(gyro_ppm: f64, accel_ppm: f64) -> Scenario {
    let base = Scenario::built_in("paper-vehicle").expect("built-in");
    let mut v: serde_json::Value = serde_json::from_str(&base.to_json()).expect("json");
    let mut seg = vec![
        serde_json::json!({"kind": "hold", "duration": 30.0}),
        serde_json::json!({"kind": "reach_speed", "speed": 10.0, "accel": 1.5}),
    ];
    for _ in 0..12 {
        for rate in [10.0, -10.0] {
            seg.push(serde_json::json!({"kind": "turn", "duration": 18.0, "rate_deg_s": rate}));
            seg.push(serde_json::json!({"kind": "hold", "duration": 5.0}));
        }
    }
    v["name"] = "s-bends".into();
    v["motion"]["segments"] = seg.into();
    v["imu"]["gyro"]["scale_ppm"] = gyro_ppm.into();
    v["imu"]["accel"]["scale_ppm"] = accel_ppm.into();
    Scenario::from_json(&v.to_string()).expect("scenario")
}

/// Mean over seeds 1-4 of the outage drift, 15 and 21 states.
fn drift_15_21(s: &Scenario) -> (f64, f64) {
    let (mut d15, mut d21) = (0.0, 0.0);
    let seeds = 1..=4u64;
    let n = seeds.clone().count() as f64;
    for seed in seeds {
        let data = s.simulate(seed, None).expect("simulate");
        let cfg = config_for(s, &data.truth[0], &PrefilterSpec::None, seed);
        let (f, l) = (data.gnss[0].t, data.gnss[data.gnss.len() - 1].t);
        let windows = outage_windows(f, l, 120.0, 15.0, 30.0);
        let gnss = remove_windows(&data.gnss, &windows);
        let mut drift = [0.0; 2];
        for (k, model) in [ModelKind::Ins15, ModelKind::Ins21].into_iter().enumerate() {
            let cfg = kestrel::nav::integrator::IntegratorConfig {
                model,
                ..cfg.clone()
            };
            let sol = run(&data.imu, &gnss, &cfg).expect("runs");
            drift[k] = outage_drift(&sol, &data.truth, &windows);
        }
        println!(
            "{}: seed {seed}: outage drift 15 states {:.2} m, 21 states {:.2} m",
            s.name, drift[0], drift[1]
        );
        d15 += drift[0] / n;
        d21 += drift[1] / n;
    }
    println!(
        "{}: mean outage drift 15 states {d15:.2} m, 21 states {d21:.2} m",
        s.name
    );
    (d15, d21)
}

/// Measured: gyro 20000 ppm (2 %), accelerometer 5000 ppm: 13.89 m with 15
/// states, 11.86 m with 21 (seed 2: 21.2 -> 14.1 m); no scale errors (the
/// filter still told 1000 ppm): 12.32 and 12.31 m.
#[test]
fn scale_factor_states_cut_the_outage_drift_of_a_cheap_unit() {
    let (d15, d21) = drift_15_21(&s_bends(20_000.0, 5_000.0));
    assert!(
        d21 < 0.9 * d15,
        "21 states {d21} m against 15 states {d15} m"
    );
    // Where there is nothing to estimate the extra states cost nothing
    // (the datasheet sigma given to the filter: the default 1000 ppm).
    let (c15, c21) = drift_15_21(&s_bends(0.0, 0.0));
    assert!(
        c21 < 1.05 * c15,
        "21 states {c21} m against 15 states {c15} m"
    );
}
