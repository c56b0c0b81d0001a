//! The Zenoh input: other processes publish IMU samples on `<prefix>/in/imu` (schema
//! `gins.imu/1`) and GNSS fixes on `<prefix>/in/gnss` (`gins.gnss/1`), JSON as documented in
//! [`crate::daemon::messages`]. Each message is decoded in the subscriber callback and offered
//! to the queue. Each refusal is counted under its own reason: a payload over the configured
//! size (refused before it is copied or parsed), an encoding that is not JSON, malformed JSON,
//! a missing field, a field of the wrong type, an unknown field, a wrong schema, a field
//! mixture, a time that does not advance, a gap.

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

/// The largest payload accepted by default (bytes): an IMU or GNSS message is a few hundred
/// bytes of JSON, so 64 KiB leaves room for any honest one and refuses the rest unread.
pub const DEFAULT_MAX_PAYLOAD_BYTES: usize = 64 * 1024;

/// Why a JSON message does not decode, in the words of its refusal reason: `malformed json`
/// (not JSON at all, cut short, a number out of range), `missing field`, `wrong type` (or an
/// invalid value or length), `unknown field`.
pub fn json_refusal(e: &serde_json::Error) -> &'static str {
    match e.classify() {
        serde_json::error::Category::Data => {
            let text = e.to_string();
            if text.starts_with("missing field") {
                "missing field"
            } else if text.starts_with("unknown field") {
                "unknown field"
            } else {
                "wrong type"
            }
        }
        serde_json::error::Category::Syntax | serde_json::error::Category::Eof | serde_json::error::Category::Io => "malformed json",
    }
}

/// Whether a Zenoh sample's encoding can hold the JSON the inputs take: JSON, text, or none
/// set (a publisher that does not say). Anything else (CBOR, protobuf, …) is refused as
/// `wrong encoding`.
pub fn json_encoding(encoding: &zenoh::bytes::Encoding) -> bool {
    let named = encoding.to_string();
    let base = named.split(';').next().unwrap_or_default();
    ["application/json", "text/json", "zenoh/bytes", "zenoh/string", "text/plain"].contains(&base)
}

/// Check a sample's size and encoding before anything reads it; the refusal reason if not.
fn admit(sample: &zenoh::sample::Sample, max_payload_bytes: usize) -> Result<Vec<u8>, &'static str> {
    if sample.payload().len() > max_payload_bytes {
        return Err("payload too large");
    }
    if !json_encoding(sample.encoding()) {
        return Err("wrong encoding");
    }
    Ok(sample.payload().to_bytes().into_owned())
}

/// Decode one IMU message and offer it.
pub fn imu_message(bytes: &[u8], clock: &Mutex<RateIntegrator>, out: &InputSender) -> Result<(), crate::daemon::input::SolverGone> {
    let msg: ImuIn = match serde_json::from_slice(bytes) {
        Ok(m) => m,
        Err(e) => {
            out.stats.refuse(&format!("imu {}", json_refusal(&e)));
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
        Err(e) => {
            out.stats.refuse(&format!("gnss {}", json_refusal(&e)));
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

/// Subscribe to the inputs, refusing payloads over `max_payload_bytes`; the returned
/// subscribers live as long as the source should.
pub async fn subscribe(session: &zenoh::Session, prefix: &str, max_payload_bytes: usize, out: InputSender) -> anyhow::Result<Vec<zenoh::pubsub::Subscriber<()>>> {
    let (imu_key, gnss_key) = keys(prefix);
    let imu_out = out.clone();
    let clock = Mutex::new(RateIntegrator::new(MAX_IMU_INTERVAL_S));
    let imu = session
        .declare_subscriber(imu_key)
        .callback(move |sample| match admit(&sample, max_payload_bytes) {
            Ok(bytes) => {
                let _ = imu_message(&bytes, &clock, &imu_out);
            }
            Err(reason) => imu_out.stats.refuse(&format!("imu {reason}")),
        })
        .await
        .map_err(|e| anyhow::anyhow!("zenoh: cannot subscribe to the IMU input: {e}"))?;
    let gnss = session
        .declare_subscriber(gnss_key)
        .callback(move |sample| match admit(&sample, max_payload_bytes) {
            Ok(bytes) => {
                let _ = gnss_message(&bytes, &out);
            }
            Err(reason) => out.stats.refuse(&format!("gnss {reason}")),
        })
        .await
        .map_err(|e| anyhow::anyhow!("zenoh: cannot subscribe to the GNSS input: {e}"))?;
    Ok(vec![imu, gnss])
}

#[cfg(test)]
mod tests {
    use super::*;
    use zenoh::bytes::Encoding;

    /// Each way a message can fail to decode has a reason of its own.
    #[test]
    fn a_message_that_does_not_decode_says_why() {
        let why = |text: &str| json_refusal(&serde_json::from_str::<ImuIn>(text).unwrap_err());
        assert_eq!(why("not json"), "malformed json");
        assert_eq!(why(r#"{"schema":"#), "malformed json");
        assert_eq!(why(r#"{"schema":"gins.imu/1","t_s":1e999}"#), "malformed json");
        assert_eq!(why(r#"{"schema":"gins.imu/1","gyro_rad_per_s":[0,0,0],"accel_m_per_s2":[0,0,-9.8]}"#), "missing field");
        assert_eq!(why(r#"{"schema":"gins.imu/1","t_s":"soon","gyro_rad_per_s":[0,0,0],"accel_m_per_s2":[0,0,-9.8]}"#), "wrong type");
        assert_eq!(why(r#"{"schema":"gins.imu/1","t_s":1.0,"gyro_rad_per_s":[0,0],"accel_m_per_s2":[0,0,-9.8]}"#), "wrong type");
        assert_eq!(why(r#"{"schema":"gins.imu/1","t_s":1.0,"speed":3}"#), "unknown field");
    }

    /// JSON, text or no encoding set are read; an encoding that cannot hold JSON is refused.
    #[test]
    fn only_encodings_that_can_hold_json_are_read() {
        for ok in [Encoding::APPLICATION_JSON, Encoding::TEXT_JSON, Encoding::ZENOH_BYTES, Encoding::ZENOH_STRING, Encoding::TEXT_PLAIN, Encoding::APPLICATION_JSON.with_schema("gins.imu/1")] {
            assert!(json_encoding(&ok), "{ok}");
        }
        for bad in [Encoding::APPLICATION_CBOR, Encoding::APPLICATION_PROTOBUF, Encoding::IMAGE_PNG] {
            assert!(!json_encoding(&bad), "{bad}");
        }
    }
}
