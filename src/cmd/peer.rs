//! `gins peer`: side by side with the peer filter KF-GINS (built and run beside gins, not part
//! of it) — a dataset written in its input formats, and its navigation results scored exactly
//! as `gins replay` scores gins ([`crate::eval::peer`]).

use super::replay::{outage_groups, parse_schedule, DatasetArgs, OutageReport};
use crate::eval::replay::gnss_span;
use crate::report::{sig, Table};
use anyhow::Context;
use gins_gnss::outage::Window;
use std::path::{Path, PathBuf};

/// The peer's two steps.
#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// Write the dataset in KF-GINS's input formats: imu.txt (the IMU increments as gins reads
    /// them), gnss.txt and gnss_{L}s.txt (the fixes of the dataset's quality, without and with
    /// each outage length's windows).
    Export(ExportArgs),
    /// Score KF-GINS navigation results as gins is scored.
    Score(ScoreArgs),
}

/// Arguments of `gins peer export`.
#[derive(Debug, clap::Args)]
pub struct ExportArgs {
    /// The dataset.
    #[command(flatten)]
    pub dataset: DatasetArgs,
    /// Replace the dataset's outage schedule (gins sim --outages syntax, GNSS time base).
    #[arg(long, value_name = "SPEC")]
    pub outages: Option<String>,
    /// Directory to write the files into.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
}

/// Arguments of `gins peer score`.
#[derive(Debug, clap::Args)]
pub struct ScoreArgs {
    /// The dataset.
    #[command(flatten)]
    pub dataset: DatasetArgs,
    /// Replace the dataset's outage schedule, as for the export.
    #[arg(long, value_name = "SPEC")]
    pub outages: Option<String>,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    /// `L=FILE`: KF-GINS's `KF_GINS_Navresult.nav` of its run on gnss_{L}s.txt (`0=FILE`: on
    /// gnss.txt, for the RMS with GNSS).
    #[arg(value_name = "L=FILE", required = true)]
    pub runs: Vec<String>,
}

/// Run the step asked for.
pub fn run(command: &Command) -> anyhow::Result<()> {
    match command {
        Command::Export(a) => export(a),
        Command::Score(a) => score(a),
    }
}

/// `gins peer export`.
fn export(args: &ExportArgs) -> anyhow::Result<()> {
    let d = args.dataset.load()?;
    let groups = outage_groups(&d, parse_schedule(args.outages.as_deref())?.as_ref(), &gnss_span(&d)?);
    let e = crate::eval::peer::export(&d, &groups, &args.out)?;
    println!("{}: {} IMU samples ({} rows refused)", e.imu.0.display(), e.imu.1, e.imu_refused);
    for (l, path, n) in &e.gnss {
        let what = if *l > 0.0 { format!("{l} s outages withheld") } else { "no outages".into() };
        println!("{}: {n} fixes ({what})", path.display());
    }
    Ok(())
}

/// `gins peer score`: KF-GINS's results scored as gins's are.
fn score(args: &ScoreArgs) -> anyhow::Result<()> {
    let (d, runs, json) = (args.dataset.load()?, &args.runs, args.json);
    let groups = outage_groups(&d, parse_schedule(args.outages.as_deref())?.as_ref(), &gnss_span(&d)?);
    let mut outages = Vec::new();
    let mut rms_with_gnss = None;
    for run in runs {
        let (l, file) = run.split_once('=').with_context(|| format!("{run}: expected L=FILE"))?;
        let l: f64 = l.trim().parse().with_context(|| format!("{run}: {l} is not a number of seconds"))?;
        let windows: &[Window] = if l == 0.0 {
            &[]
        } else {
            &groups.iter().find(|(g, _)| (g - l).abs() < 1e-9).with_context(|| format!("{run}: the schedule has no {l} s windows"))?.1
        };
        let (scores, rms) = crate::eval::peer::score_nav(&d, windows, Path::new(file))?;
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
