//! The error-state process model: the continuous system matrix F of the NED mechanization's
//! error dynamics, the process-noise densities, and their discretization.
//!
//! With the layout of [`super::state`] (δr NED metres, δv, φ with c_true = (I + [φ×]) c,
//! biases and scale factors), linearizing the mechanization about the nominal state gives
//! (Groves 2013 §14.2.4 eqs. 14.63–14.71 and Shin 2005 §3.3, rederived for this sign of φ and
//! for curvilinear position in metres; every block is checked against numerical
//! differentiation of the strapdown itself in `eskf::tests`):
//!
//! ```text
//! δṙ = F_rr δr + δv
//! δv̇ = ([v×] A_Ω + G_h) δr + (−[(2ω_ie + ω_en)×] + [v×] B_en) δv − [f_n×] φ
//!        − c_nb D_a (δb_a + diag(f_b) δs_a + J_U(f_b) δm_a,U + J_L(f_b) δm_a,L)
//! φ̇  = −A_in δr − B_en δv − [ω_in×] φ
//!        − c_nb D_g (δb_g + diag(ω_b) δs_g + J_U(ω_b) δm_g,U + J_L(ω_b) δm_g,L)
//! δḃ = −δb/τ_b + w_b,   δṡ = −δs/τ_s + w_s,   δṁ_g = −δm_g/τ_s + w_m,   δṁ_a = 0
//! δḃ_r = −δb_r/τ_r + w_r,   δμ̇ = 0,   δμ̇_d = −δμ_d/τ_d + w_d,   δl̇_v = 0,   δτ̇ = 0
//! ```
//!
//! where A_Ω = ∂(2ω_ie + ω_en)/∂r, A_in = ∂(ω_ie + ω_en)/∂r, B_en = ∂ω_en/∂v, G_h the normal
//! gravity gradient 2g/R on the down axis, f_b, ω_b the corrected IMU rates, D = S⁻¹ the
//! inverse sensing matrix of the correction u = S⁻¹ (raw − b), S = I + diag(s) + M, and J_U,
//! J_L the Jacobians of M u in M's upper and lower elements ([`Misalignment::jacobians`]):
//! δu = −S⁻¹ (δb + δS u) to first order.
//!
//! Discretization over Δt (first order, Groves eq. 3.52 and 3.69): Φ = I + F Δt,
//! Q_d = Q_c Δt + ½(F Q_c + Q_c Fᵀ) Δt², with Q_c block diagonal in the 3-state blocks: the
//! white noise of each sensor axis enters δv and φ through c_nb, so its blocks are
//! c_nb diag(σ²) c_nbᵀ (Groves eq. 14.80; isotropic σ gives σ² I whatever the attitude), and
//! the bias and scale-factor blocks are diagonal.

use super::state::{Misalignment, ATT, BA, BG, DT, GB, MAL, MAU, MDY, MGL, MGU, N, POS, SA, SG, VEL};
use crate::attitude::skew;
use crate::earth::LocalEarth;
use crate::earth::OMEGA_IE_RAD_PER_S;
use crate::imu::spec::ImuSpec;
use crate::{Mat3, Vec3};
use super::dense::{mul_leading, mul_leading_transposed, Square};
use nalgebra::{SMatrix, SVector};
use std::ops::Range;

/// Continuous process-noise densities and Gauss–Markov parameters, SI.
///
/// The bias states are first-order Gauss–Markov processes. Their driving noise is the
/// sensor's: a bias instability modelled (as in [`crate::imu::model`]) by a GM of stationary σ
/// and correlation time τ_s has driving PSD 2σ²/τ_s, plus the rate random walk K² when the
/// datasheet gives one. The filter's own correlation time `*_bias_tau_s` is long (an hour by
/// default) so that the turn-on bias — a random constant, carried by the initial σ — does not
/// decay during an outage; beyond τ_s the model is conservative.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct ProcessNoise {
    /// Accelerometer white noise (VRW) density per body axis, m/s/√s.
    pub accel_white: Vec3,
    /// Gyro white noise (ARW) density per body axis, rad/√s.
    pub gyro_white: Vec3,
    /// Gyro bias driving PSD ((rad/s)²/s).
    pub gyro_bias_psd: f64,
    /// Gyro bias correlation time in the filter (s).
    pub gyro_bias_tau_s: f64,
    /// Initial gyro bias σ: turn-on and instability together (rad/s).
    pub gyro_bias_initial_sigma: f64,
    /// Accelerometer bias driving PSD ((m/s²)²/s).
    pub accel_bias_psd: f64,
    /// Accelerometer bias correlation time in the filter (s).
    pub accel_bias_tau_s: f64,
    /// Initial accelerometer bias σ (m/s²).
    pub accel_bias_initial_sigma: f64,
    /// Gyro scale-factor σ (ratio): initial, and the stationary σ of its GM.
    pub gyro_scale_sigma: f64,
    /// Accelerometer scale-factor σ (ratio).
    pub accel_scale_sigma: f64,
    /// Scale-factor correlation time (s).
    pub scale_tau_s: f64,
    /// Whether the scale-factor states are estimated (else they stay zero).
    pub scale_states: bool,
    /// Gyro misalignment σ per off-diagonal element (rad): initial, and the stationary σ of a
    /// first-order GM of the scale factors' correlation time `scale_tau_s`. Misalignment is
    /// mechanical and the simulator draws it constant; the GM's driving noise lets the filter
    /// follow what a random constant in the filter would hold too tightly (the attitude NEES
    /// against truth: docs/simulator.md).
    pub gyro_misalignment_sigma: f64,
    /// Accelerometer misalignment σ per off-diagonal element (rad): a random constant, its
    /// initial correlation with the levelled tilt set by the alignment.
    pub accel_misalignment_sigma: f64,
    /// Whether the misalignment states are estimated (else they stay zero): with the
    /// scale-factor states, for a part whose datasheet gives a misalignment.
    pub misalignment_states: bool,
    /// The GNSS position wander's stationary σ per NED axis (m) and correlation time (s): a
    /// first-order Gauss–Markov process, set from the fused fixes' type
    /// (`crate::nav::aid::gnss::GnssErrorModel`).
    pub gnss_wander_sigma_n_m: Vec3,
    pub gnss_wander_tau_s: f64,
    /// The body's motion on a ground vehicle's wheels (suspension pitch and roll, sideslip): a
    /// first-order Gauss–Markov process per axis of stationary σ (rad) and correlation time
    /// (s) (`crate::nav::installation`); σ 0 where the constraint does not apply.
    pub vehicle_motion_sigma_rad: f64,
    pub vehicle_motion_tau_s: f64,
}

/// The filter's default bias correlation time (s): long against any outage.
pub const DEFAULT_BIAS_TAU_S: f64 = 3600.0;

/// The driving-noise PSD 2σ²/τ of a first-order Gauss–Markov process of steady-state σ and
/// correlation time τ (Groves 2013 eq. B.115; Maybeck 1979 §4.11), in σ's unit²/s.
pub fn gauss_markov_psd(sigma: f64, tau_s: f64) -> f64 {
    2.0 * sigma * sigma / tau_s
}

impl ProcessNoise {
    /// The densities a datasheet implies (type docs).
    pub fn from_spec(spec: &ImuSpec, scale_states: bool) -> Self {
        let g = &spec.gyro;
        let a = &spec.accel;
        let psd = |m: &crate::imu::spec::AxisModel| {
            gauss_markov_psd(m.gauss_markov_sigma(), m.bias_correlation_s) + m.bias_random_walk * m.bias_random_walk
        };
        let initial = |m: &crate::imu::spec::AxisModel| m.bias_sigma.hypot(m.gauss_markov_sigma());
        Self {
            accel_white: Vec3::repeat(a.noise_density),
            gyro_white: Vec3::repeat(g.noise_density),
            gyro_bias_psd: psd(g),
            gyro_bias_tau_s: DEFAULT_BIAS_TAU_S,
            gyro_bias_initial_sigma: initial(g),
            accel_bias_psd: psd(a),
            accel_bias_tau_s: DEFAULT_BIAS_TAU_S,
            accel_bias_initial_sigma: initial(a),
            gyro_scale_sigma: g.scale_factor_sigma,
            accel_scale_sigma: a.scale_factor_sigma,
            scale_tau_s: DEFAULT_BIAS_TAU_S,
            scale_states,
            gyro_misalignment_sigma: g.misalignment_sigma,
            accel_misalignment_sigma: a.misalignment_sigma,
            misalignment_states: scale_states && (g.misalignment_sigma > 0.0 || a.misalignment_sigma > 0.0),
            gnss_wander_sigma_n_m: Vec3::zeros(),
            gnss_wander_tau_s: DEFAULT_BIAS_TAU_S,
            vehicle_motion_sigma_rad: 0.0,
            vehicle_motion_tau_s: DEFAULT_BIAS_TAU_S,
        }
    }

    /// Q_c at attitude `c_nb`: its 3×3 diagonal blocks in the order of
    /// [`super::state::BLOCKS`] (units²/s; module docs); the one-state [`DT`] has none.
    pub fn density_blocks(&self, c_nb: &Mat3) -> [Mat3; BLOCK_COUNT] {
        let rotated = |sigma_b: &Vec3| c_nb * Mat3::from_diagonal(&sigma_b.component_mul(sigma_b)) * c_nb.transpose();
        let mut q = [Mat3::zeros(); BLOCK_COUNT];
        q[VEL.start / 3] = rotated(&self.accel_white);
        q[ATT.start / 3] = rotated(&self.gyro_white);
        q[BG.start / 3] = Mat3::from_diagonal_element(self.gyro_bias_psd);
        q[BA.start / 3] = Mat3::from_diagonal_element(self.accel_bias_psd);
        if self.scale_states {
            q[SG.start / 3] = Mat3::from_diagonal_element(gauss_markov_psd(self.gyro_scale_sigma, self.scale_tau_s));
            q[SA.start / 3] = Mat3::from_diagonal_element(gauss_markov_psd(self.accel_scale_sigma, self.scale_tau_s));
        }
        if self.misalignment_states {
            for (b, sigma) in [(MGU, self.gyro_misalignment_sigma), (MGL, self.gyro_misalignment_sigma)] {
                q[b.start / 3] = Mat3::from_diagonal_element(gauss_markov_psd(sigma, self.scale_tau_s));
            }
        }
        q[GB.start / 3] = Mat3::from_diagonal(&self.gnss_wander_sigma_n_m.map(|s| gauss_markov_psd(s, self.gnss_wander_tau_s)));
        q[MDY.start / 3] = Mat3::from_diagonal_element(gauss_markov_psd(self.vehicle_motion_sigma_rad, self.vehicle_motion_tau_s));
        q
    }
}

/// The number of 3-state blocks of the error state: all but the last, the one-state [`DT`].
pub const BLOCK_COUNT: usize = DT.start / 3;
const _: () = assert!(DT.start % 3 == 0 && DT.end == N);

/// Where the error dynamics are linearized: the nominal navigation state and the corrected
/// IMU rates over the interval.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearizationPoint {
    /// Latitude (rad).
    pub lat_rad: f64,
    /// Height (m).
    pub h_m: f64,
    /// Velocity (m/s, NED).
    pub v_eb_n: Vec3,
    /// Attitude matrix body → NED.
    pub c_nb: Mat3,
    /// Corrected specific force, body (m/s²).
    pub f_ib_b: Vec3,
    /// Corrected angular rate, body (rad/s).
    pub omega_ib_b: Vec3,
    /// The gyro correction's inverse sensing matrix S_g⁻¹ ([`super::state::Nominal::gyro_sensing_inverse`]).
    pub gyro_sensing_inverse: Mat3,
    /// The accelerometer's, S_a⁻¹.
    pub accel_sensing_inverse: Mat3,
}

/// The rows of F that couple states: the navigation error δr, δv, φ. Every later state
/// evolves on its own, a Gauss–Markov decay (−1/τ) or a constant (the equations above), so
/// its row of F is a single diagonal entry, and so is its row of Φ; Q_c is diagonal there
/// ([`ProcessNoise::density_blocks`]), and so is Q_d. The propagation works on this shape
/// ([`Discrete::propagate`]): Φ P Φᵀ costs C·N² + C²·N multiply-adds instead of 2N³ (C = 9,
/// N = 46: 23 000 against 195 000).
pub const COUPLED: usize = ATT.end;
const _: () = assert!(POS.start == 0 && VEL.start == POS.end && ATT.start == VEL.end && COUPLED.is_multiple_of(3));

/// The columns of F's coupled rows that can be non-zero: the navigation error and the IMU's
/// errors (biases, scale factors, misalignments). The installation states after them (GNSS
/// wander, mounting, vehicle motion, constraint point, time tag) enter only the measurements,
/// so T P and T Pᵀ-products in [`Discrete::propagate`] run over these columns alone (33 of 46;
/// the dropped terms are exact zeros). `set_block` refuses a block beyond them.
pub const F_COUPLED_COLUMNS: usize = MAL.end;

/// F's coupled rows, and the diagonal of the rest ([`COUPLED`]).
#[derive(Debug, Clone, PartialEq)]
pub struct SystemMatrix {
    /// F's rows 0..[`COUPLED`].
    pub coupled: SMatrix<f64, COUPLED, N>,
    /// F_ii for i ≥ [`COUPLED`]: −1/τ for a Gauss–Markov state, 0 for a constant (0 and
    /// unused below).
    pub decay: SVector<f64, N>,
}

impl SystemMatrix {
    pub fn zeros() -> Self {
        Self { coupled: SMatrix::zeros(), decay: SVector::zeros() }
    }

    /// The dense N×N F.
    pub fn to_dense(&self) -> Square {
        let mut f = Square::from_diagonal(&self.decay);
        f.fixed_rows_mut::<COUPLED>(0).copy_from(&self.coupled);
        f
    }

    fn set_block(&mut self, rows: Range<usize>, cols: Range<usize>, b: &Mat3) {
        assert!(cols.end <= F_COUPLED_COLUMNS, "F's coupled rows have no entry in columns {cols:?} (F_COUPLED_COLUMNS)");
        self.coupled.fixed_view_mut::<3, 3>(rows.start, cols.start).copy_from(b);
    }

    fn set_decay(&mut self, block: Range<usize>, tau_s: f64) {
        for i in block {
            self.decay[i] = -1.0 / tau_s;
        }
    }
}

/// Write the continuous system matrix F at `lp` into `f` (overwritten).
pub fn system_matrix(lp: &LinearizationPoint, noise: &ProcessNoise, f: &mut SystemMatrix) {
    f.coupled.fill(0.0);
    f.decay.fill(0.0);
    let e = LocalEarth::at(lp.lat_rad, lp.h_m);
    let (rm, rn) = (e.radii.meridian_m + lp.h_m, e.radii.transverse_m + lp.h_m);
    let (s, c) = (e.sin_lat, e.cos_lat);
    let tan = s / c;
    let v = lp.v_eb_n;
    let (vn, ve, vd) = (v.x, v.y, v.z);
    let w = OMEGA_IE_RAD_PER_S;

    // Position rates (derivation in the module docs: d/dt of the curvilinear error).
    let f_rr = Mat3::new(
        -vd / rm, 0.0, vn / rm, //
        ve * tan / rm, -(vd / rn + vn * tan / rm), ve / rn, //
        0.0, 0.0, 0.0,
    );
    // ∂ω_ie/∂r and ∂ω_en/∂r (through δL = δr_N/(R_N+h) and δh = −δr_D), ∂ω_en/∂v.
    let d_ie_dr = Mat3::new(-w * s / rm, 0.0, 0.0, 0.0, 0.0, 0.0, -w * c / rm, 0.0, 0.0);
    let d_en_dr = Mat3::new(
        0.0, 0.0, ve / (rn * rn), //
        0.0, 0.0, -vn / (rm * rm), //
        -ve / (rn * c * c * rm), 0.0, -ve * tan / (rn * rn),
    );
    let b_en = Mat3::new(0.0, 1.0 / rn, 0.0, -1.0 / rm, 0.0, 0.0, 0.0, -tan / rn, 0.0);
    let omega_ie = e.omega_ie_n();
    let omega_en = e.omega_en_n(&v);
    let g = e.g_n.z;
    let mut gravity = Mat3::zeros();
    gravity[(2, 2)] = 2.0 * g / ((e.radii.meridian_m * e.radii.transverse_m).sqrt() + lp.h_m);

    let f_n = lp.c_nb * lp.f_ib_b;
    let sv = skew(&v);
    f.set_block(POS, POS, &f_rr);
    f.set_block(POS, VEL, &Mat3::identity());
    f.set_block(VEL, POS, &(sv * (2.0 * d_ie_dr + d_en_dr) + gravity));
    f.set_block(VEL, VEL, &(-skew(&(2.0 * omega_ie + omega_en)) + sv * b_en));
    f.set_block(VEL, ATT, &(-skew(&f_n)));
    // The correction u = S⁻¹ (raw − b) gives ∂u/∂b = −S⁻¹, ∂u/∂s = −S⁻¹ diag(u) and
    // ∂u/∂m = −S⁻¹ J(u) (module docs).
    let (inv_sa, inv_sg) = (lp.accel_sensing_inverse, lp.gyro_sensing_inverse);
    let (c_inv_sa, c_inv_sg) = (lp.c_nb * inv_sa, lp.c_nb * inv_sg);
    f.set_block(VEL, BA, &(-c_inv_sa));
    f.set_block(ATT, POS, &(-(d_ie_dr + d_en_dr)));
    f.set_block(ATT, VEL, &(-b_en));
    f.set_block(ATT, ATT, &(-skew(&(omega_ie + omega_en))));
    f.set_block(ATT, BG, &(-c_inv_sg));
    f.set_decay(BG, noise.gyro_bias_tau_s);
    f.set_decay(BA, noise.accel_bias_tau_s);
    if noise.scale_states {
        f.set_block(VEL, SA, &(-c_inv_sa * Mat3::from_diagonal(&lp.f_ib_b)));
        f.set_block(ATT, SG, &(-c_inv_sg * Mat3::from_diagonal(&lp.omega_ib_b)));
        f.set_decay(SG, noise.scale_tau_s);
        f.set_decay(SA, noise.scale_tau_s);
    }
    if noise.misalignment_states {
        let (a_u, a_l) = Misalignment::jacobians(&lp.f_ib_b);
        let (g_u, g_l) = Misalignment::jacobians(&lp.omega_ib_b);
        f.set_block(VEL, MAU, &(-c_inv_sa * a_u));
        f.set_block(VEL, MAL, &(-c_inv_sa * a_l));
        f.set_block(ATT, MGU, &(-c_inv_sg * g_u));
        f.set_block(ATT, MGL, &(-c_inv_sg * g_l));
        f.set_decay(MGU, noise.scale_tau_s);
        f.set_decay(MGL, noise.scale_tau_s);
    }
    f.set_decay(GB, noise.gnss_wander_tau_s);
    f.set_decay(MDY, noise.vehicle_motion_tau_s);
}

/// The discrete model over one interval, in F's shape ([`COUPLED`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Discrete {
    /// Φ's rows 0..[`COUPLED`].
    pub phi_coupled: SMatrix<f64, COUPLED, N>,
    /// Φ_ii for i ≥ [`COUPLED`] (unused below).
    pub phi_diagonal: SVector<f64, N>,
    /// Q_d's rows 0..[`COUPLED`] (by symmetry its columns too).
    pub qd_coupled: SMatrix<f64, COUPLED, N>,
    /// Q_d_ii for i ≥ [`COUPLED`], its only entries there (unused below).
    pub qd_diagonal: SVector<f64, N>,
    /// Φ P's rows 0..[`COUPLED`]: work space of [`Discrete::propagate`].
    phi_p: SMatrix<f64, COUPLED, N>,
}

impl Discrete {
    pub fn zeros() -> Self {
        Self { phi_coupled: SMatrix::zeros(), phi_diagonal: SVector::zeros(), qd_coupled: SMatrix::zeros(), qd_diagonal: SVector::zeros(), phi_p: SMatrix::zeros() }
    }

    /// The dense Φ and Q_d.
    pub fn to_dense(&self) -> (Square, Square) {
        let mut phi = Square::from_diagonal(&self.phi_diagonal);
        phi.fixed_rows_mut::<COUPLED>(0).copy_from(&self.phi_coupled);
        let mut qd = Square::from_diagonal(&self.qd_diagonal);
        qd.fixed_rows_mut::<COUPLED>(0).copy_from(&self.qd_coupled);
        qd.fixed_columns_mut::<COUPLED>(0).copy_from(&self.qd_coupled.transpose());
        (phi, qd)
    }

    /// P ← Φ P Φᵀ + Q_d and C ← Φ C (a consider parameter's covariance with the state), by
    /// blocks: with Φ = [T; 0 D] (T its [`COUPLED`] rows, D diagonal) and A = T P,
    /// (Φ P Φᵀ)₁₁ = A Tᵀ, (Φ P Φᵀ)₁₂ = A₂ D (A₂ A's later columns) and
    /// (Φ P Φᵀ)₂₂ = D P₂₂ D. The result is exactly symmetric (A Tᵀ's upper triangle mirrored).
    pub fn propagate(&mut self, p: &mut Square, cross: &mut SMatrix<f64, N, 3>) {
        mul_leading(&mut self.phi_p, &self.phi_coupled, F_COUPLED_COLUMNS, p);
        let d = self.phi_diagonal.as_slice();
        // Column by column on slices (P is column-major): the D P₂₂ D loop vectorizes, and no
        // index is bounds-checked inside it.
        let (ps, phi_p, qd) = (p.as_mut_slice(), self.phi_p.as_slice(), self.qd_coupled.as_slice());
        for j in COUPLED..N {
            let dj = d[j];
            // Columns 0..j (where the mirrored entries go: i < COUPLED ≤ j) and column j.
            let (before, rest) = ps.split_at_mut(j * N);
            let column = &mut rest[..N];
            for (x, di) in column[COUPLED..].iter_mut().zip(&d[COUPLED..]) {
                *x *= di * dj;
            }
            column[j] += self.qd_diagonal[j];
            let (a, q) = (&phi_p[j * COUPLED..(j + 1) * COUPLED], &qd[j * COUPLED..(j + 1) * COUPLED]);
            for i in 0..COUPLED {
                let v = a[i] * dj + q[i];
                column[i] = v;
                before[i * N + j] = v;
            }
        }
        let mut nav = SMatrix::<f64, COUPLED, COUPLED>::zeros();
        mul_leading_transposed(&mut nav, &self.phi_p, F_COUPLED_COLUMNS, &self.phi_coupled);
        nav += self.qd_coupled.fixed_columns::<COUPLED>(0);
        let t = self.phi_coupled.fixed_columns::<F_COUPLED_COLUMNS>(0);
        // Its upper triangle, mirrored: P stays exactly symmetric.
        for j in 0..COUPLED {
            for i in 0..=j {
                p[(i, j)] = nav[(i, j)];
                p[(j, i)] = nav[(i, j)];
            }
        }
        let top: SMatrix<f64, COUPLED, 3> = t * cross.fixed_rows::<F_COUPLED_COLUMNS>(0);
        for i in COUPLED..N {
            for k in 0..3 {
                cross[(i, k)] *= d[i];
            }
        }
        cross.fixed_rows_mut::<COUPLED>(0).copy_from(&top);
    }
}

/// Φ = I + F Δt and Q_d = Q_c Δt + ½(F Q_c + Q_c Fᵀ) Δt² into `out`, with Q_c block diagonal
/// ([`ProcessNoise::density_blocks`]): F Q_c is F's block columns times the blocks (only the
/// δv and φ blocks are full; the others are diagonal, as [`ProcessNoise::density_blocks`]
/// makes them), and Q_c Fᵀ its transpose (Q_c is symmetric). Below [`COUPLED`] F and Q_c are
/// diagonal, so Q_d_ii = q_i Δt (1 + F_ii Δt), and Q_c Fᵀ has no entry in the coupled rows'
/// later columns.
pub fn discretize(f: &SystemMatrix, q_c: &[Mat3; BLOCK_COUNT], dt: f64, out: &mut Discrete) {
    let fq = &mut out.qd_coupled;
    for (b, q) in q_c.iter().enumerate() {
        let columns = f.coupled.fixed_view::<COUPLED, 3>(0, 3 * b);
        if b == VEL.start / 3 || b == ATT.start / 3 {
            fq.fixed_view_mut::<COUPLED, 3>(0, 3 * b).copy_from(&(columns * q));
        } else {
            // The bias and scale-factor blocks are diagonal.
            for k in 0..3 {
                fq.column_mut(3 * b + k).copy_from(&(columns.column(k) * q[(k, k)]));
            }
        }
    }
    // The δτ state's column: no noise, so F Q_c has none.
    fq.fixed_columns_mut::<{ N - 3 * BLOCK_COUNT }>(3 * BLOCK_COUNT).fill(0.0);
    let h = 0.5 * dt * dt;
    for i in 0..COUPLED {
        for j in i..COUPLED {
            let m = (fq[(i, j)] + fq[(j, i)]) * h;
            fq[(i, j)] = m;
            fq[(j, i)] = m;
        }
    }
    fq.fixed_columns_mut::<{ N - COUPLED }>(COUPLED).scale_mut(h);
    for (b, q) in q_c.iter().enumerate().take(COUPLED / 3) {
        let mut block = fq.fixed_view_mut::<3, 3>(3 * b, 3 * b);
        block += q * dt;
    }
    out.phi_coupled.copy_from(&f.coupled);
    out.phi_coupled.scale_mut(dt);
    for i in 0..COUPLED {
        out.phi_coupled[(i, i)] += 1.0;
    }
    out.phi_diagonal.fill(0.0);
    out.qd_diagonal.fill(0.0);
    for i in COUPLED..N {
        out.phi_diagonal[i] = 1.0 + f.decay[i] * dt;
        let q = if i < 3 * BLOCK_COUNT { q_c[i / 3][(i % 3, i % 3)] } else { 0.0 };
        out.qd_diagonal[i] = q * dt * (1.0 + f.decay[i] * dt);
    }
}
