//! Parse throughput of the receiver readers on real data: the recorded UBX walk (1.5 MB of
//! NAV-PVT, RXM-RAWX and RXM-SFRBX) and the same epochs as NMEA (GGA + RMC + GST).
//! Run with `cargo bench -p gins-gnss`; divan reports bytes per second.

use divan::counter::BytesCount;
use divan::{black_box, Bencher};
use gins_gnss::nmea::format_epoch;
use gins_gnss::reader::{read_all, Format};

fn main() {
    divan::main();
}

fn walk_ubx() -> Vec<u8> {
    let p = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/rtklib-walk/gnss_1730.ubx");
    std::fs::read(p).unwrap_or_else(|e| panic!("{p}: {e} (the benchmark reads the repository's data/)"))
}

#[divan::bench(sample_count = 20)]
fn ubx(bencher: Bencher) {
    let bytes = walk_ubx();
    bencher.counter(BytesCount::of_slice(&bytes)).bench(|| read_all(black_box(&bytes), Format::Ubx).0.len());
}

#[divan::bench(sample_count = 20)]
fn nmea(bencher: Bencher) {
    let (fixes, _, _) = read_all(&walk_ubx(), Format::Ubx);
    let text: String = fixes.iter().map(|f| format_epoch(f, "GN")).collect();
    let bytes = text.into_bytes();
    bencher.counter(BytesCount::of_slice(&bytes)).bench(|| read_all(black_box(&bytes), Format::Nmea).0.len());
}

#[divan::bench(sample_count = 20)]
fn rtklib_pos(bencher: Bencher) {
    let p = concat!(env!("CARGO_MANIFEST_DIR"), "/../data/rtklib-drive/gnss_1934_sf.pos");
    let bytes = std::fs::read(p).unwrap();
    bencher.counter(BytesCount::of_slice(&bytes)).bench(|| read_all(black_box(&bytes), Format::Pos).0.len());
}
