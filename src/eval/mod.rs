//! Evaluation: what gins is worth on recorded and simulated data.
//!
//! - [`dataset`]: a recorded dataset's configuration, and what is measured on the recording
//!   itself (rest-period noise, the IMU clock's offset).
//! - [`replay`]: recorded data through the navigator with outage windows withheld.
//! - [`score`]: a solution — gins's or another program's — scored against RTK-fixed epochs.
//! - [`experiment`]: simulated outage-bridging experiments over Monte Carlo runs.
//! - [`attitude_drift`]: the recorded IMU's free-inertial attitude drift against the aided
//!   solution, a measure of the data independent of the scoring.
//! - [`peer`]: a dataset in the peer filter KF-GINS's formats, and its result scored like gins's.
//! - [`time_offset`]: the IMU clock's offset and drift against GNSS time, from turn rates.

pub mod attitude_drift;
pub mod dataset;
pub mod experiment;
pub mod peer;
pub mod replay;
pub mod score;
pub mod time_offset;
