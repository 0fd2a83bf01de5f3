//! Manipulation skills, checked physically: reach, free hands, capacity,
//! open doors. Each returns the [`SkillResult`] the robot reads next frame.

use crate::house::ObjKind;
use crate::world::{Place, World};
use glam::{Vec2, Vec3};
use shared_types::physical::{CONTAINER_CAPACITY, REACH_M};
use shared_types::{SkillKind, SkillResult};

/// Most objects a closed container (fridge, cabinet) holds.
pub const CLOSED_CAPACITY: usize = 12;

impl World {
    /// Runs one skill request for robot `r` right now (the lockstep server
    /// does this once per new request seq). Public so tests can probe each path.
    pub fn run_skill(
        &mut self,
        r: usize,
        kind: SkillKind,
        target: u16,
        object: u16,
    ) -> SkillResult {
        if r >= self.robots.len() {
            return SkillResult::InvalidRequest;
        }
        if target as usize >= self.objs.len() {
            return SkillResult::UnknownObject;
        }
        if object != u16::MAX && object as usize >= self.objs.len() {
            return SkillResult::UnknownObject;
        }
        match kind {
            SkillKind::None => SkillResult::None,
            SkillKind::Grasp => self.grasp(r, target),
            SkillKind::PutOn => self.put_on(r, target, object),
            SkillKind::PutIn => self.put_in(r, target, object),
            SkillKind::PutIntoHeld => self.put_into_held(r, target, object),
            SkillKind::Open => self.open(r, target),
        }
    }

    fn kind(&self, id: u16) -> ObjKind {
        self.house.objects[id as usize].kind
    }

    /// Planar distance from robot `r` to an object: centre for movable
    /// things, nearest footprint point for static ones (and for things
    /// inside them). Nothing is in reach
    /// through a wall: an object in another room is infinitely far.
    pub fn reach_distance(&self, r: usize, id: u16) -> f32 {
        let robot = &self.robots[r];
        let p = robot.pos;
        let room = match self.kind(id) {
            ObjKind::Furniture | ObjKind::Closed => self.house.objects[id as usize].room,
            _ => self.objs[id as usize].room,
        };
        if room != u8::MAX
            && robot.room != room
            && !(robot.room == u8::MAX && robot.last_room == room)
        {
            return f32::INFINITY;
        }
        match (self.kind(id), self.objs[id as usize].place) {
            (ObjKind::Furniture | ObjKind::Closed, _) => self.footprint(id).distance(p),
            // inside a closed container: reach its door, like the container
            (_, Place::InClosed(c)) => self.footprint(c).distance(p),
            _ => self.objs[id as usize].pos.truncate().distance(p),
        }
    }

    fn holder(&self, id: u16) -> Option<u8> {
        match self.objs[id as usize].place {
            Place::Held { robot, .. } => Some(robot),
            Place::InCarry(c) => self.holder(c),
            _ => None,
        }
    }

    fn held_carry(&self, r: usize) -> Option<u16> {
        self.robots[r]
            .hands
            .iter()
            .copied()
            .find(|&h| h != u16::MAX && self.kind(h) == ObjKind::Carry)
    }

    fn grasp(&mut self, r: usize, target: u16) -> SkillResult {
        if matches!(self.kind(target), ObjKind::Furniture | ObjKind::Closed) {
            return SkillResult::WrongTarget;
        }
        match self.holder(target) {
            Some(h) if h as usize != r => return SkillResult::HeldByOther,
            Some(_) if self.robots[r].hands.contains(&target) => return SkillResult::Ok,
            _ => {}
        }
        if let Place::InClosed(c) = self.objs[target as usize].place
            && !self.objs[c as usize].open
        {
            return SkillResult::ContainerClosed;
        }
        if self.reach_distance(r, target) > REACH_M {
            return SkillResult::OutOfReach;
        }
        let Some(hand) = self.robots[r].hands.iter().position(|&h| h == u16::MAX) else {
            return SkillResult::HandsFull;
        };
        if self.kind(target) == ObjKind::Carry && self.held_carry(r).is_some() {
            return SkillResult::WrongTarget;
        }
        self.detach(target);
        self.capture_body(
            target,
            Place::Held {
                robot: r as u8,
                hand: hand as u8,
            },
        );
        self.robots[r].hands[hand] = target;
        self.objs[target as usize].room = u8::MAX;
        SkillResult::Ok
    }

    /// Removes an object from a carry-container's content list (if in one).
    fn detach(&mut self, id: u16) {
        if let Place::InCarry(c) = self.objs[id as usize].place {
            for slot in self.objs[c as usize].contents.iter_mut() {
                if *slot == id {
                    *slot = u16::MAX;
                }
            }
        }
    }

    /// Resolves the object of a put: a held thing or the content of the held
    /// container; `u16::MAX` picks a held target, then a carried one, then
    /// the held container itself.
    fn put_object(&self, r: usize, object: u16) -> Option<u16> {
        let hands = self.robots[r].hands;
        let carry = self.held_carry(r);
        if object != u16::MAX {
            let in_hand = hands.contains(&object);
            let in_carry = carry.is_some_and(|c| self.objs[c as usize].contents.contains(&object));
            return (in_hand || in_carry).then_some(object);
        }
        hands
            .iter()
            .copied()
            .find(|&h| h != u16::MAX && self.kind(h) == ObjKind::Target)
            .or_else(|| {
                carry.and_then(|c| {
                    self.objs[c as usize]
                        .contents
                        .iter()
                        .copied()
                        .find(|&s| s != u16::MAX)
                })
            })
            .or(carry)
    }

    /// Takes an object out of hand or container, ready to be placed.
    fn take(&mut self, r: usize, id: u16) {
        for h in self.robots[r].hands.iter_mut() {
            if *h == id {
                *h = u16::MAX;
            }
        }
        self.detach(id);
    }

    fn put_on(&mut self, r: usize, target: u16, object: u16) -> SkillResult {
        if self.kind(target) != ObjKind::Furniture {
            return SkillResult::WrongTarget;
        }
        let Some(id) = self.put_object(r, object) else {
            return SkillResult::NotHeld;
        };
        if self.reach_distance(r, target) > REACH_M {
            return SkillResult::OutOfReach;
        }
        let Some(spot) = self.free_spot(r, target, id) else {
            return SkillResult::ContainerFull;
        };
        self.take(r, id);
        self.release_body(id, spot);
        SkillResult::Ok
    }

    /// The free spot on a surface nearest to the robot where `id` fits.
    fn free_spot(&self, r: usize, surface: u16, id: u16) -> Option<Vec3> {
        let s = &self.house.objects[surface as usize];
        let half = self.house.objects[id as usize].half;
        let area = s.footprint().inflate(-(half.x.max(half.y) + 0.02));
        if area.min.x > area.max.x || area.min.y > area.max.y {
            return None;
        }
        let robot = self.robots[r].pos;
        let mut best: Option<(f32, Vec2)> = None;
        let step = 0.08;
        let nx = ((area.max.x - area.min.x) / step) as usize + 1;
        let ny = ((area.max.y - area.min.y) / step) as usize + 1;
        for iy in 0..ny {
            for ix in 0..nx {
                let p = area.min + Vec2::new(ix as f32, iy as f32) * step;
                let d = p.distance(robot);
                if best.is_some_and(|(bd, _)| d >= bd) {
                    continue;
                }
                let clash = self.objs.iter().enumerate().any(|(j, o)| {
                    j != id as usize && o.place == Place::Free && o.on == surface && {
                        let oh = self.house.objects[j].half;
                        (o.pos.x - p.x).abs() < oh.x.max(oh.y) + half.x.max(half.y) + 0.02
                            && (o.pos.y - p.y).abs() < oh.x.max(oh.y) + half.x.max(half.y) + 0.02
                    }
                });
                if !clash {
                    best = Some((d, p));
                }
            }
        }
        best.map(|(_, p)| p.extend(s.top() + half.z + 0.005))
    }

    fn put_in(&mut self, r: usize, target: u16, object: u16) -> SkillResult {
        if self.kind(target) != ObjKind::Closed {
            return SkillResult::WrongTarget;
        }
        let Some(id) = self.put_object(r, object) else {
            return SkillResult::NotHeld;
        };
        if self.reach_distance(r, target) > REACH_M {
            return SkillResult::OutOfReach;
        }
        if !self.objs[target as usize].open {
            return SkillResult::ContainerClosed;
        }
        let inside = self
            .objs
            .iter()
            .filter(|o| o.place == Place::InClosed(target))
            .count();
        if inside >= CLOSED_CAPACITY {
            return SkillResult::ContainerFull;
        }
        self.take(r, id);
        let spec = self.house.objects[target as usize];
        let half = self.house.objects[id as usize].half;
        let k = inside as f32;
        let off = Vec2::new((k * 0.37).sin(), (k * 0.61).cos()) * spec.half.truncate() * 0.5;
        let pos = (spec.pos.truncate() + off).extend(spec.pos.z - spec.half.z + half.z + 0.02);
        self.capture_body(id, Place::InClosed(target));
        let o = &mut self.objs[id as usize];
        o.pos = pos;
        o.room = spec.room;
        SkillResult::Ok
    }

    fn put_into_held(&mut self, r: usize, target: u16, object: u16) -> SkillResult {
        if self.kind(target) != ObjKind::Carry {
            return SkillResult::WrongTarget;
        }
        let hands = self.robots[r].hands;
        let Some(chand) = hands.iter().position(|&h| h == target) else {
            return SkillResult::NotHeld;
        };
        let other = hands[1 - chand];
        let id = if object == u16::MAX { other } else { object };
        if id == u16::MAX || id != other {
            return SkillResult::NotHeld;
        }
        if self.kind(id) == ObjKind::Carry {
            return SkillResult::WrongTarget;
        }
        let contents = &self.objs[target as usize].contents;
        let Some(slot) = contents.iter().position(|&s| s == u16::MAX) else {
            return SkillResult::ContainerFull;
        };
        debug_assert!(slot < CONTAINER_CAPACITY);
        self.take(r, id);
        self.objs[target as usize].contents[slot] = id;
        self.capture_body(id, Place::InCarry(target));
        self.objs[id as usize].pos = self.objs[target as usize].pos;
        self.objs[id as usize].room = u8::MAX;
        SkillResult::Ok
    }

    fn open(&mut self, r: usize, target: u16) -> SkillResult {
        if self.kind(target) != ObjKind::Closed {
            return SkillResult::WrongTarget;
        }
        if self.reach_distance(r, target) > REACH_M {
            return SkillResult::OutOfReach;
        }
        self.objs[target as usize].open = true;
        SkillResult::Ok
    }
}
