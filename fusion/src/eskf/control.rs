//! When to fuse: the checks a GNSS fix must pass before its numbers touch the filter, the
//! chi-square gate on its innovation, the controlled reset after prolonged rejection, and the
//! one diagnostic record every update attempt produces (PX4 EKF2's control/fusion split).

use super::measurement::MeasurementKind;
use crate::gnss_fix::{FixType, GnssFix};
use crate::stats::chi2_quantile;

/// Configuration of GNSS fusion.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GnssControlConfig {
    /// Worst fix type fused.
    pub min_fix: FixType,
    /// Fewest satellites fused (fixes that do not report a count pass).
    pub min_satellites: u8,
    /// Largest reported horizontal σ fused (m).
    pub max_sigma_horizontal_m: f64,
    /// Gate: fuse when the NIS is below the chi-square quantile of this probability; 1 turns
    /// the gate off (every fix that passes the quality checks is fused).
    pub gate_probability: f64,
    /// After this long with every position fix gated out, reset position and velocity to GNSS (s).
    pub reset_after_s: f64,
    /// Fuse the fix's velocity too, when it has one.
    pub fuse_velocity: bool,
    /// Multiplies the fix's σ (receivers' figures are often optimistic; 1 = as reported).
    pub sigma_scale: f64,
    /// Oldest fix (time of validity behind the newest IMU sample) fused by rewinding (s).
    pub max_delay_s: f64,
    /// Newest fix (time of validity ahead of the newest IMU sample) fused (s): a fix may lead
    /// the IMU stream by the queueing between two sources, not by more.
    pub max_ahead_s: f64,
}

impl Default for GnssControlConfig {
    fn default() -> Self {
        Self {
            min_fix: FixType::Fix3d,
            min_satellites: 4,
            max_sigma_horizontal_m: 50.0,
            gate_probability: 0.9999,
            reset_after_s: 10.0,
            fuse_velocity: true,
            sigma_scale: 1.0,
            max_delay_s: 0.5,
            max_ahead_s: 0.25,
        }
    }
}

/// Why an update was not fused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RejectReason {
    /// The fix failed validation (non-finite, out of range).
    Invalid,
    /// Fix type below the configured minimum.
    FixType,
    /// Too few satellites.
    Satellites,
    /// Reported accuracy worse than the configured limit.
    ReportedAccuracy,
    /// The normalized innovation exceeded the gate.
    Gate,
    /// Older than the rewind buffer allows.
    TooOld,
    /// Later than the newest IMU sample by more than `max_ahead_s`: another clock.
    AheadOfImu,
    /// Not after the previous fix.
    OutOfOrder,
    /// The filter is not aligned yet.
    NotAligned,
    /// The innovation covariance was singular.
    Singular,
    /// Fusing it would have made the filter non-finite; taken back.
    WouldDiverge,
}

impl RejectReason {
    /// Stable short name, for counters.
    pub fn name(self) -> &'static str {
        match self {
            RejectReason::Invalid => "invalid",
            RejectReason::FixType => "fix_type",
            RejectReason::Satellites => "satellites",
            RejectReason::ReportedAccuracy => "reported_accuracy",
            RejectReason::Gate => "gate",
            RejectReason::TooOld => "too_old",
            RejectReason::AheadOfImu => "ahead_of_imu",
            RejectReason::OutOfOrder => "out_of_order",
            RejectReason::NotAligned => "not_aligned",
            RejectReason::Singular => "singular",
            RejectReason::WouldDiverge => "would_diverge",
        }
    }
}

/// What happened to an update attempt.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case", tag = "outcome", content = "reason")]
pub enum Outcome {
    /// Fused.
    Fused,
    /// Not fused.
    Rejected(RejectReason),
    /// Position and velocity were reset to the fix after prolonged rejection (or at heading
    /// initialization).
    Reset,
}

/// One record per update attempt (PX4 EKF2's estimator_aid_source idea).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Diagnostic {
    /// Time of validity of the measurement (s).
    pub t_s: f64,
    /// What was measured.
    pub kind: MeasurementKind,
    /// Number of components used (the rest of the arrays is NaN).
    pub dims: usize,
    /// Innovation y (NED m or m/s; body for the non-holonomic constraint).
    pub innovation: [f64; 3],
    /// Predicted innovation σ, √diag(S).
    pub innovation_sigma: [f64; 3],
    /// Normalized innovation squared yᵀS⁻¹y (NaN when not computed).
    pub nis: f64,
    /// ln det S (NaN when not computed): see [`crate::eskf::filter::UpdateStats::ln_det_s`].
    pub ln_det_s: f64,
    /// NIS divided by the gate threshold: > 1 means gated out.
    pub test_ratio: f64,
    /// The decision.
    pub outcome: Outcome,
}

impl Diagnostic {
    /// A record for an attempt rejected before any innovation was computed.
    pub fn rejected_early(t_s: f64, kind: MeasurementKind, reason: RejectReason) -> Self {
        Self {
            t_s,
            kind,
            dims: 0,
            innovation: [f64::NAN; 3],
            innovation_sigma: [f64::NAN; 3],
            nis: f64::NAN,
            ln_det_s: f64::NAN,
            test_ratio: f64::NAN,
            outcome: Outcome::Rejected(reason),
        }
    }
}

/// Sums over fused measurements' innovations, for the filter's consistency: the mean NIS is
/// the measurement's dimension when the predicted innovation covariance S is right (Bar-Shalom,
/// Li & Kirubarajan 2001, §5.4.2); the mean log-likelihood ranks noise models by how well they
/// predict the measurements, without the outage score.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct InnovationSums {
    /// Measurements summed.
    pub count: u64,
    /// Σ NIS.
    pub nis: f64,
    /// Σ −½ (NIS + ln det S + dims · ln 2π).
    pub log_likelihood: f64,
}

impl InnovationSums {
    /// Add a fused measurement's record.
    pub fn add(&mut self, d: &Diagnostic) {
        self.count += 1;
        self.nis += d.nis;
        self.log_likelihood -= 0.5 * (d.nis + d.ln_det_s + d.dims as f64 * (2.0 * std::f64::consts::PI).ln());
    }

    /// Both sums together.
    pub fn merged(&self, other: &Self) -> Self {
        Self { count: self.count + other.count, nis: self.nis + other.nis, log_likelihood: self.log_likelihood + other.log_likelihood }
    }

    /// Mean NIS per measurement (NaN when none).
    pub fn mean_nis(&self) -> f64 {
        self.nis / self.count as f64
    }

    /// Mean log-likelihood per measurement (NaN when none).
    pub fn mean_log_likelihood(&self) -> f64 {
        self.log_likelihood / self.count as f64
    }
}

/// The chi-square gate threshold for `dims` components at `probability`; infinite (no gate)
/// at a probability of 1.
pub fn gate_threshold(probability: f64, dims: usize) -> f64 {
    if probability >= 1.0 {
        return f64::INFINITY;
    }
    chi2_quantile(probability, dims)
}

/// Quality checks, in the order they are reported.
pub fn check_quality(fix: &GnssFix, config: &GnssControlConfig) -> Result<(), RejectReason> {
    fix.validate().map_err(|_| RejectReason::Invalid)?;
    if fix.fix < config.min_fix {
        return Err(RejectReason::FixType);
    }
    if fix.satellites.is_some_and(|n| n < config.min_satellites) {
        return Err(RejectReason::Satellites);
    }
    if fix.sigma_horizontal_m() > config.max_sigma_horizontal_m {
        return Err(RejectReason::ReportedAccuracy);
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_gate_is_the_chi_square_quantile_and_off_at_probability_one() {
        // χ²₃ at 0.9999: 21.108 (tables).
        assert!((gate_threshold(0.9999, 3) - 21.108).abs() < 1e-2, "{}", gate_threshold(0.9999, 3));
        for dims in 1..=3 {
            assert_eq!(gate_threshold(1.0, dims), f64::INFINITY, "{dims} components");
        }
    }
}
