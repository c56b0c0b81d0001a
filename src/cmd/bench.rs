//! `gins bench`: the daemon's end-to-end latency and CPU use over Zenoh loopback.
//!
//! Starts the real daemon as a child process (`gins run` with a Zenoh input, a state per IMU
//! sample), feeds it a stationary IMU at each requested rate (and GNSS at 5 Hz) from a sender
//! thread, and measures for every IMU sample the time from publishing it to receiving the state
//! it produced (matched by time of validity). The daemon's CPU use is read from
//! `/proc/<pid>/stat` over the measurement window, so the sender and receiver in this process
//! are not counted. Targets: p99 < 1 ms, CPU < 10 % of one core at 1 kHz.

use crate::daemon::bus::{self, Keys};
use crate::daemon::messages::{GnssIn, ImuIn, IMU_SCHEMA};
use crate::report::Table;
use anyhow::Context;
use gins_fusion::earth::{Geodetic, LocalEarth};
use gins_fusion::gnss_fix::{FixType, GnssFix, ReportedAccuracy};
use gins_fusion::Vec3;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use zenoh::Wait;

/// Arguments of `gins bench`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// IMU rates to measure (Hz).
    #[arg(long, value_delimiter = ',', default_values_t = vec![200.0, 1000.0])]
    pub rates: Vec<f64>,
    /// Measurement time per rate (s), after a 3 s alignment.
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Also measure the floor: a bare Zenoh relay in place of the daemon (it republishes each
    /// IMU message from its subscriber callback), to separate gins's cost from Zenoh's and the
    /// machine's.
    #[arg(long)]
    pub baseline: bool,
    /// Zenoh transport between the processes: `tcp` (127.0.0.1) or `unix` (a unix socket).
    #[arg(long, value_delimiter = ',', default_values_t = vec!["tcp".to_string()])]
    pub transport: Vec<String>,
    /// Internal: act as that relay, listening on this endpoint.
    #[arg(long, hide = true, value_name = "ENDPOINT")]
    pub relay: Option<String>,
}

/// The time of validity of a state (or of a relayed IMU message).
#[derive(serde::Deserialize)]
struct Stamp {
    t_s: f64,
}

/// The relay: subscribe to the IMU input, put each payload back on `state` at once.
async fn relay(endpoint: String) -> anyhow::Result<()> {
    let settings = crate::daemon::config::ZenohSettings { listen: Some(vec![endpoint]), ..Default::default() };
    let session = bus::open(&settings).await?;
    let keys = Keys::new("gins/bench");
    let publisher = session.declare_publisher(keys.state.clone()).express(true).congestion_control(zenoh::qos::CongestionControl::Block).await.map_err(|e| anyhow::anyhow!("{e}"))?;
    let _sub = session
        .declare_subscriber(&keys.in_imu)
        .callback(move |sample| {
            let _ = publisher.put(sample.payload().clone()).wait();
        })
        .await
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let _token = session.liveliness().declare_token(&keys.alive).await.map_err(|e| anyhow::anyhow!("{e}"))?;
    tokio::signal::ctrl_c().await?;
    Ok(())
}

/// Figures for one rate.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Figures {
    /// What was measured: `daemon` or the `zenoh relay` floor.
    pub target: &'static str,
    /// Transport: `tcp` or `unix`.
    pub transport: String,
    /// IMU rate (Hz).
    pub rate_hz: f64,
    /// Samples measured.
    pub samples: usize,
    /// States not received (of the measured samples).
    pub missing: usize,
    /// Latency percentiles (ms).
    pub p50_ms: f64,
    /// 99th percentile (ms).
    pub p99_ms: f64,
    /// Maximum (ms).
    pub max_ms: f64,
    /// Daemon CPU over the window (% of one core).
    pub cpu_percent: f64,
}

fn process_cpu_s(pid: u32) -> anyhow::Result<f64> {
    let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).context("reading the daemon's /proc stat")?;
    // Fields after the parenthesised command name: utime and stime are fields 14 and 15.
    let rest = stat.rsplit_once(')').map(|(_, r)| r).context("malformed /proc stat")?;
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11).and_then(|u| u.parse::<f64>().ok()).unwrap_or(0.0) + f.get(12).and_then(|s| s.parse::<f64>().ok()).unwrap_or(0.0);
    // USER_HZ is 100 on Linux.
    Ok(ticks / 100.0)
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

struct Child(std::process::Child);

impl Drop for Child {
    fn drop(&mut self) {
        let _ = std::process::Command::new("kill").args(["-TERM", &self.0.id().to_string()]).status();
        let _ = self.0.wait();
    }
}

async fn measure(rate_hz: f64, seconds: f64, baseline: bool, transport: &str) -> anyhow::Result<Figures> {
    let port = std::net::TcpListener::bind("127.0.0.1:0")?.local_addr()?.port();
    let dir = std::env::temp_dir().join(format!("gins-bench-{}-{port}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    let endpoint = match transport {
        "tcp" => format!("tcp/127.0.0.1:{port}"),
        "unix" => format!("unixsock-stream/{}", dir.join("zenoh.sock").display()),
        other => anyhow::bail!("--transport {other}: expected tcp or unix"),
    };
    let config = dir.join("bench.toml");
    std::fs::write(
        &config,
        format!(
            "name = \"bench\"\n[zenoh]\nlisten = [\"{endpoint}\"]\n[publish]\nstate_rate_hz = 100000.0\ninnovations = false\nlog_status = false\n\
             [navigator]\nsensor = \"icm42688p\"\nstatic_s = 2.0\nheading = {{ source = \"fixed\", yaw_deg = 0.0, sigma_deg = 2.0 }}\n[[source]]\nkind = \"zenoh\"\n"
        ),
    )?;
    let mut command = std::process::Command::new(std::env::current_exe()?);
    if baseline {
        command.args(["bench", "--relay", &endpoint]);
    } else {
        command.args(["run", "--config"]).arg(&config);
    }
    let child = Child(command.stderr(std::process::Stdio::null()).spawn()?);
    let pid = child.0.id();
    let keys = Keys::new("gins/bench");
    let session = bus::connect_when_alive(&endpoint, &keys.alive, Duration::from_secs(10)).await?;

    let align_s = 3.0;
    let total = ((align_s + seconds) * rate_hz).round() as usize;
    let sent: Arc<Mutex<Vec<Option<Instant>>>> = Arc::new(Mutex::new(vec![None; total]));
    let latency: Arc<Mutex<Vec<Option<f64>>>> = Arc::new(Mutex::new(vec![None; total]));
    let (s2, l2) = (sent.clone(), latency.clone());
    let _sub = session
        .declare_subscriber(&keys.state)
        .callback(move |sample| {
            let now = Instant::now();
            if let Ok(state) = serde_json::from_slice::<Stamp>(&sample.payload().to_bytes()) {
                let k = (state.t_s * rate_hz).round() as usize;
                if let Some(Some(t0)) = s2.lock().unwrap_or_else(std::sync::PoisonError::into_inner).get(k).copied() {
                    if let Some(slot) = l2.lock().unwrap_or_else(std::sync::PoisonError::into_inner).get_mut(k) {
                        *slot = Some((now - t0).as_secs_f64() * 1e3);
                    }
                }
            }
        })
        .await
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    // Block, as the daemon publishes: Zenoh's default for puts (Drop) loses a message now and
    // then on a loaded machine, which would show as "missing" without being the daemon's.
    let block = zenoh::qos::CongestionControl::Block;
    let imu = session.declare_publisher(keys.in_imu.clone()).express(true).congestion_control(block).await.map_err(|e| anyhow::anyhow!("{e}"))?;
    let gnss = session.declare_publisher(keys.in_gnss.clone()).congestion_control(block).await.map_err(|e| anyhow::anyhow!("{e}"))?;

    let p = Geodetic::from_deg(54.2, 37.6, 200.0);
    let earth = LocalEarth::at(p.lat_rad, p.h_m);
    let (w, f) = (earth.omega_ie_n(), Vec3::new(0.0, 0.0, -earth.g_n.z));
    let first_measured = (align_s * rate_hz) as usize;
    let sender = std::thread::spawn({
        let sent = sent.clone();
        move || -> anyhow::Result<(f64, f64)> {
            let start = Instant::now();
            let mut window = (0.0, 0.0);
            let mut window_start = None;
            for k in 0..total {
                let t_s = k as f64 / rate_hz;
                let due = start + Duration::from_secs_f64(t_s);
                if let Some(wait) = due.checked_duration_since(Instant::now()) {
                    std::thread::sleep(wait);
                }
                if k == first_measured {
                    window_start = Some((Instant::now(), process_cpu_s(pid)?));
                }
                let msg = ImuIn { schema: IMU_SCHEMA.into(), t_s, dt_s: None, gyro_rad_per_s: Some(w.into()), accel_m_per_s2: Some(f.into()), dtheta_rad: None, dv_m_per_s: None };
                let bytes = serde_json::to_vec(&msg)?;
                sent.lock().unwrap_or_else(std::sync::PoisonError::into_inner)[k] = Some(Instant::now());
                imu.put(bytes).wait().map_err(|e| anyhow::anyhow!("{e}"))?;
                if k % (rate_hz / 5.0).round().max(1.0) as usize == 0 {
                    let fix = GnssFix {
                        t_s,
                        week: None,
                        position: p,
                        sigma_pos_n_m: Vec3::new(0.5, 0.5, 1.0),
                        velocity: None,
                        fix: FixType::Fix3d,
                        satellites: Some(12),
                        geoid_height_m: None,
                        height_datum: gins_fusion::gnss_fix::HeightDatum::Ellipsoid,
                        reported: ReportedAccuracy::default(),
                    };
                    gnss.put(serde_json::to_vec(&GnssIn::from_fix(&fix))?).wait().map_err(|e| anyhow::anyhow!("{e}"))?;
                }
            }
            if let Some((t0, c0)) = window_start {
                window = (t0.elapsed().as_secs_f64(), process_cpu_s(pid)? - c0);
            }
            Ok(window)
        }
    });
    let (wall_s, cpu_s) = tokio::task::spawn_blocking(move || sender.join()).await?.map_err(|_| anyhow::anyhow!("sender thread panicked"))??;
    tokio::time::sleep(Duration::from_millis(200)).await;
    let lat = latency.lock().unwrap_or_else(std::sync::PoisonError::into_inner).clone();
    let measured = &lat[first_measured..];
    let mut got: Vec<f64> = measured.iter().flatten().copied().collect();
    got.sort_by(f64::total_cmp);
    drop(child);
    std::fs::remove_dir_all(&dir).ok();
    Ok(Figures {
        target: if baseline { "zenoh relay" } else { "daemon" },
        transport: transport.to_string(),
        rate_hz,
        samples: measured.len(),
        missing: measured.len() - got.len(),
        p50_ms: percentile(&got, 0.5),
        p99_ms: percentile(&got, 0.99),
        max_ms: got.last().copied().unwrap_or(f64::NAN),
        cpu_percent: 100.0 * cpu_s / wall_s.max(1e-9),
    })
}

/// Run the benchmark and report.
pub fn run(args: &Args) -> anyhow::Result<()> {
    if let Some(endpoint) = &args.relay {
        let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
        return runtime.block_on(relay(endpoint.clone()));
    }
    anyhow::ensure!(args.rates.iter().all(|r| (1.0..=10_000.0).contains(r)), "--rates: each in 1..=10000 Hz");
    anyhow::ensure!(args.seconds >= 1.0, "--seconds must be ≥ 1");
    let runtime = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
    let figures = runtime.block_on(async {
        let mut out = Vec::new();
        for transport in &args.transport {
            for &r in &args.rates {
                for baseline in [false, true].into_iter().filter(|b| !b || args.baseline) {
                    if !args.json {
                        eprintln!("measuring {} over {transport} at {r} Hz for {} s …", if baseline { "the zenoh relay" } else { "the daemon" }, args.seconds);
                    }
                    out.push(measure(r, args.seconds, baseline, transport).await?);
                }
            }
        }
        anyhow::Ok(out)
    })?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&serde_json::json!({ "rates": figures }))?);
        return Ok(());
    }
    let mut t = Table::new(["process", "transport", "IMU rate (Hz)", "samples", "missing", "p50 (ms)", "p99 (ms)", "max (ms)", "daemon CPU (% core)"]);
    for f in &figures {
        t.row([f.target.to_string(), f.transport.clone(), format!("{}", f.rate_hz), f.samples.to_string(), f.missing.to_string(), format!("{:.3}", f.p50_ms), format!("{:.3}", f.p99_ms), format!("{:.3}", f.max_ms), format!("{:.1}", f.cpu_percent)]);
    }
    println!("Latency from publishing an IMU sample to receiving its state, Zenoh loopback (targets: p99 < 1 ms, CPU < 10 % at 1 kHz)\n");
    print!("{}", t.render());
    Ok(())
}
