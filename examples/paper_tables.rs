//! The source paper's Table 1 and Table 2 as seeded Monte Carlo studies.
//!
//! Run: `cargo run --release --example paper_tables [-- RUNS PREFILTER]`
use std::time::Instant;

use kestrel::signal::PrefilterSpec;
use kestrel::sim::experiments::{PAPER_TABLE1, PAPER_TABLE2, compare};
use kestrel::sim::scenario::Scenario;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().collect();
    let runs: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(20);
    let spec = PrefilterSpec::parse(args.get(2).map(String::as_str).unwrap_or("butter:2:10"))?;
    for (name, paper) in [("paper-uav", PAPER_TABLE1), ("paper-vehicle", PAPER_TABLE2)] {
        let s = Scenario::built_in(name)?;
        let t = Instant::now();
        let c = compare(&s, &spec, runs, 1, None)?;
        println!("{name}: {runs} runs x 2 in {:.2?}", t.elapsed());
        let imp = c.improvement_pct();
        for (i, axis) in ["E", "N", "U"].iter().enumerate() {
            println!(
                "  {axis}: none {:.3} +- {:.3} m, {spec} {:.3} +- {:.3} m ({:+.1} %)   paper {:.3} -> {:.3}",
                c.without.rms.mean[i],
                c.without.rms.ci95[i],
                c.with.rms.mean[i],
                c.with.rms.ci95[i],
                imp[i],
                paper[i].0,
                paper[i].1
            );
        }
        if !c.without.avg_nees.is_empty() {
            println!(
                "  NEES (6 dof): mean {:.2}, {:.0} % of epochs inside [{:.2}, {:.2}]",
                c.without.mean_nees(),
                100.0 * c.without.nees_inside_fraction(),
                c.without.nees_bounds.0,
                c.without.nees_bounds.1
            );
        }
    }
    Ok(())
}
