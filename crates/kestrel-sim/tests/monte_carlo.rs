//! Monte Carlo: determinism across thread counts and filter consistency.

use kestrel_signal::PrefilterSpec;
use kestrel_sim::monte_carlo::monte_carlo;
use kestrel_sim::scenario::Scenario;

#[test]
fn same_seed_same_results_with_one_and_two_threads() {
    let s = Scenario::built_in("paper-uav").expect("built-in");
    let clean = s.clean(Some(20.0)).expect("clean");
    let spec = PrefilterSpec::parse("butter:2:10").expect("spec");
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");
    let two = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .expect("pool");
    let a = one
        .install(|| monte_carlo(&s, &clean, &spec, 4, 7, None))
        .expect("runs");
    let b = two
        .install(|| monte_carlo(&s, &clean, &spec, 4, 7, None))
        .expect("runs");
    assert_eq!(a, b);
    // And the data itself is a pure function of the seed.
    let d1 = s.realise(&clean, 99).expect("realise");
    let d2 = two.install(|| s.realise(&clean, 99)).expect("realise");
    assert_eq!(d1.imu, d2.imu);
    assert_eq!(d1.gnss, d2.gnss);
    assert_ne!(d1.imu, s.realise(&clean, 100).expect("realise").imu);
}

/// On paper-vehicle the GPS/INS filter is consistent: the average NEES of the
/// position and velocity errors (6 dof) over 12 runs, averaged over the GNSS
/// epochs, lies inside the two-sided 95 % bounds for 12 runs, and most epochs
/// do individually. (100 runs: see docs/results.md.)
#[test]
fn paper_vehicle_filter_is_consistent() {
    let s = Scenario::built_in("paper-vehicle").expect("built-in");
    let clean = s.clean(None).expect("clean");
    let mc = monte_carlo(&s, &clean, &PrefilterSpec::None, 12, 1, None).expect("runs");
    assert!(mc.avg_nees.len() > 150, "{} GNSS epochs", mc.avg_nees.len());
    let (lo, hi) = mc.nees_bounds;
    let mean = mc.mean_nees();
    assert!(
        lo <= mean && mean <= hi,
        "mean NEES {mean} outside [{lo}, {hi}]"
    );
    assert!(
        mc.nees_inside_fraction() >= 0.8,
        "only {:.0} % of epochs inside",
        100.0 * mc.nees_inside_fraction()
    );
    // The per-axis RMS is at the level of the 2 m GNSS noise or better.
    assert!(mc.rms.mean.iter().all(|v| *v < 2.0), "{:?}", mc.rms.mean);
}
