//! GNSS aiding: when a fix is fused (its quality and order checked, its time checked against
//! the IMU's — too far behind or ahead refused, a run of those a clock mismatch —, before
//! alignment handed to it), and the fusion itself — position with lever arm and the v·Δt of its
//! time of validity, velocity when configured — with the controlled reset to the fix when
//! the gate's refusals say the filter, not the fixes, is wrong. One diagnostic record per
//! update attempt.
//!
//! **When to reset.** A gate refusal means the fix and the filter disagree; which of them is
//! wrong, one fix cannot say. Three consecutive refused fixes can. An outlier is an event of
//! its own epoch, and outliers do not line up with each other; a filter that has drifted
//! beyond its σ (after an outage, or with too small a process noise) is off by an error that
//! over a second changes almost linearly, by its velocity error. So when the innovations of
//! three consecutive refused fixes lie on a line — a weighted least-squares line per axis
//! (weights 1/R), its residuals' chi-square (3 dof: 9 numbers, 6 fitted) inside the gate's
//! quantile — position is reset to the fix at once and counted as
//! `resets_on_agreeing_fixes`; the filter's own P is not in the test, since it is what the
//! refusals put in doubt. Without a fused velocity, the line's slope b is the velocity error
//! (y = z − ẑ grows at v_true − v̂), so the nominal velocity takes it, with the slope's
//! variance (or the filter's own, if larger). Refusals that never line up (a receiver
//! jumping about) reset only after `reset_after_s`, as before. Three, not two: a line through
//! two points always fits, and two outliers a fix apart would then be believed.

use crate::earth::displaced;
use crate::eskf::control::{Diagnostic, Outcome, RejectReason};
use crate::eskf::measurement::{GnssPosition, GnssVelocity, Linearized, MeasurementKind};
use crate::eskf::state::{POS, VEL};
use crate::gnss_fix::{FixType, GnssFix};
use crate::nav::aid::{diagnostic, AidStatus};
use crate::nav::Navigator;
use crate::Vec3;

/// Configuration of GNSS fusion.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GnssControlConfig {
    /// Worst fix type fused.
    pub min_fix: FixType,
    /// Fewest satellites fused (fixes that do not report a count pass).
    pub min_satellites: u8,
    /// Largest reported horizontal σ fused (m).
    pub max_sigma_horizontal_m: f64,
    /// Gate: fuse when the NIS is below the chi-square quantile of this probability; 1 turns
    /// the gate off (every fix that passes the quality checks is fused).
    pub gate_probability: f64,
    /// After this long with every position fix gated out, reset position and velocity to GNSS (s).
    pub reset_after_s: f64,
    /// Fuse the fix's velocity too, when it has one.
    pub fuse_velocity: bool,
    /// Multiplies the fix's σ (receivers' figures are often optimistic; 1 = as reported).
    pub sigma_scale: f64,
    /// Oldest fix (time of validity behind the newest IMU sample) fused by rewinding (s).
    pub max_delay_s: f64,
    /// Newest fix (time of validity ahead of the newest IMU sample) fused (s): a fix may lead
    /// the IMU stream by the queueing between two sources, not by more.
    pub max_ahead_s: f64,
}

impl Default for GnssControlConfig {
    fn default() -> Self {
        Self {
            min_fix: FixType::Fix3d,
            min_satellites: 4,
            max_sigma_horizontal_m: 50.0,
            gate_probability: 0.9999,
            reset_after_s: 10.0,
            fuse_velocity: true,
            sigma_scale: 1.0,
            max_delay_s: 0.5,
            max_ahead_s: 0.25,
        }
    }
}

/// Quality checks, in the order they are reported.
pub fn check_quality(fix: &GnssFix, config: &GnssControlConfig) -> Result<(), RejectReason> {
    fix.validate().map_err(|_| RejectReason::Invalid)?;
    if fix.fix < config.min_fix {
        return Err(RejectReason::FixType);
    }
    if fix.satellites.is_some_and(|n| n < config.min_satellites) {
        return Err(RejectReason::Satellites);
    }
    if fix.sigma_horizontal_m() > config.max_sigma_horizontal_m {
        return Err(RejectReason::ReportedAccuracy);
    }
    Ok(())
}


/// GNSS's own record (in the navigator's rewound state): the last fix taken, the last fused,
/// the run of gate refusals since, and the status of the latest position update.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(in crate::nav) struct GnssAid {
    last_t_s: Option<f64>,
    last_fused_s: Option<f64>,
    gated_since_s: Option<f64>,
    /// The last two position fixes the gate refused in the current run of refusals, oldest
    /// first.
    last_gated: [Option<GatedFix>; 2],
    /// The fix type whose wander the filter models ([`crate::nav::installation`]).
    wander_of: Option<FixType>,
    status: AidStatus,
}

impl GnssAid {
    /// The time of the last fix fused (or that started the filter).
    pub(in crate::nav) fn last_fused_s(&self) -> Option<f64> {
        self.last_fused_s
    }

    /// A fix taken by the alignment (its position, or the start of the filter when `started`).
    pub(in crate::nav) fn taken_by_alignment(&mut self, t_s: f64, started: bool) {
        self.last_t_s = Some(t_s);
        if started {
            self.last_fused_s = Some(t_s);
        }
    }

    /// The latest position update's status.
    pub(in crate::nav) fn status(&self) -> AidStatus {
        self.status
    }

    /// `filter`'s position was just taken from a fix of type `fix` (`None`: from the
    /// configuration) of σ `sigma_n_m` (scaled) at velocity `v_n`: its error is the fix's white
    /// noise and wander, and the time tag's ([`crate::eskf::ErrorStateFilter::position_taken_from_fix`]).
    pub(in crate::nav) fn position_taken(&mut self, filter: &mut crate::eskf::ErrorStateFilter, config: &crate::nav::NavigatorConfig, fix: Option<FixType>, sigma_n_m: &Vec3, v_n: &Vec3) {
        self.wander_of = fix;
        let Some(fix) = fix else { return };
        let model = config.installation.gnss_error(fix);
        let wander = model.wander_sigma_n_m(sigma_n_m);
        filter.position_taken_from_fix(v_n, &crate::nav::installation::white_sigma_n_m(sigma_n_m, &wander), &wander, model.correlation_s);
    }
}

/// A position fix the gate refused: what the next refusals are compared with (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
struct GatedFix {
    t_s: f64,
    /// Its innovation (m, NED).
    innovation: Vec3,
    /// Its noise variance per axis (m², NED; σ scaled as fused).
    r_diag: Vec3,
}

/// The line through three refused fixes' innovations, if they lie on one (module docs): the
/// slope per axis (m/s, NED; the velocity error v_true − v̂) and its variance ((m/s)²).
fn line_through(run: &[GatedFix; 3], gate: f64) -> Option<(Vec3, Vec3)> {
    let (mut slope, mut slope_var, mut chi2) = (Vec3::zeros(), Vec3::zeros(), 0.0);
    for axis in 0..3 {
        // Weighted least squares y = a + b τ, w = 1/R, about the weighted mean time and value
        // (any textbook; e.g. Press et al., Numerical Recipes §15.2).
        let w = run.map(|g| 1.0 / g.r_diag[axis]);
        let sw: f64 = w.iter().sum();
        let t_mean = run.iter().zip(&w).map(|(g, w)| w * g.t_s).sum::<f64>() / sw;
        let y_mean = run.iter().zip(&w).map(|(g, w)| w * g.innovation[axis]).sum::<f64>() / sw;
        let (tau, y) = (run.map(|g| g.t_s - t_mean), run.map(|g| g.innovation[axis] - y_mean));
        let stt: f64 = (0..3).map(|k| w[k] * tau[k] * tau[k]).sum();
        if !stt.is_finite() || stt <= 0.0 {
            return None;
        }
        let b = (0..3).map(|k| w[k] * tau[k] * y[k]).sum::<f64>() / stt;
        chi2 += (0..3).map(|k| w[k] * (y[k] - b * tau[k]).powi(2)).sum::<f64>();
        slope[axis] = b;
        slope_var[axis] = 1.0 / stt;
    }
    (chi2 <= gate).then_some((slope, slope_var))
}

impl Navigator {
    /// Feed one GNSS fix (in arrival order). Its diagnostics (position and, when fused,
    /// velocity) are appended to the queue [`Self::drain_diagnostics`] returns.
    pub fn push_gnss(&mut self, fix: &GnssFix) {
        let before = self.diagnostics.len();
        self.gnss(fix);
        if self.core.phase.filter().is_some_and(|f| !f.is_healthy()) {
            // Taken back whole: the fix's history entry, or the filter it started.
            if !self.undo_fix(fix.t_s) {
                self.drop_filter(crate::nav::Dropped::Diverging);
            }
            self.diagnostics.truncate(before);
            self.counters.diverging_refused += 1;
            self.reject(fix.t_s, RejectReason::WouldDiverge);
        }
        let (mut fused, mut reset) = (false, false);
        for d in &self.diagnostics[before..] {
            if d.kind == MeasurementKind::GnssPosition {
                match d.outcome {
                    Outcome::Fused => self.counters.gnss_fused += 1,
                    Outcome::Rejected(_) => self.counters.gnss_rejected += 1,
                    Outcome::Reset => self.counters.resets += 1,
                }
                (fused, reset) = (fused || d.outcome == Outcome::Fused, reset || d.outcome == Outcome::Reset);
            }
        }
        if fused {
            self.forecast_fix(fix);
        } else if reset {
            // A reset breaks the forecast's link with the state it started from.
            self.drop_forecast();
        }
    }

    pub(in crate::nav) fn reject(&mut self, t_s: f64, reason: RejectReason) {
        self.diagnostics.push(Diagnostic::rejected_early(t_s, MeasurementKind::GnssPosition, reason));
    }

    fn gnss(&mut self, fix: &GnssFix) {
        if let Err(reason) = check_quality(fix, &self.config.gnss) {
            return self.reject(fix.t_s, reason);
        }
        if self.core.gnss.last_t_s.is_some_and(|t| fix.t_s <= t) {
            return self.reject(fix.t_s, RejectReason::OutOfOrder);
        }
        if let Some(now) = self.core.imu.last_t_s {
            let lead_s = fix.t_s - now;
            self.clock.gnss_minus_imu_s = Some(lead_s);
            let refused = if lead_s > self.config.gnss.max_ahead_s {
                Some(RejectReason::AheadOfImu)
            } else if -lead_s > self.config.gnss.max_delay_s {
                Some(RejectReason::TooOld)
            } else {
                None
            };
            if let Some(reason) = refused {
                self.clock.refused_in_a_row += 1;
                return self.reject(fix.t_s, reason);
            }
            self.clock.refused_in_a_row = 0;
        }
        if self.core.phase.filter().is_none() {
            return self.align_with_fix(fix);
        }
        self.fuse_in_order(fix);
        self.realign_unsure_yaw(fix);
    }

    /// Fuse a fix that passed the quality checks into the current state (at or just after its
    /// time of validity).
    pub(in crate::nav) fn fuse_gnss(&mut self, fix: &GnssFix) {
        let config = self.config;
        let core = &mut self.core;
        core.gnss.last_t_s = Some(fix.t_s);
        let filter = core.phase.filter_mut().expect("checked by the caller");
        if core.gnss.wander_of != Some(fix.fix) {
            let model = config.installation.gnss_error(fix.fix);
            filter.set_gnss_wander(model.wander_sigma_n_m(&(fix.sigma_pos_n_m * config.gnss.sigma_scale)), model.correlation_s);
            core.gnss.wander_of = Some(fix.fix);
        }
        let scale = config.gnss.sigma_scale;
        let dt = fix.t_s - filter.nominal().nav.t_s;
        let pos = position_measurement(&config, filter, fix);
        let gate = self.gates[3];
        let stats = filter.update(&pos, Some(gate));
        let mut record = diagnostic(fix.t_s, &pos, stats.as_ref(), gate);
        core.gnss.status.record(&record);
        match stats {
            Some(s) if s.applied => {
                core.gnss.gated_since_s = None;
                core.gnss.last_gated = [None; 2];
                core.gnss.last_fused_s = Some(fix.t_s);
            }
            Some(_) => {
                let since = *core.gnss.gated_since_s.get_or_insert(fix.t_s);
                let gated = GatedFix { t_s: fix.t_s, innovation: pos.innovation, r_diag: pos.r.diagonal() };
                let run = &mut core.gnss.last_gated;
                let line = match *run {
                    [Some(a), Some(b)] => line_through(&[a, b, gated], gate),
                    _ => None,
                };
                *run = [run[1], Some(gated)];
                if line.is_some() || fix.t_s - since >= config.gnss.reset_after_s {
                    // Controlled reset: position (and velocity) to the fixes, correlations dropped.
                    let mut nominal = *filter.nominal();
                    let lever_n = nominal.nav.q_nb.transform_vector(&config.lever_arm_b_m);
                    let fused_velocity = fix.velocity.filter(|_| config.gnss.fuse_velocity);
                    let mut resets = Vec::new();
                    if let Some(vel) = fused_velocity {
                        nominal.nav.v_eb_n = vel.v_eb_n_m_per_s;
                        for i in 0..3 {
                            resets.push((VEL.start + i, (vel.sigma_n_m_per_s[i] * scale).powi(2).max(1e-4)));
                        }
                    } else if let Some((slope, slope_var)) = line {
                        // The line's slope is the velocity error (module docs).
                        nominal.nav.v_eb_n += slope;
                        for i in 0..3 {
                            resets.push((VEL.start + i, slope_var[i].max(filter.covariance()[(VEL.start + i, VEL.start + i)])));
                        }
                    }
                    // The position is the fix's (its wander restarts at zero: `position_taken`).
                    let (v, tau) = (nominal.nav.v_eb_n, nominal.installation.gnss_time_offset_s);
                    nominal.nav.position = displaced(&fix.position, &(-lever_n - v * dt + v * tau));
                    for i in 0..3 {
                        resets.push((POS.start + i, (fix.sigma_pos_n_m[i] * scale).powi(2)));
                    }
                    filter.reset(nominal, &resets);
                    core.gnss.position_taken(filter, &config, Some(fix.fix), &(fix.sigma_pos_n_m * scale), &v);
                    core.gnss.gated_since_s = None;
                    core.gnss.last_gated = [None; 2];
                    core.gnss.last_fused_s = Some(fix.t_s);
                    record.outcome = Outcome::Reset;
                    if line.is_some() {
                        self.counters.resets_on_agreeing_fixes += 1;
                    }
                }
            }
            None => {}
        }
        self.diagnostics.push(record);
        let fused = matches!(record.outcome, Outcome::Fused);
        if !(fused && config.gnss.fuse_velocity) {
            return;
        }
        let Some(v) = fix.velocity else { return };
        let model = GnssVelocity { v_n_m_per_s: v.v_eb_n_m_per_s, sigma_n_m_per_s: v.sigma_n_m_per_s * scale, lever_b_m: config.lever_arm_b_m };
        let (omega, a_n) = (filter.omega_ib_b(), filter.acceleration_n());
        if v.has_down {
            let m = model.linearize(filter.nominal(), &omega, &a_n);
            let gate = self.gates[3];
            let s = filter.update(&m, Some(gate));
            self.diagnostics.push(diagnostic(fix.t_s, &m, s.as_ref(), gate));
        } else {
            let m = model.linearize_horizontal(filter.nominal(), &omega, &a_n);
            let gate = self.gates[2];
            let s = filter.update(&m, Some(gate));
            self.diagnostics.push(diagnostic(fix.t_s, &m, s.as_ref(), gate));
        }
    }
}

/// A fix's position as the filter fuses it: at the antenna, with the white part of the
/// receiver's σ (scaled; [`crate::nav::installation::white_sigma_n_m`]), and the
/// prediction moved by v·Δt to the fix's time (the state is at most one IMU interval, or a
/// forecast's own time, away from it).
pub(in crate::nav) fn position_measurement(config: &crate::nav::NavigatorConfig, filter: &crate::eskf::ErrorStateFilter, fix: &GnssFix) -> Linearized<3> {
    let nominal = filter.nominal();
    let dt = fix.t_s - nominal.nav.t_s;
    let white = crate::nav::installation::white_sigma_n_m(&(fix.sigma_pos_n_m * config.gnss.sigma_scale), &filter.noise().gnss_wander_sigma_n_m);
    let mut pos = GnssPosition { position: fix.position, sigma_n_m: white, lever_b_m: config.lever_arm_b_m, accel_n_m_per_s2: filter.acceleration_n() }.linearize(nominal);
    pos.innovation -= nominal.nav.v_eb_n * dt;
    for i in 0..3 {
        pos.h[(i, VEL.start + i)] += dt;
    }
    pos
}
