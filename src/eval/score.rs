//! A navigation solution scored against reference epochs (the dataset's RTK-fixed epochs, or
//! an independent trajectory: [`crate::input::reference`]), on the schedule the peer filters are
//! scored on, so that figures compare with the peer filters':
//!
//! - at every reference epoch the solution is interpolated linearly between the two solution
//!   samples around it and moved to the antenna with the lever arm;
//! - the horizontal error to the reference position counts, inside an outage window, towards
//!   that window's maximum and RMS (with the σ the solution predicted, where it gives one), and
//!   outside the windows towards the RMS with GNSS (while the solution is GNSS-aided);
//! - the [`AFTER_WINDOW_S`] after each window are scored too ([`AfterWindow`]): an outage is
//!   over only once the solution is back, and a filter that refuses the returning fixes keeps
//!   drifting there, unseen by the window's own figures;
//! - where the reference gives an attitude, the attitude error (the angle of the rotation
//!   between the two) is scored the same way.
//!
//! The solution and the reference epochs are pushed in time order and only the epochs not yet
//! passed are kept, so memory stays flat on inputs of any length. The same scorer serves gins's
//! own replay ([`crate::eval::replay::pass`]) and solutions of other programs (`gins replay
//! --score-nav`).

use gins_fusion::earth::{curvilinear_difference_n, displaced, Geodetic};
use crate::input::reference::ReferenceEpoch;
use gins_fusion::{Quat, Vec3};
use gins_gnss::outage::Window;
use std::collections::VecDeque;

/// One scored window.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WindowScore {
    /// Start (s).
    pub start_s: f64,
    /// Max horizontal error over its RTK epochs (m).
    pub max_horizontal_m: f64,
    /// RMS horizontal error (m).
    pub rms_horizontal_m: f64,
    /// Predicted horizontal σ at the end (m).
    pub predicted_sigma_horizontal_m: f64,
    /// Predicted horizontal σ at the epoch of the max error (m). Not the σ at the end when a
    /// zero-velocity update inside the window shrank it.
    pub sigma_at_max_horizontal_m: f64,
    /// The largest error/σ over the window's epochs, each error against the σ predicted at
    /// its own epoch, root-sum-squared with the reference's own σ: the window is inside 3σ when
    /// this is ≤ 3.
    pub max_normalized_horizontal: f64,
    /// Largest attitude error over the window's epochs (deg), where the reference gives one.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub max_attitude_error_deg: Option<f64>,
    /// Reference epochs scored.
    pub epochs: usize,
    /// The [`AFTER_WINDOW_S`] after it.
    pub after_window: AfterWindow,
}

/// How long after a window its return is scored (s): long enough for a filter that refuses
/// the returning fixes to be caught at it (10 s of refusals would show), short against the
/// drive's 30 s between a 60 s window's end and the next start.
pub const AFTER_WINDOW_S: f64 = 10.0;

/// The [`AFTER_WINDOW_S`] after a window, once GNSS is back.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AfterWindow {
    /// Max horizontal error over its reference epochs (m).
    pub max_horizontal_m: f64,
    /// The largest error/σ over them (σ as in the window: the solution's and the reference's):
    /// an excursion later in the interval shows here, not in the time to come back.
    pub max_normalized_horizontal: f64,
    /// From the window's end to the first epoch inside 3σ (s); absent when none was within
    /// the interval (or the solution gives no σ).
    pub back_inside_3_sigma_s: Option<f64>,
    /// GNSS positions refused by the filter over the interval (the gate, a quality check…).
    pub fixes_refused: u64,
    /// Reference epochs scored.
    pub epochs: usize,
}

impl WindowScore {
    /// Whether every scored epoch's error was inside the 3σ predicted at that epoch.
    pub fn inside_3_sigma(&self) -> bool {
        self.epochs > 0 && self.max_normalized_horizontal <= 3.0
    }
}

/// What one window has gathered so far.
#[derive(Debug, Clone, Copy, Default)]
struct Acc {
    max: f64,
    sigma_at_max: f64,
    max_normalized: f64,
    sum_sq: f64,
    n: usize,
    sigma_end: f64,
    max_attitude_deg: Option<f64>,
    after: AfterAcc,
}

/// What the interval after one window has gathered so far.
#[derive(Debug, Clone, Copy, Default)]
struct AfterAcc {
    max: f64,
    max_normalized: f64,
    n: usize,
    /// The first epoch inside 3σ.
    back_s: Option<f64>,
    /// Whether an epoch had no σ to compare with.
    without_sigma: bool,
    refused: u64,
}

impl AfterAcc {
    fn add(&mut self, t_s: f64, error_m: f64, sigma_m: f64) {
        self.max = self.max.max(error_m);
        self.n += 1;
        if sigma_m.is_nan() {
            self.without_sigma = true;
            return;
        }
        self.max_normalized = self.max_normalized.max(error_m / sigma_m);
        if error_m <= 3.0 * sigma_m {
            self.back_s.get_or_insert(t_s);
        }
    }

    fn finish(&self, end_s: f64) -> AfterWindow {
        let (back, normalized) = if self.without_sigma { (None, f64::NAN) } else { (self.back_s.map(|t| t - end_s), self.max_normalized) };
        AfterWindow { max_horizontal_m: self.max, max_normalized_horizontal: normalized, back_inside_3_sigma_s: back, fixes_refused: self.refused, epochs: self.n }
    }
}

/// A reference epoch inside a window, as scored ([`Scorer::take_scored`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScoredEpoch {
    /// Its time (s).
    pub t_s: f64,
    /// The window's index.
    pub window: usize,
    /// Horizontal error (m).
    pub error_m: f64,
    /// The error's σ: the solution's and the reference's (m).
    pub sigma_m: f64,
}

/// One solution sample: time (s), IMU position and attitude, predicted horizontal σ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolutionSample {
    /// Time (s).
    pub t_s: f64,
    /// Position of the IMU.
    pub position: Geodetic,
    /// Attitude (body to NED).
    pub q_nb: Quat,
    /// The solution's predicted horizontal σ (m; NaN if it gives none).
    pub sigma_horizontal_m: f64,
}

/// The scorer (module docs).
#[derive(Debug, Clone)]
pub struct Scorer {
    windows: Vec<Window>,
    lever_b_m: Vec3,
    reference: VecDeque<ReferenceEpoch>,
    acc: Vec<Acc>,
    sq_with: f64,
    n_with: usize,
    attitude_sq_with: f64,
    attitude_n_with: usize,
    previous: Option<SolutionSample>,
    last_error_m: f64,
    /// The epochs scored inside windows since the last [`Scorer::take_scored`], when kept.
    scored: Option<Vec<ScoredEpoch>>,
}

impl Scorer {
    /// A scorer for `windows`, with the IMU → antenna lever arm in the body frame (m).
    pub fn new(windows: &[Window], lever_b_m: Vec3) -> Self {
        Self {
            windows: windows.to_vec(),
            lever_b_m,
            reference: VecDeque::new(),
            acc: vec![Acc::default(); windows.len()],
            sq_with: 0.0,
            n_with: 0,
            attitude_sq_with: 0.0,
            attitude_n_with: 0,
            previous: None,
            last_error_m: f64::NAN,
            scored: None,
        }
    }

    /// Keep each epoch scored inside a window for [`Self::take_scored`] (a live experiment
    /// reports them one by one).
    pub fn keeping_scored(mut self) -> Self {
        self.scored = Some(Vec::new());
        self
    }

    /// The epochs scored inside windows since the last call (none unless
    /// [`Self::keeping_scored`]).
    pub fn take_scored(&mut self) -> Vec<ScoredEpoch> {
        self.scored.as_mut().map(std::mem::take).unwrap_or_default()
    }

    /// The time of the latest solution sample (s; −∞ before any).
    pub fn solution_t_s(&self) -> f64 {
        self.previous.map_or(f64::NEG_INFINITY, |p| p.t_s)
    }

    /// A reference epoch, pushed before the first solution sample after it.
    pub fn push_reference(&mut self, epoch: ReferenceEpoch) {
        self.reference.push_back(epoch);
    }

    /// A GNSS position the filter refused at `t_s` (s): counted in the interval after the
    /// windows it follows.
    pub fn push_refusal(&mut self, t_s: f64) {
        for (w, a) in self.windows.iter().zip(&mut self.acc) {
            if after(w, t_s) {
                a.after.refused += 1;
            }
        }
    }

    /// Whether `t_s` is inside a window.
    pub fn in_window(&self, t_s: f64) -> bool {
        self.windows.iter().any(|w| w.contains(t_s))
    }

    /// The solution at `s`: the reference epochs from the previous sample's time up to this
    /// one are scored, the position, attitude and σ interpolated between the two samples (σ
    /// too: a sample just after an update has the updated σ, and the epoch before the update
    /// the σ before it); `aided` says whether the solution is GNSS-aided here, for the RMS with
    /// GNSS. Epochs before the first sample are not scored.
    pub fn push_solution(&mut self, s: SolutionSample, aided: bool) {
        let Some(p) = self.previous else {
            self.reference.clear();
            self.previous = Some(s);
            return;
        };
        let antenna_at = |x: &SolutionSample| displaced(&x.position, &(x.q_nb * self.lever_b_m));
        // The antennas are worked out only where a reference epoch needs them.
        let mut here: Option<(Geodetic, Geodetic)> = None;
        while let Some(r) = self.reference.front() {
            if r.t_s > s.t_s {
                break;
            }
            let r = self.reference.pop_front().expect("peeked");
            if r.t_s < p.t_s {
                continue;
            }
            let (a0, a1) = *here.get_or_insert_with(|| (antenna_at(&p), antenna_at(&s)));
            let w = if s.t_s > p.t_s { (r.t_s - p.t_s) / (s.t_s - p.t_s) } else { 0.0 };
            let at = Geodetic {
                lat_rad: a0.lat_rad + w * (a1.lat_rad - a0.lat_rad),
                lon_rad: a0.lon_rad + w * (a1.lon_rad - a0.lon_rad),
                h_m: a0.h_m + w * (a1.h_m - a0.h_m),
            };
            let e = curvilinear_difference_n(&at, &r.position).xy().norm();
            let sigma_h = p.sigma_horizontal_m + w * (s.sigma_horizontal_m - p.sigma_horizontal_m);
            // The error's σ: the solution's and the reference's, independent.
            let sigma_e = sigma_h.hypot(r.sigma_horizontal_m);
            // The attitude at the epoch, slerped between the samples; the error is the angle of
            // the rotation from the solution's attitude to the reference's.
            let attitude_deg = r.q_nb.map(|q_ref| (q_ref * p.q_nb.slerp(&s.q_nb, w).inverse()).angle().to_degrees());
            self.last_error_m = e;
            for (i, win) in self.windows.iter().enumerate() {
                if after(win, r.t_s) {
                    self.acc[i].after.add(r.t_s, e, sigma_e);
                }
            }
            match self.windows.iter().position(|win| win.contains(r.t_s)) {
                Some(i) => {
                    let (a, sigma) = (&mut self.acc[i], sigma_h);
                    if let Some(d) = attitude_deg {
                        a.max_attitude_deg = Some(a.max_attitude_deg.map_or(d, |m| m.max(d)));
                    }
                    if e > a.max {
                        (a.max, a.sigma_at_max) = (e, sigma);
                    }
                    // NaN, and so it stays, for a solution without σ (f64::max would drop it).
                    let normalized = e / sigma_e;
                    a.max_normalized = if normalized.is_nan() || a.max_normalized.is_nan() { f64::NAN } else { a.max_normalized.max(normalized) };
                    a.sum_sq += e * e;
                    a.n += 1;
                    a.sigma_end = sigma;
                    if let Some(log) = &mut self.scored {
                        log.push(ScoredEpoch { t_s: r.t_s, window: i, error_m: e, sigma_m: sigma_e });
                    }
                }
                None if aided => {
                    self.sq_with += e * e;
                    self.n_with += 1;
                    if let Some(d) = attitude_deg {
                        self.attitude_sq_with += d * d;
                        self.attitude_n_with += 1;
                    }
                }
                None => {}
            }
        }
        self.previous = Some(s);
    }

    /// The horizontal error at the latest scored epoch (m; NaN before any).
    pub fn last_error_m(&self) -> f64 {
        self.last_error_m
    }

    /// The RMS attitude error with GNSS (deg), where the reference gives attitudes.
    pub fn rms_attitude_with_gnss_deg(&self) -> Option<f64> {
        (self.attitude_n_with > 0).then(|| (self.attitude_sq_with / self.attitude_n_with as f64).sqrt())
    }

    /// Per window its score, and the RMS horizontal error with GNSS (m).
    pub fn finish(&self) -> (Vec<WindowScore>, f64) {
        let scores = self
            .windows
            .iter()
            .zip(&self.acc)
            .map(|(w, a)| WindowScore {
                start_s: w.start_s,
                max_horizontal_m: a.max,
                rms_horizontal_m: (a.sum_sq / a.n.max(1) as f64).sqrt(),
                predicted_sigma_horizontal_m: a.sigma_end,
                sigma_at_max_horizontal_m: a.sigma_at_max,
                max_normalized_horizontal: a.max_normalized,
                max_attitude_error_deg: a.max_attitude_deg,
                epochs: a.n,
                after_window: a.after.finish(w.end_s()),
            })
            .collect();
        (scores, (self.sq_with / self.n_with.max(1) as f64).sqrt())
    }
}

/// Whether `t_s` falls in the [`AFTER_WINDOW_S`] after `w`: (end, end + AFTER_WINDOW_S].
fn after(w: &Window, t_s: f64) -> bool {
    t_s > w.end_s() && t_s <= w.end_s() + AFTER_WINDOW_S
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fix(t_s: f64, position: Geodetic) -> ReferenceEpoch {
        ReferenceEpoch { t_s, position, q_nb: None, sigma_horizontal_m: 0.0 }
    }

    /// A solution heading east at 10 m/s, sampled at 10 Hz, with the antenna 1 m ahead of the
    /// IMU; RTK epochs at 4 Hz — between samples — 2 m north of the true antenna inside the
    /// window (4, 6] s and 0.05 m outside. The scorer must interpolate, apply the lever arm in
    /// the body's heading and sort the epochs: max 2 m over the window's 8 epochs, RMS with GNSS
    /// 0.05 m; epochs before the first sample are not scored.
    #[test]
    fn errors_are_taken_at_the_antenna_between_samples_and_sorted_into_windows() {
        let origin = Geodetic { lat_rad: 0.7, lon_rad: -1.8, h_m: 1600.0 };
        let q_nb = Quat::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        let imu_at = |t: f64| displaced(&origin, &Vec3::new(0.0, 10.0 * t, 0.0));
        let antenna_at = |t: f64| displaced(&origin, &Vec3::new(0.0, 10.0 * t + 1.0, 0.0));
        let window = Window { start_s: 4.0, duration_s: 2.0 };
        let mut scorer = Scorer::new(&[window], Vec3::new(1.0, 0.0, 0.0));
        let mut references = (-2..=40).map(|i| i as f64 * 0.25).peekable();
        for k in 0..=100 {
            let t = k as f64 * 0.1;
            // The epochs up to this sample go in first, as the replay pushes them.
            while let Some(r) = references.next_if(|r| *r <= t + 1e-9) {
                let north = if window.contains(r) { 2.0 } else { 0.05 };
                scorer.push_reference(fix(r, displaced(&antenna_at(r), &Vec3::new(north, 0.0, 0.0))));
            }
            scorer.push_solution(SolutionSample { t_s: t, position: imu_at(t), q_nb, sigma_horizontal_m: 4.0 }, true);
        }
        let (windows, rms_with) = scorer.finish();
        assert_eq!(windows[0].epochs, 8);
        assert!((windows[0].max_horizontal_m - 2.0).abs() < 1e-6, "{:?}", windows[0]);
        assert!((windows[0].max_normalized_horizontal - 0.5).abs() < 1e-6);
        assert!((rms_with - 0.05).abs() < 1e-6, "{rms_with}");
    }

    /// The interval after a window: the solution east at 10 m/s, epochs at 4 Hz, a window
    /// (4, 6] s, σ 0.5 m. After it the error stays 2 m (outside 3σ) up to 7.0 s, then 0.05 m
    /// but for one 1.6 m epoch at 12 s: back inside 3σ at 7.25 s, 1.25 s after the end, the
    /// later excursion in the max error/σ (3.2); the max after is 2 m; refusals at 6.5 and 7 s
    /// count, the one at 16.5 s (past the 10 s) does not. A reference attitude 3° off in yaw in
    /// the window gives its max attitude error, one in the right attitude outside it an RMS
    /// with GNSS of 0.
    #[test]
    fn the_ten_seconds_after_a_window_say_when_the_solution_is_back() {
        let origin = Geodetic { lat_rad: 0.7, lon_rad: -1.8, h_m: 1600.0 };
        let q_nb = Quat::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        let at = |t: f64| displaced(&origin, &Vec3::new(0.0, 10.0 * t, 0.0));
        let window = Window { start_s: 4.0, duration_s: 2.0 };
        let mut scorer = Scorer::new(&[window], Vec3::zeros());
        let mut references = (1..=80).map(|i| i as f64 * 0.25).peekable();
        for k in 0..=200 {
            let t = k as f64 * 0.1;
            while let Some(r) = references.next_if(|r| *r < t - 1e-9) {
                let north = match r {
                    r if r > 4.0 && r <= 7.0 + 1e-9 => 2.0,
                    r if (r - 12.0).abs() < 1e-9 => 1.6,
                    _ => 0.05,
                };
                let yaw = if window.contains(r) { 93f64 } else { 90.0 };
                let q = Quat::from_euler_angles(0.0, 0.0, yaw.to_radians());
                scorer.push_reference(ReferenceEpoch { t_s: r, position: displaced(&at(r), &Vec3::new(north, 0.0, 0.0)), q_nb: Some(q), sigma_horizontal_m: 0.0 });
            }
            scorer.push_solution(SolutionSample { t_s: t, position: at(t), q_nb, sigma_horizontal_m: 0.5 }, true);
        }
        for t in [6.5, 7.0, 16.5] {
            scorer.push_refusal(t);
        }
        let (windows, _) = scorer.finish();
        let a = windows[0].after_window;
        assert_eq!(a.epochs, 40, "{a:?}");
        assert!((a.max_horizontal_m - 2.0).abs() < 1e-6, "{a:?}");
        assert!((a.back_inside_3_sigma_s.unwrap() - 1.25).abs() < 1e-9, "{a:?}");
        assert!((a.max_normalized_horizontal - 4.0).abs() < 1e-6, "{a:?}");
        assert_eq!(a.fixes_refused, 2);
        assert!((windows[0].max_attitude_error_deg.unwrap() - 3.0).abs() < 1e-6, "{:?}", windows[0]);
        assert!(scorer.rms_attitude_with_gnss_deg().unwrap() < 1e-6);
    }

    /// A solution never inside 3σ after the window is not back; without σ there is no verdict.
    /// The σ of an epoch between two samples is interpolated: just before an update shrank σ
    /// from 2 m to 0.02 m, an epoch with the old 1 m error is inside 3σ.
    #[test]
    fn not_back_is_absent_and_sigma_is_interpolated() {
        let mut a = AfterAcc::default();
        a.add(6.25, 2.0, 0.5);
        a.add(6.75, 2.0, 0.5);
        assert_eq!(a.finish(6.0).back_inside_3_sigma_s, None);
        let mut c = AfterAcc::default();
        c.add(6.25, 0.1, f64::NAN);
        assert_eq!(c.finish(6.0).back_inside_3_sigma_s, None, "no σ, no verdict");

        let origin = Geodetic { lat_rad: 0.7, lon_rad: -1.8, h_m: 1600.0 };
        let window = Window { start_s: 0.5, duration_s: 0.5 };
        let mut scorer = Scorer::new(&[window], Vec3::zeros());
        let off = displaced(&origin, &Vec3::new(1.0, 0.0, 0.0));
        scorer.push_solution(SolutionSample { t_s: 1.0, position: off, q_nb: Quat::identity(), sigma_horizontal_m: 2.0 }, true);
        scorer.push_reference(fix(1.01, origin));
        scorer.push_solution(SolutionSample { t_s: 1.1, position: origin, q_nb: Quat::identity(), sigma_horizontal_m: 0.02 }, true);
        let (windows, _) = scorer.finish();
        assert_eq!(windows[0].after_window.back_inside_3_sigma_s.map(|s| (s * 100.0).round()), Some(1.0), "{:?}", windows[0]);
    }
}
