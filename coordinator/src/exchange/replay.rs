//! [`Replay`]: a reasoner that answers from a recording, with no server.
//!
//! Matching rule: requests are matched to recorded exchanges **in the order
//! asked, per stage and robot set** (the n-th construction request for
//! robots [0, 1] gets the n-th recorded one), and each is checked against
//! the recording: its system and user messages, rendered now, must hash to
//! the recorded ones. The first request that differs (or has no recorded
//! exchange left) fails the episode with a configuration error naming the
//! exchange and the first line that differs, so a replay never silently
//! answers a question that was not asked. In lockstep, where the planner's
//! requests depend only on the seed and the answers, a replay reproduces
//! the recorded episode exactly; in realtime it usually diverges and stops.

use super::{Exchange, ExchangeError, FILE_NAME, Header, Line, Outcome};
use crate::prompt::{self, CaseLibrary};
use crate::provenance::fnv1a_hex;
use crate::reasoner::{BoxFuture, Reasoner, ReasonerAnswer, ReasonerError, ReasonerRequest, Stage};
use std::collections::{HashMap, VecDeque};
use std::io::BufRead as _;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

/// Longest line a recording may have (a prompt is tens of kilobytes).
const MAX_LINE_BYTES: usize = 16 << 20;

type Key = (Stage, Vec<u8>);

/// Answers requests from a recording (`exchanges.jsonl`).
pub struct Replay {
    source: PathBuf,
    header: Header,
    queues: Mutex<HashMap<Key, VecDeque<Exchange>>>,
    systems: HashMap<String, String>,
    served: Mutex<Option<String>>,
    cases: Arc<CaseLibrary>,
}

impl Replay {
    /// Loads a recording: a file, or a folder holding [`FILE_NAME`].
    pub fn load(path: &Path) -> Result<Replay, ExchangeError> {
        let file_path = if path.is_dir() {
            path.join(FILE_NAME)
        } else {
            path.to_path_buf()
        };
        let shown = file_path.display().to_string();
        let io = |source| ExchangeError::Io {
            path: shown.clone(),
            source,
        };
        let parse = |line: usize, reason: String| ExchangeError::Parse {
            path: shown.clone(),
            line,
            reason,
        };
        let file = std::fs::File::open(&file_path).map_err(io)?;
        let mut reader = std::io::BufReader::new(file);
        let mut header = None;
        let mut exchanges = Vec::new();
        let mut buf = String::new();
        let mut n = 0;
        loop {
            buf.clear();
            let read = std::io::Read::take(&mut reader, MAX_LINE_BYTES as u64 + 1)
                .read_line(&mut buf)
                .map_err(io)?;
            if read == 0 {
                break;
            }
            n += 1;
            if buf.len() > MAX_LINE_BYTES {
                return Err(parse(n, format!("line longer than {MAX_LINE_BYTES} bytes")));
            }
            if buf.trim().is_empty() {
                continue;
            }
            match serde_json::from_str::<Line>(&buf).map_err(|e| parse(n, e.to_string()))? {
                Line::Header(h) if header.is_none() => {
                    if h.format != super::FORMAT {
                        return Err(parse(
                            n,
                            format!("format {} (this build reads {})", h.format, super::FORMAT),
                        ));
                    }
                    header = Some(h);
                }
                Line::Header(_) => return Err(parse(n, "a second header".into())),
                Line::Exchange(e) => exchanges.push(*e),
            }
        }
        let header = header.ok_or_else(|| parse(1, "no header line".into()))?;
        exchanges.sort_by_key(|e| e.seq);
        let mut systems = HashMap::new();
        let mut queues: HashMap<Key, VecDeque<Exchange>> = HashMap::new();
        for mut e in exchanges {
            if let Some(s) = e.system.take() {
                systems.insert(e.system_hash.clone(), s);
            }
            queues
                .entry((e.stage, e.robots.clone()))
                .or_default()
                .push_back(e);
        }
        Ok(Replay {
            source: file_path,
            header,
            queues: Mutex::new(queues),
            systems,
            served: Mutex::new(None),
            cases: Arc::new(CaseLibrary::load()),
        })
    }

    /// The recording's header.
    pub fn header(&self) -> &Header {
        &self.header
    }

    /// Exchanges not asked for yet.
    pub fn remaining(&self) -> usize {
        self.lock_queues().values().map(VecDeque::len).sum()
    }

    fn lock_queues(&self) -> std::sync::MutexGuard<'_, HashMap<Key, VecDeque<Exchange>>> {
        self.queues.lock().unwrap_or_else(|p| p.into_inner())
    }

    /// The recorded exchange for `req`, checked against it.
    fn next(&self, req: &ReasonerRequest) -> Result<Exchange, String> {
        let stage = req.kind.stage();
        let robots: Vec<u8> = crate::llm::asked_robots(&req.kind)
            .iter()
            .map(|r| r.0)
            .collect();
        let what = format!("{} for robots {robots:?}", stage.name());
        let ex = self
            .lock_queues()
            .get_mut(&(stage, robots.clone()))
            .and_then(VecDeque::pop_front)
            .ok_or_else(|| {
                format!(
                    "replay of {}: request {} ({what}) has no recorded exchange left; \
                     the episode asked more than the recording holds",
                    self.source.display(),
                    req.id
                )
            })?;
        let p = prompt::render(req, &self.cases);
        let differs = |part: &str, recorded: Option<&str>, now: &str| {
            format!(
                "replay of {}: exchange {} ({what}, request {}) differs from the recording: \
                 the {part} message {}",
                self.source.display(),
                ex.seq,
                req.id,
                first_difference(recorded, now)
            )
        };
        if fnv1a_hex(&[&p.system]) != ex.system_hash {
            let recorded = self.systems.get(&ex.system_hash).map(String::as_str);
            return Err(differs("system", recorded, &p.system)
                + &format!(
                    " (prompts hash recorded {}, now {})",
                    self.header.prompts_hash,
                    crate::provenance::prompts_hash()
                ));
        }
        if fnv1a_hex(&[&p.user]) != ex.user_hash {
            return Err(differs("user", Some(&ex.user), &p.user));
        }
        Ok(ex)
    }
}

/// Where `now` first departs from `recorded`, both lines quoted (bounded).
fn first_difference(recorded: Option<&str>, now: &str) -> String {
    let Some(recorded) = recorded else {
        return "hashes differ (the recorded text is not in the file)".into();
    };
    let cut = |s: &str| crate::llm::excerpt(s, 200);
    let mut a = recorded.lines();
    let mut b = now.lines();
    let mut n = 1;
    loop {
        match (a.next(), b.next()) {
            (Some(x), Some(y)) if x == y => n += 1,
            (None, None) => return "differs in line endings only".into(),
            (x, y) => {
                return format!(
                    "differs at line {n}: recorded `{}`, now `{}`",
                    cut(x.unwrap_or("<end>")),
                    cut(y.unwrap_or("<end>"))
                );
            }
        }
    }
}

impl Reasoner for Replay {
    fn name(&self) -> String {
        format!("replay:{}", self.header.reasoner)
    }

    fn call(&self, req: ReasonerRequest) -> BoxFuture<Result<ReasonerAnswer, ReasonerError>> {
        let found = self.next(&req);
        if let Ok(ex) = &found
            && ex.served_model.is_some()
        {
            *self.served.lock().unwrap_or_else(|p| p.into_inner()) = ex.served_model.clone();
        }
        Box::pin(async move {
            let ex = found.map_err(ReasonerError::Config)?;
            match (ex.outcome, ex.answer, ex.error) {
                // Cancelled in the recording: cancelled here too, by the planner.
                (Outcome::Cancelled, _, _) => std::future::pending().await,
                (_, Some(a), _) => Ok(a.answer(&req.state)),
                (_, None, Some(e)) => Err(e.error()),
                (_, None, None) => Err(ReasonerError::Config(format!(
                    "replay: exchange {} has neither an answer nor an error",
                    ex.seq
                ))),
            }
        })
    }

    fn settings(&self) -> serde_json::Value {
        serde_json::json!({
            "name": self.name(),
            "replay": self.source.display().to_string(),
            "recorded-commit": self.header.commit,
            "recorded-prompts-hash": self.header.prompts_hash,
            "inner": self.header.settings,
        })
    }

    fn served_model(&self) -> Option<String> {
        self.served
            .lock()
            .unwrap_or_else(|p| p.into_inner())
            .clone()
    }
}
