//! The real daemon over loopback: started in-process by `gins::daemon::run` (or as the `gins`
//! binary), each test on its own ports, talked to through Zenoh, UDP and a Python subscriber.
//! Each test checks content — positions against the simulation truth, counters against what
//! was sent — not just receipt.

use gins::daemon::bus::{self, Keys};
use gins::config::Origin;
use gins::daemon::config::DaemonConfig;
use gins::daemon::messages::{GnssIn, ImuIn, State, StateMessage, Status, IMU_SCHEMA};
use gins::daemon::Summary;
use gins_fusion::earth::{curvilinear_difference_n, Geodetic, LocalEarth};
use gins_fusion::gnss_fix::{FixType, GnssFix, ReportedAccuracy, Velocity};
use gins_fusion::nav::Mode;
use gins_fusion::Vec3;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::oneshot;
use zenoh::sample::SampleKind;

/// The Python that has the test clients: `.venv/` of the repository, made by
/// tests/python-clients.sh (the test command of README.md), else the `python3` on the PATH.
fn python3() -> std::path::PathBuf {
    let venv = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(".venv/bin/python3");
    if venv.exists() { venv } else { "python3".into() }
}

fn free_tcp_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

fn free_udp_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

/// A daemon configuration for a test: its own name (prefix) and zenoh table, no status log,
/// states at 10 Hz of input time (`every_sample`: at every IMU sample).
fn config(name: &str, zenoh: &str, body: &str) -> DaemonConfig {
    config_at(name, zenoh, body, 10.0)
}

fn config_at(name: &str, zenoh: &str, body: &str, state_rate_hz: f64) -> DaemonConfig {
    let text = format!(
        "name = \"{name}\"\n[zenoh]\n{zenoh}\n[publish]\nstate_rate_hz = {state_rate_hz}\nlog_status = false\n{body}"
    );
    DaemonConfig::parse(&text, &Origin::Embedded("test")).unwrap_or_else(|e| panic!("{e}\n{text}"))
}

fn listening(port: u16) -> String {
    format!("listen = [\"tcp/127.0.0.1:{port}\"]")
}

const SIM: &str = r#"
[navigator]
sensor = "icm42688p"
[[source]]
kind = "sim"
scenario = "uav-survey"
sensor = "icm42688p"
seed = 3
speed = 25.0
"#;

/// Start the daemon in-process; the sender shuts it down.
fn start(config: DaemonConfig) -> (oneshot::Sender<()>, tokio::task::JoinHandle<anyhow::Result<Summary>>) {
    let (stop, stopped) = oneshot::channel::<()>();
    let task = tokio::spawn(gins::daemon::run(config, async move {
        let _ = stopped.await;
    }));
    (stop, task)
}

/// A session connected to the daemon on `port`, once its token `keys.alive` is visible.
async fn connect_alive(port: u16, keys: &Keys) -> zenoh::Session {
    bus::connect_when_alive(&format!("tcp/127.0.0.1:{port}"), &keys.alive, Duration::from_secs(20)).await.unwrap()
}

fn collect<T: serde::de::DeserializeOwned + Send + 'static>(sink: &Arc<Mutex<Vec<T>>>) -> impl Fn(zenoh::sample::Sample) + Send + Sync + 'static {
    let sink = sink.clone();
    move |s| {
        let v: T = serde_json::from_slice(&s.payload().to_bytes()).expect("a message of the documented schema");
        sink.lock().unwrap().push(v);
    }
}

/// A subscriber callback keeping the solution states of `<prefix>/state` (the states before a
/// solution are checked to be of the schema and left out).
fn collect_solutions(sink: &Arc<Mutex<Vec<State>>>) -> impl Fn(zenoh::sample::Sample) + Send + Sync + 'static {
    let sink = sink.clone();
    move |s| {
        let m: StateMessage = serde_json::from_slice(&s.payload().to_bytes()).expect("a state of the documented schema");
        if let StateMessage::Solution(state) = m {
            sink.lock().unwrap().push(state);
        }
    }
}

/// Ask the queryable until it answers with a solution (20 s at most).
async fn wait_for_solution(session: &zenoh::Session, keys: &Keys) -> State {
    for _ in 0..200 {
        if let Some(s) = query_state(session, keys).await {
            return s;
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    panic!("no solution within 20 s");
}

/// The latest solution from the queryable (none while it answers that there is none yet).
async fn query_state(session: &zenoh::Session, keys: &Keys) -> Option<State> {
    query_message(session, keys).await.and_then(|m| m.solution().cloned())
}

/// The latest state message from the queryable, with a solution or without.
async fn query_message(session: &zenoh::Session, keys: &Keys) -> Option<StateMessage> {
    let replies = session.get(&keys.state).await.unwrap();
    let reply = replies.recv_async().await.ok()?;
    let sample = reply.result().ok()?;
    assert_eq!(sample.encoding(), &zenoh::bytes::Encoding::APPLICATION_JSON);
    Some(serde_json::from_slice(&sample.payload().to_bytes()).unwrap())
}

/// Truth positions of the simulated scenario at its IMU rate, from the same generator.
fn sim_truth(until_s: f64) -> Vec<(f64, Geodetic)> {
    scenario_truth("uav-survey", until_s)
}

/// Truth positions of a shipped scenario at its IMU rate, up to `until_s`.
fn scenario_truth(name: &str, until_s: f64) -> Vec<(f64, Geodetic)> {
    let scenario = gins::config::load_scenario(name).unwrap();
    let trajectory = scenario.trajectory().unwrap();
    gins_fusion::sim::TruthGenerator::new(&trajectory, 1.0 / scenario.imu_rate_hz)
        .take_while(|e| e.state.t_s <= until_s + 1.0)
        .map(|e| (e.state.t_s, e.state.position))
        .collect()
}

/// The states' position errors against the truth sampled at their times, normalized by their
/// σ per axis: the largest and the mean square.
fn normalized_position_errors(states: &[&State], truth: &[(f64, Geodetic)]) -> (f64, f64) {
    let (mut worst, mut sum_sq): (f64, f64) = (0.0, 0.0);
    for s in states {
        let (t, p) = truth[truth.partition_point(|(t, _)| *t < s.t_s - 1e-6)];
        assert!((t - s.t_s).abs() < 1e-6, "state at {} has no truth sample", s.t_s);
        let e = curvilinear_difference_n(&Geodetic::from_deg(s.lat_deg, s.lon_deg, s.h_m), &p);
        for k in 0..3 {
            let z = e[k] / s.sigma_pos_n_m[k];
            worst = worst.max(z.abs());
            sum_sq += z * z;
        }
    }
    (worst, sum_sq / (3 * states.len()) as f64)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn sim_states_match_the_truth_within_sigma_and_the_token_comes_and_goes() {
    let port = free_tcp_port();
    let mut cfg = config("simtest", &listening(port), SIM);
    cfg.duration_s = Some(200.0);
    let keys = Keys::new(&cfg.prefix());
    let (_stop, daemon) = start(cfg);
    let session = connect_alive(port, &keys).await;
    let states: Arc<Mutex<Vec<State>>> = Arc::default();
    let _sub = session.declare_subscriber(&keys.state).callback(collect_solutions(&states)).await.unwrap();
    let alive: Arc<Mutex<Vec<SampleKind>>> = Arc::default();
    let a = alive.clone();
    let _live = session.liveliness().declare_subscriber(&keys.alive).history(true).callback(move |s| a.lock().unwrap().push(s.kind())).await.unwrap();

    // Mid-run, the queryable answers with the latest state.
    tokio::time::sleep(Duration::from_secs(4)).await;
    let queried = query_state(&session, &keys).await.expect("the queryable answers with a solution");
    assert_eq!(queried.schema, "gins.state/3");
    assert!(queried.seq > 0 && queried.t_s > 60.0, "{queried:?}");

    let summary = daemon.await.unwrap().unwrap();
    assert!(summary.navigator.gnss_fused > 500, "{:?}", summary.navigator);
    assert!(summary.final_status.final_status);
    for _ in 0..100 {
        if alive.lock().unwrap().contains(&SampleKind::Delete) {
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    assert_eq!(alive.lock().unwrap().as_slice(), [SampleKind::Put, SampleKind::Delete], "token appears, then is withdrawn");

    let states = states.lock().unwrap().clone();
    let truth = sim_truth(200.0);
    let navigating: Vec<&State> = states.iter().filter(|s| s.mode == Mode::Navigating).collect();
    assert!(navigating.len() > 500, "{} navigating states of {}", navigating.len(), states.len());
    assert!(states.windows(2).all(|w| w[1].seq > w[0].seq && w[1].t_s > w[0].t_s), "ordered");
    let (worst, mean_sq) = normalized_position_errors(&navigating, &truth);
    // A consistent filter's normalized errors are N(0,1): the mean square near 1 (these are
    // correlated samples of one run, so a generous factor), none beyond 5σ.
    assert!(worst < 5.0, "worst normalized position error {worst:.2}");
    assert!(mean_sq < 2.5, "mean squared normalized error {mean_sq:.2}");
}

/// The embedded default — what `gins run` does on a fresh machine — shows a navigating state
/// about 16 s of input time after it starts (a user's first run navigates within seconds), and its states match the truth within their σ (at ten times real time here).
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn the_embedded_default_navigates_within_twenty_seconds() {
    let (_, states, first) = run_seeing_the_start(|port| {
        let mut cfg = DaemonConfig::load(None).unwrap();
        cfg.zenoh.listen = Some(vec![format!("tcp/127.0.0.1:{port}")]);
        cfg.publish.log_status = false;
        cfg.sources[0].set_speed(gins::daemon::config::Speed::Factor(10.0));
        cfg.duration_s = Some(40.0);
        cfg
    })
    .await;
    let joined_s = 51.0;
    assert!(first.t_s - joined_s < 20.0, "navigating {:.1} s after the start", first.t_s - joined_s);
    let truth = sim_truth(joined_s + 40.0);
    for s in states.iter().filter(|s| s.mode == Mode::Navigating) {
        let (_, p) = truth[truth.partition_point(|(t, _)| *t < s.t_s - 1e-6)];
        let e = curvilinear_difference_n(&Geodetic::from_deg(s.lat_deg, s.lon_deg, s.h_m), &p);
        assert!(e.xy().norm() < 3.0 * s.sigma_pos_n_m[0].hypot(s.sigma_pos_n_m[1]), "at {}: {e:?}", s.t_s);
    }
}

/// A daemon joined to a multirotor in flight (the sim source's `start_s`, 200 s: in the
/// figure eight flown with the nose held east; every catalog error of the ICM-42688-P), its
/// navigator told only `vehicle = "multirotor"`: the heading defaults to the manoeuvres, the
/// Gaussian sum of yaw EKFs gives the velocity-matching window its yaw, and the daemon
/// navigates within 12 s (the bar of `tests/filter.rs`,
/// `a_multirotor_joined_in_flight_takes_its_yaw_from_its_manoeuvres`). Its published positions
/// against the truth by the bound of `sim_states_match_the_truth_within_sigma…` (one run's
/// correlated samples): none beyond 5σ per axis, mean square below 2.5. The per-axis bound is
/// wide because one run's errors are correlated over tens of seconds: the receiver's own draw
/// can sit a few σ of its mean off for as long (docs/simulator.md, the multirotor).
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_daemon_joined_to_a_multirotor_in_flight_finds_its_yaw() {
    let body = "[navigator]\nsensor = \"icm42688p\"\nvehicle = \"multirotor\"\n[[source]]\nkind = \"sim\"\nscenario = \"multirotor-inspection\"\nsensor = \"icm42688p\"\nseed = 5\nstart_s = 200.0\noutages = \"none\"\nspeed = 25.0\n";
    let (summary, states, first) = run_seeing_the_start(|port| config("multirotor", &listening(port), body)).await;
    let nav = &summary.navigator;
    assert_eq!((nav.in_motion_alignments, nav.yaws_from_manoeuvres), (1, 1), "{nav:?}");
    assert!(first.t_s < 212.0, "navigating at {} s, joined at 200 s", first.t_s);
    let truth = scenario_truth("multirotor-inspection", 290.0);
    let navigating: Vec<&State> = states.iter().filter(|s| s.mode == Mode::Navigating).collect();
    let (worst, mean_sq) = normalized_position_errors(&navigating, &truth);
    println!("navigating at {:.1} s; worst normalized position error {worst:.2}, mean square {mean_sq:.2}; {nav:?}", first.t_s);
    assert!(navigating.len() > 500, "{} navigating states", navigating.len());
    assert!(worst < 5.0 && mean_sq < 2.5, "worst normalized position error {worst:.2}, mean square {mean_sq:.2}");
}

/// A level, stationary IMU at `p` (yaw 0): Earth rate and the reaction to gravity.
fn at_rest(p: &Geodetic) -> (Vec3, Vec3) {
    let e = LocalEarth::at(p.lat_rad, p.h_m);
    (e.omega_ie_n(), Vec3::new(0.0, 0.0, -e.g_n.z))
}

fn fix_at(t_s: f64, p: Geodetic) -> GnssFix {
    GnssFix {
        t_s,
        week: None,
        position: p,
        sigma_pos_n_m: Vec3::new(0.5, 0.5, 1.0),
        velocity: Some(Velocity { v_eb_n_m_per_s: Vec3::zeros(), sigma_n_m_per_s: Vec3::repeat(0.1), has_down: true }),
        fix: FixType::Fix3d,
        satellites: Some(12),
        geoid_height_m: None,
        height_datum: gins_fusion::gnss_fix::HeightDatum::Ellipsoid,
        reported: ReportedAccuracy::default(),
    }
}

const STATIC_NAV: &str = r#"
[navigator]
sensor = "adis16465"
vehicle = "ground"
static_s = 5.0
heading = { source = "fixed", yaw_deg = 0.0, sigma_deg = 2.0 }
"#;

fn count(s: &gins::daemon::messages::SourceStatus, reason: &str) -> u64 {
    s.rejected.get(reason).copied().unwrap_or(0)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn zenoh_inputs_feed_the_filter_and_bad_messages_are_counted() {
    let port = free_tcp_port();
    // A state per sample, so the last sample's state shows it was processed.
    let cfg = config_at("zin", &listening(port), &format!("{STATIC_NAV}\n[[source]]\nkind = \"zenoh\"\n"), 1000.0);
    let keys = Keys::new(&cfg.prefix());
    let (stop, daemon) = start(cfg);
    let session = connect_alive(port, &keys).await;
    let imu = session.declare_publisher(&keys.in_imu).congestion_control(zenoh::qos::CongestionControl::Block).await.unwrap();
    let gnss = session.declare_publisher(&keys.in_gnss).congestion_control(zenoh::qos::CongestionControl::Block).await.unwrap();

    let p = Geodetic::from_deg(47.4, 8.5, 430.0);
    let (w, f) = at_rest(&p);
    let reading = |t: f64| ImuIn {
        schema: IMU_SCHEMA.into(),
        t_s: t,
        dt_s: None,
        gyro_rad_per_s: Some(w.into()),
        accel_m_per_s2: Some(f.into()),
        dtheta_rad: None,
        dv_m_per_s: None,
    };
    let send_imu = |m: &ImuIn| serde_json::to_vec(m).unwrap();
    let mut good = 0u64;
    let mut t = 100.0;
    for k in 0..3000 {
        t = 100.0 + k as f64 * 0.01;
        imu.put(send_imu(&reading(t))).await.unwrap();
        good += 1;
        if k % 20 == 0 {
            gnss.put(serde_json::to_vec(&GnssIn::from_fix(&fix_at(t, p))).unwrap()).await.unwrap();
        }
        match k {
            500 => {
                // Garbage, an overflowing number, a wrong schema, a mixture of rates and increments.
                imu.put("not json").await.unwrap();
                imu.put(r#"{"schema":"gins.imu/1","t_s":1e999,"gyro_rad_per_s":[0,0,0],"accel_m_per_s2":[0,0,-9.8]}"#).await.unwrap();
                imu.put(send_imu(&ImuIn { schema: "gins.imu/0".into(), ..reading(t + 0.001) })).await.unwrap();
                imu.put(send_imu(&ImuIn { dtheta_rad: Some([0.0; 3]), ..reading(t + 0.001) })).await.unwrap();
                gnss.put("{\"schema\":").await.unwrap();
                // A missing field, a wrong type, 100 kB of padding, and a CBOR-encoded payload.
                imu.put(r#"{"schema":"gins.imu/1","gyro_rad_per_s":[0,0,0],"accel_m_per_s2":[0,0,-9.8]}"#).await.unwrap();
                imu.put(r#"{"schema":"gins.imu/1","t_s":"now","gyro_rad_per_s":[0,0,0],"accel_m_per_s2":[0,0,-9.8]}"#).await.unwrap();
                gnss.put(vec![b' '; 100_000]).await.unwrap();
                imu.put(send_imu(&reading(t + 0.001))).encoding(zenoh::bytes::Encoding::APPLICATION_CBOR).await.unwrap();
            }
            // A duplicate and a sample going backwards.
            600 => {
                imu.put(send_imu(&reading(t))).await.unwrap();
                imu.put(send_imu(&reading(t - 0.5))).await.unwrap();
            }
            // An overflowing-but-finite specific force: beyond any accelerometer.
            800 => imu.put(send_imu(&ImuIn { accel_m_per_s2: Some([1e300, 0.0, -9.8]), ..reading(t + 0.005) })).await.unwrap(),
            // An impossible latitude and, once navigating, a 50 m outlier.
            701 => gnss.put(serde_json::to_vec(&GnssIn { lat_deg: 95.0, ..GnssIn::from_fix(&fix_at(t, p)) }).unwrap()).await.unwrap(),
            2001 => {
                let off = gins_fusion::earth::displaced(&p, &Vec3::new(50.0, 0.0, 0.0));
                gnss.put(serde_json::to_vec(&GnssIn::from_fix(&fix_at(t, off))).unwrap()).await.unwrap();
            }
            _ => {}
        }
    }
    // A gap of 2 s: the clock restarts, then 100 more good samples with fixes.
    for k in 0..100 {
        t = 132.0 + k as f64 * 0.01;
        imu.put(send_imu(&reading(t))).await.unwrap();
        good += 1;
        if k % 20 == 10 {
            gnss.put(serde_json::to_vec(&GnssIn::from_fix(&fix_at(t, p))).unwrap()).await.unwrap();
        }
    }
    // The daemon keeps running through all of it: it catches up with the last sample.
    let mut last = None;
    for _ in 0..400 {
        last = query_state(&session, &keys).await;
        if last.as_ref().is_some_and(|s| (s.t_s - t).abs() < 1e-9) {
            break;
        }
        tokio::time::sleep(Duration::from_millis(25)).await;
    }
    let last = last.expect("a state");
    assert!((last.t_s - t).abs() < 1e-9, "the last state is at {} s, not {t} s", last.t_s);
    stop.send(()).unwrap();
    let summary = daemon.await.unwrap().unwrap();
    let src = &summary.sources[0];
    assert_eq!(src.dropped_queue_full, 0);
    // Stopped after the last sample was processed: nothing was left in the queue.
    assert_eq!(summary.final_status.unprocessed_at_shutdown, Default::default());
    assert_eq!(count(src, "imu malformed json"), 2, "{src:?}");
    assert_eq!(count(src, "imu wrong schema"), 1, "{src:?}");
    assert_eq!(count(src, "imu needs gyro+accel rates or dtheta+dv increments"), 1, "{src:?}");
    assert_eq!(count(src, "imu time not increasing"), 2, "{src:?}");
    assert_eq!(count(src, "imu gap (clock restarted)"), 1, "{src:?}");
    assert_eq!(count(src, "imu first reading (starts the clock)"), 1, "{src:?}");
    assert_eq!(count(src, "gnss malformed json"), 1, "{src:?}");
    assert_eq!(count(src, "imu missing field"), 1, "{src:?}");
    assert_eq!(count(src, "imu wrong type"), 1, "{src:?}");
    assert_eq!(count(src, "gnss payload too large"), 1, "{src:?}");
    assert_eq!(count(src, "imu wrong encoding"), 1, "{src:?}");
    // Every good reading but the first (clock start) and the one after the gap reached the
    // filter; so did the 1e300 one, which the navigator refused.
    assert_eq!(src.imu, good - 2 + 1, "{src:?}");
    assert_eq!(summary.navigator.imu_samples, good - 2);
    let refused = &summary.final_status.refused;
    assert_eq!(refused.get("imu beyond the sensor's range"), Some(&1), "{refused:?}");
    assert_eq!(refused.get("gnss invalid"), Some(&1), "{refused:?}");
    assert_eq!(refused.get("gnss gate"), Some(&1), "{refused:?}");
    assert!(summary.navigator.gnss_fused > 100, "{:?}", summary.navigator);
    assert_eq!(last.mode, Mode::Navigating);
    let e = curvilinear_difference_n(&Geodetic::from_deg(last.lat_deg, last.lon_deg, last.h_m), &p);
    for k in 0..3 {
        assert!(e[k].abs() < 5.0 * last.sigma_pos_n_m[k], "axis {k}: error {:.3} m, σ {:.3} m", e[k], last.sigma_pos_n_m[k]);
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn mavlink_over_udp_feeds_the_filter_and_garbage_is_counted() {
    use mavlink::dialects::common::{GpsFixType, GpsInputIgnoreFlags, MavMessage, GPS_INPUT_DATA, HIGHRES_IMU_DATA};
    let (port, udp) = (free_tcp_port(), free_udp_port());
    let cfg = config_at("mav", &listening(port), &format!("{STATIC_NAV}\n[[source]]\nkind = \"mavlink\"\nbind = \"127.0.0.1:{udp}\"\n"), 1000.0);
    let keys = Keys::new(&cfg.prefix());
    let (stop, daemon) = start(cfg);
    let session = connect_alive(port, &keys).await;

    let p = Geodetic::from_deg(47.4, 8.5, 430.0);
    let (w, f) = at_rest(&p);
    let sender = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
    sender.connect(("127.0.0.1", udp)).await.unwrap();
    let header = mavlink::MavHeader { system_id: 1, component_id: 1, sequence: 0 };
    let frame = |m: &MavMessage| {
        let mut buf = Vec::new();
        mavlink::write_v2_msg(&mut buf, header, m).unwrap();
        buf
    };
    let boot_us = 5_000_000u64;
    let mut sent_imu = 0u64;
    for k in 0..2000u64 {
        let time_usec = boot_us + k * 10_000;
        let imu = MavMessage::HIGHRES_IMU(HIGHRES_IMU_DATA {
            time_usec,
            xacc: f.x as f32,
            yacc: f.y as f32,
            zacc: f.z as f32,
            xgyro: w.x as f32,
            ygyro: w.y as f32,
            zgyro: w.z as f32,
            fields_updated: mavlink::dialects::common::HighresImuUpdatedFlags::all(),
            ..Default::default()
        });
        sender.send(&frame(&imu)).await.unwrap();
        sent_imu += 1;
        if k % 20 == 0 {
            let gps = MavMessage::GPS_INPUT(GPS_INPUT_DATA {
                time_usec,
                lat: (p.lat_rad.to_degrees() * 1e7).round() as i32,
                lon: (p.lon_rad.to_degrees() * 1e7).round() as i32,
                alt: p.h_m as f32,
                hdop: 0.8,
                vdop: 1.2,
                horiz_accuracy: 0.7,
                vert_accuracy: 1.0,
                speed_accuracy: 0.1,
                ignore_flags: GpsInputIgnoreFlags::empty(),
                fix_type: GpsFixType::GPS_FIX_TYPE_3D_FIX,
                satellites_visible: 14,
                ..Default::default()
            });
            sender.send(&frame(&gps)).await.unwrap();
        }
        if k == 700 {
            // Garbage, and a frame with a broken checksum.
            sender.send(b"hello, flight controller").await.unwrap();
            let mut bad = frame(&imu);
            let n = bad.len();
            bad[n - 1] ^= 0xff;
            sender.send(&bad).await.unwrap();
        }
        if k % 50 == 0 {
            // Loopback UDP drops when the receive buffer overflows: pace the sender a little.
            tokio::time::sleep(Duration::from_millis(2)).await;
        }
    }
    let t_end = (boot_us + 1999 * 10_000) as f64 * 1e-6;
    let mut last = None;
    for _ in 0..400 {
        last = query_state(&session, &keys).await;
        if last.as_ref().is_some_and(|s| (s.t_s - t_end).abs() < 1e-6) {
            break;
        }
        tokio::time::sleep(Duration::from_millis(25)).await;
    }
    stop.send(()).unwrap();
    let summary = daemon.await.unwrap().unwrap();
    let src = &summary.sources[0];
    assert_eq!(count(src, "mavlink datagram without a valid message"), 2, "{src:?}");
    assert_eq!(src.imu, sent_imu - 1, "all but the clock-starting reading: {src:?}");
    assert_eq!(src.gnss, 100, "{src:?}");
    assert!(summary.navigator.gnss_fused > 50, "{:?}", summary.navigator);
    let last = last.expect("a state");
    assert!((last.t_s - t_end).abs() < 1e-6, "the last state is at {} s, not {t_end} s", last.t_s);
    assert_eq!(last.mode, Mode::Navigating);
    let e = curvilinear_difference_n(&Geodetic::from_deg(last.lat_deg, last.lon_deg, last.h_m), &p);
    assert!(e.xy().norm() < 5.0 * last.sigma_pos_n_m[0].hypot(last.sigma_pos_n_m[1]), "error {e:?}");
}

/// pymavlink (what a Python user of an autopilot has) drives the mavlink source: PX4's
/// HIGHRES_IMU and GPS_RAW_INT with its extension fields, through examples/mavlink_feed.py.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_pymavlink_sender_drives_the_mavlink_source() {
    let (port, udp) = (free_tcp_port(), free_udp_port());
    let cfg = config_at("pymav", &listening(port), &format!("{STATIC_NAV}\n[[source]]\nkind = \"mavlink\"\nbind = \"127.0.0.1:{udp}\"\n"), 10.0);
    let keys = Keys::new(&cfg.prefix());
    let (stop, daemon) = start(cfg);
    let session = connect_alive(port, &keys).await;
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/mavlink_feed.py");
    let out = tokio::task::spawn_blocking(move || {
        std::process::Command::new(python3())
            .args([script, "--target", &format!("127.0.0.1:{udp}"), "--seconds", "20", "--speed", "0"])
            .output()
            .expect("the python3 of .venv/ (tests/python-clients.sh) runs")
    })
    .await
    .unwrap();
    assert!(out.status.success(), "pymavlink sender failed: {}", String::from_utf8_lossy(&out.stderr));
    let t_end = 5.0 + 1999.0 / 100.0;
    let mut last = None;
    for _ in 0..400 {
        last = query_state(&session, &keys).await;
        if last.as_ref().is_some_and(|s| s.t_s > t_end - 0.11) {
            break;
        }
        tokio::time::sleep(Duration::from_millis(25)).await;
    }
    stop.send(()).unwrap();
    let summary = daemon.await.unwrap().unwrap();
    let src = &summary.sources[0];
    assert_eq!((src.imu, src.gnss), (1999, 100), "{src:?}");
    assert_eq!(src.rejected.values().sum::<u64>(), 1, "only the clock-starting reading: {src:?}");
    let last = last.expect("a state");
    assert_eq!(last.mode, Mode::Navigating);
    assert_eq!(last.height_datum, gins_fusion::gnss_fix::HeightDatum::Ellipsoid, "from alt_ellipsoid");
    let e = curvilinear_difference_n(&Geodetic::from_deg(last.lat_deg, last.lon_deg, last.h_m), &Geodetic::from_deg(47.4, 8.5, 430.0));
    for k in 0..3 {
        assert!(e[k].abs() < 3.0 * last.sigma_pos_n_m[k], "axis {k}: error {:.3} m, σ {:.3} m", e[k], last.sigma_pos_n_m[k]);
    }
    // h_acc = 1 m is 0.71 m per axis, of which a 3D fix's wander takes 0.35 (half of it: the
    // class's 1 m is more than the receiver says; `gins_fusion::nav::installation`): over 20 s
    // of a wander correlated over 60 s the white part averages out, the wander does not.
    let wander = 0.5 * 1.0 / 2f64.sqrt();
    assert!(last.sigma_pos_n_m[0] < 0.71 && last.sigma_pos_n_m[0] > 0.8 * wander, "{last:?}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn through_a_router_clients_get_the_same_stream() {
    let router_port = free_tcp_port();
    let router = bus::open(&gins::daemon::config::ZenohSettings {
        mode: Some("router".into()),
        listen: Some(vec![format!("tcp/127.0.0.1:{router_port}")]),
        ..Default::default()
    })
    .await
    .unwrap();
    let endpoint = format!("tcp/127.0.0.1:{router_port}");
    let client = format!("mode = \"client\"\nlisten = []\nconnect = [\"{endpoint}\"]");
    let mut cfg = config("routed", &client, SIM);
    cfg.duration_s = Some(120.0);
    let keys = Keys::new(&cfg.prefix());
    let subscriber = bus::open(&gins::daemon::config::ZenohSettings {
        mode: Some("client".into()),
        connect: Some(vec![endpoint]),
        ..bus::connecting("unused")
    })
    .await
    .unwrap();
    let states: Arc<Mutex<Vec<State>>> = Arc::default();
    let statuses: Arc<Mutex<Vec<Status>>> = Arc::default();
    let _s1 = subscriber.declare_subscriber(&keys.state).callback(collect_solutions(&states)).await.unwrap();
    let _s2 = subscriber.declare_subscriber(&keys.status).callback(collect(&statuses)).await.unwrap();
    let (_stop, daemon) = start(cfg);
    let summary = daemon.await.unwrap().unwrap();
    tokio::time::sleep(Duration::from_millis(300)).await;
    let states = states.lock().unwrap().clone();
    assert!(states.len() > 300, "{} states through the router", states.len());
    assert!(states.windows(2).all(|w| w[1].seq > w[0].seq));
    let last = states.last().unwrap();
    assert_eq!(last.mode, Mode::Navigating);
    assert!((last.lat_deg - 54.2).abs() < 0.1 && (last.lon_deg - 37.6).abs() < 0.1, "{last:?}");
    let statuses = statuses.lock().unwrap().clone();
    assert!(statuses.last().is_some_and(|s| s.final_status && s.navigator == summary.navigator), "the final status arrives");
    router.close().await.unwrap();
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn the_python_subscriber_decodes_the_state() {
    let port = free_tcp_port();
    let cfg = config("py", &listening(port), SIM);
    let keys = Keys::new(&cfg.prefix());
    let (stop, daemon) = start(cfg);
    let up = connect_alive(port, &keys).await;
    wait_for_solution(&up, &keys).await;
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/subscribe.py");
    let out = tokio::task::spawn_blocking(move || {
        std::process::Command::new(python3())
            .args([script, "--connect", &format!("tcp/127.0.0.1:{port}"), "--key", "gins/py/state", "--count", "5", "--json", "--timeout", "30"])
            .output()
            .expect("the python3 of .venv/ (tests/python-clients.sh) runs")
    })
    .await
    .unwrap();
    assert!(out.status.success(), "python subscriber failed: {}", String::from_utf8_lossy(&out.stderr));
    let lines: Vec<serde_json::Value> = String::from_utf8_lossy(&out.stdout).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert_eq!(lines.len(), 5);
    for v in &lines {
        assert_eq!(v["schema"], "gins.state/3");
        assert_eq!(v["key"], "gins/py/state");
        assert_eq!(v["encoding"], "application/json");
        // Python decoded the same numbers the daemon published: a state of this scenario, and
        // nothing but the schema's fields (and the two the script adds).
        let mut fields = v.as_object().unwrap().clone();
        fields.remove("key");
        fields.remove("encoding");
        let state: State = serde_json::from_value(serde_json::Value::Object(fields)).unwrap();
        assert!(!v.as_object().unwrap().values().any(serde_json::Value::is_null), "no null: {v}");
        assert!((state.lat_deg - 54.2).abs() < 0.05 && (state.lon_deg - 37.6).abs() < 0.05, "{state:?}");
    }
    // The lines a user reads, for a state and for a status.
    for (key, says) in [("gins/py/state", " m (ellipsoid)  sigma_h "), ("gins/py/status", "  solution True  ")] {
        let out = tokio::task::spawn_blocking(move || {
            std::process::Command::new(python3())
                .args([script, "--connect", &format!("tcp/127.0.0.1:{port}"), "--key", key, "--count", "2", "--timeout", "30"])
                .output()
                .expect("the python3 of .venv/ (tests/python-clients.sh) runs")
        })
        .await
        .unwrap();
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "{key}: {}", String::from_utf8_lossy(&out.stderr));
        assert!(text.lines().count() == 2 && text.lines().all(|l| l.starts_with(key) && l.contains(says)), "{key}: {text}");
    }
    stop.send(()).unwrap();
    daemon.await.unwrap().unwrap();
}

fn temp_config(name: &str, text: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("gins-daemon-test-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("gins.toml");
    std::fs::write(&path, text).unwrap();
    path
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn the_binary_shuts_down_cleanly_on_sigterm() {
    let port = free_tcp_port();
    let text = format!("name = \"term\"\n[zenoh]\n{}\n[publish]\nstate_rate_hz = 5.0\n{SIM}", listening(port));
    let path = temp_config("term", &text);
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_gins"))
        .args(["run", "--config", path.to_str().unwrap(), "--speed", "5"])
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let keys = Keys::new("gins/term");
    let session = connect_alive(port, &keys).await;
    let statuses: Arc<Mutex<Vec<Status>>> = Arc::default();
    let _s = session.declare_subscriber(&keys.status).callback(collect(&statuses)).await.unwrap();
    let alive: Arc<Mutex<Vec<SampleKind>>> = Arc::default();
    let a = alive.clone();
    let _live = session.liveliness().declare_subscriber(&keys.alive).history(true).callback(move |s| a.lock().unwrap().push(s.kind())).await.unwrap();
    tokio::time::sleep(Duration::from_millis(1500)).await;
    let killed = std::process::Command::new("kill").args(["-TERM", &child.id().to_string()]).status().unwrap();
    assert!(killed.success());
    let status = tokio::task::spawn_blocking(move || {
        let s = child.wait().unwrap();
        let mut err = String::new();
        std::io::Read::read_to_string(child.stderr.as_mut().unwrap(), &mut err).unwrap();
        (s, err)
    })
    .await
    .unwrap();
    assert!(status.0.success(), "exit {:?}: {}", status.0, status.1);
    assert!(status.1.contains("shutdown requested") && status.1.contains("gins daemon stopped"), "{}", status.1);
    // The status line is logged each second: mode, position, σ, GNSS age, counters.
    assert!(status.1.contains("| σh ") && status.1.contains("GNSS age") && status.1.contains("drops 0"), "{}", status.1);
    tokio::time::sleep(Duration::from_millis(300)).await;
    let statuses = statuses.lock().unwrap().clone();
    assert!(statuses.len() >= 2, "1 Hz status: {}", statuses.len());
    assert!(statuses.last().unwrap().final_status, "the last status is the final one");
    assert!(statuses[..statuses.len() - 1].iter().all(|s| !s.final_status));
    assert_eq!(alive.lock().unwrap().last(), Some(&SampleKind::Delete), "the token is withdrawn");
    std::fs::remove_dir_all(path.parent().unwrap()).ok();
}

#[test]
fn a_config_error_names_file_line_and_key_and_nothing_starts() {
    let port = free_tcp_port();
    let text = format!("name = \"bad\"\n[zenoh]\n{}\n[publish]\nstate_rate_hz = 5.0\nsate_every = 3\n{SIM}", listening(port));
    let path = temp_config("bad", &text);
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_gins")).args(["run", "--config", path.to_str().unwrap()]).output().unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains(&format!("{}:6:", path.display())) && err.contains("sate_every"), "{err}");
    assert!(std::net::TcpStream::connect(("127.0.0.1", port)).is_err(), "nothing listens");
    // A source that cannot start is a configuration error too.
    let missing = text.replace("sate_every = 3\n", "").replace("scenario = \"uav-survey\"", "scenario = \"no-such\"");
    std::fs::write(&path, missing).unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_gins")).args(["run", "--config", path.to_str().unwrap()]).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("no-such"), "{}", String::from_utf8_lossy(&out.stderr));
    std::fs::remove_dir_all(path.parent().unwrap()).ok();
}

/// A daemon publishes a state from its first moment: before any input the queryable answers
/// `waiting`, while it levels the states say `aligning` with no solution (once a second of
/// input time), and then the solutions follow; every one of the schema, in one sequence.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_state_says_no_solution_yet_from_the_start() {
    let port = free_tcp_port();
    let cfg = config("early", &listening(port), &SIM.replace("speed = 25.0", "speed = 10.0"));
    let keys = Keys::new(&cfg.prefix());
    let messages: Arc<Mutex<Vec<StateMessage>>> = Arc::default();
    let (stop, daemon) = start(cfg);
    let session = connect_alive(port, &keys).await;
    let _sub = session.declare_subscriber(&keys.state).callback(collect(&messages)).await.unwrap();
    let first = query_message(&session, &keys).await.expect("the queryable answers at once");
    assert!(first.solution().is_none() && matches!(first.mode(), Mode::Waiting | Mode::Aligning), "{first:?}");
    wait_for_solution(&session, &keys).await;
    tokio::time::sleep(Duration::from_millis(500)).await;
    stop.send(()).unwrap();
    daemon.await.unwrap().unwrap();
    let messages = messages.lock().unwrap().clone();
    let before: Vec<_> = messages.iter().take_while(|m| m.solution().is_none()).collect();
    assert!(before.len() >= 5 && before.iter().all(|m| matches!(m.mode(), Mode::Waiting | Mode::Aligning)), "{before:?}");
    // Once a second of input time, not at the state rate.
    if let (StateMessage::NoSolution(a), StateMessage::NoSolution(b)) = (before[before.len() - 2], before[before.len() - 1]) {
        assert!((b.t_s.unwrap() - a.t_s.unwrap() - 1.0).abs() < 0.05, "{a:?} {b:?}");
    }
    assert!(messages[before.len()..].iter().all(|m| m.solution().is_some()), "no solution once navigating");
    let seq = |m: &StateMessage| match m {
        StateMessage::Solution(s) => s.seq,
        StateMessage::NoSolution(n) => n.seq,
    };
    assert!(messages.windows(2).all(|w| seq(&w[1]) > seq(&w[0])));
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn echo_prints_states_and_exits_after_count() {
    let port = free_tcp_port();
    let cfg = config("echo", &listening(port), SIM);
    let keys = Keys::new(&cfg.prefix());
    let (stop, daemon) = start(cfg);
    let up = connect_alive(port, &keys).await;
    wait_for_solution(&up, &keys).await;
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let run = |json: bool| {
        let endpoint = endpoint.clone();
        tokio::task::spawn_blocking(move || {
            let mut args = vec!["echo", "--connect", &endpoint, "--key", "gins/echo/state", "--count", "3"];
            if json {
                args.push("--json");
            }
            std::process::Command::new(env!("CARGO_BIN_EXE_gins")).args(args).output().unwrap()
        })
    };
    let (readable, raw) = (run(false).await.unwrap(), run(true).await.unwrap());
    stop.send(()).unwrap();
    daemon.await.unwrap().unwrap();
    assert!(readable.status.success(), "{}", String::from_utf8_lossy(&readable.stderr));
    let lines: Vec<String> = String::from_utf8_lossy(&readable.stdout).lines().map(String::from).collect();
    assert_eq!(lines.len(), 3, "{lines:?}");
    assert!(lines.iter().all(|l| l.starts_with("t ") && l.contains("54.2") && l.contains(" m/s ")), "{lines:?}");
    let states: Vec<StateMessage> = String::from_utf8_lossy(&raw.stdout).lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    assert!(states.len() == 3 && states.iter().all(|s| s.solution().is_some()), "{states:?}");
}

/// Run the daemon of `cfg` (listening on `port`) to its end, collecting every state it
/// publishes.
async fn run_collecting_states(cfg: DaemonConfig, port: u16) -> (Summary, Vec<State>) {
    let (summary, messages) = run_collecting_messages(cfg, port).await;
    (summary, messages.into_iter().filter_map(|m| m.solution().cloned()).collect())
}

/// Run a daemon to its end, keeping every state message (with and without a solution) from
/// the moment the subscriber is up.
async fn run_collecting_messages(cfg: DaemonConfig, port: u16) -> (Summary, Vec<StateMessage>) {
    let keys = Keys::new(&cfg.prefix());
    let (_stop, daemon) = start(cfg);
    let session = connect_alive(port, &keys).await;
    let messages: Arc<Mutex<Vec<StateMessage>>> = Arc::default();
    let _sub = session.declare_subscriber(&keys.state).callback(collect(&messages)).await.unwrap();
    let summary = daemon.await.unwrap().unwrap();
    let messages = messages.lock().unwrap().clone();
    (summary, messages)
}

/// Run a daemon, on a fresh port each try, until its subscriber saw the navigator start
/// ([`first_navigating`]): the run is deterministic, but on a loaded machine the subscriber
/// may come up after the start. Three tries. The solution states, and the first navigating.
async fn run_seeing_the_start(config: impl Fn(u16) -> DaemonConfig) -> (Summary, Vec<State>, State) {
    for _ in 0..3 {
        let port = free_tcp_port();
        let (summary, messages) = run_collecting_messages(config(port), port).await;
        if let Some(first) = first_navigating(&messages) {
            return (summary, messages.iter().filter_map(|m| m.solution().cloned()).collect(), first);
        }
    }
    panic!("three runs whose subscriber missed the navigator's start");
}

/// The first navigating state, when the message before it was received too (their sequence
/// numbers are consecutive) and was not yet a solution (no solution, or aligning): then it is
/// the daemon's first, not the first that a subscriber which came up late, or a publisher that
/// dropped states, let through. A subscriber that missed the start can see a coasting state
/// and then a navigating one, consecutive, at the end of the first outage window.
fn first_navigating(messages: &[StateMessage]) -> Option<State> {
    let seq = |m: &StateMessage| match m {
        StateMessage::Solution(s) => s.seq,
        StateMessage::NoSolution(n) => n.seq,
    };
    let i = messages.iter().position(|m| m.solution().is_some_and(|s| s.mode == Mode::Navigating))?;
    let before = messages.get(i.checked_sub(1)?)?;
    let not_yet = before.solution().is_none_or(|s| s.mode == Mode::Aligning);
    (not_yet && seq(before) + 1 == seq(&messages[i])).then(|| messages[i].solution().cloned()).flatten()
}

/// The drive dataset's navigator settings without its [noise] tuning
/// (config/datasets/rtklib-drive.toml): only the catalog sensor `drive_replay` names.
const DRIVE_UNTUNED: &str = "min_fix = \"rtk_fixed\"\nfuse_velocity = false\nsigma_scale = 3\nstatic_s = 30.0\n\
                             heading = { source = \"gnss_course\", min_speed_m_per_s = 5.0, sideslip_sigma_deg = 10.0 }\nnhc_mounting_sigma_deg = 2.0\n";

/// The recorded drive's files.
const DRIVE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/data/rtklib-drive");

/// A daemon body replaying the recorded drive on the dataset's time base and mounting, with
/// the catalog's ism330dhcx in a ground vehicle and the antenna's lever arm; `navigator` and
/// `source` add keys to those tables.
fn drive_replay(navigator: &str, source: &str) -> String {
    format!(
        r#"
[navigator]
sensor = "ism330dhcx"
vehicle = "ground"
lever_arm_b_m = [0.0, -0.05, 0.0]
{navigator}
[[source]]
kind = "replay"
imu = "{DRIVE}/imu_1934_gpst_si.csv"
gnss = "{DRIVE}/gnss_1934_sf.pos"
imu_time_offset_s = -0.111
imu_clock_drift_ppm = 291.7
sensor_to_body = [[-0.988660423, -0.092585519, 0.118230661], [-0.093239486, 0.995643711, 0.0], [-0.117715614, -0.011023766, -0.992986158]]
{source}"#
    )
}

/// The recorded drive replayed through the daemon as fast as it goes, on the dataset's time
/// base (offset and clock drift): every IMU row and every fix reaches the solver, the rows
/// come on the drift-corrected clock, the mounting rotation levels the solution, and while
/// GNSS is fused the published positions sit on the RTK fixes.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn replay_of_the_recorded_drive_reaches_the_solver_and_sits_on_rtk() {
    let data = DRIVE;
    let port = free_tcp_port();
    let body = drive_replay("", "speed = 20.0\n");
    let mut cfg = config("drive", &listening(port), &body);
    cfg.duration_s = Some(70.0);
    let (summary, states) = run_collecting_states(cfg, port).await;
    let src = &summary.sources[0];
    let bytes = std::fs::read(format!("{data}/gnss_1934_sf.pos")).unwrap();
    let (fixes, _, _) = gins_gnss::reader::read_all(&bytes, gins_gnss::reader::Format::Pos);
    // 70 s of rows stamped 10 ms apart by a clock 291.7 ppm fast, so 70 s hold 7002 of them
    // (the first row only starts the clock), and every fix up to there (those before the first
    // IMU row included).
    let t_end = 243_261.854 - 0.111 + 70.01;
    let expected_fixes = fixes.iter().filter(|f| f.t_s <= t_end + 1e-6).count() as u64;
    // The source runs ahead of the solver by up to a queue's length; what was still queued
    // when the duration was reached is counted in the final status, so delivered = processed
    // + unprocessed, and the solver processed exactly 70 s.
    let left = summary.final_status.unprocessed_at_shutdown;
    let nav = &summary.navigator;
    assert!((7001..=7003).contains(&(nav.imu_samples + nav.imu_rejected)), "{nav:?}");
    assert_eq!(src.imu, nav.imu_samples + nav.imu_rejected + left.imu, "{src:?} {nav:?} {left:?}");
    let processed_fixes = src.gnss - left.gnss;
    assert!(processed_fixes.abs_diff(expected_fixes) <= 1, "{src:?} {left:?}, {expected_fixes} fixes expected");
    assert!(src.rejected.is_empty(), "{src:?}");
    // The recording reader of gins replay hands each fix over before the first sample later
    // than it: fused directly, none by rewinding the navigator.
    assert!(nav.gnss_fused > 0 && nav.delayed_fused == 0, "{nav:?}");
    let first = states.first().expect("states once aligned");
    // The raw sensor's z points up; the rotation makes the body FRD, so a car on a street has
    // small roll and pitch (levelled at rest to roll −1.1°, then propagated to the first state,
    // which comes once moving, on a hill street). Without the rotation roll would be ~180°.
    assert!(first.roll_deg.abs() < 5.0 && first.pitch_deg.abs() < 5.0, "{first:?}");
    let mut compared = 0;
    for s in states.iter().filter(|s| s.mode == Mode::Navigating && s.gnss_age_s.is_some_and(|a| a < 0.3)) {
        // The RTK position interpolated to the state's time between the bracketing 4 Hz fixes.
        let i = fixes.partition_point(|f| f.t_s <= s.t_s);
        let (Some(a), Some(b)) = (i.checked_sub(1).and_then(|j| fixes.get(j)), fixes.get(i)) else { continue };
        let w = (s.t_s - a.t_s) / (b.t_s - a.t_s);
        let lerp = |x: f64, y: f64| x + w * (y - x);
        let rtk = Geodetic { lat_rad: lerp(a.position.lat_rad, b.position.lat_rad), lon_rad: lerp(a.position.lon_rad, b.position.lon_rad), h_m: lerp(a.position.h_m, b.position.h_m) };
        let e = curvilinear_difference_n(&Geodetic::from_deg(s.lat_deg, s.lon_deg, s.h_m), &rtk);
        assert!(e.xy().norm() < 1.0, "at {} s the state is {:.2} m from the RTK fix", s.t_s, e.xy().norm());
        compared += 1;
    }
    assert!(compared > 20, "{compared} states compared");
}

/// The drive's published states scored against its RTK-fixed epochs: each state with an RTK
/// epoch on each side within 0.3 s, its error at the antenna against the RTK interpolated to
/// its time, and σ_h the state's and the fix's together.
struct DriveScore {
    /// RMS horizontal error of the states with a fix fused within 0.3 s, away from the windows
    /// (m), and how many.
    rms: f64,
    with_gnss: usize,
    /// The worst error/σ_h of the states inside the outage windows, and how many were scored.
    worst_in: f64,
    in_windows: usize,
    /// Per window, from its end to the first state back inside 3σ (s; ∞ if none in 10 s).
    back: Vec<f64>,
}

impl DriveScore {
    /// The states scored against the RTK epochs on the receiver's clock: an epoch stamped t
    /// was valid at t − τ, τ the time tag the navigator estimates (each state's), so a state
    /// is scored where it puts the antenna then, p − v τ.
    fn of(states: &[State], windows: &[(f64, f64)]) -> Self {
        let bytes = std::fs::read(format!("{DRIVE}/gnss_1934_sf.pos")).unwrap();
        let (fixes, _, _) = gins_gnss::reader::read_all(&bytes, gins_gnss::reader::Format::Pos);
        let rtk: Vec<GnssFix> = fixes.into_iter().filter(|f| f.fix == FixType::RtkFixed).collect();
        let lever_b = Vec3::new(0.0, -0.05, 0.0);
        // (t, error at the antenna, σ_h of the state and the fix together), per state with an RTK
        // epoch on each side within 0.3 s.
        let scored: Vec<(f64, f64, f64, Option<f64>)> = states
            .iter()
            .filter(|s| s.mode != Mode::Aligning)
            .filter_map(|s| {
                let i = rtk.partition_point(|f| f.t_s <= s.t_s);
                let (a, b, c) = (rtk.get(i.checked_sub(1)?)?, rtk.get(i)?, rtk.get(i + 1)?);
                if c.t_s - a.t_s > 0.6 {
                    return None;
                }
                // Quadratic (three-epoch Lagrange) interpolation: a chord between two epochs
                // 0.25 s apart is off by a·Δt²/8, 2 cm in the drive's 3 m/s² turns; the
                // parabola's error is of the jerk, below a millimetre.
                let (ta, tb, tc, t) = (a.t_s, b.t_s, c.t_s, s.t_s);
                let (wa, wb, wc) = ((t - tb) * (t - tc) / ((ta - tb) * (ta - tc)), (t - ta) * (t - tc) / ((tb - ta) * (tb - tc)), (t - ta) * (t - tb) / ((tc - ta) * (tc - tb)));
                let mix = |x: fn(&GnssFix) -> f64| wa * x(a) + wb * x(b) + wc * x(c);
                let truth = Geodetic { lat_rad: mix(|f| f.position.lat_rad), lon_rad: mix(|f| f.position.lon_rad), h_m: mix(|f| f.position.h_m) };
                let q_nb = gins_fusion::attitude::Euler::from_deg(s.yaw_deg, s.pitch_deg, s.roll_deg).to_q_nb();
                let antenna = gins_fusion::earth::displaced(&Geodetic::from_deg(s.lat_deg, s.lon_deg, s.h_m), &(q_nb * lever_b - Vec3::from(s.v_n_m_per_s) * s.gnss_time_offset_s));
                let e = curvilinear_difference_n(&antenna, &truth).xy().norm();
                let sigma = s.sigma_pos_n_m[0].hypot(s.sigma_pos_n_m[1]).hypot(a.sigma_horizontal_m());
                Some((s.t_s, e, sigma, s.gnss_age_s))
            })
            .collect();
        let in_window = |t: f64| windows.iter().any(|(a, b)| t > *a && t <= *b);
        let near_window = |t: f64| windows.iter().any(|(a, b)| t > *a && t <= *b + 10.0);
        let with_gnss: Vec<f64> = scored.iter().filter(|(t, _, _, age)| !near_window(*t) && age.is_some_and(|a| a < 0.3)).map(|x| x.1).collect();
        let rms = (with_gnss.iter().map(|e| e * e).sum::<f64>() / with_gnss.len() as f64).sqrt();
        let worst_in: f64 = scored.iter().filter(|x| in_window(x.0)).map(|x| x.1 / x.2).fold(0.0, f64::max);
        let back: Vec<f64> = windows
            .iter()
            .map(|(_, end)| scored.iter().find(|x| x.0 > *end && x.0 <= end + 10.0 && x.1 <= 3.0 * x.2).map_or(f64::INFINITY, |x| x.0 - end))
            .collect();
        Self { rms, with_gnss: with_gnss.len(), worst_in, in_windows: scored.iter().filter(|x| in_window(x.0)).count(), back }
    }
}

/// A daemon started on the moving drive (the replay source's `start_s` at 243400 s, 9.6 m/s:
/// a restart mid-drive), untuned, with 30 s outages withheld: it aligns in motion and
/// navigates within 5 s of its first sample; then, as from the drive's own start, RMS with GNSS
/// ≤ 3 cm, every state in a window inside 3σ_h, back inside 3σ within 2 s of each window's end,
/// and fewer than 5 % of the fixes refused by the gate.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_daemon_started_on_the_moving_drive_navigates_at_once_and_stays_honest() {
    let source = "imu_clock = \"sensor_grid\"\noutages = \"periodic:start=243413,every=90,for=30,until=243806\"\nstart_s = 243400.0\nspeed = 50.0\n";
    let (summary, states, first) = run_seeing_the_start(|port| config_at("drive-moving", &listening(port), &drive_replay(DRIVE_UNTUNED, source), 20.0)).await;
    let nav = &summary.navigator;
    assert_eq!(nav.in_motion_alignments, 1, "{nav:?}");
    assert!(first.t_s < 243_405.0, "navigating at {} s, started at 243400 s", first.t_s);
    let windows: Vec<(f64, f64)> = (0..5).map(|k| (243_413.0 + 90.0 * k as f64, 243_443.0 + 90.0 * k as f64)).collect();
    let d = DriveScore::of(&states, &windows);
    let gated = summary.final_status.refused.get("gnss gate").copied().unwrap_or(0);
    println!("RMS with GNSS {:.4} m over {} states; worst error/σ in the windows {:.2}; back inside 3σ after {:?} s; gated {gated}; {nav:?}", d.rms, d.with_gnss, d.worst_in, d.back);
    assert!((gated as f64) < 0.05 * (nav.gnss_fused + gated) as f64, "{gated} gated");
    assert!(d.with_gnss > 1000 && d.rms <= 0.03, "RMS with GNSS {} m over {} states", d.rms, d.with_gnss);
    assert!(d.in_windows > 5 * 400 && d.worst_in <= 3.0, "worst error/σ {} over {} states in the windows", d.worst_in, d.in_windows);
    assert!(d.back.iter().all(|b| *b <= 2.0), "back inside 3σ after {:?} s", d.back);
}

/// The whole drive through the daemon with nothing tuned: only its catalog sensor named (no
/// `[noise]`; the white noise is the navigator's own measurement at its rest), 30 s outages
/// every 90 s from 243323 s withheld by the replay source (6 windows). The bar for an untuned replay, through
/// the daemon: fewer than 5 % of the fixes offered refused by the gate; every published state
/// in a window inside 3σ_h (σ_h the state's, with the RTK fix's own); after each window a state
/// inside 3σ within 2 s of its end; RMS with GNSS of the fresh navigating states ≤ 3 cm (at
/// the antenna, against the RTK interpolated to the state's time).
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn the_drive_through_the_daemon_untuned_is_honest_in_and_after_its_outages() {
    let port = free_tcp_port();
    let source = "imu_clock = \"sensor_grid\"\noutages = \"periodic:start=243323,every=90,for=30,until=243806\"\nspeed = 50.0\n";
    let body = drive_replay(DRIVE_UNTUNED, source);
    let cfg = config_at("drive-untuned", &listening(port), &body, 20.0);
    let (summary, states) = run_collecting_states(cfg, port).await;
    let windows: Vec<(f64, f64)> = (0..6).map(|k| (243_323.0 + 90.0 * k as f64, 243_353.0 + 90.0 * k as f64)).collect();
    // The white noise in use, in the status: the rest's (the pitch gyro's vibration, 14.5 °/√h
    // on this car, far above the catalog's 0.3), not the datasheet's.
    let noise = summary.final_status.white_noise.expect("the filter started");
    assert!(noise.arw_deg_per_sqrt_h[1] > 10.0 && noise.vrw_m_per_s_per_sqrt_h.iter().all(|v| *v > 0.3), "{noise:?}");
    let withheld = summary.sources[0].rejected.get("gnss withheld (outage schedule)").copied().unwrap_or(0);
    assert!(withheld > 6 * 100, "{:?}", summary.sources[0]);
    let refused = &summary.final_status.refused;
    let gated = refused.get("gnss gate").copied().unwrap_or(0);
    let nav = &summary.navigator;
    let gated_share = gated as f64 / (nav.gnss_fused + gated) as f64;
    let d = DriveScore::of(&states, &windows);
    let DriveScore { rms, with_gnss, worst_in, in_windows, ref back } = d;
    println!("gated {gated} of {} ({:.1} %), withheld {withheld}; RMS with GNSS {rms:.4} m over {with_gnss} states; worst error/σ in the windows {worst_in:.2}; back inside 3σ after {back:?} s; counters {nav:?}", nav.gnss_fused + gated, 100.0 * gated_share);
    assert!(gated_share < 0.05, "{gated} gated of {}", nav.gnss_fused + gated);
    assert!(with_gnss > 1000 && rms <= 0.03, "RMS with GNSS {rms} m over {with_gnss} states");
    assert!(in_windows > 6 * 400, "states in the windows");
    // The outage forecasts run in the daemon too: up to one per 10 s of the ~300 s aided
    // outside the windows, none across a window (they are dropped there).
    assert!(nav.forecasts >= 15, "{nav:?}");
    // And the status shows their last verdict: not overconfident (below the decision's upper
    // bound, χ²(10) at 0.9995 over 10 dof, 3.1).
    let ratio = summary.final_status.forecast_variance_ratio.expect("a block of forecasts completed");
    assert!(ratio < 3.1, "observed/predicted variance {ratio}");
    assert!(worst_in <= 3.0, "worst error/σ {worst_in} in the windows");
    assert!(back.iter().all(|b| *b <= 2.0), "back inside 3σ after {back:?} s");
}

/// A GNSS file with unreadable records, replayed through the daemon: each one is counted in the
/// source's status under `gnss record unreadable`, and the good fixes around them all arrive.
/// The IMU file is read as a polled sensor's (`imu_clock = "polled"`): the rows it repeats are
/// counted there too, at least all those of the 60 s replayed.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn replayed_gnss_records_that_cannot_be_read_are_counted() {
    let data = concat!(env!("CARGO_MANIFEST_DIR"), "/data/rtklib-drive");
    let text = std::fs::read_to_string(format!("{data}/gnss_1934_sf.pos")).unwrap();
    let (header, body): (Vec<&str>, Vec<&str>) = text.lines().partition(|l| l.starts_with('%'));
    // The first 200 epochs (50 s), with three lines of garbage among them.
    let mut lines: Vec<String> = header.iter().map(|l| l.to_string()).collect();
    for (k, l) in body.iter().take(200).enumerate() {
        if k % 60 == 30 {
            lines.push("2025/07/08 19:35:00.000 not a position at all".to_string());
        }
        lines.push(l.to_string());
    }
    let dir = std::env::temp_dir().join(format!("gins-replay-garbage-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let gnss = dir.join("garbled.pos");
    std::fs::write(&gnss, lines.join("\n") + "\n").unwrap();
    let port = free_tcp_port();
    let body_toml = format!(
        r#"
[navigator]
sensor = "ism330dhcx"
[[source]]
kind = "replay"
imu = "{data}/imu_1934_gpst_si.csv"
gnss = "{}"
imu_clock = "polled"
speed = "max"
"#,
        gnss.display()
    );
    let mut cfg = config("garbled", &listening(port), &body_toml);
    cfg.duration_s = Some(60.0);
    let (_stop, daemon) = start(cfg);
    let summary = daemon.await.unwrap().unwrap();
    std::fs::remove_dir_all(&dir).ok();
    let src = &summary.sources[0];
    assert_eq!(src.rejected.get("gnss record unreadable"), Some(&3), "{src:?}");
    assert_eq!(src.gnss, 200, "{src:?}");
    let imu_text = std::fs::read_to_string(format!("{data}/imu_1934_gpst_si.csv")).unwrap();
    let rows: Vec<&str> = imu_text.lines().filter(|l| !l.starts_with('#')).collect();
    let t = |l: &str| l.split(',').next().unwrap().parse::<f64>().unwrap();
    let values = |l: &str| l.split_once(',').unwrap().1.to_string();
    let repeats_in_60_s = rows.windows(2).filter(|w| t(w[1]) - t(rows[0]) <= 60.0 && values(w[1]) == values(w[0])).count() as u64;
    let counted = src.rejected.get("imu csv row repeated (polled clock)").copied().unwrap_or(0);
    assert!(repeats_in_60_s > 50 && (repeats_in_60_s..=1138).contains(&counted), "{counted} counted, {repeats_in_60_s} in the first 60 s: {src:?}");
}

/// The live outage experiment on a source that has no schedule of its own: the drive through
/// the daemon with `[outages]` on GNSS time withholds every fix of the windows at the solver,
/// publishes each one scored against the coasting solution on `outage`, and a summary per
/// window once the 10 s after it are over; the summaries equal `gins replay`'s on the same
/// schedule and settings, window by window. What could differ is named: the replay scores the
/// file's RTK-fixed epochs and the daemon the fixes of the navigator's minimum quality, here
/// the same `rtk_fixed`; both score the solution as it was at each sample. Not tested here:
/// the same through the MAVLink source.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_live_outage_schedule_is_withheld_and_scored_as_the_replay_scores_it() {
    let port = free_tcp_port();
    // From the second window on: the subscriber is up well before the first (3 s of wall time
    // at × 50).
    let schedule = "periodic:start=243413,every=90,for=30,until=243806";
    let navigator = format!("{DRIVE_UNTUNED}covariance_every = 10\n");
    let body = format!("{}\n[outages]\nschedule = \"{schedule}\"\nclock = \"gnss\"\n", drive_replay(&navigator, "imu_clock = \"sensor_grid\"\nspeed = 50.0\n"));
    let cfg = config_at("live-outages", &listening(port), &body, 20.0);
    let keys = Keys::new("gins/live-outages");
    let records: Arc<Mutex<Vec<serde_json::Value>>> = Arc::default();
    let (stop, handle) = start(cfg);
    let session = connect_alive(port, &keys).await;
    let _sub = session.declare_subscriber(keys.outage.clone()).callback(collect(&records)).await.unwrap();
    let summary = handle.await.unwrap().unwrap();
    drop(stop);
    let live = summary.final_status.outages.expect("the experiment is in the status");
    assert_eq!(live.windows.len(), 5, "{live:?}");
    assert!(live.withheld > 5 * 100, "{live:?}");
    assert_eq!(summary.final_status.refused.get("gnss withheld (outage schedule)").copied(), Some(live.withheld));
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_gins"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["replay", "--config", "config/datasets/rtklib-drive.toml", "--mode", "ground", "--json", "--outages", schedule])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let replay: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let windows = replay["outages"][0]["windows"].as_array().unwrap();
    assert_eq!(windows.len(), 5);
    for (l, r) in live.windows.iter().zip(windows) {
        let f = |k: &str| r[k].as_f64().unwrap();
        println!("window {}: live max {:.3} m (error/σ {:.3}, {} fixes), replay {:.3} m ({:.3}, {})", l.start_s, l.max_horizontal_m, l.max_normalized_horizontal, l.epochs, f("max_horizontal_m"), f("max_normalized_horizontal"), r["epochs"]);
        assert_eq!(l.start_s, f("start_s"));
        assert_eq!(l.epochs as u64, r["epochs"].as_u64().unwrap());
        // The same filter on the same inputs, scored by the same scorer: equal but for rounding.
        assert!((l.max_horizontal_m / f("max_horizontal_m") - 1.0).abs() < 1e-9, "{l:?} against {r}");
        assert!((l.max_normalized_horizontal / f("max_normalized_horizontal") - 1.0).abs() < 1e-9, "{l:?} against {r}");
        assert!((l.rms_horizontal_m / f("rms_horizontal_m") - 1.0).abs() < 1e-9, "{l:?} against {r}");
    }
    // Every withheld fix went out scored, and every window's summary.
    tokio::time::sleep(std::time::Duration::from_millis(300)).await;
    let records = records.lock().unwrap();
    let fixes = records.iter().filter(|m| m["kind"] == "fix").count() as u64;
    let summaries: Vec<_> = records.iter().filter(|m| m["kind"] == "window").collect();
    assert_eq!(summaries.len(), 5);
    assert_eq!(fixes, live.windows.iter().map(|w| w.epochs as u64).sum::<u64>());
    assert!(records.iter().all(|m| m["schema"] == "gins.outage/1"));
}

/// A Python client (examples/) started before the daemon: the process, once it printed its
/// first line (it is listening or subscribed).
struct PythonClient {
    child: std::process::Child,
    lines: std::sync::mpsc::Receiver<String>,
}

impl PythonClient {
    fn start(script: &str, args: &[String]) -> Self {
        let path = format!("{}/examples/{script}", env!("CARGO_MANIFEST_DIR"));
        let mut child = std::process::Command::new(python3())
            .arg(&path)
            .args(args)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::inherit())
            .spawn()
            .expect("the python3 of .venv/ (tests/python-clients.sh) runs");
        let stdout = child.stdout.take().unwrap();
        let (tx, lines) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            use std::io::BufRead;
            for line in std::io::BufReader::new(stdout).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        let first = lines.recv_timeout(Duration::from_secs(30)).unwrap_or_else(|_| panic!("{script} did not start"));
        assert!(first.starts_with('{'), "{script}: {first}");
        Self { child, lines }
    }

    /// Every line after the first, once the process has ended on its own; its exit status.
    fn finish(mut self) -> (std::process::ExitStatus, Vec<serde_json::Value>) {
        let status = self.child.wait().unwrap();
        let lines = self.lines.try_iter().map(|l| serde_json::from_str(&l).unwrap_or_else(|e| panic!("{e}: {l}"))).collect();
        (status, lines)
    }
}

/// The state at `t_s` (within 2 µs) among states sorted by time.
fn state_at(states: &[State], t_s: f64) -> Option<&State> {
    let i = states.partition_point(|s| s.t_s < t_s - 2e-6);
    states.get(i).filter(|s| (s.t_s - t_s).abs() < 2e-6)
}

/// GPS time of week from a MAVLink `time_usec` in Unix time (GPS − UTC = 18 s in 2025).
fn tow_of_unix_usec(time_usec: u64, week: u64) -> f64 {
    let gps_epoch_usec = (315_964_800 - 18 + week as i64 * 604_800) * 1_000_000;
    (time_usec as i64 - gps_epoch_usec) as f64 * 1e-6
}

fn field(m: &serde_json::Value, k: &str) -> f64 {
    m[k].as_f64().unwrap_or_else(|| panic!("{k} in {m}"))
}

/// The recorded drive through the daemon with a 60 s outage, to two MAVLink outputs received
/// by pymavlink (examples/mavlink_listen.py), as ArduPilot and PX4 would receive them:
/// - GPS_INPUT at 5 Hz: each position within 1 cm of gins's own state at the same time, the
///   accuracies its σ, the altitude MSL by EGM96, the GPS week and time of week right, the
///   fix type leaving 3D in the outage once σ_h passes the threshold and back after it;
/// - ODOMETRY at 30 Hz in MAV_FRAME_LOCAL_FRD from the first sample, its quaternion, body
///   velocity and covariance diagonal those of the state, its origin sent;
/// - both at their rates within 5 % of input time, from gins's sysid/compid.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn an_autopilot_receives_gps_input_and_odometry_that_match_the_state() {
    let (port, gps_port, odom_port) = (free_tcp_port(), free_udp_port(), free_udp_port());
    let window = (243_500.0, 243_560.0);
    let listen = |udp: u16| PythonClient::start("mavlink_listen.py", &[format!("--listen=127.0.0.1:{udp}"), "--idle=4".into(), "--timeout=90".into()]);
    let (gps_client, odom_client) = (listen(gps_port), listen(odom_port));
    let outputs = format!(
        "[outages]\nschedule = \"windows:{}+{}\"\nclock = \"gnss\"\n\
         [[output]]\nkind = \"mavlink\"\nmessage = \"gps_input\"\ntarget = \"udp:127.0.0.1:{gps_port}\"\nfix_3d_below_m = 0.5\nfix_2d_below_m = 2.0\n\
         [[output]]\nkind = \"mavlink\"\nmessage = \"odometry\"\ntarget = \"udp:127.0.0.1:{odom_port}\"\nsysid = 1\ncompid = 197\n",
        window.0,
        window.1 - window.0
    );
    let body = format!("{}\n{outputs}", drive_replay(DRIVE_UNTUNED, "speed = 10.0\n"));
    let cfg = config_at("to-autopilot", &listening(port), &body, 1000.0);
    let (summary, mut states) = run_collecting_states(cfg, port).await;
    states.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
    let outputs = &summary.final_status.outputs;
    assert_eq!(outputs.len(), 2, "{outputs:?}");
    // Latest wins: at 10 × real time (ODOMETRY at 300 a second of wall time) on a loaded
    // machine an output task is behind now and then; what it skipped is counted, and the rate
    // check below holds with it. At 25 × it skipped 1.6 % under the whole test suite once and
    // 9.7 % another time.
    assert!(outputs.iter().all(|o| o.failed == 0 && o.skipped * 25 < o.sent), "{outputs:?}");
    let (status, gps) = gps_client.finish();
    assert!(status.success());
    let (status, odom_all) = odom_client.finish();
    assert!(status.success());

    // GPS_INPUT.
    assert!(gps.iter().all(|m| m["mavpackettype"] == "GPS_INPUT" && m["sysid"] == 1 && m["compid"] == 191));
    assert!(gps.len() as u64 >= outputs[0].sent * 95 / 100, "{} of {} received", gps.len(), outputs[0].sent);
    let tows: Vec<f64> = gps.iter().map(|m| tow_of_unix_usec(m["time_usec"].as_u64().unwrap(), m["time_week"].as_u64().unwrap())).collect();
    let mut matched = 0;
    for (m, &tow) in gps.iter().zip(&tows) {
        assert_eq!(m["time_week"], 2374, "{m}");
        assert!((field(m, "time_week_ms") * 1e-3 - tow).abs() < 6e-4, "week-ms {m}, tow {tow}");
        let sigma_h = fixture_sigma_h(m);
        let fix = m["fix_type"].as_u64().unwrap();
        assert_eq!(fix, if sigma_h < 0.5 { 3 } else if sigma_h < 2.0 { 2 } else { 1 }, "{m}");
        let Some(s) = state_at(&states, tow) else { continue };
        matched += 1;
        let n = gins_gnss::geoid::egm96_undulation_m(s.lat_deg, s.lon_deg);
        let sent = Geodetic::from_deg(field(m, "lat") * 1e-7, field(m, "lon") * 1e-7, field(m, "alt") + n);
        let e = curvilinear_difference_n(&sent, &Geodetic::from_deg(s.lat_deg, s.lon_deg, s.h_m));
        assert!(e.xy().norm() < 0.01 && e.z.abs() < 0.01, "GPS_INPUT at {tow} is {e:?} m from the state: {m} against {s:?}, N {n}");
        assert!((sigma_h / s.sigma_pos_n_m[0].hypot(s.sigma_pos_n_m[1]) - 1.0).abs() < 1e-5, "{m} against {s:?}");
        assert!((field(m, "vert_accuracy") / s.sigma_pos_n_m[2] - 1.0).abs() < 1e-5);
        let sigma_v = s.sigma_vel_n_m_per_s.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!((field(m, "speed_accuracy") / sigma_v - 1.0).abs() < 1e-5);
        for (k, v) in ["vn", "ve", "vd"].iter().zip(s.v_n_m_per_s) {
            assert!((field(m, k) - v).abs() < 1e-4, "{k}: {m} against {s:?}");
        }
    }
    assert!(matched * 10 >= gps.len() * 9, "{matched} of {} GPS_INPUT matched to a state", gps.len());
    let fix_in = |a: f64, b: f64| -> Vec<u64> { gps.iter().zip(&tows).filter(|(_, &t)| t >= a && t < b).map(|(m, _)| m["fix_type"].as_u64().unwrap()).collect() };
    assert!(fix_in(window.0 - 50.0, window.0).iter().all(|&f| f == 3), "3D before the outage");
    assert!(fix_in(window.0, window.1).iter().any(|&f| f < 3), "σ_h passes 0.5 m within 60 s of coasting");
    let after = fix_in(window.1 + 10.0, window.1 + 40.0);
    assert!(!after.is_empty() && after.iter().all(|&f| f == 3), "3D again after it: {after:?}");
    check_rate(&tows, 5.0, "GPS_INPUT");

    // ODOMETRY and its origin.
    let origin_msgs: Vec<&serde_json::Value> = odom_all.iter().filter(|m| m["mavpackettype"] == "SET_GPS_GLOBAL_ORIGIN").collect();
    let odom: Vec<&serde_json::Value> = odom_all.iter().filter(|m| m["mavpackettype"] == "ODOMETRY").collect();
    assert!(!origin_msgs.is_empty() && odom.len() > 1000, "{} origins, {} odometry", origin_msgs.len(), odom.len());
    assert!(odom_all.iter().all(|m| m["sysid"] == 1 && m["compid"] == 197));
    let week = 2374;
    let otows: Vec<f64> = odom.iter().map(|m| tow_of_unix_usec(m["time_usec"].as_u64().unwrap(), week)).collect();
    let first = state_at(&states, otows[0]).expect("the first ODOMETRY's state");
    assert!(field(odom[0], "x").abs() < 1e-6 && field(odom[0], "y").abs() < 1e-6, "the origin is the first sample");
    let origin = Geodetic::from_deg(first.lat_deg, first.lon_deg, first.h_m);
    let o = origin_msgs[0];
    let n0 = gins_gnss::geoid::egm96_undulation_m(first.lat_deg, first.lon_deg);
    assert!((field(o, "latitude") * 1e-7 - first.lat_deg).abs() < 0.6e-7 && (field(o, "longitude") * 1e-7 - first.lon_deg).abs() < 0.6e-7, "{o}");
    assert!((field(o, "altitude") * 1e-3 - (first.h_m - n0)).abs() < 1e-3, "{o}: MSL altitude");
    let mut matched = 0;
    let mut resets = 0;
    for (m, &tow) in odom.iter().zip(&otows) {
        assert_eq!((m["frame_id"].as_u64(), m["child_frame_id"].as_u64(), m["estimator_type"].as_u64()), (Some(20), Some(12), Some(3)), "LOCAL_FRD, BODY_FRD, VIO");
        let r = m["reset_counter"].as_u64().unwrap();
        assert!(r >= resets, "the reset counter never goes back");
        resets = r;
        let Some(s) = state_at(&states, tow) else { continue };
        matched += 1;
        let p = gins_fusion::earth::ned_offset(&origin, &Geodetic::from_deg(s.lat_deg, s.lon_deg, s.h_m));
        let sent = Vec3::new(field(m, "x"), field(m, "y"), field(m, "z"));
        assert!((sent - p).norm() < 0.01, "ODOMETRY at {tow}: {sent:?} against {p:?}");
        let q: Vec<f64> = m["q"].as_array().unwrap().iter().map(|v| v.as_f64().unwrap()).collect();
        let q_sent = gins_fusion::Quat::from_quaternion(nalgebra::Quaternion::new(q[0], q[1], q[2], q[3]));
        let q_state = gins_fusion::attitude::Euler::from_deg(s.yaw_deg, s.pitch_deg, s.roll_deg).to_q_nb();
        assert!(q_sent.angle_to(&q_state) < 1e-5, "attitude at {tow}");
        let v_n = q_state * Vec3::new(field(m, "vx"), field(m, "vy"), field(m, "vz"));
        assert!((v_n - Vec3::from(s.v_n_m_per_s)).norm() < 1e-4, "velocity at {tow}");
        let cov = m["pose_covariance"].as_array().unwrap();
        for (k, i) in [(0, 0), (6, 1), (11, 2)] {
            assert!((cov[k].as_f64().unwrap() / s.sigma_pos_n_m[i].powi(2) - 1.0).abs() < 1e-4, "pose covariance {k}: {m}");
        }
    }
    assert!(matched * 10 >= odom.len() * 9, "{matched} of {} ODOMETRY matched", odom.len());
    check_rate(&otows, 30.0, "ODOMETRY");
}

/// GPS_INPUT's horizontal accuracy.
fn fixture_sigma_h(m: &serde_json::Value) -> f64 {
    field(m, "horiz_accuracy")
}

/// Messages at `rate_hz` of input time: the mean over the span within 5 %, and no two closer
/// than the IMU interval allows below the period.
fn check_rate(tows: &[f64], rate_hz: f64, what: &str) {
    let span = tows.last().unwrap() - tows[0];
    let mean = (tows.len() - 1) as f64 / span;
    assert!((mean / rate_hz - 1.0).abs() < 0.05, "{what}: {mean:.3} Hz against {rate_hz}");
    let min_gap = tows.windows(2).map(|w| w[1] - w[0]).fold(f64::INFINITY, f64::min);
    assert!(min_gap > 1.0 / rate_hz - 0.011, "{what}: two messages {min_gap} s apart");
}

/// The ROS 2 output received by zenoh-python on `<domain>/gins/**` and decoded by rosbags
/// (examples/ros2_listen.py), a CDR implementation with ROS 2 Jazzy's message definitions that
/// gins did not write: the keys are rmw_zenoh's, with the type hashes rosbags computes; the
/// node's and publishers' liveliness tokens are there while the daemon runs; every Odometry
/// and NavSatFix decodes into the numbers of gins's own state at its stamp, in ENU/FLU.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_ros2_subscriber_decodes_odometry_and_navsatfix_into_the_state() {
    let port = free_tcp_port();
    let body = format!("{SIM}\n[[output]]\nkind = \"ros2\"\ndomain_id = 7\nrate_hz = 10.0\n");
    let cfg = config_at("ros2", &listening(port), &body, 1000.0);
    let keys = Keys::new(&cfg.prefix());
    let (stop, daemon) = start(cfg);
    let session = connect_alive(port, &keys).await;
    let states: Arc<Mutex<Vec<State>>> = Arc::default();
    let _sub = session.declare_subscriber(&keys.state).callback(collect_solutions(&states)).await.unwrap();
    wait_for_solution(&session, &keys).await;
    let client = tokio::task::spawn_blocking(move || {
        PythonClient::start("ros2_listen.py", &[format!("--connect=tcp/127.0.0.1:{port}"), "--domain=7".into(), "--topics=gins/**".into(), "--count=40".into(), "--timeout=60".into()]).finish()
    });
    let (status, lines) = client.await.unwrap();
    // Give the last states a moment to arrive, then stop.
    tokio::time::sleep(Duration::from_millis(300)).await;
    stop.send(()).unwrap();
    let summary = daemon.await.unwrap().unwrap();
    assert!(status.success());
    let mut states = states.lock().unwrap().clone();
    states.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
    let output = &summary.final_status.outputs[0];
    assert!(output.sent > 80 && output.failed == 0, "{output:?}");
    let tokens: Vec<String> = lines.last().unwrap()["tokens"].as_array().unwrap().iter().map(|t| t.as_str().unwrap().to_string()).collect();
    let messages: Vec<&serde_json::Value> = lines.iter().filter(|l| l.get("key").is_some()).collect();
    assert_eq!(messages.len(), 40);
    // The tokens of rmw_zenoh's graph: the node and its two publishers, on this session.
    let zid = tokens.iter().find(|t| t.ends_with("/NN/%/%/gins")).unwrap_or_else(|| panic!("no node token in {tokens:?}")).split('/').nth(2).unwrap().to_string();
    assert!(zid.len() >= 16 && zid.chars().all(|c| c.is_ascii_hexdigit()), "{zid}");
    for (topic, dds, hash) in [("%gins%odom", "nav_msgs::msg::dds_::Odometry_", "RIHS01_3cc9"), ("%gins%fix", "sensor_msgs::msg::dds_::NavSatFix_", "RIHS01_6222")] {
        let token = tokens.iter().find(|t| t.contains(&format!("/MP/%/%/gins/{topic}/{dds}/"))).unwrap_or_else(|| panic!("no {topic} publisher in {tokens:?}"));
        assert!(token.starts_with(&format!("@ros2_lv/7/{zid}/0/")) && token.contains(hash) && token.ends_with("/::,10:,:,:,,"), "{token}");
    }
    let (mut odom, mut fix) = (0, 0);
    let mut sequences = std::collections::BTreeMap::<String, Vec<i64>>::new();
    for line in messages {
        let key = line["key"].as_str().unwrap();
        assert!(key.starts_with("7/gins/"), "{key}");
        assert_eq!(line["hash"], line["rosbags_hash"], "the type hash of {key} is REP-2016's");
        let a = &line["attachment"];
        assert_eq!(a["gid_length"], 16, "{line}");
        sequences.entry(a["gid"].as_str().unwrap().to_string()).or_default().push(a["sequence"].as_i64().unwrap());
        let m = &line["message"];
        let t = m["header"]["stamp"]["sec"].as_f64().unwrap() + m["header"]["stamp"]["nanosec"].as_f64().unwrap() * 1e-9;
        let s = state_at(&states, t).unwrap_or_else(|| panic!("no state at the stamp {t}"));
        let enu_sigma = [s.sigma_pos_n_m[1], s.sigma_pos_n_m[0], s.sigma_pos_n_m[2]];
        match line["type"].as_str().unwrap() {
            "nav_msgs/msg/Odometry" => {
                odom += 1;
                assert_eq!((m["header"]["frame_id"].as_str(), m["child_frame_id"].as_str()), (Some("map"), Some("base_link")));
                let o = &m["pose"]["pose"]["orientation"];
                let q_enu_flu = gins_fusion::Quat::from_quaternion(nalgebra::Quaternion::new(field(o, "w"), field(o, "x"), field(o, "y"), field(o, "z")));
                // ENU ← NED and FRD ← FLU are both rotations by π (about the NE diagonal and x).
                let enu_ned = gins_fusion::Quat::from_axis_angle(&nalgebra::Unit::new_normalize(Vec3::new(1.0, 1.0, 0.0)), std::f64::consts::PI);
                let frd_flu = gins_fusion::Quat::from_axis_angle(&Vec3::x_axis(), std::f64::consts::PI);
                let q_state = gins_fusion::attitude::Euler::from_deg(s.yaw_deg, s.pitch_deg, s.roll_deg).to_q_nb();
                assert!(q_enu_flu.angle_to(&(enu_ned * q_state * frd_flu)) < 1e-9, "orientation at {t}");
                let lin = &m["twist"]["twist"]["linear"];
                let v_flu = Vec3::new(field(lin, "x"), field(lin, "y"), field(lin, "z"));
                let v_ned = q_state * (frd_flu * v_flu);
                assert!((v_ned - Vec3::from(s.v_n_m_per_s)).norm() < 1e-9, "twist at {t}: {v_ned:?} against {:?}", s.v_n_m_per_s);
                let cov = m["pose"]["covariance"].as_array().unwrap();
                for (i, sigma) in enu_sigma.iter().enumerate() {
                    assert!((cov[7 * i].as_f64().unwrap() / sigma.powi(2) - 1.0).abs() < 1e-9, "pose covariance {i}");
                }
                let att: Vec<f64> = (3..6).map(|i| cov[7 * i].as_f64().unwrap().sqrt().to_degrees()).collect();
                let want = [s.sigma_att_deg[1], s.sigma_att_deg[0], s.sigma_att_deg[2]];
                for i in 0..3 {
                    assert!((att[i] / want[i] - 1.0).abs() < 1e-9, "attitude σ {i}: {att:?} against {want:?}");
                }
            }
            "sensor_msgs/msg/NavSatFix" => {
                fix += 1;
                assert!((field(m, "latitude") - s.lat_deg).abs() < 1e-12 && (field(m, "longitude") - s.lon_deg).abs() < 1e-12 && (field(m, "altitude") - s.h_m).abs() < 1e-9, "{m} against {s:?}");
                assert_eq!(m["position_covariance_type"], 3);
                assert_eq!(m["status"]["status"], if s.sigma_pos_n_m[0].hypot(s.sigma_pos_n_m[1]) < 5.0 { 0 } else { -1 });
                let cov = m["position_covariance"].as_array().unwrap();
                for (i, sigma) in enu_sigma.iter().enumerate() {
                    assert!((cov[4 * i].as_f64().unwrap() / sigma.powi(2) - 1.0).abs() < 1e-9, "position covariance {i}");
                }
            }
            other => panic!("{other}"),
        }
    }
    assert!(odom >= 15 && fix >= 15, "{odom} odometry, {fix} fixes");
    assert_eq!(sequences.len(), 2, "one GID per publisher");
    for seqs in sequences.values() {
        assert!(seqs.windows(2).all(|w| w[1] == w[0] + 1), "each publisher's sequence counts up by one: {seqs:?}");
    }
}

/// An output whose endpoint cannot be opened is a configuration error naming the file, the
/// line of its table and the key, before anything starts.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn an_output_that_cannot_open_names_its_file_line_and_key() {
    let port = free_tcp_port();
    let text = format!("name = \"bad-output\"\n[zenoh]\n{}\n{SIM}\n[[output]]\nkind = \"mavlink\"\nmessage = \"gps_input\"\ntarget = \"serial:/dev/gins-no-such-port:57600\"\n", listening(port));
    let path = temp_config("bad-output", &text);
    let line = text.lines().position(|l| l == "kind = \"mavlink\"").unwrap() + 1;
    let cfg = DaemonConfig::load(Some(&path)).unwrap();
    let e = format!("{:#}", gins::daemon::run(cfg, std::future::pending()).await.unwrap_err());
    assert!(e.contains(&format!("{}:{line}:", path.display())) && e.contains("key `target`") && e.contains("gins-no-such-port"), "{e}");
    // Nothing started: the port is still free.
    assert!(std::net::TcpListener::bind(("127.0.0.1", port)).is_ok());
    let unwritable = format!("name = \"bad-mcap\"\n[zenoh]\n{}\n{SIM}\n[[output]]\nkind = \"mcap\"\npath = \"/gins-no-such-dir/run.mcap\"\n", listening(port));
    let mcap_path = temp_config("bad-mcap", &unwritable);
    let mcap_line = unwritable.lines().position(|l| l == "kind = \"mcap\"").unwrap() + 1;
    let e = format!("{:#}", gins::daemon::run(DaemonConfig::load(Some(&mcap_path)).unwrap(), std::future::pending()).await.unwrap_err());
    assert!(e.contains(&format!("{}:{mcap_line}:", mcap_path.display())) && e.contains("key `path`") && e.contains("/gins-no-such-dir/run.mcap"), "{e}");
    let bad_rate = text.replace("target = ", "rate_hz = 0.0\ntarget = ");
    let e = DaemonConfig::parse(&bad_rate, &Origin::File(path.clone())).unwrap_err().to_string();
    assert!(e.starts_with(&format!("{}:{line}:", path.display())) && e.contains("rate_hz"), "{e}");
}

/// The daemon's MCAP output, read back by the reference Python reader: every state, status and
/// outage message as published, the solution at its rate with its attitude, every fix, those
/// the live outage schedule withheld on a topic of their own.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn the_daemons_mcap_recording_holds_what_it_published() {
    let port = free_tcp_port();
    let dir = std::env::temp_dir().join(format!("gins-daemon-mcap-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("run.mcap");
    let sim = SIM.replace("speed = 25.0", "outages = \"none\"\nspeed = 25.0");
    let body = format!("{sim}\n[outages]\nschedule = \"windows:100+20\"\nclock = \"since_start\"\n[[output]]\nkind = \"mcap\"\npath = \"{}\"\nrate_hz = 20.0\n", path.display());
    let mut cfg = config("mcap", &listening(port), &body);
    cfg.duration_s = Some(150.0);
    let (summary, _) = run_collecting_states(cfg, port).await;
    let out = std::process::Command::new(python3()).args([concat!(env!("CARGO_MANIFEST_DIR"), "/examples/mcap_summary.py"), path.to_str().unwrap()]).output().unwrap();
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let s: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let count = |t: &str| s["channels"].as_array().unwrap().iter().find(|c| c["topic"] == t).unwrap()["messages"].as_u64().unwrap();
    let output = &summary.final_status.outputs[0];
    assert_eq!(output.failed, 0, "{output:?}");
    // Every state message but the first, posted before any input gave it a time.
    assert_eq!(count("/gins/state"), summary.states - 1, "every state message");
    assert!(count("/gins/status") >= 2, "the statuses and the final one");
    assert!(count("/gins/solution") >= output.sent && count("/tf") == count("/gins/solution"), "{s}");
    // 20 Hz over the navigating part of 150 s (a minute of it is the rest before take-off).
    assert!(count("/gins/solution") > 20 * 60, "{s}");
    let outages = summary.final_status.outages.as_ref().unwrap();
    assert!(outages.withheld > 50, "{outages:?}");
    assert_eq!(count("/gins/withheld"), outages.withheld);
    assert_eq!(count("/gins/gnss") + count("/gins/withheld"), summary.sources[0].gnss);
    assert!(count("/gins/outage") > outages.withheld, "each withheld fix scored, and the window");
    std::fs::remove_dir_all(&dir).ok();
}

/// Each example in config/outputs/ runs as it is on the built-in simulated source, here on
/// the test's own port, UDP endpoint and file, at full speed: its output sends and nothing
/// fails; MAVLink's datagrams arrive, decodable; the recording is closed with messages in it.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn every_output_example_runs_as_it_is_on_the_simulated_source() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("config/outputs");
    let mut files: Vec<std::path::PathBuf> = std::fs::read_dir(&dir).unwrap().map(|e| e.unwrap().path()).filter(|p| p.extension().is_some_and(|x| x == "toml")).collect();
    files.sort();
    assert_eq!(files.len(), 4, "{files:?}");
    for path in files {
        let port = free_tcp_port();
        let autopilot = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        autopilot.set_read_timeout(Some(Duration::from_millis(100))).unwrap();
        let recording = std::env::temp_dir().join(format!("gins-example-{}-{}.mcap", path.file_stem().unwrap().to_string_lossy(), std::process::id()));
        let text = std::fs::read_to_string(&path)
            .unwrap()
            .replace("tcp/127.0.0.1:7447", &format!("tcp/127.0.0.1:{port}"))
            .replace("udp:127.0.0.1:14551", &format!("udp:{}", autopilot.local_addr().unwrap()))
            .replace("path = \"gins.mcap\"", &format!("path = {:?}", recording.display().to_string()));
        let mut cfg = DaemonConfig::parse(&text, &Origin::File(path.clone())).unwrap();
        cfg.publish.log_status = false;
        cfg.duration_s = Some(60.0);
        for s in &mut cfg.sources {
            s.set_speed(gins::daemon::config::Speed::Max);
        }
        let kind = cfg.outputs[0].label();
        let summary = gins::daemon::run(cfg, std::future::pending()).await.unwrap_or_else(|e| panic!("{}: {e:#}", path.display()));
        let o = &summary.final_status.outputs;
        assert!(o.len() == 1 && o[0].sent > 100 && o[0].failed == 0, "{}: {o:?}", path.display());
        if kind.starts_with("mavlink") {
            let mut buf = [0u8; 512];
            let n = autopilot.recv(&mut buf).expect("a datagram");
            let (header, message) = mavlink::MavlinkReader::new(&buf[..n]).read_any_message::<mavlink::dialects::common::MavMessage>().expect("a MAVLink message");
            use mavlink::Message;
            // GPS_INPUT (232), ODOMETRY (331) or SET_GPS_GLOBAL_ORIGIN (48), from gins's ids.
            assert!([232, 331, 48].contains(&message.message_id()), "{}: {message:?}", path.display());
            assert_eq!((header.system_id, header.component_id), (1, 191));
        }
        if kind.starts_with("mcap") {
            assert!(std::fs::metadata(&recording).map(|m| m.len() > 10_000).unwrap_or(false), "{}", recording.display());
            std::fs::remove_file(&recording).ok();
        }
    }
}

/// The live outage experiment through the MAVLink source, fed by pymavlink as PX4 sends (the
/// vehicle at rest, examples/mavlink_feed.py): a window on time since start withholds its
/// fixes at the solver, and each is scored against the coasting solution and summarized.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn a_live_outage_through_the_mavlink_source_is_withheld_and_scored() {
    let (port, udp) = (free_tcp_port(), free_udp_port());
    let body = format!("{STATIC_NAV}\n[outages]\nschedule = \"windows:10+5\"\nclock = \"since_start\"\n[[source]]\nkind = \"mavlink\"\nbind = \"127.0.0.1:{udp}\"\n");
    let cfg = config_at("pymav-outage", &listening(port), &body, 10.0);
    let keys = Keys::new(&cfg.prefix());
    let (stop, daemon) = start(cfg);
    let session = connect_alive(port, &keys).await;
    let records: Arc<Mutex<Vec<serde_json::Value>>> = Arc::default();
    let _sub = session.declare_subscriber(keys.outage.clone()).callback(collect(&records)).await.unwrap();
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/mavlink_feed.py");
    let out = tokio::task::spawn_blocking(move || std::process::Command::new(python3()).args([script, "--target", &format!("127.0.0.1:{udp}"), "--seconds", "30", "--speed", "0"]).output().expect("the python3 of .venv/ runs"))
        .await
        .unwrap();
    assert!(out.status.success(), "pymavlink sender failed: {}", String::from_utf8_lossy(&out.stderr));
    // The sender is done; let the solver drain its queue, then stop.
    for _ in 0..100 {
        if query_state(&session, &keys).await.is_some_and(|s| s.t_s > 5.0 + 29.0) {
            break;
        }
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    tokio::time::sleep(Duration::from_millis(300)).await;
    stop.send(()).unwrap();
    let summary = daemon.await.unwrap().unwrap();
    let outages = summary.final_status.outages.expect("the experiment is in the status");
    // 5 s of 5 Hz fixes.
    assert!((24..=26).contains(&outages.withheld), "{outages:?}");
    assert_eq!(summary.final_status.refused.get("gnss withheld (outage schedule)").copied(), Some(outages.withheld));
    assert_eq!(outages.windows.len(), 1, "{outages:?}");
    let w = &outages.windows[0];
    assert!(w.epochs as u64 == outages.withheld && w.max_normalized_horizontal < 3.0, "at rest, inside 3σ: {w:?}");
    let records = records.lock().unwrap();
    assert_eq!(records.iter().filter(|m| m["kind"] == "fix").count() as u64, outages.withheld, "every withheld fix scored on <prefix>/outage");
}
