//! Sensor set-up files (TOML): everything that describes one recording's
//! sensors (IMU format, columns, units, axes, rate, time offset; GNSS format,
//! time base, lever arm, quality use; noise; start-up; filter).
