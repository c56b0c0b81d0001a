//! `gins sim`: the outage-bridging experiment — a scenario flown by a catalog sensor with a
//! simulated receiver and its outages, over Monte Carlo seeds, scored against the truth. The
//! runs go in parallel (`--jobs`); a sweep too large for one machine goes out in shards
//! (`--seeds A..B --json`, one per batch job), and `gins sim merge` makes the report of all of
//! them, the same as one run over every seed (docs/simulator.md).

use crate::config::{load_catalog, load_scenario};
use crate::eval::experiment::{combine, default_outages, monte_carlo, Experiment, Report, RunSummary};
use crate::report::progress::{LogLines, Progress};
use crate::report::{sig, Table};
use anyhow::Context;
use gins_fusion::nav::settings::NavigatorSettings;
use gins_fusion::nav::NavigatorConfig;
use gins_gnss::outage::OutageSchedule;
use gins_gnss::sim::SimReceiverConfig;
use std::io::Write;
use std::path::PathBuf;

/// Arguments of `gins sim`.
#[derive(Debug, clap::Args)]
#[command(args_conflicts_with_subcommands = true)]
pub struct Args {
    #[command(subcommand)]
    pub command: Option<SimCommand>,
    /// A scenario file, or the name of a shipped one.
    #[arg(long, default_value = "uav-survey", value_name = "FILE|NAME")]
    pub scenario: String,
    /// Monte Carlo runs.
    #[arg(long, default_value_t = 10)]
    pub runs: usize,
    /// Seed of the first run (run i uses seed + i).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// A shard of a sweep: the seeds A to B, both included (over --runs and --seed). With
    /// --json its report carries every run's summary, for `gins sim merge`.
    #[arg(long, value_name = "A..B", conflicts_with_all = ["runs", "seed"])]
    pub seeds: Option<String>,
    /// Runs flown at once (default: one per core).
    #[arg(long, value_name = "J")]
    pub jobs: Option<usize>,
    /// Join the scenario at this time (s): the navigator starts in flight, moving (outage
    /// windows before it are not scored).
    #[arg(long, value_name = "S", default_value_t = 0.0)]
    pub start_s: f64,
    /// Outage schedule (none | windows:START+DUR,... | periodic:... | random:...); default:
    /// 10, 30 and 60 s windows spread over the flight.
    #[arg(long, value_name = "SPEC")]
    pub outages: Option<String>,
    /// Catalog IMU.
    #[arg(long, default_value = "icm42688p", value_name = "NAME")]
    pub sensor: String,
    /// GNSS rate (Hz).
    #[arg(long, default_value_t = 5.0)]
    pub gnss_rate: f64,
    /// GNSS latency (s): fixes arrive this long after their time of validity.
    #[arg(long, default_value_t = 0.0)]
    pub latency: f64,
    /// Receiver noise.
    #[arg(long, value_enum, default_value_t = Receiver::Correlated)]
    pub receiver: Receiver,
    /// Sensor errors simulated.
    #[arg(long, value_enum, default_value_t = Errors::All)]
    pub errors: Errors,
    /// The navigator's settings: a TOML file of the schema of the daemon's `[navigator]` and a
    /// dataset's (docs/daemon.md). Its `sensor`, if given, is the filter's noise model; the
    /// simulated IMU is always `--sensor`.
    #[arg(long, value_name = "FILE")]
    pub navigator: Option<PathBuf>,
    /// Propagate the covariance every N IMU samples (1 = at IMU rate; default: the navigator's,
    /// 4), over the navigator file's.
    #[arg(long)]
    pub covariance_every: Option<u32>,
    /// Fraction of fixes that are outliers (50 m multipath jumps).
    #[arg(long, default_value_t = 0.0)]
    pub outliers: f64,
    /// Write CSV time series (run 0) and the JSON report into this directory.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Print the report as one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Write an MCAP recording for Foxglove of the first run: the solution and the truth on
    /// the map, the fixes, the attitude, gins's state and innovations, each window's score
    /// (`crate::report::mcap`).
    #[arg(long, value_name = "FILE")]
    pub mcap: Option<PathBuf>,
    /// Solution samples per second in `--mcap` (Hz of simulated time).
    #[arg(long, value_name = "HZ", default_value_t = 10.0)]
    pub mcap_rate_hz: f64,
}

/// `gins sim merge`.
#[derive(Debug, clap::Subcommand)]
pub enum SimCommand {
    /// The report over the shards of one sweep (`gins sim --seeds A..B --json`): exactly that
    /// of one run over all their seeds. The shards must be of the same experiment, without a
    /// seed twice.
    Merge {
        /// Shard files.
        #[arg(required = true)]
        shards: Vec<PathBuf>,
        /// Print the report as one JSON object.
        #[arg(long)]
        json: bool,
    },
}

/// What makes two shards parts of one sweep: every setting of the experiment but its seeds.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
struct Sweep {
    scenario: String,
    sensor: String,
    start_s: f64,
    outages: Option<String>,
    gnss_rate_hz: f64,
    latency_s: f64,
    receiver: String,
    errors: String,
    navigator: Option<String>,
    covariance_every: Option<u32>,
    outliers: f64,
    /// For the report's header.
    header: Header,
}

/// The report's first line.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
struct Header {
    scenario: String,
    sensor: String,
    imu_rate_hz: f64,
    gnss_rate_hz: f64,
    latency_s: f64,
    /// The sensor has errors the filter does not model (the report says so when NEES is out).
    unmodelled_errors: bool,
}

/// A shard's JSON: its report (as `gins sim --json`), its sweep and its runs.
#[derive(Debug, serde::Deserialize)]
struct Shard {
    sweep: Sweep,
    runs: Vec<RunSummary>,
}

/// `A..B` (both included) as a range of seeds.
fn parse_seeds(spec: &str) -> anyhow::Result<std::ops::RangeInclusive<u64>> {
    let (a, b) = spec.split_once("..").ok_or_else(|| anyhow::anyhow!("--seeds {spec}: expected A..B"))?;
    let parse = |v: &str| v.trim().parse::<u64>().map_err(|_| anyhow::anyhow!("--seeds {spec}: {v:?} is not a seed"));
    let (a, b) = (parse(a)?, parse(b)?);
    anyhow::ensure!(a <= b && b - a < 10_000, "--seeds {spec}: A must not exceed B, and a shard holds at most 10000 runs");
    Ok(a..=b)
}

/// The receiver noise of `gins sim --receiver`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Receiver {
    /// White noise only, of the same total σ: what a filter told `gnss_error = { sigma_m = 0,
    /// correlation_s = 1 }` models (the navigator otherwise expects a 3D fix to wander).
    White,
    /// White plus 1 m Gauss–Markov wander with τ = 60 s, as a single-point receiver errs and as
    /// the navigator models a 3D fix.
    Correlated,
}

/// The sensor errors of `gins sim --errors`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Errors {
    /// Every error of the catalog model.
    All,
    /// Only those the filter estimates or models as noise (biases, instability, white noise,
    /// scale factors, misalignment; no nonlinearity, quantization or bandwidth), for
    /// consistency experiments.
    Modelled,
}

/// Run the experiment and report, or merge shards.
pub fn run(args: &Args) -> anyhow::Result<()> {
    if let Some(SimCommand::Merge { shards, json }) = &args.command {
        return merge(shards, *json);
    }
    anyhow::ensure!(args.runs >= 1 && args.runs <= 10_000, "--runs must be in 1..=10000");
    let seeds = match &args.seeds {
        Some(spec) => parse_seeds(spec)?,
        None => args.seed..=args.seed + (args.runs as u64 - 1),
    };
    let count = seeds.clone().count();
    let scenario = load_scenario(&args.scenario)?;
    let catalog = load_catalog(None)?;
    let mut sensor = catalog.resolve(&args.sensor)?;
    let model = sensor.clone();
    if args.errors == Errors::Modelled {
        sensor = crate::eval::experiment::modelled_errors_only(&sensor);
    }
    let mut receiver = match args.receiver {
        Receiver::White => SimReceiverConfig::white(args.gnss_rate),
        Receiver::Correlated => SimReceiverConfig::typical(args.gnss_rate),
    };
    receiver.latency_s = args.latency;
    receiver.outlier_probability = args.outliers;
    receiver.outlier_m = 50.0;
    receiver.outages = match &args.outages {
        Some(spec) => spec.parse::<OutageSchedule>()?,
        None => default_outages(scenario.duration_s()),
    };
    receiver.validate()?;
    // A rewind replays samples for which the truth was set once only.
    anyhow::ensure!(args.start_s.is_finite() && (0.0..scenario.duration_s()).contains(&args.start_s), "--start-s {}: must be in 0..{} s (the scenario)", args.start_s, scenario.duration_s());
    let mut settings = match &args.navigator {
        Some(path) => crate::config::load_navigator_settings(path)?,
        None => NavigatorSettings::default(),
    };
    settings.covariance_every = args.covariance_every.or(settings.covariance_every);
    let model = match &settings.sensor {
        Some(name) => catalog.resolve(name)?,
        None => model,
    };
    let mut navigator = NavigatorConfig::for_sensor(&model, scenario.vehicle);
    let origin = args.navigator.as_ref().map_or_else(|| "navigator".to_string(), |p| p.display().to_string());
    settings.apply(&mut navigator).context(origin)?;
    let experiment = Experiment {
        navigator,
        scenario,
        sensor,
        receiver,
        sample_every_s: 1.0,
        fuse_at_arrival: false,
        start_s: args.start_s,
    };
    let header = Header {
        scenario: experiment.scenario.name.clone(),
        sensor: experiment.sensor.name.clone(),
        imu_rate_hz: experiment.scenario.imu_rate_hz,
        gnss_rate_hz: experiment.receiver.rate_hz,
        latency_s: experiment.receiver.latency_s,
        unmodelled_errors: experiment.sensor.gyro.nonlinearity > 0.0 || experiment.sensor.gyro.quantum > 0.0,
    };
    let sweep = Sweep {
        scenario: args.scenario.clone(),
        sensor: args.sensor.clone(),
        start_s: args.start_s,
        outages: args.outages.clone(),
        gnss_rate_hz: args.gnss_rate,
        latency_s: args.latency,
        receiver: format!("{:?}", args.receiver),
        errors: format!("{:?}", args.errors),
        navigator: args.navigator.as_ref().map(|p| p.display().to_string()),
        covariance_every: args.covariance_every,
        outliers: args.outliers,
        header,
    };
    anyhow::ensure!(args.mcap_rate_hz.is_finite() && args.mcap_rate_hz > 0.0, "--mcap-rate-hz {}: must be > 0", args.mcap_rate_hz);
    // Created first: a path that cannot be written fails before any run.
    let recorder = args.mcap.as_deref().map(crate::report::mcap::McapRecorder::create).transpose()?;
    let started = std::time::Instant::now();
    // Progress goes to stderr: bars on a terminal, a line per run in a log (on a cluster too).
    let progress = crate::report::progress::Steps::new(Progress::new("run", count as u64, LogLines::EachStep, !args.json && count > 1));
    let first_seed = *seeds.start();
    let (report, summaries, run0) = monte_carlo(&experiment, seeds, args.jobs.unwrap_or(0), || progress.step())?;
    progress.finish();
    if let Some(r) = recorder {
        // The first run again, recorded: the same seed flies the same run.
        crate::eval::experiment::run_recorded(&experiment, first_seed, Some(crate::eval::replay::McapPass { recorder: &r, rate_hz: args.mcap_rate_hz }))?;
        let counts = r.finish()?;
        tracing::info!(messages = ?counts, "MCAP written");
    }
    let wall = started.elapsed().as_secs_f64();
    if let Some(dir) = &args.out {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let mut csv = std::io::BufWriter::new(std::fs::File::create(dir.join("run0.csv"))?);
        writeln!(csv, "t_s,mode,in_outage,err_n_m,err_e_m,err_d_m,sigma_n_m,sigma_e_m,sigma_d_m,verr_n,verr_e,verr_d,vsig_n,vsig_e,vsig_d,att_err_n_deg,att_err_e_deg,att_err_d_deg,att_sigma_n_deg,att_sigma_e_deg,att_sigma_d_deg,nees_pos,nees_vel,nees_att")?;
        for e in &run0.epochs {
            let deg = |v: [f64; 3]| v.map(f64::to_degrees);
            let (ae, asg) = (deg(e.att_err_rad), deg(e.att_sigma_rad));
            writeln!(
                csv,
                "{:.3},{:?},{},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.4},{:.3},{:.3},{:.3}",
                e.t_s, e.mode, e.in_outage, e.pos_err_n_m[0], e.pos_err_n_m[1], e.pos_err_n_m[2], e.pos_sigma_n_m[0],
                e.pos_sigma_n_m[1], e.pos_sigma_n_m[2], e.vel_err_n_m_per_s[0], e.vel_err_n_m_per_s[1], e.vel_err_n_m_per_s[2],
                e.vel_sigma_n_m_per_s[0], e.vel_sigma_n_m_per_s[1], e.vel_sigma_n_m_per_s[2], ae[0], ae[1], ae[2], asg[0], asg[1], asg[2],
                e.nees[0], e.nees[1], e.nees[2]
            )?;
        }
        std::fs::write(dir.join("report.json"), serde_json::to_string_pretty(&json(&report, wall))?)?;
        plots(dir, &report, &run0, &experiment)?;
    }
    if args.json {
        let mut v = json(&report, wall);
        if args.seeds.is_some() {
            v["sweep"] = serde_json::to_value(&sweep)?;
            v["runs"] = serde_json::to_value(&summaries)?;
        }
        println!("{}", serde_json::to_string(&v)?);
        return Ok(());
    }
    print_report(&report, wall, &sweep.header);
    Ok(())
}

/// `gins sim merge`: the shards' runs in seed order, combined as one run over them would be.
fn merge(paths: &[PathBuf], as_json: bool) -> anyhow::Result<()> {
    let started = std::time::Instant::now();
    let mut sweep: Option<(Sweep, &PathBuf)> = None;
    let mut runs = Vec::new();
    for path in paths {
        let text = std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
        let shard: Shard = serde_json::from_str(&text).with_context(|| format!("{}: not a shard of `gins sim --seeds A..B --json`", path.display()))?;
        match &sweep {
            Some((s, first)) => anyhow::ensure!(*s == shard.sweep, "{} is of another experiment than {}: {:?} against {:?}", path.display(), first.display(), shard.sweep, s),
            None => sweep = Some((shard.sweep.clone(), path)),
        }
        runs.extend(shard.runs);
    }
    runs.sort_by_key(|r: &RunSummary| r.seed);
    if let Some(w) = runs.windows(2).find(|w| w[0].seed == w[1].seed) {
        anyhow::bail!("seed {} is in more than one shard", w[0].seed);
    }
    let (sweep, _) = sweep.ok_or_else(|| anyhow::anyhow!("no shard"))?;
    let report = combine(&runs);
    let wall = started.elapsed().as_secs_f64();
    if as_json {
        println!("{}", serde_json::to_string(&json(&report, wall))?);
    } else {
        print_report(&report, wall, &sweep.header);
    }
    Ok(())
}

fn json(r: &Report, wall_s: f64) -> serde_json::Value {
    serde_json::json!({
        "runs": r.runs,
        "outages": r.outages,
        "rms_horizontal_m_with_gnss": r.rms_horizontal_m_with_gnss,
        "nees": {
            "position": r.consistency.nees[0],
            "velocity": r.consistency.nees[1],
            "attitude": r.consistency.nees[2],
            "fraction_inside": r.consistency.nees_inside,
            "bounds": r.consistency.bounds,
        },
        "nis": { "position": r.consistency.nis, "bounds": r.consistency.nis_bounds, "log_likelihood_per_fix": r.consistency.log_likelihood_per_fix },
        "outliers": { "injected": r.outliers[0], "rejected": r.outliers[1] },
        "imu_samples": r.imu_samples,
        "wall_s": wall_s,
        "imu_samples_per_s": r.imu_samples as f64 / wall_s,
    })
}

fn print_report(r: &Report, wall_s: f64, x: &Header) {
    println!("gins sim: {} runs of '{}' with {} (IMU {} Hz), GNSS {} Hz, latency {} s", r.runs, x.scenario, x.sensor, x.imu_rate_hz, x.gnss_rate_hz, x.latency_s);
    let mut t = Table::new([
        "outage_s", "windows", "max_h_mean_m", "max_h_p95_m", "final_h_p95_m", "max_v_mean_m", "max_v_p95_m", "predicted_sigma_h_m",
    ]);
    for o in &r.outages {
        t.row([
            sig(o.duration_s, 3),
            o.windows.to_string(),
            sig(o.max_horizontal_m_mean, 3),
            sig(o.max_horizontal_m_p95, 3),
            sig(o.final_horizontal_m_p95, 3),
            sig(o.max_vertical_m_mean, 3),
            sig(o.max_vertical_m_p95, 3),
            sig(o.predicted_sigma_horizontal_m, 3),
        ]);
    }
    print!("\n{}", t.render());
    let c = &r.consistency;
    println!("\nRMS horizontal error with GNSS: {:.3} m", r.rms_horizontal_m_with_gnss);
    if c.nees.iter().any(|v| v.is_nan()) {
        println!("NEES: none, a run never navigated (no epoch every run has)");
    } else {
        println!(
            "NEES per degree of freedom (1 = consistent; 95 % bounds for {} runs: {:.3}..{:.3}):\n  position {:.3} ({:.0} % of epochs inside), velocity {:.3} ({:.0} %), attitude {:.3} ({:.0} %)",
            r.runs, c.bounds[0], c.bounds[1], c.nees[0], 100.0 * c.nees_inside[0], c.nees[1], 100.0 * c.nees_inside[1], c.nees[2], 100.0 * c.nees_inside[2]
        );
    }
    println!(
        "NIS of fused GNSS positions per dof: {:.3} (95 % bounds {:.3}..{:.3}); their innovations' log-likelihood {:.3} per fix",
        c.nis, c.nis_bounds[0], c.nis_bounds[1], c.log_likelihood_per_fix
    );
    let outside = c.nees.iter().any(|v| !v.is_nan() && !(c.bounds[0]..=c.bounds[1]).contains(v));
    if outside && x.unmodelled_errors {
        println!("  (this sensor model has errors the filter does not estimate — nonlinearity, quantization,\n   bandwidth; `--errors modelled` runs the consistency experiment without them)");
    }
    if r.outliers[0] > 0 {
        println!("outliers: {} injected, {} rejected", r.outliers[0], r.outliers[1]);
    }
    println!("{} IMU samples in {:.2} s ({:.0} samples/s)", r.imu_samples, wall_s, r.imu_samples as f64 / wall_s);
}

/// Horizontal error of run 0 against time with its ±3σ envelope and the outage windows
/// shaded; and the outage errors against the outage length.
fn plots(dir: &std::path::Path, report: &Report, run0: &crate::eval::experiment::RunResult, x: &Experiment) -> anyhow::Result<()> {
    use crate::report::plot::{Plot, Series};
    let h = |v: [f64; 3]| v[0].hypot(v[1]);
    let epochs = &run0.epochs;
    Plot {
        title: format!("{}: horizontal error, run 0 ({})", x.scenario.name, x.sensor.name),
        x_label: "time (s)".into(),
        y_label: "horizontal error (m)".into(),
        series: vec![
            Series { name: "|error|".into(), points: epochs.iter().map(|e| (e.t_s, h(e.pos_err_n_m))).collect(), color: "#1f5fbf", dashed: false, markers: false },
            Series { name: "3σ predicted".into(), points: epochs.iter().map(|e| (e.t_s, 3.0 * h(e.pos_sigma_n_m))).collect(), color: "#c0392b", dashed: true, markers: false },
        ],
        bands: run0.outages.iter().map(|o| (o.start_s, o.start_s + o.duration_s)).collect(),
        after_bands: run0.outages.iter().map(|o| (o.start_s + o.duration_s, o.start_s + o.duration_s + crate::eval::score::AFTER_WINDOW_S)).collect(),
        ..Default::default()
    }
    .write(dir, "horizontal_error")?;
    let by = |f: fn(&crate::eval::experiment::OutageSummary) -> f64| report.outages.iter().map(|o| (o.duration_s, f(o))).collect::<Vec<_>>();
    Plot {
        title: format!("{}: error at outage end over {} runs", x.scenario.name, report.runs),
        x_label: "outage length (s)".into(),
        y_label: "horizontal error (m)".into(),
        series: vec![
            Series { name: "max, mean".into(), points: by(|o| o.max_horizontal_m_mean), color: "#1f5fbf", dashed: false, markers: false },
            Series { name: "max, 95th percentile".into(), points: by(|o| o.max_horizontal_m_p95), color: "#2e8b57", dashed: false, markers: false },
            Series { name: "3σ predicted".into(), points: by(|o| 3.0 * o.predicted_sigma_horizontal_m), color: "#c0392b", dashed: true, markers: false },
        ],
        bands: Vec::new(),
    ..Default::default()
    }
    .write(dir, "error_vs_outage")?;
    plan_view(dir, run0, x)
}

/// Run 0 from above in local metres: the truth, the solution (truth + its error at each
/// sampled epoch), and the solution inside the outage windows in a colour of its own.
fn plan_view(dir: &std::path::Path, run0: &crate::eval::experiment::RunResult, x: &Experiment) -> anyhow::Result<()> {
    use crate::report::plot::{Plot, Series};
    let trajectory = x.scenario.trajectory()?;
    let dt = 1.0 / x.scenario.imu_rate_hz;
    // The truth at each epoch's time: the same generator, walked once.
    let mut truth = gins_fusion::sim::TruthGenerator::new(&trajectory, dt).map(|e| (e.state.t_s, e.state.position)).peekable();
    let Some(&(_, origin)) = truth.peek() else { return Ok(()) };
    let mut at_epochs = Vec::with_capacity(run0.epochs.len());
    for e in &run0.epochs {
        while truth.next_if(|(t, _)| *t < e.t_s - dt / 2.0).is_some() {}
        if let Some(&(_, p)) = truth.peek() {
            at_epochs.push((e, gins_fusion::earth::ned_offset(&origin, &p)));
        }
    }
    let en = |v: gins_fusion::Vec3| (v.y, v.x);
    let solution = |(e, t): &(&crate::eval::experiment::Epoch, gins_fusion::Vec3)| en(t + gins_fusion::Vec3::from(e.pos_err_n_m));
    Plot {
        title: format!("{}: plan view, run 0 ({})", x.scenario.name, x.sensor.name),
        x_label: "east (m)".into(),
        y_label: "north (m)".into(),
        series: vec![
            Series { name: "truth".into(), points: at_epochs.iter().map(|(_, t)| en(*t)).collect(), color: "#999999", dashed: false, markers: false },
            Series { name: "solution".into(), points: at_epochs.iter().map(solution).collect(), color: "#1f5fbf", dashed: false, markers: false },
            Series { name: "solution, GNSS withheld".into(), points: at_epochs.iter().filter(|(e, _)| e.in_outage).map(solution).collect(), color: "#c0392b", dashed: false, markers: true },
        ],
        equal_aspect: true,
        ..Default::default()
    }
    .write(dir, "plan_view")
}
