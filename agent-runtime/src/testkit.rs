//! Test support shared by unit tests, integration tests and the jitter
//! bench: small hand-built houses and a kinematic fake HAL (moves the base by
//! the commanded velocity, answers skills by the HAL's rules). Not a
//! simulator: no physics, no occlusion, just enough to exercise the agent.

use floorplan::grid::{Grid, HARD};
use iceoryx2_bb_container::vector::Vector;
use shared_types::catalog::{self, role};
use shared_types::messages::{DoorInfo, FurnitureInfo, RoomInfo, SeenObject, seen_flags};
use shared_types::physical::{FRAME_DT_S, REACH_M, ROBOT_SPEED_MPS, SENSOR_RANGE_M};
use shared_types::{
    ClassId, Header, MAX_CARRIED, MotionMode, MotorCommand, SensorFrame, SkillKind, SkillResult,
    TaskBrief,
};

/// Furniture id of the fridge in [`two_room_brief`].
pub const FRIDGE: u16 = 0;
/// Furniture id of the dinner table in [`two_room_brief`].
pub const TABLE: u16 = 1;

fn class(name: &str) -> u16 {
    catalog::class_id(name).map_or(0, |c| c.0)
}

fn base_brief() -> TaskBrief {
    let mut b = TaskBrief {
        header: Header::new(u32::MAX, 1, 0),
        robots: 2,
        objects: 32,
        horizon: 3000,
        ..TaskBrief::default()
    };
    let _ = b.rooms.push(RoomInfo {
        id: 0,
        kind: 3,
        min_x: 0.0,
        min_y: 0.0,
        max_x: 5.0,
        max_y: 4.0,
        ..RoomInfo::default()
    });
    let _ = b.rooms.push(RoomInfo {
        id: 1,
        kind: 0,
        min_x: 5.0,
        min_y: 0.0,
        max_x: 10.0,
        max_y: 4.0,
        ..RoomInfo::default()
    });
    let _ = b.furniture.push(FurnitureInfo {
        id: FRIDGE,
        class: class("fridge"),
        room: 1,
        min_x: 8.6,
        min_y: 3.0,
        max_x: 9.4,
        max_y: 3.7,
        top_z: 1.8,
        ..FurnitureInfo::default()
    });
    let _ = b.furniture.push(FurnitureInfo {
        id: TABLE,
        class: class("dinnertable"),
        room: 0,
        min_x: 1.0,
        min_y: 2.9,
        max_x: 2.6,
        max_y: 3.6,
        top_z: 0.76,
        ..FurnitureInfo::default()
    });
    b
}

/// Two 5 x 4 m rooms side by side (x 0..5 kitchen, 5..10 living room), one
/// door at (5, 2), a fridge in room 1 and a dinner table in room 0.
pub fn two_room_brief() -> TaskBrief {
    let mut b = base_brief();
    let _ = b.doors.push(DoorInfo {
        rooms: [0, 1],
        axis: 1,
        x: 5.0,
        y: 2.0,
        width: 1.2,
        ..DoorInfo::default()
    });
    b
}

/// The same house without a door: room 1 cannot be reached from room 0.
pub fn closed_wall_brief() -> TaskBrief {
    base_brief()
}

/// An object in the fake world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FakeObject {
    /// Object id.
    pub id: u16,
    /// Class id.
    pub class: u16,
    /// Position.
    pub x: f32,
    /// Position.
    pub y: f32,
    /// Container it is inside, or `u16::MAX`.
    pub inside: u16,
    /// Furniture it is on, or `u16::MAX`.
    pub on: u16,
    /// Held by another robot.
    pub held_by_other: bool,
}

impl FakeObject {
    /// A loose object of class `name` at `(x, y)`.
    pub fn new(id: u16, name: &str, x: f32, y: f32) -> FakeObject {
        FakeObject {
            id,
            class: class(name),
            x,
            y,
            inside: u16::MAX,
            on: u16::MAX,
            held_by_other: false,
        }
    }
}

/// A kinematic fake of the HAL for one robot.
#[derive(Debug, Clone)]
pub struct FakeHal {
    brief: TaskBrief,
    grid: Grid,
    /// Robot id.
    pub robot: u8,
    /// Base x.
    pub x: f32,
    /// Base y.
    pub y: f32,
    /// Heading.
    pub yaw: f32,
    /// Hands.
    pub held: [u16; 2],
    /// Contents of a held carry-container.
    pub carried: [u16; MAX_CARRIED],
    /// Loose objects.
    pub objects: Vec<FakeObject>,
    /// Furniture ids whose door is open.
    pub open: Vec<u16>,
    /// Last processed skill request.
    pub skill_seq: u32,
    /// Its result.
    pub skill_result: SkillResult,
    /// Skills that are refused with this result (rule override for tests).
    pub refuse: Option<(SkillKind, SkillResult)>,
    /// Metres moved.
    pub distance: f32,
    /// When true the base does not move (a stuck wheel).
    pub jammed: bool,
    /// Objects farther than this are not seen (models occlusion by
    /// furniture; [`SENSOR_RANGE_M`] by default).
    pub sight_m: f32,
    seq: u64,
}

impl FakeHal {
    /// A fake robot at `(x, y)` in `brief`'s house.
    pub fn new(brief: &TaskBrief, robot: u8, x: f32, y: f32) -> FakeHal {
        let grid = Grid::from_brief(brief, 0.05, -1.0).unwrap_or_else(|_| {
            Grid::from_brief(&two_room_brief(), 0.05, 0.0).expect("the built-in brief builds")
        });
        FakeHal {
            brief: brief.clone(),
            grid,
            robot,
            x,
            y,
            yaw: 0.0,
            held: [u16::MAX; 2],
            carried: [u16::MAX; MAX_CARRIED],
            objects: Vec::new(),
            open: Vec::new(),
            skill_seq: 0,
            skill_result: SkillResult::None,
            refuse: None,
            distance: 0.0,
            jammed: false,
            sight_m: SENSOR_RANGE_M,
            seq: 0,
        }
    }

    fn room_at(&self, x: f32, y: f32) -> u8 {
        self.brief
            .rooms
            .iter()
            .find(|r| x > r.min_x && x < r.max_x && y > r.min_y && y < r.max_y)
            .map_or(u8::MAX, |r| r.id)
    }

    fn furniture(&self, id: u16) -> Option<FurnitureInfo> {
        self.brief.furniture.iter().find(|f| f.id == id).copied()
    }

    fn dist_to_furniture(&self, f: &FurnitureInfo) -> f32 {
        let dx = (f.min_x - self.x).max(0.0).max(self.x - f.max_x);
        let dy = (f.min_y - self.y).max(0.0).max(self.y - f.max_y);
        dx.hypot(dy)
    }

    /// The sensor frame of `tick`: objects in the robot's room within range
    /// that are not inside a closed container; held objects with room `MAX`.
    pub fn frame(&mut self, tick: u64) -> SensorFrame {
        self.seq += 1;
        let room = self.room_at(self.x, self.y);
        let mut f = SensorFrame {
            header: Header::new(u32::MAX, self.seq, tick),
            robot: self.robot,
            room,
            skill_result: self.skill_result as u8,
            skill_seq: self.skill_seq,
            held: self.held,
            carried: self.carried,
            distance_m: self.distance,
            ..SensorFrame::default()
        };
        f.pose.x = self.x;
        f.pose.y = self.y;
        f.pose.yaw = self.yaw;
        for o in &self.objects {
            let held_here = self.held.contains(&o.id) || self.carried.contains(&o.id);
            let closed = o.inside != u16::MAX && !self.open.contains(&o.inside);
            let r = self.room_at(o.x, o.y);
            let visible = held_here
                || (!closed
                    && r == room
                    && room != u8::MAX
                    && (o.x - self.x).hypot(o.y - self.y) <= self.sight_m);
            if !visible || f.visible.len() >= f.visible.capacity() {
                continue;
            }
            let mut flags = 0;
            if o.held_by_other {
                flags |= seen_flags::HELD_BY_OTHER;
            }
            let _ = f.visible.push(SeenObject {
                id: o.id,
                class: o.class,
                room: if held_here { u8::MAX } else { r },
                flags,
                inside: o.inside,
                on: o.on,
                x: if held_here { self.x } else { o.x },
                y: if held_here { self.y } else { o.y },
                z: 0.5,
                ..SeenObject::default()
            });
        }
        for f2 in self.brief.furniture.iter() {
            let is_closed = catalog::class(ClassId(f2.class)).is_some_and(|c| c.has(role::CLOSED));
            if is_closed && f2.room == room && f.visible.len() < f.visible.capacity() {
                let _ = f.visible.push(SeenObject {
                    id: f2.id,
                    class: f2.class,
                    room,
                    flags: if self.open.contains(&f2.id) {
                        seen_flags::OPEN
                    } else {
                        0
                    },
                    x: (f2.min_x + f2.max_x) * 0.5,
                    y: (f2.min_y + f2.max_y) * 0.5,
                    ..SeenObject::default()
                });
            }
        }
        f
    }

    /// Applies one motor command for one frame.
    pub fn apply(&mut self, cmd: &MotorCommand) {
        if cmd.skill.seq > self.skill_seq && cmd.skill.kind != SkillKind::None as u8 {
            self.skill_seq = cmd.skill.seq;
            self.skill_result = self.skill(cmd);
        }
        // a waypoint-driven base heads there at full speed, as the sim's
        let (vx, vy) = if cmd.mode == MotionMode::Waypoint as u8 {
            let (dx, dy) = (cmd.vx - self.x, cmd.vy - self.y);
            let d = dx.hypot(dy);
            let v = ROBOT_SPEED_MPS.min(d / FRAME_DT_S);
            if d > 1e-6 {
                (dx / d * v, dy / d * v)
            } else {
                (0.0, 0.0)
            }
        } else {
            (cmd.vx, cmd.vy)
        };
        let moves =
            cmd.mode == MotionMode::Velocity as u8 || cmd.mode == MotionMode::Waypoint as u8;
        if moves && !self.jammed {
            let nx = self.x + vx * FRAME_DT_S;
            let ny = self.y + vy * FRAME_DT_S;
            if self.grid.flags_at(nx, ny) & HARD == 0 {
                self.distance += (nx - self.x).hypot(ny - self.y);
                self.x = nx;
                self.y = ny;
            }
            self.yaw += cmd.wz * FRAME_DT_S;
        }
    }

    fn skill(&mut self, cmd: &MotorCommand) -> SkillResult {
        let Some(kind) = SkillKind::from_tag(cmd.skill.kind) else {
            return SkillResult::InvalidRequest;
        };
        if let Some((k, r)) = self.refuse
            && k == kind
        {
            return r;
        }
        let target = cmd.skill.target;
        let object = cmd.skill.object;
        match kind {
            SkillKind::None => SkillResult::None,
            SkillKind::Grasp => {
                let Some(i) = self.objects.iter().position(|o| o.id == target) else {
                    return SkillResult::UnknownObject;
                };
                let o = self.objects[i];
                if o.held_by_other {
                    return SkillResult::HeldByOther;
                }
                if (o.x - self.x).hypot(o.y - self.y) > REACH_M {
                    return SkillResult::OutOfReach;
                }
                if o.inside != u16::MAX && !self.open.contains(&o.inside) {
                    return SkillResult::ContainerClosed;
                }
                let Some(hand) = self.held.iter().position(|&h| h == u16::MAX) else {
                    return SkillResult::HandsFull;
                };
                self.held[hand] = target;
                SkillResult::Ok
            }
            SkillKind::Open => {
                let Some(f) = self.furniture(target) else {
                    return SkillResult::UnknownObject;
                };
                if !catalog::class(ClassId(f.class)).is_some_and(|c| c.has(role::CLOSED)) {
                    return SkillResult::WrongTarget;
                }
                if self.dist_to_furniture(&f) > REACH_M {
                    return SkillResult::OutOfReach;
                }
                if !self.open.contains(&target) {
                    self.open.push(target);
                }
                SkillResult::Ok
            }
            SkillKind::PutOn | SkillKind::PutIn => {
                let Some(f) = self.furniture(target) else {
                    return SkillResult::UnknownObject;
                };
                if self.dist_to_furniture(&f) > REACH_M {
                    return SkillResult::OutOfReach;
                }
                if kind == SkillKind::PutIn && !self.open.contains(&target) {
                    return SkillResult::ContainerClosed;
                }
                if !self.release(object) {
                    return SkillResult::NotHeld;
                }
                if let Some(o) = self.objects.iter_mut().find(|o| o.id == object) {
                    o.x = (f.min_x + f.max_x) * 0.5;
                    o.y = (f.min_y + f.max_y) * 0.5;
                    if kind == SkillKind::PutOn {
                        o.on = target;
                    } else {
                        o.inside = target;
                    }
                }
                SkillResult::Ok
            }
            SkillKind::PutIntoHeld => {
                if !self.held.contains(&target) || !self.held.contains(&object) || target == object
                {
                    return SkillResult::NotHeld;
                }
                let Some(slot) = self.carried.iter().position(|&c| c == u16::MAX) else {
                    return SkillResult::ContainerFull;
                };
                self.carried[slot] = object;
                if let Some(h) = self.held.iter_mut().find(|h| **h == object) {
                    *h = u16::MAX;
                }
                SkillResult::Ok
            }
        }
    }

    fn release(&mut self, object: u16) -> bool {
        if object == u16::MAX {
            return false;
        }
        if let Some(h) = self.held.iter_mut().find(|h| **h == object) {
            *h = u16::MAX;
            return true;
        }
        if let Some(c) = self.carried.iter_mut().find(|c| **c == object) {
            *c = u16::MAX;
            return true;
        }
        false
    }
}
