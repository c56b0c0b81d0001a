//! What sources hand the solver, and the bookkeeping every source shares: per-source counters
//! (delivered, refused by reason, dropped because the queue was full) and the two ways onto the
//! bounded queue — waiting (paced sources: simulation and replay, which lose nothing) and
//! offering (live sources: a full queue drops the message and counts it).

use super::messages::SourceStatus;
use gins_fusion::gnss_fix::GnssFix;
use gins_fusion::imu::ImuSample;
use gins_fusion::Vec3;
use std::sync::{Arc, Mutex};
use tokio::sync::mpsc;

/// One input event.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Input {
    /// An IMU sample.
    Imu(ImuSample),
    /// A GNSS fix, in arrival order.
    Gnss(GnssFix),
}

/// The counters of one source, shared between it and the status reporter.
#[derive(Debug)]
pub struct SourceStats(Mutex<SourceStatus>);

impl SourceStats {
    /// Counters for the source named `label`.
    pub fn new(label: String) -> Arc<Self> {
        Arc::new(Self(Mutex::new(SourceStatus { source: label, ..SourceStatus::default() })))
    }

    fn with<R>(&self, f: impl FnOnce(&mut SourceStatus) -> R) -> R {
        // A poisoned lock only means a panic elsewhere mid-update; the counters stay usable.
        let mut g = self.0.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
        f(&mut g)
    }

    /// Count one refused input under `reason`.
    pub fn refuse(&self, reason: &str) {
        tracing::debug!(reason, "input refused");
        self.with(|s| *s.rejected.entry(reason.to_string()).or_insert(0) += 1);
    }

    /// Mark the source as ended.
    pub fn end(&self) {
        self.with(|s| s.ended = true);
    }

    /// A copy for the status message.
    pub fn snapshot(&self) -> SourceStatus {
        self.with(|s| s.clone())
    }

    fn delivered(&self, input: &Input) {
        self.with(|s| match input {
            Input::Imu(_) => s.imu += 1,
            Input::Gnss(_) => s.gnss += 1,
        });
    }
}

/// A source's handle on the solver's queue.
#[derive(Debug, Clone)]
pub struct InputSender {
    tx: mpsc::Sender<Input>,
    /// This source's counters.
    pub stats: Arc<SourceStats>,
}

/// The solver has gone: the source should stop.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SolverGone;

impl InputSender {
    /// A sender for one source.
    pub fn new(tx: mpsc::Sender<Input>, stats: Arc<SourceStats>) -> Self {
        Self { tx, stats }
    }

    /// Wait for room (paced sources: back-pressure, nothing lost).
    pub async fn send(&self, input: Input) -> Result<(), SolverGone> {
        self.tx.send(input).await.map_err(|_| SolverGone)?;
        self.stats.delivered(&input);
        Ok(())
    }

    /// Wait for room from a thread off the async runtime (the paced sources, which run on
    /// blocking threads).
    pub fn send_blocking(&self, input: Input) -> Result<(), SolverGone> {
        self.tx.blocking_send(input).map_err(|_| SolverGone)?;
        self.stats.delivered(&input);
        Ok(())
    }

    /// Offer without waiting (live sources): a full queue drops the input and counts it.
    pub fn offer(&self, input: Input) -> Result<(), SolverGone> {
        match self.tx.try_send(input) {
            Ok(()) => {
                self.stats.delivered(&input);
                Ok(())
            }
            Err(mpsc::error::TrySendError::Full(_)) => {
                self.stats.with(|s| s.dropped_queue_full += 1);
                Ok(())
            }
            Err(mpsc::error::TrySendError::Closed(_)) => Err(SolverGone),
        }
    }
}

/// Turns a stream of rate-type readings (rad/s, m/s² at a time stamp) into increment samples
/// over the interval since the previous reading, refusing what cannot be integrated: the first
/// reading (it only starts the clock), a time that does not advance (duplicate or backwards:
/// the clock stays), and a gap longer than `max_interval_s` (the clock restarts there, nothing
/// is integrated across it). A given interval `dt_s` is used as is.
#[derive(Debug, Clone, Copy)]
pub struct RateIntegrator {
    last_t_s: Option<f64>,
    max_interval_s: f64,
}

/// Why a reading did not become a sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RateRefusal {
    /// The first reading starts the clock.
    First,
    /// Not after the previous reading.
    TimeNotIncreasing,
    /// Too long after the previous reading.
    Gap,
    /// A non-finite time.
    NonFiniteTime,
}

impl RateRefusal {
    /// Counter key.
    pub fn reason(self) -> &'static str {
        match self {
            RateRefusal::First => "imu first reading (starts the clock)",
            RateRefusal::TimeNotIncreasing => "imu time not increasing",
            RateRefusal::Gap => "imu gap (clock restarted)",
            RateRefusal::NonFiniteTime => "imu non-finite time",
        }
    }
}

impl RateIntegrator {
    /// A clock that treats intervals above `max_interval_s` as gaps.
    pub fn new(max_interval_s: f64) -> Self {
        Self { last_t_s: None, max_interval_s }
    }

    /// The sample ending at `t_s`, the rates held over its interval
    /// ([`ImuSample::from_rates`]).
    pub fn sample(&mut self, t_s: f64, dt_s: Option<f64>, omega_ib_b: Vec3, f_ib_b: Vec3) -> Result<ImuSample, RateRefusal> {
        if !t_s.is_finite() {
            return Err(RateRefusal::NonFiniteTime);
        }
        let dt = match (self.last_t_s, dt_s) {
            (Some(prev), _) if t_s <= prev => return Err(RateRefusal::TimeNotIncreasing),
            (_, Some(dt)) => dt,
            (None, None) => {
                self.last_t_s = Some(t_s);
                return Err(RateRefusal::First);
            }
            (Some(prev), None) => t_s - prev,
        };
        self.last_t_s = Some(t_s);
        if dt > self.max_interval_s {
            return Err(RateRefusal::Gap);
        }
        Ok(ImuSample::from_rates(t_s, dt, omega_ib_b, f_ib_b))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_integrator_refuses_what_cannot_be_integrated() {
        let mut r = RateIntegrator::new(0.1);
        let (w, f) = (Vec3::new(0.0, 0.0, 1.0), Vec3::new(0.0, 0.0, -9.8));
        assert_eq!(r.sample(1.0, None, w, f), Err(RateRefusal::First));
        let s = r.sample(1.01, None, w, f).unwrap();
        assert!((s.dt_s - 0.01).abs() < 1e-12 && (s.dtheta_b_rad.z - 0.01).abs() < 1e-12);
        assert_eq!(r.sample(1.01, None, w, f), Err(RateRefusal::TimeNotIncreasing), "duplicate");
        assert_eq!(r.sample(1.00, None, w, f), Err(RateRefusal::TimeNotIncreasing), "backwards");
        assert!(r.sample(1.02, None, w, f).is_ok(), "the clock stayed at 1.01");
        assert_eq!(r.sample(2.0, None, w, f), Err(RateRefusal::Gap));
        assert!((r.sample(2.01, None, w, f).unwrap().dt_s - 0.01).abs() < 1e-9, "restarted at the gap");
        assert_eq!(r.sample(f64::NAN, None, w, f), Err(RateRefusal::NonFiniteTime));
        assert!((r.sample(2.5, Some(0.005), w, f).unwrap().dt_s - 0.005).abs() < 1e-15, "a given interval is used");
    }

    #[tokio::test]
    async fn a_full_queue_drops_and_counts_offers_but_sends_wait() {
        let (tx, mut rx) = mpsc::channel(2);
        let s = InputSender::new(tx, SourceStats::new("t".into()));
        let fix = Input::Gnss(GnssFix::example());
        for _ in 0..5 {
            s.offer(fix).unwrap();
        }
        let st = s.stats.snapshot();
        assert_eq!((st.gnss, st.dropped_queue_full), (2, 3));
        rx.recv().await.unwrap();
        s.send(fix).await.unwrap();
        drop(rx);
        assert_eq!(s.send(fix).await, Err(SolverGone));
    }
}
