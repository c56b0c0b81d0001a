//! `gins run`: the fusion daemon (DESIGN.md §5).
//!
//! ```text
//!  sources (tasks) ──bounded queue──▶ solver loop ──bounded queue──▶ publisher task ──▶ Zenoh
//!  sim | replay | zenoh | mavlink      (owns the navigator,            state / innovation
//!                                       1 Hz status, shutdown)         (+ latest for queries)
//! ```
//!
//! Everything is injected: [`run`] takes the parsed configuration and a shutdown future, so
//! tests start the real daemon in-process on their own ports. Every refusal and every drop is
//! counted and published in `status`: sources count what they refuse and what a full queue made
//! them drop; the solver counts what the navigator refused; the solver counts outgoing messages
//! dropped because the publisher fell behind.
//!
//! The daemon ends when the shutdown future completes, when `duration_s` of input time has been
//! processed, or when every source has ended (a replayed file, a finished scenario). It then
//! publishes a final status, withdraws the liveliness token and closes the session.

pub mod config;
pub mod input;
pub mod messages;
pub mod solver;
pub mod source;

use crate::bus::{self, Keys};
use crate::config::load_catalog;
use anyhow::{anyhow, Context};
use config::{DaemonConfig, NavigatorSettings, SourceConfig};
use gins_fusion::nav::{NavCounters, NavigatorConfig};
use gins_fusion::Vec3;
use input::{Input, InputSender, SourceStats};
use messages::{unix_now_s, SourceStatus, Status, STATUS_SCHEMA};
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

/// The navigator configuration for the settings: `gins sim`'s defaults for the catalog sensor,
/// with the settings' overrides.
pub fn navigator_config(s: &NavigatorSettings) -> anyhow::Result<NavigatorConfig> {
    let sensor = load_catalog(None)?.resolve(&s.sensor)?;
    let mut c = crate::experiment::default_navigator(&sensor, s.vehicle);
    if let Some(h) = s.heading {
        c.alignment.heading = h;
    }
    if let Some(t) = s.static_s {
        anyhow::ensure!(t.is_finite() && t > 0.0, "navigator.static_s = {t}: must be > 0");
        c.alignment.static_s = t;
    }
    if let Some(l) = s.lever_arm_b_m {
        c.lever_arm_b_m = Vec3::from(l);
    }
    if let Some(k) = s.covariance_every {
        anyhow::ensure!((1..=100).contains(&k), "navigator.covariance_every = {k}: must be in 1..=100");
        c.covariance_every = k;
    }
    if let Some(d) = s.max_delay_s {
        anyhow::ensure!((0.0..=5.0).contains(&d), "navigator.max_delay_s = {d}: must be in 0..=5");
        c.gnss.max_delay_s = d;
    }
    Ok(c)
}

/// A source resolved before anything starts (files opened, sockets bound).
enum Prepared {
    Sim(Box<source::sim::SimSource>),
    Replay(source::replay::ReplaySource),
    Zenoh,
    Mavlink(tokio::net::UdpSocket, source::mavlink::RawScales),
}

async fn prepare(s: &SourceConfig) -> anyhow::Result<Prepared> {
    Ok(match s {
        SourceConfig::Sim { scenario, sensor, gnss_rate_hz, outages, latency_s, seed, speed } => {
            Prepared::Sim(Box::new(source::sim::SimSource::new(scenario, sensor, *gnss_rate_hz, outages.as_deref(), *latency_s, *seed, *speed)?))
        }
        SourceConfig::Replay { imu, gnss, speed } => Prepared::Replay(source::replay::ReplaySource::new(imu.clone(), gnss.clone(), *speed)?),
        SourceConfig::Zenoh {} => Prepared::Zenoh,
        SourceConfig::Mavlink { bind, raw_accel_m_per_s2_per_count, raw_gyro_rad_per_s_per_count } => {
            let socket = tokio::net::UdpSocket::bind(bind).await.with_context(|| format!("mavlink: cannot bind UDP {bind}"))?;
            Prepared::Mavlink(socket, source::mavlink::RawScales { accel_m_per_s2: *raw_accel_m_per_s2_per_count, gyro_rad_per_s: *raw_gyro_rad_per_s_per_count })
        }
    })
}

/// Publishes what the solver produces; keeps the latest state for the queryable.
async fn publish(mut rx: mpsc::Receiver<(Option<Output>, Option<Status>)>, session: zenoh::Session, keys: Keys, latest: Arc<Mutex<Option<Vec<u8>>>>) -> anyhow::Result<u64> {
    let declare = |key: String| {
        let s = session.clone();
        async move { s.declare_publisher(key.clone()).encoding(Encoding::APPLICATION_JSON).await.map_err(|e| anyhow!("zenoh: cannot declare {key}: {e}")) }
    };
    let state = declare(keys.state.clone()).await?;
    let status = declare(keys.status.clone()).await?;
    let innovation = declare(keys.innovation.clone()).await?;
    let mut failed = 0u64;
    while let Some((output, st)) = rx.recv().await {
        let (publisher, payload) = match (output, st) {
            (Some(Output::State(s)), _) => {
                let bytes = serde_json::to_vec(&s)?;
                *latest.lock().unwrap_or_else(std::sync::PoisonError::into_inner) = Some(bytes.clone());
                (&state, bytes)
            }
            (Some(Output::Innovation(i)), _) => (&innovation, serde_json::to_vec(&i)?),
            (None, Some(s)) => (&status, serde_json::to_vec(&s)?),
            (None, None) => continue,
        };
        if let Err(e) = publisher.put(payload).await {
            failed += 1;
            tracing::warn!(error = %e, "zenoh put failed");
        }
    }
    Ok(failed)
}

fn log_status(s: &Status, state: Option<&messages::State>) {
    let pos = state.map_or_else(|| "-".to_string(), |x| format!("{:.6}° {:.6}° {:.1} m", x.lat_deg, x.lon_deg, x.h_m));
    let sigma = s.sigma_horizontal_m.map_or_else(|| "-".into(), |v| format!("{v:.2} m"));
    let age = s.gnss_age_s.map_or_else(|| "none".into(), |v| format!("{v:.1} s"));
    let drops: u64 = s.sources.iter().map(|x| x.dropped_queue_full).sum::<u64>() + s.dropped_output;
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
    let nav_config = navigator_config(&config.navigator)?;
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

    let (out_tx, out_rx) = mpsc::channel(config.queues.output);
    let publisher = tokio::spawn(publish(out_rx, session.clone(), keys.clone(), latest));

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
    let mut dropped_output = 0u64;
    let status = |solver: &Solver, dropped_output: u64, final_status: bool| Status {
        schema: STATUS_SCHEMA.into(),
        name: config.name.clone(),
        t_s: solver.last_t_s(),
        publish_unix_s: unix_now_s(),
        uptime_s: started.elapsed().as_secs_f64(),
        mode: solver.mode(),
        final_status,
        navigator: solver.counters(),
        refused: solver.refused().clone(),
        sources: stats.iter().map(|s| s.snapshot()).collect(),
        dropped_output,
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
                let s = status(&solver, dropped_output, false);
                if config.publish.log_status {
                    log_status(&s, solver.state().as_ref());
                }
                if out_tx.try_send((None, Some(s))).is_err() {
                    dropped_output += 1;
                }
            }
            input = rx.recv() => {
                let Some(input) = input else {
                    tracing::info!("all sources have ended");
                    break;
                };
                solver.handle(&input, |o| {
                    if out_tx.try_send((Some(o), None)).is_err() {
                        dropped_output += 1;
                    }
                });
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
    let final_status = status(&solver, dropped_output, true);
    log_status(&final_status, solver.state().as_ref());
    out_tx.send((None, Some(final_status.clone()))).await.map_err(|_| anyhow!("the publisher stopped early"))?;
    drop(out_tx);
    let failed_puts = publisher.await.map_err(|e| anyhow!("publisher task: {e}"))??;
    if failed_puts > 0 {
        tracing::warn!(failed_puts, "some publications failed");
    }
    token.undeclare().await.map_err(|e| anyhow!("zenoh: cannot withdraw the liveliness token: {e}"))?;
    queryable.undeclare().await.map_err(|e| anyhow!("zenoh: cannot undeclare the queryable: {e}"))?;
    session.close().await.map_err(|e| anyhow!("zenoh: cannot close the session: {e}"))?;
    tracing::info!("gins daemon stopped");
    Ok(Summary { navigator: solver.counters(), sources: final_status.sources.clone(), states: solver.states(), final_status })
}
