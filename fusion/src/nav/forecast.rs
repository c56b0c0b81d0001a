//! The outage forecast check: a test of the filter's σ on the very thing it is for, a
//! prediction without GNSS, run all the time on the vehicle's own data.
//!
//! While the navigator is GNSS-aided, a shadow copy of it runs from a fused fix as if the
//! satellites had gone: the same IMU samples, the same zero-velocity and non-holonomic
//! updates, no GNSS. A later fused fix is compared with the shadow's prediction: the
//! horizontal innovation against its predicted covariance S = H P Hᵀ + R, whose NIS is χ²(2)
//! when the filter's σ is right (Bar-Shalom, Li & Kirubarajan 2001 §5.4: the consistency test
//! of the innovations, here over a multi-step prediction). The fixes themselves test the
//! filter only over their own interval, where the process noise barely shows
//! (docs/datasets.md: with the datasheet's white noise the drive's fused fixes have a NIS of
//! 3.5, near its 3, while its outages reach 18–25σ); the forecast tests it over the interval
//! an outage spans.
//!
//! A forecast is scored at the first fix, after at least [`MIN_HORIZON_S`], where the
//! prediction's own variance is [`PREDICTION_SHARE`] of S: before that the fix's σ hides
//! the inertial error (an RTK fix is there within seconds, a metre-level fix may take a
//! minute), and at [`MAX_HORIZON_S`] at the latest. A forecast over which the fixes stopped
//! (an outage) is dropped, so it never learns from an outage it would be scored on.
//!
//! Up to [`TESTS`] forecasts make one decision, by the two-sided χ² test of their NIS sum at
//! [`DECISION_PROBABILITY`]: beyond its upper bound the white noise (ARW, VRW on every axis)
//! is scaled up by the ratio of the observed to the predicted variance, below its lower bound
//! down by it, never below the datasheet's, never above the sensor's range, and never below
//! the figure the filter started with unless that was measured on the move (below). The white noise stands for every error that
//! grows as a random walk over an outage, so that is the term the forecasts set; scaling a
//! variance that also holds the initial uncertainty by the full ratio under-corrects, so the
//! scale approaches its value from one side over several decisions. Each rescale is counted.
//!
//! Lowering below a start that was configured, from the datasheet or measured at rest is not
//! allowed: those are lower bounds on what the installed sensor shows, and on the recorded
//! drive the forecasts found the rest-measured σ too large at 10 s while the 60 s outages need
//! it (the error does not grow as a white noise's would; docs/datasets.md, "The outage
//! forecasts"). A white noise measured on the move ([`super::in_motion`]'s second differences)
//! is an upper bound instead, the engine's vibration above the band the error growth feels
//! included, so from such a start the forecasts may lower it down to the datasheet's: on the
//! drive started at 16 m/s, from ARW 12.5 / 56.7 / 4.2 °/√h to 1.7 / 7.7 / 0.57 °/√h
//! (docs/datasets.md, "Started on the move, untuned").

use super::{Navigator, NavigatorConfig};
use crate::gnss_fix::GnssFix;
use crate::imu::ImuSample;

/// The shortest forecast (s): the shortest outage the drive and the simulator score.
pub const MIN_HORIZON_S: f64 = 10.0;

/// The longest forecast (s): the longest outage they score.
pub const MAX_HORIZON_S: f64 = 60.0;

/// The share of S the prediction's own variance must have for the forecast to be scored
/// (trace of H P Hᵀ against the trace of S, horizontal): at 0.8 the fix's σ is half the
/// prediction's.
pub const PREDICTION_SHARE: f64 = 0.8;

/// A gap between fused fixes longer than this drops the forecast (s): an outage.
const FIX_GAP_S: f64 = 1.0;

/// Forecasts per decision at the most: the χ²(10) test's 0.05 % bounds are 0.15 and 3.1
/// times its mean.
pub const TESTS: usize = 5;

/// The decision's two-sided probability per test. Up to [`TESTS`] tests make one decision;
/// simulated on χ²(2) draws (20 000 blocks), a sound filter rescales in 0.23 % of the blocks
/// (3 % of 600 s flights of 10 s forecasts, 12 blocks each), an error 2σ_true/σ (its NIS four
/// times the mean) in 67 % of them after 2.8 forecasts on average, 3σ_true/σ in 97 %.
pub const DECISION_PROBABILITY: f64 = 0.999;

/// The shadow's covariance step (samples), at the least.
const SHADOW_COVARIANCE_EVERY: u32 = 20;

/// How often a forecast past its shortest horizon is checked for its prediction share (s):
/// each check propagates the shadow's covariance to the fix.
const CHECK_EVERY_S: f64 = 1.0;

/// The two-sided χ²(2k) bounds at [`DECISION_PROBABILITY`] for the NIS sum of `k` forecasts:
/// a table for 1…[`TESTS`], computed once (each quantile is an iterative inversion).
fn decision_bounds(k: usize) -> (f64, f64) {
    let bounds = |k: usize| {
        let tail = 0.5 * (1.0 - DECISION_PROBABILITY);
        (crate::stats::chi2_quantile(tail, 2 * k), crate::stats::chi2_quantile(1.0 - tail, 2 * k))
    };
    static TABLE: std::sync::OnceLock<[(f64, f64); TESTS]> = std::sync::OnceLock::new();
    match k {
        1..=TESTS => TABLE.get_or_init(|| std::array::from_fn(|i| bounds(i + 1)))[k - 1],
        _ => bounds(k),
    }
}

/// The running forecast and the evidence so far.
#[derive(Debug, Default)]
pub(super) struct Forecast {
    /// This is a shadow's: it runs no forecast of its own.
    of_shadow: bool,
    /// The shadow navigator, from the fused fix at `started_t_s`.
    shadow: Option<Box<Navigator>>,
    started_t_s: f64,
    /// The last fused fix and the last share check (s).
    last_fix_t_s: f64,
    last_check_t_s: f64,
    /// The horizontal NIS of the forecasts since the last decision.
    nis: Vec<f64>,
    /// The white noise's PSD scale, never below `floor`.
    pub(super) psd_scale: f64,
    /// The lowest `psd_scale` the forecasts may set: 1 for a white noise that is configured,
    /// from the datasheet or measured at rest (a lower bound on what the installed sensor
    /// shows), 0 for one measured on the move (an upper bound: the second differences also
    /// hold vibration above the band the error growth feels), which they lower towards the
    /// datasheet's.
    floor: f64,
    /// The observed over the predicted variance of the last complete block of forecasts (or
    /// of the forecasts that made the last decision).
    last_ratio: Option<f64>,
    /// The last sample's interval (s), for the range bound.
    last_dt_s: f64,
}

impl Forecast {
    pub(super) fn new() -> Self {
        Self { psd_scale: 1.0, floor: 1.0, ..Self::default() }
    }
}

impl Navigator {
    /// Feed the shadow one IMU sample; a shadow that lost its filter (an IMU gap it could not
    /// bridge) is dropped.
    pub(super) fn forecast_imu(&mut self, raw: &ImuSample) {
        self.forecast.last_dt_s = raw.dt_s;
        let Some(shadow) = self.forecast.shadow.as_mut() else { return };
        let _ = shadow.push_imu(raw);
        if shadow.core.phase.filter().is_none() {
            self.forecast.shadow = None;
        }
    }

    /// After a fix the navigator fused: score the shadow's forecast once its prediction
    /// dominates the fix's σ (module docs), decide on the forecasts so far, and start the
    /// next forecast from here.
    pub(super) fn forecast_fix(&mut self, fix: &GnssFix) {
        if self.forecast.of_shadow || !self.config.white_noise_forecasts {
            return;
        }
        let gap = fix.t_s - self.forecast.last_fix_t_s > FIX_GAP_S;
        self.forecast.last_fix_t_s = fix.t_s;
        if let Some(mut shadow) = self.forecast.shadow.take().filter(|_| !gap) {
            let age = fix.t_s - self.forecast.started_t_s;
            if age < MIN_HORIZON_S || (age < MAX_HORIZON_S && fix.t_s - self.forecast.last_check_t_s < CHECK_EVERY_S) {
                self.forecast.shadow = Some(shadow);
                return;
            }
            self.forecast.last_check_t_s = fix.t_s;
            match shadow.horizontal_forecast(fix) {
                Some((nis, share)) if share >= PREDICTION_SHARE || age >= MAX_HORIZON_S => {
                    self.forecast.nis.push(nis);
                    if !self.replaying() {
                        self.counters.forecasts += 1;
                    }
                    self.decide();
                }
                Some(_) if age < MAX_HORIZON_S => {
                    self.forecast.shadow = Some(shadow);
                    return;
                }
                _ => {}
            }
        }
        self.start_forecast(fix.t_s);
    }

    /// `noise` with its white terms scaled by what the forecasts found, never below the
    /// datasheet's: a filter started again keeps it. `in_motion`: `noise` was measured on the
    /// move, an upper bound the forecasts may have lowered (`Forecast::floor`).
    pub(super) fn forecast_scaled(&self, noise: &crate::eskf::process::ProcessNoise, in_motion: bool) -> crate::eskf::process::ProcessNoise {
        let scale = if in_motion { self.forecast.psd_scale } else { self.forecast.psd_scale.max(1.0) };
        let density = scale.sqrt();
        let datasheet = &self.config.noise;
        let (gyro, accel) = super::range_bounded(&self.config.imu_limits, self.forecast.last_dt_s, noise.gyro_white * density, noise.accel_white * density);
        crate::eskf::process::ProcessNoise { gyro_white: gyro.sup(&datasheet.gyro_white), accel_white: accel.sup(&datasheet.accel_white), ..*noise }
    }

    /// A filter starts with a white noise measured on the move (`in_motion`) or not: the
    /// forecasts' floor follows ([`Forecast::floor`]), and a scale below 1 learnt for a
    /// measure on the move does not lower one that is not.
    pub(super) fn forecast_floor(&mut self, in_motion: bool) {
        self.forecast.floor = if in_motion { 0.0 } else { 1.0 };
        self.forecast.psd_scale = self.forecast.psd_scale.max(self.forecast.floor);
    }

    /// The decision on the forecasts since the last one (module docs): up as soon as their
    /// NIS sum passes the upper bound for their number, down only on a whole block of
    /// [`TESTS`] (a single small χ²(2) is common in a sound filter).
    fn decide(&mut self) {
        let k = self.forecast.nis.len();
        if k == 0 {
            return;
        }
        let dof = 2 * k;
        let total: f64 = self.forecast.nis.iter().sum();
        let (low, high) = decision_bounds(k);
        let decided = total > high || (k >= TESTS && total < low);
        if k >= TESTS || decided {
            self.forecast.nis.clear();
            self.forecast.last_ratio = Some(total / dof as f64);
        }
        let (limits, dt, datasheet) = (self.config.imu_limits, self.forecast.last_dt_s, self.config.noise);
        let Some(filter) = self.core.phase.filter_mut().filter(|_| decided) else { return };
        let before = self.forecast.psd_scale;
        let after = (before * total / dof as f64).max(self.forecast.floor);
        let density = (after / before).sqrt();
        let noise = *filter.noise();
        let (gyro, accel) = super::range_bounded(&limits, dt, noise.gyro_white * density, noise.accel_white * density);
        filter.set_white_noise(gyro.sup(&datasheet.gyro_white), accel.sup(&datasheet.accel_white));
        self.forecast.psd_scale = after;
        if after != before && !self.replaying() {
            self.counters.white_noise_rescaled += 1;
        }
    }

    /// The observed over the predicted variance of the last block of forecasts (their mean
    /// NIS over its 2 dof): 1 when σ held over the span of an outage, above when the filter
    /// would have been overconfident. `None` before the first block.
    pub fn forecast_variance_ratio(&self) -> Option<f64> {
        self.forecast.last_ratio
    }

    /// Forget the running forecast (the state it started from is gone).
    pub(super) fn drop_forecast(&mut self) {
        self.forecast.shadow = None;
    }

    /// A new shadow from the current state, while GNSS-aided.
    fn start_forecast(&mut self, t_s: f64) {
        if self.core.phase.mode() != super::Mode::Navigating {
            return;
        }
        // The covariance at 5 Hz at most: the outage figures move by under 2 % between every
        // sample and every 20th (docs/datasets.md, `covariance_every`).
        let config = NavigatorConfig { covariance_every: self.config.covariance_every.max(SHADOW_COVARIANCE_EVERY), ..self.config };
        let mut shadow = Navigator::with_gates(config, self.gates);
        shadow.core = self.core.clone();
        if let Some(f) = shadow.core.phase.filter_mut() {
            f.set_covariance_every(config.covariance_every);
        }
        shadow.forecast.of_shadow = true;
        shadow.rewind = super::rewind::History::none();
        shadow.clock = self.clock;
        self.forecast.shadow = Some(Box::new(shadow));
        (self.forecast.started_t_s, self.forecast.last_check_t_s) = (t_s, t_s);
    }

    /// The horizontal NIS of `fix` against this navigator's prediction, as the position update
    /// would see it ([`Self::fuse_gnss`]) without applying it, and the prediction's share of
    /// S (traces).
    fn horizontal_forecast(&mut self, fix: &GnssFix) -> Option<(f64, f64)> {
        let filter = self.core.phase.filter_mut()?;
        let pos = super::aid::gnss::position_measurement(&self.config, filter, fix);
        filter.flush_covariance();
        let predicted = pos.h * filter.covariance() * pos.h.transpose();
        let p_h = predicted.fixed_view::<2, 2>(0, 0).into_owned();
        let s_h = p_h + pos.r.fixed_view::<2, 2>(0, 0);
        let e = pos.innovation.fixed_rows::<2>(0).into_owned();
        let nis = (e.transpose() * s_h.try_inverse()? * e)[(0, 0)];
        let share = p_h.trace() / s_h.trace();
        (nis.is_finite() && share.is_finite()).then_some((nis, share))
    }
}
