//! # gins-fusion — the navigation math of gins
//!
//! Pure computation: no I/O, no async, no files. The navigation core — what the daemon, the
//! replay and the simulator run — lives here; the paper's reproductions build on it in
//! `gins-paper`, and the root package wires both to the outside world.
//!
//! ## Conventions (the one place they are written down)
//!
//! **Frames.**
//! - `i` inertial, `e` Earth-centred Earth-fixed (WGS-84), `n` navigation frame = local-level
//!   North-East-Down at the body's position, `b` body frame = Forward-Right-Down.
//!
//! **Names carry frames.** `c_nb` is the direction-cosine matrix that rotates a b-vector into n
//! (`v_n = c_nb * v_b`); `q_nb` is the same rotation as a quaternion. A kinematic vector is named
//! `<quantity>_<from><to>_<resolved-in>`: `omega_ib_b` is the angular rate of b relative to i,
//! resolved in b; `v_eb_n` is the velocity of b relative to e resolved in n; `f_ib_b` is the
//! specific force. Adjacent subscripts cancel: `c_nb * c_be = c_ne`.
//!
//! **Quaternions** are Hamilton (`i·j = k`), scalar first when written out, and active:
//! `v_n = q_nb ⊗ v_b ⊗ q_nb*`. nalgebra's `UnitQuaternion` follows the same convention.
//!
//! **Euler angles** are the paper's yaw ψ, pitch θ, roll γ, in the aerospace 3-2-1 order:
//! `c_nb = R_z(ψ) · R_y(θ) · R_x(γ)` (Groves 2013, eq. 2.22 transposed; Titterton & Weston
//! 2004, §3.6.3). See [`attitude`] for the behaviour at θ = ±90°.
//!
//! **Units** are SI inside (m, s, rad, m/s, m/s², rad/s). Latitude and longitude are radians,
//! height is ellipsoidal (m). Configuration files use datasheet units (°/h, °/√h, µg, ppm, …)
//! with the unit in the key; they are converted once, at load, with the constants in [`units`].
//!
//! **IMU data** inside the solver are increments over the sample interval — Δθ (rad) and Δv
//! (m/s), the integrals of `omega_ib_b` and `f_ib_b` — with the time of validity at the end of
//! the interval ([`imu::ImuSample`]). Rate-type inputs are converted at the source.
//!
//! **Time** is `f64` seconds on one monotonic navigation time base (GPS time of week or
//! simulation time).
//!
//! **Error-state sign** (used by the filter): true = nominal + error for position, velocity and
//! biases; the attitude error φ is a small rotation in n, `c_nb,true = (I + [φ×]) c_nb`.
//!
//! ## Modules
//! - [`units`] named conversion constants.
//! - [`earth`] WGS-84: radii, normal gravity, Earth and transport rate, geodetic ↔ ECEF ↔ NED.
//! - [`attitude`] quaternion, DCM, Euler ψ/θ/γ, rotation vectors, Rodrigues–Hamilton parameters.
//! - [`strapdown`] the NED mechanization on increments (paper Fig. 3).
//! - [`imu`] sample type, sensor error model (paper Tables 1–2) and catalog specs.
//! - [`sim`] trajectories from scenario segments and their exact IMU increments.
//! - [`gnss_fix`] the GNSS fix the filter fuses (produced by gins-gnss).
//! - [`eskf`] the error-state Kalman filter: the algebra (state layout, propagation, measurement
//!   models, update, gating).
//! - [`nav`] the navigator around it, one file per job: the phase machine, alignment, the
//!   rewind buffer for delayed fixes, the outage forecasts, the settings schema and its
//!   defaults, and each aid source (GNSS, ZUPT with its stillness detector, NHC, the yaw from
//!   GNSS velocity) with its own state and status — when to fuse, apart from how.
//! - [`stats`] normal and chi-square quantiles, and the error of a correlated series' mean.
//!
//! ## References
//! - Groves, P. D. *Principles of GNSS, Inertial, and Multisensor Integrated Navigation
//!   Systems*, 2nd ed., Artech House, 2013.
//! - Titterton, D. H., Weston, J. L. *Strapdown Inertial Navigation Technology*, 2nd ed.,
//!   IET, 2004.
//! - Savage, P. G. "Strapdown Inertial Navigation Integration Algorithm Design, Parts 1 and 2",
//!   *J. Guidance, Control, and Dynamics* 21(1–2), 1998.
//! - Raspopov, V. Ya., Matveev, V. V. "Strapdown attitude and navigation systems on
//!   micromechanical sensors", Tula State University (the seed paper of gins).

pub mod attitude;
pub mod earth;
pub mod error;
pub mod eskf;
pub mod gnss_fix;
pub mod imu;
pub mod nav;
pub mod sim;
pub mod stats;
pub mod strapdown;
pub mod units;

pub use error::InputError;

/// 3-vector of `f64` (nalgebra); the frame is in the variable's name.
pub type Vec3 = nalgebra::Vector3<f64>;
/// 3×3 matrix of `f64` (nalgebra).
pub type Mat3 = nalgebra::Matrix3<f64>;
/// Unit quaternion of `f64` (nalgebra, Hamilton convention).
pub type Quat = nalgebra::UnitQuaternion<f64>;
