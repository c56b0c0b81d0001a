//! The Zenoh input: other processes publish IMU samples on `<prefix>/in/imu` (schema
//! `gins.imu/1`) and GNSS fixes on `<prefix>/in/gnss` (`gins.gnss/1`), JSON as documented in
//! [`crate::daemon::messages`]. Each message is decoded in the subscriber callback and offered
//! to the queue; malformed JSON, a wrong schema, a field mixture, a time that does not advance
//! or a gap is refused and counted under its reason.

use crate::daemon::input::{Input, InputSender, RateIntegrator};
use crate::daemon::messages::{GnssIn, ImuIn, ImuReading};
use gins_fusion::Vec3;
use std::sync::Mutex;

/// The longest interval between rate-type IMU readings integrated as one sample (s).
pub const MAX_IMU_INTERVAL_S: f64 = 0.1;

/// Key expressions of the inputs under a prefix.
pub fn keys(prefix: &str) -> (String, String) {
    (format!("{prefix}/in/imu"), format!("{prefix}/in/gnss"))
}

/// Decode one IMU message and offer it.
pub fn imu_message(bytes: &[u8], clock: &Mutex<RateIntegrator>, out: &InputSender) -> Result<(), crate::daemon::input::SolverGone> {
    let msg: ImuIn = match serde_json::from_slice(bytes) {
        Ok(m) => m,
        Err(_) => {
            out.stats.refuse("imu malformed json");
            return Ok(());
        }
    };
    let reading = match msg.reading() {
        Ok(r) => r,
        Err(reason) => {
            out.stats.refuse(&format!("imu {reason}"));
            return Ok(());
        }
    };
    // Increments pass the clock too, so that time order and gaps are checked alike and a later
    // rate reading measures its interval from here.
    let mut c = clock.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
    let checked = match reading {
        ImuReading::Increments(s) => c.sample(s.t_s, Some(s.dt_s), Vec3::zeros(), Vec3::zeros()).map(|_| s),
        ImuReading::Rates { t_s, dt_s, omega_ib_b, f_ib_b } => c.sample(t_s, dt_s, omega_ib_b, f_ib_b),
    };
    drop(c);
    let sample = match checked {
        Ok(s) => s,
        Err(r) => {
            out.stats.refuse(r.reason());
            return Ok(());
        }
    };
    out.offer(Input::Imu(sample))
}

/// Decode one GNSS message and offer it.
pub fn gnss_message(bytes: &[u8], out: &InputSender) -> Result<(), crate::daemon::input::SolverGone> {
    let msg: GnssIn = match serde_json::from_slice(bytes) {
        Ok(m) => m,
        Err(_) => {
            out.stats.refuse("gnss malformed json");
            return Ok(());
        }
    };
    match msg.fix() {
        Ok(f) => out.offer(Input::Gnss(f)),
        Err(reason) => {
            out.stats.refuse(&format!("gnss {reason}"));
            Ok(())
        }
    }
}

/// Subscribe to the inputs; the returned subscribers live as long as the source should.
pub async fn subscribe(session: &zenoh::Session, prefix: &str, out: InputSender) -> anyhow::Result<Vec<zenoh::pubsub::Subscriber<()>>> {
    let (imu_key, gnss_key) = keys(prefix);
    let imu_out = out.clone();
    let clock = Mutex::new(RateIntegrator::new(MAX_IMU_INTERVAL_S));
    let imu = session
        .declare_subscriber(imu_key)
        .callback(move |sample| {
            let _ = imu_message(&sample.payload().to_bytes(), &clock, &imu_out);
        })
        .await
        .map_err(|e| anyhow::anyhow!("zenoh: cannot subscribe to the IMU input: {e}"))?;
    let gnss = session
        .declare_subscriber(gnss_key)
        .callback(move |sample| {
            let _ = gnss_message(&sample.payload().to_bytes(), &out);
        })
        .await
        .map_err(|e| anyhow::anyhow!("zenoh: cannot subscribe to the GNSS input: {e}"))?;
    Ok(vec![imu, gnss])
}
