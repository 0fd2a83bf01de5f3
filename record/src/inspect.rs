//! Reading a recording back: per channel counts, rates, gaps and sizes,
//! the report → action latency per robot, the episode's timeline and its
//! failures, each message checked against its channel's schema. Reads
//! what is readable of a file cut off mid-write (the recorder ends a chunk
//! every [`crate::recorder::FLUSH_EVERY`]).

use crate::recorder::{EXCHANGES_TOPIC, PLANNER_TOPIC, RUN_METADATA, STATS_METADATA};
use serde::Serialize;
use serde_json::Value;
use shared_types::percentiles::Percentiles;
use shared_types::{command_flags, report_flags, safety_flags};
use std::collections::BTreeMap;
use std::path::Path;

/// Why a file could not be inspected at all.
#[derive(Debug, thiserror::Error)]
pub enum InspectError {
    /// The file cannot be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// Why.
        source: std::io::Error,
    },
    /// Not an MCAP file (wrong magic, or not even a header).
    #[error("{path} is not an MCAP file: {why}")]
    NotMcap {
        /// The file.
        path: String,
        /// What the reader said.
        why: String,
    },
    /// An MCAP file, but not an elhplan recording.
    #[error(
        "{path} is an MCAP file but not an elhplan recording (profile `{profile}`, {channels} channels, none of ours)"
    )]
    Foreign {
        /// The file.
        path: String,
        /// Its profile.
        profile: String,
        /// Channels it has.
        channels: usize,
    },
}

/// One channel of a recording.
#[derive(Clone, Debug, Default, Serialize)]
pub struct ChannelReport {
    /// Topic.
    pub topic: String,
    /// Schema name.
    pub schema: String,
    /// Messages read.
    pub count: u64,
    /// Messages per second between the first and the last.
    pub rate_hz: f64,
    /// Longest time between two messages, seconds.
    pub max_gap_s: f64,
    /// Smallest, median and largest message, bytes.
    pub bytes: [usize; 3],
    /// Messages that do not fit the channel's schema.
    pub invalid: u64,
    /// The first misfit, with its path.
    pub first_invalid: Option<String>,
}

/// Report → action latency of one robot: from the robot's last report to
/// each action the coordinator sent it (what the robot waited; reasoner
/// calls included).
#[derive(Clone, Debug, Default, Serialize)]
pub struct RobotLatency {
    /// The robot.
    pub robot: u8,
    /// Actions with a report before them.
    pub samples: usize,
    /// Median, µs.
    pub p50_us: f64,
    /// 99th percentile, µs.
    pub p99_us: f64,
    /// Largest, µs.
    pub max_us: f64,
    /// Ticks the robot waited in all (action tick − report tick).
    pub waited_ticks: u64,
}

/// Something that went wrong, at its tick.
#[derive(Clone, Debug, Serialize)]
pub struct Event {
    /// The tick.
    pub tick: u64,
    /// What.
    pub what: String,
}

/// What a recording holds.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Inspection {
    /// The file.
    pub path: String,
    /// Whether the file ends as a finished recording does.
    pub complete: bool,
    /// Why reading stopped before the end, for a file cut off mid-write.
    pub cut: Option<String>,
    /// The run's provenance (`elhplan.run` metadata).
    pub provenance: BTreeMap<String, String>,
    /// The recorder's own counts (`elhplan.recorder`; absent when cut off).
    pub recorder: BTreeMap<String, String>,
    /// Per channel.
    pub channels: Vec<ChannelReport>,
    /// Per robot.
    pub latency: Vec<RobotLatency>,
    /// Decided (an answer or a report in the coordinator's loop) → command
    /// on the bus, robot woken: the coordinator's own samples from its
    /// `published` events, so the same figure as the run's `dispatch` in
    /// `metrics.json` and the bench's latency table.
    pub dispatch: Percentiles,
    /// Goal progress: (tick, satisfied, total) each time it changed.
    pub progress: Vec<(u64, u64, u64)>,
    /// The last status: done, finished tick (u32::MAX: not finished), horizon.
    pub last_status: Option<(bool, u64, u64)>,
    /// Reasoner calls by stage.
    pub calls: BTreeMap<String, u64>,
    /// The planner's events by kind (`dispatch`, `ask construction`, `cancel`).
    pub planner: BTreeMap<String, u64>,
    /// Failures and safety stops, in order.
    pub events: Vec<Event>,
    /// Time from the first to the last message, seconds.
    pub span_s: f64,
    /// Log time of the last message read (monotonic ns), for how close to
    /// a crash a cut-off file reaches.
    pub last_log_ns: Option<u64>,
}

#[derive(Default)]
struct Chan {
    topic: String,
    /// Protobuf-encoded (the scene's poses), else JSON.
    protobuf: bool,
    schema: Option<Value>,
    schema_name: String,
    times: Vec<u64>,
    sizes: Vec<usize>,
    invalid: u64,
    first_invalid: Option<String>,
}

#[derive(Default)]
struct Reading {
    schemas: BTreeMap<u16, (String, Option<Value>)>,
    chans: BTreeMap<u16, Chan>,
    ours: bool,
    profile: String,
    complete: bool,
    insp: Inspection,
    /// Reports and actions as (publish time, robot, is an action, tick):
    /// ordered by publish time at the end, since the tap may read a
    /// robot's action before the report published just before it.
    hops: Vec<(u64, u8, bool, u64)>,
    safety: BTreeMap<u8, u8>,
    satisfied: Option<u64>,
    /// Every message as (topic, bytes), when a caller asked for them.
    raw: Option<Vec<(String, Vec<u8>)>>,
    /// The coordinator's dispatch samples, ns.
    dispatch_ns: Vec<u64>,
}

/// Reads `path`; a file cut off mid-write comes back with `cut` set.
pub fn inspect(path: &Path) -> Result<Inspection, InspectError> {
    Ok(read(path, false)?.finish())
}

/// Every message of a recording, and what was read besides them.
#[derive(Clone, Debug, Default)]
pub struct Messages {
    /// (topic, bytes) in file order (what is readable of a file cut off
    /// mid-write).
    pub messages: Vec<(String, Vec<u8>)>,
    /// The run's provenance.
    pub provenance: BTreeMap<String, String>,
    /// Why the file ended early, if it did.
    pub cut: Option<String>,
}

/// Reads `path`'s messages with their topics.
pub fn read_messages(path: &Path) -> Result<Messages, InspectError> {
    let mut r = read(path, true)?;
    Ok(Messages {
        messages: r.raw.take().unwrap_or_default(),
        provenance: std::mem::take(&mut r.insp.provenance),
        cut: r.insp.cut.take(),
    })
}

fn read(path: &Path, keep_raw: bool) -> Result<Reading, InspectError> {
    let shown = path.display().to_string();
    let buf = std::fs::read(path).map_err(|source| InspectError::Io {
        path: shown.clone(),
        source,
    })?;
    let not_mcap = |why: String| InspectError::NotMcap {
        path: shown.clone(),
        why,
    };
    let reader = mcap::read::LinearReader::new_with_options(
        &buf,
        mcap::read::Options::IgnoreEndMagic.into(),
    )
    .map_err(|e| not_mcap(e.to_string()))?;
    let mut r = Reading {
        raw: keep_raw.then(Vec::new),
        ..Reading::default()
    };
    r.insp.path = shown.clone();
    let mut seen_header = false;
    for rec in reader {
        match rec {
            Ok(rec) => {
                if let mcap::records::Record::Header(h) = &rec {
                    seen_header = true;
                    r.profile = h.profile.clone();
                    // ours even when cut off before its first channel
                    r.ours |= h.profile == "elhplan";
                }
                if let Err(e) = r.record(rec) {
                    r.insp.cut = Some(e);
                    break;
                }
            }
            Err(e) => {
                r.insp.cut = Some(format!(
                    "the file ends inside a record ({e}); cut off mid-write?"
                ));
                break;
            }
        }
    }
    if !seen_header {
        return Err(not_mcap("no MCAP header record".into()));
    }
    if !r.ours {
        return Err(InspectError::Foreign {
            path: shown,
            profile: r.profile.clone(),
            channels: r.chans.len(),
        });
    }
    if !r.complete && r.insp.cut.is_none() {
        r.insp.cut = Some("the file has no footer: the recording was not finished".into());
    }
    Ok(r)
}

impl Reading {
    fn record(&mut self, rec: mcap::records::Record<'_>) -> Result<(), String> {
        use mcap::records::Record;
        match rec {
            Record::Schema { header, data } => {
                // the summary section repeats every schema: keep the first
                self.schemas
                    .entry(header.id)
                    .or_insert_with(|| (header.name, serde_json::from_slice(&data).ok()));
            }
            Record::Channel(c) => {
                let (schema_name, schema) =
                    self.schemas.get(&c.schema_id).cloned().unwrap_or_default();
                if c.topic.starts_with("/elhplan/") {
                    self.ours = true;
                }
                // the summary section repeats every channel: keep the first
                self.chans.entry(c.id).or_insert(Chan {
                    protobuf: c.message_encoding == crate::proto::ENCODING,
                    topic: c.topic,
                    schema,
                    schema_name,
                    ..Chan::default()
                });
            }
            Record::Message { header, data } => self.message(&header, &data),
            Record::Chunk { header, data } => {
                let chunk =
                    mcap::read::ChunkReader::new(header, &data).map_err(|e| e.to_string())?;
                for inner in chunk {
                    match inner {
                        Ok(rec) => self.record(rec)?,
                        Err(e) => return Err(format!("a damaged chunk ({e})")),
                    }
                }
            }
            Record::Metadata(m) if m.name == RUN_METADATA => self.insp.provenance = m.metadata,
            Record::Metadata(m) if m.name == STATS_METADATA => self.insp.recorder = m.metadata,
            Record::Footer(_) => self.complete = true,
            _ => {}
        }
        Ok(())
    }

    fn message(&mut self, h: &mcap::records::MessageHeader, data: &[u8]) {
        let Some(chan) = self.chans.get_mut(&h.channel_id) else {
            return;
        };
        chan.times.push(h.log_time);
        chan.sizes.push(data.len());
        if let Some(raw) = self.raw.as_mut() {
            raw.push((chan.topic.clone(), data.to_vec()));
        }
        if chan.protobuf {
            if crate::proto::decode(data).is_none() {
                chan.invalid += 1;
                chan.first_invalid
                    .get_or_insert_with(|| "not Protobuf's wire format".into());
            }
            return;
        }
        let value: Value = match serde_json::from_slice(data) {
            Ok(v) => v,
            Err(e) => {
                chan.invalid += 1;
                chan.first_invalid
                    .get_or_insert_with(|| format!("not JSON: {e}"));
                return;
            }
        };
        if let Some(schema) = &chan.schema
            && let Err(why) = crate::schema::check(schema, &value)
        {
            chan.invalid += 1;
            chan.first_invalid.get_or_insert(why);
        }
        let topic = chan.topic.clone();
        let tick = value["header"]["tick"].as_u64().unwrap_or(0);
        let num = |k: &str| value[k].as_u64().unwrap_or(0);
        let robot = num("robot") as u8;
        if topic == PLANNER_TOPIC {
            let kind = match (value["event"].as_str(), value["stage"].as_str()) {
                (Some("ask"), Some(stage)) => format!("ask {stage}"),
                (Some("verdict"), _) => {
                    format!("verdict {}", value["verdict"].as_str().unwrap_or("?"))
                }
                (Some(e), _) => e.to_string(),
                (None, _) => "?".to_string(),
            };
            if kind == "published" {
                self.dispatch_ns.push(num("dispatch_ns"));
            }
            if kind == "lost" || kind == "rejoined" {
                let held: Vec<&str> = value["held"]
                    .as_array()
                    .map(|h| h.iter().filter_map(Value::as_str).collect())
                    .unwrap_or_default();
                let what = match held.is_empty() {
                    true => format!("robot {robot} {kind}"),
                    false => format!("robot {robot} {kind} holding {}", held.join(", ")),
                };
                self.insp.events.push(Event {
                    tick: num("tick"),
                    what,
                });
            }
            *self.insp.planner.entry(kind).or_default() += 1;
        } else if topic == EXCHANGES_TOPIC {
            let stage = value["stage"].as_str().unwrap_or("?").to_string();
            *self.insp.calls.entry(stage).or_default() += 1;
        } else if topic.ends_with("/report") {
            let flags = num("flags") as u8;
            if flags & report_flags::HEARTBEAT == 0 {
                self.hops.push((h.publish_time, robot, false, tick));
            }
            if flags & report_flags::STATUS != 0 && num("status") == 3 {
                self.insp.events.push(Event {
                    tick,
                    what: format!(
                        "robot {robot}: action {} failed (reason tag {})",
                        num("command_seq"),
                        num("reason")
                    ),
                });
            }
        } else if topic.ends_with("/action") {
            if num("flags") as u8 & command_flags::HEARTBEAT == 0 {
                self.hops.push((h.publish_time, robot, true, tick));
            }
        } else if topic.ends_with("/sensor") {
            let now = num("safety") as u8;
            let before = self.safety.insert(robot, now).unwrap_or(0);
            for (bit, name) in [
                (safety_flags::DEADMAN, "deadman"),
                (safety_flags::ESTOP, "operator stop"),
            ] {
                if now & bit != 0 && before & bit == 0 {
                    self.insp.events.push(Event {
                        tick,
                        what: format!("robot {robot}: {name} engaged"),
                    });
                }
            }
        } else if topic == "/elhplan/status" {
            let (sat, total) = (num("satisfied"), num("total"));
            if self.satisfied != Some(sat) {
                self.satisfied = Some(sat);
                self.insp.progress.push((tick, sat, total));
            }
            self.insp.last_status = Some((num("done") == 1, num("finished_tick"), num("horizon")));
        } else if topic == "/elhplan/estop" {
            self.insp.events.push(Event {
                tick,
                what: format!("operator stop message (action tag {})", num("action")),
            });
        }
    }

    fn finish(mut self) -> Inspection {
        let (mut first, mut last) = (u64::MAX, 0);
        for c in self.chans.values_mut() {
            let n = c.times.len();
            let (rate_hz, max_gap_s) = if n >= 2 {
                let mut t = c.times.clone();
                t.sort_unstable();
                first = first.min(t[0]);
                last = last.max(t[n - 1]);
                let span = (t[n - 1] - t[0]) as f64 / 1e9;
                let gap = t.windows(2).map(|w| w[1] - w[0]).max().unwrap_or(0);
                (
                    if span > 0.0 {
                        (n - 1) as f64 / span
                    } else {
                        0.0
                    },
                    gap as f64 / 1e9,
                )
            } else {
                if let Some(t) = c.times.first() {
                    first = first.min(*t);
                    last = last.max(*t);
                }
                (0.0, 0.0)
            };
            c.sizes.sort_unstable();
            let bytes = if n == 0 {
                [0; 3]
            } else {
                [c.sizes[0], c.sizes[n / 2], c.sizes[n - 1]]
            };
            self.insp.channels.push(ChannelReport {
                topic: c.topic.clone(),
                schema: c.schema_name.clone(),
                count: n as u64,
                rate_hz,
                max_gap_s,
                bytes,
                invalid: c.invalid,
                first_invalid: c.first_invalid.clone(),
            });
        }
        self.insp.span_s = if last > first {
            (last - first) as f64 / 1e9
        } else {
            0.0
        };
        self.insp.last_log_ns = (first != u64::MAX).then_some(last);
        let mut hops = std::mem::take(&mut self.hops);
        hops.sort_by_key(|h| (h.0, h.2));
        let mut last_report: BTreeMap<u8, (u64, u64)> = BTreeMap::new();
        let mut waits: BTreeMap<u8, (Vec<u64>, u64)> = BTreeMap::new();
        for (at, robot, is_action, tick) in hops {
            if !is_action {
                last_report.insert(robot, (at, tick));
            } else if let Some((t, rt)) = last_report.get(&robot) {
                let w = waits.entry(robot).or_default();
                w.0.push(at.saturating_sub(*t));
                w.1 += tick.saturating_sub(*rt);
            }
        }
        for (robot, (mut v, waited_ticks)) in waits {
            let p = Percentiles::of(&mut v);
            self.insp.latency.push(RobotLatency {
                robot,
                samples: v.len(),
                p50_us: p.p50_us,
                p99_us: p.p99_us,
                max_us: p.max_us,
                waited_ticks,
            });
        }
        self.insp.dispatch = Percentiles::of(&mut self.dispatch_ns);
        self.insp.events.sort_by_key(|e| e.tick);
        self.insp.complete = self.complete;
        self.insp
    }
}

impl Inspection {
    /// Messages that did not fit their schema, all channels.
    pub fn invalid(&self) -> u64 {
        self.channels.iter().map(|c| c.invalid).sum()
    }

    /// The report a person reads ([`crate::report`]).
    pub fn render(&self) -> String {
        crate::report::text(self)
    }
}
