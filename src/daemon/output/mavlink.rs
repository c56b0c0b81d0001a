//! MAVLink to an autopilot: GPS_INPUT (ArduPilot's MAVLink GPS, `GPS1_TYPE = 14`) or ODOMETRY
//! (PX4's external vision, ArduPilot's ExternalNav), MAVLink 2, over UDP or a serial port.
//!
//! What each autopilot reads (from their sources: ArduPilot `AP_GPS_MAV.cpp` and
//! `GCS_Common.cpp` `handle_odometry`, PX4 `mavlink_receiver.cpp` `handle_message_odometry`):
//!
//! - GPS_INPUT: ArduPilot takes position, MSL altitude, velocity, the three accuracies (each
//!   unless its ignore flag is set), `fix_type`, `satellites_visible`, and `time_week` /
//!   `time_week_ms` (its GPS time; it corrects transport jitter with them once `time_week > 0`
//!   and the fix is 3D). PX4 does not read GPS_INPUT as a GPS.
//! - ODOMETRY: ArduPilot takes only `frame_id = MAV_FRAME_LOCAL_FRD` with `child_frame_id =
//!   MAV_FRAME_BODY_FRD`; PX4 takes LOCAL_NED/FRD/ENU/FLU and an `estimator_type` of VISION,
//!   VIO, MOCAP or UNKNOWN (not GPS_INS: it drops those), and copies the covariances'
//!   diagonals. gins sends LOCAL_FRD (here x north, y east, z down from the origin: an FRD
//!   world frame whose heading is north) with velocity and rates in BODY_FRD, as VIO.
//!
//! **Honest fields** ([`gps_input`], [`odometry`]): the accuracies are the filter's σ, the fix
//! type comes from σ_h ([`fix_type_for`]), so an autopilot stops trusting a coasting
//! solution when it should, and `alt` is above mean sea level by EGM96
//! ([`gins_gnss::geoid`]), never the ellipsoidal height. Nothing is sent without a solution or
//! with a non-finite number (the solver takes no such sample), and the MAVLink source of the
//! same daemon ignores messages from this output's sysid/compid, so its own output never
//! comes back as input.

use super::{Fused, Slot};
use gins_fusion::earth::{ned_offset, Geodetic};
use gins_fusion::gnss_fix::HeightDatum;
use gins_fusion::Mat3;
#[allow(deprecated)]
use mavlink::dialects::common::SET_GPS_GLOBAL_ORIGIN_DATA;
use mavlink::dialects::common::{GpsFixType, GpsInputIgnoreFlags, MavEstimatorType, MavFrame, MavMessage, GPS_INPUT_DATA, ODOMETRY_DATA};
use serde::Deserialize;
use std::sync::Arc;

/// Which message the output sends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MavlinkMessage {
    /// GPS_INPUT (#232): gins as the autopilot's GPS (ArduPilot `GPS1_TYPE = 14`).
    GpsInput,
    /// ODOMETRY (#331) in a local frame, with SET_GPS_GLOBAL_ORIGIN for its origin.
    Odometry,
}

impl MavlinkMessage {
    /// The message's MAVLink name.
    pub fn name(&self) -> &'static str {
        match self {
            Self::GpsInput => "GPS_INPUT",
            Self::Odometry => "ODOMETRY",
        }
    }
}

/// `[[output]] kind = "mavlink"`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MavlinkOutput {
    /// `gps_input` or `odometry`.
    pub message: MavlinkMessage,
    /// Where to: `udp:HOST:PORT` or `serial:DEVICE:BAUD` (e.g. `serial:/dev/ttyAMA0:921600`).
    pub target: String,
    /// Messages per second of input time (default: 5 for GPS_INPUT, a GPS's rate; 30 for
    /// ODOMETRY, as PX4 and ArduPilot expect vision at 30 Hz).
    pub rate_hz: Option<f64>,
    /// This sender's system id (default 1: a companion computer shares its vehicle's).
    #[serde(default = "default_sysid")]
    pub sysid: u8,
    /// This sender's component id (default 191, MAV_COMP_ID_ONBOARD_COMPUTER).
    #[serde(default = "default_compid")]
    pub compid: u8,
    /// GPS_INPUT: a 3D fix while σ_h is below this (m).
    #[serde(default = "default_fix_3d")]
    pub fix_3d_below_m: f64,
    /// GPS_INPUT: a 2D fix while σ_h is below this (m); above it, no fix.
    #[serde(default = "default_fix_2d")]
    pub fix_2d_below_m: f64,
    /// GPS_INPUT's `gps_id` (which of the autopilot's MAVLink GPSes).
    #[serde(default)]
    pub gps_id: u8,
    /// ODOMETRY: the autopilot's system id that SET_GPS_GLOBAL_ORIGIN is for (default 1).
    #[serde(default = "default_sysid")]
    pub target_system: u8,
}

fn default_sysid() -> u8 {
    1
}

fn default_compid() -> u8 {
    191
}

fn default_fix_3d() -> f64 {
    5.0
}

fn default_fix_2d() -> f64 {
    15.0
}

/// A parsed `target`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Target {
    /// UDP datagrams to this address.
    Udp(String),
    /// A serial port at this baud rate.
    Serial {
        /// The device.
        device: String,
        /// Bits per second.
        baud: u32,
    },
}

impl Target {
    /// `udp:HOST:PORT` or `serial:DEVICE:BAUD`.
    pub fn parse(s: &str) -> Result<Self, String> {
        if let Some(addr) = s.strip_prefix("udp:") {
            return if addr.rsplit_once(':').is_some_and(|(h, p)| !h.is_empty() && p.parse::<u16>().is_ok()) {
                Ok(Self::Udp(addr.to_string()))
            } else {
                Err(format!("{s:?}: expected udp:HOST:PORT"))
            };
        }
        if let Some(rest) = s.strip_prefix("serial:") {
            return match rest.rsplit_once(':') {
                Some((device, baud)) if !device.is_empty() => match baud.parse::<u32>() {
                    Ok(b) if b > 0 => Ok(Self::Serial { device: device.to_string(), baud: b }),
                    _ => Err(format!("{s:?}: the baud rate {baud:?} is not a positive number")),
                },
                _ => Err(format!("{s:?}: expected serial:DEVICE:BAUD")),
            };
        }
        Err(format!("{s:?}: expected udp:HOST:PORT or serial:DEVICE:BAUD"))
    }
}

impl MavlinkOutput {
    /// The configured rate or the message's default.
    pub fn rate_hz(&self) -> f64 {
        self.rate_hz.unwrap_or(match self.message {
            MavlinkMessage::GpsInput => 5.0,
            MavlinkMessage::Odometry => 30.0,
        })
    }

    /// Check what serde cannot.
    pub fn validate(&self) -> Result<(), String> {
        Target::parse(&self.target)?;
        if !(self.fix_3d_below_m > 0.0 && self.fix_2d_below_m >= self.fix_3d_below_m && self.fix_2d_below_m.is_finite()) {
            return Err(format!("fix_3d_below_m = {}, fix_2d_below_m = {}: need 0 < 3D ≤ 2D", self.fix_3d_below_m, self.fix_2d_below_m));
        }
        Ok(())
    }
}

/// The fix type an autopilot is told: 3D while σ_h < `fix_3d_below_m`, then 2D while below
/// `fix_2d_below_m`, then none.
pub fn fix_type_for(sigma_h_m: f64, config: &MavlinkOutput) -> GpsFixType {
    if sigma_h_m < config.fix_3d_below_m {
        GpsFixType::GPS_FIX_TYPE_3D_FIX
    } else if sigma_h_m < config.fix_2d_below_m {
        GpsFixType::GPS_FIX_TYPE_2D_FIX
    } else {
        GpsFixType::GPS_FIX_TYPE_NO_FIX
    }
}

/// The user-range error that turns σ_h into the `hdop` an autopilot checks (m). gins has no
/// satellite geometry; its "HDOP" is σ_h over this nominal 1 m, so the autopilot's HDOP checks
/// see the filter's σ (documented in docs/daemon.md).
pub const NOMINAL_UERE_M: f64 = 1.0;

/// The height above mean sea level (m) of a sample, with the EGM96 undulation `geoid_m` at its
/// place: h − N for an ellipsoidal height, as it is for one already MSL.
pub fn msl_height_m(f: &Fused, geoid_m: f64) -> f64 {
    match f.height_datum {
        HeightDatum::Ellipsoid => f.position.h_m - geoid_m,
        HeightDatum::MeanSeaLevel => f.position.h_m,
    }
}

/// `time_usec`: Unix time when the GPS time is known, else the source's own clock (µs).
fn time_usec(f: &Fused) -> u64 {
    (f.unix_s().unwrap_or(f.t_s) * 1e6).round().max(0.0) as u64
}

/// degE7, rounded.
fn deg_e7(rad: f64) -> i32 {
    (rad.to_degrees() * 1e7).round() as i32
}

/// GPS_INPUT for a sample (module docs). `geoid_m` is the EGM96 undulation at its place.
pub fn gps_input(f: &Fused, config: &MavlinkOutput, geoid_m: f64) -> GPS_INPUT_DATA {
    let sigma_h = f.sigma_horizontal_m();
    let (time_week, time_week_ms) = match f.gps_time {
        Some(g) => {
            // A time of week that rounds up to the next week belongs to it.
            let ms = (g.tow_s * 1e3).round() as u64;
            let week_ms = (gins_gnss::time::SECONDS_PER_WEEK * 1e3) as u64;
            ((g.week + (ms / week_ms) as u32) as u16, (ms % week_ms) as u32)
        }
        None => (0, 0),
    };
    GPS_INPUT_DATA {
        time_usec: time_usec(f),
        time_week_ms,
        lat: deg_e7(f.position.lat_rad),
        lon: deg_e7(f.position.lon_rad),
        alt: msl_height_m(f, geoid_m) as f32,
        hdop: (sigma_h / NOMINAL_UERE_M) as f32,
        vdop: (f.sigma_vertical_m() / NOMINAL_UERE_M) as f32,
        vn: f.v_eb_n.x as f32,
        ve: f.v_eb_n.y as f32,
        vd: f.v_eb_n.z as f32,
        speed_accuracy: f.sigma_speed_m_per_s() as f32,
        horiz_accuracy: sigma_h as f32,
        vert_accuracy: f.sigma_vertical_m() as f32,
        ignore_flags: GpsInputIgnoreFlags::empty(),
        time_week,
        gps_id: config.gps_id,
        fix_type: fix_type_for(sigma_h, config),
        satellites_visible: f.satellites.unwrap_or(0),
        // 0: no yaw (gins's heading is not a GNSS heading; an autopilot given it would fuse
        // the same inertial information twice).
        yaw: 0,
    }
}

/// The Jacobian from the attitude error φ (a small rotation in n) to the 3-2-1 Euler angle
/// errors (δroll, δpitch, δyaw). With c_nb = R_z(ψ) R_y(θ) R_x(γ),
/// φ = δψ·e_z + R_z(ψ)·δθ·e_y + R_z(ψ) R_y(θ)·δγ·e_x (Groves 2013 §2.2.2, differentiated), so
/// φ = E·(δγ, δθ, δψ) and the Euler errors are E⁻¹·φ. Singular at θ = ±90°: `None` there.
pub fn euler_from_attitude_error(yaw_rad: f64, pitch_rad: f64) -> Option<Mat3> {
    let (sy, cy) = yaw_rad.sin_cos();
    let (sp, cp) = pitch_rad.sin_cos();
    let e = Mat3::new(cy * cp, -sy, 0.0, sy * cp, cy, 0.0, -sp, 0.0, 1.0);
    e.try_inverse()
}

/// The upper-right triangle of a 6×6 symmetric matrix, row-major (MAVLink's 21 covariance
/// entries), from its blocks [[a, b], [bᵀ, d]].
fn upper_triangle(a: &Mat3, b: &Mat3, d: &Mat3) -> [f32; 21] {
    let m = super::covariance6(a, b, d);
    let mut out = [0f32; 21];
    let mut k = 0;
    for i in 0..6 {
        for j in i..6 {
            out[k] = m[(i, j)] as f32;
            k += 1;
        }
    }
    out
}

/// ODOMETRY for a sample, relative to `origin` (module docs): position in MAV_FRAME_LOCAL_FRD
/// (north, east, down from the origin, m), the body quaternion FRD → that frame, velocity and
/// rates in MAV_FRAME_BODY_FRD, and the covariances from P: position with the Euler angles of
/// the attitude ([`euler_from_attitude_error`]); the body velocity's, rotated from NED by
/// c_bn; the rates' left unknown (NaN, as the message defines).
pub fn odometry(f: &Fused, origin: &Geodetic, reset_counter: u8) -> ODOMETRY_DATA {
    let p = ned_offset(origin, &f.position);
    let e = gins_fusion::attitude::Euler::from_q_nb(&f.q_nb);
    let c_bn = f.q_nb.to_rotation_matrix().matrix().transpose();
    let v_b = c_bn * f.v_eb_n;
    let pose_covariance = match euler_from_attitude_error(e.yaw_rad, e.pitch_rad) {
        Some(j) => upper_triangle(&f.p_pos_n, &(f.p_pos_att_n * j.transpose()), &(j * f.p_att_n * j.transpose())),
        // At θ = ±90° roll and yaw are not defined: the whole pose covariance is unknown.
        None => [f32::NAN; 21],
    };
    let mut velocity_covariance = upper_triangle(&(c_bn * f.p_vel_n * c_bn.transpose()), &Mat3::zeros(), &Mat3::from_element(f64::NAN));
    // The rates' (and their cross terms') variances are not estimated: NaN, as in an unknown
    // entry; the velocity block stays.
    for (k, v) in velocity_covariance.iter_mut().enumerate() {
        let in_velocity_block = matches!(k, 0..=2 | 6..=7 | 11);
        if !in_velocity_block {
            *v = f32::NAN;
        }
    }
    let q = f.q_nb.quaternion();
    ODOMETRY_DATA {
        time_usec: time_usec(f),
        x: p.x as f32,
        y: p.y as f32,
        z: p.z as f32,
        q: [q.w as f32, q.i as f32, q.j as f32, q.k as f32],
        vx: v_b.x as f32,
        vy: v_b.y as f32,
        vz: v_b.z as f32,
        rollspeed: f.omega_ib_b.x as f32,
        pitchspeed: f.omega_ib_b.y as f32,
        yawspeed: f.omega_ib_b.z as f32,
        pose_covariance,
        velocity_covariance,
        frame_id: MavFrame::MAV_FRAME_LOCAL_FRD,
        child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
        reset_counter,
        estimator_type: MavEstimatorType::MAV_ESTIMATOR_TYPE_VIO,
        // 0..100; 100 while GNSS-aided, falling with σ_h beyond the 3D threshold's scale.
        quality: (100.0 / (1.0 + f.sigma_horizontal_m())).round().clamp(1.0, 100.0) as i8,
    }
}

/// SET_GPS_GLOBAL_ORIGIN for ODOMETRY's origin (altitude MSL, mm). MAVLink now prefers the
/// command MAV_CMD_DO_SET_GLOBAL_ORIGIN (2025), but ArduPilot and PX4 read this message, and
/// older firmware knows nothing else.
#[allow(deprecated)]
pub fn origin_message(origin: &Geodetic, msl_m: f64, target_system: u8, t_usec: u64) -> SET_GPS_GLOBAL_ORIGIN_DATA {
    SET_GPS_GLOBAL_ORIGIN_DATA {
        latitude: deg_e7(origin.lat_rad),
        longitude: deg_e7(origin.lon_rad),
        altitude: (msl_m * 1e3).round() as i32,
        target_system,
        time_usec: t_usec,
    }
}

/// The EGM96 undulation at a place, computed again only when the place has moved by more than
/// [`GEOID_CACHE_DEG`] (about 50 m): the spherical-harmonic sum takes about 2 ms, so a vehicle
/// at 30 m/s spends 0.1 % of a core on it. Near mountains N changes by up to a centimetre in
/// 150 m (on the recorded drive by Boulder's Front Range: 1.0 cm over 0.002° of longitude);
/// over 50 m that is 3 mm.
#[derive(Debug, Default)]
pub struct GeoidCache {
    at: Option<(f64, f64, f64)>,
}

/// How far (deg of latitude or longitude) a place moves before N is computed again.
pub const GEOID_CACHE_DEG: f64 = 0.0005;

impl GeoidCache {
    /// N (m) at `p`.
    pub fn undulation_m(&mut self, p: &Geodetic) -> f64 {
        let (lat, lon) = (p.lat_rad.to_degrees(), p.lon_rad.to_degrees());
        match self.at {
            Some((a, b, n)) if (a - lat).abs() < GEOID_CACHE_DEG && (b - lon).abs() < GEOID_CACHE_DEG => n,
            _ => {
                let n = gins_gnss::geoid::egm96_undulation_m(lat, lon);
                self.at = Some((lat, lon, n));
                n
            }
        }
    }
}

/// A link that frames go out on.
pub enum Link {
    /// A UDP socket sending to one address.
    Udp(tokio::net::UdpSocket),
    /// A serial port (blocking writes, done on a blocking thread).
    Serial(Arc<std::sync::Mutex<Box<dyn serialport::SerialPort>>>),
}

impl Link {
    /// Open the target: bind a UDP socket and connect it, or open the serial port. An error
    /// here is a configuration error: nothing starts.
    pub async fn open(target: &str) -> Result<Self, String> {
        match Target::parse(target)? {
            Target::Udp(addr) => {
                let socket = tokio::net::UdpSocket::bind("0.0.0.0:0").await.map_err(|e| format!("cannot bind a UDP socket: {e}"))?;
                socket.connect(&addr).await.map_err(|e| format!("cannot reach {addr}: {e}"))?;
                Ok(Self::Udp(socket))
            }
            Target::Serial { device, baud } => {
                let port = serialport::new(&device, baud).timeout(std::time::Duration::from_millis(200)).open().map_err(|e| format!("cannot open {device}: {e}"))?;
                Ok(Self::Serial(Arc::new(std::sync::Mutex::new(port))))
            }
        }
    }

    async fn send(&self, frame: Vec<u8>) -> Result<(), String> {
        match self {
            Self::Udp(s) => s.send(&frame).await.map(drop).map_err(|e| e.to_string()),
            Self::Serial(port) => {
                let port = port.clone();
                tokio::task::spawn_blocking(move || {
                    use std::io::Write;
                    port.lock().unwrap_or_else(std::sync::PoisonError::into_inner).write_all(&frame).map_err(|e| e.to_string())
                })
                .await
                .map_err(|e| e.to_string())?
            }
        }
    }
}

/// One MAVLink 2 frame.
fn frame(header: &mut mavlink::MavHeader, message: &MavMessage) -> Result<Vec<u8>, String> {
    let mut out = Vec::with_capacity(300);
    mavlink::write_versioned_msg(&mut out, mavlink::MavlinkVersion::V2, *header, message).map_err(|e| e.to_string())?;
    header.sequence = header.sequence.wrapping_add(1);
    Ok(out)
}

/// How often ODOMETRY's origin is sent again (s of wall time): an autopilot that starts later,
/// or missed it, learns it; one that has an origin ignores it.
pub const ORIGIN_REPEAT_S: f64 = 5.0;

/// The output task: send what the slot receives until it is closed.
#[allow(deprecated)]
pub async fn run(config: MavlinkOutput, link: Link, slot: Arc<Slot>) {
    let mut header = mavlink::MavHeader { system_id: u32::from(config.sysid), component_id: config.compid, sequence: 0 };
    let mut geoid = GeoidCache::default();
    let mut origin: Option<(Geodetic, f64)> = None;
    let mut origin_sent: Option<std::time::Instant> = None;
    let mut resets_at_start: Option<u64> = None;
    let counters = slot.counters().clone();
    while let Some(f) = slot.take().await {
        let mut messages = Vec::with_capacity(2);
        match config.message {
            MavlinkMessage::GpsInput => messages.push(MavMessage::GPS_INPUT(gps_input(&f, &config, geoid.undulation_m(&f.position)))),
            MavlinkMessage::Odometry => {
                let (o, msl) = *origin.get_or_insert_with(|| (f.position, msl_height_m(&f, geoid.undulation_m(&f.position))));
                if origin_sent.is_none_or(|t| t.elapsed().as_secs_f64() >= ORIGIN_REPEAT_S) {
                    origin_sent = Some(std::time::Instant::now());
                    messages.push(MavMessage::SET_GPS_GLOBAL_ORIGIN(origin_message(&o, msl, config.target_system, time_usec(&f))));
                }
                let base = *resets_at_start.get_or_insert(f.resets);
                messages.push(MavMessage::ODOMETRY(odometry(&f, &o, (f.resets - base) as u8)));
            }
        }
        for m in &messages {
            match frame(&mut header, m) {
                Ok(bytes) => match link.send(bytes).await {
                    Ok(()) => counters.sent(),
                    Err(e) => counters.failed(e),
                },
                Err(e) => counters.failed(e),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::tests::test_sample;
    use super::*;

    fn config(message: &str) -> MavlinkOutput {
        toml::from_str(&format!("message = \"{message}\"\ntarget = \"udp:127.0.0.1:14550\"\n")).unwrap()
    }

    #[test]
    fn targets_parse_and_bad_ones_say_why() {
        assert_eq!(Target::parse("udp:127.0.0.1:14550"), Ok(Target::Udp("127.0.0.1:14550".into())));
        assert_eq!(Target::parse("serial:/dev/ttyAMA0:921600"), Ok(Target::Serial { device: "/dev/ttyAMA0".into(), baud: 921_600 }));
        for bad in ["udp:nohost", "tcp:1.2.3.4:5", "serial:/dev/tty:fast", "serial::57600"] {
            assert!(Target::parse(bad).is_err(), "{bad}");
        }
    }

    /// The fields come from the sample: σ as the accuracies, the fix type from σ_h, the GPS
    /// week and time of week, MSL altitude by the undulation.
    #[test]
    fn gps_input_carries_sigma_and_the_msl_altitude() {
        let c = config("gps_input");
        let f = test_sample();
        let m = gps_input(&f, &c, 48.0);
        assert_eq!((m.time_week, m.time_week_ms), (2381, 345_600_250));
        assert!((f64::from(m.alt) - 432.0).abs() < 1e-3);
        assert!((f64::from(m.horiz_accuracy) - 0.13f64.sqrt()).abs() < 1e-6);
        assert!((f64::from(m.vert_accuracy) - 0.5).abs() < 1e-6);
        assert!((f64::from(m.speed_accuracy) - 0.0029f64.sqrt()).abs() < 1e-6);
        assert_eq!(m.fix_type, GpsFixType::GPS_FIX_TYPE_3D_FIX);
        assert_eq!((m.lat, m.lon), (474_000_000, 85_000_000));
        let unix = (m.time_usec as f64) * 1e-6;
        assert!((unix - f.unix_s().unwrap()).abs() < 1e-6);
        let wide = |s: f64| Fused { p_pos_n: Mat3::from_diagonal(&gins_fusion::Vec3::new(s * s / 2.0, s * s / 2.0, 1.0)), ..f.clone() };
        assert_eq!(gps_input(&wide(8.0), &c, 0.0).fix_type, GpsFixType::GPS_FIX_TYPE_2D_FIX);
        assert_eq!(gps_input(&wide(20.0), &c, 0.0).fix_type, GpsFixType::GPS_FIX_TYPE_NO_FIX);
        let msl = Fused { height_datum: HeightDatum::MeanSeaLevel, ..f.clone() };
        assert_eq!(gps_input(&msl, &c, 48.0).alt, 480.0, "an MSL height is not corrected twice");
        let late = Fused { gps_time: Some(super::super::GpsWeekTime { week: 2381, tow_s: 604_799.9996 }), ..f };
        assert_eq!((gps_input(&late, &c, 0.0).time_week, gps_input(&late, &c, 0.0).time_week_ms), (2382, 0));
    }

    /// The Euler-angle Jacobian against finite differences of the attitude.
    #[test]
    fn the_euler_jacobian_matches_a_finite_difference() {
        use gins_fusion::attitude::Euler;
        let e0 = Euler { yaw_rad: 2.2, pitch_rad: 0.4, roll_rad: -0.7 };
        let c0 = e0.to_c_nb();
        let j = euler_from_attitude_error(e0.yaw_rad, e0.pitch_rad).unwrap();
        for k in 0..3 {
            let mut phi = gins_fusion::Vec3::zeros();
            phi[k] = 1e-6;
            let c = (Mat3::identity() + phi.cross_matrix()) * c0;
            let e = Euler::from_c_nb(&c);
            let d = gins_fusion::Vec3::new(e.roll_rad - e0.roll_rad, e.pitch_rad - e0.pitch_rad, e.yaw_rad - e0.yaw_rad) / 1e-6;
            assert!((d - j.column(k)).norm() < 1e-4, "column {k}: {d:?} vs {:?}", j.column(k));
        }
    }

    /// ODOMETRY: position from the origin in NED, velocity in the body, the covariance's
    /// diagonal from P, the frames the autopilots take.
    #[test]
    fn odometry_is_local_frd_with_the_covariance_of_p() {
        let f = test_sample();
        let origin = gins_fusion::earth::displaced(&f.position, &gins_fusion::Vec3::new(-10.0, 5.0, 2.0));
        let m = odometry(&f, &origin, 3);
        assert!((f64::from(m.x) - 10.0).abs() < 1e-3 && (f64::from(m.y) + 5.0).abs() < 1e-3 && (f64::from(m.z) + 2.0).abs() < 1e-3, "{m:?}");
        assert_eq!((m.frame_id, m.child_frame_id, m.reset_counter), (MavFrame::MAV_FRAME_LOCAL_FRD, MavFrame::MAV_FRAME_BODY_FRD, 3));
        let v_n = f.q_nb * gins_fusion::Vec3::new(f64::from(m.vx), f64::from(m.vy), f64::from(m.vz));
        assert!((v_n - f.v_eb_n).norm() < 1e-5);
        assert!((f64::from(m.pose_covariance[0]) - 0.04).abs() < 1e-7 && (f64::from(m.pose_covariance[1]) - 0.01).abs() < 1e-7);
        assert!((f64::from(m.pose_covariance[6]) - 0.09).abs() < 1e-7 && (f64::from(m.pose_covariance[11]) - 0.25).abs() < 1e-7);
        // Yaw's variance is about D's, near 1e-4 at this small tilt.
        assert!((f64::from(m.pose_covariance[20]) - 1e-4).abs() < 1e-5, "{}", m.pose_covariance[20]);
        let trace_v: f64 = [0, 6, 11].iter().map(|&k| f64::from(m.velocity_covariance[k])).sum();
        assert!((trace_v - f.p_vel_n.trace()).abs() < 1e-9, "a rotation keeps the trace");
        assert!(m.velocity_covariance[15].is_nan(), "the rates' variance is unknown");
    }

    /// The NGA's EGM96 test points (the `outintpt.dat` of its F477 program) within 1 cm.
    #[test]
    fn the_geoid_matches_the_ngas_test_points() {
        for (lat, lon, n) in [(38.628155, 269.779155, -31.628), (-14.621217, 305.021114, -2.969), (46.874319, 102.448729, -43.575), (-23.617446, 133.874712, 15.871), (38.625473, 359.9995, 50.066), (-0.466744, 0.0023, 17.329)] {
            let got = GeoidCache::default().undulation_m(&Geodetic::from_deg(lat, lon, 0.0));
            assert!((got - n).abs() < 0.01, "{lat} {lon}: {got} vs {n}");
        }
    }
}
