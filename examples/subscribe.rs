//! Subscribe to a gins daemon's fused state from another Rust process — what a companion
//! computer's planner or logger does. Uses only `zenoh` and `serde_json`; the schema is in
//! docs/daemon.md.
//!
//! ```sh
//! cargo run --release --example subscribe -- tcp/127.0.0.1:7447 10
//! ```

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
    let subscriber = session.declare_subscriber("gins/*/state").await?;
    let mut seen = 0;
    while count.is_none_or(|n| seen < n) {
        let sample = subscriber.recv_async().await?;
        let state: serde_json::Value = serde_json::from_slice(&sample.payload().to_bytes())?;
        if state["schema"] != "gins.state/1" {
            eprintln!("{}: unexpected schema {}", sample.key_expr(), state["schema"]);
            continue;
        }
        println!(
            "{}  t {:.3} s  {}  {:.7} {:.7} {:.2} m",
            sample.key_expr(),
            state["t_s"].as_f64().unwrap_or(f64::NAN),
            state["mode"].as_str().unwrap_or("?"),
            state["lat_deg"].as_f64().unwrap_or(f64::NAN),
            state["lon_deg"].as_f64().unwrap_or(f64::NAN),
            state["h_m"].as_f64().unwrap_or(f64::NAN),
        );
        seen += 1;
    }
    session.close().await?;
    Ok(())
}
