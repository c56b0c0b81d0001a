//! An iterator run on a thread of its own, ahead of its consumer: the replay's recording is
//! parsed (CSV and `.pos` text, the sensor grid) while the filter runs, as the solution is
//! formatted while it runs ([`crate::report::solution::SolutionWriter`]). On two cores the
//! parsing then costs the filter's thread nothing but the hand-over.
//!
//! Items go in batches of [`BATCH`] over a bounded channel and the emptied batches come back:
//! memory is fixed, and a slow consumer slows the reader instead of filling memory. The items
//! arrive in order, errors included; when the consumer stops early the reader stops at its
//! next batch. [`ReadAhead::finish`] gives the iterator back, for its counts.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc;
use std::sync::Arc;

/// Items per hand-over, and the batches in circulation.
const BATCH: usize = 256;
const BATCHES: usize = 4;

/// `I`, run ahead on its own thread.
#[derive(Debug)]
pub struct ReadAhead<I: Iterator> {
    filled: mpsc::Receiver<Vec<I::Item>>,
    emptied: mpsc::SyncSender<Vec<I::Item>>,
    current: std::vec::IntoIter<I::Item>,
    thread: Option<std::thread::JoinHandle<I>>,
    progress: Arc<AtomicU64>,
}

impl<I> ReadAhead<I>
where
    I: Iterator + Send + 'static,
    I::Item: Send + 'static,
{
    /// Start reading `iter` ahead; `progress(&iter)` is taken after each batch (e.g. the bytes
    /// read) and read back with [`Self::progress`].
    pub fn new(mut iter: I, progress: impl Fn(&I) -> u64 + Send + 'static) -> std::io::Result<Self> {
        let (fill, filled) = mpsc::sync_channel::<Vec<I::Item>>(BATCHES);
        let (emptied, empty) = mpsc::sync_channel::<Vec<I::Item>>(BATCHES);
        for _ in 1..BATCHES {
            emptied.send(Vec::with_capacity(BATCH)).expect("the receiver is here");
        }
        let shared = Arc::new(AtomicU64::new(0));
        let seen = Arc::clone(&shared);
        let thread = std::thread::Builder::new().name("read-ahead".into()).spawn(move || {
            let mut batch = Vec::with_capacity(BATCH);
            loop {
                batch.extend(iter.by_ref().take(BATCH));
                seen.store(progress(&iter), Ordering::Relaxed);
                let last = batch.len() < BATCH;
                // The consumer has gone (it stopped early): nothing more to read for.
                if fill.send(batch).is_err() || last {
                    return iter;
                }
                batch = match empty.recv() {
                    Ok(b) => b,
                    Err(_) => return iter,
                };
            }
        })?;
        Ok(Self { filled, emptied, current: Vec::new().into_iter(), thread: Some(thread), progress: shared })
    }

    /// What `progress` gave after the last batch read.
    pub fn progress(&self) -> u64 {
        self.progress.load(Ordering::Relaxed)
    }

    /// Wait for the reader and take the iterator back (after the last item, or early).
    pub fn finish(mut self) -> anyhow::Result<I> {
        // Dropping the channels stops a reader still reading.
        let thread = self.thread.take().ok_or_else(|| anyhow::anyhow!("the reader has already ended"))?;
        drop(self);
        thread.join().map_err(|_| anyhow::anyhow!("the read-ahead thread panicked"))
    }
}

impl<I: Iterator> Iterator for ReadAhead<I> {
    type Item = I::Item;

    fn next(&mut self) -> Option<I::Item> {
        loop {
            if let Some(item) = self.current.next() {
                return Some(item);
            }
            let batch = self.filled.recv().ok()?;
            if batch.is_empty() {
                return None;
            }
            // The spent batch's storage goes back to the reader.
            let spent = std::mem::replace(&mut self.current, batch.into_iter());
            let mut storage: Vec<I::Item> = spent.collect();
            storage.clear();
            let _ = self.emptied.try_send(storage);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every item in order across batches, the progress of the last batch, and the iterator
    /// back at the end with its state.
    #[test]
    fn every_item_arrives_in_order_and_the_iterator_comes_back() {
        let n = 3 * BATCH + 5;
        let mut ahead = ReadAhead::new(0..n, |r| r.start as u64).unwrap();
        let items: Vec<usize> = ahead.by_ref().collect();
        assert_eq!(items, (0..n).collect::<Vec<_>>());
        assert_eq!(ahead.progress(), n as u64);
        let rest = ahead.finish().unwrap();
        assert_eq!(rest.start, n);
    }

    /// A consumer that stops early: the reader stops too, and gives the iterator back.
    #[test]
    fn stopping_early_stops_the_reader() {
        let mut ahead = ReadAhead::new(0..usize::MAX, |_| 0).unwrap();
        assert_eq!(ahead.next(), Some(0));
        let rest = ahead.finish().unwrap();
        assert!(rest.start < 1000 * BATCH, "read {} items ahead", rest.start);
    }
}
