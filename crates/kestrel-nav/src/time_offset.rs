//! IMU-to-GNSS time offset from the data: cross-correlation of the gyro's
//! vertical rate with the rate of the GNSS course.
