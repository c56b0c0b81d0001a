//! `gins run`: the fusion daemon (DESIGN.md §5).
//!
//! ```text
//!  sources (tasks) ──bounded queue──▶ solver loop ──▶ outlets ──▶ Zenoh: state / status /
//!  sim | replay | zenoh | mavlink      (owns the navigator,         innovation (+ the latest
//!                                       1 Hz status, shutdown)      state for the queryable)
//! ```
//!
//! Everything is injected: [`run`] takes the parsed configuration and a shutdown future, so
//! tests start the real daemon in-process on their own ports. Every refusal and every drop is
//! counted and published in `status`: sources count what they refuse and what a full queue made
//! them drop; the solver counts what the navigator refused. Publication blocks rather than
//! drops (Zenoh congestion control `Block`), so a slow network shows up as a full input queue,
//! where it is counted. (A separate publisher task was measured: one more thread hand-off per
//! state, +2–3 % CPU at 1 kHz, for nothing gained.)
//!
//! The daemon ends when the shutdown future completes, when `duration_s` of input time has been
//! processed, or when every source has ended (a replayed file, a finished scenario). It then
//! publishes a final status, withdraws the liveliness token and closes the session.

pub mod bus;
pub mod config;
pub mod input;
pub mod messages;
pub mod solver;
pub mod source;

use bus::Keys;
use crate::config::load_catalog;
use anyhow::{anyhow, Context};
use config::{DaemonConfig, SourceConfig};
use gins_fusion::nav::{NavCounters, NavigatorConfig};
use input::{Input, InputSender, SourceStats};
use messages::{unix_now_s, InputCounts, SourceStatus, Status, STATUS_SCHEMA};
use solver::{Output, Solver};
use std::future::Future;
use std::sync::{Arc, Mutex};
use std::time::Duration;
use tokio::sync::mpsc;
use zenoh::bytes::Encoding;
use zenoh::Wait;

/// What a finished run did (for tests and the exit log).
#[derive(Debug, Clone, PartialEq)]
pub struct Summary {
    /// The navigator's counters.
    pub navigator: NavCounters,
    /// Per-source counters.
    pub sources: Vec<SourceStatus>,
    /// States produced.
    pub states: u64,
    /// The final status as published.
    pub final_status: Status,
}

/// The navigator configuration: the catalog sensor's defaults
/// ([`NavigatorConfig::for_sensor`]) with the settings applied. `white_noise_from_rest` measures
/// the rest period of the replay source's IMU file, as a dataset does; a live source has no
/// recording to measure before it starts, so it is refused there.
pub fn navigator_config(config: &DaemonConfig) -> anyhow::Result<NavigatorConfig> {
    let s = &config.navigator;
    let name = s.sensor.as_deref().context("navigator.sensor: name the catalog IMU (gins sensors lists them)")?;
    let sensor = load_catalog(config.catalog.as_deref())?.resolve(name)?;
    let mut c = NavigatorConfig::for_sensor(&sensor, s.vehicle());
    s.apply(&mut c).context("navigator")?;
    if s.white_noise_from_rest() {
        let replay = config.sources.iter().find_map(|source| match source {
            SourceConfig::Replay { imu, sensor_to_body, imu_time_offset_s, imu_clock_drift_ppm, imu_layout, imu_units, imu_clock, .. } => {
                let format = crate::input::imu_csv::ImuFormat { layout: *imu_layout, units: *imu_units, clock: *imu_clock, clock_drift_ppm: *imu_clock_drift_ppm };
                Some((imu.clone(), format, *sensor_to_body, *imu_time_offset_s))
            }
            _ => None,
        });
        let (imu, format, rotation, offset) = replay.context("navigator.white_noise_from_rest needs a recording to measure: a replay source")?;
        let mounting = crate::input::mounting::Mounting::new(rotation, offset)?;
        let (arw, vrw) = crate::input::rest::white_noise(format.open(&imu)?, &mounting, c.alignment.static_s).with_context(|| imu.display().to_string())?;
        c.noise.gyro_white = arw;
        c.noise.accel_white = vrw;
    }
    Ok(c)
}

/// A source resolved before anything starts (files opened, sockets bound).
enum Prepared {
    Sim(Box<source::sim::SimSource>),
    Replay(Box<source::replay::ReplaySource>),
    Zenoh,
    Mavlink(tokio::net::UdpSocket, source::mavlink::RawScales),
}

async fn prepare(s: &SourceConfig) -> anyhow::Result<Prepared> {
    Ok(match s {
        SourceConfig::Sim { scenario, sensor, gnss_rate_hz, outages, latency_s, seed, speed } => {
            Prepared::Sim(Box::new(source::sim::SimSource::new(scenario, sensor, *gnss_rate_hz, outages.as_deref(), *latency_s, *seed, *speed)?))
        }
        SourceConfig::Replay { imu, gnss, sensor_to_body, imu_time_offset_s, imu_clock_drift_ppm, imu_layout, imu_units, imu_clock, speed } => {
            let format = crate::input::imu_csv::ImuFormat { layout: *imu_layout, units: *imu_units, clock: *imu_clock, clock_drift_ppm: *imu_clock_drift_ppm };
            Prepared::Replay(Box::new(source::replay::ReplaySource::new(imu.clone(), gnss.clone(), format, *sensor_to_body, *imu_time_offset_s, *speed)?))
        }
        SourceConfig::Zenoh {} => Prepared::Zenoh,
        SourceConfig::Mavlink { bind, raw_accel_m_per_s2_per_count, raw_gyro_rad_per_s_per_count } => {
            let socket = tokio::net::UdpSocket::bind(bind).await.with_context(|| format!("mavlink: cannot bind UDP {bind}"))?;
            Prepared::Mavlink(socket, source::mavlink::RawScales { accel_m_per_s2: *raw_accel_m_per_s2_per_count, gyro_rad_per_s: *raw_gyro_rad_per_s_per_count })
        }
    })
}

/// The daemon's outlets: one Zenoh publisher per key, and the latest state for the queryable.
/// Puts use congestion control `Block`: when the network cannot keep up, the solver slows, its
/// input queue fills and live sources count what they drop — no message is lost uncounted.
struct Outlets {
    state: zenoh::pubsub::Publisher<'static>,
    status: zenoh::pubsub::Publisher<'static>,
    innovation: zenoh::pubsub::Publisher<'static>,
    latest: Arc<Mutex<Option<Vec<u8>>>>,
    failed: u64,
}

impl Outlets {
    async fn declare(session: &zenoh::Session, keys: &Keys, latest: Arc<Mutex<Option<Vec<u8>>>>) -> anyhow::Result<Self> {
        // State is latency-critical: express, so Zenoh sends it at once instead of batching.
        let declare = |key: String, express: bool| async move {
            session
                .declare_publisher(key.clone())
                .encoding(Encoding::APPLICATION_JSON)
                .congestion_control(zenoh::qos::CongestionControl::Block)
                .express(express)
                .await
                .map_err(|e| anyhow!("zenoh: cannot declare {key}: {e}"))
        };
        Ok(Self {
            state: declare(keys.state.clone(), true).await?,
            status: declare(keys.status.clone(), false).await?,
            innovation: declare(keys.innovation.clone(), false).await?,
            latest,
            failed: 0,
        })
    }

    async fn put(&mut self, publisher: Which, payload: Vec<u8>) {
        let p = match publisher {
            Which::State => {
                *self.latest.lock().unwrap_or_else(std::sync::PoisonError::into_inner) = Some(payload.clone());
                &self.state
            }
            Which::Status => &self.status,
            Which::Innovation => &self.innovation,
        };
        if let Err(e) = p.put(payload).await {
            self.failed += 1;
            tracing::warn!(error = %e, "zenoh put failed");
        }
    }

    async fn output(&mut self, o: Output) {
        let encoded = match &o {
            Output::State(s) => serde_json::to_vec(s).map(|b| (Which::State, b)),
            Output::Innovation(i) => serde_json::to_vec(i).map(|b| (Which::Innovation, b)),
        };
        match encoded {
            Ok((w, b)) => self.put(w, b).await,
            Err(e) => tracing::error!(error = %e, "cannot encode a message"),
        }
    }

    async fn status(&mut self, s: &Status) {
        match serde_json::to_vec(s) {
            Ok(b) => self.put(Which::Status, b).await,
            Err(e) => tracing::error!(error = %e, "cannot encode the status"),
        }
    }
}

#[derive(Debug, Clone, Copy)]
enum Which {
    State,
    Status,
    Innovation,
}

fn log_status(s: &Status, state: Option<&messages::State>) {
    let pos = state.map_or_else(|| "-".to_string(), |x| format!("{:.6}° {:.6}° {:.1} m", x.lat_deg, x.lon_deg, x.h_m));
    let sigma = s.sigma_horizontal_m.map_or_else(|| "-".into(), |v| format!("{v:.2} m"));
    let age = s.gnss_age_s.map_or_else(|| "none".into(), |v| format!("{v:.1} s"));
    let drops: u64 = s.sources.iter().map(|x| x.dropped_queue_full).sum::<u64>() + s.failed_publications;
    // Input faults: what sources refused, and IMU samples the navigator refused (GNSS
    // rejections are decisions about good input and are shown on their own).
    let faults: u64 = s.sources.iter().map(|x| x.rejected.values().sum::<u64>()).sum::<u64>()
        + s.refused.iter().filter(|(k, _)| k.starts_with("imu")).map(|(_, v)| v).sum::<u64>();
    tracing::info!(
        "{:?} | {pos} | σh {sigma} | GNSS age {age} | imu {} | fixes fused {} rejected {} | drops {drops} | input faults {faults}",
        s.mode,
        s.navigator.imu_samples,
        s.navigator.gnss_fused,
        s.navigator.gnss_rejected
    );
}

/// Run the daemon until `shutdown` completes, `duration_s` of input has been processed, or
/// every source has ended.
pub async fn run(config: DaemonConfig, shutdown: impl Future<Output = ()>) -> anyhow::Result<Summary> {
    let started = std::time::Instant::now();
    let keys = Keys::new(&config.prefix());
    // Everything that can fail on configuration fails here, before the bus is touched.
    let nav_config = navigator_config(&config)?;
    let mut prepared = Vec::new();
    for s in &config.sources {
        prepared.push((s.label(), prepare(s).await.with_context(|| format!("source {}", s.label()))?));
    }
    let session = bus::open(&config.zenoh).await?;
    let zerr = |what: &'static str| move |e: zenoh::Error| anyhow!("zenoh: cannot declare the {what}: {e}");

    let latest: Arc<Mutex<Option<Vec<u8>>>> = Arc::default();
    let answer = latest.clone();
    let state_key = keys.state.clone();
    let queryable = session
        .declare_queryable(&keys.state)
        .callback(move |query| {
            let payload = answer.lock().unwrap_or_else(std::sync::PoisonError::into_inner).clone();
            if let Some(p) = payload {
                if let Err(e) = query.reply(&state_key, p).encoding(Encoding::APPLICATION_JSON).wait() {
                    tracing::warn!(error = %e, "query reply failed");
                }
            }
        })
        .await
        .map_err(zerr("queryable"))?;

    let mut outlets = Outlets::declare(&session, &keys, latest).await?;

    let (tx, mut rx) = mpsc::channel::<Input>(config.queues.input);
    let mut stats: Vec<Arc<SourceStats>> = Vec::new();
    let mut tasks = Vec::new();
    let mut subscribers = Vec::new();
    for (label, p) in prepared {
        let st = SourceStats::new(label.clone());
        stats.push(st.clone());
        let sender = InputSender::new(tx.clone(), st.clone());
        let done = st.clone();
        match p {
            Prepared::Sim(s) => tasks.push(tokio::spawn(async move { (s.run(sender).await, done) })),
            Prepared::Replay(r) => tasks.push(tokio::spawn(async move { (r.run(sender).await, done) })),
            Prepared::Mavlink(socket, raw) => tasks.push(tokio::spawn(async move { (source::mavlink::run(socket, raw, sender).await, done) })),
            Prepared::Zenoh => subscribers.extend(source::zenoh::subscribe(&session, &config.prefix(), sender).await?),
        }
        tracing::info!(source = %label, "source started");
    }
    drop(tx);
    let aborts: Vec<_> = tasks.iter().map(|t| t.abort_handle()).collect();
    // Sources that end report it; an error ends that source, never the daemon.
    let watchers: Vec<_> = tasks
        .into_iter()
        .map(|t| {
            tokio::spawn(async move {
                match t.await {
                    Ok((Ok(()), st)) => st.end(),
                    Ok((Err(e), st)) => {
                        tracing::error!(error = %format!("{e:#}"), "source failed");
                        st.refuse("source failed");
                        st.end();
                    }
                    Err(e) if e.is_cancelled() => {}
                    Err(e) => tracing::error!(error = %e, "source task panicked"),
                }
            })
        })
        .collect();
    // Declared last: a process that sees `alive` knows the inputs are subscribed.
    let token = session.liveliness().declare_token(&keys.alive).await.map_err(zerr("liveliness token"))?;
    tracing::info!(prefix = %config.prefix(), "gins daemon up");

    let mut solver = Solver::new(nav_config, config.publish.state_rate_hz, config.publish.innovations);
    let mut pending: Vec<Output> = Vec::with_capacity(4);
    // `unprocessed_at_shutdown` is `Some` only for the final status.
    let status = |solver: &Solver, failed_publications: u64, unprocessed_at_shutdown: Option<InputCounts>| Status {
        schema: STATUS_SCHEMA.into(),
        name: config.name.clone(),
        t_s: solver.last_t_s(),
        publish_unix_s: unix_now_s(),
        uptime_s: started.elapsed().as_secs_f64(),
        mode: solver.mode(),
        final_status: unprocessed_at_shutdown.is_some(),
        navigator: solver.counters(),
        refused: solver.refused().clone(),
        sources: stats.iter().map(|s| s.snapshot()).collect(),
        failed_publications,
        unprocessed_at_shutdown: unprocessed_at_shutdown.unwrap_or_default(),
        gnss_age_s: solver.gnss_age_s(),
        sigma_horizontal_m: solver.state().map(|s| s.sigma_pos_n_m[0].hypot(s.sigma_pos_n_m[1])),
    };
    let mut tick = tokio::time::interval(Duration::from_secs(1));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    tokio::pin!(shutdown);
    loop {
        tokio::select! {
            biased;
            () = &mut shutdown => {
                tracing::info!("shutdown requested");
                break;
            }
            _ = tick.tick() => {
                let s = status(&solver, outlets.failed, None);
                if config.publish.log_status {
                    log_status(&s, solver.state().as_ref());
                }
                outlets.status(&s).await;
            }
            input = rx.recv() => {
                let Some(input) = input else {
                    tracing::info!("all sources have ended");
                    break;
                };
                solver.handle(&input, |o| pending.push(o));
                for o in pending.drain(..) {
                    outlets.output(o).await;
                }
                if config.duration_s.is_some_and(|d| solver.elapsed_s() >= d) {
                    tracing::info!(duration_s = solver.elapsed_s(), "duration reached");
                    break;
                }
            }
        }
    }

    // Shutdown: stop the inputs, publish the final status, drain the publisher, withdraw the
    // token, close the session.
    rx.close();
    drop(subscribers);
    for a in &aborts {
        a.abort();
    }
    for w in watchers {
        let _ = w.await;
    }
    // What the sources delivered but the solver never saw is counted, not lost silently.
    let mut unprocessed = InputCounts::default();
    while let Ok(input) = rx.try_recv() {
        match input {
            Input::Imu(_) => unprocessed.imu += 1,
            Input::Gnss(_) => unprocessed.gnss += 1,
        }
    }
    if unprocessed != InputCounts::default() {
        tracing::info!(imu = unprocessed.imu, gnss = unprocessed.gnss, "inputs left unprocessed in the queue at shutdown");
    }
    let final_status = status(&solver, outlets.failed, Some(unprocessed));
    log_status(&final_status, solver.state().as_ref());
    outlets.status(&final_status).await;
    if outlets.failed > 0 {
        tracing::warn!(failed_puts = outlets.failed, "some publications failed");
    }
    drop(outlets);
    token.undeclare().await.map_err(|e| anyhow!("zenoh: cannot withdraw the liveliness token: {e}"))?;
    queryable.undeclare().await.map_err(|e| anyhow!("zenoh: cannot undeclare the queryable: {e}"))?;
    session.close().await.map_err(|e| anyhow!("zenoh: cannot close the session: {e}"))?;
    tracing::info!("gins daemon stopped");
    Ok(Summary { navigator: solver.counters(), sources: final_status.sources.clone(), states: solver.states(), final_status })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Origin;

    /// The daemon's `[navigator]` takes the dataset's keys (one schema): a replay's tuning
    /// arrives in the navigator; the rest-period noise needs a recording, and a live source
    /// has none.
    #[test]
    fn the_daemon_is_tuned_as_a_replay_is() {
        let tuned = config::EMBEDDED_DAEMON_CONFIG.replacen(
            "vehicle = \"aircraft\"\n",
            "vehicle = \"aircraft\"\nsigma_scale = 3\nmin_fix = \"rtk_fixed\"\ngate_probability = 1.0\n[navigator.noise]\narw_deg_per_sqrt_h = 9.0\nvrw_m_per_s_per_sqrt_h = 0.6\ngyro_bias_deg_per_h = 50.0\naccel_bias_mgal = 2000.0\nscale_ppm = 1000.0\ncorrelation_s = 3600.0\n",
            1,
        );
        let c = navigator_config(&DaemonConfig::parse(&tuned, &Origin::Embedded("test")).unwrap()).unwrap();
        assert_eq!((c.gnss.sigma_scale, c.gnss.min_fix, c.gnss.gate_probability), (3.0, gins_fusion::gnss_fix::FixType::RtkFixed, 1.0));
        assert!((c.noise.gyro_white.x - 9.0 * gins_fusion::units::DEG_PER_SQRT_H).abs() < 1e-15);
        let rest = config::EMBEDDED_DAEMON_CONFIG.replacen("vehicle = \"aircraft\"\n", "vehicle = \"aircraft\"\nwhite_noise_from_rest = true\n", 1);
        let err = navigator_config(&DaemonConfig::parse(&rest, &Origin::Embedded("test")).unwrap()).unwrap_err();
        assert!(format!("{err:#}").contains("replay source"), "{err:#}");
    }
}
