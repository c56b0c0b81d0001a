//! The rolling-vehicle estimator (paper §3) against the analytic truth of a spin scenario:
//! with ideal gyros its errors stay inside the bounds the approximations of eq. (4) and the
//! half-turn filter predict, and grow as those assumptions are violated; with white gyro noise
//! the roll and yaw errors follow the random walks the noise density predicts.

use gins_fusion::imu::model::ImuErrorModel;
use gins_fusion::imu::spec::{AxisModel, ImuSpec};
use gins_fusion::imu::ImuSample;
use gins_paper::rolling::{RollingEstimator, SkewedRates};
use gins_paper::spin::SpinScenario;
use gins_fusion::Vec3;
use std::f64::consts::PI;

fn scenario(duration_s: f64) -> SpinScenario {
    SpinScenario {
        name: "test".into(),
        description: String::new(),
        duration_s,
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
        initial_yaw_deg: 0.0,
        initial_pitch_deg: 2.0,
        yaw_rate_amplitude_deg_per_s: 10.0,
        yaw_period_s: 4.0,
        pitch_rate_amplitude_deg_per_s: 5.0,
        pitch_period_s: 6.0,
        calibration_s: 0.0,
    }
}

/// Errors of one run: per sample, the error and its bound from the approximations.
#[derive(Debug, Default)]
struct Run {
    roll_rate: Vec<(f64, f64)>,
    trig: Vec<(f64, f64)>,
    yaw_rate: Vec<(f64, f64)>,
    pitch_rate: Vec<(f64, f64)>,
    yaw: Vec<(f64, f64)>,
    pitch: Vec<(f64, f64)>,
    final_roll_error: f64,
    final_yaw: f64,
    max_norm_error: f64,
}

fn rms(v: &[(f64, f64)]) -> f64 {
    (v.iter().map(|(e, _)| e * e).sum::<f64>() / v.len() as f64).sqrt()
}

/// Fly `s` with gyros A, B through `unit` (None: ideal) and compare with the truth.
fn fly(s: &SpinScenario, mut unit: Option<ImuErrorModel>) -> Run {
    let dt = 1.0 / s.rate_hz;
    let t0 = s.truth(0.0);
    let mut est = RollingEstimator::new(s.skew_deg.to_radians(), t0.roll_rad, t0.yaw_rad, t0.pitch_rad).unwrap();
    let mut run = Run::default();
    // Bounds accumulated along the run.
    let mut roll_bound = 0.0;
    let (mut yaw_bound, mut pitch_bound) = (0.0, 0.0);
    let n = (s.duration_s * s.rate_hz).round() as usize;
    for k in 0..n {
        let t_end = (k + 1) as f64 * dt;
        let (_, (da, db)) = s.increments(k as f64 * dt, dt);
        let (da, db) = match unit.as_mut() {
            Some(u) => {
                let exact = ImuSample { t_s: t_end, dt_s: dt, dtheta_b_rad: Vec3::new(da, db, 0.0), dv_b_m_per_s: Vec3::zeros() };
                let m = u.apply(&exact).unwrap();
                (m.dtheta_b_rad.x, m.dtheta_b_rad.y)
            }
            None => (da, db),
        };
        let e = est.push(&SkewedRates { dt_s: dt, omega_a_rad_per_s: da / dt, omega_b_rad_per_s: db / dt }).unwrap();
        run.max_norm_error = run.max_norm_error.max((e.norm - 1.0).abs());
        let mid = s.truth(t_end - 0.5 * dt);
        let t = s.truth(t_end);
        // Eq. (4): (ω_A + ω_B)/(2 sin ε) = ω_xc = γ̇ + ψ̇ sin θ.
        let eq4 = (mid.yaw_rate * mid.pitch_rad.sin()).abs();
        run.roll_rate.push((e.roll_rate_rad_per_s - mid.roll_rate, eq4 + 1e-9));
        roll_bound += eq4 * dt;
        let trig_err = (e.cos_roll - t.roll_rad.cos()).abs().max((e.sin_roll - t.roll_rad.sin()).abs());
        run.trig.push((trig_err, roll_bound + 1e-9));
        if let (Some(y), Some(p)) = (e.yaw_rate_rad_per_s, e.pitch_rate_rad_per_s) {
            // The half-turn mean delays by π/(2γ̇) (the rate's slope times the delay); a rate
            // varying linearly across the window leaves ≤ slope/(2γ̇) of its 2γ̇ product
            // (the mean of τ·cos(2γ̇τ + φ) over the window is at most 1/(2γ̇)); the channel
            // measures ψ̇ cos θ instead of ψ̇; the two rates mix by the roll error δγ.
            let delay = PI / (2.0 * t.roll_rate);
            let ripple = (t.yaw_accel.abs() + t.pitch_accel.abs()) / (2.0 * t.roll_rate);
            let mix = roll_bound * (t.yaw_rate.abs() + t.pitch_rate.abs());
            let yb = t.yaw_accel.abs() * delay + ripple + t.yaw_rate.abs() * (1.0 - t.pitch_rad.cos()) + mix + 1e-5;
            let pb = t.pitch_accel.abs() * delay + ripple + mix + 1e-5;
            run.yaw_rate.push((y - t.yaw_rate, yb));
            run.pitch_rate.push((p - t.pitch_rate, pb));
            yaw_bound += yb * dt;
            pitch_bound += pb * dt;
            // Until the first half turn the angles are not integrated: allow that start too.
            let start = PI / s.truth(0.0).roll_rate * (t0.yaw_rate.abs() + t0.pitch_rate.abs());
            run.yaw.push((e.yaw_rad - t.yaw_rad, yaw_bound + start));
            run.pitch.push((e.pitch_rad - t.pitch_rad, pitch_bound + start));
        }
        run.final_roll_error = (e.sin_roll * t.roll_rad.cos() - e.cos_roll * t.roll_rad.sin()).asin();
        run.final_yaw = e.yaw_rad;
    }
    run
}

fn within(name: &str, v: &[(f64, f64)], factor: f64) {
    let worst = v.iter().map(|(e, b)| e.abs() / b).fold(0.0, f64::max);
    assert!(worst <= factor, "{name}: error reaches {worst:.2}× its bound");
}

#[test]
fn with_ideal_gyros_the_errors_stay_inside_the_bounds_of_the_approximations() {
    let run = fly(&scenario(20.0), None);
    within("roll rate", &run.roll_rate, 1.0 + 1e-6);
    within("sin/cos roll", &run.trig, 1.0 + 1e-6);
    within("yaw rate", &run.yaw_rate, 1.0);
    within("pitch rate", &run.pitch_rate, 1.0);
    within("yaw", &run.yaw, 1.0);
    within("pitch", &run.pitch, 1.0);
    assert!(rms(&run.yaw_rate).to_degrees() < 1.0, "yaw-rate RMS {:.3} °/s", rms(&run.yaw_rate).to_degrees());
}

#[test]
fn the_error_grows_as_the_assumptions_are_violated() {
    let base = fly(&scenario(12.0), None);
    // Large pitch: eq. (4) misses ψ̇ sin θ and the difference channel measures ψ̇ cos θ.
    let steep = fly(&SpinScenario { initial_pitch_deg: 40.0, ..scenario(12.0) }, None);
    assert!(rms(&steep.trig) > 3.0 * rms(&base.trig), "roll: {:.2e} vs {:.2e}", rms(&steep.trig), rms(&base.trig));
    assert!(rms(&steep.yaw_rate) > 3.0 * rms(&base.yaw_rate), "yaw rate: {:.2e} vs {:.2e}", rms(&steep.yaw_rate), rms(&base.yaw_rate));
    // Slow roll (γ̇ no longer ≫ ψ̇): the half-turn filter is long and lags.
    let slow = fly(&SpinScenario { roll_rate_rev_per_s: [0.5, 0.5], ..scenario(12.0) }, None);
    assert!(rms(&slow.yaw_rate) > 3.0 * rms(&base.yaw_rate), "yaw rate: {:.2e} vs {:.2e}", rms(&slow.yaw_rate), rms(&base.yaw_rate));
}

#[test]
fn the_rodrigues_hamilton_parameters_keep_their_norm_over_a_long_run() {
    // 500 s at 2 kHz and 5–20 rev/s: a million samples, ~6000 revolutions.
    let run = fly(&scenario(500.0), None);
    assert!(run.max_norm_error < 1e-9, "|p0² + p1² − 1| reached {:.1e}", run.max_norm_error);
}

#[test]
fn with_white_gyro_noise_roll_and_yaw_follow_the_predicted_random_walks() {
    let s = scenario(10.0);
    let ideal = fly(&s, None);
    // White noise only: 0.005 °/s/√Hz (ICM-42688-P class).
    let density = (0.005f64).to_radians();
    let spec = ImuSpec { name: "white".into(), gyro: AxisModel { noise_density: density, ..AxisModel::ideal() }, accel: AxisModel::ideal() };
    let eps = s.skew_deg.to_radians();
    // γ̇ = (A + B)/(2 sin ε): density √2·N/(2 sin ε) → σ_γ(T) = N √T /(√2 sin ε).
    let sigma_roll = density * s.duration_s.sqrt() / (2f64.sqrt() * eps.sin());
    // ψ̇ ≈ (A − B) cos γ / cos ε: density √2·N·rms(cos γ)/cos ε = N/cos ε → σ_ψ(T) = N √T / cos ε.
    let sigma_yaw = density * s.duration_s.sqrt() / eps.cos();
    let (mut z_roll, mut z_yaw) = (Vec::new(), Vec::new());
    for seed in 0..24 {
        let run = fly(&s, Some(ImuErrorModel::new(&spec, 1000 + seed)));
        // The noise's share: the difference from the ideal run.
        z_roll.push((run.final_roll_error - ideal.final_roll_error) / sigma_roll);
        z_yaw.push((run.final_yaw - ideal.final_yaw) / sigma_yaw);
    }
    for (name, z) in [("roll", &z_roll), ("yaw", &z_yaw)] {
        let ms = z.iter().map(|x| x * x).sum::<f64>() / z.len() as f64;
        // 24 draws of χ²(1)/24: the two-sided 99 % interval of the mean is about 0.37..1.9.
        assert!((0.37..1.9).contains(&ms), "{name}: mean squared normalized error {ms:.2}");
        assert!(z.iter().all(|x| x.abs() < 4.0), "{name}: {z:?}");
    }
}
