//! [`Recorder`]: a reasoner that asks another and writes every exchange to
//! a JSONL file as it ends. Lines go through a bounded channel to a writer
//! thread; a full channel drops the line and counts it
//! ([`Recorder::dropped`]): a slow disk never holds up an answer. Each
//! line is flushed, so a crashed episode keeps what it said, and handed to
//! an optional mirror (a run's MCAP recording). A write error is logged
//! once and kept for the results ([`Recorder::error`]), never a panic, and
//! the episode goes on.

use super::{Exchange, ExchangeError, Header, Line, Outcome, RecordedAnswer, RecordedError};
use crate::prompt::{self, CaseLibrary};
use crate::provenance::{GIT_COMMIT, fnv1a_hex, prompts_hash};
use crate::reasoner::{BoxFuture, Reasoner, ReasonerAnswer, ReasonerError, ReasonerRequest};
use std::collections::HashSet;
use std::io::Write as _;
use std::path::Path;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{Receiver, SyncSender, sync_channel};
use std::sync::{Arc, Mutex};

/// Lines waiting for the writer thread before new ones are dropped.
const CHANNEL_SLOTS: usize = 256;

/// Where else each exchange's JSON line goes (a run recording's channel);
/// called on the writer thread, never on the caller's.
pub type Mirror = Box<dyn FnMut(&str) + Send>;

/// Records every exchange of the reasoner it wraps.
#[derive(Clone)]
pub struct Recorder {
    inner: Arc<dyn Reasoner>,
    cases: Arc<CaseLibrary>,
    sink: Arc<Sink>,
    seq: Arc<AtomicU64>,
}

struct Sink {
    tx: Mutex<Option<SyncSender<Line>>>,
    thread: Mutex<Option<std::thread::JoinHandle<()>>>,
    error: Arc<Mutex<Option<String>>>,
    systems: Mutex<HashSet<String>>,
    dropped: AtomicU64,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl Sink {
    fn send(&self, line: Line) {
        let tx = lock(&self.tx).clone();
        if let Some(tx) = tx {
            match tx.try_send(line) {
                Ok(()) => {}
                Err(std::sync::mpsc::TrySendError::Full(_)) => {
                    if self.dropped.fetch_add(1, Ordering::Relaxed) == 0 {
                        tracing::warn!(
                            "the exchange recording is behind; dropping lines (counted)"
                        );
                    }
                }
                // The writer thread ended only after an error, already kept.
                Err(std::sync::mpsc::TrySendError::Disconnected(_)) => {}
            }
        }
    }
}

impl Recorder {
    /// Records `inner`'s exchanges into `path` (created or truncated).
    pub fn create(inner: Arc<dyn Reasoner>, path: &Path) -> Result<Recorder, ExchangeError> {
        Recorder::create_mirrored(inner, path, None)
    }

    /// [`Recorder::create`], handing each exchange's line to `mirror` too.
    pub fn create_mirrored(
        inner: Arc<dyn Reasoner>,
        path: &Path,
        mirror: Option<Mirror>,
    ) -> Result<Recorder, ExchangeError> {
        let file = shared_types::outfile::create_private(path, false).map_err(|source| {
            ExchangeError::Io {
                path: path.display().to_string(),
                source,
            }
        })?;
        inner.keep_transcripts();
        let (tx, rx) = sync_channel(CHANNEL_SLOTS);
        let error = Arc::new(Mutex::new(None));
        let thread = {
            let error = Arc::clone(&error);
            let shown = path.display().to_string();
            std::thread::Builder::new()
                .name("exchanges".into())
                .spawn(move || write_lines(file, rx, &shown, &error, mirror))
                .map_err(|source| ExchangeError::Io {
                    path: path.display().to_string(),
                    source,
                })?
        };
        let sink = Arc::new(Sink {
            tx: Mutex::new(Some(tx)),
            thread: Mutex::new(Some(thread)),
            error,
            systems: Mutex::new(HashSet::new()),
            dropped: AtomicU64::new(0),
        });
        sink.send(Line::Header(Header {
            format: super::FORMAT,
            reasoner: inner.name(),
            settings: inner.settings(),
            commit: GIT_COMMIT.to_string(),
            prompts_hash: prompts_hash(),
        }));
        Ok(Recorder {
            inner,
            cases: Arc::new(CaseLibrary::load()),
            sink,
            seq: Arc::new(AtomicU64::new(0)),
        })
    }

    /// Writes what is queued and closes the file; exchanges that end later
    /// are not recorded. Returns the first write error, if any.
    pub fn finish(&self) -> Option<String> {
        lock(&self.sink.tx).take();
        if let Some(t) = lock(&self.sink.thread).take() {
            let _ = t.join();
        }
        self.error()
    }

    /// Lines dropped because the writer was behind.
    pub fn dropped(&self) -> u64 {
        self.sink.dropped.load(Ordering::Relaxed)
    }

    /// The first write error so far.
    pub fn error(&self) -> Option<String> {
        lock(&self.sink.error).clone()
    }

    /// The exchange of `req` before it is answered.
    fn begin(&self, req: &ReasonerRequest) -> Exchange {
        let p = prompt::render(req, &self.cases);
        let system_hash = fnv1a_hex(&[&p.system]);
        let first = lock(&self.sink.systems).insert(system_hash.clone());
        Exchange {
            seq: self.seq.fetch_add(1, Ordering::Relaxed),
            request_id: req.id,
            stage: req.kind.stage(),
            robots: crate::llm::asked_robots(&req.kind)
                .iter()
                .map(|r| r.0)
                .collect(),
            system_hash,
            user_hash: fnv1a_hex(&[&p.user]),
            system: first.then_some(p.system),
            user: p.user,
            outcome: Outcome::Cancelled,
            answer: None,
            error: None,
            transcript: None,
            served_model: None,
            check: None,
        }
    }
}

/// Writes a pending exchange as cancelled if its future is dropped first.
struct Pending {
    ex: Option<Exchange>,
    sink: Arc<Sink>,
}

impl Drop for Pending {
    fn drop(&mut self) {
        if let Some(ex) = self.ex.take() {
            self.sink.send(Line::Exchange(Box::new(ex)));
        }
    }
}

fn write_lines(
    file: std::fs::File,
    rx: Receiver<Line>,
    path: &str,
    error: &Mutex<Option<String>>,
    mut mirror: Option<Mirror>,
) {
    let mut w = std::io::BufWriter::new(file);
    for line in rx {
        let text = match serde_json::to_string(&line) {
            Ok(t) => t,
            Err(e) => {
                tracing::error!("encoding an exchange: {e}");
                continue;
            }
        };
        if let (Some(m), Line::Exchange(_)) = (mirror.as_mut(), &line) {
            m(&text);
        }
        let r = w
            .write_all(text.as_bytes())
            .and_then(|()| w.write_all(b"\n"))
            .and_then(|()| w.flush());
        if let Err(e) = r {
            let msg = format!("recording exchanges to {path}: {e}");
            tracing::error!("{msg}; the episode goes on unrecorded");
            *lock(error) = Some(msg);
            return;
        }
    }
}

impl Reasoner for Recorder {
    fn name(&self) -> String {
        self.inner.name()
    }

    fn call(&self, req: ReasonerRequest) -> BoxFuture<Result<ReasonerAnswer, ReasonerError>> {
        let mut pending = Pending {
            ex: Some(self.begin(&req)),
            sink: Arc::clone(&self.sink),
        };
        let id = req.id;
        let asked = req.clone();
        let inner = Arc::clone(&self.inner);
        let answer = self.inner.call(req);
        Box::pin(async move {
            let result = answer.await;
            if let Some(ex) = pending.ex.as_mut() {
                match &result {
                    Ok(a) => {
                        ex.check = Some(super::AnswerCheck::of(&asked, &a.proposals));
                        let rec = RecordedAnswer::of(a);
                        ex.outcome = rec.outcome();
                        ex.answer = Some(rec);
                    }
                    Err(e) => {
                        ex.outcome = Outcome::Error;
                        ex.error = Some(RecordedError::of(e));
                    }
                }
                ex.transcript = inner.take_transcript(id);
                ex.served_model = inner.served_model();
            }
            drop(pending);
            result
        })
    }

    fn settings(&self) -> serde_json::Value {
        self.inner.settings()
    }

    fn served_model(&self) -> Option<String> {
        self.inner.served_model()
    }

    fn prepare(&self) -> BoxFuture<()> {
        self.inner.prepare()
    }
}
