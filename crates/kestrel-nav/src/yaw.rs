//! A Gaussian-sum yaw estimator: a bank of small filters over yaw hypotheses
//! around the circle, weighted by GNSS innovations, for a platform whose
//! heading is unknown and that has no magnetometer.
