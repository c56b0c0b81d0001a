//! ESKF benchmarks at the full error state (`eskf::state::N`, 46): strapdown + covariance
//! propagation per IMU sample (covariance every sample, and every 4th), and one GNSS position
//! update. Run with `cargo bench -p gins-fusion --bench eskf`;
//! the figures are in README.md.

use divan::{black_box, Bencher};
use gins_fusion::attitude::Euler;
use gins_fusion::earth::Geodetic;
use gins_fusion::eskf::measurement::GnssPosition;
use gins_fusion::eskf::process::ProcessNoise;
use gins_fusion::eskf::state::N;
use gins_fusion::eskf::{ErrorStateFilter, Nominal};
use gins_fusion::imu::spec::Catalog;
use gins_fusion::imu::ImuSample;
use gins_fusion::strapdown::NavState;
use gins_fusion::Vec3;

fn main() {
    divan::main();
}

fn filter(covariance_every: u32) -> ErrorStateFilter {
    let catalog: Catalog = toml::from_str(include_str!("../../config/sensors.toml")).unwrap();
    let spec = catalog.resolve("icm42688p").unwrap();
    let noise = ProcessNoise::from_spec(&spec, true);
    let nominal = Nominal::new(NavState {
        t_s: 0.0,
        position: Geodetic::from_deg(54.2, 37.6, 300.0),
        v_eb_n: Vec3::new(20.0, 5.0, -1.0),
        q_nb: Euler::from_deg(30.0, 2.0, 10.0).to_q_nb(),
    });
    let p0 = [1e-2; N];
    ErrorStateFilter::new(nominal, &p0, noise, covariance_every)
}

/// Strapdown + covariance propagation, per IMU sample.
#[divan::bench(args = [1, 4], sample_count = 100, sample_size = 200)]
fn propagate(bencher: Bencher, covariance_every: u32) {
    let mut f = filter(covariance_every);
    let dt = 0.005;
    let mut t = 0.0;
    bencher.bench_local(|| {
        t += dt;
        let s = ImuSample { t_s: t, dt_s: dt, dtheta_b_rad: Vec3::new(1e-4, -2e-4, 5e-4), dv_b_m_per_s: Vec3::new(0.01, 0.002, -0.049) };
        black_box(&mut f).propagate(black_box(&s)).unwrap();
    });
}

/// One GNSS position update (Joseph form), gated.
#[divan::bench(sample_count = 100, sample_size = 100)]
fn gnss_position_update(bencher: Bencher) {
    let mut f = filter(1);
    let position = f.nominal().nav.position;
    bencher.bench_local(|| {
        let m = GnssPosition { position, sigma_n_m: Vec3::repeat(1.5), lever_b_m: Vec3::new(0.1, 0.0, -0.2), accel_n_m_per_s2: Vec3::zeros() }.linearize(f.nominal());
        black_box(black_box(&mut f).update(&m, Some(1e9)));
    });
}

