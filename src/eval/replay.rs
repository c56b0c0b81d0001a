//! Replay of recorded data through the navigator and its scoring against RTK (the peer
//! filters' outage schedule, so figures compare with the peer filters'):
//!
//! - outage windows of L s start at `first_start_s` and then every `every_s`, as long as a
//!   window ends at least `end_margin_s` before the last RTK epoch; GNSS epochs in (a, b] are
//!   withheld from the filter;
//! - the solution is scored at the RTK-fixed epochs ([`crate::eval::score`]): per window the maximum
//!   and RMS horizontal error at the antenna and the filter's predicted σ; per L the mean of the
//!   per-window maxima; with GNSS, the RMS over the fixed epochs that were fused (a pass without
//!   outages).
//!
//! The IMU file is read as a stream and nothing per sample is kept, so memory stays flat on
//! inputs of any length.

use crate::eval::dataset::Dataset;
use crate::eval::score::{Scorer, SolutionSample};
pub use crate::eval::score::WindowScore;
use crate::input::gnss_file::GnssStream;
use crate::input::recording::Event;
use crate::report::solution::SolutionWriter;
use anyhow::Context;
use gins_fusion::eskf::control::Outcome;
use gins_fusion::eskf::state::POS;
use gins_fusion::eskf::MeasurementKind;
use gins_fusion::nav::{Mode, Navigator, NavigatorConfig};
use gins_fusion::Vec3;
use gins_gnss::outage::Window;

/// What a pass finds in the files: the first fix's time and the last reference epoch's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GnssSpan {
    /// Time of the first fix (s).
    pub first_s: f64,
    /// Time of the last reference epoch (s; the GNSS file's last RTK-fixed fix unless the
    /// dataset names a `reference`); −∞ if there is none.
    pub last_reference_s: f64,
}

impl Default for GnssSpan {
    /// Nothing seen yet.
    fn default() -> Self {
        Self { first_s: f64::NAN, last_reference_s: f64::NEG_INFINITY }
    }
}

/// The span of the dataset's files, each read through once.
pub fn gnss_span(d: &Dataset) -> anyhow::Result<GnssSpan> {
    let mut fixes = GnssStream::open(&d.gnss)?;
    let first = fixes.next_fix()?.map(|f| f.t_s);
    fixes.log_refusals();
    let first_s = first.with_context(|| format!("{}: no usable fixes", d.gnss.display()))?;
    Ok(GnssSpan { first_s, last_reference_s: d.reference_stream()?.last_epoch_s()? })
}

/// The windows of one length under the schedule.
pub fn windows(s: &crate::eval::dataset::OutageScoring, duration_s: f64, last_reference_s: f64) -> Vec<Window> {
    (0..)
        .map(|k| Window { start_s: s.first_start_s + k as f64 * s.every_s, duration_s })
        .take_while(|w| w.end_s() <= last_reference_s - s.end_margin_s + 1e-9)
        .collect()
}

/// One second of a pass, for the report's pictures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TracePoint {
    /// Time (s).
    pub t_s: f64,
    /// Horizontal error to the latest reference epoch (m), NaN before one.
    pub error_m: f64,
    /// Predicted σ_h (m).
    pub sigma_m: f64,
    /// Inside an outage window.
    pub in_window: bool,
    /// The solution's position (at the antenna's time, as scored).
    pub position: gins_fusion::earth::Geodetic,
}

/// A pass's 1 Hz trace.
pub type Trace = Vec<TracePoint>;

/// One pass over the data.
#[derive(Debug, Clone, PartialEq)]
pub struct Pass {
    /// Per window.
    pub windows: Vec<WindowScore>,
    /// RMS horizontal error at reference epochs outside windows, while navigating (m).
    pub rms_with_gnss_m: f64,
    /// RMS attitude error there (deg), where the reference gives attitudes.
    pub rms_attitude_with_gnss_deg: Option<f64>,
    /// IMU samples processed.
    pub imu_samples: u64,
    /// IMU rows refused.
    pub imu_refused: u64,
    /// IMU rows dropped as repeats of the previous row (`imu_clock = "polled"` or
    /// `"sensor_grid"`).
    pub imu_repeated: u64,
    /// IMU samples no read saw, restored on the sensor's grid (`imu_clock = "sensor_grid"`).
    pub imu_restored: crate::input::sensor_grid::GridCounts,
    /// The navigator's counters.
    pub counters: gins_fusion::nav::NavCounters,
    /// GNSS positions not fused, by reason ([`gins_fusion::eskf::control::RejectReason::name`]):
    /// the navigator's `gnss_rejected`, broken down (withheld fixes are not offered, so not
    /// counted).
    pub gnss_rejected_by_reason: std::collections::BTreeMap<&'static str, u64>,
    /// The fused GNSS positions' innovations: how many, Σ NIS and Σ log-likelihood
    /// −½ (NIS + ln det S + 3 ln 2π) (Harvey 1989, eq. 3.4.7).
    pub gnss_innovations: gins_fusion::eskf::control::InnovationSums,
    /// 1 Hz trace.
    pub trace: Trace,
    /// The reference epochs, one a second: (t, position).
    pub reference_track: Vec<(f64, gins_fusion::earth::Geodetic)>,
    /// The files' span.
    pub span: GnssSpan,
    /// The first sample navigating (GNSS-aided), and the attitude σ then (largest axis, deg).
    pub navigating_from: Option<(f64, f64)>,
    /// The white noise the filter ran with at the end: the configured figure, or the levelling
    /// rest's where larger.
    pub white_noise: Option<crate::daemon::messages::WhiteNoise>,
    /// The installation as the filter estimated it at the end ([`gins_fusion::nav::installation`]).
    pub installation: Option<gins_fusion::nav::installation::InstallationEstimate>,
    /// Each aid source's status at the end (tallies and Σ NIS of its fused updates).
    pub aid_status: gins_fusion::nav::aid::AidStatuses,
}

/// Replay the data once with `windows` withheld.
///
/// With `solution`, every IMU sample once navigating is written there ([`crate::report::solution`]).
pub fn pass(
    d: &Dataset,
    nav: NavigatorConfig,
    windows: &[Window],
    mut solution: Option<&mut SolutionWriter<Box<dyn std::io::Write + Send>>>,
    mcap: Option<McapPass<'_>>,
    mut progress: impl FnMut(f64),
) -> anyhow::Result<Pass> {
    let lever = Vec3::from(d.lever_arm_b_m);
    let mut navigator = Navigator::new(nav);
    let mut recording_to = mcap.map(|m| McapState::new(m));
    // The recording streamed once: each fix is fused (unless withheld) and, if RTK-fixed, kept
    // until the solution has passed its time to be scored. Memory stays flat whatever the
    // files' length.
    let mut scorer = Scorer::new(windows, lever);
    if recording_to.is_some() {
        scorer = scorer.keeping_scored();
    }
    let (mut samples, mut refused) = (0u64, 0u64);
    let mut rejected_by_reason = std::collections::BTreeMap::new();
    let mut innovations = gins_fusion::eskf::control::InnovationSums::default();
    let mut trace = Vec::new();
    let mut reference_track: Vec<(f64, gins_fusion::earth::Geodetic)> = Vec::new();
    let mut next_trace_s = f64::NEG_INFINITY;
    let mut span = GnssSpan::default();
    let mut reference = d.reference_stream()?;
    let imu_bytes = std::fs::metadata(&d.imu).map_or(0, |m| m.len()).max(1) as f64;
    // Parsed on a thread of its own, ahead of the filter (crate::input::read_ahead).
    let mut recording = crate::input::read_ahead::ReadAhead::new(d.recording()?, |r| r.imu().bytes_read())?;
    let start_s = d.start_s.unwrap_or(f64::NEG_INFINITY);
    let mut navigating_from = None;
    // A refused row has no usable time: before the first sample at the start, it is skipped.
    let mut reached_start = !start_s.is_finite();
    while let Some(event) = recording.next() {
        let event = event?;
        let before_start = match &event {
            Event::Gnss(f) | Event::TrailingGnss(f) => f.t_s < start_s,
            Event::Imu(s) => {
                reached_start |= s.t_s >= start_s;
                !reached_start
            }
            Event::ImuRefused(_) => !reached_start,
        };
        if before_start {
            continue;
        }
        let sample = match event {
            Event::Gnss(f) => {
                let withheld = scorer.in_window(f.t_s);
                if !withheld {
                    navigator.push_gnss(&f);
                }
                if let Some(m) = recording_to.as_mut() {
                    m.fix(&f, withheld);
                }
                span.first_s = span.first_s.min(f.t_s);
                continue;
            }
            Event::TrailingGnss(_) => continue,
            Event::ImuRefused(_) => {
                refused += 1;
                continue;
            }
            Event::Imu(sample) => sample,
        };
        if navigator.push_imu(&sample).is_err() {
            refused += 1;
            continue;
        }
        samples += 1;
        for diagnostic in navigator.drain_diagnostics() {
            if let Some(m) = recording_to.as_mut() {
                m.diagnostic(&diagnostic);
            }
            match (diagnostic.kind, diagnostic.outcome) {
                (MeasurementKind::GnssPosition, Outcome::Rejected(reason)) => {
                    *rejected_by_reason.entry(reason.name()).or_insert(0) += 1;
                    scorer.push_refusal(diagnostic.t_s);
                }
                (MeasurementKind::GnssPosition, Outcome::Fused) => innovations.add(&diagnostic),
                _ => {}
            }
        }
        if let (Some(w), Some(f)) = (solution.as_deref_mut(), navigator.filter()) {
            w.write(f).context("cannot write the solution")?;
        }
        let Some(filter) = navigator.filter() else { continue };
        if navigating_from.is_none() && navigator.mode() == Mode::Navigating {
            let sigma_att = filter.sigma_attitude_n().max();
            navigating_from = Some((sample.t_s, sigma_att.to_degrees()));
        }
        let n = &filter.nominal().nav;
        let sigma_h = filter.sigma(POS.start).hypot(filter.sigma(POS.start + 1));
        // The reference is the receiver's, on its clock: an epoch stamped t was valid at
        // t − τ, so the solution is scored where it puts the antenna at that time, p − v τ
        // (τ the filter's estimate of the time tag: `gins_fusion::nav::installation`).
        let tau = filter.nominal().installation.gnss_time_offset_s;
        let position = gins_fusion::earth::displaced(&n.position, &(-n.v_eb_n * tau));
        let here = SolutionSample { t_s: n.t_s, position, q_nb: n.q_nb, sigma_horizontal_m: sigma_h };
        // The reference epochs before this sample, in the order the recording's merge gives
        // the fixes ([`crate::input::recording`]).
        while let Some(r) = reference.next_before(here.t_s)? {
            span.last_reference_s = r.t_s;
            if reference_track.last().is_none_or(|(t, _)| r.t_s >= t + 1.0) {
                reference_track.push((r.t_s, r.position));
            }
            scorer.push_reference(r);
        }
        scorer.push_solution(here, navigator.mode() == Mode::Navigating);
        if let Some(m) = recording_to.as_mut() {
            m.sample(&navigator, filter);
            for e in scorer.take_scored() {
                m.outage(e.t_s, &crate::daemon::outages::OutageMessage::fix(&windows[e.window], &e));
            }
        }
        if n.t_s >= next_trace_s {
            next_trace_s = n.t_s + 1.0;
            trace.push(TracePoint { t_s: n.t_s, error_m: scorer.last_error_m(), sigma_m: sigma_h, in_window: windows.iter().any(|w| w.contains(n.t_s)), position });
            progress((recording.progress() as f64 / imu_bytes).clamp(0.0, 1.0));
        }
    }
    let recording = recording.finish()?;
    recording.gnss().log_refusals();
    anyhow::ensure!(span.first_s.is_finite(), "{}: no usable fixes", d.gnss.display());
    // Epochs after the last IMU sample are not scored, but they belong to the span.
    while let Some(r) = reference.next_before(f64::INFINITY)? {
        span.last_reference_s = r.t_s;
    }
    reference.log_refusals();
    let (window_scores, rms_with_gnss_m) = scorer.finish();
    if let Some(m) = recording_to.as_mut() {
        for (w, score) in windows.iter().zip(&window_scores) {
            m.outage(w.start_s, &crate::daemon::outages::OutageMessage::window(w, *score));
        }
    }
    Ok(Pass {
        span,
        windows: window_scores,
        rms_with_gnss_m,
        rms_attitude_with_gnss_deg: scorer.rms_attitude_with_gnss_deg(),
        imu_samples: samples,
        imu_refused: refused,
        imu_repeated: recording.imu().repeated_rows(),
        imu_restored: recording.imu().restored_samples(),
        counters: navigator.counters(),
        gnss_rejected_by_reason: rejected_by_reason,
        gnss_innovations: innovations,
        trace,
        reference_track,
        navigating_from,
        white_noise: navigator.filter().map(|f| crate::daemon::messages::WhiteNoise::of(f.noise())),
        installation: navigator.filter().map(gins_fusion::nav::installation::InstallationEstimate::of),
        aid_status: navigator.aid_status(),
    })
}

/// A pass recorded to MCAP: the recorder, and the rate of solution samples (Hz of input time).
#[derive(Clone, Copy)]
pub struct McapPass<'a> {
    /// Where to.
    pub recorder: &'a crate::report::mcap::McapRecorder,
    /// Solution samples per second.
    pub rate_hz: f64,
}

/// What a recorded pass keeps between samples.
struct McapState<'a> {
    to: McapPass<'a>,
    schedule: crate::daemon::output::Schedule,
    clock: crate::daemon::output::GpsClock,
    height_datum: gins_fusion::gnss_fix::HeightDatum,
    seq: u64,
}

impl<'a> McapState<'a> {
    fn new(to: McapPass<'a>) -> Self {
        Self { to, schedule: crate::daemon::output::Schedule::new(to.rate_hz), clock: Default::default(), height_datum: gins_fusion::gnss_fix::HeightDatum::Ellipsoid, seq: 0 }
    }

    fn fix(&mut self, f: &gins_fusion::gnss_fix::GnssFix, withheld: bool) {
        self.clock.observe(f);
        self.height_datum = f.height_datum;
        self.to.recorder.fix(f, withheld);
    }

    fn diagnostic(&mut self, d: &gins_fusion::eskf::control::Diagnostic) {
        if matches!(d.kind, MeasurementKind::GnssPosition | MeasurementKind::GnssVelocity) {
            if let Ok(bytes) = serde_json::to_vec(&crate::daemon::messages::Innovation::from_diagnostic(d)) {
                self.to.recorder.json(crate::report::mcap::Topic::Innovation, d.t_s, bytes);
            }
        }
    }

    fn sample(&mut self, navigator: &Navigator, filter: &gins_fusion::eskf::ErrorStateFilter) {
        let t_s = filter.nominal().nav.t_s;
        if !self.schedule.due(t_s) {
            return;
        }
        let state = navigator.solution().map(|s| crate::daemon::messages::State::from_solution(self.seq, &s, None, self.height_datum));
        self.seq += 1;
        self.to.recorder.solution(crate::daemon::output::Fused::of_filter(filter, navigator.mode(), self.height_datum, &self.clock), state);
    }

    fn outage(&mut self, t_s: f64, m: &crate::daemon::outages::OutageMessage) {
        if let Ok(bytes) = serde_json::to_vec(m) {
            self.to.recorder.json(crate::report::mcap::Topic::Outage, t_s, bytes);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::dataset::OutageScoring;

    #[test]
    fn the_drive_schedule_has_six_six_and_five_windows() {
        // The recorded drive's last RTK-fixed epoch is at 243807.5 s of week.
        let s = OutageScoring { first_start_s: 243_323.0, every_s: 90.0, durations_s: vec![10.0, 30.0, 60.0], end_margin_s: 1.0 };
        let counts: Vec<usize> = s.durations_s.iter().map(|&l| windows(&s, l, 243_807.5).len()).collect();
        assert_eq!(counts, [6, 6, 5]);
        let w = windows(&s, 60.0, 243_807.5);
        assert_eq!((w[0].start_s, w[4].start_s, w[4].end_s()), (243_323.0, 243_683.0, 243_743.0));
    }
}
