//! The wire schema: every message the daemon publishes or accepts, as JSON with the Zenoh
//! encoding `application/json`. Each carries a `schema` string (`gins.<kind>/<version>`); a
//! reader checks it and a breaking change bumps the version. Field names carry their units
//! docs/daemon.md documents every field; this module is its source of truth.
//!
//! Times: `t_s` is the time of validity in the navigation time base (GPS seconds of week for
//! receiver-timed inputs, the source's own clock otherwise: simulation seconds, MAVLink time
//! since boot); `publish_unix_s` is the wall clock when the message was published.

use gins_fusion::attitude::Euler;
use gins_fusion::eskf::control::{Diagnostic, Outcome};
use gins_fusion::eskf::MeasurementKind;
use gins_fusion::gnss_fix::{FixType, GnssFix, HeightDatum, ReportedAccuracy, Velocity};
use gins_fusion::imu::ImuSample;
use gins_fusion::nav::{ClockCheck, Mode, NavCounters, NavSolution};
use gins_fusion::{earth::Geodetic, Vec3};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Schema of [`State`].
pub const STATE_SCHEMA: &str = "gins.state/3";
/// Schema of [`Status`].
pub const STATUS_SCHEMA: &str = "gins.status/2";
/// Schema of [`Innovation`].
pub const INNOVATION_SCHEMA: &str = "gins.innovation/1";
/// Schema of [`ImuIn`].
pub const IMU_SCHEMA: &str = "gins.imu/1";
/// Schema of [`GnssIn`].
pub const GNSS_SCHEMA: &str = "gins.gnss/1";

/// Wall-clock time now (s since the Unix epoch).
pub fn unix_now_s() -> f64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0.0, |d| d.as_secs_f64())
}

/// The fused navigation state (`<prefix>/state`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct State {
    /// [`STATE_SCHEMA`].
    pub schema: String,
    /// Sequence number of this message (from 0).
    pub seq: u64,
    /// Time of validity (s).
    pub t_s: f64,
    /// Publication wall-clock time (s since the Unix epoch).
    pub publish_unix_s: f64,
    /// Navigator mode.
    pub mode: Mode,
    /// Always `true` here: a navigation solution ([`NoSolution`] is the state before one).
    pub has_solution: bool,
    /// Latitude (deg), longitude (deg), ellipsoidal height (m) of the IMU.
    pub lat_deg: f64,
    /// Longitude (deg).
    pub lon_deg: f64,
    /// Height above the WGS-84 ellipsoid (m).
    pub h_m: f64,
    /// Velocity north, east, down (m/s).
    pub v_n_m_per_s: [f64; 3],
    /// Attitude, 3-2-1 Euler angles of body (FRD) to NED (deg).
    pub yaw_deg: f64,
    /// Pitch (deg).
    pub pitch_deg: f64,
    /// Roll (deg).
    pub roll_deg: f64,
    /// 1σ position error north, east, down (m).
    pub sigma_pos_n_m: [f64; 3],
    /// 1σ velocity error (m/s).
    pub sigma_vel_n_m_per_s: [f64; 3],
    /// 1σ attitude error about north, east, down (deg).
    pub sigma_att_deg: [f64; 3],
    /// Estimated gyro bias, body axes (deg/h).
    pub gyro_bias_deg_per_h: [f64; 3],
    /// Estimated accelerometer bias, body axes (mg).
    pub accel_bias_mg: [f64; 3],
    /// The GNSS time tag the navigator estimates (s): a fix stamped t was the antenna at
    /// t − τ. A consumer comparing this state with the same receiver's fixes compares
    /// p − v τ with the fix stamped at `t_s`.
    pub gnss_time_offset_s: f64,
    /// Time since the last fused GNSS fix (s); absent before the first.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gnss_age_s: Option<f64>,
    /// What `h_m` is measured from: `ellipsoid`, or `mean_sea_level` when the GNSS source
    /// gave neither an ellipsoidal height nor the geoid separation.
    pub height_datum: HeightDatum,
}

impl State {
    /// Whether every number is finite (a state that is not is never published: the solver
    /// withholds and counts it).
    pub fn is_finite(&self) -> bool {
        let scalars = [self.t_s, self.lat_deg, self.lon_deg, self.h_m, self.yaw_deg, self.pitch_deg, self.roll_deg, self.gnss_time_offset_s, self.gnss_age_s.unwrap_or(0.0)];
        let arrays = [self.v_n_m_per_s, self.sigma_pos_n_m, self.sigma_vel_n_m_per_s, self.sigma_att_deg, self.gyro_bias_deg_per_h, self.accel_bias_mg];
        scalars.iter().chain(arrays.iter().flatten()).all(|v| v.is_finite())
    }

    /// The message for a solution.
    pub fn from_solution(seq: u64, s: &NavSolution, gnss_age_s: Option<f64>, height_datum: HeightDatum) -> Self {
        let nav = &s.nominal.nav;
        let e = Euler::from_q_nb(&nav.q_nb);
        let arr = |v: Vec3| -> [f64; 3] { v.into() };
        Self {
            schema: STATE_SCHEMA.into(),
            seq,
            t_s: nav.t_s,
            publish_unix_s: unix_now_s(),
            mode: s.mode,
            has_solution: true,
            lat_deg: nav.position.lat_rad.to_degrees(),
            lon_deg: nav.position.lon_rad.to_degrees(),
            h_m: nav.position.h_m,
            v_n_m_per_s: arr(nav.v_eb_n),
            yaw_deg: e.yaw_rad.to_degrees(),
            pitch_deg: e.pitch_rad.to_degrees(),
            roll_deg: e.roll_rad.to_degrees(),
            sigma_pos_n_m: arr(s.sigma_pos_n_m),
            sigma_vel_n_m_per_s: arr(s.sigma_vel_n_m_per_s),
            sigma_att_deg: arr(s.sigma_att_rad.map(f64::to_degrees)),
            gyro_bias_deg_per_h: arr(s.nominal.gyro_bias_rad_per_s.map(|w| w.to_degrees() * 3600.0)),
            accel_bias_mg: arr(s.nominal.accel_bias_m_per_s2.map(|a| a / gins_fusion::units::G0 * 1e3)),
            gnss_time_offset_s: s.nominal.installation.gnss_time_offset_s,
            gnss_age_s,
            height_datum,
        }
    }
}

/// The state before the navigator has a solution (`waiting` for data, `aligning`): published
/// on `<prefix>/state` at the state rate like a solution, and what the queryable answers with,
/// so that a subscriber sees from the first second that the daemon runs and what it waits for.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoSolution {
    /// [`STATE_SCHEMA`].
    pub schema: String,
    /// Sequence number of this message (from 0, shared with the solution states).
    pub seq: u64,
    /// The newest IMU sample's time (s); absent before the first.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub t_s: Option<f64>,
    /// Publication wall-clock time (s since the Unix epoch).
    pub publish_unix_s: f64,
    /// Navigator mode: `waiting` or `aligning`.
    pub mode: Mode,
    /// Always `false` here: no solution yet.
    pub has_solution: bool,
}

/// A message on `<prefix>/state`: a solution, or the state before one (told apart by
/// `has_solution`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum StateMessage {
    /// A navigation solution.
    Solution(State),
    /// No solution yet.
    NoSolution(NoSolution),
}

impl StateMessage {
    /// The solution, if this is one.
    pub fn solution(&self) -> Option<&State> {
        match self {
            Self::Solution(s) => Some(s),
            Self::NoSolution(_) => None,
        }
    }

    /// The navigator's mode.
    pub fn mode(&self) -> Mode {
        match self {
            Self::Solution(s) => s.mode,
            Self::NoSolution(n) => n.mode,
        }
    }

    /// Whether every number is finite ([`State::is_finite`]).
    pub fn is_finite(&self) -> bool {
        match self {
            Self::Solution(s) => s.is_finite(),
            Self::NoSolution(n) => n.t_s.is_none_or(f64::is_finite) && n.publish_unix_s.is_finite(),
        }
    }
}

/// Counters of one input.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SourceStatus {
    /// The source (`sim:uav-survey`, `zenoh`, `mavlink:0.0.0.0:14550`, …).
    pub source: String,
    /// IMU samples delivered to the solver.
    pub imu: u64,
    /// GNSS fixes delivered to the solver.
    pub gnss: u64,
    /// Input refused before the solver (malformed, wrong schema, time not increasing, gap …),
    /// by reason.
    pub rejected: BTreeMap<String, u64>,
    /// Messages dropped because the solver's queue was full.
    pub dropped_queue_full: u64,
    /// Whether the source has ended (end of file or scenario).
    pub ended: bool,
}

/// Health (`<prefix>/status`, 1 Hz and once more at shutdown).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Status {
    /// [`STATUS_SCHEMA`].
    pub schema: String,
    /// Instance name.
    pub name: String,
    /// Time of validity of the latest IMU sample processed (s); absent before the first.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub t_s: Option<f64>,
    /// Publication wall-clock time (s since the Unix epoch).
    pub publish_unix_s: f64,
    /// Wall-clock time since start (s).
    pub uptime_s: f64,
    /// Navigator mode.
    pub mode: Mode,
    /// Whether this is the final status before shutdown.
    pub final_status: bool,
    /// The navigator's counters.
    pub navigator: NavCounters,
    /// Refusals inside the navigator by reason (`imu:time_not_increasing`, `gnss:gate`, …).
    pub refused: BTreeMap<String, u64>,
    /// Per input.
    pub sources: Vec<SourceStatus>,
    /// Publications Zenoh refused.
    pub failed_publications: u64,
    /// Messages the solver produced that the publisher dropped to keep up (a slow subscriber
    /// or network; the newest state always wins, statuses are never dropped).
    pub not_published: NotPublished,
    /// Inputs sources had delivered that were still queued when the daemon stopped (a
    /// shutdown or `duration_s` ends processing between two inputs); zero until the final
    /// status.
    pub unprocessed_at_shutdown: InputCounts,
    /// Time since the last fused GNSS fix (s); absent before the first.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gnss_age_s: Option<f64>,
    /// 1σ horizontal position error now (m); absent without a solution.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma_horizontal_m: Option<f64>,
    /// Whether the navigator has a solution (position, velocity, attitude): false while
    /// waiting or aligning, and no state is published then.
    pub has_solution: bool,
    /// How the GNSS time stamps compare with the IMU's.
    pub clock: ClockStatus,
    /// States withheld because a number in them was not finite (never expected: the
    /// navigator takes back any input that would make it so).
    pub non_finite_states_withheld: u64,
    /// The white noise the filter runs with, once it has started: the configured figure, or
    /// the levelling rest's where larger (`white_noise_from_rest`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub white_noise: Option<WhiteNoise>,
    /// The installation as the filter estimates it, once it has started: the mounting (°),
    /// the non-holonomic constraint's point (m), the GNSS time tag (s) and the receiver's
    /// wander (m), each with its σ (`gins_fusion::nav::installation`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub installation: Option<gins_fusion::nav::installation::InstallationEstimate>,
    /// The outage forecasts' observed over predicted variance, over the last block of up to
    /// five (1 when σ held over the span of an outage; above 1, the filter would have been
    /// overconfident); absent before the first block.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub forecast_variance_ratio: Option<f64>,
    /// The live outage experiment (`[outages]`), when configured.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outages: Option<OutageStatus>,
    /// Each `[[output]]`'s counters: sent, failed, skipped (`crate::daemon::output`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub outputs: Vec<crate::daemon::output::OutputStatus>,
}

/// The live outage experiment in `status`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OutageStatus {
    /// Fixes withheld so far.
    pub withheld: u64,
    /// The windows scored so far (each once the 10 s after it are over), as `gins replay`
    /// scores them.
    pub windows: Vec<crate::eval::score::WindowScore>,
}

/// White-noise densities per body axis (x, y, z), in datasheet units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct WhiteNoise {
    /// Angle random walk (°/√h).
    pub arw_deg_per_sqrt_h: [f64; 3],
    /// Velocity random walk (m/s/√h).
    pub vrw_m_per_s_per_sqrt_h: [f64; 3],
}

impl WhiteNoise {
    /// The white terms of a process model.
    pub fn of(noise: &gins_fusion::eskf::process::ProcessNoise) -> Self {
        Self {
            arw_deg_per_sqrt_h: (noise.gyro_white / gins_fusion::units::DEG_PER_SQRT_H).into(),
            vrw_m_per_s_per_sqrt_h: (noise.accel_white / gins_fusion::units::M_PER_S_PER_SQRT_H).into(),
        }
    }
}

/// The GNSS clock against the IMU's (`status.clock`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClockStatus {
    /// Time of the latest fix minus that of the newest IMU sample when it arrived (s); absent
    /// before the first fix after the first sample.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gnss_minus_imu_s: Option<f64>,
    /// Fixes refused in a row for their time (`gnss:too_old`, `gnss:ahead_of_imu`).
    pub refused_in_a_row: u32,
    /// The fixes are on another clock than the IMU (that many in a row): a configuration
    /// fault (for MAVLink, `gnss_time`), not an outage.
    pub mismatch: bool,
}

impl From<ClockCheck> for ClockStatus {
    fn from(c: ClockCheck) -> Self {
        Self { gnss_minus_imu_s: c.gnss_minus_imu_s, refused_in_a_row: c.refused_in_a_row, mismatch: c.mismatch() }
    }
}

/// Messages not published, by kind.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NotPublished {
    /// States replaced by a newer one before they were published.
    pub states: u64,
    /// Innovation records dropped.
    pub innovations: u64,
}

/// A count of inputs by kind.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InputCounts {
    /// IMU samples.
    pub imu: u64,
    /// GNSS fixes.
    pub gnss: u64,
}

/// One GNSS update attempt (`<prefix>/innovation`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Innovation {
    /// [`INNOVATION_SCHEMA`].
    pub schema: String,
    /// Time of validity of the measurement (s).
    pub t_s: f64,
    /// Publication wall-clock time (s since the Unix epoch).
    pub publish_unix_s: f64,
    /// `gnss_position` or `gnss_velocity`.
    pub kind: MeasurementKind,
    /// Innovation, measured − predicted, NED (m or m/s); `null` where not computed.
    pub innovation: Vec<Option<f64>>,
    /// Predicted innovation σ (same units).
    pub innovation_sigma: Vec<Option<f64>>,
    /// Normalized innovation squared.
    pub nis: Option<f64>,
    /// NIS over the gate threshold (> 1 = gated out).
    pub test_ratio: Option<f64>,
    /// `fused`, `rejected` or `reset`.
    pub outcome: String,
    /// Why it was rejected.
    pub reason: Option<String>,
}

fn finite(v: f64) -> Option<f64> {
    v.is_finite().then_some(v)
}

impl Innovation {
    /// The message for a diagnostic record.
    pub fn from_diagnostic(d: &Diagnostic) -> Self {
        let (outcome, reason) = match d.outcome {
            Outcome::Fused => ("fused", None),
            Outcome::Reset => ("reset", None),
            Outcome::Rejected(r) => ("rejected", Some(r.name().to_string())),
        };
        let dims = d.dims.clamp(0, 3);
        Self {
            schema: INNOVATION_SCHEMA.into(),
            t_s: d.t_s,
            publish_unix_s: unix_now_s(),
            kind: d.kind,
            innovation: d.innovation[..dims].iter().map(|v| finite(*v)).collect(),
            innovation_sigma: d.innovation_sigma[..dims].iter().map(|v| finite(*v)).collect(),
            nis: finite(d.nis),
            test_ratio: finite(d.test_ratio),
            outcome: outcome.into(),
            reason,
        }
    }
}

/// An IMU sample from another process (`<prefix>/in/imu`): either rate-type readings
/// (`gyro_rad_per_s` and `accel_m_per_s2`, held over the interval since the previous sample or
/// `dt_s`) or increments (`dtheta_rad` and `dv_m_per_s` with `dt_s`). Body axes FRD.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImuIn {
    /// [`IMU_SCHEMA`].
    pub schema: String,
    /// Time of validity: the end of the interval (s).
    pub t_s: f64,
    /// Interval (s); required with increments, optional with rates.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dt_s: Option<f64>,
    /// Angular rate (rad/s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub gyro_rad_per_s: Option<[f64; 3]>,
    /// Specific force (m/s²).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub accel_m_per_s2: Option<[f64; 3]>,
    /// Angle increment (rad).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dtheta_rad: Option<[f64; 3]>,
    /// Velocity increment (m/s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub dv_m_per_s: Option<[f64; 3]>,
}

/// What an [`ImuIn`] carries once checked.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ImuReading {
    /// Rates, to be held over an interval.
    Rates {
        /// Time of validity (s).
        t_s: f64,
        /// Interval, when given (s).
        dt_s: Option<f64>,
        /// Angular rate (rad/s).
        omega_ib_b: Vec3,
        /// Specific force (m/s²).
        f_ib_b: Vec3,
    },
    /// A complete increment sample.
    Increments(ImuSample),
}

impl ImuIn {
    /// Check the schema and the field combination.
    pub fn reading(&self) -> Result<ImuReading, &'static str> {
        if self.schema != IMU_SCHEMA {
            return Err("wrong schema");
        }
        let v = |a: [f64; 3]| Vec3::from(a);
        match (self.gyro_rad_per_s, self.accel_m_per_s2, self.dtheta_rad, self.dv_m_per_s) {
            (Some(w), Some(f), None, None) => Ok(ImuReading::Rates { t_s: self.t_s, dt_s: self.dt_s, omega_ib_b: v(w), f_ib_b: v(f) }),
            (None, None, Some(dth), Some(dv)) => {
                let dt_s = self.dt_s.ok_or("increments without dt_s")?;
                Ok(ImuReading::Increments(ImuSample { t_s: self.t_s, dt_s, dtheta_b_rad: v(dth), dv_b_m_per_s: v(dv) }))
            }
            _ => Err("needs gyro+accel rates or dtheta+dv increments"),
        }
    }
}

/// A GNSS fix from another process (`<prefix>/in/gnss`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GnssIn {
    /// [`GNSS_SCHEMA`].
    pub schema: String,
    /// Time of validity (s, the same time base as the IMU samples).
    pub t_s: f64,
    /// Latitude (deg).
    pub lat_deg: f64,
    /// Longitude (deg).
    pub lon_deg: f64,
    /// Height above the WGS-84 ellipsoid (m).
    pub h_m: f64,
    /// 1σ position error north, east, down (m).
    pub sigma_pos_n_m: [f64; 3],
    /// Velocity north, east, down (m/s), when known.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub v_n_m_per_s: Option<[f64; 3]>,
    /// Its 1σ per axis (m/s).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sigma_vel_n_m_per_s: Option<[f64; 3]>,
    /// Fix type: `fix2d`, `fix3d`, `dgnss`, `rtk_float`, `rtk_fixed` (default `fix3d`).
    #[serde(default = "default_fix")]
    pub fix: FixType,
    /// Satellites used.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub satellites: Option<u8>,
}

fn default_fix() -> FixType {
    FixType::Fix3d
}

impl GnssIn {
    /// The fix, schema checked (values are validated by the navigator's quality checks).
    pub fn fix(&self) -> Result<GnssFix, &'static str> {
        if self.schema != GNSS_SCHEMA {
            return Err("wrong schema");
        }
        let velocity = match (self.v_n_m_per_s, self.sigma_vel_n_m_per_s) {
            (Some(v), s) => Some(Velocity {
                v_eb_n_m_per_s: Vec3::from(v),
                sigma_n_m_per_s: Vec3::from(s.unwrap_or([0.2; 3])),
                has_down: true,
            }),
            (None, Some(_)) => return Err("sigma_vel_n_m_per_s without v_n_m_per_s"),
            (None, None) => None,
        };
        Ok(GnssFix {
            t_s: self.t_s,
            week: None,
            position: Geodetic::from_deg(self.lat_deg, self.lon_deg, self.h_m),
            sigma_pos_n_m: Vec3::from(self.sigma_pos_n_m),
            velocity,
            fix: self.fix,
            satellites: self.satellites,
            geoid_height_m: None,
            height_datum: gins_fusion::gnss_fix::HeightDatum::Ellipsoid,
            reported: ReportedAccuracy::default(),
        })
    }

    /// The message for a fix (for senders and tests).
    pub fn from_fix(f: &GnssFix) -> Self {
        Self {
            schema: GNSS_SCHEMA.into(),
            t_s: f.t_s,
            lat_deg: f.position.lat_rad.to_degrees(),
            lon_deg: f.position.lon_rad.to_degrees(),
            h_m: f.position.h_m,
            sigma_pos_n_m: f.sigma_pos_n_m.into(),
            v_n_m_per_s: f.velocity.map(|v| v.v_eb_n_m_per_s.into()),
            sigma_vel_n_m_per_s: f.velocity.map(|v| v.sigma_n_m_per_s.into()),
            fix: f.fix,
            satellites: f.satellites,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn imu_input_accepts_rates_or_increments_and_refuses_mixtures() {
        let rates: ImuIn = serde_json::from_str(r#"{"schema":"gins.imu/1","t_s":1.0,"gyro_rad_per_s":[0,0,0.1],"accel_m_per_s2":[0,0,-9.8]}"#).unwrap();
        assert!(matches!(rates.reading(), Ok(ImuReading::Rates { dt_s: None, .. })));
        let inc: ImuIn = serde_json::from_str(r#"{"schema":"gins.imu/1","t_s":1.0,"dt_s":0.005,"dtheta_rad":[0,0,0],"dv_m_per_s":[0,0,-0.05]}"#).unwrap();
        assert!(matches!(inc.reading(), Ok(ImuReading::Increments(s)) if s.dt_s == 0.005));
        let mixed = ImuIn { dtheta_rad: Some([0.0; 3]), ..rates.clone() };
        assert!(mixed.reading().is_err());
        let wrong = ImuIn { schema: "gins.imu/2".into(), ..rates };
        assert_eq!(wrong.reading(), Err("wrong schema"));
        assert!(serde_json::from_str::<ImuIn>(r#"{"schema":"gins.imu/1","t_s":1.0,"gyro":[0,0,0]}"#).is_err(), "unknown field");
    }

    #[test]
    fn gnss_input_round_trips_a_fix() {
        let f = GnssFix::example();
        let back = GnssIn::from_fix(&f).fix().unwrap();
        assert!((back.position.lat_rad - f.position.lat_rad).abs() < 1e-12 && back.fix == f.fix);
        assert_eq!(back.velocity.map(|v| v.v_eb_n_m_per_s), f.velocity.map(|v| v.v_eb_n_m_per_s));
    }
}
