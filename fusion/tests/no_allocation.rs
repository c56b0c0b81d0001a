//! The mechanization and the filter allocate nothing per sample: a counting
//! global allocator watches 10 000 strapdown steps with the sensor model applied to each, then
//! the ESKF propagating its covariance (faer's products) at every sample and fusing a GNSS
//! position every 40. One test, so no other test allocates while the counter runs.

use gins_fusion::eskf::measurement::GnssPosition;
use gins_fusion::eskf::process::ProcessNoise;
use gins_fusion::eskf::state::N;
use gins_fusion::eskf::{ErrorStateFilter, Nominal};
use gins_fusion::imu::model::ImuErrorModel;
use gins_fusion::imu::spec::Catalog;
use gins_fusion::sim::{Scenario, TruthGenerator};
use gins_fusion::strapdown::{Strapdown, StrapdownConfig};
use gins_fusion::Vec3;
use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

struct Counting;
static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

#[test]
fn strapdown_sensor_model_and_filter_do_not_allocate_per_sample() {
    let scenario: Scenario = toml::from_str(include_str!("../../config/scenarios/uav-survey.toml")).unwrap();
    let trajectory = scenario.trajectory().unwrap();
    let catalog: Catalog = toml::from_str(include_str!("../../config/sensors.toml")).unwrap();
    let mut unit = ImuErrorModel::new(&catalog.resolve("bmi088").unwrap(), 3);
    let truth = TruthGenerator::new(&trajectory, 1.0 / scenario.imu_rate_hz);
    let mut sd = Strapdown::new(truth.initial_state(), StrapdownConfig::default());
    let epochs: Vec<_> = truth.skip(12_000).take(10_000).collect();
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    for e in &epochs {
        let measured = unit.apply(&e.imu).unwrap();
        sd.step(&measured).unwrap();
    }
    let after = ALLOCATIONS.load(Ordering::Relaxed);
    assert_eq!(after - before, 0, "allocations during 10 000 strapdown samples");

    let spec = catalog.resolve("bmi088").unwrap();
    let mut filter = ErrorStateFilter::new(Nominal::new(epochs[0].state), &[1e-2; N], ProcessNoise::from_spec(&spec, true), 1);
    // The first product may set up faer's kernel dispatch once; per sample, nothing.
    filter.propagate(&epochs[1].imu).unwrap();
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    for (k, e) in epochs.iter().enumerate().skip(2) {
        filter.propagate(&e.imu).unwrap();
        if k % 40 == 0 {
            let fix = GnssPosition { position: e.state.position, sigma_n_m: Vec3::repeat(0.5), lever_b_m: Vec3::zeros(), accel_n_m_per_s2: Vec3::zeros() };
            filter.update(&fix.linearize(filter.nominal()), Some(1e3)).unwrap();
        }
    }
    let after = ALLOCATIONS.load(Ordering::Relaxed);
    assert_eq!(after - before, 0, "allocations during 10 000 filter samples");
}
