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

use crate::link::{LinkConfig, LinkConfigError};
use crate::routes::{Direction, Route, Side, key, routes};
use serde::Serialize;
use serde::de::DeserializeOwned;
use shared_types::bus::{Bus, BusError, RunId, Rx, Topic, Tx, WaitPoint, Waker};
use shared_types::ids::RobotId;
use shared_types::{ActionCommand, AgentReport, EpisodeStatus, OperatorStop, TaskBrief};
use std::collections::HashMap;
use std::fmt::Debug;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use zenoh::Wait;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::sample::Locality;

use iceoryx2::prelude::{ZeroCopySend, ipc};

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
}

fn zerr(e: impl std::fmt::Display) -> RelayError {
    RelayError::Zenoh(e.to_string())
}

/// What a relay has done, for its exit line and the tests.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize)]
pub struct Stats {
    /// Samples read on the local bus and put to zenoh.
    pub exported: u64,
    /// Samples taken from zenoh and published on the local bus.
    pub imported: u64,
    /// Samples from zenoh refused: a key this relay does not import, or a
    /// payload that does not decode as the route's message.
    pub refused: u64,
    /// Sends that failed (zenoh put, local publish or wake-up).
    pub failed: u64,
    /// Queries for a latched sample this relay answered.
    pub answered: u64,
}

#[derive(Default)]
struct Counters {
    exported: AtomicU64,
    imported: AtomicU64,
    refused: AtomicU64,
    failed: AtomicU64,
    answered: AtomicU64,
}

impl Counters {
    fn snapshot(&self) -> Stats {
        let l = |a: &AtomicU64| a.load(Ordering::Relaxed);
        Stats {
            exported: l(&self.exported),
            imported: l(&self.imported),
            refused: l(&self.refused),
            failed: l(&self.failed),
            answered: l(&self.answered),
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

/// A running relay; stops (and closes its zenoh session) when dropped.
pub struct Relay {
    session: zenoh::Session,
    stop: Arc<AtomicBool>,
    counters: Arc<Counters>,
    threads: Vec<std::thread::JoinHandle<Result<(), RelayError>>>,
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
                    let ready = |r: Result<(), RelayError>| {
                        let failed = r.is_err();
                        let _ = ready_tx.send(r);
                        failed
                    };
                    match direction {
                        Direction::Import => match Importer::open(&run, &session, mine) {
                            Ok(mut imp) => {
                                ready(Ok(()));
                                imp.run(&flag, &counters);
                                Ok(())
                            }
                            Err(e) => {
                                ready(Err(e));
                                Err(RelayError::Thread(name))
                            }
                        },
                        Direction::Export => {
                            match Exporter::open(&run, side, &session, mine, &counters) {
                                Ok(mut exp) => {
                                    ready(Ok(()));
                                    exp.run(&flag, &counters);
                                    Ok(())
                                }
                                Err(e) => {
                                    ready(Err(e));
                                    Err(RelayError::Thread(name))
                                }
                            }
                        }
                    }
                })
                .map_err(|_| RelayError::Thread(name))?;
            threads.push(handle);
            match ready_rx.recv() {
                Ok(Ok(())) => {}
                Ok(Err(e)) => {
                    stop.store(true, Ordering::Relaxed);
                    return Err(e);
                }
                Err(_) => return Err(RelayError::Thread(name)),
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
        if let Err(e) = self.session.close().wait() {
            tracing::debug!("closing the zenoh session: {e}");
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

/// One exported route's local reader: drains in place, encodes into one
/// reused buffer.
trait Drain {
    fn drain(&mut self, out: &mut dyn FnMut(&[u8])) -> Result<usize, BusError>;
}

struct TypedRx<T: Debug + ZeroCopySend + 'static> {
    rx: Rx<ipc::Service, T>,
    buf: Vec<u8>,
}

impl<T: Debug + ZeroCopySend + Serialize + 'static> Drain for TypedRx<T> {
    fn drain(&mut self, out: &mut dyn FnMut(&[u8])) -> Result<usize, BusError> {
        let buf = &mut self.buf;
        self.rx.drain(|m| {
            buf.clear();
            match postcard::to_extend(m, std::mem::take(buf)) {
                Ok(b) => {
                    *buf = b;
                    out(buf);
                }
                Err(e) => tracing::error!("cannot encode a sample for zenoh: {e}"),
            }
        })
    }
}

fn open_rx(bus: &Bus<ipc::Service>, topic: Topic) -> Result<Box<dyn Drain>, BusError> {
    fn typed<T: Debug + ZeroCopySend + Serialize + Default + 'static>(
        bus: &Bus<ipc::Service>,
        topic: Topic,
    ) -> Result<Box<dyn Drain>, BusError> {
        Ok(Box::new(TypedRx {
            rx: bus.subscriber::<T>(topic)?,
            buf: Vec::with_capacity(shared_types::MAX_MESSAGE_BYTES),
        }))
    }
    match topic {
        Topic::Brief => typed::<TaskBrief>(bus, topic),
        Topic::Status => typed::<EpisodeStatus>(bus, topic),
        Topic::Report(_) => typed::<AgentReport>(bus, topic),
        Topic::Action(_) => typed::<ActionCommand>(bus, topic),
        _ => typed::<OperatorStop>(bus, topic),
    }
}

struct Export {
    route: Route,
    rx: Box<dyn Drain>,
    publisher: zenoh::pubsub::Publisher<'static>,
    /// The last sample of a latched route, for the far side's late joiners.
    latest: Option<Arc<Mutex<Vec<u8>>>>,
}

struct Exporter {
    _bus: Bus<ipc::Service>,
    exports: Vec<Export>,
    waits: Vec<WaitPoint<ipc::Service>>,
    _queryables: Vec<zenoh::query::Queryable<()>>,
}

impl Exporter {
    fn open(
        run: &RunId,
        side: Side,
        session: &zenoh::Session,
        routes: Vec<Route>,
        counters: &Arc<Counters>,
    ) -> Result<Exporter, RelayError> {
        let bus = Bus::<ipc::Service>::join(run, "relay-out")?;
        let mut exports = Vec::new();
        let mut queryables = Vec::new();
        for route in routes {
            let k = key(run, route.topic);
            let publisher = session
                .declare_publisher(k.clone())
                // nothing is lost: a slow far side holds this thread up,
                // never a control loop (agents publish without blocking)
                .congestion_control(CongestionControl::Block)
                .priority(Priority::InteractiveHigh)
                .express(true)
                .allowed_destination(Locality::Remote)
                .wait()
                .map_err(zerr)?;
            let latest = route.latched().then(|| Arc::new(Mutex::new(Vec::new())));
            if let Some(store) = &latest {
                let (store, counters) = (store.clone(), counters.clone());
                let q = session
                    .declare_queryable(k)
                    .allowed_origin(Locality::Remote)
                    .callback(move |query| {
                        let bytes = match store.lock() {
                            Ok(b) if !b.is_empty() => b.clone(),
                            _ => return,
                        };
                        let k = query.key_expr().clone();
                        match query.reply(k, bytes).wait() {
                            Ok(()) => bump(&counters.answered),
                            Err(e) => {
                                tracing::warn!("cannot answer a query: {e}");
                                bump(&counters.failed);
                            }
                        }
                    })
                    .wait()
                    .map_err(zerr)?;
                queryables.push(q);
            }
            exports.push(Export {
                route,
                rx: open_rx(&bus, route.topic)?,
                publisher,
                latest,
            });
        }
        // The wake-ups the far readers would have waited on: here the relay
        // stands in for them (the coordinator on a robot host, each robot's
        // agent on the planner host).
        let waits = match side {
            Side::Robots => vec![bus.wait_point(Topic::WakeCoordinator)?],
            Side::Planner => exports
                .iter()
                .filter_map(|e| match e.route.topic {
                    Topic::Action(r) => Some(r),
                    _ => None,
                })
                .map(|r| bus.wait_point(Topic::WakeRobot(r)))
                .collect::<Result<_, _>>()?,
        };
        Ok(Exporter {
            _bus: bus,
            exports,
            waits,
            _queryables: queryables,
        })
    }

    fn run(&mut self, stop: &AtomicBool, counters: &Counters) {
        let mut fds: Vec<libc::pollfd> = self
            .waits
            .iter()
            .map(|w| shared_types::rt::readable(w.raw_fd()))
            .collect();
        while !stop.load(Ordering::Relaxed) {
            if let Err(e) = shared_types::rt::poll_readable(&mut fds, TURN) {
                tracing::warn!("relay wait failed: {e}");
                std::thread::sleep(TURN);
            }
            for w in &self.waits {
                let _ = w.try_consume();
            }
            for ex in &mut self.exports {
                let publisher = &ex.publisher;
                let latest = &ex.latest;
                let drained = ex.rx.drain(&mut |bytes| {
                    if let Some(store) = latest
                        && let Ok(mut s) = store.lock()
                    {
                        s.clear();
                        s.extend_from_slice(bytes);
                    }
                    match publisher.put(bytes).wait() {
                        Ok(()) => bump(&counters.exported),
                        Err(e) => {
                            tracing::warn!("zenoh put failed: {e}");
                            bump(&counters.failed);
                        }
                    }
                });
                if let Err(e) = drained {
                    tracing::warn!("{e}");
                    bump(&counters.failed);
                }
            }
        }
    }
}

/// One imported route's local writer.
trait Publish {
    fn publish(&mut self, bytes: &[u8]) -> Result<(), PublishError>;
}

enum PublishError {
    Decode(String),
    Bus(BusError),
}

struct TypedTx<T: Debug + ZeroCopySend + 'static> {
    tx: Tx<ipc::Service, T>,
}

impl<T: Debug + ZeroCopySend + DeserializeOwned + Default + 'static> Publish for TypedTx<T> {
    fn publish(&mut self, bytes: &[u8]) -> Result<(), PublishError> {
        let msg: T =
            postcard::from_bytes(bytes).map_err(|e| PublishError::Decode(e.to_string()))?;
        // the owner's header (and sequence number) as it stamped it
        self.tx
            .publish(|slot, _| *slot = msg)
            .map(|_| ())
            .map_err(PublishError::Bus)
    }
}

fn open_tx(bus: &Bus<ipc::Service>, topic: Topic) -> Result<Box<dyn Publish>, BusError> {
    fn typed<T: Debug + ZeroCopySend + DeserializeOwned + Default + 'static>(
        bus: &Bus<ipc::Service>,
        topic: Topic,
    ) -> Result<Box<dyn Publish>, BusError> {
        Ok(Box::new(TypedTx {
            tx: bus.publisher::<T>(topic)?,
        }))
    }
    match topic {
        Topic::Brief => typed::<TaskBrief>(bus, topic),
        Topic::Status => typed::<EpisodeStatus>(bus, topic),
        Topic::Report(_) => typed::<AgentReport>(bus, topic),
        Topic::Action(_) => typed::<ActionCommand>(bus, topic),
        _ => typed::<OperatorStop>(bus, topic),
    }
}

struct Import {
    route: Route,
    tx: Box<dyn Publish>,
    wake: Option<usize>,
    /// A latched route that has had no sample yet: when it was last asked.
    asked: Option<Option<Instant>>,
}

type Replies = zenoh::handlers::FifoChannelHandler<zenoh::query::Reply>;

struct Importer {
    _bus: Bus<ipc::Service>,
    run: RunId,
    session: zenoh::Session,
    imports: Vec<Import>,
    by_key: HashMap<String, usize>,
    wakers: Vec<Waker<ipc::Service>>,
    subscriber:
        zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    pending: Vec<(usize, Replies)>,
}

impl Importer {
    fn open(
        run: &RunId,
        session: &zenoh::Session,
        routes: Vec<Route>,
    ) -> Result<Importer, RelayError> {
        let bus = Bus::<ipc::Service>::join(run, "relay-in")?;
        let mut imports = Vec::new();
        let mut by_key = HashMap::new();
        let mut wakers: Vec<Waker<ipc::Service>> = Vec::new();
        let mut wake_topics: Vec<Topic> = Vec::new();
        for route in routes {
            let wake = match route.wake() {
                Some(t) => match wake_topics.iter().position(|w| *w == t) {
                    Some(i) => Some(i),
                    None => {
                        wakers.push(bus.waker(t)?);
                        wake_topics.push(t);
                        Some(wakers.len() - 1)
                    }
                },
                None => None,
            };
            by_key.insert(key(run, route.topic), imports.len());
            imports.push(Import {
                route,
                tx: open_tx(&bus, route.topic)?,
                wake,
                asked: route.latched().then_some(None),
            });
        }
        let subscriber = session
            .declare_subscriber(crate::routes::run_keys(run))
            .allowed_origin(Locality::Remote)
            .with(zenoh::handlers::FifoChannel::new(4096))
            .wait()
            .map_err(zerr)?;
        Ok(Importer {
            _bus: bus,
            run: run.clone(),
            session: session.clone(),
            imports,
            by_key,
            wakers,
            subscriber,
            pending: Vec::new(),
        })
    }

    fn run(&mut self, stop: &AtomicBool, counters: &Counters) {
        while !stop.load(Ordering::Relaxed) {
            self.ask_latched();
            let wait = if self.pending.is_empty() {
                TURN
            } else {
                Duration::from_millis(1)
            };
            match self.subscriber.recv_timeout(wait) {
                Ok(Some(sample)) => {
                    let i = self.by_key.get(sample.key_expr().as_str()).copied();
                    self.take(
                        i,
                        sample.key_expr().as_str(),
                        &sample.payload().to_bytes(),
                        false,
                        counters,
                    );
                    // everything already queued, before waiting again
                    while let Ok(Some(s)) = self.subscriber.try_recv() {
                        let i = self.by_key.get(s.key_expr().as_str()).copied();
                        self.take(
                            i,
                            s.key_expr().as_str(),
                            &s.payload().to_bytes(),
                            false,
                            counters,
                        );
                    }
                }
                Ok(None) => {}
                Err(e) => {
                    tracing::warn!("zenoh subscriber closed: {e}");
                    return;
                }
            }
            self.take_replies(counters);
        }
    }

    /// Asks the far relay for each latched sample not yet had.
    fn ask_latched(&mut self) {
        for (i, imp) in self.imports.iter_mut().enumerate() {
            let Some(asked) = &mut imp.asked else {
                continue;
            };
            if asked.is_some_and(|t| t.elapsed() < ASK_EVERY) {
                continue;
            }
            *asked = Some(Instant::now());
            match self
                .session
                .get(key(&self.run, imp.route.topic))
                .allowed_destination(Locality::Remote)
                .timeout(ASK_EVERY)
                .wait()
            {
                Ok(replies) => self.pending.push((i, replies)),
                Err(e) => tracing::debug!("asking for a latched sample: {e}"),
            }
        }
    }

    fn take_replies(&mut self, counters: &Counters) {
        let mut done = Vec::new();
        let mut got = Vec::new();
        for (n, (i, replies)) in self.pending.iter().enumerate() {
            loop {
                match replies.try_recv() {
                    Ok(Some(reply)) => {
                        if let Ok(sample) = reply.result() {
                            got.push((
                                *i,
                                sample.key_expr().as_str().to_string(),
                                sample.payload().to_bytes().into_owned(),
                            ));
                        }
                    }
                    Ok(None) => break,
                    Err(_) => {
                        done.push(n);
                        break;
                    }
                }
            }
        }
        for n in done.into_iter().rev() {
            self.pending.remove(n);
        }
        for (i, k, bytes) in got {
            self.take(Some(i), &k, &bytes, true, counters);
        }
    }

    /// Publishes one sample from zenoh on the local bus (refused if its key
    /// is not an import of this relay or its payload does not decode).
    fn take(&mut self, i: Option<usize>, k: &str, bytes: &[u8], reply: bool, counters: &Counters) {
        let Some(i) = i else {
            bump(&counters.refused);
            tracing::warn!("refused a sample on `{k}`: not a service this relay imports");
            return;
        };
        let imp = &mut self.imports[i];
        match (&imp.asked, reply) {
            // a late answer after a live sample: the live one is newer
            (None, true) => return,
            (Some(_), false) => imp.asked = None,
            (Some(_), true) => {
                imp.asked = None;
                self.pending.retain(|(j, _)| *j != i);
            }
            (None, false) => {}
        }
        match imp.tx.publish(bytes) {
            Ok(()) => {
                bump(&counters.imported);
                if let Some(w) = imp.wake
                    && self.wakers[w].wake().is_err()
                {
                    bump(&counters.failed);
                }
            }
            Err(PublishError::Decode(e)) => {
                bump(&counters.refused);
                tracing::warn!("refused a sample on `{k}`: {e}");
            }
            Err(PublishError::Bus(e)) => {
                bump(&counters.failed);
                tracing::warn!("{e}");
            }
        }
    }
}
