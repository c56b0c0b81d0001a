//! The error-state layout — defined here once; every other file names blocks, never indices —
//! and the nominal state it is the error of.
//!
//! | block | symbol | meaning | unit |
//! |---|---|---|---|
//! | [`POS`] | δr | position error, NED, curvilinear (δN = (R_N+h)δL, δE = (R_E+h)cos L δλ, δD = −δh) | m |
//! | [`VEL`] | δv | velocity error v_true − v_nominal, NED | m/s |
//! | [`ATT`] | φ | attitude error, a small rotation in n: c_nb,true = (I + [φ×]) c_nb,nominal | rad |
//! | [`BG`] | δb_g | gyro bias error | rad/s |
//! | [`BA`] | δb_a | accelerometer bias error | m/s² |
//! | [`SG`] | δs_g | gyro scale-factor error | ratio |
//! | [`SA`] | δs_a | accelerometer scale-factor error | ratio |
//! | [`MGU`], [`MGL`] | δm_g | gyro misalignment, upper (xy, xz, yz) and lower (yx, zx, zy) off-diagonal elements | rad |
//! | [`MAU`], [`MAL`] | δm_a | accelerometer misalignment, the same elements | rad |
//! | [`GB`] | δb_r | the GNSS position error's slow part (the receiver's wander), NED | m |
//! | [`MNT`] | δμ | the vehicle's axes against the body's (the IMU's mounting): c_bv,true = ĉ_bv exp([δμ×]) | rad |
//! | [`MDY`] | δμ_d | the body's motion on the vehicle's wheels (suspension pitch and roll, sideslip), the same way | rad |
//! | [`NHL`] | δl_v | the point of the vehicle that does not slip (the rear axle), from the IMU, body frame | m |
//! | [`DT`] | δτ | the GNSS fixes' time-tag error: a fix stamped t is valid at t − τ | s |
//!
//! The last five are the installation and the vehicle: what a user measures badly or not at
//! all. The receiver's wander is a first-order Gauss–Markov process whose σ and correlation
//! time come from the fix type (state augmentation for time-correlated measurement noise: Bryson &
//! Henrikson 1968; Groves 2013 §3.4.3 and §14.3.1.2), and so is the body's motion on its wheels,
//! over a manoeuvre's seconds; the mounting, the constraint's point and the time tag are random
//! constants (no process noise), learnt where the motion makes them
//! observable and kept at their prior σ where it does not. The time tag is temporal
//! calibration in the manner of Li & Mourikis (IJRR 2014), for GNSS: a fix sees the antenna
//! at t − τ, p(t) − v τ, and its velocity v(t) − a τ.
//!
//! Sign: true = nominal + error for everything but the attitude, whose error rotates the
//! nominal into the truth. The sensor model behind the bias, scale and misalignment states is
//! `u_measured = (I + diag(s) + M) u_true + b + w` with M the off-diagonal cross-coupling
//! (non-orthogonality and mounting; Groves 2013 eqs. 4.16–4.17, Titterton & Weston 2004
//! eq. 8.1); [`Nominal::correct`] inverts it. Misalignment is what a consumer triad carries
//! most of (≈ 10 mrad: 0.6° of cross-axis rate in every turn); OpenVINS estimates
//! the same intrinsics online (Yang et al., "Online IMU Intrinsic Calibration: Is It
//! Necessary?", RSS 2020).

use crate::attitude::{exp_rotation_vector, log_rotation_vector};
use crate::earth::{curvilinear_difference_n, displaced, Geodetic};
use crate::imu::ImuSample;
use crate::strapdown::NavState;
use crate::{Mat3, Quat, Vec3};
use std::ops::Range;

/// Dimension of the error state.
pub const N: usize = 46;
/// Position error block.
pub const POS: Range<usize> = 0..3;
/// Velocity error block.
pub const VEL: Range<usize> = 3..6;
/// Attitude error block.
pub const ATT: Range<usize> = 6..9;
/// Gyro bias block.
pub const BG: Range<usize> = 9..12;
/// Accelerometer bias block.
pub const BA: Range<usize> = 12..15;
/// Gyro scale-factor block.
pub const SG: Range<usize> = 15..18;
/// Accelerometer scale-factor block.
pub const SA: Range<usize> = 18..21;
/// Gyro misalignment, upper off-diagonal elements (xy, xz, yz).
pub const MGU: Range<usize> = 21..24;
/// Gyro misalignment, lower off-diagonal elements (yx, zx, zy).
pub const MGL: Range<usize> = 24..27;
/// Accelerometer misalignment, upper off-diagonal elements.
pub const MAU: Range<usize> = 27..30;
/// Accelerometer misalignment, lower off-diagonal elements.
pub const MAL: Range<usize> = 30..33;
/// The GNSS position error's slow part (NED, m).
pub const GB: Range<usize> = 33..36;
/// The vehicle's axes against the body's (rad).
pub const MNT: Range<usize> = 36..39;
/// The body's motion on the vehicle's wheels (rad).
pub const MDY: Range<usize> = 39..42;
/// The non-holonomic constraint's point from the IMU (body, m).
pub const NHL: Range<usize> = 42..45;
/// The GNSS time-tag error (s): one state.
pub const DT: Range<usize> = 45..46;

/// Every block with its name, for diagnostics and tests.
pub const BLOCKS: [(&str, Range<usize>); 16] = [
    ("pos", POS),
    ("vel", VEL),
    ("att", ATT),
    ("bg", BG),
    ("ba", BA),
    ("sg", SG),
    ("sa", SA),
    ("mgu", MGU),
    ("mgl", MGL),
    ("mau", MAU),
    ("mal", MAL),
    ("gb", GB),
    ("mnt", MNT),
    ("mdy", MDY),
    ("nhl", NHL),
    ("dt", DT),
];

/// The off-diagonal misalignment of a triad: M with zero diagonal, its six elements as the
/// upper (xy, xz, yz) and lower (yx, zx, zy) triples of the layout.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Misalignment {
    /// m_xy, m_xz, m_yz (rad).
    pub upper: Vec3,
    /// m_yx, m_zx, m_zy (rad).
    pub lower: Vec3,
}

impl Misalignment {
    /// M (zero diagonal).
    pub fn matrix(&self) -> Mat3 {
        let (u, l) = (self.upper, self.lower);
        Mat3::new(0.0, u.x, u.y, l.x, 0.0, u.z, l.y, l.z, 0.0)
    }

    /// ∂(M v)/∂(upper) and ∂(M v)/∂(lower) at `v`: M v = J_U(v) upper + J_L(v) lower.
    pub fn jacobians(v: &Vec3) -> (Mat3, Mat3) {
        let upper = Mat3::new(v.y, v.z, 0.0, 0.0, 0.0, v.z, 0.0, 0.0, 0.0);
        let lower = Mat3::new(0.0, 0.0, 0.0, v.x, 0.0, 0.0, 0.0, v.x, v.y);
        (upper, lower)
    }
}

/// An error-state vector.
pub type ErrorVector = nalgebra::SVector<f64, N>;

/// The 3-vector of block `b` of an error vector.
pub fn block(x: &ErrorVector, b: Range<usize>) -> Vec3 {
    Vec3::new(x[b.start], x[b.start + 1], x[b.start + 2])
}

/// The nominal state: the strapdown's navigation solution plus the sensor-error estimates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Nominal {
    /// Position, velocity, attitude.
    pub nav: NavState,
    /// Gyro bias estimate (rad/s).
    pub gyro_bias_rad_per_s: Vec3,
    /// Accelerometer bias estimate (m/s²).
    pub accel_bias_m_per_s2: Vec3,
    /// Gyro scale-factor estimate (ratio).
    pub gyro_scale: Vec3,
    /// Accelerometer scale-factor estimate (ratio).
    pub accel_scale: Vec3,
    /// Gyro misalignment estimate.
    pub gyro_misalignment: Misalignment,
    /// Accelerometer misalignment estimate.
    pub accel_misalignment: Misalignment,
    /// The installation's estimates ([`Installation`]).
    pub installation: Installation,
}

/// The installation's nominal values: what the blocks [`GB`], [`MNT`], [`NHL`] and [`DT`] are
/// the errors of.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Installation {
    /// The GNSS position error's slow part, NED (m): a fix is the antenna's position plus it.
    pub gnss_bias_n_m: Vec3,
    /// The vehicle frame's attitude in the body frame, c_bv: the IMU's mounting.
    pub q_bv: Quat,
    /// The body's motion on the wheels, a small rotation of the vehicle frame after c_bv
    /// (rad): the constraint's axes are c_bv exp([μ_d×]).
    pub motion_rad: Vec3,
    /// The point of the vehicle that does not slip, from the IMU, body frame (m).
    pub nhc_point_b_m: Vec3,
    /// The GNSS time-tag error τ (s): a fix stamped t is valid at t − τ.
    pub gnss_time_offset_s: f64,
}

impl Default for Installation {
    fn default() -> Self {
        Self { gnss_bias_n_m: Vec3::zeros(), q_bv: Quat::identity(), motion_rad: Vec3::zeros(), nhc_point_b_m: Vec3::zeros(), gnss_time_offset_s: 0.0 }
    }
}

impl Nominal {
    /// A nominal state with zero sensor-error estimates.
    pub fn new(nav: NavState) -> Self {
        Self {
            nav,
            gyro_bias_rad_per_s: Vec3::zeros(),
            accel_bias_m_per_s2: Vec3::zeros(),
            gyro_scale: Vec3::zeros(),
            accel_scale: Vec3::zeros(),
            gyro_misalignment: Misalignment::default(),
            accel_misalignment: Misalignment::default(),
            installation: Installation::default(),
        }
    }

    /// S_g⁻¹ = (I + diag(s_g) + M_g)⁻¹: what the gyro correction applies (module docs).
    pub fn gyro_sensing_inverse(&self) -> Mat3 {
        sensing_inverse(&self.gyro_scale, &self.gyro_misalignment)
    }

    /// S_a⁻¹ = (I + diag(s_a) + M_a)⁻¹.
    pub fn accel_sensing_inverse(&self) -> Mat3 {
        sensing_inverse(&self.accel_scale, &self.accel_misalignment)
    }

    /// The IMU sample with the estimated sensor errors removed: Δ_corrected = S⁻¹ (Δ − b·dt).
    pub fn correct(&self, raw: &ImuSample) -> ImuSample {
        self.correct_with(raw, &self.gyro_sensing_inverse(), &self.accel_sensing_inverse())
    }

    /// [`Self::correct`] with the inverse sensing matrices given (computed by the caller from
    /// this state's scale factors and misalignments).
    pub fn correct_with(&self, raw: &ImuSample, gyro_sensing_inverse: &Mat3, accel_sensing_inverse: &Mat3) -> ImuSample {
        let dt = raw.dt_s;
        ImuSample {
            t_s: raw.t_s,
            dt_s: dt,
            dtheta_b_rad: gyro_sensing_inverse * (raw.dtheta_b_rad - self.gyro_bias_rad_per_s * dt),
            dv_b_m_per_s: accel_sensing_inverse * (raw.dv_b_m_per_s - self.accel_bias_m_per_s2 * dt),
        }
    }

    /// Apply an error estimate (closed-loop feedback): the ⊕ of the layout.
    pub fn inject(&mut self, dx: &ErrorVector) {
        self.nav.position = displaced(&self.nav.position, &block(dx, POS));
        self.nav.v_eb_n += block(dx, VEL);
        let q = exp_rotation_vector(&block(dx, ATT)) * self.nav.q_nb;
        self.nav.q_nb = Quat::new_normalize(q.into_inner());
        self.gyro_bias_rad_per_s += block(dx, BG);
        self.accel_bias_m_per_s2 += block(dx, BA);
        self.gyro_scale += block(dx, SG);
        self.accel_scale += block(dx, SA);
        self.gyro_misalignment.upper += block(dx, MGU);
        self.gyro_misalignment.lower += block(dx, MGL);
        self.accel_misalignment.upper += block(dx, MAU);
        self.accel_misalignment.lower += block(dx, MAL);
        let i = &mut self.installation;
        i.gnss_bias_n_m += block(dx, GB);
        i.q_bv = Quat::new_normalize((i.q_bv * exp_rotation_vector(&block(dx, MNT))).into_inner());
        i.motion_rad += block(dx, MDY);
        i.nhc_point_b_m += block(dx, NHL);
        i.gnss_time_offset_s += dx[DT.start];
    }

    /// The error that takes `self` to `truth` (the ⊖ of the layout): truth ⊖ self.
    pub fn error_to(&self, truth: &Nominal) -> ErrorVector {
        let mut dx = ErrorVector::zeros();
        let mut set = |b: Range<usize>, v: Vec3| dx.fixed_rows_mut::<3>(b.start).copy_from(&v);
        set(POS, curvilinear_difference_n(&truth.nav.position, &self.nav.position));
        set(VEL, truth.nav.v_eb_n - self.nav.v_eb_n);
        set(ATT, log_rotation_vector(&(truth.nav.q_nb * self.nav.q_nb.inverse())));
        set(BG, truth.gyro_bias_rad_per_s - self.gyro_bias_rad_per_s);
        set(BA, truth.accel_bias_m_per_s2 - self.accel_bias_m_per_s2);
        set(SG, truth.gyro_scale - self.gyro_scale);
        set(SA, truth.accel_scale - self.accel_scale);
        set(MGU, truth.gyro_misalignment.upper - self.gyro_misalignment.upper);
        set(MGL, truth.gyro_misalignment.lower - self.gyro_misalignment.lower);
        set(MAU, truth.accel_misalignment.upper - self.accel_misalignment.upper);
        set(MAL, truth.accel_misalignment.lower - self.accel_misalignment.lower);
        let (t, e) = (&truth.installation, &self.installation);
        set(GB, t.gnss_bias_n_m - e.gnss_bias_n_m);
        set(MNT, log_rotation_vector(&(e.q_bv.inverse() * t.q_bv)));
        set(MDY, t.motion_rad - e.motion_rad);
        set(NHL, t.nhc_point_b_m - e.nhc_point_b_m);
        dx[DT.start] = t.gnss_time_offset_s - e.gnss_time_offset_s;
        dx
    }

    /// The constraint's axes in the body frame: the mounting and the body's motion on its
    /// wheels, c_bv exp([μ_d×]).
    pub fn q_b_constraint(&self) -> Quat {
        self.installation.q_bv * exp_rotation_vector(&self.installation.motion_rad)
    }

    /// The position of a point at `lever_b_m` from the IMU (body frame), e.g. the antenna.
    pub fn position_at(&self, lever_b_m: &Vec3) -> Geodetic {
        displaced(&self.nav.position, &self.nav.q_nb.transform_vector(lever_b_m))
    }
}

/// (I + diag(s) + M)⁻¹; the identity's neighbourhood keeps it invertible (|s|, |m| ≪ 1), and
/// a matrix that is not (a diverged estimate) leaves the sample uncorrected rather than NaN.
fn sensing_inverse(scale: &Vec3, m: &Misalignment) -> Mat3 {
    (Mat3::identity() + Mat3::from_diagonal(scale) + m.matrix()).try_inverse().unwrap_or_else(Mat3::identity)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// M v = J_U(v) upper + J_L(v) lower for any v.
    #[test]
    fn misalignment_jacobians_give_m_times_v() {
        let m = Misalignment { upper: Vec3::new(0.1, -0.2, 0.3), lower: Vec3::new(-0.4, 0.5, 0.6) };
        let v = Vec3::new(1.5, -2.0, 0.7);
        let (ju, jl) = Misalignment::jacobians(&v);
        assert!((m.matrix() * v - (ju * m.upper + jl * m.lower)).norm() < 1e-15);
    }

    #[test]
    fn blocks_tile_the_state() {
        assert_eq!(BLOCKS.iter().map(|(_, b)| b.len()).sum::<usize>(), N);
        let mut covered = [false; N];
        for (_, b) in BLOCKS {
            for i in b {
                assert!(!covered[i]);
                covered[i] = true;
            }
        }
        assert!(covered.iter().all(|c| *c));
    }

    #[test]
    fn inject_and_error_are_inverse() {
        let mut nominal = Nominal::new(NavState {
            t_s: 0.0,
            position: Geodetic::from_deg(54.2, 37.6, 300.0),
            v_eb_n: Vec3::new(20.0, -3.0, 1.0),
            q_nb: crate::attitude::Euler::from_deg(30.0, 5.0, -10.0).to_q_nb(),
        });
        nominal.gyro_scale = Vec3::new(1e-3, 0.0, -2e-3);
        nominal.accel_misalignment.lower = Vec3::new(3e-3, 0.0, -1e-3);
        nominal.installation.q_bv = crate::attitude::Euler::from_deg(2.0, -1.0, 0.5).to_q_nb();
        nominal.installation.gnss_time_offset_s = 0.1;
        let dx = ErrorVector::from_fn(|i, _| (i as f64 + 1.0) * 1e-3 * if i % 2 == 0 { 1.0 } else { -1.0 });
        let mut truth = nominal;
        truth.inject(&dx);
        let back = nominal.error_to(&truth);
        assert!((back - dx).norm() < 1e-9, "{:?}", (back - dx).transpose());
    }

    #[test]
    fn correction_inverts_the_sensor_model() {
        let nominal = Nominal {
            nav: NavState { t_s: 0.0, position: Geodetic::from_deg(0.0, 0.0, 0.0), v_eb_n: Vec3::zeros(), q_nb: Quat::identity() },
            gyro_bias_rad_per_s: Vec3::new(0.01, -0.02, 0.03),
            accel_bias_m_per_s2: Vec3::new(0.1, 0.2, -0.3),
            gyro_scale: Vec3::new(0.01, 0.02, -0.01),
            accel_scale: Vec3::new(-0.02, 0.0, 0.01),
            gyro_misalignment: Misalignment { upper: Vec3::new(0.01, -0.005, 0.002), lower: Vec3::new(-0.003, 0.008, 0.004) },
            accel_misalignment: Misalignment { upper: Vec3::new(-0.002, 0.006, 0.001), lower: Vec3::new(0.009, -0.004, 0.003) },
            installation: Installation::default(),
        };
        let omega = Vec3::new(0.5, -0.2, 1.0);
        let f = Vec3::new(1.0, 2.0, -9.8);
        let sensed = |scale: &Vec3, m: &Misalignment, u: &Vec3| (Mat3::identity() + Mat3::from_diagonal(scale) + m.matrix()) * u;
        let measured = ImuSample::from_rates(
            0.01,
            0.01,
            sensed(&nominal.gyro_scale, &nominal.gyro_misalignment, &omega) + nominal.gyro_bias_rad_per_s,
            sensed(&nominal.accel_scale, &nominal.accel_misalignment, &f) + nominal.accel_bias_m_per_s2,
        );
        let c = nominal.correct(&measured);
        assert!((c.dtheta_b_rad / 0.01 - omega).norm() < 1e-12);
        assert!((c.dv_b_m_per_s / 0.01 - f).norm() < 1e-12);
    }
}
