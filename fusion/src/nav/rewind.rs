//! Delayed fixes, fused at their time of validity by buffer-and-replay: the navigator keeps,
//! for the last `max_delay_s`, every input event with the filter state before it; a fix valid
//! at t rewinds to the last state before t, is fused there (with the position moved by v·Δt to
//! t exactly), and every later event is replayed. Fixes older than the buffer are rejected with
//! a reason (in [`super::aid::gnss`]). The buffer's filter copies are recycled: no allocation
//! once warm.

use super::{Core, Dropped, Navigator, Transition};
use crate::gnss_fix::GnssFix;
use crate::imu::ImuSample;
use std::collections::VecDeque;

/// Every this many IMU samples the history keeps a full snapshot (a rewind restores the last
/// one before the fix and replays at most this many samples more). A snapshot copies the whole
/// navigator state; at every 8th sample the copies were a tenth of a replay's instructions
/// (callgrind, the drive), at every 32nd a fortieth, and a delayed fix replays at most 32
/// samples more (0.03–0.3 s of IMU).
pub(super) const SNAPSHOT_EVERY: u64 = 32;

/// One input event, as kept for replays.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Event {
    Imu(ImuSample),
    Gnss(GnssFix),
}

impl Event {
    fn t_s(&self) -> f64 {
        match self {
            Event::Imu(s) => s.t_s,
            Event::Gnss(f) => f.t_s,
        }
    }
}

/// The history a rewind goes back through: the input events of the last `max_delay_s`, with
/// the state before each one for every [`SNAPSHOT_EVERY`]-th IMU sample and every fix; the
/// spare state copies, recycled; and whether a rewind is replaying events now. A forecast's
/// shadow keeps none ([`History::none`]).
#[derive(Debug, Default)]
pub(super) struct History {
    off: bool,
    events: VecDeque<(Option<Box<Core>>, Event)>,
    recorded: u64,
    #[allow(clippy::vec_box, reason = "cores move between history and pool as pointers")]
    spare: Vec<Box<Core>>,
    replaying: bool,
}

impl History {
    /// A history that keeps nothing: a forecast's shadow takes no delayed fix.
    pub(super) fn none() -> Self {
        Self { off: true, ..Self::default() }
    }

    /// Whether events are kept (while a filter runs).
    pub(super) fn keeps_events(&self) -> bool {
        !self.off
    }
}

impl Navigator {
    /// Whether a rewind is replaying events now (what it re-applies is not counted again).
    pub(super) fn replaying(&self) -> bool {
        self.rewind.replaying
    }

    /// Take back the fix valid at `t_s`, which left the filter unusable; `false` when it is not
    /// in the history (it started the filter).
    pub(super) fn undo_fix(&mut self, t_s: f64) -> bool {
        let Some(i) = self.rewind.events.iter().rposition(|(_, e)| matches!(e, Event::Gnss(f) if f.t_s == t_s)) else { return false };
        self.undo_event(i);
        true
    }

    /// Take back the last event recorded, which left the filter unusable.
    pub(super) fn undo_last_event(&mut self) {
        self.undo_event(self.rewind.events.len() - 1);
    }

    /// Keep `event` in the history (with a snapshot of the state before it when due), and drop
    /// what has fallen out of the last `max_delay_s`. Nothing is kept while replaying.
    pub(super) fn record(&mut self, event: Event) {
        if self.rewind.replaying {
            return;
        }
        self.rewind.recorded += 1;
        let keep = matches!(event, Event::Gnss(_)) || self.rewind.recorded.is_multiple_of(SNAPSHOT_EVERY) || self.rewind.events.is_empty();
        let snapshot = keep.then(|| self.snapshot());
        self.rewind.events.push_back((snapshot, event));
        // Keep max_delay_s (and a margin); the oldest entry must carry a snapshot, since a rewind
        // starts from one: drop whole groups up to the next snapshot once that is old too.
        let horizon = event.t_s() - self.config.gnss.max_delay_s - 0.1;
        loop {
            let next_snapshot = self.rewind.events.iter().skip(1).position(|(c, _)| c.is_some()).map(|p| p + 1);
            match next_snapshot {
                Some(j) if self.rewind.events[j].1.t_s() < horizon => {
                    for _ in 0..j {
                        if let Some((Some(c), _)) = self.rewind.events.pop_front() {
                            self.rewind.spare.push(c);
                        }
                    }
                }
                _ => break,
            }
        }
    }

    /// A copy of the current state, in a recycled box when one is spare.
    pub(super) fn snapshot(&mut self) -> Box<Core> {
        match self.rewind.spare.pop() {
            Some(mut c) => {
                c.restore_from(&self.core);
                c
            }
            None => Box::new(self.core.clone()),
        }
    }

    /// Fuse `fix` at its time of validity: rewind to the last snapshot before it, replay up to
    /// it, fuse, replay the rest; a fix newer than every event is fused directly.
    pub(super) fn fuse_in_order(&mut self, fix: &GnssFix) {
        let split = self.rewind.events.iter().position(|(_, e)| e.t_s() > fix.t_s);
        match split {
            Some(i) if self.rewind_to(i) => {
                // The fix becomes part of the history (with the state before it), is fused,
                // and everything after it is replayed.
                let snapshot = self.snapshot();
                self.rewind.events.insert(i, (Some(snapshot), Event::Gnss(*fix)));
                self.fuse_gnss(fix);
                self.counters.delayed_fused += 1;
                self.replay_from(i + 1);
            }
            _ => {
                self.record(Event::Gnss(*fix));
                self.fuse_gnss(fix);
            }
        }
    }

    /// Take back history event `i`, which left the filter unusable: rewind to it, forget it,
    /// and re-apply the events after it. With no snapshot to go back to, the filter is dropped
    /// ([`Self::drop_filter`]).
    fn undo_event(&mut self, i: usize) {
        if !self.rewind_to(i) {
            return self.drop_filter(Dropped::Diverging);
        }
        if let Some((Some(c), _)) = self.rewind.events.remove(i) {
            self.rewind.spare.push(c);
        }
        self.replay_from(i);
    }

    /// Put the state where it was before history event `i`: restore the last snapshot at or
    /// before it and re-apply the events between, entering the replaying state. `false` (and
    /// nothing changed) when no snapshot is that old.
    fn rewind_to(&mut self, i: usize) -> bool {
        let Some(j) = (0..=i.min(self.rewind.events.len().saturating_sub(1))).rev().find(|&j| self.rewind.events[j].0.is_some()) else {
            return false;
        };
        let from = self.rewind.events[j].0.as_ref().expect("found with a snapshot");
        self.core.restore_from(from);
        self.rewind.replaying = true;
        for k in j..i {
            self.replay(k);
        }
        true
    }

    /// Re-apply history events `i..`, each snapshot renewed to the state before its event, and
    /// leave the replaying state.
    fn replay_from(&mut self, i: usize) {
        for k in i..self.rewind.events.len() {
            if let Some(c) = self.rewind.events[k].0.as_mut() {
                c.restore_from(&self.core);
            }
            self.replay(k);
        }
        self.rewind.replaying = false;
    }

    /// Forget the filter and its history: alignment resumes (a heading from the course, or the
    /// configured one, restarts it).
    pub(super) fn drop_filter(&mut self, why: Dropped) {
        self.transition(Transition::Dropped(why));
        self.drop_forecast();
        for (snapshot, _) in self.rewind.events.drain(..) {
            if let Some(c) = snapshot {
                self.rewind.spare.push(c);
            }
        }
    }

    /// Re-apply history event `k` to the current state (its diagnostics were reported the
    /// first time).
    fn replay(&mut self, k: usize) {
        match self.rewind.events[k].1 {
            Event::Imu(s) => {
                let _ = self.apply_imu(&s);
            }
            Event::Gnss(f) => {
                let before = self.diagnostics.len();
                self.fuse_gnss(&f);
                self.diagnostics.truncate(before);
            }
        }
    }
}
