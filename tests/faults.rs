//! The fault table of docs/daemon.md, proven through the daemon: a simulated flight (truth
//! known) is sent as MAVLink over loopback UDP, exactly as PX4 or ArduPilot send it, with one
//! fault injected; the daemon runs in-process and its states are read over Zenoh. For every
//! row: the daemon keeps running to the end of the flight, the fault is counted under its
//! reason, no state has a non-finite number (a `null` would not even parse as a state), and
//! every state with a solution has its horizontal error inside 3σ_h (σ_h = √(σ_N² + σ_E²):
//! a consistent filter leaves it with probability e^(−9/2·2) ≈ 1e-4 per state).

use gins::config::Origin;
use gins::daemon::bus::{self, Keys};
use gins::daemon::config::DaemonConfig;
use gins::daemon::messages::{SourceStatus, State, Status};
use gins::daemon::Summary;
use gins_fusion::earth::{curvilinear_difference_n, Geodetic};
use gins_fusion::gnss_fix::GnssFix;
use gins_fusion::imu::model::ImuErrorModel;
use gins_fusion::nav::Mode;
use gins_fusion::sim::{Scenario, TruthGenerator};
use gins_gnss::sim::{SimReceiver, SimReceiverConfig};
use mavlink::dialects::common::{self as mav, MavMessage};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// A car-like flight: rest for alignment, away to 10 m/s, straight, a 90° turn, straight.
const SCENARIO: &str = r#"
name = "fault-run"
description = "rest, accelerate, straight, turn, straight"
vehicle = "aircraft"
imu_rate_hz = 100
start = { lat_deg = 47.4, lon_deg = 8.5, h_m = 430.0, yaw_deg = 0.0 }
[[segment]]
kind = "static"
duration_s = 10
[[segment]]
kind = "accelerate"
duration_s = 10
to_speed_m_per_s = 10
[[segment]]
kind = "straight"
duration_s = 30
[[segment]]
kind = "turn"
duration_s = 15
heading_change_deg = 90
[[segment]]
kind = "straight"
duration_s = 45
"#;

/// The flight above, then a stop of 15 s and away again: a daemon started on the move can
/// level only at the stop (and take its heading from the course after it).
const WITH_A_STOP: &str = r#"
[[segment]]
kind = "accelerate"
duration_s = 8
to_speed_m_per_s = 0
[[segment]]
kind = "static"
duration_s = 15
[[segment]]
kind = "accelerate"
duration_s = 8
to_speed_m_per_s = 10
[[segment]]
kind = "straight"
duration_s = 20
"#;

/// The autopilot booted this long before the flight's time 0 (s).
const BOOT_OFFSET_S: f64 = 5.0;
/// Unix time at boot (µs): 2025-12-06.
const UNIX_AT_BOOT_US: u64 = 1_765_000_000_000_000;
/// When the fault is injected (flight time, s): mid-straight at 10 m/s.
const FAULT_AT_S: f64 = 40.0;
/// The receiver's latency from validity to the autopilot (s).
const GPS_LATENCY_S: f64 = 0.1;
/// Geoid height at the start (m): the MSL altitude is the ellipsoidal one minus it.
const GEOID_M: f64 = 47.0;

#[derive(Debug, Clone, Copy, PartialEq)]
enum Autopilot {
    /// HIGHRES_IMU and GPS_RAW_INT on the boot clock, the GPS stamped at reception.
    Px4,
    /// RAW_IMU (mg, mrad/s) with SCALED_IMU2 from the second IMU, GPS_RAW_INT in Unix time,
    /// SYSTEM_TIME at 1 Hz.
    ArduPilot,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Fault {
    None,
    /// One IMU message with this accelerometer x (m/s²).
    Accel(f64),
    /// One IMU message with this gyro z (rad/s).
    Gyro(f64),
    /// Neither IMU nor GPS messages for this long (s).
    Silence(f64),
    /// Nothing sent before this flight time (s): the daemon starts on a moving vehicle.
    StartAt(f64),
}

/// One message to send, at its send time (flight time, s).
struct Outgoing {
    send_t_s: f64,
    msg: MavMessage,
    imu: bool,
}

struct Flight {
    truth: Vec<(f64, Geodetic)>,
    messages: Vec<Outgoing>,
    end_t_s: f64,
}

fn boot_us(t_s: f64) -> u64 {
    ((t_s + BOOT_OFFSET_S) * 1e6).round() as u64
}

fn gps_raw_int(f: &GnssFix, time_usec: u64) -> MavMessage {
    let v = f.velocity.expect("the simulated receiver gives velocity");
    let speed = v.v_eb_n_m_per_s.xy().norm();
    let cog = v.v_eb_n_m_per_s.y.atan2(v.v_eb_n_m_per_s.x).to_degrees().rem_euclid(360.0);
    MavMessage::GPS_RAW_INT(mav::GPS_RAW_INT_DATA {
        time_usec,
        lat: (f.position.lat_rad.to_degrees() * 1e7).round() as i32,
        lon: (f.position.lon_rad.to_degrees() * 1e7).round() as i32,
        alt: ((f.position.h_m - GEOID_M) * 1e3).round() as i32,
        eph: 90,
        epv: 140,
        vel: (speed * 100.0).round() as u16,
        cog: (cog * 100.0).round() as u16 % 36000,
        fix_type: mav::GpsFixType::GPS_FIX_TYPE_3D_FIX,
        satellites_visible: 14,
        alt_ellipsoid: (f.position.h_m * 1e3).round() as i32,
        h_acc: (f.sigma_pos_n_m.x * 2f64.sqrt() * 1e3).round() as u32,
        v_acc: (f.sigma_pos_n_m.z * 1e3).round() as u32,
        vel_acc: (v.sigma_n_m_per_s.x * 1e3).round() as u32,
        ..Default::default()
    })
}

/// The flight as `autopilot` sends it, with `fault`; `more` segments after [`SCENARIO`]'s.
fn flight(autopilot: Autopilot, fault: Fault, more: &str) -> Flight {
    let scenario: Scenario = toml::from_str(&format!("{SCENARIO}{more}")).unwrap();
    let trajectory = scenario.trajectory().unwrap();
    let spec = gins::config::load_catalog(None).unwrap().resolve("icm42688p").unwrap();
    let mut unit = ImuErrorModel::new(&spec, 11);
    let mut receiver = SimReceiver::new(SimReceiverConfig::typical(5.0), 12, 0.0, trajectory.duration_s).unwrap();
    let mut truth = Vec::new();
    let mut messages = Vec::new();
    let mut injected = false;
    for epoch in TruthGenerator::new(&trajectory, 1.0 / scenario.imu_rate_hz) {
        let t = epoch.state.t_s;
        truth.push((t, epoch.state.position));
        let sample = unit.apply(&epoch.imu).unwrap();
        let fix = receiver.observe(&epoch.state);
        match fault {
            Fault::Silence(d) if t > FAULT_AT_S && t <= FAULT_AT_S + d => continue,
            Fault::StartAt(t0) if t < t0 => continue,
            _ => {}
        }
        let (mut w, mut f) = (sample.dtheta_b_rad / sample.dt_s, sample.dv_b_m_per_s / sample.dt_s);
        if t >= FAULT_AT_S && !injected {
            injected = true;
            match fault {
                Fault::Accel(a) => f.x = a,
                Fault::Gyro(g) => w.z = g,
                Fault::None | Fault::Silence(_) | Fault::StartAt(_) => {}
            }
        }
        match autopilot {
            Autopilot::Px4 => {
                let imu = mav::HIGHRES_IMU_DATA {
                    time_usec: boot_us(t),
                    xacc: f.x as f32,
                    yacc: f.y as f32,
                    zacc: f.z as f32,
                    xgyro: w.x as f32,
                    ygyro: w.y as f32,
                    zgyro: w.z as f32,
                    fields_updated: mav::HighresImuUpdatedFlags::all(),
                    id: 0,
                    ..Default::default()
                };
                messages.push(Outgoing { send_t_s: t, msg: MavMessage::HIGHRES_IMU(imu), imu: true });
            }
            Autopilot::ArduPilot => {
                let mg = |x: f64| (x / gins_fusion::units::G0 * 1e3).round().clamp(-32767.0, 32767.0) as i16;
                let mrad = |x: f64| (x * 1e3).round().clamp(-32767.0, 32767.0) as i16;
                let raw = mav::RAW_IMU_DATA { time_usec: boot_us(t), xacc: mg(f.x), yacc: mg(f.y), zacc: mg(f.z), xgyro: mrad(w.x), ygyro: mrad(w.y), zgyro: mrad(w.z), ..Default::default() };
                messages.push(Outgoing { send_t_s: t, msg: MavMessage::RAW_IMU(raw), imu: true });
                let second = mav::SCALED_IMU2_DATA { time_boot_ms: (boot_us(t) / 1000) as u32, xacc: mg(f.x), yacc: mg(f.y), zacc: mg(f.z), ..Default::default() };
                messages.push(Outgoing { send_t_s: t, msg: MavMessage::SCALED_IMU2(second), imu: false });
                if ((t * 100.0).round() as u64).is_multiple_of(100) {
                    let time = mav::SYSTEM_TIME_DATA { time_unix_usec: UNIX_AT_BOOT_US + boot_us(t), time_boot_ms: (boot_us(t) / 1000) as u32 };
                    messages.push(Outgoing { send_t_s: t, msg: MavMessage::SYSTEM_TIME(time), imu: false });
                }
            }
        }
        if let Some(s) = fix {
            let valid = s.fix.t_s;
            let stamp = match autopilot {
                Autopilot::Px4 => boot_us(valid + GPS_LATENCY_S),
                Autopilot::ArduPilot => UNIX_AT_BOOT_US + boot_us(valid),
            };
            messages.push(Outgoing { send_t_s: valid + GPS_LATENCY_S, msg: gps_raw_int(&s.fix, stamp), imu: false });
        }
    }
    messages.sort_by(|a, b| a.send_t_s.total_cmp(&b.send_t_s));
    let end_t_s = truth.last().unwrap().0;
    Flight { truth, messages, end_t_s }
}

fn free_port(udp: bool) -> u16 {
    if udp {
        std::net::UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
    } else {
        std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
    }
}

/// What a run gave.
struct Run {
    summary: Summary,
    states: Vec<State>,
    flight: Flight,
    sent_imu: u64,
}

impl Run {
    fn source(&self) -> &SourceStatus {
        &self.summary.sources[0]
    }

    fn refused(&self, reason: &str) -> u64 {
        self.source().rejected.get(reason).copied().unwrap_or(0) + self.summary.final_status.refused.get(reason).copied().unwrap_or(0)
    }

    /// Flight time of a state (s).
    fn flight_t(s: &State) -> f64 {
        s.t_s - BOOT_OFFSET_S
    }

    /// Horizontal error of a state against the truth at its time, and its 3σ_h.
    fn error(&self, s: &State) -> (f64, f64) {
        let t = Self::flight_t(s);
        let i = self.flight.truth.partition_point(|(tt, _)| *tt < t - 1e-6).min(self.flight.truth.len() - 1);
        let (tt, p) = self.flight.truth[i];
        assert!((tt - t).abs() < 1e-5, "state at {t} has no truth sample ({tt})");
        let e = curvilinear_difference_n(&Geodetic::from_deg(s.lat_deg, s.lon_deg, s.h_m), &p);
        (e.xy().norm(), 3.0 * s.sigma_pos_n_m[0].hypot(s.sigma_pos_n_m[1]))
    }

    /// The checks every row shares (module docs).
    fn assert_kept_running_and_honest(&self) {
        self.assert_kept_running_and_honest_with(500);
    }

    /// The same, with at least `min_navigating` navigating states.
    fn assert_kept_running_and_honest_with(&self, min_navigating: usize) {
        let src = self.source();
        assert_eq!(src.dropped_queue_full, 0, "{src:?}");
        let imu_refused_at_source: u64 = src.rejected.iter().filter(|(k, _)| k.starts_with("imu")).map(|(_, n)| n).sum();
        assert_eq!(src.imu + imu_refused_at_source, self.sent_imu, "every IMU message arrived: {src:?}");
        let last = self.states.last().expect("states");
        assert!(Self::flight_t(last) > self.flight.end_t_s - 0.2, "kept running to the end: last state at {}", Self::flight_t(last));
        let navigating = self.states.iter().filter(|s| s.mode == Mode::Navigating).count();
        assert!(navigating > min_navigating, "{navigating} navigating states");
        let mut worst: (f64, f64, f64) = (0.0, 0.0, 0.0);
        for s in &self.states {
            assert!(s.is_finite(), "{s:?}");
            let (e, three_sigma) = self.error(s);
            if e / three_sigma > worst.0 / worst.1.max(1e-9) {
                worst = (e, three_sigma, Self::flight_t(s));
            }
        }
        assert!(worst.0 < worst.1, "error {:.2} m outside 3σ_h = {:.2} m at {:.2} s", worst.0, worst.1, worst.2);
    }
}

/// Fly `fault` into a daemon with `mavlink` settings.
async fn run(autopilot: Autopilot, fault: Fault, mavlink: &str) -> Run {
    run_flight(autopilot, fault, mavlink, "").await
}

/// The same, with `more` segments flown after [`SCENARIO`]'s.
async fn run_flight(autopilot: Autopilot, fault: Fault, mavlink: &str, more: &str) -> Run {
    let (port, udp) = (free_port(false), free_port(true));
    let name = format!("fault{udp}");
    let text = format!(
        "name = \"{name}\"\n[zenoh]\nlisten = [\"tcp/127.0.0.1:{port}\"]\n[publish]\nstate_rate_hz = 10.0\nlog_status = false\n\
         [navigator]\nsensor = \"icm42688p\"\nstatic_s = 8.0\n[[source]]\nkind = \"mavlink\"\nbind = \"127.0.0.1:{udp}\"\n{mavlink}\n"
    );
    let config = DaemonConfig::parse(&text, &Origin::Embedded("test")).unwrap_or_else(|e| panic!("{e}\n{text}"));
    let keys = Keys::new(&config.prefix());
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let daemon = tokio::spawn(gins::daemon::run(config, async move {
        let _ = stopped.await;
    }));
    let session = bus::connect_when_alive(&format!("tcp/127.0.0.1:{port}"), &keys.alive, Duration::from_secs(20)).await.unwrap();
    let states: Arc<Mutex<Vec<State>>> = Arc::default();
    let sink = states.clone();
    let _sub = session
        .declare_subscriber(&keys.state)
        .callback(move |s| {
            // The states before a solution are of the schema too; the faults are judged on the
            // solutions.
            let m: gins::daemon::messages::StateMessage = serde_json::from_slice(&s.payload().to_bytes()).expect("a state of the schema");
            if let gins::daemon::messages::StateMessage::Solution(state) = m {
                sink.lock().unwrap().push(state);
            }
        })
        .await
        .unwrap();
    // The newest IMU time the solver has processed, from the 1 Hz status (states may not come).
    let processed: Arc<Mutex<f64>> = Arc::new(Mutex::new(f64::NEG_INFINITY));
    let p = processed.clone();
    let _status = session
        .declare_subscriber(&keys.status)
        .callback(move |s| {
            let status: Status = serde_json::from_slice(&s.payload().to_bytes()).expect("a status of the schema");
            *p.lock().unwrap() = status.t_s.unwrap_or(f64::NEG_INFINITY);
        })
        .await
        .unwrap();

    let flight = flight(autopilot, fault, more);
    let sender = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
    sender.connect(("127.0.0.1", udp)).await.unwrap();
    let header = mavlink::MavHeader { system_id: 1, component_id: 1, sequence: 0 };
    let mut sent_imu = 0;
    for (k, m) in flight.messages.iter().enumerate() {
        let mut buf = Vec::new();
        mavlink::write_v2_msg(&mut buf, header, &m.msg).unwrap();
        sender.send(&buf).await.unwrap();
        sent_imu += u64::from(m.imu);
        if k % 10 == 0 {
            // Loopback UDP drops when the receive buffer (about 200 datagrams) overflows: pace
            // the sender well below what a loaded CI machine's daemon takes.
            tokio::time::sleep(Duration::from_millis(1)).await;
        }
    }
    // Until the solver has taken the last sample.
    let end = flight.end_t_s + BOOT_OFFSET_S;
    for _ in 0..400 {
        if states.lock().unwrap().last().is_some_and(|s| s.t_s > end - 0.2) || *processed.lock().unwrap() > end - 0.02 {
            break;
        }
        tokio::time::sleep(Duration::from_millis(25)).await;
    }
    tokio::time::sleep(Duration::from_millis(200)).await;
    stop.send(()).unwrap();
    let summary = daemon.await.unwrap().unwrap();
    let states = states.lock().unwrap().clone();
    Run { summary, states, flight, sent_imu }
}

const PX4: &str = "gnss_latency_s = 0.1";
const ARDUPILOT: &str = "imu = \"raw_imu\"\nraw_imu_units = \"ardupilot\"\ngnss_time = \"unix\"";

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn px4_as_it_sends_navigates_inside_its_sigma() {
    let r = run(Autopilot::Px4, Fault::None, PX4).await;
    r.assert_kept_running_and_honest();
    assert!(r.summary.navigator.gnss_fused > 400, "{:?}", r.summary.navigator);
    assert_eq!(r.states.last().unwrap().height_datum, gins_fusion::gnss_fix::HeightDatum::Ellipsoid, "from alt_ellipsoid");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn ardupilot_as_it_sends_navigates_inside_its_sigma_on_one_imu() {
    let r = run(Autopilot::ArduPilot, Fault::None, ARDUPILOT).await;
    r.assert_kept_running_and_honest();
    assert!(r.summary.navigator.gnss_fused > 400, "{:?}", r.summary.navigator);
    // The second IMU's messages are counted, not interleaved with the first's.
    assert_eq!(r.refused("mavlink imu message not the configured one"), r.sent_imu, "{:?}", r.source());
    assert_eq!(r.refused("imu time not increasing"), 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn absurd_imu_samples_are_refused_and_navigation_goes_on() {
    for fault in [Fault::Accel(1e30), Fault::Gyro(1e6), Fault::Accel(100.0 * gins_fusion::units::G0)] {
        let r = run(Autopilot::Px4, fault, PX4).await;
        r.assert_kept_running_and_honest();
        assert_eq!(r.refused("imu beyond the sensor's range"), 1, "{fault:?}: {:?}", r.summary.final_status.refused);
    }
}

/// Silence (neither IMU nor GPS) at 10 m/s. For 1.5 s the gap is bridged: counted, the
/// first state after it carries the grown σ (the common checks hold through it), and fixes
/// bring σ back. For 10 s there is no state until the first fix after it resumes the
/// solution.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_silence_is_bridged_with_an_honest_sigma_or_the_solution_resumes_at_the_next_fix() {
    let r = run(Autopilot::Px4, Fault::Silence(1.5), PX4).await;
    r.assert_kept_running_and_honest();
    assert_eq!(r.refused("imu gap (clock restarted)"), 1, "{:?}", r.source());
    let n = r.summary.navigator;
    assert_eq!((n.imu_gaps, n.imu_gaps_realigned), (1, 0), "{n:?}");
    assert!((1_480..=1_520).contains(&n.imu_gap_ms), "{n:?}");
    let first_after = r.states.iter().find(|s| Run::flight_t(s) > FAULT_AT_S + 1.5).unwrap();
    assert!(first_after.sigma_pos_n_m[0] > 1.5, "σ grew over the gap: {first_after:?}");
    let back = r.states.iter().find(|s| Run::flight_t(s) > FAULT_AT_S + 5.0).unwrap();
    assert!(back.mode == Mode::Navigating && back.sigma_pos_n_m[0] < 1.0, "{back:?}");

    let r = run(Autopilot::Px4, Fault::Silence(10.0), PX4).await;
    r.assert_kept_running_and_honest();
    let n = r.summary.navigator;
    assert_eq!((n.imu_gaps, n.imu_gaps_realigned), (0, 1), "{n:?}");
    let first_after = r.states.iter().find(|s| Run::flight_t(s) > FAULT_AT_S).unwrap();
    let t = Run::flight_t(first_after);
    assert!(t > FAULT_AT_S + 10.0 && t < FAULT_AT_S + 10.5, "resumed at the first fix: {t}");
    assert_eq!(first_after.mode, Mode::Navigating);
}

/// A daemon started on a moving vehicle, in a 6 °/s turn (a companion computer rebooted
/// mid-flight): levelling there would take the turn rate for the gyro bias and tilt by the
/// centripetal acceleration (with the gyro-bias bound check alone, which a slow part of the
/// turn passes, the states reached 209 m of error against a 3σ_h of 24 m). The fixes'
/// velocity shows the motion, so it aligns in motion (velocity matching over a second,
/// `gins_fusion::nav::in_motion`) and navigates within two seconds, honestly to the end.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_daemon_started_on_a_moving_vehicle_aligns_in_motion() {
    let r = run_flight(Autopilot::Px4, Fault::StartAt(52.0), PX4, WITH_A_STOP).await;
    r.assert_kept_running_and_honest_with(100);
    assert_eq!(r.summary.navigator.in_motion_alignments, 1, "{:?}", r.summary.navigator);
    let first = Run::flight_t(r.states.iter().find(|s| s.mode == Mode::Navigating).unwrap());
    assert!(first < 54.0, "navigating at {first} s, started at 52 s");
}

/// ArduPilot's Unix-time GPS stamps read as if on the boot clock (`gnss_time` left at its
/// default): every fix is refused as ahead of the IMU, status says clock mismatch, and no
/// state ever says navigating.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn gps_on_another_clock_is_refused_and_reported_as_a_clock_mismatch() {
    let r = run(Autopilot::ArduPilot, Fault::None, "imu = \"raw_imu\"\nraw_imu_units = \"ardupilot\"").await;
    let status = &r.summary.final_status;
    assert!(status.clock.mismatch, "{:?}", status.clock);
    assert!(status.clock.gnss_minus_imu_s.unwrap() > 1e9, "{:?}", status.clock);
    assert!(r.refused("gnss ahead_of_imu") > 500, "{:?}", status.refused);
    assert_eq!(r.summary.navigator.gnss_fused, 0);
    // Aligned at rest, but never given a position: no solution, no state, and status says so.
    assert!(!status.has_solution && status.mode == Mode::Aligning, "{:?}", status.mode);
    assert!(r.states.is_empty(), "{} states", r.states.len());
}

/// PX4's GPS stamps are the reception time, 0.1 s after the fix's validity. With
/// `gnss_latency_s = 0.1` the stamps are taken back to validity; without it, the navigator's
/// time-tag state finds the lag itself (`gins_fusion::nav::installation`): its estimate within
/// 20 ms of 0.1 s (within 20 ms of 0 with the setting), and the solution no worse than 1.5×
/// the one with the setting.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn px4_latency_is_found_by_the_time_tag_or_taken_off_by_the_setting() {
    let rms = |r: &Run| {
        let errs: Vec<f64> = r.states.iter().filter(|s| s.mode == Mode::Navigating && Run::flight_t(s) > 25.0).map(|s| r.error(s).0).collect();
        (errs.iter().map(|e| e * e).sum::<f64>() / errs.len() as f64).sqrt()
    };
    let with = run(Autopilot::Px4, Fault::None, PX4).await;
    let without = run(Autopilot::Px4, Fault::None, "").await;
    let tau = |r: &Run| r.summary.final_status.installation.expect("navigating").gnss_time_offset_s;
    eprintln!("horizontal RMS after 25 s: {:.3} m with gnss_latency_s = 0.1, {:.3} m without; time tag {:.3} s with, {:.3} s without", rms(&with), rms(&without), tau(&with), tau(&without));
    assert!((tau(&without) - 0.1).abs() < 0.02 && tau(&with).abs() < 0.02, "time tag {} s without the setting, {} s with", tau(&without), tau(&with));
    assert!(rms(&without) < 1.5 * rms(&with), "without {:.2} m, with {:.2} m", rms(&without), rms(&with));
}
