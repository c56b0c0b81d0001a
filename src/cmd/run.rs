//! `gins run`: the daemon on a configuration file, or on the embedded default (the simulated
//! UAV, real time, with outages). SIGINT and SIGTERM shut it down cleanly (exit 0).

use crate::daemon::config::{DaemonConfig, Speed};
use std::path::PathBuf;

/// Arguments of `gins run`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Daemon configuration (TOML); default: the embedded config/gins.toml.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Pace of simulated and replayed sources: a multiple of real time, or `max`.
    #[arg(long, value_name = "X|max")]
    pub speed: Option<Speed>,
    /// Stop after this much input time (s).
    #[arg(long, value_name = "S")]
    pub duration: Option<f64>,
}

/// Initialise logging: RUST_LOG if set, else info for gins and warnings from the libraries.
pub fn init_tracing() {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn,gins=info"));
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let _ = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).with_ansi(ansi).try_init();
}

/// The configuration with the command line's overrides applied.
pub fn configure(args: &Args) -> anyhow::Result<DaemonConfig> {
    let mut config = DaemonConfig::load(args.config.as_deref())?;
    if let Some(speed) = args.speed {
        config.sources.iter_mut().for_each(|s| s.set_speed(speed));
    }
    if let Some(d) = args.duration {
        anyhow::ensure!(d.is_finite() && d > 0.0, "--duration {d}: must be > 0");
        config.duration_s = Some(d);
    }
    Ok(config)
}

/// Completes on SIGINT or SIGTERM.
async fn signal() {
    let ctrl_c = tokio::signal::ctrl_c();
    #[cfg(unix)]
    {
        let mut term = match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(t) => t,
            Err(e) => {
                tracing::warn!(error = %e, "cannot watch SIGTERM");
                let _ = ctrl_c.await;
                return;
            }
        };
        tokio::select! {
            _ = ctrl_c => {}
            _ = term.recv() => {}
        }
    }
    #[cfg(not(unix))]
    let _ = ctrl_c.await;
}

/// Run the daemon.
pub fn run(args: &Args) -> anyhow::Result<()> {
    init_tracing();
    // Configuration errors end the process before any runtime or socket exists.
    let config = configure(args)?;
    let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build()?;
    runtime.block_on(async move { crate::daemon::run(config, signal()).await })?;
    Ok(())
}
