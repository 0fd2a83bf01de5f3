//! The recorder's writer thread: the only code that touches the MCAP
//! file. It writes each queued sample on its channel and, from the same
//! samples, the scene a viewer shows ([`crate::scene`]); it ends a chunk
//! and flushes every [`FLUSH_EVERY`]; after a write error it keeps the
//! queue moving and writes nothing more (the tap never waits on it).

use crate::channels::{ENCODING, SCHEMA_ENCODING, Sample};
use crate::handoff::{ChannelCounts, FLUSH_EVERY, Item, RecordStats, STATS_METADATA};
use crate::{proto, scene};
use shared_types::{command_flags, report_flags};
use std::collections::{BTreeMap, HashMap};
use std::io::BufWriter;
use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{Receiver, RecvTimeoutError};
use std::time::{Duration, Instant};

type McapWriter = mcap::Writer<BufWriter<std::fs::File>>;

/// A robot's entity and pose are sent every this many of its frames (its
/// transform, which moves it in a viewer, goes with every frame): a fifth
/// of the JSON the scene would cost otherwise.
const ROBOT_ENTITY_EVERY: u64 = 5;

/// The scene's channels in the file.
#[derive(Clone, Debug)]
pub(crate) struct SceneChannels {
    house: u16,
    tf: u16,
    robots: u16,
    log: u16,
    poses: Vec<u16>,
}

impl SceneChannels {
    /// Adds the scene's schemas and channels, naming them in `names`.
    pub(crate) fn add(
        w: &mut McapWriter,
        robots: usize,
        names: &mut Vec<(u16, String)>,
    ) -> mcap::McapResult<SceneChannels> {
        let schema = |w: &mut McapWriter, name: &str| -> mcap::McapResult<u16> {
            let text = scene::schema_of(name).to_string();
            w.add_schema(name, SCHEMA_ENCODING, text.as_bytes())
        };
        let update = schema(w, "foxglove.SceneUpdate")?;
        let log = schema(w, "foxglove.Log")?;
        let tf = w.add_schema(
            "foxglove.FrameTransforms",
            proto::ENCODING,
            proto::FRAME_TRANSFORMS_FDS,
        )?;
        let pose = w.add_schema(
            "foxglove.PoseInFrame",
            proto::ENCODING,
            proto::POSE_IN_FRAME_FDS,
        )?;
        let none = BTreeMap::new();
        let mut chan = |w: &mut McapWriter,
                        sid: u16,
                        topic: String,
                        encoding: &str|
         -> mcap::McapResult<u16> {
            let id = w.add_channel(sid, &topic, encoding, &none)?;
            names.push((id, topic));
            Ok(id)
        };
        Ok(SceneChannels {
            house: chan(w, update, scene::HOUSE_TOPIC.into(), ENCODING)?,
            tf: chan(w, tf, scene::TF_TOPIC.into(), proto::ENCODING)?,
            robots: chan(w, update, scene::ROBOTS_TOPIC.into(), ENCODING)?,
            log: chan(w, log, scene::LOG_TOPIC.into(), ENCODING)?,
            poses: (0..robots)
                .map(|r| chan(w, pose, scene::pose_topic(r), proto::ENCODING))
                .collect::<Result<_, _>>()?,
        })
    }
}

struct Sink<'a> {
    w: McapWriter,
    seq: HashMap<u16, u32>,
    stats: RecordStats,
    name_of: HashMap<u16, String>,
    failed: bool,
    path: &'a Path,
}

impl Sink<'_> {
    fn fail(&mut self, e: String) {
        if self.stats.error.is_none() {
            tracing::error!(
                "recording to {}: {e}; the run goes on unrecorded",
                self.path.display()
            );
            self.stats.error = Some(e);
        }
    }

    fn put(&mut self, chan: u16, log_time: u64, publish_time: u64, data: &[u8]) {
        if self.failed {
            return;
        }
        let s = self.seq.entry(chan).or_insert(0);
        *s = s.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id: chan,
            sequence: *s,
            log_time,
            publish_time,
        };
        if let Err(e) = self.w.write_to_known_channel(&header, data) {
            self.fail(e.to_string());
            self.failed = true;
            return;
        }
        self.stats.messages += 1;
        if let Some(c) = self
            .name_of
            .get(&chan)
            .and_then(|n| self.stats.channels.get_mut(n))
        {
            c.written += 1;
        }
    }

    fn put_json(&mut self, chan: u16, log_time: u64, value: &serde_json::Value) {
        let text = value.to_string();
        self.put(chan, log_time, log_time, text.as_bytes());
    }
}

/// What the scene remembers between samples.
struct Scene {
    chans: SceneChannels,
    house_sent: bool,
    doing: Vec<String>,
    frames: Vec<u64>,
}

impl Scene {
    fn derive(&mut self, sample: &Sample, t: u64, sink: &mut Sink<'_>) {
        match sample {
            Sample::Brief(b) if !self.house_sent => {
                self.house_sent = true;
                sink.put_json(self.chans.house, t, &scene::house(b, t));
            }
            Sample::Frame(f) => {
                let r = usize::from(f.robot);
                let Some(&pose_chan) = self.chans.poses.get(r) else {
                    return;
                };
                sink.put(self.chans.tf, t, t, &proto::frame_transforms(f, t));
                let n = self.frames[r];
                self.frames[r] += 1;
                if n.is_multiple_of(ROBOT_ENTITY_EVERY) {
                    sink.put(pose_chan, t, t, &proto::pose_in_frame(f, t));
                    sink.put_json(self.chans.robots, t, &scene::robot(f, &self.doing[r], t));
                }
            }
            Sample::Action(a) if a.flags & command_flags::HEARTBEAT == 0 => {
                if let Some(d) = self.doing.get_mut(usize::from(a.robot)) {
                    *d = scene::action_text(a);
                }
            }
            Sample::Report(rep)
                if rep.flags & report_flags::STATUS != 0
                    && rep.status == shared_types::ActionStatus::Failed as u8 =>
            {
                let msg = format!(
                    "robot {} at tick {}: action {} failed (reason tag {})",
                    rep.robot, rep.header.tick, rep.command_seq, rep.reason
                );
                sink.put_json(self.chans.log, t, &scene::log(t, 3, "planner", msg));
            }
            Sample::Stop(s) => {
                let msg = format!(
                    "operator stop from source {:#x} at tick {}: {:?}",
                    s.header.source,
                    s.header.tick,
                    s.action()
                );
                sink.put_json(self.chans.log, t, &scene::log(t, 4, "estop", msg));
            }
            _ => {}
        }
    }
}

pub(crate) fn run_writer(
    w: McapWriter,
    rx: Receiver<Item>,
    names: Vec<(u16, String)>,
    scene_chans: SceneChannels,
    path: &Path,
    paused: Option<Arc<AtomicBool>>,
) -> RecordStats {
    let robots = scene_chans.poses.len();
    let mut sink = Sink {
        w,
        seq: HashMap::new(),
        stats: RecordStats {
            path: path.display().to_string(),
            channels: names
                .iter()
                .map(|(_, n)| (n.clone(), ChannelCounts::default()))
                .collect(),
            ..RecordStats::default()
        },
        name_of: names.iter().cloned().collect(),
        failed: false,
        path,
    };
    let mut scene = Scene {
        chans: scene_chans,
        house_sent: false,
        doing: vec!["(no action yet)".to_string(); robots],
        frames: vec![0; robots],
    };
    let mut last_flush = Instant::now();
    loop {
        while paused.as_ref().is_some_and(|p| p.load(Ordering::Relaxed)) {
            std::thread::sleep(Duration::from_millis(5));
        }
        let item = match rx.recv_timeout(FLUSH_EVERY) {
            Ok(item) => Some(item),
            Err(RecvTimeoutError::Timeout) => None,
            Err(RecvTimeoutError::Disconnected) => break,
        };
        match item {
            Some(Item::Counts(counts, tap_cpu)) => {
                sink.stats.cpu_s += tap_cpu;
                for (chan, missed, dropped) in counts {
                    let name = sink.name_of.get(&chan).cloned();
                    if let Some(c) = name.and_then(|n| sink.stats.channels.get_mut(&n)) {
                        c.missed_on_bus += missed;
                        c.dropped_queue += dropped;
                    }
                    sink.stats.dropped += missed + dropped;
                }
            }
            Some(Item::Bus {
                chan,
                log_time,
                sample,
            }) if !sink.failed => match sample.to_json() {
                Ok(data) => {
                    sink.put(chan, log_time, sample.header().stamp_ns, &data);
                    scene.derive(&sample, log_time, &mut sink);
                }
                Err(e) => sink.fail(format!("encoding a sample: {e}")),
            },
            Some(Item::Event {
                chan,
                log_time,
                json,
            }) if !sink.failed => sink.put(chan, log_time, log_time, json.as_bytes()),
            Some(_) => {} // after a write error: keep the queue moving, write nothing
            None => {}
        }
        if !sink.failed && last_flush.elapsed() >= FLUSH_EVERY {
            last_flush = Instant::now();
            if let Err(e) = sink.w.flush() {
                sink.fail(e.to_string());
                sink.failed = true;
            }
        }
    }
    if !sink.failed {
        let counts = serde_json::to_string(&sink.stats.channels).unwrap_or_default();
        let meta = mcap::records::Metadata {
            name: STATS_METADATA.into(),
            metadata: BTreeMap::from([
                ("messages".to_string(), sink.stats.messages.to_string()),
                ("dropped".to_string(), sink.stats.dropped.to_string()),
                ("tap_cpu_s".to_string(), format!("{:.2}", sink.stats.cpu_s)),
                ("channels".to_string(), counts),
            ]),
        };
        let end = sink
            .w
            .write_metadata(&meta)
            .and_then(|()| sink.w.finish().map(|_| ()));
        if let Err(e) = end {
            sink.fail(e.to_string());
        }
    }
    let Sink { w, mut stats, .. } = sink;
    drop(w);
    stats.bytes = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
    stats.cpu_s += crate::handoff::thread_cpu_s();
    stats
}
