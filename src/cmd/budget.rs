//! `gins budget`: the paper's Tables 3 and 4 reproduced — by the full mechanization on a
//! simulated stationary IMU with one error, and by the Schuler closed form — beside the
//! paper's figures; at the paper's 2 minutes, where and why they disagree, worked out from the run.

use crate::report::{sig, Table};
use gins_paper::budget::{default_site, implied_constant_error, tables, Budget, BudgetRow, PAPER_DURATION_S};
use gins_fusion::units;
use serde::Serialize;

/// Arguments of `gins budget`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// How long the errors grow (s). The paper's tables are for 120 s.
    #[arg(long, default_value_t = PAPER_DURATION_S, value_name = "S")]
    pub duration: f64,
    /// Print one JSON object instead of the tables.
    #[arg(long)]
    pub json: bool,
}

/// The error source's size, keyed by its unit (`drift_deg_per_h` or `error_g`).
#[derive(Serialize)]
enum Magnitude {
    #[serde(rename = "drift_deg_per_h")]
    Gyro(f64),
    #[serde(rename = "error_g")]
    Accel(f64),
}

#[derive(Serialize)]
struct Row {
    #[serde(flatten)]
    magnitude: Magnitude,
    position_m: f64,
    velocity_m_per_s: f64,
    analytic_position_m: f64,
    analytic_velocity_m_per_s: f64,
    paper_position_m: f64,
    paper_velocity_m_per_s: f64,
}

impl Row {
    fn new(r: &BudgetRow, magnitude: Magnitude) -> Self {
        Self {
            magnitude,
            position_m: r.mechanized.position_m,
            velocity_m_per_s: r.mechanized.velocity_m_per_s,
            analytic_position_m: r.analytic.position_m,
            analytic_velocity_m_per_s: r.analytic.velocity_m_per_s,
            paper_position_m: r.paper.position_m,
            paper_velocity_m_per_s: r.paper.velocity_m_per_s,
        }
    }
}

#[derive(Serialize)]
struct Json {
    duration_s: f64,
    gyro: Vec<Row>,
    accel: Vec<Row>,
}

fn to_json(b: &Budget) -> Json {
    Json {
        duration_s: b.duration_s,
        gyro: b.gyro.iter().map(|r| Row::new(r, Magnitude::Gyro(r.magnitude))).collect(),
        accel: b.accel.iter().map(|r| Row::new(r, Magnitude::Accel(r.magnitude))).collect(),
    }
}

fn percent(ours: f64, paper: f64) -> String {
    format!("{:+.1}%", 100.0 * (ours - paper) / paper)
}

fn table(title: &str, unit: &str, rows: &[BudgetRow], paper_applies: bool) -> String {
    let mut t = Table::new([
        title.to_string(),
        "position_m".into(),
        "analytic_m".into(),
        "paper_m".into(),
        "vs_paper".into(),
        "velocity_m_per_s".into(),
        "analytic_m_per_s".into(),
        "paper_m_per_s".into(),
        "vs_paper".into(),
    ]);
    for r in rows {
        let vs = |ours, paper| if paper_applies { percent(ours, paper) } else { "n/a".into() };
        t.row([
            format!("{} {unit}", r.magnitude),
            sig(r.mechanized.position_m, 4),
            sig(r.analytic.position_m, 4),
            sig(r.paper.position_m, 4),
            vs(r.mechanized.position_m, r.paper.position_m),
            sig(r.mechanized.velocity_m_per_s, 4),
            sig(r.analytic.velocity_m_per_s, 4),
            sig(r.paper.velocity_m_per_s, 4),
            vs(r.mechanized.velocity_m_per_s, r.paper.velocity_m_per_s),
        ]);
    }
    t.render()
}

/// Why the mechanization and the paper disagree, worked out from this run's rows (the first
/// and last of Table 3, the first of Table 4): Table 3 is the linear small-tilt model with
/// g = 10 m/s², which the mechanization leaves at large tilt; Table 4's pairs imply another
/// duration than the tables' 2 minutes ([`implied_constant_error`]).
fn explanation(b: &Budget) -> [String; 2] {
    let t = b.duration_s;
    let (first, last) = (&b.gyro[0], &b.gyro[b.gyro.len() - 1]);
    let eps = |row: &BudgetRow| row.magnitude * units::DEG_PER_H;
    let linear = |row: &BudgetRow| (10.0 * eps(row) * t * t / 2.0, 10.0 * eps(row) * t.powi(3) / 6.0);
    let (v_lin, p_lin) = linear(first);
    let tilt_deg = (eps(last) * t).to_degrees();
    let g = b.gravity_m_per_s2;
    let large_angle = g * (1.0 - (eps(last) * t).cos()) / eps(last);
    let small_angle = g * eps(last) * t * t / 2.0;
    let accel = &b.accel[0];
    let implied = implied_constant_error(&accel.paper);
    [
        format!(
            "Table 3 is the linear small-tilt model g·ε·t²/2, g·ε·t³/6 with g = 10 m/s²: {} m/s and {} m for {} deg/h. \
             The mechanization (g = {} m/s²) gives {} of that velocity; at {} deg/h the tilt reaches {} deg after {} s \
             and the velocity error follows g(1 − cos εt)/ε, {} against the linear form.",
            sig(v_lin, 3),
            sig(p_lin, 3),
            first.magnitude,
            sig(g, 4),
            percent(first.mechanized.velocity_m_per_s, v_lin),
            last.magnitude,
            sig(tilt_deg, 2),
            t,
            percent(large_angle, small_angle),
        ),
        format!(
            "Table 4 does not fit {} s. A constant error b gives δv = b·t and δp = b·t²/2: {} m/s and {} m for {} g. \
             The paper's own pair implies t = 2·δp/δv = {} s and b = δv/t = {} m/s², so its figures are {}× (velocity) \
             and {}× (position) what {} s give.",
            t,
            sig(accel.mechanized.velocity_m_per_s, 3),
            sig(accel.mechanized.position_m, 3),
            accel.magnitude,
            sig(implied.duration_s, 3),
            sig(implied.error_m_per_s2, 3),
            sig(accel.paper.velocity_m_per_s / accel.mechanized.velocity_m_per_s, 2),
            sig(accel.paper.position_m / accel.mechanized.position_m, 2),
            t,
        ),
    ]
}

/// Compute and print.
pub fn run(args: &Args) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.duration.is_finite() && args.duration > 0.0 && args.duration <= 86_400.0,
        "--duration must be in (0, 86400] s, got {}",
        args.duration
    );
    let site = default_site();
    let budget = tables(&site, args.duration);
    if args.json {
        println!("{}", serde_json::to_string(&to_json(&budget))?);
        return Ok(());
    }
    let paper_applies = (args.duration - PAPER_DURATION_S).abs() < 1e-9;
    println!(
        "Navigation errors after {} s on a stationary, level IMU at {:.1} N, one constant error on the north-pointing sensor.",
        args.duration,
        site.lat_rad.to_degrees()
    );
    println!("position/velocity: full strapdown mechanization; analytic: Schuler closed form; paper: Raspopov & Matveev.\n");
    println!("Table 3 — gyro drift");
    print!("{}", table("drift", "deg/h", &budget.gyro, paper_applies));
    println!("\nTable 4 — accelerometer error");
    print!("{}", table("error", "g", &budget.accel, paper_applies));
    if !paper_applies {
        println!("\nThe paper's figures are for 120 s; the vs_paper columns apply only to --duration 120.");
    }
    if paper_applies {
        println!("\nWhy they differ:");
        for line in explanation(&budget) {
            println!("- {line}");
        }
    }
    Ok(())
}
