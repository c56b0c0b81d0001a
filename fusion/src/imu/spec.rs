//! Sensor specifications in datasheet units — the rows of the catalog `config/sensors.toml` —
//! and their conversion to SI, once, into [`AxisModel`].
//!
//! Every key carries its unit. White noise may be given either as a random walk (ARW °/√h,
//! VRW m/s/√h, as tactical datasheets print it) or as a noise density (°/s/√Hz, µg/√Hz, as
//! consumer datasheets print it) — exactly one of the two.
//!
//! **Bias instability** is the datasheet figure B: the flat floor of the Allan deviation is
//! 0.664·B (IEEE Std 952-1997, Annex C). gins models it as a first-order Gauss–Markov process
//! with correlation time τ_c; its stationary σ is chosen so that the GM's Allan
//! deviation peaks at 0.664·B ([`gauss_markov_sigma_for_instability`]).
//!
//! **Random draws.** Turn-on bias, scale-factor error and misalignment are 1σ values; each
//! simulated unit draws its own constants from them ([`super::model`]).

use crate::units;
use serde::Deserialize;

/// The Allan-deviation floor of flicker bias noise is 0.664·B (IEEE Std 952-1997, C.1.4).
pub const FLICKER_FLOOR_FACTOR: f64 = 0.664;

/// Allan variance of a first-order Gauss–Markov process of stationary σ² and correlation time
/// τ_c at averaging time T, with x = T/τ_c: σ²_A = σ²/x² · (2x − 3 + 4e^{−x} − e^{−2x}).
/// Derived from R(τ) = σ² e^{−|τ|/τ_c} as Var(ȳ) − Cov(ȳ₁, ȳ₂); the same as IEEE Std 952
/// Table C.2 in other symbols.
pub fn gauss_markov_allan_variance(sigma: f64, tau_c_s: f64, t_s: f64) -> f64 {
    let x = t_s / tau_c_s;
    if x < 1e-2 {
        // Series σ²·(2x/3 − x²/2 + 7x³/30 − x⁴/12): the closed form cancels for T ≪ τ_c.
        return sigma * sigma * x * (2.0 / 3.0 - x / 2.0 + 7.0 * x * x / 30.0 - x * x * x / 12.0);
    }
    let e = (-x).exp();
    sigma * sigma * (2.0 * x - 3.0 + 4.0 * e - e * e) / (x * x)
}

/// The peak of the GM Allan deviation per unit σ, and the T/τ_c where it occurs
/// (≈ 0.618 at ≈ 1.89).
pub fn gauss_markov_allan_peak() -> (f64, f64) {
    // Golden-section search of the unimodal curve on x ∈ [0.5, 5].
    let f = |x: f64| gauss_markov_allan_variance(1.0, 1.0, x);
    let (mut a, mut b) = (0.5f64, 5.0f64);
    let g = (5f64.sqrt() - 1.0) / 2.0;
    for _ in 0..100 {
        let c = b - g * (b - a);
        let d = a + g * (b - a);
        if f(c) > f(d) {
            b = d;
        } else {
            a = c;
        }
    }
    let x = 0.5 * (a + b);
    (f(x).sqrt(), x)
}

/// The stationary σ of a GM process whose Allan deviation peaks at the flicker floor 0.664·B.
pub fn gauss_markov_sigma_for_instability(bias_instability: f64) -> f64 {
    FLICKER_FLOOR_FACTOR * bias_instability / gauss_markov_allan_peak().0
}

/// One sensor axis's error model in SI (rad/s for gyros, m/s² for accelerometers).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct AxisModel {
    /// Measurement range ±(rad/s or m/s²); the output saturates there.
    pub range: f64,
    /// Turn-on bias, 1σ (rad/s or m/s²).
    pub bias_sigma: f64,
    /// Datasheet bias instability B (rad/s or m/s²).
    pub bias_instability: f64,
    /// Correlation time of the Gauss–Markov bias (s).
    pub bias_correlation_s: f64,
    /// White noise density: ARW in rad/√s, or VRW in m/s/√s.
    pub noise_density: f64,
    /// Bias random walk: rad/s/√s or m/s²/√s.
    pub bias_random_walk: f64,
    /// Scale-factor error, 1σ (ratio).
    pub scale_factor_sigma: f64,
    /// Nonlinearity as a fraction of full scale at full scale.
    pub nonlinearity: f64,
    /// Axis misalignment, 1σ per off-diagonal element (rad).
    pub misalignment_sigma: f64,
    /// Bandwidth (Hz); 0 = wider than any sample rate used.
    pub bandwidth_hz: f64,
    /// Order of the built-in low-pass (2 or 4).
    pub filter_order: u32,
    /// Output quantum of the rate (LSB, rad/s or m/s²); 0 = none.
    pub quantum: f64,
}

impl AxisModel {
    /// A perfect sensor of unlimited range.
    pub fn ideal() -> Self {
        Self {
            range: f64::INFINITY,
            bias_sigma: 0.0,
            bias_instability: 0.0,
            bias_correlation_s: 1.0,
            noise_density: 0.0,
            bias_random_walk: 0.0,
            scale_factor_sigma: 0.0,
            nonlinearity: 0.0,
            misalignment_sigma: 0.0,
            bandwidth_hz: 0.0,
            filter_order: 2,
            quantum: 0.0,
        }
    }

    /// Stationary σ of the Gauss–Markov bias that reproduces the bias instability.
    pub fn gauss_markov_sigma(&self) -> f64 {
        gauss_markov_sigma_for_instability(self.bias_instability)
    }
}

/// Why a catalog entry is not usable.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SpecError {
    /// White noise was given twice or not at all.
    #[error("sensor '{sensor}': give exactly one of {a} and {b}")]
    NoiseKeys {
        /// Sensor name.
        sensor: String,
        /// First key.
        a: &'static str,
        /// Second key.
        b: &'static str,
    },
    /// A value was negative, zero where it may not be, or not finite.
    #[error("sensor '{sensor}': {key} = {value} is not valid ({why})")]
    Value {
        /// Sensor name.
        sensor: String,
        /// The key.
        key: &'static str,
        /// The value given.
        value: f64,
        /// What is required.
        why: &'static str,
    },
    /// An IMU names a part that is not in the catalog.
    #[error("imu '{imu}': no {kind} named '{part}' in the catalog")]
    UnknownPart {
        /// The IMU entry.
        imu: String,
        /// "gyro" or "accel".
        kind: &'static str,
        /// The missing name.
        part: String,
    },
    /// No IMU of that name.
    #[error("no IMU named '{0}' in the catalog")]
    UnknownImu(String),
}

/// A gyro in datasheet units (a column of the paper's Table 2, or a current part).
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct GyroSpec {
    /// Catalog name.
    pub name: String,
    /// Maker and part, for people.
    #[serde(default)]
    pub description: String,
    /// Where the figures come from (paper table, datasheet revision).
    pub source: String,
    /// Figures not in the source, and what was assumed for them.
    #[serde(default)]
    pub assumptions: String,
    /// Range ±°/s.
    pub range_deg_per_s: f64,
    /// Turn-on bias (zero-rate offset), 1σ, °/s. The paper's "дрейф нуля".
    pub bias_deg_per_s: f64,
    /// In-run bias instability, °/h.
    pub bias_instability_deg_per_h: f64,
    /// Correlation time of the bias instability, s.
    pub bias_correlation_s: f64,
    /// Angle random walk, °/√h (exclusive with `noise_density_deg_per_s_per_sqrt_hz`).
    #[serde(default)]
    pub arw_deg_per_sqrt_h: Option<f64>,
    /// Rate noise density, °/s/√Hz (exclusive with `arw_deg_per_sqrt_h`).
    #[serde(default)]
    pub noise_density_deg_per_s_per_sqrt_hz: Option<f64>,
    /// Rate random walk, °/h/√h.
    #[serde(default)]
    pub rrw_deg_per_h_per_sqrt_h: f64,
    /// Scale-factor error, 1σ, ppm.
    pub scale_factor_ppm: f64,
    /// Nonlinearity, % of full scale.
    pub nonlinearity_percent_fs: f64,
    /// Axis misalignment, 1σ, mrad.
    pub misalignment_mrad: f64,
    /// Bandwidth, Hz.
    pub bandwidth_hz: f64,
    /// Order of the low-pass at the bandwidth (2 or 4).
    #[serde(default = "default_filter_order")]
    pub filter_order: u32,
    /// Output resolution (LSB), °/s; 0 = not modelled.
    #[serde(default)]
    pub quantization_deg_per_s: f64,
}

/// An accelerometer in datasheet units (a row of the paper's Table 1, or a current part).
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct AccelSpec {
    /// Catalog name.
    pub name: String,
    /// Maker and part, for people.
    #[serde(default)]
    pub description: String,
    /// Where the figures come from.
    pub source: String,
    /// Figures not in the source, and what was assumed for them.
    #[serde(default)]
    pub assumptions: String,
    /// Range ±g.
    pub range_g: f64,
    /// Turn-on bias (zero-g offset), 1σ, mg.
    pub bias_mg: f64,
    /// In-run bias instability, µg.
    pub bias_instability_ug: f64,
    /// Correlation time of the bias instability, s.
    pub bias_correlation_s: f64,
    /// Noise density, µg/√Hz (exclusive with `vrw_m_per_s_per_sqrt_h`).
    #[serde(default)]
    pub noise_density_ug_per_sqrt_hz: Option<f64>,
    /// Velocity random walk, m/s/√h (exclusive with `noise_density_ug_per_sqrt_hz`).
    #[serde(default)]
    pub vrw_m_per_s_per_sqrt_h: Option<f64>,
    /// Acceleration (bias) random walk, µg/√h.
    #[serde(default)]
    pub bias_random_walk_ug_per_sqrt_h: f64,
    /// Scale-factor error, 1σ, ppm.
    pub scale_factor_ppm: f64,
    /// Nonlinearity, % of full scale.
    pub nonlinearity_percent_fs: f64,
    /// Axis misalignment, 1σ, mrad.
    pub misalignment_mrad: f64,
    /// Bandwidth, Hz.
    pub bandwidth_hz: f64,
    /// Order of the low-pass at the bandwidth (2 or 4).
    #[serde(default = "default_filter_order")]
    pub filter_order: u32,
    /// Output resolution (LSB), mg; 0 = not modelled.
    #[serde(default)]
    pub quantization_mg: f64,
}

fn default_filter_order() -> u32 {
    2
}

/// An IMU of the catalog: a gyro triad and an accelerometer triad, by part name.
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct ImuEntry {
    /// IMU name (what `--sensor` takes).
    pub name: String,
    /// For people.
    #[serde(default)]
    pub description: String,
    /// Gyro part name.
    pub gyro: String,
    /// Accelerometer part name.
    pub accel: String,
}

/// The whole catalog (`config/sensors.toml`).
#[derive(Debug, Clone, PartialEq, Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct Catalog {
    /// Gyros.
    #[serde(default)]
    pub gyro: Vec<GyroSpec>,
    /// Accelerometers.
    #[serde(default)]
    pub accel: Vec<AccelSpec>,
    /// IMUs combining one of each.
    #[serde(default)]
    pub imu: Vec<ImuEntry>,
}

/// A resolved IMU: both triads' models in SI.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ImuSpec {
    /// IMU name.
    pub name: String,
    /// Gyro triad (rad/s units).
    pub gyro: AxisModel,
    /// Accelerometer triad (m/s² units).
    pub accel: AxisModel,
}

impl ImuSpec {
    /// A perfect IMU.
    pub fn ideal() -> Self {
        Self { name: "ideal".into(), gyro: AxisModel::ideal(), accel: AxisModel::ideal() }
    }
}

fn check(sensor: &str, key: &'static str, value: f64, positive: bool) -> Result<f64, SpecError> {
    let ok = value.is_finite() && if positive { value > 0.0 } else { value >= 0.0 };
    if ok {
        Ok(value)
    } else {
        let why = if positive { "must be finite and > 0" } else { "must be finite and ≥ 0" };
        Err(SpecError::Value { sensor: sensor.into(), key, value, why })
    }
}

fn one_of(
    sensor: &str,
    a: (&'static str, Option<f64>, f64),
    b: (&'static str, Option<f64>, f64),
) -> Result<f64, SpecError> {
    match (a.1, b.1) {
        (Some(v), None) => Ok(check(sensor, a.0, v, false)? * a.2),
        (None, Some(v)) => Ok(check(sensor, b.0, v, false)? * b.2),
        _ => Err(SpecError::NoiseKeys { sensor: sensor.into(), a: a.0, b: b.0 }),
    }
}

fn check_order(sensor: &str, order: u32) -> Result<u32, SpecError> {
    if order == 2 || order == 4 {
        Ok(order)
    } else {
        Err(SpecError::Value {
            sensor: sensor.into(),
            key: "filter_order",
            value: order as f64,
            why: "must be 2 or 4",
        })
    }
}

impl GyroSpec {
    /// Datasheet units → SI, validating every figure.
    pub fn to_model(&self) -> Result<AxisModel, SpecError> {
        let n = self.name.as_str();
        Ok(AxisModel {
            range: check(n, "range_deg_per_s", self.range_deg_per_s, true)? * units::DEG_PER_S,
            bias_sigma: check(n, "bias_deg_per_s", self.bias_deg_per_s, false)? * units::DEG_PER_S,
            bias_instability: check(n, "bias_instability_deg_per_h", self.bias_instability_deg_per_h, false)?
                * units::DEG_PER_H,
            bias_correlation_s: check(n, "bias_correlation_s", self.bias_correlation_s, true)?,
            noise_density: one_of(
                n,
                ("arw_deg_per_sqrt_h", self.arw_deg_per_sqrt_h, units::DEG_PER_SQRT_H),
                (
                    "noise_density_deg_per_s_per_sqrt_hz",
                    self.noise_density_deg_per_s_per_sqrt_hz,
                    units::DEG_PER_S_PER_SQRT_HZ,
                ),
            )?,
            bias_random_walk: check(n, "rrw_deg_per_h_per_sqrt_h", self.rrw_deg_per_h_per_sqrt_h, false)?
                * units::DEG_PER_H_PER_SQRT_H,
            scale_factor_sigma: check(n, "scale_factor_ppm", self.scale_factor_ppm, false)? * units::PPM,
            nonlinearity: check(n, "nonlinearity_percent_fs", self.nonlinearity_percent_fs, false)?
                * units::PERCENT,
            misalignment_sigma: check(n, "misalignment_mrad", self.misalignment_mrad, false)?
                * units::MILLI_RAD,
            bandwidth_hz: check(n, "bandwidth_hz", self.bandwidth_hz, false)?,
            filter_order: check_order(n, self.filter_order)?,
            quantum: check(n, "quantization_deg_per_s", self.quantization_deg_per_s, false)?
                * units::DEG_PER_S,
        })
    }

    /// White noise as ARW (°/√h), whichever way the datasheet gave it.
    pub fn arw_deg_per_sqrt_h(&self) -> Option<f64> {
        self.arw_deg_per_sqrt_h.or(self.noise_density_deg_per_s_per_sqrt_hz.map(|d| d * 60.0))
    }
}

impl AccelSpec {
    /// Datasheet units → SI, validating every figure.
    pub fn to_model(&self) -> Result<AxisModel, SpecError> {
        let n = self.name.as_str();
        Ok(AxisModel {
            range: check(n, "range_g", self.range_g, true)? * units::GRAV,
            bias_sigma: check(n, "bias_mg", self.bias_mg, false)? * units::MILLI_G,
            bias_instability: check(n, "bias_instability_ug", self.bias_instability_ug, false)?
                * units::MICRO_G,
            bias_correlation_s: check(n, "bias_correlation_s", self.bias_correlation_s, true)?,
            noise_density: one_of(
                n,
                ("noise_density_ug_per_sqrt_hz", self.noise_density_ug_per_sqrt_hz, units::MICRO_G_PER_SQRT_HZ),
                ("vrw_m_per_s_per_sqrt_h", self.vrw_m_per_s_per_sqrt_h, units::M_PER_S_PER_SQRT_H),
            )?,
            bias_random_walk: check(
                n,
                "bias_random_walk_ug_per_sqrt_h",
                self.bias_random_walk_ug_per_sqrt_h,
                false,
            )? * units::MICRO_G_PER_SQRT_H,
            scale_factor_sigma: check(n, "scale_factor_ppm", self.scale_factor_ppm, false)? * units::PPM,
            nonlinearity: check(n, "nonlinearity_percent_fs", self.nonlinearity_percent_fs, false)?
                * units::PERCENT,
            misalignment_sigma: check(n, "misalignment_mrad", self.misalignment_mrad, false)?
                * units::MILLI_RAD,
            bandwidth_hz: check(n, "bandwidth_hz", self.bandwidth_hz, false)?,
            filter_order: check_order(n, self.filter_order)?,
            quantum: check(n, "quantization_mg", self.quantization_mg, false)? * units::MILLI_G,
        })
    }

    /// White noise as a density (µg/√Hz), whichever way the datasheet gave it.
    pub fn noise_density_ug_per_sqrt_hz(&self) -> Option<f64> {
        self.noise_density_ug_per_sqrt_hz
            .or(self.vrw_m_per_s_per_sqrt_h.map(|v| v * units::M_PER_S_PER_SQRT_H / units::MICRO_G))
    }
}

impl Catalog {
    /// Check every entry (units, ranges, references) so that errors surface at load.
    pub fn validate(&self) -> Result<(), SpecError> {
        for g in &self.gyro {
            g.to_model()?;
        }
        for a in &self.accel {
            a.to_model()?;
        }
        for imu in &self.imu {
            self.resolve(&imu.name)?;
        }
        Ok(())
    }

    /// The IMU of that name with both triads converted to SI.
    pub fn resolve(&self, imu_name: &str) -> Result<ImuSpec, SpecError> {
        let entry = self
            .imu
            .iter()
            .find(|i| i.name == imu_name)
            .ok_or_else(|| SpecError::UnknownImu(imu_name.into()))?;
        let unknown = |kind, part: &str| SpecError::UnknownPart {
            imu: entry.name.clone(),
            kind,
            part: part.into(),
        };
        let gyro = self.gyro.iter().find(|g| g.name == entry.gyro).ok_or_else(|| unknown("gyro", &entry.gyro))?;
        let accel =
            self.accel.iter().find(|a| a.name == entry.accel).ok_or_else(|| unknown("accel", &entry.accel))?;
        Ok(ImuSpec { name: entry.name.clone(), gyro: gyro.to_model()?, accel: accel.to_model()? })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gauss_markov_allan_peak_matches_the_known_constants() {
        // The literature's peak (IEEE Std 952 Table C.2; El-Sheimy et al. 2008) is
        // 0.437·√(q_c τ_c) at T ≈ 1.89 τ_c, with q_c = 2σ²/τ_c: 0.437·√2 σ = 0.618 σ.
        let (peak, x) = gauss_markov_allan_peak();
        assert!((peak - 0.437 * 2f64.sqrt()).abs() < 2e-3, "peak {peak}");
        assert!((x - 1.89).abs() < 0.02, "at {x}");
        // Short-T limit behaves like a rate random walk: σ²_A ≈ (2σ²/τ_c)·T/3.
        let v = gauss_markov_allan_variance(2.0, 100.0, 0.001);
        let rrw_like = 2.0 * 4.0 / 100.0 * 0.001 / 3.0;
        assert!((v - rrw_like).abs() < 1e-4 * rrw_like);
        // The series and the closed form meet continuously at x = 1e-2.
        let below = gauss_markov_allan_variance(1.0, 1.0, 1e-2 * (1.0 - 1e-12));
        let above = gauss_markov_allan_variance(1.0, 1.0, 1e-2 * (1.0 + 1e-12));
        assert!((below - above).abs() < 1e-9 * below, "{below} vs {above}");
    }

    #[test]
    fn noise_given_twice_is_refused() {
        let mut g = GyroSpec {
            name: "x".into(),
            description: String::new(),
            source: "test".into(),
            assumptions: String::new(),
            range_deg_per_s: 100.0,
            bias_deg_per_s: 0.1,
            bias_instability_deg_per_h: 5.0,
            bias_correlation_s: 100.0,
            arw_deg_per_sqrt_h: Some(0.2),
            noise_density_deg_per_s_per_sqrt_hz: Some(0.01),
            rrw_deg_per_h_per_sqrt_h: 0.0,
            scale_factor_ppm: 100.0,
            nonlinearity_percent_fs: 0.1,
            misalignment_mrad: 1.0,
            bandwidth_hz: 50.0,
            filter_order: 2,
            quantization_deg_per_s: 0.0,
        };
        assert!(matches!(g.to_model(), Err(SpecError::NoiseKeys { .. })));
        g.noise_density_deg_per_s_per_sqrt_hz = None;
        let m = g.to_model().unwrap();
        assert!((m.noise_density - 0.2 * units::DEG / 60.0).abs() < 1e-18);
        g.range_deg_per_s = -1.0;
        assert!(matches!(g.to_model(), Err(SpecError::Value { key: "range_deg_per_s", .. })));
    }
}
