//! Replay of recorded data through the navigator and its scoring against RTK (issue 7's
//! schedule, so figures compare with the peer filters'):
//!
//! - outage windows of L s start at `first_start_s` and then every `every_s`, as long as a
//!   window ends at least `end_margin_s` before the last RTK epoch; GNSS epochs in (a, b] are
//!   withheld from the filter;
//! - the solution is scored at the RTK-fixed epochs ([`crate::score`]): per window the maximum
//!   and RMS horizontal error at the antenna and the filter's predicted σ; per L the mean of the
//!   per-window maxima; with GNSS, the RMS over the fixed epochs that were fused (a pass without
//!   outages).
//!
//! The IMU file is read as a stream and nothing per sample is kept, so memory stays flat on
//! inputs of any length.

use crate::config::{parse_toml, ConfigError, Origin};
use crate::imu_csv::{ImuClock, ImuCsvReader, ImuFormat, ImuLayout, ImuUnits, Mounting};
use crate::score::{Scorer, SolutionSample};
pub use crate::score::WindowScore;
use crate::solution::SolutionWriter;
use anyhow::Context;
use gins_fusion::gnss_fix::{FixType, GnssFix};
use gins_fusion::nav::{Mode, Navigator, NavigatorConfig};
use gins_fusion::eskf::control::Outcome;
use gins_fusion::eskf::state::POS;
use gins_fusion::eskf::MeasurementKind;
use gins_fusion::time_offset::{ClockEstimate, TimeOffsetError, TimeOffsetEstimate};
use gins_fusion::units;
use gins_fusion::Vec3;
use gins_gnss::outage::Window;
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
    /// ([`crate::sensor_clock`]), or `sensor_grid`: as `polled`, with the samples no read saw
    /// restored ([`crate::sensor_grid`]). Rate files only.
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
        let mut c = crate::experiment::default_navigator(&sensor, vehicle);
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

    /// The mounting of the IMU.
    pub fn mounting(&self) -> anyhow::Result<Mounting> {
        Mounting::new(self.sensor_to_body, self.imu_time_offset_s)
    }
}

/// A GNSS file read as a stream of fixes in file order, its format detected from its first
/// bytes: 64 kB at a time, so only one chunk's fixes are ever held. Records the readers refuse
/// are counted (the first is kept for the log).
pub struct GnssStream {
    file: std::fs::File,
    path: PathBuf,
    reader: gins_gnss::reader::AnyReader,
    chunk: Vec<u8>,
    ready: std::collections::VecDeque<GnssFix>,
    ended: bool,
    /// Records refused so far.
    pub refused: usize,
    /// The first refusal.
    pub first_refusal: Option<gins_gnss::reader::ReadError>,
}

impl GnssStream {
    /// Open `path` and detect its format.
    pub fn open(path: &Path) -> anyhow::Result<Self> {
        use std::io::Read;
        let mut file = std::fs::File::open(path).with_context(|| format!("cannot read {}", path.display()))?;
        let mut chunk = vec![0u8; 1 << 16];
        let mut filled = 0;
        while filled < chunk.len() {
            let n = file.read(&mut chunk[filled..]).with_context(|| format!("cannot read {}", path.display()))?;
            if n == 0 {
                break;
            }
            filled += n;
        }
        let format = gins_gnss::reader::detect(&chunk[..filled]).with_context(|| format!("{}: not a GNSS format gins reads (RTKLIB .pos, UBX, NMEA)", path.display()))?;
        let mut stream = Self {
            file,
            path: path.to_path_buf(),
            reader: gins_gnss::reader::AnyReader::new(format),
            chunk,
            ready: std::collections::VecDeque::new(),
            ended: false,
            refused: 0,
            first_refusal: None,
        };
        stream.feed(filled);
        Ok(stream)
    }

    fn feed(&mut self, n: usize) {
        let Self { reader, chunk, ready, refused, first_refusal, .. } = self;
        let mut sink = |x: Result<GnssFix, gins_gnss::reader::ReadError>| match x {
            Ok(f) => ready.push_back(f),
            Err(e) => {
                *refused += 1;
                first_refusal.get_or_insert(e);
            }
        };
        if n == 0 {
            reader.finish(&mut sink);
        } else {
            reader.push(&chunk[..n], &mut sink);
        }
    }

    /// The next fix without taking it.
    pub fn peek(&mut self) -> anyhow::Result<Option<&GnssFix>> {
        use std::io::Read;
        while self.ready.is_empty() && !self.ended {
            let n = self.file.read(&mut self.chunk).with_context(|| format!("cannot read {}", self.path.display()))?;
            self.ended = n == 0;
            self.feed(n);
        }
        Ok(self.ready.front())
    }

    /// The next fix.
    pub fn next_fix(&mut self) -> anyhow::Result<Option<GnssFix>> {
        self.peek()?;
        Ok(self.ready.pop_front())
    }
    /// Log the refused records, if any, with their count and the first.
    pub fn log_refusals(&self) {
        if let Some(e) = &self.first_refusal {
            tracing::warn!(file = %self.path.display(), refused = self.refused, first = %e, "GNSS records refused");
        }
    }
}

/// What a pass finds in the GNSS file: the first fix's time and the last RTK-fixed epoch's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GnssSpan {
    /// Time of the first fix (s).
    pub first_s: f64,
    /// Time of the last RTK-fixed fix (s); −∞ if there is none.
    pub last_rtk_s: f64,
}

impl Default for GnssSpan {
    /// Nothing seen yet.
    fn default() -> Self {
        Self { first_s: f64::NAN, last_rtk_s: f64::NEG_INFINITY }
    }
}

impl GnssSpan {
    /// Widen the span to take in `f`.
    pub fn include(&mut self, f: &GnssFix) {
        if self.first_s.is_nan() {
            self.first_s = f.t_s;
        }
        if f.fix == FixType::RtkFixed {
            self.last_rtk_s = self.last_rtk_s.max(f.t_s);
        }
    }
}

/// The span of the GNSS file `path`, read through once.
pub fn gnss_span(path: &Path) -> anyhow::Result<GnssSpan> {
    let mut fixes = GnssStream::open(path)?;
    let mut span = GnssSpan::default();
    while let Some(f) = fixes.next_fix()? {
        span.include(&f);
    }
    fixes.log_refusals();
    anyhow::ensure!(span.first_s.is_finite(), "{}: no usable fixes", path.display());
    Ok(span)
}

/// The windows of one length under the schedule.
pub fn windows(s: &OutageScoring, duration_s: f64, last_rtk_s: f64) -> Vec<Window> {
    (0..)
        .map(|k| Window { start_s: s.first_start_s + k as f64 * s.every_s, duration_s })
        .take_while(|w| w.end_s() <= last_rtk_s - s.end_margin_s + 1e-9)
        .collect()
}

/// One pass over the data.
#[derive(Debug, Clone, PartialEq)]
pub struct Pass {
    /// Per window.
    pub windows: Vec<WindowScore>,
    /// RMS horizontal error at fused RTK epochs outside windows, while navigating (m).
    pub rms_with_gnss_m: f64,
    /// IMU samples processed.
    pub imu_samples: u64,
    /// IMU rows refused.
    pub imu_refused: u64,
    /// IMU rows dropped as repeats of the previous row (`imu_clock = "polled"` or
    /// `"sensor_grid"`).
    pub imu_repeated: u64,
    /// IMU samples no read saw, restored on the sensor's grid (`imu_clock = "sensor_grid"`).
    pub imu_restored: crate::sensor_grid::GridCounts,
    /// The navigator's counters.
    pub counters: gins_fusion::nav::NavCounters,
    /// GNSS positions not fused, by reason ([`gins_fusion::eskf::control::RejectReason::name`]):
    /// the navigator's `gnss_rejected`, broken down.
    pub gnss_rejected_by_reason: std::collections::BTreeMap<&'static str, u64>,
    /// The fused GNSS positions' innovations: how many, Σ NIS and Σ log-likelihood
    /// −½ (NIS + ln det S + 3 ln 2π) (Harvey 1989, eq. 3.4.7).
    pub gnss_innovations: gins_fusion::eskf::control::InnovationSums,
    /// 1 Hz trace: (t, horizontal error to the latest RTK epoch or NaN, predicted σ_h, in window).
    pub trace: Vec<(f64, f64, f64, bool)>,
    /// The GNSS file's span.
    pub span: GnssSpan,
}

/// Replay the data once with `windows` withheld.
///
/// With `solution`, every IMU sample once navigating is written there ([`crate::solution`]).
pub fn pass(
    d: &Dataset,
    nav: NavigatorConfig,
    windows: &[Window],
    mut solution: Option<&mut SolutionWriter<Box<dyn std::io::Write + Send>>>,
    mut progress: impl FnMut(f64),
) -> anyhow::Result<Pass> {
    let mounting = d.mounting()?;
    let lever = Vec3::from(d.lever_arm_b_m);
    let mut navigator = Navigator::new(nav);
    // The GNSS file streamed once: each fix is fused (unless withheld) and, if RTK-fixed, kept
    // until the solution has passed its time to be scored. Memory stays flat whatever the
    // file's length.
    let mut fixes = GnssStream::open(&d.gnss)?;
    let mut scorer = Scorer::new(windows, lever);
    let (mut samples, mut refused) = (0u64, 0u64);
    let mut rejected_by_reason = std::collections::BTreeMap::new();
    let mut innovations = gins_fusion::eskf::control::InnovationSums::default();
    let mut trace = Vec::new();
    let mut next_trace_s = f64::NEG_INFINITY;
    let mut span = GnssSpan::default();
    let imu_bytes = std::fs::metadata(&d.imu).map_or(0, |m| m.len()).max(1) as f64;
    let mut imu = d.imu_reader()?;
    #[allow(clippy::while_let_on_iterator, reason = "the reader is asked for its position inside the loop")]
    while let Some(row) = imu.next() {
        let Some(sample) = mounting.apply_row(row)? else {
            refused += 1;
            continue;
        };
        // Fixes valid before this sample go in first: the state is then less than one IMU
        // interval before them and they are fused directly (the navigator moves its prediction
        // by v·Δt). Pushed after the sample they would each rewind the navigator to a snapshot
        // and re-run up to 8 samples — the path for fixes that really arrive late.
        while fixes.peek()?.is_some_and(|f| f.t_s < sample.t_s) {
            let f = fixes.next_fix()?.expect("peeked");
            if !windows.iter().any(|w| w.contains(f.t_s)) {
                navigator.push_gnss(&f);
            }
            span.include(&f);
            if f.fix == FixType::RtkFixed {
                scorer.push_reference(f);
            }
        }
        if navigator.push_imu(&sample).is_err() {
            refused += 1;
            continue;
        }
        samples += 1;
        for diagnostic in navigator.drain_diagnostics() {
            match (diagnostic.kind, diagnostic.outcome) {
                (MeasurementKind::GnssPosition, Outcome::Rejected(reason)) => {
                    *rejected_by_reason.entry(reason.name()).or_insert(0) += 1;
                }
                (MeasurementKind::GnssPosition, Outcome::Fused) => innovations.add(&diagnostic),
                _ => {}
            }
        }
        if let (Some(w), Some(f)) = (solution.as_deref_mut(), navigator.filter()) {
            w.write(f).context("cannot write the solution")?;
        }
        let Some(filter) = navigator.filter() else { continue };
        let n = &filter.nominal().nav;
        let sigma_h = || filter.sigma(POS.start).hypot(filter.sigma(POS.start + 1));
        let here = SolutionSample { t_s: n.t_s, position: n.position, q_nb: n.q_nb };
        scorer.push_solution(here, sigma_h, navigator.mode() == Mode::Navigating);
        if n.t_s >= next_trace_s {
            next_trace_s = n.t_s + 1.0;
            trace.push((n.t_s, scorer.last_error_m(), sigma_h(), windows.iter().any(|w| w.contains(n.t_s))));
            progress((imu.bytes_read() as f64 / imu_bytes).clamp(0.0, 1.0));
        }
    }
    // Fixes after the last IMU row are not fused, but they belong to the file's span.
    while let Some(f) = fixes.next_fix()? {
        span.include(&f);
    }
    fixes.log_refusals();
    anyhow::ensure!(span.first_s.is_finite(), "{}: no usable fixes", d.gnss.display());
    let (window_scores, rms_with_gnss_m) = scorer.finish();
    Ok(Pass {
        span,
        windows: window_scores,
        rms_with_gnss_m,
        imu_samples: samples,
        imu_refused: refused,
        imu_repeated: imu.repeated_rows(),
        imu_restored: imu.restored_samples(),
        counters: navigator.counters(),
        gnss_rejected_by_reason: rejected_by_reason,
        gnss_innovations: innovations,
        trace,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Streamed in 64 kB chunks, the drive's RTKLIB file and the walk's UBX log give exactly
    /// the fixes a whole-buffer read gives, in the same order.
    #[test]
    fn a_streamed_gnss_file_gives_the_fixes_of_a_whole_read() {
        for file in ["rtklib-drive/gnss_1934_sf.pos", "rtklib-walk/gnss_1730.ubx"] {
            let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("data").join(file);
            let bytes = std::fs::read(&path).unwrap();
            let (whole, _, _) = gins_gnss::reader::read_all(&bytes, gins_gnss::reader::detect(&bytes).unwrap());
            let mut stream = GnssStream::open(&path).unwrap();
            let mut streamed = Vec::new();
            while let Some(f) = stream.next_fix().unwrap() {
                streamed.push(f);
            }
            assert!(bytes.len() > 1 << 16, "{file}: more than one chunk");
            assert!(!whole.is_empty());
            assert_eq!(streamed, whole, "{file}");
        }
    }

    #[test]
    fn the_drive_schedule_has_six_six_and_five_windows() {
        // The recorded drive's last RTK-fixed epoch is at 243807.5 s of week.
        let s = OutageScoring { first_start_s: 243_323.0, every_s: 90.0, durations_s: vec![10.0, 30.0, 60.0], end_margin_s: 1.0 };
        let counts: Vec<usize> = s.durations_s.iter().map(|&l| windows(&s, l, 243_807.5).len()).collect();
        assert_eq!(counts, [6, 6, 5]);
        let w = windows(&s, 60.0, 243_807.5);
        assert_eq!((w[0].start_s, w[4].start_s, w[4].end_s()), (243_323.0, 243_683.0, 243_743.0));
    }
}
