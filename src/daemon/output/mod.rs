//! The daemon's outputs in other systems' formats (`[[output]]` in the configuration): MAVLink
//! to an autopilot ([`mavlink`]) and ROS 2 over Zenoh as rmw_zenoh lays it out ([`ros2`]).
//! The project's own JSON keys (`<prefix>/state` …) are published whatever the outputs.
//!
//! ```text
//!  solver ──(an output is due: one Fused, shared)──▶ Slot (latest wins) ──▶ output task ──▶ link
//! ```
//!
//! Each output has a rate of its own on the input's time base, kept on a grid
//! ([`Schedule`]): 30 Hz on a 100 Hz IMU is 30 messages a second, not every fourth sample.
//! When one is due and the navigator has a solution, the solver takes one [`Fused`] (the
//! solution with its covariance blocks) and leaves it in the slot of each output due. An
//! output task that is behind finds only the newest there: what it never saw is counted as
//! skipped, and a link that refuses a message is counted as failed; both are shown in
//! `status` (`outputs`), and neither ever stalls the solver. A daemon whose sources all play
//! at `speed = "max"` waits for each slot instead, as it waits for the publisher, so an
//! offline run loses nothing.
//!
//! Nothing is sent without a solution, and a sample with a non-finite number is never taken
//! ([`Fused::is_finite`]; the solver counts it as a withheld state).

pub mod mavlink;
pub mod mcap;
pub mod ros2;

use crate::config::{ConfigError, Origin};
use gins_fusion::earth::Geodetic;
use gins_fusion::gnss_fix::HeightDatum;
use gins_fusion::nav::Mode;
use gins_fusion::{Mat3, Vec3};
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use tokio::sync::Notify;

/// One output (`[[output]]`).
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum OutputConfig {
    /// GPS_INPUT or ODOMETRY to an autopilot ([`mavlink::MavlinkOutput`]).
    Mavlink(mavlink::MavlinkOutput),
    /// nav_msgs/Odometry and sensor_msgs/NavSatFix over Zenoh, as rmw_zenoh publishes them
    /// ([`ros2::Ros2Output`]).
    Ros2(ros2::Ros2Output),
    /// An MCAP recording for Foxglove ([`mcap::McapOutput`]).
    Mcap(mcap::McapOutput),
}

impl OutputConfig {
    /// A short name for logs and status.
    pub fn label(&self) -> String {
        match self {
            Self::Mavlink(m) => format!("mavlink:{}:{}", m.message.name(), m.target),
            Self::Ros2(r) => format!("ros2:{}", r.domain_id),
            Self::Mcap(m) => format!("mcap:{}", m.path.display()),
        }
    }

    /// Messages per second of input time.
    pub fn rate_hz(&self) -> f64 {
        match self {
            Self::Mavlink(m) => m.rate_hz(),
            Self::Ros2(r) => r.rate_hz,
            Self::Mcap(m) => m.rate_hz,
        }
    }

    /// Check the values that parsing alone does not (rates, names, thresholds).
    pub fn validate(&self) -> Result<(), String> {
        let rate = self.rate_hz();
        if !(rate.is_finite() && rate > 0.0) {
            return Err(format!("rate_hz = {rate}: must be > 0"));
        }
        match self {
            Self::Mavlink(m) => m.validate(),
            Self::Ros2(r) => r.validate(),
            Self::Mcap(_) => Ok(()),
        }
    }
}

/// The `[[output]]` tables of a configuration text, each with the line of its `kind`, so an
/// error found later (an endpoint that cannot be opened) names the file and line.
pub fn output_lines(text: &str) -> Vec<usize> {
    let mut lines = Vec::new();
    let mut in_output = false;
    for (i, line) in text.lines().enumerate() {
        let l = line.trim();
        if l.starts_with('[') {
            in_output = l.replace(' ', "") == "[[output]]";
        } else if in_output && l.starts_with("kind") {
            lines.push(i + 1);
            in_output = false;
        }
    }
    lines
}

/// A configuration error at an output's entry: `file:line: output <label>: key `key`: what`.
pub fn output_error(origin: &Origin, line: Option<usize>, label: &str, key: &str, what: impl std::fmt::Display) -> ConfigError {
    ConfigError::Invalid { origin: origin.clone(), line, message: format!("output {label}: key `{key}`: {what}") }
}

/// GPS time: week and seconds of week.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GpsWeekTime {
    /// GPS week number (full, not modulo 1024).
    pub week: u32,
    /// Seconds of the week.
    pub tow_s: f64,
}

impl GpsWeekTime {
    /// Seconds since the GPS epoch (1980-01-06 00:00:00 GPS).
    pub fn seconds_since_epoch(&self) -> f64 {
        f64::from(self.week) * gins_gnss::time::SECONDS_PER_WEEK + self.tow_s
    }

    /// Unix time (s): the GPS epoch is 315 964 800 s after Unix's, and GPS runs ahead of UTC
    /// by the leap seconds since (IERS table, `gins_gnss::time`).
    pub fn unix_s(&self) -> f64 {
        let gpst = self.seconds_since_epoch();
        315_964_800.0 + gpst - gins_gnss::time::gps_minus_utc_at_gpst_s(gpst)
    }
}

/// GPS time from the fixes: the week of the latest fix that carried one, and that fix's time of
/// week, so that any time of week near it has its week.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct GpsClock {
    week_at: Option<(u32, f64)>,
}

impl GpsClock {
    /// Learn the week from a fix, when it carries one.
    pub fn observe(&mut self, fix: &gins_fusion::gnss_fix::GnssFix) {
        if let Some(week) = fix.week {
            self.week_at = Some((week, fix.t_s));
        }
    }

    /// GPS time at `t_s` (s of week on the fixes' time base): a time of week past the end of
    /// the latest fix's week belongs to the next, one before its start to the one before.
    pub fn at(&self, t_s: f64) -> Option<GpsWeekTime> {
        let (week, fix_tow_s) = self.week_at?;
        let week_s = gins_gnss::time::SECONDS_PER_WEEK;
        let turns = ((t_s - fix_tow_s) / week_s).round();
        let tow = t_s - turns * week_s;
        let (week, tow) = if tow >= week_s {
            (week + 1, tow - week_s)
        } else if tow < 0.0 {
            (week.checked_sub(1)?, tow + week_s)
        } else {
            (week, tow)
        };
        Some(GpsWeekTime { week, tow_s: tow })
    }
}

/// What every output encodes: the solution at one IMU sample with the covariance blocks of
/// the filter (P's position, velocity and attitude blocks and their cross terms; frames and
/// signs as in `gins_fusion`'s crate docs: n = NED, b = FRD, φ a small rotation in n).
#[derive(Debug, Clone, PartialEq)]
pub struct Fused {
    /// Time of validity on the navigation time base (s).
    pub t_s: f64,
    /// The same instant in GPS time, when the fixes are on GPS time and carry their week.
    pub gps_time: Option<GpsWeekTime>,
    /// The navigator's mode.
    pub mode: Mode,
    /// Position of the IMU (ellipsoidal height unless `height_datum` says else).
    pub position: Geodetic,
    /// What `position.h_m` is measured from.
    pub height_datum: HeightDatum,
    /// Velocity (m/s, NED).
    pub v_eb_n: Vec3,
    /// Attitude, body FRD to NED.
    pub q_nb: nalgebra::UnitQuaternion<f64>,
    /// Angular rate of the body (rad/s, FRD), bias-corrected.
    pub omega_ib_b: Vec3,
    /// Position covariance (m², NED).
    pub p_pos_n: Mat3,
    /// Velocity covariance ((m/s)², NED).
    pub p_vel_n: Mat3,
    /// Covariance of the body's attitude error φ (rad², about N, E, D).
    pub p_att_n: Mat3,
    /// Cross covariance position–attitude (m·rad).
    pub p_pos_att_n: Mat3,
    /// Covariance of the gyro bias estimate ((rad/s)², body): the slow part of the rate's
    /// error.
    pub p_gyro_bias_b: Mat3,
    /// Filter resets and realignments so far: a consumer's estimate jumps at each.
    pub resets: u64,
    /// Satellites in the latest fix received, when the receiver says.
    pub satellites: Option<u8>,
    /// Time since the last fused GNSS position (s).
    pub gnss_age_s: Option<f64>,
}

impl Fused {
    /// The sample of a running filter: its nominal state, P's blocks (`gins_fusion::eskf::state`
    /// layout), the body's attitude covariance and the last corrected rate; the rest as given.
    pub fn of_filter(filter: &gins_fusion::eskf::ErrorStateFilter, mode: Mode, height_datum: HeightDatum, clock: &GpsClock) -> Self {
        use gins_fusion::eskf::state::{ATT, BG, POS, VEL};
        let p = filter.covariance();
        let block = |a: std::ops::Range<usize>, b: std::ops::Range<usize>| -> Mat3 { p.fixed_view::<3, 3>(a.start, b.start).into_owned() };
        let n = &filter.nominal().nav;
        Self {
            t_s: n.t_s,
            gps_time: clock.at(n.t_s),
            mode,
            position: n.position,
            height_datum,
            v_eb_n: n.v_eb_n,
            q_nb: n.q_nb,
            omega_ib_b: filter.omega_ib_b(),
            p_pos_n: block(POS, POS),
            p_vel_n: block(VEL, VEL),
            p_att_n: filter.attitude_covariance_n(),
            p_pos_att_n: block(POS, ATT),
            p_gyro_bias_b: block(BG, BG),
            resets: 0,
            satellites: None,
            gnss_age_s: None,
        }
    }

    /// Whether every number is finite.
    pub fn is_finite(&self) -> bool {
        let scalars = [self.t_s, self.position.lat_rad, self.position.lon_rad, self.position.h_m, self.gnss_age_s.unwrap_or(0.0)];
        scalars.iter().all(|v| v.is_finite())
            && self.v_eb_n.iter().chain(self.omega_ib_b.iter()).chain(self.q_nb.coords.iter()).all(|v| v.is_finite())
            && [self.p_pos_n, self.p_vel_n, self.p_att_n, self.p_pos_att_n, self.p_gyro_bias_b].iter().all(|m| m.iter().all(|v| v.is_finite()))
            && self.gps_time.is_none_or(|g| g.tow_s.is_finite())
    }

    /// 1σ horizontal position error (m): √(σ_N² + σ_E²).
    pub fn sigma_horizontal_m(&self) -> f64 {
        (self.p_pos_n[(0, 0)].max(0.0) + self.p_pos_n[(1, 1)].max(0.0)).sqrt()
    }

    /// 1σ vertical position error (m).
    pub fn sigma_vertical_m(&self) -> f64 {
        self.p_pos_n[(2, 2)].max(0.0).sqrt()
    }

    /// 1σ speed error (m/s): √ of the velocity covariance's trace.
    pub fn sigma_speed_m_per_s(&self) -> f64 {
        self.p_vel_n.trace().max(0.0).sqrt()
    }

    /// Unix time of validity (s) when the GPS time is known.
    pub fn unix_s(&self) -> Option<f64> {
        self.gps_time.map(|g| g.unix_s())
    }
}

/// ROS's and Foxglove's frames (REP 103/105): ENU for the world and FLU for the body, where
/// gins is NED and FRD. Both changes are rotations by π: C_ENU←NED about (1, 1, 0)/√2 and
/// C_FRD←FLU about x; each is its own inverse.
pub mod enu {
    use gins_fusion::{Mat3, Quat, Vec3};

    /// C_ENU←NED.
    pub fn enu_from_ned() -> Mat3 {
        Mat3::new(0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0)
    }

    /// C_FLU←FRD.
    pub fn flu_from_frd() -> Mat3 {
        Mat3::from_diagonal(&Vec3::new(1.0, -1.0, -1.0))
    }

    /// The body's attitude as ROS has it: q_ENU←FLU = q(C_ENU←NED) ⊗ q_nb ⊗ q(C_FRD←FLU).
    pub fn q_enu_flu(q_nb: &Quat) -> Quat {
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let enu_ned = Quat::new_unchecked(nalgebra::Quaternion::new(0.0, h, h, 0.0));
        let frd_flu = Quat::new_unchecked(nalgebra::Quaternion::new(0.0, 1.0, 0.0, 0.0));
        enu_ned * q_nb * frd_flu
    }

    /// A covariance in NED, in ENU.
    pub fn covariance_enu(p_n: &Mat3) -> Mat3 {
        let c = enu_from_ned();
        c * p_n * c
    }

    #[cfg(test)]
    mod tests {
        use super::*;

        #[test]
        fn the_quaternion_form_is_the_matrix_form() {
            let q_nb = gins_fusion::attitude::Euler { yaw_rad: 2.0, pitch_rad: -0.3, roll_rad: 0.7 }.to_q_nb();
            let m = enu_from_ned() * q_nb.to_rotation_matrix().matrix() * flu_from_frd();
            assert!((q_enu_flu(&q_nb).to_rotation_matrix().matrix() - m).norm() < 1e-12);
        }
    }
}

/// The symmetric 6×6 matrix [[a, b], [bᵀ, d]] of two 3-vectors' covariances and their cross
/// covariance: the pose (or twist) covariance of MAVLink's ODOMETRY and ROS's messages.
pub fn covariance6(a: &Mat3, b: &Mat3, d: &Mat3) -> nalgebra::SMatrix<f64, 6, 6> {
    let mut m = nalgebra::SMatrix::<f64, 6, 6>::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(a);
    m.fixed_view_mut::<3, 3>(0, 3).copy_from(b);
    m.fixed_view_mut::<3, 3>(3, 0).copy_from(&b.transpose());
    m.fixed_view_mut::<3, 3>(3, 3).copy_from(d);
    m
}

/// An output's rate on the input's time base, kept on a grid so the mean rate is the one
/// configured whatever the IMU rate.
#[derive(Debug, Clone, Copy)]
pub struct Schedule {
    period_s: f64,
    next_t_s: f64,
}

impl Schedule {
    /// Every `1/rate_hz` s of input time, from the first sample offered.
    pub fn new(rate_hz: f64) -> Self {
        Self { period_s: 1.0 / rate_hz, next_t_s: f64::NEG_INFINITY }
    }

    /// Whether a message is due at `t_s`; if so the next is one period on (or one period
    /// after `t_s`, after a gap of more than a period).
    pub fn due(&mut self, t_s: f64) -> bool {
        // Half a microsecond of slack: sample times are sums of floating-point intervals.
        if t_s + 5e-7 < self.next_t_s {
            return false;
        }
        self.next_t_s = if t_s - self.next_t_s > self.period_s { t_s + self.period_s } else { self.next_t_s + self.period_s };
        true
    }
}

/// One output's counters in `status`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputStatus {
    /// The output ([`OutputConfig::label`]).
    pub output: String,
    /// Messages sent.
    pub sent: u64,
    /// Messages the link refused (a write error), by the last reason.
    pub failed: u64,
    /// Samples that a newer one replaced before the output task took them (it was behind).
    pub skipped: u64,
    /// The last error, if any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub last_error: Option<String>,
}

/// The counters an output task keeps (shared with the status).
#[derive(Debug, Default)]
pub struct OutputCounters {
    label: String,
    sent: AtomicU64,
    failed: AtomicU64,
    skipped: AtomicU64,
    last_error: Mutex<Option<String>>,
}

impl OutputCounters {
    /// Counters of `label`.
    pub fn new(label: String) -> Arc<Self> {
        Arc::new(Self { label, ..Default::default() })
    }

    /// A message went out.
    pub fn sent(&self) {
        self.sent.fetch_add(1, Ordering::Relaxed);
    }

    /// A sample the output could not take (it was behind).
    pub fn skipped(&self) {
        self.skipped.fetch_add(1, Ordering::Relaxed);
    }

    /// The link refused a message.
    pub fn failed(&self, error: impl std::fmt::Display) {
        let n = self.failed.fetch_add(1, Ordering::Relaxed);
        let e = error.to_string();
        // The first of a run is worth a line; the rest are counted.
        if n == 0 || n.is_power_of_two() {
            tracing::warn!(output = %self.label, failures = n + 1, error = %e, "output failed");
        }
        *self.last_error.lock().unwrap_or_else(std::sync::PoisonError::into_inner) = Some(e);
    }

    /// The counters now.
    pub fn snapshot(&self) -> OutputStatus {
        OutputStatus {
            output: self.label.clone(),
            sent: self.sent.load(Ordering::Relaxed),
            failed: self.failed.load(Ordering::Relaxed),
            skipped: self.skipped.load(Ordering::Relaxed),
            last_error: self.last_error.lock().unwrap_or_else(std::sync::PoisonError::into_inner).clone(),
        }
    }
}

#[derive(Debug, Default)]
struct SlotInner {
    sample: Option<Arc<Fused>>,
    closed: bool,
}

/// The hand-off from the solver to one output task: the newest sample wins (module docs).
#[derive(Debug, Default)]
pub struct Slot {
    inner: Mutex<SlotInner>,
    ready: Notify,
    taken: Notify,
    counters: Arc<OutputCounters>,
}

impl Slot {
    /// A slot counting into `counters`.
    pub fn new(counters: Arc<OutputCounters>) -> Arc<Self> {
        Arc::new(Self { counters, ..Default::default() })
    }

    fn with<R>(&self, f: impl FnOnce(&mut SlotInner) -> R) -> R {
        f(&mut self.inner.lock().unwrap_or_else(std::sync::PoisonError::into_inner))
    }

    /// Leave a sample; one not yet taken is replaced and counted as skipped.
    pub fn offer(&self, sample: Arc<Fused>) {
        if self.with(|s| s.sample.replace(sample).is_some()) {
            self.counters.skipped.fetch_add(1, Ordering::Relaxed);
        }
        self.ready.notify_one();
    }

    /// Wait until the slot is empty (for a solver that must not drop).
    pub async fn room(&self) {
        loop {
            let taken = self.taken.notified();
            if self.with(|s| s.sample.is_none() || s.closed) {
                return;
            }
            taken.await;
        }
    }

    /// No more samples: the task sends what is left and ends.
    pub fn close(&self) {
        self.with(|s| s.closed = true);
        self.ready.notify_one();
        self.taken.notify_waiters();
    }

    /// The next sample, or `None` once closed and empty.
    pub async fn take(&self) -> Option<Arc<Fused>> {
        loop {
            let (sample, closed) = self.with(|s| (s.sample.take(), s.closed));
            if let Some(x) = sample {
                self.taken.notify_waiters();
                return Some(x);
            }
            if closed {
                return None;
            }
            self.ready.notified().await;
        }
    }

    /// The counters of this output.
    pub fn counters(&self) -> &Arc<OutputCounters> {
        &self.counters
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// 30 Hz on a 100 Hz IMU is 30 a second on average, and a gap restarts the grid.
    #[test]
    fn a_schedule_keeps_its_mean_rate_on_any_imu_rate() {
        let mut s = Schedule::new(30.0);
        let due = (0..10_000).filter(|k| s.due(f64::from(*k) * 0.01)).count();
        assert_eq!(due, 3000);
        let mut s = Schedule::new(5.0);
        assert!(s.due(0.0) && !s.due(0.19) && s.due(0.2));
        assert!(s.due(10.0), "after a gap");
        assert!(!s.due(10.1) && s.due(10.2));
    }

    /// A slot keeps the newest sample and counts what it replaced.
    #[tokio::test]
    async fn a_slot_keeps_the_newest_and_counts_the_skipped() {
        let slot = Slot::new(OutputCounters::new("t".into()));
        let sample = |t_s: f64| Arc::new(Fused { t_s, ..test_sample() });
        slot.offer(sample(1.0));
        slot.offer(sample(2.0));
        assert_eq!(slot.take().await.unwrap().t_s, 2.0);
        assert_eq!(slot.counters().snapshot().skipped, 1);
        slot.room().await;
        slot.close();
        assert!(slot.take().await.is_none());
    }

    #[test]
    fn gps_time_to_unix_takes_the_leap_seconds_off() {
        // 2024-01-01 00:00:00 UTC is 1 704 067 200 s Unix; GPS − UTC = 18 s then; that
        // instant is GPS week 2295, day 1 (Monday), 86 400 + 18 s.
        let g = GpsWeekTime { week: 2295, tow_s: 86_418.0 };
        assert!((g.unix_s() - 1_704_067_200.0).abs() < 1e-6, "{}", g.unix_s());
    }

    #[test]
    fn the_output_tables_are_found_with_their_lines() {
        let text = "name = \"x\"\n[[source]]\nkind = \"sim\"\n[[output]]\n# a comment\nkind = \"mavlink\"\n[[ output ]]\nkind = \"ros2\"\n";
        assert_eq!(output_lines(text), vec![6, 8]);
    }

    /// A sample for the encoders' tests: at 47.4° N, 8.5° E, moving north-east and turning.
    pub(crate) fn test_sample() -> Fused {
        let q_nb = gins_fusion::attitude::Euler { yaw_rad: 0.6, pitch_rad: 0.05, roll_rad: -0.1 }.to_q_nb();
        Fused {
            t_s: 345_600.25,
            gps_time: Some(GpsWeekTime { week: 2381, tow_s: 345_600.25 }),
            mode: Mode::Navigating,
            position: Geodetic::from_deg(47.4, 8.5, 480.0),
            height_datum: HeightDatum::Ellipsoid,
            v_eb_n: Vec3::new(3.0, 4.0, -0.5),
            q_nb,
            omega_ib_b: Vec3::new(0.01, -0.02, 0.3),
            p_pos_n: Mat3::new(0.04, 0.01, 0.0, 0.01, 0.09, 0.0, 0.0, 0.0, 0.25),
            p_vel_n: Mat3::from_diagonal(&Vec3::new(0.0004, 0.0009, 0.0016)),
            p_att_n: Mat3::from_diagonal(&Vec3::new(1e-5, 2e-5, 1e-4)),
            p_pos_att_n: Mat3::zeros(),
            p_gyro_bias_b: Mat3::from_diagonal_element(1e-10),
            resets: 2,
            satellites: Some(14),
            gnss_age_s: Some(0.1),
        }
    }
}
