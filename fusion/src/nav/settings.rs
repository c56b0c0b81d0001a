//! The navigator's settings as a user writes them: one schema, in datasheet units, every field
//! optional, for every front end — the daemon's `[navigator]` table, a dataset's `[navigator]`
//! table and `gins sim --navigator FILE`. What is not given keeps the default of
//! [`NavigatorConfig::for_sensor`], written once here; [`NavigatorSettings::apply`] validates
//! and converts to SI in one step (the ripgrep "low args → high args" pattern).

use super::{AlignmentConfig, HeadingSource, ImuGapModel, NavigatorConfig, ZuptConfig};
use super::GnssControlConfig;
use crate::eskf::process::{gauss_markov_psd, ProcessNoise};
use crate::gnss_fix::FixType;
use crate::imu::spec::ImuSpec;
use crate::sim::Vehicle;
use crate::units;
use crate::Vec3;
use serde::Deserialize;

impl ImuGapModel {
    /// Two missing samples make a gap (one may be jitter); the unseen motion of a car or a
    /// small UAV in ordinary use: 2 m/s² (0.2 g, a firm brake or climb) and 6 °/s (a 90° turn
    /// in 15 s); bridged up to 2 s, where that rotation's σ reaches 12°, about where the
    /// small-angle error (1 − cos φ ≈ 2 %) stops being small.
    pub const DEFAULT: Self = Self {
        min_missing_samples: 2.0,
        accel_sigma_m_per_s2: 2.0,
        rate_sigma_rad_per_s: 6.0 * std::f64::consts::PI / 180.0,
        max_bridged_s: 2.0,
    };
}

impl NavigatorConfig {
    /// The defaults for a catalog sensor on a vehicle: process noise from the datasheet, the
    /// covariance every 4th sample, the sensor's output bounds ([`super::ImuLimits::of`]), 30 s
    /// static alignment with the heading from the GNSS course above 5 m/s, the stillness
    /// detector for zero-velocity updates at the start, and the non-holonomic constraint for a
    /// ground vehicle.
    pub fn for_sensor(sensor: &ImuSpec, vehicle: Vehicle) -> Self {
        let mut noise = ProcessNoise::from_spec(sensor, true);
        if vehicle == Vehicle::Ground {
            (noise.vehicle_motion_sigma_rad, noise.vehicle_motion_tau_s) = super::installation::VEHICLE_MOTION;
        }
        NavigatorConfig {
            noise,
            covariance_every: 4,
            lever_arm_b_m: Vec3::zeros(),
            alignment: AlignmentConfig {
                static_s: 30.0,
                // A multirotor points anywhere while it flies: its course is no heading.
                heading: match vehicle {
                    Vehicle::Multirotor => HeadingSource::Manoeuvres,
                    _ => HeadingSource::GnssCourse { min_speed_m_per_s: 5.0, sideslip_sigma_deg: 1.0 },
                },
                position: None,
            },
            gnss: GnssControlConfig::default(),
            zupt: Some(ZuptConfig {
                sigma_m_per_s: 0.02,
                window: 100,
                max_rate_rad_per_s: 0.05,
                max_accel_m_per_s2: 0.3,
                max_nav_accel_m_per_s2: 0.3,
                every: 10,
                // A car stops at junctions, a walker anywhere; an aircraft's stillness is
                // on the ground before it navigates.
                during_navigation: matches!(vehicle, Vehicle::Ground),
            }),
            nhc_sigma_m_per_s: matches!(vehicle, Vehicle::Ground).then_some(0.1),
            nhc_every: 10,
            installation: super::installation::InstallationConfig::DEFAULT,
            coast_after_s: 2.0,
            imu_limits: super::ImuLimits::of(sensor),
            imu_gap: ImuGapModel::DEFAULT,
            white_noise_from_rest: true,
            white_noise_forecasts: true,
        }
    }
}

/// Process-noise tuning in datasheet units; replaces the catalog's figures.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseTuning {
    /// Angle random walk (°/√h).
    pub arw_deg_per_sqrt_h: f64,
    /// Velocity random walk (m/s/√h).
    pub vrw_m_per_s_per_sqrt_h: f64,
    /// Gyro bias σ (°/h), Gauss–Markov.
    pub gyro_bias_deg_per_h: f64,
    /// Accelerometer bias σ (mGal), Gauss–Markov.
    pub accel_bias_mgal: f64,
    /// Scale-factor σ, gyro and accelerometer (ppm).
    pub scale_ppm: f64,
    /// Correlation time of the biases and scale factors (s).
    pub correlation_s: f64,
}

impl NoiseTuning {
    /// Set `noise` to this tuning (SI, the Gauss–Markov PSD from σ and τ).
    pub fn apply(&self, noise: &mut ProcessNoise) {
        noise.gyro_white = Vec3::repeat(self.arw_deg_per_sqrt_h * units::DEG_PER_SQRT_H);
        noise.accel_white = Vec3::repeat(self.vrw_m_per_s_per_sqrt_h * units::M_PER_S_PER_SQRT_H);
        noise.gyro_bias_initial_sigma = self.gyro_bias_deg_per_h * units::DEG_PER_H;
        noise.gyro_bias_tau_s = self.correlation_s;
        noise.gyro_bias_psd = gauss_markov_psd(noise.gyro_bias_initial_sigma, self.correlation_s);
        noise.accel_bias_initial_sigma = self.accel_bias_mgal * units::MILLI_GAL;
        noise.accel_bias_tau_s = self.correlation_s;
        noise.accel_bias_psd = gauss_markov_psd(noise.accel_bias_initial_sigma, self.correlation_s);
        noise.gyro_scale_sigma = self.scale_ppm * units::PPM;
        noise.accel_scale_sigma = self.scale_ppm * units::PPM;
        noise.scale_tau_s = self.correlation_s;
    }
}

/// The body's motion on a ground vehicle's wheels ([`NavigatorSettings::vehicle_motion`]).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VehicleMotion {
    /// Stationary σ (°).
    pub sigma_deg: f64,
    /// Correlation time (s).
    pub correlation_s: f64,
}

/// The settings (module docs). The keys and their units are listed in docs/daemon.md.
#[derive(Debug, Clone, Default, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NavigatorSettings {
    /// Catalog IMU whose datasheet figures set the process noise (the front end may give it
    /// another way, e.g. `gins sim --sensor`).
    pub sensor: Option<String>,
    /// `aircraft` (no vehicle constraints; the default) or `ground` (non-holonomic
    /// constraint). `gins replay --mode` decides it for a dataset.
    pub vehicle: Option<Vehicle>,
    /// Explicit process-noise tuning in datasheet units, instead of the catalog's.
    pub noise: Option<NoiseTuning>,
    /// Raise the white noise (ARW, VRW) of each body axis to what the levelling rest shows
    /// (never below the datasheet's or `noise`'s); on unless set false.
    pub white_noise_from_rest: Option<bool>,
    /// Rescale the white noise by the outage forecasts: a shadow run without GNSS for 10 s,
    /// scored against the next fix (never below what the filter started with, unless that was
    /// measured on the move: then down to the datasheet's); on unless set false.
    pub white_noise_forecasts: Option<bool>,
    /// Estimate the gyro and accelerometer misalignment (the off-diagonal sensing errors) as
    /// states; on for a part whose datasheet gives one (`false`: a filter of biases and scale
    /// factors only, as the peer filter is).
    pub misalignment_states: Option<bool>,
    /// Multiplies the receiver's σ (1 = as reported).
    pub sigma_scale: Option<f64>,
    /// Worst fix type fused (`none`, `fix2d`, `fix3d`, `dgnss`, `rtk_float`, `rtk_fixed`).
    pub min_fix: Option<FixType>,
    /// Fuse the GNSS velocity too.
    pub fuse_velocity: Option<bool>,
    /// The innovation gate's probability, in (0, 1]; 1 turns the gate off.
    pub gate_probability: Option<f64>,
    /// σ of the IMU's mounting angles relative to the vehicle (°): the prior of the mounting
    /// the filter estimates for the non-holonomic constraint (3° when not given).
    pub nhc_mounting_sigma_deg: Option<f64>,
    /// The point of the vehicle that does not slip sideways (a car's rear axle, its middle),
    /// from the IMU in the body frame (m, FRD); estimated from 0 ± 1.5 m when not given.
    pub nhc_point_b_m: Option<[f64; 3]>,
    /// σ of that point per axis (m); 0.1 m when the point is given, 1.5 m when not.
    pub nhc_point_sigma_m: Option<f64>,
    /// σ of the GNSS time tag's error (s), the prior of the offset the filter estimates
    /// (0.2 s when not given).
    pub gnss_time_offset_sigma_s: Option<f64>,
    /// The receiver's slow position wander, `{ sigma_m, vertical_sigma_m, correlation_s }`,
    /// for every fix type; the class figures of the fix type when not given.
    pub gnss_error: Option<super::installation::GnssErrorModel>,
    /// The body's motion on a ground vehicle's wheels, `{ sigma_deg, correlation_s }`: a
    /// Gauss–Markov process the constraint allows for (1° and 2 s when not given: a car).
    pub vehicle_motion: Option<VehicleMotion>,
    /// Propagate the covariance every this many IMU samples (1..=100).
    pub covariance_every: Option<u32>,
    /// Static alignment time (s).
    pub static_s: Option<f64>,
    /// Initial heading source.
    pub heading: Option<HeadingSource>,
    /// GNSS antenna in the body frame (m, FRD).
    pub lever_arm_b_m: Option<[f64; 3]>,
    /// Longest GNSS latency buffered and fused at the time of validity (s, 0..=5).
    pub max_delay_s: Option<f64>,
    /// A fix stamped later than the newest IMU sample by more than this is refused (s, 0..=5):
    /// its clock is not the IMU's.
    pub max_ahead_s: Option<f64>,
    /// 1σ of the vehicle's unseen acceleration while IMU data are missing (m/s²).
    pub gap_accel_sigma_m_per_s2: Option<f64>,
    /// 1σ of its unseen rotation rate then (°/s).
    pub gap_rate_sigma_deg_per_s: Option<f64>,
    /// Longest IMU gap carried across; after a longer one the solution resumes at the next
    /// fix (s).
    pub max_bridged_gap_s: Option<f64>,
}

/// A setting out of its range: the key, the value and what it must be.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{key} = {value}: must be {must}")]
pub struct SettingError {
    /// The key, as written in the file.
    pub key: &'static str,
    /// The value given.
    pub value: f64,
    /// The range, for the message.
    pub must: &'static str,
}

impl NavigatorSettings {
    /// The vehicle, `aircraft` when not given.
    pub fn vehicle(&self) -> Vehicle {
        self.vehicle.unwrap_or(Vehicle::Aircraft)
    }

    /// Apply the settings that are given to `c` (module docs), each checked against its range.
    pub fn apply(&self, c: &mut NavigatorConfig) -> Result<(), SettingError> {
        let check = |key, value: f64, ok: bool, must| if ok { Ok(value) } else { Err(SettingError { key, value, must }) };
        if let Some(n) = self.noise {
            let all = [n.arw_deg_per_sqrt_h, n.vrw_m_per_s_per_sqrt_h, n.gyro_bias_deg_per_h, n.accel_bias_mgal, n.scale_ppm];
            let worst = all.iter().copied().find(|v| !(v.is_finite() && *v >= 0.0)).unwrap_or(0.0);
            check("noise", worst, all.iter().all(|v| v.is_finite() && *v >= 0.0), "finite and not negative")?;
            check("noise.correlation_s", n.correlation_s, n.correlation_s.is_finite() && n.correlation_s > 0.0, "> 0")?;
            n.apply(&mut c.noise);
        }
        if let Some(on) = self.white_noise_from_rest {
            c.white_noise_from_rest = on;
        }
        if let Some(on) = self.white_noise_forecasts {
            c.white_noise_forecasts = on;
        }
        if let Some(on) = self.misalignment_states {
            c.noise.misalignment_states = on;
        }
        if let Some(k) = self.sigma_scale {
            c.gnss.sigma_scale = check("sigma_scale", k, k.is_finite() && k > 0.0, "> 0")?;
        }
        if let Some(f) = self.min_fix {
            c.gnss.min_fix = f;
        }
        if let Some(v) = self.fuse_velocity {
            c.gnss.fuse_velocity = v;
        }
        if let Some(p) = self.gate_probability {
            c.gnss.gate_probability = check("gate_probability", p, p > 0.0 && p <= 1.0, "in (0, 1]")?;
        }
        let i = &mut c.installation;
        if let Some(d) = self.nhc_mounting_sigma_deg {
            i.mounting_sigma_rad = check("nhc_mounting_sigma_deg", d, d.is_finite() && d >= 0.0, "finite and not negative")?.to_radians();
        }
        if let Some(l) = self.nhc_point_b_m {
            let worst = l.iter().copied().find(|v| !v.is_finite()).unwrap_or(0.0);
            check("nhc_point_b_m", worst, l.iter().all(|v| v.is_finite()), "finite")?;
            i.nhc_point_b_m = Some(Vec3::from(l));
            i.nhc_point_sigma_m = super::installation::InstallationConfig::MEASURED_POINT_SIGMA_M;
        }
        if let Some(s) = self.nhc_point_sigma_m {
            i.nhc_point_sigma_m = check("nhc_point_sigma_m", s, s.is_finite() && s >= 0.0, "finite and not negative")?;
        }
        if let Some(s) = self.gnss_time_offset_sigma_s {
            i.gnss_time_offset_sigma_s = check("gnss_time_offset_sigma_s", s, (0.0..=2.0).contains(&s), "in 0..=2")?;
        }
        if let Some(e) = self.gnss_error {
            check("gnss_error.sigma_m", e.sigma_m, e.sigma_m.is_finite() && e.sigma_m >= 0.0, "finite and not negative")?;
            let v = e.vertical_sigma_m.unwrap_or(0.0);
            check("gnss_error.vertical_sigma_m", v, v.is_finite() && v >= 0.0, "finite and not negative")?;
            check("gnss_error.correlation_s", e.correlation_s, e.correlation_s.is_finite() && e.correlation_s > 0.0, "> 0")?;
            i.gnss_error = Some(e);
        }
        if let Some(m) = self.vehicle_motion {
            check("vehicle_motion.sigma_deg", m.sigma_deg, m.sigma_deg.is_finite() && m.sigma_deg >= 0.0, "finite and not negative")?;
            check("vehicle_motion.correlation_s", m.correlation_s, m.correlation_s.is_finite() && m.correlation_s > 0.0, "> 0")?;
            (c.noise.vehicle_motion_sigma_rad, c.noise.vehicle_motion_tau_s) = (m.sigma_deg.to_radians(), m.correlation_s);
        }
        if let Some(k) = self.covariance_every {
            check("covariance_every", f64::from(k), (1..=100).contains(&k), "in 1..=100")?;
            c.covariance_every = k;
        }
        if let Some(t) = self.static_s {
            c.alignment.static_s = check("static_s", t, t.is_finite() && t > 0.0, "> 0")?;
        }
        if let Some(h) = self.heading {
            c.alignment.heading = h;
        }
        if let Some(l) = self.lever_arm_b_m {
            let worst = l.iter().copied().find(|v| !v.is_finite()).unwrap_or(0.0);
            check("lever_arm_b_m", worst, l.iter().all(|v| v.is_finite()), "finite")?;
            c.lever_arm_b_m = Vec3::from(l);
        }
        if let Some(d) = self.max_delay_s {
            c.gnss.max_delay_s = check("max_delay_s", d, (0.0..=5.0).contains(&d), "in 0..=5")?;
        }
        if let Some(d) = self.max_ahead_s {
            c.gnss.max_ahead_s = check("max_ahead_s", d, (0.0..=5.0).contains(&d), "in 0..=5")?;
        }
        let positive = |v: f64| v.is_finite() && v > 0.0;
        if let Some(a) = self.gap_accel_sigma_m_per_s2 {
            c.imu_gap.accel_sigma_m_per_s2 = check("gap_accel_sigma_m_per_s2", a, positive(a), "> 0")?;
        }
        if let Some(r) = self.gap_rate_sigma_deg_per_s {
            c.imu_gap.rate_sigma_rad_per_s = check("gap_rate_sigma_deg_per_s", r, positive(r), "> 0")?.to_radians();
        }
        if let Some(t) = self.max_bridged_gap_s {
            c.imu_gap.max_bridged_s = check("max_bridged_gap_s", t, positive(t), "> 0")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What is not given keeps the sensor's default; what is given arrives in SI; a value out
    /// of range is refused naming its key.
    #[test]
    fn settings_override_the_defaults_in_si_and_refuse_what_is_out_of_range() {
        let spec = ImuSpec::ideal();
        let defaults = NavigatorConfig::for_sensor(&spec, Vehicle::Aircraft);
        let mut c = defaults;
        NavigatorSettings::default().apply(&mut c).unwrap();
        assert_eq!(c, defaults);
        let text = "sigma_scale = 3\nmin_fix = \"rtk_fixed\"\ncovariance_every = 10\nnhc_mounting_sigma_deg = 2.0\n\
                    [noise]\narw_deg_per_sqrt_h = 0.2\nvrw_m_per_s_per_sqrt_h = 0.05\ngyro_bias_deg_per_h = 50.0\n\
                    accel_bias_mgal = 2000.0\nscale_ppm = 1000.0\ncorrelation_s = 3600.0\n";
        let s: NavigatorSettings = toml::from_str(text).unwrap();
        s.apply(&mut c).unwrap();
        assert_eq!((c.gnss.sigma_scale, c.gnss.min_fix, c.covariance_every), (3.0, FixType::RtkFixed, 10));
        assert!((c.installation.mounting_sigma_rad - 2f64.to_radians()).abs() < 1e-15);
        assert!((c.noise.gyro_white.x - 0.2 * std::f64::consts::PI / 180.0 / 60.0).abs() < 1e-15);
        assert!((c.noise.accel_bias_initial_sigma - 0.02).abs() < 1e-15, "2000 mGal = 0.02 m/s²");
        assert!((c.noise.gyro_bias_psd - 2.0 * c.noise.gyro_bias_initial_sigma.powi(2) / 3600.0).abs() < 1e-30);
        assert_eq!(c.alignment, defaults.alignment, "untouched");
        for (text, key) in [("gate_probability = 0.0", "gate_probability"), ("covariance_every = 0", "covariance_every"), ("static_s = -1.0", "static_s"), ("max_delay_s = 9.0", "max_delay_s")] {
            let s: NavigatorSettings = toml::from_str(text).unwrap();
            assert_eq!(s.apply(&mut c).unwrap_err().key, key, "{text}");
        }
        assert!(toml::from_str::<NavigatorSettings>("sigma_scal = 3").is_err(), "an unknown key is an error");
    }
}
