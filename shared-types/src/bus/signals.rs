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

/// The variable a launcher sets to its pid in every child it starts, so the
/// child can tell when it was orphaned (see [`exit_with_parent`]).
pub const PARENT_PID_ENV: &str = "ELHPLAN_PARENT_PID";

/// If this process was started by a launcher (`ELHPLAN_PARENT_PID` is set),
/// starts a thread that checks twice a second whether that launcher is still
/// its parent. When it is not (the launcher died and the process was
/// re-parented; `PR_SET_PDEATHSIG` normally fires first, this covers the race
/// where the launcher died before the child set it), it requests a shutdown,
/// and exits the process if the loops have not stopped within `grace`.
/// Returns whether a watch was started. A process started by hand (a bridge,
/// `elhplan coordinate` setups) has no such variable and is not watched.
pub fn exit_with_parent(grace: std::time::Duration) -> bool {
    let Some(expected) = std::env::var(PARENT_PID_ENV)
        .ok()
        .and_then(|v| v.trim().parse::<u32>().ok())
    else {
        return false;
    };
    let spawned = std::thread::Builder::new()
        .name("parent-watch".into())
        .spawn(move || {
            loop {
                if std::os::unix::process::parent_id() != expected {
                    tracing::warn!(
                        launcher = expected,
                        "the launcher is gone; stopping (no orphans)"
                    );
                    request_shutdown();
                    std::thread::sleep(grace);
                    std::process::exit(143);
                }
                std::thread::sleep(std::time::Duration::from_millis(500));
            }
        });
    spawned.is_ok()
}
