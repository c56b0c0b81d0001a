//! The daemon's configuration (`config/gins.toml`, embedded as the default): who it is on the
//! bus, what it reads, how the navigator is set up and how often it publishes. Every table
//! rejects unknown keys, so a misspelt key is an error naming the file, line and key before
//! anything starts.

use crate::config::{parse_toml, ConfigError, Origin};
use crate::input::imu_csv::{ImuClock, ImuFormat, ImuLayout, ImuUnits};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// The shipped default: the simulated UAV, paced in real time, with outages.
pub const EMBEDDED_DAEMON_CONFIG: &str = include_str!("../../config/gins.toml");

/// How fast file and simulated sources play.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Speed {
    /// A multiple of real time (1 = real time).
    Factor(f64),
    /// As fast as the solver takes it (sources wait on the bounded queue; nothing drops).
    Max,
}

impl std::str::FromStr for Speed {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s == "max" {
            return Ok(Speed::Max);
        }
        match s.parse::<f64>() {
            Ok(x) if x.is_finite() && x > 0.0 => Ok(Speed::Factor(x)),
            _ => Err(format!("speed {s:?}: expected a positive number or \"max\"")),
        }
    }
}

impl<'de> Deserialize<'de> for Speed {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Number(f64),
            Text(String),
        }
        match Raw::deserialize(d)? {
            Raw::Number(x) => x.to_string().parse(),
            Raw::Text(s) => s.parse(),
        }
        .map_err(serde::de::Error::custom)
    }
}

/// The whole daemon configuration.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DaemonConfig {
    /// This instance's name: the key prefix is `gins/<name>` unless `zenoh.prefix` says else.
    pub name: String,
    /// The Zenoh session.
    #[serde(default)]
    pub zenoh: ZenohSettings,
    /// What is published how often.
    #[serde(default)]
    pub publish: PublishSettings,
    /// A sensor catalog file for `navigator.sensor` and the simulated source's `sensor`
    /// (default: the shipped config/sensors.toml).
    #[serde(default)]
    pub catalog: Option<PathBuf>,
    /// The navigator.
    pub navigator: NavigatorSettings,
    /// Queue sizes.
    #[serde(default)]
    pub queues: QueueSettings,
    /// The inputs (at least one).
    #[serde(rename = "source")]
    pub sources: Vec<SourceConfig>,
    /// Stop after this much input time (s); the command line's `--duration`.
    #[serde(default)]
    pub duration_s: Option<f64>,
    /// The live outage experiment: fixes of any source withheld on a schedule and scored
    /// (`crate::daemon::outages`).
    #[serde(default)]
    pub outages: Option<crate::daemon::outages::OutageSettings>,
    /// Outputs in other systems' formats (`crate::daemon::output`): MAVLink, ROS 2.
    #[serde(default, rename = "output")]
    pub outputs: Vec<crate::daemon::output::OutputConfig>,
    /// Where this configuration came from, for errors found after parsing.
    #[serde(skip, default = "embedded")]
    pub origin: Origin,
    /// The line of each `[[output]]`'s `kind`, in order.
    #[serde(skip)]
    pub output_lines: Vec<usize>,
}

fn embedded() -> Origin {
    Origin::Embedded("configuration")
}

/// Zenoh session settings. Without `config_file` the defaults are peer mode, listening on
/// `tcp/127.0.0.1:7447`, multicast scouting off; with it, only the keys given here override the
/// file.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ZenohSettings {
    /// `peer`, `client` or `router`.
    pub mode: Option<String>,
    /// Endpoints to listen on, e.g. `tcp/0.0.0.0:7447`.
    pub listen: Option<Vec<String>>,
    /// Endpoints (routers or peers) to connect to.
    pub connect: Option<Vec<String>>,
    /// UDP multicast scouting.
    pub multicast_scouting: Option<bool>,
    /// A full Zenoh json5 configuration (routers, TLS, access control).
    pub config_file: Option<PathBuf>,
    /// Key prefix (default `gins/<name>`).
    pub prefix: Option<String>,
}

/// Default listen endpoint.
pub const DEFAULT_ENDPOINT: &str = "tcp/127.0.0.1:7447";

/// Publication settings.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PublishSettings {
    /// Rate of `state` (Hz); at most the IMU rate (higher means every sample).
    #[serde(default = "default_state_rate")]
    pub state_rate_hz: f64,
    /// Publish one `innovation` record per GNSS update attempt.
    #[serde(default = "yes")]
    pub innovations: bool,
    /// Log the status line every second.
    #[serde(default = "yes")]
    pub log_status: bool,
}

fn default_state_rate() -> f64 {
    50.0
}

fn yes() -> bool {
    true
}

impl Default for PublishSettings {
    fn default() -> Self {
        Self { state_rate_hz: default_state_rate(), innovations: true, log_status: true }
    }
}

/// Navigator settings: the one schema of `gins_fusion::nav::settings`, shared with the
/// datasets and `gins sim`; `sensor` is required here.
pub use gins_fusion::nav::settings::NavigatorSettings;

/// Queue sizes (messages).
#[derive(Debug, Clone, Copy, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct QueueSettings {
    /// Sources → solver.
    #[serde(default = "default_input_queue")]
    pub input: usize,
}

fn default_max_payload() -> usize {
    crate::daemon::source::zenoh::DEFAULT_MAX_PAYLOAD_BYTES
}

fn default_input_queue() -> usize {
    4096
}

impl Default for QueueSettings {
    fn default() -> Self {
        Self { input: default_input_queue() }
    }
}

/// One input.
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum SourceConfig {
    /// A scenario flown by a catalog sensor with a simulated receiver.
    Sim {
        /// A scenario file or the name of a shipped one.
        scenario: String,
        /// Catalog IMU.
        sensor: String,
        /// GNSS rate (Hz).
        #[serde(default = "default_gnss_rate")]
        gnss_rate_hz: f64,
        /// Outage schedule (`gins sim --outages` syntax); default: 10, 30, 60 s windows.
        outages: Option<String>,
        /// Receiver latency (s).
        #[serde(default)]
        latency_s: f64,
        /// Seed of the sensor and receiver noise.
        #[serde(default = "default_seed")]
        seed: u64,
        /// Join the scenario at this time (s): what comes before is flown but not sent.
        #[serde(default)]
        start_s: f64,
        /// Pace.
        #[serde(default = "real_time")]
        speed: Speed,
    },
    /// Recorded files: an IMU text file ([`crate::input::imu_csv`]) and a GNSS file (RTKLIB .pos,
    /// UBX, NMEA).
    Replay {
        /// IMU file.
        imu: PathBuf,
        /// GNSS file.
        gnss: PathBuf,
        /// Rotation from the IMU's sensor frame to the body frame (FRD), rows of C_bs:
        /// ω_b = C_bs·ω_s, f_b = C_bs·f_s. Default: the identity (the sensor frame is FRD).
        #[serde(default)]
        sensor_to_body: Option<[[f64; 3]; 3]>,
        /// Added to the IMU time stamps to put them on the GNSS time base (s), after the clock
        /// drift is taken out: the offset at the first row.
        #[serde(default)]
        imu_time_offset_s: f64,
        /// How fast the IMU file's time stamps run against GNSS time (ppm; positive: fast),
        /// taken out about the first row ([`crate::input::imu_csv::ImuCsvReader::with_clock_drift`]).
        #[serde(default)]
        imu_clock_drift_ppm: f64,
        /// `rates` (t, accel, gyro) or `increments` (t, Δθ, Δv: KF-GINS).
        #[serde(default)]
        imu_layout: ImuLayout,
        /// Factors from the file's units to SI (default: already SI).
        #[serde(default)]
        imu_units: ImuUnits,
        /// `as_logged`, `polled` (rows of a polled sensor, repeats dropped and the times put
        /// on the sensor's clock, [`crate::input::sensor_clock`]) or `sensor_grid` (as `polled`, the
        /// samples no read saw restored, [`crate::input::sensor_grid`]; up to a second later). Rate
        /// files only.
        #[serde(default)]
        imu_clock: ImuClock,
        /// GNSS fixes to withhold (`gins sim --outages` syntax, on the GNSS file's time base):
        /// an outage-bridging experiment on a recording, through the daemon. Default: none.
        outages: Option<String>,
        /// Begin at this time of the files' time base (s): everything earlier is not played,
        /// as if the daemon were started there (moving or not). Default: the files' start.
        start_s: Option<f64>,
        /// Pace.
        #[serde(default = "real_time")]
        speed: Speed,
    },
    /// IMU samples and GNSS fixes published by other processes on `<prefix>/in/imu` and
    /// `<prefix>/in/gnss` (schemas `gins.imu/1`, `gins.gnss/1`).
    Zenoh {
        /// Larger payloads are refused unread (bytes).
        #[serde(default = "default_max_payload")]
        max_payload_bytes: usize,
    },
    /// MAVLink over UDP from a flight controller ([`crate::daemon::source::mavlink`]).
    Mavlink(crate::daemon::source::mavlink::MavlinkConfig),
}

fn default_gnss_rate() -> f64 {
    5.0
}

fn default_seed() -> u64 {
    1
}

fn real_time() -> Speed {
    Speed::Factor(1.0)
}

/// A replay source's IMU file and how it is read ([`SourceConfig::replay_imu`]).
#[derive(Debug, Clone, Copy)]
pub struct ReplayImu<'a> {
    /// The file.
    pub path: &'a Path,
    /// Its layout, units, clock and clock drift.
    pub format: ImuFormat,
    /// Rows of the sensor-to-body rotation.
    pub sensor_to_body: Option<[[f64; 3]; 3]>,
    /// Added to the time stamps (s).
    pub imu_time_offset_s: f64,
}

impl SourceConfig {
    /// A short name for logs and status.
    pub fn label(&self) -> String {
        match self {
            SourceConfig::Sim { scenario, .. } => format!("sim:{scenario}"),
            SourceConfig::Replay { imu, .. } => format!("replay:{}", imu.display()),
            SourceConfig::Zenoh { .. } => "zenoh".into(),
            SourceConfig::Mavlink(m) => format!("mavlink:{}", m.bind),
        }
    }

    /// A replay source's IMU file and how it is read; `None` for any other source.
    pub fn replay_imu(&self) -> Option<ReplayImu<'_>> {
        match self {
            SourceConfig::Replay { imu, sensor_to_body, imu_time_offset_s, imu_clock_drift_ppm, imu_layout, imu_units, imu_clock, .. } => Some(ReplayImu {
                path: imu,
                format: ImuFormat { layout: *imu_layout, units: *imu_units, clock: *imu_clock, clock_drift_ppm: *imu_clock_drift_ppm },
                sensor_to_body: *sensor_to_body,
                imu_time_offset_s: *imu_time_offset_s,
            }),
            _ => None,
        }
    }

    /// The pace of a paced source (sim, replay); `None` for a live one.
    pub fn speed(&self) -> Option<Speed> {
        match self {
            SourceConfig::Sim { speed, .. } | SourceConfig::Replay { speed, .. } => Some(*speed),
            SourceConfig::Zenoh { .. } | SourceConfig::Mavlink(_) => None,
        }
    }

    /// Override the pace of a paced source (sim, replay).
    pub fn set_speed(&mut self, pace: Speed) {
        if let SourceConfig::Sim { speed, .. } | SourceConfig::Replay { speed, .. } = self {
            *speed = pace;
        }
    }
}

impl DaemonConfig {
    /// The key prefix.
    pub fn prefix(&self) -> String {
        self.zenoh.prefix.clone().unwrap_or_else(|| format!("gins/{}", self.name))
    }

    /// The line of output `k`'s `kind`, when it was found.
    pub fn output_line(&self, k: usize) -> Option<usize> {
        self.output_lines.get(k).copied()
    }

    /// Parse and check a configuration text.
    pub fn parse(text: &str, origin: &Origin) -> Result<Self, ConfigError> {
        let mut c: DaemonConfig = parse_toml(text, origin)?;
        c.origin = origin.clone();
        c.output_lines = crate::daemon::output::output_lines(text);
        let invalid = |message: String| ConfigError::Invalid { origin: origin.clone(), line: None, message };
        if c.name.is_empty() || c.name.contains(['/', '*', '$', '?', '#']) {
            return Err(invalid(format!("name {:?}: must be non-empty, without / * $ ? #", c.name)));
        }
        if c.sources.is_empty() {
            return Err(invalid("no [[source]]: the daemon needs at least one input".into()));
        }
        if !c.publish.state_rate_hz.is_finite() || c.publish.state_rate_hz <= 0.0 {
            return Err(invalid(format!("publish.state_rate_hz = {}: must be > 0", c.publish.state_rate_hz)));
        }
        if c.queues.input == 0 {
            return Err(invalid("queues.input must be ≥ 1".into()));
        }
        for source in &c.sources {
            if let SourceConfig::Mavlink(m) = source {
                m.validate().map_err(|e| invalid(format!("mavlink source: {e}")))?;
            }
        }
        if c.outputs.len() > 64 {
            return Err(invalid(format!("{} [[output]]s: at most 64", c.outputs.len())));
        }
        for (k, o) in c.outputs.iter().enumerate() {
            o.validate().map_err(|e| ConfigError::Invalid { origin: origin.clone(), line: c.output_line(k), message: format!("output {}: {e}", o.label()) })?;
        }
        Ok(c)
    }

    /// Load from a file, or the embedded default.
    pub fn load(path: Option<&Path>) -> Result<Self, ConfigError> {
        match path {
            Some(p) => {
                let origin = Origin::File(p.to_path_buf());
                let text = std::fs::read_to_string(p).map_err(|source| ConfigError::Read { origin: origin.clone(), source })?;
                Self::parse(&text, &origin)
            }
            None => Self::parse(EMBEDDED_DAEMON_CONFIG, &Origin::Embedded("config/gins.toml")),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::daemon::source::mavlink::{GnssTime, ImuMessage};

    #[test]
    fn the_embedded_default_is_the_real_time_simulated_uav() {
        let c = DaemonConfig::load(None).unwrap();
        assert_eq!(c.prefix(), "gins/uav");
        assert!(matches!(c.sources.as_slice(), [SourceConfig::Sim { speed: Speed::Factor(s), .. }] if *s == 1.0));
    }

    #[test]
    fn an_unknown_key_names_file_line_and_key() {
        let text = EMBEDDED_DAEMON_CONFIG.replacen("state_rate_hz", "state_rate", 1);
        let line = text.lines().position(|l| l.starts_with("state_rate ")).unwrap() + 1;
        let msg = DaemonConfig::parse(&text, &Origin::File("g.toml".into())).unwrap_err().to_string();
        assert!(msg.starts_with(&format!("g.toml:{line}:")) && msg.contains("state_rate"), "{msg}");
    }

    #[test]
    fn a_mavlink_source_reads_its_table_and_refuses_unknown_keys() {
        let base = "name = \"t\"\n[navigator]\n[[source]]\nkind = \"mavlink\"\nbind = \"127.0.0.1:1\"\n";
        let c = DaemonConfig::parse(&format!("{base}imu = \"raw_imu\"\nraw_imu_units = \"ardupilot\"\ngnss_time = \"unix\"\nsysid = 1\n"), &Origin::Embedded("t")).unwrap();
        let [SourceConfig::Mavlink(m)] = c.sources.as_slice() else { panic!("{:?}", c.sources) };
        assert_eq!((m.imu, m.gnss_time, m.sysid), (ImuMessage::RawImu, GnssTime::Unix, Some(1)));
        for (extra, says) in [("imu = \"raw_imu\"\n", "raw_imu_units"), ("gnss_latency_s = 3.0\n", "gnss_latency_s"), ("imu_rate = 5\n", "imu_rate")] {
            let e = DaemonConfig::parse(&format!("{base}{extra}"), &Origin::Embedded("t")).unwrap_err().to_string();
            assert!(e.contains(says), "{extra}: {e}");
        }
    }

    #[test]
    fn speed_reads_numbers_and_max() {
        assert_eq!("max".parse::<Speed>(), Ok(Speed::Max));
        assert_eq!("2.5".parse::<Speed>(), Ok(Speed::Factor(2.5)));
        assert!("-1".parse::<Speed>().is_err() && "fast".parse::<Speed>().is_err());
    }
}
