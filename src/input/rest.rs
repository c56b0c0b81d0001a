//! The white noise a recording's rest period shows: the vibration the installed IMU really sees
//! (an engine running puts it far above the datasheet, and far from equal on the three axes),
//! measured once per recording for the process noise of a dataset or of the daemon's replay.

use crate::input::imu_csv::ImuCsvError;
use crate::input::mounting::Mounting;
use gins_fusion::imu::ImuSample;
use gins_fusion::Vec3;

/// White noise of the rest period per body axis: (ARW rad/√s, VRW m/s/√s), the standard
/// deviations of each axis's rate and specific force over the first `static_s` seconds, times
/// √dt. Rows the reader refused are passed over.
pub fn white_noise(rows: impl IntoIterator<Item = Result<ImuSample, ImuCsvError>>, mounting: &Mounting, static_s: f64) -> anyhow::Result<(Vec3, Vec3)> {
    let (mut n, mut sum_w, mut sum_w2, mut sum_f, mut sum_f2, mut sum_dt) = (0usize, Vec3::zeros(), Vec3::zeros(), Vec3::zeros(), Vec3::zeros(), 0.0);
    let mut start = None;
    for row in rows {
        let Ok(raw) = row else { continue };
        let s = mounting.apply(&raw);
        let t0 = *start.get_or_insert(s.t_s);
        if s.t_s - t0 > static_s {
            break;
        }
        let (w, f) = (s.dtheta_b_rad / s.dt_s, s.dv_b_m_per_s / s.dt_s);
        sum_w += w;
        sum_w2 += w.component_mul(&w);
        sum_f += f;
        sum_f2 += f.component_mul(&f);
        sum_dt += s.dt_s;
        n += 1;
    }
    anyhow::ensure!(n > 10, "too few samples in the first {static_s} s to measure the rest noise");
    let k = n as f64;
    let std = |sum: Vec3, sum2: Vec3| (sum2 / k - (sum / k).component_mul(&(sum / k))).map(|v| v.max(0.0).sqrt());
    let dt = sum_dt / k;
    Ok((std(sum_w, sum_w2) * dt.sqrt(), std(sum_f, sum_f2) * dt.sqrt()))
}
