//! Real-time scheduling for a host's loops (an agent's control loop, a
//! bridge's relay): `SCHED_FIFO` and locked memory, so a busy neighbour on
//! the same core cannot delay a tick or hold a woken relay off the CPU, and
//! no page fault lands inside one. Both block between ticks or messages,
//! so they cannot starve the core. And the one wait those loops share:
//! [`poll_readable`] over a link's descriptor and the bus's wake-ups.

use std::io;
use std::os::fd::RawFd;
use std::time::Duration;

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

/// Lowers the calling thread to the weakest time-sharing share (nice 19;
/// on Linux the nice value is per thread), for work that must never hold a
/// robot's loop or the planner off a core: a recorder's threads. It still
/// runs whenever a core is free; under contention it yields at once, and
/// what it then cannot keep up with it drops and counts.
#[allow(unsafe_code)]
pub fn enter_background() -> io::Result<()> {
    // A thread started by a SCHED_FIFO one (the bridge's) inherits that
    // policy, under which nice means nothing: back to time-sharing first.
    // Failure leaves the policy as it was (already SCHED_OTHER, typically).
    let _ = leave_realtime();
    // SAFETY: setpriority takes plain integers; PRIO_PROCESS with id 0 is
    // the calling thread on Linux.
    if unsafe { libc::setpriority(libc::PRIO_PROCESS, 0, 19) } != 0 {
        return Err(io::Error::last_os_error());
    }
    Ok(())
}

/// CPU time (user + system) a process used, seconds, from
/// `/proc/<pid>/stat` (`None`: this process), in clock ticks of 1/100 s
/// (the Linux default `CLK_TCK`). For loop-timing logs and benches.
pub fn cpu_seconds(pid: Option<u32>) -> Option<f64> {
    let path = match pid {
        Some(p) => format!("/proc/{p}/stat"),
        None => "/proc/self/stat".to_string(),
    };
    let stat = std::fs::read_to_string(path).ok()?;
    // fields after the parenthesised command name; utime and stime are the
    // 14th and 15th fields of the whole line
    let rest = stat.rsplit_once(')')?.1;
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let utime: f64 = fields.get(11)?.parse().ok()?;
    let stime: f64 = fields.get(12)?.parse().ok()?;
    Some((utime + stime) / 100.0)
}

/// A `pollfd` asking whether `fd` is readable (for [`poll_readable`]).
pub fn readable(fd: RawFd) -> libc::pollfd {
    libc::pollfd {
        fd,
        events: libc::POLLIN,
        revents: 0,
    }
}

/// Waits up to `timeout` for any of `fds` (each [`readable`]), filling in
/// their `revents`; returns how many are ready. A signal (EINTR) is a
/// wake-up with nothing ready, not an error.
#[allow(unsafe_code)]
pub fn poll_readable(fds: &mut [libc::pollfd], timeout: Duration) -> io::Result<usize> {
    for p in fds.iter_mut() {
        p.revents = 0;
    }
    // ppoll, not poll: a relay waits in microseconds, not milliseconds
    let ts = libc::timespec {
        tv_sec: timeout.as_secs().min(i64::MAX as u64) as libc::time_t,
        tv_nsec: libc::c_long::from(timeout.subsec_nanos() as i32),
    };
    // SAFETY: `fds` is a valid slice of pollfds of the length passed, a
    // valid timespec, no signal mask.
    let rc = unsafe {
        libc::ppoll(
            fds.as_mut_ptr(),
            fds.len() as libc::nfds_t,
            &ts,
            std::ptr::null(),
        )
    };
    if rc < 0 {
        let e = io::Error::last_os_error();
        if e.kind() == io::ErrorKind::Interrupted {
            return Ok(0);
        }
        return Err(e);
    }
    Ok(rc as usize)
}
