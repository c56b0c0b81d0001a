//! The non-holonomic constraint (ground vehicles): the body-frame lateral and vertical
//! velocity is zero within σ, grown to √(σ² + (V·δ)²) by the mounting uncertainty δ at speed V
//! (Groves 2013 §15.4.1 on the misalignment the constraint must allow for).

use crate::eskf::measurement::NonHolonomic;
use crate::nav::Navigator;

impl Navigator {
    /// The constraint's update of one sample, if configured and moving.
    pub(in crate::nav) fn aid_non_holonomic(&mut self) {
        let Some(sigma) = self.config.nhc_sigma_m_per_s else { return };
        let core = &mut self.core;
        let Some(filter) = core.filter.as_mut() else { return };
        if core.state.samples.is_multiple_of(u64::from(self.config.nhc_every.max(1))) && filter.nominal().nav.v_eb_n.norm() > 1.0 {
            // The IMU's axes are aligned with the vehicle's only to within the mounting
            // uncertainty δ: the body-frame lateral and vertical velocity is then V·δ.
            let misaligned = filter.nominal().nav.v_eb_n.norm() * self.config.nhc_mounting_sigma_rad;
            let m = NonHolonomic { sigma_m_per_s: sigma.hypot(misaligned) }.linearize(filter.nominal());
            filter.update(&m, Some(self.gates[2]));
        }
    }
}
