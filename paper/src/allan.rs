//! Allan deviation and the noise terms read from it.
//!
//! The overlapping Allan variance of a rate signal from its increments (IEEE Std 952-1997,
//! Annex C; Riley, *Handbook of Frequency Stability Analysis*, NIST SP 1065, eq. 12):
//!
//! ```text
//! θ_j = Σ_{i<j} Δ_i,   τ = m·dt,
//! σ²(τ) = Σ_{j=0}^{N−2m} (θ_{j+2m} − 2θ_{j+m} + θ_j)² / (2 τ² (N − 2m + 1))
//! ```
//!
//! Reading the noise terms (IEEE Std 952 Table C.1): white rate noise (ARW / VRW) N gives
//! σ(τ) = N/√τ; bias instability B gives a floor 0.664·B. [`white_noise_density`] fits the
//! −½ slope on a range of τ; [`bias_instability`] removes that white part and reads the floor
//! on another range. The ranges are the caller's: where each term dominates depends on the
//! sensor.

use gins_fusion::imu::spec::FLICKER_FLOOR_FACTOR;

/// One point of an Allan deviation curve.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct AllanPoint {
    /// Averaging time τ (s).
    pub tau_s: f64,
    /// Allan deviation at τ (units of the rate).
    pub adev: f64,
    /// Number of overlapping second differences behind it.
    pub terms: usize,
}

/// Cluster sizes m, log-spaced with `per_decade` per decade, up to a tenth of the record
/// (beyond which the estimate has fewer than ~10 independent clusters).
pub fn log_spaced_clusters(n_samples: usize, per_decade: usize) -> Vec<usize> {
    let max_m = n_samples / 10;
    let mut out = Vec::new();
    let mut i = 0u32;
    loop {
        let m = 10f64.powf(i as f64 / per_decade as f64).round() as usize;
        if m > max_m {
            break;
        }
        if out.last() != Some(&m) {
            out.push(m);
        }
        i += 1;
    }
    out
}

/// Overlapping Allan deviation of the rate whose increments over `dt_s` are `increments`.
pub fn overlapping_adev(increments: &[f64], dt_s: f64, clusters: &[usize]) -> Vec<AllanPoint> {
    let mut theta = Vec::with_capacity(increments.len() + 1);
    theta.push(0.0);
    let mut sum = 0.0;
    for d in increments {
        sum += d;
        theta.push(sum);
    }
    let n = increments.len();
    clusters
        .iter()
        .filter(|&&m| m > 0 && 2 * m <= n)
        .map(|&m| {
            let terms = n - 2 * m + 1;
            let ss: f64 = (0..terms)
                .map(|j| {
                    let d = theta[j + 2 * m] - 2.0 * theta[j + m] + theta[j];
                    d * d
                })
                .sum();
            let tau_s = m as f64 * dt_s;
            AllanPoint { tau_s, adev: (ss / (2.0 * tau_s * tau_s * terms as f64)).sqrt(), terms }
        })
        .collect()
}

/// White-noise density N (rate·√s) from the points with τ in [tau_min, tau_max]: the
/// geometric mean of σ(τ)·√τ (the least-squares fit of a −½ slope in log–log).
pub fn white_noise_density(points: &[AllanPoint], tau_min_s: f64, tau_max_s: f64) -> Option<f64> {
    let logs: Vec<f64> = points
        .iter()
        .filter(|p| p.tau_s >= tau_min_s && p.tau_s <= tau_max_s && p.adev > 0.0)
        .map(|p| (p.adev * p.tau_s.sqrt()).ln())
        .collect();
    (!logs.is_empty()).then(|| (logs.iter().sum::<f64>() / logs.len() as f64).exp())
}

/// Bias instability B from the floor of σ(τ) after the white part N²/τ is removed, over τ in
/// [tau_min, tau_max]: B = max √(σ² − N²/τ) / 0.664.
pub fn bias_instability(
    points: &[AllanPoint],
    white_density: f64,
    tau_min_s: f64,
    tau_max_s: f64,
) -> Option<f64> {
    points
        .iter()
        .filter(|p| p.tau_s >= tau_min_s && p.tau_s <= tau_max_s)
        .map(|p| (p.adev * p.adev - white_density * white_density / p.tau_s).max(0.0).sqrt())
        .fold(None, |best: Option<f64>, v| Some(best.map_or(v, |b| b.max(v))))
        .map(|floor| floor / FLICKER_FLOOR_FACTOR)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ramp_has_zero_allan_deviation_and_a_square_wave_a_known_one() {
        // A constant rate (bias) is invisible to the Allan variance.
        let inc = vec![0.3; 1000];
        assert!(overlapping_adev(&inc, 0.01, &[1, 10, 100]).iter().all(|p| p.adev < 1e-12));
        // Alternating ±a: at m = 1 the second difference is ±2a·dt, so σ = √2·a.
        let a = 0.5;
        let inc: Vec<f64> = (0..1000).map(|i| if i % 2 == 0 { a * 0.01 } else { -a * 0.01 }).collect();
        let p = overlapping_adev(&inc, 0.01, &[1]);
        assert!((p[0].adev - 2f64.sqrt() * a).abs() < 1e-9, "{}", p[0].adev);
    }

    #[test]
    fn clusters_are_log_spaced_and_bounded() {
        let m = log_spaced_clusters(100_000, 5);
        assert_eq!(m[0], 1);
        assert!(m.windows(2).all(|w| w[1] > w[0]));
        assert!(*m.last().unwrap() <= 10_000);
    }
}
