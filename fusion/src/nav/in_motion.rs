//! In-motion alignment by velocity matching, for a navigator started on a moving vehicle
//! whose heading comes from the GNSS course (a ground vehicle: no sideslip beyond the
//! configured allowance).
//!
//! Over a window [t₀, t₁] the GNSS velocity change and the IMU's specific force, integrated in
//! the body frame of t₀ with the gyros, satisfy (Wu & Pan 2013, IEEE TAES 49(1), the
//! velocity-based form of optimization-based alignment; Groves 2013 eq. 5.54 integrated, the
//! Coriolis and transport terms of a second-long window left out: 2Ω×v < 2 mm/s² at 10 m/s):
//!
//! α = v(t₁) − v(t₀) − g_n (t₁ − t₀) = C_nb₀ β,   β = ∫ C_b₀b(τ) f_b(τ) dτ.
//!
//! With the yaw at t₀ from the course, roll and pitch at t₀ are the ones that turn β into α
//! (Gauss–Newton on two angles); the attitude now is C_nb₀ C_b₀b(t₁). What is not known stays
//! in the σ: the velocity noise over the window (tilt ≈ √2 σ_v / (g T)), the gyro bias, which
//! is not known in motion (the datasheet's turn-on σ, integrated over the window), and the
//! accelerometer bias (σ_a / g).

use crate::attitude::{exp_rotation_vector, Euler};
use crate::imu::ImuSample;
use crate::{Quat, Vec3};

/// The velocity-matching window (s): a second halves the velocity noise's tilt against half a
/// second and keeps the gyro-bias error it integrates (0.5 °/s × 1 s for a consumer part)
/// near that of the velocity noise (√2 × 0.1 m/s / 9.8 m/s² = 0.8°).
pub const WINDOW_S: f64 = 1.0;

/// The integrals of one window since its first fix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct MotionWindow {
    /// The first fix: time (s), velocity NED (m/s), course (rad) and its σ as a heading,
    /// velocity σ per axis (m/s).
    pub t0_s: f64,
    pub v0_n: Vec3,
    pub course0_rad: f64,
    pub sigma_yaw0_rad: f64,
    pub sigma_v0: f64,
    /// The body's rotation since t₀, C_b₀b.
    pub q_b0b: Quat,
    /// β: the specific force integrated in the body frame of t₀ (m/s).
    pub beta_b0: Vec3,
    /// The IMU time integrated (s).
    pub imu_s: f64,
}

impl MotionWindow {
    /// A window opened by a fix at `t0_s`.
    pub(super) fn new(t0_s: f64, v0_n: Vec3, course0_rad: f64, sigma_yaw0_rad: f64, sigma_v0: f64) -> Self {
        Self { t0_s, v0_n, course0_rad, sigma_yaw0_rad, sigma_v0, q_b0b: Quat::identity(), beta_b0: Vec3::zeros(), imu_s: 0.0 }
    }

    /// One IMU sample: Δv resolved in b₀ at the middle of its interval, then the rotation.
    pub(super) fn push(&mut self, raw: &ImuSample) {
        let mid = self.q_b0b * exp_rotation_vector(&(raw.dtheta_b_rad * 0.5));
        self.beta_b0 += mid.transform_vector(&raw.dv_b_m_per_s);
        self.q_b0b *= exp_rotation_vector(&raw.dtheta_b_rad);
        self.imu_s += raw.dt_s;
    }
}

/// Roll and pitch at t₀ such that C_nb₀ β = α with the yaw given (the 3-2-1 attitude
/// C_nb = R_z(ψ) R_y(θ) R_x(φ)): Gauss–Newton on (φ, θ) from the static levelling of β,
/// with a numerical Jacobian; α and β are a few m/s long, so 1e-7 rad steps are exact to
/// far below the alignment's own σ. `None` if it does not converge.
pub(super) fn tilt_matching(alpha_n: &Vec3, beta_b0: &Vec3, yaw_rad: f64) -> Option<(f64, f64)> {
    let (mut roll, mut pitch) = super::alignment::mean_level(beta_b0);
    let residual = |r: f64, p: f64| Euler { yaw_rad, pitch_rad: p, roll_rad: r }.to_c_nb() * beta_b0 - alpha_n;
    for _ in 0..20 {
        let e = residual(roll, pitch);
        let h = 1e-7;
        let jr = (residual(roll + h, pitch) - e) / h;
        let jp = (residual(roll, pitch + h) - e) / h;
        let j = nalgebra::Matrix3x2::from_columns(&[jr, jp]);
        let step = (j.transpose() * j).try_inverse()? * (j.transpose() * e);
        roll -= step.x;
        pitch -= step.y;
        if step.norm() < 1e-10 {
            break;
        }
    }
    (roll.is_finite() && pitch.is_finite()).then_some((roll, pitch))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Any attitude, any specific-force history: the tilt that maps β onto α = C_nb₀ β is found.
    #[test]
    fn tilt_matching_recovers_roll_and_pitch() {
        for (yaw, pitch, roll) in [(0.3, 0.05, -0.08), (-2.0, -0.2, 0.3), (3.0, 0.0, 0.0)] {
            let c = Euler { yaw_rad: yaw, pitch_rad: pitch, roll_rad: roll }.to_c_nb();
            // One second of a turning, accelerating car: mostly −g, some forward and lateral.
            let beta = Vec3::new(1.2, -0.8, -9.8);
            let alpha = c * beta;
            let (r, p) = tilt_matching(&alpha, &beta, yaw).unwrap();
            assert!((r - roll).abs() < 1e-9 && (p - pitch).abs() < 1e-9, "{r} {p} against {roll} {pitch}");
        }
    }
}
