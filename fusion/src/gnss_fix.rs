//! [`GnssFix`]: one GNSS position (and, when the source has it, velocity) solution, valid at its
//! own time, whatever the source — the type the filter fuses.
//!
//! It lives in gins-fusion because the filter consumes it and the dependency arrow points from
//! gins-gnss to gins-fusion; gins-gnss, which produces fixes, re-exports it.
//!
//! Units and frames: geodetic position on WGS-84 (radians and metres, as everywhere inside
//! gins), velocity in NED (m/s), standard deviations per NED axis (m, m/s). `t_s` is on the
//! navigation time base: GPS seconds of week for receivers and recordings (with the week in
//! `week`), simulation time for the simulator.
//!
//! The reported accuracies are the receiver's own figures (u-blox hAcc/vAcc/sAcc, NMEA GST,
//! RTKLIB sdn/sde/sdu), kept apart from the σ the filter will use, which a source derives
//! from them and documents.

use crate::earth::Geodetic;
use crate::Vec3;

/// Quality of a fix, from worst to best (the order is meaningful: `fix >= FixType::Fix3d`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FixType {
    /// No position.
    None,
    /// Two-dimensional (height assumed).
    Fix2d,
    /// Three-dimensional autonomous.
    Fix3d,
    /// Differential (SBAS, DGNSS).
    Dgnss,
    /// RTK with float ambiguities.
    RtkFloat,
    /// RTK with fixed ambiguities.
    RtkFixed,
}

impl FixType {
    /// Short lower-case name (`none`, `2d`, `3d`, `dgnss`, `float`, `fixed`).
    pub fn name(self) -> &'static str {
        match self {
            FixType::None => "none",
            FixType::Fix2d => "2d",
            FixType::Fix3d => "3d",
            FixType::Dgnss => "dgnss",
            FixType::RtkFloat => "float",
            FixType::RtkFixed => "fixed",
        }
    }
}

/// A velocity solution in NED with its per-axis σ.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Velocity {
    /// v_eb_n (m/s). The down component is 0 when `has_down` is false.
    pub v_eb_n_m_per_s: Vec3,
    /// σ per NED axis (m/s).
    pub sigma_n_m_per_s: Vec3,
    /// Whether the down component was measured (NMEA gives only speed and course).
    pub has_down: bool,
}

/// The receiver's own accuracy figures, as it reported them.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct ReportedAccuracy {
    /// Horizontal position accuracy (m).
    pub horizontal_m: Option<f64>,
    /// Vertical position accuracy (m).
    pub vertical_m: Option<f64>,
    /// Speed accuracy (m/s).
    pub speed_m_per_s: Option<f64>,
    /// Horizontal dilution of precision.
    pub hdop: Option<f64>,
}

/// One GNSS fix.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GnssFix {
    /// Time of validity (s): GPS seconds of week, or simulation time.
    pub t_s: f64,
    /// GPS week, when known.
    pub week: Option<u32>,
    /// Position (WGS-84).
    pub position: Geodetic,
    /// Position σ per NED axis (m).
    pub sigma_pos_n_m: Vec3,
    /// Velocity, when the source has it.
    pub velocity: Option<Velocity>,
    /// Fix quality.
    pub fix: FixType,
    /// Satellites used, when reported.
    pub satellites: Option<u8>,
    /// Geoid height N of the receiver's model (m), when reported: MSL height = h − N.
    #[serde(default)]
    pub geoid_height_m: Option<f64>,
    /// What `position.h_m` is measured from.
    #[serde(default)]
    pub height_datum: HeightDatum,
    /// The receiver's own accuracy figures.
    pub reported: ReportedAccuracy,
}

/// The surface a height is measured from.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HeightDatum {
    /// The WGS-84 ellipsoid (what the navigation equations use).
    #[default]
    Ellipsoid,
    /// Mean sea level (the geoid): a source that gave no ellipsoidal height and no geoid
    /// separation. Off the ellipsoid by the geoid height (tens of metres), nearly constant
    /// over a mission, so fusion is unaffected; the published height is then MSL.
    MeanSeaLevel,
}

/// Why a decoded fix is not usable.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum FixError {
    /// The receiver reported no position.
    #[error("no fix")]
    NoFix,
    /// A value was NaN or infinite.
    #[error("non-finite {0}")]
    NonFinite(&'static str),
    /// Latitude outside ±90°.
    #[error("latitude {0}° outside ±90°")]
    Latitude(f64),
    /// Longitude outside ±180°.
    #[error("longitude {0}° outside ±180°")]
    Longitude(f64),
    /// Height outside −1 km … 100 km.
    #[error("height {0} m outside -1000…100000 m")]
    Height(f64),
    /// A standard deviation was negative (or zero where it must be positive).
    #[error("{0} must be positive")]
    Sigma(&'static str),
    /// Velocity beyond 1 km/s (no vehicle gins serves moves that fast).
    #[error("speed {0} m/s beyond 1000 m/s")]
    Speed(f64),
}

/// Heights outside this range are taken as garbage (m).
const HEIGHT_RANGE_M: (f64, f64) = (-1000.0, 100_000.0);
/// Speeds above this are taken as garbage (m/s).
const MAX_SPEED_M_PER_S: f64 = 1000.0;

impl GnssFix {
    /// A plausible RTK-fixed fix with velocity (the recorded drive's start), for examples and
    /// tests.
    pub fn example() -> Self {
        GnssFix {
            t_s: 243_300.0,
            week: Some(2374),
            position: Geodetic::from_deg(40.0966, -105.1474, 1601.4),
            sigma_pos_n_m: Vec3::new(0.01, 0.01, 0.02),
            velocity: Some(Velocity {
                v_eb_n_m_per_s: Vec3::new(1.0, 2.0, 0.0),
                sigma_n_m_per_s: Vec3::new(0.05, 0.05, 0.05),
                has_down: true,
            }),
            fix: FixType::RtkFixed,
            satellites: Some(21),
            geoid_height_m: None,
            height_datum: crate::gnss_fix::HeightDatum::Ellipsoid,
            reported: ReportedAccuracy::default(),
        }
    }

    /// Check that the fix is physically meaningful: a position exists, every number is finite,
    /// angles and height in range, σ positive.
    pub fn validate(&self) -> Result<(), FixError> {
        if self.fix == FixType::None {
            return Err(FixError::NoFix);
        }
        let p = &self.position;
        for (name, v) in [("time", self.t_s), ("latitude", p.lat_rad), ("longitude", p.lon_rad), ("height", p.h_m)] {
            if !v.is_finite() {
                return Err(FixError::NonFinite(name));
            }
        }
        let (lat_deg, lon_deg) = (p.lat_rad.to_degrees(), p.lon_rad.to_degrees());
        if lat_deg.abs() > 90.0 {
            return Err(FixError::Latitude(lat_deg));
        }
        if lon_deg.abs() > 180.0 {
            return Err(FixError::Longitude(lon_deg));
        }
        if !(HEIGHT_RANGE_M.0..=HEIGHT_RANGE_M.1).contains(&p.h_m) {
            return Err(FixError::Height(p.h_m));
        }
        if !self.sigma_pos_n_m.iter().all(|s| s.is_finite() && *s > 0.0) {
            return Err(FixError::Sigma("position sigma"));
        }
        if let Some(v) = &self.velocity {
            if !v.v_eb_n_m_per_s.iter().all(|x| x.is_finite()) {
                return Err(FixError::NonFinite("velocity"));
            }
            if !v.sigma_n_m_per_s.iter().all(|s| s.is_finite() && *s > 0.0) {
                return Err(FixError::Sigma("velocity sigma"));
            }
            let speed = v.v_eb_n_m_per_s.norm();
            if speed > MAX_SPEED_M_PER_S {
                return Err(FixError::Speed(speed));
            }
        }
        Ok(())
    }

    /// Horizontal position σ (m): the root-sum-square of north and east.
    pub fn sigma_horizontal_m(&self) -> f64 {
        self.sigma_pos_n_m.xy().norm()
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    pub(crate) fn sample_fix() -> GnssFix {
        GnssFix::example()
    }

    #[test]
    fn absurd_values_are_refused_with_a_reason() {
        assert_eq!(sample_fix().validate(), Ok(()));
        let mut f = sample_fix();
        f.position.lat_rad = 200f64.to_radians();
        assert!(matches!(f.validate(), Err(FixError::Latitude(_))));
        let mut f = sample_fix();
        f.sigma_pos_n_m.x = -1.0;
        assert_eq!(f.validate(), Err(FixError::Sigma("position sigma")));
        let mut f = sample_fix();
        f.position.h_m = f64::NAN;
        assert_eq!(f.validate(), Err(FixError::NonFinite("height")));
        let mut f = sample_fix();
        f.fix = FixType::None;
        assert_eq!(f.validate(), Err(FixError::NoFix));
        let mut f = sample_fix();
        f.velocity.as_mut().unwrap().v_eb_n_m_per_s.x = 5000.0;
        assert!(matches!(f.validate(), Err(FixError::Speed(_))));
    }

    #[test]
    fn fix_types_are_ordered_by_quality() {
        assert!(FixType::RtkFixed > FixType::RtkFloat && FixType::RtkFloat > FixType::Fix3d);
        assert!(FixType::Fix2d < FixType::Fix3d);
    }
}
