//! Recorded input: everything between a file on disk and the navigator's samples and fixes.
//!
//! - [`imu_csv`]: IMU text files (rates or increments, any units) read as a stream.
//! - [`sensor_clock`]: the sample clock of a polled sensor (repeated rows dropped, read-time
//!   jitter smoothed).
//! - [`sensor_grid`]: a polled sensor's rows rebuilt on its own sample grid, the samples no read
//!   saw restored.
//! - [`mounting`]: the IMU's rotation into the body frame and its time offset.
//! - [`gnss_file`]: a GNSS file (RTKLIB `.pos`, UBX, NMEA) read as a stream of fixes.
//! - [`reference`]: the reference trajectory a replay is scored against (the GNSS file's RTK
//!   epochs, or an independent trajectory).
//! - [`recording`]: the one time-ordered reader of IMU and GNSS that every consumer shares.

pub mod gnss_file;
pub mod imu_csv;
pub mod mounting;
pub mod read_ahead;
pub mod recording;
pub mod reference;
pub mod sensor_clock;
pub mod sensor_grid;
