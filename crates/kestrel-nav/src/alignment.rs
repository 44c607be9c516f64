//! Alignment from any start: a standstill detector on accelerometer and gyro
//! statistics, static levelling with a gyro-bias estimate over a detected
//! span, and levelling in motion from GNSS-velocity-compensated specific
//! force.

/// Parameters of the standstill detector.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StandstillConfig {
    /// Length of the sliding window the statistics are taken over (s).
    pub window_s: f64,
    /// Gyro noise standard deviation per sample the test assumes (rad/s).
    pub gyro_sigma: f64,
    /// Accelerometer noise standard deviation per sample the test assumes
    /// (m/s^2).
    pub accel_sigma: f64,
    /// Detection threshold of the test statistic (a window is static when
    /// the statistic is below it).
    pub threshold: f64,
}

impl Default for StandstillConfig {
    fn default() -> Self {
        Self {
            window_s: 0.5,
            gyro_sigma: 0.01,
            accel_sigma: 0.05,
            threshold: 3.0,
        }
    }
}
