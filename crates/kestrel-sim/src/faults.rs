//! IMU sample faults to inject into simulated (or recorded) data, for
//! studies of how the navigator handles them: a channel frozen at the
//! value it had, a channel held at a value (a rail, a dead channel at 0).
//!
//! Channels are numbered as the navigator's fault detector numbers them:
//! 0-2 gyro x, y, z, 3-5 accelerometer x, y, z. Times are the samples'
//! own; a span `[from, to)` that holds no sample changes nothing.
//!
//! ```
//! use kestrel_sim::faults::{freeze, hold};
//! use kestrel_sim::scenario::Scenario;
//! let mut imu = Scenario::built_in("static")?.simulate(1, Some(2.0))?.imu;
//! let t0 = imu[0].t;
//! freeze(&mut imu, 2, t0 + 0.5, t0 + 1.5);
//! hold(&mut imu, 3, t0 + 1.0, t0 + 1.2, 16.0 * 9.80665);
//! let k = imu.iter().position(|s| s.t >= t0 + 1.0).unwrap();
//! assert_eq!(imu[k].gyro[2], imu[k + 10].gyro[2]);
//! assert_eq!(imu[k].accel[0], 16.0 * 9.80665);
//! # Ok::<(), kestrel_sim::SimError>(())
//! ```

use kestrel_nav::imu::ImuSample;

/// The value of `channel` (0-2 gyro, 3-5 accelerometer) in `s`.
fn get(s: &ImuSample, channel: usize) -> f64 {
    if channel < 3 {
        s.gyro[channel]
    } else {
        s.accel[channel - 3]
    }
}

/// Hold `channel` of the samples in `[from, to)` at `value` (a rail, a dead
/// channel). Channels beyond 5 change nothing.
pub fn hold(imu: &mut [ImuSample], channel: usize, from: f64, to: f64, value: f64) {
    if channel > 5 {
        return;
    }
    for s in imu.iter_mut().filter(|s| s.t >= from && s.t < to) {
        if channel < 3 {
            s.gyro[channel] = value;
        } else {
            s.accel[channel - 3] = value;
        }
    }
}

/// Freeze `channel` of the samples in `[from, to)` at the value of the first
/// of them (a stuck sensor repeating its last reading).
pub fn freeze(imu: &mut [ImuSample], channel: usize, from: f64, to: f64) {
    if channel > 5 {
        return;
    }
    if let Some(first) = imu.iter().find(|s| s.t >= from && s.t < to) {
        let v = get(first, channel);
        hold(imu, channel, from, to, v);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn freeze_and_hold_touch_only_their_span_and_channel() {
        let mut imu: Vec<ImuSample> = (0..10)
            .map(|k| ImuSample {
                t: k as f64,
                gyro: Vector3::new(k as f64, 10.0 + k as f64, 20.0 + k as f64),
                accel: Vector3::new(30.0 + k as f64, 40.0 + k as f64, 50.0 + k as f64),
            })
            .collect();
        let orig = imu.clone();
        freeze(&mut imu, 4, 3.0, 6.0);
        for (k, (s, o)) in imu.iter().zip(&orig).enumerate() {
            let want = if (3..6).contains(&k) {
                43.0
            } else {
                o.accel[1]
            };
            assert_eq!(s.accel[1], want, "{k}");
            assert_eq!(
                (s.gyro, s.accel[0], s.accel[2]),
                (o.gyro, o.accel[0], o.accel[2])
            );
        }
        hold(&mut imu, 0, 8.0, 100.0, -1.0);
        assert_eq!(
            (imu[7].gyro[0], imu[8].gyro[0], imu[9].gyro[0]),
            (7.0, -1.0, -1.0)
        );
        // Out of range: nothing.
        let before = imu.clone();
        freeze(&mut imu, 6, 0.0, 10.0);
        hold(&mut imu, 2, 20.0, 30.0, 0.0);
        assert_eq!(imu, before);
    }
}
