//! The error-state Kalman filter (ESKF) of gins: how the strapdown solution absorbs GNSS fixes
//! and pseudo-measurements, and how honest its uncertainty is.
//!
//! - [`state`]: the error-state layout (defined once) and the nominal state.
//! - [`process`]: the error dynamics F, process noise, discretization.
//! - [`measurement`]: the measurement models as (y, H, R).
//! - [`dense`]: the dense N×N products, on faer.
//! - [`filter`]: propagation, the Joseph-form update, closed-loop feedback — the math.
//! - [`control`]: when to fuse — GNSS quality checks, chi-square gates, resets, and one
//!   diagnostic record per attempt.
//!
//! References: Groves 2013 ch. 14 (INS/GNSS integration); Shin, E.-H., *Estimation Techniques
//! for Low-Cost Inertial Navigation*, UCGE Report 20219, 2005; Solà, J., *Quaternion kinematics
//! for the error-state Kalman filter*, 2017 (the error-state structure).

pub mod control;
pub mod dense;
pub mod filter;
pub mod measurement;
pub mod process;
pub mod state;

pub use control::{Diagnostic, Outcome, RejectReason};
pub use filter::ErrorStateFilter;
pub use measurement::MeasurementKind;
pub use state::{ErrorVector, Nominal};

#[cfg(test)]
mod tests;
