//! What an update attempt reports: the chi-square gate on an innovation, why an update was
//! not fused, and the one diagnostic record every attempt produces — the filter's side of PX4
//! EKF2's control/fusion split. When each source is fused, and the checks a GNSS fix must pass
//! first, are the aid sources' ([`crate::nav::aid`]).

use super::measurement::MeasurementKind;
use crate::stats::chi2_quantile;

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
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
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
