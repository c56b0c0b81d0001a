//! GPS time: week number and time of week from calendar dates.
//!
//! GPS time started 1980-01-06 00:00:00 (UTC = GPST then) and has no leap seconds; UTC has
//! fallen behind it by one second at each leap second since ([`LEAP_SECONDS`], from the IERS
//! Bulletin C announcements: GPST − UTC = TAI − UTC − 19 s). Times that a receiver gives only
//! in UTC (NMEA, a UTC `.pos`, UBX's calendar date) are converted with the count in force on
//! their date ([`gps_minus_utc_s`]), and GPS times written out as UTC likewise
//! ([`gps_minus_utc_at_gpst_s`]).

/// The UTC dates (year, month, day) from whose 00:00:00 GPST − UTC took each value (s): a leap
/// second was inserted at the end of the day before. None has been announced since
/// 2017-01-01.
pub const LEAP_SECONDS: [((i32, u32, u32), f64); 18] = [
    ((1981, 7, 1), 1.0),
    ((1982, 7, 1), 2.0),
    ((1983, 7, 1), 3.0),
    ((1985, 7, 1), 4.0),
    ((1988, 1, 1), 5.0),
    ((1990, 1, 1), 6.0),
    ((1991, 1, 1), 7.0),
    ((1992, 7, 1), 8.0),
    ((1993, 7, 1), 9.0),
    ((1994, 7, 1), 10.0),
    ((1996, 1, 1), 11.0),
    ((1997, 7, 1), 12.0),
    ((1999, 1, 1), 13.0),
    ((2006, 1, 1), 14.0),
    ((2009, 1, 1), 15.0),
    ((2012, 7, 1), 16.0),
    ((2015, 7, 1), 17.0),
    ((2017, 1, 1), 18.0),
];

/// GPST − UTC (s) on a UTC date ([`LEAP_SECONDS`]); 0 before the first leap second.
pub fn gps_minus_utc_s(year: i32, month: u32, day: u32) -> f64 {
    let date = (year, month, day);
    LEAP_SECONDS.iter().rev().find(|(from, _)| date >= *from).map_or(0.0, |(_, leap)| *leap)
}

/// GPST − UTC (s) at a GPS time given as seconds since the GPS epoch: each leap second's
/// date moved onto GPS time (its UTC midnight is the new count's seconds later in GPST).
pub fn gps_minus_utc_at_gpst_s(seconds_since_gps_epoch: f64) -> f64 {
    let starts_at = |&((y, m, d), leap): &((i32, u32, u32), f64)| (days_from_civil(y, m, d) - GPS_EPOCH_DAYS) as f64 * 86_400.0 + leap;
    LEAP_SECONDS.iter().rev().find(|entry| seconds_since_gps_epoch >= starts_at(entry)).map_or(0.0, |(_, leap)| *leap)
}
/// Seconds in a GPS week.
pub const SECONDS_PER_WEEK: f64 = 604_800.0;

/// Days from 1970-01-01 to a proleptic Gregorian date (H. Hinnant's `days_from_civil`).
pub fn days_from_civil(year: i32, month: u32, day: u32) -> i64 {
    let y = i64::from(year) - i64::from(month <= 2);
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let m = i64::from(month);
    let doy = (153 * (if m > 2 { m - 3 } else { m + 9 }) + 2) / 5 + i64::from(day) - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// Days from 1970-01-01 to the GPS epoch 1980-01-06.
const GPS_EPOCH_DAYS: i64 = 3657;

/// A GPS time: week and seconds into the week.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct GpsTime {
    /// GPS week (continuous, not modulo 1024).
    pub week: u32,
    /// Seconds of week, [0, 604800).
    pub tow_s: f64,
}

impl GpsTime {
    /// From a GPST calendar date and time of day (s). `None` before the GPS epoch.
    pub fn from_gpst(year: i32, month: u32, day: u32, seconds_of_day: f64) -> Option<Self> {
        if !seconds_of_day.is_finite() {
            return None;
        }
        // Whole days and seconds are kept apart so the time of week keeps its sub-microsecond
        // digits (a total in seconds since 1980 would round them to 2·10⁻⁷ s).
        let extra_days = (seconds_of_day / 86_400.0).floor();
        let days = days_from_civil(year, month, day) - GPS_EPOCH_DAYS + extra_days as i64;
        if days < 0 {
            return None;
        }
        let sod = seconds_of_day - extra_days * 86_400.0;
        Some(Self { week: (days / 7) as u32, tow_s: (days % 7) as f64 * 86_400.0 + sod })
    }

    /// From a UTC calendar date and time of day (s), with the leap seconds in force on that
    /// date ([`gps_minus_utc_s`]).
    pub fn from_utc(year: i32, month: u32, day: u32, seconds_of_day: f64) -> Option<Self> {
        Self::from_gpst(year, month, day, seconds_of_day + gps_minus_utc_s(year, month, day))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_gps_times() {
        assert_eq!(days_from_civil(1970, 1, 1), 0);
        assert_eq!(days_from_civil(1980, 1, 6), GPS_EPOCH_DAYS);
        // The data README: the drive is in GPS week 2374, starting at TOW ≈ 243261.85 s
        // (2025-07-08 19:34:21.854 GPST, a Tuesday).
        let t = GpsTime::from_gpst(2025, 7, 8, 19.0 * 3600.0 + 34.0 * 60.0 + 21.854).unwrap();
        assert_eq!(t.week, 2374);
        assert!((t.tow_s - 243_261.854).abs() < 1e-6, "{}", t.tow_s);
        // Week 2381 for the walk (2025-08-28).
        assert_eq!(GpsTime::from_gpst(2025, 8, 28, 0.0).unwrap().week, 2381);
        // UTC is 18 s behind.
        let u = GpsTime::from_utc(2025, 7, 8, 19.0 * 3600.0 + 34.0 * 60.0 + 3.854).unwrap();
        assert!((u.tow_s - 243_261.854).abs() < 1e-6);
        assert!(GpsTime::from_gpst(1979, 12, 31, 0.0).is_none());
        // The fraction survives exactly as written.
        assert_eq!(GpsTime::from_gpst(2025, 7, 8, 70_465.499).unwrap().tow_s, 2.0 * 86_400.0 + 70_465.499);
        // Seconds past midnight roll into the next day (UTC + 18 s near midnight).
        let t = GpsTime::from_utc(2025, 7, 12, 86_399.0).unwrap();
        assert_eq!((t.week, t.tow_s), (2375, 17.0));
    }

    #[test]
    fn leap_seconds_go_by_date() {
        // GPST − UTC: 16 s before 2015-07-01, 17 s until 2017-01-01, 18 s since; none at the
        // GPS epoch (IERS Bulletin C).
        for ((y, m, d), leap) in [((2015, 3, 14), 16.0), ((2015, 6, 30), 16.0), ((2015, 7, 1), 17.0), ((2016, 7, 15), 17.0), ((2018, 5, 2), 18.0), ((1980, 1, 6), 0.0), ((1981, 7, 1), 1.0)] {
            assert_eq!(gps_minus_utc_s(y, m, d), leap, "{y}-{m}-{d}");
            let t = GpsTime::from_utc(y, m, d, 43_200.0).unwrap();
            let gpst = GpsTime::from_gpst(y, m, d, 43_200.0).unwrap();
            assert_eq!(t.tow_s - gpst.tow_s, leap, "{y}-{m}-{d}");
            // The same count read back from the GPS time.
            let since_epoch = f64::from(t.week) * SECONDS_PER_WEEK + t.tow_s;
            assert_eq!(gps_minus_utc_at_gpst_s(since_epoch), leap, "{y}-{m}-{d}");
        }
        // The count changes in GPST at the leap's UTC midnight plus the new count.
        let midnight = (days_from_civil(2017, 1, 1) - GPS_EPOCH_DAYS) as f64 * 86_400.0;
        assert_eq!(gps_minus_utc_at_gpst_s(midnight + 17.5), 17.0);
        assert_eq!(gps_minus_utc_at_gpst_s(midnight + 18.0), 18.0);
        // The table is in order, a second at a time.
        assert!(LEAP_SECONDS.windows(2).all(|w| w[0].0 < w[1].0 && w[1].1 - w[0].1 == 1.0));
    }
}
