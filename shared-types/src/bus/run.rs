//! Run identity: the id in every service name and the iceoryx2 prefix
//! that keeps parallel runs apart.

use super::BusError;
use iceoryx2::prelude::*;
use std::sync::atomic::Ordering;

/// A validated run identifier; part of every service name and of the prefix.
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct RunId(String);

impl RunId {
    /// Accepts `[a-z0-9-]{1,24}`.
    pub fn new(id: &str) -> Result<RunId, BusError> {
        let ok = !id.is_empty()
            && id.len() <= 24
            && id
                .bytes()
                .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-');
        if ok {
            Ok(RunId(id.to_string()))
        } else {
            Err(BusError::InvalidRunId(id.to_string()))
        }
    }

    /// A fresh id from the pid, a process-wide counter and the clock,
    /// unique on this host even for runs started in the same nanosecond.
    pub fn fresh(tag: &str) -> RunId {
        static COUNTER: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
        let n = COUNTER.fetch_add(1, Ordering::Relaxed);
        let t = crate::header::monotonic_ns();
        let tag: String = tag
            .bytes()
            .filter(|b| b.is_ascii_lowercase() || b.is_ascii_digit())
            .take(8)
            .map(char::from)
            .collect();
        RunId(format!(
            "{tag}-{:x}-{n:x}{:03x}",
            std::process::id(),
            t & 0xfff
        ))
    }

    /// The id as text.
    pub fn as_str(&self) -> &str {
        &self.0
    }

    /// The iceoryx2 file prefix of this run.
    pub fn prefix(&self) -> String {
        format!("elh_{}_", self.0.replace('-', "_"))
    }
}

impl std::fmt::Display for RunId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

/// The iceoryx2 config of a run: its own prefix, default root.
pub fn run_config(run: &RunId) -> Config {
    let mut config = Config::default();
    match FileName::new(run.prefix().as_bytes()) {
        Ok(prefix) => config.global.prefix = prefix,
        Err(e) => tracing::error!("run prefix rejected by iceoryx2: {e:?}"),
    }
    config
}
