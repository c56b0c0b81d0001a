//! The paper's error budget (Tables 3 and 4): navigation errors after a given time caused by a
//! constant gyro drift or accelerometer error alone, on a stationary, level IMU.
//!
//! Each figure is computed twice:
//! - **mechanized**: the full nonlinear strapdown ([`gins_fusion::strapdown`]) fed with the exact
//!   stationary increments ([`gins_fusion::sim::body_rates`]) plus the one constant error on the
//!   x (north-pointing) sensor, started from the true state; the horizontal position and
//!   velocity error at the end are reported;
//! - **analytic**: the closed-form single-channel Schuler error model
//!   (Titterton & Weston 2004 §12.3.3, eqs. 12.11–12.12; Groves 2013 §14.2.4):
//!   gyro drift ε: δv = R ε (1 − cos ω_s t), δp = R ε (t − sin(ω_s t)/ω_s);
//!   accelerometer bias b: δv = (b/ω_s) sin ω_s t, δp = (b/ω_s²)(1 − cos ω_s t);
//!   ω_s = √(g/R). For t ≪ 84 min these are g ε t²/2, g ε t³/6 and b t, b t²/2.

use gins_fusion::attitude::Euler;
use gins_fusion::earth::{curvilinear_difference_n, Geodetic, LocalEarth};
use gins_fusion::imu::ImuSample;
use gins_fusion::sim::{body_rates, Kinematics};
use gins_fusion::strapdown::{NavState, Strapdown, StrapdownConfig};
use gins_fusion::units;
use gins_fusion::Vec3;

/// The paper's Table 3: gyro drift (°/h) → (position error m, velocity error m/s) after 2 min.
pub const PAPER_TABLE_3: [(f64, f64, f64); 3] = [(10.0, 140.0, 3.5), (100.0, 1400.0, 35.0), (1000.0, 14000.0, 350.0)];
/// The paper's Table 4: accelerometer error (g) → (position error m, velocity error m/s) after
/// 2 min.
pub const PAPER_TABLE_4: [(f64, f64, f64); 3] = [(1e-4, 16.0, 0.18), (1e-3, 160.0, 1.8), (1e-2, 1600.0, 18.0)];
/// The paper's tables are for 2 minutes.
pub const PAPER_DURATION_S: f64 = 120.0;

/// Where the budget is computed: Tula (the authors' university), 54.2° N.
pub fn default_site() -> Geodetic {
    Geodetic::from_deg(54.2, 37.6, 200.0)
}

/// Navigation errors from one error source.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ErrorPair {
    /// Horizontal position error (m).
    pub position_m: f64,
    /// Horizontal velocity error (m/s).
    pub velocity_m_per_s: f64,
}

/// Run the full mechanization for `duration_s` at `rate_hz` on a stationary, level IMU at
/// `site` whose sensors are perfect except for constant biases (rad/s, m/s²) in the body frame.
pub fn mechanized(site: &Geodetic, duration_s: f64, rate_hz: f64, gyro_bias_b: Vec3, accel_bias_b: Vec3) -> ErrorPair {
    let at_rest = Kinematics {
        v_eb_n: Vec3::zeros(),
        a_eb_n: Vec3::zeros(),
        euler: Euler { yaw_rad: 0.0, pitch_rad: 0.0, roll_rad: 0.0 },
        euler_rates: Vec3::zeros(),
    };
    let (omega_ib_b, f_ib_b) = body_rates(&at_rest, site);
    let truth = NavState { t_s: 0.0, position: *site, v_eb_n: Vec3::zeros(), q_nb: at_rest.euler.to_q_nb() };
    let mut strapdown = Strapdown::new(truth, StrapdownConfig::default());
    let dt = 1.0 / rate_hz;
    let n = (duration_s * rate_hz).round() as u64;
    for k in 1..=n {
        let sample = ImuSample::from_rates(k as f64 * dt, dt, omega_ib_b + gyro_bias_b, f_ib_b + accel_bias_b);
        // The samples are constructed finite and increasing: a refusal here is a bug.
        strapdown.step(&sample).expect("budget samples are valid by construction");
    }
    let end = strapdown.state();
    ErrorPair {
        position_m: curvilinear_difference_n(&end.position, site).xy().norm(),
        velocity_m_per_s: end.v_eb_n.xy().norm(),
    }
}

/// Schuler radius and frequency at a site: R = √(R_N R_E) + h, ω_s = √(g/R).
fn schuler(site: &Geodetic) -> (f64, f64) {
    let e = LocalEarth::at(site.lat_rad, site.h_m);
    let r = (e.radii.meridian_m * e.radii.transverse_m).sqrt() + site.h_m;
    (r, (e.g_n.z / r).sqrt())
}

/// Closed-form errors from a horizontal gyro drift ε (rad/s) after t (module docs).
pub fn analytic_gyro(site: &Geodetic, drift_rad_per_s: f64, t_s: f64) -> ErrorPair {
    let (r, ws) = schuler(site);
    ErrorPair {
        position_m: r * drift_rad_per_s * (t_s - (ws * t_s).sin() / ws),
        velocity_m_per_s: r * drift_rad_per_s * (1.0 - (ws * t_s).cos()),
    }
}

/// Closed-form errors from a horizontal accelerometer bias b (m/s²) after t (module docs).
pub fn analytic_accel(site: &Geodetic, bias_m_per_s2: f64, t_s: f64) -> ErrorPair {
    let (_, ws) = schuler(site);
    ErrorPair {
        position_m: bias_m_per_s2 / (ws * ws) * (1.0 - (ws * t_s).cos()),
        velocity_m_per_s: bias_m_per_s2 / ws * (ws * t_s).sin(),
    }
}

/// The constant error and duration that a (position, velocity) pair implies for a constant
/// acceleration error: δv = b t and δp = b t²/2 give t = 2 δp / δv and b = δv / t.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImpliedError {
    /// t = 2 δp / δv (s).
    pub duration_s: f64,
    /// b = δv / t (m/s²).
    pub error_m_per_s2: f64,
}

/// What a paper row implies if it came from a constant acceleration error (see
/// [`ImpliedError`]). For Table 4 it is the key to the disagreement with the mechanization.
pub fn implied_constant_error(pair: &ErrorPair) -> ImpliedError {
    let duration_s = 2.0 * pair.position_m / pair.velocity_m_per_s;
    ImpliedError { duration_s, error_m_per_s2: pair.velocity_m_per_s / duration_s }
}

/// One row of the reproduced tables.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BudgetRow {
    /// The error source's size: °/h for gyros, g for accelerometers.
    pub magnitude: f64,
    /// From the mechanization.
    pub mechanized: ErrorPair,
    /// From the closed form.
    pub analytic: ErrorPair,
    /// As printed in the paper.
    pub paper: ErrorPair,
}

/// Both tables, reproduced.
#[derive(Debug, Clone, PartialEq)]
pub struct Budget {
    /// Duration (s).
    pub duration_s: f64,
    /// Table 3 rows.
    pub gyro: Vec<BudgetRow>,
    /// Table 4 rows.
    pub accel: Vec<BudgetRow>,
    /// Normal gravity at the site (m/s²), which the mechanization uses.
    pub gravity_m_per_s2: f64,
}

/// IMU rate of the mechanized runs (Hz): far above anything a stationary run needs.
const BUDGET_RATE_HZ: f64 = 100.0;

/// Reproduce Tables 3 and 4 for `duration_s` at `site`. The paper's figures are for 120 s and
/// are shown scaled to nothing: at other durations compare the mechanized and analytic columns.
pub fn tables(site: &Geodetic, duration_s: f64) -> Budget {
    let paper = |p: f64, v: f64| ErrorPair { position_m: p, velocity_m_per_s: v };
    let gyro = PAPER_TABLE_3
        .iter()
        .map(|&(deg_per_h, p, v)| {
            let drift = deg_per_h * units::DEG_PER_H;
            BudgetRow {
                magnitude: deg_per_h,
                mechanized: mechanized(site, duration_s, BUDGET_RATE_HZ, Vec3::new(drift, 0.0, 0.0), Vec3::zeros()),
                analytic: analytic_gyro(site, drift, duration_s),
                paper: paper(p, v),
            }
        })
        .collect();
    let accel = PAPER_TABLE_4
        .iter()
        .map(|&(g, p, v)| {
            let bias = g * units::G0;
            BudgetRow {
                magnitude: g,
                mechanized: mechanized(site, duration_s, BUDGET_RATE_HZ, Vec3::zeros(), Vec3::new(bias, 0.0, 0.0)),
                analytic: analytic_accel(site, bias, duration_s),
                paper: paper(p, v),
            }
        })
        .collect();
    let gravity_m_per_s2 = LocalEarth::at(site.lat_rad, site.h_m).g_n.z;
    Budget { duration_s, gyro, accel, gravity_m_per_s2 }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs()
    }

    #[test]
    fn an_error_free_stationary_imu_stays_put() {
        let e = mechanized(&default_site(), 120.0, 100.0, Vec3::zeros(), Vec3::zeros());
        assert!(e.position_m < 1e-6 && e.velocity_m_per_s < 1e-8, "{e:?}");
    }

    #[test]
    fn mechanization_agrees_with_the_schuler_closed_form() {
        let b = tables(&default_site(), PAPER_DURATION_S);
        // Small tilts (10 and 100 °/h: 0.33° and 3.3° after 2 min; every accelerometer row):
        // the linear closed form holds to 1 %.
        let small = b.gyro[..2].iter().chain(b.accel.iter());
        for row in small {
            assert!(rel(row.mechanized.position_m, row.analytic.position_m) < 0.01, "{row:?}");
            assert!(rel(row.mechanized.velocity_m_per_s, row.analytic.velocity_m_per_s) < 0.01, "{row:?}");
        }
        // At 1000 °/h the tilt reaches 33°: the mechanization follows the large-angle
        // δv = g(1 − cos εt)/ε, not the linear g ε t²/2 of the closed form and the paper.
        let row = &b.gyro[2];
        let eps = 1000.0 * units::DEG_PER_H;
        let g = LocalEarth::at(default_site().lat_rad, default_site().h_m).g_n.z;
        let large_angle_v = g * (1.0 - (eps * 120.0).cos()) / eps;
        assert!(rel(row.mechanized.velocity_m_per_s, large_angle_v) < 0.01, "{row:?} vs {large_angle_v}");
        assert!(row.mechanized.velocity_m_per_s < 0.98 * row.analytic.velocity_m_per_s);
    }

    #[test]
    fn table_3_is_reproduced_and_table_4_is_not() {
        let b = tables(&default_site(), PAPER_DURATION_S);
        // Gyro drift: the paper's g·ε·t³/6 and g·ε·t²/2, within its rounding (≈ 3 %).
        for row in &b.gyro {
            assert!(rel(row.mechanized.position_m, row.paper.position_m) < 0.05, "{row:?}");
            assert!(rel(row.mechanized.velocity_m_per_s, row.paper.velocity_m_per_s) < 0.05, "{row:?}");
        }
        // Accelerometer bias: b·t and b·t²/2 give 0.118 m/s and 7.06 m per 1e-4 g after 2 min,
        // well below the paper's 0.18 and 16. The paper's pairs are consistent with each other
        // only for t = 2p/v ≈ 178 s and b ≈ 1e-3 m/s² (1e-4 g with g = 10): Table 4 is a
        // 3-minute table. This test pins that so the disagreement is not silently "fixed".
        for row in &b.accel {
            let ratio_v = row.paper.velocity_m_per_s / row.mechanized.velocity_m_per_s;
            assert!((1.45..1.6).contains(&ratio_v), "velocity ratio {ratio_v}");
            let implied = implied_constant_error(&row.paper);
            assert!((implied.duration_s - 180.0).abs() < 5.0, "{implied:?}");
            assert!((implied.error_m_per_s2 / (row.magnitude * 10.0) - 1.0).abs() < 0.03, "{implied:?}");
        }
        // And Table 3 is the linear model with g = 10 m/s²: g ε t²/2 = 3.49 m/s for 10 °/h.
        let linear_v = 10.0 * 10.0 * units::DEG_PER_H * 120.0 * 120.0 / 2.0;
        assert!((linear_v - 3.5).abs() < 0.02, "{linear_v}");
    }
}
