//! Named unit conversions. Multiply a value in the named unit by the constant to get SI:
//! `bias_rad_per_s = bias_deg_per_h * DEG_PER_H`.
//!
//! Every datasheet unit that gins accepts in a configuration file is here, once.

use std::f64::consts::PI;

/// Degree → radian.
pub const DEG: f64 = PI / 180.0;
/// Radian → degree (for output; 180/π, not 1/[`DEG`], which differs in the last bit).
pub const RAD_TO_DEG: f64 = 180.0 / PI;
/// Standard gravity g₀ = 9.80665 m/s² (the unit "g" of accelerometer datasheets; CGPM 1901).
pub const G0: f64 = 9.80665;
/// Seconds in an hour.
pub const HOUR: f64 = 3600.0;

/// °/s → rad/s.
pub const DEG_PER_S: f64 = DEG;
/// °/h → rad/s.
pub const DEG_PER_H: f64 = DEG / HOUR;
/// °/√h (angle random walk) → rad/√s.
pub const DEG_PER_SQRT_H: f64 = DEG / 60.0;
/// °/s/√Hz (gyro noise density) → rad/√s (numerically the same as rad/s/√Hz).
pub const DEG_PER_S_PER_SQRT_HZ: f64 = DEG;
/// °/h/√h (rate random walk) → rad/s/√s.
pub const DEG_PER_H_PER_SQRT_H: f64 = DEG_PER_H / 60.0;
/// g → m/s².
pub const GRAV: f64 = G0;
/// mg → m/s².
pub const MILLI_G: f64 = 1e-3 * G0;
/// µg → m/s².
pub const MICRO_G: f64 = 1e-6 * G0;
/// mg/√Hz (accelerometer noise density) → m/s/√s.
pub const MILLI_G_PER_SQRT_HZ: f64 = MILLI_G;
/// µg/√Hz → m/s/√s.
pub const MICRO_G_PER_SQRT_HZ: f64 = MICRO_G;
/// m/s/√h (velocity random walk) → m/s/√s.
pub const M_PER_S_PER_SQRT_H: f64 = 1.0 / 60.0;
/// µg/√h (acceleration random walk) → m/s²/√s.
pub const MICRO_G_PER_SQRT_H: f64 = MICRO_G / 60.0;
/// mGal (accelerometer bias, as geodesists and the peer filters write it) → m/s².
pub const MILLI_GAL: f64 = 1e-5;
/// ppm → dimensionless ratio.
pub const PPM: f64 = 1e-6;
/// % → dimensionless ratio.
pub const PERCENT: f64 = 1e-2;
/// mrad → rad.
pub const MILLI_RAD: f64 = 1e-3;
