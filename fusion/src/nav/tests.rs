//! The navigator's tests: alignment, rejection, stillness, rewinds.

use super::aid::zupt::StillDetector;
use super::*;
use crate::attitude::Euler;
use crate::eskf::control::{Outcome, RejectReason};
use crate::eskf::MeasurementKind;
use crate::gnss_fix::{FixType, GnssFix, ReportedAccuracy, Velocity};
use crate::imu::model::ImuErrorModel;
use crate::imu::spec::ImuSpec;
use crate::earth::{curvilinear_difference_n, Geodetic};
use crate::sim::{body_rates, Kinematics};

fn config(heading: HeadingSource) -> NavigatorConfig {
    let mut spec = ImuSpec::ideal();
    spec.gyro.noise_density = 1e-6;
    spec.accel.noise_density = 1e-5;
    NavigatorConfig {
        noise: ProcessNoise::from_spec(&spec, false),
        covariance_every: 1,
        lever_arm_b_m: Vec3::zeros(),
        alignment: AlignmentConfig { static_s: 10.0, heading, position: Some(Geodetic::from_deg(54.2, 37.6, 200.0)) },
        gnss: GnssControlConfig::default(),
        zupt: None,
        nhc_sigma_m_per_s: None,
        nhc_every: 1,
        installation: super::installation::InstallationConfig::DEFAULT,
        coast_after_s: 2.0,
        imu_limits: ImuLimits::NONE,
        imu_gap: ImuGapModel::DEFAULT,
        white_noise_from_rest: false,
        white_noise_forecasts: false,
    }
}

/// Exact increments of an IMU at rest with the given yaw.
fn at_rest(yaw_deg: f64, k: u64) -> ImuSample {
    let kin = Kinematics { v_eb_n: Vec3::zeros(), a_eb_n: Vec3::zeros(), euler: Euler::from_deg(yaw_deg, 0.0, 0.0), euler_rates: Vec3::zeros() };
    let (w, f) = body_rates(&kin, &Geodetic::from_deg(54.2, 37.6, 200.0));
    ImuSample::from_rates(k as f64 * 0.01, 0.01, w, f)
}

#[test]
fn bad_imu_samples_are_refused_counted_and_harmless() {
    let mut nav = Navigator::new(config(HeadingSource::Fixed { yaw_deg: 0.0, sigma_deg: 1.0 }));
    for k in 1..=1500 {
        nav.push_imu(&at_rest(0.0, k)).unwrap();
    }
    assert_eq!(nav.mode(), Mode::Coasting, "aligned after 10 s, no GNSS");
    let before = nav.solution().unwrap();
    let mut nan = at_rest(0.0, 1501);
    nan.dv_b_m_per_s.y = f64::NAN;
    assert!(matches!(nav.push_imu(&nan), Err(InputError::NonFinite { .. })));
    assert!(matches!(nav.push_imu(&at_rest(0.0, 1400)), Err(InputError::TimeNotIncreasing { .. })));
    assert!(matches!(nav.push_imu(&at_rest(0.0, 1500)), Err(InputError::TimeNotIncreasing { .. })), "duplicate time");
    assert_eq!(nav.counters().imu_rejected, 3);
    assert_eq!(nav.solution().unwrap(), before, "refused samples change nothing");
    nav.push_imu(&at_rest(0.0, 1501)).unwrap();
}

/// A sample beyond what the sensor can report (a unit error, a corrupted message) is refused
/// before the strapdown; one within no bound that would still make the filter non-finite is
/// taken back, the filter left exactly as before it. Either way navigation goes on, and the
/// state is never NaN.
#[test]
fn absurd_samples_are_refused_and_a_diverging_one_is_taken_back() {
    let mut bounded = config(HeadingSource::Fixed { yaw_deg: 0.0, sigma_deg: 1.0 });
    let catalog: crate::imu::spec::Catalog = toml::from_str(include_str!("../../../config/sensors.toml")).unwrap();
    let spec = catalog.resolve("icm42688p").unwrap();
    bounded.imu_limits = ImuLimits::of(&spec);
    for (c, bound) in [(bounded, true), (config(HeadingSource::Fixed { yaw_deg: 0.0, sigma_deg: 1.0 }), false)] {
        let mut nav = Navigator::new(c);
        for k in 1..=1500 {
            nav.push_imu(&at_rest(0.0, k)).unwrap();
        }
        let before = nav.solution().unwrap();
        let mut absurd = at_rest(0.0, 1501);
        absurd.dv_b_m_per_s.x = 1e300;
        let mut spinning = at_rest(0.0, 1501);
        spinning.dtheta_b_rad.z = 1e6 * spinning.dt_s;
        if bound {
            // An increment over 10 s: not one sample of any IMU.
            let long = ImuSample { dt_s: 10.0, ..at_rest(0.0, 1501) };
            assert!(matches!(nav.push_imu(&long), Err(InputError::OutOfRange { field: "imu interval (s)", .. })));
        }
        for bad in [absurd, spinning] {
            let r = nav.push_imu(&bad);
            if bound {
                assert!(matches!(r, Err(InputError::BeyondSensor { .. })), "{r:?}");
            } else if r.is_ok() {
                // A finite state from a finite rotation: only what breaks the filter is refused.
                continue;
            } else {
                assert!(matches!(r, Err(InputError::WouldDiverge { .. })), "{r:?}");
            }
        }
        if bound {
            assert_eq!(nav.solution().unwrap(), before, "{bound}: refused samples change nothing");
            assert_eq!(nav.counters().diverging_refused, 0);
        } else {
            assert_eq!(nav.counters().diverging_refused, 1, "the 1e300 sample is taken back");
            assert!(nav.filter().unwrap().is_healthy());
        }
        for k in 1502..=1600 {
            nav.push_imu(&at_rest(0.0, k)).unwrap();
        }
        let s = nav.solution().unwrap();
        assert!(s.nominal.nav.position.lat_rad.is_finite() && s.sigma_pos_n_m.iter().all(|x| x.is_finite()), "{s:?}");
    }
}

#[test]
fn gnss_fixes_out_of_order_too_old_or_poor_are_rejected_with_reasons() {
    let mut nav = Navigator::new(config(HeadingSource::Fixed { yaw_deg: 0.0, sigma_deg: 1.0 }));
    for k in 1..=1200 {
        nav.push_imu(&at_rest(0.0, k)).unwrap();
    }
    let fix = |t_s: f64, fix: FixType, sats: u8| GnssFix {
        t_s,
        week: None,
        position: Geodetic::from_deg(54.2, 37.6, 200.0),
        sigma_pos_n_m: Vec3::repeat(1.0),
        velocity: Some(Velocity { v_eb_n_m_per_s: Vec3::zeros(), sigma_n_m_per_s: Vec3::repeat(0.1), has_down: true }),
        fix,
        satellites: Some(sats),
        geoid_height_m: None,
        height_datum: crate::gnss_fix::HeightDatum::Ellipsoid,
        reported: ReportedAccuracy::default(),
    };
    let outcome = |nav: &mut Navigator, f: GnssFix| {
        nav.push_gnss(&f);
        nav.drain_diagnostics().find(|d| d.kind == MeasurementKind::GnssPosition).unwrap().outcome
    };
    assert_eq!(outcome(&mut nav, fix(11.9, FixType::Fix3d, 10)), Outcome::Fused);
    assert_eq!(outcome(&mut nav, fix(11.8, FixType::Fix3d, 10)), Outcome::Rejected(RejectReason::OutOfOrder));
    assert_eq!(outcome(&mut nav, fix(11.95, FixType::Fix2d, 10)), Outcome::Rejected(RejectReason::FixType));
    assert_eq!(outcome(&mut nav, fix(11.96, FixType::Fix3d, 2)), Outcome::Rejected(RejectReason::Satellites));
    let mut far = fix(11.97, FixType::Fix3d, 10);
    far.position.lat_rad += 1e-3;
    assert_eq!(outcome(&mut nav, far), Outcome::Rejected(RejectReason::Gate), "6 km off");
    let mut nan = fix(11.98, FixType::Fix3d, 10);
    nan.position.h_m = f64::NAN;
    assert_eq!(outcome(&mut nav, nan), Outcome::Rejected(RejectReason::Invalid));
    for k in 1201..=1300 {
        nav.push_imu(&at_rest(0.0, k)).unwrap();
    }
    assert_eq!(outcome(&mut nav, fix(12.0, FixType::Fix3d, 10)), Outcome::Rejected(RejectReason::TooOld), "1 s behind the IMU");
    assert_eq!(nav.counters().gnss_rejected, 6);
    // A fix ahead of the IMU by more than the queueing between two sources is on another
    // clock (a Unix-time stamp against a boot-time IMU); a run of them is a clock mismatch,
    // which one fix on the IMU's clock ends.
    assert_eq!(nav.clock().refused_in_a_row, 1, "the too-old fix was refused for its time");
    for k in 1..CLOCK_MISMATCH_AFTER {
        assert_eq!(outcome(&mut nav, fix(1.7e9 + f64::from(k), FixType::Fix3d, 10)), Outcome::Rejected(RejectReason::AheadOfImu));
        assert_eq!(nav.clock().mismatch(), k + 1 == CLOCK_MISMATCH_AFTER, "{k}");
    }
    assert!((nav.clock().gnss_minus_imu_s.unwrap() - (1.7e9 + 4.0 - 13.0)).abs() < 1e-3);
    assert_eq!(outcome(&mut nav, fix(13.0 + 0.2, FixType::Fix3d, 10)), Outcome::Fused, "within max_ahead_s");
    assert!(!nav.clock().mismatch());
    assert_eq!(nav.solution().unwrap().nominal.nav.position.lat_rad.to_degrees().round(), 54.0, "never moved by the far fixes");
}

/// A vehicle at 10 m/s north, level: exact increments, and its position at `t_s`.
fn cruising(t_s: f64, dt_s: f64) -> (ImuSample, Geodetic) {
    let v = Vec3::new(10.0, 0.0, 0.0);
    let start = Geodetic::from_deg(54.2, 37.6, 200.0);
    let p = crate::earth::displaced(&start, &(v * t_s));
    let kin = Kinematics { v_eb_n: v, a_eb_n: Vec3::zeros(), euler: Euler::from_deg(0.0, 0.0, 0.0), euler_rates: Vec3::zeros() };
    let (w, f) = body_rates(&kin, &p);
    (ImuSample::from_rates(t_s, dt_s, w, f), p)
}

/// IMU data missing at 10 m/s. For 1.5 s: the solution is carried across at constant
/// velocity, the gap is counted, and σ grows by the unknown-acceleration kinematics
/// (σ_a T²/2 = 2.25 m with the default 2 m/s²), the error inside it. For 10 s, beyond
/// `max_bridged_s`: no solution until the next fix, which resumes it from its position and
/// velocity, the heading from its course.
#[test]
fn a_gap_in_the_imu_data_is_bridged_or_the_solution_resumes_at_the_next_fix() {
    let mut c = config(HeadingSource::GnssCourse { min_speed_m_per_s: 5.0, sideslip_sigma_deg: 1.0 });
    c.alignment.static_s = 0.5;
    // The fixes below are stamped at their validity, and in straight steady motion nothing
    // would observe a time tag: told so.
    c.installation.gnss_time_offset_sigma_s = 0.0;
    let mut nav = Navigator::new(c);
    let fix_at = |t_s: f64, p: Geodetic| GnssFix {
        t_s,
        week: None,
        position: p,
        sigma_pos_n_m: Vec3::repeat(0.5),
        velocity: Some(Velocity { v_eb_n_m_per_s: Vec3::new(10.0, 0.0, 0.0), sigma_n_m_per_s: Vec3::repeat(0.1), has_down: true }),
        fix: FixType::Fix3d,
        satellites: Some(10),
        geoid_height_m: None,
        height_datum: crate::gnss_fix::HeightDatum::Ellipsoid,
        reported: ReportedAccuracy::default(),
    };
    let dt = 0.01;
    let run = |nav: &mut Navigator, from: u64, to: u64| {
        for k in from..=to {
            let (s, p) = cruising(k as f64 * dt, dt);
            nav.push_imu(&s).unwrap();
            // Levelled in the first 0.5 s of steady straight motion, which the IMU cannot
            // tell from rest (and which levels right); fixes, which would show the motion,
            // only after it.
            if k % 20 == 0 && k > 100 {
                nav.push_gnss(&fix_at(s.t_s, p));
            }
        }
    };
    run(&mut nav, 1, 3000);
    let before = nav.solution().unwrap();
    assert!(before.mode == Mode::Navigating && before.sigma_pos_n_m.x < 1.0, "{before:?}");
    // Silent from 30.00 to 31.50 s.
    let (after_gap, truth) = cruising(31.51, dt);
    nav.push_imu(&after_gap).unwrap();
    let s = nav.solution().unwrap();
    assert_eq!((nav.counters().imu_gaps, nav.counters().imu_gap_ms), (1, 1500));
    let e = curvilinear_difference_n(&truth, &s.nominal.nav.position);
    let expected_sigma = 2.0 * 1.5f64.powi(2) / 2.0;
    for i in 0..3 {
        assert!(s.sigma_pos_n_m[i] > expected_sigma && s.sigma_pos_n_m[i] < 1.2 * expected_sigma, "{:?}", s.sigma_pos_n_m);
        assert!(e[i].abs() < 3.0 * s.sigma_pos_n_m[i], "{e:?}");
    }
    run(&mut nav, 3152, 3500);
    assert!(nav.solution().unwrap().sigma_pos_n_m.x < 1.0, "fixes bring σ back");
    // Silent from 35.00 to 45.00 s: dropped, resumed by the first fix.
    nav.push_imu(&cruising(45.01, dt).0).unwrap();
    assert_eq!(nav.counters().imu_gaps_realigned, 1);
    assert!(nav.solution().is_none() && nav.mode() == Mode::Aligning, "{:?}", nav.mode());
    run(&mut nav, 4502, 4600);
    let s = nav.solution().unwrap();
    let e = curvilinear_difference_n(&cruising(46.0, dt).1, &s.nominal.nav.position);
    assert_eq!(s.mode, Mode::Navigating);
    assert!(e.norm() < 3.0 * s.sigma_pos_n_m.norm() && s.sigma_pos_n_m.x < 1.0, "{e:?} {:?}", s.sigma_pos_n_m);
}

/// A "rest" during which the vehicle turns at 6 °/s (a daemon started in a turn) is not
/// levelled on: its mean rate exceeds the Earth rate and the sensor's largest bias (3√3σ =
/// 2.6 °/s for the ICM-42688-P's 0.5 °/s), so the levelling starts again, and levels once the
/// vehicle is still.
#[test]
fn a_rest_with_a_turn_in_it_is_not_levelled_on() {
    let catalog: crate::imu::spec::Catalog = toml::from_str(include_str!("../../../config/sensors.toml")).unwrap();
    let mut c = config(HeadingSource::Fixed { yaw_deg: 0.0, sigma_deg: 1.0 });
    c.imu_limits = ImuLimits::of(&catalog.resolve("icm42688p").unwrap());
    let mut nav = Navigator::new(c);
    let turning = |k: u64| {
        let mut s = at_rest(0.0, k);
        s.dtheta_b_rad.z += 6f64.to_radians() * s.dt_s;
        s
    };
    for k in 1..=1500 {
        nav.push_imu(&turning(k)).unwrap();
    }
    assert!(nav.solution().is_none(), "15 s of turning, static_s = 10: no levelling");
    assert_eq!(nav.counters().levelling_restarts, 1);
    // The second levelling holds 5 s of the turn (3 °/s on average): refused at 20 s too.
    for k in 1501..=3100 {
        nav.push_imu(&at_rest(0.0, k)).unwrap();
    }
    assert_eq!(nav.counters().levelling_restarts, 2);
    let s = nav.solution().expect("levelled on the 10 s of rest");
    assert!(s.nominal.gyro_bias_rad_per_s.norm() < 1e-3, "the turn was not taken for a bias: {:?}", s.nominal.gyro_bias_rad_per_s);
}

/// A sample at the range is clipped: counted, its unmeasured excess added as noise, and the
/// accelerometer bias not learnt from the fixes for ACCEL_CLIP_HOLD_S.
#[test]
fn a_clipped_sample_is_counted_and_inflates_the_covariance() {
    let mut c = config(HeadingSource::Fixed { yaw_deg: 0.0, sigma_deg: 1.0 });
    c.imu_limits.specific_force_range_m_per_s2 = 4.0 * crate::units::G0;
    c.imu_limits.rate_range_rad_per_s = 10.0;
    let mut nav = Navigator::new(c);
    for k in 1..=1100 {
        nav.push_imu(&at_rest(0.0, k)).unwrap();
    }
    let p_before = nav.solution().unwrap().sigma_vel_n_m_per_s;
    let mut hit = at_rest(0.0, 1101);
    hit.dv_b_m_per_s.x = 4.0 * crate::units::G0 * hit.dt_s;
    nav.push_imu(&hit).unwrap();
    assert_eq!(nav.counters().imu_clipped, 1);
    let after = nav.solution().unwrap().sigma_vel_n_m_per_s;
    // σ_v north grows by at least the excess: 4 g × 10 ms ≈ 0.39 m/s.
    assert!(after.x > 0.35 && after.x > 5.0 * p_before.x, "{p_before:?} → {after:?}");
    assert!(after.y < 0.06, "the east axis did not clip: {after:?}");
    let ba_before = nav.solution().unwrap().nominal.accel_bias_m_per_s2;
    let fix = GnssFix { t_s: 11.015, ..GnssFix::example() };
    let mut here = fix;
    here.position = nav.solution().unwrap().nominal.nav.position;
    here.velocity = Some(Velocity { v_eb_n_m_per_s: Vec3::new(0.3, 0.0, 0.0), sigma_n_m_per_s: Vec3::repeat(0.05), has_down: true });
    nav.push_imu(&at_rest(0.0, 1102)).unwrap();
    nav.push_gnss(&here);
    assert_eq!(nav.solution().unwrap().nominal.accel_bias_m_per_s2, ba_before, "not learnt while clipping");
}

/// A car braking gently (0.8 m/s²) passes the magnitude tests — |f| − g = a²/2g — but not
/// the navigation-frame one; at rest a strong 31 Hz vibration (±1 m/s², ±0.05 rad/s, as the
/// recorded car's engine) averages out of the mean and the car is still.
#[test]
fn braking_is_not_rest_and_vibration_at_rest_is() {
    let z = ZuptConfig { sigma_m_per_s: 0.02, window: 100, max_rate_rad_per_s: 0.05, max_accel_m_per_s2: 0.3, max_nav_accel_m_per_s2: 0.3, every: 1, during_navigation: true };
    let g = 9.81;
    let (mut braking, mut resting) = (StillDetector::new(), StillDetector::new());
    let (mut b, mut r) = (None, None);
    for k in 0..300 {
        let a = 0.8;
        let f = Vec3::new(-a, 0.0, -g);
        b = Some(braking.push(0.0, f, g, Vec3::new(-a, 0.0, 0.0), &z));
        let phase = 2.0 * std::f64::consts::PI * 31.0 * k as f64 * 0.01 + 0.3;
        let (vib_f, vib_w) = (1.0 * phase.sin(), 0.05 * phase.cos());
        let f = Vec3::new(vib_f, 0.0, -g);
        r = Some(resting.push(vib_w.abs(), f, g, Vec3::new(vib_f, 0.0, 0.0), &z));
    }
    let (b, r) = (b.unwrap(), r.unwrap());
    assert!(b.rate < z.max_rate_rad_per_s && b.accel < z.max_accel_m_per_s2, "the magnitude tests alone would call braking rest: {b:?}");
    assert!(!b.is_still(&z), "{b:?}");
    assert!((b.accel_n - 0.8).abs() < 1e-9, "{b:?}");
    assert!(r.is_still(&z), "{r:?}");
}

/// A rolling stop — braking at 1.5 m/s² to 0 and at once accelerating again — is not rest:
/// the slow mean of a_n passes through zero, but not for a window, and the fast mean never
/// drops below twice the threshold. A stop of 3 s after the same braking is rest from its
/// 2.6th second on (the mean needs ln 5 time constants, 1.6 s, to forget the braking, then
/// the hold takes one more), and rest ends within 3 samples of a 1.5 m/s² drive-off (the
/// body-frame change of f_b; the a_n mean alone took 0.22 s). A gentle 0.5 m/s² drive-off
/// whose a_n the updates have hidden (a_n held at 0) ends the rest within 12 samples.
#[test]
fn a_rolling_stop_is_not_rest_and_a_stop_ends_at_the_drive_off() {
    let z = ZuptConfig { sigma_m_per_s: 0.02, window: 100, max_rate_rad_per_s: 0.05, max_accel_m_per_s2: 0.3, max_nav_accel_m_per_s2: 0.3, every: 1, during_navigation: true };
    let g = 9.81;
    // The samples, counted from the end of the braking, that are rest; `hidden`: a_n is 0
    // once the car has stopped, as if the updates had explained the drive-off away.
    let run = |stop_samples: usize, drive_off: f64, hidden: bool| {
        let mut d = StillDetector::new();
        let profile = std::iter::repeat_n(-1.5, 200).chain(std::iter::repeat_n(0.0, stop_samples)).chain(std::iter::repeat_n(drive_off, 200));
        let mut still = Vec::new();
        for (k, a) in profile.enumerate() {
            let f = Vec3::new(a, 0.0, -g);
            let a_n = if hidden && k >= 200 { 0.0 } else { a };
            if d.push(0.0, f, g, Vec3::new(a_n, 0.0, 0.0), &z).is_still(&z) {
                still.push(k as i64 - 200);
            }
        }
        still
    };
    assert!(run(0, 1.5, false).is_empty(), "rolling stop: {:?} still", run(0, 1.5, false));
    let still = run(300, 1.5, false);
    let (first, last) = (*still.first().unwrap(), *still.last().unwrap());
    assert!((255..=270).contains(&first), "rest from sample {first} of the stop");
    assert!((300..303).contains(&last), "rest until sample {last}: the drive-off is at 300");
    assert_eq!(still.len() as i64, last - first + 1, "one stretch of rest");
    // Only the onset shows in f_b (a steady acceleration looks like a tilt to an
    // accelerometer): what is checked is that rest ends there, so no update hides more.
    let still = run(300, 0.5, true);
    let end = (300..).find(|k| !still.contains(k)).unwrap();
    assert!(end <= 312, "gentle drive-off, a_n hidden: rest until sample {end}");
}

/// Fixes that arrive late rewind the navigator and re-run the samples after them; the
/// zero-velocity updates of those samples are applied again but counted once.
#[test]
fn a_rewind_does_not_count_zero_velocity_updates_twice() {
    let run = |late_fixes: bool| {
        let mut cfg = config(HeadingSource::Fixed { yaw_deg: 0.0, sigma_deg: 1.0 });
        cfg.zupt = Some(ZuptConfig { sigma_m_per_s: 0.02, window: 100, max_rate_rad_per_s: 0.05, max_accel_m_per_s2: 0.3, max_nav_accel_m_per_s2: 0.3, every: 1, during_navigation: true });
        let mut nav = Navigator::new(cfg);
        for k in 1..=1600 {
            nav.push_imu(&at_rest(0.0, k)).unwrap();
            if late_fixes && k > 1100 && k % 25 == 0 {
                // Valid 5 samples ago: the navigator rewinds to the snapshot before that.
                let t_s = (k - 5) as f64 * 0.01 - 0.001;
                nav.push_gnss(&GnssFix {
                    t_s,
                    week: None,
                    position: Geodetic::from_deg(54.2, 37.6, 200.0),
                    sigma_pos_n_m: Vec3::repeat(1.0),
                    velocity: None,
                    fix: FixType::Fix3d,
                    satellites: Some(10),
                    geoid_height_m: None,
                    height_datum: crate::gnss_fix::HeightDatum::Ellipsoid,
                    reported: ReportedAccuracy::default(),
                });
            }
        }
        nav.counters()
    };
    let (plain, rewound) = (run(false), run(true));
    assert!(rewound.delayed_fused >= 15, "{rewound:?}");
    assert!(plain.zupts > 500, "{plain:?}");
    assert_eq!(rewound.zupts, plain.zupts);
}

/// With a navigation-grade gyro (bias 0.01 °/h) gyrocompassing finds the heading; the
/// error is within 3σ of its predicted σ.
#[test]
fn gyrocompassing_finds_the_heading() {
    let mut cfg = config(HeadingSource::Gyrocompass);
    cfg.alignment.static_s = 300.0;
    cfg.noise.gyro_bias_initial_sigma = 0.01 * crate::units::DEG_PER_H;
    let mut unit = ImuErrorModel::new(&ImuSpec::ideal(), 1);
    let mut nav = Navigator::new(cfg);
    for k in 1..=30_100 {
        nav.push_imu(&unit.apply(&at_rest(63.0, k)).unwrap()).unwrap();
    }
    let s = nav.solution().unwrap();
    let yaw = Euler::from_q_nb(&s.nominal.nav.q_nb).yaw_rad.to_degrees();
    let sigma = s.sigma_att_rad.z.to_degrees();
    assert!((yaw - 63.0).abs() < 3.0 * sigma.max(0.01), "yaw {yaw}°, σ {sigma}°");
    assert!(sigma < 1.0, "σ {sigma}°");
}

/// The phases in order, each change counted once with its reason: waiting until the first
/// sample, aligning over the 10 s rest, the filter started at rest (coasting: no fix yet),
/// navigating from the first fix fused, coasting once none was for `coast_after_s`, and an IMU
/// gap too long to bridge drops the filter back to aligning. The GNSS aid's status follows
/// its fused fixes.
#[test]
fn the_phases_follow_each_other_and_every_change_is_counted() {
    let mut nav = Navigator::new(config(HeadingSource::Fixed { yaw_deg: 0.0, sigma_deg: 1.0 }));
    assert_eq!(nav.mode(), Mode::Waiting);
    nav.push_imu(&at_rest(0.0, 1)).unwrap();
    assert_eq!(nav.mode(), Mode::Aligning);
    for k in 2..=1200 {
        nav.push_imu(&at_rest(0.0, k)).unwrap();
    }
    assert_eq!(nav.mode(), Mode::Coasting, "started at rest after 10 s, no fix yet");
    let fix = |t_s: f64| GnssFix {
        t_s,
        week: None,
        position: Geodetic::from_deg(54.2, 37.6, 200.0),
        sigma_pos_n_m: Vec3::repeat(1.0),
        velocity: Some(Velocity { v_eb_n_m_per_s: Vec3::zeros(), sigma_n_m_per_s: Vec3::repeat(0.1), has_down: true }),
        fix: FixType::Fix3d,
        satellites: Some(12),
        geoid_height_m: None,
        height_datum: crate::gnss_fix::HeightDatum::Ellipsoid,
        reported: ReportedAccuracy::default(),
    };
    let mut k = 1200;
    for second in 0..3 {
        for _ in 0..100 {
            k += 1;
            nav.push_imu(&at_rest(0.0, k)).unwrap();
        }
        nav.push_gnss(&fix(k as f64 * 0.01));
        assert!(second > 0 || nav.aid_status().gnss_position.fused, "{:?}", nav.aid_status());
    }
    k += 1;
    nav.push_imu(&at_rest(0.0, k)).unwrap();
    assert_eq!(nav.mode(), Mode::Navigating);
    for _ in 0..300 {
        k += 1;
        nav.push_imu(&at_rest(0.0, k)).unwrap();
    }
    assert_eq!(nav.mode(), Mode::Coasting, "no fix for 3 s");
    let status = nav.aid_status().gnss_position;
    assert_eq!((status.fused_count, status.refused_count), (3, 0), "{status:?}");
    assert_eq!(status.last_fused_s, Some(1500.0 * 0.01));
    // 30 s without a sample: beyond what is bridged.
    nav.push_imu(&at_rest(0.0, k + 3000)).unwrap();
    assert_eq!(nav.mode(), Mode::Aligning);
    let t = nav.counters().transitions;
    assert_eq!(t, TransitionCounts { aligning: 1, started_at_rest: 1, started_in_motion: 0, aided: 1, coasting: 1, dropped_at_imu_gap: 1, dropped_diverging: 0 }, "{t:?}");
    assert_eq!(nav.counters().gnss_fused, status.fused_count);
}
