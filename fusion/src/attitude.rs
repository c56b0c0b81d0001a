//! Attitude representations and the conversions between them: direction-cosine matrix `c_nb`,
//! Hamilton quaternion `q_nb`, the paper's Euler angles yaw ψ / pitch θ / roll γ (3-2-1),
//! rotation vectors (exp/log maps), and Rodrigues–Hamilton parameters.
//!
//! **Euler angles.** `c_nb = R_z(ψ) R_y(θ) R_x(γ)`; ψ ∈ (−π, π], θ ∈ [−π/2, π/2], γ ∈ (−π, π].
//! Groves 2013 eqs. 2.22–2.24; Titterton & Weston 2004 eq. 3.47.
//!
//! **Pitch ±90°.** There yaw and roll rotate about the same axis and only ψ − γ (θ = +90°) or
//! ψ + γ (θ = −90°) is defined. When |cos θ| falls below [`GIMBAL_LOCK_COS`],
//! [`Euler::from_c_nb`] sets γ = 0 and puts the whole rotation about that axis into ψ, so that
//! the returned angles still reproduce the matrix. Nothing else in gins uses Euler angles for
//! computation: they are for people and reports.
//!
//! **Rodrigues–Hamilton parameters** (параметры Родрига–Гамильтона) are, in the Russian
//! literature the paper follows, the four components λ₀…λ₃ of the unit quaternion; here they are
//! nalgebra's `UnitQuaternion` (scalar `w` = λ₀). The paper's rolling-vehicle system (§3) uses
//! the two-parameter special case of a rotation about x_c alone, [`RollParameters`].

use crate::{Mat3, Quat, Vec3};
use nalgebra::Quaternion;

/// Below this |cos θ| (≈ 0.06 mdeg from ±90°) Euler extraction treats the pitch as ±90°.
pub const GIMBAL_LOCK_COS: f64 = 1e-9;

/// Yaw ψ, pitch θ, roll γ (rad), 3-2-1 order.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Euler {
    /// Yaw ψ (rad), about the down axis.
    pub yaw_rad: f64,
    /// Pitch θ (rad), about the once-rotated y axis.
    pub pitch_rad: f64,
    /// Roll γ (rad), about the body x axis.
    pub roll_rad: f64,
}

impl Euler {
    /// From yaw, pitch and roll in degrees.
    pub fn from_deg(yaw_deg: f64, pitch_deg: f64, roll_deg: f64) -> Self {
        Self {
            yaw_rad: yaw_deg.to_radians(),
            pitch_rad: pitch_deg.to_radians(),
            roll_rad: roll_deg.to_radians(),
        }
    }

    /// `c_nb = R_z(ψ) R_y(θ) R_x(γ)`, Groves 2013 eq. 2.22 (transposed to body → nav).
    pub fn to_c_nb(&self) -> Mat3 {
        let (sp, cp) = self.yaw_rad.sin_cos();
        let (st, ct) = self.pitch_rad.sin_cos();
        let (sr, cr) = self.roll_rad.sin_cos();
        Mat3::new(
            ct * cp, -cr * sp + sr * st * cp, sr * sp + cr * st * cp, //
            ct * sp, cr * cp + sr * st * sp, -sr * cp + cr * st * sp, //
            -st, sr * ct, cr * ct,
        )
    }

    /// The quaternion of the same rotation, q = q_z(ψ) ⊗ q_y(θ) ⊗ q_x(γ), Groves 2013 eq. 2.37.
    pub fn to_q_nb(&self) -> Quat {
        let (sp, cp) = (0.5 * self.yaw_rad).sin_cos();
        let (st, ct) = (0.5 * self.pitch_rad).sin_cos();
        let (sr, cr) = (0.5 * self.roll_rad).sin_cos();
        Quat::new_unchecked(Quaternion::new(
            cr * ct * cp + sr * st * sp,
            sr * ct * cp - cr * st * sp,
            cr * st * cp + sr * ct * sp,
            cr * ct * sp - sr * st * cp,
        ))
    }

    /// Euler angles of a body → nav matrix, Groves 2013 eq. 2.23, with the θ = ±90° rule of the
    /// module docs.
    pub fn from_c_nb(c: &Mat3) -> Self {
        let horizontal = (c[(2, 1)] * c[(2, 1)] + c[(2, 2)] * c[(2, 2)]).sqrt();
        let pitch_rad = (-c[(2, 0)]).atan2(horizontal);
        if horizontal < GIMBAL_LOCK_COS {
            // c12 = sin(γ − ψ), c22 = cos(γ − ψ) at +90°; −sin(ψ + γ), cos(ψ + γ) at −90°.
            return Self { yaw_rad: (-c[(0, 1)]).atan2(c[(1, 1)]), pitch_rad, roll_rad: 0.0 };
        }
        Self {
            yaw_rad: c[(1, 0)].atan2(c[(0, 0)]),
            pitch_rad,
            roll_rad: c[(2, 1)].atan2(c[(2, 2)]),
        }
    }

    /// Euler angles of a body → nav quaternion.
    pub fn from_q_nb(q: &Quat) -> Self {
        Self::from_c_nb(&q.to_rotation_matrix().into_inner())
    }
}

/// Roll and pitch (rad) of a body whose specific force, or a sum of its increments, is `f_b`
/// at rest, where f_b is −g resolved in b: roll = atan2(−f_y, −f_z), pitch =
/// atan2(f_x, √(f_y² + f_z²)) (Groves 2013 eq. 5.101, static levelling).
pub fn level_from_specific_force(f_b: &Vec3) -> (f64, f64) {
    let roll = (-f_b.y).atan2(-f_b.z);
    let pitch = f_b.x.atan2((f_b.y * f_b.y + f_b.z * f_b.z).sqrt());
    (roll, pitch)
}

/// An angle into (−π, π] (rad).
pub fn wrap_angle(a: f64) -> f64 {
    let w = a.rem_euclid(std::f64::consts::TAU);
    if w > std::f64::consts::PI {
        w - std::f64::consts::TAU
    } else {
        w
    }
}

/// The skew-symmetric (cross-product) matrix `[v×]`, so that `[v×] w = v × w`.
pub fn skew(v: &Vec3) -> Mat3 {
    Mat3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// The quaternion of a rotation vector φ (exp map): q = (cos(|φ|/2), sin(|φ|/2) φ/|φ|).
/// Below |φ| = 0.05 rad the Taylor series to |φ|⁶ is used: its first omitted terms,
/// |φ|⁸/10 321 920 and |φ|⁸/185 794 560, are below 4·10⁻¹⁸ there, so it is exact to f64
/// rounding and spares the trigonometry on the hot path (one IMU increment is far below
/// 0.05 rad). Savage 1998 Part 1 eq. 19; Groves 2013 eq. 2.40.
pub fn exp_rotation_vector(phi: &Vec3) -> Quat {
    let angle2 = phi.norm_squared();
    let (w, s) = if angle2 < 2.5e-3 {
        let a4 = angle2 * angle2;
        (
            1.0 - angle2 / 8.0 + a4 / 384.0 - a4 * angle2 / 46_080.0,
            0.5 - angle2 / 48.0 + a4 / 3840.0 - a4 * angle2 / 645_120.0,
        )
    } else {
        let angle = angle2.sqrt();
        let (sin_half, cos_half) = (0.5 * angle).sin_cos();
        (cos_half, sin_half / angle)
    };
    Quat::new_unchecked(Quaternion::new(w, s * phi.x, s * phi.y, s * phi.z))
}

/// The right Jacobian of SO(3) at φ: exp(φ + δ) ≈ exp(φ) exp(J_r(φ) δ), with
/// J_r = I − (1 − cos θ)/θ² [φ×] + (θ − sin θ)/θ³ [φ×]² (θ = |φ|); below θ = 1e-4 its series to
/// second order, I − ½[φ×] + ⅙[φ×]² (Solà 2017 eq. 143; Barfoot 2017 eq. 7.77a).
pub fn right_jacobian(phi: &Vec3) -> Mat3 {
    let theta = phi.norm();
    let k = skew(phi);
    let (a, b) = if theta < 1e-4 { (0.5, 1.0 / 6.0) } else { ((1.0 - theta.cos()) / (theta * theta), (theta - theta.sin()) / theta.powi(3)) };
    Mat3::identity() - k * a + k * k * b
}

/// The rotation vector of a quaternion (log map), with |φ| ∈ [0, π]; inverse of
/// [`exp_rotation_vector`].
pub fn log_rotation_vector(q: &Quat) -> Vec3 {
    // q and −q are the same rotation: take the representative with w ≥ 0, so |φ| ≤ π.
    let (w, v) = if q.w < 0.0 { (-q.w, -q.imag()) } else { (q.w, q.imag()) };
    let sin_half = v.norm();
    if sin_half < 1e-8 {
        // angle ≈ 2 sin_half: φ = v (2 + sin²/3 …)/w to third order.
        return v * (2.0 / w) * (1.0 - sin_half * sin_half / (3.0 * w * w));
    }
    let angle = 2.0 * sin_half.atan2(w);
    v * (angle / sin_half)
}

/// The two Rodrigues–Hamilton parameters of a rotation by roll γ about x_c alone
/// (paper §3): p0 = cos(γ/2), p1 = sin(γ/2). They give sin γ and cos γ without computing γ.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RollParameters {
    /// p0 = cos(γ/2).
    pub p0: f64,
    /// p1 = sin(γ/2).
    pub p1: f64,
}

impl RollParameters {
    /// The parameters of a roll angle γ (rad).
    pub fn from_roll(roll_rad: f64) -> Self {
        let (p1, p0) = (0.5 * roll_rad).sin_cos();
        Self { p0, p1 }
    }

    /// Advance by a roll increment Δγ (rad) over one step: the exact solution of the paper's
    /// eq. 5 (2ṗ0 = −γ̇ p1, 2ṗ1 = γ̇ p0) for γ̇ constant over the step, a rotation of (p0, p1) by
    /// Δγ/2. Renormalizes, so p0² + p1² = 1 holds to rounding over any number of steps.
    pub fn advance(&mut self, delta_roll_rad: f64) {
        let (s, c) = (0.5 * delta_roll_rad).sin_cos();
        let (p0, p1) = (c * self.p0 - s * self.p1, s * self.p0 + c * self.p1);
        let norm = (p0 * p0 + p1 * p1).sqrt();
        self.p0 = p0 / norm;
        self.p1 = p1 / norm;
    }

    /// cos γ = 2p0² − 1 (paper eq. 6).
    pub fn cos_roll(&self) -> f64 {
        2.0 * self.p0 * self.p0 - 1.0
    }

    /// sin γ = 2 p0 p1 (paper eq. 6).
    pub fn sin_roll(&self) -> f64 {
        2.0 * self.p0 * self.p1
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::PI;

    fn angle_between(a: &Quat, b: &Quat) -> f64 {
        log_rotation_vector(&(a.inverse() * b)).norm()
    }

    #[test]
    fn yaw_90_turns_forward_into_east() {
        let c = Euler::from_deg(90.0, 0.0, 0.0).to_c_nb();
        let v_n = c * Vec3::new(1.0, 0.0, 0.0);
        assert!((v_n - Vec3::new(0.0, 1.0, 0.0)).norm() < 1e-15);
        // Positive pitch raises the nose: forward points up (−down).
        let c = Euler::from_deg(0.0, 30.0, 0.0).to_c_nb();
        assert!((c * Vec3::x()).z < -0.49);
        // Positive roll lowers the right wing: right points down.
        let c = Euler::from_deg(0.0, 0.0, 30.0).to_c_nb();
        assert!((c * Vec3::y()).z > 0.49);
    }

    #[test]
    fn pitch_at_plus_and_minus_90_keeps_the_rotation() {
        for pitch in [90.0, -90.0] {
            let e = Euler::from_deg(40.0, pitch, 25.0);
            let c = e.to_c_nb();
            let back = Euler::from_c_nb(&c);
            assert_eq!(back.roll_rad, 0.0, "roll is set to zero at the singularity");
            assert!((back.pitch_rad - e.pitch_rad).abs() < 1e-7);
            assert!((back.to_c_nb() - c).norm() < 1e-7, "the matrix is reproduced at {pitch}°");
            // Only ψ − γ (θ = +90°) or ψ + γ (θ = −90°) is defined.
            let expected_yaw = if pitch > 0.0 { 40.0 - 25.0 } else { 40.0 + 25.0 };
            assert!((back.yaw_rad.to_degrees() - expected_yaw).abs() < 1e-6);
        }
    }

    #[test]
    fn rotation_vector_small_and_large() {
        let phi = Vec3::new(1e-9, -2e-9, 3e-10);
        assert!((log_rotation_vector(&exp_rotation_vector(&phi)) - phi).norm() < 1e-24);
        // Both sides of the series threshold agree with the closed form.
        for angle in [0.049_999, 0.050_001, 0.02, 1e-3] {
            let phi = Vec3::new(angle * 0.6, -angle * 0.8, 0.0);
            let (s, c) = (0.5 * angle).sin_cos();
            let q = exp_rotation_vector(&phi);
            assert!((q.w - c).abs() < 2e-16 && (q.i - s * 0.6).abs() < 2e-16, "{angle}");
        }
        let phi = Vec3::new(0.0, 0.0, PI - 1e-9);
        assert!((log_rotation_vector(&exp_rotation_vector(&phi)) - phi).norm() < 1e-8);
        // Agrees with nalgebra's own axis-angle construction.
        let phi = Vec3::new(0.3, -1.2, 0.7);
        assert!(angle_between(&exp_rotation_vector(&phi), &Quat::from_scaled_axis(phi)) < 1e-15);
    }

    #[test]
    fn roll_parameters_stay_normalized_and_track_roll() {
        let mut p = RollParameters::from_roll(0.3);
        let step = 0.0123;
        for _ in 0..1_000_000 {
            p.advance(step);
        }
        let roll: f64 = 0.3 + 1_000_000.0 * step;
        assert!((p.p0 * p.p0 + p.p1 * p.p1 - 1.0).abs() < 1e-12);
        assert!((p.cos_roll() - roll.cos()).abs() < 1e-8);
        assert!((p.sin_roll() - roll.sin()).abs() < 1e-8);
    }

    proptest! {
        #[test]
        fn euler_dcm_quaternion_round_trips(
            yaw in -179.9f64..180.0, pitch in -89.9f64..89.9, roll in -179.9f64..180.0,
        ) {
            let e = Euler::from_deg(yaw, pitch, roll);
            let c = e.to_c_nb();
            let q = e.to_q_nb();
            // Quaternion and matrix describe the same rotation.
            prop_assert!((q.to_rotation_matrix().into_inner() - c).norm() < 1e-12);
            // And nalgebra's roll-pitch-yaw constructor agrees (independent oracle).
            let oracle = Quat::from_euler_angles(e.roll_rad, e.pitch_rad, e.yaw_rad);
            prop_assert!(angle_between(&q, &oracle) < 1e-12);
            let back = Euler::from_c_nb(&c);
            prop_assert!((back.yaw_rad - e.yaw_rad).abs() < 1e-9);
            prop_assert!((back.pitch_rad - e.pitch_rad).abs() < 1e-9);
            prop_assert!((back.roll_rad - e.roll_rad).abs() < 1e-9);
            let from_q = Euler::from_q_nb(&q);
            prop_assert!((from_q.yaw_rad - e.yaw_rad).abs() < 1e-9);
        }

        #[test]
        fn rotation_vector_round_trip(x in -1.8f64..1.8, y in -1.8f64..1.8, z in -1.8f64..1.8) {
            let phi = Vec3::new(x, y, z);
            prop_assume!(phi.norm() < PI - 1e-6);
            let q = exp_rotation_vector(&phi);
            prop_assert!((q.norm() - 1.0).abs() < 1e-15);
            prop_assert!((log_rotation_vector(&q) - phi).norm() < 1e-12);
        }
    }
}
