//! The replay source: a recorded IMU file (rates or increments) and a GNSS file (RTKLIB .pos,
//! UBX or NMEA, detected from its first bytes), merged in time order by the one recording reader
//! that `gins replay` uses too ([`crate::input::recording`]): the same samples and fixes in the
//! same order, so a fix goes to the solver before the first sample later than it and is fused
//! without a rewind. Fixes come in file order; one out of order is the navigator's to refuse
//! (and count), as from a live receiver. GNSS records the readers cannot decode are counted
//! in this source's status as `gnss record unreadable`; IMU rows that a polled sensor repeated
//! (`imu_clock = "polled"`, [`crate::input::sensor_clock`]) as `imu csv row repeated (polled clock)`.

use super::Pacer;
use crate::daemon::config::Speed;
use crate::daemon::input::{Input, InputSender};
use crate::input::gnss_file::GnssStream;
use crate::input::imu_csv::{ImuCsvError, ImuFormat};
use crate::input::mounting::Mounting;
use crate::input::recording::{Event, Recording};
use std::path::PathBuf;
use tokio_util::sync::CancellationToken;

/// Recorded files to play.
#[derive(Debug, Clone)]
pub struct ReplaySource {
    /// The IMU CSV.
    pub imu: PathBuf,
    /// The GNSS file.
    pub gnss: PathBuf,
    /// How the IMU sits in the vehicle.
    pub mounting: Mounting,
    /// Pace.
    pub speed: Speed,
    /// How the IMU file is read.
    pub format: ImuFormat,
    /// GNSS fixes withheld: valid in one of these windows, (start, end].
    pub outages: Vec<gins_gnss::outage::Window>,
    /// Nothing before this time is played (s, the files' time base): a daemon started there.
    pub start_s: Option<f64>,
}

impl ReplaySource {
    /// Check, before anything starts, that the IMU file opens and can be read as `format` says
    /// ([`ImuFormat::open`]), the rotation is one and the GNSS file is in a format gins reads,
    /// with at least one fix.
    pub fn new(imu: PathBuf, gnss: PathBuf, format: ImuFormat, sensor_to_body: Option<[[f64; 3]; 3]>, imu_time_offset_s: f64, speed: Speed) -> anyhow::Result<Self> {
        let mounting = Mounting::new(sensor_to_body, imu_time_offset_s)?;
        format.open(&imu)?;
        anyhow::ensure!(GnssStream::open(&gnss)?.peek()?.is_some(), "{}: no usable fixes", gnss.display());
        Ok(Self { imu, gnss, mounting, speed, format, outages: Vec::new(), start_s: None })
    }

    /// Withhold the fixes of the outage schedule `spec` (`gins sim --outages` syntax, the GNSS
    /// file's time base), laid on the file's span; each withheld fix is counted as
    /// `gnss withheld (outage schedule)`.
    pub fn with_outages(mut self, spec: &str) -> anyhow::Result<Self> {
        let schedule: gins_gnss::outage::OutageSchedule = spec.parse()?;
        schedule.validate()?;
        let mut fixes = GnssStream::open(&self.gnss)?;
        let (mut first, mut last) = (f64::INFINITY, f64::NEG_INFINITY);
        while let Some(f) = fixes.next_fix()? {
            (first, last) = (first.min(f.t_s), last.max(f.t_s));
        }
        self.outages = schedule.windows(first, last);
        Ok(self)
    }

    /// Play the files into the queue on the calling (blocking) thread; returns at their end,
    /// when the solver has gone or when `cancel` is cancelled.
    pub fn run(self, out: InputSender, cancel: &CancellationToken) -> anyhow::Result<()> {
        let mut pacer = Pacer::new(self.speed);
        let mut recording = Recording::new(self.format.open(&self.imu)?, self.mounting, &self.gnss)?;
        let (mut repeats_counted, mut refusals_counted) = (0, 0);
        let before_start = |t: f64| self.start_s.is_some_and(|s| t < s);
        while let Some(event) = recording.next() {
            let input = match event? {
                Event::Imu(sample) if before_start(sample.t_s) => continue,
                Event::Gnss(f) | Event::TrailingGnss(f) if before_start(f.t_s) => continue,
                Event::Imu(sample) => {
                    if !pacer.wait(sample.t_s, cancel) {
                        break;
                    }
                    Input::Imu(sample)
                }
                Event::Gnss(f) | Event::TrailingGnss(f) if self.outages.iter().any(|w| w.contains(f.t_s)) => {
                    out.stats.refuse("gnss withheld (outage schedule)");
                    continue;
                }
                Event::Gnss(f) | Event::TrailingGnss(f) => Input::Gnss(f),
                Event::ImuRefused(ImuCsvError::Row { reason, .. }) => {
                    out.stats.refuse(&format!("imu csv {reason}"));
                    continue;
                }
                Event::ImuRefused(e) => return Err(e.into()),
            };
            if out.send_blocking(input).is_err() {
                break;
            }
            // Rows a polled sensor repeated (imu_clock = "polled"), dropped by the reader, and
            // GNSS records that cannot be decoded.
            for _ in repeats_counted..recording.imu().repeated_rows() {
                out.stats.refuse("imu csv row repeated (polled clock)");
            }
            repeats_counted = recording.imu().repeated_rows();
            for _ in refusals_counted..recording.gnss().refused {
                out.stats.refuse("gnss record unreadable");
            }
            refusals_counted = recording.gnss().refused;
        }
        recording.gnss().log_refusals();
        let grid = recording.imu().restored_samples();
        if grid != crate::input::sensor_grid::GridCounts::default() {
            tracing::info!(restored = grid.restored, zones_restored = grid.zones_restored, zones_left_as_read = grid.zones_left, "IMU samples the logger never read, restored on the sensor grid");
        }
        Ok(())
    }
}
