//! Alignment (Groves 2013 §5.6): static levelling from the mean specific force, roll =
//! atan2(−f_y, −f_z), pitch = atan2(f_x, √(f_y² + f_z²)) (eq. 5.101); heading from
//! configuration, by gyrocompassing (eq. 5.103: ψ from the levelled mean angular rate, for gyros
//! whose bias is well below ω_ie cos L), or from the GNSS course once the speed exceeds a
//! threshold — then position, velocity and heading are reset to the fix, with σ_ψ from the
//! velocity σ over the speed plus a sideslip allowance, so the heading uncertainty the filter
//! carries is the real one. Position comes from configuration or the first usable fix. The gyro
//! bias starts at the mean rest rate less the Earth rate (only its vertical part when the
//! heading is still unknown), with σ from what that cannot resolve.
//!
//! Levelling needs a rest, and is checked to have had one: a fix whose velocity is not zero
//! within its σ, or a mean rate beyond the Earth rate and the sensor's largest bias, starts it
//! again. A vehicle seen moving is aligned in motion instead ([`super::in_motion`]), whatever
//! the heading source: the source's yaw, when it has one, is a prior there.

use super::in_motion::{self, gyro_sensing_sigma, InMotionAttitude};
use super::installation::InstallationConfig;
use super::{Dropped, Navigator, Phase, Start, Transition};
use crate::attitude::{exp_rotation_vector, level_from_specific_force, Euler};
use crate::earth::{displaced, Geodetic, LocalEarth, OMEGA_IE_RAD_PER_S};
use crate::eskf::control::{Diagnostic, Outcome, RejectReason};
use crate::eskf::measurement::MeasurementKind;
use crate::eskf::state::{Nominal, ATT, BA, BG, MAL, MAU, MGL, MGU, N, POS, SA, SG, VEL};
use crate::eskf::dense::Square;
use crate::eskf::ErrorStateFilter;
use nalgebra::SVector;
use crate::gnss_fix::GnssFix;
use crate::imu::ImuSample;
use crate::strapdown::NavState;
use crate::eskf::process::ProcessNoise;
use crate::Vec3;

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
    /// None: the yaw comes from the GNSS velocity once the vehicle manoeuvres
    /// ([`super::yaw_gsf`], then velocity matching), whatever way the vehicle points: for a
    /// vehicle whose heading is not its course (a multirotor).
    Manoeuvres,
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

/// The rest being levelled on: the sums of the IMU's increments and time, the error of the
/// mean rate by 1 s batches (the rest's vibration averages out of each batch; per-sample σ/√n
/// would count it), and the rest's white noise.
#[derive(Debug, Clone, Copy)]
pub(super) struct Rest {
    dv: Vec3,
    dtheta: Vec3,
    s: f64,
    rate_batches: crate::stats::BatchMeans,
    noise: super::RestNoise,
}

impl Rest {
    pub(super) fn new() -> Self {
        Self { dv: Vec3::zeros(), dtheta: Vec3::zeros(), s: 0.0, rate_batches: crate::stats::BatchMeans::new(1.0), noise: super::RestNoise::default() }
    }

    fn push(&mut self, raw: &ImuSample) {
        self.dv += raw.dv_b_m_per_s;
        self.dtheta += raw.dtheta_b_rad;
        self.rate_batches.push(raw.dtheta_b_rad, raw.dt_s);
        self.noise.push(raw);
        self.s += raw.dt_s;
    }
}

/// What is kept of a solution dropped at an IMU gap ([`Navigator::resume_after_gap`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Resume {
    /// The attitude when the data stopped.
    pub q_nb: crate::Quat,
    /// Yaw (rad) and its σ, grown by the unseen rotation.
    pub yaw_rad: f64,
    pub sigma_yaw_rad: f64,
    /// The tilt's σ, grown likewise (rad).
    pub sigma_tilt_rad: f64,
}

/// After levelling, while waiting for a heading: the attitude propagated by the gyros
/// (bias-compensated by the mean rest rate) from the levelled roll and pitch with yaw 0, so
/// that the vehicle's tilt when the heading arrives is known (a car may have driven up a hill
/// meanwhile); the time it has been propagated, and the angle it has turned through (rad,
/// Σ|Δθ|).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Coarse {
    q_nb: crate::Quat,
    s: f64,
    turned_rad: f64,
}

impl Coarse {
    /// Carried from `q_nb`, from now on.
    fn at(q_nb: crate::Quat) -> Self {
        Self { q_nb, s: 0.0, turned_rad: 0.0 }
    }
}

/// Where the aligning phase is ([`super::Phase::Aligning`]): each step with what only it has.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum AlignStep {
    /// Averaging a rest (started again when the vehicle is seen moving, which is aligned in
    /// motion meanwhile); after an IMU gap, with what the filter resumes from.
    Levelling { resume: Option<Resume> },
    /// The rest averaged: the coarse attitude carried (from the next sample on) until a heading
    /// and a position are known; after an IMU gap, from the attitude when the data stopped.
    Levelled { coarse: Option<Coarse>, resume: Option<Resume> },
}

impl AlignStep {
    /// The first step.
    pub(super) const START: Self = AlignStep::Levelling { resume: None };

    fn leveled(&self) -> bool {
        matches!(self, AlignStep::Levelled { .. })
    }

    fn resume(&self) -> Option<Resume> {
        match self {
            AlignStep::Levelling { resume } | AlignStep::Levelled { resume, .. } => *resume,
        }
    }

    fn coarse(&self) -> Option<Coarse> {
        match self {
            AlignStep::Levelled { coarse, .. } => *coarse,
            AlignStep::Levelling { .. } => None,
        }
    }

    /// This step as the filter leaves it behind when it starts: what it resumed from is used.
    pub(super) fn started(self) -> Self {
        match self {
            AlignStep::Levelling { .. } => AlignStep::Levelling { resume: None },
            AlignStep::Levelled { coarse, .. } => AlignStep::Levelled { coarse, resume: None },
        }
    }

    /// After an IMU gap too long to bridge: resume from `r`, the tilt (once levelled) carried
    /// from the attitude when the data stopped.
    fn resumed(self, r: Resume) -> Self {
        match self {
            AlignStep::Levelling { .. } => AlignStep::Levelling { resume: Some(r) },
            AlignStep::Levelled { .. } => AlignStep::Levelled { coarse: Some(Coarse::at(r.q_nb)), resume: Some(r) },
        }
    }
}

/// The alignment's own record (in the navigator's rewound state): the rest, the start
/// position, and whether the vehicle was last seen moving.
#[derive(Debug, Clone, Copy)]
pub(super) struct Alignment {
    rest: Rest,
    position: Option<Geodetic>,
    position_sigma_m: Vec3,
    /// The type of the fix the position came from (`None`: configured).
    position_fix: Option<crate::gnss_fix::FixType>,
    /// The last fix's velocity was inconsistent with rest ([`Navigator::moving`]).
    last_fix_moving: bool,
}

impl Alignment {
    /// The start position, once known (configured, or the last fix's before the filter
    /// started).
    pub(super) fn position(&self) -> Option<Geodetic> {
        self.position
    }

    /// Nothing averaged yet; the start position if the configuration knows it.
    pub(super) fn new(position: Option<Geodetic>) -> Self {
        Self { rest: Rest::new(), position, position_sigma_m: Vec3::repeat(1.0), position_fix: None, last_fix_moving: false }
    }
}

/// The largest heading σ a static alignment starts the filter with (rad, 45°): the error
/// state's yaw is a small angle, and at 45° its linearization is off by 10 % (sin) and 29 %
/// (1 − cos); a gyrocompass whose gyro bias hides the Earth rate reports up to π, which is not
/// a heading. The walk starts with 23° (its course with the pedestrian's sideslip allowance).
pub const MAX_HEADING_SIGMA_RAD: f64 = std::f64::consts::FRAC_PI_4;

/// The tilt error the static levelling leaves, as a function of the accelerometer errors
/// (rows φ_N, φ_E; columns the error state): levelling makes ĉ_nb f̃ vertical, f̃ = f + δf with
/// δf = δb_a + diag(f) δs_a + J_U(f) δm_a,U + J_L(f) δm_a,L (the sensor model of
/// [`crate::eskf::state`]), and with c_true = (I + [φ×]) ĉ and f_n = (0, 0, −g) that gives
/// φ_N = (c δf)_E / g, φ_E = −(c δf)_N / g (Groves 2013 §5.6.2: the levelling error is the
/// horizontal accelerometer error over g). Worked out in the level frame (yaw 0, as the
/// levelling has it) from the mean specific force `f_b` of the rest, then turned about down by
/// `yaw_turn`, the heading the filter starts with less the levelled frame's.
/// Without these correlations the filter holds the tilt, the bias and the misalignment
/// independent, which they are not at the start.
fn levelling_tilt_jacobian(f_b: &Vec3, yaw_turn: f64) -> nalgebra::SMatrix<f64, 2, N> {
    use crate::eskf::state::Misalignment;
    let g = f_b.norm().max(1e-6);
    let (roll, pitch) = level_from_specific_force(f_b);
    let c = Euler { yaw_rad: 0.0, pitch_rad: pitch, roll_rad: roll }.to_q_nb().to_rotation_matrix().into_inner();
    let (j_u, j_l) = Misalignment::jacobians(f_b);
    let mut df = nalgebra::SMatrix::<f64, 3, N>::zeros();
    for (b, m) in [(BA, crate::Mat3::identity()), (SA, crate::Mat3::from_diagonal(f_b)), (MAU, j_u), (MAL, j_l)] {
        df.fixed_view_mut::<3, 3>(0, b.start).copy_from(&(c * m));
    }
    let level = nalgebra::SMatrix::<f64, 2, N>::from_rows(&[df.row(1) / g, -df.row(0) / g]);
    let (s, co) = yaw_turn.sin_cos();
    nalgebra::Matrix2::new(co, -s, s, co) * level
}

/// The filter's initial covariance, diagonal: position, velocity, attitude and gyro bias as
/// given, the other sensor errors at their datasheet σ (the scale and misalignment states
/// where the filter has them), the installation at its prior.
fn initial_covariance(noise: &ProcessNoise, installation: &InstallationConfig, pos: &Vec3, vel: &Vec3, att: &Vec3, gyro_bias: &Vec3) -> Square {
    let mut p0 = [0.0; N];
    installation.prior(&mut p0, noise.vehicle_motion_sigma_rad);
    let mut set = |b: std::ops::Range<usize>, v: &Vec3| b.zip(v.iter()).for_each(|(i, s)| p0[i] = s * s);
    set(POS, pos);
    set(VEL, vel);
    set(ATT, att);
    set(BG, gyro_bias);
    set(BA, &Vec3::repeat(noise.accel_bias_initial_sigma));
    if noise.scale_states {
        set(SG, &Vec3::repeat(noise.gyro_scale_sigma));
        set(SA, &Vec3::repeat(noise.accel_scale_sigma));
    }
    if noise.misalignment_states {
        for (b, sigma) in [(MGU, noise.gyro_misalignment_sigma), (MGL, noise.gyro_misalignment_sigma), (MAU, noise.accel_misalignment_sigma), (MAL, noise.accel_misalignment_sigma)] {
            set(b, &Vec3::repeat(sigma));
        }
    }
    Square::from_diagonal(&SVector::<f64, N>::from_column_slice(&p0))
}

impl Navigator {
    /// The aligning phase's step (the first while waiting; as the filter left it while it runs).
    fn step(&self) -> AlignStep {
        match &self.core.phase {
            Phase::Aligning(step) | Phase::Navigating { before: step, .. } => *step,
            Phase::Waiting => AlignStep::START,
        }
    }

    /// Drop the solution at an IMU gap of `gap_s` too long to bridge: nothing of the position
    /// and velocity can be trusted, and the attitude only with its σ grown by the unseen
    /// rotation (σ_ω T). The rest-period sums (gyro bias, levelling) stay; the filter resumes at
    /// the next fix ([`Self::align_with_fix`]), the tilt from the coarse attitude the gyros
    /// carry from the last one.
    pub(super) fn resume_after_gap(&mut self, gap_s: f64) {
        let Some(f) = self.core.phase.filter() else { return };
        let q = f.nominal().nav.q_nb;
        let unseen = (self.config.imu_gap.rate_sigma_rad_per_s * gap_s).min(std::f64::consts::PI);
        let tilt = f.sigma(ATT.start).max(f.sigma(ATT.start + 1));
        let resume = Resume { q_nb: q, yaw_rad: Euler::from_q_nb(&q).yaw_rad, sigma_yaw_rad: f.sigma(ATT.start + 2).hypot(unseen).min(std::f64::consts::PI), sigma_tilt_rad: tilt.hypot(unseen) };
        self.drop_filter(Dropped::ImuGap);
        if let Phase::Aligning(step) = &mut self.core.phase {
            *step = step.resumed(resume);
        }
    }

    /// One sample before the filter starts: averaged while at rest, then (levelled) the
    /// coarse attitude propagated until a heading is known; the filter starts once heading and
    /// position are.
    pub(super) fn align(&mut self, raw: &ImuSample) {
        self.yaw.push_imu(raw, || *raw, true);
        self.transition(Transition::Aligning);
        let core = &mut self.core;
        let Phase::Aligning(step) = &mut core.phase else { return };
        let rest = &mut core.alignment.rest;
        match step {
            AlignStep::Levelling { resume } => {
                rest.push(raw);
                // A rest the IMU cannot tell from steady motion (a GNSS outage in straight
                // flight) is not levelled on while the last fix said the vehicle moves.
                if rest.s >= self.config.alignment.static_s && !core.alignment.last_fix_moving {
                    let resume = *resume;
                    *step = AlignStep::Levelled { coarse: resume.map(|r| Coarse::at(r.q_nb)), resume };
                }
            }
            AlignStep::Levelled { coarse, .. } => {
                // Savage 1998 eq. 7.2.2.1-5 with the rest rate (bias + Earth rate) removed.
                let (roll, pitch) = level_from_specific_force(&rest.dv);
                let c = coarse.get_or_insert_with(|| Coarse::at(Euler { yaw_rad: 0.0, pitch_rad: pitch, roll_rad: roll }.to_q_nb()));
                let turn = raw.dtheta_b_rad - rest.dtheta / rest.s * raw.dt_s;
                c.q_nb *= exp_rotation_vector(&turn);
                c.s += raw.dt_s;
                c.turned_rad += turn.norm();
            }
        }
        let just_leveled = matches!(step, AlignStep::Levelled { coarse: None, .. });
        if just_leveled && self.turned_during_rest() {
            return self.restart_levelling();
        }
        // After a gap the filter resumes at the next fix, which gives position and velocity.
        if matches!(self.step(), AlignStep::Levelled { resume: None, .. }) {
            let known_heading = match self.config.alignment.heading {
                HeadingSource::Fixed { yaw_deg, sigma_deg } => Some((yaw_deg.to_radians(), sigma_deg.to_radians())),
                HeadingSource::Gyrocompass => Some(self.gyrocompass()),
                HeadingSource::GnssCourse { .. } | HeadingSource::Manoeuvres => None,
            };
            // A heading not known (gyrocompassing with a gyro whose bias hides the Earth rate)
            // does not start the filter.
            let known_heading = known_heading.filter(|&(_, sigma)| sigma <= MAX_HEADING_SIGMA_RAD);
            if let (Some((yaw, sigma_yaw)), Some(position)) = (known_heading, self.core.alignment.position) {
                let sigma_pos = self.core.alignment.position_sigma_m;
                let _ = self.start(position, sigma_pos, Vec3::zeros(), Vec3::repeat(0.05), yaw, sigma_yaw, raw.t_s);
            }
        }
    }

    /// Whether the "rest" just averaged was one: at rest the gyros read the Earth rate and
    /// their bias, so a mean rate beyond ω_ie + the sensor's largest bias
    /// ([`super::ImuLimits::gyro_bias_bound_rad_per_s`]) + 3σ of the mean's white noise is a
    /// turn (a daemon started on a moving vehicle): levelling there would take the turn rate
    /// for a bias and the centripetal acceleration for a tilt.
    fn turned_during_rest(&self) -> bool {
        let rest = &self.core.alignment.rest;
        let mean = (rest.dtheta / rest.s).norm();
        let white = (self.process_noise().gyro_white / rest.s.sqrt()).norm();
        mean > OMEGA_IE_RAD_PER_S + self.config.imu_limits.gyro_bias_bound_rad_per_s + 3.0 * white
    }

    /// Whether a fix's horizontal velocity is inconsistent with rest: v_hᵀ Σ⁻¹ v_h beyond the
    /// gate's chi-square threshold (2 dof), as any other measurement the filter refuses. A
    /// vehicle in steady straight motion looks still to the IMU's magnitude tests and levels
    /// right, but its slow turns and accelerations do not show against a MEMS gyro's bias
    /// bound or in |f| − g = a²/2g; the GNSS sees the motion itself.
    pub(super) fn moving(&self, fix: &GnssFix) -> bool {
        let Some(v) = fix.velocity else { return false };
        let sigma = v.sigma_n_m_per_s * self.config.gnss.sigma_scale;
        let nis = (v.v_eb_n_m_per_s.x / sigma.x).powi(2) + (v.v_eb_n_m_per_s.y / sigma.y).powi(2);
        nis > self.gates[2]
    }

    /// Forget the levelling sums (the vehicle was not at rest), counted.
    fn restart_levelling(&mut self) {
        self.forget_rest();
        self.counters.levelling_restarts += 1;
    }

    /// Begin the levelling again from nothing, keeping what a resumed start carries.
    fn forget_rest(&mut self) {
        self.core.alignment.rest = Rest::new();
        if let Phase::Aligning(step) = &mut self.core.phase {
            *step = AlignStep::Levelling { resume: step.resume() };
        }
    }

    /// A fix before the filter exists gives the alignment its position — and, with the
    /// course as heading source, starts the filter once the vehicle moves fast enough.
    pub(super) fn align_with_fix(&mut self, fix: &GnssFix) {
        let moving = self.moving(fix);
        self.core.alignment.last_fix_moving = moving;
        if !self.step().leveled() && self.core.alignment.rest.s > 0.0 && moving {
            self.restart_levelling();
        }
        self.core.alignment.position = Some(fix.position);
        self.core.alignment.position_sigma_m = fix.sigma_pos_n_m * self.config.gnss.sigma_scale;
        self.core.alignment.position_fix = Some(fix.fix);
        self.core.gnss.taken_by_alignment(fix.t_s, false);
        let course = self.course(fix);
        self.feed_yaw_gsf(fix);
        if self.step() == AlignStep::START && self.align_in_motion(fix, course) {
            return;
        }
        // After a gap: the course when there is one, else the last heading with its grown σ;
        // without either, the manoeuvres' yaw, once the linear filter can hold it: a levelled
        // start takes the yaw as independent of the tilt and the sensor errors (no window
        // gives their cross-covariances), and from the bank's 0.2 rad its first corrections
        // would spread into the tilt (the multirotor's attitude NEES against truth:
        // docs/simulator.md).
        let from_manoeuvres = self.yaw_from_manoeuvres(in_motion::REALIGN_ABOVE_RAD);
        let heading = course.or(self.step().resume().map(|r| (r.yaw_rad, r.sigma_yaw_rad))).filter(|&(_, sigma)| sigma <= MAX_HEADING_SIGMA_RAD);
        let (heading, counted) = match heading {
            Some(h) => (Some(h), false),
            None => (from_manoeuvres, from_manoeuvres.is_some()),
        };
        if let (true, Some(v), Some((course, sigma_course))) = (self.step().leveled(), fix.velocity, heading) {
            let scale = self.config.gnss.sigma_scale;
            let t = self.core.imu.last_t_s.unwrap_or(fix.t_s);
            let position = displaced(&fix.position, &(v.v_eb_n_m_per_s * (t - fix.t_s)));
            if !self.start(position, fix.sigma_pos_n_m * scale, v.v_eb_n_m_per_s, v.sigma_n_m_per_s * scale, course, sigma_course, t) {
                return;
            }
            self.counters.yaws_from_manoeuvres += u64::from(counted);
            self.core.gnss.taken_by_alignment(fix.t_s, true);
            self.transition(Transition::Aided);
            let mut d = Diagnostic::rejected_early(fix.t_s, MeasurementKind::GnssPosition, RejectReason::NotAligned);
            d.outcome = Outcome::Reset;
            self.diagnostics.push(d);
            return;
        }
        self.reject(fix.t_s, RejectReason::NotAligned);
    }

    /// A fix while the vehicle moves and is not levelled: feed the velocity-matching window
    /// ([`Self::motion_window_fix`]) and, once it gives an attitude, start the filter from it;
    /// `true` when the filter started.
    fn align_in_motion(&mut self, fix: &GnssFix, course: Option<(f64, f64)>) -> bool {
        let noise = self.config.noise;
        let sigma_v = fix.velocity.map_or_else(Vec3::zeros, |v| v.sigma_n_m_per_s) * self.config.gnss.sigma_scale;
        let sigma_bg = self.gyro_bias_sigma_in_motion();
        let p0 = initial_covariance(&noise, &self.config.installation, &(fix.sigma_pos_n_m * self.config.gnss.sigma_scale), &sigma_v, &Vec3::zeros(), &Vec3::repeat(sigma_bg));
        let Some(a) = self.motion_window_fix(fix, course) else { return false };
        let Some((p_att, mut cross)) = self.window_against(&a, &p0, in_motion::MAX_SIGMA_RAD) else { return false };
        cross.fixed_columns_mut::<3>(ATT.start).copy_from(&p_att);
        let mut p = p0;
        p.fixed_rows_mut::<3>(ATT.start).copy_from(&cross);
        p.fixed_columns_mut::<3>(ATT.start).copy_from(&cross.transpose());
        let noise = self.in_motion_noise(&a);
        self.forecast_floor(self.config.white_noise_from_rest && a.white_noise.is_some());
        // A source without vertical velocity (NMEA, MAVLink's GPS_RAW_INT): the window's
        // mean, from its heights.
        let mut v = fix.velocity.map_or_else(Vec3::zeros, |v| v.v_eb_n_m_per_s);
        if fix.velocity.is_some_and(|v| !v.has_down) {
            v.z = a.mean_down_velocity.0;
            p[(VEL.start + 2, VEL.start + 2)] = a.mean_down_velocity.1.powi(2);
        }
        self.start_in_motion(fix, &a.q_nb, v, p, noise);
        self.counters.in_motion_alignments += 1;
        self.counters.yaws_from_manoeuvres += u64::from(a.prior_from_manoeuvres);
        self.core.gnss.taken_by_alignment(fix.t_s, true);
        self.transition(Transition::Aided);
        let mut d = Diagnostic::rejected_early(fix.t_s, MeasurementKind::GnssPosition, RejectReason::NotAligned);
        d.outcome = Outcome::Reset;
        self.diagnostics.push(d);
        true
    }

    /// The gyro bias σ of a start in motion (rad/s): not known there, so the sensor's turn-on
    /// σ (the configured initial σ may be what a rest leaves of it).
    pub(super) fn gyro_bias_sigma_in_motion(&self) -> f64 {
        self.config.imu_limits.gyro_turn_on_bias_sigma().unwrap_or(0.0).max(self.config.noise.gyro_bias_initial_sigma)
    }

    /// A fix's velocity σ as the in-motion estimators match it (m/s, scaled as the filter
    /// fuses it): infinite for a down component the source does not measure.
    pub(super) fn matched_velocity_sigma(&self, v: &crate::gnss_fix::Velocity) -> Vec3 {
        let mut sigma_v = v.sigma_n_m_per_s * self.config.gnss.sigma_scale;
        if !v.has_down {
            sigma_v.z = f64::INFINITY;
        }
        sigma_v
    }

    /// A fix's height and its σ (m, scaled as the filter fuses it).
    pub(super) fn fix_height(&self, fix: &GnssFix) -> (f64, f64) {
        (fix.position.h_m, fix.sigma_pos_n_m.z * self.config.gnss.sigma_scale)
    }

    /// The GNSS course of a fix and its σ as a heading, when the heading source is the course
    /// and the vehicle fast enough.
    pub(super) fn course(&self, fix: &GnssFix) -> Option<(f64, f64)> {
        match self.config.alignment.heading {
            HeadingSource::GnssCourse { min_speed_m_per_s, sideslip_sigma_deg } => fix.velocity.filter(|v| v.v_eb_n_m_per_s.xy().norm() >= min_speed_m_per_s).map(|v| {
                let speed = v.v_eb_n_m_per_s.xy().norm();
                (v.v_eb_n_m_per_s.y.atan2(v.v_eb_n_m_per_s.x), v.sigma_n_m_per_s.xy().norm() / speed + sideslip_sigma_deg.to_radians())
            }),
            _ => None,
        }
    }

    /// Start the filter after an in-motion alignment, at attitude `q_nb` with covariance `p`
    /// and process noise `noise` ([`Self::in_motion_noise`]): position and velocity from the
    /// fix, the sensor errors at zero.
    fn start_in_motion(&mut self, fix: &GnssFix, q_nb: &crate::Quat, v: Vec3, p: Square, noise: ProcessNoise) {
        let t = self.core.imu.last_t_s.unwrap_or(fix.t_s);
        let lever_n = q_nb.transform_vector(&self.config.lever_arm_b_m);
        let nav = NavState { t_s: t, position: displaced(&fix.position, &(v * (t - fix.t_s) - lever_n)), v_eb_n: v, q_nb: *q_nb };
        let mut nominal = Nominal::new(nav);
        self.config.installation.nominal(&mut nominal);
        let mut filter = ErrorStateFilter::with_covariance(nominal, p, noise, self.config.covariance_every);
        self.core.gnss.position_taken(&mut filter, &self.config, Some(fix.fix), &(fix.sigma_pos_n_m * self.config.gnss.sigma_scale), &v);
        self.transition(Transition::Started(filter, Start::InMotion));
        self.yaw.close_window();
    }

    /// Heading and its σ by gyrocompassing the rest period (Groves 2013 eq. 5.103).
    pub(super) fn gyrocompass(&self) -> (f64, f64) {
        let core = &self.core;
        let (roll, pitch) = level_from_specific_force(&core.alignment.rest.dv);
        let c_level = Euler { yaw_rad: 0.0, pitch_rad: pitch, roll_rad: roll }.to_c_nb();
        let w = c_level * (core.alignment.rest.dtheta / core.alignment.rest.s);
        // Levelled, the Earth rate is (ω cos L cos ψ, −ω cos L sin ψ, ·) in the yaw-free frame.
        let yaw = (-w.y).atan2(w.x);
        let cos_lat = core.alignment.position.map_or(1.0, |p| p.lat_rad.cos());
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
        match core.alignment.rest.rate_batches.standard_error() {
            Some(e) if core.alignment.rest.rate_batches.batches() >= 20 => e,
            _ => self.process_noise().gyro_white / core.alignment.rest.s.sqrt(),
        }
    }

    /// The process noise of a filter started in motion: the configured one, its white terms
    /// raised to what the window's samples show ([`in_motion::WhiteNoiseInMotion`]) when
    /// `white_noise_from_rest` (the same switch: measured white noise, here on the move), each
    /// bounded by the sensor's range as the rest's is, and scaled by the forecasts so far.
    pub(super) fn in_motion_noise(&self, a: &InMotionAttitude) -> ProcessNoise {
        match (self.config.white_noise_from_rest, a.white_noise) {
            (true, Some((arw, vrw, dt))) => self.forecast_scaled(&super::raise_white_noise(&self.config.noise, (arw, vrw), dt, &self.config.imu_limits), true),
            _ => self.forecast_scaled(&self.config.noise, false),
        }
    }

    /// The process noise the filter starts with: the configured one, its white terms raised
    /// to the levelling rest's when `white_noise_from_rest` ([`super::RestNoise`]), and scaled
    /// by the forecasts so far ([`super::forecast`]).
    pub fn process_noise(&self) -> crate::eskf::process::ProcessNoise {
        let measured = match self.config.white_noise_from_rest {
            true => self.core.alignment.rest.noise.applied_to(&self.config.noise, &self.config.imu_limits),
            false => self.config.noise,
        };
        self.forecast_scaled(&measured, false)
    }

    /// Start the filter: attitude from the levelled rest period and the given heading, the
    /// gyro bias from the rest rate less the Earth rate, position and velocity as given.
    #[allow(clippy::too_many_arguments)]
    ///
    /// A levelling whose tilt σ, the accelerometer bias over g, is beyond the error state's
    /// small angle ([`in_motion::MAX_SIGMA_RAD`], as a start in motion) does not start: the
    /// filter would linearize about a tilt wrong by tens of degrees and publish a σ that holds
    /// only for small ones (the MMAS250's 500 mg leaves 27°; `gins sim --sensor
    /// paper-memsens-1200` had an attitude ANEES of 31 over 30 runs). The levelling begins
    /// again, counted as `levelled_tilt_refused`; `false` then.
    #[must_use]
    pub(super) fn start(&mut self, position: Geodetic, sigma_pos: Vec3, velocity: Vec3, sigma_vel: Vec3, yaw: f64, sigma_yaw: f64, t_s: f64) -> bool {
        let g = LocalEarth::at(position.lat_rad, position.h_m).g_n.z;
        if self.config.noise.accel_bias_initial_sigma / g > in_motion::MAX_SIGMA_RAD {
            self.forget_rest();
            self.counters.levelled_tilt_refused += 1;
            return false;
        }
        self.forecast_floor(false);
        let averaging = self.rest_rate_error();
        let noise = self.process_noise();
        let step = self.step();
        let coarse = step.coarse();
        let (coarse_s, coarse_turned_rad) = coarse.map_or((0.0, 0.0), |c| (c.s, c.turned_rad));
        let core = &mut self.core;
        // Roll and pitch: levelled at rest, or as propagated since then (3-2-1 pitch and roll do
        // not depend on yaw, so the arbitrary yaw of the propagation drops out).
        let (roll, pitch) = match coarse.map(|c| c.q_nb) {
            Some(q) => {
                let e = Euler::from_q_nb(&q);
                (e.roll_rad, e.pitch_rad)
            }
            None => level_from_specific_force(&core.alignment.rest.dv),
        };
        let earth = LocalEarth::at(position.lat_rad, position.h_m);
        let q_nb = Euler { yaw_rad: yaw, pitch_rad: pitch, roll_rad: roll }.to_q_nb();
        let lever_n = q_nb.transform_vector(&self.config.lever_arm_b_m);
        let nav = NavState { t_s, position: displaced(&position, &(-lever_n)), v_eb_n: velocity, q_nb };
        // Gyro bias: the mean rest rate less the Earth rate; what remains unknown is the error
        // of that mean (`rest_rate_error`), the Earth rate's share of the heading error, and
        // the bias wander.
        let c_bn = q_nb.to_rotation_matrix().inverse();
        let mean_rate_b = core.alignment.rest.dtheta / core.alignment.rest.s;
        let heading_share = sigma_yaw.min(1.0) * OMEGA_IE_RAD_PER_S * earth.cos_lat;
        let gyro_bias_sigma = averaging.map(|a| (a.powi(2) + heading_share.powi(2) + noise.gyro_bias_psd * core.alignment.rest.s).sqrt());
        // The levelling error is the accelerometer bias over g (they are fully correlated at
        // rest; the filter learns them apart once the vehicle manoeuvres).
        // Propagated since levelling, the tilt also carries the noise and bias of the horizontal
        // gyros over that time (the larger of the two, for both tilt axes), and their scale
        // and misalignment errors times the angle turned through.
        let (white_h, bias_h) = (noise.gyro_white.x.max(noise.gyro_white.y), gyro_bias_sigma.x.max(gyro_bias_sigma.y));
        let sensing = gyro_sensing_sigma(&noise);
        let propagated = (white_h.powi(2) * coarse_s + (bias_h * coarse_s).powi(2) + (sensing * coarse_turned_rad).powi(2)).sqrt();
        let resumed = step.resume().map_or(0.0, |r| r.sigma_tilt_rad);
        let tilt = (noise.accel_bias_initial_sigma / earth.g_n.z).max(1e-4).hypot(propagated).hypot(resumed);
        let mut nominal = Nominal::new(nav);
        self.config.installation.nominal(&mut nominal);
        nominal.gyro_bias_rad_per_s = mean_rate_b - c_bn * earth.omega_ie_n();
        let mut p = initial_covariance(&noise, &self.config.installation, &sigma_pos, &sigma_vel, &Vec3::new(tilt, tilt, sigma_yaw), &gyro_bias_sigma);
        if resumed == 0.0 {
            // The levelled tilt and the accelerometer errors, correlated as the levelling made
            // them (`levelling_tilt_jacobian`); the gyro-propagated part stays independent.
            let yaw_turn = yaw - coarse.map_or(0.0, |c| Euler::from_q_nb(&c.q_nb).yaw_rad);
            let a = levelling_tilt_jacobian(&(core.alignment.rest.dv / core.alignment.rest.s), yaw_turn);
            let cross = a * p;
            let tilt_block = cross * a.transpose() + nalgebra::Matrix2::identity() * (1e-8 + propagated * propagated);
            for k in 0..2 {
                for j in 0..N {
                    p[(ATT.start + k, j)] = cross[(k, j)];
                    p[(j, ATT.start + k)] = cross[(k, j)];
                }
            }
            p.fixed_view_mut::<2, 2>(ATT.start, ATT.start).copy_from(&tilt_block);
        }
        let mut filter = ErrorStateFilter::with_covariance(nominal, p, noise, self.config.covariance_every);
        let from_fix = self.core.alignment.position_fix;
        self.core.gnss.position_taken(&mut filter, &self.config, from_fix, &sigma_pos, &velocity);
        self.transition(Transition::Started(filter, Start::AtRest));
        true
    }

}

