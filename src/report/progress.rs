//! Progress of long runs on stderr (indicatif): a bar on a terminal, and in a log (stderr not
//! a terminal) one line per step — a Monte Carlo run — or per finished stage — a replay pass —
//! so a CI log reads as lines, not as one line rewritten.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;

/// What a log (not a terminal) gets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LogLines {
    /// A line at every step: `label 3/10`.
    EachStep,
    /// A line when the stage is done: `label: done in 0.21 s`.
    AtEnd,
}

/// One stage's progress, from 0 to `total` steps.
#[derive(Debug)]
pub struct Progress {
    bar: Option<ProgressBar>,
    label: String,
    total: u64,
    log: Option<LogLines>,
    started: std::time::Instant,
    done: u64,
}

impl Progress {
    /// A stage of `total` steps, shown only when `show` (a command printing JSON shows none).
    pub fn new(label: impl Into<String>, total: u64, log: LogLines, show: bool) -> Self {
        let label = label.into();
        let on_terminal = show && std::io::stderr().is_terminal();
        let bar = on_terminal.then(|| {
            let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr());
            let style = ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} {per_sec} {elapsed} ETA {eta}").unwrap_or_else(|_| ProgressStyle::default_bar());
            bar.set_style(style.progress_chars("=> "));
            bar.set_message(label.clone());
            bar
        });
        let log = (show && !on_terminal).then_some(log);
        Self { bar, label, total, log, started: std::time::Instant::now(), done: 0 }
    }

    /// `done` of the `total` steps are done.
    pub fn set(&mut self, done: u64) {
        let done = done.min(self.total);
        if done == self.done {
            return;
        }
        self.done = done;
        if let Some(bar) = &self.bar {
            bar.set_position(done);
        }
        if self.log == Some(LogLines::EachStep) {
            eprintln!("{} {done}/{}", self.label, self.total);
        }
    }

    /// The stage is over: the bar is cleared, the log gets its closing line.
    pub fn finish(self) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
        if self.log == Some(LogLines::AtEnd) {
            eprintln!("{}: done in {:.2} s", self.label, self.started.elapsed().as_secs_f64());
        }
    }
}

/// A [`Progress`] that parallel workers step through a shared reference (rayon's closures):
/// each [`Steps::step`] counts one more done, in whatever order the workers end.
#[derive(Debug)]
pub struct Steps {
    progress: std::sync::Mutex<Progress>,
    done: std::sync::atomic::AtomicU64,
}

impl Steps {
    /// Steps of `progress`.
    pub fn new(progress: Progress) -> Self {
        Self { progress: std::sync::Mutex::new(progress), done: std::sync::atomic::AtomicU64::new(0) }
    }

    /// One more step done.
    pub fn step(&self) {
        let n = self.done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        // A poisoned lock only means a panic elsewhere mid-update; the display goes on.
        self.progress.lock().unwrap_or_else(std::sync::PoisonError::into_inner).set(n);
    }

    /// The stage is over ([`Progress::finish`]).
    pub fn finish(self) {
        self.progress.into_inner().unwrap_or_else(std::sync::PoisonError::into_inner).finish();
    }
}
