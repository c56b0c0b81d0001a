//! MCAP recordings that Foxglove opens: the solution on a map with its covariance ellipse, the
//! GNSS fixes beside it, the fixes an outage experiment withheld in a channel of their own
//! (where GNSS was taken away, and how the solution drifted from them), the attitude as a
//! transform, and gins's own JSON messages (state, innovation, status, outage).
//!
//! | topic | schema (JSON encoding) | what |
//! |---|---|---|
//! | `/gins/solution` | `foxglove.LocationFix` | the solution, ENU covariance from P |
//! | `/gins/gnss` | `foxglove.LocationFix` | each GNSS fix offered to the filter |
//! | `/gins/withheld` | `foxglove.LocationFix` | each fix an outage schedule withheld |
//! | `/gins/truth` | `foxglove.LocationFix` | the simulated trajectory (`gins sim`) |
//! | `/tf` | `foxglove.FrameTransform` | `map` (ENU, at the first solution) → `base_link` (FLU) |
//! | `/gins/state`, `/gins/innovation`, `/gins/status`, `/gins/outage` | `gins.state/3` … | gins's own messages, as the daemon publishes them |
//!
//! Messages are logged at their time of validity: Unix time when the fixes give the GPS date,
//! else the source's own clock (simulation seconds). The file is chunked and LZ4-compressed.
//! Encoding and writing run on a thread of their own behind a bounded channel
//! ([`McapRecorder`]): the filter's thread only hands over values, and a slow disk slows it
//! rather than fill memory.

use crate::daemon::output::enu::{covariance_enu, enu_from_ned, q_enu_flu};
use crate::daemon::output::{Fused, GpsClock};
use gins_fusion::earth::{ned_offset, Geodetic};
use gins_fusion::gnss_fix::GnssFix;
use gins_fusion::Mat3;
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::{BufWriter, Seek, Write};
use std::path::{Path, PathBuf};
use std::sync::mpsc;

/// A channel of the recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Topic {
    /// `/gins/solution`.
    Solution,
    /// `/gins/gnss`.
    Gnss,
    /// `/gins/withheld`.
    Withheld,
    /// `/tf`.
    Transform,
    /// `/gins/state` (`gins.state/3`).
    State,
    /// `/gins/innovation` (`gins.innovation/1`).
    Innovation,
    /// `/gins/status` (`gins.status/2`).
    Status,
    /// `/gins/outage` (`gins.outage/1`).
    Outage,
    /// `/gins/truth`: the simulated trajectory (`gins sim`).
    Truth,
}

impl Topic {
    /// Every topic, in channel order.
    pub const ALL: [Topic; 9] = [Topic::Solution, Topic::Gnss, Topic::Withheld, Topic::Transform, Topic::State, Topic::Innovation, Topic::Status, Topic::Outage, Topic::Truth];

    /// The topic name.
    pub fn name(self) -> &'static str {
        match self {
            Topic::Solution => "/gins/solution",
            Topic::Gnss => "/gins/gnss",
            Topic::Withheld => "/gins/withheld",
            Topic::Transform => "/tf",
            Topic::State => "/gins/state",
            Topic::Innovation => "/gins/innovation",
            Topic::Status => "/gins/status",
            Topic::Outage => "/gins/outage",
            Topic::Truth => "/gins/truth",
        }
    }

    fn schema(self) -> (&'static str, &'static str) {
        match self {
            Topic::Solution | Topic::Gnss | Topic::Withheld | Topic::Truth => ("foxglove.LocationFix", LOCATION_FIX_SCHEMA),
            Topic::Transform => ("foxglove.FrameTransform", FRAME_TRANSFORM_SCHEMA),
            Topic::State => (crate::daemon::messages::STATE_SCHEMA, OPEN_SCHEMA),
            Topic::Innovation => (crate::daemon::messages::INNOVATION_SCHEMA, OPEN_SCHEMA),
            Topic::Status => (crate::daemon::messages::STATUS_SCHEMA, OPEN_SCHEMA),
            Topic::Outage => (crate::daemon::outages::OUTAGE_SCHEMA, OPEN_SCHEMA),
        }
    }
}

/// Foxglove's `foxglove.LocationFix` as JSON Schema (docs.foxglove.dev, "LocationFix").
const LOCATION_FIX_SCHEMA: &str = r#"{"title":"foxglove.LocationFix","type":"object","properties":{"timestamp":{"type":"object","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}}},"frame_id":{"type":"string"},"latitude":{"type":"number"},"longitude":{"type":"number"},"altitude":{"type":"number"},"position_covariance":{"type":"array","items":{"type":"number"},"minItems":9,"maxItems":9},"position_covariance_type":{"type":"integer","enum":[0,1,2,3]}}}"#;
/// Foxglove's `foxglove.FrameTransform` as JSON Schema.
const FRAME_TRANSFORM_SCHEMA: &str = r#"{"title":"foxglove.FrameTransform","type":"object","properties":{"timestamp":{"type":"object","properties":{"sec":{"type":"integer","minimum":0},"nsec":{"type":"integer","minimum":0,"maximum":999999999}}},"parent_frame_id":{"type":"string"},"child_frame_id":{"type":"string"},"translation":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"}}},"rotation":{"type":"object","properties":{"x":{"type":"number"},"y":{"type":"number"},"z":{"type":"number"},"w":{"type":"number"}}}}}"#;
/// gins's own messages: documented in docs/daemon.md, any object here.
const OPEN_SCHEMA: &str = r#"{"type":"object"}"#;

/// `foxglove.Time`.
#[derive(Debug, Clone, Copy, Serialize)]
struct Time {
    sec: u64,
    nsec: u32,
}

impl Time {
    fn of_ns(ns: u64) -> Self {
        Self { sec: ns / 1_000_000_000, nsec: (ns % 1_000_000_000) as u32 }
    }
}

#[derive(Serialize)]
struct LocationFix<'a> {
    timestamp: Time,
    frame_id: &'a str,
    latitude: f64,
    longitude: f64,
    altitude: f64,
    position_covariance: [f64; 9],
    position_covariance_type: u8,
}

#[derive(Serialize)]
struct XYZ {
    x: f64,
    y: f64,
    z: f64,
}

#[derive(Serialize)]
struct Quaternion {
    x: f64,
    y: f64,
    z: f64,
    w: f64,
}

#[derive(Serialize)]
struct FrameTransform<'a> {
    timestamp: Time,
    parent_frame_id: &'a str,
    child_frame_id: &'a str,
    translation: XYZ,
    rotation: Quaternion,
}

/// A covariance in NED as ENU, row-major.
fn enu_row_major(p_n: &Mat3) -> [f64; 9] {
    let p = covariance_enu(p_n);
    let mut out = [0.0; 9];
    for i in 0..3 {
        for j in 0..3 {
            out[3 * i + j] = p[(i, j)];
        }
    }
    out
}

/// What the filter's thread hands over.
enum Record {
    /// A solution sample (and, at the same instant, gins's state message).
    Solution(Box<Fused>, Option<Box<crate::daemon::messages::State>>),
    /// A GNSS fix, offered or withheld.
    Fix(Box<GnssFix>, bool),
    /// One of gins's JSON messages, already encoded, at its time of validity (s).
    Json(Topic, f64, Vec<u8>),
    /// The true position at a time (s), in a simulation.
    Truth(f64, Geodetic),
}

/// Counts of what a recording holds, by topic.
pub type Counts = BTreeMap<&'static str, u64>;

/// Records MCAP on a thread of its own (module docs).
pub struct McapRecorder {
    tx: Option<mpsc::SyncSender<Record>>,
    thread: Option<std::thread::JoinHandle<Result<Counts, String>>>,
    path: PathBuf,
}

/// Records in flight between the filter's thread and the writer.
const QUEUE: usize = 4096;

impl McapRecorder {
    /// Create `path` (an error names it) and start the writer.
    pub fn create(path: &Path) -> anyhow::Result<Self> {
        let file = std::fs::File::create(path).map_err(|e| anyhow::anyhow!("cannot create {}: {e}", path.display()))?;
        let writer = McapWriter::new(BufWriter::with_capacity(1 << 16, file)).map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))?;
        let (tx, rx) = mpsc::sync_channel(QUEUE);
        let thread = std::thread::Builder::new().name("mcap".into()).spawn(move || writer.run(rx))?;
        Ok(Self { tx: Some(tx), thread: Some(thread), path: path.to_path_buf() })
    }

    fn send(&self, r: Record) {
        if let Some(tx) = &self.tx {
            // The writer ended on an error: `finish` reports it.
            let _ = tx.send(r);
        }
    }

    /// A solution sample, with gins's state message at the same instant when given.
    pub fn solution(&self, sample: Fused, state: Option<crate::daemon::messages::State>) {
        self.send(Record::Solution(Box::new(sample), state.map(Box::new)));
    }

    /// A GNSS fix: offered to the filter, or withheld by an outage schedule.
    pub fn fix(&self, fix: &GnssFix, withheld: bool) {
        self.send(Record::Fix(Box::new(*fix), withheld));
    }

    /// The true position at `t_s` (a simulation's).
    pub fn truth(&self, t_s: f64, position: Geodetic) {
        self.send(Record::Truth(t_s, position));
    }

    /// One of gins's JSON messages at its time of validity `t_s`.
    pub fn json(&self, topic: Topic, t_s: f64, payload: Vec<u8>) {
        self.send(Record::Json(topic, t_s, payload));
    }

    /// One of gins's JSON messages, unless the writer is behind (then `false`: the caller
    /// counts it). For a live daemon, which must never wait on a disk.
    pub fn try_json(&self, topic: Topic, t_s: f64, payload: Vec<u8>) -> bool {
        self.try_send(Record::Json(topic, t_s, payload))
    }

    /// A solution sample, unless the writer is behind.
    pub fn try_solution(&self, sample: Fused) -> bool {
        self.try_send(Record::Solution(Box::new(sample), None))
    }

    /// A GNSS fix, unless the writer is behind.
    pub fn try_fix(&self, fix: &GnssFix, withheld: bool) -> bool {
        self.try_send(Record::Fix(Box::new(*fix), withheld))
    }

    fn try_send(&self, r: Record) -> bool {
        self.tx.as_ref().is_some_and(|tx| tx.try_send(r).is_ok())
    }

    /// Write the summary and close the file: the messages written per topic.
    pub fn finish(mut self) -> anyhow::Result<Counts> {
        drop(self.tx.take());
        let thread = self.thread.take().expect("finished once");
        thread.join().map_err(|_| anyhow::anyhow!("the MCAP writer panicked"))?.map_err(|e| anyhow::anyhow!("cannot write {}: {e}", self.path.display()))
    }
}

/// The writer's side: channels, the GPS clock, the origin of `map`.
struct McapWriter<W: Write + Seek> {
    out: mcap::Writer<W>,
    channels: BTreeMap<Topic, u16>,
    sequence: u32,
    clock: GpsClock,
    origin: Option<Geodetic>,
    counts: Counts,
}

impl<W: Write + Seek> McapWriter<W> {
    fn new(w: W) -> mcap::McapResult<Self> {
        let mut out = mcap::WriteOptions::new().compression(Some(mcap::Compression::Lz4)).chunk_size(Some(1 << 20)).profile("").library(concat!("gins ", env!("CARGO_PKG_VERSION"))).create(w)?;
        let mut channels = BTreeMap::new();
        let mut schemas = BTreeMap::new();
        for topic in Topic::ALL {
            let (name, schema) = topic.schema();
            let schema_id = match schemas.get(name) {
                Some(&id) => id,
                None => {
                    let id = out.add_schema(name, "jsonschema", schema.as_bytes())?;
                    schemas.insert(name, id);
                    id
                }
            };
            channels.insert(topic, out.add_channel(schema_id, topic.name(), "json", &BTreeMap::new())?);
        }
        Ok(Self { out, channels, sequence: 0, clock: GpsClock::default(), origin: None, counts: Counts::new() })
    }

    /// The log time (ns) of a time of validity on the navigation time base.
    fn log_time_ns(&self, t_s: f64) -> u64 {
        let s = self.clock.at(t_s).map_or(t_s, |g| g.unix_s());
        (s * 1e9).round().max(0.0) as u64
    }

    fn write(&mut self, topic: Topic, log_time: u64, data: &[u8]) -> mcap::McapResult<()> {
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader { channel_id: self.channels[&topic], sequence: self.sequence, log_time, publish_time: log_time };
        self.out.write_to_known_channel(&header, data)?;
        *self.counts.entry(topic.name()).or_insert(0) += 1;
        Ok(())
    }

    fn record(&mut self, r: Record) -> Result<(), String> {
        match r {
            Record::Solution(f, state) => {
                let t = self.log_time_ns(f.t_s);
                let fix = LocationFix {
                    timestamp: Time::of_ns(t),
                    frame_id: "base_link",
                    latitude: f.position.lat_rad.to_degrees(),
                    longitude: f.position.lon_rad.to_degrees(),
                    altitude: f.position.h_m,
                    position_covariance: enu_row_major(&f.p_pos_n),
                    position_covariance_type: 3,
                };
                self.write(Topic::Solution, t, &json(&fix)?).map_err(|e| e.to_string())?;
                let origin = *self.origin.get_or_insert(f.position);
                let p = enu_from_ned() * ned_offset(&origin, &f.position);
                let q = q_enu_flu(&f.q_nb);
                let tf = FrameTransform { timestamp: Time::of_ns(t), parent_frame_id: "map", child_frame_id: "base_link", translation: XYZ { x: p.x, y: p.y, z: p.z }, rotation: Quaternion { x: q.i, y: q.j, z: q.k, w: q.w } };
                self.write(Topic::Transform, t, &json(&tf)?).map_err(|e| e.to_string())?;
                if let Some(s) = state {
                    self.write(Topic::State, t, &json(&*s)?).map_err(|e| e.to_string())?;
                }
            }
            Record::Fix(fix, withheld) => {
                self.clock.observe(&fix);
                let t = self.log_time_ns(fix.t_s);
                let s = fix.sigma_pos_n_m;
                let m = LocationFix {
                    timestamp: Time::of_ns(t),
                    frame_id: "gnss",
                    latitude: fix.position.lat_rad.to_degrees(),
                    longitude: fix.position.lon_rad.to_degrees(),
                    altitude: fix.position.h_m,
                    position_covariance: enu_row_major(&Mat3::from_diagonal(&s.component_mul(&s))),
                    position_covariance_type: 2,
                };
                let topic = if withheld { Topic::Withheld } else { Topic::Gnss };
                self.write(topic, t, &json(&m)?).map_err(|e| e.to_string())?;
            }
            Record::Truth(t_s, p) => {
                let t = self.log_time_ns(t_s);
                let m = LocationFix { timestamp: Time::of_ns(t), frame_id: "truth", latitude: p.lat_rad.to_degrees(), longitude: p.lon_rad.to_degrees(), altitude: p.h_m, position_covariance: [0.0; 9], position_covariance_type: 0 };
                self.write(Topic::Truth, t, &json(&m)?).map_err(|e| e.to_string())?;
            }
            Record::Json(topic, t_s, payload) => {
                let t = self.log_time_ns(t_s);
                self.write(topic, t, &payload).map_err(|e| e.to_string())?;
            }
        }
        Ok(())
    }

    fn run(mut self, rx: mpsc::Receiver<Record>) -> Result<Counts, String> {
        for r in rx {
            self.record(r)?;
        }
        self.out.finish().map_err(|e| e.to_string())?;
        Ok(self.counts)
    }
}

/// A record as JSON.
fn json<T: Serialize + ?Sized>(v: &T) -> Result<Vec<u8>, String> {
    serde_json::to_vec(v).map_err(|e| e.to_string())
}
