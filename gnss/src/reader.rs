//! One streaming reader for any receiver format, and the detection of which format a stream
//! is — what `gins gnss FILE --format auto` and the replay source use.
//!
//! Detection looks at the first bytes: a UBX sync word followed by a known message class, a
//! line starting with `$` (NMEA), or a line starting with `%` or a `yyyy/mm/dd` date (RTKLIB
//! `.pos`).

use crate::fix::{GnssFix, ReadStats};
use crate::nmea::{NmeaError, NmeaReader};
use crate::rtklib::{PosError, PosParser};
use crate::ubx::{UbxError, UbxReader};

/// A receiver format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Format {
    /// u-blox UBX binary.
    Ubx,
    /// NMEA 0183 text.
    Nmea,
    /// RTKLIB `.pos` solution text.
    Pos,
}

impl std::str::FromStr for Format {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "ubx" => Ok(Format::Ubx),
            "nmea" => Ok(Format::Nmea),
            "pos" => Ok(Format::Pos),
            other => Err(format!("unknown format '{other}' (ubx, nmea, pos)")),
        }
    }
}

/// UBX message classes a receiver log is made of (NAV, RXM, INF, ACK, CFG, MON, AID, TIM,
/// ESF, MGA, LOG, SEC, HNR).
const UBX_CLASSES: [u8; 13] = [0x01, 0x02, 0x04, 0x05, 0x06, 0x0A, 0x0B, 0x0D, 0x10, 0x13, 0x21, 0x27, 0x28];

/// The format of a stream from its first bytes (a few kilobytes are plenty), if recognizable.
pub fn detect(head: &[u8]) -> Option<Format> {
    let ubx = head.windows(3).position(|w| w[0] == 0xB5 && w[1] == 0x62 && UBX_CLASSES.contains(&w[2]));
    let text = String::from_utf8_lossy(head);
    let first_text_line = text.lines().map(str::trim).find(|l| !l.is_empty());
    let looks_text = head.iter().take(512).all(|b| b.is_ascii() && (*b >= 0x20 || b"\r\n\t".contains(b)));
    match (ubx, first_text_line) {
        (Some(p), _) if p < 1024 || !looks_text => Some(Format::Ubx),
        (_, Some(l)) if l.starts_with('$') => Some(Format::Nmea),
        (_, Some(l)) if l.starts_with('%') => Some(Format::Pos),
        (_, Some(l)) if l.len() >= 10 && l.as_bytes()[4] == b'/' && l.as_bytes()[7] == b'/' => Some(Format::Pos),
        _ => None,
    }
}

/// An error from any of the readers.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ReadError {
    /// From the UBX reader.
    #[error(transparent)]
    Ubx(#[from] UbxError),
    /// From the NMEA reader.
    #[error(transparent)]
    Nmea(#[from] NmeaError),
    /// From the `.pos` reader.
    #[error(transparent)]
    Pos(#[from] PosError),
}

/// A streaming reader of one format.
#[derive(Debug)]
#[allow(clippy::large_enum_variant, reason = "one reader per stream; boxing buys nothing")]
pub enum AnyReader {
    /// UBX.
    Ubx(UbxReader),
    /// NMEA.
    Nmea(NmeaReader),
    /// RTKLIB `.pos`, with its line buffer and line count.
    Pos {
        /// Line parser.
        parser: PosParser,
        /// Bytes of the current line.
        line: Vec<u8>,
        /// Lines completed so far.
        line_no: usize,
    },
}

impl AnyReader {
    /// A reader for `format`.
    pub fn new(format: Format) -> Self {
        match format {
            Format::Ubx => AnyReader::Ubx(UbxReader::new()),
            Format::Nmea => AnyReader::Nmea(NmeaReader::new()),
            Format::Pos => AnyReader::Pos { parser: PosParser::new(), line: Vec::new(), line_no: 0 },
        }
    }

    /// Feed bytes; fixes and errors go to `sink` in stream order.
    pub fn push(&mut self, bytes: &[u8], mut sink: impl FnMut(Result<GnssFix, ReadError>)) {
        match self {
            AnyReader::Ubx(r) => r.push(bytes, |x| sink(x.map_err(Into::into))),
            AnyReader::Nmea(r) => r.push(bytes, |x| sink(x.map_err(Into::into))),
            AnyReader::Pos { parser, line, line_no } => {
                // Whole lines at a time (a line longer than 4096 bytes keeps its first 4096).
                let mut rest = bytes;
                while !rest.is_empty() {
                    let end = rest.iter().position(|&b| b == b'\n');
                    let piece = &rest[..end.unwrap_or(rest.len())];
                    line.extend_from_slice(&piece[..piece.len().min(4096usize.saturating_sub(line.len()))]);
                    let Some(end) = end else { break };
                    rest = &rest[end + 1..];
                    *line_no += 1;
                    if let Some(x) = parser.parse_line(*line_no, &String::from_utf8_lossy(line)).transpose() {
                        sink(x.map_err(Into::into));
                    }
                    line.clear();
                }
            }
        }
    }

    /// End of stream.
    pub fn finish(&mut self, mut sink: impl FnMut(Result<GnssFix, ReadError>)) {
        match self {
            AnyReader::Ubx(r) => {
                if let Some(e) = r.finish() {
                    sink(Err(e.into()));
                }
            }
            AnyReader::Nmea(r) => r.finish(|x| sink(x.map_err(Into::into))),
            AnyReader::Pos { parser, line, line_no } => {
                if !line.is_empty() {
                    *line_no += 1;
                    let text = String::from_utf8_lossy(line).into_owned();
                    line.clear();
                    if let Some(x) = parser.parse_line(*line_no, &text).transpose() {
                        sink(x.map_err(Into::into));
                    }
                }
            }
        }
    }

    /// Counts so far.
    pub fn stats(&self) -> &ReadStats {
        match self {
            AnyReader::Ubx(r) => r.stats(),
            AnyReader::Nmea(r) => r.stats(),
            AnyReader::Pos { parser, .. } => parser.stats(),
        }
    }
}

/// Read a whole byte buffer of a known format: the fixes, the errors, and the counts.
pub fn read_all(bytes: &[u8], format: Format) -> (Vec<GnssFix>, Vec<ReadError>, ReadStats) {
    let mut reader = AnyReader::new(format);
    let (mut fixes, mut errors) = (Vec::new(), Vec::new());
    let mut sink = |x: Result<GnssFix, ReadError>| match x {
        Ok(f) => fixes.push(f),
        Err(e) => errors.push(e),
    };
    reader.push(bytes, &mut sink);
    reader.finish(&mut sink);
    let stats = reader.stats().clone();
    (fixes, errors, stats)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fix::tests::sample_fix;

    #[test]
    fn formats_are_told_apart() {
        let nmea = crate::nmea::format_epoch(&sample_fix(), "GN");
        assert_eq!(detect(nmea.as_bytes()), Some(Format::Nmea));
        assert_eq!(detect(b"% program   : RTKPOST\n%  GPST latitude(deg)\n"), Some(Format::Pos));
        assert_eq!(detect(b"2025/07/08 19:34:25.499 40.1 -105.1 1601.4 1 21"), Some(Format::Pos));
        assert_eq!(detect(&[0x00, 0x13, 0xB5, 0x62, 0x01, 0x07, 0x5C, 0x00]), Some(Format::Ubx));
        assert_eq!(detect(b"hello"), None);
        assert_eq!(detect(b""), None);
    }

    #[test]
    fn pos_lines_split_across_chunks_keep_their_numbers() {
        let text = "%  GPST latitude(deg) longitude(deg)\n2025/07/08 19:34:25.499 40.0966268 -105.1474483 1601.459 1 21 0.01 0.01 0.01 0 0 0 0 0\nbad line\n";
        let mut r = AnyReader::new(Format::Pos);
        let mut out = Vec::new();
        for chunk in text.as_bytes().chunks(5) {
            r.push(chunk, |x| out.push(x));
        }
        r.finish(|x| out.push(x));
        assert_eq!(out.len(), 2);
        assert!(out[0].is_ok());
        assert!(out[1].as_ref().unwrap_err().to_string().starts_with("line 3:"));
    }
}
