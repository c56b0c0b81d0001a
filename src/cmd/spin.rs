//! `gins spin`: the paper's rolling vehicle (§3). A vehicle spinning faster than its gyros'
//! range, measured two ways with the same catalog gyros: two gyros skewed by ε toward the roll
//! axis and the two-gyro estimator ([`gins_fusion::rolling`]), and a conventional orthogonal
//! three-gyro attitude integration, whose roll gyro saturates. Both are calibrated at rest
//! first (paper §2.2: a scalar Kalman filter per gyro on the stationary output), then flown;
//! errors are reported against the analytic truth.
//!
//! The simulation has no Earth rate (a flight of seconds: 15 °/h is far below the effects
//! shown), so the rest period measures the gyro biases alone.

use crate::report::plot::{Plot, Series};
use crate::report::{sig, Table};
use anyhow::Context;
use gins_paper::calibrate::ScalarKalman;
use gins_fusion::imu::model::ImuErrorModel;
use gins_fusion::imu::spec::ImuSpec;
use gins_fusion::imu::ImuSample;
use gins_paper::rolling::{resolve_command, RollingEstimator, SkewedRates};
use gins_paper::spin::{OrthogonalAttitude, SpinScenario};
use gins_fusion::Vec3;
use std::f64::consts::PI;
use std::path::PathBuf;

/// The shipped spin scenario.
pub const EMBEDDED_SPIN: &str = include_str!("../../config/scenarios/spin.toml");

/// Arguments of `gins spin`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// A spin scenario file (default: the shipped config/scenarios/spin.toml).
    #[arg(long, value_name = "FILE")]
    pub scenario: Option<PathBuf>,
    /// Seed of the gyro errors.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Print one JSON object.
    #[arg(long)]
    pub json: bool,
    /// Write time series (CSV) and plots into this directory.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

/// RMS and maximum of one error.
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct Stat {
    /// Root mean square.
    pub rms: f64,
    /// Maximum magnitude.
    pub max: f64,
}

#[derive(Debug, Default)]
struct Acc {
    sum_sq: f64,
    max: f64,
    n: usize,
}

impl Acc {
    fn push(&mut self, e: f64) {
        self.sum_sq += e * e;
        self.max = self.max.max(e.abs());
        self.n += 1;
    }
    fn stat(&self) -> Stat {
        Stat { rms: (self.sum_sq / self.n.max(1) as f64).sqrt(), max: self.max }
    }
}

/// Errors of one system (deg/s, deg, or unitless for sin/cos).
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct SystemErrors {
    /// γ̇ (deg/s).
    pub roll_rate_deg_per_s: Stat,
    /// max(|Δ sin γ|, |Δ cos γ|).
    pub sin_cos_roll: Stat,
    /// ψ̇ (deg/s).
    pub yaw_rate_deg_per_s: Stat,
    /// θ̇ (deg/s).
    pub pitch_rate_deg_per_s: Stat,
    /// ψ (deg).
    pub yaw_deg: Stat,
    /// θ (deg).
    pub pitch_deg: Stat,
    /// A unit guidance command resolved into the body axes with the system's sin γ, cos γ:
    /// the error of the resolved vector.
    pub command_resolution: Stat,
}

#[derive(Debug, Default)]
struct SystemAcc {
    roll_rate: Acc,
    trig: Acc,
    yaw_rate: Acc,
    pitch_rate: Acc,
    yaw: Acc,
    pitch: Acc,
    command: Acc,
}

impl SystemAcc {
    fn errors(&self) -> SystemErrors {
        SystemErrors {
            roll_rate_deg_per_s: self.roll_rate.stat(),
            sin_cos_roll: self.trig.stat(),
            yaw_rate_deg_per_s: self.yaw_rate.stat(),
            pitch_rate_deg_per_s: self.pitch_rate.stat(),
            yaw_deg: self.yaw.stat(),
            pitch_deg: self.pitch.stat(),
            command_resolution: self.command.stat(),
        }
    }
}

/// What `gins spin` reports.
#[derive(Debug, Clone, serde::Serialize)]
pub struct SpinReport {
    /// Scenario name.
    pub scenario: String,
    /// Catalog sensor.
    pub sensor: String,
    /// Gyro range (deg/s).
    pub gyro_range_deg_per_s: f64,
    /// Skew ε (deg).
    pub skew_deg: f64,
    /// Largest roll rate flown (deg/s).
    pub max_roll_rate_deg_per_s: f64,
    /// Largest rate the skewed gyros had to measure (deg/s).
    pub max_skewed_gyro_rate_deg_per_s: f64,
    /// Fraction of samples in which the conventional roll gyro was saturated.
    pub orthogonal_saturated_fraction: f64,
    /// Rest period used for calibration (s).
    pub calibration_s: f64,
    /// The two-gyro estimator.
    pub two_skewed_gyros: SystemErrors,
    /// The conventional triad.
    pub orthogonal_triad: SystemErrors,
}

fn wrap(a: f64) -> f64 {
    (a + PI).rem_euclid(2.0 * PI) - PI
}

fn load(path: Option<&std::path::Path>) -> anyhow::Result<SpinScenario> {
    use crate::config::{parse_toml, ConfigError, Origin};
    let (text, origin) = match path {
        Some(p) => (std::fs::read_to_string(p).with_context(|| format!("cannot read {}", p.display()))?, Origin::File(p.to_path_buf())),
        None => (EMBEDDED_SPIN.to_string(), Origin::Embedded("config/scenarios/spin.toml")),
    };
    let s: SpinScenario = parse_toml(&text, &origin)?;
    s.validate().map_err(|message| ConfigError::Invalid { origin, line: None, message })?;
    Ok(s)
}

/// The gyro model of the catalog sensor with the scenario's range; the accelerometers are
/// not used.
fn gyro_spec(s: &SpinScenario) -> anyhow::Result<ImuSpec> {
    let mut spec = crate::config::load_catalog(None)?.resolve(&s.sensor)?;
    if let Some(r) = s.gyro_range_deg_per_s {
        anyhow::ensure!(r > 0.0, "gyro_range_deg_per_s must be > 0");
        spec.gyro.range = r.to_radians();
    }
    if let Some(ppm) = s.gyro_scale_factor_ppm {
        spec.gyro.scale_factor_sigma = ppm * 1e-6;
    }
    if let Some(mrad) = s.gyro_misalignment_mrad {
        spec.gyro.misalignment_sigma = mrad * 1e-3;
    }
    if let Some(pct) = s.gyro_nonlinearity_percent_fs {
        spec.gyro.nonlinearity = pct * 1e-2;
    }
    if let Some(hz) = s.gyro_bandwidth_hz {
        anyhow::ensure!(hz >= 0.0 && hz < 0.5 * s.rate_hz, "gyro_bandwidth_hz must be in [0, rate_hz/2)");
        spec.gyro.bandwidth_hz = hz;
    }
    spec.accel = gins_fusion::imu::spec::AxisModel::ideal();
    Ok(spec)
}

/// Calibrate a unit at rest for `seconds`: the scalar Kalman estimate of each gyro's output,
/// with the per-sample noise variance of the spec's white noise.
fn calibrate(unit: &mut ImuErrorModel, spec: &ImuSpec, s: &SpinScenario, seconds: f64) -> anyhow::Result<Vec3> {
    let dt = 1.0 / s.rate_hz;
    let n = (seconds * s.rate_hz).round() as usize;
    let r = (spec.gyro.noise_density * s.rate_hz.sqrt()).powi(2).max(1e-30);
    let mut filters = [ScalarKalman::new(0.0, 1.0, r, 0.0); 3];
    for k in 0..n {
        let exact = ImuSample { t_s: (k + 1) as f64 * dt, dt_s: dt, dtheta_b_rad: Vec3::zeros(), dv_b_m_per_s: Vec3::zeros() };
        let m = unit.apply(&exact)?;
        for (f, v) in filters.iter_mut().zip(m.dtheta_b_rad.iter()) {
            f.update(v / dt);
        }
    }
    Ok(Vec3::new(filters[0].estimate, filters[1].estimate, filters[2].estimate))
}

/// Time after launch not scored (s): the sensor's output filter settling from rest to the
/// spin (the simulation launches at full roll rate).
pub const SETTLE_S: f64 = 0.02;

/// Run the comparison.
pub fn compare(s: &SpinScenario, seed: u64, mut trace: impl FnMut(&[f64])) -> anyhow::Result<SpinReport> {
    let spec = gyro_spec(s)?;
    let dt = 1.0 / s.rate_hz;
    let skew = s.skew_deg.to_radians();
    let [pair_seed, triad_seed] = gins_fusion::sim::run_seeds(seed);
    let mut pair = ImuErrorModel::new(&spec, pair_seed);
    let mut triad = ImuErrorModel::new(&spec, triad_seed);
    let (pair_bias, triad_bias) = if s.calibration_s > 0.0 {
        (calibrate(&mut pair, &spec, s, s.calibration_s)?, calibrate(&mut triad, &spec, s, s.calibration_s)?)
    } else {
        (Vec3::zeros(), Vec3::zeros())
    };
    let t0_sensor = if s.calibration_s > 0.0 { (s.calibration_s * s.rate_hz).round() * dt } else { 0.0 };
    let start = s.truth(0.0);
    let mut two = RollingEstimator::new(skew, start.roll_rad, start.yaw_rad, start.pitch_rad)?;
    let mut ortho = OrthogonalAttitude::new(start.yaw_rad, start.pitch_rad, start.roll_rad);
    let (mut a2, mut a3) = (SystemAcc::default(), SystemAcc::default());
    let (mut max_skewed, mut saturated) = (0.0f64, 0usize);
    let n = (s.duration_s * s.rate_hz).round() as usize;
    let command = [0.6, 0.8];
    for k in 0..n {
        let t_end = (k + 1) as f64 * dt;
        let (body, (da, db)) = s.increments(k as f64 * dt, dt);
        max_skewed = max_skewed.max((da / dt).abs()).max((db / dt).abs());
        let at = |d: Vec3| ImuSample { t_s: t0_sensor + t_end, dt_s: dt, dtheta_b_rad: d, dv_b_m_per_s: Vec3::zeros() };
        let m2 = pair.apply(&at(Vec3::new(da, db, 0.0)))?.dtheta_b_rad / dt - pair_bias;
        let m3 = triad.apply(&at(Vec3::from(body)))?.dtheta_b_rad / dt - triad_bias;
        if (body[0] / dt).abs() > spec.gyro.range {
            saturated += 1;
        }
        let e = two.push(&SkewedRates { dt_s: dt, omega_a_rad_per_s: m2.x, omega_b_rad_per_s: m2.y })?;
        ortho.push(&(m3 * dt));
        if t_end < SETTLE_S {
            continue;
        }
        let truth = s.truth(t_end);
        let mid = s.truth(t_end - 0.5 * dt);
        let (sg, cg) = truth.roll_rad.sin_cos();
        let want = resolve_command(cg, sg, command);
        // The two-gyro system.
        a2.roll_rate.push((e.roll_rate_rad_per_s - mid.roll_rate).to_degrees());
        a2.trig.push((e.sin_roll - sg).abs().max((e.cos_roll - cg).abs()));
        let got = resolve_command(e.cos_roll, e.sin_roll, command);
        a2.command.push((got[0] - want[0]).hypot(got[1] - want[1]));
        if let (Some(y), Some(p)) = (e.yaw_rate_rad_per_s, e.pitch_rate_rad_per_s) {
            a2.yaw_rate.push((y - truth.yaw_rate).to_degrees());
            a2.pitch_rate.push((p - truth.pitch_rate).to_degrees());
            a2.yaw.push(wrap(e.yaw_rad - truth.yaw_rad).to_degrees());
            a2.pitch.push(wrap(e.pitch_rad - truth.pitch_rad).to_degrees());
        }
        // The conventional triad.
        let (oy, op, or) = ortho.angles();
        let (osr, ocr) = or.sin_cos();
        let (oyr, opr) = ortho.euler_rates(&m3);
        a3.roll_rate.push((m3.x - mid.roll_rate).to_degrees());
        a3.trig.push((osr - sg).abs().max((ocr - cg).abs()));
        let got = resolve_command(ocr, osr, command);
        a3.command.push((got[0] - want[0]).hypot(got[1] - want[1]));
        a3.yaw_rate.push((oyr - truth.yaw_rate).to_degrees());
        a3.pitch_rate.push((opr - truth.pitch_rate).to_degrees());
        a3.yaw.push(wrap(oy - truth.yaw_rad).to_degrees());
        a3.pitch.push(wrap(op - truth.pitch_rad).to_degrees());
        if k % 20 == 0 {
            trace(&[
                t_end,
                truth.roll_rate.to_degrees(),
                e.roll_rate_rad_per_s.to_degrees(),
                m3.x.to_degrees(),
                (e.sin_roll * cg - e.cos_roll * sg).asin().to_degrees(),
                wrap(or - truth.roll_rad).to_degrees(),
                truth.yaw_rate.to_degrees(),
                e.yaw_rate_rad_per_s.map_or(f64::NAN, f64::to_degrees),
                truth.pitch_rate.to_degrees(),
                e.pitch_rate_rad_per_s.map_or(f64::NAN, f64::to_degrees),
                truth.yaw_rad.to_degrees(),
                e.yaw_rad.to_degrees(),
                oy.to_degrees(),
                truth.pitch_rad.to_degrees(),
                e.pitch_rad.to_degrees(),
                op.to_degrees(),
            ]);
        }
    }
    let [r0, r1] = s.roll_rate_rev_per_s;
    Ok(SpinReport {
        scenario: s.name.clone(),
        sensor: s.sensor.clone(),
        gyro_range_deg_per_s: spec.gyro.range.to_degrees(),
        skew_deg: s.skew_deg,
        max_roll_rate_deg_per_s: 360.0 * r0.max(r1),
        max_skewed_gyro_rate_deg_per_s: max_skewed.to_degrees(),
        orthogonal_saturated_fraction: saturated as f64 / n.max(1) as f64,
        calibration_s: s.calibration_s,
        two_skewed_gyros: a2.errors(),
        orthogonal_triad: a3.errors(),
    })
}

const TRACE_HEADER: &str = "t_s,roll_rate_true_deg_s,roll_rate_two_gyro_deg_s,roll_rate_orthogonal_deg_s,roll_err_two_gyro_deg,roll_err_orthogonal_deg,yaw_rate_true_deg_s,yaw_rate_two_gyro_deg_s,pitch_rate_true_deg_s,pitch_rate_two_gyro_deg_s,yaw_true_deg,yaw_two_gyro_deg,yaw_orthogonal_deg,pitch_true_deg,pitch_two_gyro_deg,pitch_orthogonal_deg";

fn plots(dir: &std::path::Path, rows: &[Vec<f64>]) -> anyhow::Result<()> {
    let series = |name: &str, col: usize, color: &'static str, dashed: bool| Series {
        name: name.into(),
        points: rows.iter().filter(|r| r[col].is_finite()).map(|r| (r[0], r[col])).collect(),
        color,
        dashed,
        markers: false,
    };
    let (blue, green, red) = ("#1f5fbf", "#2e8b57", "#c0392b");
    let plot = |title: &str, y: &str, s: Vec<Series>| Plot { title: title.into(), x_label: "time (s)".into(), y_label: y.into(), series: s, bands: Vec::new(), ..Default::default() };
    plot("roll rate", "deg/s", vec![series("truth", 1, blue, false), series("two skewed gyros", 2, green, true), series("orthogonal (saturated)", 3, red, false)]).write(dir, "roll_rate")?;
    plot("roll angle error", "deg", vec![series("two skewed gyros", 4, green, false), series("orthogonal", 5, red, false)]).write(dir, "roll_error")?;
    plot("yaw and pitch rates", "deg/s", vec![series("yaw rate, truth", 6, blue, false), series("yaw rate, two gyros", 7, green, true), series("pitch rate, truth", 8, red, false), series("pitch rate, two gyros", 9, "#8e44ad", true)]).write(dir, "yaw_pitch_rates")?;
    plot("yaw and pitch", "deg", vec![series("yaw, truth", 10, blue, false), series("yaw, two gyros", 11, green, true), series("pitch, truth", 13, red, false), series("pitch, two gyros", 14, "#8e44ad", true)]).write(dir, "yaw_pitch")?;
    Ok(())
}

/// Run `gins spin`.
pub fn run(args: &Args) -> anyhow::Result<()> {
    let s = load(args.scenario.as_deref())?;
    let mut rows: Vec<Vec<f64>> = Vec::new();
    let report = compare(&s, args.seed, |r| {
        if args.out.is_some() {
            rows.push(r.to_vec());
        }
    })?;
    if let Some(dir) = &args.out {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let mut csv = String::from(TRACE_HEADER);
        csv.push('\n');
        for r in &rows {
            csv.push_str(&r.iter().map(|v| format!("{v:.6}")).collect::<Vec<_>>().join(","));
            csv.push('\n');
        }
        std::fs::write(dir.join("spin.csv"), csv)?;
        std::fs::write(dir.join("report.json"), serde_json::to_string_pretty(&report)?)?;
        plots(dir, &rows)?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
        return Ok(());
    }
    println!(
        "{} — {} gyros (range ±{:.0} °/s), roll up to {:.0} °/s; skewed gyros by ε = {}° see at most {:.0} °/s; the orthogonal roll gyro is saturated {:.0} % of the time; {} s calibration at rest\n",
        report.scenario,
        report.sensor,
        report.gyro_range_deg_per_s,
        report.max_roll_rate_deg_per_s,
        report.skew_deg,
        report.max_skewed_gyro_rate_deg_per_s,
        100.0 * report.orthogonal_saturated_fraction,
        report.calibration_s
    );
    let mut t = Table::new(["error", "two skewed gyros RMS", "max", "orthogonal triad RMS", "max"]);
    type Pick = fn(&SystemErrors) -> Stat;
    let rows: [(&str, Pick); 7] = [
        ("roll rate γ̇ (°/s)", |e| e.roll_rate_deg_per_s),
        ("sin γ, cos γ", |e| e.sin_cos_roll),
        ("command resolution", |e| e.command_resolution),
        ("yaw rate ψ̇ (°/s)", |e| e.yaw_rate_deg_per_s),
        ("pitch rate θ̇ (°/s)", |e| e.pitch_rate_deg_per_s),
        ("yaw ψ (°)", |e| e.yaw_deg),
        ("pitch θ (°)", |e| e.pitch_deg),
    ];
    for (name, f) in rows {
        let (a, b) = (f(&report.two_skewed_gyros), f(&report.orthogonal_triad));
        t.row([name.to_string(), sig(a.rms, 3), sig(a.max, 3), sig(b.rms, 3), sig(b.max, 3)]);
    }
    print!("{}", t.render());
    println!(
        "\nThe two-gyro roll error grows with the residual gyro bias after calibration: a bias b in A and B becomes a roll-rate error b/sin ε ({:.1}× amplified at ε = {}°), integrated; the conventional triad cannot follow a roll rate above its range at all.",
        1.0 / s.skew_deg.to_radians().sin(),
        s.skew_deg
    );
    Ok(())
}
