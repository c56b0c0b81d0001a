//! The MAVLink input: a flight controller's stream over UDP (common dialect, MAVLink 1 or 2 with
//! its extension fields, parsed and CRC-checked by the `mavlink` crate), as PX4 and ArduPilot
//! send it.
//!
//! - IMU: one message, chosen in the configuration ([`ImuMessage`]): HIGHRES_IMU of one `id`
//!   (m/s², rad/s, `time_usec`; PX4), SCALED_IMU/2/3 (mg, mrad/s, `time_boot_ms`) or RAW_IMU
//!   (counts, `time_usec`; ArduPilot's are mg and mrad/s: `raw_imu_units = "ardupilot"`). The
//!   others are counted as not selected: two IMUs interleaved are not one sensor. Rate-type
//!   readings become increments over the interval since the previous reading
//!   ([`RateIntegrator`]). MAVLink's body frame is FRD, as gins's.
//! - GNSS: GPS_RAW_INT (1e-7 deg, mm, cm/s, centi-degrees) with its accuracy fields `h_acc`,
//!   `v_acc`, `vel_acc` when present (HDOP × the user-range error of its fix type only
//!   without them) and `alt_ellipsoid` when present (else MSL height, plus
//!   `geoid_separation_m` when configured, and the fix says which datum); or GPS_INPUT.
//! - Only messages of the configured `sysid`/`compid` are used, when set; never those of the
//!   daemon's own MAVLink outputs (counted), so its output cannot come back as input.
//!
//! Time base ([`GnssTime`]): the IMU messages are stamped on the autopilot's boot clock. PX4
//! stamps GPS_RAW_INT on the same clock at reception (a latency to take off); ArduPilot stamps
//! it in Unix time, put on the boot clock here with SYSTEM_TIME's pair of the two clocks. A
//! fix on another clock than the IMU's is refused by the navigator (`ahead_of_imu`,
//! `too_old`), and a run of those is reported as a clock mismatch in `status`.
//!
//! A datagram without a valid message (bad CRC, garbage), or an unusable message (no fix, no
//! time, NaN), is refused and counted; other message types are ignored.

use crate::daemon::input::{Input, InputSender, RateIntegrator};
use gins_fusion::earth::Geodetic;
use gins_fusion::gnss_fix::{FixType, GnssFix, HeightDatum, ReportedAccuracy, Velocity};
use gins_fusion::Vec3;
use mavlink::dialects::common::{GpsFixType, HighresImuUpdatedFlags, MavMessage};
use serde::Deserialize;

/// The longest interval between IMU messages integrated as one sample (s).
pub const MAX_IMU_INTERVAL_S: f64 = 0.1;
/// σ per horizontal velocity axis assumed for GPS_RAW_INT without `vel_acc` (m/s): a
/// single-frequency receiver's Doppler velocity in open sky.
pub const GPS_RAW_VELOCITY_SIGMA_M_PER_S: f64 = 0.3;

/// Which IMU message is the sensor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ImuMessage {
    /// HIGHRES_IMU of `highres_imu_id` (PX4's per-instance stream).
    #[default]
    HighresImu,
    /// SCALED_IMU (the first IMU).
    ScaledImu,
    /// SCALED_IMU2 (ArduPilot's second IMU).
    ScaledImu2,
    /// SCALED_IMU3 (the third).
    ScaledImu3,
    /// RAW_IMU (ArduPilot's first IMU), with `raw_imu_units`.
    RawImu,
}

/// What a GPS message's `time_usec` is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum GnssTime {
    /// On the IMU's clock (PX4: time since boot).
    #[default]
    AutopilotClock,
    /// Unix time (ArduPilot's GPS_RAW_INT), put on the boot clock with the latest SYSTEM_TIME
    /// (`time_unix_usec` against `time_boot_ms`).
    Unix,
    /// Not used: the fix is stamped with the newest IMU message's time on arrival.
    Arrival,
}

/// RAW_IMU's units.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum RawImuUnits {
    /// ArduPilot: mg and mrad/s, as SCALED_IMU.
    Ardupilot,
    /// Scales per count.
    Scales {
        /// m/s² per count.
        accel_m_per_s2_per_count: f64,
        /// rad/s per count.
        gyro_rad_per_s_per_count: f64,
    },
}

impl RawImuUnits {
    fn scales(self) -> (f64, f64) {
        match self {
            RawImuUnits::Ardupilot => (gins_fusion::units::G0 * 1e-3, 1e-3),
            RawImuUnits::Scales { accel_m_per_s2_per_count, gyro_rad_per_s_per_count } => (accel_m_per_s2_per_count, gyro_rad_per_s_per_count),
        }
    }
}

fn default_bind() -> String {
    "0.0.0.0:14550".into()
}

/// The `[[source]] kind = "mavlink"` table. docs/daemon.md has a tested setting for PX4 and
/// one for ArduPilot.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MavlinkConfig {
    /// Local address to receive on (default `0.0.0.0:14550`).
    #[serde(default = "default_bind")]
    pub bind: String,
    /// The IMU message used (default `highres_imu`).
    #[serde(default)]
    pub imu: ImuMessage,
    /// HIGHRES_IMU's `id` used (the IMU instance; default 0).
    #[serde(default)]
    pub highres_imu_id: u8,
    /// RAW_IMU's units (required for `imu = "raw_imu"`).
    pub raw_imu_units: Option<RawImuUnits>,
    /// Only this system's messages (default: any).
    pub sysid: Option<u32>,
    /// Only this component's messages (default: any).
    pub compid: Option<u8>,
    /// What the GPS messages' time stamps are (default `autopilot_clock`).
    #[serde(default)]
    pub gnss_time: GnssTime,
    /// Taken off each fix's time stamp (s, 0..=1): PX4 stamps GPS_RAW_INT when the autopilot
    /// receives it, after the receiver's latency.
    #[serde(default)]
    pub gnss_latency_s: f64,
    /// Geoid height N (m) added to the MSL altitude of a fix without `alt_ellipsoid` (when
    /// not given, such fixes' heights stay MSL and say so).
    pub geoid_separation_m: Option<f64>,
    /// Senders (sysid, compid) whose messages are never used: this daemon's own MAVLink
    /// outputs, so what it sends never comes back as input (set from `[[output]]`).
    #[serde(skip)]
    pub ignore_senders: Vec<(u8, u8)>,
}

impl MavlinkConfig {
    /// A configuration on `bind` with every default.
    pub fn on(bind: &str) -> Self {
        toml::from_str(&format!("bind = {bind:?}")).expect("the defaults parse")
    }

    /// Check what serde cannot.
    pub fn validate(&self) -> Result<(), String> {
        if !(0.0..=1.0).contains(&self.gnss_latency_s) {
            return Err(format!("gnss_latency_s = {}: must be in 0..=1", self.gnss_latency_s));
        }
        if self.imu == ImuMessage::RawImu && self.raw_imu_units.is_none() {
            return Err("imu = \"raw_imu\" needs raw_imu_units (\"ardupilot\", or { scales = { … } })".into());
        }
        if let Some(RawImuUnits::Scales { accel_m_per_s2_per_count: a, gyro_rad_per_s_per_count: g }) = self.raw_imu_units {
            if !(a.is_finite() && a > 0.0 && g.is_finite() && g > 0.0) {
                return Err("raw_imu_units scales must be > 0".into());
            }
        }
        Ok(())
    }
}

/// Decodes MAVLink datagrams into inputs.
#[derive(Debug)]
pub struct MavlinkDecoder {
    config: MavlinkConfig,
    clock: RateIntegrator,
    /// Unix time minus boot time (µs), from the latest SYSTEM_TIME.
    unix_minus_boot_us: Option<i128>,
    /// The newest IMU message's time (s, boot clock).
    last_imu_t_s: Option<f64>,
}

/// What one message gave.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Decoded {
    /// An input for the solver.
    Input(Input),
    /// Refused, with the counter key.
    Refused(&'static str),
    /// A message type the daemon does not use.
    Ignored,
}

fn fix_type(t: GpsFixType) -> FixType {
    match t {
        GpsFixType::GPS_FIX_TYPE_2D_FIX => FixType::Fix2d,
        GpsFixType::GPS_FIX_TYPE_3D_FIX | GpsFixType::GPS_FIX_TYPE_STATIC | GpsFixType::GPS_FIX_TYPE_PPP => FixType::Fix3d,
        GpsFixType::GPS_FIX_TYPE_DGPS => FixType::Dgnss,
        GpsFixType::GPS_FIX_TYPE_RTK_FLOAT => FixType::RtkFloat,
        GpsFixType::GPS_FIX_TYPE_RTK_FIXED => FixType::RtkFixed,
        _ => FixType::None,
    }
}

/// Three i16 readings times a scale.
fn scaled(x: i16, y: i16, z: i16, k: f64) -> Vec3 {
    Vec3::new(f64::from(x) * k, f64::from(y) * k, f64::from(z) * k)
}

/// The counter of messages from this daemon's own MAVLink outputs.
pub const OWN_OUTPUT: &str = "mavlink message from this daemon's own output (ignored)";

const NOT_SELECTED: &str = "mavlink imu message not the configured one";

impl MavlinkDecoder {
    /// A decoder for a checked configuration.
    pub fn new(config: MavlinkConfig) -> Self {
        Self { config, clock: RateIntegrator::new(MAX_IMU_INTERVAL_S), unix_minus_boot_us: None, last_imu_t_s: None }
    }

    fn imu(&mut self, wanted: ImuMessage, t_s: f64, omega: Vec3, f: Vec3) -> Decoded {
        if wanted != self.config.imu {
            return Decoded::Refused(NOT_SELECTED);
        }
        self.last_imu_t_s = Some(t_s);
        match self.clock.sample(t_s, None, omega, f) {
            Ok(s) => Decoded::Input(Input::Imu(s)),
            Err(r) => Decoded::Refused(r.reason()),
        }
    }

    /// A GPS message's `time_usec` on the IMU's clock (s), less the configured latency.
    fn gnss_time_s(&self, time_usec: u64) -> Result<f64, &'static str> {
        let t_s = match self.config.gnss_time {
            GnssTime::AutopilotClock if time_usec == 0 => return Err("mavlink gps without time"),
            GnssTime::AutopilotClock => time_usec as f64 * 1e-6,
            GnssTime::Unix if time_usec == 0 => return Err("mavlink gps without time"),
            GnssTime::Unix => {
                let Some(offset) = self.unix_minus_boot_us else { return Err("mavlink gps before system_time") };
                (i128::from(time_usec) - offset) as f64 * 1e-6
            }
            GnssTime::Arrival => self.last_imu_t_s.ok_or("mavlink gps before the first imu message")?,
        };
        Ok(t_s - self.config.gnss_latency_s)
    }

    fn height(&self, msl_m: f64, ellipsoid_m: Option<f64>) -> (f64, HeightDatum) {
        match (ellipsoid_m, self.config.geoid_separation_m) {
            (Some(h), _) => (h, HeightDatum::Ellipsoid),
            (None, Some(n)) => (msl_m + n, HeightDatum::Ellipsoid),
            (None, None) => (msl_m, HeightDatum::MeanSeaLevel),
        }
    }

    /// One message from `sysid`/`compid`.
    pub fn message(&mut self, header: &mavlink::MavHeader, msg: &MavMessage) -> Decoded {
        if self.config.ignore_senders.iter().any(|&(s, c)| u32::from(s) == header.system_id && c == header.component_id) {
            return Decoded::Refused(OWN_OUTPUT);
        }
        if self.config.sysid.is_some_and(|s| s != header.system_id) || self.config.compid.is_some_and(|c| c != header.component_id) {
            return Decoded::Refused("mavlink other system or component");
        }
        match msg {
            MavMessage::HIGHRES_IMU(m) => {
                if m.id != self.config.highres_imu_id {
                    return Decoded::Refused(NOT_SELECTED);
                }
                let needed = HighresImuUpdatedFlags::from_bits_truncate(0b11_1111);
                // A sender that sets no flag at all does not report them; one that does must
                // have refreshed accelerometer and gyro.
                if !m.fields_updated.is_empty() && !m.fields_updated.contains(needed) {
                    return Decoded::Refused("mavlink highres_imu without fresh accel and gyro");
                }
                let v = |x: f32, y: f32, z: f32| Vec3::new(x.into(), y.into(), z.into());
                self.imu(ImuMessage::HighresImu, m.time_usec as f64 * 1e-6, v(m.xgyro, m.ygyro, m.zgyro), v(m.xacc, m.yacc, m.zacc))
            }
            MavMessage::SCALED_IMU(m) => self.scaled_imu(ImuMessage::ScaledImu, m.time_boot_ms, [m.xgyro, m.ygyro, m.zgyro], [m.xacc, m.yacc, m.zacc]),
            MavMessage::SCALED_IMU2(m) => self.scaled_imu(ImuMessage::ScaledImu2, m.time_boot_ms, [m.xgyro, m.ygyro, m.zgyro], [m.xacc, m.yacc, m.zacc]),
            MavMessage::SCALED_IMU3(m) => self.scaled_imu(ImuMessage::ScaledImu3, m.time_boot_ms, [m.xgyro, m.ygyro, m.zgyro], [m.xacc, m.yacc, m.zacc]),
            MavMessage::RAW_IMU(m) => {
                let Some(units) = self.config.raw_imu_units else { return Decoded::Refused(NOT_SELECTED) };
                let (ka, kg) = units.scales();
                self.imu(ImuMessage::RawImu, m.time_usec as f64 * 1e-6, scaled(m.xgyro, m.ygyro, m.zgyro, kg), scaled(m.xacc, m.yacc, m.zacc, ka))
            }
            MavMessage::SYSTEM_TIME(m) => {
                if m.time_unix_usec == 0 {
                    return Decoded::Refused("mavlink system_time without unix time");
                }
                self.unix_minus_boot_us = Some(i128::from(m.time_unix_usec) - i128::from(m.time_boot_ms) * 1000);
                Decoded::Ignored
            }
            MavMessage::GPS_RAW_INT(m) => self.gps_raw_int(m),
            MavMessage::GPS_INPUT(m) => self.gps_input(m),
            _ => Decoded::Ignored,
        }
    }

    fn scaled_imu(&mut self, which: ImuMessage, time_boot_ms: u32, gyro_mrad: [i16; 3], accel_mg: [i16; 3]) -> Decoded {
        let mg = gins_fusion::units::G0 * 1e-3;
        let omega = scaled(gyro_mrad[0], gyro_mrad[1], gyro_mrad[2], 1e-3);
        self.imu(which, f64::from(time_boot_ms) * 1e-3, omega, scaled(accel_mg[0], accel_mg[1], accel_mg[2], mg))
    }

    fn gps_raw_int(&mut self, m: &mavlink::dialects::common::GPS_RAW_INT_DATA) -> Decoded {
        let fix = fix_type(m.fix_type);
        if fix == FixType::None {
            return Decoded::Refused("mavlink gps without fix");
        }
        let t_s = match self.gnss_time_s(m.time_usec) {
            Ok(t) => t,
            Err(reason) => return Decoded::Refused(reason),
        };
        // The MAVLink 2 extension fields read 0 when the sender did not fill them.
        let given = |mm: u32| (mm > 0 && mm != u32::MAX).then(|| f64::from(mm) * 1e-3);
        let (h_acc, v_acc, vel_acc) = (given(m.h_acc), given(m.v_acc), given(m.vel_acc));
        let hdop = (m.eph != u16::MAX).then(|| f64::from(m.eph) / 100.0);
        let (sigma_h, sigma_v) = match (h_acc, v_acc) {
            (Some(h), v) => (h / 2f64.sqrt(), v.unwrap_or(2.0 * h)),
            (None, _) => {
                let h = hdop.unwrap_or(2.0) * gins_gnss::nmea::uere_m(fix) / 2f64.sqrt();
                (h, 2.0 * h)
            }
        };
        let velocity = (m.vel != u16::MAX && m.cog != u16::MAX).then(|| {
            let (speed, cog) = (f64::from(m.vel) / 100.0, (f64::from(m.cog) / 100.0).to_radians());
            Velocity {
                v_eb_n_m_per_s: Vec3::new(speed * cog.cos(), speed * cog.sin(), 0.0),
                sigma_n_m_per_s: Vec3::repeat(vel_acc.unwrap_or(GPS_RAW_VELOCITY_SIGMA_M_PER_S)),
                has_down: false,
            }
        });
        let ellipsoid = (m.alt_ellipsoid != 0).then(|| f64::from(m.alt_ellipsoid) * 1e-3);
        let (h_m, height_datum) = self.height(f64::from(m.alt) * 1e-3, ellipsoid);
        Decoded::Input(Input::Gnss(GnssFix {
            t_s,
            week: None,
            position: Geodetic::from_deg(f64::from(m.lat) * 1e-7, f64::from(m.lon) * 1e-7, h_m),
            sigma_pos_n_m: Vec3::new(sigma_h, sigma_h, sigma_v),
            velocity,
            fix,
            satellites: (m.satellites_visible != u8::MAX).then_some(m.satellites_visible),
            geoid_height_m: None,
            height_datum,
            reported: ReportedAccuracy { hdop, horizontal_m: h_acc, vertical_m: v_acc, speed_m_per_s: vel_acc },
        }))
    }

    fn gps_input(&mut self, m: &mavlink::dialects::common::GPS_INPUT_DATA) -> Decoded {
        let fix = fix_type(m.fix_type);
        if fix == FixType::None {
            return Decoded::Refused("mavlink gps without fix");
        }
        let (h, v, s) = (f64::from(m.horiz_accuracy), f64::from(m.vert_accuracy), f64::from(m.speed_accuracy));
        if !(h > 0.0 && v > 0.0) {
            return Decoded::Refused("mavlink gps_input without accuracy");
        }
        let t_s = match self.gnss_time_s(m.time_usec) {
            Ok(t) => t,
            Err(reason) => return Decoded::Refused(reason),
        };
        let velocity = Velocity {
            v_eb_n_m_per_s: Vec3::new(m.vn.into(), m.ve.into(), m.vd.into()),
            sigma_n_m_per_s: Vec3::repeat(if s > 0.0 { s } else { GPS_RAW_VELOCITY_SIGMA_M_PER_S }),
            has_down: true,
        };
        // GPS_INPUT's alt is MSL.
        let (h_m, height_datum) = self.height(m.alt.into(), None);
        Decoded::Input(Input::Gnss(GnssFix {
            t_s,
            week: (m.time_week > 0).then_some(u32::from(m.time_week)),
            position: Geodetic::from_deg(f64::from(m.lat) * 1e-7, f64::from(m.lon) * 1e-7, h_m),
            sigma_pos_n_m: Vec3::new(h / 2f64.sqrt(), h / 2f64.sqrt(), v),
            velocity: Some(velocity),
            fix,
            satellites: (m.satellites_visible != u8::MAX).then_some(m.satellites_visible),
            geoid_height_m: None,
            height_datum,
            reported: ReportedAccuracy {
                horizontal_m: Some(h),
                vertical_m: Some(v),
                speed_m_per_s: (s > 0.0).then_some(s),
                hdop: Some(f64::from(m.hdop)),
            },
        }))
    }

    /// Every message of one datagram, in order.
    pub fn datagram(&mut self, bytes: &[u8], mut each: impl FnMut(Decoded)) {
        let mut reader = mavlink::MavlinkReader::new(bytes);
        let mut any = false;
        loop {
            match reader.read_any_message::<MavMessage>() {
                Ok((header, msg)) => {
                    any = true;
                    each(self.message(&header, &msg));
                }
                Err(mavlink::error::MessageReadError::Io(_)) => break,
                Err(mavlink::error::MessageReadError::Parse(_)) => each(Decoded::Refused("mavlink unparsable message")),
            }
        }
        if !any {
            each(Decoded::Refused("mavlink datagram without a valid message"));
        }
    }
}

/// Receive on `socket` until the solver goes.
pub async fn run(socket: tokio::net::UdpSocket, config: MavlinkConfig, out: InputSender) -> anyhow::Result<()> {
    let mut decoder = MavlinkDecoder::new(config);
    let mut buf = vec![0u8; 65_536];
    loop {
        let n = socket.recv(&mut buf).await?;
        let mut gone = false;
        decoder.datagram(&buf[..n], |d| match d {
            Decoded::Input(i) => gone |= out.offer(i).is_err(),
            Decoded::Refused(reason) => out.stats.refuse(reason),
            Decoded::Ignored => {}
        });
        if gone {
            return Ok(());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::{GPS_RAW_INT_DATA, HIGHRES_IMU_DATA, RAW_IMU_DATA, SCALED_IMU2_DATA, SYSTEM_TIME_DATA};

    const AUTOPILOT: mavlink::MavHeader = mavlink::MavHeader { system_id: 1, component_id: 1, sequence: 0 };

    fn decoder(toml_text: &str) -> MavlinkDecoder {
        let c: MavlinkConfig = toml::from_str(toml_text).unwrap();
        c.validate().unwrap();
        MavlinkDecoder::new(c)
    }

    fn gps(time_usec: u64) -> GPS_RAW_INT_DATA {
        GPS_RAW_INT_DATA {
            time_usec,
            lat: 472_000_000,
            lon: 85_000_000,
            alt: 430_000,
            eph: 80,
            epv: 120,
            vel: 1000,
            cog: 9000,
            fix_type: GpsFixType::GPS_FIX_TYPE_3D_FIX,
            satellites_visible: 14,
            ..Default::default()
        }
    }

    /// The daemon's own GPS_INPUT, come back on the link (an autopilot forwarding it, or the
    /// same UDP port), is never taken as a fix; the autopilot's is.
    #[test]
    fn the_daemons_own_output_is_never_taken_as_input() {
        let mut d = decoder("bind = \"127.0.0.1:1\"\n");
        d.config.ignore_senders = vec![(1, 191)];
        let output: crate::daemon::output::mavlink::MavlinkOutput = toml::from_str("message = \"gps_input\"\ntarget = \"udp:127.0.0.1:1\"\n").unwrap();
        let own = MavMessage::GPS_INPUT(crate::daemon::output::mavlink::gps_input(&crate::daemon::output::tests::test_sample(), &output, 0.0));
        let companion = mavlink::MavHeader { system_id: 1, component_id: 191, sequence: 0 };
        assert_eq!(d.message(&companion, &own), Decoded::Refused(OWN_OUTPUT));
        assert!(matches!(d.message(&AUTOPILOT, &own), Decoded::Input(Input::Gnss(_))), "the same message from another sender is a fix");
    }

    fn fix(d: Decoded) -> GnssFix {
        match d {
            Decoded::Input(Input::Gnss(f)) => f,
            other => panic!("not a fix: {other:?}"),
        }
    }

    /// PX4: HIGHRES_IMU per instance and GPS_RAW_INT, both on the boot clock; the GPS stamp is
    /// the reception time, so the configured latency comes off; with `h_acc` and
    /// `alt_ellipsoid` those are used.
    #[test]
    fn px4_messages_decode_on_the_boot_clock_with_the_latency_taken_off() {
        let mut d = decoder("bind = \"127.0.0.1:1\"\nhighres_imu_id = 1\ngnss_latency_s = 0.1\n");
        let imu = |id: u8, time_usec: u64| MavMessage::HIGHRES_IMU(HIGHRES_IMU_DATA { time_usec, zacc: -9.8, id, fields_updated: HighresImuUpdatedFlags::all(), ..Default::default() });
        assert_eq!(d.message(&AUTOPILOT, &imu(0, 1_000_000)), Decoded::Refused(NOT_SELECTED), "instance 0 is another IMU");
        assert_eq!(d.message(&AUTOPILOT, &imu(1, 1_000_000)), Decoded::Refused("imu first reading (starts the clock)"));
        assert!(matches!(d.message(&AUTOPILOT, &imu(1, 1_004_000)), Decoded::Input(Input::Imu(s)) if (s.dt_s - 0.004).abs() < 1e-9));
        let stale = MavMessage::HIGHRES_IMU(HIGHRES_IMU_DATA { time_usec: 1_008_000, id: 1, fields_updated: HighresImuUpdatedFlags::from_bits_truncate(0b1_1100_0000), ..Default::default() });
        assert_eq!(d.message(&AUTOPILOT, &stale), Decoded::Refused("mavlink highres_imu without fresh accel and gyro"));

        let with_acc = GPS_RAW_INT_DATA { alt_ellipsoid: 477_500, h_acc: 1400, v_acc: 2500, vel_acc: 150, ..gps(1_200_000) };
        let f = fix(d.message(&AUTOPILOT, &MavMessage::GPS_RAW_INT(with_acc)));
        assert!((f.t_s - 1.1).abs() < 1e-9, "{}", f.t_s);
        assert!((f.position.h_m - 477.5).abs() < 1e-9 && f.height_datum == HeightDatum::Ellipsoid);
        assert!((f.sigma_pos_n_m.x - 1.4 / 2f64.sqrt()).abs() < 1e-9 && (f.sigma_pos_n_m.z - 2.5).abs() < 1e-9);
        assert!((f.velocity.unwrap().sigma_n_m_per_s.x - 0.15).abs() < 1e-9 && (f.velocity.unwrap().v_eb_n_m_per_s.y - 10.0).abs() < 1e-9);
        // MAVLink 1 (no extensions): HDOP × UERE, and the MSL height says so.
        let f = fix(d.message(&AUTOPILOT, &MavMessage::GPS_RAW_INT(gps(1_400_000))));
        assert_eq!(f.height_datum, HeightDatum::MeanSeaLevel);
        assert!((f.sigma_pos_n_m.x - 0.8 * gins_gnss::nmea::uere_m(FixType::Fix3d) / 2f64.sqrt()).abs() < 1e-9);
        assert_eq!(d.message(&AUTOPILOT, &MavMessage::GPS_RAW_INT(gps(0))), Decoded::Refused("mavlink gps without time"));
    }

    /// ArduPilot: RAW_IMU in mg and mrad/s and SCALED_IMU2 for the second IMU, both on the
    /// boot clock; GPS_RAW_INT in Unix time, put on the boot clock by SYSTEM_TIME.
    #[test]
    fn ardupilot_messages_decode_with_unix_gps_time_mapped_by_system_time() {
        let mut d = decoder("bind = \"127.0.0.1:1\"\nimu = \"raw_imu\"\nraw_imu_units = \"ardupilot\"\ngnss_time = \"unix\"\nsysid = 1\n");
        let raw = |time_usec: u64| MavMessage::RAW_IMU(RAW_IMU_DATA { time_usec, zacc: -1000, zgyro: 100, ..Default::default() });
        d.message(&AUTOPILOT, &raw(20_000_000));
        let Decoded::Input(Input::Imu(s)) = d.message(&AUTOPILOT, &raw(20_020_000)) else { panic!() };
        assert!((s.dv_b_m_per_s.z / s.dt_s + gins_fusion::units::G0).abs() < 1e-9, "-1000 mg");
        assert!((s.dtheta_b_rad.z / s.dt_s - 0.1).abs() < 1e-9, "100 mrad/s");
        let second = MavMessage::SCALED_IMU2(SCALED_IMU2_DATA { time_boot_ms: 20_030, zacc: -1000, ..Default::default() });
        assert_eq!(d.message(&AUTOPILOT, &second), Decoded::Refused(NOT_SELECTED));
        let other = mavlink::MavHeader { system_id: 2, ..AUTOPILOT };
        assert_eq!(d.message(&other, &raw(20_040_000)), Decoded::Refused("mavlink other system or component"));

        let unix_boot_us = 1_765_000_000_000_000u64;
        let gps_unix = gps(unix_boot_us + 20_010_000);
        assert_eq!(d.message(&AUTOPILOT, &MavMessage::GPS_RAW_INT(gps_unix.clone())), Decoded::Refused("mavlink gps before system_time"));
        let time = MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA { time_unix_usec: unix_boot_us + 20_000_000, time_boot_ms: 20_000 });
        assert_eq!(d.message(&AUTOPILOT, &time), Decoded::Ignored);
        let f = fix(d.message(&AUTOPILOT, &MavMessage::GPS_RAW_INT(gps_unix)));
        assert!((f.t_s - 20.01).abs() < 1e-6, "on the boot clock: {}", f.t_s);
    }

    #[test]
    fn arrival_time_stamps_a_fix_with_the_newest_imu_time() {
        let mut d = decoder("bind = \"127.0.0.1:1\"\nimu = \"scaled_imu2\"\ngnss_time = \"arrival\"\ngnss_latency_s = 0.05\n");
        assert_eq!(d.message(&AUTOPILOT, &MavMessage::GPS_RAW_INT(gps(5))), Decoded::Refused("mavlink gps before the first imu message"));
        d.message(&AUTOPILOT, &MavMessage::SCALED_IMU2(SCALED_IMU2_DATA { time_boot_ms: 7_000, ..Default::default() }));
        assert!((fix(d.message(&AUTOPILOT, &MavMessage::GPS_RAW_INT(gps(5)))).t_s - 6.95).abs() < 1e-9);
    }
}
