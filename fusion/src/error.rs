//! Typed errors for input that the math refuses. Nothing in this crate panics on input: a
//! non-finite sample, a non-positive interval or a time going backwards comes back as an
//! [`InputError`] that says which one it was, so the caller can count and report it.

use thiserror::Error;

/// Why an input to the navigation math was refused.
#[derive(Debug, Clone, Copy, PartialEq, Error)]
pub enum InputError {
    /// A value was NaN or infinite.
    #[error("non-finite value in {field}")]
    NonFinite {
        /// Which input field carried it.
        field: &'static str,
    },
    /// A sample interval was zero, negative or not finite.
    #[error("non-positive sample interval {dt_s} s")]
    NonPositiveInterval {
        /// The offending interval.
        dt_s: f64,
    },
    /// A sample's time of validity was not after the previous one.
    #[error("time went backwards: {t_s} s after {previous_s} s")]
    TimeNotIncreasing {
        /// The new sample's time.
        t_s: f64,
        /// The previous sample's time.
        previous_s: f64,
    },
    /// A sample beyond what the sensor can output (its range, scale factor and bias at 3σ).
    #[error("{field} = {value} is beyond the sensor's {limit}")]
    BeyondSensor {
        /// Which input field.
        field: &'static str,
        /// The value given.
        value: f64,
        /// The most the sensor can report.
        limit: f64,
    },
    /// A sample that would have made the filter's state or covariance non-finite; refused, the
    /// filter left as it was before it.
    #[error("the sample at {t_s} s would make the filter non-finite")]
    WouldDiverge {
        /// The sample's time.
        t_s: f64,
    },
    /// A value was outside the range in which the model is defined.
    #[error("{field} = {value} is outside {range}")]
    OutOfRange {
        /// Which input field.
        field: &'static str,
        /// The value given.
        value: f64,
        /// The allowed range, for the message.
        range: &'static str,
    },
}

/// `Ok(())` when every component is finite, else [`InputError::NonFinite`] naming `field`.
pub fn ensure_finite(field: &'static str, values: &[f64]) -> Result<(), InputError> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(InputError::NonFinite { field })
    }
}
