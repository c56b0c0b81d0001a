//! Strapdown benchmarks: one mechanization step, and the simulator's truth generation per
//! sample. Run with `cargo bench -p gins-fusion`. Target: < 150 ns per step.

use divan::{black_box, Bencher};
use gins_fusion::earth::Geodetic;
use gins_fusion::imu::ImuSample;
use gins_fusion::sim::{Scenario, TruthGenerator};
use gins_fusion::strapdown::{NavState, Strapdown, StrapdownConfig};
use gins_fusion::{Quat, Vec3};

fn main() {
    divan::main();
}

/// One strapdown step on a maneuvering-like sample (all correction terms non-zero).
#[divan::bench(sample_count = 200, sample_size = 1000)]
fn strapdown_step(bencher: Bencher) {
    let start = NavState {
        t_s: 0.0,
        position: Geodetic::from_deg(54.2, 37.6, 300.0),
        v_eb_n: Vec3::new(20.0, 5.0, -1.0),
        q_nb: Quat::from_euler_angles(0.1, 0.05, 0.3),
    };
    let mut sd = Strapdown::new(start, StrapdownConfig::default());
    let dt = 0.005;
    let mut t = 0.0;
    bencher.bench_local(|| {
        t += dt;
        let s = ImuSample {
            t_s: t,
            dt_s: dt,
            dtheta_b_rad: Vec3::new(1e-4, -2e-4, 5e-4),
            dv_b_m_per_s: Vec3::new(0.01, 0.002, -0.049),
        };
        *black_box(&mut sd).step(black_box(&s)).unwrap()
    });
}

/// Simulator: truth state and exact increments for one sample of the UAV scenario.
#[divan::bench(sample_count = 50, sample_size = 1000)]
fn truth_sample(bencher: Bencher) {
    let scenario: Scenario = toml::from_str(include_str!("../../config/scenarios/uav-survey.toml")).unwrap();
    let trajectory = scenario.trajectory().unwrap();
    let mut truth = TruthGenerator::new(&trajectory, 1.0 / scenario.imu_rate_hz).cycle();
    bencher.bench_local(|| black_box(truth.next()));
}
