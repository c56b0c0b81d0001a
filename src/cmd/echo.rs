//! `gins echo`: subscribe to a daemon's state (or any gins key) and print it — readably, or as
//! the raw JSON. With no arguments it connects to the default daemon on tcp/127.0.0.1:7447.

use crate::daemon::bus;
use crate::daemon::config::DEFAULT_ENDPOINT;
use crate::daemon::messages::{State, StateMessage};

/// Arguments of `gins echo`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Key expression to subscribe to.
    #[arg(long, default_value = "gins/*/state", value_name = "K")]
    pub key: String,
    /// Endpoint of the daemon or a router.
    #[arg(long, default_value = DEFAULT_ENDPOINT, value_name = "ENDPOINT")]
    pub connect: String,
    /// Exit after this many messages.
    #[arg(long, value_name = "N")]
    pub count: Option<u64>,
    /// Print each message's JSON as received.
    #[arg(long)]
    pub json: bool,
}

/// One state as a line.
pub fn format_state(s: &State) -> String {
    format!(
        "t {:.3} s  {:<10}  {:.7}° {:.7}° {:.2} m  v {:.2} {:.2} {:.2} m/s  ypr {:.2} {:.2} {:.2}°  σ {:.2} {:.2} {:.2} m{}",
        s.t_s,
        format!("{:?}", s.mode).to_lowercase(),
        s.lat_deg,
        s.lon_deg,
        s.h_m,
        s.v_n_m_per_s[0],
        s.v_n_m_per_s[1],
        s.v_n_m_per_s[2],
        s.yaw_deg,
        s.pitch_deg,
        s.roll_deg,
        s.sigma_pos_n_m[0],
        s.sigma_pos_n_m[1],
        s.sigma_pos_n_m[2],
        s.gnss_age_s.map_or_else(|| "  no GNSS yet".into(), |a| format!("  GNSS age {a:.1} s"))
    )
}

/// Subscribe and print.
pub fn run(args: &Args) -> anyhow::Result<()> {
    super::run::init_tracing();
    let runtime = tokio::runtime::Builder::new_multi_thread().worker_threads(2).enable_all().build()?;
    runtime.block_on(async {
        let session = bus::open(&bus::connecting(&args.connect)).await?;
        let subscriber = session.declare_subscriber(&args.key).await.map_err(|e| anyhow::anyhow!("zenoh: cannot subscribe to {}: {e}", args.key))?;
        let mut seen = 0u64;
        while args.count.is_none_or(|n| seen < n) {
            let sample = tokio::select! {
                s = subscriber.recv_async() => s.map_err(|e| anyhow::anyhow!("zenoh: subscription ended: {e}"))?,
                _ = tokio::signal::ctrl_c() => break,
            };
            let bytes = sample.payload().to_bytes();
            let text = String::from_utf8_lossy(&bytes);
            if args.json {
                println!("{text}");
            } else {
                match serde_json::from_slice::<StateMessage>(&bytes) {
                    Ok(StateMessage::Solution(s)) => println!("{}", format_state(&s)),
                    Ok(StateMessage::NoSolution(n)) => {
                        let t = n.t_s.map_or_else(|| "-".into(), |t| format!("{t:.3}"));
                        println!("t {t} s  {:<10}  no solution yet", format!("{:?}", n.mode).to_lowercase());
                    }
                    Err(_) => println!("{}: {text}", sample.key_expr()),
                }
            }
            seen += 1;
        }
        session.close().await.map_err(|e| anyhow::anyhow!("zenoh: {e}"))?;
        Ok(())
    })
}
