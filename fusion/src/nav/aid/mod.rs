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
}

impl AidStatus {
    /// Record one attempt at `t_s`: the measurement, the update's statistics (`None`: not
    /// applied, singular) and the gate's threshold.
    pub(in crate::nav) fn record<const M: usize>(&mut self, t_s: f64, m: &Linearized<M>, stats: Option<&UpdateStats<M>>, gate: f64) {
        let fused = stats.is_some_and(|s| s.applied);
        let (mut innovation, mut sigma) = ([f64::NAN; 3], [f64::NAN; 3]);
        for i in 0..M.min(3) {
            innovation[i] = m.innovation[i];
            sigma[i] = stats.map_or(f64::NAN, |s| s.innovation_sigma[i]);
        }
        self.t_s = Some(t_s);
        (self.innovation, self.innovation_sigma) = (innovation, sigma);
        self.test_ratio = stats.map_or(f64::NAN, |s| s.nis / gate);
        self.fused = fused;
        if fused {
            self.last_fused_s = Some(t_s);
            self.fused_count += 1;
        } else {
            self.refused_count += 1;
        }
    }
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
