//! ROS 2 over Zenoh, as rmw_zenoh lays it out (its `docs/design.md`): a ROS 2 node on
//! rmw_zenoh, or `ros2 topic echo` there, sees gins as a node `gins` publishing
//! `nav_msgs/msg/Odometry` and `sensor_msgs/msg/NavSatFix`.
//!
//! - **Data** on `<domain_id>/<fully qualified topic>/<DDS type name>/<type hash>`, e.g.
//!   `0/gins/odom/nav_msgs::msg::dds_::Odometry_/RIHS01_3cc9…`, the payload in CDR
//!   (little-endian XCDR1, [`Cdr`]), and an attachment of the sequence number (i64 LE), the
//!   source timestamp (ns since the Unix epoch, i64 LE), the GID's length (1 byte, 16) and
//!   the publisher's GID (16 bytes) ([`attachment`]).
//! - **Discovery**: liveliness tokens `@ros2_lv/<domain>/<session id>/<node id>/<node id>/NN/
//!   %/<namespace>/<node>` for the node and `…/<entity id>/MP/%/<namespace>/<node>/<topic>/
//!   <type>/<hash>/<qos>` for each publisher, names mangled (`/` → `%`), the QoS in
//!   rmw_zenoh's compact form for reliable, volatile, keep-last 10 ([`QOS`]).
//! - The type hashes are REP-2016's RIHS01 of the Jazzy/Rolling message definitions; the
//!   tests check them against an implementation gins did not write (Python `rosbags`).
//!
//! **Frames (REP 103/105)**: ROS is ENU and FLU where gins is NED and FRD. With
//! C_ENU←NED = [[0,1,0],[1,0,0],[0,0,−1]] and C_FRD←FLU = diag(1, −1, −1):
//! position ENU = C_ENU←NED · (NED offset from the origin), the orientation
//! q_ENU←FLU = q(C_ENU←NED) ⊗ q_nb ⊗ q(C_FRD←FLU), the attitude error φ_ENU = C_ENU←NED · φ
//! (the fixed-axis rotations of the pose covariance), and the twist in the child frame
//! (`base_link`, FLU): v = C_FLU←FRD · c_bn · v_n, ω = C_FLU←FRD · ω_b. The odometry's origin
//! is gins's first solution; NavSatFix carries latitude, longitude and ellipsoidal height,
//! with the ENU position covariance (type KNOWN).

use super::enu::{covariance_enu, enu_from_ned, flu_from_frd, q_enu_flu};
use super::{Fused, Slot};
use gins_fusion::earth::{ned_offset, Geodetic};
use gins_fusion::gnss_fix::HeightDatum;
use gins_fusion::Mat3;
use serde::Deserialize;
use std::sync::Arc;

/// `nav_msgs/msg/Odometry` as rmw_zenoh names it.
pub const ODOMETRY_TYPE: &str = "nav_msgs::msg::dds_::Odometry_";
/// REP-2016 hash of `nav_msgs/msg/Odometry` (Jazzy, Rolling).
pub const ODOMETRY_HASH: &str = "RIHS01_3cc97dc7fb7502f8714462c526d369e35b603cfc34d946e3f2eda2766dfec6e0";
/// `sensor_msgs/msg/NavSatFix` as rmw_zenoh names it.
pub const NAVSATFIX_TYPE: &str = "sensor_msgs::msg::dds_::NavSatFix_";
/// REP-2016 hash of `sensor_msgs/msg/NavSatFix` (Jazzy, Rolling).
pub const NAVSATFIX_HASH: &str = "RIHS01_62223ab3fe210a15976021da7afddc9e200dc9ec75231c1b6a557fc598a65404";
/// rmw_zenoh's compact QoS for reliable, volatile, keep-last with depth 10 (the fields that
/// equal its defaults are left empty: `reliability:durability:history,depth:deadline:lifespan:
/// liveliness`).
pub const QOS: &str = "::,10:,:,:,,";

/// `[[output]] kind = "ros2"`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Ros2Output {
    /// `ROS_DOMAIN_ID` (0..=232).
    #[serde(default)]
    pub domain_id: u32,
    /// The node's namespace (`""` for none, or e.g. `/robot1`).
    #[serde(default)]
    pub namespace: String,
    /// The node's name.
    #[serde(default = "default_node")]
    pub node: String,
    /// The Odometry topic (relative names are put under the namespace).
    #[serde(default = "default_odom_topic")]
    pub odom_topic: String,
    /// The NavSatFix topic.
    #[serde(default = "default_fix_topic")]
    pub fix_topic: String,
    /// The world frame of the odometry (REP 105: `map`, fixed to the Earth at gins's first
    /// solution).
    #[serde(default = "default_frame")]
    pub frame_id: String,
    /// The body frame (REP 105 `base_link`, FLU), also NavSatFix's frame.
    #[serde(default = "default_child_frame")]
    pub child_frame_id: String,
    /// Messages per second of input time, each topic.
    #[serde(default = "default_rate")]
    pub rate_hz: f64,
    /// NavSatFix says STATUS_FIX while σ_h is below this (m), STATUS_NO_FIX above.
    #[serde(default = "default_fix_below")]
    pub fix_below_m: f64,
}

fn default_node() -> String {
    "gins".into()
}
fn default_odom_topic() -> String {
    "/gins/odom".into()
}
fn default_fix_topic() -> String {
    "/gins/fix".into()
}
fn default_frame() -> String {
    "map".into()
}
fn default_child_frame() -> String {
    "base_link".into()
}
fn default_rate() -> f64 {
    10.0
}
fn default_fix_below() -> f64 {
    5.0
}

/// A ROS 2 name part: letters, digits and underscores, not starting with a digit.
fn valid_token(s: &str) -> bool {
    !s.is_empty() && !s.starts_with(|c: char| c.is_ascii_digit()) && s.chars().all(|c| c.is_ascii_alphanumeric() || c == '_')
}

impl Ros2Output {
    /// Check names and values (ROS 2 name rules: tokens of letters, digits, `_`).
    pub fn validate(&self) -> Result<(), String> {
        if self.domain_id > 232 {
            return Err(format!("domain_id = {}: ROS 2 domains are 0..=232", self.domain_id));
        }
        if !valid_token(&self.node) {
            return Err(format!("node = {:?}: letters, digits and _ only", self.node));
        }
        if !self.namespace.is_empty() && !(self.namespace.starts_with('/') && self.namespace[1..].split('/').all(valid_token)) {
            return Err(format!("namespace = {:?}: \"\" or /name[/name…]", self.namespace));
        }
        for (key, topic) in [("odom_topic", &self.odom_topic), ("fix_topic", &self.fix_topic)] {
            if !topic.trim_start_matches('/').split('/').all(valid_token) {
                return Err(format!("{key} = {topic:?}: names of letters, digits and _ separated by /"));
            }
        }
        if !(self.fix_below_m > 0.0) {
            return Err(format!("fix_below_m = {}: must be > 0", self.fix_below_m));
        }
        Ok(())
    }

    /// A topic's fully qualified name (`/ns/topic`).
    pub fn qualified(&self, topic: &str) -> String {
        if topic.starts_with('/') {
            topic.to_string()
        } else {
            format!("{}/{topic}", self.namespace)
        }
    }

    /// The data key expression of a topic (the leading `/` dropped).
    pub fn data_key(&self, topic: &str, type_name: &str, hash: &str) -> String {
        format!("{}/{}/{type_name}/{hash}", self.domain_id, self.qualified(topic).trim_start_matches('/'))
    }

    fn mangled_namespace(&self) -> String {
        if self.namespace.is_empty() { "%".into() } else { mangle(&self.namespace) }
    }

    /// The node's liveliness token.
    pub fn node_token(&self, session_id: &str) -> String {
        format!("@ros2_lv/{}/{session_id}/0/0/NN/%/{}/{}", self.domain_id, self.mangled_namespace(), self.node)
    }

    /// A publisher's liveliness token.
    pub fn publisher_token(&self, session_id: &str, entity_id: u32, topic: &str, type_name: &str, hash: &str) -> String {
        format!("@ros2_lv/{}/{session_id}/0/{entity_id}/MP/%/{}/{}/{}/{type_name}/{hash}/{QOS}", self.domain_id, self.mangled_namespace(), self.node, mangle(&self.qualified(topic)))
    }
}

/// rmw_zenoh's name mangling: every `/` becomes `%`.
pub fn mangle(name: &str) -> String {
    name.replace('/', "%")
}

/// A CDR writer: little-endian, with the 4-byte encapsulation header of CDR_LE, and each
/// primitive aligned to its size from the end of the header (OMG CDR, XCDR version 1, as
/// ROS 2's Fast DDS and rmw_zenoh write it).
#[derive(Debug, Clone)]
pub struct Cdr {
    buf: Vec<u8>,
}

impl Default for Cdr {
    fn default() -> Self {
        Self::new()
    }
}

impl Cdr {
    /// An empty message.
    pub fn new() -> Self {
        Self { buf: vec![0x00, 0x01, 0x00, 0x00] }
    }

    fn align(&mut self, n: usize) {
        while (self.buf.len() - 4) % n != 0 {
            self.buf.push(0);
        }
    }

    /// int8 or uint8.
    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }

    /// uint16.
    pub fn u16(&mut self, v: u16) {
        self.align(2);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// int32.
    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// uint32.
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// float64.
    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    /// A string: its length with the terminating NUL, the bytes, the NUL.
    pub fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }

    /// The bytes.
    pub fn finish(self) -> Vec<u8> {
        self.buf
    }
}

/// `builtin_interfaces/Time` from seconds.
fn stamp(cdr: &mut Cdr, t_s: f64) {
    let sec = t_s.floor();
    let mut nanosec = ((t_s - sec) * 1e9).round() as u32;
    let mut sec = sec as i32;
    if nanosec >= 1_000_000_000 {
        nanosec -= 1_000_000_000;
        sec += 1;
    }
    cdr.i32(sec);
    cdr.u32(nanosec);
}

/// `std_msgs/Header`.
fn header(cdr: &mut Cdr, t_s: f64, frame_id: &str) {
    stamp(cdr, t_s);
    cdr.string(frame_id);
}


/// A 6×6 row-major covariance from its blocks [[a, b], [bᵀ, d]].
fn covariance6(cdr: &mut Cdr, a: &Mat3, b: &Mat3, d: &Mat3) {
    // Symmetric: its column-major storage is its row-major order.
    for v in super::covariance6(a, b, d).iter() {
        cdr.f64(*v);
    }
}

/// The stamp of a sample: its time of validity, in Unix time when the fixes give the GPS date,
/// else on the source's own clock (simulation seconds, as ROS's simulated time runs; a MAVLink
/// autopilot's boot clock).
pub fn stamp_s(f: &Fused) -> f64 {
    f.unix_s().unwrap_or(f.t_s)
}

/// `nav_msgs/msg/Odometry` (CDR) for a sample, relative to `origin` (module docs).
pub fn odometry_cdr(f: &Fused, origin: &Geodetic, config: &Ros2Output, stamp_s: f64) -> Vec<u8> {
    let enu = enu_from_ned();
    let flu = flu_from_frd();
    let c_nb = *f.q_nb.to_rotation_matrix().matrix();
    let p_enu = enu * ned_offset(origin, &f.position);
    let q = q_enu_flu(&f.q_nb);
    let c_flu_n = flu * c_nb.transpose();
    let v_flu = c_flu_n * f.v_eb_n;
    let w_flu = flu * f.omega_ib_b;
    let mut cdr = Cdr::new();
    header(&mut cdr, stamp_s, &config.frame_id);
    cdr.string(&config.child_frame_id);
    for v in [p_enu.x, p_enu.y, p_enu.z, q.i, q.j, q.k, q.w] {
        cdr.f64(v);
    }
    covariance6(&mut cdr, &covariance_enu(&f.p_pos_n), &(enu * f.p_pos_att_n * enu), &covariance_enu(&f.p_att_n));
    for v in [v_flu.x, v_flu.y, v_flu.z, w_flu.x, w_flu.y, w_flu.z] {
        cdr.f64(v);
    }
    // The rate's error is the gyro bias estimate's (P's block; the sample's white noise is
    // not included); the velocity–rate cross terms are not tracked.
    covariance6(&mut cdr, &(c_flu_n * f.p_vel_n * c_flu_n.transpose()), &Mat3::zeros(), &(flu * f.p_gyro_bias_b * flu));
    cdr.finish()
}

/// `sensor_msgs/msg/NavSatFix` (CDR) for a sample (module docs). `geoid_m` turns an MSL
/// height into the ellipsoidal one the message carries.
pub fn navsatfix_cdr(f: &Fused, config: &Ros2Output, stamp_s: f64, geoid_m: f64) -> Vec<u8> {
    let mut cdr = Cdr::new();
    header(&mut cdr, stamp_s, &config.child_frame_id);
    // NavSatStatus: STATUS_FIX (0) or STATUS_NO_FIX (−1); SERVICE_GPS (1).
    let status: i8 = if f.sigma_horizontal_m() < config.fix_below_m { 0 } else { -1 };
    cdr.u8(status as u8);
    cdr.u16(1);
    let h = match f.height_datum {
        HeightDatum::Ellipsoid => f.position.h_m,
        HeightDatum::MeanSeaLevel => f.position.h_m + geoid_m,
    };
    for v in [f.position.lat_rad.to_degrees(), f.position.lon_rad.to_degrees(), h] {
        cdr.f64(v);
    }
    for v in covariance_enu(&f.p_pos_n).transpose().iter() {
        cdr.f64(*v);
    }
    // COVARIANCE_TYPE_KNOWN.
    cdr.u8(3);
    cdr.finish()
}

/// rmw_zenoh's attachment (module docs).
pub fn attachment(sequence: i64, source_timestamp_ns: i64, gid: &[u8; 16]) -> Vec<u8> {
    let mut a = Vec::with_capacity(33);
    a.extend_from_slice(&sequence.to_le_bytes());
    a.extend_from_slice(&source_timestamp_ns.to_le_bytes());
    a.push(16);
    a.extend_from_slice(gid);
    a
}

/// A publisher's GID: 16 bytes unique to the session and entity (FNV-1a over both).
pub fn gid(session_id: &str, entity_id: u32) -> [u8; 16] {
    let mut out = [0u8; 16];
    for (half, seed) in [(0usize, 0xcbf2_9ce4_8422_2325u64), (8, 0x6c62_272e_07bb_0142)] {
        let mut h = seed;
        for b in session_id.bytes().chain(entity_id.to_le_bytes()) {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
        out[half..half + 8].copy_from_slice(&h.to_le_bytes());
    }
    out
}

/// The declared entities of the output (kept alive while it runs).
pub struct Ros2Publishers {
    odom: zenoh::pubsub::Publisher<'static>,
    fix: zenoh::pubsub::Publisher<'static>,
    tokens: Vec<zenoh::liveliness::LivelinessToken>,
    gids: [[u8; 16]; 2],
}

impl Ros2Publishers {
    /// Declare the node's and the publishers' tokens and the two publishers.
    pub async fn declare(session: &zenoh::Session, config: &Ros2Output) -> anyhow::Result<Self> {
        let zid = session.zid().to_string();
        let err = |what: String| move |e: zenoh::Error| anyhow::anyhow!("zenoh: cannot declare {what}: {e}");
        let mut tokens = Vec::new();
        for key in [
            config.node_token(&zid),
            config.publisher_token(&zid, 1, &config.odom_topic, ODOMETRY_TYPE, ODOMETRY_HASH),
            config.publisher_token(&zid, 2, &config.fix_topic, NAVSATFIX_TYPE, NAVSATFIX_HASH),
        ] {
            tokens.push(session.liveliness().declare_token(key.clone()).await.map_err(err(key))?);
        }
        let publisher = |key: String| async move {
            session.declare_publisher(key.clone()).congestion_control(zenoh::qos::CongestionControl::Block).await.map_err(err(key))
        };
        Ok(Self {
            odom: publisher(config.data_key(&config.odom_topic, ODOMETRY_TYPE, ODOMETRY_HASH)).await?,
            fix: publisher(config.data_key(&config.fix_topic, NAVSATFIX_TYPE, NAVSATFIX_HASH)).await?,
            tokens,
            gids: [gid(&zid, 1), gid(&zid, 2)],
        })
    }
}

/// The output task: publish what the slot receives until it is closed, then withdraw the
/// tokens.
pub async fn run(config: Ros2Output, publishers: Ros2Publishers, slot: Arc<Slot>) {
    let counters = slot.counters().clone();
    let mut origin: Option<Geodetic> = None;
    let mut geoid = super::mavlink::GeoidCache::default();
    let mut sequence: i64 = 0;
    while let Some(f) = slot.take().await {
        let o = *origin.get_or_insert(f.position);
        let t = stamp_s(&f);
        let n = if f.height_datum == HeightDatum::MeanSeaLevel { geoid.undulation_m(&f.position) } else { 0.0 };
        sequence += 1;
        let now_ns = (crate::daemon::messages::unix_now_s() * 1e9) as i64;
        for (publisher, payload, gid) in [(&publishers.odom, odometry_cdr(&f, &o, &config, t), &publishers.gids[0]), (&publishers.fix, navsatfix_cdr(&f, &config, t, n), &publishers.gids[1])] {
            match publisher.put(payload).attachment(attachment(sequence, now_ns, gid)).await {
                Ok(()) => counters.sent(),
                Err(e) => counters.failed(e),
            }
        }
    }
    for t in publishers.tokens {
        if let Err(e) = t.undeclare().await {
            tracing::warn!(error = %e, "cannot withdraw a ROS 2 liveliness token");
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config() -> Ros2Output {
        toml::from_str("").unwrap()
    }

    #[test]
    fn keys_and_tokens_follow_rmw_zenoh() {
        let mut c = config();
        assert_eq!(c.data_key(&c.odom_topic, ODOMETRY_TYPE, ODOMETRY_HASH), format!("0/gins/odom/nav_msgs::msg::dds_::Odometry_/{ODOMETRY_HASH}"));
        assert_eq!(c.node_token("abc"), "@ros2_lv/0/abc/0/0/NN/%/%/gins");
        assert_eq!(c.publisher_token("abc", 2, &c.fix_topic, NAVSATFIX_TYPE, NAVSATFIX_HASH), format!("@ros2_lv/0/abc/0/2/MP/%/%/gins/%gins%fix/sensor_msgs::msg::dds_::NavSatFix_/{NAVSATFIX_HASH}/::,10:,:,:,,"));
        c.namespace = "/robot1".into();
        c.domain_id = 2;
        assert_eq!(c.data_key("odom", ODOMETRY_TYPE, ODOMETRY_HASH), format!("2/robot1/odom/{ODOMETRY_TYPE}/{ODOMETRY_HASH}"));
        assert_eq!(c.node_token("abc"), "@ros2_lv/2/abc/0/0/NN/%/%robot1/gins");
        for (bad, says) in [("domain_id = 300", "domain"), ("node = \"my-node\"", "node"), ("namespace = \"robot\"", "namespace"), ("odom_topic = \"/a//b\"", "odom_topic")] {
            let c: Ros2Output = toml::from_str(bad).unwrap();
            assert!(c.validate().unwrap_err().contains(says), "{bad}");
        }
    }

    /// CDR: the encapsulation header, alignment from its end, strings with their NUL.
    #[test]
    fn cdr_aligns_from_the_header() {
        let mut c = Cdr::new();
        c.u8(7);
        c.f64(1.0);
        c.string("ab");
        c.u16(3);
        let b = c.finish();
        assert_eq!(&b[..4], &[0, 1, 0, 0]);
        assert_eq!(b[4], 7);
        assert_eq!(&b[12..20], &1.0f64.to_le_bytes(), "the double at offset 8 of the body");
        assert_eq!(&b[20..24], &3u32.to_le_bytes());
        assert_eq!(&b[24..27], b"ab\0");
        assert_eq!(&b[28..30], &3u16.to_le_bytes(), "the u16 aligned to 2");
    }

    #[test]
    fn the_attachment_is_33_bytes_in_rmw_zenohs_order() {
        let a = attachment(5, -2, &[9; 16]);
        assert_eq!(a.len(), 33);
        assert_eq!(&a[..8], &5i64.to_le_bytes());
        assert_eq!(&a[8..16], &(-2i64).to_le_bytes());
        assert_eq!(a[16], 16);
        assert_ne!(gid("a", 1), gid("a", 2));
    }
}
