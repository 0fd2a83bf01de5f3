//! A recording as typed samples, for playing the HAL provider's side of a
//! run back (`elhplan replay`): the brief, each robot's frames by tick,
//! the statuses by tick, and the motor commands the agents sent then (to
//! compare a replay's commands with, tick for tick).

use crate::inspect::InspectError;
use serde::de::DeserializeOwned;
use shared_types::validate::Validate;
use shared_types::{EpisodeStatus, MotorCommand, SensorFrame, TaskBrief, motor_flags};
use std::collections::BTreeMap;
use std::path::Path;

/// What a replay needs of a recording.
#[derive(Clone, Debug)]
pub struct Recorded {
    /// The first brief (the task as everyone knew it).
    pub brief: TaskBrief,
    /// Per robot: its frame of each tick (the first seen of a tick).
    pub frames: Vec<BTreeMap<u64, SensorFrame>>,
    /// The status published after each tick.
    pub statuses: BTreeMap<u64, EpisodeStatus>,
    /// Per robot: its motor command for each tick (the last sent for that
    /// tick; keepalives left out).
    pub motor: Vec<BTreeMap<u64, MotorCommand>>,
    /// The run's provenance (`elhplan.run`).
    pub provenance: BTreeMap<String, String>,
    /// Samples that did not decode or validate, skipped.
    pub skipped: u64,
    /// Why the file ended early, if it did.
    pub cut: Option<String>,
}

/// Why a recording cannot be played back.
#[derive(Debug, thiserror::Error)]
pub enum PlaybackError {
    /// The file could not be read as a recording.
    #[error(transparent)]
    Read(#[from] InspectError),
    /// It holds no brief (cut off before the first, or not a run's).
    #[error("{0}: no task brief in the recording")]
    NoBrief(String),
    /// It holds no frame for a robot of the brief.
    #[error("{path}: no frame of robot {robot}")]
    NoFrames {
        /// The file.
        path: String,
        /// The robot.
        robot: u8,
    },
}

impl Recorded {
    /// How fast the recorded run went against simulated time: one frame
    /// period ([`shared_types::physical::FRAME_DT_S`]) over the median
    /// time between the stamps of consecutive frames of a robot. A realtime
    /// recording is replayed at this speed-up (its recorded timing);
    /// `None` with fewer than two consecutive frames.
    pub fn recorded_speedup(&self) -> Option<f64> {
        let mut gaps: Vec<u64> = Vec::new();
        for frames in &self.frames {
            let mut prev: Option<&SensorFrame> = None;
            for f in frames.values() {
                if let Some(p) = prev
                    && f.header.tick == p.header.tick + 1
                    && f.header.stamp_ns > p.header.stamp_ns
                {
                    gaps.push(f.header.stamp_ns - p.header.stamp_ns);
                }
                prev = Some(f);
            }
        }
        if gaps.is_empty() {
            return None;
        }
        let mid = gaps.len() / 2;
        let (_, median, _) = gaps.select_nth_unstable(mid);
        Some(f64::from(shared_types::physical::FRAME_DT_S) * 1e9 / *median as f64)
    }
}

fn decode<T: DeserializeOwned + Validate>(data: &[u8], limits: &shared_types::Limits) -> Option<T> {
    let m: T = serde_json::from_slice(data).ok()?;
    m.validate(limits).ok()?;
    Some(m)
}

/// Reads `path` into typed samples; invalid samples are skipped and counted.
pub fn read_recorded(path: &Path) -> Result<Recorded, PlaybackError> {
    let shown = path.display().to_string();
    let reading = crate::inspect::read_messages(path)?;
    let brief = reading
        .messages
        .iter()
        .filter(|(topic, _)| topic == "/elhplan/brief")
        .find_map(|(_, data)| decode::<TaskBrief>(data, &shared_types::Limits::MAX))
        .ok_or_else(|| PlaybackError::NoBrief(shown.clone()))?;
    let limits = brief.limits();
    let n = usize::from(brief.robots);
    let mut rec = Recorded {
        brief,
        frames: vec![BTreeMap::new(); n],
        statuses: BTreeMap::new(),
        motor: vec![BTreeMap::new(); n],
        provenance: reading.provenance,
        skipped: 0,
        cut: reading.cut,
    };
    for (topic, data) in &reading.messages {
        let robot = topic
            .strip_prefix("/elhplan/robot")
            .and_then(|rest| rest.split('/').next())
            .and_then(|r| r.parse::<usize>().ok());
        match (robot, topic.rsplit('/').next()) {
            (Some(r), Some("sensor")) if r < n => match decode::<SensorFrame>(data, &limits) {
                Some(f) => {
                    rec.frames[r].entry(f.header.tick).or_insert(f);
                }
                None => rec.skipped += 1,
            },
            (Some(r), Some("motor")) if r < n => match decode::<MotorCommand>(data, &limits) {
                Some(c) if c.flags & motor_flags::KEEPALIVE != 0 => {}
                Some(c) => {
                    rec.motor[r].insert(c.header.tick, c);
                }
                None => rec.skipped += 1,
            },
            (None, _) if topic == "/elhplan/status" => {
                match decode::<EpisodeStatus>(data, &limits) {
                    Some(s) => {
                        rec.statuses.insert(s.header.tick, s);
                    }
                    None => rec.skipped += 1,
                }
            }
            _ => {}
        }
    }
    if let Some(r) = rec.frames.iter().position(BTreeMap::is_empty) {
        return Err(PlaybackError::NoFrames {
            path: shown,
            robot: r as u8,
        });
    }
    Ok(rec)
}
