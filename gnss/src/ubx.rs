//! u-blox UBX streams: NAV-PVT solutions as [`GnssFix`].
//!
//! Framing, checksums and field decoding are the `ublox` crate's (protocol 23, the M8/M9
//! generation of the recorded receiver); this module adds the streaming contract gins needs:
//!
//! - bytes arrive in arbitrary chunks ([`UbxReader::push`]); a frame split across chunks is
//!   *incomplete* — buffered, not an error ([`UbxReader::buffered_bytes`]);
//! - a frame that is complete but wrong is *invalid*: a checksum or length error, reported as
//!   [`UbxError`] and counted; the parser drops only the sync word and rescans, so it
//!   resynchronizes on the next frame after garbage;
//! - at the end of a stream, [`UbxReader::finish`] reports a truncated last frame.
//!
//! NAV-PVT → fix: `fixType` 2D/3D with `gnssFixOK`; `diffSoln` → DGNSS; `carrSoln` 1/2 → RTK
//! float/fixed. σ: hAcc is taken as the horizontal RMS (two-axis) accuracy, so σ_N = σ_E =
//! hAcc/√2; σ_D = vAcc; each velocity axis σ = sAcc. (u-blox does not state a confidence level
//! for these estimates; the 1σ reading is the common one, and the RTK comparison test on the
//! recorded walk checks it.) Time of validity: iTOW (GPS ms of week); the week comes from the
//! message's UTC date when that is valid.

use crate::fix::{FixError, FixType, GnssFix, ReadStats, ReportedAccuracy, Velocity};
use crate::time::GpsTime;
use gins_fusion::earth::Geodetic;
use gins_fusion::Vec3;
use ublox::proto23::PacketRef;
use ublox::nav_pvt::common::{NavPvtFlags, NavPvtValidFlags};
use ublox::nav_pvt::proto23::NavPvtRef;
use ublox::{GnssFixType, Parser, ParserError, UbxPacket};

/// Why a UBX frame produced no fix.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum UbxError {
    /// A complete frame whose checksum is wrong.
    #[error("UBX checksum mismatch (expected {expected:#06x}, got {got:#06x})")]
    Checksum {
        /// Checksum in the frame.
        expected: u16,
        /// Checksum computed.
        got: u16,
    },
    /// A frame with the wrong length or an impossible field for its type.
    #[error("malformed UBX frame: {0}")]
    Malformed(String),
    /// A NAV-PVT that decoded but is not a usable fix.
    #[error("NAV-PVT rejected: {0}")]
    Fix(#[from] FixError),
    /// The stream ended inside a frame.
    #[error("stream ended inside a UBX frame ({bytes} bytes buffered)")]
    Truncated {
        /// Bytes of the unfinished frame.
        bytes: usize,
    },
}

impl UbxError {
    /// A short stable key for counters.
    pub fn reason(&self) -> String {
        match self {
            UbxError::Checksum { .. } => "ubx checksum".into(),
            UbxError::Malformed(_) => "ubx malformed frame".into(),
            UbxError::Fix(e) => format!("nav-pvt rejected: {}", fix_error_key(e)),
            UbxError::Truncated { .. } => "ubx truncated frame".into(),
        }
    }
}

fn fix_error_key(e: &FixError) -> &'static str {
    match e {
        FixError::NoFix => "no fix",
        FixError::NonFinite(_) => "non-finite",
        FixError::Latitude(_) => "latitude",
        FixError::Longitude(_) => "longitude",
        FixError::Height(_) => "height",
        FixError::Sigma(_) => "sigma",
        FixError::Speed(_) => "speed",
    }
}

/// A streaming UBX reader (module docs).
pub struct UbxReader {
    parser: Parser<Vec<u8>>,
    stats: ReadStats,
}

impl Default for UbxReader {
    fn default() -> Self {
        Self::new()
    }
}

impl std::fmt::Debug for UbxReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("UbxReader").field("buffered", &self.parser.buffer_len()).field("stats", &self.stats).finish()
    }
}

impl UbxReader {
    /// A reader with an empty buffer.
    pub fn new() -> Self {
        Self { parser: Parser::default_proto(), stats: ReadStats::default() }
    }

    /// Feed a chunk of bytes. Every complete frame in stream order yields either a fix or an
    /// error (frames of other message types are counted in [`Self::stats`] and otherwise
    /// passed over).
    pub fn push(&mut self, bytes: &[u8], mut sink: impl FnMut(Result<GnssFix, UbxError>)) {
        let stats = &mut self.stats;
        let mut it = self.parser.consume_ubx(bytes);
        while let Some(item) = it.next() {
            let outcome = match item {
                Ok(UbxPacket::Proto23(PacketRef::NavPvt(pvt))) => Some(nav_pvt_fix(&pvt)),
                Ok(UbxPacket::Proto23(other)) => {
                    stats.skip(packet_name(&other));
                    None
                }
                Err(ParserError::InvalidChecksum { expect, got }) => {
                    Some(Err(UbxError::Checksum { expected: expect, got }))
                }
                Err(e) => Some(Err(UbxError::Malformed(e.to_string()))),
            };
            match outcome {
                Some(Ok(fix)) => {
                    stats.decoded += 1;
                    sink(Ok(fix));
                }
                Some(Err(e)) => {
                    stats.skip(e.reason());
                    sink(Err(e));
                }
                None => {}
            }
        }
    }

    /// Bytes held for an incomplete frame (0 when the stream is at a frame boundary).
    pub fn buffered_bytes(&self) -> usize {
        self.parser.buffer_len()
    }

    /// End of stream: an unfinished frame is reported (and counted) as truncated.
    pub fn finish(&mut self) -> Option<UbxError> {
        let bytes = self.parser.buffer_len();
        (bytes > 0).then(|| {
            let e = UbxError::Truncated { bytes };
            self.stats.skip(e.reason());
            e
        })
    }

    /// What has been decoded and skipped so far.
    pub fn stats(&self) -> &ReadStats {
        &self.stats
    }
}

/// The UBX name of a non-fix packet, for counters (the common ones by name, the rest as one).
fn packet_name(p: &PacketRef<'_>) -> &'static str {
    match p {
        PacketRef::RxmRawx(_) => "ubx RXM-RAWX (not a fix)",
        PacketRef::RxmSfrbx(_) => "ubx RXM-SFRBX (not a fix)",
        _ => "ubx other message (not a fix)",
    }
}

/// NAV-PVT fields → [`GnssFix`] (module docs for the σ and fix-type rules).
fn nav_pvt_fix(pvt: &NavPvtRef<'_>) -> Result<GnssFix, UbxError> {
    let flags = pvt.flags();
    let fix_ok = flags.contains(NavPvtFlags::GPS_FIX_OK);

    let fix = match (fix_ok, pvt.fix_type()) {
        (false, _) => FixType::None,
        (true, GnssFixType::Fix3D | GnssFixType::GPSPlusDeadReckoning) => {
            if flags.contains(NavPvtFlags::CARR_SOLN_FIXED) {
                FixType::RtkFixed
            } else if flags.contains(NavPvtFlags::CARR_SOLN_FLOAT) {
                FixType::RtkFloat
            } else if flags.contains(NavPvtFlags::DIFF_SOLN) {
                FixType::Dgnss
            } else {
                FixType::Fix3d
            }
        }
        (true, GnssFixType::Fix2D) => FixType::Fix2d,
        (true, _) => FixType::None,
    };
    let valid = pvt.valid();
    let week = (valid.contains(NavPvtValidFlags::VALID_DATE) && valid.contains(NavPvtValidFlags::VALID_TIME))
        .then(|| {
            let sod = f64::from(pvt.hour()) * 3600.0 + f64::from(pvt.min()) * 60.0 + f64::from(pvt.sec());
            GpsTime::from_utc(i32::from(pvt.year()), u32::from(pvt.month()), u32::from(pvt.day()), sod)
        })
        .flatten()
        .map(|t| t.week);
    let h_acc = pvt.horizontal_accuracy();
    let v_acc = pvt.vertical_accuracy();
    let s_acc = pvt.speed_accuracy();
    let out = GnssFix {
        t_s: f64::from(pvt.itow()) * 1e-3,
        week,
        position: Geodetic::from_deg(pvt.latitude(), pvt.longitude(), pvt.height_above_ellipsoid()),
        sigma_pos_n_m: Vec3::new(h_acc / 2f64.sqrt(), h_acc / 2f64.sqrt(), v_acc),
        velocity: Some(Velocity {
            v_eb_n_m_per_s: Vec3::new(pvt.vel_north(), pvt.vel_east(), pvt.vel_down()),
            sigma_n_m_per_s: Vec3::new(s_acc, s_acc, s_acc),
            has_down: true,
        }),
        fix,
        satellites: Some(pvt.num_satellites()),
        geoid_height_m: Some(pvt.height_above_ellipsoid() - pvt.height_msl()),
        height_datum: gins_fusion::gnss_fix::HeightDatum::Ellipsoid,
        reported: ReportedAccuracy {
            horizontal_m: Some(h_acc),
            vertical_m: Some(v_acc),
            speed_m_per_s: Some(s_acc),
            hdop: None,
        },
    };
    out.validate()?;
    Ok(out)
}
