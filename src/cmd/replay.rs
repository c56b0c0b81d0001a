//! `gins replay`: recorded IMU + GNSS through the navigator, outage bridging scored against
//! RTK on the schedule of the dataset configuration ([`crate::eval::replay`]).

use crate::eval::dataset::{Dataset, ReplayMode};
use crate::eval::replay::{gnss_span, pass, windows, GnssSpan, WindowScore};
use crate::report::{sig, Table};
use crate::report::solution::SolutionWriter;
use anyhow::Context;
use gins_gnss::outage::{OutageSchedule, Window};
use std::io::Write;
use std::path::{Path, PathBuf};

/// Arguments of `gins replay`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Dataset configuration (e.g. config/datasets/rtklib-drive.toml).
    #[arg(long, value_name = "FILE")]
    pub config: PathBuf,
    /// `general` (no vehicle constraints), `ground` (ZUPT at stops, non-holonomic constraint)
    /// or `pedestrian` (ZUPT where the walker stops, no non-holonomic constraint).
    #[arg(long, default_value = "general")]
    pub mode: String,
    /// Replace the dataset's outage schedule (gins sim --outages syntax, GNSS time base).
    #[arg(long, value_name = "SPEC")]
    pub outages: Option<String>,
    /// Replace the IMU file.
    #[arg(long, value_name = "FILE")]
    pub imu: Option<PathBuf>,
    /// Replace the GNSS file.
    #[arg(long, value_name = "FILE")]
    pub gnss: Option<PathBuf>,
    /// Write report.json, trace.csv and a plot into this directory.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Print the report as one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Write the navigation solution of the pass without outages at every IMU sample to this
    /// CSV file (position, velocity, attitude, sensor errors, σ of all 21 states).
    #[arg(long, value_name = "FILE")]
    pub solution: Option<PathBuf>,
    /// Only estimate the IMU clock's offset from GNSS time from the turn rates (gyro z against
    /// the GNSS course rate), print it beside the configured `imu_time_offset_s`, and exit.
    #[arg(long)]
    pub estimate_time_offset: bool,
    /// Only measure how far the IMU's attitude drifts on its own over stretches of this many
    /// seconds: a free strapdown restarted from the GNSS-aided solution at each stretch's start,
    /// compared with it at the end; prints the RMS roll, pitch and yaw differences, and exits.
    #[arg(long, value_name = "SECONDS")]
    pub attitude_drift: Option<f64>,
    /// Only write the dataset in the peer filter KF-GINS's input formats into this directory
    /// (imu.txt: the IMU increments as gins reads them; gnss.txt and gnss_{L}s.txt: the fixes
    /// of the dataset's quality, without and with each outage length's windows), and exit.
    #[arg(long, value_name = "DIR")]
    pub export_kfgins: Option<PathBuf>,
    /// Only score KF-GINS navigation results as gins is scored, and exit: `L=FILE` for its run
    /// on gnss_{L}s.txt (`0=FILE`: on gnss.txt, for the RMS with GNSS). Repeatable.
    #[arg(long, value_name = "L=FILE")]
    pub score_kfgins: Vec<String>,
}

/// Per window length.
#[derive(Debug, Clone, serde::Serialize)]
pub struct OutageReport {
    /// L (s).
    pub duration_s: f64,
    /// Its windows.
    pub windows: Vec<WindowScore>,
    /// Mean of the per-window maxima (m).
    pub mean_max_horizontal_m: f64,
    /// Windows whose error stayed inside the 3σ predicted at each of its epochs
    /// ([`WindowScore::inside_3_sigma`]); none for a solution without σ (KF-GINS's).
    pub inside_3_sigma: Option<usize>,
}

impl OutageReport {
    /// The report of one length's `windows`; `with_sigma` when the solution predicted a σ.
    fn new(duration_s: f64, windows: Vec<WindowScore>, with_sigma: bool) -> Self {
        let n = windows.len().max(1) as f64;
        Self {
            duration_s,
            mean_max_horizontal_m: windows.iter().map(|w| w.max_horizontal_m).sum::<f64>() / n,
            inside_3_sigma: with_sigma.then(|| windows.iter().filter(|w| w.inside_3_sigma()).count()),
            windows,
        }
    }
}

/// What `gins replay` reports.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ReplayReport {
    /// Dataset.
    pub dataset: String,
    /// Mode.
    pub mode: ReplayMode,
    /// Per outage length.
    pub outages: Vec<OutageReport>,
    /// RMS horizontal error at RTK-fixed epochs with GNSS (m).
    pub rms_horizontal_m_with_gnss: f64,
    /// IMU samples processed (all passes).
    pub imu_samples: u64,
    /// Wall time of all passes (s).
    pub wall_s: f64,
    /// The pass without outages alone (the one that writes `--solution`).
    pub pass_without_outages: PassFigures,
    /// Peak resident memory of the process (kB; Linux `VmHWM`), if known.
    pub peak_rss_kb: Option<u64>,
}

/// Throughput of one pass.
#[derive(Debug, Clone, serde::Serialize)]
pub struct PassFigures {
    /// IMU samples processed.
    pub imu_samples: u64,
    /// Wall time (s).
    pub wall_s: f64,
    /// Samples per second of wall time.
    pub samples_per_s: f64,
    /// Solution lines written (`--solution`).
    pub solution_lines: Option<u64>,
    /// IMU rows dropped as repeats of the previous row (`imu_clock = "polled"` or
    /// `"sensor_grid"`).
    pub imu_repeated_rows: u64,
    /// IMU samples no read saw, restored on the sensor's grid, and the zones of lost samples
    /// restored and left as read (`imu_clock = "sensor_grid"`).
    pub imu_restored: crate::input::sensor_grid::GridCounts,
    /// GNSS positions fused.
    pub gnss_fused: u64,
    /// GNSS positions not fused, by reason (`not_aligned`: before the filter started, …).
    pub gnss_rejected_by_reason: std::collections::BTreeMap<&'static str, u64>,
    /// Mean NIS of the fused GNSS positions (3 when their predicted covariance is right).
    pub gnss_mean_nis: f64,
    /// Mean log-likelihood of the fused GNSS positions' innovations, per fix: how well the
    /// noise model predicts the fixes, without the outage score.
    pub gnss_mean_log_likelihood: f64,
}

/// The process's peak resident set (kB) from `/proc/self/status`, where there is one.
pub fn peak_rss_kb() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// `--estimate-time-offset`: the IMU clock's offset and drift from the turn rates, beside the
/// dataset's.
fn print_time_offset(d: &Dataset, config: &Path, json: bool) -> anyhow::Result<()> {
    let (e, clock) = d.estimate_time_offset().with_context(|| format!("{}: cannot estimate the IMU time offset", config.display()))?;
    if json {
        let clock = match &clock {
            Ok(c) => serde_json::json!({
                "offset_at_first_sample_s": c.offset_s,
                "sigma_offset_s": c.sigma_offset_s,
                "first_sample_t_s": c.reference_t_s,
                "drift_beyond_configured_ppm": c.drift_ppm,
                "sigma_drift_ppm": c.sigma_drift_ppm,
                "chi2_per_dof": c.chi2_per_dof,
                "segments": c.segments.iter().map(|(t, s)| serde_json::json!({"middle_t_s": t, "offset_s": s.offset_s, "sigma_s": s.sigma_s, "epochs": s.epochs})).collect::<Vec<_>>(),
                "segments_refused": c.segments_refused,
            }),
            Err(why) => serde_json::json!({ "error": why.to_string() }),
        };
        let v = serde_json::json!({
            "offset_s": e.offset_s,
            "sigma_s": e.sigma_s,
            "epochs": e.epochs,
            "rms_turn_rate_difference_rad_per_s": e.rms_rad_per_s,
            "rms_turn_rate_difference_at_zero_rad_per_s": e.rms_at_zero_rad_per_s,
            "configured_offset_s": d.imu_time_offset_s,
            "configured_clock_drift_ppm": d.imu_clock_drift_ppm,
            "clock": clock,
        });
        println!("{v}");
        return Ok(());
    }
    println!(
        "IMU time offset from turn rates: {:+.3} ± {:.3} s over {} GNSS epochs (RMS turn-rate difference {:.2} °/s, {:.2} °/s at 0); configured: {:+.3} s",
        e.offset_s,
        e.sigma_s,
        e.epochs,
        e.rms_rad_per_s.to_degrees(),
        e.rms_at_zero_rad_per_s.to_degrees(),
        d.imu_time_offset_s
    );
    match clock {
        Ok(c) => {
            println!(
                "IMU clock drift from {} segments of 60 s ({} refused): {:+.0} ± {:.0} ppm beyond the configured {:+.1} ppm (χ² per degree of freedom {:.2}); offset at the first sample: {:+.3} ± {:.3} s",
                c.segments.len(),
                c.segments_refused,
                c.drift_ppm,
                c.sigma_drift_ppm,
                d.imu_clock_drift_ppm,
                c.chi2_per_dof,
                c.offset_s,
                c.sigma_offset_s
            );
            let segments: Vec<String> = c.segments.iter().map(|(t, s)| format!("{:.0} s: {:+.3} ± {:.3}", t - c.reference_t_s, s.offset_s, s.sigma_s)).collect();
            println!("segment offsets (middle, from the first sample): {}", segments.join(", "));
        }
        Err(why) => println!("IMU clock drift: not estimated: {why}"),
    }
    Ok(())
}

/// `--attitude-drift`: the free-inertial attitude drift against the aided solution.
fn print_attitude_drift(d: &Dataset, nav: gins_fusion::nav::NavigatorConfig, stretch_s: f64, json: bool) -> anyhow::Result<()> {
    let a = crate::eval::attitude_drift::measure(d, nav, stretch_s)?;
    if json {
        println!("{}", serde_json::to_string(&a)?);
    } else {
        println!(
            "{}: free-inertial attitude drift over {} stretches of {} s, RMS against the aided solution: roll {:.3}°, pitch {:.3}°, yaw {:.3}°",
            d.name, a.stretches, a.stretch_s, a.rms_roll_deg, a.rms_pitch_deg, a.rms_yaw_deg
        );
    }
    Ok(())
}

/// The groups of windows to score, by length: the dataset's schedule, or the one given, laid
/// on the GNSS file's span.
fn outage_groups(d: &Dataset, schedule: Option<&OutageSchedule>, span: &GnssSpan) -> Vec<(f64, Vec<Window>)> {
    match schedule {
        Some(schedule) => {
            let set = schedule.windows(span.first_s, span.last_rtk_s);
            let mut lengths: Vec<f64> = set.iter().map(|w| w.duration_s).collect();
            lengths.sort_by(f64::total_cmp);
            lengths.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
            lengths.iter().map(|&l| (l, set.iter().filter(|w| (w.duration_s - l).abs() < 1e-9).copied().collect())).collect()
        }
        None => d.outages.durations_s.iter().map(|&l| (l, windows(&d.outages, l, span.last_rtk_s))).collect(),
    }
}

/// `--export-kfgins`.
fn export_kfgins(d: &Dataset, groups: &[(f64, Vec<Window>)], dir: &Path) -> anyhow::Result<()> {
    let e = crate::eval::peer::export(d, groups, dir)?;
    println!("{}: {} IMU samples ({} rows refused)", e.imu.0.display(), e.imu.1, e.imu_refused);
    for (l, path, n) in &e.gnss {
        let what = if *l > 0.0 { format!("{l} s outages withheld") } else { "no outages".into() };
        println!("{}: {n} fixes ({what})", path.display());
    }
    Ok(())
}

/// `--score-kfgins`: KF-GINS's results scored as gins's are.
fn score_kfgins(d: &Dataset, groups: &[(f64, Vec<Window>)], runs: &[String], json: bool) -> anyhow::Result<()> {
    let mut outages = Vec::new();
    let mut rms_with_gnss = None;
    for run in runs {
        let (l, file) = run.split_once('=').with_context(|| format!("--score-kfgins {run}: expected L=FILE"))?;
        let l: f64 = l.trim().parse().with_context(|| format!("--score-kfgins {run}: {l} is not a number of seconds"))?;
        let windows: &[Window] = if l == 0.0 {
            &[]
        } else {
            &groups.iter().find(|(g, _)| (g - l).abs() < 1e-9).with_context(|| format!("--score-kfgins {run}: the schedule has no {l} s windows"))?.1
        };
        let (scores, rms) = crate::eval::peer::score_nav(d, windows, Path::new(file))?;
        if l == 0.0 {
            rms_with_gnss = Some(rms);
            continue;
        }
        outages.push(OutageReport::new(l, scores, false));
    }
    if json {
        println!("{}", serde_json::json!({ "outages": outages, "rms_horizontal_m_with_gnss": rms_with_gnss }));
        return Ok(());
    }
    let mut t = Table::new(["outage (s)", "windows", "mean max horizontal (m)", "worst window (m)"]);
    for o in &outages {
        let worst = o.windows.iter().map(|w| w.max_horizontal_m).fold(0.0, f64::max);
        t.row([format!("{}", o.duration_s), o.windows.len().to_string(), sig(o.mean_max_horizontal_m, 3), sig(worst, 3)]);
    }
    println!("KF-GINS on {}, scored as gins replay scores (horizontal error at the antenna, RTK-fixed epochs):", d.name);
    print!("{}", t.render());
    if let Some(rms) = rms_with_gnss {
        println!("\nRMS horizontal error with GNSS: {} m", sig(rms, 3));
    }
    Ok(())
}

/// Run the replay and report.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let mut d = Dataset::load(&args.config)?;
    if let Some(p) = &args.imu {
        d.imu = p.clone();
    }
    if let Some(p) = &args.gnss {
        d.gnss = p.clone();
    }
    if args.estimate_time_offset {
        return print_time_offset(&d, &args.config, args.json);
    }
    let mode = match args.mode.as_str() {
        "general" => ReplayMode::General,
        "ground" => ReplayMode::Ground,
        "pedestrian" => ReplayMode::Pedestrian,
        other => anyhow::bail!("--mode {other}: expected general, ground or pedestrian"),
    };
    let nav = d.navigator(mode)?;
    if let Some(stretch_s) = args.attitude_drift {
        return print_attitude_drift(&d, nav, stretch_s, args.json);
    }
    let started = std::time::Instant::now();
    // A given schedule is checked before anything runs.
    let schedule: Option<OutageSchedule> = args.outages.as_deref().map(str::parse).transpose()?;
    if let Some(s) = &schedule {
        s.validate()?;
    }
    if args.export_kfgins.is_some() || !args.score_kfgins.is_empty() {
        let groups = outage_groups(&d, schedule.as_ref(), &gnss_span(&d.gnss)?);
        if let Some(dir) = &args.export_kfgins {
            export_kfgins(&d, &groups, dir)?;
        }
        if !args.score_kfgins.is_empty() {
            score_kfgins(&d, &groups, &args.score_kfgins, args.json)?;
        }
        return Ok(());
    }
    // Progress only where someone watches: on a terminal, not into a log file.
    let show = !args.json && std::io::IsTerminal::is_terminal(&std::io::stderr());
    // Progress on stderr, a line rewritten at each whole percent.
    let progress = |label: String| {
        let mut shown = -1i64;
        move |f: f64| {
            let percent = (100.0 * f).floor() as i64;
            if show && percent != shown {
                shown = percent;
                eprint!("\r{label} {percent:>3} %");
            }
        }
    };
    let mut writer = match &args.solution {
        Some(path) => {
            let file = std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
            let sink: Box<dyn Write + Send> = Box::new(std::io::BufWriter::with_capacity(1 << 16, file));
            Some(SolutionWriter::new(sink).with_context(|| format!("cannot write {}", path.display()))?)
        }
        None => None,
    };
    // The pass without outages comes first: it also finds the GNSS file's span, which the
    // windows are laid on (both files are streamed; nothing is read ahead).
    let clean_started = std::time::Instant::now();
    let clean = pass(&d, nav, &[], writer.as_mut(), progress("pass without outages".into()))?;
    let solution_lines = match writer {
        Some(w) => {
            let lines = w.lines();
            w.finish().context("cannot write the solution")?;
            Some(lines)
        }
        None => None,
    };
    let clean_wall_s = clean_started.elapsed().as_secs_f64();
    let last_rtk = clean.span.last_rtk_s;
    anyhow::ensure!(last_rtk.is_finite(), "{}: no RTK-fixed epochs to score against", d.gnss.display());
    let groups = outage_groups(&d, schedule.as_ref(), &clean.span);
    let mut samples = clean.imu_samples;
    let mut outages = Vec::new();
    let mut traces = Vec::new();
    for (k, (l, w)) in groups.iter().enumerate() {
        let p = pass(&d, nav, w, None, progress(format!("{l} s outages ({}/{})", k + 1, groups.len())))?;
        samples += p.imu_samples;
        outages.push(OutageReport::new(*l, p.windows, true));
        traces.push((*l, p.trace));
    }
    if show {
        eprintln!();
    }
    let report = ReplayReport {
        dataset: d.name.clone(),
        mode,
        outages,
        rms_horizontal_m_with_gnss: clean.rms_with_gnss_m,
        imu_samples: samples,
        wall_s: started.elapsed().as_secs_f64(),
        pass_without_outages: PassFigures {
            imu_samples: clean.imu_samples,
            wall_s: clean_wall_s,
            samples_per_s: clean.imu_samples as f64 / clean_wall_s,
            solution_lines,
            imu_repeated_rows: clean.imu_repeated,
            imu_restored: clean.imu_restored,
            gnss_fused: clean.counters.gnss_fused,
            gnss_rejected_by_reason: clean.gnss_rejected_by_reason.clone(),
            gnss_mean_nis: clean.gnss_innovations.mean_nis(),
            gnss_mean_log_likelihood: clean.gnss_innovations.mean_log_likelihood(),
        },
        peak_rss_kb: peak_rss_kb(),
    };
    if let Some(dir) = &args.out {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        std::fs::write(dir.join("report.json"), serde_json::to_string_pretty(&report)?)?;
        let mut csv = std::io::BufWriter::new(std::fs::File::create(dir.join("trace.csv"))?);
        writeln!(csv, "outage_length_s,t_s,horizontal_error_m,predicted_sigma_horizontal_m,in_outage")?;
        for (l, trace) in &traces {
            for (t, e, s, w) in trace {
                writeln!(csv, "{l},{t:.3},{e:.4},{s:.4},{w}")?;
            }
        }
        csv.flush()?;
        let colors = ["#1f5fbf", "#2e8b57", "#c0392b", "#8e44ad"];
        crate::report::plot::Plot {
            title: format!("{}: horizontal error against RTK ({:?} mode)", d.name, mode),
            x_label: "GPS time of week (s)".into(),
            y_label: "horizontal error (m)".into(),
            series: traces
                .iter()
                .enumerate()
                .map(|(i, (l, t))| crate::report::plot::Series {
                    name: format!("{l} s outages"),
                    points: t.iter().filter(|p| p.1.is_finite()).map(|p| (p.0, p.1)).collect(),
                    color: colors[i % colors.len()],
                    dashed: false,
                    markers: false,
                })
                .collect(),
            bands: Vec::new(),
        }
        .write(dir, "horizontal_error")?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    println!("{} — {:?} mode, {} IMU samples in {:.2} s ({:.0} samples/s over all passes)", d.name, mode, report.imu_samples, report.wall_s, report.imu_samples as f64 / report.wall_s);
    let single = &report.pass_without_outages;
    let written = single.solution_lines.map_or_else(String::new, |n| format!(", {n} solution lines written"));
    let rss = report.peak_rss_kb.map_or_else(String::new, |kb| format!("; peak memory {:.1} MB", kb as f64 / 1024.0));
    println!("pass without outages: {} samples in {:.3} s ({:.0} samples/s{written}){rss}", single.imu_samples, single.wall_s, single.samples_per_s);
    if d.navigator.white_noise_from_rest() {
        // The values the navigator uses (measured once, in `Dataset::navigator`).
        let (arw, vrw) = (nav.noise.gyro_white, nav.noise.accel_white);
        let axes = |v: gins_fusion::Vec3, unit: f64, decimals: usize| v.iter().map(|x| format!("{:.decimals$}", x / unit)).collect::<Vec<_>>().join(" / ");
        println!(
            "white noise from the rest period (body x / y / z): ARW {} °/√h, VRW {} m/s/√h",
            axes(arw, gins_fusion::units::DEG_PER_SQRT_H, 2),
            axes(vrw, gins_fusion::units::M_PER_S_PER_SQRT_H, 3)
        );
    }
    println!();
    let mut t = Table::new(["outage (s)", "windows", "mean max horizontal (m)", "worst window (m)", "worst error/σ", "inside 3σ"]);
    for o in &report.outages {
        let worst = o.windows.iter().map(|w| w.max_horizontal_m).fold(0.0, f64::max);
        let worst_normalized = o.windows.iter().map(|w| w.max_normalized_horizontal).fold(0.0, f64::max);
        t.row([
            format!("{}", o.duration_s),
            o.windows.len().to_string(),
            sig(o.mean_max_horizontal_m, 3),
            sig(worst, 3),
            format!("{worst_normalized:.2}"),
            format!("{}/{}", o.inside_3_sigma.unwrap_or(0), o.windows.len()),
        ]);
    }
    println!("(inside 3σ: every withheld RTK epoch's error within 3× the σ predicted at that epoch)");
    print!("{}", t.render());
    println!("\nRMS horizontal error with GNSS: {} m", sig(report.rms_horizontal_m_with_gnss, 3));
    let c = clean.counters;
    let reasons = if clean.gnss_rejected_by_reason.is_empty() {
        String::new()
    } else {
        let each: Vec<String> = clean.gnss_rejected_by_reason.iter().map(|(reason, n)| format!("{n} {reason}")).collect();
        format!(" ({})", each.join(", "))
    };
    println!(
        "Pass without outages: {} GNSS fixes fused, {} rejected{reasons}, {} resets, {} zero-velocity updates; {} IMU rows refused, {} dropped as repeats, {} unread samples restored in {} zones ({} zones left as read)",
        c.gnss_fused, c.gnss_rejected, c.resets, c.zupts, clean.imu_refused, clean.imu_repeated, clean.imu_restored.restored, clean.imu_restored.zones_restored, clean.imu_restored.zones_left
    );
    let innovations = clean.gnss_innovations;
    println!(
        "Fused GNSS positions: mean NIS {:.2} (3 when their σ and the filter's are right), innovations' log-likelihood {:.3} per fix",
        innovations.mean_nis(),
        innovations.mean_log_likelihood()
    );
    Ok(())
}
