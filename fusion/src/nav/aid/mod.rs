//! The aiding of each source, in the manner of PX4 EKF2's `aid_sources/`: when to fuse, the
//! checks, the resets — the filter ([`crate::eskf`]) does the algebra. Each source owns its
//! state (in the navigator's rewound state, so a rewind takes it back with the filter) and an
//! [`AidStatus`] of its latest fusion attempt.
//!
//! - [`gnss`]: GNSS position and velocity fixes.
//! - [`zupt`]: zero-velocity updates at rest.
//! - [`nhc`]: the non-holonomic constraint of ground vehicles.
//! - [`yaw`]: the yaw from the GNSS velocity, by the bank of yaw EKFs and velocity matching.

pub mod gnss;
pub mod nhc;
pub mod yaw;
pub mod zupt;

use crate::eskf::control::{Diagnostic, Outcome, RejectReason};
use crate::eskf::filter::UpdateStats;
use crate::eskf::measurement::Linearized;

/// The latest fusion attempt of one aid source and its tallies, in the manner of PX4 EKF2's
/// `estimator_aid_source` records (innovation, its σ, the test ratio, fused or not, the time of
/// the last fusion).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct AidStatus {
    /// Time of the latest attempt (s); `None` before any.
    pub t_s: Option<f64>,
    /// Its innovation per axis (the measurement's units; NaN beyond its dimension).
    pub innovation: [f64; 3],
    /// The innovation's σ per axis (√S's diagonal).
    pub innovation_sigma: [f64; 3],
    /// NIS over the gate's threshold: beyond 1, refused.
    pub test_ratio: f64,
    /// Whether the latest attempt was fused.
    pub fused: bool,
    /// Time of the latest fused attempt (s).
    pub last_fused_s: Option<f64>,
    /// Attempts fused and refused, over the state's current history.
    pub fused_count: u64,
    /// Attempts refused (by the gate, or a singular innovation covariance).
    pub refused_count: u64,
    /// Σ NIS of the fused attempts: over `fused_count`, the mean the measurement's dimension
    /// is when its σ and the filter's are right.
    pub fused_nis_sum: f64,
}

impl AidStatus {
    /// Record one attempt, as its diagnostic says it went.
    pub(in crate::nav) fn record(&mut self, d: &Diagnostic) {
        let fused = d.outcome == Outcome::Fused;
        (self.t_s, self.innovation, self.innovation_sigma, self.test_ratio, self.fused) = (Some(d.t_s), d.innovation, d.innovation_sigma, d.test_ratio, fused);
        if fused {
            self.last_fused_s = Some(d.t_s);
            self.fused_count += 1;
            self.fused_nis_sum += d.nis;
        } else {
            self.refused_count += 1;
        }
    }
}

/// The diagnostic record of one update attempt at `t_s`: the measurement, the update's
/// statistics (`None`: not applied, S singular) and the gate's threshold.
pub(in crate::nav) fn diagnostic<const M: usize>(
    t_s: f64,
    m: &Linearized<M>,
    stats: Option<&UpdateStats<M>>,
    gate: f64,
) -> Diagnostic {
    let mut innovation = [f64::NAN; 3];
    let mut sigma = [f64::NAN; 3];
    for i in 0..M {
        innovation[i] = m.innovation[i];
        sigma[i] = stats.map_or(f64::NAN, |s| s.innovation_sigma[i]);
    }
    let (nis, outcome) = match stats {
        Some(s) if s.applied => (s.nis, Outcome::Fused),
        Some(s) => (s.nis, Outcome::Rejected(RejectReason::Gate)),
        None => (f64::NAN, Outcome::Rejected(RejectReason::Singular)),
    };
    let ln_det_s = stats.map_or(f64::NAN, |s| s.ln_det_s);
    Diagnostic { t_s, kind: m.kind, dims: M, innovation, innovation_sigma: sigma, nis, ln_det_s, test_ratio: nis / gate, outcome }
}

/// The status of every aid source ([`crate::nav::Navigator::aid_status`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize)]
pub struct AidStatuses {
    /// GNSS position fixes.
    pub gnss_position: AidStatus,
    /// Zero-velocity updates.
    pub zupt: AidStatus,
    /// The non-holonomic constraint.
    pub nhc: AidStatus,
    /// The yaw found again by velocity matching, fused as a measurement of an unsure yaw.
    pub yaw: AidStatus,
}
