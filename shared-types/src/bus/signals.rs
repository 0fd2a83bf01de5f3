//! The process's one SIGINT/SIGTERM handler: loops poll a flag and stop
//! cleanly (iceoryx2's own handling is disabled on every node).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

/// Registers SIGINT and SIGTERM to set the returned flag. iceoryx2's own
/// signal handling is disabled on every node, so this is the only handler and
/// SIGTERM always stops the process.
pub fn shutdown_flag() -> Arc<AtomicBool> {
    static FLAG: std::sync::OnceLock<Arc<AtomicBool>> = std::sync::OnceLock::new();
    FLAG.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
            if let Err(e) = signal_hook::flag::register(sig, Arc::clone(&flag)) {
                tracing::warn!("cannot register signal {sig}: {e}");
            }
        }
        flag
    })
    .clone()
}

/// Whether a shutdown was requested (by a signal or [`request_shutdown`]).
pub fn shutdown_requested() -> bool {
    shutdown_flag().load(Ordering::Relaxed)
}

/// Asks every loop of this process to stop, as a signal would.
pub fn request_shutdown() {
    shutdown_flag().store(true, Ordering::Relaxed);
}
