//! Yaw aiding from the GNSS velocity: the yaw of a vehicle whose heading source gives none,
//! and of a filter whose yaw has grown unsure. Two estimators, each the yaw aid's own:
//!
//! - the bank of yaw EKFs combined by a Gaussian sum ([`crate::nav::yaw_gsf`]), which finds
//!   the yaw in any manoeuvre, whichever way the vehicle points;
//! - the velocity-matching window ([`crate::nav::in_motion`]), which finds the whole attitude
//!   over a second of fixes, with the heading source's or the bank's yaw as its prior.
//!
//! Before the filter starts they give the in-motion alignment its attitude
//! ([`crate::nav::alignment`]); after it, while the filter's yaw σ exceeds the small-angle
//! regime of the error state, the window's yaw is fused as a measurement of the filter's
//! ([`Navigator::realign_unsure_yaw`]). Neither is rewound: nothing is, before the filter
//! exists, and after its start they run only on fixes the filter fused.

use crate::attitude::Euler;
use crate::earth::LocalEarth;
use crate::eskf::dense::Square;
use crate::eskf::state::{ATT, N};
use crate::gnss_fix::GnssFix;
use crate::imu::ImuSample;
use crate::nav::aid::{diagnostic, AidStatus};
use crate::nav::alignment::HeadingSource;
use crate::nav::in_motion::{self, attitude_from_window, window_jacobian, window_own_covariance, InMotionAttitude, MotionWindow};
use crate::nav::yaw_gsf::YawGsf;
use crate::nav::Navigator;
use crate::Mat3;

/// The yaw aid's own state: the open velocity-matching window and the bank of yaw EKFs, each
/// while it is needed, and the status of the latest yaw measurement fused.
#[derive(Debug, Default)]
pub(in crate::nav) struct YawAid {
    window: Option<MotionWindow>,
    bank: Option<Box<YawGsf>>,
    status: AidStatus,
}

impl YawAid {
    /// The latest yaw measurement's status.
    pub(in crate::nav) fn status(&self) -> AidStatus {
        self.status
    }

    /// Feed both estimators one IMU sample: the window the sample as `for_window` makes it
    /// (corrected with the filter's sensor errors once there is one), the bank the raw sample
    /// when `with_bank` (not while a rewind replays).
    pub(in crate::nav) fn push_imu(&mut self, raw: &ImuSample, for_window: impl FnOnce() -> ImuSample, with_bank: bool) {
        if let Some(w) = self.window.as_mut() {
            w.push(&for_window());
        }
        if let (Some(g), true) = (self.bank.as_mut(), with_bank) {
            g.push(raw);
        }
    }

    /// Close the window (its fixes started the filter).
    pub(in crate::nav) fn close_window(&mut self) {
        self.window = None;
    }
}

impl Navigator {
    /// After a fix is fused: a yaw whose σ has outgrown [`in_motion::REALIGN_ABOVE_RAD`] (the
    /// gyro bias, not known in motion, walked it away while nothing observed it: straight and
    /// steady) is found again by velocity matching, from samples corrected with the filter's
    /// sensor errors, once that halves its σ, and fused as a measurement of the filter's yaw
    /// ([`Self::window_yaw_measurement`], counted). Measured directly, the yaw is corrected
    /// linearly at any size; the corrections a large yaw error would receive through the
    /// velocity once a turn makes it observable are not linear in it, and would spread it into
    /// every correlated state. A window whose yaw prior was the Gaussian sum of yaw EKFs
    /// replaces the filter's yaw instead: the bank ran on the fixes the filter fused, so its
    /// yaw is not a measurement independent of the filter: fused, it would count them twice.
    pub(in crate::nav) fn realign_unsure_yaw(&mut self, fix: &GnssFix) {
        if self.replaying() {
            return;
        }
        let Some(f) = self.core.phase.filter() else { return };
        let sigma_yaw = f.sigma(ATT.start + 2);
        if sigma_yaw <= in_motion::REALIGN_ABOVE_RAD {
            self.yaw.window = None;
            self.yaw.bank = None;
            return;
        }
        self.feed_yaw_gsf(fix);
        let Some(a) = self.motion_window_fix(fix, self.course(fix)) else { return };
        if self.core.phase.filter().and_then(|f| self.window_against(&a, f.covariance(), sigma_yaw / 2.0)).is_none() {
            return;
        }
        if a.prior_from_manoeuvres {
            // The bank's yaw is made of the fixes the filter fused: it replaces the filter's.
            let (j, own) = (window_jacobian(&a).row(2).into_owned(), window_own_covariance(&a, &self.in_motion_noise(&a)));
            let f = self.core.phase.filter_mut().expect("checked above");
            f.replace_yaw(Euler::from_q_nb(&a.q_nb).yaw_rad, &j, own[(2, 2)]);
        } else {
            let m = self.window_yaw_measurement(&a);
            let f = self.core.phase.filter_mut().expect("checked above");
            let stats = f.update(&m, None);
            // Ungated: the window's yaw is asked for because the filter's is unsure.
            self.yaw.status.record(&diagnostic(fix.t_s, &m, stats.as_ref(), f64::INFINITY));
        }
        // The window that gave it is used up: the next opens at the next fix.
        self.yaw.window = None;
        self.counters.yaw_realignments += 1;
    }

    /// The window's yaw as a measurement of the filter's (module docs of [`crate::nav::in_motion`]
    /// for the window): y = ψ_window − ψ̂ = φ_D − J_ψ δx − n, with J_ψ the window's yaw row of
    /// ∂φ/∂δx ([`window_jacobian`]: it integrated samples corrected with the filter's sensor
    /// errors) and n its own noise, R = var n ([`window_own_covariance`]). Fused, not put in
    /// place of the filter's yaw: the difference between the two is what the gyro bias did
    /// since the last yaw the filter knew, and a replacement would throw it away, leaving a gyro
    /// bias error held with a small σ. The yaw error is a rotation about n's down axis, so the
    /// measurement is linear in it at any size.
    fn window_yaw_measurement(&self, a: &InMotionAttitude) -> crate::eskf::measurement::Linearized<1> {
        let f = self.core.phase.filter().expect("a filter to realign");
        let noise = self.in_motion_noise(a);
        let mut h: nalgebra::SMatrix<f64, 1, N> = -window_jacobian(a).row(2);
        h[(0, ATT.start + 2)] += 1.0;
        let innovation = crate::attitude::wrap_angle(Euler::from_q_nb(&a.q_nb).yaw_rad - Euler::from_q_nb(&f.nominal().nav.q_nb).yaw_rad);
        crate::eskf::measurement::Linearized {
            kind: crate::eskf::MeasurementKind::Heading,
            innovation: nalgebra::SVector::<f64, 1>::new(innovation),
            h,
            r: nalgebra::SMatrix::<f64, 1, 1>::new(window_own_covariance(a, &noise)[(2, 2)]),
        }
    }

    /// A fix for the bank of yaw EKFs ([`crate::nav::yaw_gsf`]), opened at the first fix with a
    /// velocity before the filter starts when the heading source has no yaw to give on a
    /// moving vehicle (`manoeuvres`, and a gyrocompass, which needs a rest), and kept after the
    /// start while the filter's yaw σ is above 2° ([`Self::realign_unsure_yaw`] drops it then;
    /// a filter started otherwise opens none). The GNSS course is awaited where it is the
    /// source: its σ (≈ 1°) is far below the bank's when it starts (0.2 rad), and a filter
    /// started at 0.2 rad spreads its first yaw corrections into the tilt.
    /// Its gyro bias σ is the in-motion alignment's: the sensor's turn-on σ.
    pub(in crate::nav) fn feed_yaw_gsf(&mut self, fix: &GnssFix) {
        let Some(v) = fix.velocity else { return };
        if !matches!(self.config.alignment.heading, HeadingSource::Manoeuvres | HeadingSource::Gyrocompass) {
            return;
        }
        if self.yaw.bank.is_none() && self.core.phase.filter().is_some() {
            return;
        }
        let (noise, sigma_bg, lever_arm) = (self.config.noise, self.gyro_bias_sigma_in_motion(), self.config.lever_arm_b_m);
        let (sigma_v, h) = (self.matched_velocity_sigma(&v), self.fix_height(fix));
        let gsf = self.yaw.bank.get_or_insert_with(|| Box::new(YawGsf::new(&noise, sigma_bg, lever_arm)));
        let earth = LocalEarth::at(fix.position.lat_rad, fix.position.h_m);
        gsf.fix(fix.t_s, v.v_eb_n_m_per_s, sigma_v, h, &earth, fix.position);
    }

    /// The bank's yaw and σ (rad), when its σ is within `max_sigma` (rad).
    pub(in crate::nav) fn yaw_from_manoeuvres(&self, max_sigma: f64) -> Option<(f64, f64)> {
        let y = self.yaw.bank.as_ref()?.yaw()?;
        (y.sigma_rad <= max_sigma).then_some((y.yaw_rad, y.sigma_rad))
    }

    /// Feed a fix of a moving vehicle to the velocity-matching window ([`crate::nav::in_motion`]):
    /// open it, add to it, or — complete — solve it and open the next one at this fix.
    /// Returns the solved window's attitude. A fix of a vehicle not moving, or without
    /// velocity, closes the window; a velocity without its down component is matched on the
    /// horizontal alone.
    pub(in crate::nav) fn motion_window_fix(&mut self, fix: &GnssFix, course: Option<(f64, f64)>) -> Option<InMotionAttitude> {
        let Some(v) = fix.velocity.filter(|_| self.moving(fix)) else {
            self.yaw.window = None;
            return None;
        };
        let (sigma_v, h) = (self.matched_velocity_sigma(&v), self.fix_height(fix));
        let prior = match self.config.alignment.heading {
            HeadingSource::Fixed { yaw_deg, sigma_deg } if self.core.phase.filter().is_none() => Some((yaw_deg.to_radians(), sigma_deg.to_radians())),
            HeadingSource::GnssCourse { .. } => course,
            _ => None,
        };
        // Without one, the manoeuvres' yaw, once the bank knows it well enough for the window:
        // to start the filter, or to halve the σ of a yaw it has.
        let max_sigma = self.core.phase.filter().map_or(in_motion::MAX_SIGMA_RAD, |f| 0.5 * f.sigma(ATT.start + 2));
        let from_manoeuvres = prior.is_none().then(|| self.yaw_from_manoeuvres(max_sigma)).flatten();
        let mut open = MotionWindow::new(fix.t_s, v.v_eb_n_m_per_s, sigma_v, h, prior.or(from_manoeuvres), self.config.lever_arm_b_m);
        open.prior_from_manoeuvres = from_manoeuvres.is_some();
        let mut w = self.yaw.window.replace(open)?;
        w.add_fix(fix.t_s, v.v_eb_n_m_per_s, sigma_v, h);
        if !w.complete() {
            self.yaw.window = Some(w);
            return None;
        }
        w.attitude(&LocalEarth::at(fix.position.lat_rad, fix.position.h_m).g_n)
    }

    /// A solved window's attitude covariance and cross-covariance against a state of
    /// covariance `p` ([`attitude_from_window`]), when every axis's σ is within
    /// [`in_motion::MAX_SIGMA_RAD`] and the yaw's within `max_yaw` (rad); `None` when the
    /// window falls short (straight and steady without a yaw prior).
    pub(in crate::nav) fn window_against(&self, a: &InMotionAttitude, p: &Square, max_yaw: f64) -> Option<(Mat3, nalgebra::SMatrix<f64, 3, N>)> {
        let (p_att, cross) = attitude_from_window(a, &self.in_motion_noise(a), p);
        let within = (0..3).all(|i| p_att[(i, i)].sqrt() <= in_motion::MAX_SIGMA_RAD) && p_att[(2, 2)].sqrt() <= max_yaw;
        within.then_some((p_att, cross))
    }
}
