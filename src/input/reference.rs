//! The reference trajectory a replay is scored against, read as a stream in time order.
//!
//! By default it is the RTK-fixed epochs of the dataset's own GNSS file: the drive scores
//! against its RTK. A dataset may instead name an independent `reference` — a trajectory
//! from another system (a tactical-grade INS, a post-processed solution) — so that a
//! recording whose GNSS input is not its truth can be scored:
//!
//! - a GNSS file gins reads (RTKLIB `.pos`, UBX, NMEA): its RTK-fixed epochs, as for the input;
//! - a `.csv` file: one epoch per line, comma-separated,
//!   `gps_time_s, lat_deg, lon_deg, h_m[, roll_deg, pitch_deg, yaw_deg]`, time on the GNSS
//!   file's time base, position of the GNSS antenna (the scorer applies the lever arm to the
//!   solution, not to the reference), ellipsoidal height, and optionally the attitude of the
//!   dataset's body frame (FRD; ZYX Euler angles, C_nb = R_z(yaw) R_y(pitch) R_x(roll)).
//!   The trajectory is taken as exact (σ 0). Lines that are empty or start with `#` are skipped, as is a first line that is not
//!   numbers (a header). Any other line that is not 4 or 7 finite numbers, or whose time is
//!   not after the previous line's, is an error naming the file and the line: a reference is
//!   the truth, and a truth with holes picked silently would score the wrong thing.

use crate::input::gnss_file::GnssStream;
use gins_fusion::earth::Geodetic;
use gins_fusion::gnss_fix::FixType;
use gins_fusion::Quat;
use std::path::{Path, PathBuf};

/// One reference epoch.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceEpoch {
    /// Time (s, the GNSS time base).
    pub t_s: f64,
    /// Position of the antenna.
    pub position: Geodetic,
    /// Attitude of the body frame (body → NED), where the reference gives one.
    pub q_nb: Option<Quat>,
    /// The reference's own horizontal σ (m): a GNSS fix's as reported; 0 for a CSV trajectory,
    /// taken as exact.
    pub sigma_horizontal_m: f64,
}

/// Why a reference file cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum ReferenceError {
    /// The file cannot be read.
    #[error("cannot read the reference {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A line is not 4 or 7 finite numbers.
    #[error("{path}:{line}: a reference line is gps_time_s, lat_deg, lon_deg, h_m[, roll_deg, pitch_deg, yaw_deg], got {got:?}")]
    Malformed {
        /// The file.
        path: PathBuf,
        /// Line number (1-based).
        line: usize,
        /// The line.
        got: String,
    },
    /// Time did not increase.
    #[error("{path}:{line}: time {t_s} s is not after the previous line's {previous_s} s")]
    TimeBackwards {
        /// The file.
        path: PathBuf,
        /// Line number (1-based).
        line: usize,
        /// Its time.
        t_s: f64,
        /// The line before's.
        previous_s: f64,
    },
}

/// A CSV reference (module docs), read by the csv crate: `#` comment lines and empty lines
/// skipped, fields trimmed.
pub struct CsvReference {
    path: PathBuf,
    records: csv::StringRecordsIntoIter<std::fs::File>,
    previous_s: f64,
    next: Option<ReferenceEpoch>,
}

impl CsvReference {
    fn open(path: &Path) -> Result<Self, ReferenceError> {
        let file = std::fs::File::open(path).map_err(|source| ReferenceError::Io { path: path.to_path_buf(), source })?;
        let reader = csv::ReaderBuilder::new().has_headers(false).flexible(true).comment(Some(b'#')).trim(csv::Trim::All).from_reader(file);
        Ok(Self { path: path.to_path_buf(), records: reader.into_records(), previous_s: f64::NEG_INFINITY, next: None })
    }

    /// Read up to the next epoch into `self.next` (None at the end).
    fn fill(&mut self) -> Result<(), ReferenceError> {
        while self.next.is_none() {
            let Some(record) = self.records.next() else { return Ok(()) };
            let record = record.map_err(|e| ReferenceError::Io { path: self.path.clone(), source: e.into() })?;
            let line = record.position().map_or(0, |p| p.line() as usize);
            let Some(epoch) = parse_record(&record) else {
                let header = line == 1 && record.get(0).is_some_and(|f| f.parse::<f64>().is_err());
                if header {
                    continue;
                }
                return Err(ReferenceError::Malformed { path: self.path.clone(), line, got: record.iter().collect::<Vec<_>>().join(",") });
            };
            if epoch.t_s <= self.previous_s {
                return Err(ReferenceError::TimeBackwards { path: self.path.clone(), line, t_s: epoch.t_s, previous_s: self.previous_s });
            }
            self.previous_s = epoch.t_s;
            self.next = Some(epoch);
        }
        Ok(())
    }
}

/// One CSV record as an epoch, or None if it is not 4 or 7 finite numbers.
fn parse_record(record: &csv::StringRecord) -> Option<ReferenceEpoch> {
    let v: Vec<f64> = record.iter().map(str::parse).collect::<Result<_, _>>().ok()?;
    if !(v.len() == 4 || v.len() == 7) || v.iter().any(|x| !x.is_finite()) {
        return None;
    }
    let position = Geodetic { lat_rad: v[1].to_radians(), lon_rad: v[2].to_radians(), h_m: v[3] };
    // nalgebra's from_euler_angles is the ZYX convention of the module docs.
    let q_nb = (v.len() == 7).then(|| Quat::from_euler_angles(v[4].to_radians(), v[5].to_radians(), v[6].to_radians()));
    Some(ReferenceEpoch { t_s: v[0], position, q_nb, sigma_horizontal_m: 0.0 })
}

/// The reference, whichever its source (module docs).
pub enum ReferenceStream {
    /// The RTK-fixed epochs of a GNSS file.
    Gnss(Box<GnssStream>),
    /// A CSV trajectory.
    Csv(CsvReference),
}

impl ReferenceStream {
    /// Open `path`: a `.csv` trajectory, or else a GNSS file's RTK-fixed epochs.
    pub fn open(path: &Path) -> anyhow::Result<Self> {
        if path.extension().is_some_and(|e| e.eq_ignore_ascii_case("csv")) {
            Ok(Self::Csv(CsvReference::open(path)?))
        } else {
            Ok(Self::Gnss(Box::new(GnssStream::open(path)?)))
        }
    }

    /// The next epoch before `t_s` (s), if there is one: what a scorer takes before the
    /// solution sample at `t_s` (an epoch at the sample's own time waits for the next).
    pub fn next_before(&mut self, t_s: f64) -> anyhow::Result<Option<ReferenceEpoch>> {
        match self {
            Self::Gnss(fixes) => {
                while let Some(f) = fixes.next_before(t_s)? {
                    if f.fix == FixType::RtkFixed {
                        return Ok(Some(ReferenceEpoch { t_s: f.t_s, position: f.position, q_nb: None, sigma_horizontal_m: f.sigma_horizontal_m() }));
                    }
                }
                Ok(None)
            }
            Self::Csv(csv) => {
                csv.fill()?;
                if csv.next.is_some_and(|e| e.t_s < t_s) {
                    return Ok(csv.next.take());
                }
                Ok(None)
            }
        }
    }

    /// The time of the last epoch (s), reading the stream to its end; −∞ if it has none.
    pub fn last_epoch_s(mut self) -> anyhow::Result<f64> {
        let mut last = f64::NEG_INFINITY;
        while let Some(e) = self.next_before(f64::INFINITY)? {
            last = e.t_s;
        }
        Ok(last)
    }

    /// Log what the stream refused, if anything (a GNSS file's records; a CSV refuses by error).
    pub fn log_refusals(&self) {
        if let Self::Gnss(fixes) = self {
            fixes.log_refusals();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(tag: &str, text: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("gins-reference-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("reference.csv");
        std::fs::write(&path, text).unwrap();
        path
    }

    /// A header, a comment, a position-only and an attitude line are read; the attitude is
    /// ZYX (yaw 90°: the body's x axis points east).
    #[test]
    fn a_csv_reference_reads_positions_and_attitudes() {
        let path = write("good", "gps_time_s,lat_deg,lon_deg,h_m,roll_deg,pitch_deg,yaw_deg\n# from a tactical INS\n100.0, 40.0, -105.0, 1600.0\n\n100.5,40.0,-105.0,1601,0,0,90\n");
        let mut r = ReferenceStream::open(&path).unwrap();
        let a = r.next_before(1e9).unwrap().unwrap();
        assert_eq!((a.t_s, a.position.h_m, a.q_nb), (100.0, 1600.0, None));
        assert!((a.position.lat_rad - 40f64.to_radians()).abs() < 1e-15);
        let b = r.next_before(100.5).unwrap();
        assert!(b.is_none(), "an epoch at the sample's own time waits for the next sample");
        let b = r.next_before(100.6).unwrap().unwrap();
        let x_n = b.q_nb.unwrap() * gins_fusion::Vec3::x();
        assert!((x_n - gins_fusion::Vec3::y()).norm() < 1e-12, "{x_n}");
        assert!(r.next_before(1e9).unwrap().is_none());
    }

    /// A malformed line and a time going backwards are errors naming the file and the line.
    #[test]
    fn a_bad_csv_reference_line_is_an_error_with_its_line() {
        for (tag, text, line) in [
            ("short", "100,40,-105\n", 1),
            ("nan", "100,40,-105,1600\n101,40,-105,NaN\n", 2),
            ("five", "100,40,-105,1600,3\n", 1),
            ("backwards", "100,40,-105,1600\n99,40,-105,1600\n", 2),
        ] {
            let path = write(tag, text);
            let mut r = ReferenceStream::open(&path).unwrap();
            let err = loop {
                match r.next_before(1e9) {
                    Ok(Some(_)) => continue,
                    Ok(None) => panic!("{tag}: read to the end"),
                    Err(e) => break e.to_string(),
                }
            };
            assert!(err.contains(&format!("reference.csv:{line}:")), "{tag}: {err}");
        }
    }
}
