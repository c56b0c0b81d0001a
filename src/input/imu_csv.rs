//! Recorded IMU text files, read as a stream, one sample at a time, so a file of any length is
//! read in constant memory. One sample per line, comma- or whitespace-separated, `#` starts a
//! comment line, a line starting with a letter is a header. Two layouts ([`ImuLayout`]):
//!
//! - **rates** (the generic CSV of data/README.md):
//!   `t, accel_x, accel_y, accel_z, gyro_x, gyro_y, gyro_z` — in m/s² and rad/s, or in the
//!   file's own units (g, °/s, LSB counts, ms) with the factors of [`ImuUnits`]. Each row is a
//!   rate-type reading; it becomes an increment over the interval since the previous row
//!   ([`gins_fusion::imu::ImuSample::from_rates`]).
//! - **increments** (the KF-GINS / i2Nav text format): `t, dθ_x, dθ_y, dθ_z (rad), dv_x, dv_y,
//!   dv_z (m/s)`, each over the interval ending at t — used as they are, exact for coning and
//!   sculling compensation downstream.
//!
//! Either way the first row only starts the clock. Rows whose time does not increase, or that
//! follow a gap of more than [`MAX_INTERVAL_S`], start the clock again and are reported, not
//! integrated across. Axes are the sensor's; [`crate::input::mounting::Mounting`] rotates them
//! into the body frame.
//!
//! The time stamps are used as they are ([`ImuClock::AsLogged`]), or, for a rate file written
//! by a logger that polls a free-running sensor, rows that repeat the previous one are dropped
//! and the others put on the sensor's own clock ([`ImuClock::Polled`],
//! [`crate::input::sensor_clock`]), or rebuilt on the sensor's own sample grid with the samples no
//! read saw put back ([`ImuClock::SensorGrid`], [`crate::input::sensor_grid`]). A logger whose clock runs at the wrong rate stamps the rows
//! increasingly late or early; [`ImuCsvReader::with_clock_drift`] takes that rate error out
//! (about the first row) before anything else sees the times, so the rates are integrated over
//! the true intervals.
//!
//! The reader splits its rows itself rather than with the csv crate, whose single delimiter
//! does not read the whitespace-padded layouts (KF-GINS increments files), and it reads the
//! plain decimals IMU logs are written in by [`scan_decimal`] before falling back to
//! `str::parse`: parsing is a share of a replay pass that this fast path measurably shortens,
//! bit for bit the same numbers (tested below).

use crate::input::sensor_clock::{Clocked, PolledClock};
use crate::input::sensor_grid::{GridCounts, GridSample, SensorGrid};
use gins_fusion::imu::ImuSample;
use gins_fusion::Vec3;
use std::collections::VecDeque;
use std::io::BufRead;
use std::path::{Path, PathBuf};

/// The longest interval integrated as one sample (s); longer is a gap in the recording.
pub const MAX_INTERVAL_S: f64 = 1.0;

/// A row that could not be used, with its place in the file.
#[derive(Debug, thiserror::Error)]
pub enum ImuCsvError {
    /// The file could not be opened or read (the cause follows in the error's chain).
    #[error("{path}: cannot read")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A row that is not seven numbers, or whose time does not advance.
    #[error("{path}:{line}: {message}")]
    Row {
        /// The file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// A stable short key for counters.
        reason: &'static str,
        /// What is wrong.
        message: String,
    },
}

/// What the columns of an IMU file hold (module docs).
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ImuLayout {
    /// `t, accel xyz, gyro xyz`: rate-type readings.
    #[default]
    Rates,
    /// `t, dθ xyz (rad), dv xyz (m/s)`: increments over the interval ending at t (KF-GINS).
    Increments,
}

/// Where the sample times and intervals of a rate file come from (module docs).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ImuClock {
    /// The time stamps as logged.
    #[default]
    AsLogged,
    /// The rows are reads of a polled, free-running sensor ([`crate::input::sensor_clock`]).
    Polled,
    /// As `Polled`, and the samples no read saw restored on the sensor's grid
    /// ([`crate::input::sensor_grid`]).
    SensorGrid,
}

/// [`ImuClock::Polled`] asked of an increments file, which carries its own intervals.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("imu_clock = \"polled\" or \"sensor_grid\" applies to rate files, not to increments")]
pub struct ClockNotApplicable;

impl ImuClock {
    /// Whether this clock can time a file of `layout`.
    pub fn check(self, layout: ImuLayout) -> Result<(), ClockNotApplicable> {
        if self != ImuClock::AsLogged && layout != ImuLayout::Rates {
            return Err(ClockNotApplicable);
        }
        Ok(())
    }
}

/// A clock drift that is not a finite number of ppm under [`MAX_CLOCK_DRIFT_PPM`].
#[derive(Debug, Clone, Copy, PartialEq, thiserror::Error)]
#[error("imu_clock_drift_ppm = {0}: must be finite and within ±{MAX_CLOCK_DRIFT_PPM} ppm")]
pub struct ClockDriftInvalid(pub f64);

/// The largest clock drift taken (ppm): 1 %; a time base further off is not a clock error.
pub const MAX_CLOCK_DRIFT_PPM: f64 = 10_000.0;

/// Takes a clock drift out of the time stamps: t = t₀ + (t_file − t₀) / (1 + d·10⁻⁶), with t₀
/// the first row's time (module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
struct DriftCorrection {
    rate: f64,
    first_t_s: Option<f64>,
}

impl DriftCorrection {
    fn apply(&mut self, t_s: f64) -> f64 {
        let t0 = *self.first_t_s.get_or_insert(t_s);
        t0 + (t_s - t0) / self.rate
    }
}

/// Factors from a file's units to SI: value_SI = value_file × factor (e.g. g → m/s²:
/// 9.80665; °/s → rad/s: π/180; an LSB count: the datasheet's sensitivity; ms → s: 0.001).
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImuUnits {
    /// Time column → s.
    #[serde(default = "crate::config::one")]
    pub time_to_s: f64,
    /// Accelerometer columns → m/s² (rates) or m/s (increments).
    #[serde(default = "crate::config::one")]
    pub accel_to_si: f64,
    /// Gyro columns → rad/s (rates) or rad (increments).
    #[serde(default = "crate::config::one")]
    pub gyro_to_si: f64,
}

impl Default for ImuUnits {
    fn default() -> Self {
        Self { time_to_s: 1.0, accel_to_si: 1.0, gyro_to_si: 1.0 }
    }
}

impl ImuUnits {
    /// Every factor finite and non-zero.
    pub fn validate(&self) -> anyhow::Result<()> {
        for (name, v) in [("time_to_s", self.time_to_s), ("accel_to_si", self.accel_to_si), ("gyro_to_si", self.gyro_to_si)] {
            anyhow::ensure!(v.is_finite() && v != 0.0, "imu_units.{name} = {v}: must be a finite, non-zero factor");
        }
        Ok(())
    }
}

/// How an IMU file is to be read — layout, units, clock and clock drift, as a dataset
/// configuration or the daemon's replay source gives them — applied in one place.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ImuFormat {
    /// What the columns hold.
    pub layout: ImuLayout,
    /// Factors to SI.
    pub units: ImuUnits,
    /// Where the sample times come from.
    pub clock: ImuClock,
    /// How fast the time stamps run against GNSS time (ppm, [`ImuCsvReader::with_clock_drift`]).
    pub clock_drift_ppm: f64,
}

impl ImuFormat {
    /// Open `path` to be read this way; a setting that cannot apply (a zero unit factor, a
    /// polled increments file, a drift out of range) is refused before anything is read.
    pub fn open(&self, path: &Path) -> anyhow::Result<ImuCsvReader<std::io::BufReader<std::fs::File>>> {
        use anyhow::Context;
        let named = || path.display().to_string();
        self.units.validate().with_context(named)?;
        let reader = ImuCsvReader::open(path)?.with_format(self.layout, self.units);
        reader.with_clock(self.clock).with_context(named)?.with_clock_drift(self.clock_drift_ppm).with_context(named)
    }
}

/// A streaming reader of recorded IMU files (module docs). Yields samples and row errors in
/// file order; an error ends nothing, the next row is read as usual.
pub struct ImuCsvReader<R> {
    input: R,
    path: PathBuf,
    line: usize,
    text: Vec<u8>,
    last_t_s: Option<f64>,
    layout: ImuLayout,
    units: ImuUnits,
    timing: Timing,
    /// What the grid has released, in file order with the row errors between.
    queue: VecDeque<Result<ImuSample, ImuCsvError>>,
    drift: Option<DriftCorrection>,
    bytes: u64,
}

impl ImuCsvReader<std::io::BufReader<std::fs::File>> {
    /// Open a file.
    pub fn open(path: &Path) -> Result<Self, ImuCsvError> {
        let file = std::fs::File::open(path).map_err(|source| ImuCsvError::Io { path: path.to_path_buf(), source })?;
        Ok(Self::new(std::io::BufReader::with_capacity(1 << 16, file), path))
    }
}

impl<R: BufRead> ImuCsvReader<R> {
    /// Read from any buffered input; `path` names it in errors.
    pub fn new(input: R, path: &Path) -> Self {
        Self { input, path: path.to_path_buf(), line: 0, text: Vec::new(), last_t_s: None, layout: ImuLayout::Rates, units: ImuUnits::default(), timing: Timing::AsLogged, queue: VecDeque::new(), drift: None, bytes: 0 }
    }

    /// Read `layout` in `units` (default: rates in SI).
    pub fn with_format(mut self, layout: ImuLayout, units: ImuUnits) -> Self {
        self.layout = layout;
        self.units = units;
        self
    }

    /// Take the sample times from `clock`; [`ImuClock::Polled`] and [`ImuClock::SensorGrid`]
    /// apply to rate files only (an increment already carries its own interval).
    pub fn with_clock(mut self, clock: ImuClock) -> Result<Self, ClockNotApplicable> {
        clock.check(self.layout)?;
        self.timing = match clock {
            ImuClock::AsLogged => Timing::AsLogged,
            ImuClock::Polled => Timing::Polled(PolledClock::new()),
            ImuClock::SensorGrid => Timing::Grid(SensorGrid::new()),
        };
        Ok(self)
    }

    /// The file's time stamps run fast against GNSS time by `ppm` parts per million (slow if
    /// negative): rows the logger stamped t_file are at t₀ + (t_file − t₀) / (1 + ppm·10⁻⁶), t₀
    /// the first row's time. Zero leaves the times as they are.
    pub fn with_clock_drift(mut self, ppm: f64) -> Result<Self, ClockDriftInvalid> {
        if !(ppm.is_finite() && ppm.abs() <= MAX_CLOCK_DRIFT_PPM) {
            return Err(ClockDriftInvalid(ppm));
        }
        self.drift = (ppm != 0.0).then_some(DriftCorrection { rate: 1.0 + ppm * 1e-6, first_t_s: None });
        Ok(self)
    }

    /// Rows dropped so far because they repeat the previous row ([`ImuClock::Polled`],
    /// [`ImuClock::SensorGrid`]).
    pub fn repeated_rows(&self) -> u64 {
        match &self.timing {
            Timing::AsLogged => 0,
            Timing::Polled(clock) => clock.repeated,
            Timing::Grid(grid) => grid.repeated(),
        }
    }

    /// What the sensor grid restored so far ([`ImuClock::SensorGrid`]; zeros otherwise).
    pub fn restored_samples(&self) -> GridCounts {
        match &self.timing {
            Timing::Grid(grid) => grid.counts,
            _ => GridCounts::default(),
        }
    }

    /// Bytes read so far (for progress).
    pub fn bytes_read(&self) -> u64 {
        self.bytes
    }

    fn row_error(&self, reason: &'static str, message: String) -> ImuCsvError {
        ImuCsvError::Row { path: self.path.clone(), line: self.line, reason, message }
    }

    /// Parse one row into (t, accel, gyro) without allocating, in one pass: each field is
    /// read as it is scanned for its end ([`scan_decimal`]).
    fn parse_row(&self, row: &[u8]) -> Result<[f64; 7], ImuCsvError> {
        let mut v = [0.0; 7];
        let mut n = 0;
        let mut at = 0;
        // Extra columns (temperature, counters) are allowed and ignored.
        while n < 7 {
            while at < row.len() && is_separator(row[at]) {
                at += 1;
            }
            if at == row.len() {
                break;
            }
            let (value, len) = scan_decimal(&row[at..]);
            let field = &row[at..at + len];
            at += len;
            v[n] = match value {
                Some(x) => x,
                None => {
                    let text = String::from_utf8_lossy(field);
                    text.parse::<f64>().map_err(|_| self.row_error("not a number", format!("column {}: not a number: {text:?}", n + 1)))?
                }
            };
            n += 1;
        }
        if n < 7 {
            let expected = match self.layout {
                ImuLayout::Rates => "t, accel xyz, gyro xyz",
                ImuLayout::Increments => "t, dtheta xyz, dv xyz",
            };
            return Err(self.row_error("too few columns", format!("{n} columns, 7 expected ({expected})")));
        }
        if v.iter().any(|x| !x.is_finite()) {
            return Err(self.row_error("non-finite value", "non-finite value".into()));
        }
        Ok(v)
    }
}

/// A column separator: a comma or ASCII whitespace.
fn is_separator(c: u8) -> bool {
    c == b',' || c.is_ascii_whitespace()
}

/// `field` read as a plain decimal ([`scan_decimal`]), when it is one whole.
#[cfg(test)]
fn plain_decimal(field: &[u8]) -> Option<f64> {
    match scan_decimal(field) {
        (value, len) if len == field.len() => value,
        _ => None,
    }
}

/// The field at the start of `text`, up to the first separator or the end: its length, and
/// its value when it is a plain decimal — an optional sign, then at most 19 digits with at
/// most one point, nothing else: the form IMU logs are written in — whose digits make an
/// integer m ≤ 2^53, read exactly as `str::parse` would: m / 10^k (k ≤ 22) is one correctly
/// rounded division of two exactly represented numbers (Clinger's fast path, Clinger 1990,
/// "How to read floating point numbers accurately"). `None` for any other field, which the
/// caller hands to `str::parse`. At most 19 digits, m cannot wrap; the digits are counted from
/// the length, not one by one.
fn scan_decimal(text: &[u8]) -> (Option<f64>, usize) {
    const POW10: [f64; 23] = [1e0, 1e1, 1e2, 1e3, 1e4, 1e5, 1e6, 1e7, 1e8, 1e9, 1e10, 1e11, 1e12, 1e13, 1e14, 1e15, 1e16, 1e17, 1e18, 1e19, 1e20, 1e21, 1e22];
    let (negative, start) = match text.first() {
        Some(b'-') => (true, 1),
        Some(b'+') => (false, 1),
        _ => (false, 0),
    };
    let (mut m, mut point_at, mut plain) = (0u64, None, true);
    let mut len = start;
    while let Some(&c) = text.get(len) {
        let digit = c.wrapping_sub(b'0');
        if digit < 10 {
            m = m.wrapping_mul(10).wrapping_add(u64::from(digit));
        } else if c == b'.' && point_at.is_none() {
            point_at = Some(len);
        } else if is_separator(c) {
            break;
        } else {
            plain = false;
        }
        len += 1;
    }
    let digits = len - start - usize::from(point_at.is_some());
    let fraction_digits = point_at.map_or(0, |p| len - p - 1);
    if !plain || digits == 0 || digits > 19 || m > 1 << 53 || fraction_digits >= POW10.len() {
        return (None, len);
    }
    let x = m as f64 / POW10[fraction_digits];
    (Some(if negative { -x } else { x }), len)
}

impl<R: BufRead> Iterator for ImuCsvReader<R> {
    type Item = Result<ImuSample, ImuCsvError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if let Some(item) = self.queue.pop_front() {
                return Some(item);
            }
            self.text.clear();
            match self.input.read_until(b'\n', &mut self.text) {
                Ok(0) => {
                    let Timing::Grid(grid) = &mut self.timing else { return None };
                    if grid.is_empty() {
                        return None;
                    }
                    grid.finish();
                    drain(grid, &mut self.queue);
                    continue;
                }
                Ok(n) => self.bytes += n as u64,
                Err(source) => return Some(Err(ImuCsvError::Io { path: self.path.clone(), source })),
            }
            self.line += 1;
            let row = self.text.trim_ascii();
            if row.first().is_none_or(|c| *c == b'#' || c.is_ascii_alphabetic()) {
                // Blank, comment, or a header line.
                continue;
            }
            let mut v = match self.parse_row(row) {
                Ok(v) => v,
                Err(e) => return Some(Err(e)),
            };
            let u = self.units;
            v[0] *= u.time_to_s;
            if let Some(drift) = &mut self.drift {
                v[0] = drift.apply(v[0]);
            }
            let (first, second) = match self.layout {
                // Rates: accel then gyro; increments: Δθ then Δv.
                ImuLayout::Rates => (u.accel_to_si, u.gyro_to_si),
                ImuLayout::Increments => (u.gyro_to_si, u.accel_to_si),
            };
            v[1..4].iter_mut().for_each(|x| *x *= first);
            v[4..7].iter_mut().for_each(|x| *x *= second);
            let values = [v[1], v[2], v[3], v[4], v[5], v[6]];
            let previous = self.last_t_s.replace(v[0]);
            let Some(previous) = previous else {
                match &mut self.timing {
                    Timing::AsLogged => {}
                    Timing::Polled(clock) => _ = clock.push(v[0], values),
                    Timing::Grid(grid) => grid.push(v[0], values),
                }
                continue;
            };
            let dt = v[0] - previous;
            if dt <= 0.0 || dt > MAX_INTERVAL_S {
                let error = if dt <= 0.0 {
                    self.row_error("time not increasing", format!("time {} s does not advance past {previous} s", v[0]))
                } else {
                    self.row_error("gap", format!("gap of {dt:.3} s before this row: not integrated across"))
                };
                // This row starts the clock again; the grid releases the rows before it first.
                match &mut self.timing {
                    Timing::AsLogged => {}
                    Timing::Polled(clock) => {
                        clock.restart();
                        clock.push(v[0], values);
                    }
                    Timing::Grid(grid) => {
                        grid.restart();
                        drain(grid, &mut self.queue);
                        grid.push(v[0], values);
                    }
                }
                self.queue.push_back(Err(error));
                continue;
            }
            let (t, dt) = match &mut self.timing {
                Timing::AsLogged => (v[0], dt),
                Timing::Polled(clock) => match clock.push(v[0], values) {
                    Clocked::Repeated | Clocked::Started => continue,
                    Clocked::Sample { t_s, dt_s } => (t_s, dt_s),
                },
                Timing::Grid(grid) => {
                    grid.push(v[0], values);
                    drain(grid, &mut self.queue);
                    continue;
                }
            };
            v[0] = t;
            return Some(Ok(match self.layout {
                ImuLayout::Rates => ImuSample::from_rates(v[0], dt, Vec3::new(v[4], v[5], v[6]), Vec3::new(v[1], v[2], v[3])),
                ImuLayout::Increments => ImuSample { t_s: v[0], dt_s: dt, dtheta_b_rad: Vec3::new(v[1], v[2], v[3]), dv_b_m_per_s: Vec3::new(v[4], v[5], v[6]) },
            }));
        }
    }
}

/// Where the reader takes a row's time and interval from ([`ImuClock`]).
enum Timing {
    AsLogged,
    Polled(PolledClock),
    Grid(SensorGrid),
}

/// Move what the grid has released to the reader's queue, as increments.
fn drain(grid: &mut SensorGrid, queue: &mut VecDeque<Result<ImuSample, ImuCsvError>>) {
    while let Some(GridSample { t_s, dt_s, values: v, .. }) = grid.pop() {
        queue.push_back(Ok(ImuSample::from_rates(t_s, dt_s, Vec3::new(v[3], v[4], v[5]), Vec3::new(v[0], v[1], v[2]))));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The fast path reads every plain decimal exactly as `str::parse` does, and leaves the
    /// rest (exponents, digits beyond 2^53 or beyond 19, words, stray characters) to it.
    #[test]
    fn plain_decimals_read_as_str_parse_does() {
        let fall_back = ["1e3", "9007199254740993", "12345678901234567890123456", "000000000000000000000000012.5", "0.000000000000000000001", "nan", "inf", "1.2.3", "-", ".", "", "12a", "0x10"];
        for s in ["0", "-0", "1.137571", "-0.006266", "243261.8540", "+9.80665", "123456789012345", "1234567890123456", "9007199254740992", "0.0000000000000001", ".5", "5.", "-.25"].iter().chain(&fall_back) {
            match plain_decimal(s.as_bytes()) {
                Some(x) => assert!(!fall_back.contains(s) && x.to_bits() == s.parse::<f64>().unwrap().to_bits(), "{s}"),
                None => assert!(fall_back.contains(s), "{s} fell back"),
            }
        }
        // A field ends at the first separator, read or not.
        for (text, value, len) in [("1.5,2", Some(1.5), 3), ("-0.25 7", Some(-0.25), 5), ("1e3\t4", None, 3), ("12a,", None, 3), ("7", Some(7.0), 1)] {
            assert_eq!(scan_decimal(text.as_bytes()), (value, len), "{text}");
        }
    }

    proptest::proptest! {
        /// Any value printed with 0–9 decimals reads back bit for bit as `str::parse` reads it.
        #[test]
        fn printed_values_read_back_as_str_parse_does(x in -1e6f64..1e6, decimals in 0usize..10) {
            let s = format!("{x:.decimals$}");
            if let Some(v) = plain_decimal(s.as_bytes()) {
                proptest::prop_assert_eq!(v.to_bits(), s.parse::<f64>().unwrap().to_bits(), "{}", s);
            }
        }
    }

    fn read(text: &str) -> Vec<Result<ImuSample, ImuCsvError>> {
        ImuCsvReader::new(text.as_bytes(), Path::new("t.csv")).collect()
    }

    #[test]
    fn rows_become_increments_over_the_previous_interval() {
        let out = read("# comment\nt,ax,ay,az,gx,gy,gz\n0.00,0,0,-9.8,0.1,0,0\n0.01,1,0,-9.8,0.2,0,0,25.0\n");
        assert_eq!(out.len(), 1);
        let s = out[0].as_ref().unwrap();
        assert!((s.dt_s - 0.01).abs() < 1e-12 && s.t_s == 0.01);
        assert!((s.dv_b_m_per_s - Vec3::new(0.01, 0.0, -0.098)).norm() < 1e-12);
        assert!((s.dtheta_b_rad.x - 0.002).abs() < 1e-12);
    }

    /// The same motion in the three forms — SI rates; rates in g, °/s and milliseconds,
    /// whitespace-separated; KF-GINS increments (Δθ before Δv) — gives the same samples.
    #[test]
    fn raw_units_and_increments_read_as_the_si_rates() {
        let si = read("0.00,0,0,-9.8,0.1,0,0\n0.01,1,0,-9.8,0.2,0,-0.3\n0.02,0.5,0.25,-9.7,0.0,0.1,0\n");
        let (g, deg) = (9.80665, std::f64::consts::PI / 180.0);
        let raw_text: String = [(0.0, [0.0, 0.0, -9.8], [0.1, 0.0, 0.0]), (10.0, [1.0, 0.0, -9.8], [0.2, 0.0, -0.3]), (20.0, [0.5, 0.25, -9.7], [0.0, 0.1, 0.0])]
            .iter()
            .map(|(t_ms, f, w)| format!("{t_ms} {} {} {}  {} {} {}\n", f[0] / g, f[1] / g, f[2] / g, w[0] / deg, w[1] / deg, w[2] / deg))
            .collect();
        let raw: Vec<_> = ImuCsvReader::new(raw_text.as_bytes(), Path::new("raw.txt"))
            .with_format(ImuLayout::Rates, ImuUnits { time_to_s: 1e-3, accel_to_si: g, gyro_to_si: deg })
            .collect();
        let inc_text: String = si
            .iter()
            .map(|s| s.as_ref().unwrap())
            .map(|s| format!("{},{},{},{},{},{},{}\n", s.t_s, s.dtheta_b_rad.x, s.dtheta_b_rad.y, s.dtheta_b_rad.z, s.dv_b_m_per_s.x, s.dv_b_m_per_s.y, s.dv_b_m_per_s.z))
            .collect();
        // The first increment row only starts the clock, as the first rate row does.
        let inc: Vec<_> = ImuCsvReader::new(format!("0.00,0,0,0,0,0,0\n{inc_text}").as_bytes(), Path::new("kf-gins.txt")).with_format(ImuLayout::Increments, ImuUnits::default()).collect();
        assert_eq!(si.len(), 2);
        for other in [&raw, &inc] {
            assert_eq!(other.len(), si.len());
            for (a, b) in si.iter().zip(other.iter()) {
                let (a, b) = (a.as_ref().unwrap(), b.as_ref().unwrap());
                assert!((a.t_s - b.t_s).abs() < 1e-12 && (a.dt_s - b.dt_s).abs() < 1e-12, "{a:?} {b:?}");
                assert!((a.dtheta_b_rad - b.dtheta_b_rad).norm() < 1e-12 && (a.dv_b_m_per_s - b.dv_b_m_per_s).norm() < 1e-12, "{a:?} {b:?}");
            }
        }
        assert!(ImuUnits { time_to_s: 1.0, accel_to_si: 0.0, gyro_to_si: 1.0 }.validate().is_err());
    }

    /// A logger clock 500 ppm fast stamps row k at 100 + 0.01·k·1.0005 s: with the drift taken
    /// out the rows are 10 ms apart again, from the first row's time, and each rate is
    /// integrated over 10 ms; a drift that is not a clock's is refused.
    #[test]
    fn a_clock_drift_is_taken_out_about_the_first_row() {
        let text: String = (0..=100).map(|k| format!("{:.9},0,0,-9.8,0.2,0,0\n", 100.0 + 0.01 * k as f64 * 1.0005)).collect();
        let fast: Vec<ImuSample> = ImuCsvReader::new(text.as_bytes(), Path::new("d.csv")).map(Result::unwrap).collect();
        let fixed: Vec<ImuSample> = ImuCsvReader::new(text.as_bytes(), Path::new("d.csv")).with_clock_drift(500.0).unwrap().map(Result::unwrap).collect();
        assert_eq!(fixed.len(), 100);
        assert!((fast[99].t_s - 101.0005).abs() < 1e-9 && (fast[0].dt_s - 0.010005).abs() < 1e-9, "as stamped: {:?}", fast[99]);
        for (k, s) in fixed.iter().enumerate() {
            assert!((s.t_s - (100.0 + 0.01 * (k + 1) as f64)).abs() < 1e-9 && (s.dt_s - 0.01).abs() < 1e-9, "{k}: {s:?}");
            assert!((s.dtheta_b_rad.x - 0.002).abs() < 1e-12, "{k}: {s:?}");
        }
        for bad in [f64::NAN, f64::INFINITY, 2.0e4, -2.0e4] {
            assert!(ImuCsvReader::new(text.as_bytes(), Path::new("d.csv")).with_clock_drift(bad).is_err_and(|e| e.to_string().contains("imu_clock_drift_ppm")), "{bad}");
        }
    }

    #[test]
    fn bad_rows_name_the_line_and_reading_goes_on() {
        let out = read("0,0,0,-9.8,0,0,0\n0.01,0,0,x,0,0,0\n0.01,0,0,-9.8,0,0,0\n0.01,0,0,-9.8,0,0,0\n0.02,1,2\n5.0,0,0,-9.8,0,0,0\n5.01,0,0,-9.8,0,0,0\n");
        let msgs: Vec<String> = out.iter().map(|r| r.as_ref().map_or_else(|e| e.to_string(), |s| format!("ok {}", s.t_s))).collect();
        assert_eq!(msgs[0], "t.csv:2: column 4: not a number: \"x\"");
        assert_eq!(msgs[1], "ok 0.01");
        assert!(msgs[2].starts_with("t.csv:4: time 0.01 s does not advance"), "{msgs:?}");
        assert!(msgs[3].starts_with("t.csv:5: 3 columns"), "{msgs:?}");
        assert!(msgs[4].starts_with("t.csv:6: gap of 4.990 s"), "{msgs:?}");
        assert_eq!(msgs[5], "ok 5.01");
    }

    /// With `imu_clock = "polled"` a row that repeats the previous one is dropped and counted,
    /// the interval of the next sample comes from the sensor's clock (the line through the
    /// samples so far, at the start), a time step is reported and starts that clock again
    /// from its row, and an increments file is refused.
    #[test]
    fn a_polled_sensors_repeated_rows_are_dropped() {
        let text = "0.000,0,0,-9.8,0.1,0,0\n0.010,0,0,-9.8,0.2,0,0\n0.018,0,0,-9.8,0.2,0,0\n0.030,0,0,-9.8,0.3,0,0\n0.020,0,0,-9.8,0.4,0,0\n0.040,0,0,-9.8,0.5,0,0\n";
        let mut reader = ImuCsvReader::new(text.as_bytes(), Path::new("p.csv")).with_clock(ImuClock::Polled).unwrap();
        let out: Vec<_> = reader.by_ref().collect();
        assert_eq!(reader.repeated_rows(), 1);
        assert_eq!(out.len(), 4, "{out:?}");
        let s = out[0].as_ref().unwrap();
        assert!((s.t_s - 0.010).abs() < 1e-12 && (s.dt_s - 0.010).abs() < 1e-12, "{s:?}");
        let s = out[1].as_ref().unwrap();
        // The row at 0.030 s after the dropped one at 0.018 s: the sensor's clock, not 0.012 s.
        assert!((s.dtheta_b_rad.x - 0.3 * s.dt_s).abs() < 1e-15 && (s.dt_s - 0.012).abs() > 1e-3, "{s:?}");
        assert!(out[2].as_ref().is_err_and(|e| e.to_string().contains("does not advance")), "{out:?}");
        let s = out[3].as_ref().unwrap();
        assert!((s.t_s - 0.040).abs() < 1e-12 && (s.dt_s - 0.020).abs() < 1e-12, "from the row at 0.020 s: {s:?}");
        let increments = ImuCsvReader::new(text.as_bytes(), Path::new("p.csv")).with_format(ImuLayout::Increments, ImuUnits::default()).with_clock(ImuClock::Polled);
        assert!(increments.is_err_and(|e| e.to_string().contains("imu_clock")));
    }

    /// With `imu_clock = "sensor_grid"` the grid holds rows back, yet every row comes out, in
    /// file order: the samples before a time step, then its error, then the samples after it,
    /// and the rest at the end of the file; the repeat is dropped and counted.
    #[test]
    fn the_sensor_grid_releases_every_row_in_file_order() {
        let mut text = String::new();
        for k in 0..60 {
            text += &format!("{:.3},0,0,-9.8,{},0,0\n", 0.01 * f64::from(k), 0.001 * f64::from(k % 7));
        }
        text += "0.100,0,0,-9.8,0.5,0,0\n";
        for k in 0..40 {
            let gyro = if k == 20 { 0.019 } else { 0.001 * f64::from(k) };
            text += &format!("{:.3},0,0,-9.8,{gyro},0,0\n", 0.11 + 0.01 * f64::from(k));
        }
        let mut reader = ImuCsvReader::new(text.as_bytes(), Path::new("g.csv")).with_clock(ImuClock::SensorGrid).unwrap();
        let out: Vec<_> = reader.by_ref().collect();
        assert_eq!(reader.repeated_rows(), 1, "the row at k = 20 repeats k = 19");
        let step = out.iter().position(Result::is_err).expect("the time step is reported");
        assert!(out[step].as_ref().is_err_and(|e| e.to_string().contains("does not advance")));
        assert_eq!(step, 59, "the 59 samples before the step (the first row starts the clock) come first");
        // After the step: its row starts the clock again; 40 rows, one a repeat.
        assert_eq!(out.len() - step - 1, 39, "{} after the step", out.len() - step - 1);
        assert!(out.iter().filter_map(|r| r.as_ref().ok()).collect::<Vec<_>>().windows(2).enumerate().all(|(i, w)| i + 1 == step || w[1].t_s > w[0].t_s));
        assert_eq!(reader.restored_samples().restored, 0, "too little history to restore anything");
    }
}
