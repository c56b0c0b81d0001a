//! `gins run`: the fusion daemon.
//!
//! ```text
//!  sources ──bounded queue──▶ solver loop ──mailbox──▶ publisher ──▶ Zenoh: state / status /
//!  sim | replay (threads)      (owns the navigator,       (task)        innovation (+ the latest
//!  zenoh | mavlink (async)      1 Hz status, shutdown)                  state for the queryable)
//! ```
//!
//! Everything is injected: [`run`] takes the parsed configuration and a shutdown future, so
//! tests start the real daemon in-process on their own ports. Every refusal and every drop is
//! counted and published in `status`: sources count what they refuse and what a full queue made
//! them drop; the solver counts what the navigator refused. The solver never waits on the
//! network: it leaves its messages to a publisher task ([`publisher`]), where the newest state
//! wins when a subscriber is slow and what is not published is counted. Sources that read files
//! or compute (replay, sim) run on blocking threads, off the async runtime. The sources are a
//! `JoinSet` polled in the main loop and stopped by a cancellation token, so a source that is
//! stopped still reports its counts.
//!
//! The daemon ends when the shutdown future completes, when `duration_s` of input time has been
//! processed, or when every source has ended (a replayed file, a finished scenario). It then
//! publishes a final status, withdraws the liveliness token and closes the session.

pub mod bus;
pub mod config;
pub mod input;
pub mod messages;
pub mod outages;
pub mod output;
pub mod publisher;
pub mod solver;
pub mod source;

use bus::Keys;
use crate::config::load_catalog;
use gins_fusion::imu::spec::Catalog;
use anyhow::{anyhow, Context};
use config::{DaemonConfig, SourceConfig};
use gins_fusion::nav::{NavCounters, NavigatorConfig};
use input::{Input, InputSender, SourceStats};
use messages::{unix_now_s, InputCounts, NotPublished, SourceStatus, Status, STATUS_SCHEMA};
use publisher::{Mailbox, Outlets, Which};
use solver::{Output, Solver};
use std::future::Future;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::mpsc;
use tokio::task::JoinSet;
use tokio_util::sync::CancellationToken;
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
/// ([`NavigatorConfig::for_sensor`]) with the settings applied (`white_noise_from_rest`, on by
/// default, is measured by the navigator at its own levelling rest, live or replayed).
pub fn navigator_config(config: &DaemonConfig, catalog: &Catalog) -> anyhow::Result<NavigatorConfig> {
    let s = &config.navigator;
    let name = s.sensor.as_deref().context("navigator.sensor: name the catalog IMU (gins sensors lists them)")?;
    let sensor = catalog.resolve(name)?;
    let mut c = NavigatorConfig::for_sensor(&sensor, s.vehicle());
    s.apply(&mut c).context("navigator")?;
    Ok(c)
}

/// A source resolved before anything starts (files opened, sockets bound).
enum Prepared {
    Sim(Box<source::sim::SimSource>),
    Replay(Box<source::replay::ReplaySource>),
    Zenoh(usize),
    Mavlink(tokio::net::UdpSocket, source::mavlink::MavlinkConfig),
}

/// An output resolved before anything starts (a MAVLink link opened); ROS 2 publishers are
/// declared once the session is open.
enum PreparedOutput {
    Mavlink(output::mavlink::MavlinkOutput, output::mavlink::Link),
    Ros2(output::ros2::Ros2Output),
    Mcap(Arc<crate::report::mcap::McapRecorder>),
}

/// The MCAP recordings among the outputs, which also record every message posted and every
/// fix ([`output::mcap`]); what a recorder cannot take is counted as its output's failure.
#[derive(Default)]
struct Recordings(Vec<(Arc<crate::report::mcap::McapRecorder>, Arc<output::OutputCounters>)>);

impl Recordings {
    fn json(&self, which: Which, t_s: f64, payload: &[u8]) {
        use crate::report::mcap::Topic;
        let topic = match which {
            Which::State => Topic::State,
            Which::Status => Topic::Status,
            Which::Innovation => Topic::Innovation,
            Which::Outage => Topic::Outage,
        };
        for (r, counters) in &self.0 {
            if !r.try_json(topic, t_s, payload.to_vec()) {
                counters.failed("the recording's queue is full");
            }
        }
    }

    fn fix(&self, fix: &gins_fusion::gnss_fix::GnssFix, withheld: bool) {
        for (r, counters) in &self.0 {
            if !r.try_fix(fix, withheld) {
                counters.failed("the recording's queue is full");
            }
        }
    }
}

async fn prepare_output(config: &DaemonConfig, k: usize) -> Result<PreparedOutput, crate::config::ConfigError> {
    let o = &config.outputs[k];
    Ok(match o {
        output::OutputConfig::Mavlink(m) => {
            let link = output::mavlink::Link::open(&m.target).await.map_err(|e| output::output_error(&config.origin, config.output_line(k), &o.label(), "target", e))?;
            PreparedOutput::Mavlink(m.clone(), link)
        }
        output::OutputConfig::Ros2(r) => PreparedOutput::Ros2(r.clone()),
        output::OutputConfig::Mcap(m) => {
            let recorder = crate::report::mcap::McapRecorder::create(&m.path).map_err(|e| output::output_error(&config.origin, config.output_line(k), &o.label(), "path", format!("{e:#}")))?;
            PreparedOutput::Mcap(Arc::new(recorder))
        }
    })
}

async fn prepare(s: &SourceConfig, catalog: &Catalog, own_senders: &[(u8, u8)]) -> anyhow::Result<Prepared> {
    Ok(match s {
        SourceConfig::Sim { scenario, sensor, gnss_rate_hz, outages, latency_s, seed, start_s, speed } => {
            Prepared::Sim(Box::new(source::sim::SimSource::new(scenario, catalog.resolve(sensor)?, *gnss_rate_hz, outages.as_deref(), *latency_s, *seed, *start_s, *speed)?))
        }
        SourceConfig::Replay { gnss, speed, outages, start_s, .. } => {
            let r = s.replay_imu().context("a replay source")?;
            let mut replay = source::replay::ReplaySource::new(r.path.to_path_buf(), gnss.clone(), r.format, r.sensor_to_body, r.imu_time_offset_s, *speed)?;
            if let Some(spec) = outages {
                replay = replay.with_outages(spec)?;
            }
            replay.start_s = *start_s;
            Prepared::Replay(Box::new(replay))
        }
        SourceConfig::Zenoh { max_payload_bytes } => Prepared::Zenoh(*max_payload_bytes),
        SourceConfig::Mavlink(m) => {
            let mut m = m.clone();
            m.ignore_senders = own_senders.to_vec();
            let socket = tokio::net::UdpSocket::bind(&m.bind).await.with_context(|| format!("mavlink: cannot bind UDP {}", m.bind))?;
            Prepared::Mavlink(socket, m)
        }
    })
}

/// Encode a message and leave it for the publisher (and the recordings, at `t_s`).
fn post(mailbox: &Mailbox, recordings: &Recordings, t_s: Option<f64>, which: Which, message: &impl serde::Serialize) {
    match serde_json::to_vec(message) {
        Ok(b) => {
            if let Some(t) = t_s {
                recordings.json(which, t, &b);
            }
            mailbox.post(which, b);
        }
        Err(e) => tracing::error!(error = %e, "cannot encode a message"),
    }
}

/// A source task has ended: mark it so in its counters; an error ends that source, never the
/// daemon.
fn source_ended(joined: Result<(anyhow::Result<()>, Arc<SourceStats>), tokio::task::JoinError>) {
    match joined {
        Ok((Ok(()), st)) => st.end(),
        Ok((Err(e), st)) => {
            tracing::error!(error = %format!("{e:#}"), "source failed");
            st.refuse("source failed");
            st.end();
        }
        Err(e) => tracing::error!(error = %e, "source task panicked"),
    }
}

fn log_status(s: &Status, state: Option<&messages::State>) {
    let pos = state.map_or_else(|| "-".to_string(), |x| format!("{:.6}° {:.6}° {:.1} m", x.lat_deg, x.lon_deg, x.h_m));
    let sigma = s.sigma_horizontal_m.map_or_else(|| "-".into(), |v| format!("{v:.2} m"));
    let age = s.gnss_age_s.map_or_else(|| "none".into(), |v| format!("{v:.1} s"));
    let drops: u64 = s.sources.iter().map(|x| x.dropped_queue_full).sum::<u64>() + s.failed_publications + s.not_published.states + s.not_published.innovations;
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
    if s.clock.mismatch {
        tracing::warn!(
            gnss_minus_imu_s = s.clock.gnss_minus_imu_s,
            "clock mismatch: the last {} fixes were stamped on another clock than the IMU's (for MAVLink, check gnss_time)",
            s.clock.refused_in_a_row
        );
    }
}

/// Run the daemon until `shutdown` completes, `duration_s` of input has been processed, or
/// every source has ended.
pub async fn run(config: DaemonConfig, shutdown: impl Future<Output = ()>) -> anyhow::Result<Summary> {
    let started = std::time::Instant::now();
    let keys = Keys::new(&config.prefix());
    // Everything that can fail on configuration fails here, before the bus is touched.
    let catalog = load_catalog(config.catalog.as_deref())?;
    let nav_config = navigator_config(&config, &catalog)?;
    let own_senders: Vec<(u8, u8)> = config.outputs.iter().filter_map(|o| match o {
        output::OutputConfig::Mavlink(m) => Some((m.sysid, m.compid)),
        output::OutputConfig::Ros2(_) | output::OutputConfig::Mcap(_) => None,
    }).collect();
    let mut prepared = Vec::new();
    for s in &config.sources {
        prepared.push((s.label(), prepare(s, &catalog, &own_senders).await.with_context(|| format!("source {}", s.label()))?));
    }
    let mut prepared_outputs = Vec::new();
    for k in 0..config.outputs.len() {
        prepared_outputs.push(prepare_output(&config, k).await?);
    }
    let session = bus::open(&config.zenoh).await?;
    let zerr = |what: &'static str| move |e: zenoh::Error| anyhow!("zenoh: cannot declare the {what}: {e}");

    let mailbox = Arc::new(Mailbox::default());
    let answer = mailbox.clone();
    let state_key = keys.state.clone();
    let queryable = session
        .declare_queryable(&keys.state)
        .callback(move |query| {
            if let Some(p) = answer.state() {
                if let Err(e) = query.reply(&state_key, p).encoding(Encoding::APPLICATION_JSON).wait() {
                    tracing::warn!(error = %e, "query reply failed");
                }
            }
        })
        .await
        .map_err(zerr("queryable"))?;
    let publisher = tokio::spawn(Outlets::declare(&session, &keys).await?.run(mailbox.clone()));
    // The outputs, each a task fed by its slot (latest wins).
    let mut slots: Vec<Arc<output::Slot>> = Vec::new();
    let mut output_tasks = JoinSet::new();
    let mut recordings = Recordings::default();
    for (o, p) in config.outputs.iter().zip(prepared_outputs) {
        let slot = output::Slot::new(output::OutputCounters::new(o.label()));
        slots.push(slot.clone());
        match p {
            PreparedOutput::Mavlink(m, link) => {
                output_tasks.spawn(output::mavlink::run(m, link, slot));
            }
            PreparedOutput::Ros2(r) => {
                let publishers = output::ros2::Ros2Publishers::declare(&session, &r).await?;
                output_tasks.spawn(output::ros2::run(r, publishers, slot));
            }
            PreparedOutput::Mcap(recorder) => {
                recordings.0.push((recorder.clone(), slot.counters().clone()));
                output_tasks.spawn(output::mcap::run(recorder, slot));
            }
        }
        tracing::info!(output = %o.label(), rate_hz = o.rate_hz(), "output started");
    }

    let (tx, mut rx) = mpsc::channel::<Input>(config.queues.input);
    let cancel = CancellationToken::new();
    let mut stats: Vec<Arc<SourceStats>> = Vec::new();
    let mut sources: JoinSet<(anyhow::Result<()>, Arc<SourceStats>)> = JoinSet::new();
    let mut subscribers = Vec::new();
    for (label, p) in prepared {
        let st = SourceStats::new(label.clone());
        stats.push(st.clone());
        let sender = InputSender::new(tx.clone(), st.clone());
        let stop = cancel.clone();
        match p {
            Prepared::Sim(s) => sources.spawn_blocking(move || (s.run(sender, &stop), st)),
            Prepared::Replay(r) => sources.spawn_blocking(move || (r.run(sender, &stop), st)),
            Prepared::Mavlink(socket, mavlink) => sources.spawn(async move {
                let result = tokio::select! {
                    r = source::mavlink::run(socket, mavlink, sender) => r,
                    () = stop.cancelled() => Ok(()),
                };
                (result, st)
            }),
            Prepared::Zenoh(max_payload_bytes) => {
                subscribers.extend(source::zenoh::subscribe(&session, &config.prefix(), max_payload_bytes, sender).await?);
                continue;
            }
        };
        tracing::info!(source = %label, "source started");
    }
    drop(tx);
    // Declared last: a process that sees `alive` knows the inputs are subscribed.
    let token = session.liveliness().declare_token(&keys.alive).await.map_err(zerr("liveliness token"))?;
    tracing::info!(prefix = %config.prefix(), "gins daemon up");

    // Every source as fast as the solver takes it: no real time to keep, so nothing is dropped
    // on the way out either (the solver waits for the publisher).
    let lossless = config.sources.iter().all(|s| s.speed() == Some(config::Speed::Max));
    let rates: Vec<f64> = config.outputs.iter().map(output::OutputConfig::rate_hz).collect();
    let mut solver = Solver::new(nav_config, config.publish.state_rate_hz, config.publish.innovations).with_outputs(&rates);
    if let Some(o) = &config.outages {
        solver = solver.with_outages(outages::LiveOutages::new(o, nav_config.lever_arm_b_m).context("[outages] schedule")?);
    }
    let mut pending: Vec<Output> = Vec::with_capacity(4);
    // `unprocessed_at_shutdown` is `Some` only for the final status.
    let status = |solver: &Solver, unprocessed_at_shutdown: Option<InputCounts>| {
        let (not_published, failed_publications) = mailbox.counts();
        Status {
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
            not_published,
            unprocessed_at_shutdown: unprocessed_at_shutdown.unwrap_or_default(),
            gnss_age_s: solver.gnss_age_s(),
            sigma_horizontal_m: solver.state().map(|s| s.sigma_pos_n_m[0].hypot(s.sigma_pos_n_m[1])),
            has_solution: solver.state().is_some(),
            clock: solver.clock().into(),
            non_finite_states_withheld: solver.non_finite_withheld(),
            white_noise: solver.white_noise(),
            installation: solver.installation(),
            forecast_variance_ratio: solver.forecast_variance_ratio(),
            outages: solver.outages().map(|(windows, withheld)| messages::OutageStatus { withheld, windows: windows.to_vec() }),
            outputs: slots.iter().map(|s| s.counters().snapshot()).collect(),
        }
    };
    // A state from the first moment, before any input: `waiting`, no solution yet; the
    // queryable answers with it until the next.
    post(&mailbox, &recordings, solver.last_t_s(), Which::State, &solver.take_state());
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
                let s = status(&solver, None);
                if config.publish.log_status {
                    log_status(&s, solver.state().as_ref());
                }
                post(&mailbox, &recordings, solver.last_t_s(), Which::Status, &s);
            }
            Some(ended) = sources.join_next() => source_ended(ended),
            input = rx.recv() => {
                let Some(input) = input else {
                    tracing::info!("all sources have ended");
                    break;
                };
                solver.handle(&input, |o| pending.push(o));
                if let Input::Gnss(f) = &input {
                    recordings.fix(f, solver.last_fix_withheld());
                }
                let t_s = solver.last_t_s();
                if lossless && !pending.is_empty() {
                    mailbox.room().await;
                }
                for o in pending.drain(..) {
                    match &o {
                        Output::State(s) => post(&mailbox, &recordings, t_s, Which::State, s),
                        Output::Innovation(i) => post(&mailbox, &recordings, t_s, Which::Innovation, i),
                        Output::Outage(m) => post(&mailbox, &recordings, t_s, Which::Outage, m),
                        Output::Fused(f, due) => {
                            for (k, slot) in slots.iter().enumerate().filter(|(k, _)| due & (1 << k) != 0) {
                                if lossless {
                                    slot.room().await;
                                }
                                debug_assert!(k < 64);
                                slot.offer(f.clone());
                            }
                        }
                    }
                }
                if config.duration_s.is_some_and(|d| solver.elapsed_s() >= d) {
                    tracing::info!(duration_s = solver.elapsed_s(), "duration reached");
                    break;
                }
            }
        }
    }

    // Shutdown: stop the inputs (the sources end and report their counts), publish the final
    // status, let the publisher drain, withdraw the token, close the session.
    cancel.cancel();
    rx.close();
    drop(subscribers);
    while let Some(ended) = sources.join_next().await {
        source_ended(ended);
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
    // The live outage experiment's last windows, with what they had.
    solver.finish(|o| pending.push(o));
    for o in pending.drain(..) {
        if let Output::Outage(m) = &o {
            post(&mailbox, &recordings, solver.last_t_s(), Which::Outage, m);
        }
    }
    let final_status = status(&solver, Some(unprocessed));
    log_status(&final_status, solver.state().as_ref());
    post(&mailbox, &recordings, solver.last_t_s(), Which::Status, &final_status);
    mailbox.close();
    if let Err(e) = publisher.await {
        tracing::error!(error = %e, "publisher task failed");
    }
    for slot in &slots {
        slot.close();
    }
    while let Some(ended) = output_tasks.join_next().await {
        if let Err(e) = ended {
            tracing::error!(error = %e, "output task failed");
        }
    }
    for (recorder, counters) in std::mem::take(&mut recordings.0) {
        drop(counters);
        match Arc::try_unwrap(recorder).map(crate::report::mcap::McapRecorder::finish) {
            Ok(Ok(counts)) => tracing::info!(messages = ?counts, "MCAP recording closed"),
            Ok(Err(e)) => tracing::error!(error = %format!("{e:#}"), "MCAP recording failed"),
            Err(_) => tracing::error!("an MCAP recording is still in use at shutdown"),
        }
    }
    let (not_published, failed) = mailbox.counts();
    if failed > 0 || not_published != NotPublished::default() {
        tracing::warn!(failed_puts = failed, states_not_published = not_published.states, innovations_not_published = not_published.innovations, "some messages were not published");
    }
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
        let c = navigator_config(&DaemonConfig::parse(&tuned, &Origin::Embedded("test")).unwrap(), &load_catalog(None).unwrap()).unwrap();
        assert_eq!((c.gnss.sigma_scale, c.gnss.min_fix, c.gnss.gate_probability), (3.0, gins_fusion::gnss_fix::FixType::RtkFixed, 1.0));
        assert!((c.noise.gyro_white.x - 9.0 * gins_fusion::units::DEG_PER_SQRT_H).abs() < 1e-15);
        assert!(c.white_noise_from_rest, "on unless set false");
        let off = config::EMBEDDED_DAEMON_CONFIG.replacen("vehicle = \"aircraft\"\n", "vehicle = \"aircraft\"\nwhite_noise_from_rest = false\n", 1);
        let c = navigator_config(&DaemonConfig::parse(&off, &Origin::Embedded("test")).unwrap(), &load_catalog(None).unwrap()).unwrap();
        assert!(!c.white_noise_from_rest);
    }
}
