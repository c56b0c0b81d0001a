//! Yaw from GNSS velocity in any manoeuvre, before the filter has one: a bank of small
//! inertial EKFs, each started at its own yaw around the circle, combined by a Gaussian sum
//! (Alspach & Sorenson 1972, IEEE TAC 17(4); the scheme of PX4 EKF2's `EKFGSF_yaw`).
//!
//! Why a bank. A vehicle whose heading is not its course (a multirotor flying sideways) has
//! no yaw until it manoeuvres, and then the yaw is far from any guess: one EKF linearized at
//! a wrong yaw would take a 90° error for a small one. Each model here starts [`MODELS`]th
//! of the circle from the next, with a yaw σ of half that spacing, so one of them is always
//! within its linear range. Every GNSS velocity scores each model by its innovation's
//! likelihood, and the weights follow Bayes: w_i ← w_i N(ν_i; 0, S_i) / Σ. The yaw is the
//! weighted circular mean, and its variance the sum's: Σ w_i (σ_i² + (ψ_i − ψ̄)²).
//!
//! Each model is a strapdown solution ([`crate::strapdown::Strapdown`]) with a 12-state
//! error-state EKF [δv, φ, δb_g, δb_a] (Groves 2013 eq. 14.63–14.64 in the local frame, the
//! Earth-rate and transport terms left out of the error dynamics over an alignment's seconds):
//!
//! δv̇ = −[f_n×] φ − C_nb δb_a,   φ̇ = −C_nb δb_g,   (C_true = (I + [φ×]) Ĉ, δb = b − b̂).
//!
//! Unlike PX4's, whose models share a complementary-filter tilt, every model carries its own
//! tilt and sensor biases, found from the same velocities by the same EKF; so a model is
//! scored on everything its yaw implies, and no tilt correction can hide a wrong yaw.
//!
//! The fixes are scored as they arrive, against the models' newest state: a receiver's
//! latency (a tenth of a second) biases every model's innovation alike, by the acceleration
//! times the latency, and the bank does not rewind as the filter does.
//!
//! A model starts at the second fix with a velocity: the mean specific force over the
//! interval since the first, resolved in the body frame now, is turned onto the mean
//! acceleration the two fixes give less gravity, at the model's yaw; the tilt's σ is that
//! acceleration's error over g.

use crate::attitude::{exp_rotation_vector, skew, Euler};
use crate::earth::LocalEarth;
use crate::eskf::process::ProcessNoise;
use crate::imu::ImuSample;
use crate::strapdown::{NavState, Strapdown, StrapdownConfig};
use crate::{Quat, Vec3};
use nalgebra::{SMatrix, SVector};

/// Models in the bank: 8, 45° apart, so each starts with a yaw σ of 22.5°, where the
/// small-angle linearization is off by 2.6 % (sin) and 7.6 % (1 − cos); PX4's 5 would start
/// each at 36°.
pub const MODELS: usize = 8;

/// The error state of one model: δv (m/s, NED), φ (rad), δb_g (rad/s), δb_a (m/s²).
const STATES: usize = 12;
const V: usize = 0;
const PHI: usize = 3;
const BG: usize = 6;
const BA: usize = 9;

type Square = SMatrix<f64, STATES, STATES>;

/// The least σ a model's tilt starts with (rad): the accelerometer bias's share, at least
/// 1 mrad (the level a navigation-grade levelling reaches).
const MIN_TILT_SIGMA_RAD: f64 = 1e-3;

/// The largest σ a model's tilt starts with (rad, 29°): a coarse velocity (σ of metres per
/// second) would ask for more than a small-angle error state can hold.
const MAX_TILT_SIGMA_RAD: f64 = 0.5;

/// One yaw hypothesis: a strapdown solution and its error covariance.
#[derive(Debug, Clone)]
struct Model {
    strapdown: Strapdown,
    gyro_bias_rad_per_s: Vec3,
    accel_bias_m_per_s2: Vec3,
    p: Square,
}

/// The sensor figures the models propagate with, from the navigator's process noise.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Noise {
    /// Velocity and angle random walk (m/s/√s, rad/s/√s: the root of the PSD), per axis.
    vrw: Vec3,
    arw: Vec3,
    /// Gyro and accelerometer bias random-walk PSD (rad²/s³, m²/s⁵) and initial σ.
    gyro_bias_psd: f64,
    accel_bias_psd: f64,
    gyro_bias_sigma: f64,
    accel_bias_sigma: f64,
}

/// What the bank keeps before its models start: the specific force since the last fix,
/// resolved in the newest body frame (m/s), its span (s), and that fix.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
struct Pending {
    dv_b: Vec3,
    span_s: f64,
    last_fix: Option<(f64, Vec3, Vec3, f64, f64)>,
}

/// The bank ([`MODELS`] models and their log weights).
#[derive(Debug, Clone)]
pub struct YawGsf {
    noise: Noise,
    lever_arm_b_m: Vec3,
    pending: Pending,
    models: Vec<Model>,
    log_weights: [f64; MODELS],
    /// The newest sample's rate (rad/s, body), for the antenna's lever-arm velocity.
    rate_b: Vec3,
    /// Fixes scored since the models started.
    fixes: u32,
    /// The newest sample's time (s).
    last_imu_t_s: Option<f64>,
}

/// The bank's yaw: mean (rad), σ (rad), and the fixes it is made of.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GsfYaw {
    pub yaw_rad: f64,
    pub sigma_rad: f64,
    pub fixes: u32,
}

/// ψ wrapped into (−π, π].
fn wrap(psi: f64) -> f64 {
    psi.sin().atan2(psi.cos())
}

/// The smallest rotation that turns the direction of `from` onto that of `to` (opposite
/// directions: a half turn about an axis normal to `from`).
fn rotation_between(from: &Vec3, to: &Vec3) -> Quat {
    Quat::rotation_between(from, to).unwrap_or_else(|| {
        let normal = from.cross(&Vec3::x()).try_normalize(1e-6).unwrap_or_else(|| from.cross(&Vec3::y()).normalize());
        Quat::from_axis_angle(&nalgebra::Unit::new_unchecked(normal), std::f64::consts::PI)
    })
}

impl YawGsf {
    /// A bank for a sensor of process noise `noise`, whose gyro bias is unknown to
    /// `gyro_bias_sigma` (rad/s: in motion, the turn-on σ), the antenna at `lever_arm_b_m`
    /// from the IMU.
    pub fn new(noise: &ProcessNoise, gyro_bias_sigma: f64, lever_arm_b_m: Vec3) -> Self {
        Self {
            noise: Noise {
                vrw: noise.accel_white,
                arw: noise.gyro_white,
                gyro_bias_psd: noise.gyro_bias_psd,
                accel_bias_psd: noise.accel_bias_psd,
                gyro_bias_sigma,
                accel_bias_sigma: noise.accel_bias_initial_sigma,
            },
            lever_arm_b_m,
            pending: Pending::default(),
            models: Vec::new(),
            log_weights: [0.0; MODELS],
            rate_b: Vec3::zeros(),
            fixes: 0,
            last_imu_t_s: None,
        }
    }

    /// One IMU sample: each model propagated with its bias estimates, its covariance by
    /// Φ = I + F dt (module docs), Q = diag(VRW², ARW², PSD_bg, PSD_ba) dt. Before the models
    /// start, the specific force is summed in the newest body frame.
    pub fn push(&mut self, raw: &ImuSample) {
        self.rate_b = raw.dtheta_b_rad / raw.dt_s;
        // Samples missing: the models cannot know what the vehicle did; they start again.
        if self.last_imu_t_s.is_some_and(|t| raw.t_s - raw.dt_s - t > 0.5 * raw.dt_s) {
            (self.pending, self.fixes) = (Pending::default(), 0);
            self.models.clear();
        }
        self.last_imu_t_s = Some(raw.t_s);
        if self.models.is_empty() {
            let p = &mut self.pending;
            p.dv_b = exp_rotation_vector(&raw.dtheta_b_rad).inverse_transform_vector(&p.dv_b) + raw.dv_b_m_per_s;
            p.span_s += raw.dt_s;
            return;
        }
        let dt = raw.dt_s;
        let n = self.noise;
        let mut q = SVector::<f64, STATES>::zeros();
        for i in 0..3 {
            q[V + i] = n.vrw[i].powi(2) * dt;
            q[PHI + i] = n.arw[i].powi(2) * dt;
            q[BG + i] = n.gyro_bias_psd * dt;
            q[BA + i] = n.accel_bias_psd * dt;
        }
        let q = Square::from_diagonal(&q);
        for m in &mut self.models {
            let sample = ImuSample {
                dtheta_b_rad: raw.dtheta_b_rad - m.gyro_bias_rad_per_s * dt,
                dv_b_m_per_s: raw.dv_b_m_per_s - m.accel_bias_m_per_s2 * dt,
                ..*raw
            };
            // A sample the strapdown refuses was refused by the navigator already.
            if m.strapdown.step(&sample).is_err() {
                continue;
            }
            let c_nb = m.strapdown.state().q_nb.to_rotation_matrix().into_inner();
            let mut phi = Square::identity();
            phi.fixed_view_mut::<3, 3>(V, PHI).copy_from(&(-skew(&m.strapdown.f_ib_n()) * dt));
            phi.fixed_view_mut::<3, 3>(V, BA).copy_from(&(-c_nb * dt));
            phi.fixed_view_mut::<3, 3>(PHI, BG).copy_from(&(-c_nb * dt));
            m.p = phi * m.p * phi.transpose() + q;
        }
    }

    /// A GNSS fix at `t_s` with the antenna's velocity `v_n` (m/s, NED), its σ per axis
    /// (infinite for a component not measured), and the height and its σ (m): starts the
    /// models at the second such fix, and scores and corrects them at every later one.
    pub fn fix(&mut self, t_s: f64, v_n: Vec3, sigma_v: Vec3, h: (f64, f64), earth: &LocalEarth, position: crate::earth::Geodetic) {
        if self.models.is_empty() {
            self.start(t_s, v_n, sigma_v, h, earth, position);
            return;
        }
        let lever_b = self.rate_b.cross(&self.lever_arm_b_m);
        let mut log_likelihood = [0.0; MODELS];
        for (k, m) in self.models.iter_mut().enumerate() {
            log_likelihood[k] = update(m, (0..3).filter(|&i| sigma_v[i].is_finite()), &v_n, &sigma_v, &lever_b);
        }
        let best = log_likelihood.iter().zip(self.log_weights.iter()).map(|(l, w)| l + w).fold(f64::NEG_INFINITY, f64::max);
        if !best.is_finite() {
            // No model can explain the fix (a covariance gone bad): it is not scored.
            return;
        }
        for (w, l) in self.log_weights.iter_mut().zip(log_likelihood) {
            *w = *w + l - best;
        }
        let total = self.log_weights.iter().map(|w| w.exp()).sum::<f64>().ln();
        self.log_weights.iter_mut().for_each(|w| *w -= total);
        self.fixes += 1;
    }

    /// The models, once a previous fix and the specific force since it give the mean
    /// specific force and acceleration (module docs).
    fn start(&mut self, t_s: f64, v_n: Vec3, sigma_v: Vec3, h: (f64, f64), earth: &LocalEarth, position: crate::earth::Geodetic) {
        let pending = std::mem::take(&mut self.pending);
        self.pending.last_fix = Some((t_s, v_n, sigma_v, h.0, h.1));
        let Some((t0, v0, sigma_v0, h0, sigma_h0)) = pending.last_fix else { return };
        let dt = t_s - t0;
        if !(dt > 0.0 && pending.span_s > 0.5 * dt) {
            return;
        }
        // A source without vertical velocity: the down velocity from the heights.
        let (mut v1, mut sigma_v1, mut v_before) = (v_n, sigma_v, v0);
        if !sigma_v.z.is_finite() {
            v1.z = -(h.0 - h0) / dt;
            sigma_v1.z = h.1.hypot(sigma_h0) / dt;
            v_before.z = v1.z;
        }
        let accel_n = (v1 - v_before) / dt;
        let sigma_accel = sigma_v1.xy().norm().hypot(sigma_v0.xy().norm()) / dt;
        let f_b = pending.dv_b / pending.span_s;
        let f_n = accel_n - earth.g_n;
        let tilt_sigma = (sigma_accel / earth.g_n.z).hypot(self.noise.accel_bias_sigma / earth.g_n.z).clamp(MIN_TILT_SIGMA_RAD, MAX_TILT_SIGMA_RAD);
        let spacing = 2.0 * std::f64::consts::PI / MODELS as f64;
        let mut p0 = SVector::<f64, STATES>::zeros();
        for i in 0..3 {
            p0[V + i] = sigma_v1[i].powi(2);
            p0[BG + i] = self.noise.gyro_bias_sigma.powi(2);
            p0[BA + i] = self.noise.accel_bias_sigma.powi(2);
        }
        (p0[PHI], p0[PHI + 1], p0[PHI + 2]) = (tilt_sigma.powi(2), tilt_sigma.powi(2), (0.5 * spacing).powi(2));
        self.models = (0..MODELS)
            .map(|k| {
                let yaw = wrap(k as f64 * spacing);
                let turn = Euler { yaw_rad: yaw, pitch_rad: 0.0, roll_rad: 0.0 }.to_q_nb();
                // C_nb f_b ∥ f_n: in the frame turned by the model's yaw, the least rotation.
                let q_nb = turn * rotation_between(&f_b, &turn.inverse_transform_vector(&f_n));
                let lever_n = q_nb.transform_vector(&self.rate_b.cross(&self.lever_arm_b_m));
                // At the newest sample (a fix arrives after its time of validity).
                let state = NavState { t_s: self.last_imu_t_s.unwrap_or(t_s), position, v_eb_n: v1 - lever_n, q_nb };
                Model { strapdown: Strapdown::new(state, StrapdownConfig::default()), gyro_bias_rad_per_s: Vec3::zeros(), accel_bias_m_per_s2: Vec3::zeros(), p: Square::from_diagonal(&p0) }
            })
            .collect();
        self.log_weights = [-(MODELS as f64).ln(); MODELS];
    }

    /// The Gaussian sum's yaw and σ (module docs), once the models have started.
    pub fn yaw(&self) -> Option<GsfYaw> {
        if self.models.is_empty() {
            return None;
        }
        let weights = self.log_weights.map(f64::exp);
        // A fixed array, not a Vec: asked at every fix while the bank runs.
        let yaws: [f64; MODELS] = std::array::from_fn(|k| Euler::from_q_nb(&self.models[k].strapdown.state().q_nb).yaw_rad);
        let (s, c) = yaws.iter().zip(weights).fold((0.0, 0.0), |(s, c), (y, w)| (s + w * y.sin(), c + w * y.cos()));
        let mean = s.atan2(c);
        let variance: f64 = self.models.iter().zip(yaws).zip(weights).map(|((m, y), w)| w * (m.p[(PHI + 2, PHI + 2)] + wrap(y - mean).powi(2))).sum();
        Some(GsfYaw { yaw_rad: mean, sigma_rad: variance.sqrt(), fixes: self.fixes })
    }
}

/// One model's velocity update, the measured axes of the antenna's velocity (whose
/// lever-arm term ω_b × l_b is `lever_b`) one at a time: R is diagonal, so the sequential
/// scalar updates are the vector update, and the product of their predictive likelihoods is
/// the vector's (the chain rule). Joseph form. Returns the log-likelihood
/// Σ −½ (ν²/s + ln 2πs).
fn update(m: &mut Model, measured: impl Iterator<Item = usize>, v_n: &Vec3, sigma_v: &Vec3, lever_b: &Vec3) -> f64 {
    let mut log_likelihood = 0.0;
    for axis in measured {
        let state = *m.strapdown.state();
        let nu = v_n[axis] - (state.v_eb_n + state.q_nb.transform_vector(lever_b))[axis];
        let r = sigma_v[axis].powi(2);
        let s = m.p[(V + axis, V + axis)] + r;
        if !(s > 0.0 && s.is_finite()) {
            return f64::NEG_INFINITY;
        }
        let gain: SVector<f64, STATES> = m.p.column(V + axis) / s;
        let mut i_kh = Square::identity();
        i_kh.set_column(V + axis, &(i_kh.column(V + axis) - gain));
        m.p = i_kh * m.p * i_kh.transpose() + gain * gain.transpose() * r;
        let dx = gain * nu;
        let phi: Vec3 = dx.fixed_rows::<3>(PHI).into();
        m.strapdown.set_state(NavState { v_eb_n: state.v_eb_n + dx.fixed_rows::<3>(V), q_nb: exp_rotation_vector(&phi) * state.q_nb, ..state });
        m.gyro_bias_rad_per_s += dx.fixed_rows::<3>(BG);
        m.accel_bias_m_per_s2 += dx.fixed_rows::<3>(BA);
        log_likelihood -= 0.5 * (nu * nu / s + (2.0 * std::f64::consts::PI * s).ln());
    }
    log_likelihood
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::earth::Geodetic;
    use crate::imu::model::ImuErrorModel;
    use crate::imu::spec::ImuSpec;
    use crate::sim::{Scenario, TruthGenerator};
    use crate::units::DEG;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    /// A consumer IMU (the ICM-42688-P's datasheet figures: 0.5 °/s and 20 mg turn-on bias,
    /// 2.8 mdps/√Hz and 70 µg/√Hz), its scale and misalignment errors left out.
    fn consumer() -> ImuSpec {
        let mut s = ImuSpec::ideal();
        (s.gyro.bias_sigma, s.gyro.noise_density) = (0.5 * DEG, 0.0028 * DEG);
        (s.accel.bias_sigma, s.accel.noise_density) = (0.020 * 9.80665, 70e-6 * 9.80665);
        s
    }

    /// A multirotor joined in flight at `start_s` of a scenario that starts at 5 m/s with the
    /// nose at `yaw_deg` and then flies sideways and in a figure eight with the nose held; GNSS
    /// velocity at 5 Hz with σ 0.05 m/s (and, without `has_down`, no vertical velocity). Returns
    /// the bank's (time since the join, yaw error, σ) at each fix.
    fn fly(yaw_deg: f64, start_s: f64, seed: u64, has_down: bool) -> Vec<(f64, f64, f64)> {
        let text = format!(
            r#"
            name = "t"
            vehicle = "multirotor"
            imu_rate_hz = 200
            start = {{ lat_deg = 54.2, lon_deg = 37.6, h_m = 200.0, yaw_deg = {yaw_deg}, speed_m_per_s = 5.0 }}
            [[segment]]
            kind = "turn"
            duration_s = 8
            heading_change_deg = 90
            [[segment]]
            kind = "straight"
            duration_s = 10
            [[segment]]
            kind = "accelerate"
            duration_s = 5
            to_speed_m_per_s = 8
            [[segment]]
            kind = "figure_eight"
            duration_s = 60
            "#
        );
        let scenario: Scenario = toml::from_str(&text).unwrap();
        let trajectory = scenario.trajectory().unwrap();
        let spec = consumer();
        let mut imu = ImuErrorModel::new(&spec, seed);
        let noise = ProcessNoise::from_spec(&spec, false);
        let mut gsf = YawGsf::new(&noise, spec.gyro.bias_sigma, Vec3::zeros());
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed ^ 0x5eed);
        let normal = Normal::new(0.0, 1.0).unwrap();
        let sigma_v = 0.05;
        let sigma = Vec3::new(sigma_v, sigma_v, if has_down { sigma_v } else { f64::INFINITY });
        let mut out = Vec::new();
        for (k, truth) in TruthGenerator::new(&trajectory, 0.005).enumerate() {
            let t = truth.imu.t_s;
            let measured = imu.apply(&truth.imu).unwrap();
            if t < start_s {
                continue;
            }
            gsf.push(&measured);
            if (k + 1) % 40 == 0 {
                let mut v = truth.state.v_eb_n + Vec3::from_fn(|_, _| sigma_v * normal.sample(&mut rng));
                if !has_down {
                    v.z = 0.0;
                }
                let p = truth.state.position;
                let earth = LocalEarth::at(p.lat_rad, p.h_m);
                gsf.fix(t, v, sigma, (p.h_m + 0.1 * normal.sample(&mut rng), 0.1), &earth, Geodetic { ..p });
                if let Some(y) = gsf.yaw() {
                    let truth_yaw = Euler::from_q_nb(&truth.state.q_nb).yaw_rad;
                    out.push((t - start_s, wrap(y.yaw_rad - truth_yaw), y.sigma_rad));
                }
            }
        }
        out
    }

    /// Monte Carlo against truth: 40 joins, the nose at 40 yaws around the circle and the join
    /// at five times (in the turn that takes the vehicle sideways, in the straight after it),
    /// with and without a vertical velocity. Every run's bank reaches a σ within the
    /// velocity-matching window's bound (0.2 rad) within 20 s of the join (the first manoeuvre
    /// after the straight begins 18 s in); at that moment the mean of (error/σ)² lies inside the
    /// two-sided 99 % interval of χ²(40)/40, 0.52 … 1.67, and no run is beyond 3.5σ (a
    /// probability of 5e-4 per run for a Gaussian).
    #[test]
    fn the_bank_finds_any_yaw_with_an_honest_sigma() {
        for has_down in [true, false] {
            let mut nees = Vec::new();
            for run in 0..40u64 {
                let yaw = -180.0 + 9.0 * run as f64 + 7.0;
                let start = (run % 5) as f64 * 4.0;
                let series = fly(yaw, start, 100 + run, has_down);
                let &(t, e, s) = series.iter().find(|(_, _, s)| *s <= 0.2).unwrap_or_else(|| panic!("run {run}: σ never within 0.2 rad"));
                assert!(t < 20.0, "run {run}: {t} s to a σ of 0.2 rad");
                assert!((e / s).abs() < 3.5, "run {run}: error {e} rad, σ {s} rad");
                nees.push((e / s).powi(2));
            }
            let mean = nees.iter().sum::<f64>() / nees.len() as f64;
            assert!((0.52..=1.67).contains(&mean), "vertical velocity {has_down}: mean (error/σ)² {mean}");
        }
    }

    /// A sample missing starts the bank again: its models cannot know what the vehicle did.
    #[test]
    fn a_gap_in_the_samples_restarts_the_bank() {
        let spec = consumer();
        let mut gsf = YawGsf::new(&ProcessNoise::from_spec(&spec, false), spec.gyro.bias_sigma, Vec3::zeros());
        let earth = LocalEarth::at(0.95, 200.0);
        let position = Geodetic::from_deg(54.2, 37.6, 200.0);
        let at_rest = |t: f64| ImuSample { t_s: t, dt_s: 0.01, dtheta_b_rad: Vec3::zeros(), dv_b_m_per_s: -earth.g_n * 0.01 };
        for k in 1..=40 {
            gsf.push(&at_rest(k as f64 * 0.01));
            if k % 20 == 0 {
                gsf.fix(k as f64 * 0.01, Vec3::zeros(), Vec3::repeat(0.05), (200.0, 0.1), &earth, position);
            }
        }
        assert!(gsf.yaw().is_some(), "started at the second fix");
        gsf.push(&at_rest(0.45));
        assert!(gsf.yaw().is_none(), "four samples missing");
    }
}
