//! The simulator: scenario → truth trajectory → exact IMU increments → (optionally) a catalog
//! sensor's errors.
//!
//! **Exact increments (inverse strapdown).** For each sample interval [t_{k−1}, t_k] the
//! generator integrates the continuous truth: the position ODE (Groves 2013 eq. 2.111) by
//! classical Runge–Kutta, and Δθ = ∫ω_ib_b dt, Δv = ∫f_ib_b dt by two-point Gauss–Legendre
//! quadrature (exact to degree 3; error O(dt⁵) per interval) with the position at the nodes
//! from cubic Hermite interpolation. The continuous rates come from the inverse of the
//! mechanization equations with the same Earth model the solver uses ([`body_rates`]):
//!
//! ```text
//! ω_ib_b = ω_nb_b(ψ̇, θ̇, γ̇) + c_bn (ω_ie_n + ω_en_n)
//! f_ib_b = c_bn (v̇_eb_n − g_n + (2ω_ie_n + ω_en_n) × v_eb_n)       (Groves 2013 eq. 5.54)
//! ```
//!
//! The increments are thus the true sensor integrals, not increments tuned to make one
//! particular algorithm exact: the strapdown's own truncation error shows, which is what the
//! convergence-order test measures. Sensor errors are added by
//! [`crate::imu::model::ImuErrorModel`].
//!
//! **The installation ([`Mount`]).** The trajectory is the vehicle's: a ground vehicle's is its
//! point that does not slip sideways (the rear axle's middle), its axes the vehicle's. An IMU
//! at l from that point, its axes turned by c_vb, senses (Groves 2013 eq. 2.150 for a point on
//! a rotating body; ω = ω_iv, α = ω̇_iv, the Earth's share of α neglected, below 1e-8 rad/s²)
//!
//! ```text
//! ω_ib_b = c_bv ω_iv_v,   f_ib_b = c_bv (f_v + α × l + ω × (ω × l))
//! r_imu = r + c_nv l,   v_imu = v + c_nv (ω_ev_v × l),   c_nb = c_nv c_vb
//! ```
//!
//! with α by central differences of the Euler-rate formula over ±0.1 ms (exact to 1e-8 on
//! the scenarios' smooth channels).

pub mod channel;
pub mod scenario;

pub use scenario::{Kinematics, Scenario, ScenarioError, Segment, Trajectory, Vehicle};

use crate::earth::{Geodetic, LocalEarth};
use crate::imu::ImuSample;
use crate::strapdown::NavState;
use crate::{Quat, Vec3};

/// Body angular rate of b relative to n from 3-2-1 Euler angles and their rates:
/// p = γ̇ − ψ̇ sin θ, q = θ̇ cos γ + ψ̇ sin γ cos θ, r = −θ̇ sin γ + ψ̇ cos γ cos θ.
/// Titterton & Weston 2004 eq. 3.52 (inverted); Groves 2013 eq. 2.58.
pub fn omega_nb_b(k: &Kinematics) -> Vec3 {
    let (st, ct) = k.euler.pitch_rad.sin_cos();
    let (sr, cr) = k.euler.roll_rad.sin_cos();
    let (dpsi, dtheta, dgamma) = (k.euler_rates.x, k.euler_rates.y, k.euler_rates.z);
    Vec3::new(dgamma - dpsi * st, dtheta * cr + dpsi * sr * ct, -dtheta * sr + dpsi * cr * ct)
}

/// The ideal gyro and accelerometer outputs (ω_ib_b rad/s, f_ib_b m/s²) of a vehicle with these
/// kinematics at this position (module docs).
pub fn body_rates(k: &Kinematics, position: &Geodetic) -> (Vec3, Vec3) {
    body_rates_in(k, &LocalEarth::at(position.lat_rad, position.h_m))
}

/// [`body_rates`] with the Earth model already evaluated at the position.
pub fn body_rates_in(k: &Kinematics, earth: &LocalEarth) -> (Vec3, Vec3) {
    let c_bn = k.euler.to_c_nb().transpose();
    let omega_ie_n = earth.omega_ie_n();
    let omega_en_n = earth.omega_en_n(&k.v_eb_n);
    let omega_ib_b = omega_nb_b(k) + c_bn * (omega_ie_n + omega_en_n);
    let f_n = k.a_eb_n - earth.g_n + (2.0 * omega_ie_n + omega_en_n).cross(&k.v_eb_n);
    (omega_ib_b, c_bn * f_n)
}

/// One truth epoch: the state at the end of a sample interval and that interval's exact IMU
/// increments.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthSample {
    /// The true navigation state at `imu.t_s`.
    pub state: NavState,
    /// The exact increments over the interval ending at `imu.t_s`.
    pub imu: ImuSample,
}

fn as_vec(p: &Geodetic) -> Vec3 {
    Vec3::new(p.lat_rad, p.lon_rad, p.h_m)
}

fn as_geodetic(v: &Vec3) -> Geodetic {
    Geodetic { lat_rad: v.x, lon_rad: v.y, h_m: v.z }
}

/// The Earth model at `y` = (lat, lon, h), moved from `base` (evaluated at `base_lat`) by the
/// small latitude change, which spares the trigonometry (exact to rounding; see
/// [`LocalEarth::shifted`]).
fn earth_near(base: &LocalEarth, base_lat: f64, y: &Vec3) -> LocalEarth {
    base.shifted(y.x - base_lat, y.z)
}

/// How the IMU is installed in the simulated vehicle (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mount {
    /// The IMU's axes in the vehicle's: c_vb.
    pub q_vb: Quat,
    /// The IMU from the trajectory's point, vehicle axes (m).
    pub imu_from_point_v_m: Vec3,
}

impl Default for Mount {
    fn default() -> Self {
        Self { q_vb: Quat::identity(), imu_from_point_v_m: Vec3::zeros() }
    }
}

impl Mount {
    /// The IMU's truth from the vehicle point's `state` (kinematics `k`, Earth model `earth`).
    fn imu_state(&self, state: NavState, k: &Kinematics, earth: &LocalEarth) -> NavState {
        if *self == Mount::default() {
            return state;
        }
        let c_nv = state.q_nb;
        let l = self.imu_from_point_v_m;
        let omega_ev_v = omega_nb_b(k) + c_nv.inverse_transform_vector(&earth.omega_en_n(&state.v_eb_n));
        NavState {
            t_s: state.t_s,
            position: crate::earth::displaced(&state.position, &c_nv.transform_vector(&l)),
            v_eb_n: state.v_eb_n + c_nv.transform_vector(&omega_ev_v.cross(&l)),
            q_nb: c_nv * self.q_vb,
        }
    }

    /// The IMU's rates from the vehicle point's (ω_iv_v, f_v) at time `t_s` (module docs).
    fn imu_rates(&self, traj: &Trajectory, t_s: f64, (omega_v, f_v): (Vec3, Vec3)) -> (Vec3, Vec3) {
        if *self == Mount::default() {
            return (omega_v, f_v);
        }
        const H: f64 = 1e-4;
        let alpha = (omega_nb_b(&traj.kinematics(t_s + H)) - omega_nb_b(&traj.kinematics(t_s - H))) / (2.0 * H);
        let l = self.imu_from_point_v_m;
        let f = f_v + alpha.cross(&l) + omega_v.cross(&omega_v.cross(&l));
        (self.q_vb.inverse_transform_vector(&omega_v), self.q_vb.inverse_transform_vector(&f))
    }
}

/// Iterator over truth epochs of a trajectory at a fixed sample interval: the IMU's, as the
/// trajectory's [`Mount`] installs it.
#[derive(Debug, Clone)]
pub struct TruthGenerator<'a> {
    trajectory: &'a Trajectory,
    dt_s: f64,
    k: u64,
    n: u64,
    position: Vec3,
    position_rates: Vec3,
}

/// Gauss–Legendre two-point nodes on [0, 1].
const GL2_NODES: [f64; 2] = [0.5 - 0.288_675_134_594_812_9, 0.5 + 0.288_675_134_594_812_9];

impl<'a> TruthGenerator<'a> {
    /// Epochs every `dt_s` from `dt_s` to the trajectory's end.
    pub fn new(trajectory: &'a Trajectory, dt_s: f64) -> Self {
        let position = as_vec(&trajectory.start);
        let v0 = trajectory.kinematics(0.0).v_eb_n;
        Self {
            trajectory,
            dt_s,
            k: 0,
            n: (trajectory.duration_s / dt_s + 1e-9).floor() as u64,
            position,
            position_rates: LocalEarth::at(position.x, position.z).position_rates(&v0),
        }
    }

    /// The IMU's true state at t = 0.
    pub fn initial_state(&self) -> NavState {
        let k = self.trajectory.kinematics(0.0);
        let point = NavState { t_s: 0.0, position: self.trajectory.start, v_eb_n: k.v_eb_n, q_nb: k.euler.to_q_nb() };
        let p = &self.trajectory.start;
        self.trajectory.mount.imu_state(point, &k, &LocalEarth::at(p.lat_rad, p.h_m))
    }

    /// Number of epochs the iterator yields in all.
    pub fn len(&self) -> u64 {
        self.n
    }

    /// Whether the trajectory is shorter than one sample.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }
}

impl Iterator for TruthGenerator<'_> {
    type Item = TruthSample;

    fn next(&mut self) -> Option<TruthSample> {
        if self.k >= self.n {
            return None;
        }
        let dt = self.dt_s;
        let t0 = self.k as f64 * dt;
        let t1 = (self.k + 1) as f64 * dt;
        let traj = self.trajectory;

        // Position: classical RK4 over the interval, velocity from the channels.
        let y0 = self.position;
        let e0 = LocalEarth::at(y0.x, y0.z);
        let rates = |y: &Vec3, v: &Vec3| earth_near(&e0, y0.x, y).position_rates(v);
        let k1 = self.position_rates;
        let v_mid = traj.kinematics(t0 + 0.5 * dt).v_eb_n;
        let k2 = rates(&(y0 + 0.5 * dt * k1), &v_mid);
        let k3 = rates(&(y0 + 0.5 * dt * k2), &v_mid);
        let kin1 = traj.kinematics(t1);
        let k4 = rates(&(y0 + dt * k3), &kin1.v_eb_n);
        let y1 = y0 + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
        let rates1 = rates(&y1, &kin1.v_eb_n);

        // Increments: Gauss–Legendre on the interval, positions by cubic Hermite.
        let mut dtheta = Vec3::zeros();
        let mut dv = Vec3::zeros();
        for u in GL2_NODES {
            let (h00, h10, h01, h11) =
                (2.0 * u * u * u - 3.0 * u * u + 1.0, u * u * u - 2.0 * u * u + u, -2.0 * u * u * u + 3.0 * u * u, u * u * u - u * u);
            let y = h00 * y0 + h10 * dt * k1 + h01 * y1 + h11 * dt * rates1;
            let t = t0 + u * dt;
            let (omega_ib_b, f_ib_b) = traj.mount.imu_rates(traj, t, body_rates_in(&traj.kinematics(t), &earth_near(&e0, y0.x, &y)));
            dtheta += 0.5 * dt * omega_ib_b;
            dv += 0.5 * dt * f_ib_b;
        }

        self.k += 1;
        self.position = y1;
        self.position_rates = rates1;
        let point = NavState { t_s: t1, position: as_geodetic(&y1), v_eb_n: kin1.v_eb_n, q_nb: kin1.euler.to_q_nb() };
        Some(TruthSample {
            state: traj.mount.imu_state(point, &kin1, &earth_near(&e0, y0.x, &y1)),
            imu: ImuSample { t_s: t1, dt_s: dt, dtheta_b_rad: dtheta, dv_b_m_per_s: dv },
        })
    }
}

/// Attitude difference between two quaternions as a rotation angle (rad).
pub fn attitude_error_rad(estimate: &Quat, truth: &Quat) -> f64 {
    crate::attitude::log_rotation_vector(&(truth.inverse() * estimate)).norm()
}

/// The two random streams of one seeded run (the sensor's and the receiver's, or two sensors'):
/// 2s + 1 and 2s + 2, distinct for every seed, so that no two runs, and no two streams of one
/// run, share a sequence. `gins sim`, the daemon's simulated source and `gins spin` draw theirs
/// here, so the daemon reproduces `gins sim`'s run of the same seed.
pub fn run_seeds(seed: u64) -> [u64; 2] {
    [seed.wrapping_mul(2).wrapping_add(1), seed.wrapping_mul(2).wrapping_add(2)]
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::attitude::log_rotation_vector;

    const SCENARIO: &str = r#"
        name = "t"
        vehicle = "aircraft"
        imu_rate_hz = 100
        start = { lat_deg = 45.0, lon_deg = 10.0, h_m = 100.0, yaw_deg = 20.0, speed_m_per_s = 20.0 }
        [[segment]]
        kind = "climb"
        duration_s = 20
        height_change_m = 80
        [[segment]]
        kind = "turn"
        duration_s = 10
        heading_change_deg = 90
        [[segment]]
        kind = "accelerate"
        duration_s = 5
        to_speed_m_per_s = 30
    "#;

    /// Body rates from the Euler-rate formula agree with the numerical derivative of the
    /// attitude itself (an independent check of the 3-2-1 kinematics), and the climb lands
    /// where the segment said.
    #[test]
    fn body_rate_matches_the_derivative_of_the_attitude() {
        let s: Scenario = toml::from_str(SCENARIO).unwrap();
        let traj = s.trajectory().unwrap();
        let h = 1e-4;
        for i in 1..70 {
            let t = i as f64 * 0.5;
            let k = traj.kinematics(t);
            let q0 = traj.kinematics(t - h).euler.to_q_nb();
            let q1 = traj.kinematics(t + h).euler.to_q_nb();
            let numeric = log_rotation_vector(&(q0.inverse() * q1)) / (2.0 * h);
            assert!((numeric - omega_nb_b(&k)).norm() < 1e-6, "t = {t}: {numeric:?} vs {:?}", omega_nb_b(&k));
            let dv = (traj.kinematics(t + h).v_eb_n - traj.kinematics(t - h).v_eb_n) / (2.0 * h);
            assert!((dv - k.a_eb_n).norm() < 1e-6, "t = {t}");
        }
        let truth: Vec<_> = TruthGenerator::new(&traj, 0.01).collect();
        assert_eq!(truth.len(), 3500);
        let climbed = truth[1999].state.position.h_m - 100.0;
        assert!((climbed - 80.0).abs() < 1e-6, "climbed {climbed}");
    }

    /// A multirotor: the specific force lies along the body's −z axis (the thrust) through
    /// every manoeuvre, the yaw holds while the course turns, and the body rates are the
    /// attitude's derivative.
    #[test]
    fn a_multirotor_flies_sideways_along_its_thrust() {
        let s: Scenario = toml::from_str(include_str!("../../../config/scenarios/multirotor-inspection.toml")).unwrap();
        let traj = s.trajectory().unwrap();
        let (h, mut sideways) = (1e-4, 0);
        for i in 1..580 {
            let t = i as f64 * 0.5;
            let k = traj.kinematics(t);
            let f_b = k.euler.to_c_nb().transpose() * (k.a_eb_n - Vec3::new(0.0, 0.0, crate::units::G0));
            assert!(f_b.xy().norm() < 1e-9 * f_b.norm(), "t = {t}: f_b {f_b:?}");
            let q0 = traj.kinematics(t - h).euler.to_q_nb();
            let q1 = traj.kinematics(t + h).euler.to_q_nb();
            let numeric = log_rotation_vector(&(q0.inverse() * q1)) / (2.0 * h);
            assert!((numeric - omega_nb_b(&k)).norm() < 1e-5, "t = {t}: {numeric:?} vs {:?}", omega_nb_b(&k));
            let course = k.v_eb_n.y.atan2(k.v_eb_n.x);
            if k.v_eb_n.xy().norm() > 1.0 && (course - k.euler.yaw_rad).sin().abs() > 0.9 {
                sideways += 1;
            }
        }
        // The nose north until the hover at 154–164 s turns it east.
        assert!(traj.kinematics(100.0).euler.yaw_rad.abs() < 1e-12);
        assert!((traj.kinematics(170.0).euler.yaw_rad - std::f64::consts::FRAC_PI_2).abs() < 1e-9);
        assert!(sideways > 100, "{sideways} half-seconds flown sideways");
    }

    #[test]
    fn bad_segments_are_refused_with_their_number() {
        let bad = SCENARIO.replace("duration_s = 10", "duration_s = -1");
        let s: Scenario = toml::from_str(&bad).unwrap();
        assert!(matches!(s.trajectory(), Err(ScenarioError::Segment { index: 2, .. })));
        let moving_static = SCENARIO.replace("kind = \"climb\"\n        duration_s = 20\n        height_change_m = 80", "kind = \"static\"\n        duration_s = 20");
        let s: Scenario = toml::from_str(&moving_static).unwrap();
        assert!(matches!(s.trajectory(), Err(ScenarioError::Segment { index: 1, kind: "static", .. })));
        let unknown_key = SCENARIO.replace("height_change_m", "height_m");
        assert!(toml::from_str::<Scenario>(&unknown_key).is_err());
    }

    #[test]
    fn shipped_scenarios_are_valid() {
        for text in [
            include_str!("../../../config/scenarios/uav-survey.toml"),
            include_str!("../../../config/scenarios/ground-drive.toml"),
            include_str!("../../../config/scenarios/multirotor-inspection.toml"),
        ] {
            let s: Scenario = toml::from_str(text).unwrap();
            let traj = s.trajectory().unwrap();
            let end = TruthGenerator::new(&traj, 1.0 / s.imu_rate_hz).last().unwrap();
            // Both end at rest.
            assert!(end.state.v_eb_n.norm() < 1e-9, "{}: ends moving", s.name);
        }
    }
}
