//! The non-holonomic constraint (ground vehicles): the lateral and vertical velocity of the
//! point that does not slip, in the vehicle's axes, is zero within σ (Groves 2013 §15.4.1).
//! The mounting, the body's motion on its wheels and the point are the filter's
//! installation states ([`crate::nav::installation`]): a constant mounting error is
//! estimated, not taken as white noise, and the body's pitch and sideslip over a manoeuvre
//! are a Gauss–Markov process, not white either. What is left (tyre and road noise) is fused
//! every `nhc_every` samples.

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
            let m = NonHolonomic { sigma_m_per_s: sigma }.linearize(filter.nominal(), &filter.omega_ib_b());
            let gate = self.gates[2];
            let stats = filter.update(&m, Some(gate));
            core.nhc.status.record(&diagnostic(t_s, &m, stats.as_ref(), gate));
        }
    }
}
