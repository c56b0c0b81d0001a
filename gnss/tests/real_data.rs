//! The readers on the real recordings in the repository's data/ (see its README). When the data are
//! absent the tests fail loudly rather than pass: they are part of what gins promises.

use gins_fusion::earth::curvilinear_difference_n;
use gins_gnss::rtklib::read_pos;
use gins_gnss::ubx::UbxReader;
use gins_gnss::{FixType, GnssFix};
use std::path::PathBuf;

fn data(path: &str) -> PathBuf {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../data").join(path);
    assert!(p.exists(), "recording {} is missing from the repository's data/", p.display());
    p
}

fn ubx_fixes(chunk: usize) -> (Vec<GnssFix>, UbxReader) {
    let bytes = std::fs::read(data("rtklib-walk/gnss_1730.ubx")).unwrap();
    let mut reader = UbxReader::new();
    let mut fixes = Vec::new();
    for c in bytes.chunks(chunk) {
        reader.push(c, |r| match r {
            Ok(f) => fixes.push(f),
            Err(e) => panic!("error in the real log: {e}"),
        });
    }
    assert!(reader.finish().is_none(), "log ends on a frame boundary");
    (fixes, reader)
}

#[test]
fn every_nav_pvt_of_the_walk_decodes_whatever_the_chunking() {
    let (fixes, reader) = ubx_fixes(4096);
    let stats = reader.stats();
    println!("{stats:?}");
    assert!(fixes.len() > 500, "{} NAV-PVT", fixes.len());
    assert!(!stats.skipped.keys().any(|k| k.contains("checksum") || k.contains("malformed") || k.contains("rejected")), "{stats:?}");
    // Arbitrary chunk sizes give the same fixes.
    for chunk in [1, 7, 100, 65_536] {
        assert_eq!(ubx_fixes(chunk).0, fixes, "chunk size {chunk}");
    }
    assert!(fixes.windows(2).all(|w| w[1].t_s > w[0].t_s), "times increase");
    assert_eq!(fixes[0].week, Some(2381));
}

/// The receiver's NAV-PVT against the RTKLIB solution at the same epochs (all qualities).
/// Statistic: with hAcc read as the 1σ horizontal RMS (σ per axis hAcc/√2), the horizontal
/// difference r is Rayleigh and P(r ≤ 2·hAcc) = 1 − e⁻⁴ = 98 %; the test asks ≥ 90 % of the
/// common epochs inside 2·hAcc and RMS(r/hAcc) ≤ 1.5, and that the fix types agree (NAV-PVT
/// carrSoln fixed/float against RTKLIB Q = 1/2), which checks the flag decoding.
///
/// Findings: this receiver ran RTK itself, and the `.pos` file is its NAV-PVT solution: the
/// horizontal positions coincide to the millimetre, the times differ by 1 ms (RTKLIB prints
/// iTOW − 1 ms), and the `.pos` height column is the receiver's MSL height (hMSL), not the
/// ellipsoidal height the data README says — the test pins that too.
#[test]
fn nav_pvt_agrees_with_rtk_within_the_reported_accuracy() {
    let (pvt, _) = ubx_fixes(4096);
    let text = std::fs::read_to_string(data("rtklib-walk/gnss_1730_sf.pos")).unwrap();
    let (rtk, stats) = read_pos(&text, FixType::None);
    println!("RTKLIB epochs: {} ({stats:?})", rtk.len());
    let mut ratios = Vec::new();
    let mut max_r: f64 = 0.0;
    let mut same_fix = 0;
    for f in &pvt {
        if let Some(r) = rtk.iter().find(|r| (r.t_s - f.t_s).abs() < 0.01) {
            let d = curvilinear_difference_n(&f.position, &r.position).xy().norm();
            max_r = max_r.max(d);
            ratios.push(d / f.reported.horizontal_m.unwrap());
            same_fix += usize::from(r.fix == f.fix);
            let msl = f.position.h_m - f.geoid_height_m.unwrap();
            assert!((r.position.h_m - msl).abs() < 2e-3, "pos height {} vs NAV-PVT hMSL {msl}", r.position.h_m);
        }
    }
    let n = ratios.len();
    let inside = ratios.iter().filter(|z| **z <= 2.0).count();
    let rms = (ratios.iter().map(|z| z * z).sum::<f64>() / n as f64).sqrt();
    println!("{n} common epochs, {inside} inside 2 hAcc, RMS(r/hAcc) = {rms:.3}, max r = {max_r:.4} m, same fix type {same_fix}");
    assert!(n >= 500, "{n} common epochs");
    assert!(inside as f64 >= 0.9 * n as f64, "{inside} of {n}");
    assert!(rms <= 1.5, "RMS {rms}");
    assert!(same_fix as f64 >= 0.95 * n as f64, "fix types agree at {same_fix} of {n}");
}

#[test]
fn rtk_solution_files_read_completely() {
    for (path, epochs, fixed) in [("rtklib-drive/gnss_1934_sf.pos", 2197, 2189), ("rtklib-walk/gnss_1730_sf.pos", 536, 349)] {
        let text = std::fs::read_to_string(data(path)).unwrap();
        let (all, stats) = read_pos(&text, FixType::None);
        assert_eq!(all.len(), epochs, "{path}: {stats:?}");
        let (only_fixed, _) = read_pos(&text, FixType::RtkFixed);
        assert_eq!(only_fixed.len(), fixed, "{path}");
        assert!(all.iter().all(|f| f.velocity.is_some()), "{path}: velocity columns");
    }
}
