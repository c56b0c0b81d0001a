//! # gins-gnss — where GNSS fixes come from
//!
//! Every GNSS fix the fusion service absorbs comes through this crate, whether from a real
//! receiver, a recorded file or a simulated receiver with dropouts:
//!
//! - [`fix`]: [`GnssFix`], the one fix type (time of validity, position, velocity, their σ,
//!   fix type, satellites, the receiver's own accuracy figures), and its validation.
//! - [`time`]: GPS week / time of week from calendar dates (GPST and UTC with leap seconds).
//! - [`ubx`]: u-blox UBX streams (NAV-PVT), on the `ublox` crate's framing and checksums.
//! - [`nmea`]: NMEA 0183 GGA/RMC/VTG/GST, several sentences of one epoch merged into one fix.
//! - [`rtklib`]: RTKLIB `.pos` solution files, with a quality filter.
//! - [`reader`]: which of the three formats a stream is, and one reader for all of them.
//! - [`outage`]: outage schedules (fixed windows, periodic, random), shared by `gins sim` and
//!   `gins replay`.
//! - [`sim`]: the simulated receiver (rate, latency, white and correlated noise, outliers,
//!   outages).
//!
//! Conventions are those of `gins-fusion` (its crate docs): NED, SI inside, latitude and
//! longitude in radians inside. This crate may use `gins-fusion`'s Earth model and plain types;
//! `gins-fusion` never depends on it.
//!
//! Bad input never panics: every reader returns typed errors or counts what it skipped, with
//! the reason.

pub mod reader;
pub mod fix;
pub mod geoid;
pub mod nmea;
pub mod outage;
pub mod rtklib;
pub mod sim;
pub mod time;
pub mod ubx;

pub use fix::{FixError, FixType, GnssFix, Velocity};
