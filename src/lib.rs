//! # gins — loosely coupled INS/GNSS fusion service for MEMS sensors
//!
//! The root package: command line, configuration loading, the daemon, its Zenoh bus, sources
//! and sinks. The navigation math lives in [`gins_fusion`], GNSS input in
//! [`gins_gnss`]; nothing here computes navigation itself.
//!
//! - [`cli`]: the `gins` command line (clap), one subcommand per module in [`cmd`].
//! - [`config`]: TOML loading with errors that name the file, line and key; the shipped
//!   defaults embedded in the binary so it runs from any directory.
//! - [`cmd`]: the subcommands, each a thin layer over the modules below.
//! - [`input`]: recorded IMU and GNSS files, the clocks and grid of a polled sensor, the IMU's
//!   mounting, and the one time-ordered recording reader every consumer shares.
//! - [`eval`]: datasets, replay, scoring against RTK, simulated experiments, the attitude
//!   drift and the peer export.
//! - [`report`]: tables, plots and the solution writer.
//! - [`daemon`]: `gins run` — sources, solver, publisher, status, and its Zenoh bus.

pub mod cli;
pub mod cmd;
pub mod config;
pub mod daemon;
pub mod eval;
pub mod input;
pub mod report;
