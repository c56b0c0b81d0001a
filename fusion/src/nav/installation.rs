//! The installation: what a user measures badly or not at all, estimated by the filter with an
//! honest prior ([`crate::eskf::state::Installation`] for the states) — the receiver's slow
//! position wander, the IMU's mounting in the vehicle, the point of the vehicle that does not
//! slip sideways, and the GNSS time tag.
//!
//! **The receiver's wander.** A single-point, SBAS or DGNSS receiver errs by a metre or so that
//! changes over about a minute (ionosphere, ephemeris and multipath residuals); fused at 5–10 Hz
//! as independent fixes, that metre would average into a σ of decimetres. Its slow part is a
//! first-order Gauss–Markov state per NED axis whose σ and correlation time come from the fix
//! type ([`GnssErrorModel::for_fix`]), or from the user for their receiver. The receiver's own
//! accuracy figure (u-blox hAcc, NMEA GST, RTKLIB sdn) is its estimate of its whole error, most
//! of it the epoch-to-epoch noise a formal σ describes: the wander takes at most half of it
//! (a quarter of its variance; a receiver that reports less than the class figure is not
//! believed to err more than it says), and what the wander leaves is the white part, at least
//! √¾ of it. On the recorded walk's RTK-float fixes a wander of up to √¾ of their σ left the
//! white part too small: 41 of 463 fixes failed the gate.
//!
//! **Observability.** The wander is told apart from the inertial error by its correlation time
//! against the IMU's error growth; the mounting's pitch and yaw by the constraint at speed (the
//! lateral and vertical velocity a misaligned IMU sees is V·δ), its roll not at all (it stays at
//! its prior, harmless: the constraint does not see it); the constraint's point by turns (ω × l);
//! the time tag by acceleration and turns, where p(t − τ) ≈ p(t) − v τ differs from a constant
//! offset. Where the motion does not observe them, they keep their prior σ and the solution's σ
//! carries it.

use crate::eskf::state::{Nominal, DT, GB, MDY, MNT, N, NHL};
use crate::gnss_fix::FixType;
use crate::Vec3;

/// The body's motion on a car's wheels, σ (rad) and correlation time (s) of its Gauss–Markov
/// model: 1° and 2 s. A car's body pitches and rolls on its suspension by 1–2° at 0.3–0.5 g
/// of braking or cornering, and its rear axle slips sideways by under a degree in ordinary
/// driving (Rajamani, *Vehicle Dynamics and Control*, 2nd ed. 2012, ch. 2–3; Gillespie,
/// *Fundamentals of Vehicle Dynamics*, 1992, ch. 6–7); it lasts as long as the manoeuvre, a
/// few seconds. At speed V it moves the constrained velocity by V·μ_d, which no white noise at
/// the constraint's rate can stand for.
pub const VEHICLE_MOTION: (f64, f64) = (std::f64::consts::PI / 180.0, 2.0);

/// The GNSS position error's slow part: a first-order Gauss–Markov process.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GnssErrorModel {
    /// Stationary σ per horizontal axis (m).
    pub sigma_m: f64,
    /// Stationary σ vertically (m); twice the horizontal when not given (the geometry of a
    /// sky seen from below: VDOP ≈ 2 HDOP, Groves 2013 §9.4.3).
    #[serde(default)]
    pub vertical_sigma_m: Option<f64>,
    /// Correlation time (s).
    pub correlation_s: f64,
}

impl GnssErrorModel {
    /// The class figures per fix type:
    ///
    /// | fix | σ horizontal | τ | why |
    /// |---|---|---|---|
    /// | 2D, 3D (single point) | 1 m | 60 s | a single-frequency receiver's horizontal error autocorrelation bends at about a minute (D. L. Wilson's 20-day Garmin 12XL test; Soundy et al., Sensors 20(21) 6050, 2020: a first-order Gauss–Markov fits L1 receivers better than white noise), with a metre of the few metres' total |
    /// | DGNSS (SBAS, DGPS) | 0.5 m | 60 s | the corrections remove the common ionosphere and ephemeris part; the receiver's own multipath remains, on the same time scale |
    /// | RTK float | 0.2 m | 30 s | the float ambiguities' error, until they fix |
    /// | RTK fixed | 0.01 m | 10 s | carrier-phase multipath, centimetres over seconds |
    pub fn for_fix(fix: FixType) -> Self {
        let (sigma_m, correlation_s) = match fix {
            FixType::None | FixType::Fix2d | FixType::Fix3d => (1.0, 60.0),
            FixType::Dgnss => (0.5, 60.0),
            FixType::RtkFloat => (0.2, 30.0),
            FixType::RtkFixed => (0.01, 10.0),
        };
        Self { sigma_m, vertical_sigma_m: None, correlation_s }
    }

    /// σ per NED axis (m).
    pub fn sigma_n_m(&self) -> Vec3 {
        Vec3::new(self.sigma_m, self.sigma_m, self.vertical_sigma_m.unwrap_or(2.0 * self.sigma_m))
    }

    /// The wander's σ per NED axis for a receiver that reports `reported_n_m` (module docs):
    /// the model's, at most half the reported.
    pub fn wander_sigma_n_m(&self, reported_n_m: &Vec3) -> Vec3 {
        self.sigma_n_m().zip_map(reported_n_m, |w, r| w.min(0.5 * r))
    }
}

/// The white part of a fix's σ per NED axis (module docs): √(σ² − σ_wander²), at least √¾ σ.
pub fn white_sigma_n_m(reported_n_m: &Vec3, wander_n_m: &Vec3) -> Vec3 {
    reported_n_m.zip_map(wander_n_m, |r, w| (r * r - w * w).max(0.75 * r * r).sqrt())
}

/// What the navigator is told of the installation, and how well.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InstallationConfig {
    /// The receiver's wander for every fix type, instead of the class figures
    /// ([`GnssErrorModel::for_fix`]).
    pub gnss_error: Option<GnssErrorModel>,
    /// σ of the GNSS time tag's error (s): the prior of [`DT`].
    pub gnss_time_offset_sigma_s: f64,
    /// σ of the IMU-to-vehicle mounting angles (rad, each axis): the prior of [`MNT`].
    pub mounting_sigma_rad: f64,
    /// The point of the vehicle that does not slip, from the IMU in the body frame (m), when
    /// measured.
    pub nhc_point_b_m: Option<Vec3>,
    /// σ of that point per axis (m): a tape measure's when given, the cabin's size when not.
    pub nhc_point_sigma_m: f64,
}

impl InstallationConfig {
    /// The defaults: the time tag within 0.2 s (receivers' tags run 50–200 ms late from serial
    /// or USB latency and the fix's computation), the mounting to 3° (a bracket bolted in by
    /// eye), the constraint's point unknown, 1.5 m per axis (an IMU anywhere in a car's cabin,
    /// whose rear axle is 1–3 m behind its middle).
    pub const DEFAULT: Self = Self { gnss_error: None, gnss_time_offset_sigma_s: 0.2, mounting_sigma_rad: 3.0 * std::f64::consts::PI / 180.0, nhc_point_b_m: None, nhc_point_sigma_m: 1.5 };

    /// The σ of a measured point (m): a tape measure's, to a decimetre.
    pub const MEASURED_POINT_SIGMA_M: f64 = 0.1;

    /// The wander of fixes of type `fix`: the user's model, or the class figures.
    pub fn gnss_error(&self, fix: FixType) -> GnssErrorModel {
        self.gnss_error.unwrap_or_else(|| GnssErrorModel::for_fix(fix))
    }

    /// The installation's nominal start: the point as given, the rest zero.
    pub fn nominal(&self, nominal: &mut Nominal) {
        nominal.installation.nhc_point_b_m = self.nhc_point_b_m.unwrap_or_else(Vec3::zeros);
    }

    /// The installation's prior variances on the diagonal `p0` (the wander's is set by the
    /// first fused fix's type: [`crate::eskf::ErrorStateFilter::set_gnss_wander`]); the body's
    /// motion on its wheels at its stationary σ `motion_sigma_rad`.
    pub fn prior(&self, p0: &mut [f64; N], motion_sigma_rad: f64) {
        for i in MDY {
            p0[i] = motion_sigma_rad.powi(2);
        }
        for i in MNT {
            p0[i] = self.mounting_sigma_rad.powi(2);
        }
        for i in NHL {
            p0[i] = self.nhc_point_sigma_m.powi(2);
        }
        p0[DT.start] = self.gnss_time_offset_sigma_s.powi(2);
        for i in GB {
            p0[i] = 0.0;
        }
    }
}

/// The installation as estimated, with σ, for the replay report and the daemon's status.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct InstallationEstimate {
    /// The vehicle's axes against the body's as roll, pitch, yaw (°) and their σ.
    pub mounting_deg: [f64; 3],
    pub mounting_sigma_deg: [f64; 3],
    /// The constraint's point from the IMU, body frame (m), and its σ.
    pub nhc_point_b_m: [f64; 3],
    pub nhc_point_sigma_m: [f64; 3],
    /// The GNSS time tag's error τ (s; a fix stamped t is valid at t − τ) and its σ.
    pub gnss_time_offset_s: f64,
    pub gnss_time_offset_sigma_s: f64,
    /// The receiver's wander now, NED (m), and its σ.
    pub gnss_wander_n_m: [f64; 3],
    pub gnss_wander_sigma_n_m: [f64; 3],
}

impl InstallationEstimate {
    /// From a running filter.
    pub fn of(filter: &crate::eskf::ErrorStateFilter) -> Self {
        let i = filter.nominal().installation;
        let e = crate::attitude::Euler::from_q_nb(&i.q_bv);
        let sigmas = |b: std::ops::Range<usize>, k: f64| [0, 1, 2].map(|j| filter.sigma(b.start + j) * k);
        Self {
            mounting_deg: [e.roll_rad, e.pitch_rad, e.yaw_rad].map(f64::to_degrees),
            mounting_sigma_deg: sigmas(MNT, 180.0 / std::f64::consts::PI),
            nhc_point_b_m: i.nhc_point_b_m.into(),
            nhc_point_sigma_m: sigmas(NHL, 1.0),
            gnss_time_offset_s: i.gnss_time_offset_s,
            gnss_time_offset_sigma_s: filter.sigma(DT.start),
            gnss_wander_n_m: i.gnss_bias_n_m.into(),
            gnss_wander_sigma_n_m: sigmas(GB, 1.0),
        }
    }
}
