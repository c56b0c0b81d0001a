//! The error-state Kalman filter proper: the nominal state driven by the strapdown at IMU rate,
//! the error covariance propagated with the discretized process model, and the generic
//! Joseph-form update with closed-loop feedback.
//!
//! The covariance lives in fixed-size nalgebra arrays (column-major, inline: no allocation
//! ever, and a snapshot is a plain copy). The propagation works on Φ's shape, a few coupled
//! rows and a diagonal ([`super::process::Discrete::propagate`]), its one large product on faer
//! ([`super::dense`]); the update's products with the few-row, mostly-zero H are short loops
//! over P's columns here.
//!
//! The covariance may be propagated every `covariance_every` IMU samples, with the rates
//! averaged over the interval.
//!
//! Update (Groves 2013 eqs. 3.78–3.80, Joseph form eq. 3.58):
//! S = H P Hᵀ + R, K = P Hᵀ S⁻¹, δx = K y, P ← (I − K H) P (I − K H)ᵀ + K R Kᵀ (evaluated in
//! its expanded, exactly equal form P − K H P − P Hᵀ Kᵀ + K S Kᵀ), then
//! δx is injected into the nominal state ([`super::state::Nominal::inject`]) and reset to 0.
//!
//! The reset moves the attitude error's origin, so the covariance follows it (Solà 2017,
//! "Quaternion kinematics for the error-state Kalman filter", §7.2; Markley 2003): with
//! c_true = exp([φ×]) c and the injection c⁺ = exp([δφ̂×]) c, the new error is
//! φ⁺ = log(exp(φ) exp(−δφ̂)) ≈ φ − δφ̂ + ½ δφ̂ × φ (BCH to first order), so
//! P ← G P Gᵀ with G = I + ½[δφ̂×] on the attitude block (the sign of Solà's eq. 287 flipped
//! for this global, left-multiplied error). Every other block's error is additive: G = I.
//!
//! The gyro misalignment is estimated as its symmetric part only (m_ij = m_ji, the triad's
//! non-orthogonality). Its antisymmetric part is a rotation ρ of the gyro triad against the
//! body: rotating the attitude, both triads' misalignments and the accelerometer bias together
//! by ρ changes no measurement, so that direction is exactly unobservable (Yang et al., RSS
//! 2020, §IV: one triad's rotation must be fixed), and an EKF that carries it gains information
//! along it that it does not have (Huang, Mourikis & Roumeliotis 2010). The filter therefore
//! keeps each (m_ij, m_ji) pair equal by estimate projection after every propagation and update
//! (Simon 2010, "Kalman filtering with state constraints", eq. 15: P ← T P Tᵀ, T averaging the
//! pair), its attitude is the gyro triad's, and the body's attitude differs from it by ρ:
//! φ_body = φ + c_nb ρ. ρ is a Schmidt consider parameter (Simon 2006, §7.5): it enters no
//! dynamics and is never corrected, but its covariance with the state, C = Cov(δx, ρ), is
//! carried (C ← Φ C in the propagation, C ← (I − K H) C − K H_ρ Σ_ρ in an update, the resets'
//! Jacobians on its rows), and a measurement sees the body's attitude, H_ρ = H_φ c_nb (the
//! non-holonomic constraint, the lever arm, a yaw found in motion): what the filter learns of
//! its own attitude is learnt of ρ's effect on the body's, and what a measurement in the body's
//! axes tells of ρ is kept. Its prior var((m_ij − m_ji)/2) comes from the initial covariance's
//! misalignment pairs; the initial attitude covariance is the body's (what an alignment
//! measures), so the triad's is P₀ + c Σ_ρ cᵀ with C_φ = −c Σ_ρ. The body's attitude
//! covariance is [`ErrorStateFilter::attitude_covariance_n`].

use super::measurement::Linearized;
use super::process::{discretize, system_matrix, Discrete, LinearizationPoint, ProcessNoise, SystemMatrix};
use super::state::{Nominal, ATT, BA, MAL, MAU, MGL, MGU, N, POS, SA, VEL};
use crate::earth::displaced;
use crate::error::InputError;
use crate::imu::ImuSample;
use crate::strapdown::{Strapdown, StrapdownConfig};
use crate::Vec3;
use nalgebra::{SMatrix, SVector};

use super::dense::Square;

/// P Hᵀ for an M-row measurement: the columns of P weighted by H's (mostly zero) entries.
fn p_ht<const M: usize>(p: &Square, h: &SMatrix<f64, M, N>) -> SMatrix<f64, N, M> {
    let ps = p.as_slice();
    let mut out = SMatrix::<f64, N, M>::zeros();
    for k in 0..M {
        let dst = &mut out.as_mut_slice()[k * N..(k + 1) * N];
        for j in 0..N {
            let hkj = h[(k, j)];
            if hkj == 0.0 {
                continue;
            }
            for (d, x) in dst.iter_mut().zip(&ps[j * N..(j + 1) * N]) {
                *d += x * hkj;
            }
        }
    }
    out
}

/// P ← P − K (PHᵀ)ᵀ − (PHᵀ) Kᵀ + (K S) Kᵀ (the expanded Joseph form), left exactly
/// symmetric: the update of a symmetric P is symmetric, so each element on and below the
/// diagonal is computed once, from the mean of P's two mirrored entries, and written to both.
/// Column by column; each element takes its M terms in register, in the order of m.
fn joseph_expanded<const M: usize>(p: &mut Square, k: &SMatrix<f64, N, M>, pht: &SMatrix<f64, N, M>, s: &SMatrix<f64, M, M>) {
    let ks = k * s;
    let ps = p.as_mut_slice();
    for j in 0..N {
        let coefficients: [(f64, f64); M] = std::array::from_fn(|m| (pht[(j, m)], k[(j, m)]));
        for i in j..N {
            let mut v = 0.5 * (ps[j * N + i] + ps[i * N + j]);
            for (m, &(a, b)) in coefficients.iter().enumerate() {
                v += -k[(i, m)] * a - pht[(i, m)] * b + ks[(i, m)] * b;
            }
            ps[j * N + i] = v;
            ps[i * N + j] = v;
        }
    }
}

/// G = ∂φ⁺/∂φ = I + ½[δφ̂×]: how the attitude error after injecting `dphi` depends on the
/// error before it (module docs).
pub(super) fn attitude_reset_jacobian(dphi: &Vec3) -> crate::Mat3 {
    crate::Mat3::identity() + crate::attitude::skew(dphi) * 0.5
}

/// P ← G P Gᵀ with G = I + ½[δφ̂×] on the attitude block after injecting the attitude
/// correction `dphi` (module docs): the attitude rows, then the attitude columns, O(N).
fn reset_attitude_origin(p: &mut Square, dphi: &Vec3) {
    let g = attitude_reset_jacobian(dphi);
    let rows: SMatrix<f64, 3, N> = g * p.fixed_rows::<3>(ATT.start);
    p.fixed_rows_mut::<3>(ATT.start).copy_from(&rows);
    let cols: SMatrix<f64, N, 3> = p.fixed_columns::<3>(ATT.start) * g.transpose();
    p.fixed_columns_mut::<3>(ATT.start).copy_from(&cols);
}

/// The (m_ij, m_ji) pairs of the gyro misalignment, as (upper, lower) state indices, with the
/// body axis of the rotation their difference is: (m_xy − m_yx)/2 = −ρ_z,
/// (m_xz − m_zx)/2 = ρ_y, (m_yz − m_zy)/2 = −ρ_x (A = (M − Mᵀ)/2 = [ρ×]).
const GYRO_PAIRS: [(usize, usize, usize); 3] = [(MGU.start, MGL.start, 2), (MGU.start + 1, MGL.start + 1, 1), (MGU.start + 2, MGL.start + 2, 0)];

/// The variance of the gyro triad's rotation against the body, per body axis, that `p` holds in
/// its misalignment pairs: var((m_ij − m_ji)/2) (module docs).
fn gyro_rotation_variance_b(p: &Square) -> Vec3 {
    let mut v = Vec3::zeros();
    for (u, l, axis) in GYRO_PAIRS {
        v[axis] = ((p[(u, u)] + p[(l, l)] - 2.0 * p[(u, l)]) / 4.0).max(0.0);
    }
    v
}

/// The gyro triad's rotation against the body, ρ (body axes, rad): the consider parameter of
/// the module docs.
#[derive(Debug, Clone, Copy, PartialEq)]
struct TriadRotation {
    /// Σ_ρ, diagonal (rad²).
    var_b: Vec3,
    /// C = Cov(δx, ρ).
    cross: SMatrix<f64, N, 3>,
}

impl TriadRotation {
    /// ρ's prior from `p0`'s misalignment pairs, and its covariance with the triad's attitude
    /// when `p0`'s attitude block is the body's (module docs); `p0`'s attitude block becomes
    /// the triad's.
    fn from_initial(p0: &mut Square, c_nb: &crate::Mat3) -> Self {
        let var_b = gyro_rotation_variance_b(p0);
        let c_sigma = c_nb * crate::Mat3::from_diagonal(&var_b);
        let mut cross = SMatrix::<f64, N, 3>::zeros();
        cross.fixed_rows_mut::<3>(ATT.start).copy_from(&(-c_sigma));
        let mut att = p0.fixed_view_mut::<3, 3>(ATT.start, ATT.start);
        att += c_sigma * c_nb.transpose();
        // The accelerometer's misalignment against the triad's axes is its own against the
        // body's less [ρ×]: M_a' = M_a − [ρ×], so each pair moves by ∓ s ρ (s = −1, 1, −1 as
        // in GYRO_PAIRS, A = [ρ×]).
        for (k, (_, _, axis)) in GYRO_PAIRS.into_iter().enumerate() {
            let sign = if axis == 1 { 1.0 } else { -1.0 };
            let (u, l, v) = (MAU.start + k, MAL.start + k, var_b[axis]);
            p0[(u, u)] += v;
            p0[(l, l)] += v;
            p0[(u, l)] -= v;
            p0[(l, u)] -= v;
            cross[(u, axis)] = -sign * v;
            cross[(l, axis)] = sign * v;
        }
        Self { var_b, cross }
    }
}

/// Keep the gyro misalignment symmetric (module docs): each pair of the nominal state and of
/// P's (and C's) rows and columns replaced by its mean, P ← T P Tᵀ in O(N).
fn constrain_gyro_misalignment(p: &mut Square, cross: &mut SMatrix<f64, N, 3>, nominal: &mut Nominal) {
    let m = &mut nominal.gyro_misalignment;
    let mean = (m.upper + m.lower) * 0.5;
    (m.upper, m.lower) = (mean, mean);
    for (u, l, _) in GYRO_PAIRS {
        for k in 0..3 {
            let row = 0.5 * (cross[(u, k)] + cross[(l, k)]);
            cross[(u, k)] = row;
            cross[(l, k)] = row;
        }
        for j in 0..N {
            let row = 0.5 * (p[(u, j)] + p[(l, j)]);
            p[(u, j)] = row;
            p[(l, j)] = row;
        }
        for i in 0..N {
            let col = 0.5 * (p[(i, u)] + p[(i, l)]);
            p[(i, u)] = col;
            p[(i, l)] = col;
        }
    }
}

/// The time constant of the acceleration the GNSS time tag's velocity term uses (s): a tenth
/// of a second averages a car's or a multirotor's vibration (tens of Hz) out and follows its
/// manoeuvres (a second or more).
pub const ACCELERATION_SMOOTHING_S: f64 = 0.1;

/// What the fusion math found for one measurement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UpdateStats<const M: usize> {
    /// Innovation y.
    pub innovation: SVector<f64, M>,
    /// √diag(S): the predicted innovation σ.
    pub innovation_sigma: SVector<f64, M>,
    /// Normalized innovation squared yᵀ S⁻¹ y.
    pub nis: f64,
    /// ln det S: with the NIS, the innovation's Gaussian log-likelihood
    /// −½ (NIS + ln det S + M ln 2π) (Harvey 1989, eq. 3.4.7).
    pub ln_det_s: f64,
    /// Whether it was applied (false when the gate refused it or S was singular).
    pub applied: bool,
}

/// The filter core (module docs).
#[derive(Debug, Clone)]
pub struct ErrorStateFilter {
    nominal: Nominal,
    strapdown: Strapdown,
    p: Box<Square>,
    /// The gyro triad's rotation against the body (module docs).
    triad: TriadRotation,
    noise: ProcessNoise,
    covariance_every: u32,
    recent: Recent,
    scratch: Box<Scratch>,
}

/// The filter's plain state beside the nominal state, the strapdown and P: one `Copy` struct,
/// so [`ErrorStateFilter::restore_from`] cannot forget a field added later.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Recent {
    /// The corrected samples' increments since the covariance was last propagated, and their
    /// count and interval.
    pending_dt_s: f64,
    pending_dtheta: Vec3,
    pending_dv: Vec3,
    pending_count: u32,
    /// The corrected angular rate and specific force of the last sample (rad/s, m/s², body).
    omega_ib_b: Vec3,
    f_ib_b: Vec3,
    /// The vehicle's acceleration (NED, m/s²): the velocity's change per sample, smoothed over
    /// [`ACCELERATION_SMOOTHING_S`] (a single sample's carries the vibration).
    a_n: Vec3,
    /// Negative variances that rounding left on P's diagonal and that were set to zero.
    clamped_variances: u64,
    /// Updates leave the accelerometer bias alone (while the accelerometers clip:
    /// [`ErrorStateFilter::set_accel_bias_learning`]).
    accel_bias_frozen: bool,
}

/// Work matrices of the propagation and update: boxed so that moving or snapshotting a
/// filter copies only what is state.
#[derive(Debug, Clone)]
struct Scratch {
    f: SystemMatrix,
    discrete: Discrete,
    sensing: SensingInverses,
}

/// The inverse sensing matrices (I + diag(s) + M)⁻¹ of gyro and accelerometer, kept with the
/// scale factors and misalignments they were computed from: those move only at updates, and
/// every sample's correction needs the inverses (two 3×3 inversions a sample otherwise).
#[derive(Debug, Clone, Copy, Default)]
struct SensingInverses {
    of: Option<[Vec3; 6]>,
    gyro: crate::Mat3,
    accel: crate::Mat3,
}

impl SensingInverses {
    /// The gyro's and the accelerometer's inverse for `n`, computed again only when its
    /// scale factors or misalignments differ from the last ones'.
    fn get(&mut self, n: &Nominal) -> (crate::Mat3, crate::Mat3) {
        let (g, a) = (&n.gyro_misalignment, &n.accel_misalignment);
        let key = [n.gyro_scale, g.upper, g.lower, n.accel_scale, a.upper, a.lower];
        if self.of != Some(key) {
            (self.gyro, self.accel, self.of) = (n.gyro_sensing_inverse(), n.accel_sensing_inverse(), Some(key));
        }
        (self.gyro, self.accel)
    }
}

impl ErrorStateFilter {
    /// A filter at `nominal` with initial error covariance diag(`initial_variance`).
    pub fn new(nominal: Nominal, initial_variance: &[f64; N], noise: ProcessNoise, covariance_every: u32) -> Self {
        Self::with_covariance(nominal, Square::from_diagonal(&SVector::<f64, N>::from_column_slice(initial_variance)), noise, covariance_every)
    }

    /// A filter at `nominal` with the full initial error covariance `p0` (symmetric).
    /// The gyro misalignment pairs' difference in `p0` becomes the triad's rotation against the
    /// body, and their mean the estimated symmetric part (module docs).
    pub fn with_covariance(mut nominal: Nominal, p0: Square, noise: ProcessNoise, covariance_every: u32) -> Self {
        let mut p = Box::new(p0);
        let mut triad = TriadRotation::from_initial(&mut p, nominal.nav.q_nb.to_rotation_matrix().matrix());
        constrain_gyro_misalignment(&mut p, &mut triad.cross, &mut nominal);
        Self {
            strapdown: Strapdown::new(nominal.nav, StrapdownConfig::default()),
            nominal,
            p,
            triad,
            noise,
            covariance_every: covariance_every.max(1),
            recent: Recent::default(),
            scratch: Box::new(Scratch { f: SystemMatrix::zeros(), discrete: Discrete::zeros(), sensing: SensingInverses::default() }),
        }
    }

    /// The nominal state.
    pub fn nominal(&self) -> &Nominal {
        &self.nominal
    }

    /// The error covariance (propagated to the last IMU sample only after
    /// [`Self::flush_covariance`]).
    pub fn covariance(&self) -> &Square {
        &self.p
    }

    /// σ of the state `i` (√P_ii).
    pub fn sigma(&self, i: usize) -> f64 {
        self.p[(i, i)].max(0.0).sqrt()
    }

    /// The covariance of the body's attitude error φ + c_nb ρ (rad², navigation frame): the
    /// gyro triad's, P's attitude block, ρ's resolved in n, and their covariance C_φ (module
    /// docs).
    pub fn attitude_covariance_n(&self) -> crate::Mat3 {
        let c = self.nominal.nav.q_nb.to_rotation_matrix();
        let c = c.matrix();
        let cross_n = self.triad.cross.fixed_rows::<3>(ATT.start) * c.transpose();
        self.p.fixed_view::<3, 3>(ATT.start, ATT.start) + c * crate::Mat3::from_diagonal(&self.triad.var_b) * c.transpose() + cross_n + cross_n.transpose()
    }

    /// Σ_ρ (diagonal, body axes) and C = Cov(δx, ρ) (module docs), for the tests.
    #[cfg(test)]
    pub(super) fn triad_parts(&self) -> (Vec3, SMatrix<f64, N, 3>) {
        (self.triad.var_b, self.triad.cross)
    }

    /// σ of the body's attitude error about n's axes (rad): √diag of
    /// [`Self::attitude_covariance_n`].
    pub fn sigma_attitude_n(&self) -> Vec3 {
        self.attitude_covariance_n().diagonal().map(|v| v.max(0.0).sqrt())
    }

    /// The corrected angular rate of the last sample (rad/s, body).
    pub fn omega_ib_b(&self) -> Vec3 {
        self.recent.omega_ib_b
    }

    /// The corrected specific force of the last sample (m/s², body).
    pub fn f_ib_b(&self) -> Vec3 {
        self.recent.f_ib_b
    }

    /// The vehicle's acceleration, smoothed over [`ACCELERATION_SMOOTHING_S`] (NED, m/s²).
    pub fn acceleration_n(&self) -> Vec3 {
        self.recent.a_n
    }

    /// Negative variances set to zero so far (a healthy filter has none: each is rounding
    /// that outgrew P's smallest variance).
    pub fn clamped_variances(&self) -> u64 {
        self.recent.clamped_variances
    }

    /// Whether the filter is numerically usable: every nominal value and every variance finite,
    /// the attitude a unit quaternion, the increments pending for the
    /// next covariance step finite, and no attitude σ beyond half
    /// a turn (past that the small-angle error state means nothing). Checked by the navigator
    /// after every input, which refuses one that breaks it.
    pub fn is_healthy(&self) -> bool {
        let (n, r) = (&self.nominal, &self.recent);
        let q = n.nav.q_nb.quaternion();
        // It runs at every sample, so one sum stands for "every value finite": a NaN or an
        // infinity anywhere makes it non-finite (and finite values this large are no state).
        // Plain sums: nalgebra's generic `sum()` and iterators cost several times as much,
        // at every sample (measured with callgrind).
        let s3 = |v: &Vec3| v.x + v.y + v.z;
        let s4 = |q: &nalgebra::Vector4<f64>| q.x + q.y + q.z + q.w;
        let p = &n.nav.position;
        let values = p.lat_rad + p.lon_rad + p.h_m + s3(&n.nav.v_eb_n) + s4(&q.coords);
        let (mg, ma) = (&n.gyro_misalignment, &n.accel_misalignment);
        let sensor = s3(&n.gyro_bias_rad_per_s) + s3(&n.accel_bias_m_per_s2) + s3(&n.gyro_scale) + s3(&n.accel_scale) + s3(&mg.upper) + s3(&mg.lower) + s3(&ma.upper) + s3(&ma.lower);
        let i = &n.installation;
        let installation = s3(&i.gnss_bias_n_m) + s4(&i.q_bv.coords) + s3(&i.motion_rad) + s3(&i.nhc_point_b_m) + i.gnss_time_offset_s;
        let pending = r.pending_dt_s + s3(&r.pending_dtheta) + s3(&r.pending_dv) + s3(&r.omega_ib_b) + s3(&r.f_ib_b) + s3(&r.a_n);
        let p = self.p.as_slice();
        // The diagonal in four running sums: one sum's chain of N dependent additions was the
        // longest wait of this check (perf, the drive).
        let d = |i: usize| p[i * (N + 1)];
        let mut lanes = [0.0; 4];
        for i in (0..N - N % 4).step_by(4) {
            lanes = [lanes[0] + d(i), lanes[1] + d(i + 1), lanes[2] + d(i + 2), lanes[3] + d(i + 3)];
        }
        let variances = (lanes[0] + lanes[1]) + (lanes[2] + lanes[3]) + (N - N % 4..N).map(d).sum::<f64>();
        let attitude = ATT.map(|i| p[i * (N + 1)]).fold(0.0, f64::max);
        // P's diagonal is not negative by construction (negative variances are clamped after
        // every change).
        (values + sensor + installation + pending + variances).is_finite() && (q.norm_squared() - 1.0).abs() < 2e-6 && attitude <= std::f64::consts::PI.powi(2)
    }

    /// The process model in use.
    pub fn noise(&self) -> &ProcessNoise {
        &self.noise
    }

    /// Set the white noise (ARW rad/√s, VRW m/s/√s per body axis) from the next covariance
    /// step on. A rewind keeps it: it is what the navigator has learnt of the vehicle, not
    /// part of the state it takes back.
    pub fn set_white_noise(&mut self, gyro_white: Vec3, accel_white: Vec3) {
        (self.noise.gyro_white, self.noise.accel_white) = (gyro_white, accel_white);
    }

    /// Model the GNSS position wander ([`super::state::GB`]) from now on as a Gauss–Markov
    /// process of stationary σ `sigma_n_m` per NED axis and correlation time `tau_s`: the
    /// wander of fixes of another type (an RTK fix after a single-point one) is another
    /// process, so the block restarts at zero with that σ, uncorrelated with the rest.
    pub fn set_gnss_wander(&mut self, sigma_n_m: Vec3, tau_s: f64) {
        self.flush_covariance();
        (self.noise.gnss_wander_sigma_n_m, self.noise.gnss_wander_tau_s) = (sigma_n_m, tau_s);
        let mut nominal = self.nominal;
        nominal.installation.gnss_bias_n_m = Vec3::zeros();
        let gb = super::state::GB;
        self.reset(nominal, &[(gb.start, sigma_n_m.x.powi(2)), (gb.start + 1, sigma_n_m.y.powi(2)), (gb.start + 2, sigma_n_m.z.powi(2))]);
    }

    /// Propagate the covariance every `samples` IMU samples from now on (pending samples are
    /// propagated first).
    pub fn set_covariance_every(&mut self, samples: u32) {
        self.flush_covariance();
        self.covariance_every = samples.max(1);
    }

    /// Copy another filter's state into this one without allocating (for rewinds).
    pub fn restore_from(&mut self, other: &ErrorStateFilter) {
        self.nominal = other.nominal;
        self.strapdown = other.strapdown.clone();
        *self.p = *other.p;
        self.triad = other.triad;
        self.recent = other.recent;
    }

    /// Advance by one raw IMU sample: correct it with the estimated sensor errors, run the
    /// strapdown, and propagate the covariance (every `covariance_every` samples).
    pub fn propagate(&mut self, raw: &ImuSample) -> Result<(), InputError> {
        let (gyro_inverse, accel_inverse) = self.scratch.sensing.get(&self.nominal);
        let corrected = self.nominal.correct_with(raw, &gyro_inverse, &accel_inverse);
        let nav = *self.strapdown.step(&corrected)?;
        let alpha = (corrected.dt_s / ACCELERATION_SMOOTHING_S).min(1.0);
        self.recent.a_n += ((nav.v_eb_n - self.nominal.nav.v_eb_n) / corrected.dt_s - self.recent.a_n) * alpha;
        self.nominal.nav = nav;
        self.recent.omega_ib_b = corrected.dtheta_b_rad / corrected.dt_s;
        self.recent.f_ib_b = corrected.dv_b_m_per_s / corrected.dt_s;
        self.recent.pending_dt_s += corrected.dt_s;
        self.recent.pending_dtheta += corrected.dtheta_b_rad;
        self.recent.pending_dv += corrected.dv_b_m_per_s;
        self.recent.pending_count += 1;
        if self.recent.pending_count >= self.covariance_every {
            self.flush_covariance();
        }
        Ok(())
    }

    /// Propagate the covariance over the samples not yet accounted for:
    /// P ← Φ P Φᵀ + Q_d, linearized at the current nominal state and the mean rates.
    pub fn flush_covariance(&mut self) {
        if self.recent.pending_count == 0 {
            return;
        }
        let dt = self.recent.pending_dt_s;
        let (gyro_sensing_inverse, accel_sensing_inverse) = self.scratch.sensing.get(&self.nominal);
        let lp = LinearizationPoint {
            lat_rad: self.nominal.nav.position.lat_rad,
            h_m: self.nominal.nav.position.h_m,
            v_eb_n: self.nominal.nav.v_eb_n,
            c_nb: *self.nominal.nav.q_nb.to_rotation_matrix().matrix(),
            f_ib_b: self.recent.pending_dv / dt,
            omega_ib_b: self.recent.pending_dtheta / dt,
            gyro_sensing_inverse,
            accel_sensing_inverse,
        };
        // The Gauss–Markov states' nominal values decay as their errors do (F's −1/τ).
        let i = &mut self.nominal.installation;
        i.gnss_bias_n_m *= (-dt / self.noise.gnss_wander_tau_s).exp();
        i.motion_rad *= (-dt / self.noise.vehicle_motion_tau_s).exp();
        let w = &mut *self.scratch;
        system_matrix(&lp, &self.noise, &mut w.f);
        discretize(&w.f, &self.noise.density_blocks(&lp.c_nb), dt, &mut w.discrete);
        w.discrete.propagate(&mut self.p, &mut self.triad.cross);
        // Both keep P exactly symmetric: only the diagonal is left to check.
        constrain_gyro_misalignment(&mut self.p, &mut self.triad.cross, &mut self.nominal);
        self.clamp_negative_variances();
        let Recent { omega_ib_b, f_ib_b, a_n, clamped_variances, accel_bias_frozen, .. } = self.recent;
        self.recent = Recent { omega_ib_b, f_ib_b, a_n, clamped_variances, accel_bias_frozen, ..Recent::default() };
    }

    fn symmetrize(&mut self) {
        for i in 0..N {
            for j in (i + 1)..N {
                let m = 0.5 * (self.p[(i, j)] + self.p[(j, i)]);
                self.p[(i, j)] = m;
                self.p[(j, i)] = m;
            }
        }
        self.clamp_negative_variances();
    }

    /// Negative variances (rounding that outgrew P's smallest) set to zero, and counted.
    fn clamp_negative_variances(&mut self) {
        for i in 0..N {
            if self.p[(i, i)] < 0.0 {
                self.p[(i, i)] = 0.0;
                self.recent.clamped_variances += 1;
            }
        }
    }

    /// Stop (or resume) learning the accelerometer bias and scale factor from measurements:
    /// while the accelerometers clip, the velocity error comes from the unmeasured specific
    /// force, not from a bias, and learning it would corrupt the bias (PX4 EKF2 inhibits
    /// accelerometer bias learning on clipping for the same reason).
    pub fn set_accel_bias_learning(&mut self, learn: bool) {
        self.recent.accel_bias_frozen = !learn;
    }

    /// Add the uncertainty of an increment that was not measured: `sigma_b` is the 1σ of the
    /// unmeasured part of the last sample's Δv (m/s, `VEL`) or Δθ (rad, `ATT`) on each body
    /// axis; it enters the NED block as C_nb diag(σ²) C_bn (a clipped sample, whose true value
    /// lies beyond the range it reports).
    pub fn add_unmeasured_increment(&mut self, block: std::ops::Range<usize>, sigma_b: &Vec3) {
        self.flush_covariance();
        let c_nb = *self.nominal.nav.q_nb.to_rotation_matrix().matrix();
        let q = c_nb * crate::Mat3::from_diagonal(&sigma_b.component_mul(sigma_b)) * c_nb.transpose();
        let mut view = self.p.fixed_view_mut::<3, 3>(block.start, block.start);
        view += q;
    }

    /// Carry the solution across `gap_s` seconds without IMU data (the sensor stopped, or its
    /// messages were lost). The motion in between was not observed: the nominal state keeps
    /// its velocity and attitude (position moves by v·T), and the covariance takes the
    /// kinematics of an unknown constant acceleration a ~ N(0, σ_a²) per NED axis — δv = a T,
    /// δr = a T²/2, so P_vv += σ_a² T², P_rv += σ_a² T³/2, P_rr += σ_a² T⁴/4 — after moving
    /// the existing velocity error into position (δr += δv T); and an unknown constant rotation
    /// rate ω ~ N(0, σ_ω²) per axis, P_φφ += σ_ω² T². The sensor-error states are unchanged
    /// (their drift over a gap is far below what the unknown motion adds).
    pub fn bridge_gap(&mut self, gap_s: f64, accel_sigma_m_per_s2: f64, rate_sigma_rad_per_s: f64) {
        self.flush_covariance();
        let mut nav = self.nominal.nav;
        nav.position = displaced(&nav.position, &(nav.v_eb_n * gap_s));
        nav.t_s += gap_s;
        self.nominal.nav = nav;
        self.strapdown.set_state(nav);
        // Φ = I with δr ← δr + T δv: P ← Φ P Φᵀ.
        let (t, p) = (gap_s, &mut *self.p);
        for j in 0..N {
            for i in 0..3 {
                let v = p[(VEL.start + i, j)];
                p[(POS.start + i, j)] += t * v;
            }
        }
        for i in 0..N {
            for k in 0..3 {
                let v = p[(i, VEL.start + k)];
                p[(i, POS.start + k)] += t * v;
            }
        }
        for k in 0..3 {
            for i in 0..3 {
                let v = self.triad.cross[(VEL.start + i, k)];
                self.triad.cross[(POS.start + i, k)] += t * v;
            }
        }
        let qa = accel_sigma_m_per_s2.powi(2);
        for i in 0..3 {
            let (r, v, a) = (POS.start + i, VEL.start + i, ATT.start + i);
            p[(r, r)] += qa * t.powi(4) / 4.0;
            p[(r, v)] += qa * t.powi(3) / 2.0;
            p[(v, r)] += qa * t.powi(3) / 2.0;
            p[(v, v)] += qa * t * t;
            p[(a, a)] += (rate_sigma_rad_per_s * t).powi(2);
        }
        self.symmetrize();
    }

    /// ∂h/∂ρ of a measurement: what it sees of the attitude is the body's, φ + c_nb ρ (module
    /// docs), so H_ρ = H_φ c_nb.
    fn h_rho<const M: usize>(&self, m: &Linearized<M>) -> SMatrix<f64, M, 3> {
        m.h.fixed_columns::<3>(ATT.start) * self.nominal.nav.q_nb.to_rotation_matrix().matrix()
    }

    /// The innovation statistics of a measurement without applying it, with Cov(δx, z) and S.
    /// With the consider parameter ρ (module docs; Simon 2006, §7.5): Cov(δx, z) = P Hᵀ + C H_ρᵀ
    /// and S = H P Hᵀ + H C H_ρᵀ + H_ρ Cᵀ Hᵀ + H_ρ Σ_ρ H_ρᵀ + R.
    #[allow(clippy::type_complexity)]
    pub fn evaluate<const M: usize>(&mut self, m: &Linearized<M>) -> Option<(SMatrix<f64, N, M>, SMatrix<f64, M, M>, SMatrix<f64, M, M>, UpdateStats<M>)> {
        self.flush_covariance();
        let h_rho = self.h_rho(m);
        let pht = p_ht(&self.p, &m.h) + self.triad.cross * h_rho.transpose();
        let hc = m.h * self.triad.cross;
        let s = m.h * pht + h_rho * (hc.transpose() + crate::Mat3::from_diagonal(&self.triad.var_b) * h_rho.transpose()) + m.r;
        let s_inv = s.try_inverse()?;
        let nis = (m.innovation.transpose() * s_inv * m.innovation)[(0, 0)];
        if !nis.is_finite() {
            return None;
        }
        let innovation_sigma = s.diagonal().map(|v| v.max(0.0).sqrt());
        // S is symmetric positive definite: ln det S = 2 Σ ln Lᵢᵢ of its Cholesky factor.
        let ln_det_s = s.cholesky().map_or(f64::NAN, |c| 2.0 * c.l_dirty().diagonal().iter().map(|d| d.ln()).sum::<f64>());
        Some((pht, s, s_inv, UpdateStats { innovation: m.innovation, innovation_sigma, nis, ln_det_s, applied: false }))
    }

    /// Fuse a measurement unless its NIS exceeds `gate` (when given). Joseph-form covariance
    /// update and closed-loop feedback (module docs). Returns the statistics either way, or
    /// `None` when S is singular or the innovation not finite (nothing is changed then).
    pub fn update<const M: usize>(&mut self, m: &Linearized<M>, gate: Option<f64>) -> Option<UpdateStats<M>> {
        let (pht, s, s_inv, mut stats) = self.evaluate(m)?;
        if gate.is_some_and(|g| stats.nis > g) {
            return Some(stats);
        }
        let mut k = pht * s_inv;
        if self.recent.accel_bias_frozen {
            // Schmidt's consider form for the accelerometer bias and scale: their rows of K are
            // zero, so they are not learnt; the Joseph form below is exact for any gain
            // (Simon 2006, §7.5).
            for i in BA.chain(SA).chain(MAU).chain(MAL) {
                k.row_mut(i).fill(0.0);
            }
        }
        let dx = k * m.innovation;
        // Joseph form expanded: (I − KH)P(I − KH)ᵀ + KRKᵀ = P − K(HP) − (PHᵀ)Kᵀ + K S Kᵀ with
        // S = HPHᵀ + R — the same matrix for any gain K, in O(N²M) instead of two N³ products.
        // With ρ considered, PHᵀ is Cov(δx, z) and S the full innovation covariance
        // ([`Self::evaluate`]): the same expansion holds.
        joseph_expanded(&mut self.p, &k, &pht, &s);
        self.clamp_negative_variances();
        // C ← (I − K H) C − K H_ρ Σ_ρ: ρ's own row of K is zero (considered, not estimated).
        let correction = m.h * self.triad.cross + self.h_rho(m) * crate::Mat3::from_diagonal(&self.triad.var_b);
        self.triad.cross -= k * correction;
        self.nominal.inject(&dx);
        let dphi = super::state::block(&dx, ATT);
        reset_attitude_origin(&mut self.p, &dphi);
        let rows: SMatrix<f64, 3, 3> = attitude_reset_jacobian(&dphi) * self.triad.cross.fixed_rows::<3>(ATT.start);
        self.triad.cross.fixed_rows_mut::<3>(ATT.start).copy_from(&rows);
        constrain_gyro_misalignment(&mut self.p, &mut self.triad.cross, &mut self.nominal);
        self.strapdown.set_state(self.nominal.nav);
        stats.applied = true;
        Some(stats)
    }

    /// Replace the yaw with one determined apart from the filter (velocity matching): the
    /// attitude turned about the navigation frame's down axis to `yaw_rad`, which leaves roll
    /// and pitch as they are. The new yaw is the body's, with error e = J δx + n: `j` its
    /// Jacobian on the sensor-error states (none on the attitude), `r` = var n. The triad's yaw
    /// error is e − (c_nb ρ)_D (module docs), so its row of P is J P − c₂ Cᵀ, its variance
    /// J P Jᵀ + r − 2 c₂ (J C)ᵀ + c₂ Σ_ρ c₂ᵀ and its row of C is J C − c₂ Σ_ρ (c₂ the down row of
    /// c_nb). The old yaw error is forgotten: for a yaw that holds the information the filter
    /// already has (the Gaussian sum of yaw EKFs, run on the same fixes), which a measurement
    /// update would count twice.
    pub fn replace_yaw(&mut self, yaw_rad: f64, j: &SMatrix<f64, 1, N>, r: f64) {
        self.flush_covariance();
        let turn = yaw_rad - crate::attitude::Euler::from_q_nb(&self.nominal.nav.q_nb).yaw_rad;
        self.nominal.nav.q_nb = crate::attitude::exp_rotation_vector(&Vec3::new(0.0, 0.0, turn)) * self.nominal.nav.q_nb;
        self.strapdown.set_state(self.nominal.nav);
        let i = ATT.start + 2;
        let c2 = self.nominal.nav.q_nb.to_rotation_matrix().matrix().row(2).into_owned();
        let sigma = crate::Mat3::from_diagonal(&self.triad.var_b);
        let jc = j * self.triad.cross;
        let row = j * *self.p - c2 * self.triad.cross.transpose();
        let var = (j * *self.p * j.transpose())[(0, 0)] + r - 2.0 * (c2 * jc.transpose())[(0, 0)] + (c2 * sigma * c2.transpose())[(0, 0)];
        for k in 0..N {
            self.p[(i, k)] = row[k];
            self.p[(k, i)] = row[k];
        }
        self.p[(i, i)] = var;
        self.triad.cross.set_row(i, &(jc - c2 * sigma));
        constrain_gyro_misalignment(&mut self.p, &mut self.triad.cross, &mut self.nominal);
    }

    /// The position was just taken from a fix at velocity `v_n` (a start or a reset), the fix
    /// z = p + b + w with white noise of σ `white_sigma_n_m` and a wander b of stationary σ
    /// `wander_sigma_n_m` and correlation time `wander_tau_s` ([`Self::set_gnss_wander`]).
    /// Taking p̂ = z, b̂ = 0 leaves δp = −b − w and δb = b: P_pp = Σ_b + R, P_pb = −Σ_b,
    /// P_bb = Σ_b, the position's other correlations gone (the next fix's innovation is then
    /// w' − w, of variance 2R, as it is). The fix is the antenna at t − τ, so the position errs
    /// by v δτ as well, δp ← δp + v δτ: P ← T P Tᵀ with T = I + v e_τᵀ on the position rows
    /// (the same for the triad's consider rows C).
    pub fn position_taken_from_fix(&mut self, v_n: &Vec3, white_sigma_n_m: &Vec3, wander_sigma_n_m: &Vec3, wander_tau_s: f64) {
        self.flush_covariance();
        (self.noise.gnss_wander_sigma_n_m, self.noise.gnss_wander_tau_s) = (*wander_sigma_n_m, wander_tau_s);
        self.nominal.installation.gnss_bias_n_m = Vec3::zeros();
        let gb = super::state::GB;
        let p = &mut *self.p;
        for k in 0..3 {
            let (i, b) = (POS.start + k, gb.start + k);
            for j in 0..N {
                for r in [i, b] {
                    p[(r, j)] = 0.0;
                    p[(j, r)] = 0.0;
                }
            }
            self.triad.cross.row_mut(i).fill(0.0);
            self.triad.cross.row_mut(b).fill(0.0);
            let (wander, white) = (wander_sigma_n_m[k].powi(2), white_sigma_n_m[k].powi(2));
            (p[(i, i)], p[(i, b)], p[(b, i)], p[(b, b)]) = (wander + white, -wander, -wander, wander);
        }
        let t = super::state::DT.start;
        for j in 0..N {
            let pt = p[(t, j)];
            for k in 0..3 {
                p[(POS.start + k, j)] += v_n[k] * pt;
            }
        }
        for i in 0..N {
            let pt = p[(i, t)];
            for k in 0..3 {
                p[(i, POS.start + k)] += v_n[k] * pt;
            }
        }
        for c in 0..3 {
            let ct = self.triad.cross[(t, c)];
            for k in 0..3 {
                self.triad.cross[(POS.start + k, c)] += v_n[k] * ct;
            }
        }
        self.symmetrize();
    }

    /// Replace blocks of the nominal state and their covariance (a controlled reset): the
    /// given states get the given variances and lose their correlations with all others.
    pub fn reset(&mut self, nominal: Nominal, states_and_variances: &[(usize, f64)]) {
        self.flush_covariance();
        self.nominal = nominal;
        self.strapdown.set_state(nominal.nav);
        for &(i, var) in states_and_variances {
            for j in 0..N {
                self.p[(i, j)] = 0.0;
                self.p[(j, i)] = 0.0;
            }
            self.p[(i, i)] = var;
            self.triad.cross.row_mut(i).fill(0.0);
        }
        constrain_gyro_misalignment(&mut self.p, &mut self.triad.cross, &mut self.nominal);
    }
}
