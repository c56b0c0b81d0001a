//! NMEA 0183 sentence syntax: framing, checksum and the four sentences gins reads (GGA, RMC,
//! VTG, GST), per NMEA 0183 v4.11 §5–6.
//!
//! Written here rather than taken from the `nmea` crate: its 0.8 release pins `serde_with ~3.11`
//! while Zenoh 1.10 needs `^3.14`, and Cargo resolves optional dependencies too, so the two
//! cannot share one lockfile. Four fixed-field sentences are a small, fully tested job.
//!
//! A sentence is `$TTSSS,f1,f2,…*HH`: talker `TT` (any two letters; GP, GN, GL, GA, BD, GB…),
//! sentence type `SSS`, comma-separated fields, and `HH` the hexadecimal XOR of every byte
//! between `$` and `*`. The checksum is required: a sentence without one is refused, since a
//! serial line corrupts bytes and nothing else would catch it.

use chrono::{NaiveDate, NaiveTime};

/// Why a sentence could not be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SentenceError {
    /// `*HH` is missing or not hexadecimal.
    #[error("no checksum")]
    NoChecksum,
    /// The checksum does not match the sentence.
    #[error("checksum mismatch (computed {computed:#04x}, found {found:#04x})")]
    Checksum {
        /// Computed over the sentence.
        computed: u8,
        /// Written in it.
        found: u8,
    },
    /// A well-formed sentence of a type gins does not use.
    #[error("{0} not used")]
    Unsupported(String),
    /// A field that does not parse.
    #[error("{kind} field {index}: {what} ({text:?})")]
    Field {
        /// Sentence type.
        kind: &'static str,
        /// 1-based field index after the address.
        index: usize,
        /// What the field should hold.
        what: &'static str,
        /// The field as written (truncated).
        text: String,
    },
}

/// GGA: time, position and fix data.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gga {
    /// UTC time of the fix.
    pub time: Option<NaiveTime>,
    /// Latitude (deg, north positive).
    pub lat_deg: Option<f64>,
    /// Longitude (deg, east positive).
    pub lon_deg: Option<f64>,
    /// Fix quality indicator: 0 invalid, 1 GPS, 2 DGPS, 3 PPS, 4 RTK fixed, 5 RTK float,
    /// 6 dead reckoning, 7 manual, 8 simulation.
    pub quality: u8,
    /// Satellites in use.
    pub satellites: Option<u32>,
    /// Horizontal dilution of precision.
    pub hdop: Option<f64>,
    /// Antenna altitude above mean sea level (m).
    pub altitude_msl_m: Option<f64>,
    /// Geoid separation: ellipsoid height − MSL height (m).
    pub geoid_separation_m: Option<f64>,
}

/// RMC: recommended minimum data (the date comes from here).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rmc {
    /// UTC time of the fix.
    pub time: Option<NaiveTime>,
    /// Status A (valid) or V (void).
    pub valid: bool,
    /// Speed over ground (knots).
    pub speed_knots: Option<f64>,
    /// Course over ground, true (deg).
    pub course_deg: Option<f64>,
    /// UTC date.
    pub date: Option<NaiveDate>,
}

/// VTG: course and speed over ground.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Vtg {
    /// Course over ground, true (deg).
    pub course_deg: Option<f64>,
    /// Speed over ground (knots).
    pub speed_knots: Option<f64>,
}

/// GST: pseudorange error statistics (the receiver's 1σ position errors).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gst {
    /// UTC time of the associated fix.
    pub time: Option<NaiveTime>,
    /// 1σ latitude error (m).
    pub lat_sigma_m: Option<f64>,
    /// 1σ longitude error (m).
    pub lon_sigma_m: Option<f64>,
    /// 1σ altitude error (m).
    pub alt_sigma_m: Option<f64>,
}

/// One decoded sentence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Sentence {
    /// Fix data.
    Gga(Gga),
    /// Minimum data with date.
    Rmc(Rmc),
    /// Course and speed.
    Vtg(Vtg),
    /// Error statistics.
    Gst(Gst),
}

/// XOR of the bytes between `$` and `*` (NMEA 0183 §5.3.1).
pub fn checksum(body: &str) -> u8 {
    body.bytes().fold(0, |acc, b| acc ^ b)
}

/// Parse one sentence (`$…*HH`, line ending already removed).
pub fn parse(text: &str) -> Result<Sentence, SentenceError> {
    let inner = text.strip_prefix('$').unwrap_or(text);
    let (body, sum) = inner.rsplit_once('*').ok_or(SentenceError::NoChecksum)?;
    let found = u8::from_str_radix(sum.trim(), 16).map_err(|_| SentenceError::NoChecksum)?;
    let computed = checksum(body);
    if computed != found {
        return Err(SentenceError::Checksum { computed, found });
    }
    let mut fields = body.split(',');
    let address = fields.next().unwrap_or_default();
    let kind = address.get(2..).unwrap_or_default();
    let f: Vec<&str> = fields.collect();
    match kind {
        "GGA" => gga(&Fields { kind: "GGA", f: &f }).map(Sentence::Gga),
        "RMC" => rmc(&Fields { kind: "RMC", f: &f }).map(Sentence::Rmc),
        "VTG" => vtg(&Fields { kind: "VTG", f: &f }).map(Sentence::Vtg),
        "GST" => gst(&Fields { kind: "GST", f: &f }).map(Sentence::Gst),
        _ => Err(SentenceError::Unsupported(address.chars().take(8).collect())),
    }
}

/// The fields of one sentence with typed, error-naming accessors; a missing trailing field
/// reads as empty.
struct Fields<'a> {
    kind: &'static str,
    f: &'a [&'a str],
}

impl Fields<'_> {
    fn raw(&self, i: usize) -> &str {
        self.f.get(i - 1).copied().unwrap_or("")
    }

    fn error(&self, i: usize, what: &'static str) -> SentenceError {
        SentenceError::Field { kind: self.kind, index: i, what, text: self.raw(i).chars().take(20).collect() }
    }

    fn number(&self, i: usize) -> Result<Option<f64>, SentenceError> {
        match self.raw(i) {
            "" => Ok(None),
            s => s.parse::<f64>().ok().filter(|v| v.is_finite()).map(Some).ok_or_else(|| self.error(i, "a number")),
        }
    }

    /// `hhmmss.sss` UTC.
    fn time(&self, i: usize) -> Result<Option<NaiveTime>, SentenceError> {
        let s = self.raw(i);
        if s.is_empty() {
            return Ok(None);
        }
        let parsed = (|| {
            let h: u32 = s.get(0..2)?.parse().ok()?;
            let m: u32 = s.get(2..4)?.parse().ok()?;
            let sec: f64 = s.get(4..)?.parse().ok()?;
            if !(0.0..61.0).contains(&sec) {
                return None;
            }
            let whole = sec.floor();
            let nanos = ((sec - whole) * 1e9).round().min(999_999_999.0) as u32;
            NaiveTime::from_hms_nano_opt(h, m, whole as u32, nanos)
        })();
        parsed.map(Some).ok_or_else(|| self.error(i, "a time hhmmss.sss"))
    }

    /// `ddmmyy` (years 80–99 are 19xx, the rest 20xx).
    fn date(&self, i: usize) -> Result<Option<NaiveDate>, SentenceError> {
        let s = self.raw(i);
        if s.is_empty() {
            return Ok(None);
        }
        let parsed = (|| {
            if s.len() != 6 {
                return None;
            }
            let d: u32 = s.get(0..2)?.parse().ok()?;
            let m: u32 = s.get(2..4)?.parse().ok()?;
            let y: i32 = s.get(4..6)?.parse().ok()?;
            NaiveDate::from_ymd_opt(if y >= 80 { 1900 + y } else { 2000 + y }, m, d)
        })();
        parsed.map(Some).ok_or_else(|| self.error(i, "a date ddmmyy"))
    }

    /// `(d)ddmm.mmmm` at field i with its hemisphere letter at i + 1.
    fn angle(&self, i: usize, degree_digits: usize, positive: char, negative: char, max_deg: f64) -> Result<Option<f64>, SentenceError> {
        let s = self.raw(i);
        if s.is_empty() {
            return Ok(None);
        }
        let value = (|| {
            let deg: f64 = s.get(..degree_digits)?.parse().ok()?;
            let min: f64 = s.get(degree_digits..)?.parse().ok()?;
            let v = deg + min / 60.0;
            (min < 60.0 && v <= max_deg).then_some(v)
        })()
        .ok_or_else(|| self.error(i, "an angle (d)ddmm.mmmm"))?;
        match self.raw(i + 1).chars().next() {
            Some(c) if c == positive => Ok(Some(value)),
            Some(c) if c == negative => Ok(Some(-value)),
            _ => Err(self.error(i + 1, "a hemisphere letter")),
        }
    }
}

/// GGA fields: 1 time, 2–3 lat, 4–5 lon, 6 quality, 7 satellites, 8 HDOP, 9–10 altitude (M),
/// 11–12 geoid separation (M), 13–14 DGPS age and station.
fn gga(f: &Fields) -> Result<Gga, SentenceError> {
    let quality = match f.raw(6) {
        "" => 0,
        s => s.parse::<u8>().map_err(|_| f.error(6, "a fix quality digit"))?,
    };
    Ok(Gga {
        time: f.time(1)?,
        lat_deg: f.angle(2, 2, 'N', 'S', 90.0)?,
        lon_deg: f.angle(4, 3, 'E', 'W', 180.0)?,
        quality,
        satellites: f.number(7)?.map(|n| n.max(0.0) as u32),
        hdop: f.number(8)?,
        altitude_msl_m: f.number(9)?,
        geoid_separation_m: f.number(11)?,
    })
}

/// RMC fields: 1 time, 2 status, 3–4 lat, 5–6 lon, 7 speed (knots), 8 course, 9 date, …
fn rmc(f: &Fields) -> Result<Rmc, SentenceError> {
    Ok(Rmc {
        time: f.time(1)?,
        valid: f.raw(2) == "A",
        speed_knots: f.number(7)?,
        course_deg: f.number(8)?,
        date: f.date(9)?,
    })
}

/// VTG fields: 1–2 course true (T), 3–4 course magnetic (M), 5–6 speed (N), 7–8 speed (K).
fn vtg(f: &Fields) -> Result<Vtg, SentenceError> {
    Ok(Vtg { course_deg: f.number(1)?, speed_knots: f.number(5)? })
}

/// GST fields: 1 time, 2 RMS, 3–5 error ellipse, 6 lat σ, 7 lon σ, 8 alt σ.
fn gst(f: &Fields) -> Result<Gst, SentenceError> {
    Ok(Gst { time: f.time(1)?, lat_sigma_m: f.number(6)?, lon_sigma_m: f.number(7)?, alt_sigma_m: f.number(8)? })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn framed(body: &str) -> String {
        format!("${body}*{:02X}", checksum(body))
    }

    #[test]
    fn reads_a_reference_gga() {
        // The NMEA 0183 standard's example sentence.
        let s = parse("$GPGGA,092750.000,5321.6802,N,00630.3372,W,1,8,1.03,61.7,M,55.2,M,,*76").unwrap();
        let Sentence::Gga(g) = s else { panic!("{s:?}") };
        assert_eq!(g.time, NaiveTime::from_hms_opt(9, 27, 50));
        assert!((g.lat_deg.unwrap() - (53.0 + 21.6802 / 60.0)).abs() < 1e-12);
        assert!((g.lon_deg.unwrap() + (6.0 + 30.3372 / 60.0)).abs() < 1e-12);
        assert_eq!((g.quality, g.satellites, g.hdop), (1, Some(8), Some(1.03)));
        assert_eq!((g.altitude_msl_m, g.geoid_separation_m), (Some(61.7), Some(55.2)));
    }

    #[test]
    fn reads_rmc_date_and_fractional_time() {
        let Sentence::Rmc(r) = parse(&framed("GNRMC,235959.250,A,4807.038,N,01131.000,E,022.4,084.4,230394,003.1,W")).unwrap() else {
            panic!()
        };
        assert_eq!(r.date, NaiveDate::from_ymd_opt(1994, 3, 23));
        assert_eq!(r.time, NaiveTime::from_hms_milli_opt(23, 59, 59, 250));
        assert!(r.valid && r.speed_knots == Some(22.4) && r.course_deg == Some(84.4));
    }

    #[test]
    fn refuses_bad_frames_and_fields_with_a_reason() {
        assert!(matches!(parse("$GPGGA,1,2,3"), Err(SentenceError::NoChecksum)));
        assert!(matches!(parse("$GPGGA,092750.000,,,,,0,,,,,,,,*00"), Err(SentenceError::Checksum { .. })));
        assert!(matches!(parse(&framed("GPGSV,1,1,00")), Err(SentenceError::Unsupported(k)) if k == "GPGSV"));
        let bad_lat = parse(&framed("GPGGA,092750.000,5391.0,N,00630.3372,W,1,8,1.03,61.7,M,55.2,M,,"));
        assert!(matches!(bad_lat, Err(SentenceError::Field { index: 2, .. })), "{bad_lat:?}");
        let bad_time = parse(&framed("GPGST,9x2750,1,1,1,0,1,1,1"));
        assert!(matches!(bad_time, Err(SentenceError::Field { kind: "GST", index: 1, .. })), "{bad_time:?}");
        let nan = parse(&framed("GPVTG,NaN,T,,M,1,N,1,K,A"));
        assert!(matches!(nan, Err(SentenceError::Field { .. })), "{nan:?}");
    }

    #[test]
    fn empty_fields_are_absent_not_errors() {
        let Sentence::Gga(g) = parse(&framed("GPGGA,,,,,,0,,,,,,,,")).unwrap() else { panic!() };
        assert_eq!((g.time, g.lat_deg, g.quality, g.hdop), (None, None, 0, None));
    }
}
