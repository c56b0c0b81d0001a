//! The navigation solution at IMU rate as CSV: one line per IMU sample with position,
//! velocity, attitude, the estimated biases and scale factors, and the σ of those 21 of the
//! error states (the misalignment and installation states are not written) — what a post-processing user
//! plots or compares with a reference (the peer filter KF-GINS writes the
//! same three groups: navigation result, IMU errors, standard deviations).
//!
//! At 100 Hz a long recording makes millions of lines, so numbers are written in fixed point
//! ([`fixed`]: integer digits, no float-to-decimal search), on a thread of their own
//! ([`SolutionWriter`]): the filter's thread only copies each line's values. Each column's
//! decimals are chosen below its meaning's resolution (0.1 mm in latitude and longitude,
//! 0.1 mm/s, 10⁻⁵ °).

use gins_fusion::units::{MILLI_GAL, RAD_TO_DEG};
use gins_fusion::attitude::Euler;
use gins_fusion::eskf::state::{ATT, BA, BG, POS, SA, SG, VEL};
use gins_fusion::eskf::ErrorStateFilter;
use gins_fusion::units;
use std::io::{self, Write};
use std::sync::mpsc;

/// The header line (column names carry frames and units).
pub const HEADER: &str = "t_s,lat_deg,lon_deg,h_m,v_n_m_per_s,v_e_m_per_s,v_d_m_per_s,roll_deg,pitch_deg,yaw_deg,\
bg_x_deg_per_h,bg_y_deg_per_h,bg_z_deg_per_h,ba_x_mgal,ba_y_mgal,ba_z_mgal,\
sg_x_ppm,sg_y_ppm,sg_z_ppm,sa_x_ppm,sa_y_ppm,sa_z_ppm,\
sigma_pos_n_m,sigma_pos_e_m,sigma_pos_d_m,sigma_vel_n_m_per_s,sigma_vel_e_m_per_s,sigma_vel_d_m_per_s,\
sigma_att_n_deg,sigma_att_e_deg,sigma_att_d_deg,sigma_bg_x_deg_per_h,sigma_bg_y_deg_per_h,sigma_bg_z_deg_per_h,\
sigma_ba_x_mgal,sigma_ba_y_mgal,sigma_ba_z_mgal,sigma_sg_x_ppm,sigma_sg_y_ppm,sigma_sg_z_ppm,\
sigma_sa_x_ppm,sigma_sa_y_ppm,sigma_sa_z_ppm";

/// Columns of a line, as in [`HEADER`].
const COLUMNS: usize = 43;

/// One line's values in the header's order and units.
type Record = [f64; COLUMNS];

/// Records per hand-over to the formatting thread, and the batches in circulation: memory is
/// fixed (4 × 256 × 43 × 8 B ≈ 350 kB) whatever the length of the recording.
const BATCH: usize = 256;
const BATCHES: usize = 4;

/// Writes solution lines to `W`, formatting on a thread of its own.
///
/// The filter's thread only copies the 43 values of each line ([`record`]); a second thread
/// turns them into text and writes them, so on two cores the text costs the filter nothing
/// (the digits are a third of a replay's instructions). Batches of [`BATCH`] records go over a
/// bounded channel and come back empty: a slow disk slows the filter instead of filling memory.
#[derive(Debug)]
pub struct SolutionWriter<W: Write + Send + 'static> {
    batch: Vec<Record>,
    full: Option<mpsc::SyncSender<Vec<Record>>>,
    empty: mpsc::Receiver<Vec<Record>>,
    thread: Option<std::thread::JoinHandle<io::Result<W>>>,
    lines: u64,
}

impl<W: Write + Send + 'static> SolutionWriter<W> {
    /// A writer that has written the header.
    pub fn new(mut out: W) -> io::Result<Self> {
        out.write_all(HEADER.as_bytes())?;
        out.write_all(b"\n")?;
        let (full, filled) = mpsc::sync_channel::<Vec<Record>>(BATCHES);
        let (emptied, empty) = mpsc::sync_channel::<Vec<Record>>(BATCHES);
        for _ in 1..BATCHES {
            emptied.send(Vec::with_capacity(BATCH)).expect("the receiver is here");
        }
        let thread = std::thread::Builder::new().name("solution".into()).spawn(move || {
            let mut line = Line::new();
            for mut batch in filled {
                for r in &batch {
                    line.format(r);
                    out.write_all(line.as_bytes())?;
                }
                batch.clear();
                // The filter's side may have gone (an error there): nothing to return to.
                let _ = emptied.send(batch);
            }
            Ok(out)
        })?;
        Ok(Self { batch: Vec::with_capacity(BATCH), full: Some(full), empty, thread: Some(thread), lines: 0 })
    }

    /// One line for the filter's current state. The σ are those of the last covariance
    /// propagation (every `covariance_every` samples).
    pub fn write(&mut self, filter: &ErrorStateFilter) -> io::Result<()> {
        self.batch.push(record(filter));
        self.lines += 1;
        if self.batch.len() == BATCH {
            self.hand_over()?;
            // An empty batch comes back unless the thread has ended, which only an error does.
            self.batch = match self.empty.recv() {
                Ok(b) => b,
                Err(_) => return Err(self.ended()),
            };
        }
        Ok(())
    }

    fn hand_over(&mut self) -> io::Result<()> {
        let batch = std::mem::take(&mut self.batch);
        match self.full.as_ref().map(|f| f.send(batch)) {
            Some(Ok(())) => Ok(()),
            _ => Err(self.ended()),
        }
    }

    /// Why the formatting thread ended early: the error it stopped on.
    fn ended(&mut self) -> io::Error {
        self.join().err().unwrap_or_else(|| io::Error::other("the solution thread ended"))
    }

    /// Wait for the formatting thread; its sink, or the error that stopped it.
    fn join(&mut self) -> io::Result<W> {
        self.full = None;
        let thread = self.thread.take().ok_or_else(|| io::Error::other("the solution thread has already ended"))?;
        thread.join().map_err(|_| io::Error::other("the solution thread panicked"))?
    }

    /// Lines written (header excluded).
    pub fn lines(&self) -> u64 {
        self.lines
    }

    /// Write what is left, flush and return the sink.
    pub fn finish(mut self) -> io::Result<W> {
        if !self.batch.is_empty() {
            self.hand_over()?;
        }
        let mut out = self.join()?;
        out.flush()?;
        Ok(out)
    }
}

/// The values of one line for the filter's current state, in the header's units.
fn record(filter: &ErrorStateFilter) -> Record {
    let x = filter.nominal();
    let nav = &x.nav;
    let e = Euler::from_q_nb(&nav.q_nb);
    let mut r = [0.0; COLUMNS];
    let (lat, lon) = (nav.position.lat_rad * RAD_TO_DEG, nav.position.lon_rad * RAD_TO_DEG);
    let v = &nav.v_eb_n;
    let attitude = [e.roll_rad, e.pitch_rad, e.yaw_rad].map(|a| a * RAD_TO_DEG);
    r[..10].copy_from_slice(&[nav.t_s, lat, lon, nav.position.h_m, v.x, v.y, v.z, attitude[0], attitude[1], attitude[2]]);
    let errors = [
        (x.gyro_bias_rad_per_s, 1.0 / units::DEG_PER_H),
        (x.accel_bias_m_per_s2, 1.0 / MILLI_GAL),
        (x.gyro_scale, 1e6),
        (x.accel_scale, 1e6),
    ];
    for (k, (value, scale)) in errors.iter().enumerate() {
        for i in 0..3 {
            r[10 + 3 * k + i] = value[i] * scale;
        }
    }
    let sigmas = [(POS, 1.0), (VEL, 1.0), (ATT, RAD_TO_DEG), (BG, 1.0 / units::DEG_PER_H), (BA, 1.0 / MILLI_GAL), (SG, 1e6), (SA, 1e6)];
    // The attitude's is the body's, with the gyro triad's unlearnable rotation
    // (ErrorStateFilter docs).
    let sigma_att = filter.sigma_attitude_n();
    for (k, (block, scale)) in sigmas.into_iter().enumerate() {
        for i in 0..3 {
            let sigma = if block == ATT { sigma_att[i] } else { filter.sigma(block.start + i) };
            r[22 + 3 * k + i] = sigma * scale;
        }
    }
    r
}

/// Longest line: 43 numbers of at most 32 bytes (19 digits, point, sign; or the exponent
/// form), commas and the newline, and 32 bytes of slack for the last number's copy.
const LINE_BYTES: usize = COLUMNS * 33 + 1 + 32;

/// One line being built, in a fixed buffer that the digits are written into directly (a
/// `Vec` append per number cost a libc `memcpy` call each: measured, half the writer's time).
#[derive(Debug)]
struct Line {
    buf: Box<[u8; LINE_BYTES]>,
    len: usize,
    /// The sensor errors with the position and velocity σ, and the sensor errors' σ.
    errors: Steady,
    sigmas: Steady,
}

/// Columns that change only now and then: the values last written and their text.
#[derive(Debug, Default)]
struct Steady {
    values: Vec<f64>,
    text: Vec<u8>,
}

impl Steady {
    /// Append `values` to `line` as `format` writes them, or the text of the last time when
    /// they are the same bit for bit.
    fn write(&mut self, line: &mut Line, values: &[f64], format: impl FnOnce(&mut Line, &[f64])) {
        let same = self.values.len() == values.len() && self.values.iter().zip(values).all(|(a, b)| a.to_bits() == b.to_bits());
        if same {
            line.buf[line.len..line.len + self.text.len()].copy_from_slice(&self.text);
            line.len += self.text.len();
            return;
        }
        let start = line.len;
        format(line, values);
        self.text.clear();
        self.text.extend_from_slice(&line.buf[start..line.len]);
        self.values.clear();
        self.values.extend_from_slice(values);
    }
}

impl Line {
    fn new() -> Self {
        Self { buf: Box::new([0; LINE_BYTES]), len: 0, errors: Steady::default(), sigmas: Steady::default() }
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

    /// `r` as one line, newline included. Each group with its decimals, below its unit's
    /// resolution (constants, so the digit arithmetic divides by constants: a variable divisor
    /// costs a hardware division per number).
    ///
    /// The sensor errors and most σ change only at an update or a covariance step, every few
    /// samples; between them those columns are the previous line's, bit for bit, and their text
    /// is copied instead of written again ([`Steady`]). The attitude's σ is the body's, which
    /// turns with the attitude at every sample (`ErrorStateFilter::attitude_covariance_n`).
    fn format(&mut self, r: &Record) {
        self.len = 0;
        self.fixed::<4>(r[0]);
        self.comma_fixed::<9>(r[1]);
        self.comma_fixed::<9>(r[2]);
        self.comma_fixed::<4>(r[3]);
        self.group::<4>(&r[4..7]); // velocity, m/s
        self.group::<5>(&r[7..10]); // roll, pitch, yaw, °
        let mut errors = std::mem::take(&mut self.errors);
        errors.write(self, &r[10..28], |line, v| {
            line.group::<3>(&v[..3]); // gyro bias, °/h
            line.group::<1>(&v[3..12]); // accel bias mGal, scale factors ppm
            line.group::<4>(&v[12..15]); // σ position, m
            line.group::<5>(&v[15..18]); // σ velocity, m/s
        });
        self.errors = errors;
        self.group::<5>(&r[28..31]); // σ attitude, °
        let mut sigmas = std::mem::take(&mut self.sigmas);
        sigmas.write(self, &r[31..43], |line, v| {
            line.group::<3>(&v[..3]); // σ gyro bias, °/h
            line.group::<1>(&v[3..12]); // σ accel bias mGal, scale factors ppm
        });
        self.sigmas = sigmas;
        self.push(b'\n');
    }

    /// Values, each after a comma, with `D` decimals.
    fn group<const D: usize>(&mut self, values: &[f64]) {
        for &x in values {
            self.comma_fixed::<D>(x);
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

    /// A filter whose state has time `t_s`.
    fn filter_at(t_s: f64) -> ErrorStateFilter {
        use gins_fusion::eskf::process::ProcessNoise;
        use gins_fusion::eskf::state::N;
        use gins_fusion::eskf::Nominal;
        use gins_fusion::strapdown::NavState;
        let catalog: gins_fusion::imu::spec::Catalog = toml::from_str(include_str!("../../config/sensors.toml")).unwrap();
        let noise = ProcessNoise::from_spec(&catalog.resolve("icm42688p").unwrap(), true);
        let nav = NavState {
            t_s,
            position: gins_fusion::earth::Geodetic::from_deg(54.2, 37.6, 300.0),
            v_eb_n: gins_fusion::Vec3::new(20.0, 5.0, -1.0),
            q_nb: Euler::from_deg(30.0, 2.0, 10.0).to_q_nb(),
        };
        ErrorStateFilter::new(Nominal::new(nav), &[1e-2; N], noise, 1)
    }

    #[test]
    fn the_writer_thread_writes_every_line_in_order_across_batches() {
        let lines = 2 * BATCH + 17;
        let filters: Vec<_> = (0..lines).map(|k| filter_at(k as f64 * 0.01)).collect();
        let mut w = SolutionWriter::new(Vec::new()).unwrap();
        for f in &filters {
            w.write(f).unwrap();
        }
        assert_eq!(w.lines(), lines as u64);
        let text = String::from_utf8(w.finish().unwrap()).unwrap();
        let mut expected = format!("{HEADER}\n");
        let mut line = Line::new();
        for f in &filters {
            line.format(&record(f));
            expected.push_str(std::str::from_utf8(line.as_bytes()).unwrap());
        }
        assert_eq!(text, expected);
        let last = text.lines().last().unwrap();
        assert_eq!(last.split(',').count(), COLUMNS);
        assert!(last.starts_with(&format!("{:.4},", (lines - 1) as f64 * 0.01)), "{last}");
    }

    /// A line whose steady columns repeat the last line's is the line a fresh formatter
    /// writes, and so is the line after a change in either steady group.
    #[test]
    fn steady_columns_copied_from_the_last_line_are_what_formatting_them_gives() {
        let base: Record = std::array::from_fn(|i| 1.0 + i as f64 * 0.37);
        let mut moved = base;
        moved[0] += 0.01;
        moved[1] += 1e-7;
        moved[29] += 1e-4; // the attitude's σ, written at every line
        let mut bias = moved;
        bias[11] += 0.5;
        let mut sigma = bias;
        sigma[40] += 2.0;
        let mut reused = Line::new();
        for r in [base, moved, moved, bias, sigma, base] {
            reused.format(&r);
            let mut fresh = Line::new();
            fresh.format(&r);
            assert_eq!(std::str::from_utf8(reused.as_bytes()), std::str::from_utf8(fresh.as_bytes()));
        }
    }

    /// A sink that takes `room` bytes, then fails.
    #[derive(Debug)]
    struct Full {
        room: usize,
    }

    impl Write for Full {
        fn write(&mut self, b: &[u8]) -> io::Result<usize> {
            if self.room < b.len() {
                return Err(io::Error::new(io::ErrorKind::StorageFull, "disk full"));
            }
            self.room -= b.len();
            Ok(b.len())
        }
        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }

    #[test]
    fn a_failing_sink_is_reported_not_lost() {
        let f = filter_at(0.0);
        let mut w = SolutionWriter::new(Full { room: HEADER.len() + 1 + 10_000 }).unwrap();
        // Past the sink's room by many batches: the error must come back from write or finish.
        let written = (0..20 * BATCH).try_for_each(|_| w.write(&f));
        let error = match written {
            Err(e) => e,
            Ok(()) => w.finish().expect_err("finish must report the sink's error"),
        };
        assert_eq!(error.kind(), io::ErrorKind::StorageFull, "{error}");
    }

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
