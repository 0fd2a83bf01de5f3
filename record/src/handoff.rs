//! What passes between the recorder's tap and its writer thread: the queued
//! items, the counts that come back, and the flush period both sides know.
//! Its own module so neither side imports the other's internals.

use crate::channels::Sample;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::time::Duration;

/// How often the writer ends a chunk and flushes: a recording cut off by
/// SIGKILL is readable up to this long before the kill.
pub const FLUSH_EVERY: Duration = Duration::from_millis(500);

/// The MCAP metadata record that holds the recorder's counts.
pub const STATS_METADATA: &str = "elhplan.recorder";

/// Per-channel counts of a recording.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ChannelCounts {
    /// Samples written.
    pub written: u64,
    /// Samples the bus overwrote before the tap read them (sequence gaps).
    pub missed_on_bus: u64,
    /// Samples dropped because the writer was behind.
    pub dropped_queue: u64,
}

/// What a recording holds and lost, for the run's summary.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RecordStats {
    /// The file.
    pub path: String,
    /// Messages written, all channels.
    pub messages: u64,
    /// Samples lost in all (bus gaps, a full queue, dropped events).
    pub dropped: u64,
    /// Bytes of the file.
    pub bytes: u64,
    /// The first write error (the rest of the run then goes unrecorded).
    pub error: Option<String>,
    /// CPU seconds of the recorder's two threads (tap and writer), at the
    /// kernel's 10 ms resolution.
    #[serde(default)]
    pub cpu_s: f64,
    /// Counts by channel topic.
    pub channels: BTreeMap<String, ChannelCounts>,
}

pub(crate) enum Item {
    Bus {
        chan: u16,
        log_time: u64,
        sample: Sample,
    },
    Event {
        chan: u16,
        log_time: u64,
        json: String,
    },
    /// Counts of the tap (missed, dropped) per channel index and its CPU
    /// seconds, sent once at the end.
    Counts(Vec<(u16, u64, u64)>, f64),
}

/// CPU seconds this thread has used (`/proc/thread-self/stat`, utime +
/// stime in USER_HZ = 100 ticks); 0 where it cannot be read.
pub(crate) fn thread_cpu_s() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/thread-self/stat") else {
        return 0.0;
    };
    // fields after the command name, which may itself hold spaces
    let Some((_, rest)) = stat.rsplit_once(')') else {
        return 0.0;
    };
    let f: Vec<&str> = rest.split_whitespace().collect();
    let tick = |i: usize| f.get(i).and_then(|v| v.parse::<u64>().ok()).unwrap_or(0);
    (tick(11) + tick(12)) as f64 / 100.0
}
