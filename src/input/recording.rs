//! One recording read in time order: the IMU file's samples, in the body frame on the GNSS time
//! base ([`Mounting`]), and the GNSS file's fixes, merged into one stream of [`Event`]s. Every
//! consumer of a recording — `gins replay`'s passes, the attitude drift, the peer export, the
//! daemon's replay source — reads it through this one reader, so they all see the same samples
//! and fixes in the same order.
//!
//! The order: a fix is given before the first IMU sample later than its time of validity. The
//! navigator's state is then less than one IMU interval before the fix, and the fix is fused
//! directly (the navigator moves its prediction by v·Δt); given after the sample, each fix
//! would rewind the navigator to a snapshot and re-run the samples since — the path meant for
//! fixes that really arrive late. Fixes keep their file order: one out of order is the
//! navigator's to refuse and count, as from a live receiver. Both files are streamed, so memory
//! stays flat on a recording of any length.

use crate::input::gnss_file::GnssStream;
use crate::input::imu_csv::{ImuCsvError, ImuCsvReader};
use crate::input::mounting::Mounting;
use gins_fusion::gnss_fix::GnssFix;
use gins_fusion::imu::ImuSample;
use std::fs::File;
use std::io::BufReader;
use std::path::Path;

/// One step of a recording, in time order (module docs).
#[derive(Debug)]
pub enum Event {
    /// A GNSS fix, before the first IMU sample later than it.
    Gnss(GnssFix),
    /// An IMU sample: body frame, GNSS time base.
    Imu(ImuSample),
    /// An IMU row the reader refused (it logs each); the consumer counts it.
    ImuRefused(ImuCsvError),
    /// A GNSS fix after the last IMU sample: no sample follows it to carry the solution there.
    TrailingGnss(GnssFix),
}

/// The reader (module docs): an iterator of [`Event`]s, or of the error that stops it (a file
/// that cannot be read).
pub struct Recording {
    imu: ImuCsvReader<BufReader<File>>,
    mounting: Mounting,
    fixes: GnssStream,
    /// A sample read but not given yet: the fixes before it go first.
    pending: Option<ImuSample>,
    imu_ended: bool,
}

impl Recording {
    /// Merge the rows of `imu`, put on the body frame and GNSS time by `mounting`, with the
    /// fixes of the GNSS file `gnss`.
    pub fn new(imu: ImuCsvReader<BufReader<File>>, mounting: Mounting, gnss: &Path) -> anyhow::Result<Self> {
        Ok(Self { imu, mounting, fixes: GnssStream::open(gnss)?, pending: None, imu_ended: false })
    }

    /// The IMU reader, for its counts (rows repeated, samples restored, bytes read).
    pub fn imu(&self) -> &ImuCsvReader<BufReader<File>> {
        &self.imu
    }

    /// The GNSS stream, for its refusals.
    pub fn gnss(&self) -> &GnssStream {
        &self.fixes
    }

    fn step(&mut self) -> anyhow::Result<Option<Event>> {
        loop {
            if let Some(sample) = self.pending {
                if let Some(f) = self.fixes.next_before(sample.t_s)? {
                    return Ok(Some(Event::Gnss(f)));
                }
                self.pending = None;
                return Ok(Some(Event::Imu(sample)));
            }
            if self.imu_ended {
                return Ok(self.fixes.next_fix()?.map(Event::TrailingGnss));
            }
            match self.imu.next() {
                None => self.imu_ended = true,
                Some(Ok(raw)) => self.pending = Some(self.mounting.apply(&raw)),
                Some(Err(e @ ImuCsvError::Io { .. })) => return Err(e.into()),
                Some(Err(e)) => return Ok(Some(Event::ImuRefused(e))),
            }
        }
    }
}

impl Iterator for Recording {
    type Item = anyhow::Result<Event>;

    fn next(&mut self) -> Option<Self::Item> {
        self.step().transpose()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::input::imu_csv::ImuFormat;

    /// Fixes come before the first sample later than them (a fix at a sample's own time after
    /// it), a refused row in its place, and the fixes past the last sample as trailing.
    #[test]
    fn fixes_come_before_the_first_later_sample_and_trailing_ones_last() {
        let dir = std::env::temp_dir().join(format!("gins-recording-order-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let imu = dir.join("imu.csv");
        std::fs::write(&imu, "243000.00,0,0,-9.8,0,0,0\n243000.10,0,0,-9.8,0,0,0\n243000.20,0,0,-9.8,0,0,0\n243000.25,0,0\n243000.30,0,0,-9.8,0,0,0\n").unwrap();
        let gnss = dir.join("gnss.pos");
        let epoch = |hms: &str| format!("2025/07/08 {hms} 40.0966268 -105.1474483 1601.4740000 1.0000000 21.0000000 0.0098995 0.0098995 0.0100000 0.0000000 0.0000000 0.0000000 0.0000000 0.0000000 0.0100000 -0.0020000 0.0090000 0.0586899 0.0586899 0.0586899 0.0000000 0.0000000 0.0000000\n");
        // GPS week 2374 starts 2025/07/06: 243000 s of week is Tuesday 19:30:00.
        let text = format!("{}{}{}", epoch("19:30:00.050"), epoch("19:30:00.200"), epoch("19:30:00.400"));
        std::fs::write(&gnss, text).unwrap();
        let reader = ImuFormat::default().open(&imu).unwrap();
        let events: Vec<String> = Recording::new(reader, Mounting::new(None, 0.0).unwrap(), &gnss)
            .unwrap()
            .map(|e| match e.unwrap() {
                Event::Gnss(f) => format!("gnss {:.2}", f.t_s - 243000.0),
                Event::Imu(s) => format!("imu {:.2}", s.t_s - 243000.0),
                Event::ImuRefused(_) => "refused".to_string(),
                Event::TrailingGnss(f) => format!("trailing {:.2}", f.t_s - 243000.0),
            })
            .collect();
        std::fs::remove_dir_all(&dir).ok();
        // The first row only starts the clock; the row of three fields is refused.
        assert_eq!(events, ["gnss 0.05", "imu 0.10", "imu 0.20", "refused", "gnss 0.20", "imu 0.30", "trailing 0.40"]);
    }
}
