//! Measurement models: small types that give the innovation y = z − h(x̂), its Jacobian H with
//! respect to the error state, and the noise covariance R. How to fuse them is
//! [`super::filter::ErrorStateFilter::update`]'s business; when to fuse them is the control
//! layer's ([`super::control`]).
//!
//! | model | z | H (non-zero blocks) | reference |
//! |---|---|---|---|
//! | [`GnssPosition`] | antenna position, NED metres from the predicted antenna | POS: I, ATT: −[(c_nb l)×] | Groves 2013 eq. 14.110 |
//! | [`GnssVelocity`] | antenna velocity v + c_nb(ω_ib_b × l) − ω_ie × c_nb l | VEL: I, ATT: −[(c_nb(ω×l))×] + [ω_ie×][(c_nb l)×], BG: c_nb[l×]S⁻¹, SG: c_nb[l×]S⁻¹diag(ω), MG: c_nb[l×]S⁻¹J(ω) | Groves 2013 eq. 14.111 |
//! | [`ZeroVelocity`] | v = 0 | VEL: I | Groves 2013 §15.3.1 |
//! | [`NonHolonomic`] | body lateral and vertical velocity = 0 | VEL: rows 2–3 of c_bn, ATT: rows 2–3 of c_bn[v×] | Shin 2001 §4.3; Groves 2013 §15.4.1 |
//!
//! l is the lever arm from the IMU to the antenna in the body frame. Every H is checked
//! against numerical differentiation of its h(x) in `eskf::tests`.

use super::state::{Misalignment, Nominal, ATT, BG, MGL, MGU, N, POS, SG, VEL};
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
}

impl GnssPosition {
    /// h(x): the predicted antenna position.
    pub fn predict(&self, x: &Nominal) -> Geodetic {
        x.position_at(&self.lever_b_m)
    }

    /// y, H, R.
    pub fn linearize(&self, x: &Nominal) -> Linearized<3> {
        let mut h = SMatrix::<f64, 3, N>::zeros();
        set(&mut h, 0..3, POS, &Mat3::identity());
        let lever_n = x.nav.q_nb.transform_vector(&self.lever_b_m);
        set(&mut h, 0..3, ATT, &(-skew(&lever_n)));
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
    /// v + c_nb(ω_ib_b × l) − ω_ie_n × (c_nb l).
    pub fn predict(&self, x: &Nominal, omega_ib_b: &Vec3) -> Vec3 {
        let omega_ie_n = LocalEarth::at(x.nav.position.lat_rad, x.nav.position.h_m).omega_ie_n();
        let lever_n = x.nav.q_nb.transform_vector(&self.lever_b_m);
        x.nav.v_eb_n + x.nav.q_nb.transform_vector(&omega_ib_b.cross(&self.lever_b_m)) - omega_ie_n.cross(&lever_n)
    }

    fn jacobian(&self, x: &Nominal, omega_ib_b: &Vec3) -> SMatrix<f64, 3, N> {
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
        h
    }

    /// y, H, R, all three axes.
    pub fn linearize(&self, x: &Nominal, omega_ib_b: &Vec3) -> Linearized<3> {
        Linearized {
            kind: MeasurementKind::GnssVelocity,
            innovation: self.v_n_m_per_s - self.predict(x, omega_ib_b),
            h: self.jacobian(x, omega_ib_b),
            r: Mat3::from_diagonal(&self.sigma_n_m_per_s.component_mul(&self.sigma_n_m_per_s)),
        }
    }

    /// y, H, R, north and east only (receivers that give speed and course).
    pub fn linearize_horizontal(&self, x: &Nominal, omega_ib_b: &Vec3) -> Linearized<2> {
        let full = self.linearize(x, omega_ib_b);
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

/// Non-holonomic constraint: a ground vehicle does not slide sideways or jump; its body
/// lateral and vertical velocities are zero up to `sigma_m_per_s`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NonHolonomic {
    /// σ of the lateral and vertical body velocity (m/s).
    pub sigma_m_per_s: f64,
}

impl NonHolonomic {
    /// h(x): the body-frame velocity c_bn v.
    pub fn predict(x: &Nominal) -> Vec3 {
        x.nav.q_nb.inverse_transform_vector(&x.nav.v_eb_n)
    }

    /// y, H, R (rows: body y, body z).
    pub fn linearize(&self, x: &Nominal) -> Linearized<2> {
        let c_bn = *x.nav.q_nb.to_rotation_matrix().matrix();
        let c_bn = c_bn.transpose();
        let att = c_bn * skew(&x.nav.v_eb_n);
        let mut h = SMatrix::<f64, 2, N>::zeros();
        for (row, body_axis) in [(0, 1), (1, 2)] {
            for k in 0..3 {
                h[(row, VEL.start + k)] = c_bn[(body_axis, k)];
                h[(row, ATT.start + k)] = att[(body_axis, k)];
            }
        }
        let v_b = Self::predict(x);
        Linearized {
            kind: MeasurementKind::NonHolonomic,
            innovation: SVector::<f64, 2>::new(-v_b.y, -v_b.z),
            h,
            r: SMatrix::<f64, 2, 2>::identity() * self.sigma_m_per_s * self.sigma_m_per_s,
        }
    }
}
