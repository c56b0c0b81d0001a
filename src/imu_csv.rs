//! The generic IMU CSV (../shared/data/README.md): one sample per line,
//! `t_s, accel_x, accel_y, accel_z (m/s²), gyro_x, gyro_y, gyro_z (rad/s)`, body axes FRD;
//! `#` starts a comment line. Read as a stream, one sample at a time, so a file of any length
//! is read in constant memory.
//!
//! Each row is a rate-type reading; it becomes an increment over the interval since the
//! previous row ([`gins_fusion::imu::ImuSample::from_rates`]), so the first row only starts
//! the clock. Rows whose time does not increase, or that follow a gap of more than
//! [`MAX_INTERVAL_S`], start the clock again and are reported, not integrated across.

use gins_fusion::imu::ImuSample;
use gins_fusion::{Mat3, Vec3};
use std::io::BufRead;
use std::path::{Path, PathBuf};

/// The longest interval integrated as one sample (s); longer is a gap in the recording.
pub const MAX_INTERVAL_S: f64 = 1.0;

/// A row that could not be used, with its place in the file.
#[derive(Debug, thiserror::Error)]
pub enum ImuCsvError {
    /// The file could not be opened or read.
    #[error("{path}: {source}")]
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

/// A streaming reader of the generic IMU CSV (module docs). Yields samples and row errors in
/// file order; an error ends nothing, the next row is read as usual.
pub struct ImuCsvReader<R> {
    input: R,
    path: PathBuf,
    line: usize,
    text: String,
    last_t_s: Option<f64>,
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
        Self { input, path: path.to_path_buf(), line: 0, text: String::new(), last_t_s: None }
    }

    fn row_error(&self, reason: &'static str, message: String) -> ImuCsvError {
        ImuCsvError::Row { path: self.path.clone(), line: self.line, reason, message }
    }

    /// Parse one row into (t, accel, gyro) without allocating.
    fn parse_row(&self, row: &str) -> Result<[f64; 7], ImuCsvError> {
        let mut v = [0.0; 7];
        let mut n = 0;
        for field in row.split(',') {
            if n == 7 {
                // Extra columns (temperature, counters) are allowed and ignored.
                break;
            }
            v[n] = field.trim().parse::<f64>().map_err(|_| self.row_error("not a number", format!("column {}: not a number: {:?}", n + 1, field.trim())))?;
            n += 1;
        }
        if n < 7 {
            return Err(self.row_error("too few columns", format!("{n} columns, 7 expected (t, accel xyz, gyro xyz)")));
        }
        if v.iter().any(|x| !x.is_finite()) {
            return Err(self.row_error("non-finite value", "non-finite value".into()));
        }
        Ok(v)
    }
}

impl<R: BufRead> Iterator for ImuCsvReader<R> {
    type Item = Result<ImuSample, ImuCsvError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            self.text.clear();
            match self.input.read_line(&mut self.text) {
                Ok(0) => return None,
                Ok(_) => {}
                Err(source) => return Some(Err(ImuCsvError::Io { path: self.path.clone(), source })),
            }
            self.line += 1;
            let row = self.text.trim();
            if row.is_empty() || row.starts_with('#') || row.starts_with(|c: char| c.is_ascii_alphabetic()) {
                // Blank, comment, or a header line.
                continue;
            }
            let v = match self.parse_row(row) {
                Ok(v) => v,
                Err(e) => return Some(Err(e)),
            };
            let previous = self.last_t_s.replace(v[0]);
            let Some(previous) = previous else { continue };
            let dt = v[0] - previous;
            if dt <= 0.0 {
                return Some(Err(self.row_error("time not increasing", format!("time {} s does not advance past {previous} s", v[0]))));
            }
            if dt > MAX_INTERVAL_S {
                return Some(Err(self.row_error("gap", format!("gap of {dt:.3} s before this row: not integrated across"))));
            }
            return Some(Ok(ImuSample::from_rates(v[0], dt, Vec3::new(v[4], v[5], v[6]), Vec3::new(v[1], v[2], v[3]))));
        }
    }
}

/// How a recorded IMU sits in the vehicle: the rotation C_bs from its sensor frame to the body
/// frame FRD (ω_b = C_bs·ω_s, f_b = C_bs·f_s) and the offset that puts its time stamps on the
/// GNSS time base.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mounting {
    /// Sensor → body.
    pub c_bs: Mat3,
    /// Added to IMU time stamps (s).
    pub time_offset_s: f64,
}

impl Mounting {
    /// From the rows of C_bs (default identity) and the offset; refuses a matrix that is not a
    /// rotation.
    pub fn new(rows: Option<[[f64; 3]; 3]>, time_offset_s: f64) -> anyhow::Result<Self> {
        let c_bs = rows.map_or_else(Mat3::identity, |r| Mat3::from_fn(|i, j| r[i][j]));
        let orthonormality = (c_bs * c_bs.transpose() - Mat3::identity()).abs().max();
        anyhow::ensure!(
            orthonormality < 1e-6 && c_bs.determinant() > 0.0,
            "sensor_to_body is not a rotation (|C·Cᵀ − I| = {orthonormality:.1e}, det {:.6})",
            c_bs.determinant()
        );
        anyhow::ensure!(time_offset_s.is_finite(), "imu_time_offset_s must be finite");
        Ok(Self { c_bs, time_offset_s })
    }

    /// The sample in the body frame on the GNSS time base.
    pub fn apply(&self, s: &ImuSample) -> ImuSample {
        ImuSample { t_s: s.t_s + self.time_offset_s, dt_s: s.dt_s, dtheta_b_rad: self.c_bs * s.dtheta_b_rad, dv_b_m_per_s: self.c_bs * s.dv_b_m_per_s }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read(text: &str) -> Vec<Result<ImuSample, ImuCsvError>> {
        ImuCsvReader::new(text.as_bytes(), Path::new("t.csv")).collect()
    }

    #[test]
    fn mounting_rotates_and_shifts_and_refuses_a_non_rotation() {
        let m = Mounting::new(Some([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]), 0.5).unwrap();
        let s = ImuSample { t_s: 1.0, dt_s: 0.01, dtheta_b_rad: Vec3::new(1.0, 2.0, 3.0), dv_b_m_per_s: Vec3::new(0.0, 0.0, 0.098) };
        let b = m.apply(&s);
        assert_eq!((b.t_s, b.dtheta_b_rad, b.dv_b_m_per_s), (1.5, Vec3::new(-2.0, -1.0, -3.0), Vec3::new(0.0, 0.0, -0.098)));
        assert!(Mounting::new(Some([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 2.0]]), 0.0).is_err());
        assert!(Mounting::new(Some([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]]), 0.0).is_err(), "a reflection");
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
}
