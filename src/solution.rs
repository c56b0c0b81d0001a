//! The navigation solution at IMU rate as CSV: one line per IMU sample with position,
//! velocity, attitude, the estimated sensor errors and the σ of all 21 error states — what a
//! post-processing user plots or compares with a reference (the peer filter KF-GINS writes the
//! same three groups: navigation result, IMU errors, standard deviations).
//!
//! At 100 Hz a long recording makes millions of lines, so numbers are written in fixed point
//! ([`fixed`]: integer digits, no float-to-decimal search): the writer costs less than the
//! filter step it records. Each column's decimals are chosen below its meaning's
//! resolution (0.1 mm in latitude and longitude, 0.1 mm/s, 10⁻⁵ °).

use gins_fusion::attitude::Euler;
use gins_fusion::eskf::state::{ATT, BA, BG, POS, SA, SG, VEL};
use std::ops::Range;
use gins_fusion::eskf::ErrorStateFilter;
use gins_fusion::units;
use std::io::{self, Write};

/// The header line (column names carry frames and units).
pub const HEADER: &str = "t_s,lat_deg,lon_deg,h_m,v_n_m_per_s,v_e_m_per_s,v_d_m_per_s,roll_deg,pitch_deg,yaw_deg,\
bg_x_deg_per_h,bg_y_deg_per_h,bg_z_deg_per_h,ba_x_mgal,ba_y_mgal,ba_z_mgal,\
sg_x_ppm,sg_y_ppm,sg_z_ppm,sa_x_ppm,sa_y_ppm,sa_z_ppm,\
sigma_pos_n_m,sigma_pos_e_m,sigma_pos_d_m,sigma_vel_n_m_per_s,sigma_vel_e_m_per_s,sigma_vel_d_m_per_s,\
sigma_att_n_deg,sigma_att_e_deg,sigma_att_d_deg,sigma_bg_x_deg_per_h,sigma_bg_y_deg_per_h,sigma_bg_z_deg_per_h,\
sigma_ba_x_mgal,sigma_ba_y_mgal,sigma_ba_z_mgal,sigma_sg_x_ppm,sigma_sg_y_ppm,sigma_sg_z_ppm,\
sigma_sa_x_ppm,sigma_sa_y_ppm,sigma_sa_z_ppm";

/// m/s² per mGal.
const MGAL: f64 = 1e-5;

const RAD_TO_DEG: f64 = 180.0 / std::f64::consts::PI;

/// Writes solution lines to `W` (buffer it: one `write_all` per line).
#[derive(Debug)]
pub struct SolutionWriter<W: Write> {
    out: W,
    line: Line,
    lines: u64,
}

impl<W: Write> SolutionWriter<W> {
    /// A writer that has written the header.
    pub fn new(mut out: W) -> io::Result<Self> {
        out.write_all(HEADER.as_bytes())?;
        out.write_all(b"\n")?;
        Ok(Self { out, line: Line::new(), lines: 0 })
    }

    /// One line for the filter's current state. The σ are those of the last covariance
    /// propagation (every `covariance_every` samples).
    pub fn write(&mut self, filter: &ErrorStateFilter) -> io::Result<()> {
        let x = filter.nominal();
        let nav = &x.nav;
        let e = Euler::from_q_nb(&nav.q_nb);
        let l = &mut self.line;
        l.len = 0;
        l.fixed::<4>(nav.t_s);
        l.comma_fixed::<9>(nav.position.lat_rad.to_degrees());
        l.comma_fixed::<9>(nav.position.lon_rad.to_degrees());
        l.comma_fixed::<4>(nav.position.h_m);
        // Each block with its unit and decimals (constants, so the digit arithmetic divides
        // by constants: a variable divisor costs a hardware division per number).
        let s = |b: Range<usize>| [filter.sigma(b.start), filter.sigma(b.start + 1), filter.sigma(b.start + 2)];
        l.block::<4>(nav.v_eb_n.into(), 1.0);
        l.block::<5>([e.roll_rad, e.pitch_rad, e.yaw_rad], RAD_TO_DEG);
        l.block::<3>(x.gyro_bias_rad_per_s.into(), 1.0 / units::DEG_PER_H);
        l.block::<1>(x.accel_bias_m_per_s2.into(), 1.0 / MGAL);
        l.block::<1>(x.gyro_scale.into(), 1e6);
        l.block::<1>(x.accel_scale.into(), 1e6);
        l.block::<4>(s(POS), 1.0);
        l.block::<5>(s(VEL), 1.0);
        l.block::<5>(s(ATT), RAD_TO_DEG);
        l.block::<3>(s(BG), 1.0 / units::DEG_PER_H);
        l.block::<1>(s(BA), 1.0 / MGAL);
        l.block::<1>(s(SG), 1e6);
        l.block::<1>(s(SA), 1e6);
        l.push(b'\n');
        self.out.write_all(l.as_bytes())?;
        self.lines += 1;
        Ok(())
    }

    /// Lines written (header excluded).
    pub fn lines(&self) -> u64 {
        self.lines
    }

    /// Flush and return the sink.
    pub fn finish(mut self) -> io::Result<W> {
        self.out.flush()?;
        Ok(self.out)
    }
}

/// Longest line: 43 numbers of at most 32 bytes (19 digits, point, sign; or the exponent
/// form), commas and the newline, and 32 bytes of slack for the last number's copy.
const LINE_BYTES: usize = 43 * 33 + 1 + 32;

/// One line being built, in a fixed buffer that the digits are written into directly (a
/// `Vec` append per number cost a libc `memcpy` call each: measured, half the writer's time).
#[derive(Debug)]
struct Line {
    buf: Box<[u8; LINE_BYTES]>,
    len: usize,
}

impl Line {
    fn new() -> Self {
        Self { buf: Box::new([0; LINE_BYTES]), len: 0 }
    }

    fn as_bytes(&self) -> &[u8] {
        &self.buf[..self.len]
    }

    fn push(&mut self, b: u8) {
        self.buf[self.len] = b;
        self.len += 1;
    }

    fn comma_fixed<const D: usize>(&mut self, x: f64) {
        self.push(b',');
        self.fixed::<D>(x);
    }

    /// Three values times `scale`, each after a comma.
    fn block<const D: usize>(&mut self, v: [f64; 3], scale: f64) {
        for x in v {
            self.comma_fixed::<D>(x * scale);
        }
    }

    /// Append [`fixed`]`(x, D)`.
    fn fixed<const D: usize>(&mut self, x: f64) {
        // Formatted on the stack, then copied as one fixed-size 32-byte move (the buffer has
        // room for a whole 32 bytes after every number).
        let mut digits = [0u8; 32];
        let n = fixed_into::<D>(&mut digits, x);
        self.buf[self.len..self.len + 32].copy_from_slice(&digits);
        self.len += n;
    }
}

/// "00" … "99".
const DIGIT_PAIRS: &[u8; 200] = b"0001020304050607080910111213141516171819\
2021222324252627282930313233343536373839\
4041424344454647484950515253545556575859\
6061626364656667686970717273747576777879\
8081828384858687888990919293949596979899";

/// `x` with `decimals` (at most 9) digits after the point, rounded half away from zero; `nan`
/// for a non-finite value; magnitudes of 10¹⁸/10^decimals and more in exponent notation.
pub fn fixed(out: &mut Vec<u8>, x: f64, decimals: u32) {
    let mut buf = [0u8; 32];
    let n = match decimals {
        0 => fixed_into::<0>(&mut buf, x),
        1 => fixed_into::<1>(&mut buf, x),
        2 => fixed_into::<2>(&mut buf, x),
        3 => fixed_into::<3>(&mut buf, x),
        4 => fixed_into::<4>(&mut buf, x),
        5 => fixed_into::<5>(&mut buf, x),
        6 => fixed_into::<6>(&mut buf, x),
        7 => fixed_into::<7>(&mut buf, x),
        8 => fixed_into::<8>(&mut buf, x),
        _ => fixed_into::<9>(&mut buf, x),
    };
    out.extend_from_slice(&buf[..n]);
}

/// [`fixed`] into the start of `out`, returning the length: the digits of
/// round(|x|·10^d) are counted, then written two at a time from the right (fraction, point,
/// integer part), the sign first.
#[inline]
fn fixed_into<const D: usize>(out: &mut [u8; 32], x: f64) -> usize {
    const POW10: [f64; 10] = [1.0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9];
    const POW10_U: [u64; 19] = {
        let mut p = [1u64; 19];
        let mut i = 1;
        while i < 19 {
            p[i] = p[i - 1] * 10;
            i += 1;
        }
        p
    };
    if !x.is_finite() {
        out[..3].copy_from_slice(b"nan");
        return 3;
    }
    let d = D.min(9);
    // + 0.5 then truncation: rounding half away from zero without a libm call.
    let scaled = x.abs() * POW10[d] + 0.5;
    if scaled >= 1e18 {
        let mut cursor = std::io::Cursor::new(&mut out[..32]);
        // "{:e}" of an f64 is at most 24 bytes: it fits.
        let _ = write!(cursor, "{x:e}");
        return cursor.position() as usize;
    }
    let n = scaled as u64;
    let negative = x < 0.0 && n != 0;
    let (mut int, mut frac) = (n / POW10_U[d], n % POW10_U[d]);
    let mut int_digits = 1;
    while int_digits < 19 && int >= POW10_U[int_digits] {
        int_digits += 1;
    }
    let len = usize::from(negative) + int_digits + if d > 0 { d + 1 } else { 0 };
    let mut at = len;
    let pair = |out: &mut [u8; 32], at: &mut usize, v: u64| {
        *at -= 2;
        let k = 2 * v as usize;
        out[*at] = DIGIT_PAIRS[k];
        out[*at + 1] = DIGIT_PAIRS[k + 1];
    };
    for _ in 0..d / 2 {
        pair(out, &mut at, frac % 100);
        frac /= 100;
    }
    if d % 2 == 1 {
        at -= 1;
        out[at] = b'0' + (frac % 10) as u8;
    }
    if d > 0 {
        at -= 1;
        out[at] = b'.';
    }
    while int >= 100 {
        pair(out, &mut at, int % 100);
        int /= 100;
    }
    if int >= 10 {
        pair(out, &mut at, int);
    } else {
        at -= 1;
        out[at] = b'0' + int as u8;
    }
    if negative {
        out[0] = b'-';
    }
    len
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn show(x: f64, d: u32) -> String {
        let mut v = Vec::new();
        fixed(&mut v, x, d);
        String::from_utf8(v).unwrap()
    }

    #[test]
    fn fixed_point_cases() {
        assert_eq!(show(0.0, 3), "0.000");
        assert_eq!(show(-0.00004, 4), "0.0000", "no negative zero");
        assert_eq!(show(-1.25, 1), "-1.3", "half away from zero");
        assert_eq!(show(54.123456789, 9), "54.123456789");
        assert_eq!(show(0.05, 4), "0.0500");
        assert_eq!(show(243261.854, 4), "243261.8540");
        assert_eq!(show(12.0, 0), "12");
        assert_eq!(show(f64::NAN, 2), "nan");
        assert_eq!(show(1e300, 2), "1e300");
    }

    proptest! {
        /// Within half a unit of the last digit of the value (plus the rounding of x·10^d),
        /// whatever the magnitude and sign.
        #[test]
        fn fixed_point_reads_back(x in -1e7f64..1e7, d in 0u32..10) {
            let s = show(x, d);
            let back: f64 = s.parse().unwrap();
            let unit = 10f64.powi(-(d as i32));
            prop_assert!((back - x).abs() <= 0.5 * unit + x.abs() * 4.0 * f64::EPSILON, "{x} {d} {s}");
        }
    }
}
