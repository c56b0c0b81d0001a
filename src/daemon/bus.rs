//! The Zenoh side shared by the daemon, `gins echo` and `gins bench`: session configuration
//! from [`ZenohSettings`], the key layout under a prefix, and JSON publication with the encoding
//! set.
//!
//! Keys under `<prefix>` (default `gins/<name>`): `state`, `status`, `innovation`, the
//! liveliness token `alive`, the queryable on `state`, and the inputs `in/imu`, `in/gnss`.

use crate::daemon::config::{ZenohSettings, DEFAULT_ENDPOINT};
use anyhow::anyhow;

/// The key expressions of one instance.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Keys {
    /// Fused state (also the queryable).
    pub state: String,
    /// Health, 1 Hz.
    pub status: String,
    /// GNSS update attempts.
    pub innovation: String,
    /// The live outage experiment's withheld fixes and windows.
    pub outage: String,
    /// Liveliness token.
    pub alive: String,
    /// IMU input.
    pub in_imu: String,
    /// GNSS input.
    pub in_gnss: String,
}

impl Keys {
    /// The keys under `prefix`.
    pub fn new(prefix: &str) -> Self {
        let k = |s: &str| format!("{prefix}/{s}");
        Self { state: k("state"), status: k("status"), innovation: k("innovation"), outage: k("outage"), alive: k("alive"), in_imu: k("in/imu"), in_gnss: k("in/gnss") }
    }
}

/// A Zenoh configuration: the file if given, then the keys set in `settings`; without a file,
/// the defaults are peer mode, listening on [`DEFAULT_ENDPOINT`], multicast scouting off.
pub fn session_config(settings: &ZenohSettings) -> anyhow::Result<zenoh::Config> {
    let from_file = settings.config_file.is_some();
    let mut c = match &settings.config_file {
        Some(p) => zenoh::Config::from_file(p).map_err(|e| anyhow!("{}: {e}", p.display()))?,
        None => zenoh::Config::default(),
    };
    let mut set = |key: &str, value: String| c.insert_json5(key, &value).map_err(|e| anyhow!("zenoh {key} = {value}: {e}"));
    if let Some(mode) = settings.mode.clone().or_else(|| (!from_file).then(|| "peer".to_string())) {
        anyhow::ensure!(["peer", "client", "router"].contains(&mode.as_str()), "zenoh mode {mode:?}: expected peer, client or router");
        set("mode", serde_json::to_string(&mode)?)?;
    }
    if let Some(listen) = settings.listen.clone().or_else(|| (!from_file).then(|| vec![DEFAULT_ENDPOINT.to_string()])) {
        set("listen/endpoints", serde_json::to_string(&listen)?)?;
    }
    if let Some(connect) = &settings.connect {
        set("connect/endpoints", serde_json::to_string(connect)?)?;
    }
    if let Some(multicast) = settings.multicast_scouting.or((!from_file).then_some(false)) {
        set("scouting/multicast/enabled", multicast.to_string())?;
    }
    Ok(c)
}

/// Settings for a process that only connects (echo, bench, tests): a peer that listens
/// nowhere, connects to `endpoint` and does not scout.
pub fn connecting(endpoint: &str) -> ZenohSettings {
    ZenohSettings {
        mode: Some("peer".into()),
        listen: Some(Vec::new()),
        connect: Some(vec![endpoint.to_string()]),
        multicast_scouting: Some(false),
        config_file: None,
        prefix: None,
    }
}

/// Open a session.
pub async fn open(settings: &ZenohSettings) -> anyhow::Result<zenoh::Session> {
    zenoh::open(session_config(settings)?).await.map_err(|e| anyhow!("cannot open the Zenoh session: {e}"))
}

/// Whether something accepts connections on a `tcp/` or `unixsock-stream/` endpoint yet.
pub fn accepting(endpoint: &str) -> bool {
    if let Some(addr) = endpoint.strip_prefix("tcp/") {
        return std::net::TcpStream::connect(addr).is_ok();
    }
    #[cfg(unix)]
    if let Some(path) = endpoint.strip_prefix("unixsock-stream/") {
        return std::os::unix::net::UnixStream::connect(path).is_ok();
    }
    false
}

/// For a process that starts a daemon and then talks to it (bench, tests): wait until the
/// endpoint accepts connections, open a session connected to it, and wait until the daemon's
/// liveliness token `alive_key` is visible (its inputs are subscribed by then). Gives up after
/// `timeout`.
pub async fn connect_when_alive(endpoint: &str, alive_key: &str, timeout: std::time::Duration) -> anyhow::Result<zenoh::Session> {
    let deadline = tokio::time::Instant::now() + timeout;
    let pause = std::time::Duration::from_millis(25);
    while !accepting(endpoint) {
        anyhow::ensure!(tokio::time::Instant::now() < deadline, "nothing accepts connections on {endpoint}");
        tokio::time::sleep(pause).await;
    }
    let session = open(&connecting(endpoint)).await?;
    loop {
        let replies = session.liveliness().get(alive_key).await.map_err(|e| anyhow!("zenoh: {e}"))?;
        if replies.recv_async().await.is_ok_and(|r| r.result().is_ok()) {
            return Ok(session);
        }
        anyhow::ensure!(tokio::time::Instant::now() < deadline, "{alive_key} never appeared");
        tokio::time::sleep(pause).await;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_a_local_peer_without_multicast() {
        let c = session_config(&ZenohSettings::default()).unwrap();
        let json = format!("{c}");
        assert!(json.contains("127.0.0.1:7447"), "{json}");
        assert!(session_config(&ZenohSettings { mode: Some("hub".into()), ..Default::default() }).is_err());
    }

    #[test]
    fn keys_hang_under_the_prefix() {
        let k = Keys::new("gins/uav");
        assert_eq!((k.state.as_str(), k.alive.as_str(), k.in_imu.as_str()), ("gins/uav/state", "gins/uav/alive", "gins/uav/in/imu"));
    }
}
