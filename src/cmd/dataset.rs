//! `gins dataset`: what a recording is worth apart from any outage scoring — its IMU clock
//! dated against GNSS time from the turn rates, and the free-inertial attitude drift of its IMU
//! data ([`crate::eval::dataset`], [`crate::eval::attitude_drift`]).

use super::replay::DatasetArgs;
use crate::eval::dataset::ReplayMode;
use anyhow::Context;

/// The measurements.
#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// Estimate the IMU clock's offset from GNSS time from the turn rates (gyro z against the
    /// GNSS course rate), and the drift left beyond the configured one, beside the dataset's.
    TimeOffset(TimeOffsetArgs),
    /// How far the IMU's attitude drifts on its own: a free strapdown restarted from the
    /// GNSS-aided solution every stretch, compared with it at the stretch's end (RMS roll,
    /// pitch and yaw differences).
    AttitudeDrift(AttitudeDriftArgs),
}

/// Arguments of `gins dataset time-offset`.
#[derive(Debug, clap::Args)]
pub struct TimeOffsetArgs {
    /// The dataset.
    #[command(flatten)]
    pub dataset: DatasetArgs,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Arguments of `gins dataset attitude-drift`.
#[derive(Debug, clap::Args)]
pub struct AttitudeDriftArgs {
    /// The dataset.
    #[command(flatten)]
    pub dataset: DatasetArgs,
    /// Length of each stretch (s).
    #[arg(long, value_name = "SECONDS", default_value_t = 20.0)]
    pub stretch_s: f64,
    /// The aided solution's mode.
    #[arg(long, value_enum, default_value_t = ReplayMode::General)]
    pub mode: ReplayMode,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// Run the measurement asked for.
pub fn run(command: &Command) -> anyhow::Result<()> {
    match command {
        Command::TimeOffset(a) => time_offset(a),
        Command::AttitudeDrift(a) => attitude_drift(a),
    }
}

/// `gins dataset time-offset`: the IMU clock's offset and drift from the turn rates, beside
/// the dataset's.
fn time_offset(args: &TimeOffsetArgs) -> anyhow::Result<()> {
    let (d, config, json) = (args.dataset.load()?, &args.dataset.config, args.json);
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

/// `gins dataset attitude-drift`: the free-inertial attitude drift against the aided solution.
fn attitude_drift(args: &AttitudeDriftArgs) -> anyhow::Result<()> {
    let (d, json) = (args.dataset.load()?, args.json);
    let a = crate::eval::attitude_drift::measure(&d, d.navigator(args.mode)?, args.stretch_s)?;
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
