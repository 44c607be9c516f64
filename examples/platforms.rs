//! The own-recording platforms in simulation: `pedestrian`, `ugv` and
//! `slow-rover` (crates/kestrel-sim/scenarios), each started as a user
//! without truth would (standstill search, heading unknown, default
//! settings), in the "3 s + 2 m" GNSS protocol, over 20 seeds: heading error
//! 60 s after the start of motion, and the forward and smoothed position RMS
//! after the first 60 s against the raw GNSS fixes. The wheeled platforms
//! also with the non-holonomic constraint, as their set-up would turn it
//! on (`constraints = ["nhc"]`): no slide, no vertical velocity in the
//! vehicle frame, which makes the heading observable at any speed.
//!
//! `cargo run --release --example platforms [RUNS]`

use kestrel::sim::experiments::{GnssProtocol, platform_study_with};
use kestrel::sim::scenario::Scenario;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let runs: usize = std::env::args()
        .nth(1)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(20);
    println!(
        "| scenario | heading err at 60 s, median / max (deg) | runs < 5 deg | forward E / N RMS (m) | forward at the fixes' epochs, E / N (m) | smoothed E / N (m) | raw GNSS E / N (m) | runs beating GNSS (fwd / at the fixes' epochs / smoothed) |"
    );
    println!("|---|---|---|---|---|---|---|---|");
    for (name, nhc) in [
        ("pedestrian", false),
        ("ugv", false),
        ("slow-rover", false),
        ("ugv", true),
        ("slow-rover", true),
    ] {
        let s = Scenario::built_in(name)?;
        let proto = (std::env::var("PROTO").is_ok()).then_some(GnssProtocol {
            interval_s: 3.0,
            sigma_m: 2.0,
        });
        let rows = platform_study_with(
            &s,
            runs,
            1,
            proto,
            std::env::var("FROM")
                .ok()
                .and_then(|v| v.parse().ok())
                .unwrap_or(60.0),
            &move |c| c.nhc.enabled = nhc,
        )?;
        let name = if nhc {
            format!("{name}, nhc")
        } else {
            name.to_string()
        };
        let mut h: Vec<f64> = rows
            .iter()
            .map(|r| r.heading_error_60_deg.unwrap_or(180.0))
            .collect();
        h.sort_by(f64::total_cmp);
        let mean = |f: &dyn Fn(&kestrel::sim::experiments::PlatformRun) -> f64| {
            rows.iter().map(f).sum::<f64>() / rows.len() as f64
        };
        let beats = |v: &dyn Fn(&kestrel::sim::experiments::PlatformRun) -> [f64; 2],
                     g: &kestrel::sim::experiments::PlatformRun| {
            let x = v(g);
            x[0] < g.gnss_rms[0] && x[1] < g.gnss_rms[1]
        };
        let fwd = rows
            .iter()
            .filter(|r| beats(&|r| [r.rms[0], r.rms[1]], r))
            .count();
        let smo = rows
            .iter()
            .filter(|r| beats(&|r| [r.smoothed_rms[0], r.smoothed_rms[1]], r))
            .count();
        let at = rows
            .iter()
            .filter(|r| beats(&|r| [r.rms_at_fixes[0], r.rms_at_fixes[1]], r))
            .count();
        println!(
            "| {name} | {:.1} / {:.1} | {}/{} | {:.2} / {:.2} | {:.2} / {:.2} | {:.2} / {:.2} | {:.2} / {:.2} | {fwd} / {at} / {smo} of {} |",
            h[h.len() / 2],
            h[h.len() - 1],
            h.iter().filter(|x| **x < 5.0).count(),
            rows.len(),
            mean(&|r| r.rms[0]),
            mean(&|r| r.rms[1]),
            mean(&|r| r.rms_at_fixes[0]),
            mean(&|r| r.rms_at_fixes[1]),
            mean(&|r| r.smoothed_rms[0]),
            mean(&|r| r.smoothed_rms[1]),
            mean(&|r| r.gnss_rms[0]),
            mean(&|r| r.gnss_rms[1]),
            rows.len()
        );
    }
    Ok(())
}
