//! Zero-velocity aiding: at rest (the stillness detector, [`crate::nav::stillness`]) the
//! velocity is zero within σ, applied at most every `every` samples since the updates of
//! neighbouring samples are correlated.

use crate::eskf::measurement::ZeroVelocity;
use crate::nav::stillness::Stillness;
use crate::nav::Navigator;

/// Zero-velocity detection and update.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ZuptConfig {
    /// σ of the zero velocity (m/s).
    pub sigma_m_per_s: f64,
    /// Detector window (samples).
    pub window: usize,
    /// Mean |ω| below this is "not turning" (rad/s).
    pub max_rate_rad_per_s: f64,
    /// Mean ||f| − g| below this is "not accelerating" (m/s²).
    pub max_accel_m_per_s2: f64,
    /// Once navigating, |mean of C_nb f_b + g_n| below this is "not accelerating" either (m/s²):
    /// it catches a vehicle braking gently to a stop, which the magnitude test cannot see. The
    /// tilt error enters as g·δθ (0.1 m/s² at 0.6°).
    pub max_nav_accel_m_per_s2: f64,
    /// Apply at most every this many samples (the updates are correlated; 1 = every sample).
    pub every: u32,
    /// Also once navigating (ground vehicles that stop); otherwise only while waiting for the
    /// heading at the start, when the vehicle is known to be at rest. An IMU-only detector
    /// cannot tell rest from steady straight motion, so aircraft keep this off.
    pub during_navigation: bool,
}

impl Navigator {
    /// The zero-velocity update of one sample, if configured, navigating and still.
    pub(in crate::nav) fn aid_zero_velocity(&mut self, still: &Stillness) {
        let Some(z) = self.config.zupt else { return };
        let core = &mut self.core;
        let Some(filter) = core.filter.as_mut() else { return };
        if z.during_navigation && still.is_still(&z) && core.state.samples.is_multiple_of(u64::from(z.every.max(1))) {
            let m = ZeroVelocity { sigma_m_per_s: z.sigma_m_per_s }.linearize(filter.nominal());
            // Counted once: a rewind re-applies the updates of the samples it re-runs.
            if filter.update(&m, Some(self.gates[3])).is_some_and(|s| s.applied) && !self.replaying {
                self.counters.zupts += 1;
            }
        }
    }
}
