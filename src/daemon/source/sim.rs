//! The simulated source: a scenario (`gins sim`'s) flown by a catalog sensor, observed by a
//! simulated receiver with its outages and latency; fixes are delivered at their arrival time
//! (validity + latency), so the solver sees what a real receiver link would give it.

use super::Pacer;
use crate::config::load_scenario;
use crate::daemon::config::Speed;
use crate::daemon::input::{Input, InputSender};
use gins_fusion::imu::model::ImuErrorModel;
use gins_fusion::sim::TruthGenerator;
use gins_gnss::outage::OutageSchedule;
use gins_gnss::sim::{SimReceiver, SimReceiverConfig, SimulatedFix};
use std::collections::VecDeque;
use tokio_util::sync::CancellationToken;

/// What the simulated source flies.
#[derive(Debug, Clone)]
pub struct SimSource {
    /// The motion.
    pub scenario: gins_fusion::sim::Scenario,
    /// The sensor.
    pub sensor: gins_fusion::imu::spec::ImuSpec,
    /// The receiver.
    pub receiver: SimReceiverConfig,
    /// Seed of sensor and receiver noise.
    pub seed: u64,
    /// Pace.
    pub speed: Speed,
    /// The scenario is sent from this time on (s); before it, it is flown (the noise is the
    /// same whatever the start) but nothing is sent.
    pub start_s: f64,
}

impl SimSource {
    /// Resolve the configuration (scenario, outage schedule) before starting.
    #[allow(clippy::too_many_arguments, reason = "the source table's keys, one each")]
    pub fn new(scenario: &str, sensor: gins_fusion::imu::spec::ImuSpec, gnss_rate_hz: f64, outages: Option<&str>, latency_s: f64, seed: u64, start_s: f64, speed: Speed) -> anyhow::Result<Self> {
        let scenario = load_scenario(scenario)?;
        anyhow::ensure!(start_s.is_finite() && (0.0..scenario.duration_s()).contains(&start_s), "start_s = {start_s}: must be in 0..{} s (the scenario)", scenario.duration_s());
        let mut receiver = SimReceiverConfig::typical(gnss_rate_hz);
        receiver.latency_s = latency_s;
        receiver.outages = match outages {
            Some(spec) => spec.parse::<OutageSchedule>()?,
            None => crate::eval::experiment::default_outages(scenario.duration_s()),
        };
        receiver.validate()?;
        Ok(Self { scenario, sensor, receiver, seed, speed, start_s })
    }

    /// Fly the scenario into the queue on the calling (blocking) thread; returns at its end,
    /// when the solver has gone or when `cancel` is cancelled.
    pub fn run(self, out: InputSender, cancel: &CancellationToken) -> anyhow::Result<()> {
        let trajectory = self.scenario.trajectory()?;
        let truth = TruthGenerator::new(&trajectory, 1.0 / self.scenario.imu_rate_hz);
        // The seeds of `gins sim`'s run: the daemon's sim reproduces it.
        let [imu_seed, receiver_seed] = gins_fusion::sim::run_seeds(self.seed);
        let mut unit = ImuErrorModel::new(&self.sensor, imu_seed);
        let mut receiver = SimReceiver::new(self.receiver.clone(), receiver_seed, 0.0, trajectory.duration_s)?;
        let mut in_flight: VecDeque<SimulatedFix> = VecDeque::new();
        let mut pacer = Pacer::new(self.speed);
        for epoch in truth {
            let t = epoch.state.t_s;
            if t < self.start_s {
                // Flown, not sent: the sensor's and receiver's noise stay those of the run.
                let _ = unit.apply(&epoch.imu);
                let _ = receiver.observe(&epoch.state);
                continue;
            }
            if !pacer.wait(t, cancel) {
                return Ok(());
            }
            match unit.apply(&epoch.imu) {
                Ok(sample) => {
                    if out.send_blocking(Input::Imu(sample)).is_err() {
                        return Ok(());
                    }
                }
                Err(e) => out.stats.refuse(&format!("sensor model: {e}")),
            }
            if let Some(f) = receiver.observe(&epoch.state) {
                in_flight.push_back(f);
            }
            while in_flight.front().is_some_and(|f| f.arrival_s <= t + 1e-9) {
                let f = in_flight.pop_front().expect("checked non-empty");
                if out.send_blocking(Input::Gnss(f.fix)).is_err() {
                    return Ok(());
                }
            }
        }
        Ok(())
    }
}
