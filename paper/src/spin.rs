//! A rolling vehicle for the paper's §3 (see [`crate::rolling`] for its frames): roll rate
//! swept between two values, slow sinusoidal yaw and pitch rates, exact gyro increments, and a
//! conventional orthogonal three-gyro attitude integration to compare with.
//!
//! Truth (all analytic):
//! - γ̇(t) = 2π (r0 + (r1 − r0) t/T), γ(t) = γ0 + 2π (r0 t + (r1 − r0) t²/(2T));
//! - ψ̇(t) = A_ψ cos(2πt/P_ψ), ψ(t) = ψ0 + A_ψ P_ψ/(2π) sin(2πt/P_ψ);
//! - θ̇(t) = A_θ sin(2πt/P_θ), θ(t) = θ0 + A_θ P_θ/(2π) (1 − cos(2πt/P_θ)).
//!
//! Body rates follow eq. (1); exact increments over each sample are the integrals of the gyro
//! rates, by composite Simpson's rule on 8 panels (error ~ (dt/8)⁴·max|ω⁗|, negligible against
//! every effect measured here).

use crate::rolling::{body_rates, skewed_gyro_rates};
use gins_fusion::{Quat, Vec3};
use serde::Deserialize;
use std::f64::consts::PI;

/// The spin scenario (`config/scenarios/spin.toml`).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SpinScenario {
    /// Name.
    pub name: String,
    /// What it is.
    #[serde(default)]
    pub description: String,
    /// Length (s).
    pub duration_s: f64,
    /// Gyro sample rate (Hz).
    pub rate_hz: f64,
    /// Skew ε of gyros A and B from the normal axis toward the roll axis (deg).
    pub skew_deg: f64,
    /// Catalog IMU whose gyro model the three gyros (A, B, or the orthogonal triad) follow.
    pub sensor: String,
    /// Gyro range override (deg/s), e.g. 1000 for a ±1000 °/s part.
    pub gyro_range_deg_per_s: Option<f64>,
    /// Gyro scale-factor error override (ppm, 1σ): what is left after a turntable calibration.
    #[serde(default)]
    pub gyro_scale_factor_ppm: Option<f64>,
    /// Gyro axis misalignment override (mrad, 1σ), after calibration.
    #[serde(default)]
    pub gyro_misalignment_mrad: Option<f64>,
    /// Gyro nonlinearity override (% of full scale).
    #[serde(default)]
    pub gyro_nonlinearity_percent_fs: Option<f64>,
    /// Gyro output filter bandwidth override (Hz); the sensor's filter must pass the roll
    /// frequency with little lag, since its delay acts on the demodulation like a roll error.
    #[serde(default)]
    pub gyro_bandwidth_hz: Option<f64>,
    /// Roll rate at the start and at the end (rev/s), swept linearly.
    pub roll_rate_rev_per_s: [f64; 2],
    /// Initial roll γ0 (deg).
    #[serde(default)]
    pub initial_roll_deg: f64,
    /// Initial yaw ψ0 (deg).
    #[serde(default)]
    pub initial_yaw_deg: f64,
    /// Initial pitch θ0 (deg).
    #[serde(default)]
    pub initial_pitch_deg: f64,
    /// Yaw-rate amplitude A_ψ (deg/s).
    pub yaw_rate_amplitude_deg_per_s: f64,
    /// Its period P_ψ (s).
    pub yaw_period_s: f64,
    /// Pitch-rate amplitude A_θ (deg/s).
    pub pitch_rate_amplitude_deg_per_s: f64,
    /// Its period P_θ (s).
    pub pitch_period_s: f64,
    /// Seconds at rest before launch used to calibrate the gyro biases (paper §2.2); 0: none.
    #[serde(default)]
    pub calibration_s: f64,
}

/// Truth at one instant (rad, rad/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpinTruth {
    /// Time (s).
    pub t_s: f64,
    /// ψ, θ, γ.
    pub yaw_rad: f64,
    /// θ.
    pub pitch_rad: f64,
    /// γ.
    pub roll_rad: f64,
    /// ψ̇.
    pub yaw_rate: f64,
    /// θ̇.
    pub pitch_rate: f64,
    /// γ̇.
    pub roll_rate: f64,
    /// ψ̈ (for the filter-delay error term).
    pub yaw_accel: f64,
    /// θ̈.
    pub pitch_accel: f64,
}

impl SpinScenario {
    /// Check the values.
    pub fn validate(&self) -> Result<(), String> {
        let positive = [("duration_s", self.duration_s), ("rate_hz", self.rate_hz), ("yaw_period_s", self.yaw_period_s), ("pitch_period_s", self.pitch_period_s)];
        for (k, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("{k} = {v}: must be > 0"));
            }
        }
        if !(self.skew_deg > 0.0 && self.skew_deg < 90.0) {
            return Err(format!("skew_deg = {}: must be in (0, 90)", self.skew_deg));
        }
        if self.roll_rate_rev_per_s.iter().any(|r| !r.is_finite() || *r <= 0.0) {
            return Err("roll_rate_rev_per_s: both must be > 0".into());
        }
        if !self.calibration_s.is_finite() || self.calibration_s < 0.0 {
            return Err("calibration_s must be ≥ 0".into());
        }
        Ok(())
    }

    /// Truth at `t_s`.
    pub fn truth(&self, t_s: f64) -> SpinTruth {
        let [r0, r1] = self.roll_rate_rev_per_s;
        let big_t = self.duration_s;
        let (ay, py) = (self.yaw_rate_amplitude_deg_per_s.to_radians(), self.yaw_period_s);
        let (ap, pp) = (self.pitch_rate_amplitude_deg_per_s.to_radians(), self.pitch_period_s);
        let (wy, wp) = (2.0 * PI / py, 2.0 * PI / pp);
        SpinTruth {
            t_s,
            yaw_rad: self.initial_yaw_deg.to_radians() + ay / wy * (wy * t_s).sin(),
            pitch_rad: self.initial_pitch_deg.to_radians() + ap / wp * (1.0 - (wp * t_s).cos()),
            roll_rad: self.initial_roll_deg.to_radians() + 2.0 * PI * (r0 * t_s + (r1 - r0) * t_s * t_s / (2.0 * big_t)),
            yaw_rate: ay * (wy * t_s).cos(),
            pitch_rate: ap * (wp * t_s).sin(),
            roll_rate: 2.0 * PI * (r0 + (r1 - r0) * t_s / big_t),
            yaw_accel: -ay * wy * (wy * t_s).sin(),
            pitch_accel: ap * wp * (wp * t_s).cos(),
        }
    }

    /// Body rates ω_c at `t_s`, eq. (1).
    pub fn body_rates(&self, t_s: f64) -> [f64; 3] {
        let s = self.truth(t_s);
        body_rates(s.pitch_rad, s.roll_rad, s.yaw_rate, s.pitch_rate, s.roll_rate)
    }

    /// Exact increments over (t0, t0 + dt] of the body rates (Δθ_x, Δθ_y, Δθ_z) and of gyros A
    /// and B (rad).
    pub fn increments(&self, t0_s: f64, dt_s: f64) -> ([f64; 3], (f64, f64)) {
        const PANELS: usize = 8;
        let h = dt_s / PANELS as f64;
        let skew = self.skew_deg.to_radians();
        let mut body = [0.0; 3];
        let mut ab = (0.0, 0.0);
        for i in 0..=PANELS {
            let weight = if i == 0 || i == PANELS { 1.0 } else if i % 2 == 1 { 4.0 } else { 2.0 } * h / 3.0;
            let w = self.body_rates(t0_s + i as f64 * h);
            let (a, b) = skewed_gyro_rates(w, skew);
            for k in 0..3 {
                body[k] += weight * w[k];
            }
            ab.0 += weight * a;
            ab.1 += weight * b;
        }
        (body, ab)
    }
}

/// A conventional attitude system: three orthogonal gyros on the body axes, the attitude
/// integrated as a quaternion (one rotation-vector step per sample, Savage 1998 eq. 7.2.2.1-5),
/// ψ, θ, γ read back in the paper's convention.
#[derive(Debug, Clone)]
pub struct OrthogonalAttitude {
    /// Body → reference (y up) rotation.
    q_gb: Quat,
}

/// Passive rotation matrices of the paper's sequence (module docs of [`crate::rolling`]).
fn c_bg(yaw: f64, pitch: f64, roll: f64) -> gins_fusion::Mat3 {
    let (sy, cy) = yaw.sin_cos();
    let (sp, cp) = pitch.sin_cos();
    let (sr, cr) = roll.sin_cos();
    let a_y = gins_fusion::Mat3::new(cy, 0.0, -sy, 0.0, 1.0, 0.0, sy, 0.0, cy);
    let a_z = gins_fusion::Mat3::new(cp, sp, 0.0, -sp, cp, 0.0, 0.0, 0.0, 1.0);
    let a_x = gins_fusion::Mat3::new(1.0, 0.0, 0.0, 0.0, cr, sr, 0.0, -sr, cr);
    a_x * a_z * a_y
}

/// ψ, θ, γ of a reference → body matrix: row 0 is (cos θ cos ψ, sin θ, −cos θ sin ψ) and
/// column 1 is (sin θ, cos θ cos γ, −cos θ sin γ).
fn angles(c: &gins_fusion::Mat3) -> (f64, f64, f64) {
    let pitch = c[(0, 1)].clamp(-1.0, 1.0).asin();
    let yaw = (-c[(0, 2)]).atan2(c[(0, 0)]);
    let roll = (-c[(2, 1)]).atan2(c[(1, 1)]);
    (yaw, pitch, roll)
}

impl OrthogonalAttitude {
    /// Start at ψ0, θ0, γ0.
    pub fn new(yaw: f64, pitch: f64, roll: f64) -> Self {
        let c_gb = c_bg(yaw, pitch, roll).transpose();
        Self { q_gb: Quat::from_rotation_matrix(&nalgebra::Rotation3::from_matrix_unchecked(c_gb)) }
    }

    /// Advance by the measured body increment Δθ (rad).
    pub fn push(&mut self, dtheta_b_rad: &Vec3) {
        self.q_gb *= gins_fusion::attitude::exp_rotation_vector(dtheta_b_rad);
    }

    /// ψ, θ, γ now.
    pub fn angles(&self) -> (f64, f64, f64) {
        angles(&self.q_gb.to_rotation_matrix().matrix().transpose())
    }

    /// ψ̇ and θ̇ from measured body rates and the system's own attitude (eq. (1) inverted):
    /// θ̇ = ω_y sin γ + ω_z cos γ, ψ̇ = (ω_y cos γ − ω_z sin γ)/cos θ.
    pub fn euler_rates(&self, omega_b: &Vec3) -> (f64, f64) {
        let (_, pitch, roll) = self.angles();
        let (sr, cr) = roll.sin_cos();
        (((omega_b.y * cr - omega_b.z * sr) / pitch.cos()), omega_b.y * sr + omega_b.z * cr)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scenario() -> SpinScenario {
        SpinScenario {
            name: "t".into(),
            description: String::new(),
            duration_s: 4.0,
            rate_hz: 2000.0,
            skew_deg: 5.0,
            sensor: "ideal".into(),
            gyro_range_deg_per_s: None,
            gyro_scale_factor_ppm: None,
            gyro_misalignment_mrad: None,
            gyro_nonlinearity_percent_fs: None,
            gyro_bandwidth_hz: None,
            roll_rate_rev_per_s: [5.0, 20.0],
            initial_roll_deg: 30.0,
            initial_yaw_deg: 10.0,
            initial_pitch_deg: 2.0,
            yaw_rate_amplitude_deg_per_s: 10.0,
            yaw_period_s: 4.0,
            pitch_rate_amplitude_deg_per_s: 5.0,
            pitch_period_s: 6.0,
            calibration_s: 0.0,
        }
    }

    #[test]
    fn angles_read_back_the_sequence() {
        for (y, p, r) in [(0.3, 0.2, 1.0), (-2.0, -0.7, 3.0), (1.0, 0.0, -0.5)] {
            let (y2, p2, r2) = angles(&c_bg(y, p, r));
            assert!((y - y2).abs() < 1e-12 && (p - p2).abs() < 1e-12 && (r - r2).abs() < 1e-12);
        }
    }

    #[test]
    fn ideal_orthogonal_gyros_reproduce_the_truth_so_eq_1_and_the_frames_agree() {
        let s = scenario();
        let dt = 1.0 / s.rate_hz;
        let t0 = s.truth(0.0);
        let mut a = OrthogonalAttitude::new(t0.yaw_rad, t0.pitch_rad, t0.roll_rad);
        let n = (s.duration_s * s.rate_hz) as usize;
        for k in 0..n {
            let (body, _) = s.increments(k as f64 * dt, dt);
            a.push(&Vec3::from(body));
        }
        let t = s.truth(n as f64 * dt);
        let (y, p, r) = a.angles();
        let wrap = |x: f64| (x + PI).rem_euclid(2.0 * PI) - PI;
        // One rotation-vector step per sample loses only the coning term: ~1e-4 rad here.
        assert!(wrap(y - t.yaw_rad).abs() < 1e-3 && wrap(p - t.pitch_rad).abs() < 1e-3 && wrap(r - t.roll_rad).abs() < 1e-3, "{y} {p} {r} vs {t:?}");
    }
}
