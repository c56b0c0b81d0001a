//! A recorded dataset (`config/datasets/*.toml`): where its IMU and GNSS files are, how the IMU
//! file is read (layout, units, clock, mounting), the navigator's settings for it and the
//! outage schedule it is scored on. Two measurements belong to the recording itself and live
//! here: the white noise of its rest period and the IMU clock's offset from GNSS time.

use crate::config::{parse_toml, ConfigError, Origin};
use crate::input::gnss_file::GnssStream;
use crate::input::imu_csv::{ImuClock, ImuCsvReader, ImuFormat, ImuLayout, ImuUnits, };
use crate::input::mounting::Mounting;
use crate::input::recording::Recording;
use anyhow::Context;
use gins_fusion::gnss_fix::FixType;
use gins_fusion::nav::NavigatorConfig;
use gins_fusion::time_offset::{ClockEstimate, TimeOffsetError, TimeOffsetEstimate};
use gins_fusion::units;
use gins_fusion::Vec3;
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// A dataset configuration (`config/datasets/*.toml`).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Dataset {
    /// Name.
    pub name: String,
    /// What it is.
    #[serde(default)]
    pub description: String,
    /// The generic IMU CSV (relative paths: to the working directory).
    pub imu: PathBuf,
    /// The GNSS file (RTKLIB .pos, UBX, NMEA).
    pub gnss: PathBuf,
    /// `rates` (t, accel, gyro; the default) or `increments` (t, Δθ, Δv: KF-GINS).
    #[serde(default)]
    pub imu_layout: ImuLayout,
    /// `as_logged` (the default) or `polled`: the rows are reads of a free-running sensor, so
    /// rows repeating the previous one are dropped and the times put on the sensor's clock
    /// ([`crate::input::sensor_clock`]), or `sensor_grid`: as `polled`, with the samples no read saw
    /// restored ([`crate::input::sensor_grid`]). Rate files only.
    #[serde(default)]
    pub imu_clock: ImuClock,
    /// Factors from the IMU file's units to SI (default: already SI), e.g.
    /// `{ accel_to_si = 9.80665, gyro_to_si = 0.017453292519943295 }` for g and °/s.
    #[serde(default)]
    pub imu_units: ImuUnits,
    /// Sensor frame → body FRD, rows of C_bs.
    #[serde(default)]
    pub sensor_to_body: Option<[[f64; 3]; 3]>,
    /// Added to IMU time stamps (s), after the clock drift is taken out: the offset at the
    /// first row.
    #[serde(default)]
    pub imu_time_offset_s: f64,
    /// How fast the IMU file's time stamps run against GNSS time (ppm; positive: fast), taken
    /// out about the first row ([`ImuCsvReader::with_clock_drift`]). Estimated with
    /// `--estimate-time-offset`.
    #[serde(default)]
    pub imu_clock_drift_ppm: f64,
    /// GNSS antenna in the body frame (m).
    #[serde(default)]
    pub lever_arm_b_m: [f64; 3],
    /// Catalog IMU for the noise model (overridden by `[noise]`).
    pub sensor: String,
    /// Explicit noise tuning (datasheet units).
    #[serde(default)]
    pub noise: Option<NoiseTuning>,
    /// Take the white-noise terms (ARW, VRW) from the recording's rest period instead: per body
    /// axis, the standard deviation of the rate and specific force over the first `static_s`
    /// seconds, times √dt. This is the vibration the installed IMU really sees (engine running:
    /// far above the datasheet, and far from equal on the three axes), measured once per
    /// recording — no per-window tuning.
    #[serde(default)]
    pub white_noise_from_rest: bool,
    /// Worst fix type fused (e.g. `rtk_fixed`).
    #[serde(default = "default_min_fix")]
    pub min_fix: FixType,
    /// Fuse the GNSS velocity.
    #[serde(default)]
    pub fuse_velocity: bool,
    /// Multiplies the receiver's σ.
    #[serde(default = "crate::config::one")]
    pub sigma_scale: f64,
    /// The innovation gate's probability (the navigator's default if absent); 1 turns the gate
    /// off, as in filters that fuse every fix (KF-GINS).
    #[serde(default)]
    pub gate_probability: Option<f64>,
    /// σ of the IMU's mounting angles relative to the vehicle (°), for the ground mode's
    /// non-holonomic constraint: a recorded installation's rotation is known only to a degree
    /// or two, which at speed V lets the body-frame lateral velocity be V·δ.
    #[serde(default = "default_mounting_sigma")]
    pub nhc_mounting_sigma_deg: f64,
    /// Propagate the covariance every this many IMU samples (the navigator's default if
    /// absent; the strapdown runs at every sample regardless).
    #[serde(default)]
    pub covariance_every: Option<u32>,
    /// Static alignment (s).
    #[serde(default = "default_static")]
    pub static_s: f64,
    /// Initial heading source (default: GNSS course above 5 m/s, 1° sideslip).
    #[serde(default)]
    pub heading: Option<gins_fusion::nav::HeadingSource>,
    /// The scoring schedule.
    pub outages: OutageScoring,
}

fn default_min_fix() -> FixType {
    FixType::Fix3d
}

/// 2°: a mounting rotation measured separately (the drive's comes from its source
/// repository's configuration), not estimated with the vehicle.
fn default_mounting_sigma() -> f64 {
    2.0
}

fn default_static() -> f64 {
    30.0
}

/// Noise tuning in datasheet units.
#[derive(Debug, Clone, Copy, Deserialize)]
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

/// The outage schedule of the scoring.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutageScoring {
    /// Start of the first window (s, GNSS time base).
    pub first_start_s: f64,
    /// Spacing of window starts (s).
    pub every_s: f64,
    /// Window lengths scored (s).
    pub durations_s: Vec<f64>,
    /// A window must end this long before the last RTK epoch (s).
    #[serde(default = "crate::config::one")]
    pub end_margin_s: f64,
}

/// Which constraints the navigator applies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum ReplayMode {
    /// UAV-style: no vehicle constraints.
    General,
    /// Ground vehicle: zero-velocity updates at stops and the non-holonomic constraint.
    Ground,
    /// On foot (a handheld or body-worn IMU): zero-velocity updates where the walker stops,
    /// no non-holonomic constraint (the IMU does not point along the walk).
    Pedestrian,
}

impl Dataset {
    /// Load a dataset file.
    pub fn load(path: &Path) -> Result<Self, ConfigError> {
        let origin = Origin::File(path.to_path_buf());
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read { origin: origin.clone(), source })?;
        parse_toml(&text, &origin)
    }

    /// White noise of the rest period per body axis: (ARW rad/√s, VRW m/s/√s), the standard
    /// deviations of each axis's rate and specific force times √dt.
    pub fn rest_white_noise(&self) -> anyhow::Result<(Vec3, Vec3)> {
        let mounting = self.mounting()?;
        let (mut n, mut sum_w, mut sum_w2, mut sum_f, mut sum_f2, mut sum_dt) = (0usize, Vec3::zeros(), Vec3::zeros(), Vec3::zeros(), Vec3::zeros(), 0.0);
        let mut start = None;
        for row in self.imu_reader()? {
            let Ok(raw) = row else { continue };
            let s = mounting.apply(&raw);
            let t0 = *start.get_or_insert(s.t_s);
            if s.t_s - t0 > self.static_s {
                break;
            }
            let (w, f) = (s.dtheta_b_rad / s.dt_s, s.dv_b_m_per_s / s.dt_s);
            sum_w += w;
            sum_w2 += w.component_mul(&w);
            sum_f += f;
            sum_f2 += f.component_mul(&f);
            sum_dt += s.dt_s;
            n += 1;
        }
        anyhow::ensure!(n > 10, "{}: too few samples in the first {} s to measure the rest noise", self.imu.display(), self.static_s);
        let k = n as f64;
        let std = |sum: Vec3, sum2: Vec3| (sum2 / k - (sum / k).component_mul(&(sum / k))).map(|v| v.max(0.0).sqrt());
        let dt = sum_dt / k;
        Ok((std(sum_w, sum_w2) * dt.sqrt(), std(sum_f, sum_f2) * dt.sqrt()))
    }

    /// The IMU clock's offset from GNSS time, estimated from the turn rates of the recording
    /// ([`gins_fusion::time_offset`]): the body z rate after the mounting rotation against the
    /// course rate of the fixes of quality `min_fix` or better, moving faster than 2 m/s;
    /// searched over ±1 s. The IMU times are read with the configured `imu_clock_drift_ppm`
    /// taken out and without the configured `imu_time_offset_s`. Returns one offset for the
    /// whole recording, and the line through the offsets of its 60 s segments (the drift left
    /// beyond the configured one, and the offset at the first sample), or why there is none.
    pub fn estimate_time_offset(&self) -> anyhow::Result<(TimeOffsetEstimate, Result<ClockEstimate, TimeOffsetError>)> {
        // Slower, the course of even RTK positions is noisy (2 cm over the 1 m between the
        // neighbours of a 4 Hz epoch: 0.02 rad); the estimate's σ says what is left.
        const MIN_SPEED_M_PER_S: f64 = 2.0;
        let rotation = Mounting::new(self.sensor_to_body, 0.0)?;
        let mut imu = Vec::new();
        for row in self.imu_reader()? {
            let Ok(raw) = row else { continue };
            let s = rotation.apply(&raw);
            imu.push((s.t_s, s.dtheta_b_rad.z / s.dt_s));
        }
        let mut fixes = GnssStream::open(&self.gnss)?;
        let mut gnss = Vec::new();
        let mut origin = None;
        while let Some(f) = fixes.next_fix()? {
            if f.fix >= self.min_fix {
                let o = *origin.get_or_insert(f.position);
                gnss.push((f.t_s, gins_fusion::earth::curvilinear_difference_n(&f.position, &o)));
            }
        }
        const SEARCH_S: f64 = 1.0;
        const SEGMENT_S: f64 = 60.0;
        let one = gins_fusion::time_offset::estimate(&imu, &gnss, SEARCH_S, MIN_SPEED_M_PER_S)?;
        Ok((one, gins_fusion::time_offset::estimate_clock(&imu, &gnss, SEGMENT_S, SEARCH_S, MIN_SPEED_M_PER_S)))
    }

    /// The navigator settings for a mode.
    pub fn navigator(&self, mode: ReplayMode) -> anyhow::Result<NavigatorConfig> {
        let sensor = crate::config::load_catalog(None)?.resolve(&self.sensor)?;
        let vehicle = match mode {
            ReplayMode::General | ReplayMode::Pedestrian => gins_fusion::sim::Vehicle::Aircraft,
            ReplayMode::Ground => gins_fusion::sim::Vehicle::Ground,
        };
        let mut c = crate::eval::experiment::default_navigator(&sensor, vehicle);
        c.alignment.static_s = self.static_s;
        if let Some(k) = self.covariance_every {
            anyhow::ensure!(k >= 1, "covariance_every must be at least 1");
            c.covariance_every = k;
        }
        if let Some(h) = self.heading {
            c.alignment.heading = h;
        }
        c.lever_arm_b_m = Vec3::from(self.lever_arm_b_m);
        c.gnss.min_fix = self.min_fix;
        c.gnss.fuse_velocity = self.fuse_velocity;
        c.gnss.sigma_scale = self.sigma_scale;
        if let Some(p) = self.gate_probability {
            anyhow::ensure!(p > 0.0 && p <= 1.0, "gate_probability must be in (0, 1], not {p}");
            c.gnss.gate_probability = p;
        }
        if let Some(n) = self.noise {
            let gm_psd = |sigma: f64, tau: f64| 2.0 * sigma * sigma / tau;
            c.noise.gyro_white = Vec3::repeat(n.arw_deg_per_sqrt_h * units::DEG_PER_SQRT_H);
            c.noise.accel_white = Vec3::repeat(n.vrw_m_per_s_per_sqrt_h * units::M_PER_S_PER_SQRT_H);
            c.noise.gyro_bias_initial_sigma = n.gyro_bias_deg_per_h * units::DEG_PER_H;
            c.noise.gyro_bias_tau_s = n.correlation_s;
            c.noise.gyro_bias_psd = gm_psd(c.noise.gyro_bias_initial_sigma, n.correlation_s);
            // 1 mGal = 1e-5 m/s².
            c.noise.accel_bias_initial_sigma = n.accel_bias_mgal * 1e-5;
            c.noise.accel_bias_tau_s = n.correlation_s;
            c.noise.accel_bias_psd = gm_psd(c.noise.accel_bias_initial_sigma, n.correlation_s);
            c.noise.gyro_scale_sigma = n.scale_ppm * 1e-6;
            c.noise.accel_scale_sigma = n.scale_ppm * 1e-6;
            c.noise.scale_tau_s = n.correlation_s;
        }
        if self.white_noise_from_rest {
            let (arw, vrw) = self.rest_white_noise()?;
            c.noise.gyro_white = arw;
            c.noise.accel_white = vrw;
        }
        if mode == ReplayMode::Ground {
            anyhow::ensure!(
                self.nhc_mounting_sigma_deg.is_finite() && self.nhc_mounting_sigma_deg >= 0.0,
                "nhc_mounting_sigma_deg = {}: must be finite and not negative",
                self.nhc_mounting_sigma_deg
            );
            c.nhc_mounting_sigma_rad = self.nhc_mounting_sigma_deg.to_radians();
        }
        if matches!(mode, ReplayMode::Ground | ReplayMode::Pedestrian) {
            // The default detector (see `experiment::default_navigator`), also while navigating.
            if let Some(z) = c.zupt.as_mut() {
                z.during_navigation = true;
            }
        }
        Ok(c)
    }

    /// The IMU file, opened in its layout and units.
    pub fn imu_reader(&self) -> anyhow::Result<ImuCsvReader<std::io::BufReader<std::fs::File>>> {
        let format = ImuFormat { layout: self.imu_layout, units: self.imu_units, clock: self.imu_clock, clock_drift_ppm: self.imu_clock_drift_ppm };
        format.open(&self.imu).with_context(|| self.imu.display().to_string())
    }

    /// The recording: IMU and GNSS in time order ([`crate::input::recording`]).
    pub fn recording(&self) -> anyhow::Result<Recording> {
        Recording::new(self.imu_reader()?, self.mounting()?, &self.gnss)
    }

    /// The mounting of the IMU.
    pub fn mounting(&self) -> anyhow::Result<Mounting> {
        Mounting::new(self.sensor_to_body, self.imu_time_offset_s)
    }
}

