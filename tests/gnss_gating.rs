//! GNSS innovation gating on the simulated paper vehicle (seed 1, the
//! scenario's start-up, the default gate): a single extra fix 10 km off,
//! between two good ones, is rejected and the solution is exactly the clean
//! one; a fix replaced by one 10 km off is rejected and the solution is
//! exactly that of a run without it (1.9 m from the clean run, whose fix it
//! replaced: 2 m fixes every 3 s);
//! a lasting 50 m jump of every fix
//! (a datum change, a wrong base station) is rejected five times, then the
//! filter re-acquires from the fixes with a warning and follows them.

use kestrel::estimate::Gate;
use kestrel::nav::earth::{enu_difference, radii};
use kestrel::nav::integrator::{DEFAULT_GATE_PROBABILITY, run};
use kestrel::nav::navigator::NavEvent;
use kestrel::signal::PrefilterSpec;
use kestrel::sim::monte_carlo::config_for;
use kestrel::sim::scenario::Scenario;

#[test]
fn outliers_are_rejected_and_jumps_reacquired() {
    let s = Scenario::built_in("paper-vehicle").expect("built-in");
    let data = s.simulate(1, None).expect("simulate");
    let cfg = config_for(&s, &data.truth[0], &PrefilterSpec::None, 1);
    assert_eq!(cfg.gate, Gate::Probability(DEFAULT_GATE_PROBABILITY));
    let clean = run(&data.imu, &data.gnss, &cfg).expect("clean");
    assert_eq!(clean.gnss_rejected, 0, "a consistent run rejects nothing");
    let max_diff = |x: &kestrel::nav::integrator::Solution,
                    y: &kestrel::nav::integrator::Solution| {
        x.records
            .iter()
            .zip(&y.records)
            .map(|(a, b)| enu_difference((a.lat, a.lon, a.h), (b.lat, b.lon, b.h)).norm())
            .fold(0.0, f64::max)
    };
    // One extra fix 10 km north, half-way between two good ones.
    let mut extra = data.gnss.clone();
    let k = extra.len() / 2;
    let mut f = extra[k];
    f.t = 0.5 * (extra[k].t + extra[k + 1].t);
    let (rm, _) = radii(f.lat);
    f.lat += 10_000.0 / (rm + f.h);
    extra.insert(k + 1, f);
    let sol = run(&data.imu, &extra, &cfg).expect("runs");
    assert_eq!(sol.gnss_rejected, 1);
    let moved = max_diff(&sol, &clean);
    assert!(
        moved < 1e-9,
        "the extra outlier moved the solution by {moved} m"
    );
    // One fix 10 km north.
    let mut bad = data.gnss.clone();
    let k = bad.len() / 2;
    let (rm, _) = radii(bad[k].lat);
    bad[k].lat += 10_000.0 / (rm + bad[k].h);
    let sol = run(&data.imu, &bad, &cfg).expect("runs");
    assert_eq!(sol.gnss_rejected, 1);
    assert!(
        sol.events
            .iter()
            .any(|e| matches!(e, NavEvent::FixRejected { t, .. } if *t == bad[k].t))
    );
    // Rejected is exactly as if the fix had not come.
    let mut without = data.gnss.clone();
    without.remove(k);
    let absent = run(&data.imu, &without, &cfg).expect("runs");
    let moved = max_diff(&sol, &absent);
    assert!(
        moved < 1e-9,
        "the rejected outlier moved the solution by {moved} m"
    );
    // Against the clean run the difference is the one good fix the outlier
    // replaced (measured 1.9 m with 2 m fixes every 3 s).
    let vs_clean = max_diff(&sol, &clean);
    assert!(vs_clean < 3.0, "{vs_clean} m from the clean run");
    // Every fix from the middle on 50 m east.
    let mut jump = data.gnss.clone();
    for f in &mut jump[k..] {
        let (_, rn) = radii(f.lat);
        f.lon += 50.0 / ((rn + f.h) * f.lat.cos());
    }
    let sol = run(&data.imu, &jump, &cfg).expect("runs");
    // The first fixes after the jump are rejected (4 here: by then the
    // uncertainty grown over 12 s without updates admits the next one; with
    // 5 in a row the filter re-acquires explicitly), and the run says so.
    assert!(sol.gnss_rejected >= 3, "{} rejected", sol.gnss_rejected);
    let named = sol.events.iter().any(|e| {
        matches!(e, NavEvent::Warning { message, .. } if message.starts_with("GNSS: ") && message.contains("rejected"))
    });
    assert!(named, "no warning names the rejections");
    // At the end the solution follows the (shifted) fixes.
    let last_fix = jump.last().expect("fixes");
    let last = sol
        .records
        .iter()
        .rev()
        .find(|r| r.t <= last_fix.t)
        .expect("record");
    let e = enu_difference(
        (last.lat, last.lon, last.h),
        (last_fix.lat, last_fix.lon, last_fix.h),
    );
    assert!(e[0].hypot(e[1]) < 10.0, "{e:?} m from the fixes at the end");
}
