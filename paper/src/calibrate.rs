//! Calibration on a stationary base by Kalman filter — the paper's §2.2 (Figs. 4–6).
//!
//! On a stationary base a sensor's output is a systematic component plus white noise,
//! z_k = x + v_k, v ~ N(0, R). A scalar Kalman filter per axis estimates x recursively from
//! the samples as they arrive (no stored history), with the random-constant model x_{k+1} = x_k
//! (optionally a random walk, x_{k+1} = x_k + w_k, w ~ N(0, Q), for a drifting bias):
//!
//! ```text
//! P⁻ = P + Q,   K = P⁻ / (P⁻ + R),   x̂ ← x̂ + K (z − x̂),   P = (1 − K) P⁻ = P⁻R / (P⁻ + R)
//! ```
//!
//! (Gelb, *Applied Optimal Estimation*, 1974, Example 4.2-1; Brown & Hwang 2012 §4.2). With
//! Q = 0 and a diffuse prior the gain is K_k = P₀ / (R + k P₀) → 1/k: it starts at 1 and falls
//! toward 0, the paper's Fig. 5 ([`constant_gain`] gives the sequence).
//!
//! **What a stationary, levelled IMU measures besides its errors.** The gyros see the Earth
//! rate, c_bn ω_ie_n: its vertical part −ω_ie sin L is known from the latitude, its horizontal
//! part ω_ie cos L has a direction that depends on the heading. [`EarthReference`] subtracts
//! the expected rate for a given heading; when the heading is unknown (σ_ψ large) only the
//! vertical part is removed, and the horizontal part stays in the estimate — the estimate is
//! then "bias plus horizontal Earth rate" and its usable accuracy is ω_ie cos L · min(σ_ψ, 1)
//! however many samples are averaged ([`EarthReference::gyro_floor_rad_per_s`]). The
//! accelerometers see −g; a tilt of the base is indistinguishable from an accelerometer bias
//! at rest, so the accelerometer estimate is "bias plus g·tilt" — exactly what a levelled
//! strapdown needs removed, since levelling uses the same samples.

use gins_fusion::attitude::Euler;
use gins_fusion::earth::{Geodetic, LocalEarth, OMEGA_IE_RAD_PER_S};
use gins_fusion::Vec3;

/// A scalar Kalman filter for one axis (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScalarKalman {
    /// Estimate x̂.
    pub estimate: f64,
    /// Its variance P.
    pub variance: f64,
    /// The last gain K.
    pub gain: f64,
    /// Measurement noise variance R (per sample).
    pub r: f64,
    /// Process noise variance Q per sample (0 = random constant).
    pub q: f64,
    /// Samples processed.
    pub samples: u64,
}

impl ScalarKalman {
    /// A filter with prior (x̂₀, P₀), sample noise variance R and process noise Q per sample.
    pub fn new(prior: f64, prior_variance: f64, r: f64, q: f64) -> Self {
        Self { estimate: prior, variance: prior_variance, gain: 1.0, r, q, samples: 0 }
    }

    /// Process one measurement; non-finite input is refused (returns false) and changes nothing.
    pub fn update(&mut self, z: f64) -> bool {
        if !z.is_finite() {
            return false;
        }
        let prior = self.variance + self.q;
        self.gain = prior / (prior + self.r);
        self.estimate += self.gain * (z - self.estimate);
        // (1 − K) P⁻ written as P⁻R/(P⁻ + R): no cancellation when K ≈ 1.
        self.variance = prior * self.r / (prior + self.r);
        self.samples += 1;
        true
    }

    /// σ of the estimate.
    pub fn sigma(&self) -> f64 {
        self.variance.sqrt()
    }
}

/// The gain of the k-th update (k = 1, 2, …) of a random-constant filter: P₀ / (R + k P₀).
pub fn constant_gain(prior_variance: f64, r: f64, k: u64) -> f64 {
    prior_variance / (r + k as f64 * prior_variance)
}

/// What a stationary, levelled IMU is expected to measure (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EarthReference {
    /// Expected angular rate in the body frame (rad/s).
    pub omega_ib_b: Vec3,
    /// Expected specific force in the body frame (m/s²).
    pub f_ib_b: Vec3,
    /// The horizontal Earth rate ω_ie cos L (rad/s).
    pub horizontal_earth_rate: f64,
    /// Heading σ assumed (rad).
    pub heading_sigma_rad: f64,
}

impl EarthReference {
    /// The reference at `site` for a base with attitude (roll, pitch) and heading `yaw` known to
    /// `heading_sigma_rad`; with σ_ψ ≥ 1 rad the heading is treated as unknown and only the
    /// vertical Earth rate is removed.
    pub fn new(site: &Geodetic, attitude: Euler, heading_sigma_rad: f64) -> Self {
        let e = LocalEarth::at(site.lat_rad, site.h_m);
        let c_bn = attitude.to_c_nb().transpose();
        let omega_ie_n = e.omega_ie_n();
        let omega = if heading_sigma_rad >= 1.0 { Vec3::new(0.0, 0.0, omega_ie_n.z) } else { omega_ie_n };
        Self {
            omega_ib_b: c_bn * omega,
            f_ib_b: c_bn * (-e.g_n),
            horizontal_earth_rate: OMEGA_IE_RAD_PER_S * e.cos_lat,
            heading_sigma_rad,
        }
    }

    /// The accuracy floor of a gyro-bias estimate that the heading uncertainty leaves
    /// (rad/s): ω_ie cos L · min(σ_ψ, 1).
    pub fn gyro_floor_rad_per_s(&self) -> f64 {
        self.horizontal_earth_rate * self.heading_sigma_rad.min(1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};
    use rand_pcg::Pcg64Mcg;

    #[test]
    fn gain_falls_from_one_as_the_theory_says() {
        let (p0, r) = (1e6, 0.04);
        let mut f = ScalarKalman::new(0.0, p0, r, 0.0);
        for k in 1..=1000u64 {
            f.update(0.3);
            assert!((f.gain - constant_gain(p0, r, k)).abs() < 1e-12, "k = {k}");
        }
        assert!(constant_gain(p0, r, 1) > 0.999_999);
        assert!((f.gain - 1e-3).abs() < 1e-6, "≈ 1/k");
        assert!((f.variance - r / 1000.0).abs() < 1e-9, "P → R/k");
    }

    /// Over 500 seeds the normalized error (x̂ − x)/σ has unit variance: the estimate is
    /// consistent (chi-square with 500 dof: 95 % of draws give a mean square in 0.88…1.13).
    #[test]
    fn estimates_are_consistent_over_seeds() {
        let (bias, sigma_noise) = (0.0123, 0.05);
        let mut sum_sq = 0.0;
        for seed in 0..500u64 {
            let mut rng = Pcg64Mcg::seed_from_u64(seed);
            let noise = Normal::new(0.0, sigma_noise).unwrap();
            let mut f = ScalarKalman::new(0.0, 1.0, sigma_noise * sigma_noise, 0.0);
            for _ in 0..2000 {
                f.update(bias + noise.sample(&mut rng));
            }
            sum_sq += ((f.estimate - bias) / f.sigma()).powi(2);
        }
        let mean = sum_sq / 500.0;
        assert!((0.88..1.13).contains(&mean), "mean normalized squared error {mean}");
    }

    /// With a random-walk model the gain settles where the Riccati equation says instead of
    /// falling to 0: P⁻ = (Q + √(Q² + 4QR))/2, K∞ = P⁻/(P⁻ + R).
    #[test]
    fn random_walk_gain_settles_at_the_riccati_value() {
        let (r, q) = (0.04, 1e-6);
        let mut f = ScalarKalman::new(0.0, 1.0, r, q);
        for _ in 0..100_000 {
            f.update(0.1);
        }
        let p_minus = 0.5 * (q + (q * q + 4.0 * q * r).sqrt());
        let k_inf = p_minus / (p_minus + r);
        assert!((f.gain / k_inf - 1.0).abs() < 1e-6, "{} vs {k_inf}", f.gain);
        assert!(k_inf > 1e-3, "a random walk keeps learning");
    }

    #[test]
    fn non_finite_samples_are_refused() {
        let mut f = ScalarKalman::new(0.0, 1.0, 1.0, 0.0);
        assert!(!f.update(f64::NAN));
        assert_eq!(f.samples, 0);
        assert_eq!(f.estimate, 0.0);
    }

    #[test]
    fn the_earth_reference_removes_what_is_known() {
        let site = Geodetic::from_deg(54.2, 37.6, 200.0);
        let level = Euler::from_deg(30.0, 0.0, 0.0);
        let known = EarthReference::new(&site, level, 0.01);
        let unknown = EarthReference::new(&site, level, std::f64::consts::PI);
        // Known heading: the full Earth rate, |ω| = ω_ie.
        assert!((known.omega_ib_b.norm() - OMEGA_IE_RAD_PER_S).abs() < 1e-12);
        // Unknown heading: only the vertical part, ω_ie sin L, along body z.
        assert!((unknown.omega_ib_b.z.abs() - OMEGA_IE_RAD_PER_S * 54.2f64.to_radians().sin()).abs() < 1e-12);
        assert!((unknown.gyro_floor_rad_per_s() - OMEGA_IE_RAD_PER_S * 54.2f64.to_radians().cos()).abs() < 1e-12);
        assert!((known.f_ib_b.z + 9.815).abs() < 0.01, "−g on body z when level");
    }
}

/// Per-axis estimates of a stationary calibration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisEstimate {
    /// Systematic component (rad/s or m/s²).
    pub estimate: f64,
    /// Its σ from the filter.
    pub sigma: f64,
    /// The final gain.
    pub gain: f64,
}

/// A running calibration of both triads on a stationary base (module docs): the first
/// `level_samples` samples level the base (for the Earth-rate reference); every sample then
/// updates one scalar filter per axis with the output less the reference. The accelerometers'
/// reference is g along the gravity direction the levelling measured: at rest a tilt and the
/// horizontal biases cannot be told apart, so what the accelerometer filters estimate is the
/// error along gravity (and ≈ 0 across it), in any sensor frame.
#[derive(Debug, Clone)]
pub struct StationaryCalibration {
    site: Geodetic,
    heading_sigma_rad: f64,
    level_samples: usize,
    level_dv: Vec3,
    level_dt: f64,
    seen: usize,
    reference: Option<EarthReference>,
    noise_variance: (f64, f64),
    /// Gyro filters x, y, z.
    pub gyro: [ScalarKalman; 3],
    /// Accelerometer filters x, y, z.
    pub accel: [ScalarKalman; 3],
}

impl StationaryCalibration {
    /// A calibration at `site` with the heading known to `heading_sigma_rad`, whose samples
    /// have white-noise variances (per sample) `gyro_r` and `accel_r`; `q_*` > 0 makes the
    /// models random walks.
    pub fn new(site: Geodetic, heading_sigma_rad: f64, level_samples: usize, gyro_r: f64, accel_r: f64, q_gyro: f64, q_accel: f64) -> Self {
        let diffuse = 1e6;
        Self {
            site,
            heading_sigma_rad,
            level_samples: level_samples.max(1),
            level_dv: Vec3::zeros(),
            level_dt: 0.0,
            seen: 0,
            reference: None,
            noise_variance: (gyro_r, accel_r),
            gyro: [ScalarKalman::new(0.0, diffuse, gyro_r, q_gyro); 3],
            accel: [ScalarKalman::new(0.0, diffuse, accel_r, q_accel); 3],
        }
    }

    /// Feed one sample (increments over dt); non-finite samples are refused.
    pub fn push(&mut self, sample: &gins_fusion::imu::ImuSample) -> bool {
        if sample.validate().is_err() {
            return false;
        }
        let dt = sample.dt_s;
        if self.seen < self.level_samples {
            self.level_dv += sample.dv_b_m_per_s;
            self.level_dt += dt;
            self.seen += 1;
            if self.seen == self.level_samples {
                let f = self.level_dv / self.level_dt;
                let level = Euler { yaw_rad: 0.0, pitch_rad: f.x.atan2((f.y * f.y + f.z * f.z).sqrt()), roll_rad: (-f.y).atan2(-f.z) };
                self.reference = Some(EarthReference::new(&self.site, level, self.heading_sigma_rad));
            }
            return true;
        }
        let reference = self.reference.expect("levelled");
        let w = sample.dtheta_b_rad / dt - reference.omega_ib_b;
        let f = sample.dv_b_m_per_s / dt - reference.f_ib_b;
        for i in 0..3 {
            self.gyro[i].update(w[i]);
            self.accel[i].update(f[i]);
        }
        true
    }

    /// The gyro estimates.
    pub fn gyro_estimates(&self) -> [AxisEstimate; 3] {
        self.gyro.map(|k| AxisEstimate { estimate: k.estimate, sigma: k.sigma(), gain: k.gain })
    }

    /// The accelerometer estimates.
    pub fn accel_estimates(&self) -> [AxisEstimate; 3] {
        self.accel.map(|k| AxisEstimate { estimate: k.estimate, sigma: k.sigma(), gain: k.gain })
    }

    /// The reference the levelling produced.
    pub fn reference(&self) -> Option<&EarthReference> {
        self.reference.as_ref()
    }

    /// The per-sample noise variances assumed (gyro, accel).
    pub fn noise_variance(&self) -> (f64, f64) {
        self.noise_variance
    }
}

/// An attitude integrated on a stationary base from `initial`, with the gyro increments less
/// `gyro_bias_rad_per_s`·dt: the attitude update of the strapdown (two-sample coning,
/// Earth-rate compensation at `site`) without velocity and position, so accelerometer errors
/// play no part (the paper's Fig. 6 experiment). [`Self::drift`] is its roll, pitch and heading
/// drift so far.
#[derive(Debug, Clone)]
pub struct StationaryAttitude {
    omega_ie_n: Vec3,
    gyro_bias_rad_per_s: Vec3,
    q0: gins_fusion::Quat,
    q: gins_fusion::Quat,
    previous: Option<Vec3>,
}

impl StationaryAttitude {
    /// Start at `initial` on a base at `site`.
    pub fn new(site: &Geodetic, initial: Euler, gyro_bias_rad_per_s: Vec3) -> Self {
        let q0 = initial.to_q_nb();
        Self { omega_ie_n: LocalEarth::at(site.lat_rad, site.h_m).omega_ie_n(), gyro_bias_rad_per_s, q0, q: q0, previous: None }
    }

    /// Integrate one sample: q_nb ← exp(−ω_ie Δt) ⊗ q_nb ⊗ exp(φ), φ the coning-corrected
    /// rotation vector — the strapdown's attitude update (Groves 2013 eq. 5.75; Savage 1998
    /// Part 1 eq. 31) with the Earth rate as the only navigation-frame rate.
    pub fn push(&mut self, s: &gins_fusion::imu::ImuSample) {
        use gins_fusion::attitude::exp_rotation_vector;
        let d = s.dtheta_b_rad - self.gyro_bias_rad_per_s * s.dt_s;
        let phi = gins_fusion::strapdown::coning_rotation_vector(&self.previous.unwrap_or(d), &d);
        self.previous = Some(d);
        self.q = gins_fusion::Quat::new_normalize((exp_rotation_vector(&(-self.omega_ie_n * s.dt_s)) * self.q * exp_rotation_vector(&phi)).into_inner());
    }

    /// Roll, pitch and heading drift (rad): the rotation from the initial attitude in n, split
    /// into its roll/pitch parts in the initial body axes and its heading part about down
    /// (small angles).
    pub fn drift(&self) -> Vec3 {
        let error_n = gins_fusion::attitude::log_rotation_vector(&(self.q * self.q0.inverse()));
        let e = self.q0.to_rotation_matrix().inverse() * error_n;
        Vec3::new(e.x, e.y, error_n.z)
    }
}

/// The drift of a [`StationaryAttitude`] over all of `samples`.
pub fn attitude_drift(samples: &[gins_fusion::imu::ImuSample], gyro_bias_rad_per_s: Vec3, site: &Geodetic, initial: Euler) -> Vec3 {
    let mut a = StationaryAttitude::new(site, initial, gyro_bias_rad_per_s);
    samples.iter().for_each(|s| a.push(s));
    a.drift()
}

#[cfg(test)]
mod drift_tests {
    use super::*;
    use gins_fusion::imu::model::ImuErrorModel;
    use gins_fusion::imu::spec::ImuSpec;
    use gins_fusion::imu::ImuSample;
    use gins_fusion::sim::body_rates;
    use gins_fusion::sim::Kinematics;

    /// The drift left after calibration is what the theory says: a sensor with a turn-on bias
    /// b and white noise N only, heading known, is calibrated for 60 s; over the next T = 60 s
    /// the raw drift is b·T up to the noise's angle random walk N√T, and the calibrated drift
    /// is the residual bias (σ_est·T) and that same walk: within 4·√(σ_est²T² + N²T) on every
    /// axis, over 20 seeds.
    #[test]
    fn drift_reduction_matches_the_residual_bias() {
        let site = Geodetic::from_deg(54.2, 37.6, 200.0);
        let attitude = Euler::from_deg(40.0, 0.0, 0.0);
        let kin = Kinematics { v_eb_n: Vec3::zeros(), a_eb_n: Vec3::zeros(), euler: attitude, euler_rates: Vec3::zeros() };
        let (w, f) = body_rates(&kin, &site);
        let mut spec = ImuSpec::ideal();
        spec.gyro.bias_sigma = 0.1f64.to_radians();
        spec.gyro.noise_density = 0.01f64.to_radians();
        let dt = 0.01;
        for seed in 0..20 {
            let mut unit = ImuErrorModel::new(&spec, seed);
            let bias = unit.gyro_bias_rad_per_s();
            let samples: Vec<ImuSample> = (1..=12_000).map(|k| unit.apply(&ImuSample::from_rates(k as f64 * dt, dt, w, f)).unwrap()).collect();
            let (window, eval) = samples.split_at(6000);
            let r = spec.gyro.noise_density.powi(2) / dt;
            let mut cal = StationaryCalibration::new(site, 0.001, 100, r, 1e-6, 0.0, 0.0);
            window.iter().for_each(|s| {
                cal.push(s);
            });
            let est = cal.gyro_estimates();
            let estimate = Vec3::new(est[0].estimate, est[1].estimate, est[2].estimate);
            let t = 60.0;
            let raw = attitude_drift(eval, Vec3::zeros(), &site, attitude);
            let calibrated = attitude_drift(eval, estimate, &site, attitude);
            // The raw drift is the bias, resolved: roll/pitch about the body's level axes, heading about down.
            let c = attitude.to_c_nb();
            let bias_n = c * bias;
            let expected = Vec3::new((c.transpose() * bias_n).x, (c.transpose() * bias_n).y, bias_n.z) * t;
            let walk = spec.gyro.noise_density * t.sqrt();
            for i in 0..3 {
                assert!((raw[i] - expected[i]).abs() < 4.0 * walk, "seed {seed} axis {i}: raw {} vs {}", raw[i], expected[i]);
                let bound = 4.0 * ((est[i].sigma * t).powi(2) + walk * walk).sqrt();
                assert!(calibrated[i].abs() < bound, "seed {seed} axis {i}: {} vs {bound}", calibrated[i]);
            }
            assert!(raw.norm() > 5.0 * calibrated.norm(), "seed {seed}: {raw:?} vs {calibrated:?}");
        }
    }
}

