//! The bundled real drive (data/drive_0708) through the loosely coupled
//! integrator in the README's protocols, without and with a prefilter.
//!
//! Run: `cargo run --release --example drive0708 [-- PREFILTER_SPEC]`
use std::path::Path;
use std::time::Instant;

use kestrel::nav::integrator::{IntegratorConfig, run};
use kestrel::nav::io::drive0708;
use kestrel::nav::protocol::{
    decimate_with_noise, errors_at, outage_drift, outage_windows, remove_windows, stats,
};
use kestrel::signal::PrefilterSpec;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("data/drive_0708");
    let t0 = Instant::now();
    let (imu, reference) = drive0708::read_recording(&dir)?;
    println!(
        "IMU: {} samples, {} skipped lines, {} duplicates dropped, fit scale {:.8} (rms {:.2} ms, {} tags); GNSS: {} RTK-fixed epochs, read in {:.2?}",
        imu.samples.len(),
        imu.skipped_lines,
        imu.duplicates_dropped,
        imu.fit.1,
        imu.fit_rms_ms,
        imu.tags_used,
        reference.len(),
        t0.elapsed()
    );
    let specs: Vec<String> = std::env::args().skip(1).collect();
    let specs = if specs.is_empty() {
        vec!["none".to_string(), "butter:2:10".to_string()]
    } else {
        specs
    };
    // NHC=1: with the non-holonomic constraint, its mounting from a
    // calibration pass on the same GNSS without it.
    let nhc = std::env::var("NHC").is_ok_and(|v| v == "1");
    for spec in specs {
        let mut cfg = IntegratorConfig {
            prefilter: PrefilterSpec::parse(&spec)?,
            ..drive0708::recommended_config()
        };
        // MODEL=15|18|21: the error model; ZUPT=1: zero-velocity updates.
        if let Some(m) = std::env::var("MODEL")
            .ok()
            .and_then(|m| m.parse().ok())
            .and_then(kestrel::nav::integrator::ModelKind::from_states)
        {
            cfg.model = m;
        }
        if std::env::var("ZUPT").is_ok_and(|v| v == "1") {
            cfg.zupt.enabled = true;
        }
        // ZARU=1: zero angular-rate updates at the stops.
        if std::env::var("ZARU").is_ok_and(|v| v == "1") {
            cfg.zaru.enabled = true;
        }
        let run =
            |imu: &[kestrel::nav::imu::ImuSample],
             gnss: &[kestrel::nav::integrator::GnssFix],
             cfg: &IntegratorConfig|
             -> Result<kestrel::nav::integrator::Solution, Box<dyn std::error::Error>> {
                if !nhc {
                    return Ok(run(imu, gnss, cfg)?);
                }
                let mut c = cfg.clone();
                c.nhc.enabled = true;
                if let Some((m, _)) = kestrel::nav::constraints::calibrate_mounting(imu, gnss, &c)?
                {
                    c.nhc.mounting = m;
                }
                Ok(run(imu, gnss, &c)?)
            };
        let spec = if nhc { format!("{spec}+nhc") } else { spec };
        let t = Instant::now();
        let sol = run(&imu.samples, &reference, &cfg)?;
        let all = stats(&errors_at(&sol.records, &reference));
        println!(
            "[{spec}] all RTK epochs: rms E/N/U {:.3}/{:.3}/{:.3} m, max_h {:.3} m, {} updates, heading at {:?}, {:.2?}",
            all.rms[0],
            all.rms[1],
            all.rms[2],
            all.max_h,
            sol.gnss_updates,
            sol.heading_set_at.map(|x| x - reference[0].t),
            t.elapsed()
        );
        let paper = decimate_with_noise(&reference, 12, 2.0, 1);
        let sol = run(&imu.samples, &paper, &cfg)?;
        let s = stats(&errors_at(&sol.records, &reference));
        let sm = run(
            &imu.samples,
            &paper,
            &IntegratorConfig {
                smooth: true,
                ..cfg.clone()
            },
        )?;
        let ss = stats(&errors_at(&sm.smoothed, &reference));
        println!(
            "[{spec}] paper protocol smoothed: rms E/N/U {:.3}/{:.3}/{:.3} m",
            ss.rms[0], ss.rms[1], ss.rms[2]
        );
        println!(
            "[{spec}] paper protocol: rms E/N/U {:.3}/{:.3}/{:.3} m (max {:.2}/{:.2}/{:.2})",
            s.rms[0], s.rms[1], s.rms[2], s.max[0], s.max[1], s.max[2]
        );
        let w = outage_windows(
            reference[0].t,
            reference.last().map(|r| r.t).unwrap_or(0.0),
            40.0,
            15.0,
            30.0,
        );
        let out = remove_windows(&reference, &w);
        let sol = run(&imu.samples, &out, &cfg)?;
        let d = outage_drift(&errors_at(&sol.records, &reference), &w);
        let smoothed = run(
            &imu.samples,
            &out,
            &IntegratorConfig {
                smooth: true,
                ..cfg.clone()
            },
        )?;
        let ds = outage_drift(&errors_at(&smoothed.smoothed, &reference), &w);
        let rms = |d: &[(f64, f64)]| {
            (d.iter().map(|x| x.0 * x.0).sum::<f64>() / d.len().max(1) as f64).sqrt()
        };
        println!(
            "[{spec}] outage protocol smoothed: RMS of max drift h {:.2} m (forward {:.2} m), {} nodes",
            rms(&ds),
            rms(&d),
            smoothed.smoothed.len()
        );
        let rms_h = (d.iter().map(|x| x.0 * x.0).sum::<f64>() / d.len() as f64).sqrt();
        let rms_v = (d.iter().map(|x| x.1 * x.1).sum::<f64>() / d.len() as f64).sqrt();
        println!(
            "[{spec}] outage protocol: {} outages, RMS of max drift h {:.2} m, v {:.2} m; per outage h: {:?}",
            d.len(),
            rms_h,
            rms_v,
            d.iter()
                .map(|x| (x.0 * 10.0).round() / 10.0)
                .collect::<Vec<_>>()
        );
    }
    Ok(())
}
