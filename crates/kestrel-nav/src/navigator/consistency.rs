//! Filter consistency during a run: windowed NIS and the fraction of GNSS
//! residuals outside the filter's own 3-sigma innovation bound.
//!
//! # Symbols
//! - `y_k`, `S_k`: innovation (GNSS minus INS at the antenna) and its
//!   covariance `H P H^T + R` at GNSS update `k`; `m_k` its dimension.
//! - `NIS_k = y_k^T S_k^-1 y_k`, chi-square with `m_k` degrees of freedom
//!   when the filter is consistent (Bar-Shalom, Li & Kirubarajan,
//!   *Estimation with Applications to Tracking and Navigation*, 2001,
//!   sec. 5.4.2).
//! - Window: `W` consecutive accepted updates (non-overlapping). Its NIS sum
//!   is chi-square with `sum m_k` degrees of freedom; a window whose sum
//!   exceeds the quantile of [`ConsistencyConfig::window_probability`] and
//!   whose NIS per degree of freedom exceeds
//!   [`ConsistencyConfig::min_window_factor`] is *over-confident* (the filter
//!   claims more than the GNSS residuals show).
//! - Outside: an update any of whose horizontal innovation components
//!   exceeds `3 sqrt(S_ii)` (0.54 % of epochs for a consistent filter).
//!
//! Only updates while the heading is known count: before, the horizontal
//! solution is knowingly wrong and its covariance says so by other means.
//!
//! GNSS errors are correlated in time (multipath, RTK float/fix changes), so
//! a consistent filter on real data flags more windows than the chi-square
//! false-alarm rate; the limits below were set on the bundled recordings
//! and the simulated platforms (see [`ConsistencyConfig::default`]).

use kestrel_estimate::diagnostics::chi2_quantile;

/// Limits of the consistency monitor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ConsistencyConfig {
    /// Accepted GNSS updates per window (default 20).
    pub window: usize,
    /// Chi-square probability of a window's NIS sum above which the window
    /// is over-confident (default 0.999)...
    pub window_probability: f64,
    /// ... when its NIS per degree of freedom also exceeds this (default 2:
    /// the reported sigmas understate the residuals by more than 1.4x;
    /// time-correlated GNSS errors make the chi-square bound alone too
    /// tight for real recordings).
    pub min_window_factor: f64,
    /// Fraction of over-confident windows above which the run is reported
    /// inconsistent (default 0.2).
    pub max_flagged_fraction: f64,
    /// Fraction of updates outside the 3-sigma innovation bound above which
    /// the run is reported inconsistent (default 0.05).
    pub max_outside_fraction: f64,
    /// Consecutive over-confident windows reported as a divergence, once per
    /// episode, at the time it is seen (default 5).
    pub diverging_windows: usize,
}

impl Default for ConsistencyConfig {
    fn default() -> Self {
        Self {
            window: 20,
            window_probability: 0.999,
            min_window_factor: 2.0,
            max_flagged_fraction: 0.2,
            max_outside_fraction: 0.05,
            diverging_windows: 5,
        }
    }
}

/// The consistency statistics of a run (all over updates with the heading
/// known).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Consistency {
    /// Updates counted.
    pub updates: usize,
    /// Mean NIS per degree of freedom (1 for a consistent filter).
    pub nis_per_dof: f64,
    /// Complete windows.
    pub windows: usize,
    /// Over-confident windows.
    pub windows_over: usize,
    /// Fraction of updates with a horizontal innovation outside 3 sigma.
    pub outside_3sigma: f64,
    /// The largest window NIS per degree of freedom and its end time (s).
    pub worst_window: Option<(f64, f64)>,
    /// The factor on the GNSS sigmas at the end (1 unless
    /// `adaptive_gnss_sigma` is on).
    pub gnss_sigma_factor: f64,
}

/// The running monitor.
#[derive(Debug, Clone)]
pub(crate) struct Monitor {
    cfg: ConsistencyConfig,
    nis_sum: f64,
    dof_sum: f64,
    win: (usize, f64, f64),
    /// The window bound for the last degrees of freedom `(d, bound)`: the
    /// windows of one run have the same `d`, and the quantile is iterative.
    bound: Option<(f64, f64)>,
    run_over: usize,
    outside: usize,
    stats: Consistency,
}

impl Monitor {
    pub(crate) fn new(cfg: ConsistencyConfig) -> Self {
        Self {
            cfg,
            nis_sum: 0.0,
            dof_sum: 0.0,
            win: (0, 0.0, 0.0),
            bound: None,
            run_over: 0,
            outside: 0,
            stats: Consistency::default(),
        }
    }

    /// `chi2_quantile(window_probability, d)`, remembered for the last `d`.
    fn window_bound(&mut self, d: f64) -> f64 {
        match self.bound {
            Some((d0, b)) if d0.to_bits() == d.to_bits() => b,
            _ => {
                let b = chi2_quantile(self.cfg.window_probability, d);
                self.bound = Some((d, b));
                b
            }
        }
    }

    /// Count an accepted update at `t` of dimension `dof`; returns a
    /// warning when a divergence episode starts here.
    pub(crate) fn push(&mut self, t: f64, nis: f64, dof: usize, outside: bool) -> Option<String> {
        if !nis.is_finite() || dof == 0 {
            return None;
        }
        self.stats.updates += 1;
        self.nis_sum += nis;
        self.dof_sum += dof as f64;
        self.outside += usize::from(outside);
        self.win.0 += 1;
        self.win.1 += nis;
        self.win.2 += dof as f64;
        if self.win.0 < self.cfg.window.max(1) {
            return None;
        }
        let (_, s, d) = std::mem::replace(&mut self.win, (0, 0.0, 0.0));
        self.stats.windows += 1;
        let per_dof = s / d;
        if self.stats.worst_window.is_none_or(|(w, _)| per_dof > w) {
            self.stats.worst_window = Some((per_dof, t));
        }
        if per_dof <= self.cfg.min_window_factor || s <= self.window_bound(d) {
            self.run_over = 0;
            return None;
        }
        self.stats.windows_over += 1;
        self.run_over += 1;
        (self.run_over == self.cfg.diverging_windows).then(|| {
            format!(
                "consistency: {} consecutive windows of {} GNSS updates with NIS above the {} chi-square bound (now {per_dof:.1} per degree of freedom, 1 expected): the filter is over-confident or diverging; check the noise (imu noise, gnss sigma scaling) and the time offset",
                self.run_over, self.cfg.window, self.cfg.window_probability
            )
        })
    }

    /// The statistics so far.
    pub(crate) fn stats(&self) -> Consistency {
        let mut s = self.stats;
        s.gnss_sigma_factor = 1.0;
        if self.dof_sum > 0.0 {
            s.nis_per_dof = self.nis_sum / self.dof_sum;
        }
        if s.updates > 0 {
            s.outside_3sigma = self.outside as f64 / s.updates as f64;
        }
        s
    }

    /// The end-of-run warning, if the run was inconsistent.
    pub(crate) fn final_warning(&self) -> Option<String> {
        let s = self.stats();
        if s.windows == 0 {
            return None;
        }
        let flagged = s.windows_over as f64 / s.windows as f64;
        let bad_windows = flagged > self.cfg.max_flagged_fraction;
        let bad_outside = s.outside_3sigma > self.cfg.max_outside_fraction;
        (bad_windows || bad_outside).then(|| {
            format!(
                "consistency: the reported sigmas understate the error: {:.1} % of GNSS residuals outside the filter's 3-sigma bound (limit {:.0} %, 0.5 % expected), {} of {} windows over-confident (limit {:.0} %), mean NIS {:.1} per degree of freedom (1 expected)",
                s.outside_3sigma * 100.0,
                self.cfg.max_outside_fraction * 100.0,
                s.windows_over,
                s.windows,
                self.cfg.max_flagged_fraction * 100.0,
                s.nis_per_dof
            )
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn consistent_nis_is_quiet_and_inflated_nis_is_named() {
        // NIS equal to its mean (3 per 3-dof update): never flagged.
        let mut m = Monitor::new(ConsistencyConfig::default());
        for k in 0..200 {
            assert!(m.push(k as f64, 3.0, 3, false).is_none());
        }
        let s = m.stats();
        assert_eq!((s.updates, s.windows, s.windows_over), (200, 10, 0));
        assert!((s.nis_per_dof - 1.0).abs() < 1e-12);
        assert!(m.final_warning().is_none());
        // Four times the NIS: every window flagged, one divergence warning
        // at the fifth window, and the final warning.
        let mut m = Monitor::new(ConsistencyConfig::default());
        let warned: Vec<usize> = (0..200)
            .filter(|k| m.push(*k as f64, 12.0, 3, *k % 10 == 0).is_some())
            .collect();
        assert_eq!(warned, vec![99]);
        let s = m.stats();
        assert_eq!(s.windows_over, 10);
        assert!((s.outside_3sigma - 0.1).abs() < 1e-12);
        assert!(m.final_warning().is_some_and(|w| w.contains("10 of 10")));
        // 1.9 times the NIS is within the window factor.
        let mut m = Monitor::new(ConsistencyConfig::default());
        for k in 0..200 {
            assert!(m.push(k as f64, 5.7, 3, false).is_none());
        }
        assert_eq!(m.stats().windows_over, 0);
    }
}
