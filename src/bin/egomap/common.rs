//! What every verb shares: the configuration loader, the Zenoh arguments and session, the tokio
//! runtime and the log subscriber.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use egomap::Config;

/// Reads and validates `path`, else the file `EGOMAP_CONFIG` names, else the built-in defaults
/// (= `config/egomap.toml`).
pub fn load_config(path: Option<&Path>) -> Result<Config> {
    let from_env = std::env::var_os("EGOMAP_CONFIG").map(PathBuf::from);
    match path.map(Path::to_path_buf).or(from_env) {
        Some(p) => {
            tracing::debug!("configuration {}", p.display());
            Config::from_path(&p).with_context(|| format!("config {}", p.display()))
        }
        None => Ok(Config::default()),
    }
}

/// The shipped default configuration with its comments (`config/egomap.toml`, built in).
pub const DEFAULT_CONFIG_TOML: &str = include_str!("../../../config/egomap.toml");

/// A multi-threaded tokio runtime (Zenoh panics on the current-thread flavour).
#[cfg(feature = "zenoh")]
pub fn runtime() -> Result<tokio::runtime::Runtime> {
    Ok(egomap::server::client::runtime()?)
}

/// Resolves at Ctrl-C (SIGINT) or SIGTERM, so a service manager's stop ends a verb cleanly.
#[cfg(feature = "zenoh")]
pub async fn stop_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{SignalKind, signal};
        if let Ok(mut term) = signal(SignalKind::terminate()) {
            tokio::select! {
                _ = tokio::signal::ctrl_c() => {}
                _ = term.recv() => {}
            }
            return;
        }
    }
    let _ = tokio::signal::ctrl_c().await;
}

/// `-v` / `-q`, on every command.
#[derive(clap::Args, Clone, Copy, Debug, Default)]
pub struct Verbosity {
    /// More log output: -v egomap's debug messages, -vv everything's debug, -vvv trace
    /// (replaces `RUST_LOG`).
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    pub verbose: u8,
    /// Less log output: -q warnings and errors only, -qq errors only (replaces `RUST_LOG`).
    #[arg(short, long, action = clap::ArgAction::Count, global = true, conflicts_with = "verbose")]
    pub quiet: u8,
}

/// The default filter: warnings, egomap's info; the unix-socket link's routine "cannot bind"
/// of every client session only as an error.
const DEFAULT_LOG: &str = "warn,zenoh_link_unixsock_stream=error,egomap=info";

impl Verbosity {
    /// The filter of `-v` / `-q`, `None` without either.
    fn filter(self) -> Option<&'static str> {
        match (self.verbose, self.quiet) {
            (0, 0) => None,
            (0, 1) => Some("warn,zenoh_link_unixsock_stream=error"),
            (0, _) => Some("error"),
            (1, _) => Some("warn,zenoh_link_unixsock_stream=error,egomap=debug"),
            (2, _) => Some("debug"),
            _ => Some("trace"),
        }
    }
}

/// Logs to stderr: `-v` / `-q` when given, else `RUST_LOG`, else warnings and egomap's info.
pub fn init_logging(verbosity: Verbosity) {
    let filter = match verbosity.filter() {
        Some(f) => tracing_subscriber::EnvFilter::new(f),
        None => tracing_subscriber::EnvFilter::try_from_default_env()
            .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(DEFAULT_LOG)),
    };
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .with_writer(std::io::stderr)
        .try_init();
}

/// The Zenoh session of a verb: a JSON5 file (or `ZENOH_CONFIG`, or the shipped default built
/// into the binary), with endpoint overrides.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct ZenohArgs {
    /// The Zenoh session configuration (JSON5); absent: `$ZENOH_CONFIG`, else the shipped
    /// default of this verb (a loopback peer, multicast scouting off).
    #[arg(long, global = true)]
    pub zenoh: Option<PathBuf>,
    /// Replace the Zenoh listen endpoints (e.g. `tcp/127.0.0.1:0`, `unixsock-stream//tmp/e.sock`).
    #[arg(long, global = true)]
    pub listen: Vec<String>,
    /// Replace the Zenoh connect endpoints (e.g. `tcp/127.0.0.1:7447`).
    #[arg(long, global = true)]
    pub connect: Vec<String>,
}

/// Which shipped configuration a verb starts from.
#[cfg(feature = "zenoh")]
#[derive(Clone, Copy, Debug)]
pub enum ZenohDefault {
    /// `config/zenoh/peer.json5`: the server's, listening on 127.0.0.1:7447.
    Server,
    /// `config/zenoh/query.json5`: a client's, connecting to it.
    Client,
    /// `config/zenoh/ros2.json5`: the server's when `[ros2]` is active: a peer of an rmw_zenoh
    /// router on tcp/localhost:7447, as rmw_zenoh's own sessions are.
    Ros2,
}

#[cfg(feature = "zenoh")]
impl ZenohDefault {
    fn text(self) -> (&'static str, &'static str) {
        match self {
            Self::Server => (
                "config/zenoh/peer.json5 (built in)",
                include_str!("../../../config/zenoh/peer.json5"),
            ),
            Self::Client => (
                "config/zenoh/query.json5 (built in)",
                include_str!("../../../config/zenoh/query.json5"),
            ),
            Self::Ros2 => (
                "config/zenoh/ros2.json5 (built in)",
                include_str!("../../../config/zenoh/ros2.json5"),
            ),
        }
    }
}

#[cfg(feature = "zenoh")]
impl ZenohArgs {
    /// Opens the session.
    pub async fn open(&self, default: ZenohDefault) -> Result<zenoh::Session> {
        zenoh::open(self.config(default)?)
            .await
            .map_err(|e| anyhow::anyhow!("cannot open the Zenoh session: {e}"))
    }

    /// The session's configuration.
    pub fn config(&self, default: ZenohDefault) -> Result<zenoh::Config> {
        let path = self
            .zenoh
            .clone()
            .or_else(|| std::env::var_os("ZENOH_CONFIG").map(PathBuf::from));
        let (name, text) = match &path {
            Some(p) => (
                p.display().to_string(),
                std::fs::read_to_string(p)
                    .with_context(|| format!("cannot read {}", p.display()))?,
            ),
            None => {
                let (name, text) = default.text();
                (name.to_string(), text.to_string())
            }
        };
        let mut config =
            zenoh::Config::from_json5(&text).map_err(|e| anyhow::anyhow!("{name}: {e}"))?;
        let mut set = |key: &str, values: &[String], flag: &str| -> Result<()> {
            if !values.is_empty() {
                config
                    .insert_json5(key, &serde_json::to_string(values)?)
                    .map_err(|e| anyhow::anyhow!("{flag}: {e}"))?;
            }
            Ok(())
        };
        set("listen/endpoints", &self.listen, "--listen")?;
        set("connect/endpoints", &self.connect, "--connect")?;
        Ok(config)
    }
}
