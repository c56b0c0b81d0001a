//! The time offset between an IMU's clock and GNSS time, from turn rates.
//!
//! A loosely coupled filter needs the IMU samples on the GNSS time base; a recorder that stamps
//! them late by δt makes every manoeuvre look δt late to the filter, which then absorbs the
//! mismatch into attitude and bias errors that show as soon as GNSS is withheld. The offset is
//! observable without any filter: a ground vehicle's yaw rate is seen both by the gyro about
//! the body's down axis and by the rate of change of the GNSS course. For a candidate offset τ
//! (GNSS time = IMU time + τ), the gyro's heading change over the GNSS epochs k−1 … k+1 is
//! compared with the course change over the same epochs; the offset is the τ that minimizes
//! the RMS difference (the mean difference, the gyro's bias, removed), refined by a parabola
//! fitted around the grid minimum.
//!
//! Its σ is that of a slope fit: near the minimum the mean square difference is
//! J(τ) ≈ σ_d² + ⟨ψ̈²⟩ (τ − τ̂)², and an offset error moves each difference by ψ̈ δτ, so
//! σ_τ = σ_d / (√⟨ψ̈²⟩ · √N), with ⟨ψ̈²⟩ the fitted parabola's coefficient. Data with too little turning
//! give a flat curve and a large σ_τ, and are refused.
//!
//! Both sides are smoothed by symmetric (zero-phase) differences, so the smoothing shifts
//! neither in time. Pitch and roll are neglected: the body z rate equals the course rate to
//! cos θ (1.5 % at 10° of slope), which scales the curve but does not move its minimum. Only
//! epochs where the vehicle moves (speed above a threshold at k−2 … k+2) count, since the
//! course of a vehicle at rest is noise.
//!
//! A logger clock running at the wrong rate makes the offset change along the recording:
//! τ(t) = τ₀ − d·(t − t₀) for stamps running d (ppm ×10⁻⁶) fast. [`estimate_clock`] estimates τ
//! in consecutive segments and fits that line by weighted least squares (weights 1/σ²), with
//! the σ of intercept and slope from the normal equations, scaled by √(χ²/dof) when the
//! segments scatter more than their σ say (Press et al., Numerical Recipes, 3rd ed., §15.2,
//! fitting data to a straight line).

use gins_fusion::Vec3;

/// What was found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimeOffsetEstimate {
    /// GNSS time − IMU time (s): add it to the IMU stamps.
    pub offset_s: f64,
    /// Its σ (s), from the curvature of the fit (module docs).
    pub sigma_s: f64,
    /// RMS of the turn-rate difference at that offset (rad/s).
    pub rms_rad_per_s: f64,
    /// The same at offset 0 (rad/s), for comparison.
    pub rms_at_zero_rad_per_s: f64,
    /// GNSS epochs compared.
    pub epochs: usize,
}

/// Why no offset could be estimated.
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
pub enum TimeOffsetError {
    /// Too few moving epochs with neighbours and IMU data around them.
    #[error("only {epochs} moving GNSS epochs with IMU data around them (at least {needed} are needed)")]
    TooFewEpochs {
        /// Found.
        epochs: usize,
        /// Needed.
        needed: usize,
    },
    /// The vehicle hardly turned: the fit is too flat to date anything.
    #[error("σ of the offset {sigma_s:.3} s: too little turning to date the IMU")]
    TooLittleTurning {
        /// σ of the offset the fit gives (s).
        sigma_s: f64,
    },
    /// Too few segments could be dated to fit a clock drift.
    #[error("only {segments} segments could be dated (at least {needed} are needed for a drift)")]
    TooFewSegments {
        /// Dated.
        segments: usize,
        /// Needed.
        needed: usize,
    },
    /// The RMS difference is smallest at the edge of the searched range.
    #[error("no minimum inside ±{search_s} s: the offset is larger, or the data do not show it")]
    AtTheEdge {
        /// The half-width searched (s).
        search_s: f64,
    },
}

/// The IMU clock against GNSS time as a line ([`estimate_clock`]).
#[derive(Debug, Clone, PartialEq)]
pub struct ClockEstimate {
    /// GNSS time − IMU time at the first IMU sample (s).
    pub offset_s: f64,
    /// Its σ (s).
    pub sigma_offset_s: f64,
    /// How fast the IMU stamps run against GNSS time (ppm; positive: fast).
    pub drift_ppm: f64,
    /// Its σ (ppm).
    pub sigma_drift_ppm: f64,
    /// The first IMU sample's time (s), where `offset_s` holds.
    pub reference_t_s: f64,
    /// χ² of the segments about the line, per degree of freedom (about 1 if the line and the
    /// segments' σ explain the scatter).
    pub chi2_per_dof: f64,
    /// Each segment fitted: (its middle, GNSS time s; its offset).
    pub segments: Vec<(f64, TimeOffsetEstimate)>,
    /// Segments with too little turning or too few epochs, left out.
    pub segments_refused: usize,
}

/// Segments needed for a line with a scatter check.
const MIN_SEGMENTS: usize = 3;

/// Epochs needed, and the largest σ of an estimate worth giving (s).
const MIN_EPOCHS: usize = 50;
const MAX_SIGMA_S: f64 = 0.02;
/// Grid step of the search, and the half-width of the parabola fit around its minimum (s).
const STEP_S: f64 = 0.005;
const FIT_S: f64 = 0.1;

/// One GNSS epoch's course rate over its neighbours k−1 … k+1.
#[derive(Debug, Clone, Copy)]
struct CourseRate {
    t_before_s: f64,
    t_after_s: f64,
    rate_rad_per_s: f64,
}

/// Estimate the offset (module docs).
///
/// `imu`: (IMU time s, rate about the body down axis rad/s), in time order. `gnss`: (GNSS
/// time s, position in a local NED frame m), in time order. The search covers ±`search_s`;
/// epochs count where the speed is above `min_speed_m_per_s`.
pub fn estimate(imu: &[(f64, f64)], gnss: &[(f64, Vec3)], search_s: f64, min_speed_m_per_s: f64) -> Result<TimeOffsetEstimate, TimeOffsetError> {
    estimate_on(&integrate(imu), gnss, search_s, min_speed_m_per_s)
}

/// Estimate the offset and the drift of the IMU clock (module docs): the offset of each
/// `segment_s` of GNSS time as [`estimate`] finds it, then the line through them. Inputs as
/// for [`estimate`].
pub fn estimate_clock(imu: &[(f64, f64)], gnss: &[(f64, Vec3)], segment_s: f64, search_s: f64, min_speed_m_per_s: f64) -> Result<ClockEstimate, TimeOffsetError> {
    let heading = integrate(imu);
    let (Some(&(reference_t_s, _)), Some(&(first_s, _)), Some(&(last_s, _))) = (heading.first(), gnss.first(), gnss.last()) else {
        return Err(TimeOffsetError::TooFewEpochs { epochs: 0, needed: MIN_EPOCHS });
    };
    let (mut segments, mut segments_refused) = (Vec::new(), 0);
    let mut start = 0;
    while start < gnss.len() {
        let t_start = first_s + ((gnss[start].0 - first_s) / segment_s).floor() * segment_s;
        let end = start + gnss[start..].partition_point(|g| g.0 < t_start + segment_s);
        match estimate_on(&heading, &gnss[start..end], search_s, min_speed_m_per_s) {
            Ok(e) => segments.push((t_start + 0.5 * segment_s.min(last_s - t_start), e)),
            Err(_) => segments_refused += 1,
        }
        start = end.max(start + 1);
    }
    if segments.len() < MIN_SEGMENTS {
        return Err(TimeOffsetError::TooFewSegments { segments: segments.len(), needed: MIN_SEGMENTS });
    }
    // τ_i = a + b·x_i, x_i = t_i − t₀, weights 1/σ_i²: the sums S, Sx, Sxx, Sy, Sxy and Δ of
    // Numerical Recipes §15.2; σ_a² = Sxx/Δ, σ_b² = S/Δ.
    let (mut s, mut sx, mut sxx, mut sy, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (t, e) in &segments {
        let (w, x, y) = (e.sigma_s.powi(-2), t - reference_t_s, e.offset_s);
        (s, sx, sxx, sy, sxy) = (s + w, sx + w * x, sxx + w * x * x, sy + w * y, sxy + w * x * y);
    }
    let delta = s * sxx - sx * sx;
    let (a, b) = ((sxx * sy - sx * sxy) / delta, (s * sxy - sx * sy) / delta);
    let chi2: f64 = segments.iter().map(|(t, e)| ((e.offset_s - a - b * (t - reference_t_s)) / e.sigma_s).powi(2)).sum();
    let chi2_per_dof = chi2 / (segments.len() - 2) as f64;
    let birge = chi2_per_dof.max(1.0).sqrt();
    Ok(ClockEstimate {
        offset_s: a,
        sigma_offset_s: (sxx / delta).sqrt() * birge,
        drift_ppm: -b * 1e6,
        sigma_drift_ppm: (s / delta).sqrt() * birge * 1e6,
        reference_t_s,
        chi2_per_dof,
        segments,
        segments_refused,
    })
}

/// [`estimate`] on the integrated gyro heading.
fn estimate_on(heading: &[(f64, f64)], gnss: &[(f64, Vec3)], search_s: f64, min_speed_m_per_s: f64) -> Result<TimeOffsetEstimate, TimeOffsetError> {
    let rates = course_rates(gnss, min_speed_m_per_s);
    let cost = |tau: f64| rms_difference(heading, &rates, tau);
    let (rms_at_zero_rad_per_s, n_all) = cost(0.0);
    let steps = (search_s / STEP_S).round() as i64;
    let grid: Vec<(f64, f64, usize)> = (-steps..=steps)
        .map(|i| {
            let tau = i as f64 * STEP_S;
            let (rms, n) = cost(tau);
            (tau, rms, n)
        })
        .collect();
    // Every candidate must compare (nearly) the same epochs, or the RMS values do not compare.
    let n = grid.iter().map(|g| g.2).min().unwrap_or(0);
    if n < MIN_EPOCHS || n * 10 < n_all * 9 {
        return Err(TimeOffsetError::TooFewEpochs { epochs: n, needed: MIN_EPOCHS });
    }
    let best = (0..grid.len()).min_by(|&a, &b| grid[a].1.total_cmp(&grid[b].1)).unwrap_or(0);
    if best == 0 || best == grid.len() - 1 {
        return Err(TimeOffsetError::AtTheEdge { search_s });
    }
    // A parabola fitted by least squares to J = RMS² over ±FIT_S around the grid minimum: the
    // curve's small wiggles (the noise samples entering and leaving as τ moves) average out.
    let u: Vec<(f64, f64)> = grid.iter().filter(|g| (g.0 - grid[best].0).abs() <= FIT_S + 1e-12).map(|g| (g.0 - grid[best].0, g.1 * g.1)).collect();
    let mut normal = nalgebra::Matrix3::<f64>::zeros();
    let mut rhs = nalgebra::Vector3::<f64>::zeros();
    for &(x, j) in &u {
        let basis = nalgebra::Vector3::new(1.0, x, x * x);
        normal += basis * basis.transpose();
        rhs += basis * j;
    }
    let c = normal.lu().solve(&rhs).unwrap_or_else(nalgebra::Vector3::zeros);
    // J ≈ σ_d² + ⟨ψ̈²⟩ (τ − τ̂)²: c[2] = ⟨ψ̈²⟩.
    if c[2] <= 0.0 {
        return Err(TimeOffsetError::TooLittleTurning { sigma_s: f64::INFINITY });
    }
    let offset_s = grid[best].0 + (-c[1] / (2.0 * c[2])).clamp(-FIT_S, FIT_S);
    let (rms, _) = cost(offset_s);
    let sigma_s = rms / (c[2].sqrt() * (n as f64).sqrt());
    if sigma_s > MAX_SIGMA_S {
        return Err(TimeOffsetError::TooLittleTurning { sigma_s });
    }
    Ok(TimeOffsetEstimate { offset_s, sigma_s, rms_rad_per_s: rms, rms_at_zero_rad_per_s, epochs: n })
}

/// The gyro heading Ψ(t) = ∫ω dt (trapezoid) at the IMU times; samples not after the previous
/// one or not finite are skipped.
fn integrate(imu: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut out: Vec<(f64, f64)> = Vec::with_capacity(imu.len());
    let mut last: Option<(f64, f64)> = None;
    for &(t, w) in imu {
        if !t.is_finite() || !w.is_finite() {
            continue;
        }
        match last {
            None => out.push((t, 0.0)),
            Some((t0, w0)) if t > t0 => {
                let psi = out.last().map_or(0.0, |p| p.1) + 0.5 * (w + w0) * (t - t0);
                out.push((t, psi));
            }
            Some(_) => continue,
        }
        last = Some((t, w));
    }
    out
}

/// Ψ at `t` by linear interpolation, or `None` outside the samples.
fn heading_at(heading: &[(f64, f64)], t: f64) -> Option<f64> {
    let i = heading.partition_point(|p| p.0 <= t);
    if i == 0 || i == heading.len() {
        return None;
    }
    let ((t0, p0), (t1, p1)) = (heading[i - 1], heading[i]);
    Some(p0 + (p1 - p0) * (t - t0) / (t1 - t0))
}

/// Course rates at the epochs whose neighbours k−2 … k+2 exist, are evenly spaced (no gap
/// over 1.5× the median interval) and all move faster than `min_speed`. The course at k is
/// that of the central-difference velocity (p_{k+1} − p_{k−1}) / (t_{k+1} − t_{k−1}).
fn course_rates(gnss: &[(f64, Vec3)], min_speed: f64) -> Vec<CourseRate> {
    let mut intervals: Vec<f64> = gnss.windows(2).map(|w| w[1].0 - w[0].0).filter(|d| *d > 0.0).collect();
    if intervals.is_empty() {
        return Vec::new();
    }
    intervals.sort_by(f64::total_cmp);
    let max_gap = 1.5 * intervals[intervals.len() / 2];
    let velocity = |k: usize| {
        let (t0, p0) = gnss[k - 1];
        let (t1, p1) = gnss[k + 1];
        (p1 - p0) / (t1 - t0)
    };
    let mut out = Vec::new();
    for k in 2..gnss.len().saturating_sub(2) {
        let span = &gnss[k - 2..=k + 2];
        if span.windows(2).any(|w| !(w[1].0 - w[0].0 > 0.0 && w[1].0 - w[0].0 <= max_gap)) {
            continue;
        }
        let (v0, v1, v2) = (velocity(k - 1), velocity(k), velocity(k + 1));
        if [v0, v1, v2].iter().any(|v| v.xy().norm() < min_speed) {
            continue;
        }
        let course = |v: Vec3| v.y.atan2(v.x);
        let change = gins_fusion::attitude::wrap_angle(course(v2) - course(v0));
        let (t_before_s, t_after_s) = (gnss[k - 1].0, gnss[k + 1].0);
        let rate_rad_per_s = change / (t_after_s - t_before_s);
        // A non-finite position or time makes a non-finite rate: that epoch is left out.
        if rate_rad_per_s.is_finite() {
            out.push(CourseRate { t_before_s, t_after_s, rate_rad_per_s });
        }
    }
    out
}


/// RMS of (course rate − gyro heading change rate) about its mean, for offset `tau`, and the
/// epochs it covers.
fn rms_difference(heading: &[(f64, f64)], rates: &[CourseRate], tau: f64) -> (f64, usize) {
    let diffs: Vec<f64> = rates
        .iter()
        .filter_map(|r| {
            let a = heading_at(heading, r.t_before_s - tau)?;
            let b = heading_at(heading, r.t_after_s - tau)?;
            Some(r.rate_rad_per_s - (b - a) / (r.t_after_s - r.t_before_s))
        })
        .collect();
    if diffs.is_empty() {
        return (f64::INFINITY, 0);
    }
    let n = diffs.len() as f64;
    let mean = diffs.iter().sum::<f64>() / n;
    ((diffs.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / n).sqrt(), diffs.len())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_distr::{Distribution, Normal};

    /// Gyro z samples and GNSS positions, as [`estimate`] takes them.
    type Recording = (Vec<(f64, f64)>, Vec<(f64, Vec3)>);

    /// A car at 10 m/s weaving (yaw rate 0.3 sin(2πt/20) + 0.2 sin(2πt/7.3) rad/s) for 300 s;
    /// GNSS at 4 Hz with 2 cm of noise; the gyro at 100 Hz on a clock `offset_s` behind GNSS
    /// time, with a 0.003 rad/s bias and 0.02 rad/s of white noise.
    fn drive(offset_s: f64, weaving: f64) -> Recording {
        drive_with_clock(offset_s, 0.0, weaving, 300.0)
    }

    /// [`drive`] for `duration_s`, on an IMU clock whose stamps also run `drift_ppm` fast: the
    /// sample taken at GNSS time `offset_s` + 0.01·i is stamped 0.01·i·(1 + drift·10⁻⁶).
    fn drive_with_clock(offset_s: f64, drift_ppm: f64, weaving: f64, duration_s: f64) -> Recording {
        let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(7);
        let yaw_rate = |t: f64| weaving * (0.3 * (std::f64::consts::TAU * t / 20.0).sin() + 0.2 * (std::f64::consts::TAU * t / 7.3).sin());
        let (dt, speed) = (0.001, 10.0);
        let (mut psi, mut p, mut gnss) = (0.0f64, Vec3::zeros(), Vec::new());
        let pos_noise = Normal::new(0.0, 0.02).unwrap();
        for i in 0..(duration_s / dt).round() as usize {
            let t = i as f64 * dt;
            if i % 250 == 0 {
                gnss.push((t, p + Vec3::new(pos_noise.sample(&mut rng), pos_noise.sample(&mut rng), 0.0)));
            }
            psi += yaw_rate(t + 0.5 * dt) * dt;
            p += speed * dt * Vec3::new(psi.cos(), psi.sin(), 0.0);
        }
        let gyro_noise = Normal::new(0.0, 0.02).unwrap();
        let imu = (0..(duration_s / 0.01).round() as usize)
            .map(|i| i as f64 * 0.01)
            .map(|t| (t * (1.0 + drift_ppm * 1e-6), yaw_rate(t + offset_s) + 0.003 + gyro_noise.sample(&mut rng)))
            .collect();
        (imu, gnss)
    }

    /// The estimate lands within 3σ of the truth, and its σ is the slope-fit σ of the module
    /// docs computed from the known motion: RMS ψ̈ = √((0.3·2π/20)² + (0.2·2π/7.3)²)/√2 =
    /// 0.139 rad/s², σ_d ≈ 0.02 rad/s, N ≈ 1200: about 4 ms.
    #[test]
    fn a_known_offset_is_recovered_within_its_sigma() {
        let tau = std::f64::consts::TAU;
        let yaw_accel_rms = ((0.3 * tau / 20.0f64).powi(2) + (0.2 * tau / 7.3f64).powi(2)).sqrt() / 2f64.sqrt();
        for offset in [-0.17, 0.0, 0.23] {
            let (imu, gnss) = drive(offset, 1.0);
            let e = estimate(&imu, &gnss, 0.5, 3.0).unwrap();
            let sigma = e.rms_rad_per_s / (yaw_accel_rms * (e.epochs as f64).sqrt());
            assert!((e.sigma_s / sigma - 1.0).abs() < 0.2, "σ from the curve {:.4} s, from the motion {sigma:.4} s", e.sigma_s);
            assert!((e.offset_s - offset).abs() < 3.0 * e.sigma_s, "true {offset} s, estimated {e:?}");
            assert!(e.epochs > 1000, "{e:?}");
            if offset != 0.0 {
                assert!(e.rms_rad_per_s < e.rms_at_zero_rad_per_s, "{e:?}");
            }
        }
    }

    #[test]
    fn straight_driving_and_an_offset_beyond_the_search_are_refused() {
        let (imu, gnss) = drive(-0.17, 0.01);
        let straight = estimate(&imu, &gnss, 0.5, 3.0);
        assert!(matches!(straight, Err(TimeOffsetError::TooLittleTurning { .. }) | Err(TimeOffsetError::AtTheEdge { .. })), "{straight:?}");
        let (imu, gnss) = drive(-0.8, 1.0);
        assert!(matches!(estimate(&imu, &gnss, 0.5, 3.0), Err(TimeOffsetError::AtTheEdge { .. })));
        assert!(matches!(estimate(&imu[..100], &gnss, 0.5, 3.0), Err(TimeOffsetError::TooFewEpochs { .. })));
    }

    /// A clock 800 ppm fast (0.48 s over the 600 s) and one without drift: the line through
    /// ten 60 s segments gives both the drift and the offset at the first sample within 3σ,
    /// its σ about what ten segments of ~9 ms each allow (σ_b = σ/(√N·RMS spread of the
    /// segment times) = 0.009/(√10·173 s) ≈ 16 ppm; measured 17), and no more scatter than
    /// the segments' σ allow (χ² per degree of freedom 0.15: their σ are conservative).
    #[test]
    fn a_clock_drift_is_recovered_from_the_segments() {
        for (offset, drift) in [(-0.1, 800.0), (0.05, 0.0)] {
            let (imu, gnss) = drive_with_clock(offset, drift, 1.0, 600.0);
            let c = estimate_clock(&imu, &gnss, 60.0, 1.0, 3.0).unwrap();
            assert_eq!((c.segments.len(), c.segments_refused), (10, 0), "{c:?}");
            assert!((c.drift_ppm - drift).abs() < 3.0 * c.sigma_drift_ppm && c.sigma_drift_ppm < 25.0, "true {drift} ppm: {c:?}");
            assert!((c.offset_s - offset).abs() < 3.0 * c.sigma_offset_s && c.sigma_offset_s < 0.01, "true {offset} s: {c:?}");
            assert!(c.chi2_per_dof < 3.0, "{c:?}");
        }
        // One offset for the whole drifting file lands in its middle, not at its start.
        let (imu, gnss) = drive_with_clock(-0.1, 800.0, 1.0, 600.0);
        let one = estimate(&imu, &gnss, 1.0, 3.0).unwrap();
        assert!((one.offset_s - (-0.1 - 800e-6 * 300.0)).abs() < 0.03, "{one:?}");
        // Straight driving dates no segment.
        let (imu, gnss) = drive_with_clock(-0.1, 800.0, 0.01, 600.0);
        assert!(matches!(estimate_clock(&imu, &gnss, 60.0, 1.0, 3.0), Err(TimeOffsetError::TooFewSegments { segments: 0, .. })));
    }

    /// Non-finite samples and positions cost only the epochs around them.
    #[test]
    fn non_finite_input_costs_only_its_epochs() {
        let (mut imu, mut gnss) = drive(-0.17, 1.0);
        imu[5000].1 = f64::NAN;
        gnss[300].1.x = f64::NAN;
        gnss[600].0 = f64::INFINITY;
        let e = estimate(&imu, &gnss, 0.5, 3.0).unwrap();
        assert!((e.offset_s + 0.17).abs() < 3.0 * e.sigma_s && e.epochs > 1000, "{e:?}");
    }
}
