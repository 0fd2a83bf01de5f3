//! The physical world: rapier3d bodies for the house, robots as kinematic
//! capsules moved by a character controller, held and contained objects
//! carried virtually. [`World::step`] is the whole per-tick update without
//! any bus, so benches and tests drive it directly.
//!
//! Here: the world's state, its accessors and the step; [`build`] makes the
//! bodies of a house, [`motion`] applies commands and moves robots.
//! Perception, skills and goal checks are `impl World` blocks of their own
//! modules (`crate::perception`, `crate::skills`, `crate::goals`).

mod build;
mod motion;

use crate::grid::Rect;
use crate::house::House;
use glam::{Quat, Vec2, Vec3};
use rapier3d::control::KinematicCharacterController;
use rapier3d::prelude::*;
use shared_types::physical::{ROBOT_RADIUS_M, ROOM_INSET_M};
use shared_types::validate::Limits;
use shared_types::{EpisodeStatus, Header, MotorCommand, SensorFrame, SkillResult};

/// Half height of the cylindrical part of a robot's capsule.
pub const ROBOT_HALF_HEIGHT_M: f32 = 0.5;
/// Height of the robot's centre above the floor.
pub const ROBOT_CENTRE_Z: f32 = ROBOT_HALF_HEIGHT_M + ROBOT_RADIUS_M + 0.02;
/// Height a held object is carried at.
const HELD_Z: f32 = 1.0;

/// Collision group of walls, furniture and closed containers.
pub(crate) const G_STATIC: Group = Group::GROUP_1;
/// Collision group of the floor.
pub(crate) const G_FLOOR: Group = Group::GROUP_2;
/// Collision group of dynamic objects.
pub(crate) const G_OBJECT: Group = Group::GROUP_3;
/// Collision group of robots.
pub(crate) const G_ROBOT: Group = Group::GROUP_4;
/// `user_data` tag of a robot collider (the robot index is added).
pub(crate) const ROBOT_TAG: u128 = 1 << 32;

/// Knobs of the world that are not part of the task.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WorldConfig {
    /// Perception runs every this many ticks (1 = every tick); frames in
    /// between repeat the last sightings with fresh proprioception.
    pub perception_every: u32,
    /// Physics sub-steps per frame.
    pub substeps: u32,
    /// Whether robots block each other. Off by default: the HAL's navigation
    /// plans on the static map only, and two robots meeting in a door gap
    /// would otherwise deadlock; on for physical realism.
    pub robots_collide: bool,
}

impl Default for WorldConfig {
    fn default() -> Self {
        WorldConfig {
            perception_every: 1,
            substeps: 1,
            robots_collide: false,
        }
    }
}

/// Where an object is right now.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Place {
    /// Static furniture or closed container.
    Fixed,
    /// A free dynamic body.
    Free,
    /// In a robot's hand.
    Held {
        /// Robot index.
        robot: u8,
        /// Hand 0 or 1.
        hand: u8,
    },
    /// Inside a carry-container.
    InCarry(u16),
    /// Inside a closed container.
    InClosed(u16),
}

/// Live state of one object.
#[derive(Clone, Debug)]
pub struct ObjState {
    pub(crate) body: Option<RigidBodyHandle>,
    /// Where it is.
    pub place: Place,
    /// Centre position (virtual objects follow their holder).
    pub pos: Vec3,
    /// Orientation of a free body.
    pub rot: Quat,
    /// Room, or `u8::MAX` while held.
    pub room: u8,
    /// Furniture it rests on, or `u16::MAX`.
    pub on: u16,
    /// Closed containers: whether the door is open.
    pub open: bool,
    /// Carry-containers: contents (`u16::MAX` = empty slot).
    pub contents: [u16; shared_types::MAX_CARRIED],
    /// Whether it currently satisfies a goal predicate of its class.
    pub at_goal: bool,
}

/// Live state of one robot.
#[derive(Clone, Debug)]
pub struct RobotState {
    pub(crate) body: RigidBodyHandle,
    pub(crate) collider: ColliderHandle,
    /// Planar position.
    pub pos: Vec2,
    /// Heading.
    pub yaw: f32,
    /// Objects in hand (`u16::MAX` = empty).
    pub hands: [u16; 2],
    /// Last skill request run.
    pub skill_seq: u32,
    /// Its result.
    pub skill_result: SkillResult,
    /// Metres moved.
    pub distance: f32,
    /// Room, or `u8::MAX` in a doorway.
    pub room: u8,
    /// Last room it was fully inside (perception uses it in doorways).
    pub last_room: u8,
    /// Positions visited (a point every 0.1 m), for pictures.
    pub trail: Vec<Vec2>,
    pub(crate) desired: Vec2,
}

/// Counters of what the world rejected or skipped.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct WorldStats {
    /// Commands that failed `validate()` (robot held still).
    pub invalid_commands: u64,
    /// Ticks a robot had no command (held still).
    pub missing_commands: u64,
    /// Skill requests run.
    pub skills_run: u64,
    /// Skill requests that succeeded.
    pub skills_ok: u64,
}

/// The simulated household.
pub struct World {
    pub(crate) house: House,
    pub(crate) cfg: WorldConfig,
    pub(crate) limits: Limits,
    pipeline: PhysicsPipeline,
    params: IntegrationParameters,
    pub(crate) islands: IslandManager,
    pub(crate) broad: BroadPhaseBvh,
    pub(crate) narrow: NarrowPhase,
    pub(crate) bodies: RigidBodySet,
    pub(crate) colliders: ColliderSet,
    impulse_joints: ImpulseJointSet,
    multibody_joints: MultibodyJointSet,
    soft_bodies: SoftBodySet,
    ccd: CCDSolver,
    kcc: KinematicCharacterController,
    robot_shape: SharedShape,
    pub(crate) objs: Vec<ObjState>,
    pub(crate) robots: Vec<RobotState>,
    /// Static pieces per room, for `on` checks.
    pub(crate) room_statics: Vec<Vec<u16>>,
    pub(crate) tick: u64,
    pub(crate) frames: Vec<SensorFrame>,
    pub(crate) status: EpisodeStatus,
    pub(crate) stats: WorldStats,
    pub(crate) scratch_seen: Vec<(f32, shared_types::SeenObject)>,
    pub(crate) scratch_mask: Vec<bool>,
}

impl std::fmt::Debug for World {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("World")
            .field("task", &self.house.name)
            .field("tick", &self.tick)
            .finish()
    }
}

impl World {
    /// The house this world was built from.
    pub fn house(&self) -> &House {
        &self.house
    }

    /// Id ranges of this world, for validating messages.
    pub fn limits(&self) -> Limits {
        self.limits
    }

    /// The tick whose commands the next `step` applies (frames describe it).
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// Number of robots.
    pub fn robot_count(&self) -> usize {
        self.robots.len()
    }

    /// The current sensor frames, one per robot (header tick = [`World::tick`]).
    pub fn frames(&self) -> &[SensorFrame] {
        &self.frames
    }

    /// Status after the last step (tick = the tick just simulated).
    pub fn status(&self) -> &EpisodeStatus {
        &self.status
    }

    /// Whether every goal holds or the horizon was reached.
    pub fn done(&self) -> bool {
        self.status.done == 1
    }

    /// Rejection counters.
    pub fn stats(&self) -> WorldStats {
        self.stats
    }

    /// Live object states (index = object id).
    pub fn objects(&self) -> &[ObjState] {
        &self.objs
    }

    /// Live robot states.
    pub fn robots(&self) -> &[RobotState] {
        &self.robots
    }

    /// Moves a robot to a planar position at once (scenario setup and tests);
    /// the move takes effect with the next step.
    pub fn teleport_robot(&mut self, r: usize, p: Vec2) {
        let Some(rs) = self.robots.get_mut(r) else {
            return;
        };
        rs.pos = p;
        if let Some(rb) = self.bodies.get_mut(rs.body) {
            rb.set_translation(Vector::new(p.x, p.y, ROBOT_CENTRE_Z), true);
        }
        rs.room = self.house.room_at(p, ROOM_INSET_M).unwrap_or(u8::MAX);
        if rs.room != u8::MAX {
            rs.last_room = rs.room;
        }
    }

    /// Re-runs perception now (after a teleport or a direct skill call).
    pub fn refresh_frames(&mut self) {
        self.perceive_all();
    }

    /// Applies one command per robot (index = robot; missing entries hold the
    /// robot still), steps physics, checks goals and returns the new frames.
    pub fn step(&mut self, commands: &[MotorCommand]) -> &[SensorFrame] {
        let t = self.tick;
        for r in 0..self.robots.len() {
            self.apply_command(r, commands.get(r));
        }
        self.move_robots();
        self.carry_along();
        self.physics_step();
        self.after_step();
        self.evaluate_goals(t);
        self.tick += 1;
        if self.tick.is_multiple_of(self.cfg.perception_every as u64) {
            self.perceive_all();
        } else {
            self.refresh_proprioception();
        }
        &self.frames
    }

    /// One physics step of `FRAME_DT_S` (in `substeps` parts); public for benches.
    pub fn physics_step(&mut self) {
        for _ in 0..self.cfg.substeps {
            self.pipeline.step(
                Vector::new(0.0, 0.0, -9.81),
                &self.params,
                &mut self.islands,
                &mut self.broad,
                &mut self.narrow,
                &mut self.bodies,
                &mut self.colliders,
                &mut self.impulse_joints,
                &mut self.multibody_joints,
                &mut self.soft_bodies,
                &mut self.ccd,
                &(),
                &(),
            );
        }
    }

    fn after_step(&mut self) {
        for rs in self.robots.iter_mut() {
            let p = self.bodies[rs.body].translation().truncate();
            rs.distance += p.distance(rs.pos);
            rs.pos = p;
            if rs.trail.last().is_none_or(|l| l.distance(p) >= 0.1) {
                rs.trail.push(p);
            }
            rs.room = self.house.room_at(p, ROOM_INSET_M).unwrap_or(u8::MAX);
            if rs.room != u8::MAX {
                rs.last_room = rs.room;
            }
        }
        for h in self.islands.active_bodies() {
            let Some(rb) = self.bodies.get(h) else {
                continue;
            };
            let tag = rb.user_data;
            if tag == 0 || tag >= ROBOT_TAG {
                continue;
            }
            let id = (tag - 1) as usize;
            if let Some(o) = self.objs.get_mut(id)
                && o.place == Place::Free
            {
                o.pos = rb.translation();
                o.rot = *rb.rotation();
            }
        }
        for i in 0..self.objs.len() {
            if self.objs[i].place == Place::Free {
                self.refresh_object(i);
            }
        }
        for i in 0..self.objs.len() {
            match self.objs[i].place {
                Place::InCarry(c) => {
                    let base = self.objs[c as usize].pos;
                    self.objs[i].pos = base + Vec3::new(0.0, 0.0, 0.03);
                    self.objs[i].room = self.objs[c as usize].room;
                }
                Place::Held { .. } => self.objs[i].room = u8::MAX,
                _ => {}
            }
        }
    }

    /// Recomputes room and supporting furniture of a free object from its position.
    pub(crate) fn refresh_object(&mut self, i: usize) {
        let p = self.objs[i].pos;
        let room = self
            .house
            .room_at(p.truncate(), 0.0)
            .unwrap_or(self.objs[i].room);
        self.objs[i].room = room;
        self.objs[i].on = u16::MAX;
        if let Some(statics) = self.room_statics.get(room as usize) {
            for &f in statics {
                let spec = &self.house.objects[f as usize];
                if spec.footprint().inflate(0.02).contains(p.truncate())
                    && p.z >= spec.top() - 0.05
                    && p.z <= spec.top() + 0.5
                {
                    self.objs[i].on = f;
                    break;
                }
            }
        }
    }

    /// The footprint of a static object, if `id` is one.
    pub(crate) fn footprint(&self, id: u16) -> Rect {
        self.house.objects[id as usize].footprint()
    }

    /// Fills the status of tick `t` from the goal check.
    pub(crate) fn fill_status(&mut self, t: u64, satisfied: u16, total: u16) {
        let st = &mut self.status;
        st.header = Header::new(u32::MAX, 0, t);
        st.horizon = self.house.horizon;
        st.satisfied = satisfied;
        st.total = total;
        st.robots = self.robots.len() as u8;
        if satisfied == total && st.finished_tick == u32::MAX && total > 0 {
            st.finished_tick = t as u32;
        }
        let done = satisfied == total || t + 1 >= self.house.horizon as u64;
        st.done = done as u8;
        for (i, r) in self.robots.iter().enumerate() {
            st.distance_m[i] = r.distance;
        }
    }

    /// A hash of every body pose and object place: equal hashes mean the
    /// same world state, bit for bit.
    pub fn state_hash(&self) -> u64 {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        let mut mix = |v: u32| {
            for b in v.to_le_bytes() {
                h ^= b as u64;
                h = h.wrapping_mul(0x0100_0000_01b3);
            }
        };
        for r in &self.robots {
            let t = self.bodies[r.body].translation();
            for v in [t.x, t.y, t.z, r.yaw, r.distance] {
                mix(v.to_bits());
            }
            mix(r.hands[0] as u32 | (r.hands[1] as u32) << 16);
        }
        for o in &self.objs {
            for v in [
                o.pos.x, o.pos.y, o.pos.z, o.rot.x, o.rot.y, o.rot.z, o.rot.w,
            ] {
                mix(v.to_bits());
            }
            let place = match o.place {
                Place::Fixed => 0,
                Place::Free => 1,
                Place::Held { robot, hand } => 2 | (robot as u32) << 8 | (hand as u32) << 16,
                Place::InCarry(c) => 3 | (c as u32) << 8,
                Place::InClosed(c) => 4 | (c as u32) << 8,
            };
            mix(place | (o.open as u32) << 31);
        }
        h
    }

    /// Enables a free body at `pos`, at rest, and wakes it so it settles.
    pub(crate) fn release_body(&mut self, id: u16, pos: Vec3) {
        let o = &mut self.objs[id as usize];
        o.place = Place::Free;
        o.pos = pos;
        o.rot = Quat::IDENTITY;
        if let Some(b) = o.body
            && let Some(rb) = self.bodies.get_mut(b)
        {
            rb.set_enabled(true);
            rb.set_position(Pose::from_parts(pos, Quat::IDENTITY), true);
            rb.set_linvel(Vector::ZERO, true);
            rb.set_angvel(Vector::ZERO, true);
            rb.wake_up(true);
        }
        self.refresh_object(id as usize);
    }

    /// Disables an object's body: it is now carried or contained virtually.
    pub(crate) fn capture_body(&mut self, id: u16, place: Place) {
        let o = &mut self.objs[id as usize];
        o.place = place;
        o.on = u16::MAX;
        if let Some(b) = o.body
            && let Some(rb) = self.bodies.get_mut(b)
        {
            rb.set_enabled(false);
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)]

    use super::*;
    use shared_types::task::Suite;
    use shared_types::{MAX_ROBOTS, MotionMode};

    /// A full team of `MAX_ROBOTS` robots: built, stepped, moving, every
    /// command accepted, and every robot in the status.
    #[test]
    fn the_world_steps_with_sixteen_robots() {
        let mut spec = crate::suite::suite_tasks(Suite::Transport).remove(0);
        spec.robots = MAX_ROBOTS as u8;
        let mut w = World::new(crate::house::build(&spec).unwrap(), WorldConfig::default());
        assert_eq!(w.robot_count(), MAX_ROBOTS);
        assert_eq!(w.frames().len(), MAX_ROBOTS);
        for _ in 0..20 {
            let t = w.tick();
            let cmds: Vec<MotorCommand> = (0..MAX_ROBOTS as u8)
                .map(|r| MotorCommand {
                    header: Header::new(r as u32, 1, t),
                    robot: r,
                    mode: MotionMode::Velocity.tag(),
                    vx: 0.3,
                    vy: 0.2,
                    ..Default::default()
                })
                .collect();
            let frames = w.step(&cmds);
            assert_eq!(frames.len(), MAX_ROBOTS);
        }
        assert_eq!(w.stats().invalid_commands, 0);
        assert_eq!(w.stats().missing_commands, 0);
        assert_eq!(w.status().robots as usize, MAX_ROBOTS);
        assert!(
            w.robots()
                .iter()
                .all(|r| r.distance > 0.0 && r.pos.is_finite())
        );
    }
}
