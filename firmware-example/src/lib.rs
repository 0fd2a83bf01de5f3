//! One job: the world of an example robot firmware, `#![no_std]` and
//! heap-free on the wire core alone. A kinematic fake robot team in one
//! kitchen (no physics: bases integrate their velocity, skills check reach
//! and hands), with the same deadman every HAL provider applies, on its
//! own clock, because a stop cannot cross a dead link.
//!
//! It knows where its objects are, so it can report honest progress
//! (`EpisodeStatus`) against the goal it was built with; see
//! `shared-types/wire/protocol.md` ("Behind a bridge").

#![no_std]

use shared_types::catalog::{CLASSES, RoomKind};
use shared_types::deadman::{Guard, Verdict};
use shared_types::physical::{FRAME_DT_S, REACH_M, ROBOT_RADIUS_M, ROOM_INSET_M, SENSOR_RANGE_M};
use shared_types::vec::Vector;
use shared_types::{
    ClockMode, EpisodeStatus, FurnitureInfo, GoalInfo, Header, Limits, MAX_ROBOTS, MAX_SPEED,
    MotionMode, MotorCommand, Relation, RoomInfo, SeenObject, SensorFrame, SkillKind, SkillResult,
    SuiteKind, TaskBrief, Validate, motor_flags, seen_flags,
};

/// Header `source` of everything the firmware publishes (as the sim's).
pub const SOURCE: u32 = u32::MAX;
/// Episode horizon, frames.
pub const HORIZON: u32 = 3000;
/// The kitchen: x 0..6 m, y 0..5 m.
const ROOM: [f32; 4] = [0.0, 0.0, 6.0, 5.0];
/// Object 0: the dinner table (the goal location); object 1: an apple.
const TABLE: u16 = 0;
const APPLE: u16 = 1;
const OBJECTS: usize = 2;

/// Index of a class in the catalogue by its canonical name.
fn class_of(name: &str) -> u16 {
    CLASSES.iter().position(|c| c.name == name).unwrap_or(0) as u16
}

fn sqrt(x: f32) -> f32 {
    // Newton on f32 is plenty for a kinematic fake; no libm needed here.
    if x <= 0.0 {
        return 0.0;
    }
    let mut g = if x > 1.0 { x } else { 1.0 };
    for _ in 0..20 {
        g = 0.5 * (g + x / g);
    }
    g
}

#[derive(Clone, Copy, Debug)]
struct Robot {
    pos: [f32; 2],
    yaw: f32,
    hands: [u16; 2],
    cmd: MotorCommand,
    skill_seq: u32,
    skill_result: u8,
    distance: f32,
}

#[derive(Clone, Copy, Debug)]
struct Obj {
    pos: [f32; 3],
    /// Robot holding it, or `u8::MAX`.
    held_by: u8,
    /// Furniture it lies on, or `u16::MAX`.
    on: u16,
}

/// The whole far-side world: robots, objects, goal, clock, deadman.
#[derive(Clone, Debug)]
pub struct World {
    robots: [Robot; MAX_ROBOTS],
    team: usize,
    objs: [Obj; OBJECTS],
    tick: u64,
    seq: u64,
    guard: Guard,
    finished: Option<u64>,
    /// Motor commands refused by validation.
    pub rejected: u64,
}

impl World {
    /// The demo kitchen with `robots` (1..=4) robots along the south wall,
    /// the apple by the north wall and the table in the east half.
    pub fn demo(robots: usize) -> World {
        let team = robots.clamp(1, 4);
        let idle = Robot {
            pos: [1.0, 1.0],
            yaw: 0.0,
            hands: [u16::MAX; 2],
            cmd: MotorCommand::default(),
            skill_seq: 0,
            skill_result: SkillResult::None.tag(),
            distance: 0.0,
        };
        let mut rs = [idle; MAX_ROBOTS];
        for (i, r) in rs.iter_mut().enumerate().take(team) {
            r.pos = [1.0 + i as f32 * 0.8, 0.8];
            r.cmd.robot = i as u8;
        }
        World {
            robots: rs,
            team,
            objs: [
                Obj {
                    pos: [4.5, 2.5, 0.0],
                    held_by: u8::MAX,
                    on: u16::MAX,
                },
                Obj {
                    pos: [1.2, 4.2, 0.04],
                    held_by: u8::MAX,
                    on: u16::MAX,
                },
            ],
            tick: 0,
            seq: 0,
            guard: Guard::new(team),
            finished: None,
            rejected: 0,
        }
    }

    /// Robots in the team.
    pub fn team(&self) -> usize {
        self.team
    }

    /// Current tick.
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// Distance robot `r` has driven so far, metres (0 for no such robot):
    /// what a host compares across a link blackout.
    pub fn distance_m(&self, r: usize) -> f32 {
        self.robots.get(r).map_or(0.0, |robot| robot.distance)
    }

    fn table_box(&self) -> [f32; 4] {
        let h = CLASSES[class_of("dinnertable") as usize].half_extents;
        let c = self.objs[TABLE as usize].pos;
        [c[0] - h[0], c[1] - h[1], c[0] + h[0], c[1] + h[1]]
    }

    fn table_top(&self) -> f32 {
        2.0 * CLASSES[class_of("dinnertable") as usize].half_extents[2]
    }

    /// What the bridge publishes as the run's brief (the firmware's map and
    /// goal; it is sent to the bridge as a file, not over the link).
    pub fn brief(&self) -> TaskBrief {
        let mut b = TaskBrief {
            header: Header::stamped(SOURCE, 1, 0, 0),
            suite: SuiteKind::Household.tag(),
            robots: self.team as u8,
            clock: ClockMode::Realtime.tag(),
            objects: OBJECTS as u16,
            horizon: HORIZON,
            seed: 0,
            ..TaskBrief::default()
        };
        let _ = b.rooms.push(RoomInfo {
            id: 0,
            kind: RoomKind::Kitchen as u8,
            min_x: ROOM[0],
            min_y: ROOM[1],
            max_x: ROOM[2],
            max_y: ROOM[3],
            ..RoomInfo::default()
        });
        let t = self.table_box();
        let _ = b.furniture.push(FurnitureInfo {
            id: TABLE,
            class: class_of("dinnertable"),
            room: 0,
            min_x: t[0],
            min_y: t[1],
            max_x: t[2],
            max_y: t[3],
            top_z: self.table_top(),
            ..FurnitureInfo::default()
        });
        let _ = b.goals.push(GoalInfo {
            relation: Relation::On.tag(),
            class: class_of("apple"),
            count: 1,
            location: TABLE,
            ..GoalInfo::default()
        });
        b
    }

    /// A motor command from the link: validated, then the robot's newest.
    pub fn command(&mut self, cmd: &MotorCommand) -> Result<(), shared_types::WireError> {
        let limits = Limits {
            robots: self.team as u8,
            objects: OBJECTS as u16,
            rooms: 1,
        };
        if let Err(e) = cmd.validate(&limits) {
            self.rejected += 1;
            return Err(e);
        }
        let r = cmd.robot as usize;
        self.robots[r].cmd = *cmd;
        self.guard.received(r, self.tick);
        Ok(())
    }

    /// Latches the operator stop forwarded by the bridge.
    pub fn set_estop(&mut self, engaged: bool) {
        self.guard.set_estop(engaged);
    }

    /// Deadman expiries so far (all robots).
    pub fn deadman_expiries(&self) -> u64 {
        self.guard.expirations()
    }

    /// One frame of `FRAME_DT_S`: deadman, motion, skills. Returns the
    /// robots whose command expired just now (bit `r`), for the log.
    pub fn step(&mut self) -> u32 {
        let mut expired = 0u32;
        for r in 0..self.team {
            let mut cmd = self.robots[r].cmd;
            if cmd.flags & motor_flags::KEEPALIVE != 0 {
                cmd.mode = MotionMode::Stop.tag(); // realtime: a keepalive is a stop
            }
            if self
                .guard
                .filter(r, self.tick, self.robots[r].pos, &mut cmd)
                == Verdict::Expired
            {
                expired |= 1 << r;
            }
            self.drive(r, &cmd);
            if cmd.skill.seq > self.robots[r].skill_seq {
                let res = self.skill(r, &cmd);
                self.robots[r].skill_seq = cmd.skill.seq;
                self.robots[r].skill_result = res.tag();
            }
            self.guard.moved(r, self.robots[r].pos);
        }
        self.tick += 1;
        if self.finished.is_none() && self.satisfied() >= 1 {
            self.finished = Some(self.tick);
        }
        expired
    }

    fn drive(&mut self, r: usize, cmd: &MotorCommand) {
        let robot = &mut self.robots[r];
        let (mut vx, mut vy) = match MotionMode::from_tag(cmd.mode) {
            Some(MotionMode::Velocity) => (cmd.vx, cmd.vy),
            Some(MotionMode::Waypoint) => {
                let (dx, dy) = (cmd.vx - robot.pos[0], cmd.vy - robot.pos[1]);
                let d = sqrt(dx * dx + dy * dy);
                let v = (d / FRAME_DT_S).min(MAX_SPEED);
                if d > 1e-4 {
                    (dx / d * v, dy / d * v)
                } else {
                    (0.0, 0.0)
                }
            }
            _ => (0.0, 0.0),
        };
        let speed = sqrt(vx * vx + vy * vy);
        if speed > MAX_SPEED {
            vx *= MAX_SPEED / speed;
            vy *= MAX_SPEED / speed;
        }
        let m = ROBOT_RADIUS_M;
        let before = robot.pos;
        robot.pos[0] = (robot.pos[0] + vx * FRAME_DT_S).clamp(ROOM[0] + m, ROOM[2] - m);
        robot.pos[1] = (robot.pos[1] + vy * FRAME_DT_S).clamp(ROOM[1] + m, ROOM[3] - m);
        robot.yaw += cmd.wz * FRAME_DT_S;
        let (dx, dy) = (robot.pos[0] - before[0], robot.pos[1] - before[1]);
        robot.distance += sqrt(dx * dx + dy * dy);
    }

    fn reach(&self, r: usize, id: u16) -> f32 {
        let p = self.robots[r].pos;
        if id == TABLE {
            let b = self.table_box();
            let dx = (b[0] - p[0]).max(p[0] - b[2]).max(0.0);
            let dy = (b[1] - p[1]).max(p[1] - b[3]).max(0.0);
            return sqrt(dx * dx + dy * dy);
        }
        let o = self.objs[id as usize].pos;
        let (dx, dy) = (o[0] - p[0], o[1] - p[1]);
        sqrt(dx * dx + dy * dy)
    }

    fn skill(&mut self, r: usize, cmd: &MotorCommand) -> SkillResult {
        let target = cmd.skill.target;
        if target as usize >= OBJECTS {
            return SkillResult::UnknownObject;
        }
        match SkillKind::from_tag(cmd.skill.kind) {
            Some(SkillKind::Grasp) => {
                if target == TABLE {
                    return SkillResult::WrongTarget;
                }
                let o = self.objs[target as usize];
                if o.held_by == r as u8 {
                    return SkillResult::Ok;
                }
                if o.held_by != u8::MAX {
                    return SkillResult::HeldByOther;
                }
                if self.reach(r, target) > REACH_M {
                    return SkillResult::OutOfReach;
                }
                let Some(hand) = self.robots[r].hands.iter().position(|&h| h == u16::MAX) else {
                    return SkillResult::HandsFull;
                };
                self.robots[r].hands[hand] = target;
                self.objs[target as usize].held_by = r as u8;
                self.objs[target as usize].on = u16::MAX;
                SkillResult::Ok
            }
            Some(SkillKind::PutOn) => {
                if target != TABLE {
                    return SkillResult::WrongTarget;
                }
                let hands = self.robots[r].hands;
                let want = cmd.skill.object;
                let Some(hand) = hands
                    .iter()
                    .position(|&h| h != u16::MAX && (want == u16::MAX || h == want))
                else {
                    return SkillResult::NotHeld;
                };
                if self.reach(r, TABLE) > REACH_M {
                    return SkillResult::OutOfReach;
                }
                let id = hands[hand];
                let b = self.table_box();
                let p = self.robots[r].pos;
                let top = self.table_top();
                let o = &mut self.objs[id as usize];
                o.pos = [
                    p[0].clamp(b[0] + 0.1, b[2] - 0.1),
                    p[1].clamp(b[1] + 0.1, b[3] - 0.1),
                    top + 0.04,
                ];
                o.held_by = u8::MAX;
                o.on = TABLE;
                self.robots[r].hands[hand] = u16::MAX;
                SkillResult::Ok
            }
            Some(SkillKind::None) => SkillResult::None,
            Some(_) => SkillResult::WrongTarget,
            None => SkillResult::InvalidRequest,
        }
    }

    fn satisfied(&self) -> u16 {
        let o = self.objs[APPLE as usize];
        u16::from(o.on == TABLE && o.held_by == u8::MAX)
    }

    fn in_room(p: [f32; 2]) -> bool {
        let i = ROOM_INSET_M;
        p[0] >= ROOM[0] + i && p[0] <= ROOM[2] - i && p[1] >= ROOM[1] + i && p[1] <= ROOM[3] - i
    }

    /// Robot `r`'s frame for the current tick (what its sensors see: every
    /// object within range in its room; nothing else).
    pub fn frame(&mut self, r: usize) -> SensorFrame {
        self.seq += 1;
        let robot = &self.robots[r];
        let mut f = SensorFrame {
            header: Header::stamped(SOURCE, self.seq, self.tick, 0),
            robot: r as u8,
            room: if Self::in_room(robot.pos) { 0 } else { u8::MAX },
            skill_result: robot.skill_result,
            safety: self.guard.flags(r),
            skill_seq: robot.skill_seq,
            held: robot.hands,
            carried: [u16::MAX; shared_types::MAX_CARRIED],
            distance_m: robot.distance,
            deadman_stops: self.guard.stops(r),
            ..SensorFrame::default()
        };
        f.pose.x = robot.pos[0];
        f.pose.y = robot.pos[1];
        f.pose.yaw = robot.yaw;
        for (id, o) in self.objs.iter().enumerate().skip(1) {
            let (dx, dy) = (o.pos[0] - robot.pos[0], o.pos[1] - robot.pos[1]);
            if o.held_by == r as u8 || sqrt(dx * dx + dy * dy) > SENSOR_RANGE_M {
                continue;
            }
            let mut flags = 0;
            if o.held_by != u8::MAX {
                flags |= seen_flags::HELD_BY_OTHER;
            }
            if o.on == TABLE {
                flags |= seen_flags::AT_GOAL;
            }
            let _ = f.visible.push(SeenObject {
                id: id as u16,
                class: class_of("apple"),
                room: if o.held_by == u8::MAX { 0 } else { u8::MAX },
                flags,
                inside: u16::MAX,
                on: o.on,
                _pad: 0,
                x: o.pos[0],
                y: o.pos[1],
                z: o.pos[2],
            });
        }
        f
    }

    /// Progress as this world measures it (it knows its objects and goal).
    pub fn status(&mut self) -> EpisodeStatus {
        self.seq += 1;
        let mut s = EpisodeStatus {
            header: Header::stamped(SOURCE, self.seq, self.tick, 0),
            horizon: HORIZON,
            satisfied: self.satisfied(),
            total: 1,
            robots: self.team as u8,
            finished_tick: self.finished.map_or(u32::MAX, |t| t as u32),
            ..EpisodeStatus::default()
        };
        s.done = u8::from(self.finished.is_some() || self.tick >= u64::from(HORIZON));
        for r in 0..self.team {
            s.distance_m[r] = self.robots[r].distance;
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cmd(w: &World, mode: MotionMode, x: f32, y: f32) -> MotorCommand {
        MotorCommand {
            header: Header::stamped(0, 1, w.tick(), 0),
            mode: mode.tag(),
            vx: x,
            vy: y,
            ..MotorCommand::default()
        }
    }

    /// Drives to `(x, y)`, then requests `skill` once there.
    fn drive_to(w: &mut World, x: f32, y: f32, skill: (SkillKind, u16, u32)) -> SensorFrame {
        for _ in 0..400 {
            w.command(&cmd(w, MotionMode::Waypoint, x, y)).unwrap();
            w.step();
            let f = w.frame(0);
            if (f.pose.x - x).abs() < 0.01 && (f.pose.y - y).abs() < 0.01 {
                break;
            }
        }
        let mut c = cmd(w, MotionMode::Stop, 0.0, 0.0);
        (c.skill.kind, c.skill.target, c.skill.seq) = (skill.0.tag(), skill.1, skill.2);
        w.command(&c).unwrap();
        w.step();
        w.frame(0)
    }

    #[test]
    fn grab_and_put_meets_the_goal_and_the_brief_validates() {
        let mut w = World::demo(1);
        assert_eq!(w.brief().validate(&Limits::MAX), Ok(()));
        let f = drive_to(&mut w, 1.3, 3.8, (SkillKind::Grasp, APPLE, 1));
        assert_eq!((f.held[0], f.skill_seq), (APPLE, 1));
        assert_eq!(f.skill_result, SkillResult::Ok.tag());
        let f = drive_to(&mut w, 3.0, 2.5, (SkillKind::PutOn, TABLE, 2));
        assert_eq!(f.skill_result, SkillResult::Ok.tag());
        let s = w.status();
        assert_eq!((s.satisfied, s.total, s.done), (1, 1, 1));
        assert_eq!(s.validate(&Limits::MAX), Ok(()));
    }

    #[test]
    fn a_silent_link_stops_the_robot_by_its_own_deadman() {
        let mut w = World::demo(1);
        let c = MotorCommand {
            header: Header::stamped(0, 1, 0, 0),
            mode: MotionMode::Velocity.tag(),
            vx: MAX_SPEED,
            ..MotorCommand::default()
        };
        w.command(&c).unwrap();
        let x0 = w.frame(0).pose.x;
        let mut expired = 0;
        for _ in 0..20 {
            expired |= w.step();
        }
        let f = w.frame(0);
        assert_eq!(expired, 1);
        assert!(
            f.pose.x - x0 < shared_types::physical::DEADMAN_STOP_BOUND_M,
            "{}",
            f.pose.x
        );
        assert_eq!(f.safety, shared_types::safety_flags::DEADMAN);
        assert_eq!(f.deadman_stops, 1);
    }
}
