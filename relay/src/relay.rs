//! The relay itself: two threads between the local bus and one zenoh
//! session. The exporter waits on the local wake-ups its routes raise,
//! reads the samples in place and puts them to zenoh as postcard; the
//! importer takes zenoh samples from the far relay, decodes them, publishes
//! them on the local bus in the far owner's slot (header and sequence
//! number as the owner stamped them) and raises the wake-up the owner
//! would have raised.
//!
//! Loop-free by construction: a route goes one way per relay, the importer
//! hears only remote publications and accepts only its import keys.

mod export;
mod import;

use crate::link::{LinkConfig, LinkConfigError};
use crate::routes::{Direction, Route, Side, routes};
use export::Exporter;
use iceoryx2::prelude::ZeroCopySend;
use import::Importer;
use serde::Serialize;
use serde::de::DeserializeOwned;
use shared_types::bus::{BusError, RunId, Topic};
use shared_types::ids::RobotId;
use shared_types::{ActionCommand, AgentReport, EpisodeStatus, OperatorStop, TaskBrief};
use std::fmt::Debug;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::{Duration, Instant};
use zenoh::Wait;

/// Why a relay could not start or stopped.
#[derive(Debug, thiserror::Error)]
pub enum RelayError {
    /// The local bus refused a port (another relay or owner holds it).
    #[error(transparent)]
    Bus(#[from] BusError),
    /// The link settings are wrong.
    #[error(transparent)]
    Link(#[from] LinkConfigError),
    /// zenoh refused to open the session or declare a port.
    #[error("zenoh: {0}")]
    Zenoh(String),
    /// A relay thread could not start or panicked.
    #[error("relay thread `{0}` failed")]
    Thread(&'static str),
    /// A route names a service that never crosses hosts (the service
    /// table's `Span`).
    #[error("service {0:?} is never carried across hosts")]
    NotCarried(Topic),
}

/// What a route's local reader and writer need of its message type.
pub(super) trait Carried:
    Debug + ZeroCopySend + Serialize + DeserializeOwned + Default + 'static
{
}

impl<T: Debug + ZeroCopySend + Serialize + DeserializeOwned + Default + 'static> Carried for T {}

/// Something built for a route's message type (its reader or its writer).
pub(super) trait ForMessage {
    /// What is built.
    type Out;
    /// Builds it for message type `T`.
    fn make<T: Carried>(self) -> Self::Out;
}

/// The one place that maps a carried service to its message type, for
/// the exporter's readers and the importer's writers alike.
pub(super) fn for_message<F: ForMessage>(topic: Topic, f: F) -> Result<F::Out, RelayError> {
    Ok(match topic {
        Topic::Brief => f.make::<TaskBrief>(),
        Topic::Status => f.make::<EpisodeStatus>(),
        Topic::Report(_) => f.make::<AgentReport>(),
        Topic::Action(_) => f.make::<ActionCommand>(),
        Topic::Estop => f.make::<OperatorStop>(),
        _ => return Err(RelayError::NotCarried(topic)),
    })
}

fn zerr(e: impl std::fmt::Display) -> RelayError {
    RelayError::Zenoh(e.to_string())
}

/// What a relay has done, for its exit line and the tests.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Stats {
    /// Samples read on the local bus and put to zenoh while the far relay
    /// heard this host.
    pub exported: u64,
    /// Samples read on the local bus while the far relay did not hear this
    /// host (before the link came up, or while it was down): zenoh drops
    /// them; the far side catches up by resync and latched queries.
    pub unheard: u64,
    /// Samples taken from zenoh and published on the local bus.
    pub imported: u64,
    /// Samples from zenoh refused: a key this relay does not import, or a
    /// payload that does not decode as the route's message.
    pub refused: u64,
    /// Sends that failed (zenoh put, local publish or wake-up).
    pub failed: u64,
    /// Queries for a latched sample this relay answered.
    pub answered: u64,
    /// Times the link came up: every export found the far relay's
    /// subscriber for its key (1 on a clean run; one more after each
    /// restored drop). A far relay that does not take one of this relay's
    /// routes (other `--robots`, or its access control) never links.
    pub linked: u64,
    /// Times the link went down after being up.
    pub unlinked: u64,
}

#[derive(Default)]
struct Counters {
    exported: AtomicU64,
    unheard: AtomicU64,
    imported: AtomicU64,
    refused: AtomicU64,
    failed: AtomicU64,
    answered: AtomicU64,
    linked: AtomicU64,
    unlinked: AtomicU64,
    /// Whether the far relay hears every export now.
    up: AtomicBool,
}

impl Counters {
    fn snapshot(&self) -> Stats {
        let l = |a: &AtomicU64| a.load(Ordering::Relaxed);
        Stats {
            exported: l(&self.exported),
            unheard: l(&self.unheard),
            imported: l(&self.imported),
            refused: l(&self.refused),
            failed: l(&self.failed),
            answered: l(&self.answered),
            linked: l(&self.linked),
            unlinked: l(&self.unlinked),
        }
    }
}

fn bump(a: &AtomicU64) {
    a.fetch_add(1, Ordering::Relaxed);
}

/// What a relay carries and how it reaches the far host.
#[derive(Clone, Debug)]
pub struct RelaySpec {
    /// The run (its domain is this host's bus).
    pub run: RunId,
    /// Which host this is.
    pub side: Side,
    /// The robots whose reports and actions cross.
    pub robots: Vec<RobotId>,
    /// The zenoh link.
    pub link: LinkConfig,
}

/// One of a relay's two threads: the exporter or the importer.
trait Half {
    /// Moves samples until `stop` is set.
    fn run(&mut self, stop: &AtomicBool, counters: &Counters);
}

impl Half for Exporter {
    fn run(&mut self, stop: &AtomicBool, counters: &Counters) {
        Exporter::run(self, stop, counters);
    }
}

impl Half for Importer {
    fn run(&mut self, stop: &AtomicBool, counters: &Counters) {
        Importer::run(self, stop, counters);
    }
}

/// A running relay; stops (and closes its zenoh session) when dropped.
pub struct Relay {
    session: zenoh::Session,
    stop: Arc<AtomicBool>,
    counters: Arc<Counters>,
    threads: Vec<std::thread::JoinHandle<()>>,
}

impl Debug for Relay {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Relay")
            .field("stats", &self.stats())
            .finish()
    }
}

/// How long a relay thread waits before it looks at its stop flag again.
const TURN: Duration = Duration::from_millis(10);
/// The longest a relay waits for the far side to see its session close.
const CLOSE_TIMEOUT: Duration = Duration::from_millis(300);
/// How often the exporter checks that the far relay still hears it.
const LINK_CHECK: Duration = Duration::from_millis(50);
/// How often the importer asks for a latched sample it has not yet had.
const ASK_EVERY: Duration = Duration::from_millis(200);

impl Relay {
    /// Opens the zenoh session, takes the local ports (importing routes take
    /// their far owner's one writer slot: a second relay, or a local owner,
    /// is refused) and starts both threads. Returns once the ports exist.
    pub fn start(spec: RelaySpec) -> Result<Relay, RelayError> {
        let routes = routes(spec.side, &spec.robots);
        let config = spec.link.zenoh_config(&spec.run, &routes)?;
        let session = zenoh::open(config).wait().map_err(zerr)?;
        let stop = Arc::new(AtomicBool::new(false));
        let counters = Arc::new(Counters::default());
        let mut threads = Vec::new();
        for (name, direction) in [
            ("relay-in", Direction::Import),
            ("relay-out", Direction::Export),
        ] {
            let mine: Vec<Route> = routes
                .iter()
                .copied()
                .filter(|r| r.direction == direction)
                .collect();
            let (ready_tx, ready_rx) = std::sync::mpsc::channel();
            let (run, side, session, flag, counters) = (
                spec.run.clone(),
                spec.side,
                session.clone(),
                stop.clone(),
                counters.clone(),
            );
            let handle = std::thread::Builder::new()
                .name(name.into())
                .spawn(move || {
                    let opened: Result<Box<dyn Half>, RelayError> = match direction {
                        Direction::Import => Importer::open(&run, &session, mine)
                            .map(|h| Box::new(h) as Box<dyn Half>),
                        Direction::Export => Exporter::open(&run, side, &session, mine, &counters)
                            .map(|h| Box::new(h) as Box<dyn Half>),
                    };
                    match opened {
                        Ok(mut half) => {
                            let _ = ready_tx.send(Ok(()));
                            half.run(&flag, &counters);
                        }
                        Err(e) => {
                            let _ = ready_tx.send(Err(e));
                        }
                    }
                })
                .map_err(|_| RelayError::Thread(name))?;
            threads.push(handle);
            let ready = ready_rx.recv().unwrap_or(Err(RelayError::Thread(name)));
            if let Err(e) = ready {
                // the other thread (if started) must not keep the slots
                stop.store(true, Ordering::Relaxed);
                return Err(e);
            }
        }
        Ok(Relay {
            session,
            stop,
            counters,
            threads,
        })
    }

    /// What the relay has done so far.
    pub fn stats(&self) -> Stats {
        self.counters.snapshot()
    }

    /// Whether the far relay hears every route this relay exports (zenoh
    /// drops what nobody subscribes to: until then, nothing crosses).
    pub fn is_linked(&self) -> bool {
        self.counters.up.load(Ordering::Relaxed)
    }

    /// Waits up to `timeout` for [`Relay::is_linked`].
    pub fn wait_linked(&self, timeout: Duration) -> bool {
        let start = Instant::now();
        while start.elapsed() < timeout {
            if self.is_linked() {
                return true;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        self.is_linked()
    }

    /// Whether both threads still run (a panicked or failed one ends it).
    pub fn is_running(&self) -> bool {
        self.threads.iter().all(|t| !t.is_finished())
    }

    /// Stops both threads, closes the session, returns the final counts.
    pub fn stop(mut self) -> Stats {
        self.shut();
        self.stats()
    }

    fn shut(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
        // a far side already gone leaves nobody to finish the close with:
        // give it a moment, then leave (the process's exit ends the rest)
        let (tx, rx) = std::sync::mpsc::channel();
        let session = self.session.clone();
        let closer = std::thread::Builder::new()
            .name("relay-close".into())
            .spawn(move || {
                let _ = tx.send(session.close().wait());
            });
        match (closer, rx.recv_timeout(CLOSE_TIMEOUT)) {
            (Ok(_), Ok(Ok(()))) => {}
            (Ok(_), Ok(Err(e))) => tracing::debug!("closing the zenoh session: {e}"),
            _ => tracing::debug!("the zenoh session did not close within {CLOSE_TIMEOUT:?}"),
        }
    }
}

impl Drop for Relay {
    fn drop(&mut self) {
        if !self.threads.is_empty() {
            self.shut();
        }
    }
}
