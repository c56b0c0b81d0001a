//! Configuration files: TOML in datasheet units, parsed into the typed structs of the library
//! crates (which reject unknown keys), with errors that point at the file, line and key.
//!
//! The shipped files in `config/` are embedded in the binary ([`EMBEDDED_CATALOG`] and the
//! scenarios), so `gins` works from any directory; a path given on the command line replaces
//! the embedded file.

use gins_fusion::imu::spec::{Catalog, SpecError};
use gins_fusion::sim::Scenario;
use serde::de::DeserializeOwned;
use std::fmt;
use std::path::{Path, PathBuf};

/// The shipped sensor catalog.
pub const EMBEDDED_CATALOG: &str = include_str!("../config/sensors.toml");

/// The shipped scenarios, by name.
pub const EMBEDDED_SCENARIOS: [(&str, &str); 3] = [
    ("uav-survey", include_str!("../config/scenarios/uav-survey.toml")),
    ("ground-drive", include_str!("../config/scenarios/ground-drive.toml")),
    ("multirotor-inspection", include_str!("../config/scenarios/multirotor-inspection.toml")),
];

/// Where a configuration text came from, for messages.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Origin {
    /// A file on disk.
    File(PathBuf),
    /// A file embedded in the binary (its repository path).
    Embedded(&'static str),
}

impl fmt::Display for Origin {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Origin::File(p) => write!(f, "{}", p.display()),
            Origin::Embedded(p) => write!(f, "{p} (embedded)"),
        }
    }
}

/// A configuration error: which file, where in it, and what is wrong.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read.
    #[error("{origin}: cannot read")]
    Read {
        /// The file.
        origin: Origin,
        /// The I/O error.
        source: std::io::Error,
    },
    /// TOML syntax, an unknown key, a missing key or a wrong type.
    #[error("{origin}:{line}:{column}: {message}")]
    Parse {
        /// The file.
        origin: Origin,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// The parser's message (it names the key).
        message: String,
    },
    /// Parsed, but a value is out of range.
    #[error("{origin}{}: {message}", line.map(|l| format!(":{l}")).unwrap_or_default())]
    Invalid {
        /// The file.
        origin: Origin,
        /// The line of the offending entry, when it can be found.
        line: Option<usize>,
        /// What is wrong.
        message: String,
    },
    /// A name that is not there (a scenario or a sensor).
    #[error("{0}")]
    Unknown(String),
}

/// 1-based line and column of a byte offset.
fn line_column(text: &str, offset: usize) -> (usize, usize) {
    let before = &text[..offset.min(text.len())];
    let line = before.matches('\n').count() + 1;
    let column = before.rfind('\n').map_or(before.len(), |i| before.len() - i - 1) + 1;
    (line, column)
}

/// The serde default of a factor or margin that is 1 unless given.
pub(crate) fn one() -> f64 {
    1.0
}

/// Parse TOML into `T`, turning parser errors into [`ConfigError::Parse`] with file and line.
pub fn parse_toml<T: DeserializeOwned>(text: &str, origin: &Origin) -> Result<T, ConfigError> {
    toml::from_str(text).map_err(|e| {
        let (line, column) = e.span().map_or((1, 1), |s| line_column(text, s.start));
        ConfigError::Parse { origin: origin.clone(), line, column, message: e.message().trim().to_string() }
    })
}

/// The 1-based line on which `name = "<name>"` stands, to point a validation error at its entry.
fn line_of_name(text: &str, name: &str) -> Option<usize> {
    let needle = format!("\"{name}\"");
    text.lines().position(|l| l.trim_start().starts_with("name") && l.contains(&needle)).map(|i| i + 1)
}

fn read(path: &Path) -> Result<(String, Origin), ConfigError> {
    let origin = Origin::File(path.to_path_buf());
    std::fs::read_to_string(path).map(|t| (t, origin.clone())).map_err(|source| ConfigError::Read { origin, source })
}

/// A navigator settings file (the schema of the daemon's `[navigator]`), for `gins sim`.
pub fn load_navigator_settings(path: &Path) -> Result<gins_fusion::nav::settings::NavigatorSettings, ConfigError> {
    let (text, origin) = read(path)?;
    parse_toml(&text, &origin)
}

/// The sensor catalog from `path`, or the embedded one; validated entry by entry.
pub fn load_catalog(path: Option<&Path>) -> Result<Catalog, ConfigError> {
    let (text, origin) = match path {
        Some(p) => read(p)?,
        None => (EMBEDDED_CATALOG.to_string(), Origin::Embedded("config/sensors.toml")),
    };
    let catalog: Catalog = parse_toml(&text, &origin)?;
    catalog.validate().map_err(|e| {
        let name = match &e {
            SpecError::NoiseKeys { sensor, .. } | SpecError::Value { sensor, .. } => Some(sensor.clone()),
            SpecError::UnknownPart { imu, .. } => Some(imu.clone()),
            SpecError::UnknownImu(_) => None,
        };
        ConfigError::Invalid { line: name.and_then(|n| line_of_name(&text, &n)), origin: origin.clone(), message: e.to_string() }
    })?;
    Ok(catalog)
}

/// A scenario by file path, or by the name of a shipped one.
pub fn load_scenario(path_or_name: &str) -> Result<Scenario, ConfigError> {
    let (text, origin) = match EMBEDDED_SCENARIOS.iter().find(|(n, _)| *n == path_or_name) {
        Some((name, text)) => (text.to_string(), Origin::Embedded(embedded_scenario_path(name))),
        None if Path::new(path_or_name).exists() => read(Path::new(path_or_name))?,
        None => {
            let names: Vec<_> = EMBEDDED_SCENARIOS.iter().map(|(n, _)| *n).collect();
            return Err(ConfigError::Unknown(format!(
                "no scenario file '{path_or_name}' and no shipped scenario of that name (shipped: {})",
                names.join(", ")
            )));
        }
    };
    let scenario: Scenario = parse_toml(&text, &origin)?;
    scenario.trajectory().map_err(|e| ConfigError::Invalid { origin, line: None, message: e.to_string() })?;
    Ok(scenario)
}

fn embedded_scenario_path(name: &str) -> &'static str {
    match name {
        "uav-survey" => "config/scenarios/uav-survey.toml",
        "multirotor-inspection" => "config/scenarios/multirotor-inspection.toml",
        _ => "config/scenarios/ground-drive.toml",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_key_names_file_line_and_key() {
        let text = EMBEDDED_CATALOG.replacen("range_g = 50.0", "range_gee = 50.0", 1);
        let expected_line = text.lines().position(|l| l.starts_with("range_gee")).unwrap() + 1;
        let err = parse_toml::<Catalog>(&text, &Origin::File("my.toml".into())).unwrap_err();
        let msg = err.to_string();
        assert!(msg.starts_with(&format!("my.toml:{expected_line}:")), "{msg}");
        assert!(msg.contains("range_gee"), "{msg}");
    }

    #[test]
    fn invalid_value_points_at_the_entry() {
        let dir = std::env::temp_dir().join(format!("gins-config-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("sensors.toml");
        std::fs::write(&path, EMBEDDED_CATALOG.replacen("range_deg_per_s = 150.0", "range_deg_per_s = -150.0", 1)).unwrap();
        let msg = load_catalog(Some(&path)).unwrap_err().to_string();
        let line = EMBEDDED_CATALOG.lines().position(|l| l.contains("name = \"ADXRS150\"")).unwrap() + 1;
        assert!(msg.contains(&format!("sensors.toml:{line}: sensor 'ADXRS150': range_deg_per_s = -150")), "{msg}");
        std::fs::remove_dir_all(dir).ok();
    }

    #[test]
    fn shipped_files_load() {
        load_catalog(None).unwrap();
        for (name, _) in EMBEDDED_SCENARIOS {
            load_scenario(name).unwrap();
        }
        assert!(matches!(load_scenario("no-such-scenario"), Err(ConfigError::Unknown(_))));
    }
}
