//! The motion constraints in simulation, Monte Carlo with 95 % confidence
//! intervals (`kestrel_sim::constraint_study`; `kestrel report` writes the
//! same tables and the outage-drift plot into docs/results.md):
//!
//! - `paper-vehicle` (GNSS every 3 s with 2 m noise, and the 15 s off /
//!   30 s on outage protocol on it): none, NHC, ZUPT, NHC + ZUPT;
//! - `pedestrian` (its 4 Hz RTK degraded to 3 s + 2 m, outages on that), as
//!   built in (it never stops after its first 10 s) and with three 10 s
//!   stops: none and ZUPT. No NHC: the device is hand-held, its body axes
//!   are not the direction of walking (the walker side-steps and turns the
//!   device), so the constraint's assumption does not hold;
//! - the NHC where its assumption is wrong: a skid and a crab inserted into
//!   the paper vehicle's drive, the maximum horizontal error over the slide
//!   and the 30 s after it against the run without constraints, with the
//!   slip monitor and without.
//!
//! `cargo run --release --example constraints_study [RUNS] [SLIDE_RUNS]`
//! (defaults 30 and 30; seeds 1..=RUNS). Progress on stderr.

use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Instant;

use kestrel::sim::constraint_study::{
    ConstraintSet, constraint_study, constraint_table_md, paper_vehicle_with_slide,
    pedestrian_with_stops, slide_study, slide_table_md, study_slides,
};
use kestrel::sim::experiments::GnssProtocol;
use kestrel::sim::scenario::Scenario;

/// A progress line on stderr: `label: done / total`.
fn progress(label: &str, total: usize) -> impl Fn() + Sync + '_ {
    let done = AtomicUsize::new(0);
    move || {
        let d = done.fetch_add(1, Ordering::Relaxed) + 1;
        eprint!("\r{label}: {d} / {total} seeds   ");
        if d == total {
            eprintln!();
        }
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let arg = |i: usize, default: usize| -> Result<usize, Box<dyn std::error::Error>> {
        Ok(std::env::args()
            .nth(i)
            .map(|s| s.parse())
            .transpose()?
            .unwrap_or(default))
    };
    let (runs, slide_runs) = (arg(1, 30)?, arg(2, 30)?);
    let t = Instant::now();
    let proto = GnssProtocol {
        interval_s: 3.0,
        sigma_m: 2.0,
    };
    let vehicle = Scenario::built_in("paper-vehicle")?;
    let all = [
        ConstraintSet::NONE,
        ConstraintSet::NHC,
        ConstraintSet::ZUPT,
        ConstraintSet::BOTH,
        ConstraintSet::ALL,
    ];
    let rows = constraint_study(
        &vehicle,
        &all,
        None,
        runs,
        1,
        Some(&progress("paper-vehicle", runs)),
    )?;
    println!("### `paper-vehicle` ({runs} runs, seeds 1-{runs})\n");
    println!("{}", constraint_table_md(&rows));
    let walk = [
        ConstraintSet::NONE,
        ConstraintSet::ZUPT,
        ConstraintSet::ZUPT_ZARU,
    ];
    for s in [Scenario::built_in("pedestrian")?, pedestrian_with_stops()?] {
        let label = s.name.clone();
        let rows = constraint_study(
            &s,
            &walk,
            Some(proto),
            runs,
            1,
            Some(&progress(&label, runs)),
        )?;
        println!("### `{label}` ({runs} runs, seeds 1-{runs}; no NHC: hand-held)\n");
        println!("{}", constraint_table_md(&rows));
    }
    let mut slides = Vec::new();
    for (label, seg) in study_slides() {
        let (s, from, to) = paper_vehicle_with_slide(seg)?;
        let r = slide_study(
            &s,
            (from, to),
            slide_runs,
            1,
            Some(&progress(label, slide_runs)),
        )?;
        let named = r
            .iter()
            .filter(|x| x.named_at.is_some_and(|t| t >= from && t <= to))
            .count();
        let rejected = r.iter().map(|x| x.rejected).sum::<usize>() as f64 / r.len() as f64;
        slides.push((label, r, named, rejected, (from, to)));
    }
    println!(
        "### The NHC where it does not hold: `paper-vehicle` with a slide ({slide_runs} runs, seeds 1-{slide_runs})\n"
    );
    let table: Vec<(&str, Vec<_>)> = slides.iter().map(|s| (s.0, s.1.clone())).collect();
    println!("{}", slide_table_md(&table));
    for (label, _, named, rejected, (from, to)) in &slides {
        println!(
            "- {label} ({from:.0}-{to:.0} s): named (`nhc:` warning) within the slide in {named} of {slide_runs} runs; {rejected:.0} updates rejected per run (3 s + 2 m)"
        );
    }
    eprintln!("{:.0} s", t.elapsed().as_secs_f64());
    Ok(())
}
