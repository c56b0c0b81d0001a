//! Outage-bridging experiments on simulated data: scenario → truth → catalog sensor → simulated
//! receiver with outages (and latency) → navigator, scored against the truth. One run is
//! [`run_once`]; [`monte_carlo`] repeats it over seeds and aggregates what `gins sim` reports.
//!
//! Scores:
//! - per outage window: the maximum and final horizontal and vertical error of the coasting
//!   solution, and the filter's predicted horizontal σ at the window's end;
//! - consistency: NEES of position, velocity and attitude sampled at 1 Hz once navigating,
//!   averaged over runs per epoch (ANEES), with the two-sided 95 % chi-square bounds for that
//!   many runs (Bar-Shalom, Li & Kirubarajan 2001, §5.4.2); NIS of the fused GNSS positions;
//! - RMS horizontal error while GNSS is available.

use gins_fusion::eskf::control::{InnovationSums, Outcome};
use gins_fusion::eskf::state::{block, ATT, POS, VEL};
use gins_fusion::eskf::MeasurementKind;
use gins_fusion::imu::model::ImuErrorModel;
use gins_fusion::imu::spec::ImuSpec;
use gins_fusion::nav::{Mode, NavCounters, Navigator, NavigatorConfig};
use gins_fusion::sim::{Scenario, TruthGenerator};
use gins_fusion::stats::chi2_quantile;
use gins_fusion::eskf::Nominal;
use gins_fusion::Vec3;
use gins_gnss::outage::Window;
use gins_gnss::sim::{SimReceiver, SimReceiverConfig, SimulatedFix};
use std::collections::VecDeque;

/// What one experiment is made of.
#[derive(Debug, Clone)]
pub struct Experiment {
    /// The motion.
    pub scenario: Scenario,
    /// The IMU that flies it.
    pub sensor: ImuSpec,
    /// The receiver (its outage schedule included).
    pub receiver: SimReceiverConfig,
    /// The navigator's settings.
    pub navigator: NavigatorConfig,
    /// How often the errors are sampled (s).
    pub sample_every_s: f64,
    /// The naive baseline for latency experiments: stamp each fix with its arrival time
    /// instead of its time of validity.
    pub fuse_at_arrival: bool,
    /// The navigator joins the scenario at this time (s; 0: from its start): a start in
    /// flight. The sensor and receiver run from 0 all the same, so a run's noise is the same
    /// whatever the start; outage windows that begin before it are not scored.
    pub start_s: f64,
}

/// One sampled epoch of one run.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Epoch {
    /// Time (s).
    pub t_s: f64,
    /// Mode.
    pub mode: Mode,
    /// Whether GNSS is withheld at this time.
    pub in_outage: bool,
    /// Position error N, E, D (m): estimate − truth.
    pub pos_err_n_m: [f64; 3],
    /// Predicted position σ N, E, D (m).
    pub pos_sigma_n_m: [f64; 3],
    /// Velocity error (m/s).
    pub vel_err_n_m_per_s: [f64; 3],
    /// Attitude error (rad).
    pub att_err_rad: [f64; 3],
    /// Predicted attitude σ (rad).
    pub att_sigma_rad: [f64; 3],
    /// Velocity σ (m/s).
    pub vel_sigma_n_m_per_s: [f64; 3],
    /// NEES of position, velocity, attitude (each 3 degrees of freedom).
    pub nees: [f64; 3],
}

/// One outage window of one run. In JSON a value that is not a number (a window that no
/// sample fell in) is `null`, and reads back as NaN.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct OutageScore {
    /// The window.
    pub start_s: f64,
    /// Its length (s).
    pub duration_s: f64,
    /// Maximum horizontal error inside (m).
    pub max_horizontal_m: f64,
    /// Maximum vertical error inside (m).
    pub max_vertical_m: f64,
    /// Horizontal error at the end (m).
    #[serde(deserialize_with = "nan_from_null")]
    pub final_horizontal_m: f64,
    /// Predicted horizontal σ at the end (m): √(σ_N² + σ_E²).
    #[serde(deserialize_with = "nan_from_null")]
    pub predicted_sigma_horizontal_m: f64,
}

/// A number, or NaN for the `null` that serde_json writes for one.
fn nan_from_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(<Option<f64> as serde::Deserialize>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// Triples of numbers, each `null` read as NaN.
fn triples_nan_from_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<[f64; 3]>, D::Error> {
    let v = <Vec<[Option<f64>; 3]> as serde::Deserialize>::deserialize(d)?;
    Ok(v.into_iter().map(|t| t.map(|x| x.unwrap_or(f64::NAN))).collect())
}

/// What one run contributes to a report, and all it contributes: the report over any set of
/// runs is [`combine`] of theirs in seed order. A shard of a sweep (`gins sim --seeds`) carries
/// its runs' summaries, so merged shards give the very report of one run over all their seeds,
/// to the last bit (JSON numbers round-trip exactly).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RunSummary {
    /// The run's seed.
    pub seed: u64,
    /// Its scored outage windows.
    pub outages: Vec<OutageScore>,
    /// The NEES of position, velocity and attitude at each sampled epoch while navigating.
    #[serde(deserialize_with = "triples_nan_from_null")]
    pub nees: Vec<[f64; 3]>,
    /// Σ of the squared horizontal error over the epochs with GNSS, and their number.
    pub gnss_horizontal_sq_m2: f64,
    pub gnss_epochs: u64,
    /// The fused GNSS positions' innovation sums.
    pub position_innovations: InnovationSums,
    /// Outliers injected and rejected.
    pub outliers: [u64; 2],
    /// IMU samples processed.
    pub imu_samples: u64,
}

impl RunSummary {
    /// The summary of `r`.
    pub fn of(r: &RunResult) -> Self {
        let with_gnss = r.epochs.iter().filter(|e| !e.in_outage && e.mode == Mode::Navigating);
        let (sq, count) = with_gnss.fold((0.0, 0u64), |(sq, n), e| (sq + e.pos_err_n_m[0].powi(2) + e.pos_err_n_m[1].powi(2), n + 1));
        Self {
            seed: r.seed,
            outages: r.outages.clone(),
            nees: r.epochs.iter().map(|e| e.nees).collect(),
            gnss_horizontal_sq_m2: sq,
            gnss_epochs: count,
            position_innovations: r.position_innovations,
            outliers: [r.outliers_injected, r.outliers_rejected],
            imu_samples: r.imu_samples,
        }
    }
}

/// The result of one run.
#[derive(Debug, Clone, PartialEq)]
pub struct RunResult {
    /// Its seed.
    pub seed: u64,
    /// Sampled epochs (after alignment).
    pub epochs: Vec<Epoch>,
    /// Per-window scores.
    pub outages: Vec<OutageScore>,
    /// The fused GNSS position updates' innovations.
    pub position_innovations: InnovationSums,
    /// Counters of the navigator.
    pub counters: NavCounters,
    /// Each aid source's latest fusion attempt and tallies, at the end of the run.
    pub aid_status: gins_fusion::nav::aid::AidStatuses,
    /// Outliers the receiver injected.
    pub outliers_injected: u64,
    /// Outlier fixes the navigator rejected.
    pub outliers_rejected: u64,
    /// IMU samples processed.
    pub imu_samples: u64,
}

/// eᵀ P⁻¹ e of a three-state block; the attitude's P is the body's
/// ([`gins_fusion::eskf::ErrorStateFilter::attitude_covariance_n`]).
fn nees3(e: &Vec3, nav: &gins_fusion::eskf::ErrorStateFilter, start: usize) -> f64 {
    let p = nav.covariance();
    let m = if start == ATT.start { nav.attitude_covariance_n() } else { gins_fusion::Mat3::from_fn(|i, j| p[(start + i, start + j)]) };
    m.try_inverse().map_or(f64::NAN, |inv| (e.transpose() * inv * e)[(0, 0)])
}

/// Fly one run with sensor seed `seed`.
pub fn run_once(x: &Experiment, seed: u64) -> anyhow::Result<RunResult> {
    run_recorded(x, seed, None)
}

/// Fly one run, recording it to MCAP when asked: the solution at the recording's rate, the
/// truth beside it, every fix the navigator is given, the innovations, and each window's score
/// at the end.
pub fn run_recorded(x: &Experiment, seed: u64, mcap: Option<crate::eval::replay::McapPass<'_>>) -> anyhow::Result<RunResult> {
    let mut recording = mcap.map(|m| (m, crate::daemon::output::Schedule::new(m.rate_hz), 0u64));
    let trajectory = x.scenario.trajectory()?;
    let dt = 1.0 / x.scenario.imu_rate_hz;
    let truth = TruthGenerator::new(&trajectory, dt);
    let [imu_seed, receiver_seed] = gins_fusion::sim::run_seeds(seed);
    let mut unit = ImuErrorModel::new(&x.sensor, imu_seed);
    let mut receiver = SimReceiver::new(x.receiver.clone(), receiver_seed, 0.0, trajectory.duration_s)?;
    let windows: Vec<Window> = receiver.outages().windows().iter().filter(|w| w.start_s >= x.start_s).copied().collect();
    let mut nav = Navigator::new(x.navigator);
    let mut in_flight: VecDeque<SimulatedFix> = VecDeque::new();
    let mut out = RunResult {
        seed,
        epochs: Vec::new(),
        outages: windows
            .iter()
            .map(|w| OutageScore {
                start_s: w.start_s,
                duration_s: w.duration_s,
                max_horizontal_m: 0.0,
                max_vertical_m: 0.0,
                final_horizontal_m: f64::NAN,
                predicted_sigma_horizontal_m: f64::NAN,
            })
            .collect(),
        position_innovations: InnovationSums::default(),
        counters: NavCounters::default(),
        aid_status: Default::default(),
        outliers_injected: 0,
        outliers_rejected: 0,
        imu_samples: 0,
    };
    let sample_every = (x.sample_every_s / dt).round().max(1.0) as u64;
    let mut k = 0u64;
    for epoch in truth {
        k += 1;
        let measured = unit.apply(&epoch.imu)?;
        let observed = receiver.observe(&epoch.state);
        if epoch.state.t_s < x.start_s {
            continue;
        }
        nav.push_imu(&measured).map_err(|e| anyhow::anyhow!("IMU sample {k}: {e}"))?;
        if let Some(f) = observed {
            in_flight.push_back(f);
        }
        while in_flight.front().is_some_and(|f| f.arrival_s <= epoch.state.t_s + 1e-9) {
            let f = in_flight.pop_front().expect("checked");
            let mut fix = f.fix;
            if x.fuse_at_arrival {
                fix.t_s = f.arrival_s;
            }
            nav.push_gnss(&fix);
            if let Some((m, ..)) = &recording {
                m.recorder.fix(&fix, false);
            }
            for d in nav.drain_diagnostics() {
                if let Some((m, ..)) = &recording {
                    if matches!(d.kind, MeasurementKind::GnssPosition | MeasurementKind::GnssVelocity) {
                        if let Ok(bytes) = serde_json::to_vec(&crate::daemon::messages::Innovation::from_diagnostic(&d)) {
                            m.recorder.json(crate::report::mcap::Topic::Innovation, d.t_s, bytes);
                        }
                    }
                }
                if d.kind != MeasurementKind::GnssPosition {
                    continue;
                }
                match d.outcome {
                    Outcome::Fused => out.position_innovations.add(&d),
                    Outcome::Rejected(_) if f.outlier => out.outliers_rejected += 1,
                    _ => {}
                }
            }
        }
        let t = epoch.state.t_s;
        if let (Some((m, schedule, seq)), Some(filter)) = (recording.as_mut(), nav.filter()) {
            if schedule.due(t) {
                let state = nav.solution().map(|s| crate::daemon::messages::State::from_solution(*seq, &s, None, gins_fusion::gnss_fix::HeightDatum::Ellipsoid));
                *seq += 1;
                m.recorder.solution(crate::daemon::output::Fused::of_filter(filter, nav.mode(), gins_fusion::gnss_fix::HeightDatum::Ellipsoid, &Default::default()), state);
                m.recorder.truth(t, epoch.state.position);
            }
        }
        let window = windows.iter().position(|w| w.contains(t));
        let sampled = k.is_multiple_of(sample_every);
        if window.is_none() && !sampled {
            continue;
        }
        let Some(solution) = nav.solution() else { continue };
        let truth_nominal = Nominal { nav: epoch.state, ..solution.nominal };
        let e = truth_nominal.error_to(&solution.nominal);
        let pos_err = block(&e, POS);
        if let Some(i) = window {
            let s = &mut out.outages[i];
            let h = pos_err.xy().norm();
            s.max_horizontal_m = s.max_horizontal_m.max(h);
            s.max_vertical_m = s.max_vertical_m.max(pos_err.z.abs());
            // The last sample inside the window is its end.
            s.final_horizontal_m = h;
            s.predicted_sigma_horizontal_m = solution.sigma_pos_n_m.xy().norm();
        }
        if sampled && matches!(solution.mode, Mode::Navigating | Mode::Coasting) {
            let filter = nav.filter().expect("a solution implies a filter");
            let (vel_err, att_err) = (block(&e, VEL), block(&e, ATT));
            out.epochs.push(Epoch {
                t_s: t,
                mode: solution.mode,
                in_outage: window.is_some(),
                pos_err_n_m: pos_err.into(),
                pos_sigma_n_m: solution.sigma_pos_n_m.into(),
                vel_err_n_m_per_s: vel_err.into(),
                att_err_rad: att_err.into(),
                att_sigma_rad: solution.sigma_att_rad.into(),
                vel_sigma_n_m_per_s: solution.sigma_vel_n_m_per_s.into(),
                nees: [nees3(&pos_err, filter, POS.start), nees3(&vel_err, filter, VEL.start), nees3(&att_err, filter, ATT.start)],
            });
        }
    }
    if let Some((m, ..)) = &recording {
        for o in &out.outages {
            if let Ok(bytes) = serde_json::to_vec(&serde_json::json!({ "schema": crate::daemon::outages::OUTAGE_SCHEMA, "kind": "window", "duration_s": o.duration_s, "score": o })) {
                m.recorder.json(crate::report::mcap::Topic::Outage, o.start_s, bytes);
            }
        }
    }
    out.counters = nav.counters();
    out.aid_status = nav.aid_status();
    out.outliers_injected = receiver.stats().outliers;
    out.imu_samples = k;
    Ok(out)
}

/// Aggregate over runs, per outage duration.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct OutageSummary {
    /// Window length (s).
    pub duration_s: f64,
    /// How many windows over all runs.
    pub windows: usize,
    /// Mean over windows of the maximum horizontal error (m).
    pub max_horizontal_m_mean: f64,
    /// 95th percentile of the maximum horizontal error (m).
    pub max_horizontal_m_p95: f64,
    /// 95th percentile of the final horizontal error (m).
    pub final_horizontal_m_p95: f64,
    /// Mean of the maximum vertical error (m).
    pub max_vertical_m_mean: f64,
    /// 95th percentile of the maximum vertical error (m).
    pub max_vertical_m_p95: f64,
    /// Mean predicted horizontal σ at the window end (m).
    pub predicted_sigma_horizontal_m: f64,
}

/// Consistency figures.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Consistency {
    /// Time-averaged ANEES per state block, normalized per degree of freedom (1 = consistent):
    /// position, velocity, attitude.
    pub nees: [f64; 3],
    /// Fraction of epochs whose ANEES is inside the bounds, per block.
    pub nees_inside: [f64; 3],
    /// Two-sided 95 % bounds of the per-epoch ANEES per degree of freedom for this many runs.
    pub bounds: [f64; 2],
    /// Mean NIS of fused GNSS positions per degree of freedom.
    pub nis: f64,
    /// Two-sided 95 % bounds of that mean for that many updates.
    pub nis_bounds: [f64; 2],
    /// Mean log-likelihood of those positions' innovations, per fix
    /// ([`InnovationSums::mean_log_likelihood`]).
    pub log_likelihood_per_fix: f64,
}

/// What `gins sim` reports.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Report {
    /// Runs.
    pub runs: usize,
    /// Per outage duration.
    pub outages: Vec<OutageSummary>,
    /// RMS horizontal error while GNSS is available (m).
    pub rms_horizontal_m_with_gnss: f64,
    /// Consistency.
    pub consistency: Consistency,
    /// Outliers injected and rejected (all runs).
    pub outliers: [u64; 2],
    /// IMU samples processed (all runs).
    pub imu_samples: u64,
}

fn percentile(values: &mut [f64], p: f64) -> f64 {
    if values.is_empty() {
        return f64::NAN;
    }
    values.sort_by(f64::total_cmp);
    let rank = (p * (values.len() - 1) as f64).round() as usize;
    values[rank]
}

/// Aggregate runs into the report ([`combine`] of their summaries).
pub fn summarize(runs: &[RunResult]) -> Report {
    combine(&runs.iter().map(RunSummary::of).collect::<Vec<_>>())
}

/// The report over `runs`, in their order (seed order, for a report that shards reproduce).
pub fn combine(runs: &[RunSummary]) -> Report {
    let n = runs.len();
    let mut durations: Vec<f64> = runs.iter().flat_map(|r| r.outages.iter().map(|o| o.duration_s)).collect();
    durations.sort_by(f64::total_cmp);
    durations.dedup_by(|a, b| (*a - *b).abs() < 1e-6);
    let outages = durations
        .iter()
        .map(|&d| {
            // A window without a solution in it (the run had not started navigating) scores
            // nothing: no error of 0 m.
            let all: Vec<&OutageScore> = runs.iter().flat_map(|r| r.outages.iter()).filter(|o| (o.duration_s - d).abs() < 1e-6 && o.final_horizontal_m.is_finite()).collect();
            let mut maxh: Vec<f64> = all.iter().map(|o| o.max_horizontal_m).collect();
            let mut finalh: Vec<f64> = all.iter().map(|o| o.final_horizontal_m).collect();
            let mut maxv: Vec<f64> = all.iter().map(|o| o.max_vertical_m).collect();
            let mean = |v: &[f64]| if v.is_empty() { f64::NAN } else { v.iter().sum::<f64>() / v.len() as f64 };
            OutageSummary {
                duration_s: d,
                windows: all.len(),
                max_horizontal_m_mean: mean(&maxh),
                max_horizontal_m_p95: percentile(&mut maxh, 0.95),
                final_horizontal_m_p95: percentile(&mut finalh, 0.95),
                max_vertical_m_mean: mean(&maxv),
                max_vertical_m_p95: percentile(&mut maxv, 0.95),
                predicted_sigma_horizontal_m: mean(&all.iter().map(|o| o.predicted_sigma_horizontal_m).collect::<Vec<_>>()),
            }
        })
        .collect();
    // ANEES per epoch index (runs share the sampling grid), over the epochs every run has.
    let epochs = runs.iter().map(|r| r.nees.len()).min().unwrap_or(0);
    let lo = chi2_quantile(0.025, 3 * n) / (3 * n) as f64;
    let hi = chi2_quantile(0.975, 3 * n) / (3 * n) as f64;
    let mut nees = [0.0; 3];
    let mut inside = [0.0; 3];
    for k in 0..epochs {
        for b in 0..3 {
            let anees = runs.iter().map(|r| r.nees[k][b]).sum::<f64>() / (3 * n) as f64;
            nees[b] += anees / epochs.max(1) as f64;
            if (lo..=hi).contains(&anees) {
                inside[b] += 1.0 / epochs.max(1) as f64;
            }
        }
    }
    if epochs == 0 {
        // A run that never navigated has no epoch to average over: no figure, not a zero.
        (nees, inside) = ([f64::NAN; 3], [f64::NAN; 3]);
    }
    let innovations = runs.iter().fold(InnovationSums::default(), |a, r| a.merged(&r.position_innovations));
    let m = (innovations.count as usize).max(1);
    let nis = innovations.mean_nis() / 3.0;
    let sq: f64 = runs.iter().map(|r| r.gnss_horizontal_sq_m2).sum();
    let count: u64 = runs.iter().map(|r| r.gnss_epochs).sum();
    Report {
        runs: n,
        outages,
        rms_horizontal_m_with_gnss: (sq / count.max(1) as f64).sqrt(),
        consistency: Consistency {
            nees,
            nees_inside: inside,
            bounds: [lo, hi],
            nis,
            nis_bounds: [chi2_quantile(0.025, 3 * m) / (3 * m) as f64, chi2_quantile(0.975, 3 * m) / (3 * m) as f64],
            log_likelihood_per_fix: innovations.mean_log_likelihood(),
        },
        outliers: [runs.iter().map(|r| r.outliers[0]).sum(), runs.iter().map(|r| r.outliers[1]).sum()],
        imu_samples: runs.iter().map(|r| r.imu_samples).sum(),
    }
}

/// The runs of `seeds`, flown in parallel on `jobs` threads (0: one per core; rayon), each
/// turned into `keep(result)`, in seed order whatever the threads; `done()` after each run.
/// A run depends on its seed alone, so the results are those of a serial loop.
pub fn fly<T: Send>(x: &Experiment, seeds: std::ops::RangeInclusive<u64>, jobs: usize, done: impl Fn() + Sync, keep: impl Fn(RunResult) -> T + Sync) -> anyhow::Result<Vec<T>> {
    use rayon::prelude::*;
    let pool = rayon::ThreadPoolBuilder::new().num_threads(jobs).build()?;
    pool.install(|| {
        seeds
            .into_par_iter()
            .map(|seed| {
                let r = run_once(x, seed).map(&keep);
                done();
                r
            })
            .collect()
    })
}

/// The Monte Carlo experiment over `seeds` on `jobs` threads ([`fly`]): the report, every
/// run's summary, and the first run's full result (its time series).
pub fn monte_carlo(x: &Experiment, seeds: std::ops::RangeInclusive<u64>, jobs: usize, done: impl Fn() + Sync) -> anyhow::Result<(Report, Vec<RunSummary>, RunResult)> {
    let first = *seeds.start();
    let kept = fly(x, seeds, jobs, done, |r| {
        let summary = RunSummary::of(&r);
        (summary, (r.seed == first).then_some(r))
    })?;
    let (summaries, mut full): (Vec<RunSummary>, Vec<Option<RunResult>>) = kept.into_iter().unzip();
    let run0 = full.iter_mut().find_map(Option::take).ok_or_else(|| anyhow::anyhow!("no run"))?;
    Ok((combine(&summaries), summaries, run0))
}

/// Three outage windows of 10, 30 and 60 s spread over the moving part of a scenario (after
/// alignment and take-off, a fifth of the way in, then at two fifths and three fifths).
pub fn default_outages(duration_s: f64) -> gins_gnss::outage::OutageSchedule {
    let at = |fraction: f64| (duration_s * fraction).round();
    gins_gnss::outage::OutageSchedule::Windows {
        windows: vec![
            Window { start_s: at(0.25), duration_s: 10.0 },
            Window { start_s: at(0.45), duration_s: 30.0 },
            Window { start_s: at(0.65), duration_s: 60.0 },
        ],
    }
}

/// The sensor with only the errors the filter models (biases and their instability, white
/// noise, scale factors, misalignment): no nonlinearity, quantization or bandwidth limit.
/// A consistency experiment must simulate what the filter assumes; the others are there to
/// show what unmodelled errors do.
pub fn modelled_errors_only(spec: &ImuSpec) -> ImuSpec {
    let strip = |m: &gins_fusion::imu::spec::AxisModel| gins_fusion::imu::spec::AxisModel {
        nonlinearity: 0.0,
        quantum: 0.0,
        bandwidth_hz: 0.0,
        ..*m
    };
    ImuSpec { name: format!("{} (modelled errors only)", spec.name), gyro: strip(&spec.gyro), accel: strip(&spec.accel) }
}
