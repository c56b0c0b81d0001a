//! The non-holonomic constraint (ground vehicles): the body-frame lateral and vertical
//! velocity is zero within σ, grown to √(σ² + (V·δ)²) by the mounting uncertainty δ at speed V
//! (Groves 2013 §15.4.1 on the misalignment the constraint must allow for).

use crate::eskf::measurement::NonHolonomic;
use crate::nav::aid::{diagnostic, AidStatus};
use crate::nav::Navigator;

/// The constraint's own record (in the navigator's rewound state): the status of its latest
/// update.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(in crate::nav) struct NhcAid {
    status: AidStatus,
}

impl NhcAid {
    /// The latest update's status.
    pub(in crate::nav) fn status(&self) -> AidStatus {
        self.status
    }
}

impl Navigator {
    /// The constraint's update of sample number `sample`, if configured and moving.
    pub(in crate::nav) fn aid_non_holonomic(&mut self, sample: u64, t_s: f64) {
        let Some(sigma) = self.config.nhc_sigma_m_per_s else { return };
        let core = &mut self.core;
        let Some(filter) = core.phase.filter_mut() else { return };
        if sample.is_multiple_of(u64::from(self.config.nhc_every.max(1))) && filter.nominal().nav.v_eb_n.norm() > 1.0 {
            // The IMU's axes are aligned with the vehicle's only to within the mounting
            // uncertainty δ: the body-frame lateral and vertical velocity is then V·δ.
            let misaligned = filter.nominal().nav.v_eb_n.norm() * self.config.nhc_mounting_sigma_rad;
            let m = NonHolonomic { sigma_m_per_s: sigma.hypot(misaligned) }.linearize(filter.nominal());
            let gate = self.gates[2];
            let stats = filter.update(&m, Some(gate));
            core.nhc.status.record(&diagnostic(t_s, &m, stats.as_ref(), gate));
        }
    }
}
