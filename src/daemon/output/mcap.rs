//! `[[output]] kind = "mcap"`: the daemon's run recorded for Foxglove
//! ([`crate::report::mcap`]): the solution at `rate_hz` with its covariance and attitude, every
//! GNSS fix (those an `[outages]` schedule withheld on a topic of their own), and every state,
//! innovation, status and outage message as published. The file is created before anything
//! starts (a path that cannot be written is a configuration error) and closed at shutdown.
//! A writer that falls behind never stalls the solver: what it could not take is counted
//! (`skipped` for solution samples, `failed` for the rest).

use super::Slot;
use crate::report::mcap::McapRecorder;
use serde::Deserialize;
use std::path::PathBuf;
use std::sync::Arc;

/// `[[output]] kind = "mcap"`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct McapOutput {
    /// The file to write (replaced if it exists).
    pub path: PathBuf,
    /// Solution samples per second of input time (the JSON messages are recorded as
    /// published, whatever this rate).
    #[serde(default = "default_rate")]
    pub rate_hz: f64,
}

fn default_rate() -> f64 {
    10.0
}

/// The output task: hand each sample to the recorder until the slot is closed.
pub async fn run(recorder: Arc<McapRecorder>, slot: Arc<Slot>) {
    let counters = slot.counters().clone();
    while let Some(f) = slot.take().await {
        if recorder.try_solution((*f).clone()) {
            counters.sent();
        } else {
            counters.skipped();
        }
    }
}
