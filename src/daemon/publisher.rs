//! The publisher: a task of its own between the solver and Zenoh, so that a slow subscriber or
//! network — Zenoh puts block (congestion control `Block`) rather than drop — stalls only the
//! publisher, never the solver.
//!
//! The solver leaves each encoded message in a [`Mailbox`] and goes on. The mailbox holds at
//! most [`MAILBOX_CAPACITY`] messages; when it is full the oldest state makes room (the newest
//! state wins: a subscriber wants the solution now, not a backlog), or, when no state is
//! waiting, the oldest innovation record. Every message not published is counted by kind, and
//! the counts go into `status`. Status and outage messages are never dropped: the 1 Hz status
//! is what reports the drops, and the outage records are an experiment's result.
//!
//! A daemon whose every source plays as fast as the solver takes it (`speed = "max"`: an
//! offline replay or simulation) has no real time to keep, so there the solver waits for room
//! instead ([`Mailbox::room`]) and nothing is dropped: back-pressure reaches the sources.
//!
//! The latest state for the queryable is kept by the solver's side ([`Mailbox::state`]), so a
//! `get` answers with the newest state even while the publisher is behind.

use super::bus::Keys;
use super::messages::NotPublished;
use anyhow::anyhow;
use std::collections::VecDeque;
use std::sync::{Arc, Mutex};
use tokio::sync::Notify;
use zenoh::bytes::Encoding;

/// Messages the mailbox holds at most: at a 50 Hz state rate, over a second of a stalled
/// network before the first state is dropped.
pub const MAILBOX_CAPACITY: usize = 64;

/// The key a message goes to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Which {
    /// `…/state`.
    State,
    /// `…/status`.
    Status,
    /// `…/innovation`.
    Innovation,
    /// `…/outage`: never dropped (few, and the experiment's result).
    Outage,
}

#[derive(Debug, Default)]
struct Inner {
    queue: VecDeque<(Which, Vec<u8>)>,
    closed: bool,
    not_published: NotPublished,
    failed: u64,
}

/// The hand-off between the solver and the publisher task (module docs).
#[derive(Debug, Default)]
pub struct Mailbox {
    inner: Mutex<Inner>,
    ready: Notify,
    taken: Notify,
    latest_state: Mutex<Option<Vec<u8>>>,
}

impl Mailbox {
    fn with<R>(&self, f: impl FnOnce(&mut Inner) -> R) -> R {
        // A poisoned lock only means a panic elsewhere mid-update; the queue stays usable.
        f(&mut self.inner.lock().unwrap_or_else(std::sync::PoisonError::into_inner))
    }

    /// Leave a message for publication; never waits.
    pub fn post(&self, which: Which, payload: Vec<u8>) {
        if which == Which::State {
            *self.latest_state.lock().unwrap_or_else(std::sync::PoisonError::into_inner) = Some(payload.clone());
        }
        self.with(|m| {
            if m.queue.len() >= MAILBOX_CAPACITY {
                let victim = m.queue.iter().position(|(w, _)| *w == Which::State).or_else(|| m.queue.iter().position(|(w, _)| *w == Which::Innovation));
                match victim.map(|i| m.queue.remove(i)) {
                    Some(Some((Which::State, _))) => m.not_published.states += 1,
                    Some(Some((Which::Innovation, _))) => m.not_published.innovations += 1,
                    // Only statuses are queued: they are few and all kept.
                    _ => {}
                }
            }
            m.queue.push_back((which, payload));
        });
        self.ready.notify_one();
    }

    /// Wait until the mailbox has room for another message (for a solver that must not drop).
    pub async fn room(&self) {
        loop {
            // Registered before the check, so a batch taken in between is not missed.
            let taken = self.taken.notified();
            if self.with(|m| m.queue.len() < MAILBOX_CAPACITY) {
                return;
            }
            taken.await;
        }
    }

    /// The newest state posted (for the queryable).
    pub fn state(&self) -> Option<Vec<u8>> {
        self.latest_state.lock().unwrap_or_else(std::sync::PoisonError::into_inner).clone()
    }

    /// What was not published so far, and the puts Zenoh refused.
    pub fn counts(&self) -> (NotPublished, u64) {
        self.with(|m| (m.not_published, m.failed))
    }

    /// No more messages: the publisher publishes what is left and ends.
    pub fn close(&self) {
        self.with(|m| m.closed = true);
        self.ready.notify_one();
    }

    /// The next messages to publish, or `None` once closed and empty.
    async fn take(&self) -> Option<VecDeque<(Which, Vec<u8>)>> {
        loop {
            let (batch, closed) = self.with(|m| (std::mem::take(&mut m.queue), m.closed));
            if !batch.is_empty() {
                self.taken.notify_waiters();
                return Some(batch);
            }
            if closed {
                return None;
            }
            self.ready.notified().await;
        }
    }
}

/// The Zenoh publishers, one per key.
pub struct Outlets {
    state: zenoh::pubsub::Publisher<'static>,
    status: zenoh::pubsub::Publisher<'static>,
    innovation: zenoh::pubsub::Publisher<'static>,
    outage: zenoh::pubsub::Publisher<'static>,
}

impl Outlets {
    /// Declare the publishers; state is latency-critical, so it is `express` (sent at once
    /// instead of batched).
    pub async fn declare(session: &zenoh::Session, keys: &Keys) -> anyhow::Result<Self> {
        let declare = |key: String, express: bool| async move {
            session
                .declare_publisher(key.clone())
                .encoding(Encoding::APPLICATION_JSON)
                .congestion_control(zenoh::qos::CongestionControl::Block)
                .express(express)
                .await
                .map_err(|e| anyhow!("zenoh: cannot declare {key}: {e}"))
        };
        Ok(Self {
            state: declare(keys.state.clone(), true).await?,
            status: declare(keys.status.clone(), false).await?,
            innovation: declare(keys.innovation.clone(), false).await?,
            outage: declare(keys.outage.clone(), false).await?,
        })
    }

    /// Publish what the mailbox receives until it is closed and empty.
    pub async fn run(self, mailbox: Arc<Mailbox>) {
        while let Some(batch) = mailbox.take().await {
            for (which, payload) in batch {
                let p = match which {
                    Which::State => &self.state,
                    Which::Status => &self.status,
                    Which::Innovation => &self.innovation,
                    Which::Outage => &self.outage,
                };
                if let Err(e) = p.put(payload).await {
                    mailbox.with(|m| m.failed += 1);
                    tracing::warn!(error = %e, "zenoh put failed");
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A full mailbox drops the oldest state first, then the oldest innovation, never a
    /// status, and counts each; the newest state is always kept.
    #[test]
    fn a_full_mailbox_drops_the_oldest_state_and_counts_it() {
        let m = Mailbox::default();
        m.post(Which::Status, b"status".to_vec());
        for k in 0..MAILBOX_CAPACITY as u8 + 5 {
            m.post(Which::State, vec![k]);
        }
        let (dropped, _) = m.counts();
        assert_eq!((dropped.states, dropped.innovations), (6, 0));
        let queue: Vec<(Which, Vec<u8>)> = m.with(|i| i.queue.iter().cloned().collect());
        assert_eq!(queue[0], (Which::Status, b"status".to_vec()), "the status stays");
        assert_eq!(queue.last().unwrap().1, vec![MAILBOX_CAPACITY as u8 + 4], "the newest state is kept");
        assert_eq!(m.state(), Some(vec![MAILBOX_CAPACITY as u8 + 4]));
        m.with(|i| i.queue.retain(|(w, _)| *w == Which::Status));
        for _ in 0..MAILBOX_CAPACITY + 2 {
            m.post(Which::Innovation, b"i".to_vec());
        }
        assert_eq!(m.counts().0.innovations, 3);
    }
}
