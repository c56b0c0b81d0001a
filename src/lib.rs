//! # gins — loosely coupled INS/GNSS fusion service for MEMS sensors
//!
//! The root package: command line, configuration loading, the daemon, its Zenoh bus, sources
//! and sinks. The navigation math lives in [`gins_fusion`], GNSS input in
//! [`gins_gnss`]; nothing here computes navigation itself.
//!
//! - [`cli`]: the `gins` command line (clap), one subcommand per module in [`cmd`].
//! - [`config`]: TOML loading with errors that name the file, line and key; the shipped
//!   defaults embedded in the binary so it runs from any directory.
//! - [`cmd`]: the subcommands.
//! - [`experiment`]: simulated outage-bridging experiments and their scores.
//! - [`plot`]: SVG/PNG line plots for the reports.
//! - [`daemon`]: `gins run` — sources, solver, publisher, status.
//! - [`bus`]: Zenoh session configuration and the key layout.
//! - [`imu_csv`]: the generic IMU CSV, read as a stream, and the IMU's mounting.
//! - [`replay`]: recorded data through the navigator, scored against RTK in outage windows.
//! - [`score`]: a solution — gins's or another program's — scored against RTK-fixed epochs.
//! - [`peer`]: a dataset in KF-GINS's input formats, and KF-GINS's result scored like gins's.
//! - [`attitude_drift`]: the recorded IMU's free-inertial attitude drift against the aided
//!   solution, a measure of the data independent of the scoring.
//! - [`sensor_clock`]: the sample clock of a polled sensor: repeated rows dropped, read-time
//!   jitter smoothed.
//! - [`sensor_grid`]: a polled sensor's rows rebuilt on its own sample grid, the samples no
//!   read saw restored.
//! - [`solution`]: the navigation solution at IMU rate as CSV.

pub mod attitude_drift;
pub mod bus;
pub mod cli;
pub mod cmd;
pub mod config;
pub mod daemon;
pub mod experiment;
pub mod imu_csv;
pub mod peer;
pub mod plot;
pub mod replay;
pub mod report;
pub mod score;
pub mod sensor_clock;
pub mod sensor_grid;
pub mod solution;
