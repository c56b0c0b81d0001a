//! The replay source: a recorded IMU file (rates or increments) and a GNSS file (RTKLIB .pos,
//! UBX or NMEA, detected from its first bytes), both read as streams so memory stays flat on a
//! recording of any length, and merged: a fix is delivered once the IMU stream has reached its
//! time of validity. Fixes come in file order; one out of order is the navigator's to refuse
//! (and count), as from a live receiver. GNSS records the readers cannot decode are counted
//! in this source's status as `gnss record unreadable`; IMU rows that a polled sensor repeated
//! (`imu_clock = "polled"`, [`crate::sensor_clock`]) as `imu csv row repeated (polled clock)`.

use super::Pacer;
use crate::daemon::config::Speed;
use crate::daemon::input::{Input, InputSender};
use crate::imu_csv::{ImuCsvError, ImuFormat, Mounting};
use crate::replay::GnssStream;
use std::path::PathBuf;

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
}

impl ReplaySource {
    /// Check, before anything starts, that the IMU file opens and can be read as `format` says
    /// ([`ImuFormat::open`]), the rotation is one and the GNSS file is in a format gins reads,
    /// with at least one fix.
    pub fn new(imu: PathBuf, gnss: PathBuf, format: ImuFormat, sensor_to_body: Option<[[f64; 3]; 3]>, imu_time_offset_s: f64, speed: Speed) -> anyhow::Result<Self> {
        let mounting = Mounting::new(sensor_to_body, imu_time_offset_s)?;
        format.open(&imu)?;
        anyhow::ensure!(GnssStream::open(&gnss)?.peek()?.is_some(), "{}: no usable fixes", gnss.display());
        Ok(Self { imu, gnss, mounting, speed, format })
    }

    /// Play the files into the queue.
    pub async fn run(self, out: InputSender) -> anyhow::Result<()> {
        let mut pacer = Pacer::new(self.speed);
        let mut fixes = GnssStream::open(&self.gnss)?;
        let mut refusals_counted = 0;
        let mut rows = self.format.open(&self.imu)?;
        let mut repeats_counted = 0;
        #[allow(clippy::while_let_on_iterator, reason = "the reader's repeat count is read inside the loop")]
        while let Some(row) = rows.next() {
            // Rows a polled sensor repeated (imu_clock = "polled"), dropped by the reader.
            for _ in repeats_counted..rows.repeated_rows() {
                out.stats.refuse("imu csv row repeated (polled clock)");
            }
            repeats_counted = rows.repeated_rows();
            let sample = match row {
                Ok(s) => self.mounting.apply(&s),
                Err(e @ ImuCsvError::Io { .. }) => return Err(e.into()),
                Err(ImuCsvError::Row { reason, .. }) => {
                    out.stats.refuse(&format!("imu csv {reason}"));
                    continue;
                }
            };
            pacer.wait(sample.t_s).await;
            if out.send(Input::Imu(sample)).await.is_err() {
                return Ok(());
            }
            while fixes.peek()?.is_some_and(|f| f.t_s <= sample.t_s) {
                let Some(f) = fixes.next_fix()? else { break };
                if out.send(Input::Gnss(f)).await.is_err() {
                    return Ok(());
                }
            }
            for _ in refusals_counted..fixes.refused {
                out.stats.refuse("gnss record unreadable");
            }
            refusals_counted = fixes.refused;
        }
        fixes.log_refusals();
        let grid = rows.restored_samples();
        if grid != crate::sensor_grid::GridCounts::default() {
            tracing::info!(restored = grid.restored, zones_restored = grid.zones_restored, zones_left_as_read = grid.zones_left, "IMU samples the logger never read, restored on the sensor grid");
        }
        Ok(())
    }
}
