//! The fleet as the provider knows it from ROS 2: each robot's pose in the
//! REP 105 `map` frame (odometry through `map → <ns>/odom` on `/tf`), its
//! hands and skill results, and what its detector saw, associated with the
//! site's object ids. Pure state, no DDS: the node in `main.rs` feeds it
//! messages and reads frames from it, so every rule here is unit-tested.
//!
//! Association rule: a detection of class `C` (the class name as the site
//! names classes) is the movable object of class `C` whose last known
//! position is nearest, among those not given to an earlier detection of
//! the same message and not in this robot's hands. A detection of a class
//! the catalogue does not know, of a class the site has no movable object
//! of, or beyond the site's objects of that class, is counted and ignored.

use crate::msgs::{Detection3DArray, Odometry, Pose as RosPose, TfMessage};
use elhplan_site::SiteIds;
use iceoryx2_bb_container::vector::Vector as _;
use shared_types::catalog::class_id;
use shared_types::physical::{FRAME_DT_S, ROBOT_SPEED_MPS, ROOM_INSET_M};
use shared_types::{
    Header, MAX_CARRIED, MAX_SEEN, Relation, SeenObject, SensorFrame, SkillKind, SkillResult,
    TaskBrief, seen_flags,
};
use std::time::{Duration, Instant};

/// Odometry older than this many frame periods holds the robot still (at
/// 10 Hz, 0.3 s: a driver publishing at 1 Hz instead of 20 is caught at
/// once).
pub const STALE_FRAMES: u32 = 3;
/// A pose farther than this from where the robot could have driven since
/// the last one is a jump: the robot is held until poses agree again.
pub const JUMP_SLACK_M: f32 = 0.5;
/// Consecutive agreeing poses after a jump (2 s at 10 Hz) that make it the new position
/// (a re-localisation, not a glitch).
pub const JUMP_SETTLE: u32 = 20;

/// A planar pose in `map`: what the HAL needs of a robot's 6-DoF one.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Planar {
    /// East, metres.
    pub x: f32,
    /// North, metres.
    pub y: f32,
    /// Heading, radians, counter-clockwise from +x.
    pub yaw: f32,
}

impl Planar {
    fn of(p: &RosPose) -> Option<Planar> {
        let v = [p.position.x, p.position.y];
        if !v.iter().all(|v| v.is_finite()) || !p.orientation.is_finite() {
            return None;
        }
        Some(Planar {
            x: p.position.x as f32,
            y: p.position.y as f32,
            yaw: p.orientation.yaw() as f32,
        })
    }

    /// `self ∘ local`: a pose given in this pose's frame, in the parent's.
    pub fn compose(&self, local: &Planar) -> Planar {
        let (s, c) = self.yaw.sin_cos();
        Planar {
            x: self.x + c * local.x - s * local.y,
            y: self.y + s * local.x + c * local.y,
            yaw: self.yaw + local.yaw,
        }
    }
}

/// Why a robot is held still, as its warning names it.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Hold {
    /// No odometry yet.
    NoPose,
    /// The newest odometry is older than [`STALE_FRAMES`] frames.
    Stale,
    /// The newest odometry jumped; waiting for it to settle.
    Jump,
}

impl std::fmt::Display for Hold {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Hold::NoPose => "no odometry yet",
            Hold::Stale => "odometry stale",
            Hold::Jump => "pose jumped",
        })
    }
}

/// What a message was refused for (each counted, and warned once per
/// robot and kind).
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
pub enum Bad {
    /// NaN or infinite numbers.
    #[error("non-finite pose")]
    NonFinite,
    /// A frame this provider cannot place in `map`.
    #[error("unknown frame")]
    UnknownFrame,
    /// A jump beyond what the robot can drive.
    #[error("pose jump")]
    Jump,
    /// A first pose, or a jump that settled, outside every room of the
    /// site: a re-localisation to a wrong place, not taken.
    #[error("pose outside every room of the site")]
    OffMap,
}

/// Counters of what the fleet sent that was refused or ignored.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FleetCounters {
    /// Odometry with NaN or infinities.
    pub non_finite: u64,
    /// Odometry or detections in a frame not placeable in `map`.
    pub unknown_frame: u64,
    /// Pose jumps.
    pub jumps: u64,
    /// First poses or settled jumps outside every room, refused.
    pub off_map: u64,
    /// Detections of a class the catalogue does not know.
    pub unknown_class: u64,
    /// Detections beyond the site's objects of their class.
    pub extra: u64,
}

/// One movable object as the provider last knew it.
#[derive(Clone, Copy, Debug)]
struct Known {
    pos: [f32; 3],
    held_by: Option<u8>,
    inside: u16,
}

#[derive(Clone, Debug)]
struct Robot {
    prefix: String,
    map_from_odom: Option<Planar>,
    pose: Option<Planar>,
    pose_at: Option<Instant>,
    jump: Option<(Planar, u32)>,
    held: [u16; 2],
    skill_seq: u32,
    skill_result: u8,
    distance: f32,
    seen: Vec<SeenObject>,
}

/// The fleet: per robot its pose, hands and sight; per movable object where
/// it was last seen.
#[derive(Clone, Debug)]
pub struct Fleet {
    robots: Vec<Robot>,
    objects: Vec<Known>,
    ids: SiteIds,
    brief: TaskBrief,
    speedup: f32,
    /// Per object id: given to a detection of the message being read
    /// (allocated once, cleared per message).
    taken: Vec<bool>,
    /// What was refused so far.
    pub counters: FleetCounters,
}

impl Fleet {
    /// The fleet of a site: `namespaces` in robot order (`/robot0`), the
    /// objects where the site expects them (`start`, one per movable object
    /// in the site's order), the run's `speedup` (1 for real robots).
    pub fn new(
        brief: &TaskBrief,
        ids: SiteIds,
        namespaces: &[String],
        start: &[[f32; 3]],
        speedup: f64,
    ) -> Fleet {
        let count = ids.len();
        let furniture = (0..count).filter(|&i| ids.is_furniture(i as u16)).count();
        let mut objects = vec![
            Known {
                pos: [f32::NAN; 3],
                held_by: None,
                inside: u16::MAX,
            };
            ids.len()
        ];
        for (k, p) in start.iter().enumerate() {
            if let Some(o) = objects.get_mut(furniture + k) {
                o.pos = *p;
            }
        }
        Fleet {
            robots: namespaces
                .iter()
                .map(|ns| Robot {
                    prefix: format!("{}/", ns.trim_start_matches('/')),
                    map_from_odom: None,
                    pose: None,
                    pose_at: None,
                    jump: None,
                    held: [u16::MAX; 2],
                    skill_seq: 0,
                    skill_result: SkillResult::None.tag(),
                    distance: 0.0,
                    seen: Vec::with_capacity(MAX_SEEN),
                })
                .collect(),
            objects,
            ids,
            brief: brief.clone(),
            speedup: speedup as f32,
            taken: vec![false; count],
            counters: FleetCounters::default(),
        }
    }

    /// Robots in the fleet.
    pub fn len(&self) -> usize {
        self.robots.len()
    }

    /// Whether the fleet has no robot.
    pub fn is_empty(&self) -> bool {
        self.robots.is_empty()
    }

    /// The site's ids (names of what skills act on).
    pub fn ids(&self) -> &SiteIds {
        &self.ids
    }

    fn is_frame(&self, r: usize, frame: &str, name: &str) -> bool {
        let frame = frame.trim_start_matches('/');
        frame == name
            || frame
                .strip_prefix(self.robots[r].prefix.as_str())
                .is_some_and(|f| f == name)
    }

    /// `/tf` or `/tf_static`: keeps each robot's `map → <ns>/odom`.
    pub fn on_tf(&mut self, tf: &TfMessage) {
        for t in &tf.transforms {
            if t.header.frame_id.trim_start_matches('/') != "map" {
                continue;
            }
            for r in 0..self.robots.len() {
                if !self.is_frame(r, &t.child_frame_id, "odom") {
                    continue;
                }
                let p = RosPose {
                    position: t.transform.translation,
                    orientation: t.transform.rotation,
                };
                match Planar::of(&p) {
                    Some(p) => self.robots[r].map_from_odom = Some(p),
                    None => self.counters.non_finite += 1,
                }
            }
        }
    }

    /// One odometry message of robot `r`: the pose in `map`, unless it is
    /// not finite, in a frame that cannot be placed, or a jump.
    pub fn on_odom(&mut self, r: usize, odom: &Odometry, now: Instant) -> Result<(), Bad> {
        let Some(local) = Planar::of(&odom.pose.pose) else {
            self.counters.non_finite += 1;
            return Err(Bad::NonFinite);
        };
        let pose = if self.is_frame(r, &odom.header.frame_id, "map") {
            local
        } else if self.is_frame(r, &odom.header.frame_id, "odom") {
            match self.robots[r].map_from_odom {
                Some(t) => t.compose(&local),
                None => {
                    // not refused: the transform may come next
                    return Ok(());
                }
            }
        } else {
            self.counters.unknown_frame += 1;
            return Err(Bad::UnknownFrame);
        };
        let speedup = self.speedup;
        // A pose the robot did not drive to (its first, or a jump about to
        // settle) must lie in a room of the site: otherwise the agents
        // would plan from a place the map does not have.
        let off_map = self.room_of(pose.x, pose.y, 0.0) == u8::MAX;
        let robot = &mut self.robots[r];
        if robot.pose.is_none() && off_map {
            self.counters.off_map += 1;
            return Err(Bad::OffMap);
        }
        if let (Some(old), Some(at)) = (robot.pose, robot.pose_at) {
            let dt = now.saturating_duration_since(at).as_secs_f32();
            let reach = ROBOT_SPEED_MPS * 2.0 * dt * speedup + JUMP_SLACK_M;
            let d = (pose.x - old.x).hypot(pose.y - old.y);
            if d > reach {
                // a jump: hold until the new position has been reported
                // JUMP_SETTLE times in agreement
                let settled = match robot.jump {
                    Some((p, n)) if (p.x - pose.x).hypot(p.y - pose.y) <= JUMP_SLACK_M => {
                        robot.jump = Some((pose, n + 1));
                        n + 1 >= JUMP_SETTLE
                    }
                    _ => {
                        robot.jump = Some((pose, 1));
                        self.counters.jumps += 1;
                        false
                    }
                };
                if !settled {
                    return Err(Bad::Jump);
                }
                if off_map {
                    // held: the jump stays unsettled until a pose in a room
                    robot.jump = Some((pose, 0));
                    self.counters.off_map += 1;
                    return Err(Bad::OffMap);
                }
            } else {
                robot.distance += d;
            }
        }
        robot.jump = None;
        robot.pose = Some(pose);
        robot.pose_at = Some(now);
        Ok(())
    }

    /// Why robot `r` must be held still now, if it must.
    pub fn hold(&self, r: usize, now: Instant) -> Option<Hold> {
        let robot = &self.robots[r];
        if robot.jump.is_some() {
            return Some(Hold::Jump);
        }
        let stale = frame_period(f64::from(self.speedup)) * STALE_FRAMES;
        match robot.pose_at {
            None => Some(Hold::NoPose),
            Some(at) if now.saturating_duration_since(at) > stale => Some(Hold::Stale),
            Some(_) => None,
        }
    }

    /// When robot `r`'s pose was last taken from its odometry: a frame
    /// waits for a sample newer than when it fell due.
    pub fn pose_at(&self, r: usize) -> Option<Instant> {
        self.robots.get(r).and_then(|x| x.pose_at)
    }

    /// Robot `r`'s pose in `map`, if it has one.
    pub fn pose(&self, r: usize) -> Option<Planar> {
        self.robots[r].pose
    }

    fn room_of(&self, x: f32, y: f32, inset: f32) -> u8 {
        self.brief
            .rooms
            .iter()
            .find(|r| {
                x >= r.min_x + inset
                    && x <= r.max_x - inset
                    && y >= r.min_y + inset
                    && y <= r.max_y - inset
            })
            .map_or(u8::MAX, |r| r.id)
    }

    /// One detections message of robot `r`: replaces what it sees.
    pub fn on_detections(&mut self, r: usize, det: &Detection3DArray) -> Result<(), Bad> {
        let Some(pose) = self.robots[r].pose else {
            return Ok(()); // nothing can be placed before the robot is
        };
        let mut seen = std::mem::take(&mut self.robots[r].seen);
        seen.clear();
        let mut bad = None;
        self.taken.fill(false);
        for d in &det.detections {
            let Some(h) = d.results.first() else { continue };
            let frame = if d.header.frame_id.is_empty() {
                &det.header.frame_id
            } else {
                &d.header.frame_id
            };
            let Some(local) = Planar::of(&h.pose.pose) else {
                self.counters.non_finite += 1;
                bad = Some(Bad::NonFinite);
                continue;
            };
            let at = if self.is_frame(r, frame, "map") {
                local
            } else if self.is_frame(r, frame, "base_link") {
                pose.compose(&local)
            } else {
                self.counters.unknown_frame += 1;
                bad = Some(Bad::UnknownFrame);
                continue;
            };
            let z = h.pose.pose.position.z as f32;
            let Some(class) = class_id(&h.hypothesis.class_id) else {
                self.counters.unknown_class += 1;
                continue;
            };
            let mut best: Option<(u16, f32)> = None;
            for id in 0..self.ids.len() as u16 {
                if self.ids.is_furniture(id) || self.ids.class(id) != Some(class.0) {
                    continue;
                }
                let o = &self.objects[usize::from(id)];
                if self.taken[usize::from(id)] || o.held_by == Some(r as u8) {
                    continue;
                }
                let dist = if o.pos[0].is_finite() {
                    (o.pos[0] - at.x).hypot(o.pos[1] - at.y)
                } else {
                    f32::MAX
                };
                if best.is_none_or(|(_, b)| dist < b) {
                    best = Some((id, dist));
                }
            }
            let Some((id, _)) = best else {
                self.counters.extra += 1;
                continue;
            };
            self.taken[usize::from(id)] = true;
            self.objects[usize::from(id)].pos = [at.x, at.y, z];
            if seen.len() < MAX_SEEN {
                seen.push(self.seen_object(id, at.x, at.y, z, r));
            }
        }
        self.robots[r].seen = seen;
        bad.map_or(Ok(()), Err)
    }

    fn seen_object(&self, id: u16, x: f32, y: f32, z: f32, r: usize) -> SeenObject {
        let known = self.objects[usize::from(id)];
        let other = known.held_by.is_some_and(|h| usize::from(h) != r);
        let on = self
            .brief
            .furniture
            .iter()
            .find(|f| {
                x >= f.min_x && x <= f.max_x && y >= f.min_y && y <= f.max_y && z >= f.top_z - 0.15
            })
            .map_or(u16::MAX, |f| f.id);
        let inside = known.inside;
        let class = self.ids.class(id).unwrap_or(0);
        let at_goal = self.brief.goals.iter().any(|g| {
            g.class == class
                && ((g.relation == Relation::On.tag() && g.location == on)
                    || (g.relation == Relation::Inside.tag() && g.location == inside))
        });
        let mut flags = 0;
        if other {
            flags |= seen_flags::HELD_BY_OTHER;
        }
        if at_goal {
            flags |= seen_flags::AT_GOAL;
        }
        SeenObject {
            id,
            class,
            room: if other {
                u8::MAX
            } else {
                self.room_of(x, y, 0.0)
            },
            flags,
            inside,
            on: if inside == u16::MAX { on } else { u16::MAX },
            _pad: 0,
            x,
            y,
            z,
        }
    }

    /// Robot `r`'s skill request `seq` came back: its result code and what
    /// its hands hold afterwards (site names; unknown names count as empty).
    pub fn skill_done(
        &mut self,
        r: usize,
        seq: u32,
        kind: SkillKind,
        target: u16,
        code: u8,
        held: &[String],
    ) {
        let before = self.robots[r].held;
        let mut hands = [u16::MAX; 2];
        for (slot, name) in hands.iter_mut().zip(held) {
            *slot = self.ids.id(name).unwrap_or(u16::MAX);
        }
        let pos = self.robots[r].pose.unwrap_or_default();
        for id in before
            .iter()
            .filter(|id| **id != u16::MAX && !hands.contains(id))
        {
            // left the hand: where the robot put it
            if let Some(o) = self.objects.get_mut(usize::from(*id)) {
                o.held_by = None;
                o.pos = [pos.x, pos.y, o.pos[2]];
                o.inside = if code == SkillResult::Ok.tag() && kind == SkillKind::PutIn {
                    target
                } else {
                    u16::MAX
                };
            }
        }
        for id in hands.iter().filter(|id| **id != u16::MAX) {
            if let Some(o) = self.objects.get_mut(usize::from(*id)) {
                o.held_by = Some(r as u8);
                o.inside = u16::MAX;
            }
        }
        let robot = &mut self.robots[r];
        robot.held = hands;
        robot.skill_seq = seq;
        robot.skill_result = code;
    }

    /// Robot `r`'s frame for `tick`, once it has a pose.
    pub fn frame(&self, r: usize, tick: u64) -> Option<SensorFrame> {
        let robot = &self.robots[r];
        let pose = robot.pose?;
        let mut f = SensorFrame {
            header: Header::new(u32::MAX, 0, tick),
            robot: r as u8,
            room: self.room_of(pose.x, pose.y, ROOM_INSET_M),
            skill_result: robot.skill_result,
            safety: 0,
            skill_seq: robot.skill_seq,
            held: robot.held,
            carried: [u16::MAX; MAX_CARRIED],
            distance_m: robot.distance,
            ..SensorFrame::default()
        };
        f.pose.x = pose.x;
        f.pose.y = pose.y;
        f.pose.yaw = pose.yaw;
        for s in robot.seen.iter().filter(|s| !robot.held.contains(&s.id)) {
            if f.visible.push(*s).is_err() {
                break;
            }
        }
        Some(f)
    }

    /// What robot `r`'s hands hold, by site name (empty: nothing).
    pub fn held_names(&self, r: usize) -> Vec<String> {
        self.robots[r]
            .held
            .iter()
            .map(|&id| self.ids.name(id).unwrap_or_default().to_string())
            .collect()
    }

    /// Distance robot `r` drove so far, metres.
    pub fn distance_m(&self, r: usize) -> f32 {
        self.robots[r].distance
    }
}

/// The body-frame twist (REP 103: x forward, y left) of a `map`-frame
/// velocity for a robot heading `yaw`.
pub fn body_velocity(vx: f32, vy: f32, yaw: f32) -> (f32, f32) {
    let (s, c) = yaw.sin_cos();
    (c * vx + s * vy, -s * vx + c * vy)
}

/// Frames per wall second at `speedup`.
pub fn frame_period(speedup: f64) -> Duration {
    Duration::from_secs_f64(f64::from(FRAME_DT_S) / speedup)
}

#[cfg(test)]
mod tests;
