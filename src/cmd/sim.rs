//! `gins sim`: the outage-bridging experiment — a scenario flown by a catalog sensor with a
//! simulated receiver and its outages, over Monte Carlo seeds, scored against the truth.

use crate::config::{load_catalog, load_scenario};
use crate::eval::experiment::{default_outages, monte_carlo, Experiment, Report};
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
pub struct Args {
    /// A scenario file, or the name of a shipped one.
    #[arg(long, default_value = "uav-survey", value_name = "FILE|NAME")]
    pub scenario: String,
    /// Monte Carlo runs.
    #[arg(long, default_value_t = 10)]
    pub runs: usize,
    /// Seed of the first run (run i uses seed + i).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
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

/// Run the experiment and report.
pub fn run(args: &Args) -> anyhow::Result<()> {
    anyhow::ensure!(args.runs >= 1 && args.runs <= 10_000, "--runs must be in 1..=10000");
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
    let started = std::time::Instant::now();
    let mut progress = Progress::new("run", args.runs as u64, LogLines::EachStep, !args.json && args.runs > 1);
    let (report, runs) = monte_carlo(&experiment, args.runs, args.seed, |done, _| progress.set(done as u64))?;
    progress.finish();
    let wall = started.elapsed().as_secs_f64();
    if let Some(dir) = &args.out {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let mut csv = std::io::BufWriter::new(std::fs::File::create(dir.join("run0.csv"))?);
        writeln!(csv, "t_s,mode,in_outage,err_n_m,err_e_m,err_d_m,sigma_n_m,sigma_e_m,sigma_d_m,verr_n,verr_e,verr_d,vsig_n,vsig_e,vsig_d,att_err_n_deg,att_err_e_deg,att_err_d_deg,att_sigma_n_deg,att_sigma_e_deg,att_sigma_d_deg,nees_pos,nees_vel,nees_att")?;
        for e in &runs[0].epochs {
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
        plots(dir, &report, &runs[0], &experiment)?;
    }
    if args.json {
        println!("{}", serde_json::to_string(&json(&report, wall))?);
        return Ok(());
    }
    print_report(&report, wall, &experiment);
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

fn print_report(r: &Report, wall_s: f64, x: &Experiment) {
    println!(
        "gins sim: {} runs of '{}' with {} (IMU {} Hz), GNSS {} Hz, latency {} s",
        r.runs, x.scenario.name, x.sensor.name, x.scenario.imu_rate_hz, x.receiver.rate_hz, x.receiver.latency_s
    );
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
    println!(
        "NEES per degree of freedom (1 = consistent; 95 % bounds for {} runs: {:.3}..{:.3}):\n  position {:.3} ({:.0} % of epochs inside), velocity {:.3} ({:.0} %), attitude {:.3} ({:.0} %)",
        r.runs, c.bounds[0], c.bounds[1], c.nees[0], 100.0 * c.nees_inside[0], c.nees[1], 100.0 * c.nees_inside[1], c.nees[2], 100.0 * c.nees_inside[2]
    );
    println!(
        "NIS of fused GNSS positions per dof: {:.3} (95 % bounds {:.3}..{:.3}); their innovations' log-likelihood {:.3} per fix",
        c.nis, c.nis_bounds[0], c.nis_bounds[1], c.log_likelihood_per_fix
    );
    let outside = c.nees.iter().any(|v| !(c.bounds[0]..=c.bounds[1]).contains(v));
    if outside && (x.sensor.gyro.nonlinearity > 0.0 || x.sensor.gyro.quantum > 0.0) {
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
    }
    .write(dir, "error_vs_outage")?;
    Ok(())
}
