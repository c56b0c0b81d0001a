//! The sample clock of a sensor that a logger polls: a MEMS IMU runs on its own oscillator and
//! holds its latest sample in its output registers; a logger that reads those registers on its
//! own timer stamps each row with the *read* time. Two things then go wrong for integration:
//!
//! - **Repeated rows.** When two reads fall between the same two sensor samples, the second
//!   row repeats the first exactly: no new measurement, but integrated as one it counts that
//!   sample's rate twice (and, later, one sample is stretched over the missing interval).
//! - **Read-time jitter.** The read lags the sample by anything up to a poll period, so the
//!   intervals between rows jitter by milliseconds although the sensor's own are regular. The
//!   rate times a wrong interval is a wrong angle: under vibration of ω_rms the error per row is
//!   ω_rms·δt, a random walk of attitude that no filter can tell from gyro noise.
//!
//! [`PolledClock`] drops the repeated rows (counted) and puts the others on the sensor's regular
//! clock: an α–β (g–h) tracking filter on the read times, whose state is the time of the
//! current sample and the sample period (Brookner 1998, *Tracking and Kalman Filtering Made
//! Easy*, ch. 1: predict t⁻ = t + T, then t ← t⁻ + g·e, T ← T + h·e with e = read − t⁻). It
//! starts as the growing-memory filter — gains g_n = 2(2n+1)/((n+2)(n+1)),
//! h_n = 6/((n+2)(n+1)) after n+1 rows, the least-squares line through all rows so far — and
//! settles to fixed gains g, h = g²/(2 − g) (critically damped) so that it follows the slow
//! wander of the oscillator. The sample times keep the mean read latency; the IMU–GNSS time
//! offset, measured on the same times, absorbs it. A sample that no read saw (two new samples
//! between reads) is not detected: read latencies can span more than a sample period (below),
//! so the clock cannot tell it from a late read; its interval is spread over the next 1/g
//! samples as the clock catches up, and its rotation is lost (under vibration, about as much
//! error as counting a repeated row twice).
//!
//! On the drive of data/rtklib-drive the logger reads at 100 Hz in whole
//! milliseconds and the sensor runs at 100.51 Hz. The read phase sweeps through the sample
//! period once per beat (1.955 s); near the boundary about 4 reads repeat a sample (1138 rows in
//! all) and about 5 samples go unread (1419, 2.6 a second). The count comes from fitting the
//! sample boundary to the read times and the repeats; the signal bears it out: a 12-tap linear
//! predictor of the rest's gyro y (a 30 Hz engine line) misses by 10× its usual residual at the
//! gaps found. The rows left thus come at 97.9 Hz on average, and this clock spaces them
//! evenly; within each beat its times then run up to ±24 ms off the sensor's own grid (the
//! ±17 ms sawtooth of the first reads). The unread samples still lose their rotation here;
//! [`crate::input::sensor_grid`] finds them and puts them back. What each way of reading the
//! drive is worth, by the free-inertial attitude drift: docs/datasets.md.

/// Fixed gain g of the settled filter: a time constant of 1/g samples (10 s at 100 Hz) — long
/// against the pattern of the read latency (on the drive, a ±17 ms sawtooth every 1.955 s),
/// short against the oscillator's drift (about 10 ms a minute on the drive). On the drive, the
/// settled intervals then vary by 0.35 % RMS (for 4× the gain, 0.53 %).
pub const SETTLED_GAIN: f64 = 0.001;

/// A polled sensor's sample clock (module docs).
#[derive(Debug, Clone, PartialEq)]
pub struct PolledClock {
    previous_values: Option<[f64; 6]>,
    /// Time of the current sample and the sample period (s); `None` before the first row.
    state: Option<(f64, f64)>,
    /// Rows tracked so far since the last restart.
    rows: u64,
    /// Repeated rows dropped so far.
    pub repeated: u64,
}

/// What [`PolledClock::push`] made of a row.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Clocked {
    /// The row repeats the previous one exactly: no new sample.
    Repeated,
    /// The first row after a (re)start: it only sets the clock.
    Started,
    /// A new sample: its time on the sensor's clock and the interval since the previous one.
    Sample {
        /// Time of the sample (s).
        t_s: f64,
        /// Interval since the previous sample (s).
        dt_s: f64,
    },
}

impl Default for PolledClock {
    fn default() -> Self {
        Self::new()
    }
}

impl PolledClock {
    /// A clock that has seen nothing.
    pub fn new() -> Self {
        Self { previous_values: None, state: None, rows: 0, repeated: 0 }
    }

    /// Forget the clock (after a gap or a time step in the log); the count stays.
    pub fn restart(&mut self) {
        self.previous_values = None;
        self.state = None;
        self.rows = 0;
    }

    /// One row: its read time (s) and its six values as logged. The caller has checked that
    /// the read time advances.
    pub fn push(&mut self, read_s: f64, values: [f64; 6]) -> Clocked {
        if self.is_repeat(values) {
            return Clocked::Repeated;
        }
        self.track(read_s, 1)
    }

    /// Whether a row's values repeat the previous row's exactly (counted in `repeated`).
    pub fn is_repeat(&mut self, values: [f64; 6]) -> bool {
        let repeat = self.previous_values.replace(values) == Some(values);
        self.repeated += u64::from(repeat);
        repeat
    }

    /// Track a new sample read at `read_s`, `periods` sensor periods after the previous one
    /// (1, or more when samples between them went unread: [`crate::input::sensor_grid`]): the
    /// α–β update with a k-step prediction, t⁻ = t + k·T, T ← T + h·e/k.
    pub fn track(&mut self, read_s: f64, periods: u32) -> Clocked {
        let k = f64::from(periods.max(1));
        let n = self.rows;
        self.rows += 1;
        let Some((t, period)) = self.state else {
            self.state = Some((read_s, f64::NAN));
            return Clocked::Started;
        };
        if n == 1 {
            // Two rows: the line through them (the growing-memory gains at n = 1 are g = h = 1).
            let period = (read_s - t) / k;
            self.state = Some((read_s, period));
            return Clocked::Sample { t_s: read_s, dt_s: read_s - t };
        }
        let (g, h) = gains(n);
        let predicted = t + k * period;
        let e = read_s - predicted;
        let (t_new, period_new) = (predicted + g * e, period + h * e / k);
        self.state = Some((t_new, period_new));
        Clocked::Sample { t_s: t_new, dt_s: t_new - t }
    }
}

/// The α–β gains after n + 1 rows (module docs): growing memory until they fall to the settled
/// gain, then fixed.
fn gains(n: u64) -> (f64, f64) {
    let k = n as f64;
    let g = 2.0 * (2.0 * k + 1.0) / ((k + 2.0) * (k + 1.0));
    if g > SETTLED_GAIN {
        (g, 6.0 / ((k + 2.0) * (k + 1.0)))
    } else {
        (SETTLED_GAIN, SETTLED_GAIN * SETTLED_GAIN / (2.0 - SETTLED_GAIN))
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// Uniform in [−1, 1) from a seed (SplitMix64): the logger's timer jitter, reproducible.
    pub(crate) fn jitter(state: &mut u64) -> f64 {
        *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = *state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 52) as f64 - 1.0
    }

    /// A sensor sampling a signal at its own rate, read by a logger on a jittered 10 ms timer:
    /// what the logger writes (read time, values), and the sensor's true sample times.
    struct Polled {
        rows: Vec<(f64, [f64; 6])>,
        truth: Vec<f64>,
    }

    fn polled(odr_hz: f64, seconds: f64, signal: impl Fn(f64) -> f64, seed: u64) -> Polled {
        let mut state = seed;
        let (mut rows, mut truth) = (Vec::new(), Vec::<f64>::new());
        for k in 1..(seconds * 100.0) as usize {
            // A 10 ms timer that fires up to 0.5 ms late, stamped in whole milliseconds (as
            // the drive's logger does).
            let fired = k as f64 * 0.010 + 0.00025 * (1.0 + jitter(&mut state));
            let read = (fired * 1e3).floor() / 1e3;
            // The newest sensor sample at this read (the sensor samples at j / odr).
            let t = (fired * odr_hz).floor() / odr_hz;
            rows.push((read, [signal(t), 0.0, 0.0, 0.0, 0.0, 0.0]));
            if truth.last() != Some(&t) {
                truth.push(t);
            }
        }
        Polled { rows, truth }
    }

    /// Every repeated row is dropped; the intervals of the clock are within 1 % of the true
    /// ones at the 99th percentile,
    /// where the logged intervals are off by more than 5 %; the clock's offset from the true
    /// sample times is the mean read latency, under one poll period.
    #[test]
    fn repeated_rows_are_dropped_and_the_sensor_intervals_recovered() {
        let odr = 97.9;
        let period = 1.0 / odr;
        let p = polled(odr, 120.0, |t| (t * 7.3).sin() + 0.001 * t, 1);
        let mut clock = PolledClock::new();
        let mut out = Vec::new();
        for &(r, v) in &p.rows {
            if let Clocked::Sample { t_s, dt_s } = clock.push(r, v) {
                out.push((t_s, dt_s));
            }
        }
        assert_eq!(out.len() + 1, p.truth.len(), "one sample per sensor sample read (the first starts the clock)");
        assert_eq!(clock.repeated as usize, p.rows.len() - p.truth.len());
        assert!(clock.repeated > 100, "the scenario repeats rows: {}", clock.repeated);
        let percentile_99 = |mut x: Vec<f64>| {
            x.sort_by(f64::total_cmp);
            x[x.len() * 99 / 100]
        };
        let settled = 4000;
        let true_dt: Vec<f64> = p.truth.windows(2).map(|w| w[1] - w[0]).collect();
        let clocked = percentile_99(out[settled..].iter().zip(&true_dt[settled..]).map(|((_, dt), truth)| (dt - truth).abs() / period).collect());
        assert!(clocked < 0.01, "clocked intervals: 99th percentile error {:.2} %", 100.0 * clocked);
        let mut first_reads = Vec::new();
        for w in p.rows.windows(2) {
            if w[1].1 != w[0].1 {
                first_reads.push(w[1].0);
            }
        }
        let logged = percentile_99(first_reads.windows(2).zip(&true_dt[1..]).map(|(r, truth)| (r[1] - r[0] - truth).abs() / period).collect());
        assert!(logged > 0.05, "logged intervals: 99th percentile error {:.2} %", 100.0 * logged);
        let offsets: Vec<f64> = out[settled..].iter().zip(&p.truth[settled + 1..]).map(|((t, _), truth)| t - truth).collect();
        let mean = offsets.iter().sum::<f64>() / offsets.len() as f64;
        assert!((0.0..0.010).contains(&mean), "mean read latency {mean} s");
    }

    /// What the clock is for: a 31 Hz vibration of 10 °/s integrated over the logged rows
    /// (each value times its read interval) wanders in angle; over the reconstructed clock it
    /// stays within a small fraction of that. The true angle of the sampled signal is the sum
    /// of each sensor sample times the sensor period.
    #[test]
    fn vibration_integrates_to_a_smaller_angle_error_on_the_sensor_clock() {
        let odr = 97.9;
        let amplitude = 10f64.to_radians();
        let p = polled(odr, 60.0, |t| amplitude * (2.0 * std::f64::consts::PI * 31.0 * t).sin(), 2);
        let truth_angle: f64 = p.truth.iter().map(|&t| amplitude * (2.0 * std::f64::consts::PI * 31.0 * t).sin() / odr).sum();
        let logged_angle: f64 = p.rows.windows(2).map(|w| w[1].1[0] * (w[1].0 - w[0].0)).sum();
        let mut clock = PolledClock::new();
        let mut clocked_angle = p.rows[0].1[0] / odr;
        for &(r, v) in &p.rows {
            if let Clocked::Sample { dt_s, .. } = clock.push(r, v) {
                clocked_angle += v[0] * dt_s;
            }
        }
        let (logged, clocked) = ((logged_angle - truth_angle).abs(), (clocked_angle - truth_angle).abs());
        assert!(logged > 1e-3, "the logged rows drift: {:.4}°", logged.to_degrees());
        assert!(clocked < 0.2 * logged, "clocked {:.4}° against logged {:.4}°", clocked.to_degrees(), logged.to_degrees());
    }

    /// A restart forgets the clock: the next row only starts it again.
    #[test]
    fn a_restart_starts_the_clock_again() {
        let mut clock = PolledClock::new();
        assert_eq!(clock.push(0.0, [1.0; 6]), Clocked::Started);
        assert_eq!(clock.push(0.01, [1.0; 6]), Clocked::Repeated);
        assert!(matches!(clock.push(0.02, [2.0; 6]), Clocked::Sample { .. }));
        clock.restart();
        assert_eq!(clock.push(5.0, [3.0; 6]), Clocked::Started);
        assert_eq!(clock.repeated, 1);
    }

    /// The growing-memory gains start at the two-point line and fall to the settled gain.
    #[test]
    fn gains_grow_the_memory_then_settle() {
        assert_eq!(gains(0), (1.0, 3.0));
        let (g, h) = gains(10);
        assert!((g - 42.0 / 132.0).abs() < 1e-15 && (h - 6.0 / 132.0).abs() < 1e-15);
        let (g, h) = gains(100_000);
        assert_eq!(g, SETTLED_GAIN);
        assert!((h - g * g / (2.0 - g)).abs() < 1e-18);
    }
}
