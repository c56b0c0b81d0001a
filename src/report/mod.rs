//! Presenting results: what the commands print and write.
//!
//! - [`table`]: plain-text tables for the terminal and the significant-digit formatting of
//!   every figure shown.
//! - [`plot`]: SVG/PNG line plots for the reports.
//! - [`progress`]: progress of long runs on stderr.
//! - [`solution`]: the navigation solution at IMU rate as CSV.

pub mod plot;
pub mod mcap;
pub mod progress;
pub mod solution;
pub mod table;

pub use table::{sig, Table};
