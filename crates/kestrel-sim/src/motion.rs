//! Trajectories from a motion definition: a start state and a list of
//! segments, in the spirit of gnss-ins-sim's motion commands.
//!
//! Kinematics: the vehicle moves along its body forward axis (no sideslip or
//! angle of attack) with speed `s`, heading `psi` (clockwise from north),
//! pitch `theta` and roll `phi`; `v_n = s [sin psi cos theta, cos psi cos theta, sin theta]`,
//! `C_b^n = R_z(-psi) R_x(theta) R_y(phi)` (kestrel-nav's convention). Each
//! segment commands constant rates of `s, psi, theta, phi`; position is
//! integrated with RK4 on the WGS-84 ellipsoid at four sub-steps per sample.
//!
//! The one exception to "no sideslip" is [`Segment::Skid`]: for its length
//! the velocity gains a component `v_r` along the body right axis,
//! `v_n = s C e_y + v_r C e_x`, with `v_r` a smooth profile of the time in
//! the segment (zero, with zero rate, at both ends), so a vehicle sliding on
//! ice or a crabbing rover violates the non-holonomic constraint by a known
//! amount while its IMU output stays continuous.

use kestrel_nav::attitude::{dcm_from_euler, quat_from_euler};
use kestrel_nav::earth::radii;
use kestrel_nav::mechanization::NavState;
use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::SimError;

/// The initial state of a motion definition (datasheet-friendly units).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Start {
    /// Latitude (deg).
    pub lat_deg: f64,
    /// Longitude (deg).
    pub lon_deg: f64,
    /// Ellipsoidal height (m).
    pub h: f64,
    /// Speed along the body forward axis (m/s).
    #[serde(default)]
    pub speed: f64,
    /// Heading, clockwise from north (deg).
    #[serde(default)]
    pub heading_deg: f64,
    /// Pitch (deg).
    #[serde(default)]
    pub pitch_deg: f64,
    /// Roll (deg).
    #[serde(default)]
    pub roll_deg: f64,
}

/// One motion segment.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Segment {
    /// Keep speed and attitude.
    Hold {
        /// Length (s).
        duration: f64,
    },
    /// Change speed at a constant rate.
    Accelerate {
        /// Length (s).
        duration: f64,
        /// Longitudinal acceleration (m/s^2).
        accel: f64,
    },
    /// Turn at a constant heading rate.
    Turn {
        /// Length (s).
        duration: f64,
        /// Heading rate (deg/s, positive clockwise seen from above).
        rate_deg_s: f64,
    },
    /// Pitch up or down at a constant rate (climb, dive, or the end of one).
    Climb {
        /// Length (s).
        duration: f64,
        /// Pitch rate (deg/s).
        pitch_rate_deg_s: f64,
    },
    /// Roll at a constant rate.
    Bank {
        /// Length (s).
        duration: f64,
        /// Roll rate (deg/s).
        roll_rate_deg_s: f64,
    },
    /// Reach a speed with a given acceleration magnitude.
    ReachSpeed {
        /// Target speed (m/s).
        speed: f64,
        /// Acceleration magnitude (m/s^2, > 0).
        accel: f64,
    },
    /// Slide sideways: for `duration` s the velocity gains a component along
    /// the body right axis that rises to `lateral_speed` over `ramp_s`
    /// (raised cosine), stays there and falls back to zero over the last
    /// `ramp_s` (peak lateral acceleration `pi lateral_speed / (2 ramp_s)`);
    /// the forward speed is kept and the heading turns at `rate_deg_s` (a
    /// drifting car yaws while it slides; default 0). The body-frame lateral
    /// velocity is what the non-holonomic constraint says is zero.
    ///
    /// ```json
    /// { "kind": "skid", "duration": 8.0, "lateral_speed": 3.0, "ramp_s": 2.0 }
    /// ```
    Skid {
        /// Length (s).
        duration: f64,
        /// Lateral velocity in the body frame at the plateau (m/s, positive
        /// to the right).
        lateral_speed: f64,
        /// Length of each of the two ramps (s, > 0, at most half the
        /// duration; default 1).
        #[serde(default = "default_ramp_s")]
        ramp_s: f64,
        /// Heading rate during the slide (deg/s, positive clockwise seen
        /// from above; default 0).
        #[serde(default)]
        rate_deg_s: f64,
    },
    /// Reach an attitude in a given time (angles not given stay).
    ReachAttitude {
        /// Length (s).
        duration: f64,
        /// Target roll (deg).
        #[serde(default)]
        roll_deg: Option<f64>,
        /// Target pitch (deg).
        #[serde(default)]
        pitch_deg: Option<f64>,
        /// Target heading (deg).
        #[serde(default)]
        heading_deg: Option<f64>,
    },
}

fn default_ramp_s() -> f64 {
    1.0
}

/// A motion definition.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Motion {
    /// Initial state.
    pub start: Start,
    /// Segments, in order.
    pub segments: Vec<Segment>,
}

#[derive(Debug, Clone, Copy)]
struct Kin {
    lat: f64,
    lon: f64,
    h: f64,
    s: f64,
    psi: f64,
    theta: f64,
    phi: f64,
    /// Velocity along the body right axis (m/s; non-zero only in a skid).
    side: f64,
}

impl Kin {
    fn from_start(st: &Start) -> Self {
        Kin {
            lat: st.lat_deg.to_radians(),
            lon: st.lon_deg.to_radians(),
            h: st.h,
            s: st.speed,
            psi: st.heading_deg.to_radians(),
            theta: st.pitch_deg.to_radians(),
            phi: st.roll_deg.to_radians(),
            side: 0.0,
        }
    }

    fn vel(&self) -> Vector3<f64> {
        let fwd = Vector3::new(
            self.psi.sin() * self.theta.cos(),
            self.psi.cos() * self.theta.cos(),
            self.theta.sin(),
        ) * self.s;
        if self.side == 0.0 {
            return fwd;
        }
        // The body right axis in ENU: the first column of C_b^n.
        let right = dcm_from_euler(self.phi, self.theta, self.psi)
            .column(0)
            .into_owned();
        fwd + right * self.side
    }

    fn nav(&self, t: f64) -> NavState {
        NavState {
            t,
            lat: self.lat,
            lon: self.lon,
            h: self.h,
            vel: self.vel(),
            q_nb: quat_from_euler(self.phi, self.theta, self.psi),
        }
    }
}

/// The lateral body velocity of a segment as a function of the time in it
/// (zero except in a skid).
#[derive(Debug, Clone, Copy, PartialEq)]
enum Side {
    None,
    /// Plateau speed, ramp length and segment length (s).
    Skid {
        speed: f64,
        ramp: f64,
        len: f64,
    },
}

impl Side {
    fn at(&self, tau: f64) -> f64 {
        match *self {
            Side::None => 0.0,
            Side::Skid { speed, ramp, len } => {
                let edge = tau.min(len - tau).clamp(0.0, ramp);
                speed * 0.5 * (1.0 - (std::f64::consts::PI * edge / ramp).cos())
            }
        }
    }
}

/// Commanded rates `(s', psi', theta', phi')` of a segment and its length,
/// and its lateral velocity profile.
fn rates(seg: &Segment, k: &Kin) -> Result<(f64, [f64; 4], Side), SimError> {
    let bad = |what: &str| Err(SimError::Motion(what.to_string()));
    let check = |d: f64| -> Result<f64, SimError> {
        if d.is_finite() && d > 0.0 {
            Ok(d)
        } else {
            Err(SimError::Motion(format!(
                "segment duration {d} s must be > 0"
            )))
        }
    };
    let (len, r) = match *seg {
        Segment::Hold { duration } => (check(duration)?, [0.0; 4]),
        Segment::Accelerate { duration, accel } => (check(duration)?, [accel, 0.0, 0.0, 0.0]),
        Segment::Turn {
            duration,
            rate_deg_s,
        } => (check(duration)?, [0.0, rate_deg_s.to_radians(), 0.0, 0.0]),
        Segment::Climb {
            duration,
            pitch_rate_deg_s,
        } => (
            check(duration)?,
            [0.0, 0.0, pitch_rate_deg_s.to_radians(), 0.0],
        ),
        Segment::Bank {
            duration,
            roll_rate_deg_s,
        } => (
            check(duration)?,
            [0.0, 0.0, 0.0, roll_rate_deg_s.to_radians()],
        ),
        Segment::ReachSpeed { speed, accel } => {
            if !(accel > 0.0) || speed < 0.0 {
                return bad("reach_speed needs accel > 0 and speed >= 0");
            }
            let d = (speed - k.s).abs() / accel;
            if d == 0.0 {
                return Ok((0.0, [0.0; 4], Side::None));
            }
            (d, [(speed - k.s).signum() * accel, 0.0, 0.0, 0.0])
        }
        Segment::ReachAttitude {
            duration,
            roll_deg,
            pitch_deg,
            heading_deg,
        } => {
            let d = check(duration)?;
            let wrap = |a: f64| {
                (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
            };
            let dpsi = heading_deg.map_or(0.0, |h| wrap(h.to_radians() - k.psi));
            let dth = pitch_deg.map_or(0.0, |p| p.to_radians() - k.theta);
            let dph = roll_deg.map_or(0.0, |r| r.to_radians() - k.phi);
            (d, [0.0, dpsi / d, dth / d, dph / d])
        }
        Segment::Skid {
            duration,
            lateral_speed,
            ramp_s,
            rate_deg_s,
        } => {
            let d = check(duration)?;
            if !(ramp_s > 0.0 && ramp_s <= d / 2.0) {
                return Err(SimError::Motion(format!(
                    "skid ramp_s {ramp_s} s must be > 0 and at most half the duration ({d} s)"
                )));
            }
            if !(lateral_speed.is_finite() && rate_deg_s.is_finite()) {
                return bad("skid lateral_speed and rate_deg_s must be finite");
            }
            let side = Side::Skid {
                speed: lateral_speed,
                ramp: ramp_s,
                len: d,
            };
            return Ok((d, [0.0, rate_deg_s.to_radians(), 0.0, 0.0], side));
        }
    };
    Ok((len, r, Side::None))
}

fn deriv(k: &Kin, r: &[f64; 4]) -> [f64; 7] {
    let (rm, rn) = radii(k.lat);
    let v = k.vel();
    [
        v[1] / (rm + k.h),
        v[0] / ((rn + k.h) * k.lat.cos()),
        v[2],
        r[0],
        r[1],
        r[2],
        r[3],
    ]
}

fn add(k: &Kin, d: &[f64; 7], h: f64) -> Kin {
    Kin {
        lat: k.lat + d[0] * h,
        lon: k.lon + d[1] * h,
        h: k.h + d[2] * h,
        s: k.s + d[3] * h,
        psi: k.psi + d[4] * h,
        theta: k.theta + d[5] * h,
        phi: k.phi + d[6] * h,
        side: k.side,
    }
}

/// One RK4 step of length `h` from `k`, at time `tau` into a segment whose
/// lateral velocity follows `side` (known in closed form, so each stage
/// takes it at its own time rather than integrating it).
fn rk4(k: &Kin, r: &[f64; 4], h: f64, tau: f64, side: &Side) -> Kin {
    let at = |k: Kin, t: f64| Kin {
        side: side.at(t),
        ..k
    };
    let k1 = deriv(&at(*k, tau), r);
    let k2 = deriv(&at(add(k, &k1, h / 2.0), tau + h / 2.0), r);
    let k3 = deriv(&at(add(k, &k2, h / 2.0), tau + h / 2.0), r);
    let k4 = deriv(&at(add(k, &k3, h), tau + h), r);
    let mut d = [0.0; 7];
    for i in 0..7 {
        d[i] = (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]) / 6.0;
    }
    at(add(k, &d, h), tau + h)
}

impl Motion {
    /// The truth trajectory sampled at `rate_hz`, from t = 0 to the end of the
    /// last segment (or `max_duration`, if shorter).
    pub fn generate(
        &self,
        rate_hz: f64,
        max_duration: Option<f64>,
    ) -> Result<Vec<NavState>, SimError> {
        if !(rate_hz > 0.0 && rate_hz.is_finite()) {
            return Err(SimError::Motion(format!("rate {rate_hz} Hz must be > 0")));
        }
        let mut k = Kin::from_start(&self.start);
        if !(k.lat.abs() < 89f64.to_radians()) {
            return Err(SimError::Motion(
                "start latitude must be within +-89 deg".into(),
            ));
        }
        let dt = 1.0 / rate_hz;
        let limit = max_duration.unwrap_or(f64::INFINITY);
        // The kinematic state at each sample time; the navigation states
        // (with their attitude quaternions, the costly part) are formed from
        // them afterwards, in parallel.
        let mut out = vec![(0.0, k)];
        // `k` is the state at time `t_k`, a sample time or a segment boundary.
        let mut t_k = 0.0;
        let mut t_end = 0.0;
        // `tau` is the time into the segment at `k`.
        let step = |k: &Kin, r: &[f64; 4], span: f64, tau: f64, side: &Side| {
            let mut kk = *k;
            for i in 0..4 {
                kk = rk4(&kk, r, span / 4.0, tau + i as f64 * span / 4.0, side);
            }
            kk
        };
        for seg in &self.segments {
            let (len, r, side) = rates(seg, &k)?;
            let t_start = t_end;
            t_end = (t_end + len).min(limit);
            loop {
                let t_s = out.len() as f64 * dt;
                if t_s > t_end + 1e-9 {
                    break;
                }
                k = step(&k, &r, t_s - t_k, t_k - t_start, &side);
                t_k = t_s;
                out.push((t_s, k));
            }
            if t_end > t_k {
                k = step(&k, &r, t_end - t_k, t_k - t_start, &side);
                t_k = t_end;
            }
            // A skid ends at zero lateral velocity (exactly, not to round-off).
            k.side = 0.0;
            if t_end >= limit {
                break;
            }
        }
        if out.len() < 2 {
            return Err(SimError::Motion(
                "the motion is shorter than one sample".into(),
            ));
        }
        use rayon::prelude::*;
        Ok(out.par_iter().map(|(t, k)| k.nav(*t)).collect())
    }

    /// Total length of the motion (s), evaluating `reach_*` segments in order.
    pub fn duration(&self) -> Result<f64, SimError> {
        let mut k = Kin::from_start(&self.start);
        let mut total = 0.0;
        for seg in &self.segments {
            let (len, r, _) = rates(seg, &k)?;
            total += len;
            k.s += r[0] * len;
            k.psi += r[1] * len;
            k.theta += r[2] * len;
            k.phi += r[3] * len;
        }
        Ok(total)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use kestrel_nav::earth::enu_difference;
    use kestrel_nav::mechanization::Strapdown;

    fn drive(skid: Option<Segment>) -> Vec<NavState> {
        let mut segments = vec![Segment::Hold { duration: 5.0 }];
        segments.push(skid.unwrap_or(Segment::Hold { duration: 8.0 }));
        segments.push(Segment::Hold { duration: 5.0 });
        Motion {
            start: Start {
                lat_deg: 30.5,
                lon_deg: 114.3,
                h: 20.0,
                speed: 15.0,
                heading_deg: 45.0,
                pitch_deg: 0.0,
                roll_deg: 0.0,
            },
            segments,
        }
        .generate(100.0, None)
        .expect("valid motion")
    }

    #[test]
    fn skid_parses_with_defaults_and_rejects_bad_ramps() {
        let seg: Segment = serde_json::from_str(
            r#"{ "kind": "skid", "duration": 8.0, "lateral_speed": 3.0, "ramp_s": 2.0 }"#,
        )
        .expect("parses");
        assert_eq!(
            seg,
            Segment::Skid {
                duration: 8.0,
                lateral_speed: 3.0,
                ramp_s: 2.0,
                rate_deg_s: 0.0
            }
        );
        let again: Segment =
            serde_json::from_str(&serde_json::to_string(&seg).expect("serialises"))
                .expect("parses");
        assert_eq!(seg, again);
        let short: Segment =
            serde_json::from_str(r#"{ "kind": "skid", "duration": 4.0, "lateral_speed": -2.0 }"#)
                .expect("parses");
        assert!(
            matches!(short, Segment::Skid { ramp_s, rate_deg_s, .. } if ramp_s == 1.0 && rate_deg_s == 0.0)
        );
        assert!(
            serde_json::from_str::<Segment>(
                r#"{ "kind": "skid", "duration": 4.0, "lateral_speed": 2.0, "slip": 1 }"#
            )
            .is_err()
        );
        let k = Kin::from_start(&Start {
            lat_deg: 0.0,
            lon_deg: 0.0,
            h: 0.0,
            speed: 10.0,
            heading_deg: 0.0,
            pitch_deg: 0.0,
            roll_deg: 0.0,
        });
        for (d, ramp) in [(4.0, 2.5), (4.0, 0.0), (0.0, 1.0), (4.0, f64::NAN)] {
            let seg = Segment::Skid {
                duration: d,
                lateral_speed: 3.0,
                ramp_s: ramp,
                rate_deg_s: 0.0,
            };
            assert!(rates(&seg, &k).is_err(), "{d} s, ramp {ramp} s");
        }
    }

    /// The body-frame lateral velocity follows the profile (zero before and
    /// after, the plateau in the middle), the forward speed is kept, the
    /// slide moves the vehicle `lateral_speed (duration - ramp_s)` to the
    /// right of a drive without it, and the inverse mechanization's IMU
    /// output mechanizes back to the truth.
    #[test]
    fn skid_slides_sideways_by_its_profile() {
        let skid = drive(Some(Segment::Skid {
            duration: 8.0,
            lateral_speed: 3.0,
            ramp_s: 2.0,
            rate_deg_s: 0.0,
        }));
        let plain = drive(None);
        assert_eq!(skid.len(), plain.len());
        let body = |s: &NavState| s.q_nb.inverse() * s.vel;
        let mut peak: f64 = 0.0;
        for s in &skid {
            let vb = body(s);
            assert!((vb[1] - 15.0).abs() < 1e-9, "forward {vb:?} at {}", s.t);
            assert!(vb[2].abs() < 1e-9, "up {vb:?} at {}", s.t);
            if s.t <= 5.0 || s.t >= 13.0 {
                assert!(vb[0].abs() < 1e-9, "lateral {vb:?} at {}", s.t);
            }
            if (7.0..=11.0).contains(&s.t) {
                assert!((vb[0] - 3.0).abs() < 1e-9, "plateau {vb:?} at {}", s.t);
            }
            peak = peak.max(vb[0]);
        }
        assert!((peak - 3.0).abs() < 1e-9);
        let (a, b) = (
            skid.last().expect("samples"),
            plain.last().expect("samples"),
        );
        let d = enu_difference((a.lat, a.lon, a.h), (b.lat, b.lon, b.h));
        // 18 m towards heading 135 deg (the right of 45 deg).
        let right = Vector3::new(135f64.to_radians().sin(), 135f64.to_radians().cos(), 0.0);
        assert!((d - right * 18.0).norm() < 1e-3, "offset {d:?}");
        let incs = crate::inverse::increments(&skid);
        let mut ins = Strapdown::new(skid[0]);
        let mut err: f64 = 0.0;
        let mut lateral_accel: f64 = 0.0;
        for (k, inc) in incs.iter().enumerate() {
            ins.step(inc);
            let (x, t) = (ins.state(), &skid[k + 1]);
            err = err.max(enu_difference((x.lat, x.lon, x.h), (t.lat, t.lon, t.h)).norm());
            lateral_accel = lateral_accel.max((inc.dv[0] / inc.dt).abs());
        }
        assert!(err < 1e-3, "round trip {err} m");
        // pi 3 / (2 * 2) = 2.36 m/s^2 at the middle of each ramp.
        assert!(
            (lateral_accel - 3.0 * std::f64::consts::PI / 4.0).abs() < 0.05,
            "{lateral_accel}"
        );
    }
}
