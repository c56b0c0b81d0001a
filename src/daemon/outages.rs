//! The outage experiment on any source, live: GNSS fixes withheld from the navigator on a
//! schedule (`[outages]` in the daemon's configuration), on GNSS time or on time since the
//! first IMU sample, and every withheld fix scored against the coasting solution as it comes —
//! the error, its σ and their ratio — with a summary per window once the
//! [`AFTER_WINDOW_S`] after it are over. The scoring is `gins replay`'s own
//! ([`crate::eval::score::Scorer`]), with the fixes themselves as the reference: a flight test
//! reports its bridging with no post-processing, on `<prefix>/outage`, and in `status`.
//!
//! What differs from a replay: the reference is every fix of the navigator's minimum quality
//! (a replay's is the file's RTK-fixed epochs, or a trajectory), and the solution is scored as
//! it was published at each instant. A fix arrives late by its latency, so the solution is
//! scored [`SCORING_DELAY_S`] behind the newest IMU sample, with the fixes of that interval in.

use crate::eval::score::{Scorer, SolutionSample, WindowScore, AFTER_WINDOW_S};
use crate::input::reference::ReferenceEpoch;
use gins_fusion::gnss_fix::GnssFix;
use gins_fusion::Vec3;
use gins_gnss::outage::{OutageSchedule, Window};
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// How far behind the newest IMU sample the solution is scored (s): above the latency of the
/// receivers the daemon takes (a fix older than the navigator's `max_delay_s` is refused
/// anyway).
pub const SCORING_DELAY_S: f64 = 1.0;

/// How long a schedule is laid out for (s): a day of flight tests from the start.
const HORIZON_S: f64 = 86_400.0;

/// The time base of the schedule's windows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OutageClock {
    /// The fixes' own time (GNSS time of week, or whatever the source stamps).
    #[default]
    Gnss,
    /// Seconds since the first IMU sample the daemon took.
    SinceStart,
}

/// `[outages]` of the daemon's configuration.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutageSettings {
    /// The windows, in `gins sim --outages` syntax.
    pub schedule: String,
    /// Their time base.
    #[serde(default)]
    pub clock: OutageClock,
}

/// What goes to `<prefix>/outage` (schema [`OUTAGE_SCHEMA`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum OutageMessage {
    /// A withheld fix against the coasting solution.
    Fix {
        schema: String,
        /// The fix's time (s, GNSS time base).
        t_s: f64,
        /// Its window's start and length (s, GNSS time base).
        window_start_s: f64,
        window_duration_s: f64,
        /// Horizontal error of the solution at the antenna (m).
        error_horizontal_m: f64,
        /// Its σ: the solution's and the fix's own (m).
        sigma_horizontal_m: f64,
        /// error / σ: inside 3σ while ≤ 3.
        normalized: f64,
    },
    /// A window, once the [`AFTER_WINDOW_S`] after it are over.
    Window {
        schema: String,
        /// Its length (s).
        duration_s: f64,
        /// As `gins replay` scores it (start on the GNSS time base).
        score: WindowScore,
        /// Whether every withheld fix was inside 3σ.
        inside_3_sigma: bool,
    },
}

/// The schema of [`OutageMessage`].
pub const OUTAGE_SCHEMA: &str = "gins.outage/1";

impl OutageMessage {
    /// The record of a withheld fix scored in window `w`.
    pub fn fix(w: &Window, e: &crate::eval::score::ScoredEpoch) -> Self {
        OutageMessage::Fix {
            schema: OUTAGE_SCHEMA.into(),
            t_s: e.t_s,
            window_start_s: w.start_s,
            window_duration_s: w.duration_s,
            error_horizontal_m: e.error_m,
            sigma_horizontal_m: e.sigma_m,
            normalized: e.error_m / e.sigma_m,
        }
    }

    /// The summary of window `w`.
    pub fn window(w: &Window, score: WindowScore) -> Self {
        OutageMessage::Window { schema: OUTAGE_SCHEMA.into(), duration_s: w.duration_s, score, inside_3_sigma: score.inside_3_sigma() }
    }
}

/// The live experiment (module docs).
#[derive(Debug)]
pub struct LiveOutages {
    schedule: OutageSchedule,
    clock: OutageClock,
    /// The windows on the GNSS time base, once the first IMU sample has placed them.
    windows: Vec<Window>,
    scorer: Option<Scorer>,
    lever_b_m: Vec3,
    /// Solution samples waiting [`SCORING_DELAY_S`] for the fixes of their time.
    solutions: VecDeque<(SolutionSample, bool)>,
    /// Fixes in time order, waiting for the solution to pass them.
    fixes: Vec<ReferenceEpoch>,
    /// Windows whose summary has gone out.
    reported: usize,
    summaries: Vec<WindowScore>,
    withheld: u64,
}

impl LiveOutages {
    /// The experiment of `settings` for an antenna at `lever_b_m` from the IMU (body, m).
    pub fn new(settings: &OutageSettings, lever_b_m: Vec3) -> anyhow::Result<Self> {
        let schedule: OutageSchedule = settings.schedule.parse()?;
        Ok(Self {
            schedule,
            clock: settings.clock,
            windows: Vec::new(),
            scorer: None,
            lever_b_m,
            solutions: VecDeque::new(),
            fixes: Vec::new(),
            reported: 0,
            summaries: Vec::new(),
            withheld: 0,
        })
    }

    /// Place the windows at the first IMU sample (`t_s`, GNSS time base); later calls do
    /// nothing.
    pub fn start(&mut self, t_s: f64) {
        if self.scorer.is_some() {
            return;
        }
        let origin = match self.clock {
            OutageClock::Gnss => 0.0,
            OutageClock::SinceStart => t_s,
        };
        let begin = t_s - origin;
        self.windows = self.schedule.windows(begin, begin + HORIZON_S).into_iter().map(|w| Window { start_s: w.start_s + origin, ..w }).collect();
        self.scorer = Some(Scorer::new(&self.windows, self.lever_b_m).keeping_scored());
    }

    /// Whether `fix` falls in a window: it is then withheld from the navigator. Every fix of
    /// reference quality (`reference`) is kept to score the solution at its time.
    pub fn withholds(&mut self, fix: &GnssFix, reference: bool) -> bool {
        let inside = self.windows.iter().any(|w| w.contains(fix.t_s));
        if reference && self.scorer.is_some() {
            let epoch = ReferenceEpoch { t_s: fix.t_s, position: fix.position, q_nb: None, sigma_horizontal_m: fix.sigma_horizontal_m() };
            let at = self.fixes.partition_point(|f| f.t_s <= epoch.t_s);
            self.fixes.insert(at, epoch);
        }
        self.withheld += u64::from(inside);
        inside
    }

    /// The solution at an IMU sample (`aided`: GNSS-aided); what is now scored goes to `out`.
    pub fn push_solution(&mut self, s: SolutionSample, aided: bool, out: impl FnMut(OutageMessage)) {
        self.start(s.t_s);
        self.solutions.push_back((s, aided));
        self.score_until(s.t_s - SCORING_DELAY_S, false, out);
    }

    /// The inputs have ended: everything kept is scored, and every window begun is summarized
    /// (a window the input ended in, or the 10 s after it, with what it had).
    pub fn finish(&mut self, out: impl FnMut(OutageMessage)) {
        self.score_until(f64::INFINITY, true, out);
    }

    /// Score the solution samples up to `t_s`, and report what that completes.
    fn score_until(&mut self, t_s: f64, ended: bool, mut out: impl FnMut(OutageMessage)) {
        let Some(scorer) = self.scorer.as_mut() else { return };
        while let Some(&(due, aided)) = self.solutions.front().filter(|(x, _)| x.t_s <= t_s) {
            self.solutions.pop_front();
            let n = self.fixes.partition_point(|f| f.t_s <= due.t_s);
            for f in self.fixes.drain(..n) {
                scorer.push_reference(f);
            }
            scorer.push_solution(due, aided);
        }
        for e in scorer.take_scored() {
            out(OutageMessage::fix(&self.windows[e.window], &e));
        }
        let scored_to = scorer.solution_t_s();
        let complete = |w: &Window| scored_to > w.end_s() + AFTER_WINDOW_S || (ended && scored_to > w.start_s);
        while self.windows.get(self.reported).is_some_and(complete) {
            let (scores, _) = scorer.finish();
            let (w, score) = (self.windows[self.reported], scores[self.reported]);
            self.reported += 1;
            self.summaries.push(score);
            out(OutageMessage::window(&w, score));
        }
    }

    /// The windows summarized so far.
    pub fn summaries(&self) -> &[WindowScore] {
        &self.summaries
    }

    /// Fixes withheld so far.
    pub fn withheld(&self) -> u64 {
        self.withheld
    }
}
