//! RTKLIB `.pos` solution files (rnx2rtkp / rtkpost output, the format of the recordings in `data/`).
//!
//! Supported: geodetic output (`latitude(deg) longitude(deg) height(m)`), time as
//! `yyyy/mm/dd hh:mm:ss.sss` or `week tow`, in GPST or UTC (the header's time-system word).
//! Columns after the position: `Q ns sdn sde sdu sdne sdeu sdun age ratio`, and optionally
//! `vn ve vu sdvn sdve sdvu sdvne sdveu sdvun` (RTKLIB ≥ 2.4.3 with velocity output).
//!
//! Q → fix type: 1 fixed, 2 float, 3 SBAS and 4 DGPS → DGNSS, 5 single → 3D, 6 PPP → DGNSS.
//! σ: sdn, sde, sdu are RTKLIB's 1σ per axis (σ_D = sdu); velocity σ likewise, and velocity up
//! is negated into NED down. A velocity whose σ are zero (not estimated) is dropped from the
//! fix and counted.
//!
//! Each line parses on its own ([`PosParser::parse_line`]), so a bad line costs that line only
//! and its error names the line number.

use crate::fix::{FixError, FixType, GnssFix, ReadStats, ReportedAccuracy, Velocity};
use crate::time::GpsTime;
use gins_fusion::earth::Geodetic;
use gins_fusion::Vec3;

/// Why a `.pos` line produced no fix.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PosError {
    /// The header says the file is not in geodetic coordinates.
    #[error("line {line}: unsupported position format ({what}); gins reads latitude/longitude/height output")]
    Unsupported {
        /// 1-based line.
        line: usize,
        /// What the header named.
        what: String,
    },
    /// Too few columns, or a column that is not a number.
    #[error("line {line}: {why}")]
    Syntax {
        /// 1-based line.
        line: usize,
        /// What is wrong.
        why: String,
    },
    /// A Q value RTKLIB does not define.
    #[error("line {line}: unknown solution quality Q = {q}")]
    Quality {
        /// 1-based line.
        line: usize,
        /// The value.
        q: i64,
    },
    /// The numbers parse but are not a usable fix.
    #[error("line {line}: {source}")]
    Fix {
        /// 1-based line.
        line: usize,
        /// Why.
        source: FixError,
    },
}

impl PosError {
    /// A short stable key for counters.
    pub fn reason(&self) -> String {
        match self {
            PosError::Unsupported { .. } => "pos unsupported format".into(),
            PosError::Syntax { .. } => "pos syntax".into(),
            PosError::Quality { .. } => "pos unknown quality".into(),
            PosError::Fix { source, .. } => format!("pos rejected: {source}"),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum TimeSystem {
    Gpst,
    Utc,
}

/// Line-by-line `.pos` parser; remembers what the header said.
#[derive(Debug, Clone)]
pub struct PosParser {
    time_system: TimeSystem,
    unsupported: Option<String>,
    stats: ReadStats,
}

impl Default for PosParser {
    fn default() -> Self {
        Self::new()
    }
}

fn quality(q: i64) -> Option<FixType> {
    Some(match q {
        1 => FixType::RtkFixed,
        2 => FixType::RtkFloat,
        3 | 4 | 6 => FixType::Dgnss,
        5 => FixType::Fix3d,
        _ => return None,
    })
}

impl PosParser {
    /// A parser expecting GPST geodetic output until a header says otherwise.
    pub fn new() -> Self {
        Self { time_system: TimeSystem::Gpst, unsupported: None, stats: ReadStats::default() }
    }

    /// What has been decoded and skipped so far.
    pub fn stats(&self) -> &ReadStats {
        &self.stats
    }

    /// Parse one line (1-based `line` for messages). Header, comment and blank lines give
    /// `Ok(None)`; every outcome is counted in [`Self::stats`].
    pub fn parse_line(&mut self, line: usize, text: &str) -> Result<Option<GnssFix>, PosError> {
        let result = self.parse_inner(line, text);
        match &result {
            Ok(Some(_)) => self.stats.decoded += 1,
            Ok(None) => {}
            Err(e) => self.stats.skip(e.reason()),
        }
        result
    }

    fn parse_inner(&mut self, line: usize, text: &str) -> Result<Option<GnssFix>, PosError> {
        let t = text.trim();
        if t.is_empty() {
            return Ok(None);
        }
        if let Some(header) = t.strip_prefix('%') {
            self.read_header(header);
            return Ok(None);
        }
        if let Some(what) = &self.unsupported {
            return Err(PosError::Unsupported { line, what: what.clone() });
        }
        // The columns read: the 24 of a line with velocities at the most (a line may have more).
        let mut cols = [""; 24];
        let mut count = 0;
        for (slot, col) in cols.iter_mut().zip(t.split_ascii_whitespace()) {
            *slot = col;
            count += 1;
        }
        let cols = &cols[..count];
        let syntax = |why: String| PosError::Syntax { line, why };
        if cols.len() < 15 {
            return Err(syntax(format!("{} columns, a solution line has at least 15", cols.len())));
        }
        let num = |i: usize| -> Result<f64, PosError> {
            cols[i].parse::<f64>().map_err(|_| PosError::Syntax { line, why: format!("column {} '{}' is not a number", i + 1, cols[i]) })
        };
        let time = if cols[0].contains('/') {
            /// Exactly three parts of `text` between `sep`s.
            fn three(text: &str, sep: char) -> Option<[&str; 3]> {
                let mut parts = text.split(sep);
                let v = [parts.next()?, parts.next()?, parts.next()?];
                parts.next().is_none().then_some(v)
            }
            let parse = |s: &str| s.parse::<f64>().ok();
            match (three(cols[0], '/'), three(cols[1], ':')) {
                (Some([y, m, d]), Some([hh, mm, ss])) => {
                    let (y, m, d) = (y.parse::<i32>().ok(), m.parse::<u32>().ok(), d.parse::<u32>().ok());
                    let sod = parse(hh).zip(parse(mm)).zip(parse(ss)).map(|((h, mi), s)| h * 3600.0 + mi * 60.0 + s);
                    match (y, m, d, sod) {
                        (Some(y), Some(m @ 1..=12), Some(d @ 1..=31), Some(sod)) if (0.0..86_401.0).contains(&sod) => {
                            match self.time_system {
                                TimeSystem::Gpst => GpsTime::from_gpst(y, m, d, sod),
                                TimeSystem::Utc => GpsTime::from_utc(y, m, d, sod),
                            }
                        }
                        _ => None,
                    }
                }
                _ => None,
            }
            .ok_or_else(|| syntax(format!("bad date/time '{} {}'", cols[0], cols[1])))?
        } else {
            let week = num(0)?;
            let tow = num(1)?;
            if !((0.0..1e5).contains(&week) && week.fract() == 0.0 && (0.0..604_800.0).contains(&tow)) {
                return Err(syntax(format!("bad week/tow '{} {}'", cols[0], cols[1])));
            }
            GpsTime { week: week as u32, tow_s: tow }
        };
        let (lat, lon, h) = (num(2)?, num(3)?, num(4)?);
        let q = num(5)?;
        let fix = quality(q as i64).filter(|_| q.fract() == 0.0).ok_or(PosError::Quality { line, q: q as i64 })?;
        let ns = num(6)?;
        let sigma = Vec3::new(num(7)?, num(8)?, num(9)?);
        let mut velocity = None;
        if cols.len() >= 24 {
            let v_up = Vec3::new(num(15)?, num(16)?, num(17)?);
            let sv = Vec3::new(num(18)?, num(19)?, num(20)?);
            if sv.iter().all(|s| *s > 0.0) {
                velocity = Some(Velocity {
                    v_eb_n_m_per_s: Vec3::new(v_up.x, v_up.y, -v_up.z),
                    sigma_n_m_per_s: sv,
                    has_down: true,
                });
            } else {
                self.stats.skip("pos velocity without sigma (dropped)");
            }
        }
        let out = GnssFix {
            t_s: time.tow_s,
            week: Some(time.week),
            position: Geodetic::from_deg(lat, lon, h),
            sigma_pos_n_m: sigma,
            velocity,
            fix,
            satellites: (0.0..=255.0).contains(&ns).then_some(ns as u8),
            geoid_height_m: None,
            height_datum: gins_fusion::gnss_fix::HeightDatum::Ellipsoid,
            reported: ReportedAccuracy {
                horizontal_m: Some(sigma.xy().norm()),
                vertical_m: Some(sigma.z),
                speed_m_per_s: None,
                hdop: None,
            },
        };
        out.validate().map_err(|source| PosError::Fix { line, source })?;
        Ok(Some(out))
    }

    fn read_header(&mut self, header: &str) {
        let h = header.trim_start();
        // The column header line names the time system and the coordinates.
        if h.contains("latitude") || h.contains("ecef") || h.contains("e-baseline") {
            if h.starts_with("UTC") {
                self.time_system = TimeSystem::Utc;
            } else if h.starts_with("GPST") {
                self.time_system = TimeSystem::Gpst;
            } else {
                let word = h.split_whitespace().next().unwrap_or("?");
                self.unsupported = Some(format!("time system {word}"));
                return;
            }
            self.unsupported = (!h.contains("latitude")).then(|| "ECEF or baseline coordinates".to_string());
        }
    }
}

/// Parse a whole `.pos` text: the fixes of quality `min_fix` or better, with the counts of
/// everything passed over (lines below the quality threshold are counted as such).
pub fn read_pos(text: &str, min_fix: FixType) -> (Vec<GnssFix>, ReadStats) {
    let mut parser = PosParser::new();
    let mut fixes = Vec::new();
    let mut below = 0;
    for (i, line) in text.lines().enumerate() {
        if let Ok(Some(fix)) = parser.parse_line(i + 1, line) {
            if fix.fix >= min_fix {
                fixes.push(fix);
            } else {
                below += 1;
            }
        }
    }
    let mut stats = parser.stats().clone();
    if below > 0 {
        stats.decoded -= below;
        *stats.skipped.entry(format!("below quality {}", min_fix.name())).or_insert(0) += below;
    }
    (fixes, stats)
}

#[cfg(test)]
mod tests {
    use super::*;

    const HEADER: &str = "%  GPST            latitude(deg) longitude(deg) height(m) Q ns sdn(m) sde(m) sdu(m) sdne(m) sdeu(m) sdun(m) age(s) ratio vn(m/s) ve(m/s) vu(m/s) sdvn sdve sdvu sdvne sdveu sdvun";
    const LINE: &str = "2025/07/08 19:34:25.499 40.0966268 -105.1474483 1601.4590000 1.0000000 21.0000000 0.0098995 0.0098995 0.0100000 0.0000000 0.0000000 0.0000000 0.0000000 0.0000000 -0.0030000 -0.0050000 -0.0070000 0.0544472 0.0544472 0.0544472 0.0000000 0.0000000 0.0000000";

    #[test]
    fn a_solution_line_decodes_with_time_quality_sigma_and_velocity() {
        let mut p = PosParser::new();
        assert_eq!(p.parse_line(1, HEADER), Ok(None));
        let f = p.parse_line(2, LINE).unwrap().unwrap();
        assert_eq!(f.week, Some(2374));
        assert!((f.t_s - (2.0 * 86_400.0 + 19.0 * 3600.0 + 34.0 * 60.0 + 25.499)).abs() < 1e-6);
        assert_eq!(f.fix, FixType::RtkFixed);
        assert_eq!(f.satellites, Some(21));
        assert!((f.position.lat_rad.to_degrees() - 40.0966268).abs() < 1e-12);
        assert!((f.sigma_pos_n_m.z - 0.01).abs() < 1e-12);
        let v = f.velocity.unwrap();
        assert!((v.v_eb_n_m_per_s.z - 0.007).abs() < 1e-12, "up −0.007 is down +0.007");
    }

    #[test]
    fn bad_lines_name_their_line_and_do_not_stop_the_file() {
        let text = format!("{HEADER}\n{}\n{LINE}\n2025/07/08 19:34:25.999 400.0 -105.1 1601.4 1 21 0.01 0.01 0.01 0 0 0 0 0\n{}\n",
            LINE.replacen("1.0000000 21", "9.0000000 21", 1), &LINE[..40]);
        let (fixes, stats) = read_pos(&text, FixType::None);
        assert_eq!(fixes.len(), 1);
        assert_eq!(stats.skipped_total(), 3, "{stats:?}");
        let mut p = PosParser::new();
        let err = p.parse_line(7, &LINE[..40]).unwrap_err();
        assert!(err.to_string().starts_with("line 7:"), "{err}");
    }

    #[test]
    fn quality_filter_and_week_tow_format() {
        let float = LINE.replacen("1.0000000 21", "2.0000000 21", 1);
        let text = format!("{HEADER}\n{LINE}\n{float}\n");
        let (fixes, stats) = read_pos(&text, FixType::RtkFixed);
        assert_eq!(fixes.len(), 1);
        assert_eq!(stats.skipped.get("below quality fixed"), Some(&1));
        let weekly = "2374 243265.499 40.0966268 -105.1474483 1601.459 5 9 1.2 1.1 2.5 0 0 0 0 0";
        let f = PosParser::new().parse_line(1, weekly).unwrap().unwrap();
        assert_eq!((f.week, f.fix), (Some(2374), FixType::Fix3d));
        assert!(f.velocity.is_none());
    }

    #[test]
    fn ecef_output_is_refused_by_name() {
        let mut p = PosParser::new();
        p.parse_line(1, "%  GPST                  x-ecef(m)      y-ecef(m)      z-ecef(m)   Q  ns").unwrap();
        assert!(matches!(p.parse_line(2, LINE), Err(PosError::Unsupported { .. })));
    }
}
