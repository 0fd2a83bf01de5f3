//! Local bus to zenoh: wait on the wake-ups, drain in place, put as postcard.

use super::{Carried, Counters, ForMessage, LINK_CHECK, RelayError, TURN, bump, for_message, zerr};
use crate::routes::{Route, Side, key};
use iceoryx2::prelude::{ZeroCopySend, ipc};
use serde::Serialize;
use shared_types::bus::{Bus, BusError, RunId, Rx, Topic, WaitPoint};
use std::fmt::Debug;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;
use zenoh::Wait;
use zenoh::qos::{CongestionControl, Priority};
use zenoh::sample::Locality;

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

/// Opens a route's local reader for its message type.
struct OpenRx<'a>(&'a Bus<ipc::Service>, Topic);

impl ForMessage for OpenRx<'_> {
    type Out = Result<Box<dyn Drain>, BusError>;
    fn make<T: Carried>(self) -> Self::Out {
        Ok(Box::new(TypedRx {
            rx: self.0.subscriber::<T>(self.1)?,
            buf: Vec::with_capacity(shared_types::MAX_MESSAGE_BYTES),
        }))
    }
}

struct Export {
    route: Route,
    rx: Box<dyn Drain>,
    publisher: zenoh::pubsub::Publisher<'static>,
    /// The last sample of a latched route, for the far side's late joiners.
    latest: Option<Arc<Mutex<Vec<u8>>>>,
}

pub(super) struct Exporter {
    _bus: Bus<ipc::Service>,
    exports: Vec<Export>,
    waits: Vec<WaitPoint<ipc::Service>>,
    _queryables: Vec<zenoh::query::Queryable<()>>,
}

impl Exporter {
    pub(super) fn open(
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
                            _ => {
                                tracing::debug!(
                                    "asked for `{}` before its first sample",
                                    query.key_expr()
                                );
                                return;
                            }
                        };
                        let k = query.key_expr().clone();
                        tracing::trace!("answering a query for `{k}`");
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
                rx: for_message(route.topic, OpenRx(&bus, route.topic))??,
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

    pub(super) fn run(&mut self, stop: &AtomicBool, counters: &Counters) {
        let mut fds: Vec<libc::pollfd> = self
            .waits
            .iter()
            .map(|w| shared_types::rt::readable(w.raw_fd()))
            .collect();
        let mut checked = Instant::now() - LINK_CHECK;
        while !stop.load(Ordering::Relaxed) {
            if checked.elapsed() >= LINK_CHECK {
                checked = Instant::now();
                self.check_link(counters);
            }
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
                    let heard = counters.up.load(Ordering::Relaxed);
                    match publisher.put(bytes).wait() {
                        Ok(()) if heard => bump(&counters.exported),
                        Ok(()) => bump(&counters.unheard),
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

impl Exporter {
    /// Notes the link going up (every export has the far subscriber) or
    /// down, and says so in the log.
    fn check_link(&self, counters: &Counters) {
        let up = self.exports.iter().all(|e| {
            e.publisher
                .matching_status()
                .wait()
                .is_ok_and(|m| m.matching())
        });
        let was = counters.up.swap(up, Ordering::Relaxed);
        if up && !was {
            bump(&counters.linked);
            tracing::info!("linked: the far relay hears every route");
        } else if was && !up {
            bump(&counters.unlinked);
            tracing::warn!("link lost: the far relay no longer hears this host");
        }
    }
}
