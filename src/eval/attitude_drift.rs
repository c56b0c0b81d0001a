//! How far the recorded IMU's attitude drifts on its own: a free strapdown started from the
//! GNSS-aided solution every `stretch_s` seconds, run on the same samples (corrected with the
//! aided solution's sensor-error estimates at its start), and compared with the aided attitude
//! at the stretch's end. The RMS of those differences over the whole recording measures what
//! the IMU data themselves are worth — their noise, their timing — independent of the outage
//! windows and their scoring: the criterion by which a way of reading the data (e.g.
//! [`crate::input::imu_csv::ImuClock`]) is chosen.
//!
//! The aided attitude is not truth: its own error (a few tenths of a degree in roll and pitch
//! on the drive while RTK is fused) is in every difference, the same for any way of reading.

use crate::eval::dataset::Dataset;
use crate::input::recording::Event;
use gins_fusion::attitude::Euler;
use gins_fusion::eskf::state::Nominal;
use gins_fusion::nav::{Mode, Navigator, NavigatorConfig};
use gins_fusion::strapdown::{Strapdown, StrapdownConfig};
use gins_fusion::Vec3;

/// The drift over the stretches of one recording.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct AttitudeDrift {
    /// Length of each stretch (s).
    pub stretch_s: f64,
    /// Stretches compared.
    pub stretches: usize,
    /// RMS over the stretches of the free run's roll, pitch and yaw minus the aided ones at
    /// the stretch's end (°).
    pub rms_roll_deg: f64,
    /// See [`Self::rms_roll_deg`].
    pub rms_pitch_deg: f64,
    /// See [`Self::rms_roll_deg`].
    pub rms_yaw_deg: f64,
}

/// An angle difference wrapped into (−180°, 180°].
fn wrapped_deg(a_rad: f64, b_rad: f64) -> f64 {
    let d = (a_rad - b_rad).to_degrees();
    d - 360.0 * ((d + 180.0) / 360.0).floor()
}

/// Run the recording through the navigator `nav` (all fixes fused) and a free strapdown
/// restarted from it every `stretch_s` seconds while it navigates (module docs).
pub fn measure(d: &Dataset, nav: NavigatorConfig, stretch_s: f64) -> anyhow::Result<AttitudeDrift> {
    anyhow::ensure!(stretch_s.is_finite() && stretch_s > 0.0, "the stretch must be a positive number of seconds, not {stretch_s}");
    let mut navigator = Navigator::new(nav);
    let mut free: Option<(Nominal, Strapdown)> = None;
    let (mut sum_sq, mut stretches) = (Vec3::zeros(), 0usize);
    for event in d.recording()? {
        let sample = match event? {
            Event::Gnss(f) => {
                navigator.push_gnss(&f);
                continue;
            }
            Event::TrailingGnss(_) => continue,
            // A refused row is the reader's to report (gins replay counts them); here it only
            // ends the stretch, which would otherwise integrate across it.
            Event::ImuRefused(_) => {
                free = None;
                continue;
            }
            Event::Imu(sample) => sample,
        };
        if navigator.push_imu(&sample).is_err() {
            free = None;
            continue;
        }
        navigator.drain_diagnostics().for_each(drop);
        let aided = match navigator.filter() {
            Some(f) if navigator.mode() == Mode::Navigating => *f.nominal(),
            _ => {
                free = None;
                continue;
            }
        };
        let Some((start, strapdown)) = &mut free else {
            free = Some((aided, Strapdown::new(aided.nav, StrapdownConfig::default())));
            continue;
        };
        if strapdown.step(&start.correct(&sample)).is_err() {
            free = None;
            continue;
        }
        if aided.nav.t_s - start.nav.t_s >= stretch_s {
            let (a, f) = (Euler::from_q_nb(&aided.nav.q_nb), Euler::from_q_nb(&strapdown.state().q_nb));
            let e = Vec3::new(wrapped_deg(f.roll_rad, a.roll_rad), wrapped_deg(f.pitch_rad, a.pitch_rad), wrapped_deg(f.yaw_rad, a.yaw_rad));
            sum_sq += e.component_mul(&e);
            stretches += 1;
            free = Some((aided, Strapdown::new(aided.nav, StrapdownConfig::default())));
        }
    }
    anyhow::ensure!(stretches > 0, "{}: no {stretch_s} s stretch while navigating", d.imu.display());
    let rms = (sum_sq / stretches as f64).map(f64::sqrt);
    Ok(AttitudeDrift { stretch_s, stretches, rms_roll_deg: rms.x, rms_pitch_deg: rms.y, rms_yaw_deg: rms.z })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn differences_wrap_into_half_a_turn() {
        assert!((wrapped_deg(179f64.to_radians(), (-179f64).to_radians()) - -2.0).abs() < 1e-9);
        assert!((wrapped_deg(0.5f64.to_radians(), 0.2f64.to_radians()) - 0.3).abs() < 1e-9);
        assert!((wrapped_deg((-170f64).to_radians(), 170f64.to_radians()) - 20.0).abs() < 1e-9);
    }
}
