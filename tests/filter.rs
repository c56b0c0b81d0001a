//! The ESKF proven on simulated experiments: consistency over Monte Carlo runs,
//! delayed fixes, outliers and reacquisition. Fixed seeds; every bound is stated where it is
//! checked. The sensor is the consumer ICM-42688-P with the errors the filter models (biases,
//! instability, white noise, scale factors), the receiver 5 Hz with white noise and a metre of
//! Gauss–Markov wander over a minute, as a single-point receiver errs and as the filter models
//! a 3D fix (`gins_fusion::nav::installation`) — a filter's consistency is a statement about
//! its own model.

use gins::config::{load_catalog, load_scenario};
use gins::eval::experiment::{fly, monte_carlo, modelled_errors_only, run_once, summarize, Experiment};
use gins_fusion::nav::NavigatorConfig;
use gins_gnss::outage::{OutageSchedule, Window};
use gins_gnss::sim::SimReceiverConfig;

fn experiment(outages: Vec<(f64, f64)>) -> Experiment {
    let scenario = load_scenario("uav-survey").unwrap();
    let sensor = modelled_errors_only(&load_catalog(None).unwrap().resolve("icm42688p").unwrap());
    let mut receiver = SimReceiverConfig::typical(5.0);
    receiver.outages = OutageSchedule::Windows {
        windows: outages.into_iter().map(|(start_s, duration_s)| Window { start_s, duration_s }).collect(),
    };
    Experiment {
        navigator: NavigatorConfig::for_sensor(&sensor, scenario.vehicle),
        scenario,
        sensor,
        receiver,
        sample_every_s: 1.0,
        fuse_at_arrival: false,
        start_s: 0.0,
    }
}

/// Outages of 10, 30 and 60 s in the survey legs.
const OUTAGES: [(f64, f64); 3] = [(218.0, 10.0), (392.0, 30.0), (566.0, 60.0)];

/// 30 runs: the time-averaged ANEES of position, velocity and attitude inside the two-sided
/// 95 % chi-square interval for 30 runs (per degree of freedom: χ²(0.025, 90)/90 = 0.729 …
/// χ²(0.975, 90)/90 = 1.313); the mean NIS of the fused positions inside its interval for that
/// many updates; and at the end of every outage length the 95th percentile of the horizontal
/// error below the filter's predicted 3σ (σ_h = √(σ_N² + σ_E²)).
#[test]
fn thirty_runs_are_consistent() {
    let x = experiment(OUTAGES.to_vec());
    let (report, _, _) = monte_carlo(&x, 1000..=1029, 0, || {}).unwrap();
    assert_consistent("icm42688p, modelled errors", &report);
    // The receiver reports √(1.5² + 1²) = 1.80 m per axis; the navigator takes at most half of
    // it as wander (0.90 m, against the truth's 1 m) and the rest, 1.56 m, as white noise,
    // against the truth's 1.5 m (`gins_fusion::nav::installation`). The fix-to-fix innovation
    // is mostly the white part, so the NIS per dof is near 1.5² / 1.56² = 0.926. The interval
    // for ~115 000 updates is ±0.5 %: a tolerance of 2 % covers the correlation between
    // successive innovations, which the chi-square interval ignores.
    let expected = 1.5f64.powi(2) / (1.8f64.powi(2) - 0.9f64.powi(2));
    assert!((report.consistency.nis - expected).abs() < 0.02, "NIS {} against {expected}", report.consistency.nis);
    for o in &report.outages {
        assert_eq!(o.windows, 30);
    }
}

/// The time-averaged ANEES of position, velocity and attitude inside the report's bounds,
/// and at the end of every outage length the p95 of the horizontal error below the predicted
/// 3σ_h.
fn assert_consistent(label: &str, report: &gins::eval::experiment::Report) {
    let c = &report.consistency;
    println!("{label}: NEES {:?} bounds {:?} inside {:?}; NIS {} bounds {:?}", c.nees, c.bounds, c.nees_inside, c.nis, c.nis_bounds);
    for (block, v) in ["position", "velocity", "attitude"].iter().zip(c.nees) {
        assert!((c.bounds[0]..=c.bounds[1]).contains(&v), "{label}: {block} ANEES {v} outside {:?}", c.bounds);
    }
    for o in &report.outages {
        println!("{o:?}");
        assert!(o.final_horizontal_m_p95 < 3.0 * o.predicted_sigma_horizontal_m, "{label}: {o:?}");
    }
}

/// The same 30 runs with every error of catalog part `name` the simulator knows —
/// misalignment (which the filter estimates), nonlinearity, quantization and bandwidth (which
/// it does not, beyond measuring the white noise at its rest) — inside the same bounds; one
/// test per class of part (the consumer ICM-42688-P and BMI088, the industrial
/// ADIS16465), so that they run in parallel.
fn thirty_runs_with_every_sensor_error(name: &str) {
    let mut x = experiment(OUTAGES.to_vec());
    x.sensor = load_catalog(None).unwrap().resolve(name).unwrap();
    x.navigator = NavigatorConfig::for_sensor(&x.sensor, x.scenario.vehicle);
    let (report, _, _) = monte_carlo(&x, 1000..=1029, 0, || {}).unwrap();
    assert_consistent(name, &report);
}

#[test]
fn thirty_runs_with_every_sensor_error_are_consistent() {
    thirty_runs_with_every_sensor_error("icm42688p");
}

#[test]
fn thirty_runs_of_the_bmi088_with_every_sensor_error_are_consistent() {
    thirty_runs_with_every_sensor_error("bmi088");
}

#[test]
fn thirty_runs_of_the_adis16465_with_every_sensor_error_are_consistent() {
    thirty_runs_with_every_sensor_error("adis16465");
}

/// The consumer ICM-42688-P joined in flight, straight and level (200 s) and in a 9 °/s turn
/// (220 s): 10 runs' ANEES of position, velocity and the body's attitude inside the two-sided
/// 95 % interval for 10 runs, and every outage's p95 inside 3σ_h. It rests on
/// the gyro misalignment estimated as its symmetric part, with the triad's rotation against
/// the body a consider parameter (`gins_fusion::eskf::filter` docs): with all six gyro
/// cross-axis terms estimated the attitude ANEES here was 2.17 and 3.57, overconfident along
/// the exactly unobservable common rotation (docs/datasets.md, "Joined in flight").
#[test]
fn joined_in_flight_the_consumer_imu_is_consistent() {
    for start_s in [200.0, 220.0] {
        let mut x = experiment(OUTAGES.to_vec());
        x.start_s = start_s;
        let (report, _, _) = monte_carlo(&x, 1000..=1009, 0, || {}).unwrap();
        assert_consistent(&format!("icm42688p joined at {start_s} s"), &report);
    }
}

/// The same start over 30 seeds (1–30, as `gins sim --runs 30 --start-s 200`): ANEES inside
/// the 30-run interval. Seed 21's gyro z-bias (0.68 °/s, 1.4σ of the turn-on) was learnt only
/// to 0.39 ± 0.03 °/s while each yaw found again by velocity matching replaced the filter's,
/// throwing away what the bias had done to it: 44° of yaw error, and attitude ANEES 1.81 over
/// the 30 in `gins sim`. Fused as a yaw measurement (`realign_unsure_yaw`), the bias is learnt
/// to 0.683 °/s.
#[test]
fn thirty_in_flight_joins_learn_the_gyro_bias_from_each_yaw_found_again() {
    let mut x = experiment(OUTAGES.to_vec());
    x.start_s = 200.0;
    let (report, _, _) = monte_carlo(&x, 1..=30, 0, || {}).unwrap();
    assert_consistent("icm42688p joined at 200 s, 30 seeds", &report);
}

/// Each aid source's status tallies what the navigator counted: joined at 200 s (no latency,
/// so no rewind takes an update back), every position update fused is in the GNSS aid's
/// tally, and every yaw found again by velocity matching in the yaw aid's (the heading source
/// is the course, so none came from the bank, which would replace the yaw instead).
#[test]
fn the_aid_sources_status_tallies_their_updates() {
    let mut x = experiment(OUTAGES.to_vec());
    x.start_s = 200.0;
    let r = run_once(&x, 3).unwrap();
    let (c, s) = (r.counters, r.aid_status);
    assert!(c.gnss_fused > 1000 && c.yaw_realignments > 0, "{c:?}");
    assert_eq!(s.gnss_position.fused_count, c.gnss_fused, "{s:?}");
    assert_eq!(s.yaw.fused_count + s.yaw.refused_count, c.yaw_realignments, "{s:?}");
    assert!(s.gnss_position.last_fused_s.is_some_and(|t| t > 600.0) && s.gnss_position.test_ratio < 1.0, "{s:?}");
}

/// A receiver 150 ms late: fused at the time of validity by rewinding, the errors stay within
/// 10 % of the zero-latency case; stamped with the arrival time instead (at 18–22 m/s a 150 ms
/// lag is a ~3 m along-track error), the time-tag state finds the lag from the survey's turns
/// and climbs (`gins_fusion::nav::installation`), and they stay within 10 % as well.
#[test]
fn delayed_fixes_are_fused_at_their_time_of_validity() {
    let runs = 4;
    let rms = |x: &Experiment| {
        let results = fly(x, 2000..=2000 + runs - 1, 0, || {}, |r| r).unwrap();
        let r = summarize(&results);
        let delayed: u64 = results.iter().map(|r| r.counters.delayed_fused).sum();
        (r.rms_horizontal_m_with_gnss, r.outages.iter().map(|o| o.max_horizontal_m_mean).collect::<Vec<_>>(), delayed)
    };
    let base = experiment(OUTAGES.to_vec());
    let mut late = base.clone();
    late.receiver.latency_s = 0.15;
    let mut naive = late.clone();
    naive.fuse_at_arrival = true;
    let (rms0, out0, _) = rms(&base);
    let (rms1, out1, delayed) = rms(&late);
    let (rms2, _, _) = rms(&naive);
    println!("RMS with GNSS: no latency {rms0:.3} m, 150 ms rewound {rms1:.3} m, at arrival {rms2:.3} m; outages {out0:?} vs {out1:?}");
    assert!(delayed > 1000, "fixes were rewound: {delayed}");
    assert!((rms1 / rms0 - 1.0).abs() < 0.10, "{rms1} vs {rms0}");
    for (a, b) in out0.iter().zip(&out1) {
        assert!((b / a - 1.0).abs() < 0.10, "outage error {b} vs {a}");
    }
    assert!((rms2 / rms1 - 1.0).abs() < 0.10, "stamped at arrival, the time tag is found: {rms2} vs {rms1}");
}

/// 1 % of the fixes jump by 50 m: at least 95 % of them are rejected and the error
/// statistics stay within 10 % of the clean runs.
#[test]
fn outliers_are_rejected_without_harm() {
    let runs = 4;
    let clean = experiment(OUTAGES.to_vec());
    let mut dirty = clean.clone();
    dirty.receiver.outlier_probability = 0.01;
    dirty.receiver.outlier_m = 50.0;
    let go = |x: &Experiment| {
        let results = fly(x, 3000..=3000 + runs - 1, 0, || {}, |r| r).unwrap();
        // Outliers do not line up: none is taken for a filter gone wrong (`resets_on_agreeing_fixes`).
        assert!(results.iter().all(|r| r.counters.resets_on_agreeing_fixes == 0), "{:?}", results.iter().map(|r| r.counters).collect::<Vec<_>>());
        summarize(&results)
    };
    let (a, b) = (go(&clean), go(&dirty));
    println!("outliers injected {}, rejected {}; RMS {} vs {}", b.outliers[0], b.outliers[1], b.rms_horizontal_m_with_gnss, a.rms_horizontal_m_with_gnss);
    assert!(b.outliers[0] > 100, "{} outliers", b.outliers[0]);
    assert!(b.outliers[1] as f64 >= 0.95 * b.outliers[0] as f64, "{:?}", b.outliers);
    assert!((b.rms_horizontal_m_with_gnss / a.rms_horizontal_m_with_gnss - 1.0).abs() < 0.10);
    for (o, p) in b.outages.iter().zip(&a.outages) {
        assert!((o.max_horizontal_m_mean / p.max_horizontal_m_mean - 1.0).abs() < 0.10, "{o:?} vs {p:?}");
    }
}

/// After a 120 s outage the first good fixes are accepted — fused, or a controlled reset — and
/// not gated out for good.
#[test]
fn reacquisition_after_a_long_outage() {
    let x = experiment(vec![(300.0, 120.0)]);
    let r = run_once(&x, 4000).unwrap();
    let after: Vec<_> = r.epochs.iter().filter(|e| e.t_s > 425.0 && e.t_s < 440.0).collect();
    assert!(!after.is_empty());
    let worst = after.iter().map(|e| (e.pos_err_n_m[0].powi(2) + e.pos_err_n_m[1].powi(2)).sqrt()).fold(0.0, f64::max);
    let at_end = r.outages[0].final_horizontal_m;
    println!("error at the end of 120 s: {at_end:.1} m; worst 5–20 s after: {worst:.2} m; counters {:?}", r.counters);
    assert!(at_end > 20.0, "the outage must have let the solution drift");
    assert!(worst < 10.0, "reacquired within 5 s: {worst} m");
    assert!(after.iter().all(|e| e.mode == gins_fusion::nav::Mode::Navigating));
}

/// A filter that takes every error of its sensor for a hundredth of what it is (white noise,
/// bias, instability, scale factor: σ and densities / 100) and is blind to its misalignment
/// drifts through a 30 s outage far beyond its own 3σ, so the gate refuses the returning
/// fixes. They line up (the filter's error changes smoothly), so it resets to them at once
/// and is back inside 3σ within 2 s of the outage's end. (So overconfident a filter drifts
/// out again between fixes afterwards: the lock-out is what is tested, not the noise model.
/// With the line test switched off the same run comes back after 11 s, 2036 fixes refused.)
#[test]
fn an_overconfident_filter_is_not_locked_out_after_an_outage() {
    let mut x = experiment(vec![(392.0, 30.0)]);
    let (n, k) = (&mut x.navigator.noise, 100.0);
    (n.gyro_white, n.accel_white) = (n.gyro_white / k, n.accel_white / k);
    (n.gyro_bias_initial_sigma, n.accel_bias_initial_sigma) = (n.gyro_bias_initial_sigma / k, n.accel_bias_initial_sigma / k);
    (n.gyro_bias_psd, n.accel_bias_psd) = (n.gyro_bias_psd / (k * k), n.accel_bias_psd / (k * k));
    (n.gyro_scale_sigma, n.accel_scale_sigma) = (n.gyro_scale_sigma / k, n.accel_scale_sigma / k);
    n.misalignment_states = false;
    // The outage forecasts would raise the white noise before the outage (the next test):
    // off, so that the filter is still overconfident when GNSS returns.
    x.navigator.white_noise_forecasts = false;
    let r = run_once(&x, 4100).unwrap();
    let outside = |e: &&gins::eval::experiment::Epoch| e.pos_err_n_m[0].hypot(e.pos_err_n_m[1]) > 3.0 * e.pos_sigma_n_m[0].hypot(e.pos_sigma_n_m[1]);
    let end = 422.0;
    let at_end = r.epochs.iter().filter(|e| e.t_s <= end && e.t_s > end - 1.0).map(|e| e.pos_err_n_m[0].hypot(e.pos_err_n_m[1]) / e.pos_sigma_n_m[0].hypot(e.pos_sigma_n_m[1])).fold(0.0, f64::max);
    // The first epoch after the outage inside 3σ: the time the filter takes to come back, as
    // `gins replay` scores it (`after_window.back_inside_3_sigma_s`).
    let back_s = r.epochs.iter().find(|e| e.t_s > end && !outside(e)).map(|e| e.t_s - end);
    println!("error/σ at the outage's end {at_end:.1}; back inside 3σ after {back_s:?} s; counters {:?}", r.counters);
    assert!(at_end > 5.0, "the filter must have been overconfident for this test to mean anything: {at_end}");
    assert!(r.counters.resets_on_agreeing_fixes >= 1, "{:?}", r.counters);
    assert!(back_s.is_some_and(|s| s <= 2.0), "back inside 3σ after {back_s:?} s");
}

/// The outage forecasts find a white noise the filter under-models where nothing else
/// measures it (`white_noise_from_rest` off): a sensor whose white noise is ten times its
/// datasheet's (a vibration the rest did not show), the filter on the datasheet. Without the
/// forecasts the 30 s outage ends far outside 3σ; with them the white noise is raised before
/// it, and the outage ends inside 3σ_h. The same seed both times. The receiver is white and
/// the filter told so (no wander): the white noise is the only thing under-modelled.
#[test]
fn the_outage_forecasts_raise_an_under_modelled_white_noise() {
    let end_ratio = |forecasts: bool| {
        let mut x = experiment(vec![(392.0, 30.0)]);
        x.receiver = SimReceiverConfig { outages: x.receiver.outages.clone(), ..SimReceiverConfig::white(5.0) };
        x.navigator.installation.gnss_error = Some(gins_fusion::nav::installation::GnssErrorModel { sigma_m: 0.0, vertical_sigma_m: Some(0.0), correlation_s: 60.0 });
        x.sensor.gyro.noise_density *= 10.0;
        x.sensor.accel.noise_density *= 10.0;
        x.navigator.white_noise_from_rest = false;
        x.navigator.white_noise_forecasts = forecasts;
        let r = run_once(&x, 4200).unwrap();
        let end = 422.0;
        let ratio = r.epochs.iter().filter(|e| e.t_s <= end && e.t_s > end - 1.0).map(|e| e.pos_err_n_m[0].hypot(e.pos_err_n_m[1]) / e.pos_sigma_n_m[0].hypot(e.pos_sigma_n_m[1])).fold(0.0, f64::max);
        println!("forecasts {forecasts}: error/σ_h at the outage's end {ratio:.2}; counters {:?}", r.counters);
        (ratio, r.counters)
    };
    let (without, off) = end_ratio(false);
    let (with, on) = end_ratio(true);
    assert!(without > 3.0, "the filter must be overconfident without the forecasts for this test to mean anything: {without}");
    assert_eq!(off.forecasts, 0);
    assert!(on.forecasts >= 20 && on.white_noise_rescaled >= 1, "{on:?}");
    assert!(with <= 3.0, "error/σ_h {with} at the outage's end with the forecasts");
}

/// The innovations' log-likelihood, which `gins replay` reports to compare measurement-noise
/// models on recorded data, peaks at the receiver's true σ: on the same runs, the GNSS σ
/// scaled by 1/2 or 2 lowers it (by ~0.8 per fix). It does not rank process-noise models
/// with fixes this frequent and precise: the IMU white noise × 1/4 moved it by 1e-4 per fix
/// (measured here, not asserted).
#[test]
fn the_innovation_likelihood_peaks_at_the_true_gnss_sigma() {
    let runs = 2;
    let base = experiment(OUTAGES.to_vec());
    let likelihood = |x: &Experiment| summarize(&fly(x, 5000..=5000 + runs - 1, 0, || {}, |r| r).unwrap()).consistency.log_likelihood_per_fix;
    let truth = likelihood(&base);
    for k in [0.5, 2.0] {
        let mut x = base.clone();
        x.navigator.gnss.sigma_scale = k;
        let l = likelihood(&x);
        println!("log-likelihood per fix: true σ {truth:.4}, σ × {k} {l:.4}");
        assert!(l < truth - 0.1, "σ × {k}: {l} not below the true σ's {truth}");
    }
}

/// Join `x`'s scenario at `start_s` with the navigator `config` (seed `seed` of the IMU and
/// the receiver), and run to its first solution: the time then, the solution's attitude error
/// normalized by its σ per axis (φ, the small rotation taking the estimate to the truth, in n:
/// the error state's), and the navigator's counters; `None` if it never starts.
fn join_in_flight(x: &Experiment, config: NavigatorConfig, start_s: f64, seed: u64) -> Option<(f64, gins_fusion::Vec3, gins_fusion::nav::NavCounters)> {
    use gins_fusion::attitude::log_rotation_vector;
    use gins_fusion::imu::model::ImuErrorModel;
    use gins_fusion::nav::{Mode, Navigator};
    use gins_fusion::sim::TruthGenerator;
    use gins_gnss::sim::SimReceiver;
    let trajectory = x.scenario.trajectory().unwrap();
    let [imu_seed, receiver_seed] = gins_fusion::sim::run_seeds(seed);
    let mut unit = ImuErrorModel::new(&x.sensor, imu_seed);
    let mut receiver = SimReceiver::new(x.receiver.clone(), receiver_seed, 0.0, trajectory.duration_s).unwrap();
    let mut nav = Navigator::new(config);
    for epoch in TruthGenerator::new(&trajectory, 1.0 / x.scenario.imu_rate_hz) {
        let t = epoch.state.t_s;
        let sample = unit.apply(&epoch.imu).unwrap();
        let fix = receiver.observe(&epoch.state);
        if t < start_s {
            continue;
        }
        nav.push_imu(&sample).unwrap();
        if let Some(f) = fix {
            nav.push_gnss(&f.fix);
        }
        if let Some(s) = nav.solution() {
            assert_eq!(s.mode, Mode::Navigating);
            let phi = log_rotation_vector(&(epoch.state.q_nb * s.nominal.nav.q_nb.inverse()));
            return Some((t, phi.component_div(&s.sigma_att_rad), nav.counters()));
        }
    }
    None
}

/// [`join_in_flight`] over seeds 0–29, each start handed to `check` (seed, time, counters),
/// and the mean square of the normalized attitude error asserted inside `bounds` per axis (the
/// two-sided interval of χ²(30)/30 the caller names).
fn thirty_joins(label: &str, x: &Experiment, config: NavigatorConfig, start_s: f64, bounds: (f64, f64), mut check: impl FnMut(u64, f64, &gins_fusion::nav::NavCounters)) {
    let mut sum_sq = gins_fusion::Vec3::zeros();
    for seed in 0..30u64 {
        let (t, z, counters) = join_in_flight(x, config, start_s, seed).unwrap_or_else(|| panic!("{label} {seed}: never started"));
        check(seed, t, &counters);
        sum_sq += z.component_mul(&z);
    }
    let mean_sq = sum_sq / 30.0;
    println!("{label}: mean squared normalized attitude error N/E/D {mean_sq:?}");
    for k in 0..3 {
        assert!((bounds.0..=bounds.1).contains(&mean_sq[k]), "{label}: axis {k} {mean_sq:?}");
    }
}

/// In-motion alignment (velocity matching, `gins_fusion::nav::in_motion`) against truth: the
/// survey UAV joined in flight, 30 seeds, at two points — straight and level at 18 m/s, and
/// in a 9 °/s turn; the consumer ICM-42688-P, whose 0.5 °/s turn-on gyro bias no rest has
/// measured. The attitude error when the filter starts, normalized by the σ it starts
/// with, has a mean square per axis inside the two-sided 95 % chi-square interval for 30
/// runs (χ²(0.025, 30)/30 = 0.57 … χ²(0.975, 30)/30 = 1.57; each axis on its own, since the
/// yaw and the tilt have different error sources); and every run is navigating within 2 s.
/// The simulated aircraft flies coordinated turns, so the course is the heading: no sideslip
/// allowance here (a real vehicle's is configured).
#[test]
fn in_motion_alignment_is_consistent_with_its_sigma() {
    use gins_fusion::nav::HeadingSource;
    let x = experiment(vec![]);
    let mut config = x.navigator;
    config.alignment.heading = HeadingSource::GnssCourse { min_speed_m_per_s: 5.0, sideslip_sigma_deg: 0.0 };
    for (label, start_s) in [("straight", 180.0), ("turn", 220.0)] {
        thirty_joins(label, &x, config, start_s, (0.57, 1.57), |seed, t, counters| {
            assert!(t - start_s < 2.0, "{label} {seed}: navigating {:.2} s after the start", t - start_s);
            assert_eq!(counters.in_motion_alignments, 1);
        });
    }
}

/// A multirotor joined in flight, its nose never along its course for long
/// (`multirotor-inspection`, heading from the manoeuvres: the catalog default for a
/// multirotor), over 30 seeds: in the turn that takes it sideways (100 s) and in the figure
/// eight flown with the nose held (200 s). The Gaussian sum of yaw EKFs gives the yaw, the
/// velocity-matching window the attitude (`yaws_from_manoeuvres` counts it), within 12 s of
/// the join (the yaw of a 6 m/s figure eight, 1.1 m/s² of centripetal acceleration, needs
/// about 10 s against the turn-on gyro bias of 0.5 °/s); and at that moment the mean squared
/// normalized attitude error per axis lies inside the two-sided 99 % interval of χ²(30)/30,
/// 0.50 … 1.70.
#[test]
fn a_multirotor_joined_in_flight_takes_its_yaw_from_its_manoeuvres() {
    use gins_fusion::nav::HeadingSource;
    let mut x = experiment(vec![]);
    x.scenario = load_scenario("multirotor-inspection").unwrap();
    x.navigator = NavigatorConfig::for_sensor(&x.sensor, x.scenario.vehicle);
    assert_eq!(x.navigator.alignment.heading, HeadingSource::Manoeuvres);
    for (label, start_s) in [("turning sideways", 100.0), ("figure eight", 200.0)] {
        let mut worst_s = 0.0f64;
        thirty_joins(label, &x, x.navigator, start_s, (0.50, 1.70), |seed, t, counters| {
            worst_s = worst_s.max(t - start_s);
            assert_eq!(counters.yaws_from_manoeuvres, 1, "{label} {seed}");
        });
        println!("{label}: navigating within {worst_s:.1} s");
        assert!(worst_s < 12.0, "{label}: navigating {worst_s:.1} s after the join");
    }
}

/// The same multirotor from rest (30 s on the ground, then north at 1 m/s²), 30 seeds: it
/// levels, waits with no heading while still (the state says aligning: no solution), and
/// starts from the Gaussian sum once its yaw σ is within 2° — within 12 s of the take-off, the
/// bar of the start in flight (measured: 3.0–7.6 s);
/// its attitude error then against its σ per axis inside the two-sided 99 % interval of
/// χ²(30)/30, 0.50 … 1.70.
#[test]
fn a_multirotor_from_rest_starts_from_its_manoeuvres_yaw() {
    let mut x = experiment(vec![]);
    x.scenario = load_scenario("multirotor-inspection").unwrap();
    x.navigator = NavigatorConfig::for_sensor(&x.sensor, x.scenario.vehicle);
    let (mut first_s, mut last_s) = (f64::INFINITY, 0.0f64);
    thirty_joins("from rest", &x, x.navigator, 0.0, (0.50, 1.70), |seed, t, counters| {
        (first_s, last_s) = (first_s.min(t), last_s.max(t));
        assert_eq!((counters.in_motion_alignments, counters.yaws_from_manoeuvres), (0, 1), "{seed}: {counters:?}");
    });
    println!("from rest: started {first_s:.1}–{last_s:.1} s");
    assert!(first_s > 30.0 && last_s < 42.0, "started {first_s:.1}–{last_s:.1} s, the take-off at 30 s");
}
