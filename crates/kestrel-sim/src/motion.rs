//! Trajectories from a motion definition: a start state and a list of
//! segments, in the spirit of gnss-ins-sim's motion commands.
//!
//! Kinematics: the vehicle moves along its body forward axis (no sideslip or
//! angle of attack) with speed `s`, heading `psi` (clockwise from north),
//! pitch `theta` and roll `phi`; `v_n = s [sin psi cos theta, cos psi cos theta, sin theta]`,
//! `C_b^n = R_z(-psi) R_x(theta) R_y(phi)` (kestrel-nav's convention). Each
//! segment commands constant rates of `s, psi, theta, phi`; position is
//! integrated with RK4 on the WGS-84 ellipsoid at four sub-steps per sample.

use kestrel_nav::attitude::quat_from_euler;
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
        }
    }

    fn vel(&self) -> Vector3<f64> {
        Vector3::new(
            self.psi.sin() * self.theta.cos(),
            self.psi.cos() * self.theta.cos(),
            self.theta.sin(),
        ) * self.s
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

/// Commanded rates `(s', psi', theta', phi')` of a segment and its length.
fn rates(seg: &Segment, k: &Kin) -> Result<(f64, [f64; 4]), SimError> {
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
    Ok(match *seg {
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
                return Ok((0.0, [0.0; 4]));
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
    })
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
    }
}

fn rk4(k: &Kin, r: &[f64; 4], h: f64) -> Kin {
    let k1 = deriv(k, r);
    let k2 = deriv(&add(k, &k1, h / 2.0), r);
    let k3 = deriv(&add(k, &k2, h / 2.0), r);
    let k4 = deriv(&add(k, &k3, h), r);
    let mut d = [0.0; 7];
    for i in 0..7 {
        d[i] = (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]) / 6.0;
    }
    add(k, &d, h)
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
        let step = |k: &Kin, r: &[f64; 4], span: f64| {
            let mut kk = *k;
            for _ in 0..4 {
                kk = rk4(&kk, r, span / 4.0);
            }
            kk
        };
        for seg in &self.segments {
            let (len, r) = rates(seg, &k)?;
            t_end = (t_end + len).min(limit);
            loop {
                let t_s = out.len() as f64 * dt;
                if t_s > t_end + 1e-9 {
                    break;
                }
                k = step(&k, &r, t_s - t_k);
                t_k = t_s;
                out.push((t_s, k));
            }
            if t_end > t_k {
                k = step(&k, &r, t_end - t_k);
                t_k = t_end;
            }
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
            let (len, r) = rates(seg, &k)?;
            total += len;
            k.s += r[0] * len;
            k.psi += r[1] * len;
            k.theta += r[2] * len;
            k.phi += r[3] * len;
        }
        Ok(total)
    }
}
