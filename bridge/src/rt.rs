//! Real-time scheduling for the relay loop, as the agents' (`agent-runtime`
//! `rt`): `SCHED_FIFO` and locked memory, so a busy neighbour on the core
//! cannot hold a woken relay off the CPU for a time slice.

use std::io;

/// Moves the calling thread to `SCHED_FIFO` at `priority` (clamped to
/// 1..=99) and locks current and future memory. Needs `CAP_SYS_NICE` (root
/// or an rtprio limit); on refusal the thread keeps its old policy. The
/// relay blocks in its wait between messages, so it cannot starve the core.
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
