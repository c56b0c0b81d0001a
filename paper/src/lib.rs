//! # gins-paper — the paper's reproductions
//!
//! Raspopov & Matveev, *Strapdown attitude and navigation systems on micromechanical sensors*,
//! reproduced on the navigation core of `gins-fusion` (its conventions of frames, names and
//! units hold here too). Nothing here is on the navigator's path: these are the paper's own
//! experiments, run by `gins budget`, `gins calibrate` and `gins spin`.
//!
//! - [`budget`] the error budget (Tables 3–4): navigation error from one constant sensor error,
//!   by the mechanization and the Schuler closed form.
//! - [`calibrate`] Kalman-filter calibration of the sensors' systematic errors on a stationary
//!   base (§2.2).
//! - [`rolling`] the attitude system of a vehicle rolling faster than a gyro's range, with two
//!   skewed gyros and Rodrigues–Hamilton parameters (§3, eqs. 1–6).
//! - [`spin`] the rolling vehicle simulated, and the conventional triad beside it.
//! - [`allan`] Allan deviation and the noise terms read from it, to check the sensor models.

pub mod allan;
pub mod budget;
pub mod calibrate;
pub mod rolling;
pub mod spin;
