//! A navigation solution scored against RTK-fixed reference epochs, as issue 7 prescribes so
//! that figures compare with the peer filters':
//!
//! - at every RTK-fixed epoch the solution is interpolated linearly between the two solution
//!   samples around it and moved to the antenna with the lever arm;
//! - the horizontal error to the RTK position counts, inside an outage window, towards that
//!   window's maximum and RMS (with the σ the solution predicted, where it gives one), and
//!   outside the windows towards the RMS with GNSS (while the solution is GNSS-aided).
//!
//! The solution and the reference epochs are pushed in time order and only the epochs not yet
//! passed are kept, so memory stays flat on inputs of any length. The same scorer serves gins's
//! own replay ([`crate::eval::replay::pass`]) and solutions of other programs (`gins replay
//! --score-nav`).

use gins_fusion::earth::{curvilinear_difference_n, displaced, Geodetic};
use gins_fusion::gnss_fix::GnssFix;
use gins_fusion::{Quat, Vec3};
use gins_gnss::outage::Window;
use std::collections::VecDeque;

/// One scored window.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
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
    /// its own epoch: the window is inside 3σ when this is ≤ 3.
    pub max_normalized_horizontal: f64,
    /// RTK-fixed epochs scored.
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
}

/// One solution sample: time (s), IMU position and attitude.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolutionSample {
    /// Time (s).
    pub t_s: f64,
    /// Position of the IMU.
    pub position: Geodetic,
    /// Attitude (body to NED).
    pub q_nb: Quat,
}

/// The scorer (module docs).
#[derive(Debug, Clone)]
pub struct Scorer {
    windows: Vec<Window>,
    lever_b_m: Vec3,
    reference: VecDeque<GnssFix>,
    acc: Vec<Acc>,
    sq_with: f64,
    n_with: usize,
    previous: Option<SolutionSample>,
    last_error_m: f64,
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
            previous: None,
            last_error_m: f64::NAN,
        }
    }

    /// An RTK-fixed reference epoch, pushed before the first solution sample after it.
    pub fn push_reference(&mut self, fix: GnssFix) {
        self.reference.push_back(fix);
    }

    /// The solution at `s`: the reference epochs from the previous sample's time up to this
    /// one are scored. `sigma_h` gives the solution's predicted horizontal σ at `s` (m; NaN if
    /// it has none) and is asked only for epochs inside a window; `aided` says whether the
    /// solution is GNSS-aided here, for the RMS with GNSS. Epochs before the first sample are
    /// not scored.
    pub fn push_solution(&mut self, s: SolutionSample, sigma_h: impl Fn() -> f64, aided: bool) {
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
            self.last_error_m = e;
            match self.windows.iter().position(|win| win.contains(r.t_s)) {
                Some(i) => {
                    let (a, sigma) = (&mut self.acc[i], sigma_h());
                    if e > a.max {
                        (a.max, a.sigma_at_max) = (e, sigma);
                    }
                    // NaN, and so it stays, for a solution without σ (f64::max would drop it).
                    let normalized = e / sigma;
                    a.max_normalized = if normalized.is_nan() || a.max_normalized.is_nan() { f64::NAN } else { a.max_normalized.max(normalized) };
                    a.sum_sq += e * e;
                    a.n += 1;
                    a.sigma_end = sigma;
                }
                None if aided => {
                    self.sq_with += e * e;
                    self.n_with += 1;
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
                epochs: a.n,
            })
            .collect();
        (scores, (self.sq_with / self.n_with.max(1) as f64).sqrt())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gins_fusion::gnss_fix::FixType;

    fn fix(t_s: f64, position: Geodetic) -> GnssFix {
        GnssFix {
            t_s,
            week: None,
            position,
            sigma_pos_n_m: Vec3::repeat(0.01),
            velocity: None,
            fix: FixType::RtkFixed,
            satellites: None,
            geoid_height_m: None,
            height_datum: gins_fusion::gnss_fix::HeightDatum::Ellipsoid,
            reported: Default::default(),
        }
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
            scorer.push_solution(SolutionSample { t_s: t, position: imu_at(t), q_nb }, || 4.0, true);
        }
        let (windows, rms_with) = scorer.finish();
        assert_eq!(windows[0].epochs, 8);
        assert!((windows[0].max_horizontal_m - 2.0).abs() < 1e-6, "{:?}", windows[0]);
        assert!((windows[0].max_normalized_horizontal - 0.5).abs() < 1e-6);
        assert!((rms_with - 0.05).abs() < 1e-6, "{rms_with}");
    }
}
