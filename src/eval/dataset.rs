//! A recorded dataset (`config/datasets/*.toml`): where its IMU and GNSS files are, how the IMU
//! file is read (layout, units, clock, mounting), the navigator's settings for it and the
//! outage schedule it is scored on. One measurement belongs to the recording itself and lives
//! here: the IMU clock's offset from GNSS time. (The white noise of its rest is the navigator's
//! own, measured at its levelling rest: [`gins_fusion::nav::RestNoise`].)

use crate::config::{parse_toml, ConfigError, Origin};
use crate::input::gnss_file::GnssStream;
use crate::input::imu_csv::{ImuClock, ImuCsvReader, ImuFormat, ImuLayout, ImuUnits};
use crate::input::mounting::Mounting;
use crate::input::recording::Recording;
use crate::input::reference::ReferenceStream;
use anyhow::Context;
use gins_fusion::nav::settings::NavigatorSettings;
use gins_fusion::nav::NavigatorConfig;
use crate::eval::time_offset::{ClockEstimate, TimeOffsetError, TimeOffsetEstimate};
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
    /// The trajectory the replay is scored against, when it is not the GNSS file's own
    /// RTK-fixed epochs: a GNSS file's RTK-fixed epochs, or a CSV of GPS time, lat, lon, h and
    /// optionally roll, pitch, yaw from another system ([`crate::input::reference`]).
    #[serde(default)]
    pub reference: Option<PathBuf>,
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
    /// `gins dataset time-offset`.
    #[serde(default)]
    pub imu_clock_drift_ppm: f64,
    /// GNSS antenna in the body frame (m).
    #[serde(default)]
    pub lever_arm_b_m: [f64; 3],
    /// The navigator's settings: the same schema as the daemon's `[navigator]`
    /// ([`NavigatorSettings`]); `sensor` is required here.
    pub navigator: NavigatorSettings,
    /// The scoring schedule.
    pub outages: OutageScoring,
    /// Begin the replay at this GNSS time (s): everything earlier in the files is skipped, as
    /// if the recording started there, moving or not (`gins replay --start-s`; not a file key).
    #[serde(skip)]
    pub start_s: Option<f64>,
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
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, clap::ValueEnum)]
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
        let min_fix = self.base_navigator(gins_fusion::sim::Vehicle::Aircraft)?.gnss.min_fix;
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
            if f.fix >= min_fix {
                let o = *origin.get_or_insert(f.position);
                gnss.push((f.t_s, gins_fusion::earth::curvilinear_difference_n(&f.position, &o)));
            }
        }
        const SEARCH_S: f64 = 1.0;
        const SEGMENT_S: f64 = 60.0;
        let one = crate::eval::time_offset::estimate(&imu, &gnss, SEARCH_S, MIN_SPEED_M_PER_S)?;
        Ok((one, crate::eval::time_offset::estimate_clock(&imu, &gnss, SEGMENT_S, SEARCH_S, MIN_SPEED_M_PER_S)))
    }

    /// The navigator's settings applied to the sensor's defaults, with the dataset's lever
    /// arm; no rest-period noise yet.
    fn base_navigator(&self, vehicle: gins_fusion::sim::Vehicle) -> anyhow::Result<NavigatorConfig> {
        let settings = &self.navigator;
        let name = settings.sensor.as_deref().context("navigator.sensor: a dataset names its catalog IMU")?;
        anyhow::ensure!(settings.lever_arm_b_m.is_none(), "navigator.lever_arm_b_m: a dataset gives its lever arm once, as the top-level lever_arm_b_m");
        let sensor = crate::config::load_catalog(None)?.resolve(name)?;
        let mut c = NavigatorConfig::for_sensor(&sensor, vehicle);
        settings.apply(&mut c).context("navigator")?;
        c.lever_arm_b_m = Vec3::from(self.lever_arm_b_m);
        Ok(c)
    }

    /// The navigator settings for a mode: the dataset's settings (`base_navigator`) and the
    /// mode's constraints (the mode, not
    /// `navigator.vehicle`, decides the vehicle).
    pub fn navigator(&self, mode: ReplayMode) -> anyhow::Result<NavigatorConfig> {
        let vehicle = match mode {
            ReplayMode::General | ReplayMode::Pedestrian => gins_fusion::sim::Vehicle::Aircraft,
            ReplayMode::Ground => gins_fusion::sim::Vehicle::Ground,
        };
        let mut c = self.base_navigator(vehicle)?;
        if mode == ReplayMode::Pedestrian {
            // The default detector (see `NavigatorConfig::for_sensor`), also while navigating,
            // as a ground vehicle's is.
            if let Some(z) = c.zupt.as_mut() {
                z.during_navigation = true;
            }
        }
        Ok(c)
    }

    /// The IMU file, opened in its layout and units.
    pub fn imu_reader(&self) -> anyhow::Result<ImuCsvReader<std::io::BufReader<std::fs::File>>> {
        let format = ImuFormat { layout: self.imu_layout, units: self.imu_units, clock: self.imu_clock, clock_drift_ppm: self.imu_clock_drift_ppm };
        format.open(&self.imu)
    }

    /// The recording: IMU and GNSS in time order ([`crate::input::recording`]).
    pub fn recording(&self) -> anyhow::Result<Recording> {
        Recording::new(self.imu_reader()?, self.mounting()?, &self.gnss)
    }

    /// The reference trajectory: the `reference` file, or the GNSS file's RTK-fixed epochs.
    pub fn reference_stream(&self) -> anyhow::Result<ReferenceStream> {
        ReferenceStream::open(self.reference.as_deref().unwrap_or(&self.gnss))
    }

    /// The mounting of the IMU.
    pub fn mounting(&self) -> anyhow::Result<Mounting> {
        Mounting::new(self.sensor_to_body, self.imu_time_offset_s)
    }
}

