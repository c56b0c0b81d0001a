//! A GNSS file (RTKLIB `.pos`, UBX, NMEA; the format detected from its first bytes) read as a
//! stream of fixes in file order, 64 kB at a time, so memory stays flat on a file of any length.

use anyhow::Context;
use gins_fusion::gnss_fix::GnssFix;
use std::path::{Path, PathBuf};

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

    /// The next fix if it is valid before `t_s` (s): what a time-ordered merge takes before
    /// an item at `t_s` ([`crate::input::recording`]).
    pub fn next_before(&mut self, t_s: f64) -> anyhow::Result<Option<GnssFix>> {
        if self.peek()?.is_some_and(|f| f.t_s < t_s) {
            return self.next_fix();
        }
        Ok(None)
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
}
