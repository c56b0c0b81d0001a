//! The sensor model's noise, read back with the Allan deviation: a simulated unit at rest must
//! show the catalog's random walk and bias instability (within 10 %, fixed seed).
//!
//! Record: 48 h at 20 Hz. At the Gauss–Markov peak (τ ≈ 1.89·τ_c = 189 s) that is ≈ 900
//! independent clusters, an ADEV estimation error of ≈ 2–3 % (Riley, NIST SP 1065, §5.2.5),
//! well inside the 10 % bound; the white part is read at τ = 0.5…5 s, where the GM
//! contributes < 1 % of the variance.

use gins_paper::allan::{bias_instability, log_spaced_clusters, overlapping_adev, white_noise_density};
use gins_fusion::imu::model::ImuErrorModel;
use gins_fusion::imu::spec::Catalog;
use gins_fusion::imu::ImuSample;
use gins_fusion::{units, Vec3};

const CATALOG: &str = include_str!("../../config/sensors.toml");

#[test]
fn allan_deviation_recovers_the_catalog_noise_of_adis16465() {
    let catalog: Catalog = toml::from_str(CATALOG).expect("catalog parses");
    let spec = catalog.resolve("adis16465").expect("adis16465 is in the catalog");
    let mut unit = ImuErrorModel::new(&spec, 20261214);
    let (rate_hz, hours) = (20.0, 48.0);
    let dt = 1.0 / rate_hz;
    let n = (hours * 3600.0 * rate_hz) as usize;
    let mut gyro_x = Vec::with_capacity(n);
    let mut accel_y = Vec::with_capacity(n);
    for k in 1..=n {
        // At rest in a non-rotating, gravity-free test frame: only the sensor errors remain.
        let exact = ImuSample::from_rates(k as f64 * dt, dt, Vec3::zeros(), Vec3::zeros());
        let m = unit.apply(&exact).expect("valid input");
        gyro_x.push(m.dtheta_b_rad.x);
        accel_y.push(m.dv_b_m_per_s.y);
    }
    let clusters = log_spaced_clusters(n, 10);

    let gyro = overlapping_adev(&gyro_x, dt, &clusters);
    let arw = white_noise_density(&gyro, 0.5, 5.0).unwrap() / units::DEG_PER_SQRT_H;
    let bi = bias_instability(&gyro, arw * units::DEG_PER_SQRT_H, 20.0, 2000.0).unwrap() / units::DEG_PER_H;
    println!("gyro: ARW {arw:.4} deg/sqrt(h) (catalog 0.15), BI {bi:.3} deg/h (catalog 2.0)");
    assert!((arw / 0.15 - 1.0).abs() < 0.10, "ARW {arw}");
    assert!((bi / 2.0 - 1.0).abs() < 0.10, "bias instability {bi}");

    let accel = overlapping_adev(&accel_y, dt, &clusters);
    let vrw = white_noise_density(&accel, 0.5, 5.0).unwrap() / units::M_PER_S_PER_SQRT_H;
    let bi = bias_instability(&accel, vrw * units::M_PER_S_PER_SQRT_H, 20.0, 2000.0).unwrap() / units::MICRO_G;
    println!("accel: VRW {vrw:.5} m/s/sqrt(h) (catalog 0.012), BI {bi:.3} ug (catalog 3.6)");
    assert!((vrw / 0.012 - 1.0).abs() < 0.10, "VRW {vrw}");
    assert!((bi / 3.6 - 1.0).abs() < 0.10, "bias instability {bi}");
}

#[test]
fn the_shipped_catalog_is_valid_and_complete() {
    let catalog: Catalog = toml::from_str(CATALOG).expect("catalog parses");
    catalog.validate().expect("every entry converts");
    // Every accelerometer row of the paper's Table 1 and every gyro column of Table 2.
    for a in ["ADXL150", "ADXL105", "ADXL190", "ADXL202", "XMMFA1000", "MMAS250", "MMAS500"] {
        assert!(catalog.accel.iter().any(|x| x.name == a), "Table 1 row {a} missing");
    }
    for g in ["ADXRS150", "BAE-50", "BAE-200", "BAE-75", "Epson-100", "O-Navi-150", "MEMSens-150", "MEMSens-300", "MEMSens-1200"] {
        assert!(catalog.gyro.iter().any(|x| x.name == g), "Table 2 column {g} missing");
    }
    for imu in ["adis16465", "bmi088", "icm42688p", "ism330dhcx"] {
        catalog.resolve(imu).expect("current IMU present");
    }
}

#[test]
fn an_unknown_catalog_key_is_an_error_naming_it() {
    let bad = CATALOG.replacen("bias_deg_per_s = 0.05", "bias_deg_per_sec = 0.05", 1);
    let err = toml::from_str::<Catalog>(&bad).unwrap_err().to_string();
    assert!(err.contains("bias_deg_per_sec"), "{err}");
}
