//! The MAVLink input: a flight controller's stream over UDP (common dialect, MAVLink 1 or 2,
//! parsed and CRC-checked by the `mavlink` crate).
//!
//! - IMU: HIGHRES_IMU (m/s², rad/s, `time_usec`), SCALED_IMU (mg, mrad/s, `time_boot_ms`), or
//!   RAW_IMU (sensor counts, `time_usec`) when the configuration gives its scales. Rate-type
//!   readings become increments over the interval since the previous reading
//!   ([`RateIntegrator`]). MAVLink's body frame is FRD, as gins's.
//! - GNSS: GPS_RAW_INT (1e-7 deg, mm, cm/s, centi-degrees; σ from HDOP × the user-range error
//!   of its fix type, as for NMEA, since the common dialect's GPS_RAW_INT here has no accuracy
//!   fields) or GPS_INPUT (m, m/s, with horizontal/vertical/speed accuracy).
//!
//! Time base: `time_usec` (or `time_boot_ms`) of each message, in seconds. A flight controller
//! stamps IMU and GPS messages on the same clock (time since boot, or Unix time), which is all
//! the filter needs. MAVLink's altitude is above mean sea level; it is used as the height, so
//! the solution's `h_m` is then MSL height (a constant geoid offset does not affect fusion).
//!
//! A datagram without a valid message (bad CRC, garbage), or an unusable message (no fix, NaN),
//! is refused and counted; other message types are ignored.

use crate::daemon::input::{Input, InputSender, RateIntegrator};
use gins_fusion::earth::Geodetic;
use gins_fusion::gnss_fix::{FixType, GnssFix, ReportedAccuracy, Velocity};
use gins_fusion::Vec3;
use mavlink::dialects::common::{GpsFixType, MavMessage};

/// The longest interval between IMU messages integrated as one sample (s).
pub const MAX_IMU_INTERVAL_S: f64 = 0.1;
/// σ per horizontal velocity axis assumed for GPS_RAW_INT (m/s), which reports none.
pub const GPS_RAW_VELOCITY_SIGMA_M_PER_S: f64 = 0.3;

/// RAW_IMU scales (per count).
#[derive(Debug, Clone, Copy, Default)]
pub struct RawScales {
    /// m/s² per count.
    pub accel_m_per_s2: Option<f64>,
    /// rad/s per count.
    pub gyro_rad_per_s: Option<f64>,
}

/// Decodes MAVLink datagrams into inputs.
#[derive(Debug)]
pub struct MavlinkDecoder {
    clock: RateIntegrator,
    raw: RawScales,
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

impl MavlinkDecoder {
    /// A decoder; RAW_IMU needs `raw` scales.
    pub fn new(raw: RawScales) -> Self {
        Self { clock: RateIntegrator::new(MAX_IMU_INTERVAL_S), raw }
    }

    fn imu(&mut self, t_s: f64, omega: Vec3, f: Vec3) -> Decoded {
        match self.clock.sample(t_s, None, omega, f) {
            Ok(s) => Decoded::Input(Input::Imu(s)),
            Err(r) => Decoded::Refused(r.reason()),
        }
    }

    /// One message.
    pub fn message(&mut self, msg: &MavMessage) -> Decoded {
        match msg {
            MavMessage::HIGHRES_IMU(m) => {
                let v = |x: f32, y: f32, z: f32| Vec3::new(x.into(), y.into(), z.into());
                self.imu(m.time_usec as f64 * 1e-6, v(m.xgyro, m.ygyro, m.zgyro), v(m.xacc, m.yacc, m.zacc))
            }
            MavMessage::SCALED_IMU(m) => {
                let mg = gins_fusion::units::G0 * 1e-3;
                let v = |x: i16, y: i16, z: i16, k: f64| Vec3::new(f64::from(x) * k, f64::from(y) * k, f64::from(z) * k);
                self.imu(f64::from(m.time_boot_ms) * 1e-3, v(m.xgyro, m.ygyro, m.zgyro, 1e-3), v(m.xacc, m.yacc, m.zacc, mg))
            }
            MavMessage::RAW_IMU(m) => {
                let (Some(ka), Some(kg)) = (self.raw.accel_m_per_s2, self.raw.gyro_rad_per_s) else {
                    return Decoded::Refused("mavlink raw_imu without configured scales");
                };
                let v = |x: i16, y: i16, z: i16, k: f64| Vec3::new(f64::from(x) * k, f64::from(y) * k, f64::from(z) * k);
                self.imu(m.time_usec as f64 * 1e-6, v(m.xgyro, m.ygyro, m.zgyro, kg), v(m.xacc, m.yacc, m.zacc, ka))
            }
            MavMessage::GPS_RAW_INT(m) => {
                let fix = fix_type(m.fix_type);
                if fix == FixType::None {
                    return Decoded::Refused("mavlink gps without fix");
                }
                let hdop = (m.eph != u16::MAX).then(|| f64::from(m.eph) / 100.0);
                let h = hdop.unwrap_or(2.0) * gins_gnss::nmea::uere_m(fix) / 2f64.sqrt();
                let velocity = (m.vel != u16::MAX && m.cog != u16::MAX).then(|| {
                    let (speed, cog) = (f64::from(m.vel) / 100.0, (f64::from(m.cog) / 100.0).to_radians());
                    Velocity {
                        v_eb_n_m_per_s: Vec3::new(speed * cog.cos(), speed * cog.sin(), 0.0),
                        sigma_n_m_per_s: Vec3::repeat(GPS_RAW_VELOCITY_SIGMA_M_PER_S),
                        has_down: false,
                    }
                });
                Decoded::Input(Input::Gnss(GnssFix {
                    t_s: m.time_usec as f64 * 1e-6,
                    week: None,
                    position: Geodetic::from_deg(f64::from(m.lat) * 1e-7, f64::from(m.lon) * 1e-7, f64::from(m.alt) * 1e-3),
                    sigma_pos_n_m: Vec3::new(h, h, 2.0 * h),
                    velocity,
                    fix,
                    satellites: (m.satellites_visible != u8::MAX).then_some(m.satellites_visible),
                    geoid_height_m: None,
                    reported: ReportedAccuracy { hdop, ..ReportedAccuracy::default() },
                }))
            }
            MavMessage::GPS_INPUT(m) => {
                let fix = fix_type(m.fix_type);
                if fix == FixType::None {
                    return Decoded::Refused("mavlink gps without fix");
                }
                let (h, v, s) = (f64::from(m.horiz_accuracy), f64::from(m.vert_accuracy), f64::from(m.speed_accuracy));
                if !(h > 0.0 && v > 0.0) {
                    return Decoded::Refused("mavlink gps_input without accuracy");
                }
                let velocity = Velocity {
                    v_eb_n_m_per_s: Vec3::new(m.vn.into(), m.ve.into(), m.vd.into()),
                    sigma_n_m_per_s: Vec3::repeat(if s > 0.0 { s } else { GPS_RAW_VELOCITY_SIGMA_M_PER_S }),
                    has_down: true,
                };
                Decoded::Input(Input::Gnss(GnssFix {
                    t_s: m.time_usec as f64 * 1e-6,
                    week: (m.time_week > 0).then_some(u32::from(m.time_week)),
                    position: Geodetic::from_deg(f64::from(m.lat) * 1e-7, f64::from(m.lon) * 1e-7, m.alt.into()),
                    sigma_pos_n_m: Vec3::new(h / 2f64.sqrt(), h / 2f64.sqrt(), v),
                    velocity: Some(velocity),
                    fix,
                    satellites: (m.satellites_visible != u8::MAX).then_some(m.satellites_visible),
                    geoid_height_m: None,
                    reported: ReportedAccuracy {
                        horizontal_m: Some(h),
                        vertical_m: Some(v),
                        speed_m_per_s: (s > 0.0).then_some(s),
                        hdop: Some(f64::from(m.hdop)),
                    },
                }))
            }
            _ => Decoded::Ignored,
        }
    }

    /// Every message of one datagram, in order.
    pub fn datagram(&mut self, bytes: &[u8], mut each: impl FnMut(Decoded)) {
        let mut reader = mavlink::MavlinkReader::new(bytes);
        let mut any = false;
        loop {
            match reader.read_any_message::<MavMessage>() {
                Ok((_, msg)) => {
                    any = true;
                    each(self.message(&msg));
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

/// Receive on `bind` until the solver goes.
pub async fn run(socket: tokio::net::UdpSocket, raw: RawScales, out: InputSender) -> anyhow::Result<()> {
    let mut decoder = MavlinkDecoder::new(raw);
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
