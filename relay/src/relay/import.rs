//! Zenoh to the local bus: decode, publish in the far owner's slot, wake.

use super::{ASK_EVERY, Carried, Counters, ForMessage, RelayError, TURN, bump, for_message, zerr};
use crate::routes::{Route, key};
use iceoryx2::prelude::{ZeroCopySend, ipc};
use serde::de::DeserializeOwned;

/// How often the history of a latched import is handed to late local
/// readers (what a repeating writer, the sim, does by sending again).
const SERVE_EVERY: Duration = Duration::from_millis(20);
use shared_types::bus::{Bus, BusError, RunId, Topic, Tx, Waker};
use std::collections::HashMap;
use std::fmt::Debug;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};
use zenoh::Wait;
use zenoh::sample::Locality;

/// One imported route's local writer.
trait Publish {
    fn publish(&mut self, bytes: &[u8]) -> Result<(), PublishError>;
    fn serve_late_joiners(&self);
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

    fn serve_late_joiners(&self) {
        if let Err(e) = self.tx.serve_late_joiners() {
            tracing::debug!("{e}");
        }
    }
}

/// Opens a route's local writer for its message type.
struct OpenTx<'a>(&'a Bus<ipc::Service>, Topic);

impl ForMessage for OpenTx<'_> {
    type Out = Result<Box<dyn Publish>, BusError>;
    fn make<T: Carried>(self) -> Self::Out {
        // Like an agent's own reports: never wait for a reader. A reader
        // whose buffer is full (64 reports or actions unread: a dead or
        // frozen process) misses samples as it would on one host, and a
        // dead one cannot hold this thread (and every other route) forever.
        Ok(Box::new(TypedTx {
            tx: self.0.publisher_nonblocking::<T>(self.1)?,
        }))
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

pub(super) struct Importer {
    _bus: Bus<ipc::Service>,
    run: RunId,
    session: zenoh::Session,
    imports: Vec<Import>,
    by_key: HashMap<String, usize>,
    wakers: Vec<Waker<ipc::Service>>,
    _subscribers: Vec<zenoh::pubsub::Subscriber<()>>,
    samples: std::sync::mpsc::Receiver<(usize, zenoh::sample::Sample)>,
    pending: Vec<(usize, Replies)>,
    /// The link-up count last seen (see [`super::Stats::linked`]).
    linked_seen: u64,
}

impl Importer {
    pub(super) fn open(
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
                tx: for_message(route.topic, OpenTx(&bus, route.topic))??,
                wake,
                asked: route.latched().then_some(None),
            });
        }
        // One subscriber per import key (so the far relay's exports match
        // exactly what this relay takes, and a route the far side does not
        // carry leaves the link unlinked), all feeding one channel.
        let (tx, rx) = std::sync::mpsc::sync_channel::<(usize, zenoh::sample::Sample)>(4096);
        let mut subscribers = Vec::new();
        for (i, imp) in imports.iter().enumerate() {
            let tx = tx.clone();
            let sub = session
                .declare_subscriber(key(run, imp.route.topic))
                .allowed_origin(Locality::Remote)
                // a full channel holds zenoh's receive task: backpressure,
                // not loss (the far relay's put blocks)
                .callback(move |sample| {
                    let _ = tx.send((i, sample));
                })
                .wait()
                .map_err(zerr)?;
            subscribers.push(sub);
        }
        Ok(Importer {
            _bus: bus,
            run: run.clone(),
            session: session.clone(),
            imports,
            by_key,
            wakers,
            _subscribers: subscribers,
            samples: rx,
            pending: Vec::new(),
            linked_seen: 0,
        })
    }

    pub(super) fn run(&mut self, stop: &AtomicBool, counters: &Counters) {
        let mut served = Instant::now();
        while !stop.load(Ordering::Relaxed) {
            // After the link came back, ask again for every latched sample:
            // one published during the outage (an operator stop engaged,
            // a brief) would otherwise never arrive.
            let linked = counters.linked.load(Ordering::Relaxed);
            if linked != self.linked_seen {
                // (the first link needs nothing: unanswered asks still run)
                let relink = self.linked_seen > 0;
                self.linked_seen = linked;
                if relink {
                    for imp in self.imports.iter_mut().filter(|i| i.route.latched()) {
                        imp.asked = Some(None);
                    }
                }
            }
            self.ask_latched();
            // a local reader that joins after the one sample still gets it
            if served.elapsed() >= SERVE_EVERY {
                served = Instant::now();
                for imp in self
                    .imports
                    .iter()
                    .filter(|i| i.route.latched() && i.asked.is_none())
                {
                    imp.tx.serve_late_joiners();
                }
            }
            match self.samples.recv_timeout(TURN) {
                Ok((i, sample)) => {
                    self.take_sample(i, &sample, counters);
                    // everything already queued, before waiting again
                    while let Ok((i, s)) = self.samples.try_recv() {
                        self.take_sample(i, &s, counters);
                    }
                }
                Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
                Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                    tracing::warn!("zenoh subscribers closed");
                    return;
                }
            }
            self.take_replies(counters);
        }
    }

    fn take_sample(&mut self, i: usize, sample: &zenoh::sample::Sample, counters: &Counters) {
        // the subscriber's key is exact; a sample on another key is not ours
        let k = sample.key_expr().as_str();
        let i = (self.by_key.get(k) == Some(&i)).then_some(i);
        self.take(i, k, &sample.payload().to_bytes(), false, counters);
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
                Ok(replies) => {
                    tracing::trace!("asked for the latched `{}`", imp.route.topic.def().name);
                    self.pending.push((i, replies))
                }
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
                    Ok(Some(reply)) => match reply.result() {
                        Ok(sample) => got.push((
                            *i,
                            sample.key_expr().as_str().to_string(),
                            sample.payload().to_bytes().into_owned(),
                        )),
                        Err(e) => {
                            tracing::debug!("a latched query was answered with an error: {e:?}")
                        }
                    },
                    Ok(None) => break,
                    Err(_) => {
                        tracing::trace!("a latched query ended");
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
