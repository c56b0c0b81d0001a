//! The replay source: a recorded IMU file (rates or increments, read as a stream) and a GNSS file
//! (RTKLIB .pos, UBX or NMEA, detected from its first bytes), merged in time order: a fix is
//! delivered once the IMU stream has reached its time of validity.

use super::Pacer;
use crate::daemon::config::Speed;
use crate::daemon::input::{Input, InputSender};
use crate::imu_csv::{ImuCsvError, ImuCsvReader, ImuLayout, ImuUnits, Mounting};
use gins_fusion::gnss_fix::GnssFix;
use std::path::PathBuf;

/// Recorded files to play.
#[derive(Debug, Clone)]
pub struct ReplaySource {
    /// The IMU CSV.
    pub imu: PathBuf,
    /// The GNSS fixes, in time order.
    pub fixes: Vec<GnssFix>,
    /// How the IMU sits in the vehicle.
    pub mounting: Mounting,
    /// Pace.
    pub speed: Speed,
    /// The IMU file's layout and units.
    pub format: (ImuLayout, ImuUnits),
}

impl ReplaySource {
    /// Open and decode the GNSS file, check the IMU file opens and the rotation is one (before
    /// anything starts).
    pub fn new(imu: PathBuf, gnss: PathBuf, sensor_to_body: Option<[[f64; 3]; 3]>, imu_time_offset_s: f64, speed: Speed) -> anyhow::Result<Self> {
        let mounting = Mounting::new(sensor_to_body, imu_time_offset_s)?;
        ImuCsvReader::open(&imu)?;
        let fixes = crate::replay::read_fixes(&gnss)?;
        Ok(Self { imu, fixes, mounting, speed, format: (ImuLayout::Rates, ImuUnits::default()) })
    }

    /// Read the IMU file as `layout` in `units`.
    pub fn with_format(mut self, layout: ImuLayout, units: ImuUnits) -> Self {
        self.format = (layout, units);
        self
    }

    /// Play the files into the queue.
    pub async fn run(self, out: InputSender) -> anyhow::Result<()> {
        let mut pacer = Pacer::new(self.speed);
        let mut fixes = self.fixes.into_iter().peekable();
        for row in ImuCsvReader::open(&self.imu)?.with_format(self.format.0, self.format.1) {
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
            while let Some(f) = fixes.next_if(|f| f.t_s <= sample.t_s) {
                if out.send(Input::Gnss(f)).await.is_err() {
                    return Ok(());
                }
            }
        }
        Ok(())
    }
}
