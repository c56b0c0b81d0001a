//! Side by side with KF-GINS (i2Nav-WHU's loosely coupled filter, the peer gins is measured against): a
//! dataset written out in its input formats, and its navigation result scored exactly as
//! `gins replay` scores gins ([`crate::eval::score`]), so that the two filters are compared on the
//! same inputs, the same schedule and the same scorer.
//!
//! - IMU: one line per sample as gins reads it — after the dataset's clock handling, time
//!   offset, drift and mounting — `t Δθx Δθy Δθz Δvx Δvy Δvz` (s, rad, m/s; body frame): the
//!   increment format KF-GINS reads, and `imu_layout = "increments"` reads back.
//! - GNSS: `t lat lon h σn σe σd` (s, °, °, m, m, m, m) for the fixes of the dataset's minimum
//!   quality, σ as the receiver reported them: one file with every fix, and one per outage
//!   length with the epochs in its windows withheld.
//! - Its navigation result (`KF_GINS_Navresult.nav`): `week t lat lon h vn ve vd roll pitch
//!   yaw` (s, °, °, m, m/s, °), the attitude as ZYX Euler angles of the body (FRD) in NED.
//!
//! KF-GINS itself is not part of gins (GPL-3): it is built and run beside it.

use crate::eval::dataset::Dataset;
use crate::input::recording::Event;
use crate::eval::score::{Scorer, SolutionSample, WindowScore};
use anyhow::Context;
use gins_fusion::earth::Geodetic;
use gins_fusion::nav::aid::gnss::check_quality;
use gins_gnss::outage::Window;
use std::io::{BufRead, Write};
use std::path::{Path, PathBuf};

/// What [`export`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct Exported {
    /// The IMU file and its lines.
    pub imu: (PathBuf, u64),
    /// The GNSS files: outage length (s; 0 for none) and lines.
    pub gnss: Vec<(f64, PathBuf, u64)>,
    /// IMU rows the reader refused (not written).
    pub imu_refused: u64,
}

/// Write `d` in KF-GINS's formats into `dir` (module docs): `imu.txt`, `gnss.txt` and
/// `gnss_{L}s.txt` for each group of windows.
pub fn export(d: &Dataset, groups: &[(f64, Vec<Window>)], dir: &Path) -> anyhow::Result<Exported> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let create = |name: String| -> anyhow::Result<(PathBuf, std::io::BufWriter<std::fs::File>)> {
        let path = dir.join(name);
        let file = std::fs::File::create(&path).with_context(|| format!("cannot create {}", path.display()))?;
        Ok((path, std::io::BufWriter::with_capacity(1 << 16, file)))
    };
    let (imu_path, mut imu) = create("imu.txt".into())?;
    let (mut lines, mut refused) = (0u64, 0u64);
    let mut files = vec![(0.0, create("gnss.txt".into())?, 0u64, &[][..])];
    for (l, w) in groups {
        files.push((*l, create(format!("gnss_{l}s.txt"))?, 0, w.as_slice()));
    }
    let quality = d.navigator(crate::eval::dataset::ReplayMode::General)?.gnss;
    let mut recording = d.recording()?;
    for event in recording.by_ref() {
        let f = match event? {
            Event::Imu(s) => {
                let (a, v) = (s.dtheta_b_rad, s.dv_b_m_per_s);
                writeln!(imu, "{:.6} {:.9e} {:.9e} {:.9e} {:.9e} {:.9e} {:.9e}", s.t_s, a.x, a.y, a.z, v.x, v.y, v.z)
                    .with_context(|| format!("cannot write {}", imu_path.display()))?;
                lines += 1;
                continue;
            }
            Event::ImuRefused(_) => {
                refused += 1;
                continue;
            }
            Event::Gnss(f) | Event::TrailingGnss(f) => f,
        };
        if check_quality(&f, &quality).is_err() {
            continue;
        }
        let (p, s) = (f.position, f.sigma_pos_n_m);
        for (_, (path, out), n, windows) in files.iter_mut() {
            if windows.iter().any(|w| w.contains(f.t_s)) {
                continue;
            }
            writeln!(out, "{:.3} {:.9} {:.9} {:.4} {:.4} {:.4} {:.4}", f.t_s, p.lat_rad.to_degrees(), p.lon_rad.to_degrees(), p.h_m, s.x, s.y, s.z)
                .with_context(|| format!("cannot write {}", path.display()))?;
            *n += 1;
        }
    }
    imu.flush().with_context(|| format!("cannot write {}", imu_path.display()))?;
    recording.gnss().log_refusals();
    let mut gnss = Vec::new();
    for (l, (path, mut out), n, _) in files {
        out.flush().with_context(|| format!("cannot write {}", path.display()))?;
        gnss.push((l, path, n));
    }
    Ok(Exported { imu: (imu_path, lines), gnss, imu_refused: refused })
}

/// A line of a KF-GINS navigation result that cannot be read.
#[derive(Debug, thiserror::Error)]
pub enum NavResultError {
    /// The file cannot be read.
    #[error("{path}: cannot read")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// A line is not 11 finite numbers.
    #[error("{path}:{line}: expected 11 numbers (week t lat lon h vn ve vd roll pitch yaw), got {got:?}")]
    Malformed {
        /// The file.
        path: PathBuf,
        /// Line number (1-based).
        line: usize,
        /// The line.
        got: String,
    },
    /// Time does not increase.
    #[error("{path}:{line}: time {t_s} s does not follow {previous_s} s")]
    TimeBackwards {
        /// The file.
        path: PathBuf,
        /// Line number (1-based).
        line: usize,
        /// Its time.
        t_s: f64,
        /// The line before's.
        previous_s: f64,
    },
}

/// The solution sample of one navigation-result line (module docs), or `None` for a line that
/// is not 11 finite numbers.
fn nav_sample(line: &str) -> Option<SolutionSample> {
    let v: Vec<f64> = line.split_whitespace().map(str::parse).collect::<Result<_, _>>().ok()?;
    if v.len() != 11 || v.iter().any(|x| !x.is_finite()) {
        return None;
    }
    let position = Geodetic { lat_rad: v[2].to_radians(), lon_rad: v[3].to_radians(), h_m: v[4] };
    // ZYX Euler angles: C_nb = Rz(yaw) Ry(pitch) Rx(roll), nalgebra's convention too.
    let q_nb = gins_fusion::Quat::from_euler_angles(v[8].to_radians(), v[9].to_radians(), v[10].to_radians());
    Some(SolutionSample { t_s: v[1], position, q_nb, sigma_horizontal_m: f64::NAN })
}

/// Score a KF-GINS navigation result against the dataset's reference (its RTK-fixed epochs
/// unless it names a `reference`), with `windows`
/// (the run's withheld epochs); every epoch outside them counts towards the RMS with GNSS.
/// The file is streamed. KF-GINS gives no horizontal σ here, so the window scores have none.
pub fn score_nav(d: &Dataset, windows: &[Window], nav: &Path) -> anyhow::Result<(Vec<WindowScore>, f64)> {
    let io = |source| NavResultError::Io { path: nav.to_path_buf(), source };
    let file = std::fs::File::open(nav).map_err(io)?;
    let mut scorer = Scorer::new(windows, gins_fusion::Vec3::from(d.lever_arm_b_m));
    let mut reference = d.reference_stream()?;
    let mut previous_s = f64::NEG_INFINITY;
    for (k, line) in std::io::BufReader::new(file).lines().enumerate() {
        let line = line.map_err(io)?;
        if line.trim().is_empty() {
            continue;
        }
        let s = nav_sample(&line).ok_or_else(|| NavResultError::Malformed { path: nav.to_path_buf(), line: k + 1, got: line.clone() })?;
        if s.t_s <= previous_s {
            return Err(NavResultError::TimeBackwards { path: nav.to_path_buf(), line: k + 1, t_s: s.t_s, previous_s }.into());
        }
        previous_s = s.t_s;
        // The reference epochs before this sample, as the recording's merge orders them
        // ([`crate::input::recording`]); one at the sample's own time is scored with the next.
        while let Some(r) = reference.next_before(s.t_s)? {
            scorer.push_reference(r);
        }
        scorer.push_solution(s, true);
    }
    reference.log_refusals();
    Ok(scorer.finish())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A navigation-result line gives the position in radians and the attitude of its Euler
    /// angles (yaw 90°: the body's x axis points east); anything else is refused.
    #[test]
    fn a_navigation_result_line_is_read_or_refused() {
        let s = nav_sample("0 243300.5 40.1 -105.2 1600.0 1 2 3 0 0 90").unwrap();
        assert_eq!(s.t_s, 243300.5);
        assert!((s.position.lat_rad - 40.1f64.to_radians()).abs() < 1e-15);
        assert!((s.position.lon_rad - (-105.2f64).to_radians()).abs() < 1e-15);
        let x_n = s.q_nb * gins_fusion::Vec3::x();
        assert!((x_n - gins_fusion::Vec3::y()).norm() < 1e-12, "{x_n}");
        for bad in ["0 243300.5 40.1 -105.2 1600.0 1 2 3 0 0", "0 243300.5 40.1 -105.2 NaN 1 2 3 0 0 90", "a b c"] {
            assert!(nav_sample(bad).is_none(), "{bad}");
        }
    }
}
