//! Measurement models: small types that give the innovation y = z − h(x̂), its Jacobian H with
//! respect to the error state, and the noise covariance R. How to fuse them is
//! [`super::filter::ErrorStateFilter::update`]'s business; when to fuse them is the control
//! layer's ([`super::control`]).
//!
//! | model | z | H (non-zero blocks) | reference |
//! |---|---|---|---|
//! | [`GnssPosition`] | antenna position + wander b_r, at t − τ: NED metres from the predicted one | POS: I, ATT: −[(c_nb l)×], VEL: −τ I, GB: I, DT: −v + a_n τ | Groves 2013 eq. 14.110 |
//! | [`GnssVelocity`] | antenna velocity v + c_nb(ω_ib_b × l) − ω_ie × c_nb l, at t − τ | VEL: I, ATT: −[(c_nb(ω×l))×] + [ω_ie×][(c_nb l)×], BG: c_nb[l×]S⁻¹, SG: c_nb[l×]S⁻¹diag(ω), MG: c_nb[l×]S⁻¹J(ω), DT: −a_n | Groves 2013 eq. 14.111 |
//! | [`ZeroVelocity`] | v = 0 | VEL: I | Groves 2013 §15.3.1 |
//! | [`NonHolonomic`] | lateral and vertical velocity of the point l_v, in the constraint's axes, = 0: c_vb(c_bn v + ω × l_v), c_bv = ĉ_bv exp([μ_d×]) | VEL: c_vb c_bn, ATT: c_vb c_bn[v×], MNT: [v_v×] R(μ_d)ᵀ, MDY: [v_v×] J_r(μ_d), NHL: c_vb[ω×], BG, SG, MG: c_vb[l_v×]S⁻¹(…) (rows y, z) | Shin 2001 §4.3; Groves 2013 §15.4.1 |
//!
//! l is the lever arm from the IMU to the antenna in the body frame, l_v the constraint's
//! point, c_vb the mounting ([`super::state::Installation`]). A fix stamped t is valid at
//! t − τ: the antenna was at p(t) − v τ + a_n τ²/2, moving at v(t) − a_n τ (Li & Mourikis
//! 2014 for a camera, there to first order; the second-order term is 4 cm at 0.2 s in a 2 m/s²
//! turn, the RTK fix's own σ; the antenna's own rotation ω × l is left out of v, under a
//! millimetre at 0.1 s). Every H is checked against numerical differentiation of its h(x) in
//! `eskf::tests`.

use super::state::{Misalignment, Nominal, ATT, BG, DT, GB, MDY, MGL, MGU, MNT, N, NHL, POS, SG, VEL};
use crate::attitude::skew;
use crate::earth::{curvilinear_difference_n, Geodetic, LocalEarth};
use crate::{Mat3, Vec3};
use nalgebra::{SMatrix, SVector};
use std::ops::Range;

/// Which kind of measurement an update was (for diagnostics).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MeasurementKind {
    /// GNSS antenna position.
    GnssPosition,
    /// GNSS antenna velocity.
    GnssVelocity,
    /// Zero-velocity update.
    ZeroVelocity,
    /// Non-holonomic constraint.
    NonHolonomic,
    /// A yaw found apart from the filter (a velocity-matching window).
    Heading,
}

/// A linearized measurement of dimension M.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Linearized<const M: usize> {
    /// What it is.
    pub kind: MeasurementKind,
    /// y = z − h(x̂).
    pub innovation: SVector<f64, M>,
    /// ∂h/∂δx.
    pub h: SMatrix<f64, M, N>,
    /// Measurement noise covariance.
    pub r: SMatrix<f64, M, M>,
}

fn set<const M: usize>(h: &mut SMatrix<f64, M, N>, rows: Range<usize>, cols: Range<usize>, b: &Mat3) {
    for (i, r) in rows.enumerate() {
        for (j, c) in cols.clone().enumerate() {
            h[(r, c)] = b[(i, j)];
        }
    }
}

/// A GNSS position fix at the antenna.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GnssPosition {
    /// Measured antenna position.
    pub position: Geodetic,
    /// σ per NED axis (m).
    pub sigma_n_m: Vec3,
    /// IMU → antenna, body frame (m).
    pub lever_b_m: Vec3,
    /// The vehicle's acceleration (NED, m/s²), for the time tag's second-order term.
    pub accel_n_m_per_s2: Vec3,
}

impl GnssPosition {
    /// h(x): the predicted fix, the antenna's position plus the wander, at t − τ.
    pub fn predict(&self, x: &Nominal) -> Geodetic {
        let i = &x.installation;
        let tau = i.gnss_time_offset_s;
        crate::earth::displaced(&x.position_at(&self.lever_b_m), &(i.gnss_bias_n_m - x.nav.v_eb_n * tau + self.accel_n_m_per_s2 * (0.5 * tau * tau)))
    }

    /// y, H, R.
    pub fn linearize(&self, x: &Nominal) -> Linearized<3> {
        let mut h = SMatrix::<f64, 3, N>::zeros();
        set(&mut h, 0..3, POS, &Mat3::identity());
        let lever_n = x.nav.q_nb.transform_vector(&self.lever_b_m);
        set(&mut h, 0..3, ATT, &(-skew(&lever_n)));
        set(&mut h, 0..3, GB, &Mat3::identity());
        // ∂(−v τ + a τ²/2)/∂δv = −τ I, ∂/∂δτ = −v + a τ.
        let tau = x.installation.gnss_time_offset_s;
        set(&mut h, 0..3, VEL, &(-Mat3::identity() * tau));
        for k in 0..3 {
            h[(k, DT.start)] = -x.nav.v_eb_n[k] + self.accel_n_m_per_s2[k] * tau;
        }
        Linearized {
            kind: MeasurementKind::GnssPosition,
            innovation: curvilinear_difference_n(&self.position, &self.predict(x)),
            h,
            r: Mat3::from_diagonal(&self.sigma_n_m.component_mul(&self.sigma_n_m)),
        }
    }
}

/// A GNSS velocity at the antenna (all three axes, or the horizontal two).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GnssVelocity {
    /// Measured antenna velocity, NED (m/s).
    pub v_n_m_per_s: Vec3,
    /// σ per NED axis (m/s).
    pub sigma_n_m_per_s: Vec3,
    /// IMU → antenna, body frame (m).
    pub lever_b_m: Vec3,
}

impl GnssVelocity {
    /// h(x): v + c_nb (ω_eb_b × l) with ω_eb_b = ω_ib_b − c_bn ω_ie_n, i.e.
    /// v + c_nb(ω_ib_b × l) − ω_ie_n × (c_nb l), at t − τ: less a_n τ (`a_n` the vehicle's
    /// acceleration, NED m/s²).
    pub fn predict(&self, x: &Nominal, omega_ib_b: &Vec3, a_n: &Vec3) -> Vec3 {
        let omega_ie_n = LocalEarth::at(x.nav.position.lat_rad, x.nav.position.h_m).omega_ie_n();
        let lever_n = x.nav.q_nb.transform_vector(&self.lever_b_m);
        x.nav.v_eb_n + x.nav.q_nb.transform_vector(&omega_ib_b.cross(&self.lever_b_m)) - omega_ie_n.cross(&lever_n) - a_n * x.installation.gnss_time_offset_s
    }

    fn jacobian(&self, x: &Nominal, omega_ib_b: &Vec3, a_n: &Vec3) -> SMatrix<f64, 3, N> {
        let c = *x.nav.q_nb.to_rotation_matrix().matrix();
        let omega_ie_n = LocalEarth::at(x.nav.position.lat_rad, x.nav.position.h_m).omega_ie_n();
        let rotating_lever_n = c * omega_ib_b.cross(&self.lever_b_m);
        let lever_n = c * self.lever_b_m;
        let mut h = SMatrix::<f64, 3, N>::zeros();
        set(&mut h, 0..3, VEL, &Mat3::identity());
        set(&mut h, 0..3, ATT, &(-skew(&rotating_lever_n) + skew(&omega_ie_n) * skew(&lever_n)));
        // ω = S⁻¹ (raw − b): ∂ω/∂b = −S⁻¹, ∂ω/∂s = −S⁻¹ diag(ω), ∂ω/∂m = −S⁻¹ J(ω).
        let d = c * skew(&self.lever_b_m) * x.gyro_sensing_inverse();
        let (j_u, j_l) = Misalignment::jacobians(omega_ib_b);
        set(&mut h, 0..3, BG, &d);
        set(&mut h, 0..3, SG, &(d * Mat3::from_diagonal(omega_ib_b)));
        set(&mut h, 0..3, MGU, &(d * j_u));
        set(&mut h, 0..3, MGL, &(d * j_l));
        for k in 0..3 {
            h[(k, DT.start)] = -a_n[k];
        }
        h
    }

    /// y, H, R, all three axes.
    pub fn linearize(&self, x: &Nominal, omega_ib_b: &Vec3, a_n: &Vec3) -> Linearized<3> {
        Linearized {
            kind: MeasurementKind::GnssVelocity,
            innovation: self.v_n_m_per_s - self.predict(x, omega_ib_b, a_n),
            h: self.jacobian(x, omega_ib_b, a_n),
            r: Mat3::from_diagonal(&self.sigma_n_m_per_s.component_mul(&self.sigma_n_m_per_s)),
        }
    }

    /// y, H, R, north and east only (receivers that give speed and course).
    pub fn linearize_horizontal(&self, x: &Nominal, omega_ib_b: &Vec3, a_n: &Vec3) -> Linearized<2> {
        let full = self.linearize(x, omega_ib_b, a_n);
        Linearized {
            kind: MeasurementKind::GnssVelocity,
            innovation: full.innovation.fixed_rows::<2>(0).into_owned(),
            h: full.h.fixed_rows::<2>(0).into_owned(),
            r: full.r.fixed_view::<2, 2>(0, 0).into_owned(),
        }
    }
}

/// Zero-velocity update: the vehicle is known to be at rest.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ZeroVelocity {
    /// σ of the zero velocity per axis (m/s): how still "at rest" is.
    pub sigma_m_per_s: f64,
}

impl ZeroVelocity {
    /// y, H, R.
    pub fn linearize(&self, x: &Nominal) -> Linearized<3> {
        let mut h = SMatrix::<f64, 3, N>::zeros();
        set(&mut h, 0..3, VEL, &Mat3::identity());
        Linearized {
            kind: MeasurementKind::ZeroVelocity,
            innovation: -x.nav.v_eb_n,
            h,
            r: Mat3::identity() * self.sigma_m_per_s * self.sigma_m_per_s,
        }
    }
}

/// Non-holonomic constraint: a ground vehicle does not slide sideways or jump; the lateral
/// and vertical velocity of its point that does not slip (the rear axle's middle), in the
/// vehicle's axes, is zero up to `sigma_m_per_s`. The point and the vehicle's axes (the
/// mounting and the body's motion on its wheels) are the installation's estimates
/// ([`super::state::Installation`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NonHolonomic {
    /// σ of the lateral and vertical velocity (m/s): the vehicle's own (tyre slip, suspension).
    pub sigma_m_per_s: f64,
}

impl NonHolonomic {
    /// h(x): the point's velocity in the vehicle's axes, c_vb (c_bn v + ω_ib_b × l_v) (the
    /// Earth rate's share of ω × l_v is below 0.1 mm/s).
    pub fn predict(x: &Nominal, omega_ib_b: &Vec3) -> Vec3 {
        let v_b = x.nav.q_nb.inverse_transform_vector(&x.nav.v_eb_n) + omega_ib_b.cross(&x.installation.nhc_point_b_m);
        x.q_b_constraint().inverse_transform_vector(&v_b)
    }

    /// y, H, R (rows: vehicle y, vehicle z). With the mounting's error on the right,
    /// ĉ_bv exp([δμ×]) exp([μ_d×]) = ĉ_bv exp([μ_d×]) exp([R(μ_d)ᵀ δμ ×]), and the motion's
    /// additive, exp([(μ_d + δμ_d)×]) ≈ exp([μ_d×]) exp([J_r δμ_d ×]) ([`crate::attitude::right_jacobian`]),
    /// so ∂v_v/∂δμ = [v_v×] R(μ_d)ᵀ and ∂v_v/∂δμ_d = [v_v×] J_r(μ_d); ω = S⁻¹(raw − b) enters
    /// through ω × l_v as in [`GnssVelocity`].
    pub fn linearize(&self, x: &Nominal, omega_ib_b: &Vec3) -> Linearized<2> {
        let c_bn = x.nav.q_nb.to_rotation_matrix().matrix().transpose();
        let c_vb = x.q_b_constraint().to_rotation_matrix().matrix().transpose();
        let motion = x.installation.motion_rad;
        let r_motion = crate::attitude::exp_rotation_vector(&motion).to_rotation_matrix().into_inner();
        let l = x.installation.nhc_point_b_m;
        let v_v = Self::predict(x, omega_ib_b);
        let d = c_vb * skew(&l) * x.gyro_sensing_inverse();
        let (j_u, j_l) = Misalignment::jacobians(omega_ib_b);
        let blocks = [
            (VEL, c_vb * c_bn),
            (ATT, c_vb * c_bn * skew(&x.nav.v_eb_n)),
            (MNT, skew(&v_v) * r_motion.transpose()),
            (MDY, skew(&v_v) * crate::attitude::right_jacobian(&motion)),
            (NHL, c_vb * skew(omega_ib_b)),
            (BG, d),
            (SG, d * Mat3::from_diagonal(omega_ib_b)),
            (MGU, d * j_u),
            (MGL, d * j_l),
        ];
        let mut h = SMatrix::<f64, 2, N>::zeros();
        for (b, m) in blocks {
            for (row, axis) in [(0, 1), (1, 2)] {
                for k in 0..3 {
                    h[(row, b.start + k)] = m[(axis, k)];
                }
            }
        }
        Linearized {
            kind: MeasurementKind::NonHolonomic,
            innovation: SVector::<f64, 2>::new(-v_v.y, -v_v.z),
            h,
            r: SMatrix::<f64, 2, 2>::identity() * self.sigma_m_per_s * self.sigma_m_per_s,
        }
    }
}
