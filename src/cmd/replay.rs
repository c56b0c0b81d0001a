//! `gins replay`: recorded IMU + GNSS through the navigator, outage bridging scored against
//! RTK on the schedule of the dataset configuration ([`crate::eval::replay`]).

use crate::eval::dataset::{Dataset, ReplayMode};
use crate::eval::replay::{pass, windows, GnssSpan, Trace, WindowScore};
use crate::report::progress::{LogLines, Progress};
use crate::report::{sig, Table};
use crate::report::solution::SolutionWriter;
use anyhow::Context;
use gins_gnss::outage::{OutageSchedule, Window};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The dataset a command reads: its configuration, with the IMU or GNSS file replaced.
#[derive(Debug, clap::Args)]
pub struct DatasetArgs {
    /// Dataset configuration (e.g. config/datasets/rtklib-drive.toml).
    #[arg(long, value_name = "FILE")]
    pub config: PathBuf,
    /// Replace the IMU file.
    #[arg(long, value_name = "FILE")]
    pub imu: Option<PathBuf>,
    /// Replace the GNSS file.
    #[arg(long, value_name = "FILE")]
    pub gnss: Option<PathBuf>,
}

impl DatasetArgs {
    /// The dataset, with the files replaced.
    pub fn load(&self) -> anyhow::Result<Dataset> {
        let mut d = Dataset::load(&self.config)?;
        if let Some(p) = &self.imu {
            d.imu = p.clone();
        }
        if let Some(p) = &self.gnss {
            d.gnss = p.clone();
        }
        Ok(d)
    }
}

/// An outage schedule given on the command line, checked before anything runs.
pub fn parse_schedule(spec: Option<&str>) -> anyhow::Result<Option<OutageSchedule>> {
    let schedule: Option<OutageSchedule> = spec.map(str::parse).transpose()?;
    if let Some(s) = &schedule {
        s.validate()?;
    }
    Ok(schedule)
}

/// Arguments of `gins replay`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The dataset.
    #[command(flatten)]
    pub dataset: DatasetArgs,
    /// Which constraints the navigator applies.
    #[arg(long, value_enum, default_value_t = ReplayMode::General)]
    pub mode: ReplayMode,
    /// Replace the dataset's outage schedule (gins sim --outages syntax, GNSS time base).
    #[arg(long, value_name = "SPEC")]
    pub outages: Option<String>,
    /// Write report.json, trace.csv and a plot into this directory.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Print the report as one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Write the navigation solution of the pass without outages at every IMU sample to this
    /// CSV file (position, velocity, attitude, sensor errors, σ of the 21 navigation, bias and scale-factor states).
    #[arg(long, value_name = "FILE")]
    pub solution: Option<PathBuf>,
    /// Write an MCAP recording for Foxglove of the pass with the longest outages (the pass
    /// without outages when there are none): the solution and the fixes on the map, the
    /// withheld fixes, the attitude, gins's state, innovation and outage messages
    /// (`crate::report::mcap`).
    #[arg(long, value_name = "FILE")]
    pub mcap: Option<PathBuf>,
    /// Solution samples per second of the recording in `--mcap` (Hz of input time; the IMU
    /// rate or more writes every sample).
    #[arg(long, value_name = "HZ", default_value_t = 10.0)]
    pub mcap_rate_hz: f64,
    /// Begin at this GNSS time (s, the files' time base): everything earlier is skipped, as
    /// if the recording started there, moving or not. Windows are scored from the first
    /// navigating sample on.
    #[arg(long, value_name = "TOW")]
    pub start_s: Option<f64>,
}

/// How the navigator started (`gins replay`'s `alignment`).
#[derive(Debug, Clone, serde::Serialize)]
pub struct AlignmentReport {
    /// Where the replay began (s; the recording's first sample without `--start-s`).
    pub start_s: Option<f64>,
    /// How attitude was found: the static levelling (on a rest the navigator checks) and the
    /// heading source.
    pub mode_used: String,
    /// From the start to the first navigating (GNSS-aided) sample (s); absent if never.
    pub navigating_after_s: Option<f64>,
    /// The attitude σ then, largest axis (deg).
    pub attitude_sigma_deg: Option<f64>,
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
    /// GNSS positions the filter refused over the whole pass, by reason (the withheld ones are
    /// not offered, so not counted); none for another program's solution.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gnss_rejected_by_reason: Option<std::collections::BTreeMap<&'static str, u64>>,
}

impl OutageReport {
    /// The report of one length's `windows`; `with_sigma` when the solution predicted a σ.
    pub fn new(duration_s: f64, windows: Vec<WindowScore>, with_sigma: bool) -> Self {
        let n = windows.len().max(1) as f64;
        Self {
            duration_s,
            mean_max_horizontal_m: windows.iter().map(|w| w.max_horizontal_m).sum::<f64>() / n,
            inside_3_sigma: with_sigma.then(|| windows.iter().filter(|w| w.inside_3_sigma()).count()),
            windows,
            gnss_rejected_by_reason: None,
        }
    }

    /// The longest time to come back inside 3σ after a window (s); infinite when one never did
    /// within [`crate::eval::score::AFTER_WINDOW_S`].
    pub fn worst_back_inside_s(&self) -> f64 {
        self.windows.iter().map(|w| w.after_window.back_inside_3_sigma_s.unwrap_or(f64::INFINITY)).fold(0.0, f64::max)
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
    /// RMS horizontal error at reference epochs with GNSS (m).
    pub rms_horizontal_m_with_gnss: f64,
    /// RMS attitude error with GNSS (deg), where the reference gives attitudes.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rms_attitude_deg_with_gnss: Option<f64>,
    /// What the scores are against: the GNSS file's RTK-fixed epochs, or the `reference` file.
    pub reference: String,
    /// IMU samples processed (all passes).
    pub imu_samples: u64,
    /// Wall time of all passes (s).
    pub wall_s: f64,
    /// The pass without outages alone (the one that writes `--solution`).
    pub pass_without_outages: PassFigures,
    /// Peak resident memory of the process (kB; Linux `VmHWM`), if known.
    pub peak_rss_kb: Option<u64>,
    /// How the navigator started.
    pub alignment: AlignmentReport,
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
    /// The white noise the filter ran with (the levelling rest's where above the configured).
    pub white_noise: Option<crate::daemon::messages::WhiteNoise>,
    /// The installation as estimated at the end of the pass: mounting (°), the constraint's
    /// point (m), the GNSS time tag (s) and the receiver's wander (m), each with its σ.
    pub installation: Option<gins_fusion::nav::installation::InstallationEstimate>,
    /// The navigator's counters (resets, alignments in motion, attitudes found again …).
    pub navigator: gins_fusion::nav::NavCounters,
}

impl PassFigures {
    /// The figures of the pass without outages, `wall_s` long.
    fn of(clean: &crate::eval::replay::Pass, wall_s: f64, solution_lines: Option<u64>) -> Self {
        Self {
            imu_samples: clean.imu_samples,
            wall_s,
            samples_per_s: clean.imu_samples as f64 / wall_s,
            solution_lines,
            imu_repeated_rows: clean.imu_repeated,
            imu_restored: clean.imu_restored,
            gnss_fused: clean.counters.gnss_fused,
            navigator: clean.counters,
            gnss_rejected_by_reason: clean.gnss_rejected_by_reason.clone(),
            gnss_mean_nis: clean.gnss_innovations.mean_nis(),
            gnss_mean_log_likelihood: clean.gnss_innovations.mean_log_likelihood(),
            white_noise: clean.white_noise,
            installation: clean.installation,
        }
    }
}

/// The process's peak resident set (kB) from `/proc/self/status`, where there is one.
pub fn peak_rss_kb() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// The groups of windows to score, by length: the dataset's schedule, or the one given, laid
/// on the GNSS file's span.
pub fn outage_groups(d: &Dataset, schedule: Option<&OutageSchedule>, span: &GnssSpan) -> Vec<(f64, Vec<Window>)> {
    match schedule {
        Some(schedule) => {
            let set = schedule.windows(span.first_s, span.last_reference_s);
            let mut lengths: Vec<f64> = set.iter().map(|w| w.duration_s).collect();
            lengths.sort_by(f64::total_cmp);
            lengths.dedup_by(|a, b| (*a - *b).abs() < 1e-9);
            lengths.iter().map(|&l| (l, set.iter().filter(|w| (w.duration_s - l).abs() < 1e-9).copied().collect())).collect()
        }
        None => d.outages.durations_s.iter().map(|&l| (l, windows(&d.outages, l, span.last_reference_s))).collect(),
    }
}

/// Run the replay and report.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let mut d = args.dataset.load()?;
    d.start_s = args.start_s;
    let nav = d.navigator(args.mode)?;
    let started = std::time::Instant::now();
    let schedule = parse_schedule(args.outages.as_deref())?;
    anyhow::ensure!(args.mcap_rate_hz.is_finite() && args.mcap_rate_hz > 0.0, "--mcap-rate-hz {}: must be > 0", args.mcap_rate_hz);
    // Created first: a path that cannot be written fails before any pass runs.
    let recorder = args.mcap.as_deref().map(crate::report::mcap::McapRecorder::create).transpose()?;
    let mcap_pass = recorder.as_ref().map(|r| crate::eval::replay::McapPass { recorder: r, rate_hz: args.mcap_rate_hz });
    let show = !args.json;
    // The pass without outages comes first: it also finds the GNSS file's span, which the
    // windows are laid on (both files are streamed; nothing is read ahead).
    let mut progress = Progress::new("pass without outages", 100, LogLines::AtEnd, show);
    // `--outages none`: the pass without outages is the only one, and the one recorded.
    let no_outages = args.outages.as_deref() == Some("none");
    let (clean, clean_wall_s, solution_lines) = pass_without_outages(&d, nav, args.solution.as_deref(), mcap_pass.filter(|_| no_outages), |f| progress.set(percent(f)))?;
    progress.finish();
    anyhow::ensure!(clean.span.last_reference_s.is_finite(), "{}: no reference epochs to score against (RTK-fixed, or the dataset's `reference`)", d.reference.as_deref().unwrap_or(&d.gnss).display());
    // A window is scored only once the navigator is navigating: before, there is nothing to
    // bridge (with the recording's own start, every window already is).
    let navigating_s = clean.navigating_from.map_or(f64::INFINITY, |(t, _)| t);
    let groups: Vec<_> = outage_groups(&d, schedule.as_ref(), &clean.span)
        .into_iter()
        .map(|(l, w)| (l, w.into_iter().filter(|w| w.start_s >= navigating_s).collect::<Vec<_>>()))
        .filter(|(_, w)| !w.is_empty())
        .collect();
    let mut samples = clean.imu_samples;
    let (mut outages, mut traces) = (Vec::new(), Vec::new());
    // The outage passes are independent: in parallel, one per core (rayon), a line each as it
    // ends in a log.
    let progress = crate::report::progress::Steps::new(Progress::new("outage passes", groups.len() as u64, LogLines::EachStep, show));
    let passes = {
        use rayon::prelude::*;
        let last = groups.len().saturating_sub(1);
        groups
            .par_iter()
            .enumerate()
            .map(|(k, (_, w))| {
                let p = pass(&d, nav, w, None, mcap_pass.filter(|_| k == last), |_| {});
                progress.step();
                p
            })
            .collect::<anyhow::Result<Vec<_>>>()?
    };
    progress.finish();
    if groups.is_empty() && !no_outages {
        if let Some(m) = mcap_pass {
            pass(&d, nav, &[], None, Some(m), |_| {})?;
        }
    }
    if let (Some(r), Some(path)) = (recorder, &args.mcap) {
        let counts = r.finish()?;
        tracing::info!(path = %path.display(), messages = ?counts, "MCAP written");
    }
    for ((l, _), p) in groups.iter().zip(passes) {
        samples += p.imu_samples;
        let mut o = OutageReport::new(*l, p.windows, true);
        o.gnss_rejected_by_reason = Some(p.gnss_rejected_by_reason);
        outages.push(o);
        traces.push((*l, p.trace));
    }
    let report = ReplayReport {
        dataset: d.name.clone(),
        mode: args.mode,
        outages,
        rms_horizontal_m_with_gnss: clean.rms_with_gnss_m,
        rms_attitude_deg_with_gnss: clean.rms_attitude_with_gnss_deg,
        reference: match &d.reference {
            Some(path) => path.display().to_string(),
            None => format!("{} (RTK-fixed epochs)", d.gnss.display()),
        },
        imu_samples: samples,
        wall_s: started.elapsed().as_secs_f64(),
        pass_without_outages: PassFigures::of(&clean, clean_wall_s, solution_lines),
        peak_rss_kb: peak_rss_kb(),
        alignment: AlignmentReport {
            start_s: args.start_s,
            mode_used: {
                let heading = match clean.counters.yaws_from_manoeuvres {
                    0 => heading_name(&nav.alignment.heading),
                    _ => "from the manoeuvres (Gaussian sum of yaw EKFs)",
                };
                match clean.counters.in_motion_alignments {
                    0 => format!("static levelling at rest, heading {heading}"),
                    _ => format!("in motion: velocity matching, yaw prior {heading}"),
                }
            },
            navigating_after_s: clean.navigating_from.map(|(t, _)| t - args.start_s.unwrap_or(clean.span.first_s)),
            attitude_sigma_deg: clean.navigating_from.map(|(_, s)| s),
        },
    };
    if let Some(dir) = &args.out {
        write_out(&report, &traces, &clean.reference_track, dir)?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    print_report(&d, &report, &clean);
    Ok(())
}

fn heading_name(h: &gins_fusion::nav::HeadingSource) -> &'static str {
    match h {
        gins_fusion::nav::HeadingSource::Fixed { .. } => "fixed",
        gins_fusion::nav::HeadingSource::Gyrocompass => "by gyrocompassing",
        gins_fusion::nav::HeadingSource::GnssCourse { .. } => "from the GNSS course",
        gins_fusion::nav::HeadingSource::Manoeuvres => "from the manoeuvres",
    }
}

/// A fraction of a pass in whole percent, for its progress.
fn percent(fraction: f64) -> u64 {
    (100.0 * fraction.clamp(0.0, 1.0)).floor() as u64
}

/// The pass without outages, writing the solution to `solution` if given: the pass, its wall
/// time (s) and the solution lines written.
fn pass_without_outages(d: &Dataset, nav: gins_fusion::nav::NavigatorConfig, solution: Option<&Path>, mcap: Option<crate::eval::replay::McapPass<'_>>, progress: impl FnMut(f64)) -> anyhow::Result<(crate::eval::replay::Pass, f64, Option<u64>)> {
    let mut writer = match solution {
        Some(path) => {
            let file = std::fs::File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
            let sink: Box<dyn Write + Send> = Box::new(std::io::BufWriter::with_capacity(1 << 16, file));
            Some(SolutionWriter::new(sink).with_context(|| format!("cannot write {}", path.display()))?)
        }
        None => None,
    };
    let started = std::time::Instant::now();
    let clean = pass(d, nav, &[], writer.as_mut(), mcap, progress)?;
    let lines = match writer {
        Some(w) => {
            let lines = w.lines();
            w.finish().context("cannot write the solution")?;
            Some(lines)
        }
        None => None,
    };
    Ok((clean, started.elapsed().as_secs_f64(), lines))
}

/// `--out`: report.json, trace.csv (the 1 Hz traces of each length's pass) and a plot.
/// `--out`: the report, the 1 Hz traces as CSV, and the pictures a person checks
/// (`crate::report::plot`, gins's own SVG writer: it already draws the shaded windows and
/// needs no font or C library; resvg renders the PNG):
/// - for each outage length, the horizontal error against time with its 3σ envelope, the
///   windows shaded and the stretch after each (where GNSS is taken back) marked;
/// - a plan view in local metres of the longest outages' pass: the reference, the solution,
///   and the solution in the windows in a colour of its own, so drift shows where it happened.
fn write_out(report: &ReplayReport, traces: &[(f64, Trace)], reference: &[(f64, gins_fusion::earth::Geodetic)], dir: &Path) -> anyhow::Result<()> {
    use crate::report::plot::{Plot, Series};
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    std::fs::write(dir.join("report.json"), serde_json::to_string_pretty(&report)?)?;
    let mut csv = std::io::BufWriter::new(std::fs::File::create(dir.join("trace.csv"))?);
    writeln!(csv, "outage_length_s,t_s,horizontal_error_m,predicted_sigma_horizontal_m,in_outage,lat_deg,lon_deg")?;
    for (l, trace) in traces {
        for p in trace {
            writeln!(csv, "{l},{:.3},{:.4},{:.4},{},{:.9},{:.9}", p.t_s, p.error_m, p.sigma_m, p.in_window, p.position.lat_rad.to_degrees(), p.position.lon_rad.to_degrees())?;
        }
    }
    csv.flush()?;
    let colors = ["#1f5fbf", "#2e8b57", "#c0392b", "#8e44ad"];
    Plot {
        title: format!("{}: horizontal error against the reference ({:?} mode)", report.dataset, report.mode),
        x_label: "GPS time of week (s)".into(),
        y_label: "horizontal error (m)".into(),
        series: traces
            .iter()
            .enumerate()
            .map(|(i, (l, t))| Series { name: format!("{l} s outages"), points: t.iter().filter(|p| p.error_m.is_finite()).map(|p| (p.t_s, p.error_m)).collect(), color: colors[i % colors.len()], dashed: false, markers: false })
            .collect(),
        ..Default::default()
    }
    .write(dir, "horizontal_error")?;
    for ((l, trace), outage) in traces.iter().zip(&report.outages) {
        let windows: Vec<(f64, f64)> = outage.windows.iter().map(|w| (w.start_s, w.start_s + l)).collect();
        Plot {
            title: format!("{}: {l} s outages, horizontal error and 3σ (shaded: withheld; blue: the {} s after)", report.dataset, crate::eval::score::AFTER_WINDOW_S),
            x_label: "GPS time of week (s)".into(),
            y_label: "horizontal error (m)".into(),
            series: vec![
                Series { name: "|error|".into(), points: trace.iter().filter(|p| p.error_m.is_finite()).map(|p| (p.t_s, p.error_m)).collect(), color: "#1f5fbf", dashed: false, markers: false },
                Series { name: "3σ predicted".into(), points: trace.iter().map(|p| (p.t_s, 3.0 * p.sigma_m)).collect(), color: "#c0392b", dashed: true, markers: false },
            ],
            after_bands: windows.iter().map(|&(_, b)| (b, b + crate::eval::score::AFTER_WINDOW_S)).collect(),
            bands: windows,
            ..Default::default()
        }
        .write(dir, &format!("horizontal_error_{l}s"))?;
    }
    if let (Some((l, trace)), Some((_, origin))) = (traces.last(), reference.first()) {
        let en = |p: &gins_fusion::earth::Geodetic| {
            let d = gins_fusion::earth::ned_offset(origin, p);
            (d.y, d.x)
        };
        Plot {
            title: format!("{}: plan view, {l} s outages", report.dataset),
            x_label: "east (m)".into(),
            y_label: "north (m)".into(),
            series: vec![
                Series { name: "reference".into(), points: reference.iter().map(|(_, p)| en(p)).collect(), color: "#999999", dashed: false, markers: false },
                Series { name: "solution".into(), points: trace.iter().map(|p| en(&p.position)).collect(), color: "#1f5fbf", dashed: false, markers: false },
                Series { name: "solution, GNSS withheld".into(), points: trace.iter().filter(|p| p.in_window).map(|p| en(&p.position)).collect(), color: "#c0392b", dashed: false, markers: true },
            ],
            equal_aspect: true,
            ..Default::default()
        }
        .write(dir, "plan_view")?;
    }
    Ok(())
}

/// The report as text.
fn print_report(d: &Dataset, report: &ReplayReport, clean: &crate::eval::replay::Pass) {
    println!("{} — {:?} mode, {} IMU samples in {:.2} s ({:.0} samples/s over all passes)", d.name, report.mode, report.imu_samples, report.wall_s, report.imu_samples as f64 / report.wall_s);
    let single = &report.pass_without_outages;
    let written = single.solution_lines.map_or_else(String::new, |n| format!(", {n} solution lines written"));
    let rss = report.peak_rss_kb.map_or_else(String::new, |kb| format!("; peak memory {:.1} MB", kb as f64 / 1024.0));
    println!("pass without outages: {} samples in {:.3} s ({:.0} samples/s{written}){rss}", single.imu_samples, single.wall_s, single.samples_per_s);
    if let Some(w) = &single.white_noise {
        let axes = |v: &[f64; 3]| v.iter().map(|x| format!("{x:.3}")).collect::<Vec<_>>().join(" / ");
        println!("white noise in use (body x / y / z; the levelling rest's where above the configured): ARW {} °/√h, VRW {} m/s/√h", axes(&w.arw_deg_per_sqrt_h), axes(&w.vrw_m_per_s_per_sqrt_h));
    }
    if let Some(i) = &single.installation {
        let pm = |v: &[f64; 3], s: &[f64; 3], d: usize| (0..3).map(|k| format!("{:.d$} ± {:.d$}", v[k], s[k])).collect::<Vec<_>>().join(" / ");
        println!(
            "installation at the end: mounting (roll / pitch / yaw) {} °, constraint point {} m, GNSS time tag {:.3} ± {:.3} s, wander {} m",
            pm(&i.mounting_deg, &i.mounting_sigma_deg, 2),
            pm(&i.nhc_point_b_m, &i.nhc_point_sigma_m, 2),
            i.gnss_time_offset_s,
            i.gnss_time_offset_sigma_s,
            pm(&i.gnss_wander_n_m, &i.gnss_wander_sigma_n_m, 3)
        );
    }
    let a = &report.alignment;
    match (a.navigating_after_s, a.attitude_sigma_deg) {
        (Some(after), Some(sigma)) => println!("alignment: {}; navigating {after:.1} s after the start, attitude σ {sigma:.2}°", a.mode_used),
        _ => println!("alignment: {}; never navigating", a.mode_used),
    }
    println!();
    let mut t = Table::new(["outage (s)", "windows", "mean max horizontal (m)", "worst window (m)", "worst error/σ", "inside 3σ", "worst after (m)", "back inside 3σ (s)", "refused after"]);
    for o in &report.outages {
        let worst = o.windows.iter().map(|w| w.max_horizontal_m).fold(0.0, f64::max);
        let worst_normalized = o.windows.iter().map(|w| w.max_normalized_horizontal).fold(0.0, f64::max);
        let worst_after = o.windows.iter().map(|w| w.after_window.max_horizontal_m).fold(0.0, f64::max);
        let back = o.worst_back_inside_s();
        t.row([
            format!("{}", o.duration_s),
            o.windows.len().to_string(),
            sig(o.mean_max_horizontal_m, 3),
            sig(worst, 3),
            format!("{worst_normalized:.2}"),
            format!("{}/{}", o.inside_3_sigma.unwrap_or(0), o.windows.len()),
            sig(worst_after, 3),
            if back.is_finite() { format!("{back:.2}") } else { "never".into() },
            o.windows.iter().map(|w| w.after_window.fixes_refused).sum::<u64>().to_string(),
        ]);
    }
    println!("scored against {}", report.reference);
    println!("(inside 3σ: every withheld reference epoch's error within 3× the σ predicted at that epoch; after: the 10 s after each window, the worst over them)");
    print!("{}", t.render());
    let attitude = report.rms_attitude_deg_with_gnss.map_or_else(String::new, |a| format!(", attitude {a:.3}°"));
    println!("\nRMS horizontal error with GNSS: {} m{attitude}", sig(report.rms_horizontal_m_with_gnss, 3));
    for o in &report.outages {
        if let Some(reasons) = o.gnss_rejected_by_reason.as_ref().filter(|r| !r.is_empty()) {
            let each: Vec<String> = reasons.iter().map(|(reason, n)| format!("{n} {reason}")).collect();
            println!("{} s outages' pass: GNSS positions refused: {}", o.duration_s, each.join(", "));
        }
    }
    let c = clean.counters;
    let reasons = if clean.gnss_rejected_by_reason.is_empty() {
        String::new()
    } else {
        let each: Vec<String> = clean.gnss_rejected_by_reason.iter().map(|(reason, n)| format!("{n} {reason}")).collect();
        format!(" ({})", each.join(", "))
    };
    println!(
        "Pass without outages: {} GNSS fixes fused, {} rejected{reasons}, {} resets, {} zero-velocity updates, {} outage forecasts ({} rescaled the white noise); {} IMU rows refused, {} dropped as repeats, {} unread samples restored in {} zones ({} zones left as read)",
        c.gnss_fused, c.gnss_rejected, c.resets, c.zupts, c.forecasts, c.white_noise_rescaled, clean.imu_refused, clean.imu_repeated, clean.imu_restored.restored, clean.imu_restored.zones_restored, clean.imu_restored.zones_left
    );
    let nhc = clean.aid_status.nhc;
    if nhc.fused_count > 0 {
        println!("Non-holonomic constraint: {} updates fused, {} refused, mean NIS {:.2} (2 when its σ and the filter's are right)", nhc.fused_count, nhc.refused_count, nhc.fused_nis_sum / nhc.fused_count as f64);
    }
    let innovations = clean.gnss_innovations;
    println!(
        "Fused GNSS positions: mean NIS {:.2} (3 when their σ and the filter's are right), innovations' log-likelihood {:.3} per fix",
        innovations.mean_nis(),
        innovations.mean_log_likelihood()
    );
}
