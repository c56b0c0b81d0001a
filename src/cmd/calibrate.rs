//! `gins calibrate`: the paper's §2.2 calibration on a stationary base — a scalar Kalman filter
//! per axis estimates each sensor's systematic component from a recorded stationary IMU file
//! or a simulated catalog sensor; then the stationary attitude drift with and without the
//! estimated correction (the paper's Fig. 6), on samples after the calibration window.

use crate::config::load_catalog;
use crate::report::{sig, Table};
use anyhow::Context;
use gins_fusion::attitude::Euler;
use gins_paper::calibrate::{StationaryAttitude, StationaryCalibration};
use gins_fusion::earth::Geodetic;
use gins_fusion::imu::model::ImuErrorModel;
use gins_fusion::imu::ImuSample;
use gins_fusion::sim::{body_rates, Kinematics};
use gins_fusion::{units, Vec3};
use std::path::PathBuf;

/// Arguments of `gins calibrate`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A stationary IMU recording: CSV `t_s, ax, ay, az (m/s²), gx, gy, gz (rad/s)`, `#` comments.
    #[arg(long, value_name = "FILE", conflicts_with = "sensor")]
    pub input: Option<PathBuf>,
    /// Simulate this catalog IMU at rest instead.
    #[arg(long, value_name = "NAME")]
    pub sensor: Option<String>,
    /// Length of the simulated record (s).
    #[arg(long, default_value_t = 180.0)]
    pub duration: f64,
    /// Calibration window from the start (s); the drift is evaluated on what follows.
    #[arg(long, default_value_t = 60.0)]
    pub window: f64,
    /// How long after the window the drift is evaluated (s); the base must still be at rest.
    #[arg(long, default_value_t = 120.0)]
    pub drift: f64,
    /// Latitude of the base (°).
    #[arg(long, default_value_t = 54.2)]
    pub lat_deg: f64,
    /// Heading of the base if known (°); unknown by default.
    #[arg(long)]
    pub heading_deg: Option<f64>,
    /// Seed of the simulated sensor.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Write plots of the estimates and gain against time, and of the drift without and with
    /// the correction, into this directory.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

fn read_csv(path: &std::path::Path) -> anyhow::Result<Vec<ImuSample>> {
    let mut out = Vec::new();
    let mut refused = 0usize;
    for row in crate::input::imu_csv::ImuCsvReader::open(path)? {
        match row {
            Ok(s) => out.push(s),
            Err(e @ crate::input::imu_csv::ImuCsvError::Io { .. }) => return Err(e.into()),
            Err(e) => {
                if refused == 0 {
                    eprintln!("warning: {e}");
                }
                refused += 1;
            }
        }
    }
    if refused > 1 {
        eprintln!("warning: {refused} rows of {} refused in all", path.display());
    }
    anyhow::ensure!(out.len() > 100, "{}: too few samples ({})", path.display(), out.len());
    Ok(out)
}

/// Run the calibration and report.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let site = Geodetic::from_deg(args.lat_deg, 0.0, 200.0);
    let (samples, name) = match (&args.input, &args.sensor) {
        (Some(path), _) => (read_csv(path)?, path.display().to_string()),
        (None, sensor) => {
            let name = sensor.clone().unwrap_or_else(|| "paper-adi".into());
            let spec = load_catalog(None)?.resolve(&name)?;
            let at_rest = Kinematics { v_eb_n: Vec3::zeros(), a_eb_n: Vec3::zeros(), euler: Euler::from_deg(args.heading_deg.unwrap_or(0.0), 0.0, 0.0), euler_rates: Vec3::zeros() };
            let (w, f) = body_rates(&at_rest, &site);
            let dt = 0.01;
            let mut unit = ImuErrorModel::new(&spec, args.seed);
            let n = (args.duration / dt) as u64;
            let samples = (1..=n).map(|k| unit.apply(&ImuSample::from_rates(k as f64 * dt, dt, w, f))).collect::<Result<Vec<_>, _>>()?;
            (samples, format!("simulated {name}"))
        }
    };
    let t0 = samples[0].t_s;
    let split = samples.iter().position(|s| s.t_s - t0 > args.window).unwrap_or(samples.len());
    anyhow::ensure!(split > 200 && split < samples.len(), "the window must leave samples on both sides ({} of {})", split, samples.len());
    let (cal_part, rest) = samples.split_at(split);
    let eval_end = rest.iter().position(|s| s.t_s - rest[0].t_s > args.drift).unwrap_or(rest.len());
    let eval_part = &rest[..eval_end.max(2)];
    // Per-sample noise variance from the first second (the filter's R).
    let first: Vec<&ImuSample> = cal_part.iter().take_while(|s| s.t_s - t0 <= 1.0).collect();
    let var = |get: &dyn Fn(&ImuSample) -> f64| {
        let m = first.iter().map(|s| get(s)).sum::<f64>() / first.len() as f64;
        first.iter().map(|s| (get(s) - m).powi(2)).sum::<f64>() / (first.len() - 1).max(1) as f64
    };
    let gyro_r = (0..3).map(|i| var(&|s: &ImuSample| s.dtheta_b_rad[i] / s.dt_s)).fold(0.0, f64::max);
    let accel_r = (0..3).map(|i| var(&|s: &ImuSample| s.dv_b_m_per_s[i] / s.dt_s)).fold(0.0, f64::max);
    let heading_sigma = if args.heading_deg.is_some() { 0.01 } else { std::f64::consts::PI };
    let mut cal = StationaryCalibration::new(site, heading_sigma, first.len(), gyro_r, accel_r, 0.0, 0.0);
    let mut history = Vec::new();
    for (k, s) in cal_part.iter().enumerate() {
        cal.push(s);
        if k % 10 == 0 {
            history.push((s.t_s - t0, cal.gyro_estimates(), cal.gyro[0].gain));
        }
    }
    let gyro = cal.gyro_estimates();
    let accel = cal.accel_estimates();
    let reference = *cal.reference().context("levelling needs samples")?;
    let f = cal_part.iter().take(first.len()).fold(Vec3::zeros(), |a, s| a + s.dv_b_m_per_s) / first.iter().map(|s| s.dt_s).sum::<f64>();
    let level = Euler { yaw_rad: args.heading_deg.unwrap_or(0.0).to_radians(), pitch_rad: f.x.atan2((f.y * f.y + f.z * f.z).sqrt()), roll_rad: (-f.y).atan2(-f.z) };
    let bias = Vec3::new(gyro[0].estimate, gyro[1].estimate, gyro[2].estimate);
    // Raw: only the Earth rate the levelled base is known to see is left to the mechanization.
    let mut raw_attitude = StationaryAttitude::new(&site, level, Vec3::zeros());
    let mut calibrated_attitude = StationaryAttitude::new(&site, level, bias);
    let mut drift_history = Vec::new();
    for (k, s) in eval_part.iter().enumerate() {
        raw_attitude.push(s);
        calibrated_attitude.push(s);
        if k % 10 == 0 {
            drift_history.push((s.t_s - eval_part[0].t_s, raw_attitude.drift(), calibrated_attitude.drift()));
        }
    }
    let (raw, calibrated) = (raw_attitude.drift(), calibrated_attitude.drift());
    let drift_s = eval_part.last().map_or(0.0, |s| s.t_s) - eval_part[0].t_s;
    if let Some(dir) = &args.out {
        plots(dir, &history, &drift_history)?;
    }
    let axes = ["x", "y", "z"];
    if args.json {
        let axis_json = |e: &[gins_paper::calibrate::AxisEstimate; 3]| {
            axes.iter().zip(e).map(|(a, e)| serde_json::json!({"axis": a, "bias_estimate": e.estimate, "sigma": e.sigma, "gain": e.gain})).collect::<Vec<_>>()
        };
        let d = |i: usize| serde_json::json!({"raw_deg": raw[i].to_degrees(), "calibrated_deg": calibrated[i].to_degrees()});
        println!(
            "{}",
            serde_json::json!({
                "source": name, "window_s": args.window, "drift_s": drift_s,
                "axes": axis_json(&gyro), "accel_axes": axis_json(&accel),
                "units": {"bias_estimate": "rad/s (gyro), m/s2 (accel)"},
                "drift": {"roll": d(0), "pitch": d(1), "heading": d(2)},
                "gyro_floor_rad_per_s": reference.gyro_floor_rad_per_s(),
            })
        );
        return Ok(());
    }
    println!("Stationary calibration of {name}: {:.0} s window, drift over the following {drift_s:.0} s", args.window);
    let mut t = Table::new(["gyro", "estimate_deg_per_h", "sigma_deg_per_h", "gain"]);
    for (a, e) in axes.iter().zip(&gyro) {
        t.row([a.to_string(), sig(e.estimate / units::DEG_PER_H, 4), sig(e.sigma / units::DEG_PER_H, 3), format!("{:.2e}", e.gain)]);
    }
    print!("\n{}", t.render());
    let mut t = Table::new(["accel", "estimate_mg", "sigma_mg"]);
    for (a, e) in axes.iter().zip(&accel) {
        t.row([a.to_string(), sig(e.estimate / units::MILLI_G, 4), sig(e.sigma / units::MILLI_G, 3)]);
    }
    print!("\n{}", t.render());
    let mut t = Table::new(["drift", "raw_deg", "calibrated_deg", "ratio"]);
    for (i, n) in ["roll", "pitch", "heading"].iter().enumerate() {
        t.row([n.to_string(), sig(raw[i].to_degrees(), 3), sig(calibrated[i].to_degrees(), 3), format!("{:.1}", raw[i].abs() / calibrated[i].abs().max(1e-12))]);
    }
    print!("\n{}", t.render());
    let sigma = gyro.iter().map(|e| e.sigma).fold(0.0, f64::max);
    println!("\nThe correction removes the gyro bias to its estimate σ ({:.1} deg/h after {:.0} s).", sigma / units::DEG_PER_H, args.window);
    if args.heading_deg.is_none() {
        println!(
            "With the heading unknown, the horizontal axes cannot tell up to the horizontal Earth rate\n({:.1} deg/h here) from bias.",
            reference.gyro_floor_rad_per_s() / units::DEG_PER_H
        );
    }
    println!(
        "The drift that remains is that plus the bias wander over the {drift_s:.0} s evaluated (bias instability,\n\
         invisible in the window): the ratio is large where the turn-on bias dominates the instability.\n\
         The paper's Fig. 6 reports 10x in pitch and roll and 100x in heading for its IMU."
    );
    Ok(())
}

/// Estimates and gain against time over the window; roll, pitch and heading drift against time
/// after it, raw (dashed) and calibrated.
fn plots(dir: &std::path::Path, history: &[(f64, [gins_paper::calibrate::AxisEstimate; 3], f64)], drift: &[(f64, Vec3, Vec3)]) -> anyhow::Result<()> {
    use crate::report::plot::{Plot, Series};
    std::fs::create_dir_all(dir)?;
    let colors = ["#1f5fbf", "#2e8b57", "#c0392b"];
    Plot {
        title: "gyro systematic component: estimate".into(),
        x_label: "time (s)".into(),
        y_label: "estimate (deg/h)".into(),
        series: (0..3)
            .map(|i| Series { name: ["x", "y", "z"][i].into(), points: history.iter().skip(1).map(|(t, e, _)| (*t, (e[i].estimate / units::DEG_PER_H).abs())).collect(), color: colors[i], dashed: false, markers: false })
            .collect(),
        bands: Vec::new(),
    ..Default::default()
    }
    .write(dir, "estimate")?;
    Plot {
        title: "Kalman gain K(k)".into(),
        x_label: "time (s)".into(),
        y_label: "gain".into(),
        series: vec![Series { name: "K".into(), points: history.iter().map(|(t, _, k)| (*t, *k)).collect(), color: colors[0], dashed: false, markers: false }],
        bands: Vec::new(),
    ..Default::default()
    }
    .write(dir, "gain")?;
    let angles = ["roll", "pitch", "heading"];
    let series = |i: usize, calibrated: bool| Series {
        name: format!("{} {}", angles[i], if calibrated { "calibrated" } else { "raw" }),
        points: drift.iter().map(|(t, r, c)| (*t, if calibrated { c[i] } else { r[i] }.to_degrees())).collect(),
        color: colors[i],
        dashed: !calibrated,
        markers: false,
    };
    Plot {
        title: "attitude drift on the stationary base, without and with the correction".into(),
        x_label: "time after the window (s)".into(),
        y_label: "drift (deg)".into(),
        series: (0..3).flat_map(|i| [series(i, false), series(i, true)]).collect(),
        bands: Vec::new(),
    ..Default::default()
    }
    .write(dir, "drift")?;
    Ok(())
}
