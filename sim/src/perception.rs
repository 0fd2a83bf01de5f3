//! What a robot's sensors report: objects and containers of its room in
//! line of sight, contents of open containers within reach and of visible
//! carry-containers, and its own pose and holdings. Nothing else leaks.

use crate::house::ObjKind;
use crate::world::{Place, ROBOT_TAG, World};
use iceoryx2_bb_container::vector::Vector as _;
use rapier3d::prelude::*;
use shared_types::physical::{REACH_M, SENSOR_RANGE_M};
use shared_types::{Header, MAX_SEEN, Pose, SeenObject, seen_flags};

/// Height of the object sensor above the floor, metres.
pub const SENSOR_HEIGHT_M: f32 = 1.4;

impl World {
    /// Fills every robot's frame from a fresh perception pass.
    pub(crate) fn perceive_all(&mut self) {
        for r in 0..self.robots.len() {
            self.perceive(r);
        }
    }

    /// Updates pose, holdings and skill answers but keeps the last sightings.
    pub(crate) fn refresh_proprioception(&mut self) {
        for r in 0..self.robots.len() {
            self.fill_proprioception(r);
        }
    }

    fn fill_proprioception(&mut self, r: usize) {
        let rb = &self.robots[r];
        let f = &mut self.frames[r];
        f.header = Header::new(u32::MAX, 0, self.tick);
        f.robot = r as u8;
        f.room = rb.room;
        f.skill_result = rb.skill_result.tag();
        f.skill_seq = rb.skill_seq;
        f.pose = Pose {
            x: rb.pos.x,
            y: rb.pos.y,
            z: crate::world::ROBOT_CENTRE_Z,
            yaw: rb.yaw,
        };
        f.held = rb.hands;
        f.carried = [u16::MAX; shared_types::MAX_CARRIED];
        for &h in &rb.hands {
            if h != u16::MAX && self.house.objects[h as usize].kind == ObjKind::Carry {
                f.carried = self.objs[h as usize].contents;
            }
        }
        f.distance_m = rb.distance;
    }

    fn seen(&self, id: u16, flags: u8, inside: u16) -> SeenObject {
        let o = &self.objs[id as usize];
        let mut flags = flags;
        if o.open {
            flags |= seen_flags::OPEN;
        }
        if o.at_goal {
            flags |= seen_flags::AT_GOAL;
        }
        SeenObject {
            id,
            class: self.house.objects[id as usize].class.0,
            room: o.room,
            flags,
            inside,
            on: o.on,
            _pad: 0,
            x: o.pos.x,
            y: o.pos.y,
            z: o.pos.z,
        }
    }

    fn perceive(&mut self, r: usize) {
        self.fill_proprioception(r);
        let me = &self.robots[r];
        let origin = me.pos.extend(SENSOR_HEIGHT_M);
        let room = me.last_room;
        let my_collider = me.collider;
        let my_pos = me.pos;
        let mut seen = std::mem::take(&mut self.scratch_seen);
        let mut mask = std::mem::take(&mut self.scratch_mask);
        seen.clear();
        mask.iter_mut().for_each(|m| *m = false);
        {
            let qp = self.broad.as_query_pipeline(
                self.narrow.query_dispatcher(),
                &self.bodies,
                &self.colliders,
                QueryFilter::new().exclude_collider(my_collider),
            );
            let los = |target: Vector, tag: u128| -> bool {
                let dir = target - origin;
                let ray = Ray::new(origin, dir);
                match qp.cast_ray(&ray, 1.0, true) {
                    None => true,
                    Some((h, toi)) => {
                        toi >= 0.995 || self.colliders.get(h).is_some_and(|c| c.user_data == tag)
                    }
                }
            };
            // Other robots in sight (for the objects they hold): a ray each,
            // cast only for a robot that holds something, once.
            let mut robot_seen: [Option<bool>; shared_types::MAX_ROBOTS] =
                [None; shared_types::MAX_ROBOTS];
            let mut sees_robot = |o: usize| -> bool {
                *robot_seen[o].get_or_insert_with(|| {
                    let other = &self.robots[o];
                    other.last_room == room
                        && other.pos.distance(my_pos) <= SENSOR_RANGE_M
                        && los(
                            other.pos.extend(crate::world::ROBOT_CENTRE_Z),
                            ROBOT_TAG + o as u128,
                        )
                })
            };
            for (i, o) in self.objs.iter().enumerate() {
                let kind = self.house.objects[i].kind;
                if kind == ObjKind::Furniture {
                    continue;
                }
                let d = o.pos.truncate().distance(my_pos);
                match o.place {
                    Place::Fixed | Place::Free => {
                        if o.room != room || d > SENSOR_RANGE_M {
                            continue;
                        }
                        if los(o.pos, i as u128 + 1) {
                            mask[i] = true;
                            seen.push((d, self.seen(i as u16, 0, u16::MAX)));
                        }
                    }
                    Place::Held { robot, .. }
                        if robot as usize != r && sees_robot(robot as usize) =>
                    {
                        mask[i] = true;
                        seen.push((d, self.seen(i as u16, seen_flags::HELD_BY_OTHER, u16::MAX)));
                    }
                    _ => {}
                }
            }
        }
        for (i, o) in self.objs.iter().enumerate() {
            let d = o.pos.truncate().distance(my_pos);
            match o.place {
                Place::InCarry(c) if mask[c as usize] => {
                    let held_other = matches!(self.objs[c as usize].place, Place::Held { robot, .. } if robot as usize != r);
                    let flags = if held_other {
                        seen_flags::HELD_BY_OTHER
                    } else {
                        0
                    };
                    seen.push((d, self.seen(i as u16, flags, c)));
                }
                Place::InClosed(c)
                    if mask[c as usize]
                        && self.objs[c as usize].open
                        && self.footprint(c).distance(my_pos) <= REACH_M =>
                {
                    seen.push((d, self.seen(i as u16, 0, c)));
                }
                _ => {}
            }
        }
        seen.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.id.cmp(&b.1.id)));
        let f = &mut self.frames[r];
        f.visible.clear();
        for (_, s) in seen.iter().take(MAX_SEEN) {
            // capacity is MAX_SEEN and we take at most that many
            let _ = f.visible.push(*s);
        }
        self.scratch_seen = seen;
        self.scratch_mask = mask;
    }
}
