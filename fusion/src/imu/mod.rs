//! Inertial measurements: the sample type the solver consumes, the MEMS sensor error model of
//! the paper's Tables 1–2, and the catalog specifications it is built from.
//!
//! - [`ImuSample`]: one interval's increments Δθ, Δv with its time of validity.
//! - [`spec`]: sensor specifications in datasheet units (the catalog `config/sensors.toml`),
//!   converted to SI once, into [`spec::AxisModel`].
//! - [`model`]: the error model itself — bias (turn-on, Gauss–Markov instability, random walk),
//!   white noise, scale factor, nonlinearity, misalignment, bandwidth, saturation,
//!   quantization — applied to exact increments, seeded and reproducible.
//! - [`filter`]: the Butterworth low-pass that stands for a sensor's bandwidth.

pub mod filter;
pub mod model;
pub mod spec;

use crate::error::{ensure_finite, InputError};
use crate::Vec3;

/// One IMU interval: the integrals of angular rate and specific force over `dt_s`, valid at
/// `t_s` (the end of the interval).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ImuSample {
    /// Time of validity: the end of the interval (s, navigation time base).
    pub t_s: f64,
    /// Interval length (s), > 0.
    pub dt_s: f64,
    /// Δθ = ∫ ω_ib_b dt over the interval (rad).
    pub dtheta_b_rad: Vec3,
    /// Δv = ∫ f_ib_b dt over the interval (m/s).
    pub dv_b_m_per_s: Vec3,
}

impl ImuSample {
    /// A sample from rate-type readings held over the interval (rad/s, m/s²): the conversion
    /// every rate-type source makes, at the source.
    pub fn from_rates(t_s: f64, dt_s: f64, omega_ib_b: Vec3, f_ib_b: Vec3) -> Self {
        Self { t_s, dt_s, dtheta_b_rad: omega_ib_b * dt_s, dv_b_m_per_s: f_ib_b * dt_s }
    }

    /// Refuse non-finite values and non-positive intervals (the boundary check of the solver).
    pub fn validate(&self) -> Result<(), InputError> {
        ensure_finite("imu time", &[self.t_s])?;
        if !(self.dt_s.is_finite() && self.dt_s > 0.0) {
            return Err(InputError::NonPositiveInterval { dt_s: self.dt_s });
        }
        ensure_finite("imu delta-theta", self.dtheta_b_rad.as_slice())?;
        ensure_finite("imu delta-v", self.dv_b_m_per_s.as_slice())
    }
}
