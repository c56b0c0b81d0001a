//! The simulated GNSS receiver: fixes from a truth trajectory at a configured rate, with the
//! errors and delays of a real receiver.
//!
//! Per fix, valid at truth time t (the first truth epoch at or after each multiple of 1/rate):
//!
//! ```text
//! position = truth + w + c (+ an outlier jump)      w white N(0, σ_w²), c first-order Gauss–Markov
//! c_k      = φ c_{k−1} + σ_c √(1 − φ²) n,  φ = e^{−Δt/τ}   (exact discretization, Maybeck §4.10)
//! velocity = truth + N(0, σ_v²)
//! reported σ = √(σ_w² + σ_c²) per axis (what an honest receiver would report), σ_v for velocity
//! arrival  = t + latency
//! ```
//!
//! Outliers (multipath jumps) hit a fix with probability `outlier_probability` and move it by
//! `outlier_m` in a random horizontal direction; the reported σ does not change (a receiver does
//! not know it was fooled) and the fix is labelled as an outlier for scoring. Fixes valid
//! inside an outage window ([`crate::outage`]) are not produced at all and are counted.
//! Seeded (PCG-64): the same configuration, seed and truth give the same fixes.

use crate::fix::{FixType, GnssFix, ReportedAccuracy, Velocity};
use crate::outage::{OutageSchedule, OutageSet, ScheduleError};
use gins_fusion::earth::displaced;
use gins_fusion::strapdown::NavState;
use gins_fusion::Vec3;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64Mcg;

/// Configuration of the simulated receiver (the `[gnss]` table of scenario and daemon files).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SimReceiverConfig {
    /// Fix rate (Hz), 1–20.
    pub rate_hz: f64,
    /// Time from validity to arrival (s), ≥ 0.
    #[serde(default)]
    pub latency_s: f64,
    /// Fix type reported.
    #[serde(default = "default_fix")]
    pub fix: FixType,
    /// Satellites reported.
    #[serde(default = "default_satellites")]
    pub satellites: u8,
    /// White position noise per horizontal axis, 1σ (m).
    pub white_sigma_horizontal_m: f64,
    /// White position noise, vertical, 1σ (m).
    pub white_sigma_vertical_m: f64,
    /// Correlated (Gauss–Markov) position noise per horizontal axis, 1σ (m).
    #[serde(default)]
    pub correlated_sigma_horizontal_m: f64,
    /// Correlated position noise, vertical, 1σ (m).
    #[serde(default)]
    pub correlated_sigma_vertical_m: f64,
    /// Correlation time of the correlated noise (s).
    #[serde(default = "default_correlation")]
    pub correlation_s: f64,
    /// Velocity noise per axis, 1σ (m/s).
    pub velocity_sigma_m_per_s: f64,
    /// Probability that a fix is an outlier.
    #[serde(default)]
    pub outlier_probability: f64,
    /// Size of an outlier jump (m).
    #[serde(default)]
    pub outlier_m: f64,
    /// When fixes are withheld.
    #[serde(default)]
    pub outages: OutageSchedule,
}

fn default_fix() -> FixType {
    FixType::Fix3d
}
fn default_satellites() -> u8 {
    12
}
fn default_correlation() -> f64 {
    60.0
}

impl SimReceiverConfig {
    /// A typical single-frequency autonomous receiver at `rate_hz`: 1.5 m white and 1 m
    /// correlated (τ 60 s) per horizontal axis, twice that vertically, 0.1 m/s velocity, no
    /// latency, outliers or outages.
    pub fn typical(rate_hz: f64) -> Self {
        Self {
            rate_hz,
            latency_s: 0.0,
            fix: FixType::Fix3d,
            satellites: 12,
            white_sigma_horizontal_m: 1.5,
            white_sigma_vertical_m: 3.0,
            correlated_sigma_horizontal_m: 1.0,
            correlated_sigma_vertical_m: 2.0,
            correlation_s: 60.0,
            velocity_sigma_m_per_s: 0.1,
            outlier_probability: 0.0,
            outlier_m: 0.0,
            outages: OutageSchedule::None,
        }
    }

    /// The same receiver with white noise only (σ √(1.5² + 1²) m per horizontal axis, twice
    /// that vertically): what a Kalman filter that models GNSS errors as white assumes, and so
    /// the receiver for consistency experiments.
    pub fn white(rate_hz: f64) -> Self {
        let typical = Self::typical(rate_hz);
        Self {
            white_sigma_horizontal_m: typical.white_sigma_horizontal_m.hypot(typical.correlated_sigma_horizontal_m),
            white_sigma_vertical_m: typical.white_sigma_vertical_m.hypot(typical.correlated_sigma_vertical_m),
            correlated_sigma_horizontal_m: 0.0,
            correlated_sigma_vertical_m: 0.0,
            ..typical
        }
    }

    /// Check every figure.
    pub fn validate(&self) -> Result<(), SimConfigError> {
        let bad = |key: &'static str, why: &'static str| Err(SimConfigError::Value { key, why });
        if !(self.rate_hz >= 1.0 && self.rate_hz <= 20.0) {
            return bad("rate_hz", "must be in [1, 20] Hz");
        }
        if !(self.latency_s.is_finite() && self.latency_s >= 0.0 && self.latency_s < 10.0) {
            return bad("latency_s", "must be in [0, 10) s");
        }
        for (key, v) in [
            ("white_sigma_horizontal_m", self.white_sigma_horizontal_m),
            ("white_sigma_vertical_m", self.white_sigma_vertical_m),
            ("velocity_sigma_m_per_s", self.velocity_sigma_m_per_s),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(key, "must be > 0 (a receiver always has noise, and the filter needs σ > 0)");
            }
        }
        for (key, v) in [
            ("correlated_sigma_horizontal_m", self.correlated_sigma_horizontal_m),
            ("correlated_sigma_vertical_m", self.correlated_sigma_vertical_m),
            ("outlier_m", self.outlier_m),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(key, "must be ≥ 0");
            }
        }
        if !(self.correlation_s.is_finite() && self.correlation_s > 0.0) {
            return bad("correlation_s", "must be > 0");
        }
        if !(0.0..=1.0).contains(&self.outlier_probability) {
            return bad("outlier_probability", "must be in [0, 1]");
        }
        if self.fix == FixType::None {
            return bad("fix", "a simulated receiver reports a fix");
        }
        self.outages.validate().map_err(SimConfigError::Outages)
    }
}

/// Why a receiver configuration is refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SimConfigError {
    /// A figure out of range.
    #[error("gnss.{key}: {why}")]
    Value {
        /// The key.
        key: &'static str,
        /// The requirement.
        why: &'static str,
    },
    /// The outage schedule.
    #[error("gnss.outages: {0}")]
    Outages(ScheduleError),
}

/// A simulated fix with what only the simulator knows.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SimulatedFix {
    /// The fix as a receiver would deliver it.
    pub fix: GnssFix,
    /// When it reaches the filter (s): validity + latency.
    pub arrival_s: f64,
    /// Whether an outlier jump was added.
    pub outlier: bool,
}

/// What the receiver has done so far.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct SimReceiverStats {
    /// Fixes produced.
    pub produced: u64,
    /// Fix epochs withheld by the outage schedule.
    pub withheld: u64,
    /// Fixes with an outlier jump.
    pub outliers: u64,
}

/// The simulated receiver (module docs).
#[derive(Debug, Clone)]
pub struct SimReceiver {
    config: SimReceiverConfig,
    rng: Pcg64Mcg,
    /// A stream of its own for outliers, so that switching outliers on leaves every other
    /// error exactly as it was (paired experiments).
    outlier_rng: Pcg64Mcg,
    outages: OutageSet,
    next_k: u64,
    correlated_n_m: Vec3,
    last_fix_t_s: Option<f64>,
    stats: SimReceiverStats,
}

fn normal3(rng: &mut Pcg64Mcg) -> Vec3 {
    Vec3::new(StandardNormal.sample(rng), StandardNormal.sample(rng), StandardNormal.sample(rng))
}

impl SimReceiver {
    /// A receiver for truth over [t_begin, t_end] (the span its outage windows are drawn for).
    pub fn new(config: SimReceiverConfig, seed: u64, t_begin_s: f64, t_end_s: f64) -> Result<Self, SimConfigError> {
        config.validate()?;
        let mut rng = Pcg64Mcg::seed_from_u64(seed);
        let sc = Vec3::new(
            config.correlated_sigma_horizontal_m,
            config.correlated_sigma_horizontal_m,
            config.correlated_sigma_vertical_m,
        );
        // The correlated error starts in its stationary distribution.
        let correlated_n_m = normal3(&mut rng).component_mul(&sc);
        let outages = OutageSet::new(&config.outages, t_begin_s, t_end_s);
        // The first fix is due at the first multiple of 1/rate after the start.
        let next_k = (t_begin_s * config.rate_hz).floor().max(0.0) as u64 + 1;
        let outlier_rng = Pcg64Mcg::seed_from_u64(seed ^ 0x6f75_746c_6965_7273);
        Ok(Self { config, rng, outlier_rng, outages, next_k, correlated_n_m, last_fix_t_s: None, stats: SimReceiverStats::default() })
    }

    /// The outage windows in force.
    pub fn outages(&self) -> &OutageSet {
        &self.outages
    }

    /// Counters.
    pub fn stats(&self) -> SimReceiverStats {
        self.stats
    }

    /// The receiver's configuration.
    pub fn config(&self) -> &SimReceiverConfig {
        &self.config
    }

    /// Offer the truth at one epoch (in time order). Returns the fix due at this epoch, if one
    /// is due and not withheld.
    pub fn observe(&mut self, truth: &NavState) -> Option<SimulatedFix> {
        let due_s = self.next_k as f64 / self.config.rate_hz;
        // A tolerance of a microsecond absorbs the rounding of truth times built as k·dt.
        if truth.t_s + 1e-6 < due_s {
            return None;
        }
        while (self.next_k as f64 / self.config.rate_hz) <= truth.t_s + 1e-6 {
            self.next_k += 1;
        }
        if self.outages.contains(truth.t_s) {
            self.stats.withheld += 1;
            return None;
        }
        let c = &self.config;
        let sw = Vec3::new(c.white_sigma_horizontal_m, c.white_sigma_horizontal_m, c.white_sigma_vertical_m);
        let sc = Vec3::new(c.correlated_sigma_horizontal_m, c.correlated_sigma_horizontal_m, c.correlated_sigma_vertical_m);
        if let Some(last) = self.last_fix_t_s {
            let phi = (-(truth.t_s - last) / c.correlation_s).exp();
            self.correlated_n_m = self.correlated_n_m * phi + normal3(&mut self.rng).component_mul(&sc) * (1.0 - phi * phi).sqrt();
        }
        self.last_fix_t_s = Some(truth.t_s);
        let mut error_n_m = normal3(&mut self.rng).component_mul(&sw) + self.correlated_n_m;
        let outlier = c.outlier_probability > 0.0 && self.outlier_rng.random::<f64>() < c.outlier_probability;
        if outlier {
            let direction = self.outlier_rng.random::<f64>() * std::f64::consts::TAU;
            error_n_m += Vec3::new(direction.cos(), direction.sin(), 0.0) * c.outlier_m;
            self.stats.outliers += 1;
        }
        let velocity_error = normal3(&mut self.rng) * c.velocity_sigma_m_per_s;
        let sigma = (sw.component_mul(&sw) + sc.component_mul(&sc)).map(f64::sqrt);
        let fix = GnssFix {
            t_s: truth.t_s,
            week: None,
            position: displaced(&truth.position, &error_n_m),
            sigma_pos_n_m: sigma,
            velocity: Some(Velocity {
                v_eb_n_m_per_s: truth.v_eb_n + velocity_error,
                sigma_n_m_per_s: Vec3::repeat(c.velocity_sigma_m_per_s),
                has_down: true,
            }),
            fix: c.fix,
            satellites: Some(c.satellites),
            geoid_height_m: None,
            height_datum: gins_fusion::gnss_fix::HeightDatum::Ellipsoid,
            reported: ReportedAccuracy {
                horizontal_m: Some(sigma.xy().norm()),
                vertical_m: Some(sigma.z),
                speed_m_per_s: Some(c.velocity_sigma_m_per_s),
                hdop: None,
            },
        };
        self.stats.produced += 1;
        Some(SimulatedFix { fix, arrival_s: truth.t_s + c.latency_s, outlier })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gins_fusion::earth::{curvilinear_difference_n, Geodetic};
    use gins_fusion::Quat;

    fn truth(t_s: f64) -> NavState {
        NavState { t_s, position: Geodetic::from_deg(54.2, 37.6, 200.0), v_eb_n: Vec3::new(10.0, 0.0, 0.0), q_nb: Quat::identity() }
    }

    /// Fixes at the configured rate from 100 Hz truth, with latency.
    #[test]
    fn rate_and_latency() {
        let mut c = SimReceiverConfig::typical(5.0);
        c.latency_s = 0.15;
        let mut r = SimReceiver::new(c, 1, 0.0, 100.0).unwrap();
        let fixes: Vec<_> = (1..=10_000).filter_map(|k| r.observe(&truth(k as f64 * 0.01))).collect();
        assert_eq!(fixes.len(), 500);
        assert!(fixes.windows(2).all(|w| (w[1].fix.t_s - w[0].fix.t_s - 0.2).abs() < 1e-9));
        assert!(fixes.iter().all(|f| (f.arrival_s - f.fix.t_s - 0.15).abs() < 1e-12));
    }

    /// The injected error matches the reported σ: the normalized squared error per axis
    /// averages 1 (χ² with 3·N degrees of freedom; N = 20 000 fixes give a 1σ spread of 0.6 %,
    /// the correlated part widens it — bound 5 %).
    #[test]
    fn reported_sigma_is_consistent_with_the_injected_noise() {
        let c = SimReceiverConfig::typical(10.0);
        let mut r = SimReceiver::new(c, 42, 0.0, 1e6).unwrap();
        let mut sum = Vec3::zeros();
        let mut n = 0.0;
        for k in 1..=200_000 {
            let t = truth(k as f64 * 0.1);
            if let Some(f) = r.observe(&t) {
                let e = curvilinear_difference_n(&f.fix.position, &t.position);
                sum += e.component_div(&f.fix.sigma_pos_n_m).map(|z| z * z);
                n += 1.0;
            }
        }
        let mean = sum / n;
        assert!(mean.iter().all(|m| (m - 1.0).abs() < 0.05), "mean normalized squared error {mean:?}");
    }

    #[test]
    fn outliers_and_outages_happen_as_configured() {
        let mut c = SimReceiverConfig::typical(5.0);
        c.outlier_probability = 0.01;
        c.outlier_m = 50.0;
        c.outages = "windows:100+30".parse().unwrap();
        let mut r = SimReceiver::new(c, 3, 0.0, 1000.0).unwrap();
        let fixes: Vec<_> = (1..=100_000).filter_map(|k| r.observe(&truth(k as f64 * 0.01))).collect();
        let s = r.stats();
        assert_eq!(s.withheld, 150, "30 s at 5 Hz");
        assert!(fixes.iter().all(|f| !(f.fix.t_s > 100.0 && f.fix.t_s <= 130.0)));
        assert!((20..=80).contains(&s.outliers), "{} outliers in ≈ 4850 fixes at 1 %", s.outliers);
        for f in fixes.iter().filter(|f| f.outlier) {
            let e = curvilinear_difference_n(&f.fix.position, &truth(f.fix.t_s).position).xy().norm();
            assert!(e > 35.0, "outlier moved {e} m");
        }
        assert_eq!(fixes.len() as u64, s.produced);
    }

    #[test]
    fn bad_configuration_names_the_key() {
        let mut c = SimReceiverConfig::typical(50.0);
        assert_eq!(c.validate(), Err(SimConfigError::Value { key: "rate_hz", why: "must be in [1, 20] Hz" }));
        c.rate_hz = 5.0;
        c.white_sigma_horizontal_m = 0.0;
        assert!(c.validate().unwrap_err().to_string().starts_with("gnss.white_sigma_horizontal_m"));
    }
}
