//! The inputs. Each source is one task that turns its medium into [`Input`]s on the solver's
//! bounded queue and counts what it refuses:
//! - [`sim`]: a scenario flown by a catalog sensor, with a simulated receiver and outages;
//! - [`replay`]: recorded files (the generic IMU CSV, and RTKLIB .pos / UBX / NMEA);
//! - [`zenoh`]: JSON samples and fixes published by other processes;
//! - [`mavlink`]: a flight controller's MAVLink stream over UDP.
//!
//! Paced sources (sim, replay) wait for room on the queue; live ones offer and count drops.

pub mod mavlink;
pub mod replay;
pub mod sim;
pub mod zenoh;

use super::config::Speed;
use super::input::Input;
use tokio::time::Instant;

/// Paces a source against the wall clock: the input stamped `t_s` is released at
/// `start + (t_s − t0)/speed`.
#[derive(Debug)]
pub struct Pacer {
    speed: Speed,
    origin: Option<(f64, Instant)>,
}

impl Pacer {
    /// A pacer that starts at the first input.
    pub fn new(speed: Speed) -> Self {
        Self { speed, origin: None }
    }

    /// Wait until the input stamped `t_s` is due.
    pub async fn wait(&mut self, t_s: f64) {
        let Speed::Factor(speed) = self.speed else { return };
        let (t0, start) = *self.origin.get_or_insert((t_s, Instant::now()));
        let due = start + std::time::Duration::from_secs_f64(((t_s - t0) / speed).max(0.0));
        if due > Instant::now() {
            tokio::time::sleep_until(due).await;
        }
    }
}

/// The time stamp of an input, for pacing.
pub fn input_time(i: &Input) -> f64 {
    match i {
        Input::Imu(s) => s.t_s,
        Input::Gnss(f) => f.t_s,
    }
}
