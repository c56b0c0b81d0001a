//! The solver: the one owner of the navigator. It takes inputs in arrival order, feeds them to
//! [`Navigator`], counts every refusal under its reason, and produces the outgoing state (at the
//! configured rate of input time) and one innovation record per GNSS update attempt.

use super::input::Input;
use super::outages::{LiveOutages, OutageMessage};
use super::output::{Fused, GpsClock, Schedule};
use crate::eval::score::{SolutionSample, WindowScore};
use gins_fusion::eskf::state::POS;
use super::messages::{unix_now_s, Innovation, NoSolution, State, StateMessage, STATE_SCHEMA};
use gins_fusion::eskf::MeasurementKind;
use gins_fusion::eskf::control::Outcome;
use gins_fusion::nav::{Mode, NavCounters, Navigator, NavigatorConfig};
use gins_fusion::gnss_fix::HeightDatum;
use gins_fusion::InputError;
use std::collections::BTreeMap;

/// The longest interval between two states without a solution (s of input time).
pub const NO_SOLUTION_PERIOD_S: f64 = 1.0;

/// What the solver hands the publisher.
#[derive(Debug, Clone, PartialEq)]
pub enum Output {
    /// A state to publish on `state` (and answer queries with): a solution, or none yet.
    State(StateMessage),
    /// A GNSS update attempt for `innovation`.
    Innovation(Innovation),
    /// A withheld fix or a window of the live outage experiment, for `outage`.
    Outage(OutageMessage),
    /// A sample for the `[[output]]`s due now (bit k: output k).
    Fused(std::sync::Arc<Fused>, u64),
}

/// The solver (module docs).
#[derive(Debug)]
pub struct Solver {
    nav: Navigator,
    state_period_s: f64,
    innovations: bool,
    last_state_t_s: f64,
    seq: u64,
    refused: BTreeMap<String, u64>,
    first_t_s: Option<f64>,
    last_t_s: Option<f64>,
    last_gnss_fused_t_s: Option<f64>,
    height_datum: HeightDatum,
    non_finite_withheld: u64,
    /// Whether the white noise in use has been logged (once, when the filter starts).
    white_noise_logged: bool,
    /// The outage forecasts' rescales logged so far (each is logged once).
    rescales_logged: u64,
    /// The live outage experiment, when `[outages]` is configured.
    outages: Option<LiveOutages>,
    /// The fixes' quality checks, for the fixes the experiment scores against.
    gnss_quality: gins_fusion::nav::aid::gnss::GnssControlConfig,
    /// Each `[[output]]`'s rate.
    output_schedules: Vec<Schedule>,
    /// GPS time from the fixes' weeks.
    gps_clock: GpsClock,
    /// Satellites in the latest fix that said.
    satellites: Option<u8>,
    /// Whether the latest fix was withheld by the outage schedule.
    last_fix_withheld: bool,
}

fn imu_reason(e: &InputError) -> &'static str {
    match e {
        InputError::NonFinite { .. } => "imu non-finite",
        InputError::NonPositiveInterval { .. } => "imu non-positive interval",
        InputError::TimeNotIncreasing { .. } => "imu time not increasing",
        InputError::OutOfRange { .. } => "imu out of range",
        InputError::BeyondSensor { .. } => "imu beyond the sensor's range",
        InputError::WouldDiverge { .. } => "imu would make the filter non-finite",
    }
}

impl Solver {
    /// A solver publishing states every `1/state_rate_hz` s of input time.
    pub fn new(config: NavigatorConfig, state_rate_hz: f64, innovations: bool) -> Self {
        Self {
            nav: Navigator::new(config),
            state_period_s: 1.0 / state_rate_hz,
            innovations,
            last_state_t_s: f64::NEG_INFINITY,
            seq: 0,
            refused: BTreeMap::new(),
            first_t_s: None,
            last_t_s: None,
            last_gnss_fused_t_s: None,
            height_datum: HeightDatum::Ellipsoid,
            non_finite_withheld: 0,
            white_noise_logged: false,
            rescales_logged: 0,
            outages: None,
            gnss_quality: config.gnss,
            output_schedules: Vec::new(),
            gps_clock: GpsClock::default(),
            satellites: None,
            last_fix_withheld: false,
        }
    }

    /// Whether the latest GNSS fix handled was withheld by the outage schedule.
    pub fn last_fix_withheld(&self) -> bool {
        self.last_fix_withheld
    }

    /// Take a [`Fused`] sample for outputs at these rates (Hz of input time; at most 64).
    pub fn with_outputs(mut self, rates_hz: &[f64]) -> Self {
        self.output_schedules = rates_hz.iter().map(|r| Schedule::new(*r)).collect();
        self
    }

    /// The sample the outputs encode, when there is a solution (`crate::daemon::output`).
    fn fused(&self) -> Option<Fused> {
        let c = self.nav.counters();
        Some(Fused {
            resets: c.resets + c.imu_gaps_realigned + c.yaw_realignments,
            satellites: self.satellites,
            gnss_age_s: self.gnss_age_s(),
            ..Fused::of_filter(self.nav.filter()?, self.nav.mode(), self.height_datum, &self.gps_clock)
        })
    }

    /// Offer a sample to the outputs due at `t_s`.
    fn offer_outputs(&mut self, t_s: f64, out: &mut impl FnMut(Output)) {
        // A solution exists exactly when the filter runs (`Navigator::solution`); asking for
        // the filter costs nothing, building the solution at every sample would.
        if self.output_schedules.is_empty() || self.nav.filter().is_none() {
            return;
        }
        let due = self.output_schedules.iter_mut().enumerate().fold(0u64, |m, (k, s)| if s.due(t_s) { m | (1 << k) } else { m });
        if due == 0 {
            return;
        }
        match self.fused() {
            Some(f) if f.is_finite() => out(Output::Fused(std::sync::Arc::new(f), due)),
            Some(_) => {
                tracing::error!(t_s, "output sample with a non-finite number withheld");
                self.non_finite_withheld += 1;
            }
            None => {}
        }
    }

    /// Withhold and score fixes on `outages`' schedule (`crate::daemon::outages`).
    pub fn with_outages(mut self, outages: LiveOutages) -> Self {
        self.outages = Some(outages);
        self
    }

    /// The inputs have ended: the live outage experiment scores what it kept and summarizes
    /// every window begun.
    pub fn finish(&mut self, mut out: impl FnMut(Output)) {
        if let Some(o) = self.outages.as_mut() {
            o.finish(|m| out(Output::Outage(m)));
        }
    }

    /// The live outage experiment's windows summarized so far, and its fixes withheld.
    pub fn outages(&self) -> Option<(&[WindowScore], u64)> {
        self.outages.as_ref().map(|o| (o.summaries(), o.withheld()))
    }

    /// The solution at the latest IMU sample for the live outage experiment: the antenna's
    /// time is the receiver's, p − v τ (as `gins replay` scores it).
    fn score_outages(&mut self, out: &mut impl FnMut(Output)) {
        let (Some(o), Some(filter)) = (self.outages.as_mut(), self.nav.filter()) else { return };
        let n = &filter.nominal().nav;
        let tau = filter.nominal().installation.gnss_time_offset_s;
        let position = gins_fusion::earth::displaced(&n.position, &(-n.v_eb_n * tau));
        let sigma_h = filter.sigma(POS.start).hypot(filter.sigma(POS.start + 1));
        let sample = SolutionSample { t_s: n.t_s, position, q_nb: n.q_nb, sigma_horizontal_m: sigma_h };
        o.push_solution(sample, self.nav.mode() == Mode::Navigating, |m| out(Output::Outage(m)));
    }

    fn refuse(&mut self, reason: &str) {
        match self.refused.get_mut(reason) {
            Some(n) => *n += 1,
            None => {
                self.refused.insert(reason.to_string(), 1);
            }
        }
    }

    /// Feed one input; what is to be published goes to `out`.
    pub fn handle(&mut self, input: &Input, mut out: impl FnMut(Output)) {
        match input {
            Input::Imu(s) => {
                if let Err(e) = self.nav.push_imu(s) {
                    match e {
                        // Never expected of a sample within the sensor's range: worth a line.
                        InputError::WouldDiverge { .. } => tracing::warn!(error = %e, "IMU sample taken back"),
                        _ => tracing::debug!(error = %e, "IMU sample refused"),
                    }
                    self.refuse(imu_reason(&e));
                } else {
                    if self.first_t_s.is_none() {
                        self.first_t_s = Some(s.t_s);
                        if let Some(o) = self.outages.as_mut() {
                            o.start(s.t_s);
                        }
                    }
                    self.last_t_s = Some(s.t_s);
                    self.score_outages(&mut out);
                    self.offer_outputs(s.t_s, &mut out);
                }
                if !self.white_noise_logged {
                    if let Some(w) = self.white_noise() {
                        self.white_noise_logged = true;
                        tracing::info!(arw_deg_per_sqrt_h = ?w.arw_deg_per_sqrt_h, vrw_m_per_s_per_sqrt_h = ?w.vrw_m_per_s_per_sqrt_h, "filter started; white noise in use (body x, y, z)");
                    }
                }
                // ZUPT and NHC records are not published; drain them so they do not pile up.
                self.nav.drain_diagnostics().for_each(drop);
                // Before a solution only the mode changes: once a second is enough.
                let period = if self.nav.solution().is_some() { self.state_period_s } else { self.state_period_s.max(NO_SOLUTION_PERIOD_S) };
                if s.t_s - self.last_state_t_s >= period - 1e-9 {
                    let state = self.state_message();
                    if state.is_finite() {
                        self.last_state_t_s = s.t_s;
                        out(Output::State(self.take_state()));
                    } else {
                        tracing::error!(t_s = s.t_s, "state with a non-finite number withheld");
                        self.non_finite_withheld += 1;
                    }
                }
            }
            Input::Gnss(f) => {
                self.height_datum = f.height_datum;
                self.gps_clock.observe(f);
                if f.satellites.is_some() {
                    self.satellites = f.satellites;
                }
                self.last_fix_withheld = false;
                if let Some(o) = self.outages.as_mut() {
                    let reference = gins_fusion::nav::aid::gnss::check_quality(f, &self.gnss_quality).is_ok();
                    if o.withholds(f, reference) {
                        self.last_fix_withheld = true;
                        self.refuse("gnss withheld (outage schedule)");
                        return;
                    }
                }
                self.nav.push_gnss(f);
                let rescales = self.nav.counters().white_noise_rescaled;
                if rescales != self.rescales_logged {
                    self.rescales_logged = rescales;
                    if let Some(w) = self.white_noise() {
                        tracing::warn!(arw_deg_per_sqrt_h = ?w.arw_deg_per_sqrt_h, vrw_m_per_s_per_sqrt_h = ?w.vrw_m_per_s_per_sqrt_h, "the outage forecasts rescaled the white noise (body x, y, z): the filter's σ did not match its own predictions without GNSS");
                    }
                }
                let records: Vec<_> = self.nav.drain_diagnostics().filter(|d| matches!(d.kind, MeasurementKind::GnssPosition | MeasurementKind::GnssVelocity)).collect();
                for d in records {
                    match d.outcome {
                        Outcome::Rejected(r) => self.refuse(&format!("gnss {}", r.name())),
                        Outcome::Fused | Outcome::Reset if d.kind == MeasurementKind::GnssPosition => {
                            self.last_gnss_fused_t_s = Some(self.last_gnss_fused_t_s.map_or(d.t_s, |t| t.max(d.t_s)));
                        }
                        _ => {}
                    }
                    if self.innovations {
                        out(Output::Innovation(Innovation::from_diagnostic(&d)));
                    }
                }
            }
        }
    }

    /// The current solution, once aligned.
    pub fn state(&self) -> Option<State> {
        self.nav.solution().map(|s| State::from_solution(self.seq, &s, self.gnss_age_s(), self.height_datum))
    }

    /// The current state message: the solution, or the mode before one.
    pub fn state_message(&self) -> StateMessage {
        match self.state() {
            Some(s) => StateMessage::Solution(s),
            None => StateMessage::NoSolution(NoSolution { schema: STATE_SCHEMA.into(), seq: self.seq, t_s: self.last_t_s, publish_unix_s: unix_now_s(), mode: self.nav.mode(), has_solution: false }),
        }
    }

    /// The current state message, taking its sequence number.
    pub fn take_state(&mut self) -> StateMessage {
        let m = self.state_message();
        self.seq += 1;
        m
    }

    /// How the fixes' clock compares with the IMU's.
    pub fn clock(&self) -> gins_fusion::nav::ClockCheck {
        self.nav.clock()
    }

    /// States withheld for a non-finite number.
    pub fn non_finite_withheld(&self) -> u64 {
        self.non_finite_withheld
    }

    /// Input time since the last fused GNSS position (s).
    pub fn gnss_age_s(&self) -> Option<f64> {
        Some(self.last_t_s? - self.last_gnss_fused_t_s?)
    }

    /// Input time covered so far (s).
    pub fn elapsed_s(&self) -> f64 {
        match (self.first_t_s, self.last_t_s) {
            (Some(a), Some(b)) => b - a,
            _ => 0.0,
        }
    }

    /// Time of the latest sample processed.
    pub fn last_t_s(&self) -> Option<f64> {
        self.last_t_s
    }

    /// The white noise the filter runs with, once it has started.
    pub fn white_noise(&self) -> Option<crate::daemon::messages::WhiteNoise> {
        self.nav.filter().map(|f| crate::daemon::messages::WhiteNoise::of(f.noise()))
    }

    /// The installation as the filter estimates it, once it has started.
    pub fn installation(&self) -> Option<gins_fusion::nav::installation::InstallationEstimate> {
        self.nav.filter().map(gins_fusion::nav::installation::InstallationEstimate::of)
    }

    /// The outage forecasts' last observed/predicted variance ([`Navigator::forecast_variance_ratio`]).
    pub fn forecast_variance_ratio(&self) -> Option<f64> {
        self.nav.forecast_variance_ratio()
    }

    /// The navigator's mode.
    pub fn mode(&self) -> Mode {
        self.nav.mode()
    }

    /// The navigator's counters.
    pub fn counters(&self) -> NavCounters {
        self.nav.counters()
    }

    /// Refusals inside the navigator, by reason.
    pub fn refused(&self) -> &BTreeMap<String, u64> {
        &self.refused
    }

    /// State messages produced so far (with a solution or without).
    pub fn states(&self) -> u64 {
        self.seq
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gins_fusion::imu::ImuSample;
    use gins_fusion::Vec3;

    /// Outputs get nothing while there is no solution (waiting, levelling at rest without a
    /// position), and samples at their own rate once there is one.
    #[test]
    fn outputs_get_nothing_without_a_solution_and_their_rate_with_one() {
        let text = "name = \"t\"\n[navigator]\nsensor = \"adis16465\"\nvehicle = \"ground\"\nstatic_s = 5.0\nheading = { source = \"fixed\", yaw_deg = 0.0, sigma_deg = 2.0 }\n[[source]]\nkind = \"zenoh\"\n";
        let daemon = crate::daemon::config::DaemonConfig::parse(text, &crate::config::Origin::Embedded("test")).unwrap();
        let config = crate::daemon::navigator_config(&daemon, &crate::config::load_catalog(None).unwrap()).unwrap();
        let mut solver = Solver::new(config, 10.0, false).with_outputs(&[5.0]);
        let p = gins_fusion::earth::Geodetic::from_deg(47.4, 8.5, 430.0);
        let g = gins_fusion::earth::gravity_down_m_per_s2(p.lat_rad.sin(), p.h_m);
        let mut fused = Vec::new();
        let mut solution_from = None;
        for k in 1..=6000 {
            let t = f64::from(k) * 0.01;
            let imu = ImuSample::from_rates(t, 0.01, Vec3::zeros(), Vec3::new(0.0, 0.0, -g));
            solver.handle(&Input::Imu(imu), |o| if let Output::Fused(f, due) = o { fused.push((f.t_s, due)) });
            if k > 1000 && k % 20 == 0 {
                // A fix at rest from 10 s on: the levelling can take its position.
                let fix = gins_fusion::gnss_fix::GnssFix {
                    t_s: t,
                    position: p,
                    sigma_pos_n_m: Vec3::new(0.5, 0.5, 1.0),
                    velocity: Some(gins_fusion::gnss_fix::Velocity { v_eb_n_m_per_s: Vec3::zeros(), sigma_n_m_per_s: Vec3::repeat(0.1), has_down: true }),
                    ..gins_fusion::gnss_fix::GnssFix::example()
                };
                solver.handle(&Input::Gnss(fix), |_| {});
            }
            if solution_from.is_none() && solver.state().is_some() {
                solution_from = Some(t);
            }
        }
        let from = solution_from.expect("a solution within 60 s");
        assert!(fused.iter().all(|(t, due)| *t >= from - 1e-9 && *due == 1), "nothing before the first solution at {from} s");
        let span = fused.last().unwrap().0 - fused[0].0;
        assert!((((fused.len() - 1) as f64 / span) - 5.0).abs() < 1e-6, "{} samples in {span} s", fused.len());
    }
}
