//! Subscribe to a gins daemon's fused state from another Rust process — what a companion
//! computer's planner or logger does. Uses only `zenoh` and `serde_json`; the schema is in
//! docs/daemon.md. A third argument subscribes to another key (`gins/*/status`); fields the
//! schema lets be absent print as `-` (no field is ever null or NaN).
//!
//! ```sh
//! cargo run --release --example subscribe -- tcp/127.0.0.1:7447 10
//! cargo run --release --example subscribe -- tcp/127.0.0.1:7447 10 'gins/*/status'
//! ```

use serde_json::Value;

/// A number with `digits` decimals, or `-` where the field is absent.
fn num(v: &Value, digits: usize) -> String {
    v.as_f64().map_or_else(|| "-".into(), |x| format!("{x:.digits$}"))
}

fn describe(m: &Value) -> Option<String> {
    match m["schema"].as_str()? {
        "gins.state/3" if m["has_solution"].as_bool() == Some(false) => Some(format!("t {} s  {}  no solution yet", num(&m["t_s"], 3), m["mode"].as_str()?)),
        "gins.state/3" => Some(format!(
            "t {} s  {}  {} {} {} m ({})  gnss age {} s",
            num(&m["t_s"], 3),
            m["mode"].as_str()?,
            num(&m["lat_deg"], 7),
            num(&m["lon_deg"], 7),
            num(&m["h_m"], 2),
            m["height_datum"].as_str().unwrap_or("ellipsoid"),
            num(&m["gnss_age_s"], 1),
        )),
        "gins.status/2" => Some(format!(
            "t {} s  {}  solution {}  sigma_h {} m{}",
            num(&m["t_s"], 3),
            m["mode"].as_str()?,
            m["has_solution"].as_bool()?,
            num(&m["sigma_horizontal_m"], 2),
            if m["clock"]["mismatch"].as_bool() == Some(true) { format!("  CLOCK MISMATCH (gnss - imu = {} s)", num(&m["clock"]["gnss_minus_imu_s"], 3)) } else { String::new() },
        )),
        _ => None,
    }
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() -> Result<(), Box<dyn std::error::Error + Send + Sync>> {
    let mut args = std::env::args().skip(1);
    let endpoint = args.next().unwrap_or_else(|| "tcp/127.0.0.1:7447".into());
    let count: Option<usize> = args.next().map(|n| n.parse()).transpose()?;

    let mut config = zenoh::Config::default();
    config.insert_json5("mode", r#""peer""#)?;
    config.insert_json5("connect/endpoints", &serde_json::to_string(&[&endpoint])?)?;
    config.insert_json5("listen/endpoints", "[]")?;
    config.insert_json5("scouting/multicast/enabled", "false")?;
    let session = zenoh::open(config).await?;
    let key = args.next().unwrap_or_else(|| "gins/*/state".into());
    let subscriber = session.declare_subscriber(&key).await?;
    let mut seen = 0;
    while count.is_none_or(|n| seen < n) {
        let sample = subscriber.recv_async().await?;
        let message: Value = serde_json::from_slice(&sample.payload().to_bytes())?;
        match describe(&message) {
            Some(line) => println!("{}  {line}", sample.key_expr()),
            None => {
                eprintln!("{}: unexpected message {}", sample.key_expr(), message["schema"]);
                continue;
            }
        }
        seen += 1;
    }
    session.close().await?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every message the schema allows prints: a state without the optional `gnss_age_s`, one
    /// without a solution, a status without a solution and with a clock mismatch; another
    /// schema does not.
    #[test]
    fn every_message_of_the_schema_prints_and_absent_fields_show_as_dashes() {
        let state = serde_json::json!({"schema": "gins.state/3", "t_s": 1.5, "mode": "coasting", "has_solution": true, "lat_deg": 47.4, "lon_deg": 8.5, "h_m": 430.0, "height_datum": "mean_sea_level"});
        assert_eq!(describe(&state).unwrap(), "t 1.500 s  coasting  47.4000000 8.5000000 430.00 m (mean_sea_level)  gnss age - s");
        let status = serde_json::json!({"schema": "gins.status/2", "mode": "aligning", "has_solution": false, "clock": {"gnss_minus_imu_s": 1.7e9, "refused_in_a_row": 9, "mismatch": true}});
        let line = describe(&status).unwrap();
        assert!(line.starts_with("t - s  aligning  solution false  sigma_h - m  CLOCK MISMATCH"), "{line}");
        let early = serde_json::json!({"schema": "gins.state/3", "seq": 0, "publish_unix_s": 1.0, "mode": "waiting", "has_solution": false});
        assert_eq!(describe(&early).unwrap(), "t - s  waiting  no solution yet");
        assert!(describe(&serde_json::json!({"schema": "gins.innovation/1"})).is_none());
    }
}
