//! In-motion alignment by velocity matching, for a navigator started on a moving vehicle: a
//! UAV whose companion computer rebooted in flight, a recording that begins on a highway.
//!
//! Over a window from the fix at t₀, each later fix k gives the GNSS velocity change less
//! gravity, and the IMU the specific force integrated in the body frame of t₀ with the gyros
//! (Wu & Pan 2013, IEEE TAES 49(1), the velocity form of optimization-based alignment; Groves
//! 2013 eq. 5.54 integrated, the Coriolis and transport terms of a second-long window left
//! out: 2Ω×v < 2.5 mm/s² at 16 m/s):
//!
//! α_k = v(t_k) − v(t₀) − g_n (t_k − t₀) = C_nb₀ β_k,   β_k = ∫ C_b₀b(τ) f_b(τ) dτ.
//!
//! C_nb₀ is the rotation that best maps the β_k onto the α_k (weighted least squares,
//! Gauss–Newton on a rotation vector), with the heading source's yaw as a prior when it has
//! one (the course of a ground vehicle, a fixed heading). The vectors are mostly −g t, which
//! gives the tilt; their horizontal parts, from turning or accelerating, give the yaw, so a
//! vehicle that moves sideways is aligned by its manoeuvres, not its course. Straight and
//! steady, without a prior, the yaw stays unknown and the window slides on.
//!
//! The attitude now is C_nb₀ C_b₀b. Its covariance is the estimator's own, propagated to
//! first order from everything it was computed from: every fix's velocity noise, the prior's
//! σ, and the sensor errors not known in motion — the gyro bias (the datasheet's turn-on σ: no
//! rest has measured it) and the accelerometer bias, whose cross-covariances with the attitude
//! the filter starts with. Each Jacobian column is the change of the solution when that input
//! is perturbed: the window is integrated alongside with each gyro axis's bias perturbed.
//!
//! A source without vertical velocity (NMEA, MAVLink's GPS_RAW_INT) is matched on the
//! horizontal alone (the tilt is still fixed by the horizontal residuals against |β| ≈ gT), and
//! its down velocity is the window's mean from its heights. The window also measures the white
//! noise the moving IMU shows ([`WhiteNoiseInMotion`]): no rest measured it.
//!
//! The same window serves a running filter whose yaw σ has grown past [`REALIGN_ABOVE_RAD`]
//! (the turn-on gyro bias walks it in straight, steady motion, where nothing observes it):
//! once a window halves that σ its yaw replaces the filter's
//! ([`super::Navigator::realign_unsure_yaw`]).

use crate::attitude::{exp_rotation_vector, log_rotation_vector, Euler};
use crate::imu::ImuSample;
use crate::eskf::dense::Square;
use crate::eskf::process::ProcessNoise;
use crate::eskf::state::{Misalignment, BA, BG, MAL, MAU, N, SA};
use crate::{Mat3, Quat, Vec3};

/// The accelerometer errors of the sensor model ([`crate::eskf::state`]) in the order of the
/// error state's blocks BA, SA, MAU, MAL: bias, scale factor, misalignment.
pub(super) type AccelErrors = nalgebra::SVector<f64, 12>;

/// ∂β/∂(accelerometer errors) (s, m/s per m/s² or per unit).
type AccelJacobian = nalgebra::SMatrix<f64, 3, 12>;

/// The velocity-matching window (s): the tilt from the velocity noise falls as 1/T
/// (√2 σ_v / (g T): 0.8° at 0.1 m/s over 1 s) while the unknown gyro bias integrates into the
/// attitude as T (0.5 °/s × 1 s for a consumer part); a second keeps the two alike.
pub const WINDOW_S: f64 = 1.0;

/// The most fixes one window holds: 1 s at 20 Hz, a window at a higher rate ends when full.
pub const MAX_EPOCHS: usize = 20;

/// The largest attitude σ (rad, per axis) the filter may start with or keep: its error state
/// is a small angle, and the first term its linearization neglects is φ/2 of the error itself
/// (10 % at 0.2 rad). It admits the yaw of a ground vehicle's course with a 10° sideslip
/// allowance, as the static alignment does.
pub const MAX_SIGMA_RAD: f64 = 0.2;

/// A running filter's yaw σ above which velocity matching is asked for a better yaw (rad): 2°,
/// so that at 3σ the term its linearization neglects (φ/2) stays within 5 %. A yaw error left
/// to grow by tens of degrees (a consumer gyro's turn-on bias walks it in straight flight)
/// leaves the filter's tilt and accelerometer errors wrong with a small σ once a turn makes it
/// observable: the spurious information of an EKF linearized away from the truth along an
/// unobservable direction (Huang, Mourikis & Roumeliotis 2010, IEEE T-RO 26(5)).
pub const REALIGN_ABOVE_RAD: f64 = 0.035;

/// The gyro bias perturbation of the Jacobians (rad/s): well inside the linear range over a
/// second, far above the rounding of an attitude.
const BIAS_STEP_RAD_PER_S: f64 = 1e-4;

/// The perturbation of the accelerometer Jacobian (m/s², or 1e-4 of scale and misalignment),
/// and of the velocities (m/s).
const ACCEL_STEP: f64 = 1e-4;

/// One fix of the window.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Epoch {
    /// v(t_k) (m/s, NED) and its σ per axis.
    v_n: Vec3,
    sigma_v: Vec3,
    /// t_k − t₀ (s).
    dt_s: f64,
    /// β_k, nominal and with each gyro axis's bias perturbed (m/s).
    beta_b0: [Vec3; 4],
    /// ∂β_k/∂(accelerometer errors): −∫ C_b₀b [I, diag(f), J_U(f), J_L(f)] dτ.
    d_beta_d_accel: AccelJacobian,
    /// The lever arm's velocity C_b₀b (ω_b × l_b) at the fix, in b₀ (m/s): the antenna's
    /// velocity is the IMU's plus C_nb (ω × l) (Groves 2013 eq. 14.117), so it is added to β.
    lever_b0: Vec3,
}

/// The integrals of one window since its first fix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct MotionWindow {
    /// The first fix: time (s), velocity NED (m/s) and its σ per axis.
    t0_s: f64,
    v0_n: Vec3,
    sigma_v0: Vec3,
    /// The heading source's yaw at t₀ and its σ, if it has one.
    prior: YawPrior,
    /// Height (m) and its σ at the first fix and at the newest: a source without vertical
    /// velocity has its mean over the window from them.
    h0: (f64, f64),
    h_newest: (f64, f64, f64),
    /// IMU → antenna (m, body), and its velocity at t₀, ω_b × l_b (m/s, body = b₀; from the
    /// first sample after the fix).
    lever_arm_b_m: Vec3,
    lever_at_t0: Vec3,
    /// C_b₀b, nominal and perturbed as `Epoch::beta_b0`.
    q_b0b: [Quat; 4],
    beta_b0: [Vec3; 4],
    d_beta_d_accel: AccelJacobian,
    /// The newest sample's angular rate (rad/s, body).
    rate_b: Vec3,
    /// The angle the body turned through (rad, Σ|Δθ|) and the IMU time integrated (s).
    turned_rad: f64,
    imu_s: f64,
    epochs: [Option<Epoch>; MAX_EPOCHS],
    n: usize,
    /// The white noise of the window's samples ([`WhiteNoiseInMotion`]).
    noise: WhiteNoiseInMotion,
    /// Whether the yaw prior is the manoeuvres' ([`super::yaw_gsf`]), not the heading source's.
    pub(super) prior_from_manoeuvres: bool,
}

/// The white noise a moving IMU shows, per body axis, from the second differences of its
/// rate and specific force: for white noise of σ per sample, x_k − 2x_{k−1} + x_{k−2} has
/// variance 6σ², while the vehicle's motion, smooth at the sample rate, adds only ẍ dt² (at
/// 100 Hz, a 1 m/s³ jerk adds 1e-4 m/s² against a MEMS part's 0.01–0.1). Scaled by √dt to a
/// density as [`super::RestNoise`] is (Groves 2013 eq. 4.31): the vibration the installed
/// IMU sees on the move, where no rest was there to measure it.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(super) struct WhiteNoiseInMotion {
    previous: Option<(Vec3, Vec3)>,
    first_difference: Option<(Vec3, Vec3)>,
    n: u64,
    sum_dt: f64,
    sum_w: Vec3,
    sum_f: Vec3,
}

impl WhiteNoiseInMotion {
    /// Fewest second differences for a σ worth using (relative σ 1/√(2n): 10 % at 50).
    const MIN_SAMPLES: u64 = 50;

    fn push(&mut self, raw: &ImuSample) {
        let (w, f) = (raw.dtheta_b_rad / raw.dt_s, raw.dv_b_m_per_s / raw.dt_s);
        if let Some((pw, pf)) = self.previous {
            let (dw, df) = (w - pw, f - pf);
            if let Some((qw, qf)) = self.first_difference {
                let (d2w, d2f) = (dw - qw, df - qf);
                self.n += 1;
                self.sum_dt += raw.dt_s;
                self.sum_w += d2w.component_mul(&d2w);
                self.sum_f += d2f.component_mul(&d2f);
            }
            self.first_difference = Some((dw, df));
        }
        self.previous = Some((w, f));
    }

    /// (ARW rad/√s, VRW m/s/√s) per body axis and the mean interval (s), once enough samples
    /// were seen.
    pub(super) fn densities(&self) -> Option<(Vec3, Vec3, f64)> {
        if self.n < Self::MIN_SAMPLES {
            return None;
        }
        let k = self.n as f64;
        let root_dt = (self.sum_dt / k).sqrt();
        let density = |sum: Vec3| (sum / (6.0 * k)).map(f64::sqrt) * root_dt;
        Some((density(self.sum_w), density(self.sum_f), self.sum_dt / k))
    }
}

/// What the window gives the filter's start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct InMotionAttitude {
    /// C_nb at the newest sample.
    pub q_nb: Quat,
    /// Covariance of the attitude error φ (C_true = (I + [φ×]) Ĉ, rad²), without the sensor
    /// errors' share.
    pub p_att_measured: Mat3,
    /// ∂φ/∂b_g and ∂φ/∂(accelerometer errors, [`AccelErrors`]): the sensor errors' share, for
    /// the cross-covariances.
    pub d_att_d_gyro_bias: Mat3,
    pub d_att_d_accel: nalgebra::SMatrix<f64, 3, 12>,
    /// The angle turned through over the window (rad) and its length (s).
    pub turned_rad: f64,
    pub imu_s: f64,
    /// The white noise the window's samples show (ARW rad/√s, VRW m/s/√s, per body axis) and
    /// their mean interval (s).
    pub white_noise: Option<(Vec3, Vec3, f64)>,
    /// The mean down velocity over the window from its first and last heights, and its σ
    /// (m/s): −Δh/T, √(σ₀² + σ₁²)/T.
    pub mean_down_velocity: (f64, f64),
    /// Whether the yaw prior was the manoeuvres' ([`MotionWindow::prior_from_manoeuvres`]).
    pub prior_from_manoeuvres: bool,
}

/// A yaw prior (rad) and its σ.
pub(super) type YawPrior = Option<(f64, f64)>;

impl MotionWindow {
    /// A window opened by a fix at `t0_s` with the antenna's velocity `v0_n` (σ per axis; an
    /// infinite σ for a component not measured) and height `h0` (m, σ), the yaw prior at t₀,
    /// the antenna at `lever_arm_b_m` from the IMU.
    pub(super) fn new(t0_s: f64, v0_n: Vec3, sigma_v0: Vec3, h0: (f64, f64), prior: YawPrior, lever_arm_b_m: Vec3) -> Self {
        Self {
            t0_s,
            v0_n,
            sigma_v0,
            prior,
            h0,
            h_newest: (t0_s, h0.0, h0.1),
            lever_arm_b_m,
            lever_at_t0: Vec3::zeros(),
            q_b0b: [Quat::identity(); 4],
            beta_b0: [Vec3::zeros(); 4],
            d_beta_d_accel: AccelJacobian::zeros(),
            rate_b: Vec3::zeros(),
            turned_rad: 0.0,
            imu_s: 0.0,
            epochs: [None; MAX_EPOCHS],
            n: 0,
            noise: WhiteNoiseInMotion::default(),
            prior_from_manoeuvres: false,
        }
    }

    /// Whether the window is complete: a [`WINDOW_S`] long, or full.
    pub(super) fn complete(&self) -> bool {
        self.n == MAX_EPOCHS || self.epochs().last().is_some_and(|e| e.dt_s >= WINDOW_S - 1e-6)
    }

    /// One IMU sample (already corrected for the nominal sensor errors): Δv resolved in b₀ at
    /// the middle of its interval, then the rotation (Savage 1998 eq. 7.2.2.1-5); the same
    /// with each gyro axis's bias perturbed.
    pub(super) fn push(&mut self, raw: &ImuSample) {
        for (k, (q, beta)) in self.q_b0b.iter_mut().zip(self.beta_b0.iter_mut()).enumerate() {
            let mut dtheta = raw.dtheta_b_rad;
            if k > 0 {
                dtheta[k - 1] -= BIAS_STEP_RAD_PER_S * raw.dt_s;
            }
            let mid = *q * exp_rotation_vector(&(dtheta * 0.5));
            *beta += mid.transform_vector(&raw.dv_b_m_per_s);
            if k == 0 {
                let f = raw.dv_b_m_per_s / raw.dt_s;
                let (j_u, j_l) = Misalignment::jacobians(&f);
                let c = mid.to_rotation_matrix().into_inner() * raw.dt_s;
                for (i, m) in [Mat3::identity(), Mat3::from_diagonal(&f), j_u, j_l].iter().enumerate() {
                    let mut columns = self.d_beta_d_accel.fixed_view_mut::<3, 3>(0, 3 * i);
                    columns -= c * m;
                }
            }
            *q *= exp_rotation_vector(&dtheta);
        }
        self.noise.push(raw);
        self.rate_b = raw.dtheta_b_rad / raw.dt_s;
        if self.imu_s == 0.0 {
            self.lever_at_t0 = self.rate_b.cross(&self.lever_arm_b_m);
        }
        self.turned_rad += raw.dtheta_b_rad.norm();
        self.imu_s += raw.dt_s;
    }

    /// A fix at `t_s` with the antenna's velocity `v_n` (σ per axis, as [`Self::new`]) and
    /// height `h` (m, σ): one more pair of the window (a full window, [`Self::complete`], takes
    /// no more).
    pub(super) fn add_fix(&mut self, t_s: f64, v_n: Vec3, sigma_v: Vec3, h: (f64, f64)) {
        if self.n == MAX_EPOCHS {
            return;
        }
        self.h_newest = (t_s, h.0, h.1);
        let lever_b0 = self.q_b0b[0].transform_vector(&self.rate_b.cross(&self.lever_arm_b_m)) - self.lever_at_t0;
        self.epochs[self.n] = Some(Epoch { v_n, sigma_v, dt_s: t_s - self.t0_s, beta_b0: self.beta_b0, d_beta_d_accel: self.d_beta_d_accel, lever_b0 });
        self.n += 1;
    }

    fn epochs(&self) -> impl Iterator<Item = &Epoch> {
        self.epochs[..self.n].iter().flatten()
    }

    /// C_nb₀ from the window's pairs ([`match_rotation`]), with the inputs perturbed as
    /// `p` says.
    fn solve(&self, g_n: &Vec3, p: &Perturbation) -> Option<Quat> {
        let v0 = self.v0_n + p.v0;
        // A fixed array, not a Vec: the window is solved on the navigator's hot path.
        let mut pairs = [(Vec3::zeros(), Vec3::zeros(), Vec3::repeat(1.0)); MAX_EPOCHS];
        for (k, e) in self.epochs().enumerate() {
            let v = e.v_n + if p.epoch == Some(k) { p.v } else { Vec3::zeros() };
            let alpha = v - v0 - g_n * e.dt_s;
            let beta = e.beta_b0[p.gyro_axis] + e.d_beta_d_accel * p.accel + e.lever_b0;
            // α_k's noise: this fix's velocity and the first one's.
            let sigma = e.sigma_v.component_mul(&e.sigma_v) + self.sigma_v0.component_mul(&self.sigma_v0);
            pairs[k] = (alpha, beta, sigma.map(f64::sqrt));
        }
        match_rotation(&pairs[..self.n], self.prior.map(|(yaw, s)| (yaw + p.yaw, s)))
    }

    /// The attitude at the newest sample with its covariance, or `None` when the pairs do not
    /// determine it (the least squares does not converge).
    pub(super) fn attitude(&self, g_n: &Vec3) -> Option<InMotionAttitude> {
        if self.n < 2 {
            return None;
        }
        let now = |p: &Perturbation| self.solve(g_n, p).map(|c| c * self.q_b0b[p.gyro_axis]);
        let nominal = Perturbation::default();
        let q_nb = now(&nominal)?;
        // φ of a perturbed solution against the nominal one: C_p = (I + [φ×]) C.
        let phi = |p: &Perturbation| now(p).map(|q| log_rotation_vector(&(q * q_nb.inverse())));
        let mut p_att = Mat3::zeros();
        let mut add = |p: Perturbation, step: f64, sigma: f64| -> Option<()> {
            let column = phi(&p)? / step;
            p_att += column * column.transpose() * sigma * sigma;
            Some(())
        };
        for axis in 0..3 {
            let unit = Vec3::ith(axis, ACCEL_STEP);
            // An axis not measured has no weight in the match, and no share in its error.
            if self.sigma_v0[axis].is_finite() {
                add(Perturbation { v0: unit, ..nominal }, ACCEL_STEP, self.sigma_v0[axis])?;
            }
            for (k, e) in self.epochs().enumerate().filter(|(_, e)| e.sigma_v[axis].is_finite()) {
                add(Perturbation { epoch: Some(k), v: unit, ..nominal }, ACCEL_STEP, e.sigma_v[axis])?;
            }
        }
        if let Some((_, sigma_yaw)) = self.prior {
            add(Perturbation { yaw: 1e-6, ..nominal }, 1e-6, sigma_yaw)?;
        }
        let mut d_gyro = Mat3::zeros();
        let mut d_accel = nalgebra::SMatrix::<f64, 3, 12>::zeros();
        for i in 0..12 {
            d_accel.set_column(i, &(phi(&Perturbation { accel: AccelErrors::ith(i, ACCEL_STEP), ..nominal })? / ACCEL_STEP));
        }
        for axis in 0..3 {
            // The filter's bias error is δb = b_true − b̂ (b̂ = 0 here): the perturbed integration,
            // raw − ε, is the truth if the bias were ε.
            d_gyro.set_column(axis, &(phi(&Perturbation { gyro_axis: axis + 1, ..nominal })? / BIAS_STEP_RAD_PER_S));
        }
        Some(InMotionAttitude {
            q_nb,
            p_att_measured: p_att,
            d_att_d_gyro_bias: d_gyro,
            d_att_d_accel: d_accel,
            turned_rad: self.turned_rad,
            imu_s: self.imu_s,
            white_noise: self.noise.densities(),
            mean_down_velocity: {
                let (t1, h1, s1) = self.h_newest;
                let dt = (t1 - self.t0_s).max(1e-3);
                (-(h1 - self.h0.0) / dt, self.h0.1.hypot(s1) / dt)
            },
            prior_from_manoeuvres: self.prior_from_manoeuvres,
        })
    }
}

/// Which input of [`MotionWindow::solve`] is perturbed, and by how much.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Perturbation {
    /// 0: the nominal gyro integration; 1–3: that axis's bias perturbed.
    gyro_axis: usize,
    /// The accelerometer errors the β are corrected for.
    accel: AccelErrors,
    /// Added to the first fix's velocity, and to fix `epoch`'s (m/s).
    v0: Vec3,
    epoch: Option<usize>,
    v: Vec3,
    /// Added to the yaw prior (rad).
    yaw: f64,
}

impl Default for Perturbation {
    fn default() -> Self {
        Self { gyro_axis: 0, accel: AccelErrors::zeros(), v0: Vec3::zeros(), epoch: None, v: Vec3::zeros(), yaw: 0.0 }
    }
}

/// The rotation C that best maps each β_k onto its α_k: minimizes Σ_k |(C β_k − α_k) / σ_k|²
/// (+ ((ψ(C) − ψ_prior) / σ_ψ)² with a yaw prior), by Gauss–Newton on a rotation vector δ,
/// C ← exp(δ) C: ∂(exp(δ) C β)/∂δ = −[(C β)×] (Groves 2013 eq. 2.26 to first order), the
/// yaw's derivative numerical. Initial guess: the tilt that levels the last β, the prior's yaw
/// or, without one, the yaw that best turns the levelled horizontal β onto the horizontal α
/// (closed form). Groves 2013 §5.6.3 (alignment in motion); Wu & Pan 2013. `None` if it does
/// not converge, or if the yaw is left without information (no prior, straight and steady).
pub(super) fn match_rotation(pairs: &[(Vec3, Vec3, Vec3)], prior: YawPrior) -> Option<Quat> {
    let (_, last_beta, _) = *pairs.last()?;
    let (roll, pitch) = crate::attitude::level_from_specific_force(&last_beta);
    let level = Euler { yaw_rad: 0.0, pitch_rad: pitch, roll_rad: roll }.to_q_nb();
    let yaw0 = match prior {
        Some((yaw, _)) => yaw,
        None => {
            let (mut cross, mut dot) = (0.0, 0.0);
            for (alpha, beta, _) in pairs {
                let b = level.transform_vector(beta);
                cross += b.x * alpha.y - b.y * alpha.x;
                dot += b.x * alpha.x + b.y * alpha.y;
            }
            cross.atan2(dot)
        }
    };
    let mut c = Euler { yaw_rad: yaw0, pitch_rad: pitch, roll_rad: roll }.to_q_nb();
    let yaw_residual = |c: &Quat, (yaw, sigma): (f64, f64)| {
        let d = Euler::from_q_nb(c).yaw_rad - yaw;
        d.sin().atan2(d.cos()) / sigma
    };
    for _ in 0..30 {
        let (mut normal, mut gradient) = (Mat3::zeros(), Vec3::zeros());
        for (alpha, beta, sigma) in pairs {
            let c_beta = c.transform_vector(beta);
            let w = sigma.map(|s| 1.0 / s);
            let e = (c_beta - alpha).component_mul(&w);
            let j = Mat3::from_diagonal(&w) * -crate::attitude::skew(&c_beta);
            normal += j.transpose() * j;
            gradient += j.transpose() * e;
        }
        if let Some(prior) = prior {
            let r = yaw_residual(&c, prior);
            let h = 1e-7;
            let j = Vec3::from_fn(|axis, _| (yaw_residual(&(exp_rotation_vector(&Vec3::ith(axis, h)) * c), prior) - r) / h);
            normal += j * j.transpose();
            gradient += j * r;
        }
        let eigen = normal.symmetric_eigenvalues();
        if eigen.min() < 1e-6 * eigen.max() {
            return None;
        }
        let step = normal.try_inverse()? * gradient;
        c = exp_rotation_vector(&(-step)) * c;
        if step.norm() < 1e-10 {
            return Some(c);
        }
    }
    None
}

/// The covariance of an attitude found in motion (`a`) against a state of covariance `p`:
/// the window integrated samples corrected with the state's sensor errors, so its attitude
/// error is φ = J_g δb_g + J_a δa (+ the estimator's own noise: the velocities' and the yaw
/// prior's, [`InMotionAttitude::p_att_measured`]), δb_g and δa the errors of the gyro bias and
/// of the accelerometer's bias, scale and misalignment as `p` has them. Independent of those,
/// the gyros' white noise over the window, and their scale and misalignment errors times the
/// angle turned through (as the coarse attitude's in [`super::Navigator::start`]). Returns φ's
/// covariance and its cross-covariance with every state of `p` (its attitude columns: with the
/// attitude error `p` has, which the new one replaces).
pub(super) fn attitude_from_window(a: &InMotionAttitude, noise: &ProcessNoise, p: &Square) -> (Mat3, nalgebra::SMatrix<f64, 3, N>) {
    let (j, own) = (window_jacobian(a), window_own_covariance(a, noise));
    let cross = j * p;
    (own + cross * j.transpose(), cross)
}

/// J = ∂φ/∂δx of a window's attitude error φ = J_g δb_g + J_a δa ([`attitude_from_window`]),
/// on the gyro bias and the accelerometer's bias, scale and misalignment columns.
pub(super) fn window_jacobian(a: &InMotionAttitude) -> nalgebra::SMatrix<f64, 3, N> {
    let blocks: [(std::ops::Range<usize>, Mat3); 5] = [
        (BG, a.d_att_d_gyro_bias),
        (BA, a.d_att_d_accel.fixed_columns::<3>(0).into()),
        (SA, a.d_att_d_accel.fixed_columns::<3>(3).into()),
        (MAU, a.d_att_d_accel.fixed_columns::<3>(6).into()),
        (MAL, a.d_att_d_accel.fixed_columns::<3>(9).into()),
    ];
    let mut j = nalgebra::SMatrix::<f64, 3, N>::zeros();
    for (block, m) in &blocks {
        j.fixed_columns_mut::<3>(block.start).copy_from(m);
    }
    j
}

/// The part of a window's attitude covariance independent of the state: the estimator's own
/// ([`InMotionAttitude::p_att_measured`]), the gyros' white noise over the window, and their
/// scale and misalignment errors times the angle turned through ([`attitude_from_window`]).
pub(super) fn window_own_covariance(a: &InMotionAttitude, noise: &ProcessNoise) -> Mat3 {
    let sensing = gyro_sensing_sigma(noise);
    let white = noise.gyro_white.norm_squared() / 3.0 * a.imu_s;
    a.p_att_measured + Mat3::identity() * ((sensing * a.turned_rad).powi(2) + white)
}

/// The σ of the gyros' scale and misalignment errors together, per unit of angle turned
/// through, as the filter models them (only the states it has).
pub(super) fn gyro_sensing_sigma(noise: &ProcessNoise) -> f64 {
    let scale = if noise.scale_states { noise.gyro_scale_sigma } else { 0.0 };
    scale.hypot(if noise.misalignment_states { noise.gyro_misalignment_sigma } else { 0.0 })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pairs_of(c: &Quat, betas: &[Vec3]) -> Vec<(Vec3, Vec3, Vec3)> {
        betas.iter().map(|b| (c.transform_vector(b), *b, Vec3::repeat(0.05))).collect()
    }

    /// Any attitude, β that turn (a car in a bend): the rotation is found without a prior.
    #[test]
    fn the_rotation_is_found_from_turning_pairs_alone() {
        for (yaw, pitch, roll) in [(0.3, 0.05, -0.08), (-2.0, -0.2, 0.3), (3.0, 0.0, 0.0)] {
            let c = Euler { yaw_rad: yaw, pitch_rad: pitch, roll_rad: roll }.to_q_nb();
            let betas: Vec<Vec3> = (1..=5).map(|k| Vec3::new(0.4 * k as f64, 0.1 * (k * k) as f64, -9.8 * 0.2 * k as f64)).collect();
            let found = match_rotation(&pairs_of(&c, &betas), None).unwrap();
            assert!(log_rotation_vector(&(found * c.inverse())).norm() < 1e-8, "{found:?} against {c:?}");
        }
    }

    /// Straight and steady (β all along one line): the yaw is undetermined alone, and found
    /// with a prior.
    #[test]
    fn straight_pairs_need_the_prior() {
        let c = Euler { yaw_rad: 1.0, pitch_rad: 0.1, roll_rad: -0.05 }.to_q_nb();
        let betas: Vec<Vec3> = (1..=5).map(|k| Vec3::new(0.0, 0.0, -9.8 * 0.2 * k as f64)).collect();
        assert!(match_rotation(&pairs_of(&c, &betas), None).is_none());
        let found = match_rotation(&pairs_of(&c, &betas), Some((1.0, 0.01))).unwrap();
        assert!(log_rotation_vector(&(found * c.inverse())).norm() < 1e-8);
    }

    /// A turning, accelerating vehicle (constant body rate, constant NED acceleration) flown
    /// through a window with a gyro bias and every accelerometer error of the sensor model
    /// (bias, scale factor, misalignment: f̃ = (I + diag(s) + M) f + b): the attitude error is
    /// the one the Jacobians predict from them, and without them it is nil.
    #[test]
    fn the_attitude_error_is_what_the_sensor_errors_predict() {
        let g_n = Vec3::new(0.0, 0.0, 9.8);
        let (rate_b, accel_n) = (Vec3::new(0.01, -0.02, 0.15), Vec3::new(0.8, 1.5, -0.1));
        let c0 = Euler { yaw_rad: 2.0, pitch_rad: 0.1, roll_rad: -0.3 }.to_q_nb();
        let (v0, dt, fix_every) = (Vec3::new(10.0, -3.0, 0.2), 0.005, 20);
        let fly = |gyro_bias: Vec3, accel: AccelErrors| {
            let mut w = MotionWindow::new(0.0, v0, Vec3::repeat(0.02), (0.0, 0.02), Some((2.0, 0.02)), Vec3::new(0.5, 0.2, -0.3));
            let sensing = Mat3::identity() + Mat3::from_diagonal(&accel.fixed_rows::<3>(3).into_owned()) + Misalignment { upper: accel.fixed_rows::<3>(6).into_owned(), lower: accel.fixed_rows::<3>(9).into_owned() }.matrix();
            let mut q = c0;
            for k in 1..=200 {
                let mid = q * exp_rotation_vector(&(rate_b * dt * 0.5));
                let f_b = mid.inverse_transform_vector(&(accel_n - g_n));
                let t = k as f64 * dt;
                let lever_velocity = |q: &Quat| q.transform_vector(&rate_b.cross(&Vec3::new(0.5, 0.2, -0.3)));
                let f_raw = sensing * f_b + accel.fixed_rows::<3>(0);
                w.push(&ImuSample { t_s: t, dt_s: dt, dtheta_b_rad: (rate_b + gyro_bias) * dt, dv_b_m_per_s: f_raw * dt });
                q *= exp_rotation_vector(&(rate_b * dt));
                if k % fix_every == 0 {
                    w.add_fix(t, v0 + accel_n * t + lever_velocity(&q) - lever_velocity(&c0), Vec3::repeat(0.02), (0.0, 0.02));
                }
            }
            (w.attitude(&g_n).unwrap(), q)
        };
        let (clean, truth) = fly(Vec3::zeros(), AccelErrors::zeros());
        assert!(log_rotation_vector(&(truth * clean.q_nb.inverse())).norm() < 1e-5, "{:?}", clean.q_nb);
        let b_g = Vec3::new(3e-3, -5e-3, 8e-3);
        let accel = AccelErrors::from_column_slice(&[0.1, -0.15, 0.05, 0.01, -0.02, 0.015, 0.01, -0.01, 0.02, -0.015, 0.01, 0.01]);
        for (b_g, accel) in [(b_g, AccelErrors::zeros()), (Vec3::zeros(), accel), (b_g, accel)] {
            let (erred, truth) = fly(b_g, accel);
            let phi = log_rotation_vector(&(truth * erred.q_nb.inverse()));
            let predicted = erred.d_att_d_gyro_bias * b_g + erred.d_att_d_accel * accel;
            assert!((phi - predicted).norm() < 0.05 * phi.norm(), "φ {phi:?} predicted {predicted:?}");
        }
    }
}
