//! `elhplan replay FILE.mcap` (bag play): the recorded HAL provider's side
//! of a run (brief, frames, status) served tick by tick by the simulator's
//! own server ([`sim::SimServer`] over a [`ReplayWorld`]), so the
//! unchanged agents and coordinator run against a recorded session with no
//! simulator or robot. Each tick the commands the agents send are compared
//! with the ones recorded then: a lockstep recording replayed with the
//! same planner gives the same commands, tick for tick; another planner
//! shows what it would have commanded (the recorded world does not react
//! to it).

use record::Recorded;
use serde::{Deserialize, Serialize};
use shared_types::{EpisodeStatus, Header, Limits, MotorCommand, SensorFrame, TaskBrief};
use std::sync::{Arc, Mutex};

/// The file in the episode folder that holds the comparison.
pub const FILE_NAME: &str = "replay.json";

/// How the replayed commands compare with the recorded ones.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    /// Ticks replayed.
    pub ticks: u64,
    /// Robot-ticks with a recorded command to compare with.
    pub compared: u64,
    /// Of those, the same command (header aside).
    pub equal: u64,
    /// Robot-ticks the recording had no command for.
    pub unrecorded: u64,
    /// Robot-ticks whose frame the recording lacked (the last one held).
    pub frames_held: u64,
    /// The first difference: tick, robot, recorded vs replayed.
    pub first_difference: Option<(u64, u8, String)>,
}

impl Comparison {
    /// Whether every compared command was the same.
    pub fn identical(&self) -> bool {
        self.compared > 0 && self.compared == self.equal
    }
}

/// A recording as a world the HAL server steps: each tick's frames are the
/// recorded ones, whatever the commands.
pub struct ReplayWorld {
    rec: Recorded,
    tick: u64,
    last_tick: u64,
    current: Vec<SensorFrame>,
    status: EpisodeStatus,
    limits: Limits,
    out: Arc<Mutex<Comparison>>,
}

impl std::fmt::Debug for ReplayWorld {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ReplayWorld")
            .field("tick", &self.tick)
            .finish_non_exhaustive()
    }
}

/// What the robot is told: the command without its header, and without
/// the keepalive mark (in realtime a keepalive of a stop is that stop).
fn without_header(c: &MotorCommand) -> MotorCommand {
    MotorCommand {
        header: Header::default(),
        flags: c.flags & !shared_types::motor_flags::KEEPALIVE,
        ..*c
    }
}

impl ReplayWorld {
    /// Starts at the first recorded tick; `out` receives the comparison as
    /// the replay goes (the server owns the world).
    pub fn new(rec: Recorded, out: Arc<Mutex<Comparison>>) -> ReplayWorld {
        let first = rec
            .frames
            .iter()
            .filter_map(|f| f.keys().next().copied())
            .min()
            .unwrap_or(0);
        let last_tick = rec
            .frames
            .iter()
            .filter_map(|f| f.keys().next_back().copied())
            .max()
            .unwrap_or(0);
        let current = rec
            .frames
            .iter()
            .map(|f| f.values().next().cloned().unwrap_or_default())
            .collect();
        let limits = rec.brief.limits();
        let mut w = ReplayWorld {
            status: EpisodeStatus {
                horizon: rec.brief.horizon,
                robots: rec.brief.robots,
                finished_tick: u32::MAX,
                ..EpisodeStatus::default()
            },
            rec,
            tick: first,
            last_tick,
            current,
            limits,
            out,
        };
        w.load_frames();
        w
    }

    fn load_frames(&mut self) {
        let t = self.tick;
        let mut held = 0;
        for (r, frames) in self.rec.frames.iter().enumerate() {
            match frames.get(&t) {
                Some(f) => self.current[r] = f.clone(),
                None => {
                    held += 1;
                    self.current[r].header.tick = t;
                }
            }
        }
        if let Ok(mut c) = self.out.lock() {
            c.frames_held += held;
        }
    }
}

impl sim::Stepper for ReplayWorld {
    fn robot_count(&self) -> usize {
        self.current.len()
    }

    fn brief(&self) -> TaskBrief {
        self.rec.brief.clone()
    }

    fn tick(&self) -> u64 {
        self.tick
    }

    fn frames(&self) -> &[SensorFrame] {
        &self.current
    }

    fn limits(&self) -> Limits {
        self.limits
    }

    fn position(&self, r: usize) -> [f32; 2] {
        self.current
            .get(r)
            .map_or([0.0; 2], |f| [f.pose.x, f.pose.y])
    }

    fn step(&mut self, commands: &[MotorCommand]) {
        let t = self.tick;
        if let Ok(mut c) = self.out.lock() {
            c.ticks += 1;
            for (r, cmd) in commands.iter().enumerate() {
                match self.rec.motor.get(r).and_then(|m| m.get(&t)) {
                    Some(want) => {
                        c.compared += 1;
                        if without_header(want) == without_header(cmd) {
                            c.equal += 1;
                        } else if c.first_difference.is_none() {
                            c.first_difference = Some((
                                t,
                                r as u8,
                                format!(
                                    "recorded mode {} flags {:#x} v ({:.3}, {:.3}, {:.3}) skill {:?}, \
                                     replayed mode {} flags {:#x} v ({:.3}, {:.3}, {:.3}) skill {:?}",
                                    want.mode,
                                    want.flags,
                                    want.vx,
                                    want.vy,
                                    want.wz,
                                    want.skill,
                                    cmd.mode,
                                    cmd.flags,
                                    cmd.vx,
                                    cmd.vy,
                                    cmd.wz,
                                    cmd.skill
                                ),
                            ));
                        }
                    }
                    None => c.unrecorded += 1,
                }
            }
        }
        if let Some((_, s)) = self.rec.statuses.range(..=t).next_back() {
            self.status = *s;
        }
        self.tick += 1;
        if self.tick > self.last_tick {
            // the recording ends here (finished, or cut off): so does the replay
            self.status.done = 1;
        }
        self.load_frames();
    }

    fn status(&self) -> &EpisodeStatus {
        &self.status
    }

    fn done(&self) -> bool {
        self.status.done == 1 || self.tick > self.last_tick
    }
}
