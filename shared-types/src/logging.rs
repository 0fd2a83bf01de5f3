//! The one log set-up of every binary (sim, agent, coordinator, bridge,
//! relay, the `elhplan` harness): `RUST_LOG` or the binary's default level,
//! to stderr, with ANSI colours only when stderr is a terminal (a log
//! redirected to a file, `elhplan run > out.log 2>&1`, gets plain text).

use std::io::IsTerminal;
use tracing_subscriber::EnvFilter;

/// Installs the process's log subscriber; `default` is the filter used when
/// `RUST_LOG` is unset or invalid (`"info"`, `"warn"`, `"info,zenoh=warn"`).
/// A second call (a test that already installed one) changes nothing.
pub fn init_logging(default: &str) {
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(default));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .try_init();
}
