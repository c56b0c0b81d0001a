//! The sensor's own sample grid, rebuilt from the rows of a logger that polls it, with the
//! samples no read saw put back. [`crate::input::sensor_clock`] describes the logger: it reads a
//! free-running sensor slightly slower than the sensor samples, so the read phase sweeps
//! through the sample period once per beat, and near the sample instant the read jitter puts
//! reads on either side of it. A read that falls before the next sample repeats the row (seen:
//! the values are identical); a read that falls after the second next loses a sample (unseen).
//! Under vibration every lost sample loses its share of the rotation, ω·T, so the losses are a
//! random walk of attitude; put back, they are not.
//!
//! **Where the lost samples are.** Write the read phase of read k as x_k = (r_k − s₀)/T, with
//! s₀, T the sensor's first sample time and period; read k sees sample ⌊x_k⌋. Near a boundary
//! let b_k = 1 when the jitter put read k past it, 0 when before. The sample index then
//! advances by 1 + b_k − b_{k−1} from read to read: by 0 (a repeat) when b falls, by 2 (a lost
//! sample) when it rises. So within one boundary crossing (a *zone*) repeats and losses
//! alternate strictly, beginning and ending with a loss: m repeats, m + 1 losses, one before
//! the first repeat, one between each two, one after the last. Which read of each interval
//! came after the loss the stamps cannot say (whole milliseconds, against reads that jitter by
//! about as much); the signal can. A linear predictor (order [`ORDER`], least squares over the
//! last [`HISTORY`] grid samples, each channel its own) predicts every row one sample ahead; the
//! loss goes where the six channels' prediction residuals over the interval, each over its
//! channel's residual σ, have the least sum of squares. The intervals are decided in order,
//! each loss filled provisionally by its prediction.
//!
//! **What the lost sample was.** Least-squares interpolation with the same predictor: the
//! value that minimises the prediction residuals of the samples it enters (Janssen, Veldhuis &
//! Vries 1986, "Adaptive interpolation of discrete-time signals that can be modeled as
//! autoregressive processes", IEEE Trans. ASSP 34(2), eq. 9, one missing sample), solved for
//! all losses of a zone together by Gauss–Seidel sweeps.
//!
//! **Times.** The α–β clock of [`PolledClock`] tracks the read times with the number of sensor
//! periods between rows now known, so its period is the sensor's own and the restored sample
//! falls halfway between its neighbours.
//!
//! A zone is left as read, and counted, when the predictor cannot be fitted yet (the first
//! second of a file or after a restart), when it holds two repeats of one row (the strict
//! alternation fails), when more than one row in five repeats (the model is of a sensor that
//! samples faster than the logger reads: such a zone has one repeat in twenty rows, while a
//! sensor slower than the reads repeats rows all the time), or when the signal does not bear
//! its losses out: in most of its intervals a loss must predict the rows better than none.
//!
//! On the drive of data/rtklib-drive (1138 repeats in 281 zones, 1419 losses, 2.6 a
//! second, of a pitch gyro vibrating at 6–7 °/s RMS while driving) this halves the
//! free-inertial pitch drift ([`crate::eval::attitude_drift`]; the figures: docs/datasets.md).

use crate::input::sensor_clock::{Clocked, PolledClock};
use nalgebra::{SMatrix, SVector};
use std::collections::VecDeque;

/// Taps of the linear predictor.
pub const ORDER: usize = 10;
/// Grid samples the predictor is fitted on (1.5 s at 100 Hz: long against its ten taps, short
/// against the changes of an engine's vibration).
pub const HISTORY: usize = 150;
/// Grid samples needed before a predictor is fitted at all.
pub const MIN_HISTORY: usize = 6 * ORDER;
/// Rows held back before the first repeat of a zone: its first loss can be among them.
pub const LEAD: usize = 25;
/// Rows after the last repeat that close a zone.
pub const TAIL: usize = 25;
/// Rows a zone may hold before it is closed regardless (a logger that repeats all the time is
/// not the one of the module docs; the read-time check then leaves the zone as read).
pub const MAX_ZONE: usize = 400;

/// A zone with more than one repeat in this many rows is not the boundary crossing of a
/// sensor that samples faster than it is read (module docs; the drive: one in 20).
const MAX_REPEAT_SHARE: usize = 5;
/// Gauss–Seidel sweeps of the least-squares interpolation.
const SWEEPS: usize = 3;

/// One sample on the sensor's grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridSample {
    /// Time of the sample (s).
    pub t_s: f64,
    /// Interval since the previous sample (s).
    pub dt_s: f64,
    /// The six values, as the rows give them.
    pub values: [f64; 6],
    /// Whether no read saw it and it was interpolated.
    pub restored: bool,
}

/// A new row waiting to be placed on the grid.
#[derive(Debug, Clone, Copy)]
struct Row {
    read_s: f64,
    values: [f64; 6],
    /// The value of a lost sample just before this row, once the zone is decided.
    lost_before: Option<[f64; 6]>,
}

/// The rows of a polled sensor, rebuilt on its own sample grid (module docs). Push rows in
/// order, take the samples from [`SensorGrid::pop`]; they come out up to a zone later than
/// the rows (up to about a second on the drive: a zone and the rows either side of it).
#[derive(Debug, Clone)]
pub struct SensorGrid {
    clock: PolledClock,
    pending: VecDeque<Row>,
    /// For each repeat in the open zone, the index in `pending` of the row it repeats.
    repeats: Vec<usize>,
    rows_since_repeat: usize,
    history: VecDeque<[f64; 6]>,
    ready: VecDeque<GridSample>,
    /// What was restored so far.
    pub counts: GridCounts,
}

/// What a [`SensorGrid`] restored.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct GridCounts {
    /// Samples no read saw, put back.
    pub restored: u64,
    /// Zones whose losses were put back.
    pub zones_restored: u64,
    /// Zones left as read (module docs).
    pub zones_left: u64,
}

impl Default for SensorGrid {
    fn default() -> Self {
        Self::new()
    }
}

impl SensorGrid {
    /// A grid that has seen nothing.
    pub fn new() -> Self {
        Self {
            clock: PolledClock::new(),
            pending: VecDeque::new(),
            repeats: Vec::new(),
            rows_since_repeat: 0,
            history: VecDeque::with_capacity(HISTORY + 2),
            ready: VecDeque::new(),
            counts: GridCounts::default(),
        }
    }

    /// Rows dropped because they repeat the previous one.
    pub fn repeated(&self) -> u64 {
        self.clock.repeated
    }

    /// One row: its read time (s) and its six values. The caller has checked that the read
    /// time advances.
    pub fn push(&mut self, read_s: f64, values: [f64; 6]) {
        if self.clock.is_repeat(values) {
            if let Some(last) = self.pending.len().checked_sub(1) {
                self.repeats.push(last);
                self.rows_since_repeat = 0;
            }
            return;
        }
        self.pending.push_back(Row { read_s, values, lost_before: None });
        self.rows_since_repeat += 1;
        if self.repeats.is_empty() {
            while self.pending.len() > LEAD {
                self.release_front();
            }
        } else if self.rows_since_repeat >= TAIL || self.pending.len() >= MAX_ZONE {
            self.close_zone();
        }
    }

    /// Whether no row waits to be placed and no sample to be taken.
    pub fn is_empty(&self) -> bool {
        self.pending.is_empty() && self.ready.is_empty()
    }

    /// The next sample on the grid, if one is ready.
    pub fn pop(&mut self) -> Option<GridSample> {
        self.ready.pop_front()
    }

    /// The end of the rows: decide the open zone and release everything.
    pub fn finish(&mut self) {
        if !self.repeats.is_empty() {
            self.close_zone();
        }
        while !self.pending.is_empty() {
            self.release_front();
        }
    }

    /// Forget the clock after a gap or a time step: the rows so far are released first.
    pub fn restart(&mut self) {
        self.finish();
        self.clock.restart();
        self.history.clear();
    }

    fn release_front(&mut self) {
        let Some(row) = self.pending.pop_front() else { return };
        let periods = if row.lost_before.is_some() { 2 } else { 1 };
        if let Clocked::Sample { t_s, dt_s } = self.clock.track(row.read_s, periods) {
            let dt_s = dt_s / f64::from(periods);
            if let Some(values) = row.lost_before {
                self.ready.push_back(GridSample { t_s: t_s - dt_s, dt_s, values, restored: true });
                self.counts.restored += 1;
            }
            self.ready.push_back(GridSample { t_s, dt_s, values: row.values, restored: false });
        }
        if let Some(values) = row.lost_before {
            self.remember(values);
        }
        self.remember(row.values);
    }

    fn remember(&mut self, values: [f64; 6]) {
        if self.history.len() == HISTORY {
            self.history.pop_front();
        }
        self.history.push_back(values);
    }

    /// Decide the open zone's losses, or leave it as read, then release it.
    fn close_zone(&mut self) {
        let repeats = std::mem::take(&mut self.repeats);
        self.rows_since_repeat = 0;
        match self.decide(&repeats) {
            Some(losses) => {
                for (i, values) in losses {
                    self.pending[i].lost_before = Some(values);
                }
                self.counts.zones_restored += 1;
            }
            None => self.counts.zones_left += 1,
        }
        while !self.pending.is_empty() {
            self.release_front();
        }
    }

    /// The zone's losses, as (index in `pending` of the row after the loss, its value), or
    /// `None` to leave the zone as read (module docs).
    fn decide(&self, repeats: &[usize]) -> Option<Vec<(usize, [f64; 6])>> {
        let n = self.pending.len();
        if self.history.len() < MIN_HISTORY || repeats.windows(2).any(|w| w[0] == w[1]) || repeats.len() * MAX_REPEAT_SHARE > n {
            return None;
        }
        let predictor = Predictor::fit(&self.history)?;
        // The slots: a loss before row i, for i in [start, end] of each.
        let mut slots = Vec::with_capacity(repeats.len() + 1);
        let mut start = 0;
        for &r in repeats {
            slots.push((start, r));
            start = r + 1;
        }
        slots.push((start, n - 1));
        if slots.iter().any(|&(a, b)| a > b) {
            return None;
        }
        // The zone's grid, the predictor's last ORDER history samples first.
        let mut grid: Vec<[f64; 6]> = self.history.iter().skip(self.history.len() - ORDER).copied().collect();
        let mut losses = Vec::with_capacity(slots.len());
        let mut unconfirmed = 0;
        for &(a, b) in &slots {
            let rows: Vec<[f64; 6]> = (a..=b).map(|i| self.pending[i].values).collect();
            let (costs, without) = predictor.slot_costs(&grid[grid.len() - ORDER..], &rows);
            let best = costs.iter().enumerate().fold((f64::INFINITY, a), |best, (k, &c)| if c < best.0 { (c, a + k) } else { best });
            unconfirmed += usize::from(without <= best.0);
            for (k, row) in rows.iter().enumerate() {
                if a + k == best.1 {
                    losses.push((best.1, grid.len()));
                    grid.push(predictor.predict(&grid));
                }
                grid.push(*row);
            }
        }
        // The signal must bear the losses out: in most slots a loss predicts the rows better
        // than none.
        if 2 * unconfirmed > slots.len() {
            return None;
        }
        predictor.interpolate(&mut grid, &losses.iter().map(|&(_, g)| g).collect::<Vec<_>>());
        Some(losses.into_iter().map(|(i, g)| (i, grid[g])).collect())
    }
}

/// One linear predictor per channel: x̂_k = Σᵢ aᵢ x_{k−i}, i = 1…ORDER, with the σ of its
/// residual on the samples it was fitted on.
struct Predictor {
    /// The taps by lag, a_i of the six channels side by side: the inner loops of
    /// [`Predictor::predict`] and [`Predictor::interpolate`] are over the channels of one grid
    /// row.
    taps_by_lag: [[f64; 6]; ORDER],
    sigma: [f64; 6],
}

impl Predictor {
    /// Least squares over `samples`, each x_k for k ≥ ORDER predicted from the ORDER before it:
    /// the covariance method of linear prediction (Makhoul 1975, "Linear prediction: a tutorial
    /// review", Proc. IEEE 63(4), eqs. 12-14), φ(i, j) = Σ_k x_{k−i} x_{k−j}, the normal
    /// equations Σ_j a_j φ(i, j) = φ(i, 0) (i = 1…ORDER) solved by Cholesky. Only φ(0, j) is
    /// summed; the rest follows along the diagonals, φ(i+1, j+1) = φ(i, j) + x_{ORDER−1−i}
    /// x_{ORDER−1−j} − x_{N−1−i} x_{N−1−j}. `None` when a channel's equations are singular.
    fn fit(samples: &VecDeque<[f64; 6]>) -> Option<Self> {
        // Contiguous: the sums below index it at every term.
        let x: Vec<[f64; 6]> = samples.iter().copied().collect();
        let n = x.len();
        // φ(0, j) of every channel, the 66 sums side by side so that they do not wait on each
        // other; each is summed over k in order from −0.0, as `Iterator::sum` would.
        let mut first_row = [[-0.0; 6]; ORDER + 1];
        for k in ORDER..n {
            for (j, sums) in first_row.iter_mut().enumerate() {
                for c in 0..6 {
                    sums[c] += x[k][c] * x[k - j][c];
                }
            }
        }
        let mut taps = [SVector::<f64, ORDER>::zeros(); 6];
        let mut sigma = [0.0; 6];
        for c in 0..6 {
            let mut phi = SMatrix::<f64, { ORDER + 1 }, { ORDER + 1 }>::zeros();
            for j in 0..=ORDER {
                phi[(0, j)] = first_row[j][c];
                phi[(j, 0)] = phi[(0, j)];
            }
            for i in 0..ORDER {
                for j in i..ORDER {
                    let next = phi[(i, j)] + x[ORDER - 1 - i][c] * x[ORDER - 1 - j][c] - x[n - 1 - i][c] * x[n - 1 - j][c];
                    phi[(i + 1, j + 1)] = next;
                    phi[(j + 1, i + 1)] = next;
                }
            }
            let normal = phi.fixed_view::<ORDER, ORDER>(1, 1).into_owned();
            let rhs = phi.fixed_view::<ORDER, 1>(1, 0).into_owned();
            // A relative ridge keeps a constant or noiseless channel solvable.
            let ridge = 1e-9 * normal.trace() / ORDER as f64 + f64::MIN_POSITIVE;
            let a = (normal + SMatrix::<f64, ORDER, ORDER>::identity() * ridge).cholesky()?.solve(&rhs);
            // Σ e² = φ(0, 0) − 2 aᵀφ(·, 0) + aᵀΦa for any taps a.
            let squares = (phi[(0, 0)] - 2.0 * a.dot(&rhs) + (a.transpose() * normal * a)[(0, 0)]).max(0.0);
            let rms = (squares / (n - ORDER) as f64).sqrt();
            // A floor for a channel that the predictor fits exactly (a constant).
            sigma[c] = rms.max(1e-12 * (1.0 + x.iter().map(|v| v[c].abs()).fold(0.0, f64::max)));
            taps[c] = a;
        }
        let taps_by_lag = std::array::from_fn(|i| std::array::from_fn(|c| taps[c][i]));
        Some(Self { taps_by_lag, sigma })
    }

    /// The next sample after the last ORDER of `grid`: Σᵢ aᵢ x_{n−i} per channel, summed in
    /// the order of the lags from −0.0 (as `Iterator::sum` does, so the figures are those of
    /// the plain sum).
    fn predict(&self, grid: &[[f64; 6]]) -> [f64; 6] {
        let recent = &grid[grid.len() - ORDER..];
        let mut out = [-0.0; 6];
        for (lag, x) in self.taps_by_lag.iter().zip(recent.iter().rev()) {
            for c in 0..6 {
                out[c] += lag[c] * x[c];
            }
        }
        out
    }

    /// The squared one-step residual of `next` after `history`, each channel over its σ.
    fn residual(&self, history: &[[f64; 6]], next: &[f64; 6]) -> f64 {
        let predicted = self.predict(history);
        (0..6).map(|c| ((next[c] - predicted[c]) / self.sigma[c]).powi(2)).sum()
    }

    /// The cost of a slot's `rows` following `tail` (the last ORDER grid samples): the sum of
    /// the rows' squared normalized one-step residuals with a loss (filled by its prediction)
    /// before row i, for each i, and with none. A loss changes the residuals of the ORDER + 1
    /// rows after it only: beyond, a row's predictor sees observed rows alone, as without it.
    fn slot_costs(&self, tail: &[[f64; 6]], rows: &[[f64; 6]]) -> (Vec<f64>, f64) {
        let seq: Vec<[f64; 6]> = tail.iter().chain(rows).copied().collect();
        let without: Vec<f64> = (0..rows.len()).map(|k| self.residual(&seq[k..ORDER + k], &rows[k])).collect();
        let total: f64 = without.iter().sum();
        let mut window = Vec::with_capacity(2 * ORDER + 2);
        let costs = (0..rows.len())
            .map(|i| {
                let end = rows.len().min(i + ORDER + 1);
                window.clear();
                window.extend_from_slice(&seq[i..ORDER + i]);
                window.push(self.predict(&window));
                let mut cost = total;
                for k in i..end {
                    cost += self.residual(&window[window.len() - ORDER..], &rows[k]) - without[k];
                    window.push(rows[k]);
                }
                cost
            })
            .collect();
        (costs, total)
    }

    /// Least-squares interpolation of the samples at `losses` in `grid` (module docs): each in
    /// turn set to minimise Σ_k e_k² over the residuals e_k = x_k − Σᵢ aᵢ x_{k−i} it enters.
    fn interpolate(&self, grid: &mut [[f64; 6]], losses: &[usize]) {
        // e_k = Σ_{i=0..ORDER} w_i x_{k−i}, w_0 = 1, w_i = −a_i; the six channels side by side
        // (each is its own least-squares problem, summed in the same order as alone).
        let w: [[f64; 6]; ORDER + 1] = std::array::from_fn(|i| if i == 0 { [1.0; 6] } else { self.taps_by_lag[i - 1].map(|a| -a) });
        for _ in 0..SWEEPS {
            for &h in losses {
                let (mut num, mut den) = ([0.0; 6], [0.0; 6]);
                for k in h.max(ORDER)..grid.len().min(h + ORDER + 1) {
                    let mut rest = [-0.0; 6];
                    for (i, wi) in w.iter().enumerate() {
                        if k - i != h {
                            for c in 0..6 {
                                rest[c] += wi[c] * grid[k - i][c];
                            }
                        }
                    }
                    let wh = &w[k - h];
                    for c in 0..6 {
                        num[c] += wh[c] * rest[c];
                        den[c] += wh[c].powi(2);
                    }
                }
                for c in 0..6 {
                    grid[h][c] = -num[c] / den[c];
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Uniform in [−½, ½) from a seed: reproducible noise and timer jitter.
    fn uniform(state: &mut u64) -> f64 {
        0.5 * crate::input::sensor_clock::tests::jitter(state)
    }

    /// A 6-channel signal like the drive's: a slow motion plus vibration lines near 30 Hz of
    /// different phase per channel, and a little white noise.
    fn signal(t: f64, noise: &mut u64) -> [f64; 6] {
        let tau = 2.0 * std::f64::consts::PI;
        std::array::from_fn(|c| {
            let c = c as f64;
            0.3 * (tau * 0.2 * t + c).sin() + 0.1 * (1.0 + c) * (tau * 31.0 * t + 0.7 * c).sin() + 0.04 * (tau * (27.0 + c) * t).cos() + 0.002 * uniform(noise)
        })
    }

    /// A time (s) and six values.
    type Stamped = (f64, [f64; 6]);

    /// What a logger polling every `poll_s` (± `jitter_s`, stamped in whole ms) writes of a
    /// sensor sampling at `odr_hz`: the rows, and the true samples (time, values).
    fn polled(odr_hz: f64, poll_s: f64, jitter_s: f64, seconds: f64) -> (Vec<Stamped>, Vec<Stamped>) {
        let (mut noise, mut timer) = (7u64, 11u64);
        let truth: Vec<(f64, [f64; 6])> = (0..(seconds * odr_hz) as usize).map(|j| j as f64 / odr_hz).map(|t| (t, signal(t, &mut noise))).collect();
        let mut rows = Vec::new();
        for k in 1..(seconds / poll_s) as usize - 1 {
            // Half a sample period in, so the first boundary crossing comes after a second of
            // rows, enough to fit the predictor on.
            let fired = k as f64 * poll_s + 0.5 / odr_hz + 2.0 * jitter_s * uniform(&mut timer);
            let j = (fired * odr_hz).floor() as usize;
            rows.push(((fired * 1e3).floor() / 1e3, truth[j].1));
        }
        (rows, truth)
    }

    fn rebuild(rows: &[(f64, [f64; 6])]) -> (SensorGrid, Vec<GridSample>) {
        let mut grid = SensorGrid::new();
        let mut out = Vec::new();
        for &(t, v) in rows {
            grid.push(t, v);
            out.extend(std::iter::from_fn(|| grid.pop()));
        }
        grid.finish();
        out.extend(std::iter::from_fn(|| grid.pop()));
        (grid, out)
    }

    /// The grid holds every sensor sample the rows span: the read ones in order, the lost ones
    /// restored in their place, close to their true values — and the sum of the samples (the
    /// integrated angle under vibration) is much closer to the truth than the rows' sum.
    #[test]
    fn lost_samples_are_restored_in_their_place() {
        let (rows, truth) = polled(100.51, 0.010, 0.0008, 60.0);
        let (grid, out) = rebuild(&rows);
        // The true sample index of each row (values identify it: the noise makes them unique).
        let index_of = |v: &[f64; 6]| truth.iter().position(|(_, w)| w == v);
        let first = index_of(&out[0].values).unwrap();
        let last = index_of(&out.last().unwrap().values).unwrap();
        let read: std::collections::BTreeSet<usize> = rows.iter().filter_map(|(_, v)| index_of(v)).collect();
        let lost = (first..=last).filter(|j| !read.contains(j)).count();
        assert!(lost > 100, "the scenario loses samples: {lost}");
        assert_eq!(grid.counts.zones_left, 0, "zones left as read");
        // Every sample from the first to the last, once, in order.
        assert_eq!(out.len(), last - first + 1, "grid length against the sensor's samples");
        let mut misplaced = 0;
        let mut error = 0.0;
        for (k, s) in out.iter().enumerate() {
            let j = first + k;
            if s.restored {
                misplaced += usize::from(read.contains(&j));
                error += (0..6).map(|c| (s.values[c] - truth[j].1[c]).powi(2)).sum::<f64>();
            } else {
                assert_eq!(s.values, truth[j].1, "sample {k} out of place");
            }
        }
        assert_eq!(grid.counts.restored as usize, out.iter().filter(|s| s.restored).count());
        assert!(misplaced * 20 < lost, "{misplaced} of {lost} restored in the wrong place");
        let rms = (error / (6 * grid.counts.restored) as f64).sqrt();
        assert!(rms < 0.02, "restored values off by {rms} RMS, against a vibration of 0.1-0.6");
        // The periods are the sensor's own.
        let period = out[out.len() / 2..].iter().map(|s| s.dt_s).sum::<f64>() / (out.len() - out.len() / 2) as f64;
        assert!((period * 100.51 - 1.0).abs() < 1e-3, "period {period}");
        // The integrated channel: restored against the rows as read.
        let true_sum: f64 = truth[first..=last].iter().map(|(_, v)| v[1]).sum();
        let grid_sum: f64 = out.iter().map(|s| s.values[1]).sum();
        let read_sum: f64 = out.iter().filter(|s| !s.restored).map(|s| s.values[1]).sum();
        assert!((grid_sum - true_sum).abs() < 0.1 * (read_sum - true_sum).abs(), "sum error {} against {}", grid_sum - true_sum, read_sum - true_sum);
    }

    /// A logger that polls twice as fast as the sensor repeats every other row and loses
    /// nothing: its zones fail the read-time check and nothing is made up.
    #[test]
    fn a_logger_that_loses_nothing_gets_nothing_restored() {
        let (rows, truth) = polled(50.0, 0.010, 0.0002, 30.0);
        let (grid, out) = rebuild(&rows);
        assert_eq!(grid.counts.restored, 0);
        assert!(grid.counts.zones_left > 0 && grid.counts.zones_restored == 0);
        assert!(out.len() + 4 >= truth.len(), "every sample read comes out: {} of {}", out.len(), truth.len());
        assert!(out.windows(2).all(|w| w[1].t_s > w[0].t_s));
    }
}
