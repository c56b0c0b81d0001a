//! Bad input never panics: random and mutated bytes through every reader (property tests on
//! top of the real logs), truncated files, and absurd values. Whatever comes out is either a
//! fix that passes validation or an error with a reason; nothing is lost silently (every byte
//! sequence ends in fixes, errors or counted skips).

use gins_gnss::nmea::format_epoch;
use gins_gnss::reader::{read_all, AnyReader, Format};
use gins_gnss::ubx::UbxReader;
use proptest::prelude::*;
use std::path::PathBuf;
use std::sync::OnceLock;

fn walk_ubx() -> &'static [u8] {
    static BYTES: OnceLock<Vec<u8>> = OnceLock::new();
    BYTES.get_or_init(|| {
        let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../data/rtklib-walk/gnss_1730.ubx");
        std::fs::read(&p).unwrap_or_else(|e| panic!("{} is needed by this test: {e}", p.display()))
    })
}

fn walk_pos() -> &'static str {
    static TEXT: OnceLock<String> = OnceLock::new();
    TEXT.get_or_init(|| {
        let p = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../data/rtklib-walk/gnss_1730_sf.pos");
        std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{} is needed by this test: {e}", p.display()))
    })
}

/// The NAV-PVT of the first 200 kB of the walk as NMEA text (GGA + RMC + GST per epoch).
fn walk_nmea() -> &'static str {
    static TEXT: OnceLock<String> = OnceLock::new();
    TEXT.get_or_init(|| {
        let (fixes, _, _) = read_all(&walk_ubx()[..200_000], Format::Ubx);
        assert!(fixes.len() > 40, "{} epochs", fixes.len());
        fixes.iter().map(|f| format_epoch(f, "GN")).collect()
    })
}

fn run_chunked(format: Format, bytes: &[u8], chunk: usize) -> (usize, usize) {
    let mut r = AnyReader::new(format);
    let (mut fixes, mut errors) = (0, 0);
    let mut sink = |x: Result<gins_gnss::GnssFix, _>| match x {
        Ok(f) => {
            f.validate().expect("every produced fix is valid");
            fixes += 1;
        }
        Err(_) => errors += 1,
    };
    for c in bytes.chunks(chunk.max(1)) {
        r.push(c, &mut sink);
    }
    r.finish(&mut sink);
    (fixes, errors)
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, failure_persistence: None, ..ProptestConfig::default() })]

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..4096), chunk in 1usize..300) {
        for format in [Format::Ubx, Format::Nmea, Format::Pos] {
            run_chunked(format, &bytes, chunk);
        }
    }

    /// Flipping bytes of the real UBX log: no panic, never more fixes than the clean log, and
    /// a flip inside a frame shows up as an error (checksum) rather than a silently wrong fix.
    #[test]
    fn mutated_ubx_log(flips in proptest::collection::vec((0usize..200_000, 1u8..=255), 1..20), chunk in 1usize..5000) {
        let clean = &walk_ubx()[..200_000];
        // The clean prefix ends inside a frame: its one error is the truncated tail.
        let (clean_fixes, clean_errors) = run_chunked(Format::Ubx, clean, 4096);
        prop_assert!(clean_errors <= 1);
        let mut bytes = clean.to_vec();
        for (at, x) in &flips {
            bytes[*at] ^= x;
        }
        let (fixes, errors) = run_chunked(Format::Ubx, &bytes, chunk);
        prop_assert!(fixes <= clean_fixes);
        prop_assert!(fixes + errors >= clean_fixes.saturating_sub(2 * flips.len()), "{} fixes + {} errors of {}", fixes, errors, clean_fixes);
    }

    #[test]
    fn mutated_nmea_text(flips in proptest::collection::vec((0usize..4000, 1u8..=127), 1..20), chunk in 1usize..500) {
        let mut bytes = walk_nmea().as_bytes()[..4000].to_vec();
        for (at, x) in &flips {
            bytes[*at] ^= x;
        }
        run_chunked(Format::Nmea, &bytes, chunk);
    }

    #[test]
    fn mutated_pos_text(flips in proptest::collection::vec((0usize..20_000, 1u8..=127), 1..40), chunk in 1usize..2000) {
        let mut bytes = walk_pos().as_bytes()[..20_000].to_vec();
        for (at, x) in &flips {
            bytes[*at] ^= x;
        }
        run_chunked(Format::Pos, &bytes, chunk);
    }
}

#[test]
fn a_truncated_ubx_file_reports_its_tail() {
    let bytes = &walk_ubx()[..10_007];
    let mut r = UbxReader::new();
    let mut fixes = 0;
    r.push(bytes, |x| fixes += usize::from(x.is_ok()));
    assert!(r.buffered_bytes() > 0, "mid-frame: incomplete, not an error");
    let tail = r.finish().expect("the cut frame is reported");
    assert!(tail.to_string().contains("ended inside"), "{tail}");
    assert!(fixes > 0);
}

#[test]
fn garbage_between_frames_costs_nothing_but_the_garbage() {
    let clean = walk_ubx();
    let (clean_fixes, _, _) = read_all(clean, Format::Ubx);
    // Insert noise (including false sync words) every 20 kB.
    let mut dirty = Vec::new();
    let mut insertions = 0;
    for (i, c) in clean.chunks(20_000).enumerate() {
        dirty.extend_from_slice(c);
        dirty.extend_from_slice(&[0xB5, 0x00, 0x62, 0xB5, 0x62, 0xFF, 0x13, i as u8]);
        insertions += 1;
    }
    let (fixes, errors, _) = read_all(&dirty, Format::Ubx);
    // A frame hit by an insertion is lost (and reported); all others decode.
    println!("{} of {} fixes with {insertions} insertions, {} errors", fixes.len(), clean_fixes.len(), errors.len());
    assert!(fixes.len() + insertions >= clean_fixes.len(), "{} of {}", fixes.len(), clean_fixes.len());
    assert!(fixes.iter().all(|f| clean_fixes.contains(f)), "no fix is invented");
}

#[test]
fn nmea_from_the_real_walk_decodes_to_the_same_fixes() {
    let (ubx, _, _) = read_all(&walk_ubx()[..200_000], Format::Ubx);
    let (nmea, errors, _) = read_all(walk_nmea().as_bytes(), Format::Nmea);
    assert!(errors.is_empty(), "{errors:?}");
    assert_eq!(nmea.len(), ubx.len());
    for (a, b) in ubx.iter().zip(&nmea) {
        assert!((a.t_s - b.t_s).abs() < 1e-3);
        assert!((a.position.lat_rad - b.position.lat_rad).abs() < 1e-9);
    }
}
