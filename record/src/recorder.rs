//! The recorder: one more subscriber of every sample service of a run (the
//! `Observer` role of the service table), and a writer thread that owns
//! the MCAP file.
//!
//! Nothing here can hold up a publisher or a control loop: the recorder's
//! subscribers are plain readers (a service that keeps up with its slowest
//! reader publishes without waiting on it: every publisher of the run
//! discards for a full reader, `bus/mod.rs`), the tap copies each sample
//! into a bounded queue and drops (and counts) when the writer is behind,
//! and the writer alone touches the disk. What the bus overwrote before
//! the tap read it shows as a gap in the publisher's sequence numbers and
//! is counted too. Both counts go into the file's metadata and the stats.

use crate::channels::{ENCODING, SCHEMA_ENCODING, bus_topics, topic_of};
use crate::handoff::Item;
pub use crate::handoff::{ChannelCounts, FLUSH_EVERY, RecordStats, STATS_METADATA};
use crate::schema::WireSchemas;
use crate::tap::{Port, TapEnd, run_tap};
use iceoryx2::prelude::*;
use shared_types::bus::{Bus, BusError, RunId, Topic};
use shared_types::monotonic_ns;
use std::collections::{BTreeMap, HashMap};
use std::io::BufWriter;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{SyncSender, sync_channel};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::Duration;

/// Samples waiting for the writer before the tap drops.
pub const QUEUE_SLOTS: usize = 8192;

/// The MCAP metadata record that holds the run's provenance.
pub const RUN_METADATA: &str = "elhplan.run";

/// Channel of the reasoner exchanges (one JSON object per exchange, the
/// `exchanges.jsonl` line).
pub const EXCHANGES_TOPIC: &str = "/elhplan/reasoner/exchanges";

/// Channel of the planner's events (dispatches with the robot's chain and
/// intention and when it was on the bus, reasoner calls asked and why,
/// cancels, the verdicts validation reached without a call, robots lost and
/// rejoined).
pub const PLANNER_TOPIC: &str = "/elhplan/planner/events";

/// Why a recording could not start or was cut short.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The file could not be created or written.
    #[error("recording to {path}: {reason}")]
    File {
        /// The recording's path.
        path: String,
        /// What failed.
        reason: String,
    },
    /// The run's services could not be read.
    #[error("recording: {0}")]
    Bus(#[from] BusError),
    /// The wire description did not give schemas.
    #[error("recording: {0}")]
    Schema(#[from] crate::schema::SchemaError),
}

/// What to record and where.
#[derive(Clone, Debug)]
pub struct RecordOptions {
    /// The MCAP file (created or truncated, mode 0600).
    pub path: PathBuf,
    /// Robots of the run (one set of per-robot channels each).
    pub robots: usize,
    /// The run's provenance (commit, task, seed, planner, served model).
    pub provenance: BTreeMap<String, String>,
    /// While set, the writer writes nothing (a stalled disk, for fault
    /// drills and tests): the tap keeps reading and drops what does not fit.
    pub writer_paused: Option<Arc<AtomicBool>>,
    /// Chunks compressed with zstd (the default; off for a reader that
    /// cannot decompress).
    pub compression: bool,
    /// The recorder's threads yield to everything else (nice 19,
    /// [`shared_types::rt::enter_background`]): for realtime runs, where a
    /// recorder's CPU could cost the robots time. Off in lockstep, where
    /// the robots wait on the tick barrier whatever the recorder does, and
    /// a starved recorder would only drop samples a replay needs.
    pub background: bool,
}

/// Set to `none` for uncompressed chunks in every recorder of a process
/// (a reader without zstd; the cost comparison of bench/RESULTS.md).
pub const COMPRESSION_ENV: &str = "ELHPLAN_RECORD_COMPRESSION";

/// The recorder's threads yield to everything else on the host
/// ([`shared_types::rt::enter_background`]) when `on`: under contention the
/// robots' loops and the planner get a core first (what the recorder's work
/// still costs them is measured in bench/RESULTS.md, round 14).
fn background(which: &str, on: bool) {
    if !on {
        return;
    }
    if let Err(e) = shared_types::rt::enter_background() {
        tracing::debug!("recorder {which} thread keeps its priority: {e}");
    }
}

impl RecordOptions {
    /// A recording of `robots` robots to `path`, never paused, compressed
    /// unless [`COMPRESSION_ENV`] says `none`.
    pub fn new(path: PathBuf, robots: usize, provenance: BTreeMap<String, String>) -> Self {
        let compression = std::env::var(COMPRESSION_ENV).map_or(true, |v| v != "none");
        RecordOptions {
            path,
            robots,
            provenance,
            writer_paused: None,
            compression,
            background: false,
        }
    }

    /// The same, its threads yielding to the host's other work when
    /// `realtime` (see [`RecordOptions::background`]).
    pub fn in_background(mut self, realtime: bool) -> Self {
        self.background = realtime;
        self
    }
}

/// zstd's fastest level: a 4-robot realtime recording shrinks about 5x at a
/// few per cent of a core (bench/RESULTS.md, round 14); higher levels buy
/// little on these small JSON messages.
const ZSTD_LEVEL: u32 = 1;

/// A cheap, cloneable handle that puts JSON events (reasoner exchanges) on
/// their channel without ever waiting: a full queue drops and counts.
#[derive(Clone)]
pub struct EventTap {
    tx: Arc<Mutex<Option<SyncSender<Item>>>>,
    chan: u16,
    dropped: Arc<AtomicU64>,
}

impl std::fmt::Debug for EventTap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("EventTap")
            .field("chan", &self.chan)
            .finish()
    }
}

impl EventTap {
    /// Records one event (a JSON object's text), stamped now.
    pub fn send(&self, json: String) {
        let tx = self.tx.lock().unwrap_or_else(|p| p.into_inner()).clone();
        let Some(tx) = tx else {
            self.dropped.fetch_add(1, Ordering::Relaxed);
            return;
        };
        let item = Item::Event {
            chan: self.chan,
            log_time: monotonic_ns(),
            json,
        };
        if tx.try_send(item).is_err() {
            self.dropped.fetch_add(1, Ordering::Relaxed);
        }
    }
}

/// A recording in progress: [`Recording::finish`] ends it.
pub struct Recording {
    stop: Arc<AtomicBool>,
    tap: Option<JoinHandle<TapEnd>>,
    writer: Option<JoinHandle<RecordStats>>,
    tx: Arc<Mutex<Option<SyncSender<Item>>>>,
    events: EventTap,
    planner: EventTap,
}

impl std::fmt::Debug for Recording {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Recording").finish_non_exhaustive()
    }
}

impl Recording {
    /// Joins `run` as a recorder and starts writing `opts.path`. Start it
    /// before the run's providers publish, or the first samples are not
    /// in the file (the latched brief and status are, from their history).
    pub fn start<S: Service + 'static>(
        run: &RunId,
        opts: &RecordOptions,
    ) -> Result<Recording, RecordError> {
        let schemas = WireSchemas::of_this_build()?;
        let file_err = |reason: String| RecordError::File {
            path: opts.path.display().to_string(),
            reason,
        };
        let file = shared_types::outfile::create_private(&opts.path, false)
            .map_err(|e| file_err(e.to_string()))?;
        let mut w = mcap::WriteOptions::new()
            .compression(opts.compression.then_some(mcap::Compression::Zstd))
            .compression_level(ZSTD_LEVEL)
            // on the writer thread itself: no pool of compressor threads
            // beside the robots' control loops
            .compression_threads(0)
            .profile("elhplan")
            .library(concat!("elhplan-record ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))
            .map_err(|e| file_err(e.to_string()))?;
        let topics = bus_topics(opts.robots);
        let mut names = Vec::new();
        let mut schema_ids = HashMap::new();
        for (topic, message) in &topics {
            let sid = match schema_ids.get(message) {
                Some(id) => *id,
                None => {
                    let schema = schemas
                        .message(message)
                        .ok_or_else(|| file_err(format!("no schema for {message}")))?;
                    let text = serde_json::to_vec(schema).map_err(|e| file_err(e.to_string()))?;
                    let id = w
                        .add_schema(&format!("elhplan.{message}"), SCHEMA_ENCODING, &text)
                        .map_err(|e| file_err(e.to_string()))?;
                    schema_ids.insert(*message, id);
                    id
                }
            };
            let name = topic_of(*topic);
            let meta = BTreeMap::from([
                ("service".to_string(), topic.service_name(run)),
                ("message".to_string(), (*message).to_string()),
                ("per_robot".to_string(), topic.robot().is_some().to_string()),
            ]);
            let chan = w
                .add_channel(sid, &name, ENCODING, &meta)
                .map_err(|e| file_err(e.to_string()))?;
            names.push((chan, name));
        }
        let mut event_channel = |schema: &str, topic: &str, doc: serde_json::Value| {
            let text = serde_json::to_vec(&doc).map_err(|e| file_err(e.to_string()))?;
            let sid = w
                .add_schema(schema, SCHEMA_ENCODING, &text)
                .map_err(|e| file_err(e.to_string()))?;
            let chan = w
                .add_channel(sid, topic, ENCODING, &BTreeMap::new())
                .map_err(|e| file_err(e.to_string()))?;
            names.push((chan, topic.to_string()));
            Ok::<u16, RecordError>(chan)
        };
        let echan = event_channel(
            "elhplan.Exchange",
            EXCHANGES_TOPIC,
            serde_json::json!({
                "$schema": crate::schema::DIALECT,
                "title": "reasoner exchange",
                "type": "object",
                "required": ["seq", "stage", "outcome"],
            }),
        )?;
        let pchan = event_channel(
            "elhplan.PlannerEvent",
            PLANNER_TOPIC,
            serde_json::json!({
                "$schema": crate::schema::DIALECT,
                "title": "planner event",
                "type": "object",
                "required": ["event", "tick"],
                "properties": {
                    "event": {"enum": ["dispatch", "published", "ask", "cancel", "verdict", "lost", "rejoined"]},
                    "tick": {"type": "integer", "minimum": 0},
                },
            }),
        )?;
        let scene = crate::writer::SceneChannels::add(&mut w, opts.robots, &mut names)
            .map_err(|e| file_err(e.to_string()))?;
        let mut provenance = opts.provenance.clone();
        provenance.insert("run_id".into(), run.to_string());
        provenance.insert("robots".into(), opts.robots.to_string());
        provenance.insert(
            "clock".into(),
            "CLOCK_MONOTONIC ns (log and publish time)".into(),
        );
        w.write_metadata(&mcap::records::Metadata {
            name: RUN_METADATA.into(),
            metadata: provenance,
        })
        .map_err(|e| file_err(e.to_string()))?;
        // schemas, channels and provenance on disk before any sample, so a
        // file cut off at any later point still says what it holds
        w.flush().map_err(|e| file_err(e.to_string()))?;

        // the bus side first: a run nobody can join fails before the file
        // fills (iceoryx2 nodes stay on the thread that made them)
        let (tx, rx) = sync_channel(QUEUE_SLOTS);
        let stop = Arc::new(AtomicBool::new(false));
        let (opened_tx, opened_rx) = sync_channel::<Result<(), BusError>>(1);
        let in_background = opts.background;
        let tap = {
            let stop = Arc::clone(&stop);
            let tx = tx.clone();
            let run = run.clone();
            let plan: Vec<(Topic, u16)> = topics
                .iter()
                .zip(&names)
                .map(|((t, _), (c, _))| (*t, *c))
                .collect();
            std::thread::Builder::new()
                .name("record-tap".into())
                .spawn(move || {
                    background("tap", in_background);
                    let opened = Bus::<S>::join(&run, "recorder").and_then(|bus| {
                        let ports = plan
                            .iter()
                            .map(|(t, c)| Port::open(&bus, *t, *c))
                            .collect::<Result<Vec<_>, _>>()?;
                        Ok((bus, ports))
                    });
                    match opened {
                        Ok((bus, ports)) => {
                            let _ = opened_tx.send(Ok(()));
                            run_tap(bus, ports, &tx, &stop)
                        }
                        Err(e) => {
                            let _ = opened_tx.send(Err(e));
                            (Vec::new(), 0.0)
                        }
                    }
                })
                .map_err(|e| file_err(e.to_string()))?
        };
        match opened_rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => {
                let _ = tap.join();
                return Err(RecordError::Bus(e));
            }
            Err(_) => return Err(file_err("the recorder thread ended at start".into())),
        }
        let path = opts.path.clone();
        let paused = opts.writer_paused.clone();
        let writer = std::thread::Builder::new()
            .name("record-write".into())
            .spawn(move || {
                background("writer", in_background);
                crate::writer::run_writer(w, rx, names, scene, &path, paused)
            })
            .map_err(|e| file_err(e.to_string()))?;
        let tx = Arc::new(Mutex::new(Some(tx)));
        Ok(Recording {
            stop,
            tap: Some(tap),
            writer: Some(writer),
            events: EventTap {
                tx: Arc::clone(&tx),
                chan: echan,
                dropped: Arc::new(AtomicU64::new(0)),
            },
            planner: EventTap {
                tx: Arc::clone(&tx),
                chan: pchan,
                dropped: Arc::new(AtomicU64::new(0)),
            },
            tx,
        })
    }

    /// [`Recording::start`], or the error logged and `None`: for a process
    /// whose recording is a side job (a provider), which serves unrecorded.
    pub fn start_or_log<S: Service + 'static>(
        run: &RunId,
        opts: &RecordOptions,
    ) -> Option<Recording> {
        match Recording::start::<S>(run, opts) {
            Ok(r) => Some(r),
            Err(e) => {
                tracing::error!("{e}; going on unrecorded");
                None
            }
        }
    }

    /// [`Recording::finish`], with what the file holds logged.
    pub fn finish_logged(self) -> RecordStats {
        let stats = self.finish();
        tracing::info!(
            messages = stats.messages,
            dropped = stats.dropped,
            path = %stats.path,
            "recording closed"
        );
        stats
    }

    /// [`Recording::start`] for a run someone else opened (`elhplan
    /// coordinate`): waits up to `timeout` for the run's brief to learn its
    /// robots, then starts. What was published before that is not in the
    /// file (the latched brief and status are, from their history).
    pub fn start_on_brief<S: Service + 'static>(
        run: &RunId,
        mut opts: RecordOptions,
        timeout: Duration,
    ) -> Result<Recording, RecordError> {
        let robots = {
            let bus = Bus::<S>::join(run, "recorder")?;
            let rx = bus.observer_subscriber::<shared_types::TaskBrief>(Topic::Brief)?;
            let start = std::time::Instant::now();
            loop {
                let mut robots = None;
                rx.drain(|b| robots = Some(usize::from(b.robots)))?;
                if let Some(r) = robots {
                    break r;
                }
                if start.elapsed() > timeout {
                    return Err(RecordError::File {
                        path: opts.path.display().to_string(),
                        reason: format!("no task brief on run {run} within {timeout:?}"),
                    });
                }
                std::thread::sleep(Duration::from_millis(10));
            }
        };
        opts.robots = robots;
        Recording::start::<S>(run, &opts)
    }

    /// The handle for reasoner exchanges.
    pub fn exchanges(&self) -> EventTap {
        self.events.clone()
    }

    /// The handle for the planner's events.
    pub fn planner_events(&self) -> EventTap {
        self.planner.clone()
    }

    /// Reads what is still waiting, leaves the run, writes the summary and
    /// closes the file.
    pub fn finish(mut self) -> RecordStats {
        self.finish_inner()
    }

    fn finish_inner(&mut self) -> RecordStats {
        self.stop.store(true, Ordering::Relaxed);
        let (mut counts, tap_cpu) = self
            .tap
            .take()
            .and_then(|t| t.join().ok())
            .unwrap_or_default();
        // events the tap handle could not queue, counted on their channel
        let events_dropped = self.events.dropped.load(Ordering::Relaxed);
        counts.push((self.events.chan, 0, events_dropped));
        let planner_dropped = self.planner.dropped.load(Ordering::Relaxed);
        counts.push((self.planner.chan, 0, planner_dropped));
        let tx = self.tx.lock().unwrap_or_else(|p| p.into_inner()).take();
        if let Some(tx) = tx {
            // blocking here is fine: the run is over, the writer drains
            let _ = tx.send(Item::Counts(counts, tap_cpu));
        }
        self.writer
            .take()
            .and_then(|w| w.join().ok())
            .unwrap_or_default()
    }
}

impl Drop for Recording {
    fn drop(&mut self) {
        if self.tap.is_some() {
            let _ = self.finish_inner();
        }
    }
}
