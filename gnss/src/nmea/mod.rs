//! NMEA 0183: GGA, RMC, VTG and GST merged per epoch into one [`GnssFix`].
//!
//! Sentence syntax and checksums are in [`sentence`]; this module adds the stream and the
//! epoch logic. Sentences of one epoch share a UTC time (VTG has none and joins the current
//! epoch); an epoch is emitted when a sentence with a new time arrives, or at
//! [`NmeaReader::finish`]. Talkers GP, GN, GL, GA, BD/GB are accepted alike.
//!
//! Epoch → fix:
//! - position, fix quality, satellites, HDOP from GGA (required); ellipsoidal height =
//!   GGA altitude (MSL) + geoid separation;
//! - time of validity: the UTC time with the date of the latest RMC, to GPS time of week with
//!   the leap seconds of its date ([`crate::time::gps_minus_utc_s`]); an epoch before any RMC
//!   date is refused (no GPS time);
//! - σ: GST's latitude/longitude/altitude 1σ when present; otherwise σ_N = σ_E = HDOP·U/√2
//!   and σ_D = 2·HDOP·U/√2 with a user-range error U by fix type ([`uere_m`]) — the usual
//!   DOP approximation, documented so the filter's tuning can account for it;
//! - velocity from RMC (or VTG) speed and true course, horizontal only (`has_down = false`)
//!   with [`NMEA_VELOCITY_SIGMA_M_PER_S`] per axis, since NMEA reports no velocity accuracy.
//!
//! GGA quality → fix type: 1 → 3D, 2 and 3 → DGNSS, 4 → RTK fixed, 5 → RTK float; 0, 6
//! (dead reckoning), 7 (manual) and 8 (simulation) are not measured fixes and are refused.

use crate::fix::{FixError, FixType, GnssFix, ReadStats, ReportedAccuracy, Velocity};
use crate::time::{gps_minus_utc_at_gpst_s, GpsTime};
use chrono::{Datelike, NaiveDate, NaiveTime, Timelike};
use gins_fusion::earth::Geodetic;
use gins_fusion::Vec3;
use sentence::{Gga, Gst, Rmc, Sentence, SentenceError};

pub mod sentence;

/// Knot → m/s.
const KNOT_M_PER_S: f64 = 1852.0 / 3600.0;
/// Velocity σ per horizontal axis assumed for NMEA speed/course (m/s).
pub const NMEA_VELOCITY_SIGMA_M_PER_S: f64 = 0.2;
/// The longest line kept while waiting for its end; longer input is garbage (NMEA caps a
/// sentence at 82 characters; some receivers exceed it a little).
const MAX_LINE_BYTES: usize = 256;

/// User-range error assumed per fix type when there is no GST (m).
pub fn uere_m(fix: FixType) -> f64 {
    match fix {
        FixType::RtkFixed => 0.02,
        FixType::RtkFloat => 0.3,
        FixType::Dgnss => 1.0,
        _ => 3.0,
    }
}

/// Why NMEA input produced no fix.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum NmeaError {
    /// A line that does not start with `$`.
    #[error("not an NMEA sentence: {0:?}")]
    NotSentence(String),
    /// A sentence whose checksum does not match.
    #[error("NMEA checksum mismatch (computed {computed:#04x}, found {found:#04x})")]
    Checksum {
        /// Computed over the sentence.
        computed: u8,
        /// Written in it.
        found: u8,
    },
    /// A sentence the parser could not read.
    #[error("malformed NMEA sentence: {0}")]
    Malformed(String),
    /// An epoch without GGA (no position).
    #[error("epoch {0} has no GGA")]
    NoPosition(String),
    /// An epoch before any RMC gave the date: no GPS time can be formed.
    #[error("epoch {0} before any RMC date: no GPS time")]
    NoDate(String),
    /// The epoch decoded but is not a usable fix.
    #[error("NMEA fix rejected: {0}")]
    Fix(#[from] FixError),
    /// The stream ended inside a line.
    #[error("stream ended inside a sentence ({bytes} bytes)")]
    Truncated {
        /// Bytes of the unfinished line.
        bytes: usize,
    },
}

impl NmeaError {
    /// A short stable key for counters.
    pub fn reason(&self) -> String {
        match self {
            NmeaError::NotSentence(_) => "nmea not a sentence".into(),
            NmeaError::Checksum { .. } => "nmea checksum".into(),
            NmeaError::Malformed(_) => "nmea malformed".into(),
            NmeaError::NoPosition(_) => "nmea epoch without gga".into(),
            NmeaError::NoDate(_) => "nmea epoch without date".into(),
            NmeaError::Fix(e) => format!("nmea rejected: {e}"),
            NmeaError::Truncated { .. } => "nmea truncated".into(),
        }
    }
}

#[derive(Debug, Default)]
struct Epoch {
    time: Option<NaiveTime>,
    gga: Option<Gga>,
    rmc: Option<Rmc>,
    course_speed: Option<(Option<f64>, Option<f64>)>,
    gst: Option<Gst>,
}

/// A streaming NMEA reader (module docs).
#[derive(Debug, Default)]
pub struct NmeaReader {
    line: Vec<u8>,
    epoch: Epoch,
    date: Option<NaiveDate>,
    stats: ReadStats,
}

impl NmeaReader {
    /// A reader with no history.
    pub fn new() -> Self {
        Self::default()
    }

    /// What has been decoded and skipped so far.
    pub fn stats(&self) -> &ReadStats {
        &self.stats
    }

    /// Feed a chunk of bytes; completed epochs and per-sentence errors go to `sink` in stream
    /// order.
    pub fn push(&mut self, bytes: &[u8], mut sink: impl FnMut(Result<GnssFix, NmeaError>)) {
        for &b in bytes {
            if b == b'\n' {
                let line = std::mem::take(&mut self.line);
                self.sentence(&line, &mut sink);
            } else if self.line.len() < MAX_LINE_BYTES {
                self.line.push(b);
            } else if self.line.len() == MAX_LINE_BYTES {
                // Too long to be a sentence: keep the marker length, report at the line end.
                self.line.push(b);
            }
        }
    }

    /// End of stream: emit the pending epoch; report an unfinished line.
    pub fn finish(&mut self, mut sink: impl FnMut(Result<GnssFix, NmeaError>)) {
        if !self.line.is_empty() {
            let line = std::mem::take(&mut self.line);
            if line.last() == Some(&b'\r') || line.starts_with(b"$") && line.contains(&b'*') && line.len() > 6 {
                self.sentence(&line, &mut sink);
            } else {
                self.emit(Err(NmeaError::Truncated { bytes: line.len() }), &mut sink);
            }
        }
        let epoch = std::mem::take(&mut self.epoch);
        if epoch.time.is_some() || epoch.gga.is_some() {
            let r = self.epoch_fix(epoch);
            self.emit(r, &mut sink);
        }
    }

    fn emit(&mut self, r: Result<GnssFix, NmeaError>, sink: &mut impl FnMut(Result<GnssFix, NmeaError>)) {
        match &r {
            Ok(_) => self.stats.decoded += 1,
            Err(e) => self.stats.skip(e.reason()),
        }
        sink(r);
    }

    fn sentence(&mut self, raw: &[u8], sink: &mut impl FnMut(Result<GnssFix, NmeaError>)) {
        let text = String::from_utf8_lossy(raw);
        let text = text.trim_end_matches(['\r', '\n', ' ']).trim_start();
        if text.is_empty() {
            return;
        }
        if !text.starts_with('$') || raw.len() > MAX_LINE_BYTES {
            let shown: String = text.chars().take(40).collect();
            self.emit(Err(NmeaError::NotSentence(shown)), sink);
            return;
        }
        let parsed = match sentence::parse(text) {
            Ok(p) => p,
            Err(SentenceError::Checksum { computed, found }) => {
                self.emit(Err(NmeaError::Checksum { computed, found }), sink);
                return;
            }
            Err(SentenceError::Unsupported(kind)) => {
                self.stats.skip(format!("nmea {} (not used)", kind.get(2..).unwrap_or(&kind)));
                return;
            }
            Err(e) => {
                self.emit(Err(NmeaError::Malformed(e.to_string())), sink);
                return;
            }
        };
        let time = match &parsed {
            Sentence::Gga(g) => g.time,
            Sentence::Rmc(r) => r.time,
            Sentence::Gst(g) => g.time,
            Sentence::Vtg(_) => None,
        };
        if let Some(t) = time {
            if self.epoch.time.is_some_and(|current| current != t) {
                let done = std::mem::take(&mut self.epoch);
                let r = self.epoch_fix(done);
                self.emit(r, sink);
            }
            self.epoch.time = Some(t);
        }
        match parsed {
            Sentence::Gga(g) => self.epoch.gga = Some(g),
            Sentence::Rmc(r) => {
                if let Some(d) = r.date {
                    self.date = Some(d);
                }
                if r.valid {
                    self.epoch.course_speed = Some((r.course_deg, r.speed_knots));
                }
                self.epoch.rmc = Some(r);
            }
            Sentence::Vtg(v) => {
                if self.epoch.course_speed.is_none() {
                    self.epoch.course_speed = Some((v.course_deg, v.speed_knots));
                }
            }
            Sentence::Gst(g) => self.epoch.gst = Some(g),
        }
    }

    fn epoch_fix(&self, e: Epoch) -> Result<GnssFix, NmeaError> {
        let label = e.time.map_or_else(|| "?".to_string(), |t| t.format("%H:%M:%S%.3f").to_string());
        let gga = e.gga.ok_or_else(|| NmeaError::NoPosition(label.clone()))?;
        let time = gga.time.or(e.time).ok_or_else(|| NmeaError::NoPosition(label.clone()))?;
        let date = e.rmc.as_ref().and_then(|r| r.date).or(self.date).ok_or_else(|| NmeaError::NoDate(label.clone()))?;
        let fix = match gga.quality {
            1 => FixType::Fix3d,
            2 | 3 => FixType::Dgnss,
            4 => FixType::RtkFixed,
            5 => FixType::RtkFloat,
            _ => return Err(FixError::NoFix.into()),
        };
        let (lat, lon) = match (gga.lat_deg, gga.lon_deg) {
            (Some(lat), Some(lon)) => (lat, lon),
            _ => return Err(FixError::NoFix.into()),
        };
        let height = gga.altitude_msl_m.unwrap_or(f64::NAN) + gga.geoid_separation_m.unwrap_or(0.0);
        let sod = f64::from(time.num_seconds_from_midnight()) + f64::from(time.nanosecond()) * 1e-9;
        let gps = GpsTime::from_utc(date.year(), date.month(), date.day(), sod).ok_or(FixError::NonFinite("time"))?;
        let hdop = gga.hdop;
        let sigma = match &e.gst {
            Some(Gst { lat_sigma_m: Some(n), lon_sigma_m: Some(east), alt_sigma_m: Some(d), .. }) => Vec3::new(*n, *east, *d),
            _ => {
                let h = hdop.unwrap_or(1.0) * uere_m(fix) / 2f64.sqrt();
                Vec3::new(h, h, 2.0 * h)
            }
        };
        let velocity = match e.course_speed {
            Some((course, Some(knots))) => {
                let speed = knots * KNOT_M_PER_S;
                let course = course.map(f64::to_radians);
                match course {
                    Some(c) => Some(Vec3::new(speed * c.cos(), speed * c.sin(), 0.0)),
                    None if speed < 0.01 => Some(Vec3::zeros()),
                    None => None,
                }
            }
            _ => None,
        }
        .map(|v| Velocity {
            v_eb_n_m_per_s: v,
            sigma_n_m_per_s: Vec3::new(NMEA_VELOCITY_SIGMA_M_PER_S, NMEA_VELOCITY_SIGMA_M_PER_S, NMEA_VELOCITY_SIGMA_M_PER_S),
            has_down: false,
        });
        let out = GnssFix {
            t_s: gps.tow_s,
            week: Some(gps.week),
            position: Geodetic::from_deg(lat, lon, height),
            sigma_pos_n_m: sigma,
            velocity,
            fix,
            satellites: gga.satellites.map(|n| n.min(255) as u8),
            geoid_height_m: gga.geoid_separation_m,
            // Without the separation, GGA's height is above the geoid.
            height_datum: match gga.geoid_separation_m {
                Some(_) => gins_fusion::gnss_fix::HeightDatum::Ellipsoid,
                None => gins_fusion::gnss_fix::HeightDatum::MeanSeaLevel,
            },
            reported: ReportedAccuracy {
                horizontal_m: e.gst.as_ref().and_then(|g| Some(g.lat_sigma_m?.hypot(g.lon_sigma_m?))),
                vertical_m: e.gst.as_ref().and_then(|g| g.alt_sigma_m),
                speed_m_per_s: None,
                hdop,
            },
        };
        out.validate()?;
        Ok(out)
    }
}

/// NMEA sentences (GGA, RMC, GST, each with its checksum and CRLF) that describe a fix — for
/// tests, benchmarks and simulated receivers that speak NMEA. The fix's GPS time becomes UTC
/// with the leap seconds in force then ([`gps_minus_utc_at_gpst_s`]); the height is written as
/// MSL altitude with zero geoid separation.
pub fn format_epoch(fix: &GnssFix, talker: &str) -> String {
    let week = fix.week.unwrap_or(0);
    let gpst = f64::from(week) * crate::time::SECONDS_PER_WEEK + fix.t_s;
    let total = gpst - gps_minus_utc_at_gpst_s(gpst);
    let days = (total / 86_400.0).floor();
    let sod = total - days * 86_400.0;
    let date = NaiveDate::from_ymd_opt(1980, 1, 6).and_then(|d| d.checked_add_days(chrono::Days::new(days as u64)));
    let (hh, mm, ss) = ((sod / 3600.0).floor(), ((sod % 3600.0) / 60.0).floor(), sod % 60.0);
    let time = format!("{:02}{:02}{:06.3}", hh as u32, mm as u32, ss);
    let (lat, lon) = (fix.position.lat_rad.to_degrees(), fix.position.lon_rad.to_degrees());
    let angle = |v: f64, width: usize| {
        let a = v.abs();
        let deg = a.floor();
        format!("{:0width$}{:010.7}", deg as u32, (a - deg) * 60.0, width = width)
    };
    let quality = match fix.fix {
        FixType::None => 0,
        FixType::Fix2d | FixType::Fix3d => 1,
        FixType::Dgnss => 2,
        FixType::RtkFixed => 4,
        FixType::RtkFloat => 5,
    };
    let ns = |v: f64| if v >= 0.0 { "N" } else { "S" };
    let ew = |v: f64| if v >= 0.0 { "E" } else { "W" };
    let (speed_knots, course_deg) = fix.velocity.map_or((0.0, 0.0), |v| {
        let h = v.v_eb_n_m_per_s.xy();
        (h.norm() / KNOT_M_PER_S, h.y.atan2(h.x).to_degrees().rem_euclid(360.0))
    });
    let date_str = date.map_or_else(|| "010180".to_string(), |d| d.format("%d%m%y").to_string());
    let bodies = [
        format!(
            "{talker}GGA,{time},{},{},{},{},{quality},{:02},{:.1},{:.3},M,0.0,M,,",
            angle(lat, 2),
            ns(lat),
            angle(lon, 3),
            ew(lon),
            fix.satellites.unwrap_or(0),
            fix.reported.hdop.unwrap_or(0.8),
            fix.position.h_m
        ),
        format!(
            "{talker}RMC,{time},A,{},{},{},{},{speed_knots:.3},{course_deg:.2},{date_str},,,A",
            angle(lat, 2),
            ns(lat),
            angle(lon, 3),
            ew(lon)
        ),
        format!(
            "{talker}GST,{time},{:.3},{:.3},{:.3},0.0,{:.3},{:.3},{:.3}",
            fix.sigma_horizontal_m(),
            fix.sigma_pos_n_m.x.max(fix.sigma_pos_n_m.y),
            fix.sigma_pos_n_m.x.min(fix.sigma_pos_n_m.y),
            fix.sigma_pos_n_m.x,
            fix.sigma_pos_n_m.y,
            fix.sigma_pos_n_m.z
        ),
    ];
    bodies
        .iter()
        .map(|b| {
            format!("${b}*{:02X}\r\n", sentence::checksum(b))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fix::tests::sample_fix;

    fn read_all(text: &str) -> (Vec<GnssFix>, Vec<NmeaError>) {
        let mut r = NmeaReader::new();
        let (mut ok, mut err) = (Vec::new(), Vec::new());
        let mut sink = |x: Result<GnssFix, NmeaError>| match x {
            Ok(f) => ok.push(f),
            Err(e) => err.push(e),
        };
        r.push(text.as_bytes(), &mut sink);
        r.finish(&mut sink);
        (ok, err)
    }

    #[test]
    fn epoch_round_trips_through_the_writer_for_every_talker() {
        let fix = sample_fix();
        for talker in ["GP", "GN", "GL", "GA", "BD"] {
            let text = format_epoch(&fix, talker);
            let (ok, err) = read_all(&text);
            assert!(err.is_empty(), "{talker}: {err:?}");
            assert_eq!(ok.len(), 1, "{talker}");
            let f = &ok[0];
            assert!((f.t_s - fix.t_s).abs() < 1e-3 && f.week == fix.week, "{talker}: time {} vs {}", f.t_s, fix.t_s);
            assert!((f.position.lat_rad - fix.position.lat_rad).abs() < 1e-9);
            assert!((f.position.lon_rad - fix.position.lon_rad).abs() < 1e-9);
            assert!((f.position.h_m - fix.position.h_m).abs() < 1e-3);
            assert_eq!(f.fix, FixType::RtkFixed);
            assert!((f.sigma_pos_n_m - fix.sigma_pos_n_m).norm() < 1e-3, "GST gives σ");
            let v = f.velocity.unwrap();
            assert!(!v.has_down && (v.v_eb_n_m_per_s.xy() - fix.velocity.unwrap().v_eb_n_m_per_s.xy()).norm() < 1e-3);
        }
    }

    #[test]
    fn several_epochs_merge_by_time_and_bad_sentences_are_counted() {
        let mut a = sample_fix();
        let mut text = format_epoch(&a, "GN");
        a.t_s += 0.2;
        text += &format_epoch(&a, "GN");
        // A corrupted checksum, garbage, an unused sentence type.
        let bad = format_epoch(&a, "GP").lines().next().unwrap().replace("*", "0*");
        text += &format!("{bad}\r\nhello world\r\n$GPGSV,1,1,00*79\r\n");
        let (ok, err) = read_all(&text);
        assert_eq!(ok.len(), 2, "{err:?}");
        assert!((ok[1].t_s - ok[0].t_s - 0.2).abs() < 1e-6);
        assert!(err.iter().any(|e| matches!(e, NmeaError::Checksum { .. } | NmeaError::Malformed(_))), "{err:?}");
        assert!(err.iter().any(|e| matches!(e, NmeaError::NotSentence(_))), "{err:?}");
    }

    #[test]
    fn vtg_gives_velocity_when_rmc_is_absent() {
        // First epoch with RMC (the date), second with VTG instead.
        let a = sample_fix();
        let mut b = a;
        b.t_s += 1.0;
        let second: String = format_epoch(&b, "GP").lines().filter(|l| !l.contains("RMC")).map(|l| format!("{l}\n")).collect();
        // 2 m/s east = 3.888 knots on course 090.
        let vtg_body = "GPVTG,090.0,T,,M,3.888,N,7.200,K,A";
        let checksum = vtg_body.bytes().fold(0u8, |x, c| x ^ c);
        let text = format!("{}{second}${vtg_body}*{checksum:02X}\r\n", format_epoch(&a, "GP"));
        let (ok, err) = read_all(&text);
        assert!(err.is_empty(), "{err:?}");
        assert_eq!(ok.len(), 2);
        let v = ok[1].velocity.unwrap().v_eb_n_m_per_s;
        assert!(v.x.abs() < 1e-3 && (v.y - 2.0).abs() < 1e-3, "{v:?}");
    }

    #[test]
    fn a_utc_log_takes_the_leap_seconds_of_its_date() {
        // A receiver's own sentences at 12:00:00 UTC on three dates: GPST is UTC + 16 s in
        // March 2015, + 17 s in July 2016, + 18 s in 2018 (IERS Bulletin C).
        let sentence = |body: &str| format!("${body}*{:02X}\r\n", sentence::checksum(body));
        for (ddmmyy, (y, m, d), leap) in [("100315", (2015, 3, 10), 16.0), ("150716", (2016, 7, 15), 17.0), ("020518", (2018, 5, 2), 18.0)] {
            let text = sentence("GPGGA,120000.00,5411.0000,N,03736.0000,E,1,09,0.9,200.0,M,14.0,M,,")
                + &sentence(&format!("GPRMC,120000.00,A,5411.0000,N,03736.0000,E,0.0,0.0,{ddmmyy},,,A"));
            let (ok, err) = read_all(&text);
            assert!(err.is_empty(), "{err:?}");
            let gpst_noon = GpsTime::from_gpst(y, m, d, 43_200.0).unwrap();
            assert_eq!(ok[0].week, Some(gpst_noon.week));
            assert!((ok[0].t_s - gpst_noon.tow_s - leap).abs() < 1e-9, "{ddmmyy}: {} vs {}", ok[0].t_s, gpst_noon.tow_s + leap);
        }
    }

    #[test]
    fn without_a_date_there_is_no_gps_time() {
        let text: String = format_epoch(&sample_fix(), "GP").lines().filter(|l| !l.contains("RMC")).map(|l| format!("{l}\n")).collect();
        let (ok, err) = read_all(&text);
        assert!(ok.is_empty());
        assert!(matches!(err.as_slice(), [NmeaError::NoDate(_)]), "{err:?}");
    }

    #[test]
    fn without_gst_sigma_comes_from_hdop() {
        let mut f = sample_fix();
        f.fix = FixType::Fix3d;
        f.reported.hdop = Some(1.2);
        let text: String = format_epoch(&f, "GP").lines().filter(|l| !l.contains("GST")).map(|l| format!("{l}\n")).collect();
        let (ok, _) = read_all(&text);
        let expected = 1.2 * 3.0 / 2f64.sqrt();
        assert!((ok[0].sigma_pos_n_m.x - expected).abs() < 1e-6, "{:?}", ok[0].sigma_pos_n_m);
    }
}
