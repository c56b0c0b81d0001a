//! The navigator: the phase machine around the ESKF, and what the daemon, `gins sim` and
//! `gins replay` drive. One file per job:
//!
//! - here: the phases ([`Phase`]: waiting → aligning → navigating, the filter owned by the
//!   last, with the published mode `navigating` or `coasting` by the age of the last fused
//!   fix), their transitions, made in one function and counted by reason
//!   ([`TransitionCounts`]), and the IMU input's checks;
//! - [`alignment`]: levelling, heading and the filter's start, with its own record of the rest;
//! - [`in_motion`]: the attitude of a vehicle already moving, by velocity matching;
//! - [`installation`]: the receiver's wander, the mounting, the constraint's point and the
//!   GNSS time tag, estimated with their priors;
//! - [`yaw_gsf`]: the yaw from GNSS velocity in any manoeuvre, by a Gaussian sum of EKFs;
//! - [`rewind`]: delayed fixes fused at their time of validity by buffer-and-replay;
//! - [`forecast`]: the outage forecasts, which check σ over an outage's span while GNSS is
//!   there and rescale the white noise;
//! - [`settings`]: the navigator's settings as a user writes them, and the defaults;
//! - [`aid`]: each aid source — GNSS, zero-velocity updates (with the detector that says the
//!   vehicle is at rest), the non-holonomic constraint, the yaw from the GNSS velocity — with
//!   its own state and the status of its latest fusion: when to fuse, apart from how.

use crate::error::InputError;
use crate::eskf::control::{gate_threshold, Diagnostic};
pub use aid::gnss::GnssControlConfig;
use crate::eskf::process::ProcessNoise;
use crate::eskf::state::{Nominal, ATT, POS, VEL};
use crate::eskf::ErrorStateFilter;
use crate::imu::ImuSample;
use crate::Vec3;
use rewind::Event;

pub mod aid;
pub mod alignment;
pub mod forecast;
pub mod in_motion;
pub mod installation;
pub mod rewind;
pub mod settings;
pub mod yaw_gsf;

pub use aid::zupt::ZuptConfig;
pub use alignment::{AlignmentConfig, HeadingSource};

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
    /// The installation's priors ([`installation`]).
    pub installation: installation::InstallationConfig,
    /// Without a fused fix for this long, the mode is `coasting` (s).
    pub coast_after_s: f64,
    /// The most the IMU can report; samples beyond are refused, samples at its range are
    /// clipped.
    pub imu_limits: ImuLimits,
    /// What is assumed about the vehicle's motion while no IMU data arrive.
    pub imu_gap: ImuGapModel,
    /// Raise the white noise (ARW, VRW) of each body axis to what the levelling rest shows
    /// ([`RestNoise`]), never below `noise`'s.
    pub white_noise_from_rest: bool,
    /// Rescale the white noise by the outage forecasts ([`forecast`]), never below what the
    /// filter started with.
    pub white_noise_forecasts: bool,
}

/// The white noise the levelling rest shows, per body axis: the standard deviation of each
/// axis's rate and specific force over the rest, times √dt (a white noise of density σ_c
/// sampled at dt has σ_c/√dt per sample: Groves 2013 eq. 4.31 / §4.4.3). It is the vibration
/// the installed IMU really sees — an engine running puts it far above the datasheet's figure
/// and far from equal on the three axes —, measured on every vehicle at its own rest instead
/// of tuned per recording. A std cannot exceed the sensor's range, so it is bounded there.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct RestNoise {
    n: u64,
    sum_dt: f64,
    sum_w: Vec3,
    sum_w2: Vec3,
    sum_f: Vec3,
    sum_f2: Vec3,
}

impl RestNoise {
    /// Fewest samples for a standard deviation worth using (its relative σ is 1/√(2n)).
    const MIN_SAMPLES: u64 = 50;

    fn push(&mut self, raw: &ImuSample) {
        let (w, f) = (raw.dtheta_b_rad / raw.dt_s, raw.dv_b_m_per_s / raw.dt_s);
        self.n += 1;
        self.sum_dt += raw.dt_s;
        self.sum_w += w;
        self.sum_w2 += w.component_mul(&w);
        self.sum_f += f;
        self.sum_f2 += f.component_mul(&f);
    }

    /// (ARW rad/√s, VRW m/s/√s) per body axis, once enough samples were seen.
    pub fn densities(&self) -> Option<(Vec3, Vec3)> {
        if self.n < Self::MIN_SAMPLES {
            return None;
        }
        let k = self.n as f64;
        let std = |sum: Vec3, sum2: Vec3| (sum2 / k - (sum / k).component_mul(&(sum / k))).map(|v| v.max(0.0).sqrt());
        let root_dt = (self.sum_dt / k).sqrt();
        Some((std(self.sum_w, self.sum_w2) * root_dt, std(self.sum_f, self.sum_f2) * root_dt))
    }

    /// `noise` with its white terms raised to the rest's ([`raise_white_noise`]).
    pub fn applied_to(&self, noise: &ProcessNoise, limits: &ImuLimits) -> ProcessNoise {
        match self.densities() {
            Some(measured) => raise_white_noise(noise, measured, self.sum_dt / self.n as f64, limits),
            None => *noise,
        }
    }
}

/// `noise` with its white terms (ARW, VRW per body axis) raised to `measured`, never below the
/// configured ones, each bounded by the sensor's range (`limits`) as a density over the mean
/// sample interval `mean_dt_s`: a standard deviation cannot exceed the range.
pub(crate) fn raise_white_noise(noise: &ProcessNoise, (arw, vrw): (Vec3, Vec3), mean_dt_s: f64, limits: &ImuLimits) -> ProcessNoise {
    let (arw, vrw) = range_bounded(limits, mean_dt_s, arw, vrw);
    ProcessNoise { gyro_white: noise.gyro_white.sup(&arw), accel_white: noise.accel_white.sup(&vrw), ..*noise }
}

/// White-noise densities (ARW, VRW per body axis) bounded by the sensor's range as densities
/// over the sample interval `dt_s`: a standard deviation cannot exceed the range. Unbounded
/// before any sample (`dt_s` 0).
pub(crate) fn range_bounded(limits: &ImuLimits, dt_s: f64, arw: Vec3, vrw: Vec3) -> (Vec3, Vec3) {
    if dt_s <= 0.0 {
        return (arw, vrw);
    }
    let root_dt = dt_s.sqrt();
    (arw.map(|v| v.min(limits.rate_range_rad_per_s * root_dt)), vrw.map(|v| v.min(limits.specific_force_range_m_per_s2 * root_dt)))
}

/// The vehicle's motion that is not observed while IMU samples are missing
/// ([`ErrorStateFilter::bridge_gap`]): a property of the vehicle (how hard it can accelerate
/// and turn unseen), not of the sensor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuGapModel {
    /// An interval this many sample intervals longer than the sample's own is a gap.
    pub min_missing_samples: f64,
    /// 1σ of the unknown constant acceleration over a gap, per NED axis (m/s²).
    pub accel_sigma_m_per_s2: f64,
    /// 1σ of the unknown constant rotation rate over a gap, per axis (rad/s).
    pub rate_sigma_rad_per_s: f64,
    /// A gap longer than this is not bridged (s): the solution is dropped, and resumed at the
    /// next fix from its position and velocity, with the heading of the configured source
    /// (the course, when moving fast enough) or the last one, σ grown by the unseen rotation.
    /// Bridged, the unseen rotation's σ must stay in the small-angle regime the error state
    /// is linear in.
    pub max_bridged_s: f64,
}

/// The largest angular rate and specific force a sensor can report, as vector norms: each axis
/// saturates at its range R, which its scale factor and bias may stretch (to 3σ), so no sample
/// of that sensor exceeds √3 · (R (1 + 3σ_s) + 3σ_b), whatever the mounting rotation. Anything
/// beyond is not a measurement (a corrupted message, a unit error) and is refused before it
/// reaches the strapdown.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuLimits {
    /// |ω| bound (rad/s).
    pub max_rate_rad_per_s: f64,
    /// |f| bound (m/s²).
    pub max_specific_force_m_per_s2: f64,
    /// The gyro's range per axis (rad/s): an axis at [`CLIP_FRACTION`] of it or beyond is
    /// clipped.
    pub rate_range_rad_per_s: f64,
    /// The accelerometer's range per axis (m/s²).
    pub specific_force_range_m_per_s2: f64,
    /// The largest gyro bias the sensor can have, as a vector norm: √3 · 3σ of its turn-on
    /// bias (rad/s). A rest whose mean rate exceeds it (and the Earth rate) was no rest.
    pub gyro_bias_bound_rad_per_s: f64,
}

/// An axis reading at this fraction of the range or beyond is taken as clipped: a saturated
/// output sits at full scale, give or take the sensor's scale-factor error, which for the
/// catalog's MEMS parts is within 1–2 %.
pub const CLIP_FRACTION: f64 = 0.98;

/// The longest interval one IMU sample may span (s): 5 Hz, below any strapdown's rate. A
/// longer increment (a sender's unit error, or a gap folded into one sample) would be
/// integrated as if the motion had been constant over it; gaps are bridged instead
/// ([`ImuGapModel`]).
pub const MAX_SAMPLE_INTERVAL_S: f64 = 0.2;

/// Which axes of one sample clipped.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct Clipped {
    /// Gyro axes x, y, z.
    pub gyro: [bool; 3],
    /// Accelerometer axes.
    pub accel: [bool; 3],
}

impl Clipped {
    /// Whether any axis clipped.
    pub fn any(&self) -> bool {
        self.gyro.iter().chain(&self.accel).any(|&c| c)
    }
}

impl ImuLimits {
    /// No bound (an ideal sensor of unlimited range).
    pub const NONE: Self = Self {
        max_rate_rad_per_s: f64::INFINITY,
        max_specific_force_m_per_s2: f64::INFINITY,
        rate_range_rad_per_s: f64::INFINITY,
        specific_force_range_m_per_s2: f64::INFINITY,
        gyro_bias_bound_rad_per_s: f64::INFINITY,
    };

    /// The bounds of a catalog sensor (type docs).
    pub fn of(spec: &crate::imu::spec::ImuSpec) -> Self {
        let bound = |m: &crate::imu::spec::AxisModel| 3f64.sqrt() * (m.range * (1.0 + 3.0 * m.scale_factor_sigma) + 3.0 * m.bias_sigma);
        Self {
            max_rate_rad_per_s: bound(&spec.gyro),
            max_specific_force_m_per_s2: bound(&spec.accel),
            rate_range_rad_per_s: spec.gyro.range,
            specific_force_range_m_per_s2: spec.accel.range,
            gyro_bias_bound_rad_per_s: 3f64.sqrt() * 3.0 * spec.gyro.bias_sigma,
        }
    }

    /// The 1σ turn-on gyro bias per axis (rad/s): what is known of it before any rest has
    /// measured it (from [`Self::gyro_bias_bound_rad_per_s`]); `None` without a bound.
    pub fn gyro_turn_on_bias_sigma(&self) -> Option<f64> {
        let sigma = self.gyro_bias_bound_rad_per_s / (3.0 * 3f64.sqrt());
        sigma.is_finite().then_some(sigma)
    }

    /// The axes of `s` at the range (see [`CLIP_FRACTION`]).
    pub fn clipped(&self, s: &ImuSample) -> Clipped {
        let at = |x: f64, range: f64| x.abs() / s.dt_s >= CLIP_FRACTION * range;
        let (w, f) = (s.dtheta_b_rad, s.dv_b_m_per_s);
        let (rw, rf) = (self.rate_range_rad_per_s, self.specific_force_range_m_per_s2);
        Clipped { gyro: [0, 1, 2].map(|i| at(w[i], rw)), accel: [0, 1, 2].map(|i| at(f[i], rf)) }
    }

    /// Refuse a sample beyond the bounds, or one spanning more than [`MAX_SAMPLE_INTERVAL_S`].
    pub fn check(&self, s: &ImuSample) -> Result<(), InputError> {
        if s.dt_s > MAX_SAMPLE_INTERVAL_S {
            return Err(InputError::OutOfRange { field: "imu interval (s)", value: s.dt_s, range: "(0, 0.2]" });
        }
        let (rate, force) = (s.dtheta_b_rad.norm() / s.dt_s, s.dv_b_m_per_s.norm() / s.dt_s);
        if rate > self.max_rate_rad_per_s {
            return Err(InputError::BeyondSensor { field: "imu |ω| (rad/s)", value: rate, limit: self.max_rate_rad_per_s });
        }
        if force > self.max_specific_force_m_per_s2 {
            return Err(InputError::BeyondSensor { field: "imu |f| (m/s²)", value: force, limit: self.max_specific_force_m_per_s2 });
        }
        Ok(())
    }
}

/// What the navigator is doing: one variant per phase, each owning what only it has. The
/// transitions between them are made in one place, [`Navigator::transition`], each for a
/// reason that is counted ([`TransitionCounts`]).
#[derive(Debug, Clone)]
enum Phase {
    /// No IMU sample yet.
    Waiting,
    /// Before the filter starts: levelling at rest, or aligning in motion, and waiting for a
    /// position and a heading ([`alignment`]), at the step it has reached.
    Aligning(alignment::AlignStep),
    /// The filter runs; `aided` while a fix was fused within `coast_after_s` (the published
    /// mode `navigating`, else `coasting`); `before`, the alignment's step it started from,
    /// which a dropped filter returns to.
    Navigating { filter: ErrorStateFilter, aided: bool, before: alignment::AlignStep },
}

impl Phase {
    fn filter(&self) -> Option<&ErrorStateFilter> {
        match self {
            Phase::Navigating { filter, .. } => Some(filter),
            _ => None,
        }
    }

    fn filter_mut(&mut self) -> Option<&mut ErrorStateFilter> {
        match self {
            Phase::Navigating { filter, .. } => Some(filter),
            _ => None,
        }
    }

    /// The published mode.
    fn mode(&self) -> Mode {
        match self {
            Phase::Waiting => Mode::Waiting,
            Phase::Aligning(_) => Mode::Aligning,
            Phase::Navigating { aided: true, .. } => Mode::Navigating,
            Phase::Navigating { aided: false, .. } => Mode::Coasting,
        }
    }
}

/// Why the navigator changes phase ([`Navigator::transition`]).
#[derive(Debug)]
enum Transition {
    /// An IMU sample before the filter starts.
    Aligning,
    /// The filter starts.
    Started(ErrorStateFilter, Start),
    /// A fix fused within `coast_after_s`.
    Aided,
    /// None fused for `coast_after_s`.
    Coasting,
    /// The filter is dropped; alignment resumes.
    Dropped(Dropped),
}

/// How the filter started.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Start {
    /// Levelled at rest (or resumed after an IMU gap from the attitude carried since).
    AtRest,
    /// Aligned in motion, by velocity matching ([`in_motion`]).
    InMotion,
}

/// Why the filter was dropped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Dropped {
    /// An IMU gap too long to bridge ([`ImuGapModel::max_bridged_s`]).
    ImuGap,
    /// The input that started it would have made it non-finite, or one that would have, with
    /// no earlier state to go back to.
    Diverging,
}

/// The phase changes, by reason (module docs of [`Phase`]); while a rewind replays, nothing is
/// counted twice.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct TransitionCounts {
    /// `waiting` → `aligning`: the first IMU sample.
    pub aligning: u64,
    /// The filter started, levelled at rest (or resumed after a gap).
    pub started_at_rest: u64,
    /// The filter started on a moving vehicle, by velocity matching.
    pub started_in_motion: u64,
    /// `coasting` → `navigating`: a fix fused.
    pub aided: u64,
    /// `navigating` → `coasting`: none fused for `coast_after_s`.
    pub coasting: u64,
    /// The filter dropped at an IMU gap too long to bridge.
    pub dropped_at_imu_gap: u64,
    /// The filter dropped: the input that started it would have made it non-finite.
    pub dropped_diverging: u64,
}

/// The IMU input's own record: the last sample's time, the samples since the start, and the
/// last one on which an accelerometer axis clipped.
#[derive(Debug, Clone, Copy, Default)]
struct ImuInput {
    last_t_s: Option<f64>,
    samples: u64,
    accel_clipped_t_s: Option<f64>,
}

/// The mutable navigation state: what a rewind restores — the phase (and with it the filter)
/// and the plain records of each part beside it, each `Copy`, so a field added later is
/// restored with the rest.
#[derive(Debug, Clone)]
struct Core {
    phase: Phase,
    imu: ImuInput,
    alignment: alignment::Alignment,
    gnss: aid::gnss::GnssAid,
    zupt: aid::zupt::ZuptAid,
    nhc: aid::nhc::NhcAid,
}

/// The accelerometer bias is not learnt for this long after the last clipped sample (s): the
/// velocity error the clipping left is corrected by the next fixes, which at 5–10 Hz come
/// within this time, and must not be read as a bias.
pub const ACCEL_CLIP_HOLD_S: f64 = 0.5;

/// This many fixes in a row refused for their time make a clock mismatch
/// ([`ClockCheck::mismatch`]): one is a stray stamp, a run is a wrong time base.
pub const CLOCK_MISMATCH_AFTER: u32 = 5;

impl Core {
    /// Copy `other` into this one without allocating (the filter's covariance is copied in
    /// place).
    fn restore_from(&mut self, other: &Core) {
        match (&mut self.phase, &other.phase) {
            (Phase::Navigating { filter: mine, aided: a, before: x }, Phase::Navigating { filter: theirs, aided: b, before: y }) => {
                mine.restore_from(theirs);
                (*a, *x) = (*b, *y);
            }
            (mine, theirs) => *mine = theirs.clone(),
        }
        (self.imu, self.alignment, self.gnss, self.zupt, self.nhc) = (other.imu, other.alignment, other.gnss, other.zupt, other.nhc);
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
    /// Controlled resets to GNSS (after `reset_after_s` of refusals, or at once on three refused
    /// fixes that agree with each other: [`NavCounters::resets_on_agreeing_fixes`]).
    pub resets: u64,
    /// Of the resets, those made because three consecutive fixes the gate refused lay on a
    /// line: the filter, not the fixes, was wrong.
    #[serde(default)]
    pub resets_on_agreeing_fixes: u64,
    /// Fixes fused after a rewind.
    pub delayed_fused: u64,
    /// Zero-velocity updates applied.
    pub zupts: u64,
    /// Inputs refused because they would have made the filter non-finite (the filter is put
    /// back as it was before them).
    #[serde(default)]
    pub diverging_refused: u64,
    /// Negative variances the filter set to zero (counted, not silent; a healthy filter has
    /// none). Since the filter started.
    #[serde(default)]
    pub clamped_variances: u64,
    /// IMU samples with an axis at the sensor's range (integrated with their unmeasured
    /// excess as noise, the accelerometer bias not learnt meanwhile).
    #[serde(default)]
    pub imu_clipped: u64,
    /// Gaps in the IMU data bridged (see [`ImuGapModel`]).
    #[serde(default)]
    pub imu_gaps: u64,
    /// Their total length (ms).
    #[serde(default)]
    pub imu_gap_ms: u64,
    /// Gaps too long to bridge: the solution was dropped and resumed at the next fix.
    #[serde(default)]
    pub imu_gaps_realigned: u64,
    /// Static levellings started again because the vehicle was not at rest: a fix's velocity
    /// inconsistent with zero, or a mean rate over the rest beyond the Earth rate and the
    /// sensor's largest bias.
    #[serde(default)]
    pub levelling_restarts: u64,
    /// Alignments on a moving vehicle, by velocity matching ([`in_motion`]).
    #[serde(default)]
    pub in_motion_alignments: u64,
    /// Levellings that did not start the filter: the tilt σ they leave (the accelerometer bias
    /// over g) is beyond the error state's small angle ([`in_motion::MAX_SIGMA_RAD`]).
    #[serde(default)]
    pub levelled_tilt_refused: u64,
    /// Yaws found again by velocity matching because their σ had outgrown the error state's
    /// small-angle regime ([`Navigator::realign_unsure_yaw`]).
    #[serde(default)]
    pub yaw_realignments: u64,
    /// Filter starts whose yaw came from the Gaussian sum of yaw EKFs ([`yaw_gsf`]): the
    /// heading source had none, and the manoeuvres gave it.
    #[serde(default)]
    pub yaws_from_manoeuvres: u64,
    /// Outage forecasts scored ([`forecast`]): a shadow run without GNSS from a fused fix,
    /// compared with a later one.
    #[serde(default)]
    pub forecasts: u64,
    /// Times the forecasts rescaled the white noise ([`forecast`]).
    #[serde(default)]
    pub white_noise_rescaled: u64,
    /// The navigator's changes of phase, by reason.
    #[serde(default)]
    pub transitions: TransitionCounts,
}

/// The navigator (module docs).
#[derive(Debug)]
pub struct Navigator {
    config: NavigatorConfig,
    core: Core,
    /// The history delayed fixes are fused back into ([`rewind`]).
    rewind: rewind::History,
    diagnostics: Vec<Diagnostic>,
    counters: NavCounters,
    /// Chi-square gate thresholds by measurement dimension (0–3), computed once.
    gates: [f64; 4],
    /// How the fixes' clock compares with the IMU's (outside [`Core`]: a rewind does not
    /// take it back).
    clock: ClockCheck,
    /// The yaw from the GNSS velocity ([`aid::yaw`]; outside [`Core`]: nothing is rewound
    /// before the filter exists, and after it the yaw aid runs only on fixes it fused).
    yaw: aid::yaw::YawAid,
    /// The outage forecast check ([`forecast`]; outside [`Core`]: a rewind does not take back
    /// what the forecasts found).
    forecast: forecast::Forecast,
}

/// How the GNSS fixes' time stamps compare with the IMU's.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ClockCheck {
    /// Time of the latest fix minus that of the newest IMU sample when it arrived (s).
    pub gnss_minus_imu_s: Option<f64>,
    /// Fixes refused in a row for their time (too far behind or ahead of the IMU's).
    pub refused_in_a_row: u32,
}

impl ClockCheck {
    /// Whether the fixes are on another clock than the IMU: [`CLOCK_MISMATCH_AFTER`] refused
    /// in a row.
    pub fn mismatch(&self) -> bool {
        self.refused_in_a_row >= CLOCK_MISMATCH_AFTER
    }
}

impl Navigator {
    /// A navigator waiting for data.
    pub fn new(config: NavigatorConfig) -> Self {
        Self::with_gates(config, [0, 1, 2, 3].map(|k| gate_threshold(config.gnss.gate_probability, k)))
    }

    /// A navigator waiting for data, with the χ² gates of `config.gnss.gate_probability`
    /// already computed (by 0…3 components): a forecast's shadow takes its parent's.
    fn with_gates(config: NavigatorConfig, gates: [f64; 4]) -> Self {
        let position = config.alignment.position;
        Self {
            core: Core {
                phase: Phase::Waiting,
                imu: ImuInput::default(),
                alignment: alignment::Alignment::new(position),
                gnss: aid::gnss::GnssAid::default(),
                zupt: aid::zupt::ZuptAid::new(),
                nhc: aid::nhc::NhcAid::default(),
            },
            config,
            rewind: rewind::History::default(),
            diagnostics: Vec::new(),
            counters: NavCounters::default(),
            gates,
            clock: ClockCheck::default(),
            yaw: aid::yaw::YawAid::default(),
            forecast: forecast::Forecast::new(),
        }
    }

    /// The configuration.
    pub fn config(&self) -> &NavigatorConfig {
        &self.config
    }

    /// Counters so far.
    pub fn counters(&self) -> NavCounters {
        NavCounters { clamped_variances: self.core.phase.filter().map_or(0, ErrorStateFilter::clamped_variances), ..self.counters }
    }

    /// How the fixes' clock compares with the IMU's.
    pub fn clock(&self) -> ClockCheck {
        self.clock
    }

    /// The current mode.
    pub fn mode(&self) -> Mode {
        self.core.phase.mode()
    }

    /// The diagnostics of the update attempts since the last call.
    pub fn drain_diagnostics(&mut self) -> std::vec::Drain<'_, Diagnostic> {
        self.diagnostics.drain(..)
    }

    /// The solution, once aligned.
    pub fn solution(&self) -> Option<NavSolution> {
        let f = self.core.phase.filter()?;
        let s3 = |b: std::ops::Range<usize>| Vec3::new(f.sigma(b.start), f.sigma(b.start + 1), f.sigma(b.start + 2));
        Some(NavSolution {
            mode: self.core.phase.mode(),
            nominal: *f.nominal(),
            sigma_pos_n_m: s3(POS),
            sigma_vel_n_m_per_s: s3(VEL),
            sigma_att_rad: f.sigma_attitude_n(),
        })
    }

    /// The status of each aid source's latest fusion attempt ([`aid::AidStatus`]).
    pub fn aid_status(&self) -> aid::AidStatuses {
        aid::AidStatuses { gnss_position: self.core.gnss.status(), zupt: self.core.zupt.status(), nhc: self.core.nhc.status(), yaw: self.yaw.status() }
    }

    /// The filter, once aligned (for covariance inspection).
    pub fn filter(&self) -> Option<&ErrorStateFilter> {
        self.core.phase.filter()
    }

    /// Feed one raw IMU sample. Refused samples leave everything unchanged and are counted.
    pub fn push_imu(&mut self, raw: &ImuSample) -> Result<(), InputError> {
        let r = self.imu(raw);
        match r {
            Ok(()) => {
                self.counters.imu_samples += 1;
                self.forecast_imu(raw);
            }
            Err(_) => self.counters.imu_rejected += 1,
        }
        r
    }

    fn imu(&mut self, raw: &ImuSample) -> Result<(), InputError> {
        raw.validate()?;
        self.config.imu_limits.check(raw)?;
        if let Some(previous_s) = self.core.imu.last_t_s {
            if raw.t_s <= previous_s {
                return Err(InputError::TimeNotIncreasing { t_s: raw.t_s, previous_s });
            }
        }
        let recorded = self.core.phase.filter().is_some() && self.rewind.keeps_events();
        if recorded {
            self.record(Event::Imu(*raw));
        }
        let applied = self.apply_imu(raw);
        if self.core.phase.filter().is_some_and(|f| !f.is_healthy()) {
            match recorded {
                true => self.undo_last_event(),
                // The sample started the filter: alignment goes on.
                false => self.drop_filter(Dropped::Diverging),
            }
            self.counters.diverging_refused += 1;
            return Err(InputError::WouldDiverge { t_s: raw.t_s });
        }
        applied
    }

    fn apply_imu(&mut self, raw: &ImuSample) -> Result<(), InputError> {
        let replaying = self.replaying();
        let missing_s = self.core.imu.last_t_s.map_or(0.0, |last| raw.t_s - raw.dt_s - last);
        self.core.imu.last_t_s = Some(raw.t_s);
        self.core.imu.samples += 1;
        let still = self.detect_stillness(raw, self.core.alignment.position());
        let gap = self.config.imu_gap;
        let is_gap = self.core.phase.filter().is_some() && missing_s > gap.min_missing_samples * raw.dt_s;
        if is_gap && missing_s > gap.max_bridged_s {
            self.resume_after_gap(missing_s);
            self.counters.imu_gaps_realigned += 1;
        }
        let Some(filter) = self.core.phase.filter_mut() else {
            self.align(raw);
            return Ok(());
        };
        if is_gap {
            filter.bridge_gap(missing_s, gap.accel_sigma_m_per_s2, gap.rate_sigma_rad_per_s);
            if !replaying {
                self.counters.imu_gaps += 1;
                self.counters.imu_gap_ms += (missing_s * 1e3).round() as u64;
            }
        }
        let limits = self.config.imu_limits;
        let clipped = limits.clipped(raw);
        if clipped.accel.iter().any(|&c| c) {
            self.core.imu.accel_clipped_t_s = Some(raw.t_s);
        }
        filter.set_accel_bias_learning(!self.core.imu.accel_clipped_t_s.is_some_and(|t| raw.t_s - t < ACCEL_CLIP_HOLD_S));
        self.yaw.push_imu(raw, || filter.nominal().correct(raw), !replaying);
        filter.propagate(raw)?;
        if clipped.any() {
            // The true value lies beyond the range the axis reports, by an unknown amount:
            // taken as up to another full range (1σ), over the sample's interval.
            let excess = |axes: [bool; 3], range: f64| Vec3::from(axes.map(|c| if c { range * raw.dt_s } else { 0.0 }));
            filter.add_unmeasured_increment(ATT, &excess(clipped.gyro, limits.rate_range_rad_per_s));
            filter.add_unmeasured_increment(VEL, &excess(clipped.accel, limits.specific_force_range_m_per_s2));
            if !replaying {
                self.counters.imu_clipped += 1;
            }
        }
        let sample = self.core.imu.samples;
        self.aid_zero_velocity(&still, sample, raw.t_s);
        self.aid_non_holonomic(sample, raw.t_s);
        let aided = self.core.gnss.last_fused_s().is_some_and(|t| raw.t_s - t <= self.config.coast_after_s);
        self.transition(if aided { Transition::Aided } else { Transition::Coasting });
        Ok(())
    }

    /// Every change of phase (module docs of [`Phase`]), counted by its reason. A transition
    /// to where the navigator already is changes nothing and is not counted.
    fn transition(&mut self, to: Transition) {
        let count = u64::from(!self.replaying());
        let t = &mut self.counters.transitions;
        match (&mut self.core.phase, to) {
            (Phase::Waiting, Transition::Aligning) => {
                self.core.phase = Phase::Aligning(alignment::AlignStep::START);
                t.aligning += count;
            }
            (phase, Transition::Started(filter, how)) => {
                let before = match phase {
                    Phase::Aligning(step) => step.started(),
                    _ => alignment::AlignStep::START,
                };
                self.core.phase = Phase::Navigating { filter, aided: false, before };
                match how {
                    Start::AtRest => t.started_at_rest += count,
                    Start::InMotion => t.started_in_motion += count,
                }
            }
            (Phase::Navigating { aided, .. }, Transition::Aided) if !*aided => {
                *aided = true;
                t.aided += count;
            }
            (Phase::Navigating { aided, .. }, Transition::Coasting) if *aided => {
                *aided = false;
                t.coasting += count;
            }
            (Phase::Navigating { before, .. }, Transition::Dropped(why)) => {
                self.core.phase = Phase::Aligning(*before);
                match why {
                    Dropped::ImuGap => t.dropped_at_imu_gap += count,
                    Dropped::Diverging => t.dropped_diverging += count,
                }
            }
            _ => {}
        }
    }
}

#[cfg(test)]
mod tests;
