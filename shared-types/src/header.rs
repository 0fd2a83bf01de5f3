//! The header every wire message starts with.

#[cfg(feature = "std")]
use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// Bumped whenever any wire layout changes; receivers reject other versions.
pub const SCHEMA_VERSION: u32 = 1;

/// Common first field of every message: who, which one, when.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "std", derive(ZeroCopySend))]
#[repr(C)]
pub struct Header {
    /// [`SCHEMA_VERSION`] of the sender.
    pub schema_version: u32,
    /// Sender-specific source (robot id, or `u32::MAX` for the sim/coordinator).
    pub source: u32,
    /// Per-publisher sequence number, starting at 1; gaps mean lost messages.
    pub seq: u64,
    /// Simulation (or control) tick the message belongs to.
    pub tick: u64,
    /// Monotonic time of sending in ns, see [`monotonic_ns`].
    pub stamp_ns: u64,
}

impl Header {
    /// A header stamped now.
    #[cfg(feature = "std")]
    pub fn new(source: u32, seq: u64, tick: u64) -> Header {
        Header::stamped(source, seq, tick, monotonic_ns())
    }

    /// A header with a stamp from the caller's own clock (firmware has no
    /// `CLOCK_MONOTONIC`; the bridge restamps on arrival).
    pub const fn stamped(source: u32, seq: u64, tick: u64, stamp_ns: u64) -> Header {
        Header {
            schema_version: SCHEMA_VERSION,
            source,
            seq,
            tick,
            stamp_ns,
        }
    }
}

/// Wall clock in milliseconds since the Unix epoch: comparable across
/// processes and hosts (robots lost and re-joined, injected faults).
#[cfg(feature = "std")]
pub fn unix_ms() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_millis() as u64)
}

/// `CLOCK_MONOTONIC` in ns: the same clock in every process of the host, so
/// a receiver can subtract a sender's stamp to get one-way latency.
#[cfg(feature = "std")]
#[allow(unsafe_code)]
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime only writes the timespec we pass; CLOCK_MONOTONIC
    // always exists on Linux.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    if rc != 0 {
        return 0;
    }
    (ts.tv_sec as u64) * 1_000_000_000 + ts.tv_nsec as u64
}
