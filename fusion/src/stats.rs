//! Statistics for consistency checks, gates and alignment. Quantiles: the standard normal
//! (Acklam's rational approximation, relative error < 1.2·10⁻⁹) and chi-square (exact closed
//! forms for 1–3 degrees of freedom where the gates live; Wilson–Hilferty for more, which is
//! accurate to < 0.5 % for k ≥ 10 — the NEES bounds of many Monte Carlo runs). And
//! [`BatchMeans`], the error of a mean of a correlated series.

use crate::Vec3;

/// The p-quantile of the standard normal distribution, p ∈ (0, 1).
pub fn normal_quantile(p: f64) -> f64 {
    const A: [f64; 6] = [-3.969683028665376e1, 2.209460984245205e2, -2.759285104469687e2, 1.38357751867269e2, -3.066479806614716e1, 2.506628277459239];
    const B: [f64; 5] = [-5.447609879822406e1, 1.615858368580409e2, -1.556989798598866e2, 6.680131188771972e1, -1.328068155288572e1];
    const C: [f64; 6] = [-7.784894002430293e-3, -3.223964580411365e-1, -2.400758277161838, -2.549732539343734, 4.374664141464968, 2.938163982698783];
    const D: [f64; 4] = [7.784695709041462e-3, 3.224671290700398e-1, 2.445134137142996, 3.754408661907416];
    let low = 0.02425;
    if p <= 0.0 {
        return f64::NEG_INFINITY;
    }
    if p >= 1.0 {
        return f64::INFINITY;
    }
    let tail = |q: f64| (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5]) / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0);
    if p < low {
        tail((-2.0 * p.ln()).sqrt())
    } else if p > 1.0 - low {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    }
}

/// The p-quantile of the chi-square distribution with `k` degrees of freedom.
pub fn chi2_quantile(p: f64, k: usize) -> f64 {
    match k {
        0 => 0.0,
        1 => {
            let z = normal_quantile(0.5 + 0.5 * p);
            z * z
        }
        2 => -2.0 * (1.0 - p).ln(),
        _ if k < 10 => {
            // Invert the CDF by bisection on the regularized lower incomplete gamma function.
            let (mut lo, mut hi) = (0.0, (k as f64) * 10.0 + 100.0);
            for _ in 0..200 {
                let mid = 0.5 * (lo + hi);
                if chi2_cdf(mid, k) < p {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            0.5 * (lo + hi)
        }
        _ => {
            let kf = k as f64;
            let z = normal_quantile(p);
            let a = 2.0 / (9.0 * kf);
            kf * (1.0 - a + z * a.sqrt()).powi(3)
        }
    }
}

/// Chi-square CDF for small integer k by the series of the lower incomplete gamma function.
fn chi2_cdf(x: f64, k: usize) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    let s = k as f64 / 2.0;
    let z = x / 2.0;
    // P(s, z) = z^s e^{−z} / Γ(s+1) · Σ z^n / ((s+1)…(s+n))
    let mut term = 1.0;
    let mut sum = 1.0;
    for n in 1..500 {
        term *= z / (s + n as f64);
        sum += term;
        if term < 1e-16 * sum {
            break;
        }
    }
    (s * z.ln() - z - ln_gamma(s + 1.0)).exp() * sum
}

/// ln Γ(x) for x > 0 (Lanczos, g = 7, n = 9).
fn ln_gamma(x: f64) -> f64 {
    const G: [f64; 9] = [0.999_999_999_999_809_9, 676.5203681218851, -1259.1392167224028, 771.323_428_777_653_1, -176.615_029_162_140_6, 12.507343278686905, -0.13857109526572012, 9.984_369_578_019_572e-6, 1.5056327351493116e-7];
    let x = x - 1.0;
    let mut a = G[0];
    let t = x + 7.5;
    for (i, g) in G.iter().enumerate().skip(1) {
        a += g / (x + i as f64);
    }
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + a.ln()
}

/// The standard error of a time-average of a serially correlated vector series, by the method
/// of batch means (Law & Kelton, Simulation Modeling and Analysis, ch. 9): the record is cut
/// into batches of `batch_s`, and the spread of the batch means, over √(number of batches), is
/// the error of their mean. Per-sample σ/√n is right only for white noise; a vibration faster
/// than a batch averages out inside each batch and leaves the batch means alone — the rest
/// period of a car with its engine running, whose 31 Hz shake is 6× the white-noise level of
/// its slower drift.
///
/// Values enter as integrals over their sample (a rate times its interval, i.e. an angle
/// increment), so unequal intervals weigh right; an unfinished last batch is left out.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BatchMeans {
    batch_s: f64,
    sum: Vec3,
    span_s: f64,
    batches: u32,
    mean: Vec3,
    m2: Vec3,
}

impl BatchMeans {
    /// Batches of `batch_s` seconds.
    pub fn new(batch_s: f64) -> Self {
        Self { batch_s, sum: Vec3::zeros(), span_s: 0.0, batches: 0, mean: Vec3::zeros(), m2: Vec3::zeros() }
    }

    /// One sample: the value integrated over its interval `dt_s`.
    pub fn push(&mut self, integral: Vec3, dt_s: f64) {
        self.sum += integral;
        self.span_s += dt_s;
        if self.span_s >= self.batch_s {
            // Welford's update with the batch's mean.
            let x = self.sum / self.span_s;
            self.batches += 1;
            let delta = x - self.mean;
            self.mean += delta / f64::from(self.batches);
            self.m2 += delta.component_mul(&(x - self.mean));
            (self.sum, self.span_s) = (Vec3::zeros(), 0.0);
        }
    }

    /// Completed batches.
    pub fn batches(&self) -> u32 {
        self.batches
    }

    /// The standard error of the mean, per component: √(s² / k) with s² the batch means'
    /// sample variance over k batches; `None` below two batches.
    pub fn standard_error(&self) -> Option<Vec3> {
        let k = f64::from(self.batches);
        (self.batches >= 2).then(|| (self.m2 / ((k - 1.0) * k)).map(f64::sqrt))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// White noise: the batch-means error agrees with σ/√n within the χ² spread of its 49
    /// degrees of freedom (±40 % covers 99.9 %). A 31.3 Hz vibration 30 times stronger than that
    /// noise raises it 2.5× (measured; what is left of a part cycle in each batch, about
    /// 1/(π f T) of the amplitude), where σ/√n grows 23×.
    #[test]
    fn batch_means_see_through_a_fast_vibration() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
        let normal = Normal::new(0.0, 1.0).unwrap();
        let (dt, n, sigma) = (0.01, 5000, 0.002);
        let mut white = BatchMeans::new(1.0);
        let mut shaken = BatchMeans::new(1.0);
        let (mut sum2, mut shaken_sum2) = (0.0, 0.0);
        for k in 0..n {
            let w = sigma * normal.sample(&mut rng);
            let v = w + 30.0 * sigma * (2.0 * std::f64::consts::PI * 31.3 * k as f64 * dt).sin();
            white.push(Vec3::repeat(w * dt), dt);
            shaken.push(Vec3::repeat(v * dt), dt);
            sum2 += w * w;
            shaken_sum2 += v * v;
        }
        let per_sample = |s2: f64| (s2 / n as f64).sqrt() / (n as f64).sqrt();
        let (e_white, e_shaken) = (white.standard_error().unwrap().x, shaken.standard_error().unwrap().x);
        assert_eq!(white.batches(), 50);
        assert!((e_white / per_sample(sum2) - 1.0).abs() < 0.4, "white: {e_white:.2e} against σ/√n {:.2e}", per_sample(sum2));
        assert!(e_shaken < 3.0 * e_white, "shaken: {e_shaken:.2e} against {e_white:.2e} without the shake");
        assert!(per_sample(shaken_sum2) > 8.0 * e_shaken, "σ/√n {:.2e} against {e_shaken:.2e}", per_sample(shaken_sum2));
        assert!(BatchMeans::new(1.0).standard_error().is_none());
    }

    #[test]
    fn known_quantiles() {
        assert!((normal_quantile(0.975) - 1.959_963_985).abs() < 1e-8);
        assert!((normal_quantile(0.001) + 3.090_232_306).abs() < 1e-8);
        for (p, k, q) in [(0.95, 1, 3.841_458_821), (0.95, 2, 5.991_464_547), (0.95, 3, 7.814_727_903), (0.999, 3, 16.266_236_19), (0.9999, 3, 21.107_513_19), (0.05, 3, 0.351_846_318), (0.95, 9, 16.918_977_6)] {
            let got = chi2_quantile(p, k);
            assert!((got - q).abs() < 1e-6 * q.max(1.0), "chi2({p}, {k}) = {got}, expected {q}");
        }
        // Wilson–Hilferty for many degrees of freedom (k = 90: 65.647 and 118.136 at 2.5/97.5 %).
        assert!((chi2_quantile(0.025, 90) - 65.647).abs() < 0.05);
        assert!((chi2_quantile(0.975, 90) - 118.136).abs() < 0.05);
    }
}
