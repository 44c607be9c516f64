//! IMU sample faults: spikes beyond physical limits, samples at the sensor's
//! range (saturation) and stuck channels, found per channel before the
//! prefilter sees the sample.
//!
//! # What is done with a bad sample
//! - *Spike* (`|x|` above the physical limit, or not finite) and *saturated*
//!   (`|x|` at 99.9 % of the set-up's range or more): the value is replaced
//!   by the channel's good value before the last one (the sample just
//!   before a fault is often half in it: loggers' instantaneous samples
//!   become interval means), and the uncertainty the replacement
//!   leaves is added to the filter covariance (below).
//! - *Stuck* (exactly the same value for [`ImuFaultConfig::stuck_s`] or
//!   longer, or [`FAST_STUCK_S`] at a large value): the channel gets its
//!   running mean from before the run of repeats began (a 0.5 s exponential
//!   mean of its good samples: the frozen sample itself carries one instant
//!   of vibration and noise, which integrated for a minute tilts the
//!   attitude by tens of degrees), and the same uncertainty is added for as
//!   long as it stays stuck.
//!
//! # Found late, corrected back
//! A stuck run is recognised only after it has lasted its threshold; the
//! samples before were integrated as they were. At the moment it is found
//! the detector returns what they put into the nominal state beyond the
//! replacement value, per channel: the first integral `d1 = (v - r)(n - 1)
//! dt` (rad or m/s) and the second `d2 = (v - r) dt^2 n (n - 1) / 2` (rad s
//! or m) for `n - 1` integrated samples of value `v` against the replacement
//! `r`. The navigator removes them to first order (attitude, and the
//! velocity error a tilt leaves; velocity and position): 0.1 s at a 16 g
//! rail is 15.7 m/s integrated, which the GNSS alone takes seconds to undo.
//!
//! # Covariance inflation
//! A channel that is bad for `n` consecutive samples of period `dt` leaves
//! an unknown error up to `u` (rad/s or m/s^2) over `n dt`: its integral has
//! standard deviation `u n dt`. Sample `n` adds the increment
//! `u^2 dt^2 (2n - 1)` of that variance (a telescoping sum) along the
//! channel's body axis rotated into the navigation frame, `C e_i e_i^T C^T`,
//! to the attitude block (gyro) or the velocity block (accelerometer) of
//! `P`. `u` is [`ImuFaultConfig::gyro_fault_rate`] /
//! [`ImuFaultConfig::accel_fault`], or for a channel stuck at a value far
//! from where it was the size of that jump, whichever is larger.
//!
//! While a gyro channel is stuck the heading is not trusted: the navigator
//! treats it as unknown and re-sets it from the GNSS course at every fix
//! that gives one.
//!
//! Every kind is counted and named in one warning per kind at the end of the
//! run (count, first time, longest episode), and a stuck episode also warns
//! when it is found.

use crate::imu::ImuSample;
use crate::integrator::ImuFaultConfig;

/// Kinds of sample faults.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Kind {
    Spike,
    Saturated,
    Stuck,
}

#[derive(Debug, Clone, Copy, Default)]
struct Tally {
    samples: usize,
    first_t: Option<f64>,
    longest: usize,
}

/// Per-channel state.
#[derive(Debug, Clone, Copy, Default)]
struct Channel {
    last_good: f64,
    /// The good value before `last_good`: the replacement, since the
    /// sample just before a fault is often half in it (interval means of
    /// instantaneous samples, a filtered output).
    prev_good: f64,
    has_good: bool,
    /// Raw value of the previous sample and how many samples in a row
    /// repeated it exactly.
    prev_raw: f64,
    repeats: usize,
    /// Value before the repeats started (for the stuck jump size).
    before_run: f64,
    /// Consecutive bad samples.
    bad_run: usize,
    /// Whether the current stuck episode was announced.
    announced: bool,
    /// Whether the channel is stuck now.
    stuck_now: bool,
    /// Exponential running mean of the good samples ([`MEAN_TAU_S`]).
    mean: f64,
    /// `mean` just before the current run of repeats began: the
    /// replacement of a stuck channel.
    mean_before: f64,
}

/// Time constant of a channel's running mean (s).
const MEAN_TAU_S: f64 = 0.5;

/// Exact repeats for this long (s) at a large value are a rail or a stuck
/// channel at once: no real sensor repeats a large reading exactly (the
/// quantised repeats of the bundled recordings are at rest, below 1.1 g).
const FAST_STUCK_S: f64 = 0.1;

/// "Large" for [`FAST_STUCK_S`]: accelerometer 3 g (m/s^2), gyro 5 rad/s.
const FAST_STUCK_ACCEL: f64 = 3.0 * 9.80665;
const FAST_STUCK_GYRO: f64 = 5.0;

/// Attitude standard deviation up to which a gyro fault episode grows the
/// covariance as `u n dt` (rad, 20 deg); beyond it it stops growing: the
/// replacement (the channel's mean) is near the truth for a roll or pitch
/// axis of most platforms, the GNSS keeps the tilt observable, and a
/// random walk at the rate reached (0.35 rad^2/s) put the linearised filter
/// past any meaning within seconds (the pitch gyro frozen for 60 s on the
/// simulated vehicle: 1 to 40 km). A stuck heading axis is handed to the
/// turn rate of the direction of travel and the GNSS course instead.
const MAX_GYRO_SIGMA: f64 = 0.35;

/// Velocity standard deviation up to which an accelerometer fault episode
/// grows the covariance as `u n dt` (m/s); beyond it a random walk at the
/// rate reached (the velocity then comes from the fixes alone).
const MAX_ACCEL_SIGMA: f64 = 20.0;

/// A sample after the checks: the cleaned sample and, per channel, the
/// variance increment to add along that body axis (0 where good).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Checked {
    pub(crate) sample: ImuSample,
    /// Variance increments: gyro x, y, z (rad^2), accel x, y, z ((m/s)^2).
    pub(crate) inflation: [f64; 6],
    /// What the samples of a stuck run found only now put into the
    /// integration beyond the replacement, per channel (module docs):
    /// `[d1, d2]`, zero where nothing was found now.
    pub(crate) retro: [[f64; 2]; 6],
}

/// The fault detector of one IMU stream.
#[derive(Debug, Clone)]
pub(crate) struct FaultDetector {
    cfg: ImuFaultConfig,
    ch: [Channel; 6],
    tally: [[Tally; 3]; 2],
    /// Saturation thresholds `0.999 range` (gyro, accel); infinite without
    /// a range. Formed once: a per-sample `0.999 * range` on an absent
    /// range multiplied whatever the `Option` held, a denormal-speed
    /// assist on every channel of every sample.
    saturation: [f64; 2],
}

impl FaultDetector {
    pub(crate) fn new(cfg: ImuFaultConfig) -> Self {
        Self {
            cfg,
            ch: [Channel::default(); 6],
            tally: [[Tally::default(); 3]; 2],
            saturation: [cfg.gyro_range, cfg.accel_range]
                .map(|r| r.map_or(f64::INFINITY, |r| 0.999 * r)),
        }
    }

    /// Check `raw` (period `dt`); warnings found now go to `warnings`.
    pub(crate) fn check(
        &mut self,
        raw: &ImuSample,
        dt: f64,
        warnings: &mut Vec<String>,
    ) -> Checked {
        let mut out = *raw;
        let mut inflation = [0.0; 6];
        let mut retro = [[0.0; 2]; 6];
        let alpha = if dt > 0.0 {
            (dt / MEAN_TAU_S).min(1.0)
        } else {
            0.0
        };
        let stuck_samples = if dt > 0.0 {
            ((self.cfg.stuck_s / dt).ceil() as usize).max(2)
        } else {
            usize::MAX
        };
        let fast_samples = if dt > 0.0 {
            ((FAST_STUCK_S / dt).ceil() as usize).max(2)
        } else {
            usize::MAX
        };
        for c in 0..6 {
            let gyro = c < 3;
            let v = if gyro { raw.gyro[c] } else { raw.accel[c - 3] };
            let (limit, saturation, u0) = if gyro {
                (
                    self.cfg.gyro_limit,
                    self.saturation[0],
                    self.cfg.gyro_fault_rate,
                )
            } else {
                (
                    self.cfg.accel_limit,
                    self.saturation[1],
                    self.cfg.accel_fault,
                )
            };
            let ch = &mut self.ch[c];
            // Exact repeats (for the stuck check) on the raw stream.
            if ch.has_good && v == ch.prev_raw {
                ch.repeats += 1;
            } else {
                ch.before_run = if ch.has_good { ch.prev_raw } else { v };
                ch.mean_before = if ch.has_good { ch.mean } else { v };
                ch.repeats = 0;
                ch.announced = false;
            }
            ch.prev_raw = v;
            let kind = if !v.is_finite() || v.abs() > limit {
                Some(Kind::Spike)
            } else if v.abs() >= saturation {
                // (Finite `v` here: never at an infinite threshold.)
                Some(Kind::Saturated)
            } else if ch.repeats + 1 >= stuck_samples
                || (ch.repeats + 1 >= fast_samples
                    && v.abs()
                        >= if gyro {
                            FAST_STUCK_GYRO
                        } else {
                            FAST_STUCK_ACCEL
                        })
            {
                Some(Kind::Stuck)
            } else {
                None
            };
            let Some(kind) = kind else {
                ch.prev_good = if ch.has_good { ch.last_good } else { v };
                ch.mean = if ch.has_good {
                    ch.mean + alpha * (v - ch.mean)
                } else {
                    v
                };
                ch.last_good = v;
                ch.has_good = true;
                ch.bad_run = 0;
                ch.stuck_now = false;
                continue;
            };
            let replaced = if kind == Kind::Stuck {
                ch.mean_before
            } else if ch.has_good {
                ch.prev_good
            } else {
                0.0
            };
            if gyro {
                out.gyro[c] = replaced;
            } else {
                out.accel[c - 3] = replaced;
            }
            // A stuck episode is found `stuck_samples` late: it counts from
            // its first repeated sample.
            let n_new = if kind == Kind::Stuck && ch.bad_run == 0 {
                // The run's first `repeats` samples were integrated as `v`.
                let n = ch.repeats as f64 + 1.0;
                let e = v - replaced;
                retro[c] = [e * (n - 1.0) * dt, e * dt * dt * n * (n - 1.0) / 2.0];
                ch.repeats + 1
            } else {
                1
            };
            let u = if kind == Kind::Stuck {
                u0.max((v - ch.before_run).abs())
            } else {
                u0
            };
            let n0 = ch.bad_run;
            ch.bad_run += n_new;
            ch.stuck_now = kind == Kind::Stuck;
            let n1 = ch.bad_run;
            // sum over k in (n0, n1] of u^2 dt^2 (2k - 1) = u^2 dt^2 (n1^2 - n0^2),
            // with k capped where u k dt reaches the cap (then, for an
            // accelerometer, a random walk at the rate reached; for a gyro
            // no more growth: see MAX_GYRO_SIGMA).
            let cap = if gyro {
                MAX_GYRO_SIGMA
            } else {
                MAX_ACCEL_SIGMA
            };
            let k_cap = if u * dt > 0.0 {
                (cap / (u * dt)).max(1.0)
            } else {
                1.0
            };
            let sq = |k: usize| {
                let k = k as f64;
                if k <= k_cap {
                    k * k
                } else {
                    k_cap * k_cap
                        + if gyro {
                            0.0
                        } else {
                            (k - k_cap) * (2.0 * k_cap - 1.0)
                        }
                }
            };
            inflation[c] = (u * dt).powi(2) * (sq(n1) - sq(n0));
            let k = kind as usize;
            let t = &mut self.tally[usize::from(!gyro)][k];
            t.samples += n_new;
            t.first_t.get_or_insert(raw.t);
            t.longest = t.longest.max(n1);
            if kind == Kind::Stuck && !ch.announced {
                ch.announced = true;
                warnings.push(format!(
                    "IMU: {} {} stuck at {v} for {:.2} s so far (exactly repeated): its content is not trusted, the covariance grows while it lasts",
                    if gyro { "gyro" } else { "accelerometer" },
                    ["x", "y", "z"][c % 3],
                    n1 as f64 * dt
                ));
            }
        }
        Checked {
            sample: out,
            inflation,
            retro,
        }
    }

    /// Which gyro channels are stuck now.
    pub(crate) fn gyro_stuck(&self) -> [bool; 3] {
        [0, 1, 2].map(|i| self.ch[i].stuck_now)
    }

    /// While channel `c` is stuck, replace it by `v` from now on (a better
    /// stand-in than its mean from before, such as a heading gyro's rate from
    /// the GNSS course); nothing when it is not stuck.
    pub(crate) fn set_stuck_replacement(&mut self, c: usize, v: f64) {
        if let Some(ch) = self.ch.get_mut(c)
            && ch.stuck_now
            && v.is_finite()
        {
            ch.mean_before = v;
        }
    }

    /// One warning per sensor and kind seen, for the end of the run.
    pub(crate) fn summary(&self, dt: f64) -> Vec<(f64, String)> {
        let mut out = Vec::new();
        for (s, name) in ["gyro", "accelerometer"].iter().enumerate() {
            for (k, kind) in ["spike", "saturated", "stuck"].iter().enumerate() {
                let t = &self.tally[s][k];
                let Some(t0) = t.first_t else {
                    continue;
                };
                let what = match k {
                    0 => format!(
                        "beyond the physical limit {} (or not finite)",
                        if s == 0 {
                            format!("{:.0} deg/s", self.cfg.gyro_limit.to_degrees())
                        } else {
                            format!("{:.1} g", self.cfg.accel_limit / 9.80665)
                        }
                    ),
                    1 => "at the sensor range (imu.range_gyro / imu.range_accel)".to_string(),
                    _ => format!(
                        "stuck (exactly repeated for {} s, or {FAST_STUCK_S} s at a large value)",
                        self.cfg.stuck_s
                    ),
                };
                out.push((
                    t0,
                    format!(
                        "IMU: {} {name} channel samples {kind}: {what}; {} (longest run {:.3} s), first here; covariance inflated",
                        t.samples,
                        if k == 2 {
                            "replaced by the channel's running mean from before the run, what they had put into the solution removed"
                        } else {
                            "replaced by the last good value"
                        },
                        t.longest as f64 * dt
                    ),
                ));
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    fn sample(t: f64, g: f64, a: f64) -> ImuSample {
        ImuSample {
            t,
            gyro: Vector3::new(g, 0.001 * t.sin(), 0.002 * t.cos()),
            accel: Vector3::new(a, 0.01 * t.sin(), 9.81 + 0.01 * t.cos()),
        }
    }

    #[test]
    fn spikes_saturation_and_stuck_channels_are_found() {
        let cfg = ImuFaultConfig {
            accel_range: Some(16.0 * 9.80665),
            ..ImuFaultConfig::default()
        };
        let mut d = FaultDetector::new(cfg);
        let mut w = Vec::new();
        let dt = 0.01;
        // Clean samples: nothing flagged.
        for k in 0..100 {
            let t = k as f64 * dt;
            let c = d.check(&sample(t, 0.01 * t.sin(), 0.1 * t.cos()), dt, &mut w);
            assert_eq!(c.inflation, [0.0; 6]);
        }
        // A 1e6 rad/s gyro spike is replaced by the good value before the
        // last one.
        let good = 0.01 * (0.98f64).sin();
        let c = d.check(&sample(1.0, 1e6, 0.1), dt, &mut w);
        assert_eq!(c.sample.gyro[0], good);
        assert!(c.inflation[0] > 0.0);
        // Accelerometer at the rail for 0.5 s: replaced, variance grows as
        // (u n dt)^2.
        let mut total = 0.0;
        for k in 0..50 {
            let c = d.check(
                &sample(1.01 + k as f64 * dt, 0.0, 16.0 * 9.80665),
                dt,
                &mut w,
            );
            assert!(c.sample.accel[0].abs() < 1.0);
            total += c.inflation[3];
        }
        assert!((total - (cfg.accel_fault * 0.5).powi(2)).abs() < 1e-9);
        // A gyro frozen at 0.3 rad/s for 2 s: found after stuck_s, with a
        // warning, and inflated from its first repeated sample on.
        let mut total = 0.0;
        let mut found = Vec::new();
        for k in 0..200 {
            let t = 2.0 + k as f64 * dt;
            let c = d.check(&sample(t, 0.3, 0.1 + 0.01 * t.sin()), dt, &mut w);
            total += c.inflation[0];
            if c.retro[0] != [0.0; 2] {
                found.push((k, c.retro[0], c.sample.gyro[0]));
            }
        }
        assert!(w.iter().any(|m| m.contains("gyro x stuck")), "{w:?}");
        // Found once, after 1 s (sample 99 of the run: 99 integrated as
        // 0.3 rad/s), against the channel's mean `g` before the run (about
        // 0 rad/s: 0.5 s of zeros at the rail above after the sine):
        // d1 = (0.3 - g) 99 dt, d2 = (0.3 - g) dt^2 100 * 99 / 2; the sample
        // itself gets the mean.
        assert_eq!(found.len(), 1, "{found:?}");
        let (k, r, g) = found[0];
        assert_eq!(k, 99);
        assert!(g.abs() < 0.005, "{g}");
        assert!((r[0] - (0.3 - g) * 99.0 * dt).abs() < 1e-12, "{r:?}");
        assert!((r[1] - (0.3 - g) * dt * dt * 4950.0).abs() < 1e-12, "{r:?}");
        // u n dt up to 0.35 rad (n = 70 here), then no more.
        let want = MAX_GYRO_SIGMA;
        assert!(
            (total.sqrt() - want).abs() < 1e-9,
            "{} vs {want}",
            total.sqrt()
        );
        let s = d.summary(dt);
        assert_eq!(s.len(), 3, "{s:?}");
    }

    #[test]
    fn a_rail_without_a_range_is_found_in_a_tenth_of_a_second_and_taken_back() {
        // No range configured: 16 g exactly repeated is stuck after 0.1 s
        // (10 samples); the 9 integrated before are returned to be removed.
        let mut d = FaultDetector::new(ImuFaultConfig::default());
        let mut w = Vec::new();
        let dt = 0.01;
        for k in 0..200 {
            let t = k as f64 * dt;
            d.check(&sample(t, 0.0, 0.2), dt, &mut w);
        }
        let rail = 16.0 * 9.80665;
        let mut found = Vec::new();
        for k in 0..50 {
            let c = d.check(&sample(2.0 + k as f64 * dt, 0.0, rail), dt, &mut w);
            if c.retro[3] != [0.0; 2] {
                found.push((k, c.retro[3]));
            }
            if k >= 9 {
                assert!((c.sample.accel[0] - 0.2).abs() < 1e-9, "{k}");
            }
        }
        assert_eq!(found.len(), 1, "{found:?}");
        let (k, r) = found[0];
        assert_eq!(k, 9);
        let e = rail - 0.2;
        assert!((r[0] - e * 9.0 * dt).abs() < 1e-9, "{r:?}");
        assert!((r[1] - e * dt * dt * 45.0).abs() < 1e-9, "{r:?}");
        assert!(
            w.iter().any(|m| m.contains("accelerometer x stuck")),
            "{w:?}"
        );
    }

    #[test]
    fn a_quantised_channel_at_rest_is_not_stuck() {
        // The walk's accelerometer repeats values for up to 0.3 s at rest.
        let mut d = FaultDetector::new(ImuFaultConfig::default());
        let mut w = Vec::new();
        for k in 0..1000 {
            let t = k as f64 * 0.01;
            let a = ((k / 30) % 2) as f64 * 0.001;
            let c = d.check(&sample(t, 0.0001 * t.sin(), a), 0.01, &mut w);
            assert_eq!(c.inflation[3], 0.0);
        }
        assert!(w.is_empty());
    }
}
