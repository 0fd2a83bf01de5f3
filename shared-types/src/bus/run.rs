//! Run identity: the id in every service name and the iceoryx2 prefix
//! that keeps parallel runs apart, and the bus domain that keeps two
//! "hosts" of one run apart on one machine.

use super::BusError;
use iceoryx2::prelude::*;
use std::sync::atomic::Ordering;

/// Environment variable naming this process's bus domain: the local bus
/// of one host of a run that spans hosts (`[a-z0-9]{1,8}`; unset: the
/// default domain). Processes of one host share it (a launcher's children
/// inherit it); two domains on one machine are two separate buses for the
/// same run id, joined only by relays (`elhplan-zenoh`), as two computers
/// would be. Service names and zenoh keys do not contain it.
pub const BUS_DOMAIN_ENV: &str = "ELHPLAN_BUS_DOMAIN";

/// The bus domain of this process from [`BUS_DOMAIN_ENV`]; `Ok(None)` when
/// unset or empty, an error naming the variable when malformed.
pub fn bus_domain() -> Result<Option<String>, BusError> {
    match std::env::var(BUS_DOMAIN_ENV) {
        Ok(d) if d.is_empty() => Ok(None),
        Ok(d) if valid_domain(&d) => Ok(Some(d)),
        Ok(d) => Err(BusError::InvalidDomain(d)),
        Err(_) => Ok(None),
    }
}

fn valid_domain(d: &str) -> bool {
    !d.is_empty()
        && d.len() <= 8
        && d.bytes()
            .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit())
}

/// A validated run identifier; part of every service name and of the
/// prefix. Carries the bus domain it was made in (see [`BUS_DOMAIN_ENV`]).
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
pub struct RunId {
    id: String,
    domain: Option<String>,
}

impl RunId {
    /// Accepts `[a-z0-9-]{1,24}`, in this process's bus domain (an
    /// error names [`BUS_DOMAIN_ENV`] when that is malformed).
    pub fn new(id: &str) -> Result<RunId, BusError> {
        let domain = bus_domain()?;
        Self::in_domain(id, domain.as_deref())
    }

    /// The run `id` on the bus of `domain` (`None`: the default domain),
    /// whatever the environment says: tests and a relay's probes name it.
    pub fn in_domain(id: &str, domain: Option<&str>) -> Result<RunId, BusError> {
        if let Some(d) = domain
            && !valid_domain(d)
        {
            return Err(BusError::InvalidDomain(d.to_string()));
        }
        let ok = !id.is_empty()
            && id.len() <= 24
            && id
                .bytes()
                .all(|b| b.is_ascii_lowercase() || b.is_ascii_digit() || b == b'-');
        if ok {
            Ok(RunId {
                id: id.to_string(),
                domain: domain.map(str::to_string),
            })
        } else {
            Err(BusError::InvalidRunId(id.to_string()))
        }
    }

    /// A fresh id from the pid, a process-wide counter and the clock,
    /// unique on this host even for runs started in the same nanosecond; in
    /// this process's bus domain (a malformed one is the default: launchers
    /// check [`bus_domain`] first and refuse it in the user's words).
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
        RunId {
            id: format!("{tag}-{:x}-{n:x}{:03x}", std::process::id(), t & 0xfff),
            domain: bus_domain().ok().flatten(),
        }
    }

    /// The id as text.
    pub fn as_str(&self) -> &str {
        &self.id
    }

    /// The bus domain this run id lives in (`None`: the default).
    pub fn domain(&self) -> Option<&str> {
        self.domain.as_deref()
    }

    /// The iceoryx2 file prefix of this run: `elh_<run>_`, or
    /// `elh_<run>.<domain>_` in a named domain (a run id has no `.`, so no
    /// run of one domain can share another's files or prefix).
    pub fn prefix(&self) -> String {
        let run = self.id.replace('-', "_");
        match &self.domain {
            Some(d) => format!("elh_{run}.{d}_"),
            None => format!("elh_{run}_"),
        }
    }
}

impl std::fmt::Display for RunId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.id)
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
