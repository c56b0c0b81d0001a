//! The `gins` command line. Each subcommand's arguments are a clap struct in its module under
//! [`crate::cmd`]; this file only dispatches and turns errors into an exit code.

use crate::cmd;
use clap::{Parser, Subcommand};
use std::process::ExitCode;

/// gins — loosely coupled INS/GNSS fusion for MEMS sensors.
#[derive(Debug, Parser)]
#[command(name = "gins", version, about, long_about = None)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// List the sensor catalog (the paper's Tables 1-2 and current MEMS IMUs).
    Sensors(cmd::sensors::Args),
    /// Reproduce the paper's error budget (Tables 3-4): mechanized, closed form, and paper.
    Budget(cmd::budget::Args),
    /// Decode a receiver log (UBX, NMEA) or an RTKLIB .pos file and print its fixes.
    Gnss(cmd::gnss::Args),
    /// Outage-bridging experiment on a simulated scenario, over Monte Carlo runs.
    ///
    /// Scenario → truth → catalog IMU → simulated receiver with outages → the navigator, over
    /// seeds. Per outage length: the mean and 95th percentile of the maximum horizontal and
    /// vertical error and the predicted σ; the RMS with GNSS; NEES and NIS with their 95 %
    /// chi-square bounds. `--out DIR` writes run0.csv, report.json and plots. Figures and
    /// commands: docs/simulator.md.
    Sim(cmd::sim::Args),
    /// Recorded IMU + GNSS through the filter, outage bridging scored against RTK.
    ///
    /// A dataset (config/datasets/*.toml: the files, the IMU's units, layout, clock, mounting
    /// and time offset, the outage schedule, the navigator's settings) is replayed once
    /// without outages and once per outage length; each window is scored against the
    /// reference epochs (by default the file's RTK-fixed ones): max and RMS horizontal error,
    /// the σ predicted at each epoch, the largest error/σ, and the 10 s after it. How a replay
    /// is scored, what each dataset setting rests on and the current figures: docs/datasets.md.
    /// `--solution FILE` with `--outages none` is the throughput benchmark.
    Replay(cmd::replay::Args),
    /// What a recording is worth apart from the scoring: its IMU clock, its attitude drift.
    Dataset {
        /// The measurement.
        #[command(subcommand)]
        command: cmd::dataset::Command,
    },
    /// Side by side with the peer filter KF-GINS: export a dataset, score its results.
    Peer {
        /// The step.
        #[command(subcommand)]
        command: cmd::peer::Command,
    },
    /// Kalman-filter calibration on a stationary base (paper §2.2) and the drift it removes.
    Calibrate(cmd::calibrate::Args),
    /// The paper's rolling vehicle (§3): two skewed gyros against a saturating orthogonal triad.
    Spin(cmd::spin::Args),
    /// The fusion daemon: sources → solver → Zenoh (default: the simulated UAV, real time).
    Run(cmd::run::Args),
    /// Subscribe to a daemon's state and print it.
    Echo(cmd::echo::Args),
    /// Measure the daemon: IMU-to-state latency over Zenoh loopback and its CPU use.
    Bench(cmd::bench::Args),
}

/// Parse the process arguments, run, and map the outcome to an exit code (errors are printed
/// with their full cause chain).
pub fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Sensors(args) => cmd::sensors::run(&args),
        Command::Budget(args) => cmd::budget::run(&args),
        Command::Gnss(args) => cmd::gnss::run(&args),
        Command::Sim(args) => cmd::sim::run(&args),
        Command::Calibrate(args) => cmd::calibrate::run(&args),
        Command::Replay(args) => cmd::replay::run(&args),
        Command::Dataset { command } => cmd::dataset::run(&command),
        Command::Peer { command } => cmd::peer::run(&command),
        Command::Spin(args) => cmd::spin::run(&args),
        Command::Run(args) => cmd::run::run(&args),
        Command::Echo(args) => cmd::echo::run(&args),
        Command::Bench(args) => cmd::bench::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("gins: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
