//! Real-time scheduling for a host's loops (an agent's control loop, a
//! bridge's relay): `SCHED_FIFO` and locked memory, so a busy neighbour on
//! the same core cannot delay a tick or hold a woken relay off the CPU, and
//! no page fault lands inside one. Both block between ticks or messages,
//! so they cannot starve the core.

use std::io;

/// Moves the calling thread to `SCHED_FIFO` at `priority` (clamped to
/// 1..=99) and locks current and future memory. Needs `CAP_SYS_NICE` (root
/// or an rtprio limit); on refusal the thread keeps its old policy.
#[allow(unsafe_code)]
pub fn enter_realtime(priority: i32) -> io::Result<()> {
    let param = libc::sched_param {
        sched_priority: priority.clamp(1, 99),
    };
    // SAFETY: sched_setscheduler reads the param struct we own; pid 0 is
    // the calling thread.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } != 0 {
        return Err(io::Error::last_os_error());
    }
    // SAFETY: mlockall takes flags only. Failure leaves memory unlocked,
    // which costs latency, not correctness.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } != 0 {
        tracing::warn!("mlockall failed: {}", io::Error::last_os_error());
    }
    Ok(())
}

/// Back to the default time-sharing policy (tests and benches use it to
/// leave the process as they found it).
#[allow(unsafe_code)]
pub fn leave_realtime() -> io::Result<()> {
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: as above.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_OTHER, &param) } != 0 {
        return Err(io::Error::last_os_error());
    }
    Ok(())
}
