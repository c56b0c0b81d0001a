//! Jacobians against numerical differentiation of the nonlinear models.

use super::measurement::{GnssPosition, GnssVelocity, NonHolonomic, ZeroVelocity};
use super::process::{discretize, system_matrix, Discrete, LinearizationPoint, ProcessNoise};
use super::state::{ErrorVector, Misalignment, Nominal, BLOCKS, N};
use crate::attitude::Euler;
use crate::earth::Geodetic;
use crate::imu::spec::ImuSpec;
use crate::imu::ImuSample;
use crate::strapdown::{NavState, Strapdown, StrapdownConfig};
use crate::Vec3;
use super::dense::{mul, Square};

fn maneuvering_nominal() -> Nominal {
    Nominal {
        nav: NavState {
            t_s: 10.0,
            position: Geodetic::from_deg(54.2, 37.6, 300.0),
            v_eb_n: Vec3::new(30.0, -12.0, 2.0),
            q_nb: Euler::from_deg(-60.0, 8.0, 25.0).to_q_nb(),
        },
        gyro_bias_rad_per_s: Vec3::new(1e-3, -2e-3, 5e-4),
        accel_bias_m_per_s2: Vec3::new(0.02, -0.01, 0.03),
        gyro_scale: Vec3::new(1e-3, -5e-4, 2e-3),
        accel_scale: Vec3::new(-1e-3, 2e-3, 5e-4),
        gyro_misalignment: Misalignment { upper: Vec3::new(2e-3, -1e-3, 3e-3), lower: Vec3::new(-2e-3, 1e-3, 4e-3) },
        accel_misalignment: Misalignment { upper: Vec3::new(-3e-3, 2e-3, 1e-3), lower: Vec3::new(1e-3, -4e-3, 2e-3) },
        installation: super::state::Installation {
            gnss_bias_n_m: Vec3::new(0.4, -0.3, 0.8),
            q_bv: Euler::from_deg(3.0, -2.0, 1.0).to_q_nb(),
            motion_rad: Vec3::new(0.01, -0.02, 0.015),
            nhc_point_b_m: Vec3::new(-1.5, 0.1, 0.4),
            gnss_time_offset_s: 0.08,
        },
    }
}

fn noise() -> ProcessNoise {
    let mut n = ProcessNoise::from_spec(&ImuSpec::ideal(), true);
    (n.misalignment_states, n.gyro_misalignment_sigma, n.accel_misalignment_sigma) = (true, 0.01, 0.01);
    n.gyro_bias_tau_s = 300.0;
    n.accel_bias_tau_s = 300.0;
    n.scale_tau_s = 500.0;
    (n.gnss_wander_sigma_n_m, n.gnss_wander_tau_s) = (Vec3::new(1.0, 1.0, 2.0), 60.0);
    (n.vehicle_motion_sigma_rad, n.vehicle_motion_tau_s) = (0.02, 2.0);
    n
}

/// One step of the nonlinear model: correct the raw sample with x's sensor errors, then the
/// strapdown from x's navigation state; bias, scale and misalignment states decay as their
/// GM models.
fn step(x: &Nominal, raw: &ImuSample, n: &ProcessNoise) -> Nominal {
    let mut sd = Strapdown::new(x.nav, StrapdownConfig { coning_sculling: false });
    let nav = *sd.step(&x.correct(raw)).unwrap();
    let decay = |tau: f64| (-raw.dt_s / tau).exp();
    Nominal {
        nav,
        gyro_bias_rad_per_s: x.gyro_bias_rad_per_s * decay(n.gyro_bias_tau_s),
        accel_bias_m_per_s2: x.accel_bias_m_per_s2 * decay(n.accel_bias_tau_s),
        gyro_scale: x.gyro_scale * decay(n.scale_tau_s),
        accel_scale: x.accel_scale * decay(n.scale_tau_s),
        gyro_misalignment: Misalignment { upper: x.gyro_misalignment.upper * decay(n.scale_tau_s), lower: x.gyro_misalignment.lower * decay(n.scale_tau_s) },
        accel_misalignment: x.accel_misalignment,
        installation: super::state::Installation {
            gnss_bias_n_m: x.installation.gnss_bias_n_m * decay(n.gnss_wander_tau_s),
            motion_rad: x.installation.motion_rad * decay(n.vehicle_motion_tau_s),
            ..x.installation
        },
    }
}

/// F checked column by column: δx(dt) from perturbing the state and running the nonlinear
/// step, against Φ = I + F·dt + F²dt²/2 (the exponential to second order, so that chains like
/// attitude → velocity → position are covered); the residual is third order in dt.
#[test]
fn system_matrix_matches_the_nonlinear_mechanization() {
    let x = maneuvering_nominal();
    let n = noise();
    let dt = 1e-3;
    let raw = ImuSample::from_rates(x.nav.t_s + dt, dt, Vec3::new(0.3, -0.2, 0.5), Vec3::new(2.0, 1.0, -9.0));
    let corrected = x.correct(&raw);
    let lp = LinearizationPoint {
        lat_rad: x.nav.position.lat_rad,
        h_m: x.nav.position.h_m,
        v_eb_n: x.nav.v_eb_n,
        c_nb: *x.nav.q_nb.to_rotation_matrix().matrix(),
        f_ib_b: corrected.dv_b_m_per_s / dt,
        omega_ib_b: corrected.dtheta_b_rad / dt,
        gyro_sensing_inverse: x.gyro_sensing_inverse(),
        accel_sensing_inverse: x.accel_sensing_inverse(),
    };
    let mut structured = super::process::SystemMatrix::zeros();
    system_matrix(&lp, &n, &mut structured);
    let f = structured.to_dense();
    let base = step(&x, &raw, &n);
    let mut f2 = Square::zeros();
    mul(&mut f2, &f, &f, false);
    for (name, block) in BLOCKS {
        for j in block {
            // Perturbation sizes per state kind, small enough for linearity.
            let eps = match name {
                "pos" => 1.0,
                "vel" => 0.01,
                "att" => 1e-5,
                "bg" => 1e-5,
                "ba" => 1e-3,
                _ => 1e-5,
            };
            let mut dx = ErrorVector::zeros();
            dx[j] = eps;
            let mut xp = x;
            xp.inject(&dx);
            let numeric = base.error_to(&step(&xp, &raw, &n)) / eps;
            for i in 0..N {
                let analytic = if i == j { 1.0 } else { 0.0 } + f[(i, j)] * dt + 0.5 * f2[(i, j)] * dt * dt;
                // A wrong or missing entry is off by 100 % of its F·dt term.
                // Positions are compared through latitude/longitude, resolved to ≈ 1e-9 m by
                // f64: that floor, divided by the perturbation, bounds the position rows.
                let resolution = if super::state::POS.contains(&i) { 2e-9 / eps } else { 0.0 };
                // Second-order chains (bias → attitude → velocity) are represented differently by
                // the discrete algorithm (start-of-interval attitude): they get their own size.
                // The body turns by |ω|·dt ≈ 6e-4 rad during the step, which the discrete
                // algorithm resolves and F (at one instant) does not: 1e-3 of the block's size.
                let block_i = BLOCKS.iter().find(|(_, b)| b.contains(&i)).unwrap().1.clone();
                let block_scale = block_i.map(|k| (f[(k, j)] * dt).abs()).fold(0.0, f64::max);
                let tol = 1e-9 + resolution + 1e-3 * block_scale + (0.5 * f2[(i, j)] * dt * dt).abs();
                assert!(
                    (numeric[i] - analytic).abs() <= tol,
                    "Φ[{i}][{j}] ({name}): numeric {:.6e} vs analytic {:.6e} (F = {:.3e})",
                    numeric[i] - if i == j { 1.0 } else { 0.0 },
                    analytic - if i == j { 1.0 } else { 0.0 },
                    f[(i, j)]
                );
            }
        }
    }
}

/// Central differences of h(x ⊕ δx) against the analytic H of every measurement model.
#[test]
fn measurement_jacobians_match_numerical_differentiation() {
    use crate::earth::curvilinear_difference_n;
    let x = maneuvering_nominal();
    let lever = Vec3::new(0.5, -0.3, -0.8);
    let omega = Vec3::new(0.3, -0.2, 0.5);
    let pos = GnssPosition { position: x.position_at(&lever), sigma_n_m: Vec3::repeat(1.0), lever_b_m: lever, accel_n_m_per_s2: Vec3::new(1.5, -0.7, 0.3) };
    let vel = GnssVelocity { v_n_m_per_s: Vec3::zeros(), sigma_n_m_per_s: Vec3::repeat(0.1), lever_b_m: lever };
    let h_pos = pos.linearize(&x).h;
    let a_n = Vec3::new(1.5, -0.7, 0.3);
    let h_vel = vel.linearize(&x, &omega, &a_n).h;
    let h_zupt = ZeroVelocity { sigma_m_per_s: 0.01 }.linearize(&x).h;
    let h_nhc = NonHolonomic { sigma_m_per_s: 0.1 }.linearize(&x, &omega).h;
    for j in 0..N {
        // Large enough that the geodetic round trip does not round away the perturbation.
        let eps = match j {
            0..=2 => 1e-2,
            3..=5 => 1e-3,
            9..=11 => 1e-5,
            _ => 1e-4,
        };
        let gyro_sensing = |s: &Nominal| s.gyro_sensing_inverse().try_inverse().unwrap();
        // Positions pass through latitude/longitude, resolved to ≈ 1e-9 m by f64; the predicted
        // fix is displaced by the wander less v τ (≈ 3 m here), whose curvilinear frame turns
        // by |d|/R ≈ 5e-7 per metre of position.
        let pos_tol = 1e-6 + 2e-9 / eps;
        let perturbed = |sign: f64| {
            let mut dx = ErrorVector::zeros();
            dx[j] = sign * eps;
            let mut xp = x;
            xp.inject(&dx);
            xp
        };
        let (xp, xm) = (perturbed(1.0), perturbed(-1.0));
        // The measurement is the predicted antenna position/velocity of the perturbed state.
        let dp = curvilinear_difference_n(&pos.predict(&xp), &pos.predict(&xm)) / (2.0 * eps);
        // Scale-factor and bias perturbations change the corrected rate the model sees.
        let omega_of = |s: &Nominal| {
            let raw = gyro_sensing(&x) * omega + x.gyro_bias_rad_per_s;
            s.gyro_sensing_inverse() * (raw - s.gyro_bias_rad_per_s)
        };
        let dv = (vel.predict(&xp, &omega_of(&xp), &a_n) - vel.predict(&xm, &omega_of(&xm), &a_n)) / (2.0 * eps);
        let dz = (xp.nav.v_eb_n - xm.nav.v_eb_n) / (2.0 * eps);
        let db = (NonHolonomic::predict(&xp, &omega_of(&xp)) - NonHolonomic::predict(&xm, &omega_of(&xm))) / (2.0 * eps);
        for i in 0..3 {
            assert!((dp[i] - h_pos[(i, j)]).abs() < pos_tol, "position H[{i}][{j}]: {} vs {}", dp[i], h_pos[(i, j)]);
            assert!((dv[i] - h_vel[(i, j)]).abs() < 1e-6, "velocity H[{i}][{j}]: {} vs {}", dv[i], h_vel[(i, j)]);
            // y = z − h: the ZUPT's h is v itself.
            assert!((dz[i] - h_zupt[(i, j)]).abs() < 1e-6, "zupt H[{i}][{j}]");
        }
        for (row, axis) in [(0, 1), (1, 2)] {
            assert!((db[axis] - h_nhc[(row, j)]).abs() < 1e-6, "nhc H[{row}][{j}]: {} vs {}", db[axis], h_nhc[(row, j)]);
        }
    }
}

/// The hand-written products and the expanded Joseph form agree with nalgebra's and with the
/// textbook G((I − KH)P(I − KH)ᵀ + KRKᵀ)Gᵀ (G the attitude reset); the update's ln det S with the determinant of S.
#[test]
fn covariance_helpers_match_the_textbook_forms() {
    use super::dense::Square;
    use super::filter::ErrorStateFilter;
    use super::measurement::GnssPosition;
    let a = Square::from_fn(|i, j| ((i * 7 + j * 3) % 11) as f64 - 5.0);
    let b = Square::from_fn(|i, j| ((i * 5 + j) % 13) as f64 * 0.1);
    let mut c = Square::zeros();
    mul(&mut c, &a, &b, false);
    assert!((c - a * b).norm() < 1e-9);
    mul(&mut c, &a, &b, true);
    assert!((c - a * b.transpose()).norm() < 1e-9);

    // No installation offsets: the innovation is the lever arm's, which the attitude explains.
    let x = Nominal { installation: super::state::Installation::default(), ..maneuvering_nominal() };
    // The gyro misalignment pairs fully correlated: no rotation of the triad against the body
    // (Σ_ρ = 0), so the plain Joseph form is the textbook's; the consider form has its own test.
    let mut p0 = Square::from_diagonal(&super::state::ErrorVector::from_fn(|i, _| 0.01 + i as f64 * 1e-3));
    for k in 0..3 {
        let (u, l) = (super::state::MGU.start + k, super::state::MGL.start + k);
        let v = p0[(u, u)];
        (p0[(l, l)], p0[(u, l)], p0[(l, u)]) = (v, v, v);
    }
    let mut f = ErrorStateFilter::with_covariance(x, p0, noise(), 1);
    assert_eq!(f.triad_parts().0, Vec3::zeros());
    let m = GnssPosition { position: x.position_at(&Vec3::zeros()), sigma_n_m: Vec3::new(1.0, 2.0, 3.0), lever_b_m: Vec3::new(0.3, 0.1, -0.5), accel_n_m_per_s2: Vec3::zeros() }.linearize(&x);
    let p = *f.covariance();
    let s = m.h * p * m.h.transpose() + m.r;
    let k = p * m.h.transpose() * s.try_inverse().unwrap();
    let a = Square::identity() - k * m.h;
    let joseph = a * p * a.transpose() + k * m.r * k.transpose();
    // …followed by the reset of the attitude error's origin, G = I + ½[δφ̂×] on its block.
    let dphi = super::state::block(&(k * m.innovation), super::state::ATT);
    let mut g = Square::identity();
    g.fixed_view_mut::<3, 3>(super::state::ATT.start, super::state::ATT.start).copy_from(&super::filter::attitude_reset_jacobian(&dphi));
    // G − I of 1e-4 moves P by ≈ 1e-6, far above the 1e-12 the comparison resolves.
    assert!(dphi.norm() > 1e-4, "the update corrects the attitude: {dphi}");
    let textbook = g * joseph * g.transpose();
    let stats = f.update(&m, None).unwrap();
    assert!((f.covariance() - textbook).norm() < 1e-12, "{}", (f.covariance() - textbook).norm());
    // ln det S from the Cholesky factor against nalgebra's LU determinant.
    assert!((stats.ln_det_s - s.determinant().ln()).abs() < 1e-12, "{} vs {}", stats.ln_det_s, s.determinant().ln());
}

/// With the gyro triad's rotation ρ a consider parameter (`filter` module docs), an update is
/// the Schmidt–Kalman filter's on the state augmented with ρ (Simon 2006, §7.5): P_aug =
/// [[P, C], [Cᵀ, Σ_ρ]], H_aug = [H, H_φ c_nb], K_aug = [K; 0] with K = (P Hᵀ + C H_ρᵀ) S⁻¹,
/// P_aug ← (I − K_aug H_aug) P_aug (·)ᵀ + K_aug R K_augᵀ, then the attitude origin's reset on
/// the attitude rows. The filter's P and C after a GNSS position update with a lever arm (so H_φ
/// is not zero) equal that, and ρ's variance is unchanged.
#[test]
fn the_triad_rotation_is_updated_as_a_schmidt_consider_parameter() {
    use super::filter::ErrorStateFilter;
    use super::state::ATT;
    use nalgebra::DMatrix;
    let x = maneuvering_nominal();
    let p0: [f64; N] = std::array::from_fn(|i| 0.01 + i as f64 * 1e-3);
    let mut f = ErrorStateFilter::new(x, &p0, noise(), 1);
    let (var_rho, c) = f.triad_parts();
    assert!(var_rho.min() > 0.0, "a triad rotation to consider: {var_rho}");
    let m = GnssPosition { position: x.position_at(&Vec3::zeros()), sigma_n_m: Vec3::new(1.0, 2.0, 3.0), lever_b_m: Vec3::new(0.3, 0.1, -0.5), accel_n_m_per_s2: Vec3::zeros() }.linearize(&x);
    let c_nb = *x.nav.q_nb.to_rotation_matrix().matrix();
    let h_rho = m.h.fixed_columns::<3>(ATT.start) * c_nb;
    assert!(h_rho.norm() > 1e-3, "the lever arm makes the position see the attitude");
    let n = N + 3;
    let mut pa = DMatrix::<f64>::zeros(n, n);
    pa.view_mut((0, 0), (N, N)).copy_from(f.covariance());
    pa.view_mut((0, N), (N, 3)).copy_from(&c);
    pa.view_mut((N, 0), (3, N)).copy_from(&c.transpose());
    pa.view_mut((N, N), (3, 3)).copy_from(&crate::Mat3::from_diagonal(&var_rho));
    let mut ha = DMatrix::<f64>::zeros(3, n);
    ha.view_mut((0, 0), (3, N)).copy_from(&m.h);
    ha.view_mut((0, N), (3, 3)).copy_from(&h_rho);
    let r = DMatrix::from_fn(3, 3, |i, j| m.r[(i, j)]);
    let s = &ha * &pa * ha.transpose() + &r;
    let mut k = &pa * ha.transpose() * s.clone().try_inverse().unwrap();
    k.view_mut((N, 0), (3, 3)).fill(0.0);
    let a = DMatrix::<f64>::identity(n, n) - &k * &ha;
    let mut textbook = &a * &pa * a.transpose() + &k * &r * k.transpose();
    let y = DMatrix::from_fn(3, 1, |i, _| m.innovation[i]);
    let dx = &k * y;
    let dphi = Vec3::new(dx[ATT.start], dx[ATT.start + 1], dx[ATT.start + 2]);
    let mut g = DMatrix::<f64>::identity(n, n);
    g.view_mut((ATT.start, ATT.start), (3, 3)).copy_from(&super::filter::attitude_reset_jacobian(&dphi));
    textbook = &g * textbook * g.transpose();
    f.update(&m, None).unwrap();
    let (var_after, c_after) = f.triad_parts();
    let p_err = (DMatrix::from_fn(N, N, |i, j| f.covariance()[(i, j)]) - textbook.view((0, 0), (N, N))).norm();
    let c_err = (DMatrix::from_fn(N, 3, |i, j| c_after[(i, j)]) - textbook.view((0, N), (N, 3))).norm();
    assert!(p_err < 1e-12 && c_err < 1e-12, "P off by {p_err}, C by {c_err}");
    assert_eq!(var_after, var_rho);
}

/// Q_c per body axis: c_nb diag(σ²) c_nbᵀ in the δv and φ blocks (a yaw of 90° puts the body
/// x axis's noise on east), σ² I for equal axes whatever the attitude; and the block form of
/// Q_d equals the dense Q_c Δt + ½(F Q_c + Q_c Fᵀ) Δt².
#[test]
fn per_axis_white_noise_is_rotated_into_n_and_discretized_as_the_dense_form() {
    use super::process::BLOCK_COUNT;
    use super::state::{ATT, VEL};
    let mut n = noise();
    n.gyro_white = Vec3::new(1e-3, 4e-3, 2e-4);
    n.accel_white = Vec3::new(0.01, 0.02, 0.03);
    let yawed = *Euler::from_deg(90.0, 0.0, 0.0).to_q_nb().to_rotation_matrix().matrix();
    let q = n.density_blocks(&yawed);
    let att = q[ATT.start / 3];
    // Body x (forward) points east and body y south: north sees y, east sees x.
    assert!((att[(0, 0)] - 16e-6).abs() < 1e-15 && (att[(1, 1)] - 1e-6).abs() < 1e-15 && (att[(2, 2)] - 4e-8).abs() < 1e-15, "{att}");
    let mut equal = n;
    equal.gyro_white = Vec3::repeat(2e-3);
    let c_nb = *maneuvering_nominal().nav.q_nb.to_rotation_matrix().matrix();
    let iso = equal.density_blocks(&c_nb)[ATT.start / 3];
    assert!((iso - crate::Mat3::identity() * 4e-6).norm() < 1e-18, "{iso}");

    // Block discretization against the dense formula, with an F of the process model's
    // shape (coupled rows dense, a diagonal below).
    let blocks = n.density_blocks(&c_nb);
    let mut q_dense = Square::zeros();
    for (b, block) in blocks.iter().enumerate().take(BLOCK_COUNT) {
        q_dense.fixed_view_mut::<3, 3>(3 * b, 3 * b).copy_from(block);
    }
    assert!(q_dense[(VEL.start, VEL.start + 1)] != 0.0, "the rotated blocks are not diagonal");
    let f = structured_f();
    let dense_f = f.to_dense();
    let dt = 0.1;
    let mut d = Discrete::zeros();
    discretize(&f, &blocks, dt, &mut d);
    let (phi, qd) = d.to_dense();
    let dense = q_dense * dt + (dense_f * q_dense + q_dense * dense_f.transpose()) * (0.5 * dt * dt);
    assert!((qd - dense).norm() < 1e-15 * dense.norm().max(1.0), "{}", (qd - dense).norm());
    assert!((phi - (Square::identity() + dense_f * dt)).norm() < 1e-15);
}

/// A system matrix of the process model's shape with every allowed entry non-zero.
fn structured_f() -> super::process::SystemMatrix {
    use super::process::{SystemMatrix, COUPLED, F_COUPLED_COLUMNS};
    let mut f = SystemMatrix::zeros();
    // The coupled rows have entries only in the navigation and IMU-error columns (the
    // mechanization depends on no installation state: `system_matrix_matches_the_nonlinear_mechanization`).
    f.coupled = nalgebra::SMatrix::from_fn(|i, j| if j < F_COUPLED_COLUMNS { ((i * 7 + j * 3) % 11) as f64 * 0.01 - 0.05 } else { 0.0 });
    for i in COUPLED..N {
        f.decay[i] = -1.0 / (10.0 + i as f64);
    }
    f
}

/// The propagation by blocks equals the dense P ← Φ P Φᵀ + Q_d and C ← Φ C, for a full
/// symmetric P.
#[test]
fn the_block_propagation_equals_the_dense_products() {
    let f = structured_f();
    let blocks = noise().density_blocks(&crate::Mat3::identity());
    let mut d = Discrete::zeros();
    discretize(&f, &blocks, 0.05, &mut d);
    let (phi, qd) = d.to_dense();
    let a = Square::from_fn(|i, j| ((i * 5 + j * 11) % 17) as f64 * 0.1 - 0.8);
    let p0 = a * a.transpose() + Square::identity();
    let c0 = nalgebra::SMatrix::<f64, N, 3>::from_fn(|i, k| ((i + 3 * k) % 7) as f64 - 3.0);
    let (mut p, mut c) = (p0, c0);
    d.propagate(&mut p, &mut c);
    let expected = phi * p0 * phi.transpose() + qd;
    assert!((p - expected).norm() < 1e-12 * expected.norm(), "{}", (p - expected).norm());
    assert!((c - phi * c0).norm() < 1e-12 * c0.norm());
}

/// The covariance reset after injection: G = I + ½[δφ̂×] is the derivative of the new attitude
/// error φ⁺ = log(exp(φ) exp(−δφ̂)) with respect to the old one at the estimate φ = δφ̂,
/// to first order in δφ̂ (Solà 2017 §7.2, sign for the left error). The numerical derivative
/// of the exact rotation differs from I by ½|δφ̂| and from G by O(|δφ̂|²); the wrong sign or
/// no reset would fail the second bound.
#[test]
fn the_attitude_reset_jacobian_is_the_derivative_of_the_reset() {
    use crate::attitude::{exp_rotation_vector, log_rotation_vector};
    let dphi = Vec3::new(0.02, -0.03, 0.05);
    let after = |phi: &Vec3| log_rotation_vector(&(exp_rotation_vector(phi) * exp_rotation_vector(&-dphi)));
    let h = 1e-6;
    let numerical = crate::Mat3::from_fn(|i, j| {
        let mut e = Vec3::zeros();
        e[j] = h;
        (after(&(dphi + e)) - after(&(dphi - e)))[i] / (2.0 * h)
    });
    let g = super::filter::attitude_reset_jacobian(&dphi);
    let size = (g - crate::Mat3::identity()).norm();
    assert!((numerical - crate::Mat3::identity()).norm() > 0.9 * size, "the reset changes the error: {numerical}");
    assert!((numerical - g).norm() < 0.05 * size, "G {g} against the numerical {numerical}");
}
