//! Zero-velocity aiding: the stillness detector ([`StillDetector`]) says whether the vehicle
//! is at rest, from the IMU alone, with the navigation-frame acceleration once the filter
//! runs; at rest the velocity is zero within σ, applied at most every `every` samples since
//! the updates of neighbouring samples are correlated.
//!
//! One rest the detector calls is one hypothesis, and the gate decides it once: a rest whose
//! update the gate refuses is refused until the detector sees motion again. An IMU-only
//! detector cannot tell rest from steady straight motion (a car cruising on a smooth road, a
//! simulated one always), and a gate asked again at every sample accepts the false rest in
//! the end, once an outage has grown the velocity σ until the speed is under its bound: a
//! 3-dof gate at 0.9999 passes 8 m/s at a σ of 1.7 m/s, and the updates that follow collapse
//! σ around zero velocity (`gins sim --scenario ground-drive --sensor paper-adi`: 8 m/s of
//! velocity error with a σ of 8 mm/s in its 60 s outage, before this rule).

use crate::earth::{Geodetic, LocalEarth};
use crate::eskf::measurement::ZeroVelocity;
use crate::imu::ImuSample;
use crate::nav::aid::{diagnostic, AidStatus};
use crate::nav::Navigator;
use crate::Vec3;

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

/// The zero-velocity aid's own record (in the navigator's rewound state): the stillness
/// detector and the status of the latest update.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(in crate::nav) struct ZuptAid {
    still: StillDetector,
    status: AidStatus,
    /// The gate refused an update of the current rest: no more until the detector sees
    /// motion (module docs).
    rest_refused: bool,
}

impl ZuptAid {
    pub(in crate::nav) fn new() -> Self {
        Self { still: StillDetector::new(), status: AidStatus::default(), rest_refused: false }
    }

    /// The latest update's status.
    pub(in crate::nav) fn status(&self) -> AidStatus {
        self.status
    }
}

impl Navigator {
    /// The zero-velocity update of sample number `sample`, if configured, navigating and still.
    pub(in crate::nav) fn aid_zero_velocity(&mut self, still: &Stillness, sample: u64, t_s: f64) {
        let Some(z) = self.config.zupt else { return };
        let replaying = self.replaying();
        let core = &mut self.core;
        let Some(filter) = core.phase.filter_mut() else { return };
        if !still.is_still(&z) {
            core.zupt.rest_refused = false;
        }
        if z.during_navigation && still.is_still(&z) && !core.zupt.rest_refused && sample.is_multiple_of(u64::from(z.every.max(1))) {
            let m = ZeroVelocity { sigma_m_per_s: z.sigma_m_per_s }.linearize(filter.nominal());
            let gate = self.gates[3];
            let stats = filter.update(&m, Some(gate));
            core.zupt.rest_refused = stats.as_ref().is_some_and(|s| !s.applied);
            core.zupt.status.record(&diagnostic(t_s, &m, stats.as_ref(), gate));
            // Counted once: a rewind re-applies the updates of the samples it re-runs.
            if stats.is_some_and(|s| s.applied) && !replaying {
                self.counters.zupts += 1;
            }
        }
    }
}

/// A stationarity detector: exponential moving averages, with a time constant of `window`
/// samples, of |ω|, of ||f| − g| and — once navigating — of the navigation-frame acceleration
/// vector a_n = C_nb f_b + g_n (a few numbers of state, so snapshots stay small).
///
/// The first two are the classic magnitude tests (Groves 2013 §15.3.3; Skog et al. 2010). They
/// cannot see a vehicle coasting or braking gently to a stop: at 1 m/s² of deceleration |f|
/// changes by a²/2g ≈ 0.05 m/s², below the engine's vibration. The mean of a_n shows the
/// deceleration itself while the vibration, zero-mean, averages out of it.
///
/// A mean of a signed vector passes through zero when braking turns into accelerating: a car
/// at a rolling stop. So rest is declared only once all three means have stayed below their
/// thresholds for a whole window: without this hold, a ZUPT fires just after a rolling stop,
/// with the car still moving at a walking pace, and collapses σ around a wrong velocity.
///
/// Leaving rest is seen in the body frame, where the filter cannot hide it: the specific force
/// f_b of a vehicle at rest is constant, so a mean over a tenth of the window moving away from
/// the window's mean (by more than the a_n threshold) is motion. The a_n test alone lagged a
/// drive-off and can be fooled by its own updates: a car pulling away gently is held at zero
/// velocity while each update tilts the estimated attitude to explain the acceleration away,
/// which takes a_n back under the threshold, and the gate then refuses the fixes that follow.
/// At rest the fast mean stays within a few hundredths of the slow one:
/// the vibration's 0.08–0.14 m/s² per sample averages down over ten samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(in crate::nav) struct StillDetector {
    rate: f64,
    accel: f64,
    accel_n: Vec3,
    f_b: Vec3,
    fast_f_b: Vec3,
    seen: u64,
    held: u64,
}

/// The detector's outputs: the moving means.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(in crate::nav) struct Stillness {
    /// Mean |ω| (rad/s).
    pub(in crate::nav) rate: f64,
    /// Mean ||f| − g| (m/s²).
    pub(in crate::nav) accel: f64,
    /// |mean a_n| (m/s²); zero before navigation starts.
    pub(in crate::nav) accel_n: f64,
    /// |fast mean of f_b − mean of f_b| (m/s²).
    pub(in crate::nav) f_b_change: f64,
    /// Consecutive samples, this one included, that passed every test ([`Self::below`]).
    pub(in crate::nav) held: u64,
}

impl Stillness {
    /// Every test passed, for a whole window.
    pub(in crate::nav) fn is_still(&self, z: &ZuptConfig) -> bool {
        self.below(z) && self.held >= z.window as u64
    }

    /// All three means below their thresholds now, and f_b not moving away from its mean.
    fn below(&self, z: &ZuptConfig) -> bool {
        self.rate < z.max_rate_rad_per_s && self.accel < z.max_accel_m_per_s2 && self.accel_n < z.max_nav_accel_m_per_s2 && self.f_b_change < z.max_nav_accel_m_per_s2
    }
}

impl StillDetector {
    pub(in crate::nav) fn new() -> Self {
        Self { rate: 0.0, accel: 0.0, accel_n: Vec3::zeros(), f_b: Vec3::zeros(), fast_f_b: Vec3::zeros(), seen: 0, held: 0 }
    }

    /// One sample: |ω|, ||f| − g|, a_n and the specific force f_b itself.
    pub(in crate::nav) fn push(&mut self, rate: f64, f_b: Vec3, g: f64, accel_n: Vec3, z: &ZuptConfig) -> Stillness {
        let window = z.window.max(1) as u64;
        self.seen += 1;
        // Until a window has filled, a plain running mean.
        let alpha = 1.0 / (self.seen.min(window) as f64);
        let fast = 1.0 / (self.seen.min((window / 10).max(1)) as f64);
        self.rate += alpha * (rate - self.rate);
        self.accel += alpha * ((f_b.norm() - g).abs() - self.accel);
        self.accel_n += alpha * (accel_n - self.accel_n);
        self.f_b += alpha * (f_b - self.f_b);
        self.fast_f_b += fast * (f_b - self.fast_f_b);
        let mut s = Stillness { rate: self.rate, accel: self.accel, accel_n: self.accel_n.norm(), f_b_change: (self.fast_f_b - self.f_b).norm(), held: 0 };
        self.held = if s.below(z) { self.held + 1 } else { 0 };
        s.held = self.held;
        s
    }
}

impl Navigator {
    /// The detector's verdict on one sample; it runs only where a zero-velocity update can
    /// follow: configured, and before navigation or with `during_navigation` (otherwise every
    /// mean is infinite: never still). A navigator that does not fuse rests while it navigates
    /// starts the detector afresh, should the filter be dropped.
    pub(in crate::nav) fn detect_stillness(&mut self, raw: &ImuSample, position: Option<Geodetic>) -> Stillness {
        let core = &mut self.core;
        let never = Stillness { rate: f64::INFINITY, accel: f64::INFINITY, accel_n: f64::INFINITY, f_b_change: f64::INFINITY, held: 0 };
        match self.config.zupt {
            Some(z) if !z.during_navigation && core.phase.filter().is_some() => {
                core.zupt.still = StillDetector::new();
                never
            }
            Some(z) => {
                let p = core.phase.filter().map(|f| f.nominal().nav.position).or(position).unwrap_or(Geodetic { lat_rad: 0.0, lon_rad: 0.0, h_m: 0.0 });
                let g = LocalEarth::at(p.lat_rad, p.h_m).g_n.z;
                let f_b = raw.dv_b_m_per_s / raw.dt_s;
                // a_n = C_nb f_b + g_n (Groves 2013 eq. 5.53 without the Coriolis terms, which
                // are below 1 mm/s² at these speeds), with the estimated sensor errors removed and
                // the attitude of the previous sample.
                let accel_n = core.phase.filter().map_or_else(Vec3::zeros, |f| {
                    let n = f.nominal();
                    n.nav.q_nb * (n.correct(raw).dv_b_m_per_s / raw.dt_s) + Vec3::new(0.0, 0.0, g)
                });
                core.zupt.still.push(raw.dtheta_b_rad.norm() / raw.dt_s, f_b, g, accel_n, &z)
            }
            None => never,
        }
    }
}
