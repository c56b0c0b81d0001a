//! How a recorded IMU sits in the vehicle: the rotation from its sensor axes into the body frame
//! FRD and the offset that puts its time stamps on the GNSS time base.

use crate::input::imu_csv::ImuCsvError;
use gins_fusion::imu::ImuSample;
use gins_fusion::Mat3;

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

    /// A row of the reader in the body frame: `Ok(None)` for a row the reader refused (its
    /// caller counts it; the reader logs it), an error when the file cannot be read.
    pub fn apply_row(&self, row: Result<ImuSample, ImuCsvError>) -> Result<Option<ImuSample>, ImuCsvError> {
        match row {
            Ok(s) => Ok(Some(self.apply(&s))),
            Err(e @ ImuCsvError::Io { .. }) => Err(e),
            Err(_) => Ok(None),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use gins_fusion::Vec3;

    #[test]
    fn mounting_rotates_and_shifts_and_refuses_a_non_rotation() {
        let m = Mounting::new(Some([[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]]), 0.5).unwrap();
        let s = ImuSample { t_s: 1.0, dt_s: 0.01, dtheta_b_rad: Vec3::new(1.0, 2.0, 3.0), dv_b_m_per_s: Vec3::new(0.0, 0.0, 0.098) };
        let b = m.apply(&s);
        assert_eq!((b.t_s, b.dtheta_b_rad, b.dv_b_m_per_s), (1.5, Vec3::new(-2.0, -1.0, -3.0), Vec3::new(0.0, 0.0, -0.098)));
        assert!(Mounting::new(Some([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 2.0]]), 0.0).is_err());
        assert!(Mounting::new(Some([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]]), 0.0).is_err(), "a reflection");
    }
}
