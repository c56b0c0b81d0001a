//! The inputs. Each source is one task that turns its medium into [`Input`]s on the solver's
//! bounded queue and counts what it refuses:
//! - [`sim`]: a scenario flown by a catalog sensor, with a simulated receiver and outages;
//! - [`replay`]: recorded files (the generic IMU CSV, and RTKLIB .pos / UBX / NMEA);
//! - [`zenoh`]: JSON samples and fixes published by other processes;
//! - [`mavlink`]: a flight controller's MAVLink stream over UDP.
//!
//! Paced sources (sim, replay) wait for room on the queue; live ones offer and count drops.
//! The paced sources read files and compute (the sensor grid, the simulator): they run on
//! threads of their own (`spawn_blocking`), off the async runtime, and stop when the daemon's
//! cancellation token is cancelled or the solver has gone.

pub mod mavlink;
pub mod replay;
pub mod sim;
pub mod zenoh;

use super::config::Speed;
use super::input::Input;
use std::time::{Duration, Instant};
use tokio_util::sync::CancellationToken;

/// How often a paced source waiting for its next input looks at the cancellation token.
pub const CANCEL_POLL: Duration = Duration::from_millis(50);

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

    /// Block the calling thread until the input stamped `t_s` is due; `false` if `cancel` was
    /// cancelled meanwhile (looked at every [`CANCEL_POLL`], so a long gap in a recording does
    /// not hold up a shutdown).
    pub fn wait(&mut self, t_s: f64, cancel: &CancellationToken) -> bool {
        let Speed::Factor(speed) = self.speed else { return !cancel.is_cancelled() };
        let (t0, start) = *self.origin.get_or_insert((t_s, Instant::now()));
        let due = start + Duration::from_secs_f64(((t_s - t0) / speed).max(0.0));
        loop {
            if cancel.is_cancelled() {
                return false;
            }
            let now = Instant::now();
            if now >= due {
                return true;
            }
            std::thread::sleep((due - now).min(CANCEL_POLL));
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
