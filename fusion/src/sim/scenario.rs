//! Scenario descriptions (the files in `config/scenarios/`): a start point and a list of
//! motion segments, turned into a [`Trajectory`] of smooth channels.
//!
//! The motion model is kinematic. Three channels define the velocity — horizontal speed V,
//! course χ and down velocity v_D — so v_eb_n = (V cos χ, V sin χ, v_D). The attitude follows
//! the vehicle kind:
//! - `aircraft` (fixed-wing or a forward-flying UAV): yaw ψ = χ, pitch θ = flight-path angle
//!   atan2(−v_D, V), roll γ = the coordinated-turn bank atan(V χ̇ / g₀)
//!   (Stevens & Lewis, *Aircraft Control and Simulation*, eq. 3.6-8 with zero sideslip);
//! - `ground`: ψ = χ, θ = road slope atan2(−v_D, V), γ = 0;
//! - `multirotor`: the yaw is its own channel, set by the start's `yaw_deg` and turned only by
//!   `hover` (a turn or a circle changes the course, not the yaw: the vehicle flies sideways
//!   or backwards); roll and pitch tilt the thrust, the body's −z axis, along the specific
//!   force a − g it must produce (the rotor's thrust is the only force besides gravity: drag
//!   is not modelled). With z_L the body z axis in the yawed level frame, −f̂ turned by −ψ:
//!   θ = atan2(z_L,x, z_L,z), γ = −asin(z_L,y) (the third column of Groves 2013 eq. 2.22).
//!   Their rates, which need the jerk, are central differences of the same rule.
//!
//! A hovering `aircraft` is at zero speed too (level, yaw free), without the thrust tilt.

use super::channel::Channel;
use crate::attitude::Euler;
use crate::earth::Geodetic;
use crate::units;
use crate::Vec3;
use serde::Deserialize;

/// How the attitude follows the motion (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Vehicle {
    /// Coordinated turns, pitch along the flight path.
    Aircraft,
    /// No bank, pitch along the road.
    Ground,
    /// Yaw of its own, tilted along the thrust.
    Multirotor,
}

/// Where and how the scenario starts.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Start {
    /// Latitude (°).
    pub lat_deg: f64,
    /// Longitude (°).
    pub lon_deg: f64,
    /// Ellipsoidal height (m).
    pub h_m: f64,
    /// Initial yaw = course (°).
    #[serde(default)]
    pub yaw_deg: f64,
    /// Initial horizontal speed (m/s).
    #[serde(default)]
    pub speed_m_per_s: f64,
}

/// One motion segment. Every segment lasts `duration_s`.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Segment {
    /// At rest (speed must be zero).
    Static {
        /// Duration (s).
        duration_s: f64,
    },
    /// Keep speed, course and climb rate.
    Straight {
        /// Duration (s).
        duration_s: f64,
    },
    /// Change horizontal speed smoothly to `to_speed_m_per_s`.
    Accelerate {
        /// Duration (s).
        duration_s: f64,
        /// Speed at the end (m/s, ≥ 0).
        to_speed_m_per_s: f64,
    },
    /// Change course by `heading_change_deg` (positive = to the right), smoothly.
    Turn {
        /// Duration (s).
        duration_s: f64,
        /// Course change (°).
        heading_change_deg: f64,
    },
    /// Change height by `height_change_m` (positive = up) at the current speed.
    Climb {
        /// Duration (s).
        duration_s: f64,
        /// Height change (m).
        height_change_m: f64,
    },
    /// Hold position (speed must be zero), optionally turning in place.
    Hover {
        /// Duration (s).
        duration_s: f64,
        /// Yaw change while hovering (°).
        #[serde(default)]
        yaw_change_deg: f64,
    },
    /// Fly `turns` full circles at constant turn rate (positive = to the right).
    Circle {
        /// Duration (s).
        duration_s: f64,
        /// Number of circles (may be fractional; sign gives the direction).
        #[serde(default = "one")]
        turns: f64,
    },
    /// One circle to the right, then one to the left: a figure eight.
    FigureEight {
        /// Duration (s).
        duration_s: f64,
    },
}

fn one() -> f64 {
    1.0
}

impl Segment {
    /// The segment's duration (s).
    pub fn duration_s(&self) -> f64 {
        match *self {
            Segment::Static { duration_s }
            | Segment::Straight { duration_s }
            | Segment::Accelerate { duration_s, .. }
            | Segment::Turn { duration_s, .. }
            | Segment::Climb { duration_s, .. }
            | Segment::Hover { duration_s, .. }
            | Segment::Circle { duration_s, .. }
            | Segment::FigureEight { duration_s } => duration_s,
        }
    }
}

/// A scenario file.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name.
    pub name: String,
    /// What it exercises.
    #[serde(default)]
    pub description: String,
    /// How the attitude follows the motion.
    pub vehicle: Vehicle,
    /// IMU sample rate (Hz).
    pub imu_rate_hz: f64,
    /// Start point.
    pub start: Start,
    /// Motion segments, in order.
    #[serde(rename = "segment")]
    pub segments: Vec<Segment>,
    /// How the IMU is installed: its axes against the vehicle's and where it sits; none (the
    /// IMU at the trajectory's point, along its axes) when not given.
    #[serde(default)]
    pub installation: Option<InstallationSpec>,
}

/// A simulated installation as a scenario writes it ([`super::Mount`]).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct InstallationSpec {
    /// The IMU's axes turned from the vehicle's by roll, pitch, yaw (°, 3-2-1).
    pub mounting_deg: [f64; 3],
    /// The IMU's position from the trajectory's point, the vehicle's point that does not slip,
    /// in the vehicle's axes (m, forward-right-down).
    pub imu_from_point_m: [f64; 3],
}

/// Why a scenario cannot be flown.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScenarioError {
    /// A figure is missing, negative or not finite.
    #[error("segment {index} ({kind}): {why}")]
    Segment {
        /// 1-based segment number.
        index: usize,
        /// Segment kind.
        kind: &'static str,
        /// What is wrong.
        why: String,
    },
    /// A start or rate figure is out of range.
    #[error("{0}")]
    Start(String),
}

/// A flyable trajectory: start point, the three smooth channels, and the attitude rule.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// Start position.
    pub start: Geodetic,
    /// Attitude rule.
    pub vehicle: Vehicle,
    /// Horizontal speed V (m/s).
    pub speed: Channel,
    /// Course χ (rad): the yaw of an aircraft or ground vehicle.
    pub course: Channel,
    /// The yaw of a multirotor (rad): the start's, turned by `hover` alone.
    pub yaw: Channel,
    /// Down velocity v_D (m/s).
    pub v_down: Channel,
    /// Length (s).
    pub duration_s: f64,
    /// Where the IMU is on the vehicle.
    pub mount: super::Mount,
}

/// Velocity, acceleration and attitude of the vehicle at one time (no position dependence).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kinematics {
    /// v_eb_n (m/s).
    pub v_eb_n: Vec3,
    /// dv_eb_n/dt (m/s²).
    pub a_eb_n: Vec3,
    /// Yaw, pitch, roll.
    pub euler: Euler,
    /// (ψ̇, θ̇, γ̇) (rad/s).
    pub euler_rates: Vec3,
}

/// The longest smooth ramp at the ends of a circle or climb (s).
const MAX_RAMP_S: f64 = 5.0;
/// A climb needs forward speed for its flight-path pitch to be defined (m/s).
const MIN_CLIMB_SPEED_M_PER_S: f64 = 1.0;

impl Scenario {
    /// Total length (s).
    pub fn duration_s(&self) -> f64 {
        self.segments.iter().map(Segment::duration_s).sum()
    }

    /// Check the figures and build the channels.
    pub fn trajectory(&self) -> Result<Trajectory, ScenarioError> {
        let s = &self.start;
        if !(s.lat_deg.abs() < 89.0 && s.lon_deg.abs() <= 180.0 && s.h_m.is_finite() && s.yaw_deg.is_finite()) {
            return Err(ScenarioError::Start(
                "start: lat_deg must be within ±89°, lon_deg within ±180°, h_m and yaw_deg finite".into(),
            ));
        }
        if !(s.speed_m_per_s.is_finite() && s.speed_m_per_s >= 0.0) {
            return Err(ScenarioError::Start("start: speed_m_per_s must be ≥ 0".into()));
        }
        if !(self.imu_rate_hz.is_finite() && self.imu_rate_hz > 0.0 && self.imu_rate_hz <= 10_000.0) {
            return Err(ScenarioError::Start(format!("imu_rate_hz = {} must be in (0, 10000]", self.imu_rate_hz)));
        }
        let mut speed = Channel::new(s.speed_m_per_s);
        let mut course = Channel::new(s.yaw_deg * units::DEG);
        let mut yaw = Channel::new(s.yaw_deg * units::DEG);
        let v_down = Channel::new(0.0);
        let mut v_down = v_down;
        let mut t = 0.0;
        for (i, seg) in self.segments.iter().enumerate() {
            let index = i + 1;
            let fail = |kind: &'static str, why: String| ScenarioError::Segment { index, kind, why };
            let d = seg.duration_s();
            if !(d.is_finite() && d > 0.0) {
                return Err(fail("segment", format!("duration_s = {d} must be > 0")));
            }
            let (v_now, _) = speed.final_value_and_rate();
            let ramp = (d / 4.0).min(MAX_RAMP_S);
            match *seg {
                Segment::Static { .. } if v_now != 0.0 => {
                    return Err(fail("static", format!("speed is {v_now} m/s; stop first")))
                }
                Segment::Static { .. } | Segment::Straight { .. } => {}
                Segment::Accelerate { to_speed_m_per_s, .. } => {
                    if !(to_speed_m_per_s.is_finite() && to_speed_m_per_s >= 0.0) {
                        return Err(fail("accelerate", "to_speed_m_per_s must be ≥ 0".into()));
                    }
                    speed.value_step(t, d, to_speed_m_per_s - v_now);
                }
                Segment::Turn { heading_change_deg, .. } => {
                    if !heading_change_deg.is_finite() {
                        return Err(fail("turn", "heading_change_deg must be finite".into()));
                    }
                    course.value_step(t, d, heading_change_deg * units::DEG);
                }
                Segment::Hover { yaw_change_deg, .. } => {
                    if v_now != 0.0 {
                        return Err(fail("hover", format!("speed is {v_now} m/s; stop first")));
                    }
                    if !yaw_change_deg.is_finite() {
                        return Err(fail("hover", "yaw_change_deg must be finite".into()));
                    }
                    course.value_step(t, d, yaw_change_deg * units::DEG);
                    yaw.value_step(t, d, yaw_change_deg * units::DEG);
                }
                Segment::Climb { height_change_m, .. } => {
                    if v_now < MIN_CLIMB_SPEED_M_PER_S || !height_change_m.is_finite() {
                        return Err(fail(
                            "climb",
                            format!("needs speed ≥ {MIN_CLIMB_SPEED_M_PER_S} m/s (is {v_now}) and a finite height"),
                        ));
                    }
                    // Down velocity ramps to −c, holds, ramps back: height change c·(d − ramp).
                    let climb_rate = height_change_m / (d - ramp);
                    v_down.value_step(t, ramp, -climb_rate);
                    v_down.value_step(t + d - ramp, ramp, climb_rate);
                }
                Segment::Circle { turns, .. } => {
                    if !turns.is_finite() {
                        return Err(fail("circle", "turns must be finite".into()));
                    }
                    // Turn rate ramps up, holds, ramps down: course change r·(d − ramp).
                    let rate = turns * 2.0 * std::f64::consts::PI / (d - ramp);
                    course.rate_step(t, ramp, rate);
                    course.rate_step(t + d - ramp, ramp, -rate);
                }
                Segment::FigureEight { .. } => {
                    // +1 turn then −1 turn; the reversal takes 2·ramp, centred at d/2.
                    let rate = 2.0 * std::f64::consts::PI / (0.5 * d - ramp);
                    course.rate_step(t, ramp, rate);
                    course.rate_step(t + 0.5 * d - ramp, 2.0 * ramp, -2.0 * rate);
                    course.rate_step(t + d - ramp, ramp, rate);
                }
            }
            t += d;
        }
        Ok(Trajectory {
            start: Geodetic::from_deg(s.lat_deg, s.lon_deg, s.h_m),
            vehicle: self.vehicle,
            speed,
            course,
            yaw,
            v_down,
            duration_s: t,
            mount: self.installation.map_or_else(super::Mount::default, |i| super::Mount {
                q_vb: crate::attitude::Euler::from_deg(i.mounting_deg[2], i.mounting_deg[1], i.mounting_deg[0]).to_q_nb(),
                imu_from_point_v_m: Vec3::from(i.imu_from_point_m),
            }),
        })
    }
}

impl Trajectory {
    /// v_eb_n and its rate (m/s, m/s², NED) at `t_s`, from the speed, course and climb
    /// channels.
    fn velocity(&self, t_s: f64) -> (Vec3, Vec3) {
        let (v, chi, vd) = (self.speed.at(t_s), self.course.at(t_s), self.v_down.at(t_s));
        let (s, c) = chi.value.sin_cos();
        let v_eb_n = Vec3::new(v.value * c, v.value * s, vd.value);
        let a_eb_n = Vec3::new(v.rate * c - v.value * s * chi.rate, v.rate * s + v.value * c * chi.rate, vd.rate);
        (v_eb_n, a_eb_n)
    }

    /// A multirotor's attitude at `t_s`: its yaw channel, tilted so that the thrust (body −z)
    /// lies along the specific force a − g (module docs; g₀ down).
    fn thrust_attitude(&self, t_s: f64) -> Euler {
        let yaw = self.yaw.at(t_s).value;
        let f_n = self.velocity(t_s).1 - Vec3::new(0.0, 0.0, units::G0);
        let z_n = -f_n / f_n.norm();
        let (s, c) = yaw.sin_cos();
        let z_l = Vec3::new(c * z_n.x + s * z_n.y, -s * z_n.x + c * z_n.y, z_n.z);
        Euler { yaw_rad: yaw, pitch_rad: z_l.x.atan2(z_l.z), roll_rad: -z_l.y.clamp(-1.0, 1.0).asin() }
    }

    /// Velocity, acceleration, attitude and attitude rates at time `t_s`.
    pub fn kinematics(&self, t_s: f64) -> Kinematics {
        let (v_eb_n, a_eb_n) = self.velocity(t_s);
        if self.vehicle == Vehicle::Multirotor {
            // The rates by central differences over ±1 ms: the channels are smooth (their
            // error is h² times the third derivative, below 1e-6 rad/s here).
            const H_S: f64 = 1e-3;
            let euler = self.thrust_attitude(t_s);
            let (before, after) = (self.thrust_attitude(t_s - H_S), self.thrust_attitude(t_s + H_S));
            let rate = |a: f64, b: f64| (b - a).sin().atan2((b - a).cos()) / (2.0 * H_S);
            return Kinematics {
                v_eb_n,
                a_eb_n,
                euler,
                euler_rates: Vec3::new(rate(before.yaw_rad, after.yaw_rad), rate(before.pitch_rad, after.pitch_rad), rate(before.roll_rad, after.roll_rad)),
            };
        }
        let v = self.speed.at(t_s);
        let chi = self.course.at(t_s);
        let vd = self.v_down.at(t_s);
        // Pitch along the path: θ = atan2(−v_D, V), θ̇ = (V̇·v_D − V·v̇_D)/(V² + v_D²).
        let speed2 = v.value * v.value + vd.value * vd.value;
        let (pitch, pitch_rate) = if speed2 > 1e-12 {
            ((-vd.value).atan2(v.value), (v.rate * vd.value - v.value * vd.rate) / speed2)
        } else {
            (0.0, 0.0)
        };
        // Coordinated-turn bank: γ = atan(V χ̇ / g₀), γ̇ = (V̇ χ̇ + V χ̈)/g₀ / (1 + (V χ̇/g₀)²).
        let (roll, roll_rate) = match self.vehicle {
            Vehicle::Aircraft => {
                let x = v.value * chi.rate / units::G0;
                (x.atan(), (v.rate * chi.rate + v.value * chi.accel) / units::G0 / (1.0 + x * x))
            }
            Vehicle::Ground | Vehicle::Multirotor => (0.0, 0.0),
        };
        Kinematics {
            v_eb_n,
            a_eb_n,
            euler: Euler { yaw_rad: chi.value, pitch_rad: pitch, roll_rad: roll },
            euler_rates: Vec3::new(chi.rate, pitch_rate, roll_rate),
        }
    }
}
