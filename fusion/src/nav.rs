//! The navigator: alignment, the mode machine, delayed-fix handling and the pseudo-
//! measurements around the ESKF — what the daemon, `gins sim` and `gins replay` drive.
//!
//! **Modes** (reported with every state): `waiting` (no IMU data yet) → `aligning` (at rest:
//! averaging specific force and angular rate; waiting for a position) → `navigating` (GNSS
//! fused within `coast_after_s`) ↔ `coasting` (inertial only).
//!
//! **Alignment** (Groves 2013 §5.6): static leveling from the mean specific force,
//! roll = atan2(−f_y, −f_z), pitch = atan2(f_x, √(f_y² + f_z²)) (eq. 5.101); heading from
//! configuration, by gyrocompassing (eq. 5.103: ψ from the levelled mean angular rate, for
//! gyros whose bias is well below ω_ie cos L), or from the GNSS course once the speed exceeds a
//! threshold — then position, velocity and heading are reset to the fix, with σ_ψ from the
//! velocity σ over the speed plus a sideslip allowance, so the heading uncertainty the filter
//! carries is the real one. Position comes from configuration or the first usable fix. The
//! gyro bias starts at the mean rest rate less the Earth rate (only its vertical part when the
//! heading is still unknown), with σ from what that cannot resolve.
//!
//! **Delayed fixes** are fused at their time of validity by buffer-and-replay: the navigator
//! keeps, for the last `max_delay_s`, every input event with the filter state before it; a fix
//! valid at t rewinds to the last state before t, is fused there (with the position moved by
//! v·Δt to t exactly), and every later event is replayed. Fixes older than the buffer are
//! rejected with a reason. The buffer's filter copies are recycled: no allocation once warm.
//!
//! **Pseudo-measurements**: a zero-velocity update whenever a stationarity detector on the IMU
//! (moving averages of |ω| and ||f| − g| below thresholds) says the vehicle is at rest, and the
//! non-holonomic constraint for ground vehicles (off by default).

use crate::attitude::{exp_rotation_vector, Euler};
use crate::earth::{displaced, Geodetic, LocalEarth, OMEGA_IE_RAD_PER_S};
use crate::error::InputError;
use crate::eskf::control::{check_quality, gate_threshold, Diagnostic, GnssControlConfig, Outcome, RejectReason};
use crate::eskf::measurement::{GnssPosition, GnssVelocity, Linearized, MeasurementKind, NonHolonomic, ZeroVelocity};
use crate::eskf::process::ProcessNoise;
use crate::eskf::state::{Nominal, ATT, BA, BG, N, POS, SA, SG, VEL};
use crate::stats::BatchMeans;
use crate::eskf::ErrorStateFilter;
use crate::gnss_fix::GnssFix;
use crate::imu::ImuSample;
use crate::Quat;
use crate::strapdown::NavState;
use crate::Vec3;
use std::collections::VecDeque;

/// Navigation mode, as published.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// No IMU data yet.
    Waiting,
    /// At rest, levelling; or waiting for a position or heading.
    Aligning,
    /// GNSS aided.
    Navigating,
    /// Inertial only (no GNSS fused for a while).
    Coasting,
}

/// Where the initial heading comes from.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(tag = "source", rename_all = "snake_case", deny_unknown_fields)]
pub enum HeadingSource {
    /// A known heading.
    Fixed {
        /// Yaw (°).
        yaw_deg: f64,
        /// Its σ (°).
        sigma_deg: f64,
    },
    /// The GNSS course over ground once moving.
    GnssCourse {
        /// Speed above which the course is trusted (m/s).
        min_speed_m_per_s: f64,
        /// Allowance for sideslip / crab between course and heading (°, 1σ).
        sideslip_sigma_deg: f64,
    },
    /// From the Earth rate seen by levelled gyros (needs gyros far better than 15 °/h).
    Gyrocompass,
}

/// Alignment settings.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AlignmentConfig {
    /// How long the IMU is averaged at rest before levelling (s).
    pub static_s: f64,
    /// Heading source.
    pub heading: HeadingSource,
    /// Start position, when known without GNSS.
    #[serde(default)]
    pub position: Option<Geodetic>,
}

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

/// Everything the navigator needs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavigatorConfig {
    /// Process model.
    pub noise: ProcessNoise,
    /// Covariance propagation every this many IMU samples.
    pub covariance_every: u32,
    /// IMU → GNSS antenna in the body frame (m).
    pub lever_arm_b_m: Vec3,
    /// Alignment.
    pub alignment: AlignmentConfig,
    /// GNSS fusion.
    pub gnss: GnssControlConfig,
    /// Zero-velocity updates, if any.
    pub zupt: Option<ZuptConfig>,
    /// Non-holonomic constraint σ (m/s), if applied (ground vehicles).
    pub nhc_sigma_m_per_s: Option<f64>,
    /// Apply the non-holonomic constraint every this many samples.
    pub nhc_every: u32,
    /// σ of the IMU-to-vehicle mounting angles (rad): the constraint's σ grows to
    /// √(σ² + (V·δ)²) with speed V (Groves 2013 §15.4.1 on the misalignment the constraint
    /// must allow for).
    pub nhc_mounting_sigma_rad: f64,
    /// Without a fused fix for this long, the mode is `coasting` (s).
    pub coast_after_s: f64,
}

/// Every this many IMU samples the history keeps a full snapshot (a rewind restores the last
/// one before the fix and replays at most this many samples more): copying the covariance at
/// every sample would cost more than the filter itself.
const SNAPSHOT_EVERY: u64 = 8;

/// One input event, as kept for replays.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Event {
    Imu(ImuSample),
    Gnss(GnssFix),
}

impl Event {
    fn t_s(&self) -> f64 {
        match self {
            Event::Imu(s) => s.t_s,
            Event::Gnss(f) => f.t_s,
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
/// thresholds for a whole window. Measured on the recorded drive (ground mode): without this
/// hold, a ZUPT fired 0.5 s after a rolling stop, at 0.5–1.5 m/s, collapsed σ and gave a
/// window 5.5 σ of error; with it, 60 s outages 22.5 → 19.0 m mean max.
///
/// Leaving rest is seen in the body frame, where the filter cannot hide it: the specific force
/// f_b of a vehicle at rest is constant, so a mean over a tenth of the window moving away from
/// the window's mean (by more than the a_n threshold) is motion. The a_n test alone lagged a
/// drive-off and could be fooled by its own updates: on the recorded drive (with the white
/// noise modelled per axis) a car pulling away at 0.5 m/s² was held at zero velocity for 2 s,
/// because each update tilted the estimated attitude to explain the acceleration away, which
/// took a_n back under the threshold; the gate then refused the fixes that followed (a reset,
/// 23 cm RMS with GNSS). At rest the fast mean stays within a few hundredths of the slow one:
/// the vibration's 0.08–0.14 m/s² per sample averages down over ten samples.
#[derive(Debug, Clone, Copy, PartialEq)]
struct StillDetector {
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
struct Stillness {
    /// Mean |ω| (rad/s).
    rate: f64,
    /// Mean ||f| − g| (m/s²).
    accel: f64,
    /// |mean a_n| (m/s²); zero before navigation starts.
    accel_n: f64,
    /// |fast mean of f_b − mean of f_b| (m/s²).
    f_b_change: f64,
    /// Consecutive samples, this one included, that passed every test ([`Self::below`]).
    held: u64,
}

impl Stillness {
    /// Every test passed, for a whole window.
    fn is_still(&self, z: &ZuptConfig) -> bool {
        self.below(z) && self.held >= z.window as u64
    }

    /// All three means below their thresholds now, and f_b not moving away from its mean.
    fn below(&self, z: &ZuptConfig) -> bool {
        self.rate < z.max_rate_rad_per_s && self.accel < z.max_accel_m_per_s2 && self.accel_n < z.max_nav_accel_m_per_s2 && self.f_b_change < z.max_nav_accel_m_per_s2
    }
}

impl StillDetector {
    fn new() -> Self {
        Self { rate: 0.0, accel: 0.0, accel_n: Vec3::zeros(), f_b: Vec3::zeros(), fast_f_b: Vec3::zeros(), seen: 0, held: 0 }
    }

    /// One sample: |ω|, ||f| − g|, a_n and the specific force f_b itself.
    fn push(&mut self, rate: f64, f_b: Vec3, g: f64, accel_n: Vec3, z: &ZuptConfig) -> Stillness {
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

/// The mutable navigation state: what a rewind restores.
#[derive(Debug, Clone)]
struct Core {
    mode: Mode,
    filter: Option<ErrorStateFilter>,
    /// Alignment sums: Δv, Δθ, time; the last sample time.
    align_dv: Vec3,
    align_dtheta: Vec3,
    align_s: f64,
    /// The error of the mean rest rate, by 1 s batches (the rest's vibration averages out of
    /// each batch; per-sample σ/√n would count it).
    align_rate_batches: BatchMeans,
    last_imu_t_s: Option<f64>,
    position: Option<Geodetic>,
    position_sigma_m: Vec3,
    /// The rest period has been averaged (alignment waits only for a position or heading).
    leveled: bool,
    /// After levelling, while waiting for a heading: the attitude propagated by the gyros
    /// (bias-compensated by the mean rest rate) from the levelled roll and pitch with yaw 0,
    /// so that the vehicle's tilt when the heading arrives is known (a car may have driven up
    /// a hill meanwhile); and the time it has been propagated.
    coarse_q_nb: Option<Quat>,
    coarse_s: f64,
    last_gnss_fused_s: Option<f64>,
    last_gnss_t_s: Option<f64>,
    gated_since_s: Option<f64>,
    still: StillDetector,
    samples: u64,
}

impl Core {
    fn restore_from(&mut self, other: &Core) {
        match (&mut self.filter, &other.filter) {
            (Some(mine), Some(theirs)) => mine.restore_from(theirs),
            (mine, theirs) => *mine = theirs.clone(),
        }
        self.mode = other.mode;
        self.align_dv = other.align_dv;
        self.align_dtheta = other.align_dtheta;
        self.align_s = other.align_s;
        self.align_rate_batches = other.align_rate_batches;
        self.last_imu_t_s = other.last_imu_t_s;
        self.position = other.position;
        self.position_sigma_m = other.position_sigma_m;
        self.leveled = other.leveled;
        self.coarse_q_nb = other.coarse_q_nb;
        self.coarse_s = other.coarse_s;
        self.last_gnss_fused_s = other.last_gnss_fused_s;
        self.last_gnss_t_s = other.last_gnss_t_s;
        self.gated_since_s = other.gated_since_s;
        self.still = other.still;
        self.samples = other.samples;
    }
}

/// The published navigation solution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NavSolution {
    /// Mode.
    pub mode: Mode,
    /// Nominal state (position, velocity, attitude, sensor errors).
    pub nominal: Nominal,
    /// σ of position N, E, D (m).
    pub sigma_pos_n_m: Vec3,
    /// σ of velocity N, E, D (m/s).
    pub sigma_vel_n_m_per_s: Vec3,
    /// σ of the attitude error about N, E, D (rad).
    pub sigma_att_rad: Vec3,
}

/// Counters of everything the navigator refused or did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct NavCounters {
    /// IMU samples processed.
    pub imu_samples: u64,
    /// IMU samples refused (non-finite, bad interval, time not increasing).
    pub imu_rejected: u64,
    /// GNSS position fixes fused.
    pub gnss_fused: u64,
    /// GNSS fixes rejected (any reason).
    pub gnss_rejected: u64,
    /// Controlled resets to GNSS.
    pub resets: u64,
    /// Fixes fused after a rewind.
    pub delayed_fused: u64,
    /// Zero-velocity updates applied.
    pub zupts: u64,
}

/// The navigator (module docs).
#[derive(Debug)]
pub struct Navigator {
    config: NavigatorConfig,
    core: Core,
    /// Input events of the last `max_delay_s`, with the state before each one for every
    /// [`SNAPSHOT_EVERY`]-th IMU sample and every fix.
    history: VecDeque<(Option<Box<Core>>, Event)>,
    recorded: u64,
    #[allow(clippy::vec_box, reason = "cores move between history and pool as pointers")]
    spare: Vec<Box<Core>>,
    diagnostics: Vec<Diagnostic>,
    replaying: bool,
    counters: NavCounters,
    /// Chi-square gate thresholds by measurement dimension (0–3), computed once.
    gates: [f64; 4],
}

fn mean_level(dv: &Vec3) -> (f64, f64) {
    // f_b at rest is −g resolved in b: roll = atan2(−f_y, −f_z), pitch = atan2(f_x, √(f_y² + f_z²)).
    let roll = (-dv.y).atan2(-dv.z);
    let pitch = dv.x.atan2((dv.y * dv.y + dv.z * dv.z).sqrt());
    (roll, pitch)
}

impl Navigator {
    /// A navigator waiting for data.
    pub fn new(config: NavigatorConfig) -> Self {
        let position = config.alignment.position;
        Self {
            core: Core {
                mode: Mode::Waiting,
                filter: None,
                align_dv: Vec3::zeros(),
                align_dtheta: Vec3::zeros(),
                align_s: 0.0,
                align_rate_batches: BatchMeans::new(1.0),
                last_imu_t_s: None,
                position,
                position_sigma_m: Vec3::repeat(1.0),
                leveled: false,
                coarse_q_nb: None,
                coarse_s: 0.0,
                last_gnss_fused_s: None,
                last_gnss_t_s: None,
                gated_since_s: None,
                still: StillDetector::new(),
                samples: 0,
            },
            config,
            history: VecDeque::new(),
            recorded: 0,
            spare: Vec::new(),
            diagnostics: Vec::new(),
            replaying: false,
            counters: NavCounters::default(),
            gates: [0, 1, 2, 3].map(|k| gate_threshold(config.gnss.gate_probability, k)),
        }
    }

    /// The configuration.
    pub fn config(&self) -> &NavigatorConfig {
        &self.config
    }

    /// Counters so far.
    pub fn counters(&self) -> NavCounters {
        self.counters
    }

    /// The current mode.
    pub fn mode(&self) -> Mode {
        self.core.mode
    }

    /// The diagnostics of the update attempts since the last call.
    pub fn drain_diagnostics(&mut self) -> std::vec::Drain<'_, Diagnostic> {
        self.diagnostics.drain(..)
    }

    /// The solution, once aligned.
    pub fn solution(&self) -> Option<NavSolution> {
        let f = self.core.filter.as_ref()?;
        let s3 = |b: std::ops::Range<usize>| Vec3::new(f.sigma(b.start), f.sigma(b.start + 1), f.sigma(b.start + 2));
        Some(NavSolution {
            mode: self.core.mode,
            nominal: *f.nominal(),
            sigma_pos_n_m: s3(POS),
            sigma_vel_n_m_per_s: s3(VEL),
            sigma_att_rad: s3(ATT),
        })
    }

    /// The filter, once aligned (for covariance inspection).
    pub fn filter(&self) -> Option<&ErrorStateFilter> {
        self.core.filter.as_ref()
    }

    /// Feed one raw IMU sample. Refused samples leave everything unchanged and are counted.
    pub fn push_imu(&mut self, raw: &ImuSample) -> Result<(), InputError> {
        let r = self.imu(raw);
        match r {
            Ok(()) => self.counters.imu_samples += 1,
            Err(_) => self.counters.imu_rejected += 1,
        }
        r
    }

    fn imu(&mut self, raw: &ImuSample) -> Result<(), InputError> {
        raw.validate()?;
        if let Some(previous_s) = self.core.last_imu_t_s {
            if raw.t_s <= previous_s {
                return Err(InputError::TimeNotIncreasing { t_s: raw.t_s, previous_s });
            }
        }
        if self.core.filter.is_some() {
            self.record(Event::Imu(*raw));
        }
        self.apply_imu(raw)
    }

    fn record(&mut self, event: Event) {
        if self.replaying {
            return;
        }
        self.recorded += 1;
        let keep = matches!(event, Event::Gnss(_)) || self.recorded.is_multiple_of(SNAPSHOT_EVERY) || self.history.is_empty();
        let snapshot = keep.then(|| self.snapshot());
        self.history.push_back((snapshot, event));
        // Keep max_delay_s (and a margin); the oldest entry must carry a snapshot, since a rewind
        // starts from one: drop whole groups up to the next snapshot once that is old too.
        let horizon = event.t_s() - self.config.gnss.max_delay_s - 0.1;
        loop {
            let next_snapshot = self.history.iter().skip(1).position(|(c, _)| c.is_some()).map(|p| p + 1);
            match next_snapshot {
                Some(j) if self.history[j].1.t_s() < horizon => {
                    for _ in 0..j {
                        if let Some((Some(c), _)) = self.history.pop_front() {
                            self.spare.push(c);
                        }
                    }
                }
                _ => break,
            }
        }
    }

    fn snapshot(&mut self) -> Box<Core> {
        match self.spare.pop() {
            Some(mut c) => {
                c.restore_from(&self.core);
                c
            }
            None => Box::new(self.core.clone()),
        }
    }

    fn apply_imu(&mut self, raw: &ImuSample) -> Result<(), InputError> {
        let core = &mut self.core;
        core.last_imu_t_s = Some(raw.t_s);
        core.samples += 1;
        // The stillness detector runs only when zero-velocity updates are configured.
        let still = match self.config.zupt {
            Some(z) => {
                let p = core.filter.as_ref().map(|f| f.nominal().nav.position).or(core.position).unwrap_or(Geodetic { lat_rad: 0.0, lon_rad: 0.0, h_m: 0.0 });
                let g = LocalEarth::at(p.lat_rad, p.h_m).g_n.z;
                let f_b = raw.dv_b_m_per_s / raw.dt_s;
                // a_n = C_nb f_b + g_n (Groves 2013 eq. 5.53 without the Coriolis terms, which
                // are below 1 mm/s² at these speeds), with the estimated sensor errors removed and
                // the attitude of the previous sample.
                let accel_n = core.filter.as_ref().map_or_else(Vec3::zeros, |f| {
                    let n = f.nominal();
                    n.nav.q_nb * (n.correct(raw).dv_b_m_per_s / raw.dt_s) + Vec3::new(0.0, 0.0, g)
                });
                core.still.push(raw.dtheta_b_rad.norm() / raw.dt_s, f_b, g, accel_n, &z)
            }
            None => Stillness { rate: f64::INFINITY, accel: f64::INFINITY, accel_n: f64::INFINITY, f_b_change: f64::INFINITY, held: 0 },
        };
        if core.filter.is_none() {
            core.mode = Mode::Aligning;
            if !core.leveled {
                core.align_dv += raw.dv_b_m_per_s;
                core.align_dtheta += raw.dtheta_b_rad;
                core.align_rate_batches.push(raw.dtheta_b_rad, raw.dt_s);
                core.align_s += raw.dt_s;
                core.leveled = core.align_s >= self.config.alignment.static_s;
            } else {
                // Savage 1998 eq. 7.2.2.1-5 with the rest rate (bias + Earth rate) removed.
                let (roll, pitch) = mean_level(&core.align_dv);
                let q = core.coarse_q_nb.get_or_insert_with(|| Euler { yaw_rad: 0.0, pitch_rad: pitch, roll_rad: roll }.to_q_nb());
                let rest_rate = core.align_dtheta / core.align_s;
                *q *= exp_rotation_vector(&(raw.dtheta_b_rad - rest_rate * raw.dt_s));
                core.coarse_s += raw.dt_s;
            }
            if core.leveled {
                let known_heading = match self.config.alignment.heading {
                    HeadingSource::Fixed { yaw_deg, sigma_deg } => Some((yaw_deg.to_radians(), sigma_deg.to_radians())),
                    HeadingSource::Gyrocompass => Some(self.gyrocompass()),
                    HeadingSource::GnssCourse { .. } => None,
                };
                if let (Some((yaw, sigma_yaw)), Some(position)) = (known_heading, self.core.position) {
                    let sigma_pos = self.core.position_sigma_m;
                    self.start(position, sigma_pos, Vec3::zeros(), Vec3::repeat(0.05), yaw, sigma_yaw, raw.t_s);
                }
            }
            return Ok(());
        }
        let filter = core.filter.as_mut().expect("navigating implies a filter");
        filter.propagate(raw)?;
        if let Some(z) = self.config.zupt {
            if z.during_navigation && still.is_still(&z) && core.samples.is_multiple_of(u64::from(z.every.max(1))) {
                let m = ZeroVelocity { sigma_m_per_s: z.sigma_m_per_s }.linearize(filter.nominal());
                // Counted once: a rewind re-applies the updates of the samples it re-runs.
                if filter.update(&m, Some(self.gates[3])).is_some_and(|s| s.applied) && !self.replaying {
                    self.counters.zupts += 1;
                }
            }
        }
        if let Some(sigma) = self.config.nhc_sigma_m_per_s {
            if core.samples.is_multiple_of(u64::from(self.config.nhc_every.max(1))) && filter.nominal().nav.v_eb_n.norm() > 1.0 {
                // The IMU's axes are aligned with the vehicle's only to within the mounting
                // uncertainty δ: the body-frame lateral and vertical velocity is then V·δ.
                let misaligned = filter.nominal().nav.v_eb_n.norm() * self.config.nhc_mounting_sigma_rad;
                let m = NonHolonomic { sigma_m_per_s: sigma.hypot(misaligned) }.linearize(filter.nominal());
                filter.update(&m, Some(self.gates[2]));
            }
        }
        let aided = core.last_gnss_fused_s.is_some_and(|t| raw.t_s - t <= self.config.coast_after_s);
        core.mode = if aided { Mode::Navigating } else { Mode::Coasting };
        Ok(())
    }

    /// Heading and its σ by gyrocompassing the rest period (Groves 2013 eq. 5.103).
    fn gyrocompass(&self) -> (f64, f64) {
        let core = &self.core;
        let (roll, pitch) = mean_level(&core.align_dv);
        let c_level = Euler { yaw_rad: 0.0, pitch_rad: pitch, roll_rad: roll }.to_c_nb();
        let w = c_level * (core.align_dtheta / core.align_s);
        // Levelled, the Earth rate is (ω cos L cos ψ, −ω cos L sin ψ, ·) in the yaw-free frame.
        let yaw = (-w.y).atan2(w.x);
        let cos_lat = core.position.map_or(1.0, |p| p.lat_rad.cos());
        // The horizontal gyros see the Earth rate; the less certain one bounds the heading.
        let e = self.rest_rate_error();
        let sigma = (self.config.noise.gyro_bias_initial_sigma.hypot(e.x.max(e.y)) / (OMEGA_IE_RAD_PER_S * cos_lat)).min(std::f64::consts::PI);
        (yaw, sigma)
    }

    /// The error of the mean rest rate per body axis (rad/s): from the spread of its 1 s batch
    /// means when the rest had 20 or more (the estimate's own relative σ, 1/√(2(k − 1)), is
    /// then 16 % or less), else the white noise over the rest's length.
    fn rest_rate_error(&self) -> Vec3 {
        let core = &self.core;
        match core.align_rate_batches.standard_error() {
            Some(e) if core.align_rate_batches.batches() >= 20 => e,
            _ => self.config.noise.gyro_white / core.align_s.sqrt(),
        }
    }

    /// Start the filter: attitude from the levelled rest period and the given heading, the
    /// gyro bias from the rest rate less the Earth rate, position and velocity as given.
    #[allow(clippy::too_many_arguments)]
    fn start(&mut self, position: Geodetic, sigma_pos: Vec3, velocity: Vec3, sigma_vel: Vec3, yaw: f64, sigma_yaw: f64, t_s: f64) {
        let averaging = self.rest_rate_error();
        let core = &mut self.core;
        // Roll and pitch: levelled at rest, or as propagated since then (3-2-1 pitch and roll do
        // not depend on yaw, so the arbitrary yaw of the propagation drops out).
        let (roll, pitch) = match core.coarse_q_nb {
            Some(q) => {
                let e = Euler::from_q_nb(&q);
                (e.roll_rad, e.pitch_rad)
            }
            None => mean_level(&core.align_dv),
        };
        let noise = self.config.noise;
        let earth = LocalEarth::at(position.lat_rad, position.h_m);
        let q_nb = Euler { yaw_rad: yaw, pitch_rad: pitch, roll_rad: roll }.to_q_nb();
        let lever_n = q_nb.transform_vector(&self.config.lever_arm_b_m);
        let nav = NavState { t_s, position: displaced(&position, &(-lever_n)), v_eb_n: velocity, q_nb };
        // Gyro bias: the mean rest rate less the Earth rate; what remains unknown is the error
        // of that mean (`rest_rate_error`), the Earth rate's share of the heading error, and
        // the bias wander.
        let c_bn = q_nb.to_rotation_matrix().inverse();
        let mean_rate_b = core.align_dtheta / core.align_s;
        let heading_share = sigma_yaw.min(1.0) * OMEGA_IE_RAD_PER_S * earth.cos_lat;
        let gyro_bias_sigma = averaging.map(|a| (a.powi(2) + heading_share.powi(2) + noise.gyro_bias_psd * core.align_s).sqrt());
        // The levelling error is the accelerometer bias over g (they are fully correlated at
        // rest; the filter learns them apart once the vehicle manoeuvres).
        // Propagated since levelling, the tilt also carries the noise and bias of the horizontal
        // gyros over that time (the larger of the two, for both tilt axes).
        let (white_h, bias_h) = (noise.gyro_white.x.max(noise.gyro_white.y), gyro_bias_sigma.x.max(gyro_bias_sigma.y));
        let propagated = (white_h.powi(2) * core.coarse_s + (bias_h * core.coarse_s).powi(2)).sqrt();
        let tilt = (noise.accel_bias_initial_sigma / earth.g_n.z).max(1e-4).hypot(propagated);
        let mut p0 = [0.0; N];
        let mut set = |b: std::ops::Range<usize>, v: Vec3| b.zip(v.iter()).for_each(|(i, s)| p0[i] = s * s);
        set(POS, sigma_pos);
        set(VEL, sigma_vel);
        set(ATT, Vec3::new(tilt, tilt, sigma_yaw));
        set(BG, gyro_bias_sigma);
        set(BA, Vec3::repeat(noise.accel_bias_initial_sigma));
        if noise.scale_states {
            set(SG, Vec3::repeat(noise.gyro_scale_sigma));
            set(SA, Vec3::repeat(noise.accel_scale_sigma));
        }
        let mut nominal = Nominal::new(nav);
        nominal.gyro_bias_rad_per_s = mean_rate_b - c_bn * earth.omega_ie_n();
        core.filter = Some(ErrorStateFilter::new(nominal, &p0, noise, self.config.covariance_every));
        core.mode = Mode::Coasting;
    }

    /// Feed one GNSS fix (in arrival order). Its diagnostics (position and, when fused,
    /// velocity) are appended to the queue [`Self::drain_diagnostics`] returns.
    pub fn push_gnss(&mut self, fix: &GnssFix) {
        let before = self.diagnostics.len();
        self.gnss(fix);
        for d in &self.diagnostics[before..] {
            if d.kind == MeasurementKind::GnssPosition {
                match d.outcome {
                    Outcome::Fused => self.counters.gnss_fused += 1,
                    Outcome::Rejected(_) => self.counters.gnss_rejected += 1,
                    Outcome::Reset => self.counters.resets += 1,
                }
            }
        }
    }

    fn reject(&mut self, t_s: f64, reason: RejectReason) {
        self.diagnostics.push(Diagnostic::rejected_early(t_s, MeasurementKind::GnssPosition, reason));
    }

    fn gnss(&mut self, fix: &GnssFix) {
        if let Err(reason) = check_quality(fix, &self.config.gnss) {
            return self.reject(fix.t_s, reason);
        }
        if self.core.last_gnss_t_s.is_some_and(|t| fix.t_s <= t) {
            return self.reject(fix.t_s, RejectReason::OutOfOrder);
        }
        // Before the filter exists, a fix gives the alignment its position — and, with the
        // course as heading source, starts the filter once the vehicle moves fast enough.
        if self.core.filter.is_none() {
            self.core.position = Some(fix.position);
            self.core.position_sigma_m = fix.sigma_pos_n_m * self.config.gnss.sigma_scale;
            self.core.last_gnss_t_s = Some(fix.t_s);
            if let HeadingSource::GnssCourse { min_speed_m_per_s, sideslip_sigma_deg } = self.config.alignment.heading {
                let moving = fix.velocity.filter(|v| v.v_eb_n_m_per_s.xy().norm() >= min_speed_m_per_s);
                if let (true, Some(v)) = (self.core.leveled, moving) {
                    let speed = v.v_eb_n_m_per_s.xy().norm();
                    let course = v.v_eb_n_m_per_s.y.atan2(v.v_eb_n_m_per_s.x);
                    let sigma_course = v.sigma_n_m_per_s.xy().norm() / speed + sideslip_sigma_deg.to_radians();
                    let scale = self.config.gnss.sigma_scale;
                    let t = self.core.last_imu_t_s.unwrap_or(fix.t_s);
                    let position = displaced(&fix.position, &(v.v_eb_n_m_per_s * (t - fix.t_s)));
                    self.start(position, fix.sigma_pos_n_m * scale, v.v_eb_n_m_per_s, v.sigma_n_m_per_s * scale, course, sigma_course, t);
                    self.core.last_gnss_fused_s = Some(fix.t_s);
                    self.core.mode = Mode::Navigating;
                    let mut d = Diagnostic::rejected_early(fix.t_s, MeasurementKind::GnssPosition, RejectReason::NotAligned);
                    d.outcome = Outcome::Reset;
                    self.diagnostics.push(d);
                    return;
                }
            }
            return self.reject(fix.t_s, RejectReason::NotAligned);
        }
        let now = self.core.last_imu_t_s.unwrap_or(fix.t_s);
        if now - fix.t_s > self.config.gnss.max_delay_s {
            return self.reject(fix.t_s, RejectReason::TooOld);
        }
        // Rewind to the last snapshot before the fix, replay up to it, fuse, replay the rest.
        let split = self.history.iter().position(|(_, e)| e.t_s() > fix.t_s);
        let start = split.and_then(|i| (0..=i).rev().find(|&j| self.history[j].0.is_some()));
        match (split, start) {
            (Some(i), Some(j)) => {
                let from = self.history[j].0.as_ref().expect("found with a snapshot");
                self.core.restore_from(from);
                self.replaying = true;
                for k in j..i {
                    self.replay(k);
                }
                // The fix becomes part of the history (with the state before it), is fused,
                // and everything after it is replayed.
                let snapshot = self.snapshot();
                self.history.insert(i, (Some(snapshot), Event::Gnss(*fix)));
                self.fuse_gnss(fix);
                self.counters.delayed_fused += 1;
                for k in (i + 1)..self.history.len() {
                    if let Some(c) = self.history[k].0.as_mut() {
                        c.restore_from(&self.core);
                    }
                    self.replay(k);
                }
                self.replaying = false;
            }
            _ => {
                self.record(Event::Gnss(*fix));
                self.fuse_gnss(fix);
            }
        }
    }

    /// Re-apply history event `k` to the current state (its diagnostics were reported the
    /// first time).
    fn replay(&mut self, k: usize) {
        match self.history[k].1 {
            Event::Imu(s) => {
                let _ = self.apply_imu(&s);
            }
            Event::Gnss(f) => {
                let before = self.diagnostics.len();
                self.fuse_gnss(&f);
                self.diagnostics.truncate(before);
            }
        }
    }

    /// Fuse a fix that passed the quality checks into the current state (at or just after its
    /// time of validity).
    fn fuse_gnss(&mut self, fix: &GnssFix) {
        let config = self.config;
        let core = &mut self.core;
        core.last_gnss_t_s = Some(fix.t_s);
        let filter = core.filter.as_mut().expect("checked by the caller");
        let scale = config.gnss.sigma_scale;
        let dt = fix.t_s - filter.nominal().nav.t_s;
        let mut pos = GnssPosition { position: fix.position, sigma_n_m: fix.sigma_pos_n_m * scale, lever_b_m: config.lever_arm_b_m }
            .linearize(filter.nominal());
        // The state is at most one IMU interval before the fix: move the prediction by v·Δt.
        pos.innovation -= filter.nominal().nav.v_eb_n * dt;
        for i in 0..3 {
            pos.h[(i, VEL.start + i)] += dt;
        }
        let gate = self.gates[3];
        let stats = filter.update(&pos, Some(gate));
        let mut record = to_diagnostic(fix.t_s, &pos, stats.as_ref(), gate);
        match stats {
            Some(s) if s.applied => {
                core.gated_since_s = None;
                core.last_gnss_fused_s = Some(fix.t_s);
            }
            Some(_) => {
                let since = *core.gated_since_s.get_or_insert(fix.t_s);
                if fix.t_s - since >= config.gnss.reset_after_s {
                    // Controlled reset: position and velocity to the fix, correlations dropped.
                    let mut nominal = *filter.nominal();
                    let lever_n = nominal.nav.q_nb.transform_vector(&config.lever_arm_b_m);
                    let v = fix.velocity.map(|v| v.v_eb_n_m_per_s).unwrap_or(nominal.nav.v_eb_n);
                    nominal.nav.position = displaced(&fix.position, &(-lever_n - v * dt));
                    let mut resets = Vec::new();
                    for i in 0..3 {
                        resets.push((POS.start + i, (fix.sigma_pos_n_m[i] * scale).powi(2)));
                    }
                    if let Some(vel) = fix.velocity {
                        nominal.nav.v_eb_n = vel.v_eb_n_m_per_s;
                        for i in 0..3 {
                            resets.push((VEL.start + i, (vel.sigma_n_m_per_s[i] * scale).powi(2).max(1e-4)));
                        }
                    }
                    filter.reset(nominal, &resets);
                    core.gated_since_s = None;
                    core.last_gnss_fused_s = Some(fix.t_s);
                    record.outcome = Outcome::Reset;
                }
            }
            None => {}
        }
        self.diagnostics.push(record);
        let fused = matches!(record.outcome, Outcome::Fused);
        if !(fused && config.gnss.fuse_velocity) {
            return;
        }
        let Some(v) = fix.velocity else { return };
        let model = GnssVelocity { v_n_m_per_s: v.v_eb_n_m_per_s, sigma_n_m_per_s: v.sigma_n_m_per_s * scale, lever_b_m: config.lever_arm_b_m };
        let omega = filter.omega_ib_b();
        if v.has_down {
            let m = model.linearize(filter.nominal(), &omega);
            let gate = self.gates[3];
            let s = filter.update(&m, Some(gate));
            self.diagnostics.push(to_diagnostic(fix.t_s, &m, s.as_ref(), gate));
        } else {
            let m = model.linearize_horizontal(filter.nominal(), &omega);
            let gate = self.gates[2];
            let s = filter.update(&m, Some(gate));
            self.diagnostics.push(to_diagnostic(fix.t_s, &m, s.as_ref(), gate));
        }
    }
}

fn to_diagnostic<const M: usize>(
    t_s: f64,
    m: &Linearized<M>,
    stats: Option<&crate::eskf::filter::UpdateStats<M>>,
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


#[cfg(test)]
mod tests {
    use super::*;
    use crate::eskf::control::GnssControlConfig;
    use crate::gnss_fix::{FixType, ReportedAccuracy, Velocity};
    use crate::imu::model::ImuErrorModel;
    use crate::imu::spec::ImuSpec;
    use crate::sim::{body_rates, Kinematics};

    fn config(heading: HeadingSource) -> NavigatorConfig {
        let mut spec = ImuSpec::ideal();
        spec.gyro.noise_density = 1e-6;
        spec.accel.noise_density = 1e-5;
        NavigatorConfig {
            noise: ProcessNoise::from_spec(&spec, 1.0, false),
            covariance_every: 1,
            lever_arm_b_m: Vec3::zeros(),
            alignment: AlignmentConfig { static_s: 10.0, heading, position: Some(Geodetic::from_deg(54.2, 37.6, 200.0)) },
            gnss: GnssControlConfig::default(),
            zupt: None,
            nhc_sigma_m_per_s: None,
            nhc_every: 1,
            nhc_mounting_sigma_rad: 0.0,
            coast_after_s: 2.0,
        }
    }

    /// Exact increments of an IMU at rest with the given yaw.
    fn at_rest(yaw_deg: f64, k: u64) -> ImuSample {
        let kin = Kinematics { v_eb_n: Vec3::zeros(), a_eb_n: Vec3::zeros(), euler: Euler::from_deg(yaw_deg, 0.0, 0.0), euler_rates: Vec3::zeros() };
        let (w, f) = body_rates(&kin, &Geodetic::from_deg(54.2, 37.6, 200.0));
        ImuSample::from_rates(k as f64 * 0.01, 0.01, w, f)
    }

    #[test]
    fn bad_imu_samples_are_refused_counted_and_harmless() {
        let mut nav = Navigator::new(config(HeadingSource::Fixed { yaw_deg: 0.0, sigma_deg: 1.0 }));
        for k in 1..=1500 {
            nav.push_imu(&at_rest(0.0, k)).unwrap();
        }
        assert_eq!(nav.mode(), Mode::Coasting, "aligned after 10 s, no GNSS");
        let before = nav.solution().unwrap();
        let mut nan = at_rest(0.0, 1501);
        nan.dv_b_m_per_s.y = f64::NAN;
        assert!(matches!(nav.push_imu(&nan), Err(InputError::NonFinite { .. })));
        assert!(matches!(nav.push_imu(&at_rest(0.0, 1400)), Err(InputError::TimeNotIncreasing { .. })));
        assert!(matches!(nav.push_imu(&at_rest(0.0, 1500)), Err(InputError::TimeNotIncreasing { .. })), "duplicate time");
        assert_eq!(nav.counters().imu_rejected, 3);
        assert_eq!(nav.solution().unwrap(), before, "refused samples change nothing");
        nav.push_imu(&at_rest(0.0, 1501)).unwrap();
    }

    #[test]
    fn gnss_fixes_out_of_order_too_old_or_poor_are_rejected_with_reasons() {
        let mut nav = Navigator::new(config(HeadingSource::Fixed { yaw_deg: 0.0, sigma_deg: 1.0 }));
        for k in 1..=1200 {
            nav.push_imu(&at_rest(0.0, k)).unwrap();
        }
        let fix = |t_s: f64, fix: FixType, sats: u8| GnssFix {
            t_s,
            week: None,
            position: Geodetic::from_deg(54.2, 37.6, 200.0),
            sigma_pos_n_m: Vec3::repeat(1.0),
            velocity: Some(Velocity { v_eb_n_m_per_s: Vec3::zeros(), sigma_n_m_per_s: Vec3::repeat(0.1), has_down: true }),
            fix,
            satellites: Some(sats),
            geoid_height_m: None,
            reported: ReportedAccuracy::default(),
        };
        let outcome = |nav: &mut Navigator, f: GnssFix| {
            nav.push_gnss(&f);
            nav.drain_diagnostics().find(|d| d.kind == MeasurementKind::GnssPosition).unwrap().outcome
        };
        assert_eq!(outcome(&mut nav, fix(11.9, FixType::Fix3d, 10)), Outcome::Fused);
        assert_eq!(outcome(&mut nav, fix(11.8, FixType::Fix3d, 10)), Outcome::Rejected(RejectReason::OutOfOrder));
        assert_eq!(outcome(&mut nav, fix(11.95, FixType::Fix2d, 10)), Outcome::Rejected(RejectReason::FixType));
        assert_eq!(outcome(&mut nav, fix(11.96, FixType::Fix3d, 2)), Outcome::Rejected(RejectReason::Satellites));
        let mut far = fix(11.97, FixType::Fix3d, 10);
        far.position.lat_rad += 1e-3;
        assert_eq!(outcome(&mut nav, far), Outcome::Rejected(RejectReason::Gate), "6 km off");
        let mut nan = fix(11.98, FixType::Fix3d, 10);
        nan.position.h_m = f64::NAN;
        assert_eq!(outcome(&mut nav, nan), Outcome::Rejected(RejectReason::Invalid));
        for k in 1201..=1300 {
            nav.push_imu(&at_rest(0.0, k)).unwrap();
        }
        assert_eq!(outcome(&mut nav, fix(12.0, FixType::Fix3d, 10)), Outcome::Rejected(RejectReason::TooOld), "1 s behind the IMU");
        assert_eq!(nav.counters().gnss_rejected, 6);
    }

    /// A car braking gently (0.8 m/s²) passes the magnitude tests — |f| − g = a²/2g — but not
    /// the navigation-frame one; at rest a strong 31 Hz vibration (±1 m/s², ±0.05 rad/s, as the
    /// recorded car's engine) averages out of the mean and the car is still.
    #[test]
    fn braking_is_not_rest_and_vibration_at_rest_is() {
        let z = ZuptConfig { sigma_m_per_s: 0.02, window: 100, max_rate_rad_per_s: 0.05, max_accel_m_per_s2: 0.3, max_nav_accel_m_per_s2: 0.3, every: 1, during_navigation: true };
        let g = 9.81;
        let (mut braking, mut resting) = (StillDetector::new(), StillDetector::new());
        let (mut b, mut r) = (None, None);
        for k in 0..300 {
            let a = 0.8;
            let f = Vec3::new(-a, 0.0, -g);
            b = Some(braking.push(0.0, f, g, Vec3::new(-a, 0.0, 0.0), &z));
            let phase = 2.0 * std::f64::consts::PI * 31.0 * k as f64 * 0.01 + 0.3;
            let (vib_f, vib_w) = (1.0 * phase.sin(), 0.05 * phase.cos());
            let f = Vec3::new(vib_f, 0.0, -g);
            r = Some(resting.push(vib_w.abs(), f, g, Vec3::new(vib_f, 0.0, 0.0), &z));
        }
        let (b, r) = (b.unwrap(), r.unwrap());
        assert!(b.rate < z.max_rate_rad_per_s && b.accel < z.max_accel_m_per_s2, "the magnitude tests alone would call braking rest: {b:?}");
        assert!(!b.is_still(&z), "{b:?}");
        assert!((b.accel_n - 0.8).abs() < 1e-9, "{b:?}");
        assert!(r.is_still(&z), "{r:?}");
    }

    /// A rolling stop — braking at 1.5 m/s² to 0 and at once accelerating again — is not rest:
    /// the slow mean of a_n passes through zero, but not for a window, and the fast mean never
    /// drops below twice the threshold. A stop of 3 s after the same braking is rest from its
    /// 2.6th second on (the mean needs ln 5 time constants, 1.6 s, to forget the braking, then
    /// the hold takes one more), and rest ends within 3 samples of a 1.5 m/s² drive-off (the
    /// body-frame change of f_b; the a_n mean alone took 0.22 s). A gentle 0.5 m/s² drive-off
    /// whose a_n the updates have hidden (a_n held at 0) ends the rest within 12 samples.
    #[test]
    fn a_rolling_stop_is_not_rest_and_a_stop_ends_at_the_drive_off() {
        let z = ZuptConfig { sigma_m_per_s: 0.02, window: 100, max_rate_rad_per_s: 0.05, max_accel_m_per_s2: 0.3, max_nav_accel_m_per_s2: 0.3, every: 1, during_navigation: true };
        let g = 9.81;
        // The samples, counted from the end of the braking, that are rest; `hidden`: a_n is 0
        // once the car has stopped, as if the updates had explained the drive-off away.
        let run = |stop_samples: usize, drive_off: f64, hidden: bool| {
            let mut d = StillDetector::new();
            let profile = std::iter::repeat_n(-1.5, 200).chain(std::iter::repeat_n(0.0, stop_samples)).chain(std::iter::repeat_n(drive_off, 200));
            let mut still = Vec::new();
            for (k, a) in profile.enumerate() {
                let f = Vec3::new(a, 0.0, -g);
                let a_n = if hidden && k >= 200 { 0.0 } else { a };
                if d.push(0.0, f, g, Vec3::new(a_n, 0.0, 0.0), &z).is_still(&z) {
                    still.push(k as i64 - 200);
                }
            }
            still
        };
        assert!(run(0, 1.5, false).is_empty(), "rolling stop: {:?} still", run(0, 1.5, false));
        let still = run(300, 1.5, false);
        let (first, last) = (*still.first().unwrap(), *still.last().unwrap());
        assert!((255..=270).contains(&first), "rest from sample {first} of the stop");
        assert!((300..303).contains(&last), "rest until sample {last}: the drive-off is at 300");
        assert_eq!(still.len() as i64, last - first + 1, "one stretch of rest");
        // Only the onset shows in f_b (a steady acceleration looks like a tilt to an
        // accelerometer): what is checked is that rest ends there, so no update hides more.
        let still = run(300, 0.5, true);
        let end = (300..).find(|k| !still.contains(k)).unwrap();
        assert!(end <= 312, "gentle drive-off, a_n hidden: rest until sample {end}");
    }

    /// Fixes that arrive late rewind the navigator and re-run the samples after them; the
    /// zero-velocity updates of those samples are applied again but counted once.
    #[test]
    fn a_rewind_does_not_count_zero_velocity_updates_twice() {
        let run = |late_fixes: bool| {
            let mut cfg = config(HeadingSource::Fixed { yaw_deg: 0.0, sigma_deg: 1.0 });
            cfg.zupt = Some(ZuptConfig { sigma_m_per_s: 0.02, window: 100, max_rate_rad_per_s: 0.05, max_accel_m_per_s2: 0.3, max_nav_accel_m_per_s2: 0.3, every: 1, during_navigation: true });
            let mut nav = Navigator::new(cfg);
            for k in 1..=1600 {
                nav.push_imu(&at_rest(0.0, k)).unwrap();
                if late_fixes && k > 1100 && k % 25 == 0 {
                    // Valid 5 samples ago: the navigator rewinds to the snapshot before that.
                    let t_s = (k - 5) as f64 * 0.01 - 0.001;
                    nav.push_gnss(&GnssFix {
                        t_s,
                        week: None,
                        position: Geodetic::from_deg(54.2, 37.6, 200.0),
                        sigma_pos_n_m: Vec3::repeat(1.0),
                        velocity: None,
                        fix: FixType::Fix3d,
                        satellites: Some(10),
                        geoid_height_m: None,
                        reported: ReportedAccuracy::default(),
                    });
                }
            }
            nav.counters()
        };
        let (plain, rewound) = (run(false), run(true));
        assert!(rewound.delayed_fused >= 15, "{rewound:?}");
        assert!(plain.zupts > 500, "{plain:?}");
        assert_eq!(rewound.zupts, plain.zupts);
    }

    /// With a navigation-grade gyro (bias 0.01 °/h) gyrocompassing finds the heading; the
    /// error is within 3σ of its predicted σ.
    #[test]
    fn gyrocompassing_finds_the_heading() {
        let mut cfg = config(HeadingSource::Gyrocompass);
        cfg.alignment.static_s = 300.0;
        cfg.noise.gyro_bias_initial_sigma = 0.01 * crate::units::DEG_PER_H;
        let mut unit = ImuErrorModel::new(&ImuSpec::ideal(), 1);
        let mut nav = Navigator::new(cfg);
        for k in 1..=30_100 {
            nav.push_imu(&unit.apply(&at_rest(63.0, k)).unwrap()).unwrap();
        }
        let s = nav.solution().unwrap();
        let yaw = Euler::from_q_nb(&s.nominal.nav.q_nb).yaw_rad.to_degrees();
        let sigma = s.sigma_att_rad.z.to_degrees();
        assert!((yaw - 63.0).abs() < 3.0 * sigma.max(0.01), "yaw {yaw}°, σ {sigma}°");
        assert!(sigma < 1.0, "σ {sigma}°");
    }
}
